//! The Cosmos HTTP backend against local servers speaking NIM's `/v1/health/ready` and
//! `/v1/infer` shapes, including the ways real ones fail.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod backend_common;

use std::path::PathBuf;
use std::time::Duration;

use backend_common::{camera, ffmpeg_or_skip, make_mp4, png_bytes, robot, scratch, task, Reply, Seen, Server};
use base64::Engine as _;
use host_planner::cancel::CancelToken;
use host_planner::dream::cosmos::{CosmosHttpConfig, CosmosHttpDreamer};
use host_planner::dream::{cosmos_input_transform, DreamError, DreamRequest, Dreamer};
use serde_json::json;

const PROMPT: &str = "The robot drives forward at 0.4 m/s, curving right by 20° around the red cone, then stops.";

fn b64(bytes: &[u8]) -> String {
    base64::engine::general_purpose::STANDARD.encode(bytes)
}

/// A 320x176 MP4 as base64 (made once per test with ffmpeg).
fn video_b64(dir: &std::path::Path) -> (Vec<u8>, String) {
    let p = dir.join("served.mp4");
    make_mp4(&p, 320, 176, 17, 16);
    let bytes = std::fs::read(p).unwrap();
    let s = b64(&bytes);
    (bytes, s)
}

fn nim(health: u16, infer: Reply) -> impl Fn(usize, &Seen) -> Reply + Send + 'static {
    move |_, req| {
        if req.path == "/v1/health/ready" {
            if health == 200 {
                Reply::Status(200, json!({"description": "Triton readiness check", "status": "ready"}).to_string())
            } else {
                Reply::Status(health, json!({"description": "Triton readiness check", "status": "not ready"}).to_string())
            }
        } else {
            infer.clone()
        }
    }
}

fn config(base: &str) -> CosmosHttpConfig {
    let mut c = CosmosHttpConfig { base_url: base.to_string(), request_timeout_s: 60.0, ..CosmosHttpConfig::default() };
    c.set("resolution", "320x176").unwrap();
    c
}

struct Case {
    dir: PathBuf,
    scene: PathBuf,
    scene_bytes: Vec<u8>,
    task: host_planner::refine::RefinedTask,
    camera: hw_config::CameraConfig,
    robot: hw_config::RobotConfig,
    cancel: CancelToken,
}

impl Case {
    fn new(name: &str) -> Self {
        let dir = scratch(name);
        let scene = dir.join("scene.png");
        let scene_bytes = png_bytes(1280, 704);
        std::fs::write(&scene, &scene_bytes).unwrap();
        Self { dir, scene, scene_bytes, task: task(PROMPT), camera: camera(), robot: robot(), cancel: CancelToken::new() }
    }

    fn run(&self, d: &dyn Dreamer) -> Result<host_planner::dream::Dream, DreamError> {
        d.dream(&DreamRequest {
            scene_path: &self.scene,
            task: &self.task,
            camera: &self.camera,
            robot: &self.robot,
            seed: 5,
            out_dir: &self.dir.join("out"),
            cancel: &self.cancel,
        })
    }
}

#[test]
fn checks_health_then_posts_prompt_and_image_and_decodes_the_video() {
    if !ffmpeg_or_skip("checks_health_then_posts_prompt_and_image_and_decodes_the_video") {
        return;
    }
    let case = Case::new("nim-ok");
    let (mp4, video) = video_b64(&case.dir);
    let answer = json!({"b64_video": video, "upsampled_prompt": "A detailed, upsampled prompt."}).to_string();
    let server = Server::start(2, nim(200, Reply::Status(200, answer)));
    let mut c = config(&server.base);
    c.api_key_env = Some("DTN_NIM_KEY".into());
    let dreamer = CosmosHttpDreamer::with_key_lookup(c, |_| Some("nvapi-test".into())).unwrap();
    assert!(!format!("{dreamer:?}").contains("nvapi-test"));
    let dream = case.run(&dreamer).unwrap();

    let seen = server.seen();
    assert_eq!(seen.len(), 2);
    assert_eq!((seen[0].method.as_str(), seen[0].path.as_str()), ("GET", "/v1/health/ready"));
    assert_eq!((seen[1].method.as_str(), seen[1].path.as_str()), ("POST", "/v1/infer"));
    assert_eq!(seen[1].header("authorization"), Some("Bearer nvapi-test"));
    let body = seen[1].json();
    assert_eq!(body["prompt"], PROMPT);
    assert_eq!(body["seed"], 5);
    assert_eq!(body["guidance_scale"], 7.0);
    assert_eq!(body["steps"], 35);
    assert!(body.get("video_params").is_none());
    let image = body["image"].as_str().unwrap().strip_prefix("data:image/png;base64,").unwrap();
    assert_eq!(base64::engine::general_purpose::STANDARD.decode(image).unwrap(), case.scene_bytes);

    assert_eq!(std::fs::read(&dream.video).unwrap(), mp4);
    assert_eq!((dream.width, dream.height, dream.frame_count), (320, 176, 17));
    assert_eq!(dream.transform, cosmos_input_transform(1280, 704, 320, 176).unwrap());
    assert_eq!(dream.backend, "cosmos-http");
    assert_eq!(std::fs::read_to_string(case.dir.join("out/upsampled_prompt.txt")).unwrap(), "A detailed, upsampled prompt.");
}

#[test]
fn video_params_are_sent_when_asked() {
    if !ffmpeg_or_skip("video_params_are_sent_when_asked") {
        return;
    }
    let case = Case::new("nim-params");
    let (_, video) = video_b64(&case.dir);
    let server = Server::start(2, nim(200, Reply::Status(200, json!({"b64_video": video}).to_string())));
    let mut c = config(&server.base);
    c.send_video_params = true;
    c.set("frames", "93").unwrap();
    c.set("fps", "16").unwrap();
    case.run(&CosmosHttpDreamer::new(c).unwrap()).unwrap();
    let body = server.seen()[1].json();
    assert_eq!(body["video_params"], json!({"height": 176, "width": 320, "frames_count": 93, "frames_per_sec": 16}));
}

#[test]
fn the_servers_own_frame_count_and_rate_are_accepted_and_recorded() {
    if !ffmpeg_or_skip("the_servers_own_frame_count_and_rate_are_accepted_and_recorded") {
        return;
    }
    // A Predict1 NIM answers 121 frames at 24 fps by default; the dream is what the file says.
    let case = Case::new("nim-own-rate");
    let mp4 = case.dir.join("nim121.mp4");
    backend_common::make_mp4(&mp4, 320, 176, 121, 24);
    let video = base64::engine::general_purpose::STANDARD.encode(std::fs::read(&mp4).unwrap());
    let server = Server::start(2, nim(200, Reply::Status(200, json!({"b64_video": video}).to_string())));
    let mut c = config(&server.base);
    c.send_video_params = true;
    let dream = case.run(&CosmosHttpDreamer::new(c).unwrap()).unwrap();
    assert_eq!(server.seen()[1].json()["video_params"], json!({"height": 176, "width": 320}), "frames and rate left to the server");
    assert_eq!(dream.frame_count, 121);
    assert!((dream.fps - 24.0).abs() < 1e-6, "{}", dream.fps);
}

#[test]
fn prompt_upsampling_is_off_unless_asked_and_seeds_beyond_u32_are_refused() {
    if !ffmpeg_or_skip("prompt_upsampling_is_off_unless_asked_and_seeds_beyond_u32_are_refused") {
        return;
    }
    let case = Case::new("nim-upsampling");
    let (_, video) = video_b64(&case.dir);
    let server = Server::start(4, nim(200, Reply::Status(200, json!({"b64_video": video}).to_string())));
    case.run(&CosmosHttpDreamer::new(config(&server.base)).unwrap()).unwrap();
    assert_eq!(server.seen()[1].json()["prompt_upsampling"], false);
    let mut c = config(&server.base);
    c.set("prompt_upsampling", "true").unwrap();
    case.run(&CosmosHttpDreamer::new(c).unwrap()).unwrap();
    assert_eq!(server.seen()[3].json()["prompt_upsampling"], true);

    let before = server.seen().len();
    let d = CosmosHttpDreamer::new(config(&server.base)).unwrap();
    let err = d
        .dream(&DreamRequest {
            scene_path: &case.scene,
            task: &case.task,
            camera: &case.camera,
            robot: &case.robot,
            seed: u64::from(u32::MAX) + 1,
            out_dir: &case.dir.join("out2"),
            cancel: &case.cancel,
        })
        .unwrap_err();
    match &err {
        DreamError::Config { field, reason } => assert!(field == "seed" && reason.contains("4294967295"), "{err}"),
        other => panic!("expected a seed config error, got {other:?}"),
    }
    assert_eq!(server.seen().len(), before, "no request with an out-of-range seed");
}

#[test]
fn a_server_that_is_not_ready_or_not_there_is_unavailable() {
    let case = Case::new("nim-unready");
    let server = Server::start(2, nim(503, Reply::Status(200, "{}".into())));
    match case.run(&CosmosHttpDreamer::new(config(&server.base)).unwrap()) {
        Err(DreamError::ServerUnavailable { detail, .. }) => assert!(detail.contains("503"), "{detail}"),
        other => panic!("expected ServerUnavailable, got {other:?}"),
    }
    assert_eq!(server.seen().len(), 1, "no infer after a failed health check");

    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let c = config(&format!("http://127.0.0.1:{port}"));
    match case.run(&CosmosHttpDreamer::new(c).unwrap()) {
        Err(e @ DreamError::ServerUnavailable { .. }) => assert!(e.to_string().contains("BACKENDS.md")),
        other => panic!("expected ServerUnavailable, got {other:?}"),
    }
}

#[test]
fn http_errors_carry_the_servers_words() {
    let case = Case::new("nim-http");
    let detail = json!({"detail": [{"loc": ["body", "seed"], "msg": "Input should be less than or equal to 4294967295", "type": "less_than_equal"}]});
    let server = Server::start(2, nim(200, Reply::Status(422, detail.to_string())));
    match case.run(&CosmosHttpDreamer::new(config(&server.base)).unwrap()) {
        Err(DreamError::Http { status: 422, body_excerpt, .. }) => assert!(body_excerpt.contains("less than or equal"), "{body_excerpt}"),
        other => panic!("expected Http 422, got {other:?}"),
    }
    let server = Server::start(2, nim(200, Reply::Status(500, "{\"error\": \"Triton inference failed\"}".into())));
    match case.run(&CosmosHttpDreamer::new(config(&server.base)).unwrap()) {
        Err(DreamError::Http { status: 500, body_excerpt, .. }) => assert!(body_excerpt.contains("Triton")),
        other => panic!("expected Http 500, got {other:?}"),
    }
    assert_eq!(server.seen().len(), 2, "a failed generation is not retried");
}

#[test]
fn malformed_answers_are_invalid_replies() {
    let case = Case::new("nim-malformed");
    for (body, needle) in [
        ("{\"b64_video\": \"AAAA".to_string(), "not JSON"),
        (json!({"video": "AAAA"}).to_string(), "no \"b64_video\""),
        (json!({"b64_video": "this is not base64!"}).to_string(), "not valid base64"),
        (json!({"b64_video": b64(b"\x89PNG\r\n\x1a\n a picture, not a video")}).to_string(), "not an MP4"),
    ] {
        let server = Server::start(2, nim(200, Reply::Status(200, body)));
        match case.run(&CosmosHttpDreamer::new(config(&server.base)).unwrap()) {
            Err(DreamError::InvalidReply { reason, .. }) => assert!(reason.contains(needle), "{reason} lacks {needle}"),
            other => panic!("expected InvalidReply ({needle}), got {other:?}"),
        }
    }
}

#[test]
fn a_truncated_base64_video_is_refused() {
    if !ffmpeg_or_skip("a_truncated_base64_video_is_refused") {
        return;
    }
    let case = Case::new("nim-truncated");
    let (_, video) = video_b64(&case.dir);
    // Cut mid-quantum: not valid base64 at all.
    let cut = &video[..(video.len() / 2) / 4 * 4 + 2];
    let server = Server::start(2, nim(200, Reply::Status(200, json!({"b64_video": cut}).to_string())));
    match case.run(&CosmosHttpDreamer::new(config(&server.base)).unwrap()) {
        Err(DreamError::InvalidReply { reason, .. }) => assert!(reason.contains("truncated?"), "{reason}"),
        other => panic!("expected InvalidReply, got {other:?}"),
    }
    // Cut on a quantum boundary: decodes, but the MP4 is incomplete.
    let cut = &video[..(video.len() / 2) / 4 * 4];
    let server = Server::start(2, nim(200, Reply::Status(200, json!({"b64_video": cut}).to_string())));
    match case.run(&CosmosHttpDreamer::new(config(&server.base)).unwrap()) {
        Err(DreamError::BadVideo { .. }) => {}
        other => panic!("expected BadVideo, got {other:?}"),
    }
}

#[test]
fn slow_generation_times_out_and_can_be_cancelled() {
    let case = Case::new("nim-slow");
    let server = Server::start(2, nim(200, Reply::Delayed(Duration::from_secs(20), 200, "{}".into())));
    let mut c = config(&server.base);
    c.request_timeout_s = 0.5;
    match case.run(&CosmosHttpDreamer::new(c).unwrap()) {
        Err(DreamError::Timeout { timeout_s, .. }) => assert_eq!(timeout_s, 0.5),
        other => panic!("expected Timeout, got {other:?}"),
    }

    let server = Server::start(2, nim(200, Reply::Delayed(Duration::from_secs(30), 200, "{}".into())));
    let dreamer = CosmosHttpDreamer::new(config(&server.base)).unwrap();
    let token = case.cancel.clone();
    let canceller = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(300));
        token.cancel();
    });
    assert_eq!(case.run(&dreamer), Err(DreamError::Cancelled));
    canceller.join().unwrap();
}

#[test]
fn a_pixel_budget_shrinks_the_image_sent_and_the_transform_still_starts_at_the_photo() {
    if !ffmpeg_or_skip("a_pixel_budget_shrinks_the_image_sent_and_the_transform_still_starts_at_the_photo") {
        return;
    }
    let case = Case::new("nim-budget");
    std::fs::write(&case.scene, backend_common::real_png(1920, 1080)).unwrap();
    let (_, video) = video_b64(&case.dir);
    let server = Server::start(2, nim(200, Reply::Status(200, json!({"b64_video": video}).to_string())));
    let mut c = config(&server.base);
    c.set("max_pixels", "200000").unwrap();
    let dream = case.run(&CosmosHttpDreamer::new(c).unwrap()).unwrap();
    let image = server.seen()[1].json()["image"].as_str().unwrap().strip_prefix("data:image/png;base64,").unwrap().to_string();
    let sent = image::load_from_memory(&base64::engine::general_purpose::STANDARD.decode(image).unwrap()).unwrap();
    assert!(u64::from(sent.width()) * u64::from(sent.height()) <= 200_000, "{}x{}", sent.width(), sent.height());
    // Photo → frames: the shrink composed with Cosmos's cover-and-crop of the sent image, which
    // is the direct photo → frames transform up to the sent image's rounding (a pixel).
    let direct = cosmos_input_transform(1920, 1080, 320, 176).unwrap();
    let t = dream.transform;
    assert_eq!((t.width_px, t.height_px), (320, 176));
    assert!((t.scale_x - direct.scale_x).abs() * 1920.0 <= 1.0 && (t.scale_y - direct.scale_y).abs() * 1080.0 <= 1.0, "{t:?} vs {direct:?}");
    assert!(t.crop_x_px.abs_diff(direct.crop_x_px) <= 1 && t.crop_y_px.abs_diff(direct.crop_y_px) <= 1, "{t:?} vs {direct:?}");
    // Below the output resolution the budget is refused.
    let mut c = config(&server.base);
    c.set("max_pixels", "1000").unwrap();
    assert!(matches!(CosmosHttpDreamer::new(c), Err(DreamError::Config { field, .. }) if field == "max_pixels"));
}
