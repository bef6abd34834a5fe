//! The crate boundaries of the README's Layout section, checked on the real dependency graph (`cargo tree`):
//! shared-types ← hw-config ← {host-planner, robot-runtime} ← tests, and the robot binary never
//! links ONNX, video or HTTP code.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code

use std::collections::BTreeSet;
use std::path::Path;
use std::process::Command;

/// Every package `package` depends on (normal and build dependencies, all features it enables).
fn deps(package: &str, extra: &[&str]) -> BTreeSet<String> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR")).join("../Cargo.toml");
    let out = Command::new(cargo)
        .args(["tree", "--manifest-path"])
        .arg(&manifest)
        .args(["-p", package, "-e", "normal,build", "--prefix", "none", "--format", "{p}"])
        .args(extra)
        .output()
        .expect("run cargo tree");
    assert!(out.status.success(), "cargo tree -p {package} failed: {}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    text.lines()
        .filter_map(|l| l.split_whitespace().next())
        .map(str::to_string)
        .collect()
}

fn assert_none(package: &str, found: &BTreeSet<String>, forbidden: &[&str]) {
    let bad: Vec<&String> = found
        .iter()
        .filter(|d| forbidden.iter().any(|f| d == f || (f.ends_with('*') && d.starts_with(&f[..f.len() - 1]))))
        .collect();
    assert!(bad.is_empty(), "{package} must not depend on {bad:?}");
}

/// ONNX, video and HTTP crates: host-only.
const HOST_ONLY: &[&str] = &[
    "ort", "ort-sys", "tract-*", "ndarray", "ffmpeg-next", "ffmpeg-sys-next", "openh264*", "image",
    "reqwest", "hyper", "ureq", "http", "h2", "isahc", "curl", "curl-sys", "host-planner",
];

#[test]
fn robot_runtime_links_no_onnx_video_or_http_code() {
    let d = deps("robot-runtime", &[]);
    // The check must see the real graph: the runtime's own core dependencies are there.
    for must in ["shared-types", "hw-config", "iceoryx2", "socketcan", "tokio"] {
        assert!(d.contains(must), "expected robot-runtime to depend on {must}; got {d:?}");
    }
    assert_none("robot-runtime", &d, HOST_ONLY);
}

#[test]
fn shared_types_and_hw_config_stay_light() {
    let st = deps("shared-types", &["--no-default-features"]);
    assert!(st.contains("postcard") && st.contains("hmac"), "{st:?}");
    assert_none("shared-types", &st, &["tokio", "iceoryx2", "nalgebra", "hw-config", "robot-runtime", "host-planner"]);
    assert_none("shared-types", &st, HOST_ONLY);

    let hw = deps("hw-config", &[]);
    assert!(hw.contains("shared-types") && hw.contains("toml"), "{hw:?}");
    assert_none("hw-config", &hw, &["tokio", "iceoryx2", "socketcan", "nalgebra", "robot-runtime", "host-planner"]);
    assert_none("hw-config", &hw, HOST_ONLY);
}

#[test]
fn host_planner_does_not_depend_on_the_robot_runtime() {
    let d = deps("host-planner", &[]);
    assert!(d.contains("shared-types") && d.contains("hw-config"), "{d:?}");
    assert_none("host-planner", &d, &["robot-runtime", "iceoryx2", "socketcan"]);
}

#[test]
fn dds_is_only_behind_features() {
    // The runtime's go2 / ros2-bridge features, the planner's ros2 feature (`send --ros2`).
    assert!(deps("robot-runtime", &[]).contains("rustdds"), "the default runtime has the Go2 driver");
    assert_none("robot-runtime (--no-default-features)", &deps("robot-runtime", &["--no-default-features"]), &["rustdds", "netdev"]);
    assert!(deps("host-planner", &[]).contains("rustdds"), "the default planner has send --ros2");
    assert_none("host-planner (--no-default-features)", &deps("host-planner", &["--no-default-features"]), &["rustdds", "netdev"]);
    assert_none("hw-config", &deps("hw-config", &[]), &["rustdds", "netdev"]);
}
