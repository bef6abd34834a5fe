//! The optional VLM judge (`plan --judge openai`) against a local scripted OpenAI-compatible
//! server standing in for the VLM: the request carries the dream's contact sheet and the verdict
//! schema; a "fail" verdict rejects a dream the geometric checks passed (exit 11, the judge's
//! reason in report.json), a "pass" keeps it; a server that gives no verdict rejects it too.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod backend_common;

use std::path::{Path, PathBuf};
use std::process::Command;

use backend_common::{ci, Reply, Server};
use serde_json::{json, Value};

fn example(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("examples").join(name)
}

fn completion(content: &str) -> String {
    json!({
        "id": "chatcmpl-1", "object": "chat.completion", "created": 1, "model": "judge-standin",
        "choices": [{"index": 0, "message": {"role": "assistant", "content": content}, "finish_reason": "stop"}]
    })
    .to_string()
}

/// `dreamtonav plan` on ugv-red-blue with the judge at `base`: (exit code, report.json, stderr).
fn plan_with_judge(base: &str, out: &Path) -> (i32, Value, String) {
    let d = example("ugv-red-blue");
    let o = Command::new(env!("CARGO_BIN_EXE_dreamtonav"))
        .args(["plan", "--no-video", "--no-cache", "--prompt", "drive to the blue box", "--image"])
        .arg(d.join("scene.png"))
        .arg("--robot")
        .arg(d.join("robot.toml"))
        .arg("--camera")
        .arg(d.join("camera.toml"))
        .args(["--judge", "openai", "--judge-opt", &format!("base_url={base}/v1"), "--judge-opt", "model=judge-standin", "--judge-opt", "retries=1", "--judge-opt", "backoff_s=0.01"])
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    let report = std::fs::read_to_string(out.join("report.json")).ok().and_then(|t| serde_json::from_str(&t).ok()).unwrap_or(Value::Null);
    (o.status.code().unwrap_or(-1), report, String::from_utf8_lossy(&o.stderr).into_owned())
}

fn judge_check(report: &Value) -> Value {
    report["verification"]["checks"].as_array().and_then(|c| c.iter().find(|c| c["check"] == "judge").cloned()).unwrap_or(Value::Null)
}

fn tools_missing() -> Option<String> {
    if let Err(e) = host_planner::detect::runtime::find_onnxruntime(None) {
        return Some(e.to_string());
    }
    if Command::new("ffmpeg").arg("-version").output().is_err() {
        return Some("ffmpeg is not installed".into());
    }
    None
}

#[test]
fn the_judge_sees_the_contact_sheet_and_its_verdict_counts() {
    if let Some(why) = tools_missing() {
        assert!(!ci::ci(), "{why}");
        println!("SKIPPED: {why}");
        return;
    }
    let base = std::env::temp_dir().join(format!("dtn-dream-judge-{}", std::process::id()));
    // A judge that says no: the dream the geometric checks accept is rejected, with its reason.
    let server = Server::start(1, |_, _| Reply::Status(200, completion(r#"{"pass": false, "reason": "the robot stops short of the blue box"}"#)));
    let (code, report, err) = plan_with_judge(&server.base, &base.join("no"));
    println!("JUDGE no: exit {code}; {}", judge_check(&report));
    assert_eq!(code, 11, "{err}");
    let c = judge_check(&report);
    assert_eq!(c["passed"], false, "{c}");
    assert!(c["detail"].as_str().unwrap().contains("stops short of the blue box"), "{c}");
    assert!(!base.join("no").join("plan.json").exists() && base.join("no").join("rejected").join("plan.json").is_file());
    // What it was asked: the contact sheet as a PNG data URL, the command, the verdict schema.
    let seen = server.seen();
    assert_eq!(seen.len(), 1);
    let body = seen[0].json();
    assert_eq!(seen[0].path, "/v1/chat/completions");
    assert_eq!(body["model"], "judge-standin");
    assert_eq!(body["response_format"]["json_schema"]["name"], "dream_verdict");
    assert_eq!(body["response_format"]["json_schema"]["schema"], host_planner::verify::judge::judge_schema());
    let user = &body["messages"][1]["content"];
    let url = user[0]["image_url"]["url"].as_str().unwrap();
    assert!(url.starts_with("data:image/png;base64,"), "{}", &url[..40.min(url.len())]);
    assert!(user[1]["text"].as_str().unwrap().contains("Command: drive to the blue box"));
    drop(server);

    // A judge that says yes: the plan is written as usual, the judge's check passed.
    let server = Server::start(1, |_, _| Reply::Status(200, completion(r#"{"pass": true, "reason": "it drives to the blue box and stops"}"#)));
    let (code, report, err) = plan_with_judge(&server.base, &base.join("yes"));
    println!("JUDGE yes: exit {code}; {}", judge_check(&report));
    assert_eq!(code, 0, "{err}");
    assert_eq!(judge_check(&report)["passed"], true);
    assert!(base.join("yes").join("plan.json").is_file());
    drop(server);

    // A judge that never answers usefully: no verdict, no plan.
    let server = Server::start(2, |_, _| Reply::Status(500, "{\"error\": \"overloaded\"}".into()));
    let (code, report, err) = plan_with_judge(&server.base, &base.join("down"));
    println!("JUDGE down: exit {code}; {}", judge_check(&report));
    assert_eq!(code, 11, "{err}");
    assert!(judge_check(&report)["detail"].as_str().unwrap().contains("gave no verdict"), "{report}");
    drop(server);

    // A wrong judge name is the user's error, before anything runs.
    let d = example("ugv-red-blue");
    let o = Command::new(env!("CARGO_BIN_EXE_dreamtonav"))
        .args(["plan", "--prompt", "drive to the blue box", "--image"])
        .arg(d.join("scene.png"))
        .arg("--robot")
        .arg(d.join("robot.toml"))
        .arg("--camera")
        .arg(d.join("camera.toml"))
        .args(["--judge", "gpt", "--out"])
        .arg(base.join("bad"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(3), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--judge gpt: unknown judge"), "{}", String::from_utf8_lossy(&o.stderr));
    let _ = std::fs::remove_dir_all(&base);
}
