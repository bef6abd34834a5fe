//! IPC payloads → ROS 2 messages: pure functions from a borrowed sample (and the wall-clock
//! offset) to the [`shared_types::ros2`] message, with the frames of REP-105.
//!
//! * `map`: the plan frame (the ground under the planning camera, REP-103 axes: x forward,
//!   y left, z up). The plan, the follower's pose and an external pose are in it.
//! * `odom`: the driver's odometry frame (x forward, y left at the driver's start); continuous,
//!   drifts.
//! * `base_link`: the robot's body (x forward, y left, z up); commands and odometry twists are
//!   in it.
//!
//! The follower aligns a plan to odometry itself; that `map` → `odom` alignment is not on IPC,
//! so no `map` → `odom` transform is recorded (the follower's pose in `map` is in its status).

use shared_types::ipc::{DriverStatus, FollowerStatus, Odometry, PlanBuffer, VelocityCommand};
use shared_types::ros2::{self, Header, Point, Pose, PoseStamped, PoseWithCovariance, Quaternion, Time, Transform, TransformStamped, Twist, TwistStamped, TwistWithCovariance, Vector3};

/// The plan frame.
pub const MAP_FRAME: &str = "map";
/// The odometry frame.
pub const ODOM_FRAME: &str = "odom";
/// The robot's body.
pub const BASE_FRAME: &str = "base_link";

/// Monotonic (`CLOCK_MONOTONIC`, what IPC stamps carry) → Unix time, ns: the offset between
/// the two clocks, read once when the recording starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WallClock {
    /// Unix ns minus monotonic ns.
    pub offset_ns: i128,
}

impl WallClock {
    /// The offset now.
    pub fn now() -> Self {
        let mono = crate::clock::monotonic_now_ns();
        let unix = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
        Self { offset_ns: unix as i128 - i128::from(mono) }
    }

    /// Unix ns of a monotonic stamp (0 before the epoch, clamped).
    pub fn unix_ns(&self, monotonic_ns: u64) -> u64 {
        (i128::from(monotonic_ns) + self.offset_ns).clamp(0, i128::from(u64::MAX)) as u64
    }

    fn header(&self, monotonic_ns: u64, frame: &str) -> Header {
        Header { stamp: Time::from_ns(self.unix_ns(monotonic_ns)), frame_id: frame.to_string() }
    }
}

fn pose(x: f32, y: f32, yaw: f32) -> Pose {
    Pose { position: Point { x: f64::from(x), y: f64::from(y), z: 0.0 }, orientation: Quaternion::from_yaw(f64::from(yaw)) }
}

/// The plan as `nav_msgs/Path` in `map`: the start pose, then every waypoint, each facing the
/// next (the last one keeps the heading of the segment into it; a waypoint on top of its
/// predecessor keeps the previous heading).
pub fn path(plan: &PlanBuffer, clock: &WallClock) -> ros2::Path {
    let header = clock.header(plan.timestamp_ns, MAP_FRAME);
    let mut points: Vec<(f32, f32)> = Vec::with_capacity(plan.points().len() + 1);
    points.push((plan.start.x_m, plan.start.y_m));
    points.extend(plan.points().iter().map(|p| (p.x_m, p.y_m)));
    let mut yaw = plan.start.yaw_rad;
    let mut poses = Vec::with_capacity(points.len());
    for (i, &(x, y)) in points.iter().enumerate() {
        if i > 0
            && let Some(&(nx, ny)) = points.get(i + 1)
        {
            if (nx - x).hypot(ny - y) > 1e-6 {
                yaw = (ny - y).atan2(nx - x);
            }
        } else if i > 0 {
            let (px, py) = points[i - 1];
            if (x - px).hypot(y - py) > 1e-6 {
                yaw = (y - py).atan2(x - px);
            }
        }
        poses.push(PoseStamped { header: header.clone(), pose: pose(x, y, yaw) });
    }
    ros2::Path { header, poses }
}

/// A velocity command as `geometry_msgs/TwistStamped` in `base_link` (a Stop or Stand command
/// carries zero velocities).
pub fn twist(cmd: &VelocityCommand, clock: &WallClock) -> TwistStamped {
    TwistStamped {
        header: clock.header(cmd.timestamp_ns, BASE_FRAME),
        twist: Twist {
            linear: Vector3 { x: f64::from(cmd.vx_m_s), y: f64::from(cmd.vy_m_s), z: 0.0 },
            angular: Vector3 { x: 0.0, y: 0.0, z: f64::from(cmd.yaw_rate_rad_s) },
        },
    }
}

/// Odometry as `nav_msgs/Odometry`: the pose in `frame` (`odom` for the driver's, `map` for an
/// external pose), the twist in `base_link`; covariances zero (not estimated).
pub fn odometry(o: &Odometry, frame: &str, clock: &WallClock) -> ros2::Odometry {
    ros2::Odometry {
        header: clock.header(o.timestamp_ns, frame),
        child_frame_id: BASE_FRAME.to_string(),
        pose: PoseWithCovariance { pose: pose(o.pose.x_m, o.pose.y_m, o.pose.yaw_rad), covariance: [0.0; 36] },
        twist: TwistWithCovariance {
            twist: Twist {
                linear: Vector3 { x: f64::from(o.vx_m_s), y: f64::from(o.vy_m_s), z: 0.0 },
                angular: Vector3 { x: 0.0, y: 0.0, z: f64::from(o.yaw_rate_rad_s) },
            },
            covariance: [0.0; 36],
        },
    }
}

/// The driver's odometry as the `odom` → `base_link` transform on `/tf`.
pub fn tf(o: &Odometry, clock: &WallClock) -> ros2::TfMessage {
    let p = pose(o.pose.x_m, o.pose.y_m, o.pose.yaw_rad);
    ros2::TfMessage {
        transforms: vec![TransformStamped {
            header: clock.header(o.timestamp_ns, ODOM_FRAME),
            child_frame_id: BASE_FRAME.to_string(),
            transform: Transform { translation: Vector3 { x: p.position.x, y: p.position.y, z: 0.0 }, rotation: p.orientation },
        }],
    }
}

/// The driver's status as `dreamtonav_msgs/DriverStatus`.
pub fn driver_status(d: &DriverStatus, clock: &WallClock) -> ros2::DriverStatus {
    ros2::DriverStatus {
        header: clock.header(d.timestamp_ns, BASE_FRAME),
        state: d.state,
        state_name: format!("{:?}", d.state()),
        faults: d.faults,
        faults_text: d.faults().to_string(),
        commands_received: d.commands_received,
        watchdog_stops: d.watchdog_stops,
        frames_sent: d.frames_sent,
        frames_received: d.frames_received,
        io_errors: d.io_errors,
        battery_v: d.battery_v,
    }
}

/// The follower's status as `dreamtonav_msgs/FollowerStatus` (its pose in `map`).
pub fn follower_status(f: &FollowerStatus, clock: &WallClock) -> ros2::FollowerStatus {
    ros2::FollowerStatus {
        header: clock.header(f.timestamp_ns, MAP_FRAME),
        state: f.state,
        state_name: format!("{:?}", f.state()),
        has_plan: f.has_plan != 0,
        plan_id: f.plan_id,
        faults: f.faults,
        faults_text: f.faults().to_string(),
        pose: pose(f.pose.x_m, f.pose.y_m, f.pose.yaw_rad),
        progress: f.progress,
        tracking_error_m: f.tracking_error_m,
        speed_m_s: f.speed_m_s,
        yaw_rate_rad_s: f.yaw_rate_rad_s,
        commands_sent: f.commands_sent,
        overruns: f.overruns,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::geometry::Pose2;
    use shared_types::ipc::PathPoint;

    const CLOCK: WallClock = WallClock { offset_ns: 1_000_000_000_000 };

    #[test]
    fn a_plan_becomes_its_start_and_waypoints_facing_ahead() {
        let mut plan = PlanBuffer::EMPTY;
        plan.start = Pose2::new(1.0, 0.0, 0.3);
        plan.len = 3;
        plan.points[0] = PathPoint { x_m: 2.0, y_m: 0.0, speed_limit_m_s: 0.4 };
        plan.points[1] = PathPoint { x_m: 2.0, y_m: 1.0, speed_limit_m_s: 0.4 };
        plan.points[2] = PathPoint { x_m: 2.0, y_m: 1.0, speed_limit_m_s: 0.4 };
        plan.timestamp_ns = 5;
        let p = path(&plan, &CLOCK);
        assert_eq!(p.header.frame_id, "map");
        assert_eq!(p.header.stamp, Time { sec: 1000, nanosec: 5 });
        let xy: Vec<(f64, f64)> = p.poses.iter().map(|s| (s.pose.position.x, s.pose.position.y)).collect();
        assert_eq!(xy, [(1.0, 0.0), (2.0, 0.0), (2.0, 1.0), (2.0, 1.0)]);
        let yaw = |q: Quaternion| 2.0 * q.z.atan2(q.w);
        assert!((yaw(p.poses[0].pose.orientation) - 0.3).abs() < 1e-6);
        assert!((yaw(p.poses[1].pose.orientation) - std::f64::consts::FRAC_PI_2).abs() < 1e-6);
        // The duplicate last point keeps the heading into it.
        assert!((yaw(p.poses[3].pose.orientation) - std::f64::consts::FRAC_PI_2).abs() < 1e-6);
        assert!(shared_types::ros2::encode(&p).is_ok());
    }

    #[test]
    fn odometry_commands_and_status_carry_frames_and_values() {
        let o = Odometry { timestamp_ns: 7, pose: Pose2::new(0.5, -0.25, 1.0), vx_m_s: 0.2, yaw_rate_rad_s: -0.1, ..Odometry::default() };
        let m = odometry(&o, ODOM_FRAME, &CLOCK);
        assert_eq!((m.header.frame_id.as_str(), m.child_frame_id.as_str()), ("odom", "base_link"));
        assert_eq!((m.pose.pose.position.x, m.pose.pose.position.y), (0.5, -0.25));
        assert!((m.twist.twist.linear.x - 0.2).abs() < 1e-6 && (m.twist.twist.angular.z + 0.1).abs() < 1e-6);
        let t = tf(&o, &CLOCK);
        assert_eq!((t.transforms[0].header.frame_id.as_str(), t.transforms[0].transform.translation.x), ("odom", 0.5));
        let c = twist(&VelocityCommand { vx_m_s: 0.3, yaw_rate_rad_s: 0.5, mode: 1, ..VelocityCommand::default() }, &CLOCK);
        assert_eq!((c.header.frame_id.as_str(), c.twist.linear.x, c.twist.angular.z), ("base_link", f64::from(0.3f32), 0.5));
        let d = driver_status(&DriverStatus { state: 1, faults: 0, commands_received: 9, ..DriverStatus::default() }, &CLOCK);
        assert_eq!((d.state_name.as_str(), d.faults_text.as_str(), d.commands_received), ("Ready", "none", 9));
        let f = follower_status(&FollowerStatus { state: 2, has_plan: 1, plan_id: 4, progress: 1.0, ..FollowerStatus::default() }, &CLOCK);
        assert_eq!((f.state_name.as_str(), f.has_plan, f.plan_id, f.header.frame_id.as_str()), ("Reached", true, 4, "map"));
        // An unknown state byte is kept as sent and named as the typed accessor reads it.
        assert_eq!(driver_status(&DriverStatus { state: 99, ..DriverStatus::default() }, &CLOCK).state_name, "Fault");
    }

    #[test]
    fn the_wall_clock_offset_is_applied_and_clamped() {
        assert_eq!(CLOCK.unix_ns(1), 1_000_000_000_001);
        assert_eq!(WallClock { offset_ns: -10 }.unix_ns(3), 0);
    }
}
