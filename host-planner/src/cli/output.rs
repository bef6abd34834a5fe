//! What the pipeline subcommands print: progress on stderr (a line per stage, updated in place
//! on a terminal), the outcome on stdout (text, or one JSON object with `--json`), and errors
//! with their exit code ([`host_planner::pipeline::exit_code`]).

use std::io::{IsTerminal, Write};
use std::path::Path;
use std::process::ExitCode;

use host_planner::cancel::CancelToken;
use host_planner::pipeline::ExtractOutcome;
use serde_json::json;

/// Progress of the extraction's stages on stderr.
pub struct Progress {
    tty: bool,
    last: String,
}

impl Progress {
    /// A bar on a terminal (not with `--json`), else a line per stage.
    pub fn new(json: bool) -> Self {
        Self { tty: std::io::stderr().is_terminal() && !json, last: String::new() }
    }

    /// `done` of `total` of `stage`.
    pub fn stage(&mut self, stage: &str, done: u64, total: u64) {
        let mut e = std::io::stderr();
        if self.tty {
            let width = 30usize;
            let filled = if total > 0 { (done as usize * width / total as usize).min(width) } else { 0 };
            let _ = write!(e, "\r{stage:<24} [{}{}] {done}/{total}", "#".repeat(filled), "-".repeat(width - filled));
            if done >= total {
                let _ = writeln!(e);
            }
        } else if self.last != stage || done >= total {
            let _ = writeln!(e, "{stage}: {done}/{total}");
            self.last = stage.to_string();
        }
    }
}

/// A line on stderr (a stage started or finished).
pub fn note(text: &str) {
    let _ = writeln!(std::io::stderr(), "{text}");
}

/// Reports a failure (stderr, and a JSON object on stdout with `--json`); its exit code.
pub fn fail(json: bool, code: u8, message: &str) -> ExitCode {
    if json {
        println!("{}", json!({ "ok": false, "exit_code": code, "error": message }));
    }
    eprintln!("dreamtonav: error: {message}");
    ExitCode::from(code)
}

/// A token that Ctrl-C (SIGINT) and SIGTERM set: long stages poll it, a Cosmos child process
/// group is stopped, and the run ends with exit code 130 without writing a plan.
pub fn signal_cancel_token() -> CancelToken {
    let token = CancelToken::new();
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        if let Err(e) = signal_hook::flag::register(signal, token.as_flag()) {
            eprintln!("warning: cannot install the handler for signal {signal}: {e} (Ctrl-C will kill the run outright)");
        }
    }
    token
}

/// Milliseconds since the Unix epoch.
pub fn now_ms() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_millis() as u64)
}

fn summary(out: &ExtractOutcome, out_dir: &Path) -> serde_json::Value {
    json!({
        "ok": true,
        "out": out_dir.display().to_string(),
        "files": out.files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>(),
        "plan": { "plan_id": out.plan.plan_id.0, "robot": out.plan.robot.as_str(), "waypoints": out.plan.waypoints.len(), "length_m": out.plan.path_length_m(),
                  "start": { "x_m": out.plan.start.x_m(), "y_m": out.plan.start.y_m(), "yaw_rad": out.plan.start.yaw_rad() },
                  "goal": out.plan.waypoints.last().map(|w| json!({ "x_m": w.x_m(), "y_m": w.y_m() })) },
        "trajectory": out.trajectory.stats,
        "ground_truth": out.truth,
        "timings_s": out.timings.iter().map(|(k, v)| json!({ "stage": k, "seconds": v })).collect::<Vec<_>>(),
    })
}

/// Prints a finished extraction: the plan, the detection counts, the error against the truth,
/// the timings and the files (or the JSON summary).
pub fn print_outcome(out: &ExtractOutcome, out_dir: &Path, json_out: bool) {
    if json_out {
        println!("{}", summary(out, out_dir));
        return;
    }
    let goal = out.plan.waypoints.last();
    println!(
        "plan {} for {}: {} waypoints, {:.2} m, start ({:.3}, {:.3}) m heading {:.1}°, goal ({:.3}, {:.3}) m",
        out.plan.plan_id.0,
        out.plan.robot.as_str(),
        out.plan.waypoints.len(),
        out.plan.path_length_m(),
        out.plan.start.x_m(),
        out.plan.start.y_m(),
        out.plan.start.yaw_rad().to_degrees(),
        goal.map_or(0.0, |w| w.x_m()),
        goal.map_or(0.0, |w| w.y_m()),
    );
    let s = out.trajectory.stats;
    println!("robot seen in {}/{} frames ({} bridged, {} interpolated, {} rejected)", s.detected, s.frames, s.bridged, s.interpolated, s.rejected);
    if let Some(t) = out.truth {
        println!("against ground truth: ATE RMSE {:.3} m, final-position error {:.3} m, max {:.3} m", t.ate_rmse_m, t.final_position_error_m, t.max_error_m);
    }
    let stages: Vec<String> = out.timings.iter().map(|(k, v)| format!("{k} {v:.2}s")).collect();
    println!("timings: {}", stages.join(", "));
    println!("outputs in {}:", out_dir.display());
    for f in &out.files {
        println!("  {}", f.display());
    }
}
