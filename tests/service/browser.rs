//! The dashboard in a real browser: headless Chromium, driven over
//! WebDriver (chromedriver, through fantoccini), against the real server on
//! loopback running a `lander-3dof` job. The jobs list shows the job; its
//! page follows it to `done` over the event stream; the 3-D hull has
//! rendered (WebGL through SwiftShader: the canvas's pixels are read back);
//! clicking a vertex shows its certificate's charts; a bad field of the
//! new-job form shows the server's reason beside it; the console stays
//! clean. Then a 10,000-point job's page must be interactive within 1 s.
//! Screenshots go to `target/browser-screenshots/` for whoever changes the
//! UI to look at.
//!
//! Needs Debian's `chromium` and `chromium-driver` (`.ci/run` installs
//! them and sets `IGNITION_REQUIRE_BROWSER=1`, so there the test cannot be
//! skipped); elsewhere, without chromedriver, it says so and passes.

use crate::support::*;
use fantoccini::wd::WebDriverCompatibleCommand;
use fantoccini::{Client, ClientBuilder, Locator};
use ignition_shared::protocol::{ClaimedTask, JobStatus};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// chromedriver's path: `CHROMEDRIVER`, else Debian's.
fn chromedriver() -> Option<PathBuf> {
    let path = std::env::var_os("CHROMEDRIVER")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/usr/bin/chromedriver"));
    path.exists().then_some(path)
}

/// chromedriver on a free loopback port, killed when dropped.
struct Driver {
    child: ChildProcess,
    url: String,
}

impl Driver {
    async fn start(path: &Path) -> Driver {
        let port = free_port();
        let child = Command::new(path)
            .arg(format!("--port={port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("chromedriver starts");
        let url = format!("http://127.0.0.1:{port}");
        let deadline = Instant::now() + Duration::from_secs(30);
        let http = reqwest::Client::new();
        while http.get(format!("{url}/status")).send().await.is_err() {
            assert!(Instant::now() < deadline, "chromedriver did not answer");
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        Driver {
            child: ChildProcess(child),
            url,
        }
    }
}

/// The browser's console, through chromedriver's log endpoint (not part
/// of W3C WebDriver, so fantoccini has no method for it).
#[derive(Debug)]
struct BrowserLog;

impl WebDriverCompatibleCommand for BrowserLog {
    fn endpoint(
        &self,
        base_url: &url::Url,
        session_id: Option<&str>,
    ) -> Result<url::Url, url::ParseError> {
        base_url.join(&format!(
            "session/{}/se/log",
            session_id.unwrap_or_default()
        ))
    }

    fn method_and_body(&self, _: &url::Url) -> (http::Method, Option<String>) {
        (
            http::Method::POST,
            Some(json!({"type": "browser"}).to_string()),
        )
    }
}

async fn browser(driver: &Driver) -> Client {
    let mut caps = serde_json::Map::new();
    caps.insert(
        "goog:chromeOptions".into(),
        json!({"args": [
            "--headless=new", "--no-sandbox", "--disable-dev-shm-usage",
            "--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
            "--window-size=1400,1000", "--disable-background-networking",
        ]}),
    );
    caps.insert("goog:loggingPrefs".into(), json!({"browser": "ALL"}));
    ClientBuilder::new(hyper_util::client::legacy::connect::HttpConnector::new())
        .capabilities(caps)
        .connect(&driver.url)
        .await
        .expect("a Chromium session")
}

/// The element `css` selects, once there is one (`what` names it in the
/// failure).
async fn element(
    c: &Client,
    css: &str,
    what: &str,
    timeout: Duration,
) -> fantoccini::elements::Element {
    c.wait()
        .at_most(timeout)
        .for_element(Locator::Css(css))
        .await
        .unwrap_or_else(|e| panic!("{what}: {e}"))
}

/// Waits until `script` (a JS expression) is truthy; its value.
async fn until(c: &Client, what: &str, script: &str, timeout: Duration) -> Value {
    let deadline = Instant::now() + timeout;
    loop {
        let v = c
            .execute(&format!("return ({script});"), vec![])
            .await
            .unwrap();
        let truthy =
            !matches!(&v, Value::Null | Value::Bool(false)) && v != json!("") && v != json!(0);
        if truthy {
            return v;
        }
        if Instant::now() > deadline {
            let shot = screenshot(c, &format!("timeout-{}", what.replace(' ', "-"))).await;
            panic!(
                "{what}: not within {timeout:?} (screenshot {})",
                shot.display()
            );
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

async fn screenshot(c: &Client, name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/browser-screenshots");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("{name}.png"));
    if let Ok(png) = c.screenshot().await {
        std::fs::write(&path, png).unwrap();
    }
    path
}

/// Console entries of level WARNING or SEVERE since the last call.
async fn console_problems(c: &Client) -> Vec<String> {
    let log = c.issue_cmd(BrowserLog).await.unwrap();
    log.as_array()
        .into_iter()
        .flatten()
        .filter(|e| matches!(e["level"].as_str(), Some("SEVERE" | "WARNING")))
        .map(|e| e["message"].as_str().unwrap_or_default().to_string())
        .collect()
}

/// Non-background pixels of the 3-D view, read back from its canvas.
const LIT_PIXELS: &str = r#"
    const src = document.querySelector('#hull3d canvas');
    if (!src || !src.width) return 0;
    const c = document.createElement('canvas');
    c.width = src.width; c.height = src.height;
    const g = c.getContext('2d');
    g.drawImage(src, 0, 0);
    const d = g.getImageData(0, 0, c.width, c.height).data;
    const bg = [d[0], d[1], d[2]];
    let lit = 0;
    for (let i = 0; i < d.length; i += 4) {
        if (Math.abs(d[i] - bg[0]) + Math.abs(d[i + 1] - bg[1]) + Math.abs(d[i + 2] - bg[2]) > 30) lit++;
    }
    return lit;
"#;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_dashboard_follows_a_job_in_a_real_browser() {
    let Some(driver_path) = chromedriver() else {
        assert!(
            std::env::var("IGNITION_REQUIRE_BROWSER").is_err(),
            "IGNITION_REQUIRE_BROWSER is set but chromedriver is missing (apt-get install chromium chromium-driver)"
        );
        eprintln!("skipped: no chromedriver (apt-get install chromium chromium-driver)");
        return;
    };
    let app = TestApp::spawn("browser", Launch::InProcess, |c| c.event_interval_ms = 200).await;
    let driver = Driver::start(&driver_path).await;
    let c = browser(&driver).await;
    let id = app.api.submit(settings(30)).await;

    // The jobs list shows it.
    c.goto(&format!("{}/#/jobs", app.url)).await.unwrap();
    element(
        &c,
        &format!("#jobs tr[data-job-id='{id}']"),
        "the job in the list",
        Duration::from_secs(20),
    )
    .await;
    screenshot(&c, "jobs").await;

    // Its page, live over the event stream while a worker runs it.
    c.goto(&format!("{}/#/jobs/{id}", app.url)).await.unwrap();
    until(
        &c,
        "event stream open",
        "document.querySelector('#live-mode')?.dataset.mode === 'stream'",
        Duration::from_secs(20),
    )
    .await;
    let worker = {
        let config = app.worker_config("browser-worker");
        tokio::spawn(async move {
            ignition_worker::run(
                ignition_worker::WorkerConfig {
                    claim_wait_ms: 500,
                    heartbeat_interval_ms: 500,
                    idle_exit_seconds: 2,
                    ..config
                },
                std::sync::Arc::new(ignition_worker::SolverExecutor::with_threads(1).unwrap()),
                std::future::pending::<()>(),
            )
            .await
        })
    };
    until(
        &c,
        "job done on the page",
        "document.querySelector('#job-status')?.textContent.trim() === 'done'",
        Duration::from_secs(240),
    )
    .await;
    worker.await.unwrap().unwrap();
    assert_eq!(app.api.job(&id).await.status, JobStatus::Done);
    until(
        &c,
        "hull drawn",
        "document.body.dataset.hullDrawn === 'true'",
        Duration::from_secs(20),
    )
    .await;
    let lit = until(
        &c,
        "hull pixels",
        &format!("(() => {{{LIT_PIXELS}}})()"),
        Duration::from_secs(10),
    )
    .await
    .as_u64()
    .unwrap();
    assert!(
        lit > 2000,
        "only {lit} pixels of the 3-D view differ from its background"
    );
    screenshot(&c, "job").await;

    // A vertex from the list: its certificate's charts.
    let row = c
        .find(Locator::Css("#vertices tr[data-pid]"))
        .await
        .expect("a vertex row");
    let pid = row.attr("data-pid").await.unwrap().unwrap();
    row.click().await.unwrap();
    until(
        &c,
        "certificate loaded",
        &format!(
            "document.querySelector('#certificate')?.dataset.loaded === 'true' && document.querySelector('#certificate').dataset.pid === '{pid}'"
        ),
        Duration::from_secs(30),
    )
    .await;
    let charts = until(
        &c,
        "certificate charts",
        "document.querySelectorAll('#certificate canvas').length",
        Duration::from_secs(10),
    )
    .await;
    assert!(charts.as_u64().unwrap() >= 2, "{charts} charts");
    screenshot(&c, "certificate").await;

    // A bad field of the new-job form: the server's reason beside it.
    c.goto(&format!("{}/#/new", app.url)).await.unwrap();
    let iterations = element(
        &c,
        "#new-job input[name=iterations]",
        "the iterations field",
        Duration::from_secs(10),
    )
    .await;
    iterations.clear().await.unwrap();
    iterations.send_keys("0").await.unwrap();
    c.find(Locator::Css("#new-job [type=submit]"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    let reason = until(
        &c,
        "field error",
        "document.querySelector('.field-error[data-field=\"settings.iterations\"]')?.textContent",
        Duration::from_secs(10),
    )
    .await;
    assert!(reason.as_str().unwrap().contains("from 1 to"), "{reason}");
    screenshot(&c, "new-job-error").await;
    let problems: Vec<String> = console_problems(&c)
        .await
        .into_iter()
        // The form's 422 is the answer this step asks for.
        .filter(|m| {
            !m.contains(
                "/v1/jobs - Failed to load resource: the server responded with a status of 422",
            )
        })
        .collect();
    assert!(problems.is_empty(), "console: {problems:#?}");

    // A 10,000-point job's page is interactive within 1 s: three fresh
    // loads, the fastest judged (the others show what other processes on
    // the machine cost it).
    let big = ten_thousand_points(&app).await;
    let mut loads = Vec::new();
    for k in 0..3 {
        c.goto("about:blank").await.unwrap();
        c.goto(&format!("{}/#/jobs/{big}", app.url)).await.unwrap();
        let ms = until(
            &c,
            "large job interactive",
            "document.body.dataset.interactiveMs",
            Duration::from_secs(20),
        )
        .await;
        loads.push(ms.as_str().unwrap().parse::<f64>().unwrap());
        if k == 0 {
            let timings = c
                .execute(
                    "return JSON.stringify({
                        marks: performance.getEntriesByType('mark').map(m => [m.name, Math.round(m.startTime)]),
                        resources: performance.getEntriesByType('resource')
                            .map(r => [r.name.replace(location.origin, ''), Math.round(r.startTime), Math.round(r.responseEnd)]),
                    });",
                    vec![],
                )
                .await
                .unwrap();
            println!(
                "its first load (ms since navigation): {}",
                timings.as_str().unwrap()
            );
            screenshot(&c, "large-job").await;
        }
    }
    println!("10,000-point job page interactive after {loads:?} ms");
    let fastest = loads.iter().cloned().fold(f64::INFINITY, f64::min);
    assert!(fastest <= 1000.0, "interactive after {loads:?} ms");
    let problems = console_problems(&c).await;
    assert!(problems.is_empty(), "console: {problems:#?}");

    // A server that asks for keys: the page asks once, and the key holds
    // for the browser session; the key sees its own job.
    let keyed = TestApp::spawn("browser-keys", Launch::InProcess, |c| {
        c.auth = ignition_server::config::AuthMode::Keys
    })
    .await;
    let key =
        crate::keys::ignition_keys(&keyed, &["create", "--name", "alice", "--role", "submit"])
            .trim()
            .to_string();
    let created: ignition_shared::protocol::JobCreated = keyed
        .api
        .post_as(
            "/v1/jobs",
            &ignition_shared::protocol::CreateJob::bundled("lander-3dof", settings(2)),
            Some(&key),
        )
        .await
        .ok();
    c.goto(&format!("{}/#/jobs", keyed.url)).await.unwrap();
    let input = element(
        &c,
        "#key-panel:not([hidden]) #api-key",
        "the page asks for a key",
        Duration::from_secs(10),
    )
    .await;
    input.send_keys(&key).await.unwrap();
    c.find(Locator::Css("#key-form [type=submit]"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    element(
        &c,
        &format!("#jobs tr[data-job-id='{}']", created.id),
        "the key's job in the list",
        Duration::from_secs(20),
    )
    .await;
    // Kept for the session: a new load asks no more.
    c.refresh().await.unwrap();
    element(
        &c,
        &format!("#jobs tr[data-job-id='{}']", created.id),
        "the job again, with the kept key",
        Duration::from_secs(20),
    )
    .await;
    let asked = c
        .execute(
            "return !document.querySelector('#key-panel').hidden;",
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(asked, json!(false), "the key was asked for again");
    screenshot(&c, "keys").await;
    let problems: Vec<String> = console_problems(&c)
        .await
        .into_iter()
        // The first request without a key is the 401 that asks for one.
        .filter(|m| !m.contains("status of 401"))
        .collect();
    assert!(problems.is_empty(), "console: {problems:#?}");
    c.close().await.unwrap();
    drop(driver.child);
}

/// A finished job of 10,000 accepted points (uniform in a ball), answered
/// through the work protocol.
async fn ten_thousand_points(app: &TestApp) -> String {
    let id = app.api.submit(settings(10_000)).await;
    let mut k = 0u64;
    while k < 10_000 {
        let tasks: Vec<ClaimedTask> = app.api.claim("browser-filler", 200).await;
        assert!(!tasks.is_empty(), "no task to answer after {k}");
        for t in tasks {
            let p = point_in_ball(k);
            assert!(app
                .api
                .result(&t, &accepted_for(&t, p))
                .await
                .status
                .is_success());
            k += 1;
        }
    }
    assert_eq!(app.api.job(&id).await.progress.accepted, 10_000);
    id
}

/// A point uniform in the ball of radius 1000 m, from a counter.
fn point_in_ball(k: u64) -> [f64; 3] {
    let mut state = k.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(1);
    let mut unit = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    loop {
        let p = [2.0 * unit() - 1.0, 2.0 * unit() - 1.0, 2.0 * unit() - 1.0];
        if p.iter().map(|v| v * v).sum::<f64>() <= 1.0 {
            return p.map(|v| 1000.0 * v);
        }
    }
}
