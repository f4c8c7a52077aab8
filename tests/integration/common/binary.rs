//! The real `spall` binary as a child process: started with environment overrides, its bound address read
//! from its JSON logs, stopped with SIGTERM or killed with SIGKILL.
#![allow(dead_code)]

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// A running `spall serve`.
pub struct Binary {
    child: Child,
    /// `host:port` it listens on.
    pub addr: String,
    /// Every log line so far.
    pub logs: Arc<Mutex<Vec<String>>>,
}

impl Binary {
    /// Starts `spall serve --bind 127.0.0.1:0` with `env` and waits (up to 60 s) for its address.
    pub fn start(env: &[(&str, String)]) -> Binary {
        let mut command = Command::new(env!("CARGO_BIN_EXE_spall"));
        command
            .args(["serve", "--bind", "127.0.0.1:0"])
            .env("SPALL_LOG__FORMAT", "json")
            .env_remove("RUST_LOG")
            .stderr(Stdio::piped())
            .stdout(Stdio::null());
        for (k, v) in env {
            command.env(k, v);
        }
        let mut child = command.spawn().expect("spall starts");
        let stderr = child.stderr.take().expect("stderr is piped");
        let logs = Arc::new(Mutex::new(Vec::new()));
        let (tx, rx) = std::sync::mpsc::channel::<String>();
        let sink = Arc::clone(&logs);
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                sink.lock().unwrap().push(line.clone());
                let _ = tx.send(line);
            }
        });
        let deadline = Instant::now() + Duration::from_secs(60);
        let mut addr = None;
        while addr.is_none() && Instant::now() < deadline {
            let Ok(line) = rx.recv_timeout(Duration::from_millis(200)) else {
                if let Ok(Some(exit)) = child.try_wait() {
                    panic!("spall exited at start ({exit:?}): {:?}", logs.lock().unwrap());
                }
                continue;
            };
            if let Ok(v) = serde_json::from_str::<serde_json::Value>(&line) {
                addr = v["addr"].as_str().map(str::to_owned);
            }
        }
        let addr = addr.unwrap_or_else(|| panic!("no address logged: {:?}", logs.lock().unwrap()));
        Binary { child, addr, logs }
    }

    /// `http://addr` + `path`.
    pub fn url(&self, path: &str) -> String {
        format!("http://{}{}", self.addr, path)
    }

    /// The process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// SIGKILL: no drain, no goodbye, as a crash or an OOM kill would.
    pub fn kill9(mut self) {
        let _ = Command::new("kill").args(["-KILL", &self.child.id().to_string()]).status();
        let _ = self.child.wait();
    }

    /// SIGTERM, then waits for the exit (up to 60 s); returns whether it exited 0.
    pub fn terminate(mut self) -> bool {
        let _ = Command::new("kill").args(["-TERM", &self.child.id().to_string()]).status();
        let started = Instant::now();
        loop {
            if let Ok(Some(exit)) = self.child.try_wait() {
                return exit.success();
            }
            if started.elapsed() > Duration::from_secs(60) {
                let _ = self.child.kill();
                return false;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Log lines containing `text`.
    pub fn log_lines_with(&self, text: &str) -> Vec<String> {
        self.logs.lock().unwrap().iter().filter(|l| l.contains(text)).cloned().collect()
    }
}

impl Drop for Binary {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}
