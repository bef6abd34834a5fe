//! `dtn-robot ros2-bridge` (feature `ros2-bridge`): the IPC services published on a ROS 2 graph
//! over DDS, with RustDDS (pure Rust; no ROS installation, no C library).
//!
//! In: the robot file, the IPC settings, a DDS domain (`--domain-id`, else `ROS_DOMAIN_ID`,
//! else 0), optionally one network interface. Out: DDS topics named and typed as ROS 2's
//! `rmw` layer names them (`rt/` + the topic, `pkg::msg::dds_::Type_`), CDR little-endian in
//! the ROS 2 `.msg` layout ([`shared_types::ros2`], the same bytes `dtn-robot record` writes):
//!
//! | IPC service | ROS 2 topic | DDS type | QoS |
//! |---|---|---|---|
//! | `dtn/plan` | `/dreamtonav/plan` | `nav_msgs::msg::dds_::Path_` (frame `map`) | reliable, transient local, keep last 1 (latched) |
//! | `dtn/odom` | `/odom` | `nav_msgs::msg::dds_::Odometry_` (`odom` → `base_link`) | reliable, volatile, keep last 10 |
//! | `dtn/odom` | `/tf` (with `--tf`) | `tf2_msgs::msg::dds_::TFMessage_` (`odom` → `base_link`) | reliable, volatile, keep last 100 |
//! | `dtn/cmd` | `/cmd_vel` | `geometry_msgs::msg::dds_::Twist_` (body frame, as seen) | reliable, volatile, keep last 10 |
//! | `dtn/driver_status` | `/dreamtonav/driver_status` | `dreamtonav_msgs::msg::dds_::DriverStatus_` | reliable, volatile, keep last 10 |
//! | `dtn/follower_status` | `/dreamtonav/follower_status` | `dreamtonav_msgs::msg::dds_::FollowerStatus_` | reliable, volatile, keep last 10 |
//!
//! The QoS are rclcpp's defaults (`rmw_qos_profile_default`; tf2's broadcaster for `/tf`;
//! `/dreamtonav/plan` latched like a map). Frames per REP-105 (see [`crate::recorder::convert`]).
//! Type hashes: none is advertised (ROS 2 Iron and later put `typehash=RIHS01_…` in the
//! endpoints' user data; Humble has none); endpoints match by topic and type name. The messages
//! are those of Humble, Jazzy and Kilted (unchanged between them). It only publishes: nothing
//! from the ROS 2 graph reaches the robot through it.
//!
//! Reads the IPC through listener-less [`Tap`](crate::ipc::Tap)s, like the recorder, polling
//! every [`poll_period`](crate::recorder::poll_period).

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use hw_config::RobotConfig;
use rustdds::policy::{Durability, History, Reliability};
use rustdds::{DomainParticipant, DomainParticipantBuilder, QosPolicies, QosPolicyBuilder, TopicKind};
use shared_types::ipc::{DriverStatus, FollowerStatus, Odometry, PlanBuffer, VelocityCommand};
use shared_types::ros2;

use crate::clock::monotonic_now_ns;
use crate::drivers::dds::{Writer, XcdrType, interface_addrs};
use crate::drivers::link::LinkError;
use crate::ipc::{IpcContext, IpcError, IpcSettings, Tap, Topic};
use crate::recorder::convert::{self, WallClock};

/// A message already in CDR (the body after the encapsulation header), for RustDDS.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CdrBody(pub Vec<u8>);

impl XcdrType for CdrBody {
    fn body(&self) -> Vec<u8> {
        self.0.clone()
    }
    fn from_body(b: &[u8]) -> Result<Self, crate::codec::go2::DecodeError> {
        Ok(Self(b.to_vec()))
    }
}

/// What the bridge needs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BridgeOptions {
    /// The DDS domain (ROS_DOMAIN_ID).
    pub domain_id: u16,
    /// Only this network interface (else every one RustDDS picks).
    pub interface: Option<String>,
    /// Also publish `odom` → `base_link` on `/tf`.
    pub tf: bool,
    /// Stop after this long (else at SIGINT / SIGTERM).
    pub duration: Option<Duration>,
}

/// Why the bridge stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    /// IPC failed.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// DDS failed.
    #[error(transparent)]
    Dds(#[from] LinkError),
    /// A message could not be encoded.
    #[error(transparent)]
    Encode(#[from] ros2::EncodeError),
}

/// Messages published, per ROS 2 topic.
pub type BridgeCounts = std::collections::BTreeMap<&'static str, u64>;

/// The DDS topic name of a ROS 2 topic (`/odom` → `rt/odom`).
pub fn dds_topic(ros_topic: &str) -> String {
    format!("rt/{}", ros_topic.trim_start_matches('/'))
}

/// The DDS type name of a ROS 2 type (`nav_msgs/msg/Path` → `nav_msgs::msg::dds_::Path_`).
pub fn dds_type(ros_type: &str) -> Option<String> {
    let mut p = ros_type.split('/');
    match (p.next(), p.next(), p.next(), p.next()) {
        (Some(pkg), Some("msg"), Some(name), None) if !pkg.is_empty() && !name.is_empty() => Some(format!("{pkg}::msg::dds_::{name}_")),
        _ => None,
    }
}

fn qos(durability: Durability, depth: i32) -> QosPolicies {
    QosPolicyBuilder::new()
        .reliability(Reliability::Reliable { max_blocking_time: rustdds::Duration::from_millis(100) })
        .durability(durability)
        .history(History::KeepLast { depth })
        .build()
}

struct Out {
    topic: &'static str,
    writer: Writer<CdrBody>,
}

fn out(dp: &DomainParticipant, topic: &'static str, ros_type: &str, qos: &QosPolicies) -> Result<Out, LinkError> {
    let dds_err = |e: &dyn std::fmt::Debug| LinkError::new(format!("dds {topic}"), format!("{e:?}"));
    let ty = dds_type(ros_type).ok_or_else(|| LinkError::new(format!("dds {topic}"), format!("not a ROS 2 message type: {ros_type}")))?;
    let t = dp.create_topic(dds_topic(topic), ty, qos, TopicKind::NoKey).map_err(|e| dds_err(&e))?;
    let p = dp.create_publisher(qos).map_err(|e| dds_err(&e))?;
    let writer = p.create_datawriter_no_key::<CdrBody, crate::drivers::dds::Xcdr<CdrBody>>(&t, None).map_err(|e| dds_err(&e))?;
    Ok(Out { topic, writer })
}

impl Out {
    /// Publishes one message, given as [`ros2::encode`] made it.
    fn publish(&self, encoded: Result<Vec<u8>, ros2::EncodeError>, counts: &mut BridgeCounts) -> Result<(), BridgeError> {
        let mut bytes = encoded?;
        let body = bytes.split_off(4);
        match self.writer.write(CdrBody(body), None) {
            Ok(()) => *counts.entry(self.topic).or_default() += 1,
            // A reader that does not keep up: the sample is dropped, the bridge goes on.
            Err(e) => tracing::debug!(topic = self.topic, error = ?e, "ros2-bridge: write failed"),
        }
        Ok(())
    }
}

/// Publishes until `stop` is set or the duration passes (see the module doc).
pub fn run(robot: &RobotConfig, settings: &IpcSettings, opts: &BridgeOptions, stop: &AtomicBool) -> Result<BridgeCounts, BridgeError> {
    let mut b = DomainParticipantBuilder::new(opts.domain_id);
    if let Some(i) = &opts.interface {
        b = b.with_only_networks(interface_addrs(i)?);
    }
    let dp = b.build().map_err(|e| LinkError::new(format!("dds domain {}", opts.domain_id), format!("cannot create a participant: {e:?}")))?;
    let volatile = qos(Durability::Volatile, 10);
    let plan_out = out(&dp, "/dreamtonav/plan", "nav_msgs/msg/Path", &qos(Durability::TransientLocal, 1))?;
    let odom_out = out(&dp, "/odom", "nav_msgs/msg/Odometry", &volatile)?;
    let tf_out = if opts.tf { Some(out(&dp, "/tf", "tf2_msgs/msg/TFMessage", &qos(Durability::Volatile, 100))?) } else { None };
    let cmd_out = out(&dp, "/cmd_vel", "geometry_msgs/msg/Twist", &volatile)?;
    let driver_out = out(&dp, "/dreamtonav/driver_status", "dreamtonav_msgs/msg/DriverStatus", &volatile)?;
    let follower_out = out(&dp, "/dreamtonav/follower_status", "dreamtonav_msgs/msg/FollowerStatus", &volatile)?;

    let ctx = IpcContext::open("ros2_bridge", settings)?;
    let mut plan: Tap<PlanBuffer> = ctx.tap(Topic::Plan)?;
    let mut odom: Tap<Odometry> = ctx.tap(Topic::Odom)?;
    let mut cmd: Tap<VelocityCommand> = ctx.tap(Topic::Cmd)?;
    let mut driver: Tap<DriverStatus> = ctx.tap(Topic::DriverStatus)?;
    let mut follower: Tap<FollowerStatus> = ctx.tap(Topic::FollowerStatus)?;
    let clock = WallClock::now();
    tracing::info!(domain = opts.domain_id, interface = ?opts.interface, tf = opts.tf, "ros2-bridge: publishing");
    let period_ns = crate::recorder::poll_period(robot.follower.rate_hz).as_nanos() as u64;
    let started = Instant::now();
    let mut counts = BridgeCounts::new();
    let mut next = monotonic_now_ns();
    while !stop.load(Ordering::Relaxed) && opts.duration.is_none_or(|d| started.elapsed() < d) {
        // Encoding errors are collected and returned after the borrowed samples are released.
        let mut err: Option<BridgeError> = None;
        let mut keep = |r: Result<(), BridgeError>| {
            if let Err(e) = r {
                err.get_or_insert(e);
            }
        };
        plan.drain_borrowed(|p| keep(plan_out.publish(ros2::encode(&convert::path(p, &clock)), &mut counts)))?;
        odom.drain_borrowed(|o| {
            keep(odom_out.publish(ros2::encode(&convert::odometry(o, convert::ODOM_FRAME, &clock)), &mut counts));
            if let Some(t) = &tf_out {
                keep(t.publish(ros2::encode(&convert::tf(o, &clock)), &mut counts));
            }
        })?;
        cmd.drain_borrowed(|c| keep(cmd_out.publish(ros2::encode(&convert::twist(c, &clock).twist), &mut counts)))?;
        driver.drain_borrowed(|d| keep(driver_out.publish(ros2::encode(&convert::driver_status(d, &clock)), &mut counts)))?;
        follower.drain_borrowed(|f| keep(follower_out.publish(ros2::encode(&convert::follower_status(f, &clock)), &mut counts)))?;
        if let Some(e) = err {
            return Err(e);
        }
        next += period_ns;
        crate::ipc::sleep_until_ns(next);
    }
    Ok(counts)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ros_names_map_to_the_rmw_dds_names() {
        assert_eq!(dds_topic("/odom"), "rt/odom");
        assert_eq!(dds_topic("/dreamtonav/plan"), "rt/dreamtonav/plan");
        assert_eq!(dds_type("nav_msgs/msg/Path").as_deref(), Some("nav_msgs::msg::dds_::Path_"));
        assert_eq!(dds_type("dreamtonav_msgs/msg/DriverStatus").as_deref(), Some("dreamtonav_msgs::msg::dds_::DriverStatus_"));
        assert_eq!(dds_type("nav_msgs/Path"), None);
        assert_eq!(dds_type("nav_msgs/srv/GetPlan"), None);
    }
}
