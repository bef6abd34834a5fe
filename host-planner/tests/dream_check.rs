//! The dream check end to end through the real binary: `dreamtonav plan` with the built-in
//! dreamer's fault modes. A good dream of each example is accepted; each fault is rejected by
//! the check meant for it (exit 11, the plan under `rejected/`, refused by `send`); `--dreams 3`
//! with the first two dreams bad ends with the third and lists all three.
//!
//! Needs ONNX Runtime and ffmpeg (installed by `.ci/setup`): without them the test prints
//! "SKIPPED: ..." and passes, unless CI is set.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "../../tests/support/ci.rs"]
mod ci;

use std::path::{Path, PathBuf};
use std::process::Command;

fn example(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("examples").join(name)
}

fn first_command(name: &str) -> String {
    std::fs::read_to_string(example(name).join("commands.txt"))
        .unwrap()
        .lines()
        .map(str::trim)
        .find(|l| !l.is_empty() && !l.starts_with('#'))
        .unwrap()
        .to_string()
}

/// `dreamtonav plan` on an example with extra arguments; (exit code, report.json or candidates.json).
fn plan(name: &str, out: &Path, extra: &[&str]) -> (i32, serde_json::Value) {
    let _ = std::fs::remove_dir_all(out);
    let d = example(name);
    let o = Command::new(env!("CARGO_BIN_EXE_dreamtonav"))
        .args(["plan", "--no-video", "--no-cache", "--prompt", &first_command(name), "--image"])
        .arg(d.join("scene.png"))
        .arg("--robot")
        .arg(d.join("robot.toml"))
        .arg("--camera")
        .arg(d.join("camera.toml"))
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap();
    let code = o.status.code().unwrap_or(-1);
    let report = std::fs::read_to_string(out.join("report.json")).ok().and_then(|t| serde_json::from_str(&t).ok());
    let report = report.unwrap_or_else(|| panic!("{name} {extra:?}: no report.json (exit {code}): {}", String::from_utf8_lossy(&o.stderr)));
    (code, report)
}

fn failed_checks(report: &serde_json::Value) -> Vec<String> {
    report["verification"]["checks"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| c["passed"] == false)
        .map(|c| c["check"].as_str().unwrap().to_string())
        .collect()
}

fn tools_missing() -> Option<String> {
    let ort = host_planner::detect::runtime::find_onnxruntime(None);
    if let Err(e) = ort {
        return Some(e.to_string());
    }
    if Command::new("ffmpeg").arg("-version").output().is_err() {
        return Some("ffmpeg is not installed".into());
    }
    None
}

#[test]
fn good_dreams_pass_and_every_fault_is_rejected_by_its_check() {
    if let Some(why) = tools_missing() {
        assert!(!ci::ci(), "{why}");
        println!("SKIPPED: {why}");
        return;
    }
    let base = std::env::temp_dir().join(format!("dtn-dream-check-{}", std::process::id()));
    let mut table = Vec::new();
    for name in ["ugv-red-blue", "ugv-cylinder", "quadruped-obstacles"] {
        let (code, r) = plan(name, &base.join(name), &[]);
        let failed = failed_checks(&r);
        println!("DREAM-CHECK good {name}: exit {code}, failed {failed:?}");
        assert_eq!((code, failed.len()), (0, 0), "{name}: a good dream was rejected: {}", r["verification"]);
        assert!(base.join(name).join("plan.json").is_file());
    }
    // fault → the check meant to catch it. The scenes: through-obstacle needs something in the
    // way (the quadruped's obstacle course), wrong-object a second object.
    let cases = [
        ("stop-short", "ugv-red-blue", "ends_at_goal"),
        ("wrong-object", "ugv-red-blue", "ends_at_goal"),
        ("through-obstacle", "ugv-cylinder", "no_collision"),
        ("teleport", "ugv-cylinder", "teleport"),
        ("grow", "ugv-cylinder", "apparent_size"),
        ("shake", "ugv-red-blue", "scene_still"),
        ("vanish", "ugv-cylinder", "longest_gap"),
        // (On ugv-red-blue the camera-motion fit follows the sliding red box, the floor having
        // few features of its own, and fit_residual rejects it instead.)
        ("slide", "quadruped-obstacles", "static_objects"),
    ];
    for (fault, name, check) in cases {
        let out = base.join(format!("{fault}-{name}"));
        let (code, r) = plan(name, &out, &["--dreamer-opt", &format!("fault={fault}")]);
        let failed = failed_checks(&r);
        println!("DREAM-CHECK fault {fault} on {name}: exit {code}, failed {failed:?}");
        table.push((fault, failed.clone()));
        assert_eq!(code, 11, "{fault}: {}", r["verification"]);
        assert!(failed.iter().any(|f| f == check), "{fault}: expected {check} to fail, failed {failed:?}");
        assert!(!out.join("plan.json").exists() && out.join("rejected").join("plan.json").is_file());
        // send refuses the rejected plan before connecting anywhere.
        let key = out.join("k.key");
        hw_config::key::write_key_file(&key, &hw_config::key::random_key_hex().unwrap()).unwrap();
        let s = Command::new(env!("CARGO_BIN_EXE_dreamtonav"))
            .args(["send", "--robot", "127.0.0.1:9", "--key"])
            .arg(&key)
            .arg(out.join("rejected").join("plan.json"))
            .output()
            .unwrap();
        assert_eq!(s.status.code(), Some(3), "send of a rejected plan: {}", String::from_utf8_lossy(&s.stderr));
        assert!(String::from_utf8_lossy(&s.stderr).contains("rejected"), "{}", String::from_utf8_lossy(&s.stderr));
    }
    // Best of three: the first two dreams (seeds 0 and 1) teleport, the third is good.
    let out = base.join("best-of-3");
    let (code, r) = plan("ugv-cylinder", &out, &["--dreams", "3", "--dreamer-opt", "fault=teleport", "--dreamer-opt", "fault-seeds=0,1"]);
    let c = r["candidates"].as_array().unwrap();
    println!("DREAM-CHECK best of 3: exit {code}, candidates {c:?}");
    assert_eq!(code, 0, "{r}");
    assert_eq!(c.len(), 3);
    assert_eq!((c[0]["accepted"].as_bool(), c[1]["accepted"].as_bool(), c[2]["accepted"].as_bool()), (Some(false), Some(false), Some(true)));
    assert_eq!(c[2]["seed"], 2);
    assert!(out.join("plan.json").is_file() && out.join("candidates").join("0").join("rejected").join("plan.json").is_file());
    // The same on two dream servers in parallel: the choice is still the lowest accepted
    // candidate (seed 2), whichever server was faster, and each candidate names its server.
    let out = base.join("two-servers");
    let (code, r) = plan(
        "ugv-cylinder",
        &out,
        &["--dreams", "4", "--dream-server", "a", "--dream-server", "b", "--dreamer-opt", "fault=teleport", "--dreamer-opt", "fault-seeds=0,1"],
    );
    let c = r["candidates"].as_array().unwrap();
    println!("DREAM-CHECK two servers: exit {code}, candidates {c:?}");
    assert_eq!(code, 0, "{r}");
    assert!(c.len() >= 3, "{c:?}");
    let chosen: Vec<&serde_json::Value> = c.iter().filter(|x| x["folder"] == out.display().to_string()).collect();
    assert_eq!(chosen.len(), 1, "{c:?}");
    assert_eq!(chosen[0]["seed"], 2);
    let servers: std::collections::BTreeSet<&str> = c.iter().map(|x| x["server"].as_str().unwrap()).collect();
    assert_eq!(servers, ["a", "b"].into_iter().collect(), "{c:?}");
    // A server spec without a label is refused before anything is dreamt.
    let o = Command::new(env!("CARGO_BIN_EXE_dreamtonav"))
        .args(["plan", "--prompt", "drive to the blue box", "--image"])
        .arg(example("ugv-cylinder").join("scene.png"))
        .arg("--robot")
        .arg(example("ugv-cylinder").join("robot.toml"))
        .arg("--camera")
        .arg(example("ugv-cylinder").join("camera.toml"))
        .args(["--dream-server", ":base_url=http://x", "--out"])
        .arg(base.join("bad-server"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(3), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--dream-server"), "{}", String::from_utf8_lossy(&o.stderr));
    let _ = std::fs::remove_dir_all(&base);
}
