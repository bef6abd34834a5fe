//! `dreamtonav demo`: `plan` on a shipped example with the offline built-in backends, and with
//! `--execute` the plan run on a simulated robot ([`host_planner::execute`]).
//!
//! In: the example's name and command index, the output folder, the detector's model and
//! runtime. Out: `plan`'s output folder (plus executed.csv, executed_vs_plan.png and
//! report.json's `execution` with `--execute`) and where to look; exit codes as
//! [`host_planner::pipeline::exit_code`].

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use host_planner::execute::{execute_plan, find_dtn_robot, ExecuteConfig};
use host_planner::link::plan_file::PlanFile;
use host_planner::pipeline::{exit_code, ExtractOutcome};
use hw_config::RobotConfig;
use serde_json::json;

use super::args::{BackendArgs, DetectorArgs, ExtractionArgs, MethodArg, ModelArgs};
use super::output::{fail, print_outcome};
use super::plan::{plan, PlanArgs};

/// `dreamtonav demo`: `plan` on a shipped example with the offline backends.
#[derive(Debug, Clone, clap::Args)]
pub struct DemoArgs {
    /// Example: ugv-red-blue, ugv-cylinder or quadruped-obstacles (host-planner/examples/).
    #[arg(long, default_value = "ugv-red-blue")]
    pub example: String,
    /// Which command of the example's commands.txt (0-based).
    #[arg(long, default_value_t = 0)]
    pub command_index: usize,
    /// Output folder.
    #[arg(long, value_name = "DIR", default_value = "dreamtonav-demo")]
    pub out: PathBuf,
    /// Print one JSON object with the outcome on stdout.
    #[arg(long)]
    pub json: bool,
    /// After planning, run the robot runtime (`dtn-robot`, next to this executable or on PATH)
    /// on a simulated robot, send it the plan over TCP and plot the executed path against the
    /// plan (executed.csv, executed_vs_plan.png, report.json's "execution").
    #[arg(long)]
    pub execute: bool,
    /// With --execute on a quadruped example: the simulated robot, `go1` (Unitree Go1 UDP) or
    /// `go2` (Unitree Go2 sport service over DDS).
    #[arg(long, default_value = "go1", value_parser = ["go1", "go2"])]
    pub quadruped: String,
    /// The detector's model and runtime.
    #[command(flatten)]
    pub runtime: ModelArgs,
}

/// The shipped examples' folder (host-planner/examples, found from the build's source tree).
pub fn examples_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("examples")
}

/// The `plan` arguments of the example's command, or the failure's code and message.
fn plan_args(a: &DemoArgs) -> Result<PlanArgs, (u8, String)> {
    let dir = examples_dir().join(&a.example);
    if !dir.is_dir() {
        let names: Vec<String> = std::fs::read_dir(examples_dir())
            .map(|r| r.filter_map(|e| e.ok()).map(|e| e.file_name().to_string_lossy().into_owned()).collect())
            .unwrap_or_default();
        return Err((exit_code::BAD_INPUT, format!("--example {}: no such example in {} (have: {})", a.example, examples_dir().display(), names.join(", "))));
    }
    let commands: Vec<String> = std::fs::read_to_string(dir.join("commands.txt"))
        .unwrap_or_default()
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .map(str::to_string)
        .collect();
    let Some(prompt) = commands.get(a.command_index).cloned() else {
        return Err((exit_code::BAD_INPUT, format!("--command-index {}: {} has {} commands", a.command_index, dir.join("commands.txt").display(), commands.len())));
    };
    if !a.json {
        eprintln!("demo: example {} — \"{prompt}\" (offline built-in refiner and dreamer)", a.example);
    }
    Ok(PlanArgs {
        image: dir.join("scene.png"),
        prompt,
        robot: dir.join("robot.toml"),
        camera: dir.join("camera.toml"),
        camera_estimate: Default::default(),
        backends: BackendArgs::builtin(),
        seed: 0,
        dreams: 1,
        score_all_dreams: false,
        // The built-in dreamer is cheap and deterministic: the demo always runs it.
        no_cache: true,
        cache_dir: None,
        out: a.out.clone(),
        detector: DetectorArgs { runtime: a.runtime.clone(), boxes: None, square_input: false, whole_frame: false },
        extraction: ExtractionArgs { method: MethodArg::GroundFit, max_gap_frames: 8, goal_tolerance_m: 0.05, speed_m_s: None, no_video: false, no_mcap: false, json: a.json },
        plan_id: None,
    })
}

/// Runs `dreamtonav demo`.
pub fn run(a: &DemoArgs) -> ExitCode {
    let planned = plan_args(a).and_then(|p| Ok((plan(&p)?, p)));
    let (outcome, p) = match planned {
        Ok(op) => op,
        Err((code, message)) => return fail(a.json, code, &message),
    };
    print_outcome(&outcome, &a.out, a.json);
    if a.execute {
        return execute(a, &p.robot, outcome);
    }
    if !a.json {
        println!("demo done: open {}/report.html (or overlay.png, plot.png and annotated.mp4); send the plan with `dreamtonav send --robot HOST:7450 --key robot.key {}/plan.json`", a.out.display(), a.out.display());
    }
    ExitCode::SUCCESS
}

/// Runs `plan` on the simulator of `robot_file`'s kind with the real runtime (`dtn-robot`),
/// writing into `out`: the execution's report, or the exit after printing why it failed.
pub fn simulate(
    plan: &shared_types::planner_to_robot::Plan,
    robot_file: &Path,
    out: &Path,
    json: bool,
    quadruped: host_planner::execute::QuadrupedSim,
    true_start: Option<(f64, f64, f64)>,
) -> Result<host_planner::execute::ExecutionReport, ExitCode> {
    let robot = RobotConfig::load(robot_file).map_err(|e| fail(json, exit_code::BAD_INPUT, &e.to_string()))?;
    let bin = find_dtn_robot().map_err(|e| fail(json, exit_code::EXECUTION_FAILED, &e.to_string()))?;
    let mut progress = |m: &str| {
        if !json {
            eprintln!("{m}");
        }
    };
    let mut ecfg = ExecuteConfig::new(bin);
    ecfg.quadruped = quadruped;
    ecfg.true_start = true_start;
    execute_plan(plan, robot_file, &robot, out, &ecfg, &mut progress).map_err(|e| fail(json, exit_code::EXECUTION_FAILED, &format!("execute: {e}")))
}

/// `demo --execute`: the plan just made, on a simulated robot; report.json gains `execution`.
fn execute(a: &DemoArgs, robot_file: &Path, mut outcome: ExtractOutcome) -> ExitCode {
    // The plan as written to plan.json and read back, exactly what `dreamtonav send` would send.
    let plan_path = a.out.join("plan.json");
    let file = plan_path.display().to_string();
    let plan = match PlanFile::load(&plan_path).and_then(|p| p.to_plan(&file)) {
        Ok(p) => p,
        Err(e) => return fail(a.json, exit_code::INTERNAL, &e.to_string()),
    };
    let quadruped = if a.quadruped == "go2" { host_planner::execute::QuadrupedSim::Go2 } else { host_planner::execute::QuadrupedSim::Go1 };
    let report = match simulate(&plan, robot_file, &a.out, a.json, quadruped, None) {
        Ok(r) => r,
        Err(code) => return code,
    };
    outcome.report.execution = Some(report.clone());
    if let Err(e) = outcome.report.write(&a.out.join("report.json")).and_then(|()| host_planner::report::html::write_run(&a.out).map(drop)) {
        return fail(a.json, exit_code::OUTPUT_FAILED, &e.to_string());
    }
    let reached = report.reached();
    if a.json {
        println!("{}", json!({ "ok": reached, "execution": report }));
    } else {
        println!("executed on {}", report.simulator);
        println!(
            "  {} after {:.1} s: tracking RMS {:.3} m (max {:.3} m) against the plan, final error {:.3} m from the goal (tolerance {:.3} m)",
            report.end_state, report.duration_s, report.tracking_rms_m, report.tracking_max_m, report.final_error_m, report.goal_tolerance_m
        );
        println!("demo done: open {0}/report.html, {0}/executed_vs_plan.png (executed against planned), {0}/plot.png, overlay.png and annotated.mp4", a.out.display());
    }
    if reached { ExitCode::SUCCESS } else { ExitCode::from(exit_code::EXECUTION_FAILED) }
}
