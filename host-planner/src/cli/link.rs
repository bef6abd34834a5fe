//! `send`, `watch`, `stop`, `cancel`, `ping`: the robot link subcommands.
//!
//! In: the robot's address, the key file, a sender id, a timeout (and a plan file for `send`).
//! Out: the robot's answers on stdout; exit codes ([`exit_code`]): 0 ok (accepted, pong, plan
//! reached), 3 a key or plan file that cannot be used, 8 a watched plan that ended without
//! reaching the goal, 9 the robot refused (the reason is printed), 10 no connection or no
//! answer in time.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use host_planner::link::plan_file::PlanFile;
use host_planner::link::{LinkError, RobotLink, load_key};
use host_planner::pipeline::exit_code;
use shared_types::names::PlanId;
use shared_types::planner_to_robot::Plan;
use shared_types::robot_to_planner::{Ack, AckResult, Status};
use shared_types::state::FollowState;
use shared_types::wire::SenderId;

/// Where the robot is and how to talk to it.
#[derive(Debug, clap::Args)]
pub struct RobotArgs {
    /// The robot gateway's address (host:port).
    #[arg(long, short)]
    pub robot: String,
    /// The pre-shared key file (hex), the same as the robot's network.key_file.
    #[arg(long, short)]
    pub key: PathBuf,
    /// This planner's sender id.
    #[arg(long, default_value_t = 1)]
    pub sender: u32,
    /// Seconds to wait for the connection and each answer (0.1 to 3600).
    #[arg(long, default_value_t = 5.0, value_parser = super::args::timeout_s)]
    pub timeout_s: f64,
}

/// `send`.
#[derive(Debug, clap::Args)]
pub struct SendArgs {
    /// The robot gateway's address (host:port).
    #[arg(long, short, required_unless_present = "ros2")]
    pub robot: Option<String>,
    /// The pre-shared key file (hex), the same as the robot's network.key_file.
    #[arg(long, short, required_unless_present = "ros2")]
    pub key: Option<PathBuf>,
    /// This planner's sender id.
    #[arg(long, default_value_t = 1)]
    pub sender: u32,
    /// Seconds to wait for the connection and each answer (0.1 to 3600); with --ros2, for a
    /// subscriber to match and acknowledge the plan.
    #[arg(long, default_value_t = 5.0, value_parser = super::args::timeout_s)]
    pub timeout_s: f64,
    /// The plan file (JSON, see `host_planner::link::plan_file`).
    pub plan: PathBuf,
    /// After an accepted plan, watch it until it ends.
    #[arg(long, conflicts_with = "ros2")]
    pub watch: bool,
    /// Publish the plan on this ROS 2 topic as a nav_msgs/msg/Path (frame map; reliable,
    /// transient local) over DDS, for a Nav2 stack, instead of sending it to a DreamToNav robot.
    #[arg(long, value_name = "TOPIC", conflicts_with_all = ["robot", "key"])]
    pub ros2: Option<String>,
    /// With --ros2: the DDS domain [env ROS_DOMAIN_ID; default 0].
    #[arg(long, requires = "ros2", value_parser = clap::value_parser!(u16).range(0..=232))]
    pub domain_id: Option<u16>,
    /// With --ros2: use only this network interface (e.g. lo, eth0).
    #[arg(long, requires = "ros2")]
    pub interface: Option<String>,
}

/// `watch`.
#[derive(Debug, clap::Args)]
pub struct WatchArgs {
    /// The robot.
    #[command(flatten)]
    pub robot: RobotArgs,
    /// Stop after this many status lines (default: until interrupted).
    #[arg(long)]
    pub count: Option<u64>,
    /// Stop when the plan with this id ends (Reached / Aborted / Stopped / Fault).
    #[arg(long)]
    pub until_done: Option<u32>,
}

/// `cancel`.
#[derive(Debug, clap::Args)]
pub struct CancelArgs {
    /// The robot.
    #[command(flatten)]
    pub robot: RobotArgs,
    /// The plan to cancel.
    #[arg(long)]
    pub plan_id: u32,
}

/// A failed subcommand: its exit code and message.
pub struct Failure {
    code: u8,
    message: String,
}

impl Failure {
    /// Prints the message; the exit code.
    pub fn report(self) -> ExitCode {
        eprintln!("dreamtonav: error: {}", self.message);
        ExitCode::from(self.code)
    }
}

impl From<LinkError> for Failure {
    fn from(e: LinkError) -> Self {
        let code = match &e {
            LinkError::KeyFile(_) => exit_code::BAD_INPUT,
            LinkError::Refused(_) => exit_code::ROBOT_REFUSED,
            LinkError::Connect { .. } | LinkError::Io(_) | LinkError::Closed | LinkError::Timeout(_) | LinkError::Frame(_) => exit_code::LINK_FAILED,
        };
        let message = match &e {
            // As print_ack shows a refusal: the reason in words and its name.
            LinkError::Refused(r) => format!("REFUSED: {r}\n  reason: {r:?}"),
            _ => e.to_string(),
        };
        Self { code, message }
    }
}

fn connect(a: &RobotArgs) -> Result<(RobotLink, Duration), Failure> {
    let key = load_key(&a.key)?;
    // `--timeout-s` is checked by its parser (finite, within its range).
    let t = Duration::from_secs_f64(a.timeout_s);
    let link = RobotLink::connect(&a.robot, key, SenderId(a.sender), t)?;
    Ok((link, t))
}

fn print_ack(what: &str, ack: &Ack) -> ExitCode {
    match ack.result {
        AckResult::Accepted => {
            match ack.plan_id {
                Some(p) => println!("{what}: accepted ({p})"),
                None => println!("{what}: accepted"),
            }
            ExitCode::SUCCESS
        }
        AckResult::Refused(reason) => {
            println!("{what}: REFUSED: {reason}");
            println!("  reason: {reason:?}");
            ExitCode::from(exit_code::ROBOT_REFUSED)
        }
    }
}

fn status_line(s: &Status) -> String {
    format!(
        "{:<10} plan {:<8} {:>5.1} %  pose ({:+.3}, {:+.3}, {:+.2} rad)  v {:.2} m/s  w {:+.2} rad/s  err {:.3} m  driver {:?}  faults {}",
        format!("{:?}", s.state),
        s.plan_id.map_or("-".into(), |p| p.0.to_string()),
        s.progress * 100.0,
        s.pose.x_m,
        s.pose.y_m,
        s.pose.yaw_rad,
        s.speed_m_s,
        s.yaw_rate_rad_s,
        s.tracking_error_m,
        s.driver,
        s.faults
    )
}

fn watch_loop(link: &mut RobotLink, timeout: Duration, count: Option<u64>, until_done: Option<PlanId>) -> Result<ExitCode, Failure> {
    let mut n = 0u64;
    let mut seen_following = false;
    loop {
        let s = link.next_status(timeout.max(Duration::from_secs(2))).map_err(|e| Failure::from(e).context("waiting for status"))?;
        println!("{}", status_line(&s));
        n += 1;
        if count.is_some_and(|c| n >= c) {
            return Ok(ExitCode::SUCCESS);
        }
        if let Some(id) = until_done {
            if s.plan_id == Some(id) && s.state == FollowState::Following {
                seen_following = true;
            }
            let ended = matches!(s.state, FollowState::Reached | FollowState::Aborted | FollowState::Stopped | FollowState::Fault);
            if s.plan_id == Some(id) && ended && (seen_following || n > 5) {
                println!("plan {}: {:?}", id.0, s.state);
                return Ok(if s.state == FollowState::Reached { ExitCode::SUCCESS } else { ExitCode::from(exit_code::EXECUTION_FAILED) });
            }
        }
    }
}

impl Failure {
    fn context(self, what: &str) -> Self {
        Self { code: self.code, message: format!("{what}: {}", self.message) }
    }
}

/// `dreamtonav send`: over the DreamToNav link, or with `--ros2` on a ROS 2 graph.
pub fn send(a: &SendArgs) -> Result<ExitCode, Failure> {
    let file = a.plan.display().to_string();
    let plan = PlanFile::load(&a.plan)
        .and_then(|p| p.to_plan(&file))
        .map_err(|e| Failure { code: exit_code::BAD_INPUT, message: e.to_string() })?;
    println!(
        "{file}: {} for {}, {} waypoints, {:.2} m, max {:.2} m/s",
        plan.plan_id,
        plan.robot,
        plan.waypoints.len(),
        plan.path_length_m(),
        f64::from(plan.max_speed_mm_s) / 1000.0
    );
    if let Some(topic) = &a.ros2 {
        return send_ros2(&plan, topic, a);
    }
    let (Some(robot), Some(key)) = (a.robot.clone(), a.key.clone()) else {
        return Err(Failure { code: exit_code::BAD_INPUT, message: "send needs --robot and --key (or --ros2 TOPIC)".into() });
    };
    let (mut link, t) = connect(&RobotArgs { robot, key, sender: a.sender, timeout_s: a.timeout_s })?;
    let ack = link.send_plan(&plan, t)?;
    let code = print_ack("plan", &ack);
    if a.watch && ack.result == AckResult::Accepted {
        return watch_loop(&mut link, t, None, Some(plan.plan_id));
    }
    Ok(code)
}

/// `send --ros2 TOPIC`: publishes and waits for a subscriber's acknowledgement; exit code
/// [`exit_code::LINK_FAILED`] when none acknowledged within `--timeout-s`.
#[cfg(not(feature = "ros2"))]
fn send_ros2(_: &Plan, _: &str, _: &SendArgs) -> Result<ExitCode, Failure> {
    Err(Failure { code: exit_code::MISSING_DEPENDENCY, message: "send --ros2: this dreamtonav was built without the `ros2` feature".into() })
}

/// See the other `send_ros2`.
#[cfg(feature = "ros2")]
fn send_ros2(plan: &Plan, topic: &str, a: &SendArgs) -> Result<ExitCode, Failure> {
    use host_planner::link::ros2::{Ros2Error, Ros2Target, publish};
    let bad = |message: String| Failure { code: exit_code::BAD_INPUT, message };
    let domain_id = match a.domain_id {
        Some(d) => d,
        None => match std::env::var("ROS_DOMAIN_ID") {
            Ok(v) => v.trim().parse::<u16>().ok().filter(|d| *d <= 232).ok_or_else(|| bad(format!("ROS_DOMAIN_ID must be 0..=232, got {v:?}")))?,
            Err(_) => 0,
        },
    };
    let target = Ros2Target { topic: topic.to_string(), domain_id, interface: a.interface.clone(), wait: Duration::from_secs_f64(a.timeout_s) };
    let p = publish(plan, &target).map_err(|e| {
        let code = if matches!(e, Ros2Error::Dds { .. }) { exit_code::LINK_FAILED } else { exit_code::BAD_INPUT };
        Failure { code, message: e.to_string() }
    })?;
    let what = format!("ros2: {} as nav_msgs/msg/Path (DDS {} in domain {domain_id}, frame map)", plan.plan_id, p.dds_topic);
    if p.acknowledged {
        println!("{what}: acknowledged by {} subscriber(s) in {:.2} s", p.matched, p.elapsed.as_secs_f64());
        Ok(ExitCode::SUCCESS)
    } else {
        println!("{what}: NOT DELIVERED: {} subscriber(s) matched, none acknowledged within {:.1} s", p.matched, a.timeout_s);
        Ok(ExitCode::from(exit_code::LINK_FAILED))
    }
}

/// `dreamtonav watch`.
pub fn watch(a: &WatchArgs) -> Result<ExitCode, Failure> {
    let (mut link, t) = connect(&a.robot)?;
    watch_loop(&mut link, t, a.count, a.until_done.map(PlanId))
}

/// `dreamtonav stop`.
pub fn stop(a: &RobotArgs) -> Result<ExitCode, Failure> {
    let (mut link, t) = connect(a)?;
    Ok(print_ack("stop", &link.stop(t)?))
}

/// `dreamtonav cancel`.
pub fn cancel(a: &CancelArgs) -> Result<ExitCode, Failure> {
    let (mut link, t) = connect(&a.robot)?;
    Ok(print_ack("cancel", &link.cancel(PlanId(a.plan_id), t)?))
}

/// `dreamtonav ping`: the round trip, or the robot's refusal (its Ack and reason).
pub fn ping(a: &RobotArgs) -> Result<ExitCode, Failure> {
    let (mut link, t) = connect(a)?;
    match link.ping(0x5eed, t) {
        Ok((pong, rtt)) => {
            println!("pong: round trip {:.3} ms, gateway up {:.1} s", rtt.as_secs_f64() * 1e3, pong.uptime_ms as f64 / 1e3);
            Ok(ExitCode::SUCCESS)
        }
        Err(LinkError::Refused(reason)) => {
            println!("ping: REFUSED: {reason}");
            println!("  reason: {reason:?}");
            Ok(ExitCode::from(exit_code::ROBOT_REFUSED))
        }
        Err(e) => Err(e.into()),
    }
}
