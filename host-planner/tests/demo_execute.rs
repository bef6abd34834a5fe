//! `dreamtonav demo --execute`'s executor ([`host_planner::execute`]) end to end: a plan built
//! from a curved track is sent over TCP to the real robot runtime (`dtn-robot up`: gateway,
//! follower, driver as processes) driving a platform simulator (`dtn-robot sim`), for both
//! robot kinds: the A1/Go1 quadruped over the Go1 UDP protocol and the UGV over the ODrive
//! serial protocol on a pseudo-terminal (no CAN interface needed). Checks that the plan is
//! reached, that the simulator's true pose follows the plan (RMS and final error, generous
//! bounds: the plants have lag, slip and drift), and that the outputs are written.
//!
//! Needs the `dtn-robot` binary: `cargo test --workspace` builds it next to this test's
//! target folder; otherwise set `DTN_ROBOT_BIN`. Without it the test prints "SKIPPED: ..." and
//! passes, unless the environment variable CI is set. Slow (two closed-loop runs of ~10 s).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "../../tests/support/ci.rs"]
mod ci;

use std::path::{Path, PathBuf};

use host_planner::execute::{execute_plan, find_dtn_robot, ExecuteConfig};
use host_planner::plan_build::{build_path, PathSettings, PlanMeta, SpeedLimits};
use shared_types::names::PlanId;

fn example(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("examples").join(name)
}

fn run(name: &str, bin: &Path) {
    let robot_file = example(name).join("robot.toml");
    let robot = hw_config::RobotConfig::load(&robot_file).unwrap();
    let camera = hw_config::CameraConfig::load(example(name).join("camera.toml")).unwrap();
    // A gentle S-curve 1.2 m ahead of a start at (1.6, 0).
    let track: Vec<(f64, f64)> = (0..=60).map(|k| {
        let s = f64::from(k) / 60.0;
        (1.6 + 1.2 * s, 0.15 * (std::f64::consts::PI * s).sin())
    }).collect();
    let path = build_path(&track, &SpeedLimits::from_robot(&robot, Some(0.4)), &PathSettings::default()).unwrap();
    let meta = PlanMeta {
        plan_id: PlanId(7),
        robot: robot.name.clone(),
        created_unix_ms: 0,
        frame: PlanMeta::frame_from_mount(&camera.mount),
        goal_tolerance_m: 0.05,
    };
    let plan = path.to_plan(&meta).unwrap();
    let out = std::env::temp_dir().join(format!("dtn-execute-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    std::fs::create_dir_all(&out).unwrap();
    let mut log = |m: &str| println!("{m}");
    let r = execute_plan(&plan, &robot_file, &robot, &out, &ExecuteConfig::new(bin.to_path_buf()), &mut log)
        .unwrap_or_else(|e| panic!("{name}: {e} (logs in {})", out.join("execute").display()));
    println!(
        "{name}: {} (faults {}) on {} after {:.1} s: tracking RMS {:.3} m, max {:.3} m, final error {:.3} m, {} samples",
        r.end_state, r.faults, r.simulator, r.duration_s, r.tracking_rms_m, r.tracking_max_m, r.final_error_m, r.samples
    );
    assert_eq!(r.end_state, "reached", "{r:?}");
    assert!(r.samples > 50, "{r:?}");
    assert!(r.tracking_rms_m < 0.10 && r.tracking_max_m < 0.25, "{r:?}");
    assert!(r.final_error_m < 0.20, "{r:?}");
    let csv = std::fs::read_to_string(out.join("executed.csv")).unwrap();
    assert!(csv.starts_with("t,x,y,yaw\n"), "{}", &csv[..40.min(csv.len())]);
    // The executed path starts at the plan's start (the follower aligns it there) and ends near
    // the goal.
    let first: Vec<f64> = csv.lines().nth(1).unwrap().split(',').map(|v| v.parse().unwrap()).collect();
    assert!((first[1] - 1.6).abs() < 0.02 && first[2].abs() < 0.02, "{first:?}");
    assert!(out.join("executed_vs_plan.png").is_file());
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn plans_execute_on_both_simulated_robots() {
    let bin = match find_dtn_robot() {
        Ok(b) => b,
        Err(e) => {
            assert!(!ci::ci(), "{e}");
            println!("SKIPPED: {e}");
            return;
        }
    };
    run("quadruped-obstacles", &bin);
    run("ugv-red-blue", &bin);
}
