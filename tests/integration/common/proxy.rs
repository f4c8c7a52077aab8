//! A TCP proxy between the service and its database that fails on command, as a network or a
//! database does: pass; refuse (every connection, open or new, reset, as a database that went down);
//! reset the open connections once (a blip); black-hole (nothing forwarded either way, no reset:
//! packets dropped, connections wait; when the hole closes what was held flows on).
#![allow(dead_code)]

use std::net::SocketAddr;
use std::sync::Arc;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::watch;

/// What the proxy does to connections now.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Forward both ways.
    Pass,
    /// Reset every connection, open or new.
    Refuse,
    /// Forward nothing and reset nothing.
    BlackHole,
}

#[derive(Debug, Clone, Copy)]
struct State {
    mode: Mode,
    /// Bumped to reset the connections opened before.
    resets: u64,
}

/// The proxy, listening on `addr` until dropped.
pub struct Proxy {
    /// Where clients connect.
    pub addr: SocketAddr,
    state: Arc<watch::Sender<State>>,
    task: tokio::task::JoinHandle<()>,
}

impl Drop for Proxy {
    fn drop(&mut self) {
        self.task.abort();
        // Ends the connections' tasks, which wait on the state.
        self.state.send_modify(|s| {
            s.mode = Mode::Refuse;
            s.resets += 1;
        });
    }
}

impl Proxy {
    /// A proxy to `upstream` on an ephemeral port of 127.0.0.1, passing.
    pub async fn start(upstream: SocketAddr) -> Proxy {
        let listener = TcpListener::bind("127.0.0.1:0").await.expect("the proxy binds");
        let addr = listener.local_addr().unwrap();
        let state = Arc::new(watch::channel(State { mode: Mode::Pass, resets: 0 }).0);
        let shared = Arc::clone(&state);
        let task = tokio::spawn(async move {
            while let Ok((client, _)) = listener.accept().await {
                tokio::spawn(connection(client, upstream, shared.subscribe()));
            }
        });
        Proxy { addr, state, task }
    }

    /// Switches to `mode`.
    pub fn set(&self, mode: Mode) {
        self.state.send_modify(|s| {
            s.mode = mode;
            if mode == Mode::Refuse {
                s.resets += 1;
            }
        });
    }

    /// Resets the open connections once; new ones pass (or not) as the mode says.
    pub fn reset_all(&self) {
        self.state.send_modify(|s| s.resets += 1);
    }
}

fn reset(stream: &TcpStream) {
    let _ = stream.set_zero_linger();
}

async fn connection(client: TcpStream, upstream: SocketAddr, mut state: watch::Receiver<State>) {
    let born = state.borrow().resets;
    // A new connection waits while the hole is open, as a SYN that is dropped would.
    loop {
        let now = *state.borrow_and_update();
        match now.mode {
            Mode::Pass => break,
            Mode::Refuse => return reset(&client),
            Mode::BlackHole => {
                if state.changed().await.is_err() {
                    return;
                }
            }
        }
    }
    let Ok(upstream) = TcpStream::connect(upstream).await else { return reset(&client) };
    let _ = client.set_nodelay(true);
    let _ = upstream.set_nodelay(true);
    let (mut client, mut upstream) = (client, upstream);
    let (mut up, mut down) = (vec![0u8; 64 * 1024], vec![0u8; 64 * 1024]);
    loop {
        let now = *state.borrow_and_update();
        if now.resets != born || now.mode == Mode::Refuse {
            reset(&client);
            reset(&upstream);
            return;
        }
        if now.mode == Mode::BlackHole {
            // Read nothing: what either side sends waits in the kernel's buffers.
            if state.changed().await.is_err() {
                return;
            }
            continue;
        }
        tokio::select! {
            read = client.read(&mut up) => match read {
                Ok(0) | Err(_) => return,
                Ok(n) => if upstream.write_all(&up[..n]).await.is_err() { return },
            },
            read = upstream.read(&mut down) => match read {
                Ok(0) | Err(_) => return,
                Ok(n) => if client.write_all(&down[..n]).await.is_err() { return },
            },
            changed = state.changed() => if changed.is_err() { return },
        }
    }
}

/// `url` (a `postgres://` URL) with its host and port replaced by `addr`, and the host:port it named.
pub fn through(url: &str, addr: SocketAddr) -> (String, SocketAddr) {
    let scheme_end = url.find("://").map_or(0, |i| i + 3);
    let rest = &url[scheme_end..];
    let host_start = rest.find('@').map_or(0, |i| i + 1);
    let host_end = rest[host_start..].find(['/', '?']).map_or(rest.len(), |i| host_start + i);
    let host = &rest[host_start..host_end];
    let host = if host.contains(':') { host.to_string() } else { format!("{host}:5432") };
    let host = host.replace("localhost", "127.0.0.1");
    let upstream: SocketAddr = host.parse().expect("the test database's URL names an IP host (e.g. 127.0.0.1:5432)");
    let proxied = format!("{}{}{}{}", &url[..scheme_end], &rest[..host_start], addr, &rest[host_end..]);
    (proxied, upstream)
}

#[test]
fn a_url_is_rewritten_to_the_proxy() {
    let addr: SocketAddr = "127.0.0.1:4000".parse().unwrap();
    let (url, upstream) = through("postgres://postgres@127.0.0.1:5432/test?options=x", addr);
    assert_eq!(url, "postgres://postgres@127.0.0.1:4000/test?options=x");
    assert_eq!(upstream, "127.0.0.1:5432".parse().unwrap());
    let (url, upstream) = through("postgres://localhost/test", addr);
    assert_eq!((url.as_str(), upstream.port()), ("postgres://127.0.0.1:4000/test", 5432));
}
