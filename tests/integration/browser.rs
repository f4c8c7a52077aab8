//! The page at `/` in a real browser (Debian's Chromium, headless, driven through chromedriver):
//! it submits the `zheng2024-outer-2100` preset and shows the verdict `outer_race` with the
//! waveform drawn live and the envelope spectrum; it turns a CWRU .mat upload into its verdict;
//! it puts a refusal next to the field it names; it asks for a key when the server wants one.
//! Screenshots go to target/browser/. Without chromedriver the tests say so and skip;
//! SPALL_REQUIRE_BROWSER=1 (set by .ci/run) makes that a failure.

use crate::common::*;
use fantoccini::{Client, ClientBuilder, Locator};
use serde_json::json;
use std::net::TcpListener;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const CHROMIUM: &str = "/usr/bin/chromium";

/// chromedriver, running on a free port for one test; killed when dropped.
struct Driver {
    child: Child,
    port: u16,
}

impl Drop for Driver {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn find_program(name: &str) -> Option<PathBuf> {
    std::env::var_os("PATH")
        .into_iter()
        .flat_map(|paths| std::env::split_paths(&paths).collect::<Vec<_>>())
        .chain([PathBuf::from("/usr/bin")])
        .map(|dir| dir.join(name))
        .find(|p| p.is_file())
}

/// chromedriver and chromium, or `None` (the test skips) unless SPALL_REQUIRE_BROWSER=1.
///
/// The port is picked by binding port 0 and letting it go, so in the gap another test's server
/// (or another chromedriver) may take it: chromedriver then exits ("port not available") while
/// the port still answers. So a driver counts as started only when *this* child is alive and
/// `/status` on its port says it is a ChromeDriver ready for sessions; otherwise try a new port.
/// One driver starts at a time, so two starting drivers never race each other for a port.
fn driver() -> Option<Driver> {
    static STARTING: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let required = std::env::var("SPALL_REQUIRE_BROWSER").is_ok_and(|v| v == "1");
    let (Some(chromedriver), true) = (find_program("chromedriver"), std::path::Path::new(CHROMIUM).is_file()) else {
        assert!(!required, "SPALL_REQUIRE_BROWSER=1 but chromedriver or {CHROMIUM} is missing");
        crate::common::skip::skipped(
            "a browser test",
            "no chromedriver/chromium (apt-get install -y chromium chromium-driver)",
        );
        return None;
    };
    let _one_at_a_time = STARTING.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
    let mut tried = Vec::new();
    for _ in 0..5 {
        let port = TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
        let child = Command::new(&chromedriver)
            .arg(format!("--port={port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("chromedriver starts");
        let mut driver = Driver { child, port };
        match driver.wait_ready(Duration::from_secs(20)) {
            Ok(()) => return Some(driver),
            Err(why) => tried.push(format!("port {port}: {why}")),
        }
    }
    panic!("chromedriver never became ready: {}", tried.join("; "));
}

impl Driver {
    /// Until this child answers `/status` as ready, or exits, or `within` passes.
    fn wait_ready(&mut self, within: Duration) -> Result<(), String> {
        let deadline = Instant::now() + within;
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                return Err(format!("chromedriver exited ({status})"));
            }
            if let Some(answer) = http_get_status(self.port)
                && answer.contains("\"ready\":true")
            {
                // Ours, not a neighbour on a port it lost: still running after it answered.
                std::thread::sleep(Duration::from_millis(100));
                return match self.child.try_wait().unwrap() {
                    None => Ok(()),
                    Some(status) => Err(format!("chromedriver exited ({status}) while the port answered")),
                };
            }
            if Instant::now() > deadline {
                return Err(format!("no ready /status within {within:?}"));
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

/// What answers `GET /status` on a local port (status line, headers, body so far), if anything
/// there speaks. chromedriver keeps the connection open after its answer, so this reads until the
/// answer says ready, the peer closes, or a short timeout.
fn http_get_status(port: u16) -> Option<String> {
    use std::io::{Read, Write};
    let mut stream = std::net::TcpStream::connect(("127.0.0.1", port)).ok()?;
    stream.set_read_timeout(Some(Duration::from_millis(500))).ok()?;
    stream.write_all(b"GET /status HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n").ok()?;
    let mut response = Vec::new();
    let mut buffer = [0u8; 4096];
    loop {
        match stream.read(&mut buffer) {
            Ok(0) | Err(_) => break,
            Ok(n) => response.extend_from_slice(&buffer[..n]),
        }
        if String::from_utf8_lossy(&response).contains("\"ready\":true") {
            break;
        }
    }
    (!response.is_empty()).then(|| String::from_utf8_lossy(&response).into_owned())
}

async fn browser(driver: &Driver) -> Client {
    let profile = tempfile::tempdir().unwrap().keep();
    let mut capabilities = serde_json::Map::new();
    capabilities.insert(
        "goog:chromeOptions".into(),
        json!({"binary": CHROMIUM, "args": ["--headless", "--no-sandbox", "--disable-gpu",
            "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run",
            "--disable-dev-shm-usage", "--window-size=1280,2000", format!("--user-data-dir={}", profile.display())]}),
    );
    ClientBuilder::new(hyper_util::client::legacy::connect::HttpConnector::new())
        .capabilities(capabilities)
        .connect(&format!("http://127.0.0.1:{}", driver.port))
        .await
        .expect("a browser session")
}

/// The text of `css` once `done` accepts it (bounded: the solver runs in between).
async fn wait_text(c: &Client, css: &str, within: Duration, done: impl Fn(&str) -> bool) -> String {
    let deadline = Instant::now() + within;
    loop {
        let text = match c.find(Locator::Css(css)).await {
            Ok(e) => e.text().await.unwrap_or_default(),
            Err(_) => String::new(),
        };
        if done(&text) {
            return text;
        }
        if Instant::now() > deadline {
            let said = c
                .execute(
                    "return ['job-status', 'job-problem', 'simulate-problem', 'analyse-problem', 'waveform-caption']
                        .map(id => id + ': ' + (document.getElementById(id) || {}).textContent).join(' | ');",
                    vec![],
                )
                .await
                .unwrap_or_default();
            panic!("{css} never became ready (last {text:?}); the page says {said}");
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

async fn screenshot(c: &Client, name: &str) -> PathBuf {
    c.execute("window.scrollTo(0, 0);", vec![]).await.unwrap();
    let folder = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/browser");
    std::fs::create_dir_all(&folder).unwrap();
    let path = folder.join(name);
    std::fs::write(&path, c.screenshot().await.unwrap()).unwrap();
    eprintln!("screenshot: {}", path.display());
    path
}

async fn open_page(c: &Client, server: &TestServer) {
    c.goto(&server.url("/")).await.unwrap();
    c.wait().at_most(Duration::from_secs(20)).for_element(Locator::Css("body[data-ready='1']")).await.unwrap();
}

async fn set_value(c: &Client, css: &str, value: &str) {
    let input = c.find(Locator::Css(css)).await.unwrap();
    input.clear().await.unwrap();
    input.send_keys(value).await.unwrap();
}

#[tokio::test]
async fn the_page_simulates_the_paper_preset_and_shows_outer_race() {
    let Some(driver) = driver() else { return };
    let server = start_real(test_config()).await;
    let c = browser(&driver).await;
    open_page(&c, &server).await;
    assert_eq!(c.title().await.unwrap(), "spall: bearing fault signatures");

    c.find(Locator::Css("#preset")).await.unwrap().select_by_value("zheng2024-outer-2100").await.unwrap();
    // Choosing the preset fills the form from it.
    let speed = c.find(Locator::Css("#speed")).await.unwrap().prop("value").await.unwrap();
    assert_eq!(speed.as_deref(), Some("2100"));
    c.find(Locator::Css("#simulate")).await.unwrap().click().await.unwrap();

    let verdict = wait_text(&c, "#verdict", Duration::from_secs(240), |t| !t.is_empty()).await;
    assert_eq!(verdict, "outer_race");
    // The waveform was drawn from the streamed chunks: many non-white pixels, every sample seen.
    let drawn = c
        .execute(
            "const c = document.getElementById('waveform'); const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
             let n = 0; for (let i = 0; i < d.length; i += 4) { if (d[i] < 200 || d[i + 1] < 200) n++; }
             return [n, Number(c.dataset.samples || 0)];",
            vec![],
        )
        .await
        .unwrap();
    let (pixels, samples) = (drawn[0].as_u64().unwrap(), drawn[1].as_u64().unwrap());
    assert!(pixels > 800, "the waveform is drawn: {pixels} pixels");
    let id = c.find(Locator::Css("#job-id")).await.unwrap().text().await.unwrap();
    let (_, status) = get_json(&server, &format!("/v1/simulations/{id}")).await;
    assert_eq!(samples, status["plan"]["output_samples"].as_u64().unwrap(), "every sample reached the canvas");
    // The envelope spectrum picture loaded (an SVG from /plot, a few hundred px wide).
    let plot = c
        .execute("const i = document.getElementById('envelope-plot'); return i.complete ? i.naturalWidth : 0;", vec![])
        .await
        .unwrap();
    assert_eq!(plot.as_u64(), Some(800), "the envelope plot is shown");
    let indicators = c.find(Locator::Css("#indicators")).await.unwrap().text().await.unwrap();
    assert!(indicators.contains("kurtosis"), "{indicators}");
    // Recent jobs list it.
    c.find(Locator::Css("#refresh")).await.unwrap().click().await.unwrap();
    wait_text(&c, "#recent tbody", Duration::from_secs(10), |t| t.contains("succeeded")).await;
    screenshot(&c, "simulation.png").await;
    c.close().await.unwrap();
    server.shutdown().await;
}

#[tokio::test]
async fn the_page_turns_a_cwru_recording_into_its_verdict() {
    let Some(path) = crate::data::cwru_file("130_outer_race_007_at6.mat") else { return };
    let Some(driver) = driver() else { return };
    let server = start(test_config(), sine_work(256, None)).await;
    let c = browser(&driver).await;
    open_page(&c, &server).await;
    c.find(Locator::Css("#file"))
        .await
        .unwrap()
        .send_keys(&path.canonicalize().unwrap().display().to_string())
        .await
        .unwrap();
    c.find(Locator::Css("#a-bearing")).await.unwrap().select_by_value("6205-2RS JEM").await.unwrap();
    set_value(&c, "#a-speed", "1796").await;
    set_value(&c, "#a-rate", "12000").await;
    // First without the variable: the refusal stands next to that field, listing the choices.
    c.find(Locator::Css("#analyse")).await.unwrap().click().await.unwrap();
    let problem = wait_text(&c, ".problem[data-for='/variable']", Duration::from_secs(30), |t| !t.is_empty()).await;
    assert!(problem.contains("X130_DE_time"), "{problem}");
    set_value(&c, "#a-variable", "X130_DE_time").await;
    c.find(Locator::Css("#analyse")).await.unwrap().click().await.unwrap();
    let verdict = wait_text(&c, "#upload-verdict", Duration::from_secs(60), |t| !t.is_empty()).await;
    assert_eq!(verdict, "outer_race");
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let width = c
            .execute(
                "const i = document.getElementById('upload-plot'); return i.complete ? i.naturalWidth : 0;",
                vec![],
            )
            .await
            .unwrap();
        if width.as_u64() == Some(800) {
            break;
        }
        assert!(Instant::now() < deadline, "the recording's plot never loaded");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    screenshot(&c, "recording.png").await;
    c.close().await.unwrap();
    server.shutdown().await;
}

#[tokio::test]
async fn the_page_shows_refusals_by_field_and_asks_for_a_key() {
    let Some(driver) = driver() else { return };
    let server = start(test_config(), sine_work(256, None)).await;
    let c = browser(&driver).await;
    open_page(&c, &server).await;
    set_value(&c, "#speed", "-5").await;
    c.find(Locator::Css("#simulate")).await.unwrap().click().await.unwrap();
    let problem =
        wait_text(&c, ".problem[data-for='/operating/shaft_speed_rpm']", Duration::from_secs(20), |t| !t.is_empty())
            .await;
    assert!(!problem.is_empty());
    let invalid = c.find(Locator::Css("#speed")).await.unwrap().attr("aria-invalid").await.unwrap();
    assert_eq!(invalid.as_deref(), Some("true"));
    server.shutdown().await;

    // A server with keys: the page asks for one, and works once given an admin-made key.
    let mut config = test_config();
    config.auth.mode = spall::config::AuthMode::ApiKey;
    let server = start(config, sine_work(256, None)).await;
    let new = spall::auth::NewKey {
        tenant: "plant-a".into(),
        role: spall::store::Role::Read,
        name: "browser test".into(),
        quotas: Default::default(),
    };
    let key = spall::auth::issue_key(server.state.store().as_ref(), new).await.unwrap().0.reveal();
    c.goto(&server.url("/")).await.unwrap();
    wait_text(&c, "#key-panel", Duration::from_secs(20), |t| t.contains("API key")).await;
    set_value(&c, "#api-key", &key).await;
    c.find(Locator::Css("#key-form button")).await.unwrap().click().await.unwrap();
    wait_text(&c, "#bearing", Duration::from_secs(20), |t| t.contains("UER204")).await;
    let hidden = c.find(Locator::Css("#key-panel")).await.unwrap().attr("hidden").await.unwrap();
    assert!(hidden.is_some(), "the key panel closes once the key works");
    c.close().await.unwrap();
    server.shutdown().await;
}
