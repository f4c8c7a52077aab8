//! Request bodies that would hold a connection: a declared length over the limit is refused before the
//! body is read, and a body that stalls gets 408. Spoken over raw TCP, since an HTTP client library
//! will not send a body shorter than its own Content-Length.

use crate::common::*;
use serde_json::Value;
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

/// Sends `head` then `body` on a fresh connection, keeps the connection open, and returns the status and
/// problem document of the response, which must arrive within `within`.
async fn raw_exchange(server: &TestServer, head: &str, body: &[u8], within: Duration) -> (u16, Value) {
    let mut stream = TcpStream::connect(server.addr).await.unwrap();
    stream.write_all(head.as_bytes()).await.unwrap();
    stream.write_all(body).await.unwrap();
    stream.flush().await.unwrap();
    let mut received = Vec::new();
    let read = async {
        let mut buffer = [0u8; 4096];
        loop {
            let n = stream.read(&mut buffer).await.unwrap();
            if n == 0 {
                break;
            }
            received.extend_from_slice(&buffer[..n]);
            let text = String::from_utf8_lossy(&received).to_string();
            if let Some(end) = text.find("\r\n\r\n") {
                let length = text[..end]
                    .lines()
                    .find_map(|l| l.to_ascii_lowercase().strip_prefix("content-length:").map(|v| v.trim().to_string()))
                    .and_then(|v| v.parse::<usize>().ok());
                if length.is_some_and(|length| received.len() >= end + 4 + length) {
                    break;
                }
            }
        }
    };
    tokio::time::timeout(within, read).await.expect("the server answers without waiting for the rest of the body");
    let text = String::from_utf8(received).unwrap();
    let status: u16 = text.split_whitespace().nth(1).unwrap().parse().unwrap();
    let (headers, body) = text.split_once("\r\n\r\n").unwrap();
    assert!(headers.to_ascii_lowercase().contains("content-type: application/problem+json"), "{headers}");
    (status, serde_json::from_str(body).unwrap_or_else(|e| panic!("{e}: {body}")))
}

#[tokio::test]
async fn a_declared_length_over_the_limit_is_413_before_the_body_is_read() {
    let server = start(test_config(), sine_work(256, None)).await;
    let head = "POST /v1/simulations HTTP/1.1\r\nHost: spall\r\nContent-Type: application/json\r\n\
                Content-Length: 999999999\r\n\r\n";
    let (status, problem) = raw_exchange(&server, head, b"{}", Duration::from_secs(5)).await;
    assert_eq!(status, 413, "{problem}");
    assert_eq!(problem["type"], "https://spall.dev/problems/payload-too-large");
    assert_eq!(problem["limit_name"], "server.body_limit_bytes");
    assert_eq!(problem["limit"], 33554432.0);
    assert_eq!(problem["instance"], "/v1/simulations");
    // The analysis upload, which reads any media type, is guarded the same way.
    let head = "POST /v1/analyses HTTP/1.1\r\nHost: spall\r\nContent-Type: text/csv\r\n\
                Content-Length: 40000000\r\n\r\n";
    let (status, problem) = raw_exchange(&server, head, b"1\n", Duration::from_secs(5)).await;
    assert_eq!((status, problem["limit_name"].as_str()), (413, Some("server.body_limit_bytes")), "{problem}");
    server.shutdown().await;
}

#[tokio::test]
async fn a_stalled_body_gets_408_after_the_read_timeout() {
    let mut config = test_config();
    config.server.body_read_timeout_s = 0.3;
    let server = start(config, sine_work(256, None)).await;
    let head = "POST /v1/simulations HTTP/1.1\r\nHost: spall\r\nContent-Type: application/json\r\n\
                Content-Length: 100\r\n\r\n";
    let (status, problem) = raw_exchange(&server, head, b"{\"", Duration::from_secs(5)).await;
    assert_eq!(status, 408, "{problem}");
    assert_eq!(problem["type"], "https://spall.dev/problems/body-timeout");
    assert_eq!(problem["limit_name"], "server.body_read_timeout_s");
    assert_eq!(problem["limit"], 0.3);
    // A body that arrives whole is read as usual.
    let body = b"{\"output\": {\"duration_s\": 0.01}}";
    let head = format!(
        "POST /v1/simulations HTTP/1.1\r\nHost: spall\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n",
        body.len()
    );
    let mut stream = TcpStream::connect(server.addr).await.unwrap();
    stream.write_all(head.as_bytes()).await.unwrap();
    stream.write_all(body).await.unwrap();
    let mut buffer = [0u8; 64];
    let n = tokio::time::timeout(Duration::from_secs(5), stream.read(&mut buffer)).await.unwrap().unwrap();
    assert!(String::from_utf8_lossy(&buffer[..n]).starts_with("HTTP/1.1 202"), "{:?}", &buffer[..n]);
    server.shutdown().await;
}
