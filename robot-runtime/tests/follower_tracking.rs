//! Closed-loop tracking on a kinematic plant with an injected clock: straight, arc and S-curve
//! plans for the differential drive (Regulated Pure Pursuit) and the quadruped (holonomic),
//! with RMS cross-track error ≤ 0.03 m and final error ≤ 0.02 m; plus stale odometry, cancel,
//! stop, plan alignment, and the driver watch (a driver fault or a silent driver ends the plan
//! for good: the robot moves again only on a new plan).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code

use hw_config::RobotConfig;
use hw_config::profiles;
use robot_runtime::follower::plant::KinematicPlant;
use robot_runtime::follower::{Follower, FollowerParams, Se2};
use robot_runtime::follower::AcceptError;
use shared_types::faults::Faults;
use shared_types::ipc::{DriverStatus, MotionMode, PLAN_CAPACITY, PathPoint, PlanBuffer};
use shared_types::names::PlanId;
use shared_types::state::{DriverState, FollowState};

const RATE_HZ: f64 = 50.0;

/// The robot file's parameters, without the driver watch (these loops have no driver; the
/// driver watch has tests of its own below, with [`watched`]).
fn params(profile: &str) -> FollowerParams {
    FollowerParams { driver_status_timeout_s: None, ..watched(profile) }
}

/// The robot file's parameters as the follower process uses them (driver status watched).
fn watched(profile: &str) -> FollowerParams {
    let cfg = RobotConfig::from_toml_str(profile, "robot.toml").unwrap();
    FollowerParams::from_config(&cfg)
}

fn plan(start: Se2, pts: &[(f64, f64)], max_speed: f32, tol_m: f32) -> PlanBuffer {
    assert!(pts.len() <= PLAN_CAPACITY);
    let mut b = PlanBuffer::EMPTY;
    b.plan_id = 7;
    b.start = start.to_pose();
    b.len = pts.len() as u32;
    b.max_speed_m_s = max_speed;
    b.goal_tolerance_m = tol_m;
    for (i, &(x, y)) in pts.iter().enumerate() {
        b.points[i] = PathPoint { x_m: x as f32, y_m: y as f32, speed_limit_m_s: max_speed };
    }
    b
}

/// Samples a curve given as heading(s) from `start` at 2 cm spacing, up to `length` m.
fn curve(start: Se2, length: f64, heading: impl Fn(f64) -> f64) -> Vec<(f64, f64)> {
    let ds = 0.002;
    let (mut x, mut y) = (start.x, start.y);
    let mut out = Vec::new();
    let mut s = 0.0;
    let mut next_emit = 0.02;
    while s < length - 1e-9 {
        let h = start.yaw + heading(s + 0.5 * ds);
        x += ds * h.cos();
        y += ds * h.sin();
        s += ds;
        if s >= next_emit - 1e-9 {
            out.push((x, y));
            next_emit += 0.02;
        }
    }
    out
}

fn dist_to_polyline(p: (f64, f64), poly: &[(f64, f64)]) -> f64 {
    poly.windows(2)
        .map(|w| {
            let (a, b) = (w[0], w[1]);
            let (dx, dy) = (b.0 - a.0, b.1 - a.1);
            let l2 = dx * dx + dy * dy;
            let t = if l2 > 0.0 { (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / l2).clamp(0.0, 1.0) } else { 0.0 };
            (p.0 - a.0 - t * dx).hypot(p.1 - a.1 - t * dy)
        })
        .fold(f64::INFINITY, f64::min)
}

struct Run {
    rms: f64,
    max: f64,
    final_err: f64,
    state: FollowState,
    steps: usize,
    /// Smallest forward speed commanded (negative: it reversed).
    min_vx: f64,
    /// Sign changes of the commanded yaw rate in the last 0.2 m (oscillation at the goal).
    end_yaw_flips: usize,
}

/// Runs follower + plant at 50 Hz with a manual clock until the follower leaves Following.
fn track(params: FollowerParams, odom_start: Se2, plan_start: Se2, pts: &[(f64, f64)], speed: f32) -> Run {
    track_tol(params, odom_start, plan_start, pts, speed, 0.01)
}

fn track_tol(params: FollowerParams, odom_start: Se2, plan_start: Se2, pts: &[(f64, f64)], speed: f32, tol_m: f32) -> Run {
    let mut follower = Follower::new(params);
    let mut plant = KinematicPlant::new(odom_start, &params);
    let dt_ns = (1e9 / RATE_HZ) as u64;
    let mut now = 1_000_000_000u64;
    follower.on_odometry(plant.odometry(now));
    let buf = plan(plan_start, pts, speed, tol_m);
    let goal = *pts.last().unwrap();
    let (mut min_vx, mut end_yaw_flips, mut last_w) = (0.0f64, 0usize, 0.0f64);
    follower.accept(&buf, now).unwrap();
    // Ground truth: the plan frame as the test knows it.
    let plan_from_odom = plan_start.compose(&odom_start.inverse());
    let mut poly = vec![(plan_start.x, plan_start.y)];
    poly.extend_from_slice(pts);
    let (mut sum2, mut n, mut max) = (0.0, 0usize, 0.0f64);
    let mut steps = 0;
    let mut state = FollowState::Following;
    while steps < 200_000 / 50 * 10 {
        let (cmd, report) = follower.step(now);
        state = report.state;
        if state != FollowState::Following {
            assert!(!cmd.is_moving(), "a stop follows the end of a plan");
            break;
        }
        min_vx = min_vx.min(cmd.vx_m_s);
        let here = plan_from_odom.compose(&plant.pose);
        if (here.x - goal.0).hypot(here.y - goal.1) < 0.2 {
            // Turns of at least 0.02 rad/s (below that it is numerical noise on a straight).
            if cmd.yaw_rate_rad_s.abs() >= 0.02 {
                if cmd.yaw_rate_rad_s * last_w < 0.0 {
                    end_yaw_flips += 1;
                }
                last_w = cmd.yaw_rate_rad_s;
            }
        }
        plant.advance(&cmd.to_ipc(), dt_ns as f64 * 1e-9);
        now += dt_ns;
        follower.on_odometry(plant.odometry(now));
        let p = plan_from_odom.compose(&plant.pose);
        let e = dist_to_polyline((p.x, p.y), &poly);
        sum2 += e * e;
        n += 1;
        max = max.max(e);
        steps += 1;
    }
    // Let the plant come to rest under stop commands.
    for _ in 0..50 {
        let (cmd, _) = follower.step(now);
        plant.advance(&cmd.to_ipc(), dt_ns as f64 * 1e-9);
        now += dt_ns;
        follower.on_odometry(plant.odometry(now));
    }
    let p = plan_from_odom.compose(&plant.pose);
    Run { rms: (sum2 / n.max(1) as f64).sqrt(), max, final_err: (p.x - goal.0).hypot(p.y - goal.1), state, steps, min_vx, end_yaw_flips }
}

fn check(name: &str, r: &Run) {
    println!(
        "{name}: state {:?}, steps {}, rms {:.4} m, max {:.4} m, final {:.4} m",
        r.state, r.steps, r.rms, r.max, r.final_err
    );
    assert_eq!(r.state, FollowState::Reached, "{name}");
    assert!(r.rms <= 0.03, "{name}: rms {:.4} m", r.rms);
    assert!(r.final_err <= 0.02, "{name}: final error {:.4} m", r.final_err);
}

const ODOM_START: Se2 = Se2::new(3.0, -2.0, 1.1);
const PLAN_START: Se2 = Se2::new(0.5, 0.2, 0.3);

fn straight() -> Vec<(f64, f64)> {
    curve(PLAN_START, 3.0, |_| 0.0)
}
fn arc() -> Vec<(f64, f64)> {
    // Radius 1.0 m, 120 degrees.
    curve(PLAN_START, 1.0 * 2.0 * std::f64::consts::PI / 3.0, |s| s / 1.0)
}
fn s_curve() -> Vec<(f64, f64)> {
    // Two opposite arcs of radius 1.2 m, 60 degrees each, joined by 0.5 m straight.
    let r = 1.2;
    let a = r * std::f64::consts::PI / 3.0;
    curve(PLAN_START, 2.0 * a + 0.5, move |s| {
        if s < a {
            s / r
        } else if s < a + 0.5 {
            a / r
        } else {
            a / r - (s - a - 0.5) / r
        }
    })
}

#[test]
fn diff_drive_tracks_straight_arc_and_s_curve() {
    let p = params(profiles::ROBOT_UGV_ODRIVE);
    check("diff straight", &track(p, ODOM_START, PLAN_START, &straight(), 0.5));
    check("diff arc", &track(p, ODOM_START, PLAN_START, &arc(), 0.4));
    check("diff s-curve", &track(p, ODOM_START, PLAN_START, &s_curve(), 0.4));
}

#[test]
fn quadruped_tracks_straight_arc_and_s_curve() {
    let p = params(profiles::ROBOT_GO1);
    check("quad straight", &track(p, ODOM_START, PLAN_START, &straight(), 0.5));
    check("quad arc", &track(p, ODOM_START, PLAN_START, &arc(), 0.4));
    check("quad s-curve", &track(p, ODOM_START, PLAN_START, &s_curve(), 0.4));
}

#[test]
fn plan_behind_the_robot_turns_in_place_first() {
    let p = params(profiles::ROBOT_UGV_ODRIVE);
    // The path leaves backwards from the start pose: rotate-to-heading, then track.
    let start = PLAN_START;
    let pts = curve(Se2::new(start.x, start.y, start.yaw + std::f64::consts::PI), 1.5, |_| 0.0);
    let r = track(p, ODOM_START, start, &pts, 0.4);
    println!("behind: {:?} final {:.4}", r.state, r.final_err);
    assert_eq!(r.state, FollowState::Reached);
    assert!(r.final_err <= 0.02);
}

#[test]
fn stale_odometry_stops_with_a_fault() {
    let p = params(profiles::ROBOT_UGV_ODRIVE);
    let mut f = Follower::new(p);
    let mut plant = KinematicPlant::new(ODOM_START, &p);
    let mut now = 5_000_000_000u64;
    f.on_odometry(plant.odometry(now));
    f.accept(&plan(PLAN_START, &straight(), 0.5, 0.01), now).unwrap();
    let mut moving = false;
    for _ in 0..25 {
        let (cmd, _) = f.step(now);
        moving |= cmd.is_moving();
        plant.advance(&cmd.to_ipc(), 0.02);
        now += 20_000_000;
        f.on_odometry(plant.odometry(now));
    }
    assert!(moving);
    // Odometry stops arriving: after odometry_timeout_s (0.2 s) the follower faults and stops.
    let mut t_fault = None;
    for i in 0..30 {
        now += 20_000_000;
        let (cmd, r) = f.step(now);
        if r.state == FollowState::Fault {
            assert!(!cmd.is_moving());
            assert_eq!(cmd.mode, MotionMode::Stop);
            assert!(r.faults.0 & shared_types::faults::Faults::ODOMETRY_STALE.0 != 0);
            t_fault = Some(i);
            break;
        }
    }
    let i = t_fault.expect("follower faulted");
    assert!((8..=12).contains(&i), "fault after {i} steps of 20 ms");
    // Fresh odometry again does not resume the plan.
    f.on_odometry(plant.odometry(now));
    let (cmd, r) = f.step(now);
    assert_eq!(r.state, FollowState::Fault);
    assert!(!cmd.is_moving());
}

#[test]
fn plan_without_fresh_pose_is_not_taken_on() {
    let p = params(profiles::ROBOT_UGV_ODRIVE);
    let mut f = Follower::new(p);
    let mut plant = KinematicPlant::new(ODOM_START, &p);
    f.on_odometry(plant.odometry(1_000_000_000));
    let err = f.accept(&plan(PLAN_START, &straight(), 0.5, 0.01), 2_000_000_000).unwrap_err();
    assert_eq!(err, robot_runtime::follower::AcceptError::NoFreshPose);
    let (cmd, r) = f.step(2_000_000_000);
    assert!(!cmd.is_moving());
    assert_eq!(r.state, FollowState::Fault);
}

#[test]
fn cancel_and_stop_end_the_plan() {
    let p = params(profiles::ROBOT_UGV_ODRIVE);
    for cancel in [true, false] {
        let mut f = Follower::new(p);
        let mut plant = KinematicPlant::new(ODOM_START, &p);
        let mut now = 1_000_000_000u64;
        f.on_odometry(plant.odometry(now));
        f.accept(&plan(PLAN_START, &straight(), 0.5, 0.01), now).unwrap();
        for _ in 0..20 {
            let (cmd, _) = f.step(now);
            plant.advance(&cmd.to_ipc(), 0.02);
            now += 20_000_000;
            f.on_odometry(plant.odometry(now));
        }
        if cancel {
            assert!(!f.cancel(PlanId(99)), "another plan's cancel is ignored");
            assert_eq!(f.state(), FollowState::Following);
            assert!(f.cancel(PlanId(7)));
        } else {
            f.stop();
        }
        let (cmd, r) = f.step(now);
        assert!(!cmd.is_moving());
        assert_eq!(r.state, if cancel { FollowState::Aborted } else { FollowState::Stopped });
        assert_eq!(r.plan_id, Some(PlanId(7)));
    }
}

#[test]
fn external_pose_is_preferred_while_fresh() {
    let p = params(profiles::ROBOT_UGV_ODRIVE);
    let mut f = Follower::new(p);
    let mut plant = KinematicPlant::new(ODOM_START, &p);
    let now = 1_000_000_000u64;
    f.on_odometry(plant.odometry(now));
    // The external source sees the robot in its own frame.
    let ext_from_odom = Se2::new(-1.0, 4.0, -0.4);
    let mut ext = plant.odometry(now);
    ext.pose = ext_from_odom.compose(&plant.pose).to_pose();
    f.on_external_pose(ext);
    f.accept(&plan(PLAN_START, &straight(), 0.5, 0.01), now).unwrap();
    let (_, r) = f.step(now);
    assert!(r.external_pose);
    let d = (r.pose.x - PLAN_START.x).hypot(r.pose.y - PLAN_START.y);
    assert!(d < 1e-5, "aligned pose {:?}", r.pose);
    // The external source goes stale; odometry takes over seamlessly.
    let later = now + 500_000_000;
    f.on_odometry(plant.odometry(later));
    let (_, r) = f.step(later);
    assert!(!r.external_pose);
    assert_eq!(r.state, FollowState::Following);
    let d = (r.pose.x - PLAN_START.x).hypot(r.pose.y - PLAN_START.y);
    assert!(d < 1e-5);
}

/// Seeded odometry noise (σ 2 mm, 2 mrad) and one period of odometry delay: the bounds still hold.
#[test]
fn tracking_bounds_hold_with_noisy_delayed_odometry() {
    use rand::{Rng, SeedableRng};
    for (name, profile) in [("diff", profiles::ROBOT_UGV_ODRIVE), ("quad", profiles::ROBOT_GO1)] {
        let p = params(profile);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(20261214);
        let mut gauss = move |sigma: f64| {
            let (u1, u2): (f64, f64) = (rng.random::<f64>().max(1e-12), rng.random::<f64>());
            sigma * (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
        };
        let pts = s_curve();
        let mut follower = Follower::new(p);
        let mut plant = KinematicPlant::new(ODOM_START, &p);
        let dt_ns = (1e9 / RATE_HZ) as u64;
        let mut now = 1_000_000_000u64;
        follower.on_odometry(plant.odometry(now));
        follower.accept(&plan(PLAN_START, &pts, 0.4, 0.01), now).unwrap();
        let plan_from_odom = PLAN_START.compose(&ODOM_START.inverse());
        let mut poly = vec![(PLAN_START.x, PLAN_START.y)];
        poly.extend_from_slice(&pts);
        let mut delayed = plant.odometry(now);
        let (mut sum2, mut n) = (0.0, 0usize);
        let mut state = FollowState::Following;
        for _ in 0..5000 {
            let (cmd, r) = follower.step(now);
            state = r.state;
            if state != FollowState::Following {
                break;
            }
            plant.advance(&cmd.to_ipc(), dt_ns as f64 * 1e-9);
            now += dt_ns;
            // Deliver the previous sample (one period late, stamped when measured).
            follower.on_odometry(delayed);
            let mut o = plant.odometry(now);
            o.pose.x_m += gauss(0.002) as f32;
            o.pose.y_m += gauss(0.002) as f32;
            o.pose.yaw_rad += gauss(0.002) as f32;
            delayed = o;
            let q = plan_from_odom.compose(&plant.pose);
            let e = dist_to_polyline((q.x, q.y), &poly);
            sum2 += e * e;
            n += 1;
        }
        for _ in 0..50 {
            let (cmd, _) = follower.step(now);
            plant.advance(&cmd.to_ipc(), dt_ns as f64 * 1e-9);
            now += dt_ns;
        }
        let q = plan_from_odom.compose(&plant.pose);
        let goal = *pts.last().unwrap();
        let rms = (sum2 / n.max(1) as f64).sqrt();
        let final_err = (q.x - goal.0).hypot(q.y - goal.1);
        println!("{name} noisy s-curve: {state:?}, rms {rms:.4} m, final {final_err:.4} m");
        assert_eq!(state, FollowState::Reached, "{name}");
        assert!(rms <= 0.03, "{name}: rms {rms:.4}");
        assert!(final_err <= 0.02, "{name}: final {final_err:.4}");
    }
}

// ------------------------------------------------------------------ the driver watch

fn driver(state: DriverState, faults: Faults, now_ns: u64) -> DriverStatus {
    DriverStatus { timestamp_ns: now_ns, state: state as u8, faults: faults.0, battery_v: f32::NAN, ..Default::default() }
}

/// A follower on a plant at 50 Hz with a manual clock; the driver's status is whatever the test
/// says (`None`: silent), sent every step.
struct Loop {
    f: Follower,
    plant: KinematicPlant,
    now: u64,
    driver: Option<(DriverState, Faults)>,
}

impl Loop {
    fn new(profile: &str) -> Self {
        let p = watched(profile);
        assert!(p.driver_status_timeout_s.is_some(), "the robot file's follower watches the driver");
        let mut l = Self { f: Follower::new(p), plant: KinematicPlant::new(ODOM_START, &p), now: 5_000_000_000, driver: None };
        l.feed();
        l
    }

    fn feed(&mut self) {
        self.f.on_odometry(self.plant.odometry(self.now));
        if let Some((state, faults)) = self.driver {
            self.f.on_driver_status(driver(state, faults, self.now));
        }
    }

    /// One period: step, drive the plant, advance the clock, deliver the samples.
    fn step(&mut self) -> (robot_runtime::follower::Command, robot_runtime::follower::Report) {
        let (cmd, r) = self.f.step(self.now);
        self.plant.advance(&cmd.to_ipc(), 0.02);
        self.now += 20_000_000;
        self.feed();
        (cmd, r)
    }

    /// A plan from where the robot is now (the plan frame is the odometry frame here).
    fn plan_here(&self, id: u32) -> PlanBuffer {
        let here = self.plant.pose;
        let mut b = plan(here, &curve(here, 1.0, |_| 0.0), 0.5, 0.01);
        b.plan_id = id;
        b
    }

    /// Runs `n` periods and returns whether any command moved.
    fn run(&mut self, n: usize) -> bool {
        (0..n).fold(false, |moved, _| self.step().0.is_moving() || moved)
    }
}

/// The HIL bug: the controller's heartbeat is lost mid-plan (the driver reports a fault and
/// holds zero) while odometry stays fresh; when the heartbeat returns the old plan must not
/// resume. Only a new plan moves the robot again.
#[test]
fn driver_fault_ends_the_plan_and_it_is_not_resumed() {
    for (name, profile, stop_mode) in
        [("diff", profiles::ROBOT_UGV_ODRIVE, MotionMode::Stop), ("quad", profiles::ROBOT_GO1, MotionMode::Stand)]
    {
        let mut l = Loop::new(profile);
        l.driver = Some((DriverState::Stopped, Faults::NONE));
        l.feed();
        l.f.accept(&plan(PLAN_START, &straight(), 0.5, 0.01), l.now).unwrap();
        l.driver = Some((DriverState::Ready, Faults::NONE));
        assert!(l.run(25), "{name}: the plan drives");
        assert_eq!(l.f.state(), FollowState::Following);

        // Heartbeat lost: the very next step ends the plan with the driver's fault.
        l.driver = Some((DriverState::Fault, Faults::CONTROLLER_HEARTBEAT_LOST));
        l.feed();
        let (cmd, r) = l.step();
        assert_eq!(r.state, FollowState::Fault, "{name}");
        assert!(r.faults.contains(Faults::CONTROLLER_HEARTBEAT_LOST), "{name}: {}", r.faults);
        assert!(!cmd.is_moving(), "{name}");
        assert_eq!(cmd.mode, stop_mode, "{name}");
        assert_eq!(r.plan_id, Some(PlanId(7)), "{name}: the host is told which plan ended");
        assert_eq!(r.to_ipc(&cmd).state, FollowState::Fault as u8);
        assert!(!l.run(50), "{name}: zero commands while the driver is faulted");

        // The heartbeat returns (odometry fresh all along): still no motion, no plan.
        l.driver = Some((DriverState::Stopped, Faults::NONE));
        let pose = l.plant.pose;
        for _ in 0..150 {
            let (cmd, r) = l.step();
            assert!(!cmd.is_moving(), "{name}: the old plan is not resumed");
            assert_eq!(cmd.mode, stop_mode, "{name}");
            assert_ne!(r.state, FollowState::Following, "{name}");
        }
        let (_, r) = l.step();
        assert_eq!(r.state, FollowState::Fault, "{name}: the end of plan 7 stays reported");
        assert!(r.faults.is_empty(), "{name}: the fault itself cleared: {}", r.faults);
        let still = (l.plant.pose.x - pose.x).hypot(l.plant.pose.y - pose.y);
        assert!(still < 1e-3, "{name}: moved {still:.4} m after the fault cleared");

        // A new plan drives again, to its goal.
        l.f.accept(&l.plan_here(8), l.now).unwrap();
        l.driver = Some((DriverState::Ready, Faults::NONE));
        assert!(l.run(10), "{name}: a new plan moves the robot");
        let mut last = l.f.report();
        for _ in 0..1000 {
            last = l.step().1;
            if last.state != FollowState::Following {
                break;
            }
        }
        assert_eq!(last.state, FollowState::Reached, "{name}: {last:?}");
        assert_eq!(last.plan_id, Some(PlanId(8)));
    }
}

/// A fault that clears again within one period still ends the plan: every status counts.
#[test]
fn driver_fault_superseded_within_a_period_still_ends_the_plan() {
    let mut l = Loop::new(profiles::ROBOT_UGV_ODRIVE);
    l.driver = Some((DriverState::Ready, Faults::NONE));
    l.feed();
    l.f.accept(&plan(PLAN_START, &straight(), 0.5, 0.01), l.now).unwrap();
    assert!(l.run(25));
    l.f.on_driver_status(driver(DriverState::Fault, Faults::CONTROLLER_ERROR, l.now));
    l.f.on_driver_status(driver(DriverState::Ready, Faults::NONE, l.now + 1));
    let (cmd, r) = l.step();
    assert_eq!(r.state, FollowState::Fault);
    assert!(r.faults.contains(Faults::CONTROLLER_ERROR), "{}", r.faults);
    assert!(!cmd.is_moving());
    assert!(!l.run(100), "not resumed");
    assert_ne!(l.f.state(), FollowState::Following);
}

/// The driver's status is a watchdog: when it stops arriving (odometry still fresh) the plan ends
/// with `DRIVER_DEAD` after the timeout; when it returns the plan is not resumed.
#[test]
fn stale_driver_status_ends_the_plan_and_it_is_not_resumed() {
    let mut l = Loop::new(profiles::ROBOT_UGV_ODRIVE);
    let timeout_s = l.f.params().driver_status_timeout_s.unwrap();
    l.driver = Some((DriverState::Ready, Faults::NONE));
    l.feed();
    l.f.accept(&plan(PLAN_START, &straight(), 0.5, 0.01), l.now).unwrap();
    assert!(l.run(25));
    let t_silent = l.now;
    l.driver = None;
    let mut ended = None;
    for _ in 0..200 {
        let (cmd, r) = l.step();
        if r.state != FollowState::Following {
            assert_eq!(r.state, FollowState::Fault);
            assert!(r.faults.contains(Faults::DRIVER_DEAD), "{}", r.faults);
            assert!(!cmd.is_moving());
            ended = Some((l.now - 20_000_000 - t_silent) as f64 * 1e-9);
            break;
        }
        assert!(cmd.is_moving() || r.progress > 0.9, "still following while the status is fresh");
    }
    let after = ended.expect("the plan ended when the driver went silent");
    assert!((after - timeout_s).abs() <= 0.021 + 1e-9, "ended {after:.3} s after the last status (timeout {timeout_s} s)");
    assert!(!l.run(50), "zero while the driver is silent");
    // The driver is back: nothing moves, the fault clears, the plan stays ended.
    l.driver = Some((DriverState::Stopped, Faults::NONE));
    assert!(!l.run(150));
    let r = l.f.report();
    assert_eq!(r.state, FollowState::Fault);
    assert!(r.faults.is_empty(), "{}", r.faults);
    // A new plan drives.
    l.f.accept(&l.plan_here(9), l.now).unwrap();
    l.driver = Some((DriverState::Ready, Faults::NONE));
    assert!(l.run(10));
    assert_eq!(l.f.state(), FollowState::Following);
}

/// A plan is not taken on while the driver is faulted, off or silent (or never heard from).
#[test]
fn plan_is_not_taken_on_while_the_driver_is_not_ready() {
    let cases = [
        (None, Faults::DRIVER_DEAD),
        (Some((DriverState::Fault, Faults::CONTROLLER_HEARTBEAT_LOST)), Faults::CONTROLLER_HEARTBEAT_LOST),
        (Some((DriverState::Off, Faults::NONE)), Faults::DRIVER_DEAD),
    ];
    for (status, want) in cases {
        let mut l = Loop::new(profiles::ROBOT_UGV_ODRIVE);
        l.driver = status;
        l.feed();
        let err = l.f.accept(&plan(PLAN_START, &straight(), 0.5, 0.01), l.now).unwrap_err();
        assert_eq!(err, AcceptError::DriverNotReady(want), "{status:?}");
        let (cmd, r) = l.step();
        assert!(!cmd.is_moving());
        assert_eq!(r.state, FollowState::Fault);
        assert_eq!(r.plan_id, Some(PlanId(7)));
        assert!(r.faults.contains(want), "{status:?}: {}", r.faults);
    }
    // A stale status counts as silent.
    let mut l = Loop::new(profiles::ROBOT_UGV_ODRIVE);
    l.f.on_driver_status(driver(DriverState::Ready, Faults::NONE, l.now));
    l.now += 2_000_000_000;
    l.feed();
    assert_eq!(l.f.accept(&plan(PLAN_START, &straight(), 0.5, 0.01), l.now), Err(AcceptError::DriverNotReady(Faults::DRIVER_DEAD)));
}

/// With the 5 cm tolerance the plans carry, the follower still stops at the goal (not at the
/// edge of the tolerance), forward only and without turning back and forth at the end.
#[test]
fn final_approach_stops_at_the_goal_not_at_the_edge_of_the_tolerance() {
    let mut finals = Vec::new();
    for (profile, kind) in [(profiles::ROBOT_UGV_ODRIVE, "diff"), (profiles::ROBOT_SCOUT_MINI, "scout"), (profiles::ROBOT_GO1, "quad")] {
        for (name, pts) in [("straight", straight()), ("arc", arc()), ("s-curve", s_curve())] {
            let r = track_tol(params(profile), ODOM_START, PLAN_START, &pts, 0.5, 0.05);
            println!(
                "{kind} {name} (tolerance 0.05 m): {:?}, final {:.4} m, min vx {:.3} m/s, yaw-rate flips in the last 0.2 m {}",
                r.state, r.final_err, r.min_vx, r.end_yaw_flips
            );
            assert_eq!(r.state, FollowState::Reached, "{kind} {name}");
            assert!(r.final_err <= 0.01, "{kind} {name}: final error {:.4} m", r.final_err);
            assert!(r.min_vx >= 0.0, "{kind} {name}: reversed ({:.3} m/s)", r.min_vx);
            assert!(r.end_yaw_flips <= 1, "{kind} {name}: {} yaw-rate reversals at the goal", r.end_yaw_flips);
            finals.push(r.final_err);
        }
    }
    finals.sort_by(f64::total_cmp);
    println!("final errors (0.05 m tolerance): median {:.4} m, max {:.4} m", finals[finals.len() / 2], finals[finals.len() - 1]);
}
