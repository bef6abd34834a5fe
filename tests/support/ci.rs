//! The one CI check of the workspace's tests. Each test crate that needs it includes this file
//! by path (`#[path = "…/tests/support/ci.rs"] mod ci;`), so the rule is written once:
//! a test that needs something the machine may lack (ffmpeg, ONNX Runtime, vcan, Python
//! packages, systemd-analyze) prints `SKIPPED: <reason>` and passes on a developer's machine, and
//! fails under CI, where `.ci/setup` installs everything.

/// Whether this run is under CI: the `CI` environment variable is set to anything but empty,
/// `0` or `false` (so `CI=0` and `CI=` mean "not CI", as most CI tools read it).
pub fn ci() -> bool {
    std::env::var("CI").is_ok_and(|v| {
        let v = v.trim();
        !v.is_empty() && v != "0" && !v.eq_ignore_ascii_case("false")
    })
}
