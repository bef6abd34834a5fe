//! Shared by the Python cross-check tests: find an interpreter with the packages a check needs.

#[path = "../../../tests/support/ci.rs"]
pub mod ci;

use std::process::Command;

/// The Python interpreter if it has `modules`; otherwise `None` after printing SKIPPED (or a
/// panic under CI, where `.ci/setup` installs them).
pub fn python_with(modules: &str) -> Option<String> {
    let py = std::env::var("PYTHON").unwrap_or_else(|_| "python3".to_string());
    let reason = match Command::new(&py).args(["-c", &format!("import {modules}")]).output() {
        Ok(o) if o.status.success() => return Some(py),
        Ok(o) => format!("`{py} -c 'import {modules}'` failed: {}", String::from_utf8_lossy(&o.stderr).trim()),
        Err(e) => format!("cannot run `{py}`: {e}"),
    };
    let msg = format!("{reason}; install with `pip install -r .ci/requirements.txt`");
    if ci::ci() {
        panic!("CI is set and the cross-check cannot run: {msg}");
    }
    println!("SKIPPED: {msg}");
    None
}
