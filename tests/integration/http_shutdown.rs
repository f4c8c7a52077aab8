//! The real binary: `spall serve --bind 127.0.0.1:0` logs the address it bound, serves, and on SIGTERM
//! stops accepting, drains and exits 0.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[test]
fn serve_binds_a_free_port_logs_it_and_exits_cleanly_on_sigterm() {
    // The default store: an SQLite file, created on first run (here in a fresh folder, not the repo's).
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("data").join("spall.db");
    let mut child = Command::new(env!("CARGO_BIN_EXE_spall"))
        .args(["serve", "--bind", "127.0.0.1:0"])
        .env("SPALL_STORE__PATH", &db)
        .env("SPALL_LOG__FORMAT", "json")
        .env("SPALL_SERVER__SHUTDOWN_GRACE_S", "2")
        .env_remove("RUST_LOG")
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .expect("spall starts");
    let stderr = child.stderr.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel::<String>();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut addr = None;
    while addr.is_none() && Instant::now() < deadline {
        let Ok(line) = rx.recv_timeout(Duration::from_secs(1)) else { continue };
        let v: serde_json::Value = serde_json::from_str(&line).expect("JSON logs when log.format = json");
        addr = v["addr"].as_str().map(str::to_owned);
    }
    let addr = addr.expect("the bound address is logged");
    assert!(!addr.ends_with(":0"), "{addr}");

    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    runtime.block_on(async {
        let client = reqwest::Client::new();
        let health = client.get(format!("http://{addr}/healthz")).send().await.unwrap();
        assert_eq!(health.status(), 200);
        let ready = client.get(format!("http://{addr}/readyz")).send().await.unwrap();
        assert_eq!(ready.status(), 200);
    });

    let status = Command::new("kill").args(["-TERM", &child.id().to_string()]).status().unwrap();
    assert!(status.success());
    let started = Instant::now();
    let exit = loop {
        if let Some(exit) = child.try_wait().unwrap() {
            break exit;
        }
        assert!(started.elapsed() < Duration::from_secs(30), "did not exit after SIGTERM");
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(exit.success(), "exit status {exit:?}");
    let rest: Vec<String> = rx.try_iter().collect();
    assert!(rest.iter().any(|l| l.contains("shutdown complete")), "{rest:?}");
    assert!(db.is_file(), "the SQLite store was created with its folder");
}
