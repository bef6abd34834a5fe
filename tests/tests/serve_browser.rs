//! `dreamtonav serve` in a real browser: Debian's chromium, headless, driven over WebDriver
//! (chromium-driver, the `fantoccini` client). Loads the app, tries a bad upload (a text file
//! named .png: a clear error on the page), plans the ugv-red-blue example, waits for the review
//! page (its checks, top-down plot and frame scrubber drawn), approves and sends the plan to a
//! simulated robot (the real `dtn-robot up` over loopback) and watches the live view until the
//! status reads "reached"; then plans ugv-cylinder, whose plan names another robot, and sees
//! the robot's refusal on the page. Screenshots go to the test's temporary folder (and to
//! `DTN_SCREENSHOTS_DIR` when set); the first contentful paint of a run's report.html (opened
//! from its folder, as a person would open a demo's) and its size are printed, not asserted.
//!
//! Needs chromium, chromedriver and both binaries; without them it prints "SKIPPED: ..." and
//! passes, unless CI is set (`.ci/setup` installs chromium and chromium-driver).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code

#[path = "../support/ci.rs"]
mod ci;
#[path = "../support/serve.rs"]
mod serve;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use fantoccini::{Client, ClientBuilder, Locator};
use serde_json::json;
use serve::Server;

/// The first of `names` on PATH (or in /usr/bin, /usr/lib/chromium).
fn find_program(names: &[&str]) -> Option<PathBuf> {
    let mut dirs: Vec<PathBuf> = std::env::var_os("PATH").map(|p| std::env::split_paths(&p).collect()).unwrap_or_default();
    dirs.extend([PathBuf::from("/usr/bin"), PathBuf::from("/usr/lib/chromium")]);
    names.iter().flat_map(|n| dirs.iter().map(move |d| d.join(n))).find(|p| p.is_file())
}

/// chromedriver, stopped when dropped.
struct Driver {
    child: Child,
    url: String,
}

impl Drop for Driver {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn start_driver(chromedriver: &Path, log: &Path) -> Driver {
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let child = Command::new(chromedriver)
        .arg(format!("--port={port}"))
        .stdout(Stdio::from(std::fs::File::create(log).unwrap()))
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let url = format!("http://127.0.0.1:{port}");
    let deadline = Instant::now() + Duration::from_secs(60);
    while ureq::get(&format!("{url}/status")).call().is_err() {
        assert!(Instant::now() < deadline, "chromedriver did not answer on {url} in 60 s");
        std::thread::sleep(Duration::from_millis(200));
    }
    Driver { child, url }
}

async fn text(c: &Client, id: &str) -> String {
    match c.find(Locator::Id(id)).await {
        Ok(e) => e.text().await.unwrap_or_default(),
        Err(_) => String::new(),
    }
}

/// Waits until the text of `#id` satisfies `ok`; the text.
async fn wait_text(c: &Client, id: &str, what: &str, secs: u64, ok: impl Fn(&str) -> bool) -> String {
    let deadline = Instant::now() + Duration::from_secs(secs);
    loop {
        let t = text(c, id).await;
        if ok(&t) {
            return t;
        }
        let msg = text(c, "message").await;
        assert!(Instant::now() < deadline, "#{id} never showed {what} in {secs} s: it says {t:?}; #message says {msg:?}");
        tokio::time::sleep(Duration::from_millis(500)).await;
    }
}

async fn choose(c: &Client, select: &str, value: &str) {
    let got = c
        .execute("const s = document.getElementById(arguments[0]); s.value = arguments[1]; s.dispatchEvent(new Event('change')); return s.value;", vec![json!(select), json!(value)])
        .await
        .unwrap();
    assert_eq!(got, json!(value), "#{select} has an option {value}");
}

async fn shot(c: &Client, dirs: &[PathBuf], name: &str) {
    let png = c.screenshot().await.unwrap();
    for d in dirs {
        std::fs::create_dir_all(d).unwrap();
        std::fs::write(d.join(name), &png).unwrap();
    }
    println!("screenshot {name}: {} bytes in {}", png.len(), dirs[0].display());
}

/// The median first contentful paint of `page` (a file) over 3 loads, ms; `None` when the browser
/// recorded none (the entry comes after the first frame is painted: it is polled for 3 s).
async fn first_paint_ms(c: &Client, page: &Path) -> Option<f64> {
    let mut samples = Vec::new();
    for _ in 0..3 {
        c.goto(&format!("file://{}", page.display())).await.unwrap();
        c.wait().for_element(Locator::Css(r#"body[data-ready="1"]"#)).await.unwrap();
        for _ in 0..30 {
            let paint = c
                .execute("const p = performance.getEntriesByName('first-contentful-paint')[0]; return p ? p.startTime : null;", vec![])
                .await
                .unwrap();
            if let Some(ms) = paint.as_f64() {
                samples.push(ms);
                break;
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }
    samples.sort_by(f64::total_cmp);
    samples.get(samples.len() / 2).copied()
}

/// Plans `example`'s first command from the page (with `auto_hfov_deg`, its camera estimated
/// from the photo with that field of view); the run's state once it has finished.
async fn plan_example(c: &Client, example: &str, auto_hfov_deg: Option<f64>) -> String {
    choose(c, "source", &format!("example:{example}")).await;
    if let Some(hfov) = auto_hfov_deg {
        choose(c, "camera-file", "auto").await;
        let field = c.find(Locator::Id("camera-hfov")).await.unwrap();
        assert!(field.is_displayed().await.unwrap(), "the field of view is asked for with camera auto");
        field.clear().await.unwrap();
        field.send_keys(&hfov.to_string()).await.unwrap();
    }
    let command = c.find(Locator::Id("command")).await.unwrap().prop("value").await.unwrap().unwrap_or_default();
    assert!(!command.is_empty(), "the example's first command is filled in");
    // The last run's title and state cleared, so that only the new run's can satisfy the waits.
    c.execute("document.getElementById('run-title').textContent = ''; document.getElementById('run-state').textContent = '';", vec![]).await.unwrap();
    c.find(Locator::Id("plan-btn")).await.unwrap().click().await.unwrap();
    // Progress per stage shows while it runs (or the run is already over on a fast machine).
    wait_text(c, "run-title", "the new run", 60, |t| t.contains(&command)).await;
    wait_text(c, "run-state", "a finished run", 900, |t| matches!(t, "done" | "rejected" | "failed")).await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn plan_review_approve_and_watch_in_headless_chromium() {
    let found = (find_program(&["chromedriver"]), find_program(&["chromium", "chromium-browser"]), serve::bins());
    let (chromedriver, chromium, (planner, dtn_robot)) = match found {
        (Some(d), Some(b), Ok(bins)) => (d, b, bins),
        (d, b, bins) => {
            let why = match (d, b, bins) {
                (None, _, _) => "chromedriver not found (apt-get install chromium-driver)".to_string(),
                (_, None, _) => "chromium not found (apt-get install chromium)".to_string(),
                (_, _, Err(e)) => e,
                _ => unreachable!(),
            };
            assert!(!ci::ci(), "CI is set but {why}");
            println!("SKIPPED: {why}");
            return;
        }
    };
    let dir = serve::temp("browser");
    let mut shots = vec![dir.join("screenshots")];
    if let Some(extra) = std::env::var_os("DTN_SCREENSHOTS_DIR") {
        shots.push(PathBuf::from(extra));
    }
    let sim = tokio::task::spawn_blocking({
        let (robot, d) = (dtn_robot.clone(), dir.join("robot"));
        move || serve::simulated_robot(&robot, "ugv-red-blue", &d)
    })
    .await
    .unwrap();
    let runs = dir.join("runs");
    std::fs::create_dir_all(&runs).unwrap();
    let server = Server::start(&planner, &runs, &["--robot", &sim.rig.listen, "--key", &sim.rig.key_file.display().to_string()]);
    let driver = start_driver(&chromedriver, &dir.join("chromedriver.log"));
    let mut caps = serde_json::Map::new();
    caps.insert(
        "goog:chromeOptions".into(),
        json!({ "binary": chromium.display().to_string(), "args": ["--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--window-size=1400,2000"] }),
    );
    let c = ClientBuilder::new(hyper_util::client::legacy::connect::HttpConnector::new()).capabilities(caps).connect(&driver.url).await.unwrap();

    c.goto(&server.base).await.unwrap();
    c.wait().for_element(Locator::Css(r#"#source option[value="example:ugv-red-blue"]"#)).await.unwrap();
    wait_text(&c, "robot-target", "the robot's address", 30, |t| t.contains(&sim.rig.listen)).await;

    // A bad upload: a text file named like a photo.
    let bad = dir.join("not-a-photo.png");
    std::fs::write(&bad, "this is text, not a PNG\n").unwrap();
    choose(&c, "source", "upload").await;
    choose(&c, "robot-file", "ugv-red-blue").await;
    choose(&c, "camera-file", "ugv-red-blue").await;
    c.find(Locator::Id("upload")).await.unwrap().send_keys(&bad.display().to_string()).await.unwrap();
    c.find(Locator::Id("command")).await.unwrap().send_keys("drive to the blue box").await.unwrap();
    c.find(Locator::Id("plan-btn")).await.unwrap().click().await.unwrap();
    let msg = wait_text(&c, "message", "the upload's error", 60, |t| !t.is_empty()).await;
    assert!(msg.contains("not a PNG, JPEG or WebP image"), "{msg}");
    shot(&c, &shots, "bad-upload.png").await;

    // Plan the example; the review page.
    let state = plan_example(&c, "ugv-red-blue", None).await;
    assert_eq!(state, "done", "#run-error: {}", text(&c, "run-error").await);
    let frame = c.find(Locator::Id("review")).await.unwrap();
    frame.enter_frame().await.unwrap();
    c.wait().for_element(Locator::Css(r#"body[data-ready="1"]"#)).await.unwrap();
    let checks = c.find_all(Locator::Css("#checks tr")).await.unwrap().len();
    assert!(checks > 5, "the dream checks are listed ({checks} rows)");
    let drawn = c.execute("return document.querySelectorAll('#topdown polyline').length", vec![]).await.unwrap();
    assert!(drawn.as_u64().unwrap() >= 2, "plan and trajectory drawn: {drawn}");
    // The scrubber moves the marker.
    let moved = c
        .execute(
            "const s = document.getElementById('frame-scrubber'); s.value = 40; s.dispatchEvent(new Event('input')); return document.getElementById('frame-label').textContent;",
            vec![],
        )
        .await
        .unwrap();
    assert!(moved.as_str().unwrap().starts_with("40 /"), "{moved}");
    c.enter_parent_frame().await.unwrap();
    shot(&c, &shots, "review.png").await;

    // Approve and send; watch it to the end.
    c.find(Locator::Id("approve")).await.unwrap().click().await.unwrap();
    wait_text(&c, "robot-message", "the robot's acceptance", 60, |t| t.contains("accepted")).await;
    let end = wait_text(&c, "robot-state", "an end state", 240, |t| matches!(t, "reached" | "aborted" | "stopped" | "fault")).await;
    assert_eq!(end, "reached", "{}", text(&c, "robot-detail").await);
    let dot = c.execute("return !!document.getElementById('robot-dot')", vec![]).await.unwrap();
    assert_eq!(dot, json!(true), "the robot's reported position is drawn");
    c.execute("document.getElementById('live-panel').scrollIntoView()", vec![]).await.unwrap();
    shot(&c, &shots, "live.png").await;

    // A plan for another robot: the robot refuses, and the page says so.
    c.execute("window.scrollTo(0, 0)", vec![]).await.unwrap();
    // Its camera estimated from the photo: the review page shows the estimate and its 1σ.
    let state = plan_example(&c, "ugv-cylinder", Some(64.979)).await;
    assert_eq!(state, "done", "#run-error: {}", text(&c, "run-error").await);
    let frame = c.find(Locator::Id("review")).await.unwrap();
    frame.enter_frame().await.unwrap();
    // (Waited for: the frame may still hold the first run's page for a moment.)
    let camera = c.wait().for_element(Locator::Id("camera-estimate")).await.unwrap().text().await.unwrap();
    assert!(camera.contains("robot's silhouette") && camera.contains("(1σ)") && camera.contains("4 m ahead"), "{camera}");
    c.execute("document.getElementById('camera-estimate').scrollIntoView()", vec![]).await.unwrap();
    c.enter_parent_frame().await.unwrap();
    c.execute("document.getElementById('review').scrollIntoView()", vec![]).await.unwrap();
    shot(&c, &shots, "camera-estimate.png").await;
    c.execute("window.scrollTo(0, 0)", vec![]).await.unwrap();
    c.find(Locator::Id("approve")).await.unwrap().click().await.unwrap();
    let msg = wait_text(&c, "message", "the refusal", 60, |t| !t.is_empty()).await;
    assert!(msg.contains("refused") && msg.contains("WrongRobot"), "{msg}");
    shot(&c, &shots, "refused.png").await;

    // The first run's report.html opened from its folder, as a person opens a demo's; beside it,
    // a minimal page in the same browser as the peer (first contentful paint, median of 3 loads).
    let report = runs.join("run-0001/report.html");
    let size = std::fs::metadata(&report).unwrap().len();
    let peer = dir.join("peer.html");
    std::fs::write(&peer, "<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>peer</title></head><body><h1>peer</h1><p>A minimal page.</p><script>document.body.dataset.ready = '1';</script></body></html>").unwrap();
    match (first_paint_ms(&c, &report).await, first_paint_ms(&c, &peer).await) {
        (Some(page_ms), Some(peer_ms)) => println!(
            "report.html: {size} bytes; first contentful paint median {page_ms:.0} ms against {peer_ms:.0} ms for a minimal page ({:.1}x; headless chromium, this machine)",
            page_ms / peer_ms.max(1.0)
        ),
        (page, peer) => println!("report.html: {size} bytes; first contentful paint not recorded by this browser (report {page:?}, minimal page {peer:?})"),
    }
    assert!(size < 400_000, "report.html is {size} bytes");

    c.close().await.unwrap();
    drop(driver);
    drop(server);
    drop(sim);
}

