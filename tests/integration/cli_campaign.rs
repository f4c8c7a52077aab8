//! `spall campaign`, run as a user runs it: a sweep and a life written to a folder, the dataset the
//! very bytes the service streams for the same request, a run killed with SIGKILL resumed on the
//! same folder to the same bytes, and refusals of a bad request or a folder holding another campaign.

use crate::common::*;
use serde_json::{Value, json};
use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::Duration;

fn campaign_command(request: &Value, out: &Path, extra: &[&str]) -> Command {
    let dir = out.parent().unwrap().to_path_buf();
    let file = dir.join(format!("{}.json", out.file_name().unwrap().to_string_lossy()));
    std::fs::write(&file, serde_json::to_vec(request).unwrap()).unwrap();
    let mut command = Command::new(env!("CARGO_BIN_EXE_spall"));
    command.arg("campaign").arg("--request").arg(&file).arg("--out").arg(out).args(extra);
    command
}

fn run_campaign(request: &Value, out: &Path, extra: &[&str]) -> Output {
    campaign_command(request, out, extra).output().expect("the spall binary runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The campaign's dataset as the service streams it, for the same request.
async fn served_dataset(request: &Value) -> Vec<u8> {
    let server = start_real(test_config()).await;
    let r = server.client.post(server.url("/v1/campaigns")).json(request).send().await.unwrap();
    assert_eq!(r.status(), 202);
    let id = r.json::<Value>().await.unwrap()["id"].as_str().unwrap().to_string();
    // The stream waits for every record, so it ends when the campaign does.
    let r = server.client.get(server.url(&format!("/v1/campaigns/{id}/dataset"))).send().await.unwrap();
    assert_eq!(r.status(), 200);
    let bytes = r.bytes().await.unwrap().to_vec();
    server.shutdown().await;
    bytes
}

/// Asserts two `.npz` files are the same bytes, naming the arrays that differ when they are not.
fn assert_same_npz(a: &[u8], b: &[u8], what: &str) {
    if a == b {
        return;
    }
    let (x, y) = (npz::read(a), npz::read(b));
    let names: Vec<&str> = x.iter().map(|a| a.name.as_str()).collect();
    let differ: Vec<String> = x
        .iter()
        .zip(&y)
        .filter(|(p, q)| p.name != q.name || p.shape != q.shape || p.data != q.data)
        .map(|(p, q)| format!("{} {:?} vs {} {:?}", p.name, p.shape, q.name, q.shape))
        .collect();
    panic!("{what}: {} vs {} bytes; arrays {names:?}; differing: {differ:?}", a.len(), b.len());
}

/// CSV text as a header and rows of cells (no quoted commas in these tables).
fn csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(str::to_owned).collect();
    (header, lines.map(|l| l.split(',').map(str::to_owned).collect()).collect())
}

fn sweep() -> Value {
    six_record_sweep(7)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_sweep_writes_the_manifest_and_the_dataset_the_service_streams() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sweep");
    let o = run_campaign(&sweep(), &out, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("6 records (6 succeeded, 0 failed, 0 cancelled)"), "{}", stderr(&o));
    let (header, rows) = csv(&out.join("manifest.csv"));
    assert_eq!(rows.len(), 6);
    let col = |name: &str| header.iter().position(|h| h == name).unwrap_or_else(|| panic!("no {name} in {header:?}"));
    assert!(rows.iter().all(|r| r[col("status")] == "succeeded"));
    assert_eq!(rows[5][col("/operating/shaft_speed_rpm")], "2400.0");
    assert!(!out.join("trend.csv").exists(), "a sweep has no trend");

    let written = std::fs::read(out.join("dataset.npz")).unwrap();
    let arrays = npz::read(&written);
    let accel = arrays.iter().find(|a| a.name == "accel_y").unwrap();
    assert_eq!(accel.shape, [6, 1280]);
    let seeds = arrays.iter().find(|a| a.name == "seed").unwrap().u64();
    for (seed, row) in seeds.iter().zip(&rows) {
        assert_eq!(seed.to_string(), row[col("seed")]);
    }
    // Same request, same seed: the service streams the very same bytes.
    assert_same_npz(&served_dataset(&sweep()).await, &written, "the service's dataset against the CLI's");

    // Run again on the folder: nothing to simulate, the same files.
    let o = run_campaign(&sweep(), &out, &[]);
    assert!(o.status.success() && stderr(&o).contains("resuming 6 records"), "{}", stderr(&o));
    assert!(std::fs::read(out.join("dataset.npz")).unwrap() == written);
    // Another request on the same folder is refused.
    let mut other = sweep();
    other["seed"] = json!(8);
    let o = run_campaign(&other, &out, &[]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("of another request"), "{}", stderr(&o));
}

#[test]
fn a_bad_request_is_refused_with_its_pointer_and_exit_code_2() {
    let dir = tempfile::tempdir().unwrap();
    let mut bad = sweep();
    bad["axes"][1]["pointer"] = json!("/operating/no_such_field");
    let o = run_campaign(&bad, &dir.path().join("bad"), &[]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    // Every record is refused, named by its axis values and the field the pointer made.
    assert!(
        stderr(&o).contains("error: /axes: record 5 (/fault/size/size_mm = 0.3, /operating/no_such_field = 2400.0)"),
        "{}",
        stderr(&o)
    );
    assert!(stderr(&o).contains("unknown field `no_such_field`"), "{}", stderr(&o));
    let mut child = Command::new(env!("CARGO_BIN_EXE_spall"))
        .args(["campaign", "--request", "-", "--out"])
        .arg(dir.path().join("stdin"))
        .stdin(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child.stdin.take().unwrap().write_all(b"{\"kind\": \"sweep\", \"base\": {}, \"axes\": [], \"typo\": 1}").unwrap();
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("typo"), "{}", stderr(&o));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_run_killed_mid_way_resumes_on_its_folder_to_the_same_dataset() {
    let request = json!({
        "kind": "sweep",
        "base": {"preset": "zheng2024-outer-2100", "output": {"duration_s": 0.2, "settle_s": 0.02, "channels": ["accel_y"]}},
        "axes": [{"pointer": "/operating/shaft_speed_rpm", "range": {"from": 1500, "to": 2400, "count": 6}}],
        "design": {"kind": "grid"},
        "seed": 3
    });
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("killed");
    let mut child = campaign_command(&request, &out, &["--workers", "1"]).stderr(Stdio::piped()).spawn().unwrap();
    // Kill it once a record has finished and before the last has.
    let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
    let mut done = 0;
    for line in lines.by_ref() {
        let line = line.unwrap();
        if let Some(rest) = line.strip_prefix("spall campaign: ")
            && let Some((n, _)) = rest.split_once(" / 6 records done")
        {
            done = n.parse().unwrap();
            if done >= 1 {
                break;
            }
        }
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!((1..6).contains(&done), "killed after {done} records");
    assert!(!out.join("dataset.npz").exists(), "nothing is written before the campaign ends");

    let o = run_campaign(&request, &out, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("resuming 6 records"), "{}", stderr(&o));
    let (header, rows) = csv(&out.join("manifest.csv"));
    let status = header.iter().position(|h| h == "status").unwrap();
    assert!(rows.iter().all(|r| r[status] == "succeeded"), "{rows:?}");
    let resumed = std::fs::read(out.join("dataset.npz")).unwrap();
    assert_same_npz(&served_dataset(&request).await, &resumed, "an uninterrupted dataset against the resumed one");
    tokio::time::sleep(Duration::from_millis(1)).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_life_writes_its_trend_beside_the_manifest() {
    let request = json!({"kind": "life",
        "base": {"preset": "zheng2024-outer-2100",
                 "output": {"settle_s": 0.02, "channels": ["accel_y"], "noise_rms_m_s2": 2.0}},
        "life": {"snapshot_s": 0.05, "interval_s": 900, "stage_hours": [0.5, 0.5, 0.5], "max_duration_h": 4},
        "seed": 1});
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("life");
    let o = run_campaign(&request, &out, &["--quiet"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (manifest_header, manifest) = csv(&out.join("manifest.csv"));
    let (header, rows) = csv(&out.join("trend.csv"));
    assert_eq!(rows.len(), manifest.len());
    assert_eq!(header[..6], ["index", "time_h", "fault_size_mm", "rul_h", "status", "id"]);
    for (row, record) in rows.iter().zip(&manifest) {
        for (name, cell) in header.iter().zip(row) {
            let at = manifest_header.iter().position(|h| h == name).unwrap();
            assert_eq!(cell, &record[at], "{name}");
        }
    }
    let report: Value = serde_json::from_slice(&std::fs::read(out.join("trend.json")).unwrap()).unwrap();
    assert_eq!(report["snapshots"].as_array().unwrap().len(), rows.len());
    let verdict = header.iter().position(|h| h == "accel_y.verdict").unwrap();
    let first = rows.iter().position(|r| r[verdict] == "outer_race");
    assert_eq!(report["detections"][0]["first"]["index"].as_u64(), first.map(|k| k as u64), "{report}");
    let note = stderr(&o);
    assert!(note.contains("failure at"), "{note}");
}
