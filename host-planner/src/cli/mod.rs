//! The `dreamtonav` subcommands: every subcommand's arguments and its `run` live here, one
//! module per subcommand or group; the work itself is the library's
//! ([`host_planner::pipeline::from_scene::plan_from_scene`], [`host_planner::pipeline::extract`],
//! [`host_planner::execute`], [`host_planner::link`]).
//!
//! | module | subcommands |
//! |---|---|
//! | [`plan`] | `plan` |
//! | [`extract`] | `extract` |
//! | [`camera`] | `camera` (and `plan --camera auto`) |
//! | [`demo`] | `demo` (and `demo --execute`) |
//! | [`eval`] | `eval`, `execute` |
//! | [`link`] | `send`, `watch`, `stop`, `cancel`, `ping` |
//! | [`serve`] | `serve` (the web app: plan, review, approve and watch from a browser) |
//! | [`args`] | the options several share, and the parsers that check a flag's range |
//! | [`output`] | progress, outcome and error printing |

mod args;
mod camera;
mod demo;
mod eval;
mod extract;
mod link;
mod output;
mod plan;
mod serve;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// The exit codes, as `dreamtonav --help` lists them ([`host_planner::pipeline::exit_code`]).
const EXIT_CODES: &str = "\
Exit codes:
  0    ok
  2    usage: a bad command line, or a flag's value out of its range
  3    bad input: a robot, camera, plan or key file, the video, the scene image
  4    extraction failed (robot never found, long gaps, path too short)
  5    missing ffmpeg, ONNX Runtime or the detector model
  6    the refiner or dreamer failed
  7    the output folder is not writable
  8    the plan did not reach its goal (demo --execute, send --watch, watch --until-done)
  9    the robot refused (send, stop, cancel, ping; the reason is printed)
  10   no connection to the robot, or no answer in time
  11   the dream check rejected the video (plan, extract, demo)
  130  cancelled (Ctrl-C)";

/// DreamToNav: language-driven robot navigation from generated video.
#[derive(Debug, Parser)]
#[command(name = "dreamtonav", version, about, propagate_version = true, after_help = EXIT_CODES)]
pub struct Cli {
    /// The subcommand.
    #[command(subcommand)]
    pub command: Command,
}

/// Every subcommand.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// The whole pipeline: scene image + command → refine → dream → extract → plan and reports.
    Plan(plan::PlanArgs),
    /// A plan from a video made elsewhere (e.g. by Cosmos on a GPU server).
    Extract(extract::ExtractArgs),
    /// Estimate the camera file (intrinsics, height, pitch, roll) from the scene photo itself:
    /// the robot standing in it, and a square marker on the floor if there is one.
    Camera(camera::CameraArgs),
    /// `plan` on a shipped example with the offline built-in backends; says where the outputs are.
    Demo(demo::DemoArgs),
    /// The closed-loop table: every scenario planned and executed on a simulated robot.
    Eval(eval::EvalArgs),
    /// Run a plan file on a simulated robot (the real runtime over loopback); writes executed.csv.
    Execute(eval::ExecuteArgs),
    /// Send a plan file (JSON) to a robot and print its acknowledgement or refusal reason.
    Send(link::SendArgs),
    /// Print the robot's live status and progress.
    Watch(link::WatchArgs),
    /// Stop the robot now.
    Stop(link::RobotArgs),
    /// Cancel a plan.
    Cancel(link::CancelArgs),
    /// Check the link: ping the robot and print the round trip (or its refusal).
    Ping(link::RobotArgs),
    /// A local web app: plan from an example or an uploaded photo, review the result, approve
    /// and send it to the robot, and watch it drive (loopback only unless --token is given).
    Serve(serve::ServeArgs),
}

impl Command {
    /// Runs the subcommand; its exit code.
    pub fn run(&self) -> ExitCode {
        let linked = match self {
            Command::Plan(a) => return plan::run(a),
            Command::Extract(a) => return extract::run(a),
            Command::Camera(a) => return camera::run(a),
            Command::Demo(a) => return demo::run(a),
            Command::Eval(a) => return eval::run(a),
            Command::Execute(a) => return eval::execute(a),
            Command::Serve(a) => return serve::run(a),
            Command::Send(a) => link::send(a),
            Command::Watch(a) => link::watch(a),
            Command::Stop(a) => link::stop(a),
            Command::Cancel(a) => link::cancel(a),
            Command::Ping(a) => link::ping(a),
        };
        linked.unwrap_or_else(link::Failure::report)
    }
}
