//! The Cosmos command backend against a stand-in `examples/inference.py`
//! (tests/fixtures/cosmos-standin) that checks the spec like the real script and lays out its
//! output folder the same way, and the dream cache in front of it.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod backend_common;

use std::path::{Path, PathBuf};
use std::time::Duration;

use backend_common::{camera, png_bytes, process_gone, robot, scratch, standin_tools_or_skip, task};
use host_planner::cancel::CancelToken;
use host_planner::dream::cache::{CachedDreamer, DreamCache};
use host_planner::dream::cosmos::{CosmosCommandConfig, CosmosCommandDreamer, LogEcho};
use host_planner::dream::{cosmos_input_transform, DreamError, DreamRequest, Dreamer};

const PROMPT: &str = "The robot drives forward at 0.4 m/s, then stops 0.3 m in front of the blue box.";

fn standin() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/cosmos-standin")
}

fn config(mode: &str) -> CosmosCommandConfig {
    let mut c = CosmosCommandConfig {
        checkout: standin(),
        python: "python3".into(),
        log_echo: LogEcho::Off,
        kill_grace_s: 2.0,
        timeout_s: 300.0,
        ..CosmosCommandConfig::default()
    };
    // Small frames keep the stand-in's ffmpeg fast; the native 1280x704 path is the same code.
    c.set("resolution", "320x176").unwrap();
    c.env.insert("STANDIN_MODE".into(), mode.into());
    c.env.insert("STANDIN_PROBE".into(), "hello".into());
    c
}

struct Case {
    dir: PathBuf,
    scene: PathBuf,
    task: host_planner::refine::RefinedTask,
    camera: hw_config::CameraConfig,
    robot: hw_config::RobotConfig,
    cancel: CancelToken,
}

impl Case {
    fn new(name: &str) -> Self {
        let dir = scratch(name);
        // Upper-case extension: Cosmos's suffix check is case-sensitive, the backend must copy it.
        let scene = dir.join("Scene.PNG");
        std::fs::write(&scene, png_bytes(1920, 1080)).unwrap();
        Self { dir, scene, task: task(PROMPT), camera: camera(), robot: robot(), cancel: CancelToken::new() }
    }

    fn req(&self, seed: u64, out: &str) -> (PathBuf, u64) {
        (self.dir.join(out), seed)
    }

    fn run(&self, d: &dyn Dreamer, seed: u64, out: &str) -> Result<host_planner::dream::Dream, DreamError> {
        let (out_dir, seed) = self.req(seed, out);
        d.dream(&DreamRequest {
            scene_path: &self.scene,
            task: &self.task,
            camera: &self.camera,
            robot: &self.robot,
            seed,
            out_dir: &out_dir,
            cancel: &self.cancel,
        })
    }
}

#[test]
fn writes_the_official_spec_runs_the_script_and_collects_the_video() {
    if !standin_tools_or_skip("writes_the_official_spec_runs_the_script_and_collects_the_video") {
        return;
    }
    let case = Case::new("cosmos-ok");
    let dreamer = CosmosCommandDreamer::new(config("ok")).unwrap();
    let dream = case.run(&dreamer, 7, "out").unwrap();

    assert_eq!(dream.video, std::fs::canonicalize(case.dir.join("out")).unwrap().join("dream.mp4"));
    assert!(dream.video.is_file());
    assert_eq!((dream.width, dream.height, dream.frame_count), (320, 176, 93));
    assert!((dream.fps - 16.0).abs() < 1e-6);
    assert_eq!(dream.transform, cosmos_input_transform(1920, 1080, 320, 176).unwrap());
    assert_eq!((dream.backend.as_str(), dream.model.as_str()), ("cosmos", "Cosmos-Predict2.5/2B/post-trained"));
    assert_eq!(dream.ground_truth, None);
    assert!(!dream.from_cache);

    let work = case.dir.join("out/cosmos");
    let spec: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(work.join("spec.json")).unwrap()).unwrap();
    assert_eq!(spec["inference_type"], "image2world");
    assert_eq!(spec["name"], "dream");
    assert_eq!(spec["prompt"], PROMPT);
    assert_eq!(spec["seed"], 7);
    assert_eq!(spec["guidance"], 7);
    assert_eq!(spec["num_steps"], 35);
    assert_eq!(spec["resolution"], "176,320");
    assert!(spec["input_path"].as_str().unwrap().ends_with("cosmos/input.png"));
    // The script's own layout is there too.
    assert!(work.join("outputs/config.yaml").is_file() && work.join("outputs/dream.json").is_file());
    let args: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(work.join("outputs/standin_args.json")).unwrap()).unwrap();
    assert_eq!(args["cwd"], std::fs::canonicalize(standin()).unwrap().display().to_string());
    let argv: Vec<&str> = args["argv"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
    assert!(argv.windows(2).any(|w| w == ["--model", "2B/post-trained"]), "{argv:?}");
    assert_eq!(args["env_probe"], "hello");
    let log = std::fs::read_to_string(work.join("cosmos.log")).unwrap();
    assert!(log.contains("35/35 [") && log.contains("Saved video"), "{log}");
}

#[test]
fn a_failing_script_reports_its_log_tail() {
    if !standin_tools_or_skip("a_failing_script_reports_its_log_tail") {
        return;
    }
    let case = Case::new("cosmos-fail");
    match case.run(&CosmosCommandDreamer::new(config("fail")).unwrap(), 0, "out") {
        Err(DreamError::CommandFailed { status, log, log_tail }) => {
            assert!(status.contains('1'), "{status}");
            assert!(log_tail.contains("CUDA out of memory"), "{log_tail}");
            assert!(log.is_file());
        }
        other => panic!("expected CommandFailed, got {other:?}"),
    }
}

#[test]
fn a_blocked_prompt_is_a_missing_output_that_says_why() {
    if !standin_tools_or_skip("a_blocked_prompt_is_a_missing_output_that_says_why") {
        return;
    }
    let case = Case::new("cosmos-guardrail");
    match case.run(&CosmosCommandDreamer::new(config("guardrail")).unwrap(), 0, "out") {
        Err(DreamError::OutputMissing { expected, found, log_tail }) => {
            assert!(expected.ends_with("outputs/dream.mp4"));
            assert!(found.contains("dream.json"), "{found}");
            assert!(log_tail.contains("guardrail"), "{log_tail}");
        }
        other => panic!("expected OutputMissing, got {other:?}"),
    }
}

#[test]
fn bad_videos_are_refused() {
    if !standin_tools_or_skip("bad_videos_are_refused") {
        return;
    }
    let case = Case::new("cosmos-bad-video");
    for mode in ["wrong_size", "garbage"] {
        match case.run(&CosmosCommandDreamer::new(config(mode)).unwrap(), 0, mode) {
            Err(DreamError::BadVideo { reason, .. }) => {
                if mode == "wrong_size" {
                    assert!(reason.contains("160x88") && reason.contains("320x176"), "{reason}");
                }
            }
            other => panic!("{mode}: expected BadVideo, got {other:?}"),
        }
    }
}

fn grandchild_pid(case: &Case, out: &str) -> Option<u32> {
    let f = case.dir.join(out).join("cosmos/outputs/child.pid");
    std::fs::read_to_string(f).ok().and_then(|s| s.trim().parse().ok())
}

#[test]
fn cancelling_kills_the_whole_process_group() {
    if !standin_tools_or_skip("cancelling_kills_the_whole_process_group") {
        return;
    }
    let case = Case::new("cosmos-cancel");
    let dreamer = CosmosCommandDreamer::new(config("hang")).unwrap();
    let token = case.cancel.clone();
    let pid_file = case.dir.join("out/cosmos/outputs/child.pid");
    let canceller = std::thread::spawn(move || {
        // Cancel once the script is running its (grand)child, or after a generous wait.
        for _ in 0..600 {
            if pid_file.is_file() {
                break;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        token.cancel();
    });
    assert_eq!(case.run(&dreamer, 0, "out"), Err(DreamError::Cancelled));
    canceller.join().unwrap();
    let pid = grandchild_pid(&case, "out").expect("the stand-in started its child");
    assert!(process_gone(pid, Duration::from_secs(20)), "grandchild {pid} survived the cancellation");
}

#[test]
fn a_run_past_the_timeout_is_stopped() {
    if !standin_tools_or_skip("a_run_past_the_timeout_is_stopped") {
        return;
    }
    let case = Case::new("cosmos-timeout");
    let mut c = config("hang");
    c.timeout_s = 3.0;
    match case.run(&CosmosCommandDreamer::new(c).unwrap(), 0, "out") {
        Err(DreamError::Timeout { timeout_s, what }) => {
            assert_eq!(timeout_s, 3.0);
            assert!(what.contains("inference.py"), "{what}");
        }
        other => panic!("expected Timeout, got {other:?}"),
    }
    if let Some(pid) = grandchild_pid(&case, "out") {
        assert!(process_gone(pid, Duration::from_secs(20)), "grandchild {pid} survived the timeout");
    }
}

#[test]
fn missing_checkout_script_or_program_are_named() {
    let case = Case::new("cosmos-missing");
    let mut c = config("ok");
    c.checkout = case.dir.join("no-such-checkout");
    match case.run(&CosmosCommandDreamer::new(c).unwrap(), 0, "out") {
        Err(e @ DreamError::MissingCheckout { .. }) => assert!(e.to_string().contains("no-such-checkout"), "{e}"),
        other => panic!("expected MissingCheckout, got {other:?}"),
    }
    let mut c = config("ok");
    c.checkout = case.dir.clone(); // a folder, but no examples/inference.py
    match case.run(&CosmosCommandDreamer::new(c).unwrap(), 0, "out") {
        Err(DreamError::MissingCheckout { reason, .. }) => assert!(reason.contains("examples/inference.py"), "{reason}"),
        other => panic!("expected MissingCheckout, got {other:?}"),
    }
    let mut c = config("ok");
    c.python = "/nonexistent/bin/python-dtn".into();
    match case.run(&CosmosCommandDreamer::new(c).unwrap(), 0, "out") {
        Err(DreamError::CommandNotFound { program, .. }) => assert_eq!(program, "/nonexistent/bin/python-dtn"),
        other => panic!("expected CommandNotFound, got {other:?}"),
    }
    // A scene that is not an image never reaches the command.
    std::fs::write(&case.scene, b"not an image").unwrap();
    assert!(matches!(case.run(&CosmosCommandDreamer::new(config("ok")).unwrap(), 0, "out"), Err(DreamError::Scene { .. })));
}

#[test]
fn the_cache_serves_a_repeat_without_running_the_model() {
    if !standin_tools_or_skip("the_cache_serves_a_repeat_without_running_the_model") {
        return;
    }
    let case = Case::new("cosmos-cache");
    let cache = DreamCache::new(case.dir.join("cache"));
    let first = CachedDreamer::new(CosmosCommandDreamer::new(config("ok")).unwrap(), cache.clone(), false);
    let a = case.run(&first, 11, "run1").unwrap();
    assert!(!a.from_cache);

    // Same request again, with a model that would fail if it ran: served from the cache.
    let broken = CachedDreamer::new(CosmosCommandDreamer::new(config("fail")).unwrap(), cache.clone(), false);
    let b = case.run(&broken, 11, "run2").unwrap();
    assert!(b.from_cache);
    assert_eq!(b.video, case.dir.join("run2/dream.mp4"));
    assert_eq!(std::fs::read(&b.video).unwrap(), std::fs::read(&a.video).unwrap());
    assert_eq!((b.width, b.height, b.frame_count, b.transform), (a.width, a.height, a.frame_count, a.transform));
    assert!(!case.dir.join("run2/cosmos").exists(), "the model ran on a cache hit");

    // Another seed, or no_cache, must run the (broken) model.
    assert!(matches!(case.run(&broken, 12, "run3"), Err(DreamError::CommandFailed { .. })));
    let forced = CachedDreamer::new(CosmosCommandDreamer::new(config("fail")).unwrap(), cache.clone(), true);
    assert!(matches!(case.run(&forced, 11, "run4"), Err(DreamError::CommandFailed { .. })));
    // Other generation settings are another key.
    let mut c = config("fail");
    c.set("num_steps", "10").unwrap();
    let other = CachedDreamer::new(CosmosCommandDreamer::new(c).unwrap(), cache, false);
    assert!(matches!(case.run(&other, 11, "run5"), Err(DreamError::CommandFailed { .. })));
}

#[test]
fn a_prepared_video_can_be_served_through_the_stand_in() {
    if !standin_tools_or_skip("a_prepared_video_can_be_served_through_the_stand_in") {
        return;
    }
    let case = Case::new("cosmos-served");
    let prepared = case.dir.join("prepared.mp4");
    backend_common::make_mp4(&prepared, 320, 176, 20, 16);
    let mut c = config("ok");
    c.env.insert("STANDIN_VIDEO".into(), prepared.display().to_string());
    let dream = case.run(&CosmosCommandDreamer::new(c).unwrap(), 0, "out").unwrap();
    assert_eq!(std::fs::read(&dream.video).unwrap(), std::fs::read(&prepared).unwrap());
    assert_eq!(dream.frame_count, 20);
}

#[test]
fn non_rgb_scenes_reach_cosmos_as_8_bit_rgb() {
    if !standin_tools_or_skip("non_rgb_scenes_reach_cosmos_as_8_bit_rgb") {
        return;
    }
    // The stand-in fails like the real script would on 4 or 1 channels (it does not convert).
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/scenes");
    let rgba = {
        let img = image::RgbaImage::from_pixel(64, 48, image::Rgba([200, 30, 30, 128]));
        let mut v = Vec::new();
        img.write_to(&mut std::io::Cursor::new(&mut v), image::ImageFormat::Png).unwrap();
        v
    };
    let cases: [(&str, Vec<u8>); 3] =
        [("scene.png", rgba), ("palette.png", std::fs::read(fixtures.join("palette.png")).unwrap()), ("cmyk.jpg", std::fs::read(fixtures.join("cmyk.jpg")).unwrap())];
    for (i, (name, bytes)) in cases.into_iter().enumerate() {
        let mut case = Case::new(&format!("cosmos-rgb-{i}"));
        case.scene = case.dir.join(name);
        std::fs::write(&case.scene, &bytes).unwrap();
        let dream = case.run(&CosmosCommandDreamer::new(config("ok")).unwrap(), 0, "out").unwrap_or_else(|e| panic!("{name}: {e}"));
        let input = std::fs::read(case.dir.join("out/cosmos/input.png")).unwrap();
        assert_eq!((input[24], input[25]), (8, 2), "{name}: the input Cosmos gets is an 8-bit RGB PNG");
        // The photo keeps its size, so the recorded transform is the one from the photo.
        assert_eq!(dream.transform, cosmos_input_transform(64, 48, 320, 176).unwrap());
    }
}

#[test]
fn a_checkout_of_another_cosmos_version_is_refused_before_anything_runs() {
    let case = Case::new("cosmos-version");
    let checkout = case.dir.join("cosmos-predict2.5");
    std::fs::create_dir_all(checkout.join("examples")).unwrap();
    std::fs::copy(standin().join("examples/inference.py"), checkout.join("examples/inference.py")).unwrap();
    let mut c = config("ok");
    c.checkout = checkout.clone();
    let expect_refusal = |c: &CosmosCommandConfig, found: &str| match case.run(&CosmosCommandDreamer::new(c.clone()).unwrap(), 0, "out") {
        Err(e @ DreamError::CheckoutVersion { .. }) => {
            let text = e.to_string();
            assert!(text.contains(found) && text.contains("1.3.1 or later") && text.contains("version_check=false"), "{text}");
        }
        other => panic!("expected CheckoutVersion ({found}), got {other:?}"),
    };
    // No version file at all.
    expect_refusal(&c, "unknown");
    // The first release: a static version in pyproject.toml, positional arguments.
    std::fs::write(checkout.join("pyproject.toml"), "[project]\nname = \"cosmos-predict2\"\nversion = \"1.0.9\"\n").unwrap();
    expect_refusal(&c, "1.0.9");
    // A later release below the supported one.
    std::fs::create_dir_all(checkout.join("cosmos_predict2")).unwrap();
    std::fs::write(checkout.join("cosmos_predict2/__about__.py"), "__version__ = \"1.2.0\"\n").unwrap();
    expect_refusal(&c, "1.2.0");
    assert!(!case.dir.join("out/cosmos/spec.json").exists(), "nothing was written or run");
    // Supported: runs.
    std::fs::write(checkout.join("cosmos_predict2/__about__.py"), "__version__ = \"1.3.1\"\n").unwrap();
    assert_eq!(host_planner::dream::cosmos::checkout_version(&checkout), Ok((1, 3, 1)));
    if standin_tools_or_skip("a_checkout_of_another_cosmos_version_is_refused_before_anything_runs") {
        case.run(&CosmosCommandDreamer::new(c.clone()).unwrap(), 0, "out").unwrap();
        // And the check can be switched off for a checkout one knows.
        std::fs::write(checkout.join("cosmos_predict2/__about__.py"), "__version__ = \"1.0.0\"\n").unwrap();
        c.set("version_check", "false").unwrap();
        case.run(&CosmosCommandDreamer::new(c).unwrap(), 0, "out2").unwrap();
    }
}
