//! Pure checks of a plan against this robot, the plan's IPC form, and the status the gateway
//! streams. No I/O; the time is passed in.

use hw_config::RobotConfig;
use hw_config::robot::WallClock;
use shared_types::faults::Faults;
use shared_types::geometry::Pose2;
use shared_types::ipc::{DriverStatus, FollowerStatus, Odometry, PLAN_CAPACITY, PathPoint, PlanBuffer};
use shared_types::planner_to_robot::Plan;
use shared_types::robot_to_planner::{RefusalReason, Status};
use shared_types::state::{DriverState, FollowState};

/// What the gateway knows of the robot (newest samples from IPC).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RobotView {
    /// Newest odometry.
    pub odom: Option<Odometry>,
    /// Newest external pose.
    pub pose: Option<Odometry>,
    /// Newest driver status.
    pub driver: Option<DriverStatus>,
    /// Newest follower status.
    pub follower: Option<FollowerStatus>,
}

/// Which pose a plan's start is compared with: the robot file's `safety.start_check`.
pub use hw_config::robot::StartCheck;

/// How old a sample may be and still count, s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Freshness {
    /// Odometry and external pose.
    pub pose_s: f64,
    /// Driver and follower status.
    pub status_s: f64,
}

impl Freshness {
    /// From the robot file (odometry timeout; status 0.5 s or 5 odometry timeouts, the larger).
    pub fn from_config(cfg: &RobotConfig) -> Self {
        Self { pose_s: cfg.safety.odometry_timeout_s, status_s: (5.0 * cfg.safety.odometry_timeout_s).max(0.5) }
    }
}

fn fresh<T>(sample: Option<T>, ts: impl Fn(&T) -> u64, now_ns: u64, max_s: f64) -> Option<T> {
    let s = sample?;
    let age = now_ns.saturating_sub(ts(&s)) as f64 * 1e-9;
    (age <= max_s).then_some(s)
}

impl RobotView {
    /// Fresh odometry.
    pub fn fresh_odom(&self, now_ns: u64, f: &Freshness) -> Option<Odometry> {
        fresh(self.odom, |o| o.timestamp_ns, now_ns, f.pose_s)
    }
    /// Fresh external pose.
    pub fn fresh_pose(&self, now_ns: u64, f: &Freshness) -> Option<Odometry> {
        fresh(self.pose, |o| o.timestamp_ns, now_ns, f.pose_s)
    }
    /// Fresh driver status.
    pub fn fresh_driver(&self, now_ns: u64, f: &Freshness) -> Option<DriverStatus> {
        fresh(self.driver, |o| o.timestamp_ns, now_ns, f.status_s)
    }
    /// Fresh follower status.
    pub fn fresh_follower(&self, now_ns: u64, f: &Freshness) -> Option<FollowerStatus> {
        fresh(self.follower, |o| o.timestamp_ns, now_ns, f.status_s)
    }

    /// Faults that keep the robot from taking a plan: stale processes, driver faults, and what
    /// the follower itself reports as keeping it from starting (a follower that has not yet
    /// seen the driver, or sees its odometry stale, would refuse the plan the gateway passes
    /// on, so the gateway must not answer `Accepted`). A finished plan's `OFF_PATH` is an
    /// outcome, not a readiness fault.
    pub fn blocking_faults(&self, now_ns: u64, f: &Freshness) -> Faults {
        let mut bits = 0u32;
        if self.fresh_odom(now_ns, f).is_none() && self.fresh_pose(now_ns, f).is_none() {
            bits |= Faults::ODOMETRY_STALE.0;
        }
        match self.fresh_driver(now_ns, f) {
            None => bits |= Faults::DRIVER_DEAD.0,
            Some(d) => bits |= d.blocking_faults().0,
        }
        match self.fresh_follower(now_ns, f) {
            None => bits |= Faults::FOLLOWER_DEAD.0,
            Some(s) => bits |= s.faults().without(Faults::OFF_PATH).0,
        }
        Faults(bits)
    }
}

/// The highest sequence number the gateway accepts now: with a synchronized clock
/// (`network.clock`), the robot's Unix time in microseconds plus `network.max_plan_age_s` (an
/// honest planner numbers its frames from its own Unix time in microseconds); otherwise
/// [`MAX_SEQUENCE`](shared_types::wire::MAX_SEQUENCE).
pub fn sequence_ceiling(cfg: &RobotConfig, now_unix_us: u64) -> u64 {
    match cfg.network.clock {
        WallClock::Synchronized => now_unix_us.saturating_add((cfg.network.max_plan_age_s * 1e6) as u64),
        WallClock::Unsynchronized => shared_types::wire::MAX_SEQUENCE,
    }
}

/// With a synchronized clock: refuses a plan created more than `network.max_plan_age_s` before
/// or after `now_unix_ms` (a recorded plan, or a planner whose clock is off).
pub fn check_freshness(plan: &Plan, cfg: &RobotConfig, now_unix_ms: u64) -> Result<(), RefusalReason> {
    if cfg.network.clock == WallClock::Unsynchronized {
        return Ok(());
    }
    let max_age_ms = (cfg.network.max_plan_age_s * 1000.0) as u64;
    if plan.created_unix_ms.abs_diff(now_unix_ms) > max_age_ms {
        return Err(RefusalReason::PlanNotFresh { created_unix_ms: plan.created_unix_ms, robot_unix_ms: now_unix_ms, max_age_ms });
    }
    Ok(())
}

fn mm(v_m: f64) -> u32 {
    (v_m * 1000.0).round().clamp(0.0, f64::from(u32::MAX)) as u32
}

/// Checks a decoded (already bounds-checked) plan against this robot and its state.
///
/// In order: robot name, speeds against `limits.max_linear_m_s`, path length against
/// `safety.max_path_length_m`, readiness (fresh odometry, driver and follower alive), and the
/// start pose against `safety.max_start_offset_m`.
pub fn check_plan(
    plan: &Plan,
    cfg: &RobotConfig,
    view: &RobotView,
    now_ns: u64,
    start_check: StartCheck,
) -> Result<(), RefusalReason> {
    if plan.robot != cfg.name {
        return Err(RefusalReason::WrongRobot);
    }
    let limit_mm_s = mm(cfg.limits.max_linear_m_s);
    let requested = std::iter::once(u32::from(plan.max_speed_mm_s))
        .chain(plan.waypoints.iter().filter_map(|w| w.speed_cap_mm_s.map(|c| u32::from(c.get()))))
        .max()
        .unwrap_or(0);
    if requested > limit_mm_s {
        return Err(RefusalReason::SpeedAboveLimit { limit_mm_s, requested_mm_s: requested });
    }
    let length = plan.path_length_m();
    if length > cfg.safety.max_path_length_m {
        return Err(RefusalReason::PathTooLong { length_mm: mm(length), max_mm: mm(cfg.safety.max_path_length_m) });
    }
    if plan.waypoints.len() > PLAN_CAPACITY {
        return Err(RefusalReason::TooManyWaypoints { max: PLAN_CAPACITY as u32, actual: plan.waypoints.len() as u32 });
    }
    let f = Freshness::from_config(cfg);
    let faults = view.blocking_faults(now_ns, &f);
    if faults.0 != 0 {
        return Err(RefusalReason::NotReady { faults });
    }
    let reference = match start_check {
        StartCheck::Off => None,
        StartCheck::Odometry => view.fresh_odom(now_ns, &f),
        // Refuse rather than guess when the registered pose is missing or stale.
        StartCheck::ExternalPose => match view.fresh_pose(now_ns, &f) {
            Some(p) => Some(p),
            None => return Err(RefusalReason::NotReady { faults: Faults::POSE_STALE }),
        },
    };
    if let Some(r) = reference {
        let d = (plan.start.x_m() - f64::from(r.pose.x_m)).hypot(plan.start.y_m() - f64::from(r.pose.y_m));
        if d > cfg.safety.max_start_offset_m {
            return Err(RefusalReason::StartTooFar { distance_mm: mm(d), max_mm: mm(cfg.safety.max_start_offset_m) });
        }
    }
    Ok(())
}

/// The plan as the follower receives it (metres, the plan's speed cap where a waypoint has
/// none, capped by the robot's speed limit).
pub fn plan_buffer(plan: &Plan, cfg: &RobotConfig) -> PlanBuffer {
    let mut b = PlanBuffer::EMPTY;
    let robot_max = cfg.limits.max_linear_m_s;
    let plan_max = (f64::from(plan.max_speed_mm_s) / 1000.0).min(robot_max);
    b.plan_id = plan.plan_id.0;
    b.start = Pose2::new(plan.start.x_m() as f32, plan.start.y_m() as f32, plan.start.yaw_rad() as f32);
    b.goal_tolerance_m = f32::from(plan.goal_tolerance_mm) / 1000.0;
    b.max_speed_m_s = plan_max as f32;
    let n = plan.waypoints.len().min(PLAN_CAPACITY);
    b.len = n as u32;
    for (dst, w) in b.points.iter_mut().zip(plan.waypoints.iter().take(n)) {
        *dst = PathPoint {
            x_m: w.x_m() as f32,
            y_m: w.y_m() as f32,
            speed_limit_m_s: w.speed_cap_m_s().map_or(plan_max, |c| c.min(plan_max)) as f32,
        };
    }
    b
}

fn finite_or_zero(v: f32) -> f32 {
    if v.is_finite() { v } else { 0.0 }
}

/// The `Status` streamed to planners.
pub fn status(view: &RobotView, now_ns: u64, f: &Freshness) -> Status {
    let follower = view.fresh_follower(now_ns, f);
    let driver = view.fresh_driver(now_ns, f);
    let mut faults = view.blocking_faults(now_ns, f).0;
    if let Some(fs) = follower {
        faults |= fs.faults;
    }
    if let Some(d) = driver {
        faults |= d.faults;
    }
    let (plan_id, state, progress, pose, speed, yaw_rate, err) = match follower {
        Some(fs) => (
            fs.plan_id(),
            fs.state(),
            finite_or_zero(fs.progress).clamp(0.0, 1.0),
            fs.pose,
            finite_or_zero(fs.speed_m_s),
            finite_or_zero(fs.yaw_rate_rad_s),
            finite_or_zero(fs.tracking_error_m).max(0.0),
        ),
        None => (None, FollowState::Fault, 0.0, Pose2::default(), 0.0, 0.0, 0.0),
    };
    let pose = if pose.is_finite() { pose } else { Pose2::default() };
    Status {
        plan_id,
        state,
        driver: driver.map_or(DriverState::Off, |d| d.state()),
        progress,
        pose,
        speed_m_s: speed,
        yaw_rate_rad_s: yaw_rate,
        tracking_error_m: err,
        faults: Faults(faults),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::names::{PlanId, RobotName};
    use shared_types::planner_to_robot::{PlanFrame, PlanFrameKind, PoseMm, Waypoint};

    fn cfg() -> RobotConfig {
        RobotConfig::from_toml_str(hw_config::profiles::ROBOT_UGV_ODRIVE, "ugv-odrive.toml").unwrap()
    }

    fn plan(start_x: f64, speed_mm_s: u16, cap: Option<f64>) -> Plan {
        Plan {
            plan_id: PlanId(1),
            robot: RobotName::try_from("ugv-odrive").unwrap(),
            created_unix_ms: 0,
            frame: PlanFrame { kind: PlanFrameKind::GroundUnderFirstCamera, camera_height_mm: 0, camera_pitch_mrad: 0, camera_roll_mrad: 0 },
            start: PoseMm::from_metres(start_x, 0.0, 0.0).unwrap(),
            waypoints: vec![Waypoint::from_metres(start_x + 1.0, 0.0, cap).unwrap()],
            goal_tolerance_mm: 20,
            max_speed_mm_s: speed_mm_s,
        }
    }

    fn live_view(now: u64) -> RobotView {
        RobotView {
            odom: Some(Odometry { timestamp_ns: now, ..Default::default() }),
            pose: None,
            driver: Some(DriverStatus { timestamp_ns: now, state: DriverState::Ready as u8, ..Default::default() }),
            follower: Some(FollowerStatus { timestamp_ns: now, ..Default::default() }),
        }
    }

    #[test]
    fn checks_refuse_with_the_right_reason() {
        let c = cfg();
        let now = 10_000_000_000;
        let v = live_view(now);
        assert_eq!(check_plan(&plan(0.0, 500, None), &c, &v, now, StartCheck::Odometry), Ok(()));
        assert_eq!(
            check_plan(&plan(0.0, 500, Some(1.5)), &c, &v, now, StartCheck::Odometry),
            Err(RefusalReason::SpeedAboveLimit { limit_mm_s: 1000, requested_mm_s: 1500 })
        );
        assert_eq!(
            check_plan(&plan(0.8, 500, None), &c, &v, now, StartCheck::Odometry),
            Err(RefusalReason::StartTooFar { distance_mm: 800, max_mm: 500 })
        );
        assert_eq!(check_plan(&plan(0.8, 500, None), &c, &v, now, StartCheck::Off), Ok(()));
        // The external pose is the reference when configured; without a fresh one, refuse.
        assert_eq!(
            check_plan(&plan(0.8, 500, None), &c, &v, now, StartCheck::ExternalPose),
            Err(RefusalReason::NotReady { faults: Faults::POSE_STALE })
        );
        let mut ext = v;
        ext.pose = Some(Odometry { timestamp_ns: now, pose: Pose2::new(0.8, 0.0, 0.0), ..Default::default() });
        assert_eq!(check_plan(&plan(0.8, 500, None), &c, &ext, now, StartCheck::ExternalPose), Ok(()));
        assert_eq!(
            check_plan(&plan(0.0, 500, None), &c, &ext, now, StartCheck::ExternalPose),
            Err(RefusalReason::StartTooFar { distance_mm: 800, max_mm: 500 })
        );
        // Stale driver and follower: not ready.
        let later = now + 2_000_000_000;
        let Err(RefusalReason::NotReady { faults }) = check_plan(&plan(0.0, 500, None), &c, &v, later, StartCheck::Off) else {
            panic!("expected NotReady");
        };
        for f in [Faults::ODOMETRY_STALE, Faults::DRIVER_DEAD, Faults::FOLLOWER_DEAD] {
            assert!(faults.0 & f.0 != 0, "{faults}");
        }
        // A follower that has not yet seen the driver (just restarted) would refuse the plan:
        // so does the gateway, even though the gateway itself sees the driver ready.
        let mut blind = v;
        blind.follower = Some(FollowerStatus { timestamp_ns: now, faults: Faults::DRIVER_DEAD.0, ..Default::default() });
        assert_eq!(
            check_plan(&plan(0.0, 500, None), &c, &blind, now, StartCheck::Off),
            Err(RefusalReason::NotReady { faults: Faults::DRIVER_DEAD })
        );
        // A driver in Fault that names no fault bit is still not ready (the follower's rule too).
        let mut faulted = v;
        faulted.driver = Some(DriverStatus { timestamp_ns: now, state: DriverState::Fault as u8, ..Default::default() });
        assert_eq!(
            check_plan(&plan(0.0, 500, None), &c, &faulted, now, StartCheck::Off),
            Err(RefusalReason::NotReady { faults: Faults::CONTROLLER_ERROR })
        );
        // The last plan's outcome does not block the next one.
        blind.follower = Some(FollowerStatus { timestamp_ns: now, faults: Faults::OFF_PATH.0, ..Default::default() });
        assert_eq!(check_plan(&plan(0.0, 500, None), &c, &blind, now, StartCheck::Off), Ok(()));
    }

    #[test]
    fn plans_outside_the_age_window_are_refused_with_a_synchronized_clock() {
        let mut c = cfg();
        let now_ms = 1_766_000_000_000;
        let mut p = plan(0.0, 500, None);
        for (created, ok) in [(now_ms, true), (now_ms - 29_000, true), (now_ms + 29_000, true), (now_ms - 31_000, false), (0, false), (4_102_444_800_000, false)] {
            p.created_unix_ms = created;
            assert_eq!(check_freshness(&p, &c, now_ms).is_ok(), ok, "created {created}");
        }
        p.created_unix_ms = 0;
        assert_eq!(
            check_freshness(&p, &c, now_ms),
            Err(RefusalReason::PlanNotFresh { created_unix_ms: 0, robot_unix_ms: now_ms, max_age_ms: 30_000 })
        );
        assert_eq!(sequence_ceiling(&c, 1_000_000), 31_000_000);
        c.network.clock = WallClock::Unsynchronized;
        assert_eq!(check_freshness(&p, &c, now_ms), Ok(()));
        assert_eq!(sequence_ceiling(&c, 1_000_000), shared_types::wire::MAX_SEQUENCE);
    }

    #[test]
    fn plan_buffer_caps_speeds_and_keeps_points() {
        let c = cfg();
        let p = plan(0.2, 800, Some(0.3));
        let b = plan_buffer(&p, &c);
        assert_eq!((b.len, b.plan_id), (1, 1));
        assert!((b.max_speed_m_s - 0.8).abs() < 1e-6);
        assert!((b.points[0].speed_limit_m_s - 0.3).abs() < 1e-6);
        assert!((b.points[0].x_m - 1.2).abs() < 1e-6);
        assert!((b.start.x_m - 0.2).abs() < 1e-6);
        assert!((b.goal_tolerance_m - 0.02).abs() < 1e-6);
    }

    #[test]
    fn status_reports_dead_processes_as_faults() {
        let f = Freshness { pose_s: 0.2, status_s: 0.5 };
        let s = status(&RobotView::default(), 1_000_000_000, &f);
        assert_eq!(s.state, FollowState::Fault);
        assert_eq!(s.driver, DriverState::Off);
        assert!(s.faults.0 & Faults::DRIVER_DEAD.0 != 0 && s.faults.0 & Faults::FOLLOWER_DEAD.0 != 0);
        assert!(s.validate().is_ok());
    }
}
