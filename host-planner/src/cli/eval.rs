//! `dreamtonav eval` (the closed-loop table on scenario folders) and `dreamtonav execute` (one
//! plan file on a simulated robot).
//!
//! In: scenario folders, or a plan file and a robot file; the backends, detector and extraction
//! options of `plan`. Out: the output folder of [`host_planner::eval::run_eval`] (eval.json,
//! table.md, grid.png, a folder per trial) or of [`host_planner::execute::execute_plan`]
//! (executed.csv, executed_vs_plan.png); exit codes as [`host_planner::pipeline::exit_code`].

use std::path::PathBuf;
use std::process::ExitCode;

use host_planner::eval::{load_scenarios, run_eval, EvalError, EvalRequest};
use host_planner::execute::{find_dtn_robot, ExecuteConfig};
use host_planner::link::plan_file::PlanFile;
use host_planner::pipeline::exit_code;
use serde_json::json;

use super::args::{BackendArgs, DetectorArgs, ExtractionArgs};
use super::output::{fail, note, now_ms, signal_cancel_token};

/// `dreamtonav eval`.
#[derive(Debug, Clone, clap::Args)]
pub struct EvalArgs {
    /// A scenario folder (scene.png, camera.toml, robot.toml, scenario.toml) or a folder of them.
    #[arg(long, value_name = "DIR")]
    pub scenarios: PathBuf,
    /// Trials per scenario (trial t dreams with seed t).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=100))]
    pub trials_per_scenario: u32,
    /// The refiner and dreamer (as for `plan`).
    #[command(flatten)]
    pub backends: BackendArgs,
    /// Dream candidates per trial (as `plan --dreams`).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=16))]
    pub dreams: u32,
    /// Output folder.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Detector.
    #[command(flatten)]
    pub detector: DetectorArgs,
    /// Extraction.
    #[command(flatten)]
    pub extraction: ExtractionArgs,
}

/// Runs `dreamtonav eval`.
pub fn run(a: &EvalArgs) -> ExitCode {
    let json_out = a.extraction.json;
    let scenarios = match load_scenarios(&a.scenarios) {
        Ok(s) => s,
        Err(e) => return fail(json_out, exit_code::BAD_INPUT, &e.to_string()),
    };
    let detector = match a.detector.config() {
        Ok(d) => d,
        Err(e) => return fail(json_out, exit_code::BAD_INPUT, &e.to_string()),
    };
    let bin = match find_dtn_robot() {
        Ok(b) => b,
        Err(e) => return fail(json_out, exit_code::EXECUTION_FAILED, &e.to_string()),
    };
    let judge = match a.backends.judge() {
        Ok(j) => j,
        Err(m) => return fail(json_out, exit_code::BAD_INPUT, &m),
    };
    let cancel = signal_cancel_token();
    let e = &a.extraction;
    let created_unix_ms = now_ms();
    let mut lines = |t: &str| {
        if !json_out {
            note(t);
        }
    };
    let result = run_eval(EvalRequest {
        scenarios: &scenarios,
        trials: a.trials_per_scenario,
        refiner: a.backends.refiner(),
        dreamer: a.backends.dreamer(),
        dreams: a.dreams,
        dream_servers: &a.backends.dream_servers,
        judge: judge.as_deref(),
        detector,
        settings: e.settings(created_unix_ms),
        thresholds: host_planner::verify::Thresholds::default(),
        execute: ExecuteConfig::new(bin),
        out: &a.out,
        cancel: &cancel,
        note: &mut lines,
    });
    match result {
        Ok(report) => {
            if json_out {
                println!("{}", json!({ "ok": true, "rows": report.rows, "out": a.out.display().to_string() }));
            } else {
                print!("{}", host_planner::eval::table::markdown(&report.rows));
                println!("eval done: {0}/table.md, {0}/eval.json, {0}/grid.png", a.out.display());
            }
            ExitCode::SUCCESS
        }
        Err(EvalError::Cancelled) => fail(json_out, exit_code::CANCELLED, "cancelled"),
        Err(e @ EvalError::Output { .. }) => fail(json_out, exit_code::OUTPUT_FAILED, &e.to_string()),
        Err(e) => fail(json_out, exit_code::BAD_INPUT, &e.to_string()),
    }
}

/// `dreamtonav execute`.
#[derive(Debug, Clone, clap::Args)]
pub struct ExecuteArgs {
    /// The plan file (plan.json).
    #[arg(long, value_name = "PLAN.json")]
    pub plan: PathBuf,
    /// The robot file; its [driver] is replaced by the simulator's (Go1 UDP for a quadruped,
    /// ODrive serial for a differential drive).
    #[arg(long, value_name = "ROBOT.toml")]
    pub robot: PathBuf,
    /// The robot's true start pose in the plan frame (m, m, rad), when known: the executed path
    /// (executed.csv, the errors) is placed from it, so an error in the start the planner
    /// recovered shows up where the robot really ends. Default: the plan's start.
    #[arg(long, value_name = "X_M,Y_M,YAW_RAD", value_parser = parse_start)]
    pub start: Option<(f64, f64, f64)>,
    /// Output folder.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Print one JSON object with the outcome on stdout.
    #[arg(long)]
    pub json: bool,
}

/// `X,Y,YAW`: three finite numbers.
fn parse_start(s: &str) -> Result<(f64, f64, f64), String> {
    let v: Vec<f64> = s.split(',').map(|p| p.trim().parse::<f64>().map_err(|_| format!("{p:?} is not a number"))).collect::<Result<_, _>>()?;
    match v[..] {
        [x, y, yaw] if v.iter().all(|n| n.is_finite()) => Ok((x, y, yaw)),
        _ => Err(format!("want X_M,Y_M,YAW_RAD (three finite numbers), got {s:?}")),
    }
}

/// Runs `dreamtonav execute`.
pub fn execute(a: &ExecuteArgs) -> ExitCode {
    let file = a.plan.display().to_string();
    let plan = match PlanFile::load(&a.plan).and_then(|p| p.to_plan(&file)) {
        Ok(p) => p,
        Err(e) => return fail(a.json, exit_code::BAD_INPUT, &e.to_string()),
    };
    if let Err(e) = std::fs::create_dir_all(&a.out) {
        return fail(a.json, exit_code::OUTPUT_FAILED, &format!("{}: {e}", a.out.display()));
    }
    // A quadruped robot file runs on the Go1 simulator (its [driver] is replaced), as for demo.
    let quadruped = host_planner::execute::QuadrupedSim::Go1;
    let report = match super::demo::simulate(&plan, &a.robot, &a.out, a.json, quadruped, a.start) {
        Ok(r) => r,
        Err(code) => return code,
    };
    let reached = report.reached();
    if a.json {
        println!("{}", json!({ "ok": reached, "execution": report }));
    } else {
        println!(
            "{} on {} after {:.1} s: tracking RMS {:.3} m (max {:.3} m), final error {:.3} m (tolerance {:.3} m); {}/executed.csv",
            report.end_state, report.simulator, report.duration_s, report.tracking_rms_m, report.tracking_max_m, report.final_error_m, report.goal_tolerance_m, a.out.display()
        );
    }
    if reached { ExitCode::SUCCESS } else { ExitCode::from(exit_code::EXECUTION_FAILED) }
}
