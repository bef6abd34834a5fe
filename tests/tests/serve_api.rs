//! `dreamtonav serve` over plain HTTP (no browser): the access rules (loopback unless a token;
//! the token on every request; the POST header), uploads (a non-image and an oversize one
//! refused with a clear error, a real photo kept), and two plans at once, each in its own
//! folder, one sent to a simulated robot (the real `dtn-robot up` over loopback) until it
//! reports "reached", the other refused by the robot (a plan for another robot).
//!
//! Needs both binaries next to this test (`cargo test --workspace` builds them); without them
//! the tests print "SKIPPED: ..." and pass, unless CI is set (tests/support/ci.rs).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code

#[path = "../support/ci.rs"]
mod ci;
#[path = "../support/serve.rs"]
mod serve;

use std::time::{Duration, Instant};

use serve::{bins, temp, Server};

fn need_bins() -> Option<(std::path::PathBuf, std::path::PathBuf)> {
    match bins() {
        Ok(b) => Some(b),
        Err(why) => {
            assert!(!ci::ci(), "CI is set but {why}");
            println!("SKIPPED: {why}");
            None
        }
    }
}

fn agent() -> ureq::Agent {
    ureq::Agent::config_builder().http_status_as_error(false).max_redirects(0).timeout_global(Some(Duration::from_secs(120))).build().into()
}

/// `(status, body)` of a GET with optional headers.
fn get(url: &str, headers: &[(&str, &str)]) -> (u16, String) {
    let mut r = agent().get(url);
    for (k, v) in headers {
        r = r.header(*k, *v);
    }
    let mut resp = r.call().unwrap();
    (resp.status().as_u16(), resp.body_mut().read_to_string().unwrap_or_default())
}

/// `(status, body)` of a POST.
fn post(url: &str, headers: &[(&str, &str)], body: &[u8]) -> (u16, String) {
    let mut r = agent().post(url);
    for (k, v) in headers {
        r = r.header(*k, *v);
    }
    let mut resp = r.send(body).unwrap();
    (resp.status().as_u16(), resp.body_mut().read_to_string().unwrap_or_default())
}

const APP: (&str, &str) = ("X-DreamToNav", "1");

/// POSTs `len` zero bytes to `path` over a raw connection in 64 KB pieces, 5 ms apart; the whole
/// reply as text. Panics (the test fails) if a write or the read fails.
fn slow_post(addr: &str, path: &str, len: usize) -> String {
    use std::io::{Read, Write};
    let mut s = std::net::TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(60))).unwrap();
    write!(s, "POST {path} HTTP/1.1\r\nHost: {addr}\r\nX-DreamToNav: 1\r\nContent-Length: {len}\r\nConnection: close\r\n\r\n").unwrap();
    let piece = vec![0u8; 65_536];
    let mut sent = 0;
    while sent < len {
        let n = piece.len().min(len - sent);
        s.write_all(&piece[..n]).unwrap_or_else(|e| panic!("writing the body at byte {sent}: {e}"));
        sent += n;
        std::thread::sleep(Duration::from_millis(5));
    }
    let mut reply = Vec::new();
    s.read_to_end(&mut reply).unwrap_or_else(|e| panic!("reading the reply: {e}"));
    String::from_utf8_lossy(&reply).into_owned()
}

fn json(body: &str) -> serde_json::Value {
    serde_json::from_str(body).unwrap_or_else(|e| panic!("{e}: {body}"))
}

#[test]
fn off_loopback_needs_a_token() {
    let Some((planner, _)) = need_bins() else { return };
    let out = std::process::Command::new(&planner).args(["serve", "--listen", "0.0.0.0:0", "--runs"]).arg(temp("noloop")).output().unwrap();
    assert_eq!(out.status.code(), Some(2), "a usage error");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--token") && err.contains("0.0.0.0"), "{err}");
    let short = std::process::Command::new(&planner).args(["serve", "--token", "short", "--runs"]).arg(temp("short")).output().unwrap();
    assert_eq!(short.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&short.stderr).contains("at least 16"), "{}", String::from_utf8_lossy(&short.stderr));
}

#[test]
fn every_request_checks_the_token_and_posts_need_the_app_header() {
    let Some((planner, _)) = need_bins() else { return };
    let token = "s3cret-token-for-tests-0123";
    let server = Server::start(&planner, &temp("token"), &["--token", token]);
    let b = &server.base;
    let bearer = format!("Bearer {token}");
    for path in ["/", "/app.js", "/api/runs", "/api/robot", "/runs/1/report.html"] {
        assert_eq!(get(&format!("{b}{path}"), &[]).0, 401, "{path} without the token");
        assert_eq!(get(&format!("{b}{path}"), &[("Authorization", "Bearer s3cret-token-for-tests-0124")]).0, 401, "{path} with a wrong token");
    }
    assert_eq!(get(&format!("{b}/api/runs"), &[("Authorization", &bearer)]).0, 200);
    assert_eq!(post(&format!("{b}/api/robot/stop"), &[APP], b"").0, 401, "a POST without the token");
    // The page's way in: /?token= sets an HttpOnly cookie and redirects to a URL without it.
    let resp = agent().get(&format!("{b}/?token={token}")).call().unwrap();
    assert_eq!(resp.status().as_u16(), 303);
    let cookie = resp.headers().get("set-cookie").unwrap().to_str().unwrap().to_string();
    assert!(cookie.contains("HttpOnly") && cookie.contains("SameSite=Strict"), "{cookie}");
    let pair = cookie.split(';').next().unwrap().to_string();
    let (status, page) = get(&format!("{b}/"), &[("Cookie", &pair)]);
    assert_eq!(status, 200);
    assert!(page.contains("Approve and send"), "the app page");
    assert_eq!(get(&format!("{b}/?token=wrong-wrong-wrong-wrong"), &[]).0, 401);
    // CSRF: a POST without the app's header is refused even with the token.
    let (status, body) = post(&format!("{b}/api/runs"), &[("Authorization", &bearer)], br#"{"example":"ugv-red-blue","command":"x"}"#);
    assert_eq!(status, 403, "{body}");
    assert!(body.contains("X-DreamToNav"), "{body}");
}

#[test]
fn uploads_are_checked_and_bad_requests_named() {
    let Some((planner, _)) = need_bins() else { return };
    let server = Server::start(&planner, &temp("upload"), &["--max-upload-mb", "1"]);
    let b = &server.base;
    let (status, body) = post(&format!("{b}/api/uploads"), &[APP], b"this is a text file, not a photo");
    assert_eq!(status, 400, "{body}");
    assert!(json(&body)["error"].as_str().unwrap().contains("not a PNG, JPEG or WebP image"), "{body}");
    // Three times the limit, sent slowly (as over a real network): the server reads the rest and
    // throws it away before it answers, so the client, still sending, gets the 413 rather than
    // a broken pipe (CI saw one at 1.5 MB when the server stopped reading at the limit).
    let reply = slow_post(b.trim_start_matches("http://"), "/api/uploads", 3_000_000);
    assert!(reply.starts_with("HTTP/1.1 413"), "{reply}");
    assert!(reply.contains("1 MB limit"), "{reply}");
    // And sent as fast as the client can.
    let (status, body) = post(&format!("{b}/api/uploads"), &[APP], &vec![0u8; 4_000_000]);
    assert_eq!(status, 413, "{body}");
    assert!(body.contains("1 MB limit"), "{body}");
    let scene = std::fs::read(serve::examples().join("ugv-red-blue/scene.png")).unwrap();
    let (status, body) = post(&format!("{b}/api/uploads"), &[APP], &scene);
    assert_eq!(status, 200, "{body}");
    let upload = json(&body)["upload"].as_str().unwrap().to_string();
    // An uploaded photo with no robot file named: the request's error, before any work.
    let (status, body) = post(&format!("{b}/api/runs"), &[APP], format!(r#"{{"upload":"{upload}","command":"drive to the blue box"}}"#).as_bytes());
    assert_eq!(status, 400, "{body}");
    assert!(body.contains("robot.toml"), "{body}");
    let bad_robot = r#"{"upload":"UP","command":"go","robot_toml":"name = 3","camera_example":"ugv-red-blue"}"#.replace("UP", &upload);
    let (status, body) = post(&format!("{b}/api/runs"), &[APP], bad_robot.as_bytes());
    assert_eq!(status, 400, "{body}");
    assert!(body.contains("robot file"), "{body}");
    // The estimate's lens and height: only with camera auto, and in range.
    let (status, body) = post(&format!("{b}/api/runs"), &[APP], br#"{"example":"ugv-red-blue","command":"go","camera_example":"auto","camera_hfov_deg":400}"#);
    assert_eq!(status, 400, "{body}");
    assert!(body.contains("camera_hfov_deg: 10 to 170 degrees, got 400"), "{body}");
    let (status, body) = post(&format!("{b}/api/runs"), &[APP], br#"{"example":"ugv-red-blue","command":"go","camera_height_m":1.5}"#);
    assert_eq!(status, 400, "{body}");
    assert!(body.contains("camera_height_m: only with camera_example"), "{body}");
    let (status, body) = post(&format!("{b}/api/runs"), &[APP], br#"{"example":"no-such","command":"go"}"#);
    assert_eq!(status, 400, "{body}");
    assert!(json(&body)["error"].as_str().unwrap().contains("no example \"no-such\""), "{body}");
    let (status, body) = post(&format!("{b}/api/runs"), &[APP], br#"{"example":"ugv-red-blue","command":"   "}"#);
    assert_eq!(status, 400, "{body}");
    assert!(body.contains("command: empty"), "{body}");
    assert_eq!(get(&format!("{b}/runs/1/../../etc/passwd"), &[]).0, 404, "only a run's own files are served");
}

/// Polls run `id` until it leaves queued/running; its JSON.
fn wait_run(b: &str, id: u64) -> serde_json::Value {
    let deadline = Instant::now() + Duration::from_secs(900);
    loop {
        let (status, body) = get(&format!("{b}/api/runs/{id}"), &[]);
        assert_eq!(status, 200, "{body}");
        let v = json(&body);
        if v["state"] != "queued" && v["state"] != "running" {
            return v;
        }
        assert!(Instant::now() < deadline, "run {id} still {} after 900 s", v["state"]);
        std::thread::sleep(Duration::from_millis(500));
    }
}

#[test]
fn two_plans_at_once_then_one_sent_to_a_simulated_robot_and_one_refused() {
    let Some((planner, dtn_robot)) = need_bins() else { return };
    let dir = temp("concurrent");
    let sim = serve::simulated_robot(&dtn_robot, "ugv-red-blue", &dir.join("robot"));
    let key = sim.rig.key_file.display().to_string();
    let key_hex = std::fs::read_to_string(&sim.rig.key_file).unwrap();
    let runs = dir.join("runs");
    std::fs::create_dir_all(&runs).unwrap();
    let server = Server::start(&planner, &runs, &["--robot", &sim.rig.listen, "--key", &key]);
    let b = &server.base;
    // Both requests before either finishes (two planning slots by default).
    let mut ids = Vec::new();
    // The second with its camera estimated from the photo (the example's exact FOV given).
    for example in ["ugv-red-blue", "ugv-cylinder"] {
        let camera = if example == "ugv-cylinder" { r#","camera_example":"auto","camera_hfov_deg":64.979"# } else { "" };
        let req = format!(r#"{{"example":"{example}","command":"COMMAND"{camera}}}"#);
        let command = std::fs::read_to_string(serve::examples().join(example).join("commands.txt")).unwrap().lines().map(str::trim).find(|l| !l.is_empty() && !l.starts_with('#')).unwrap().to_string();
        let (status, body) = post(&format!("{b}/api/runs"), &[APP], req.replace("COMMAND", &command).as_bytes());
        assert_eq!(status, 200, "{body}");
        ids.push((json(&body)["id"].as_u64().unwrap(), example));
    }
    let (_, list) = get(&format!("{b}/api/runs"), &[]);
    assert_eq!(json(&list).as_array().unwrap().len(), 2, "both listed: {list}");
    let mut folders = Vec::new();
    for &(id, example) in &ids {
        let v = wait_run(b, id);
        assert_eq!(v["state"], "done", "run {id} ({example}): {v}");
        assert_eq!(v["sendable"], true);
        assert!(v["stages"].as_array().unwrap().iter().any(|s| s["stage"].as_str().unwrap().starts_with("detect")), "per-stage progress: {v}");
        let folder = runs.join(format!("run-{id:04}"));
        let plan: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(folder.join("plan.json")).unwrap()).unwrap();
        let robot = hw_config::RobotConfig::load(serve::examples().join(example).join("robot.toml")).unwrap();
        assert_eq!(plan["robot"], robot.name.as_str(), "run {id}'s plan is its own example's, not the other's");
        assert_eq!(plan["plan_id"], v["plan_id"]);
        let (status, page) = get(&format!("{b}/runs/{id}/report.html"), &[]);
        assert_eq!(status, 200);
        assert!(page.contains(&format!("\"plan_id\":{}", v["plan_id"])), "the review page carries run {id}'s plan");
        if example == "ugv-cylinder" {
            let cfg = hw_config::CameraConfig::load(folder.join("camera.toml")).unwrap();
            assert!((cfg.mount.height_m / 1.6 - 1.0).abs() < 0.1 && (cfg.mount.pitch_deg - 35.0).abs() < 3.0, "the estimated camera: {:?}", cfg.mount);
            assert!(page.contains("\"camera_estimate\"") && page.contains("\"pitch_sigma_deg\""), "the review page carries the estimate");
        }
        folders.push(folder);
    }
    assert_ne!(folders[0], folders[1]);
    assert_ne!(wait_run(b, ids[0].0)["plan_id"], wait_run(b, ids[1].0)["plan_id"], "runs started in the same second get their own plan ids");
    // The video, by ranges as a browser's player asks for it.
    let resp = agent().get(&format!("{b}/runs/{}/annotated.mp4", ids[0].0)).header("Range", "bytes=0-99").call().unwrap();
    assert_eq!(resp.status().as_u16(), 206);
    assert_eq!(resp.headers().get("content-range").unwrap().to_str().unwrap().split('/').next().unwrap(), "bytes 0-99");

    // The red-blue plan to the red-blue robot: accepted, watched until it is reached.
    let (status, body) = post(&format!("{b}/api/runs/{}/approve", ids[0].0), &[APP], b"");
    assert_eq!(status, 200, "{body}");
    let deadline = Instant::now() + Duration::from_secs(180);
    let live = loop {
        let v = json(&get(&format!("{b}/api/robot"), &[]).1);
        assert!(!v.to_string().contains(key_hex.trim()), "the key never leaves the server");
        if v["ended"].is_string() {
            break v;
        }
        assert!(Instant::now() < deadline, "no end after 180 s: {v}");
        std::thread::sleep(Duration::from_millis(300));
    };
    assert_eq!(live["ended"], "reached", "{live}");
    assert!(live["track"].as_array().unwrap().len() > 10, "the reported positions: {live}");
    // The cylinder plan names another robot: the robot refuses it, and the refusal is the answer.
    let (status, body) = post(&format!("{b}/api/runs/{}/approve", ids[1].0), &[APP], b"");
    assert_eq!(status, 409, "{body}");
    assert!(body.contains("refused") && body.contains("WrongRobot"), "{body}");
    let (status, body) = post(&format!("{b}/api/robot/stop"), &[APP], b"");
    assert_eq!(status, 200, "{body}");
    drop(server);
    drop(sim);
    let _ = std::fs::remove_dir_all(&dir);
}
