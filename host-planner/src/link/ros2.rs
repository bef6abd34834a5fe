//! `dreamtonav send --ros2 TOPIC`: a plan published on a ROS 2 graph as `nav_msgs/msg/Path`,
//! over DDS with RustDDS (pure Rust; no ROS installation), instead of the DreamToNav wire.
//!
//! * In: a [`Plan`] (from a plan file), the ROS 2 topic, a DDS domain, optionally one network
//!   interface, how long to wait for subscribers.
//! * Out: one `nav_msgs/msg/Path` in frame `map` (REP-105: the plan frame is the fixed world
//!   frame a Nav2 stack plans in): the start pose and every waypoint, z = 0, each pose's yaw
//!   along the path (the start's own yaw for the first), stamped with the wall clock.
//!
//! The DDS names are those ROS 2's `rmw` layer gives (`rt/` + the topic; the type
//! `nav_msgs::msg::dds_::Path_`), CDR little-endian in the `.msg` layout of Humble, Jazzy and
//! Kilted ([`shared_types::ros2`]); no type hash is advertised (Iron and later match a writer
//! without one by name). QoS: reliable, transient local, keep last 1 — a latched plan, so a
//! subscriber that starts within the wait still gets it (a subscriber must ask for transient
//! local to see a sample written before it existed; a volatile one sees it if it matched first).
//! [`publish`] writes once, then waits until at least one subscriber has matched and every
//! one still matched has acknowledged the sample (RTPS ACKNACK), or the wait runs out; the participant leaves the
//! graph when it returns. Nothing reaches the robot's runtime this way: whatever listens on the
//! topic (a Nav2 stack, a ROS 2 robot) executes the plan.

use std::net::IpAddr;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use rustdds::policy::{Durability, History, Reliability};
use rustdds::{DataWriterStatus, DomainParticipantBuilder, QosPolicyBuilder, StatusEvented, TopicKind};
use shared_types::planner_to_robot::Plan;
use shared_types::ros2::{self, Header, Point, Pose, PoseStamped, Quaternion, Time};

/// The frame the path is published in.
pub const MAP_FRAME: &str = "map";
/// The ROS 2 message type.
pub const PATH_TYPE: &str = "nav_msgs/msg/Path";

/// Where and how to publish.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Ros2Target {
    /// The ROS 2 topic (`/plan`, `dreamtonav/plan`; a leading `/` is implied).
    pub topic: String,
    /// The DDS domain (ROS_DOMAIN_ID), 0..=232.
    pub domain_id: u16,
    /// Only this interface's IPv4 addresses (else every one RustDDS picks).
    pub interface: Option<String>,
    /// How long to wait for a subscriber to match and acknowledge.
    pub wait: Duration,
}

/// What [`publish`] saw.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Published {
    /// The DDS topic written (`rt/…`).
    pub dds_topic: String,
    /// The most subscribers matched at once.
    pub matched: i32,
    /// Every matched subscriber acknowledged the plan.
    pub acknowledged: bool,
    /// How long until then.
    pub elapsed: Duration,
}

/// Why a plan could not be published.
#[derive(Debug, thiserror::Error)]
pub enum Ros2Error {
    /// The topic name is not a valid ROS 2 name.
    #[error("ROS 2 topic {0:?} is not a valid name (letters, digits, '_' and '/' separators, not starting with a digit)")]
    BadTopic(String),
    /// The interface does not exist or has no IPv4 address.
    #[error("network interface {name:?}: {why}")]
    Interface {
        /// The name asked for.
        name: String,
        /// What is wrong.
        why: String,
    },
    /// DDS failed.
    #[error("DDS domain {domain}: {what}")]
    Dds {
        /// The domain.
        domain: u16,
        /// What failed.
        what: String,
    },
}

/// The DDS topic of a ROS 2 topic (`/plan` → `rt/plan`), or why it is not one.
pub fn dds_topic(topic: &str) -> Result<String, Ros2Error> {
    let name = topic.strip_prefix('/').unwrap_or(topic);
    let ok = !name.is_empty()
        && name.split('/').all(|part| {
            !part.is_empty() && !part.starts_with(|c: char| c.is_ascii_digit()) && part.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') && !part.contains("__")
        });
    if ok { Ok(format!("rt/{name}")) } else { Err(Ros2Error::BadTopic(topic.to_string())) }
}

/// The plan as a `nav_msgs/msg/Path` in [`MAP_FRAME`], stamped `stamp`.
pub fn path_message(plan: &Plan, stamp: Time) -> ros2::Path {
    let header = Header { stamp, frame_id: MAP_FRAME.to_string() };
    let mut points = vec![(plan.start.x_m(), plan.start.y_m())];
    points.extend(plan.waypoints.iter().map(|w| (w.x_m(), w.y_m())));
    let mut yaw = plan.start.yaw_rad();
    let poses = points
        .iter()
        .enumerate()
        .map(|(i, &(x, y))| {
            if i > 0 {
                // Along the path: toward the next point, or from the previous one at the end.
                let (a, b) = if let Some(&next) = points.get(i + 1) { ((x, y), next) } else { (points[i - 1], (x, y)) };
                if (b.0 - a.0).hypot(b.1 - a.1) > 1e-6 {
                    yaw = (b.1 - a.1).atan2(b.0 - a.0);
                }
            }
            PoseStamped { header: header.clone(), pose: Pose { position: Point { x, y, z: 0.0 }, orientation: Quaternion::from_yaw(yaw) } }
        })
        .collect();
    ros2::Path { header, poses }
}

fn interface_addrs(name: &str) -> Result<Vec<IpAddr>, Ros2Error> {
    let all = netdev::get_interfaces();
    let Some(i) = all.iter().find(|i| i.name == name) else {
        let names: Vec<&str> = all.iter().map(|i| i.name.as_str()).collect();
        return Err(Ros2Error::Interface { name: name.into(), why: format!("no such interface (have: {})", names.join(", ")) });
    };
    let addrs: Vec<IpAddr> = i.ipv4.iter().map(|n| IpAddr::V4(n.addr())).collect();
    if addrs.is_empty() {
        return Err(Ros2Error::Interface { name: name.into(), why: "it has no IPv4 address".into() });
    }
    Ok(addrs)
}

/// Publishes `plan` on `target` (see the module doc).
pub fn publish(plan: &Plan, target: &Ros2Target) -> Result<Published, Ros2Error> {
    let domain = target.domain_id;
    let dds = |what: &str, e: &dyn std::fmt::Debug| Ros2Error::Dds { domain, what: format!("{what}: {e:?}") };
    let dds_topic = dds_topic(&target.topic)?;
    let mut b = DomainParticipantBuilder::new(domain);
    if let Some(i) = &target.interface {
        b = b.with_only_networks(interface_addrs(i)?);
    }
    let dp = b.build().map_err(|e| dds("cannot create a participant", &e))?;
    let qos = QosPolicyBuilder::new()
        .reliability(Reliability::Reliable { max_blocking_time: rustdds::Duration::from_millis(100) })
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: 1 })
        .build();
    let ty = "nav_msgs::msg::dds_::Path_".to_string();
    let topic = dp.create_topic(dds_topic.clone(), ty, &qos, TopicKind::NoKey).map_err(|e| dds("cannot create the topic", &e))?;
    let publisher = dp.create_publisher(&qos).map_err(|e| dds("cannot create a publisher", &e))?;
    let writer = publisher.create_datawriter_no_key_cdr::<ros2::Path>(&topic, None).map_err(|e| dds("cannot create the writer", &e))?;
    let now = SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX));
    writer.write(path_message(plan, Time::from_ns(now)), None).map_err(|e| dds("cannot write the plan", &e))?;

    let started = Instant::now();
    let mut matched = 0;
    let acknowledged = loop {
        while let Some(st) = writer.try_recv_status() {
            if let DataWriterStatus::PublicationMatched { current, .. } = st {
                matched = matched.max(current.count());
            }
        }
        let left = target.wait.saturating_sub(started.elapsed());
        if matched > 0 {
            // Every matched reliable reader has the sample (historical data for a late one).
            if writer.wait_for_acknowledgments(left.min(Duration::from_millis(200))).unwrap_or(false) {
                break true;
            }
        } else {
            std::thread::sleep(left.min(Duration::from_millis(50)));
        }
        if started.elapsed() >= target.wait {
            break false;
        }
    };
    Ok(Published { dds_topic, matched, acknowledged, elapsed: started.elapsed() })
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::names::{PlanId, RobotName};
    use shared_types::planner_to_robot::{PlanFrame, PlanFrameKind, PoseMm, Waypoint};

    #[test]
    fn ros_topics_map_to_rmw_names_and_bad_ones_are_refused() {
        assert_eq!(dds_topic("/plan").unwrap(), "rt/plan");
        assert_eq!(dds_topic("dreamtonav/plan").unwrap(), "rt/dreamtonav/plan");
        for bad in ["", "/", "/a//b", "/9plan", "/pl an", "/a/", "/a__b"] {
            assert!(matches!(dds_topic(bad), Err(Ros2Error::BadTopic(_))), "{bad:?}");
        }
    }

    #[test]
    fn the_path_starts_at_the_start_pose_and_faces_along_the_way() {
        let plan = Plan {
            plan_id: PlanId(7),
            robot: RobotName::try_from("ugv-odrive").unwrap(),
            created_unix_ms: 0,
            frame: PlanFrame { kind: PlanFrameKind::GroundUnderFirstCamera, camera_height_mm: 1500, camera_pitch_mrad: 600, camera_roll_mrad: 0 },
            start: PoseMm::from_metres(1.0, 0.0, 0.3).unwrap(),
            waypoints: vec![Waypoint::from_metres(1.0, 1.0, None).unwrap(), Waypoint::from_metres(2.0, 1.0, None).unwrap()],
            goal_tolerance_mm: 50,
            max_speed_mm_s: 500,
        };
        let p = path_message(&plan, Time::from_ns(1_500_000_000));
        assert_eq!(p.header.frame_id, "map");
        let xy: Vec<(f64, f64)> = p.poses.iter().map(|s| (s.pose.position.x, s.pose.position.y)).collect();
        assert_eq!(xy, [(1.0, 0.0), (1.0, 1.0), (2.0, 1.0)]);
        let yaw = |q: &Quaternion| 2.0 * q.z.atan2(q.w);
        assert!((yaw(&p.poses[0].pose.orientation) - 0.3).abs() < 1e-3);
        assert!(yaw(&p.poses[1].pose.orientation).abs() < 1e-9, "toward the next point (+x)");
        assert!(yaw(&p.poses[2].pose.orientation).abs() < 1e-9, "the last keeps the last leg's heading");
    }
}
