//! Test support shared by the backend tests: a tiny scripted HTTP/1.1 server on 127.0.0.1 that
//! records every request it receives, and helpers for scenes and configs.
//!
//! The server is bounded and self-stopping: it serves at most `max_requests` connections, gives
//! up accepting after `lifetime`, and stops when dropped. Each connection gets one request and one
//! scripted answer (`Connection: close`), like a model server behind a plain HTTP front end.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "../../../tests/support/ci.rs"]
pub mod ci;

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// One request as the server saw it.
#[derive(Debug, Clone)]
pub struct Seen {
    /// `GET`, `POST`, …
    pub method: String,
    /// Path with query.
    pub path: String,
    /// Header names lower-cased.
    pub headers: Vec<(String, String)>,
    /// The body.
    pub body: Vec<u8>,
}

impl Seen {
    /// A header's value.
    pub fn header(&self, name: &str) -> Option<&str> {
        self.headers.iter().find(|(k, _)| k == &name.to_ascii_lowercase()).map(|(_, v)| v.as_str())
    }

    /// The body as JSON.
    pub fn json(&self) -> serde_json::Value {
        serde_json::from_slice(&self.body).expect("request body is JSON")
    }
}

/// What the server does with one request.
#[derive(Debug, Clone)]
pub enum Reply {
    /// Answer with this status and body (JSON content type).
    Status(u16, String),
    /// Wait, then answer (a slow model); the wait is cut short when the server stops.
    Delayed(Duration, u16, String),
    /// Close the connection without answering.
    Hangup,
}

/// A running scripted server.
pub struct Server {
    /// `http://127.0.0.1:PORT`.
    pub base: String,
    seen: Arc<Mutex<Vec<Seen>>>,
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<()>>,
}

impl Server {
    /// Start a server that answers request `i` (0-based) with `script(i, &request)`.
    pub fn start<F>(max_requests: usize, script: F) -> Self
    where
        F: Fn(usize, &Seen) -> Reply + Send + 'static,
    {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        listener.set_nonblocking(true).unwrap();
        let base = format!("http://{}", listener.local_addr().unwrap());
        let seen = Arc::new(Mutex::new(Vec::new()));
        let stop = Arc::new(AtomicBool::new(false));
        let (seen2, stop2) = (Arc::clone(&seen), Arc::clone(&stop));
        let lifetime = Duration::from_secs(300);
        let handle = std::thread::spawn(move || {
            let started = Instant::now();
            let mut served = 0;
            while served < max_requests && !stop2.load(Ordering::SeqCst) && started.elapsed() < lifetime {
                match listener.accept() {
                    Ok((stream, _)) => {
                        stream.set_nonblocking(false).unwrap();
                        if let Some(req) = read_request(&stream) {
                            seen2.lock().unwrap().push(req.clone());
                            let reply = script(served, &req);
                            answer(stream, reply, &stop2);
                        }
                        served += 1;
                    }
                    Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => std::thread::sleep(Duration::from_millis(5)),
                    Err(_) => break,
                }
            }
        });
        Self { base, seen, stop, handle: Some(handle) }
    }

    /// Every request received so far.
    pub fn seen(&self) -> Vec<Seen> {
        self.seen.lock().unwrap().clone()
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

fn read_request(stream: &TcpStream) -> Option<Seen> {
    stream.set_read_timeout(Some(Duration::from_secs(30))).ok()?;
    let mut reader = BufReader::new(stream);
    let mut line = String::new();
    reader.read_line(&mut line).ok()?;
    let mut parts = line.split_whitespace();
    let method = parts.next()?.to_string();
    let path = parts.next()?.to_string();
    let mut headers = Vec::new();
    loop {
        let mut h = String::new();
        reader.read_line(&mut h).ok()?;
        let h = h.trim_end();
        if h.is_empty() {
            break;
        }
        let (k, v) = h.split_once(':')?;
        headers.push((k.trim().to_ascii_lowercase(), v.trim().to_string()));
    }
    let len: usize = headers.iter().find(|(k, _)| k == "content-length").and_then(|(_, v)| v.parse().ok()).unwrap_or(0);
    let mut body = vec![0; len];
    reader.read_exact(&mut body).ok()?;
    Some(Seen { method, path, headers, body })
}

fn answer(mut stream: TcpStream, reply: Reply, stop: &AtomicBool) {
    let (status, body) = match reply {
        Reply::Hangup => return,
        Reply::Status(s, b) => (s, b),
        Reply::Delayed(d, s, b) => {
            let until = Instant::now() + d;
            while Instant::now() < until && !stop.load(Ordering::SeqCst) {
                std::thread::sleep(Duration::from_millis(10));
            }
            (s, b)
        }
    };
    let reason = match status {
        200 => "OK",
        400 => "Bad Request",
        401 => "Unauthorized",
        404 => "Not Found",
        422 => "Unprocessable Entity",
        500 => "Internal Server Error",
        503 => "Service Unavailable",
        _ => "Status",
    };
    let head = format!(
        "HTTP/1.1 {status} {reason}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
        body.len()
    );
    let _ = stream.write_all(head.as_bytes());
    let _ = stream.write_all(body.as_bytes());
    let _ = stream.flush();
}

/// The shipped UGV robot file.
pub fn robot() -> hw_config::RobotConfig {
    hw_config::RobotConfig::from_toml_str(hw_config::profiles::ROBOT_UGV_ODRIVE, "ugv-odrive.toml").unwrap()
}

/// The shipped elevated camera file.
pub fn camera() -> hw_config::CameraConfig {
    hw_config::CameraConfig::from_toml_str(hw_config::profiles::CAMERA_ELEVATED_1280X704, "elevated-1280x704.toml").unwrap()
}

/// A PNG file's bytes: a valid signature and IHDR for `w`×`h`, then filler (the backends read the
/// header only; servers in these tests never decode it).
pub fn png_bytes(w: u32, h: u32) -> Vec<u8> {
    let mut v = b"\x89PNG\r\n\x1a\n\0\0\0\x0dIHDR".to_vec();
    v.extend_from_slice(&w.to_be_bytes());
    v.extend_from_slice(&h.to_be_bytes());
    v.extend_from_slice(&[8, 2, 0, 0, 0, 0, 0, 0, 0]);
    v.extend((0..200u32).map(|i| (i * 7 % 251) as u8));
    v
}

/// A real (decodable) 8-bit RGB PNG of `w`×`h`: a grey floor with a blue square at
/// (`0.7·w`, `0.44·h`), for servers and stand-ins that decode what they get.
pub fn real_png(w: u32, h: u32) -> Vec<u8> {
    let mut img = image::RgbImage::from_pixel(w, h, image::Rgb([128, 128, 128]));
    let (cx, cy, r) = (w * 7 / 10, h * 44 / 100, (w / 32).max(1));
    for y in cy.saturating_sub(r)..(cy + r).min(h) {
        for x in cx.saturating_sub(r)..(cx + r).min(w) {
            img.put_pixel(x, y, image::Rgb([20, 40, 230]));
        }
    }
    let mut v = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut v), image::ImageFormat::Png).unwrap();
    v
}

/// Whether `ffmpeg` runs here. When it does not: `Ok(false)` and a SKIPPED line, unless env `CI` is
/// set, where a missing ffmpeg is a failure (CI installs it from .ci/apt-packages.txt).
pub fn ffmpeg_or_skip(test: &str) -> bool {
    let ok = std::process::Command::new("ffmpeg")
        .arg("-version")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    if !ok {
        if ci::ci() {
            panic!("{test}: ffmpeg is required in CI (apt-get install ffmpeg)");
        }
        println!("SKIPPED: {test}: ffmpeg not found (apt-get install ffmpeg)");
    }
    ok
}

/// Make a small H.264 MP4 with ffmpeg's test pattern.
pub fn make_mp4(path: &std::path::Path, width: u32, height: u32, frames: u32, fps: u32) {
    let status = std::process::Command::new("ffmpeg")
        .args(["-v", "error", "-y", "-f", "lavfi", "-i"])
        .arg(format!("testsrc=size={width}x{height}:rate={fps}"))
        .args(["-frames:v", &frames.to_string(), "-c:v", "libx264", "-preset", "ultrafast", "-pix_fmt", "yuv420p"])
        .arg(path)
        .status()
        .unwrap();
    assert!(status.success(), "ffmpeg failed to make {}", path.display());
}

/// A fresh, empty folder for one test (under the system temp dir, unique per process and name).
pub fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join("dtn-backend-tests").join(format!("{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A refined task as a refiner would produce it.
pub fn task(prompt: &str) -> host_planner::refine::RefinedTask {
    use host_planner::refine::{Provenance, RefinedTask, SceneObject, TurnDirection};
    RefinedTask {
        command: "drive to the blue box".into(),
        prompt: prompt.into(),
        target: Some(SceneObject::labelled("blue box")),
        avoid: vec![],
        clearance_m: Some(0.3),
        speed_m_s: Some(0.4),
        stop_distance_m: Some(0.3),
        stop_side: host_planner::task::StopSide::Front,
        come_back: false,
        turn: TurnDirection::Straight,
        turn_deg: None,
        grounding: vec![],
        provenance: Provenance { backend: "test".into(), model: "none".into(), ..Provenance::default() },
    }
}

/// Whether `python3` and `ffmpeg` both run (the Cosmos stand-in needs them); SKIPPED / CI rules
/// as [`ffmpeg_or_skip`].
pub fn standin_tools_or_skip(test: &str) -> bool {
    let py = std::process::Command::new("python3")
        .arg("--version")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    if !py {
        if ci::ci() {
            panic!("{test}: python3 is required in CI");
        }
        println!("SKIPPED: {test}: python3 not found");
        return false;
    }
    ffmpeg_or_skip(test)
}

/// Whether process `pid` is gone (or a zombie), waiting up to `within`.
pub fn process_gone(pid: u32, within: Duration) -> bool {
    let until = Instant::now() + within;
    loop {
        let stat = std::fs::read_to_string(format!("/proc/{pid}/stat"));
        let gone = match stat {
            Err(_) => true,
            Ok(s) => s.rsplit(')').next().map(|rest| rest.trim_start().starts_with('Z')).unwrap_or(false),
        };
        if gone {
            return true;
        }
        if Instant::now() > until {
            return false;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}
