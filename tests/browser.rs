//! The web page in a real headless browser: Debian's chromium, driven over the
//! WebDriver protocol (W3C, through chromedriver) with the tests' HTTP client. Against
//! a real `spmhd serve` whose store holds a token, the page is given the token, submits
//! a small 2D Sod job from its form, shows the job reach `succeeded` in its list, opens
//! the job's page and loads a picture of a snapshot (an image with a natural width).
//!
//! Skipped with a note where chromium or chromedriver is missing, except under `CI`,
//! which must have them (`.ci/run` installs them).

mod common;

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::{json, Value};

const CHROMIUM: &str = "/usr/bin/chromium";
const CHROMEDRIVER: &str = "/usr/bin/chromedriver";
/// How long any one step (the driver starting, the job running, an image loading) may
/// take before the test fails.
const STEP_TIMEOUT: Duration = Duration::from_secs(40);

/// Whether the browser and its driver are here; under CI they must be.
fn browser_available() -> bool {
    let found = Path::new(CHROMIUM).exists() && Path::new(CHROMEDRIVER).exists();
    if !found {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI must have {CHROMIUM} and {CHROMEDRIVER} (apt-get install chromium chromium-driver)"
        );
        eprintln!("note: skipping the browser test: no {CHROMIUM} or {CHROMEDRIVER}");
    }
    found
}

/// chromedriver on a free loopback port; killed when dropped.
struct Driver {
    child: Child,
    base: String,
}

impl Drop for Driver {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn free_port() -> u16 {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    listener.local_addr().expect("addr").port()
}

/// A WebDriver session of headless chromium.
struct Session {
    http: reqwest::Client,
    url: String,
}

impl Session {
    async fn start(driver: &Driver, profile: &Path) -> Session {
        let http = common::client();
        let deadline = Instant::now() + STEP_TIMEOUT;
        loop {
            let ready = match http.get(format!("{}/status", driver.base)).send().await {
                Ok(r) => r.json::<Value>().await.ok(),
                Err(_) => None,
            };
            if ready.is_some_and(|v| v["value"]["ready"] == true) {
                break;
            }
            assert!(Instant::now() < deadline, "chromedriver did not start");
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        let capabilities = json!({"capabilities": {"alwaysMatch": {
            "browserName": "chrome",
            "goog:chromeOptions": {
                "binary": CHROMIUM,
                "args": ["--headless=new", "--no-sandbox", "--disable-gpu",
                         "--disable-dev-shm-usage",
                         format!("--user-data-dir={}", profile.display())],
            },
        }}});
        let r: Value = http
            .post(format!("{}/session", driver.base))
            .json(&capabilities)
            .send()
            .await
            .expect("new session")
            .json()
            .await
            .expect("JSON");
        let id = r["value"]["sessionId"]
            .as_str()
            .unwrap_or_else(|| panic!("no session: {r}"));
        Session {
            url: format!("{}/session/{id}", driver.base),
            http,
        }
    }

    async fn command(&self, path: &str, body: Value) -> Value {
        let r: Value = self
            .http
            .post(format!("{}{path}", self.url))
            .json(&body)
            .send()
            .await
            .expect("WebDriver command")
            .json()
            .await
            .expect("JSON");
        assert!(r["value"].get("error").is_none(), "{path}: {r}");
        r["value"].clone()
    }

    async fn open(&self, url: &str) {
        self.command("/url", json!({ "url": url })).await;
    }

    /// Runs `script` (a function body) in the page and returns its value.
    async fn run(&self, script: &str) -> Value {
        self.command("/execute/sync", json!({"script": script, "args": []}))
            .await
    }

    /// Clicks the first element matching `css`, as a user would.
    async fn click(&self, css: &str) {
        let found = self
            .command("/element", json!({"using": "css selector", "value": css}))
            .await;
        let element = found
            .as_object()
            .and_then(|o| o.values().next())
            .and_then(Value::as_str)
            .unwrap_or_else(|| panic!("no element {css}: {found}"))
            .to_string();
        self.command(&format!("/element/{element}/click"), json!({}))
            .await;
    }

    /// Polls `script` until it returns true.
    async fn wait_until(&self, what: &str, script: &str) {
        let deadline = Instant::now() + STEP_TIMEOUT;
        loop {
            if self.run(script).await == Value::Bool(true) {
                return;
            }
            let page = self
                .run("return document.getElementById('error').textContent")
                .await;
            assert!(
                Instant::now() < deadline,
                "timed out: {what} (page error: {page})"
            );
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
    }

    async fn close(&self) {
        let _ = self.http.delete(&self.url).send().await;
    }
}

#[tokio::test]
async fn the_page_submits_a_job_follows_it_and_shows_a_picture() {
    if !browser_available() {
        return;
    }
    let started = Instant::now();
    let dir = tempfile::tempdir().expect("tempdir");
    let data = dir.path().join("data");
    std::fs::create_dir_all(&data).expect("mkdir");
    let out = Command::new(env!("CARGO_BIN_EXE_spmhd"))
        .args(["token", "create", "--name", "alice", "--data"])
        .arg(&data)
        .output()
        .expect("token create");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let token = String::from_utf8_lossy(&out.stdout).trim().to_string();
    let server = common::Server::start(&data, &[]);

    let port = free_port();
    let driver = Driver {
        child: Command::new(CHROMEDRIVER)
            .arg(format!("--port={port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("spawn chromedriver"),
        base: format!("http://127.0.0.1:{port}"),
    };
    let session = Session::start(&driver, &dir.path().join("profile")).await;
    session.open(&server.url("/")).await;

    // Without the token the page says what the server answered; with it, the form fills.
    session
        .wait_until(
            "the 401 shown",
            "return document.getElementById('error').textContent.includes('401')",
        )
        .await;
    session
        .run(&format!(
            "document.getElementById('token').value = {}; return true",
            json!(token)
        ))
        .await;
    session.click("#save-token").await;
    session
        .wait_until(
            "the catalogue in the form",
            "return [...document.querySelectorAll('#scene option')].some(o => o.value === 'sod')",
        )
        .await;
    let filled = session
        .run(
            "const set = (id, v) => { const e = document.getElementById(id); e.value = v; \
               e.dispatchEvent(new Event('change')); };
             set('scene', 'sod'); set('dim', '2');
             const t_end = document.getElementById('t_end').value;
             set('resolution', '8'); set('t_end', '0.05'); set('snapshot_interval', '0.025');
             return t_end",
        )
        .await;
    assert_eq!(
        filled, "0.2",
        "the form holds the catalogue's default t_end"
    );
    session.click("#submit-button").await;
    session
        .wait_until(
            "the job listed as succeeded",
            "const rows = document.querySelectorAll('#jobs tr'); \
             return rows.length === 1 && rows[0].dataset.status === 'succeeded'",
        )
        .await;

    session.click("#jobs tr a.job-link").await;
    session
        .wait_until(
            "a picture of a snapshot",
            "const imgs = [...document.querySelectorAll('#snapshots img.render')]; \
             return imgs.length === 3 && imgs.every(i => i.complete && i.naturalWidth > 0)",
        )
        .await;
    let status = session
        .run("return document.getElementById('job-status').textContent")
        .await;
    assert_eq!(status, "succeeded");
    session.close().await;
    eprintln!("browser test: {:.1} s", started.elapsed().as_secs_f64());
}
