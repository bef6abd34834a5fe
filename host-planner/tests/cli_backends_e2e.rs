//! `dreamtonav plan --refiner openai --dreamer cosmos` end to end, through the real binary,
//! against the suite's stand-ins: a scripted OpenAI-compatible VLM server on 127.0.0.1 (it checks
//! the request: the scene as a data URL, the JSON schema in `response_format`) and the Cosmos
//! stand-in checkout (`tests/fixtures/cosmos-standin`), which validates the official spec and
//! lays out its output folder like `examples/inference.py`, serving a video the built-in dreamer
//! made of the same scene. The rest is the real pipeline: detection, camera motion, trajectory,
//! plan and outputs.
//!
//! Needs python3, ffmpeg, ONNX Runtime and the shipped model: without them it prints
//! `SKIPPED: …` and passes, and under CI (`CI` set, and not empty, `0` or `false`) it fails.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code


mod backend_common;

use std::path::{Path, PathBuf};
use std::process::Command;

use backend_common::{Reply, Server};
use serde_json::{json, Value};

/// Exit code for a missing ffmpeg / ONNX Runtime / model (`pipeline::exit_code`).
const MISSING_DEPENDENCY: i32 = 5;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_dreamtonav"))
}

fn example(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("examples").join(name)
}

fn skip_or_fail(test: &str, why: &str) {
    assert!(!backend_common::ci::ci(), "{test}: {why} (required in CI)");
    println!("SKIPPED: {test}: {why}");
}

/// What a VLM following the schema answers for "drive to the blue box" on the ugv-red-blue scene
/// (pixels of that 1280x704 image).
fn vlm_reply() -> String {
    let task = json!({
        "prompt": "The robot drives forward at 0.4 m/s, turning right by 20°, then stops 0.3 m in front of the blue box.",
        "target": {"label": "blue box", "colour": "blue", "shape": "box", "image_px": [838, 140], "bbox_px": [790, 58, 887, 160]},
        "avoid": [],
        "clearance_m": 0.2,
        "speed_m_s": 0.4,
        "stop_distance_m": 0.3,
        "turn": "right",
        "turn_deg": 20,
        "grounding": [
            {"role": "robot", "label": "robot", "colour": "yellow", "shape": null, "image_px": [640, 500], "bbox_px": [533, 395, 748, 598]},
            {"role": "target", "label": "blue box", "colour": "blue", "shape": "box", "image_px": [838, 140], "bbox_px": null}
        ]
    });
    json!({
        "id": "chatcmpl-e2e", "object": "chat.completion", "created": 1, "model": "Qwen/Qwen2.5-VL-7B-Instruct",
        "choices": [{"index": 0, "message": {"role": "assistant", "content": task.to_string()}, "finish_reason": "stop"}],
        "usage": {"prompt_tokens": 1000, "completion_tokens": 120, "total_tokens": 1120}
    })
    .to_string()
}

#[test]
fn plan_with_the_openai_refiner_and_the_cosmos_dreamer_runs_end_to_end() {
    let test = "plan --refiner openai --dreamer cosmos";
    if !backend_common::standin_tools_or_skip(test) {
        return;
    }
    let scratch = backend_common::scratch("cli-e2e");
    let ex = example("ugv-red-blue");

    // 1. A video of the scene for the Cosmos stand-in to serve: the built-in dreamer's.
    let demo = bin().args(["demo", "--example", "ugv-red-blue", "--out"]).arg(scratch.join("demo")).output().unwrap();
    if demo.status.code() == Some(MISSING_DEPENDENCY) {
        return skip_or_fail(test, &format!("demo could not run: {}", String::from_utf8_lossy(&demo.stderr).trim()));
    }
    assert!(demo.status.success(), "demo failed: {}", String::from_utf8_lossy(&demo.stderr));
    let prepared = scratch.join("demo/dream/dream.mp4");
    assert!(prepared.is_file(), "{} missing", prepared.display());

    // 2. The scripted VLM server, and the plan through both model backends.
    let server = Server::start(4, |_, _| Reply::Status(200, vlm_reply()));
    let standin = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/cosmos-standin");
    let out_dir = scratch.join("out");
    let out = bin()
        .arg("plan")
        .arg("--image")
        .arg(ex.join("scene.png"))
        .args(["--prompt", "drive to the blue box"])
        .arg("--robot")
        .arg(ex.join("robot.toml"))
        .arg("--camera")
        .arg(ex.join("camera.toml"))
        .args(["--refiner", "openai", "--refiner-opt"])
        .arg(format!("base_url={}/v1", server.base))
        .args(["--dreamer", "cosmos", "--dreamer-opt"])
        .arg(format!("checkout={}", standin.display()))
        .args(["--dreamer-opt", "python=python3", "--dreamer-opt", "log_echo=off", "--dreamer-opt"])
        .arg(format!("env=STANDIN_VIDEO={}", prepared.display()))
        .arg("--no-cache")
        .arg("--out")
        .arg(&out_dir)
        .arg("--json")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "plan failed ({:?}):\n{stdout}\n{stderr}", out.status.code());

    // The VLM was asked properly: one chat completion with the scene and the schema.
    let seen = server.seen();
    assert_eq!(seen.len(), 1, "requests: {:?}", seen.iter().map(|s| &s.path).collect::<Vec<_>>());
    assert_eq!(seen[0].path, "/v1/chat/completions");
    let body = seen[0].json();
    assert_eq!(body["response_format"]["type"], "json_schema", "{body}");
    let text = body.to_string();
    assert!(text.contains("data:image/png;base64,"), "the scene travels as a data URL");

    // Cosmos was run through its official spec, and the plan came out of the real pipeline.
    let spec: Value = serde_json::from_str(&std::fs::read_to_string(out_dir.join("dream/cosmos/spec.json")).unwrap()).unwrap();
    assert_eq!(spec["inference_type"], "image2world", "{spec}");
    assert!(spec["prompt"].as_str().unwrap().contains("blue box"), "{spec}");
    let plan: Value = serde_json::from_str(&std::fs::read_to_string(out_dir.join("plan.json")).unwrap()).unwrap();
    let report: Value = serde_json::from_str(&std::fs::read_to_string(out_dir.join("report.json")).unwrap()).unwrap();
    assert!(plan.to_string().contains("waypoints"), "{plan}");
    let report_text = report.to_string();
    assert!(report_text.contains("cosmos") && report_text.contains("openai"), "backends recorded: {report_text}");
    // How the VLM was asked is in the report: the response format that answered, and the scene
    // it saw (this 1280x704 RGB PNG within the pixel budget goes as it is).
    let provenance = &report["task"]["provenance"];
    assert_eq!(provenance["structured_output"]["used"], "json_schema", "{provenance}");
    assert_eq!(provenance["structured_output"]["refused"], json!([]), "{provenance}");
    assert_eq!((provenance["scene_input"]["sent_width"].as_u64(), provenance["scene_input"]["converted"].as_bool()), (Some(1280), Some(false)), "{provenance}");
    for f in ["plan.bin", "trajectory.csv", "overlay.png", "plot.png", "annotated.mp4"] {
        assert!(out_dir.join(f).is_file(), "{f} missing");
    }
}
