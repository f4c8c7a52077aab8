//! A test that cannot run here says so where it is seen, and where CI counts it.
//!
//! The line is written straight to stderr (the harness captures only `print!`/`eprint!`, so a
//! plain `cargo test` shows it among the results), and appended to the file `SPALL_SKIP_LOG`
//! names, if any: `.ci/run` sets it, prints the skips after the run and fails on any.

use std::io::Write;

/// Reports that `test` did not run, and why.
pub fn skipped(test: &str, why: &str) {
    let line = format!("\n*** SKIPPED {test}: {why} ***\n");
    let _ = std::io::stderr().write_all(line.as_bytes());
    if let Some(path) = std::env::var_os("SPALL_SKIP_LOG") {
        let log = std::fs::OpenOptions::new().create(true).append(true).open(&path);
        let _ = log.and_then(|mut f| f.write_all(line.trim_start().as_bytes()));
    }
}
