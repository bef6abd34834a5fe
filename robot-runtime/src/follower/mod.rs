//! The path follower: plan and poses in, body-frame velocity commands and progress out.
//!
//! * In: an accepted [`PlanBuffer`] (plan frame: points and the robot's start pose), odometry
//!   (`dtn/odom`, odometry frame) and optionally an external pose (`dtn/pose`, its own frame),
//!   cancel / stop requests, and the time from an injected [`Clock`](crate::clock::Clock).
//! * Out: a [`Command`] per step (m/s, rad/s, robot frame: x forward, y left) and a [`Report`]
//!   (state, progress 0..=1, cross-track error in m, pose in the plan frame).
//!
//! **Alignment.** At acceptance the plan's start pose `S` (plan frame) is tied to the robot's
//! current pose `P` in each fresh source frame: `plan_from_src = S ∘ P⁻¹`. From then on every
//! pose sample is mapped into the plan frame and the path is tracked there. A fresh external
//! pose is preferred over odometry whenever it was aligned; when neither is fresh within
//! `safety.odometry_timeout_s` the follower stops (state [`FollowState::Fault`], fault
//! `ODOMETRY_STALE`).
//!
//! **Driver watch.** The driver's status (`dtn/driver_status`) is a watchdog too: when it is
//! older than `driver_status_timeout_s` (fault `DRIVER_DEAD`) or the driver reports
//! [`DriverState::Fault`](shared_types::state::DriverState::Fault) or
//! [`DriverState::Off`](shared_types::state::DriverState::Off) (its fault bits, e.g.
//! `CONTROLLER_HEARTBEAT_LOST`), the active plan ends in [`FollowState::Fault`] with those bits
//! in the report, the follower commands a stop, and a plan is not taken on. The driver holds
//! zero while it is faulted; when the fault clears the follower stays where it is (no plan):
//! the robot moves again only on a new plan. Every fault status received counts, even one
//! superseded within a period (see [`Follower::on_driver_status`]).
//!
//! **Control.** Differential drive: Regulated Pure Pursuit (Macenski et al. 2023, as in Nav2):
//! lookahead `clamp(|v| · lookahead_time_s, lookahead_min_m, lookahead_max_m)` along the path
//! from the closest point (extended past the goal so steering stays calm at the end), curvature
//! `κ = 2·y / d²` to the carrot, speed regulated on tight curvature (radius below
//! `curvature_min_radius_m`) and on the approach (last `approach_distance_m`, not below
//! `min_approach_speed_m_s`), rotate-to-heading when the carrot is more than
//! `rotate_to_heading_rad` off the nose, then acceleration limits on `v` and `ω`. Quadruped:
//! the holonomic variant drives `(vx, vy)` toward the carrot and turns the body to the path's
//! heading. Off-path beyond `abort_off_path_m` aborts.
//!
//! **Final approach.** Near the goal the speed falls (approach regulation) to
//! `min_approach_speed_m_s`, the robot's slowest controllable speed, and the stop is commanded
//! when the goal is within the distance the robot still travels after a stop command
//! (`STOP_LEAD_PERIODS` of latency at the current speed, then `max_decel_m_s2`): the robot
//! stops *at* the goal, not at the edge of the tolerance. The stop is held until the odometry
//! reads at rest ([`SETTLE_MIN_S`]..[`SETTLE_MAX_S`]); only then is the goal judged: within
//! the plan's tolerance → [`FollowState::Reached`]; short of it → creep on at the slowest speed
//! (at most [`MAX_CREEPS`] times; forward only, so no goal oscillation and no
//! rotate-and-reposition loop); past or beside it beyond the tolerance → `Aborted` (`OFF_PATH`).
//! "Reached" is never reported outside the tolerance, nor while the driver is faulted (the
//! driver watch ends the plan first). The plan carries no final heading (a [`PlanBuffer`] has
//! the start pose and `(x, y, speed cap)` points), so the quadruped ends with the heading its
//! holonomic law gives it along the last segment; a final heading would need a protocol change.
//!
//! [`Follower`] is pure (no I/O, no clock reads); [`process`] is the 50–100 Hz IPC wrapper and
//! [`plant`] a kinematic plant for closed-loop tests.

mod control;
mod path;
pub mod plant;
pub mod process;

use hw_config::RobotConfig;
use hw_config::robot::Platform;
use shared_types::faults::Faults;
use shared_types::geometry::wrap_angle_rad;
use shared_types::ipc::{DriverStatus, FollowerStatus, MotionMode, Odometry, PlanBuffer, VelocityCommand};
use shared_types::names::PlanId;
use shared_types::state::FollowState;

pub use path::{Path, Projection, Se2};

/// How the platform moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Drive {
    /// Differential drive: forward speed and yaw rate only.
    DiffDrive,
    /// Holonomic in the plane (quadruped gait): vx, vy and yaw rate.
    Holonomic {
        /// Largest sideways speed, m/s.
        max_lateral_m_s: f64,
    },
}

/// Everything the follower needs from the robot file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowerParams {
    /// Loop rate, Hz.
    pub rate_hz: f64,
    /// Smallest lookahead, m.
    pub lookahead_min_m: f64,
    /// Largest lookahead, m.
    pub lookahead_max_m: f64,
    /// Lookahead per unit speed, s.
    pub lookahead_time_s: f64,
    /// Rotate in place when the carrot is this far off the heading, rad.
    pub rotate_to_heading_rad: f64,
    /// Approach regulation distance, m.
    pub approach_distance_m: f64,
    /// Slowest approach speed, m/s.
    pub min_approach_speed_m_s: f64,
    /// Curvature regulation radius, m.
    pub curvature_min_radius_m: f64,
    /// Abort beyond this cross-track error, m.
    pub abort_off_path_m: f64,
    /// Pose samples older than this are stale, s.
    pub pose_timeout_s: f64,
    /// Driver status older than this ends the plan (`DRIVER_DEAD`), s; `None`: the driver is
    /// not watched (a closed loop on a plant with no driver). From a robot file it is the
    /// gateway's status freshness, so both call the same driver dead.
    pub driver_status_timeout_s: Option<f64>,
    /// Largest forward speed, m/s.
    pub max_linear_m_s: f64,
    /// Largest yaw rate, rad/s.
    pub max_angular_rad_s: f64,
    /// Largest acceleration, m/s².
    pub max_accel_m_s2: f64,
    /// Largest deceleration, m/s².
    pub max_decel_m_s2: f64,
    /// Largest yaw acceleration, rad/s².
    pub max_angular_accel_rad_s2: f64,
    /// Platform.
    pub drive: Drive,
}

impl FollowerParams {
    /// From a validated robot file.
    pub fn from_config(cfg: &RobotConfig) -> Self {
        let f = &cfg.follower;
        let l = &cfg.limits;
        Self {
            rate_hz: f.rate_hz,
            lookahead_min_m: f.lookahead_min_m,
            lookahead_max_m: f.lookahead_max_m,
            lookahead_time_s: f.lookahead_time_s,
            rotate_to_heading_rad: f.rotate_to_heading_rad,
            approach_distance_m: f.approach_distance_m,
            min_approach_speed_m_s: f.min_approach_speed_m_s,
            curvature_min_radius_m: f.curvature_min_radius_m,
            abort_off_path_m: f.abort_off_path_m,
            pose_timeout_s: cfg.safety.odometry_timeout_s,
            driver_status_timeout_s: Some(crate::gateway::validate::Freshness::from_config(cfg).status_s),
            max_linear_m_s: l.max_linear_m_s,
            max_angular_rad_s: l.max_angular_rad_s,
            max_accel_m_s2: l.max_accel_m_s2,
            max_decel_m_s2: l.max_decel_m_s2,
            max_angular_accel_rad_s2: l.max_angular_accel_rad_s2,
            drive: match cfg.platform {
                Platform::DiffDrive(_) => Drive::DiffDrive,
                Platform::Quadruped { max_lateral_m_s } => Drive::Holonomic { max_lateral_m_s },
            },
        }
    }

    /// The nominal loop period, ns.
    pub fn period_ns(&self) -> u64 {
        let hz = if self.rate_hz.is_finite() && self.rate_hz > 0.0 { self.rate_hz } else { 50.0 };
        (1e9 / hz) as u64
    }
}

/// A velocity command (robot frame).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Command {
    /// Forward, m/s.
    pub vx_m_s: f64,
    /// Left, m/s.
    pub vy_m_s: f64,
    /// Yaw rate, rad/s.
    pub yaw_rate_rad_s: f64,
    /// Stop / velocity / stand.
    pub mode: MotionMode,
}

impl Command {
    /// The IPC payload (sequence and timestamp are set by the publisher).
    pub fn to_ipc(&self) -> VelocityCommand {
        VelocityCommand {
            vx_m_s: self.vx_m_s as f32,
            vy_m_s: self.vy_m_s as f32,
            yaw_rate_rad_s: self.yaw_rate_rad_s as f32,
            mode: self.mode as u8,
            ..VelocityCommand::default()
        }
    }

    /// Whether any velocity is non-zero.
    pub fn is_moving(&self) -> bool {
        self.vx_m_s != 0.0 || self.vy_m_s != 0.0 || self.yaw_rate_rad_s != 0.0
    }
}

/// The follower's report after a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Report {
    /// State.
    pub state: FollowState,
    /// Active or last plan.
    pub plan_id: Option<PlanId>,
    /// Fraction of the path done.
    pub progress: f64,
    /// Distance from the path, m.
    pub tracking_error_m: f64,
    /// Pose in the plan frame (the last known one).
    pub pose: Se2,
    /// Faults.
    pub faults: Faults,
    /// Whether the last pose came from the external source.
    pub external_pose: bool,
}

impl Report {
    /// The IPC payload (counters and stamps filled by the caller).
    pub fn to_ipc(&self, cmd: &Command) -> FollowerStatus {
        FollowerStatus {
            plan_id: self.plan_id.map_or(0, |p| p.0),
            has_plan: u8::from(self.plan_id.is_some()),
            faults: self.faults.0,
            pose: self.pose.to_pose(),
            progress: self.progress.clamp(0.0, 1.0) as f32,
            tracking_error_m: self.tracking_error_m.max(0.0) as f32,
            speed_m_s: cmd.vx_m_s.hypot(cmd.vy_m_s) as f32,
            yaw_rate_rad_s: cmd.yaw_rate_rad_s as f32,
            state: self.state as u8,
            ..FollowerStatus::default()
        }
    }
}

/// Why a plan could not be taken on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum AcceptError {
    /// No fresh pose to align the plan with.
    #[error("no fresh odometry or external pose to align the plan with")]
    NoFreshPose,
    /// The plan holds no usable point.
    #[error("plan has no usable points")]
    EmptyPlan,
    /// The driver is faulted, off or silent (the faults say which).
    #[error("driver not ready: {0}")]
    DriverNotReady(Faults),
}

#[derive(Debug, Clone)]
struct Active {
    id: PlanId,
    path: Path,
    tolerance_m: f64,
    max_speed_m_s: f64,
    plan_from_odom: Option<Se2>,
    plan_from_external: Option<Se2>,
    s: f64,
    rotating: bool,
    /// Since when the final stop is being held (the robot settling at the goal), ns.
    settling_since: Option<u64>,
    /// Creeps toward a goal the robot settled short of.
    creeps: u32,
}

/// The final stop is held at least this long before the goal is judged, s.
pub const SETTLE_MIN_S: f64 = 0.1;
/// ... and at most this long when the odometry never reads at rest, s.
pub const SETTLE_MAX_S: f64 = 1.0;
/// Below these the odometry reads "at rest": m/s, rad/s.
const REST_SPEED_M_S: f64 = 0.01;
const REST_YAW_RATE_RAD_S: f64 = 0.05;
/// Times the robot creeps on toward a goal it settled short of before giving up.
pub const MAX_CREEPS: u32 = 3;
/// Command-to-motion latency assumed for the final stop, in follower periods (this step's
/// command, the driver's next cycle, the platform's velocity lag).
const STOP_LEAD_PERIODS: f64 = 2.5;

/// The pure follower.
#[derive(Debug, Clone)]
pub struct Follower {
    params: FollowerParams,
    state: FollowState,
    active: Option<Active>,
    last_plan: Option<PlanId>,
    odom: Option<Odometry>,
    external: Option<Odometry>,
    driver: Option<DriverStatus>,
    /// Fault bits of every faulted driver status received since the last step.
    driver_latched: Faults,
    cmd: Command,
    last_step_ns: Option<u64>,
    report: Report,
}

impl Follower {
    /// An idle follower.
    pub fn new(params: FollowerParams) -> Self {
        Self {
            params,
            state: FollowState::Idle,
            active: None,
            last_plan: None,
            odom: None,
            external: None,
            driver: None,
            driver_latched: Faults::NONE,
            cmd: Command::default(),
            last_step_ns: None,
            report: Report {
                state: FollowState::Idle,
                plan_id: None,
                progress: 0.0,
                tracking_error_m: 0.0,
                pose: Se2::default(),
                faults: Faults::default(),
                external_pose: false,
            },
        }
    }

    /// The parameters.
    pub fn params(&self) -> &FollowerParams {
        &self.params
    }

    /// The state.
    pub fn state(&self) -> FollowState {
        self.state
    }

    /// The last report.
    pub fn report(&self) -> Report {
        self.report
    }

    /// A new odometry sample.
    pub fn on_odometry(&mut self, odom: Odometry) {
        if odom.pose.is_finite() && self.odom.is_none_or(|o| odom.timestamp_ns >= o.timestamp_ns) {
            self.odom = Some(odom);
        }
    }

    /// A new external pose sample.
    pub fn on_external_pose(&mut self, pose: Odometry) {
        if pose.pose.is_finite() && self.external.is_none_or(|o| pose.timestamp_ns >= o.timestamp_ns) {
            self.external = Some(pose);
        }
    }

    /// A driver status. Call it for every sample received (not only the newest): a fault that
    /// clears again before the next step still ends the plan.
    pub fn on_driver_status(&mut self, status: DriverStatus) {
        self.driver_latched = self.driver_latched.with(status.blocking_faults());
        if self.driver.is_none_or(|d| status.timestamp_ns >= d.timestamp_ns) {
            self.driver = Some(status);
        }
    }

    /// What keeps the driver from executing a plan now (none when it is not watched).
    fn driver_faults(&self, now_ns: u64) -> Faults {
        let Some(timeout_s) = self.params.driver_status_timeout_s else {
            return Faults::NONE;
        };
        let current = match self.driver {
            Some(d) if (now_ns.saturating_sub(d.timestamp_ns) as f64 * 1e-9) <= timeout_s => d.blocking_faults(),
            _ => Faults::DRIVER_DEAD,
        };
        current.with(self.driver_latched)
    }

    fn fresh(&self, sample: Option<Odometry>, now_ns: u64) -> Option<Odometry> {
        let s = sample?;
        let age = now_ns.saturating_sub(s.timestamp_ns) as f64 * 1e-9;
        (age <= self.params.pose_timeout_s).then_some(s)
    }

    /// Takes on a plan (replacing any active one), aligning it with the fresh pose sources.
    pub fn accept(&mut self, plan: &PlanBuffer, now_ns: u64) -> Result<(), AcceptError> {
        let start = Se2::from_pose(&plan.start);
        let driver = self.driver_faults(now_ns);
        if !driver.is_empty() {
            self.last_plan = Some(plan.plan_id());
            self.enter(FollowState::Fault);
            return Err(AcceptError::DriverNotReady(driver));
        }
        let odom = self.fresh(self.odom, now_ns);
        let ext = self.fresh(self.external, now_ns);
        if odom.is_none() && ext.is_none() {
            self.last_plan = Some(plan.plan_id());
            self.enter(FollowState::Fault);
            return Err(AcceptError::NoFreshPose);
        }
        let max_speed = f64::from(plan.max_speed_m_s);
        let pts = std::iter::once((start.x, start.y, plan.points().first().map_or(max_speed, |p| f64::from(p.speed_limit_m_s))))
            .chain(plan.points().iter().map(|p| (f64::from(p.x_m), f64::from(p.y_m), f64::from(p.speed_limit_m_s))));
        let Some(path) = Path::new(pts) else {
            self.last_plan = Some(plan.plan_id());
            self.enter(FollowState::Aborted);
            return Err(AcceptError::EmptyPlan);
        };
        let align = |o: Odometry| start.compose(&Se2::from_pose(&o.pose).inverse());
        self.active = Some(Active {
            id: plan.plan_id(),
            path,
            tolerance_m: f64::from(plan.goal_tolerance_m).max(1e-3),
            max_speed_m_s: if max_speed > 0.0 { max_speed } else { self.params.max_linear_m_s },
            plan_from_odom: odom.map(align),
            plan_from_external: ext.map(align),
            s: 0.0,
            rotating: false,
            settling_since: None,
            creeps: 0,
        });
        self.last_plan = Some(plan.plan_id());
        self.state = FollowState::Following;
        Ok(())
    }

    /// Cancels the plan `id` if it is the active one; returns whether it was.
    pub fn cancel(&mut self, id: PlanId) -> bool {
        if self.active.as_ref().is_some_and(|a| a.id == id) {
            self.enter(FollowState::Aborted);
            true
        } else {
            false
        }
    }

    /// Stops now, dropping any plan.
    pub fn stop(&mut self) {
        self.enter(FollowState::Stopped);
    }

    fn enter(&mut self, state: FollowState) {
        self.active = None;
        self.state = state;
    }

    fn stop_command(&self) -> Command {
        let mode = match self.params.drive {
            Drive::DiffDrive => MotionMode::Stop,
            Drive::Holonomic { .. } => MotionMode::Stand,
        };
        Command { mode, ..Command::default() }
    }

    /// One control step at `now_ns`.
    pub fn step(&mut self, now_ns: u64) -> (Command, Report) {
        let nominal = 1.0 / self.params.rate_hz.max(1.0);
        let dt = match self.last_step_ns {
            Some(t) => (now_ns.saturating_sub(t) as f64 * 1e-9).clamp(0.2 * nominal, 3.0 * nominal),
            None => nominal,
        };
        self.last_step_ns = Some(now_ns);

        let odom = self.fresh(self.odom, now_ns);
        let ext = self.fresh(self.external, now_ns);
        let mut faults = Faults::default();
        if odom.is_none() && ext.is_none() {
            faults = Faults(faults.0 | Faults::ODOMETRY_STALE.0);
        }
        let driver = self.driver_faults(now_ns);
        self.driver_latched = Faults::NONE;
        faults = faults.with(driver);

        let mut report = Report {
            state: self.state,
            plan_id: self.last_plan,
            progress: if self.state == FollowState::Reached { 1.0 } else { self.report.progress },
            tracking_error_m: self.report.tracking_error_m,
            pose: self.report.pose,
            faults,
            external_pose: false,
        };

        let Some(active) = self.active.as_mut() else {
            self.cmd = self.stop_command();
            report.state = self.state;
            self.report = report;
            return (self.cmd, report);
        };

        // The driver faulted, stopped or went silent: the plan ends here, it is not resumed.
        if !driver.is_empty() {
            self.enter(FollowState::Fault);
            self.cmd = self.stop_command();
            report.state = self.state;
            self.report = report;
            return (self.cmd, report);
        }

        // Pose in the plan frame: a fresh, aligned external pose first, then odometry.
        let pose = match (ext, active.plan_from_external, odom, active.plan_from_odom) {
            (Some(e), Some(t), _, _) => {
                report.external_pose = true;
                Some(t.compose(&Se2::from_pose(&e.pose)))
            }
            (_, _, Some(o), Some(t)) => Some(t.compose(&Se2::from_pose(&o.pose))),
            _ => None,
        };
        let Some(pose) = pose else {
            report.faults = Faults(report.faults.0 | Faults::ODOMETRY_STALE.0);
            self.enter(FollowState::Fault);
            self.cmd = self.stop_command();
            report.state = self.state;
            self.report = report;
            return (self.cmd, report);
        };
        report.pose = pose;

        let p = &self.params;
        let path = &active.path;
        let window_ahead = p.lookahead_max_m + 1.0;
        let proj = path.project((pose.x, pose.y), active.s, 0.25, window_ahead);
        active.s = active.s.max(proj.s).min(path.length());
        report.tracking_error_m = proj.distance;
        report.progress = if path.length() > 0.0 { (proj.s / path.length()).clamp(0.0, 1.0) } else { 1.0 };

        let goal = path.goal();
        let dist_goal = (pose.x - goal.0).hypot(pose.y - goal.1);
        // How far the goal is still ahead along the path's final direction (negative: passed).
        let (hs, hc) = path.heading_at(path.length()).sin_cos();
        let ahead = (goal.0 - pose.x) * hc + (goal.1 - pose.y) * hs;
        let near_end = path.length() - proj.s <= p.approach_distance_m.max(active.tolerance_m);

        // Final approach: the robot slows to `min_approach_speed_m_s` (the regulation below) and
        // stops *at* the goal: the stop is commanded when the goal is within the distance the
        // robot still travels after a stop command (latency, then the deceleration limit).
        // Then it is held until the robot is at rest, and only then is the goal judged: within
        // the tolerance → Reached; short of it → creep on (at most MAX_CREEPS times, forward
        // only: no reversing, no rotate-and-reposition loop); past or beside it → Aborted.
        let v_now = self.cmd.vx_m_s.hypot(self.cmd.vy_m_s);
        let lead_s = STOP_LEAD_PERIODS / p.rate_hz.max(1.0);
        let stop_dist = v_now * lead_s + v_now * v_now / (2.0 * p.max_decel_m_s2.max(1e-3));
        if active.settling_since.is_none() && near_end && ahead <= stop_dist {
            active.settling_since = Some(now_ns);
        }
        if let Some(since) = active.settling_since {
            let held_s = now_ns.saturating_sub(since) as f64 * 1e-9;
            let at_rest = odom.is_some_and(|o| {
                f64::from(o.vx_m_s).hypot(f64::from(o.vy_m_s)) < REST_SPEED_M_S && f64::from(o.yaw_rate_rad_s).abs() < REST_YAW_RATE_RAD_S
            });
            if held_s < SETTLE_MIN_S || (!at_rest && held_s < SETTLE_MAX_S) {
                self.cmd = self.stop_command();
                report.state = self.state;
                self.report = report;
                return (self.cmd, report);
            }
            let creep_stop = p.min_approach_speed_m_s * lead_s;
            if dist_goal <= active.tolerance_m && ahead <= active.tolerance_m.min(2.0 * creep_stop.max(0.005)) {
                report.progress = 1.0;
                self.enter(FollowState::Reached);
                self.cmd = self.stop_command();
                report.state = self.state;
                self.report = report;
                return (self.cmd, report);
            }
            if ahead > creep_stop && active.creeps < MAX_CREEPS {
                active.creeps += 1;
                active.settling_since = None;
            } else if dist_goal <= active.tolerance_m {
                report.progress = 1.0;
                self.enter(FollowState::Reached);
                self.cmd = self.stop_command();
                report.state = self.state;
                self.report = report;
                return (self.cmd, report);
            } else {
                report.faults = Faults(report.faults.0 | Faults::OFF_PATH.0);
                self.enter(FollowState::Aborted);
                self.cmd = self.stop_command();
                report.state = self.state;
                self.report = report;
                return (self.cmd, report);
            }
        }
        if proj.distance > p.abort_off_path_m {
            report.faults = Faults(report.faults.0 | Faults::OFF_PATH.0);
            self.enter(FollowState::Aborted);
            self.cmd = self.stop_command();
            report.state = self.state;
            self.report = report;
            return (self.cmd, report);
        }

        let input = control::Input {
            pose,
            s: proj.s,
            dist_goal,
            speed_cap: active.max_speed_m_s.min(path.speed_limit_at(proj.s)),
            dt,
            prev: self.cmd,
        };
        let cmd = match p.drive {
            Drive::DiffDrive => control::regulated_pure_pursuit(p, path, &input, &mut active.rotating),
            Drive::Holonomic { max_lateral_m_s } => {
                control::holonomic(p, max_lateral_m_s, path, &input, &mut active.rotating)
            }
        };
        self.cmd = cmd;
        report.state = self.state;
        self.report = report;
        (cmd, report)
    }
}

/// Wraps an angle (re-exported for the control laws).
pub(crate) fn wrap(a: f64) -> f64 {
    wrap_angle_rad(a)
}
