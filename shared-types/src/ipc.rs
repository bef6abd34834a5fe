//! The robot's internal IPC payloads (iceoryx2 publish–subscribe, services under `dtn/`).
//!
//! Every payload is `#[repr(C)]`, fixed-size, `Copy`, free of pointers and of padding the
//! compiler could fill with garbage (padding is explicit), and starts with a sequence number and
//! a monotonic timestamp in nanoseconds (the publishing process's `CLOCK_MONOTONIC`, shared by
//! all processes on the host). Enumerations are stored as `u8` with typed accessors, because an
//! invalid discriminant read from shared memory would be undefined behaviour.
//!
//! With the `ipc` feature each type implements iceoryx2's `ZeroCopySend`, with an explicit,
//! crate-independent type name (`dtn::…`) so that every process agrees on it.
//!
//! | service              | payload          | publisher → subscriber        |
//! |----------------------|------------------|-------------------------------|
//! | `dtn/plan`           | [`PlanBuffer`]   | gateway → follower            |
//! | `dtn/cmd`            | [`VelocityCommand`] | follower → driver          |
//! | `dtn/odom`           | [`Odometry`]     | driver → follower, gateway    |
//! | `dtn/pose`           | [`Odometry`] (source = external) | localisation → follower |
//! | `dtn/driver_status`  | [`DriverStatus`] | driver → follower, gateway    |
//! | `dtn/follower_status`| [`FollowerStatus`] | follower → gateway          |
//!
//! Frames: odometry and commands are in the robot's odometry frame (x forward, y left at the
//! driver's start); plans are in the plan frame as sent (the follower aligns them).
#![allow(unsafe_code)] // Only the `ZeroCopySend` derive's `unsafe impl`s; see the SAFETY note below.

use crate::faults::Faults;
use crate::geometry::Pose2;
use crate::names::PlanId;
use crate::state::{DriverState, FollowState};

#[cfg(feature = "ipc")]
use iceoryx2_bb_derive_macros::ZeroCopySend;
#[cfg(feature = "ipc")]
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;

// SAFETY (for every `ZeroCopySend` derive in this module): each type is `#[repr(C)]`, `Copy`,
// holds only integers, floats and fixed-size arrays of such (no pointers, references or heap
// data), and has no implicit padding (asserted below by size), so its bytes mean the same in
// every process that maps the shared memory.

/// Capacity of a [`PlanBuffer`], equal to the wire protocol's waypoint limit.
pub const PLAN_CAPACITY: usize = crate::planner_to_robot::MAX_WAYPOINTS;

/// Service names.
pub mod service {
    /// Accepted plans, gateway → follower.
    pub const PLAN: &str = "dtn/plan";
    /// Velocity commands, follower → driver.
    pub const CMD: &str = "dtn/cmd";
    /// Odometry, driver → follower and gateway.
    pub const ODOM: &str = "dtn/odom";
    /// External pose (e.g. motion capture), → follower.
    pub const POSE: &str = "dtn/pose";
    /// Driver status.
    pub const DRIVER_STATUS: &str = "dtn/driver_status";
    /// Follower status.
    pub const FOLLOWER_STATUS: &str = "dtn/follower_status";
    /// Control requests (cancel / stop), gateway → follower.
    pub const CONTROL: &str = "dtn/control";
}

/// One point of a plan in the plan frame, with the speed limit that applies from it on.
#[derive(Debug, Clone, Copy, PartialEq, Default, bytemuck::Pod, bytemuck::Zeroable)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("dtn::PathPoint"))]
#[repr(C)]
pub struct PathPoint {
    /// x, m.
    pub x_m: f32,
    /// y, m.
    pub y_m: f32,
    /// Speed limit from here on, m/s (the plan's max speed where the waypoint had no cap).
    pub speed_limit_m_s: f32,
}

/// An accepted plan, as the gateway hands it to the follower.
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("dtn::PlanBuffer"))]
#[repr(C)]
pub struct PlanBuffer {
    /// Sequence number of this publication.
    pub seq: u64,
    /// Monotonic time of publication, ns.
    pub timestamp_ns: u64,
    /// The plan's id.
    pub plan_id: u32,
    /// Number of valid points in `points`.
    pub len: u32,
    /// The robot's start pose in the plan frame.
    pub start: Pose2,
    /// Goal tolerance, m.
    pub goal_tolerance_m: f32,
    /// Plan speed limit, m/s.
    pub max_speed_m_s: f32,
    /// Explicit padding to an 8-byte multiple.
    pub _reserved: u32,
    /// The points; only the first `len` are meaningful.
    pub points: [PathPoint; PLAN_CAPACITY],
}

impl PlanBuffer {
    /// An empty buffer.
    pub const EMPTY: PlanBuffer = PlanBuffer {
        seq: 0,
        timestamp_ns: 0,
        plan_id: 0,
        len: 0,
        start: Pose2::new(0.0, 0.0, 0.0),
        goal_tolerance_m: 0.0,
        max_speed_m_s: 0.0,
        _reserved: 0,
        points: [PathPoint { x_m: 0.0, y_m: 0.0, speed_limit_m_s: 0.0 }; PLAN_CAPACITY],
    };

    /// The valid points (an out-of-range `len` is clamped to the capacity).
    pub fn points(&self) -> &[PathPoint] {
        let n = (self.len as usize).min(PLAN_CAPACITY);
        &self.points[..n]
    }

    /// The plan id.
    pub fn plan_id(&self) -> PlanId {
        PlanId(self.plan_id)
    }
}

/// What kind of motion a [`VelocityCommand`] asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u8)]
pub enum MotionMode {
    /// Bring the platform to rest (zero velocity through the deceleration limit).
    #[default]
    Stop = 0,
    /// Track the given velocity.
    Velocity = 1,
    /// Quadruped: stand still, balanced.
    Stand = 2,
}

impl TryFrom<u8> for MotionMode {
    type Error = u8;
    fn try_from(v: u8) -> Result<Self, u8> {
        match v {
            0 => Ok(Self::Stop),
            1 => Ok(Self::Velocity),
            2 => Ok(Self::Stand),
            other => Err(other),
        }
    }
}

/// A body-frame velocity command, follower → driver.
#[derive(Debug, Clone, Copy, PartialEq, Default, bytemuck::Pod, bytemuck::Zeroable)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("dtn::VelocityCommand"))]
#[repr(C)]
pub struct VelocityCommand {
    /// Sequence number.
    pub seq: u64,
    /// Monotonic time of publication, ns; the driver's watchdog measures staleness from it.
    pub timestamp_ns: u64,
    /// Forward velocity, m/s.
    pub vx_m_s: f32,
    /// Lateral velocity (left), m/s; zero for a differential drive.
    pub vy_m_s: f32,
    /// Yaw rate, rad/s, counter-clockwise.
    pub yaw_rate_rad_s: f32,
    /// [`MotionMode`] as `u8`.
    pub mode: u8,
    /// Explicit padding.
    pub _reserved: [u8; 3],
}

impl VelocityCommand {
    /// A stop command.
    pub fn stop(seq: u64, timestamp_ns: u64) -> Self {
        Self { seq, timestamp_ns, mode: MotionMode::Stop as u8, ..Self::default() }
    }

    /// The motion mode; an unknown byte reads as [`MotionMode::Stop`] (fail safe).
    pub fn mode(&self) -> MotionMode {
        MotionMode::try_from(self.mode).unwrap_or(MotionMode::Stop)
    }

    /// Whether every velocity is finite.
    pub fn is_finite(&self) -> bool {
        self.vx_m_s.is_finite() && self.vy_m_s.is_finite() && self.yaw_rate_rad_s.is_finite()
    }
}

/// Where an [`Odometry`] sample comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u8)]
pub enum OdometrySource {
    /// Integrated wheel encoders.
    #[default]
    Wheel = 0,
    /// The platform's own estimate (AgileX odometer, Go1 state).
    Platform = 1,
    /// An external pose source (motion capture, localisation).
    External = 2,
    /// A simulator's ground truth.
    Simulated = 3,
}

impl TryFrom<u8> for OdometrySource {
    type Error = u8;
    fn try_from(v: u8) -> Result<Self, u8> {
        match v {
            0 => Ok(Self::Wheel),
            1 => Ok(Self::Platform),
            2 => Ok(Self::External),
            3 => Ok(Self::Simulated),
            other => Err(other),
        }
    }
}

/// A pose and velocity estimate, driver → follower (also used on `dtn/pose`).
#[derive(Debug, Clone, Copy, PartialEq, Default, bytemuck::Pod, bytemuck::Zeroable)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("dtn::Odometry"))]
#[repr(C)]
pub struct Odometry {
    /// Sequence number.
    pub seq: u64,
    /// Monotonic time of the measurement, ns.
    pub timestamp_ns: u64,
    /// Pose in the odometry frame.
    pub pose: Pose2,
    /// Forward velocity, m/s.
    pub vx_m_s: f32,
    /// Lateral velocity, m/s.
    pub vy_m_s: f32,
    /// Yaw rate, rad/s.
    pub yaw_rate_rad_s: f32,
    /// [`OdometrySource`] as `u8`.
    pub source: u8,
    /// Explicit padding.
    pub _reserved: [u8; 7],
}

impl Odometry {
    /// The source; an unknown byte is reported as `Err(byte)`.
    pub fn source(&self) -> Result<OdometrySource, u8> {
        OdometrySource::try_from(self.source)
    }
}

/// The driver's health and counters.
#[derive(Debug, Clone, Copy, PartialEq, Default, bytemuck::Pod, bytemuck::Zeroable)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("dtn::DriverStatus"))]
#[repr(C)]
pub struct DriverStatus {
    /// Sequence number.
    pub seq: u64,
    /// Monotonic time, ns.
    pub timestamp_ns: u64,
    /// Commands received.
    pub commands_received: u64,
    /// Times the command watchdog fired.
    pub watchdog_stops: u64,
    /// Frames / packets / lines sent to the platform.
    pub frames_sent: u64,
    /// Frames / packets / lines received from it.
    pub frames_received: u64,
    /// Transmit or receive errors.
    pub io_errors: u64,
    /// Active faults.
    pub faults: u32,
    /// Battery voltage, V (NaN when unknown).
    pub battery_v: f32,
    /// [`DriverState`] as `u8`.
    pub state: u8,
    /// Explicit padding.
    pub _reserved: [u8; 7],
}

impl DriverStatus {
    /// The state; an unknown byte reads as [`DriverState::Fault`].
    pub fn state(&self) -> DriverState {
        DriverState::try_from(self.state).unwrap_or(DriverState::Fault)
    }
    /// The faults.
    pub fn faults(&self) -> Faults {
        Faults(self.faults)
    }
    /// The faults that keep the driver from executing a plan: its fault bits when it is
    /// [`DriverState::Fault`] or [`DriverState::Off`] (`CONTROLLER_ERROR` / `DRIVER_DEAD` when
    /// it gives none), none otherwise. The gateway refuses a plan and the follower ends one on
    /// the same rule.
    pub fn blocking_faults(&self) -> Faults {
        match self.state() {
            DriverState::Fault if self.faults().is_empty() => Faults::CONTROLLER_ERROR,
            DriverState::Off if self.faults().is_empty() => Faults::DRIVER_DEAD,
            DriverState::Fault | DriverState::Off => self.faults(),
            _ => Faults::NONE,
        }
    }
}

/// The follower's progress on the active plan.
#[derive(Debug, Clone, Copy, PartialEq, Default, bytemuck::Pod, bytemuck::Zeroable)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("dtn::FollowerStatus"))]
#[repr(C)]
pub struct FollowerStatus {
    /// Sequence number.
    pub seq: u64,
    /// Monotonic time, ns.
    pub timestamp_ns: u64,
    /// Commands published.
    pub commands_sent: u64,
    /// Loop iterations that overran their period.
    pub overruns: u64,
    /// The active (or last) plan's id.
    pub plan_id: u32,
    /// Active faults.
    pub faults: u32,
    /// Pose in the plan frame.
    pub pose: Pose2,
    /// Fraction of the path done, 0..=1.
    pub progress: f32,
    /// Distance from the path, m.
    pub tracking_error_m: f32,
    /// Commanded forward speed, m/s.
    pub speed_m_s: f32,
    /// Commanded yaw rate, rad/s.
    pub yaw_rate_rad_s: f32,
    /// [`FollowState`] as `u8`.
    pub state: u8,
    /// 1 if `plan_id` is meaningful.
    pub has_plan: u8,
    /// Explicit padding.
    pub _reserved: [u8; 2],
}

impl FollowerStatus {
    /// The state; an unknown byte reads as [`FollowState::Fault`].
    pub fn state(&self) -> FollowState {
        FollowState::try_from(self.state).unwrap_or(FollowState::Fault)
    }
    /// The plan id, if any.
    pub fn plan_id(&self) -> Option<PlanId> {
        (self.has_plan != 0).then_some(PlanId(self.plan_id))
    }
    /// The faults.
    pub fn faults(&self) -> Faults {
        Faults(self.faults)
    }
}

/// What the gateway asks of the follower besides a new plan.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u8)]
pub enum ControlRequest {
    /// Nothing (never sent).
    #[default]
    None = 0,
    /// Cancel the plan with `plan_id` if it is the active one.
    Cancel = 1,
    /// Stop now.
    Stop = 2,
}

/// A control request, gateway → follower.
#[derive(Debug, Clone, Copy, PartialEq, Default, bytemuck::Pod, bytemuck::Zeroable)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("dtn::Control"))]
#[repr(C)]
pub struct Control {
    /// Sequence number.
    pub seq: u64,
    /// Monotonic time, ns.
    pub timestamp_ns: u64,
    /// The plan concerned (for `Cancel`).
    pub plan_id: u32,
    /// [`ControlRequest`] as `u8`.
    pub request: u8,
    /// Explicit padding.
    pub _reserved: [u8; 3],
}

impl Control {
    /// The request; an unknown byte reads as [`ControlRequest::Stop`] (fail safe).
    pub fn request(&self) -> ControlRequest {
        match self.request {
            0 => ControlRequest::None,
            1 => ControlRequest::Cancel,
            _ => ControlRequest::Stop,
        }
    }
}

// `bytemuck::Pod` (derived above) refuses, at compile time, any payload with padding or a
// field that is not plain-old-data. The sizes are part of the IPC contract.
const _: () = {
    use core::mem::size_of;
    assert!(size_of::<Pose2>() == 12);
    assert!(size_of::<PathPoint>() == 12);
    assert!(size_of::<PlanBuffer>() == 48 + 12 * PLAN_CAPACITY);
    assert!(size_of::<VelocityCommand>() == 32);
    assert!(size_of::<Odometry>() == 48);
    assert!(size_of::<DriverStatus>() == 72);
    assert!(size_of::<FollowerStatus>() == 72);
    assert!(size_of::<Control>() == 24);
};

#[cfg(test)]
mod tests {
    use super::*;

    fn round_trip<T: bytemuck::Pod + PartialEq + core::fmt::Debug>(v: T, size: usize) {
        let bytes = bytemuck::bytes_of(&v);
        assert_eq!(bytes.len(), size);
        let back: T = bytemuck::pod_read_unaligned(bytes);
        assert_eq!(back, v);
        // All-zero bytes are a valid value of every payload (what fresh shared memory holds).
        let zero: T = bytemuck::Zeroable::zeroed();
        assert!(bytemuck::bytes_of(&zero).iter().all(|b| *b == 0));
    }

    #[test]
    fn payloads_are_plain_old_data_of_the_documented_size() {
        round_trip(VelocityCommand { seq: 1, timestamp_ns: 2, vx_m_s: 0.5, vy_m_s: 0.0, yaw_rate_rad_s: -0.25, mode: 1, _reserved: [0; 3] }, 32);
        round_trip(Odometry { seq: 3, timestamp_ns: 4, pose: Pose2::new(1.0, 2.0, 0.5), vx_m_s: 0.1, source: 2, ..Odometry::default() }, 48);
        round_trip(DriverStatus { seq: 5, faults: Faults::BUS_DOWN.0, battery_v: 24.5, state: 4, ..DriverStatus::default() }, 72);
        round_trip(FollowerStatus { seq: 6, plan_id: 9, has_plan: 1, progress: 0.5, state: 1, ..FollowerStatus::default() }, 72);
        round_trip(Control { seq: 7, plan_id: 9, request: 1, ..Control::default() }, 24);
        round_trip(PathPoint { x_m: 1.0, y_m: -1.0, speed_limit_m_s: 0.3 }, 12);
        let mut plan = PlanBuffer::EMPTY;
        plan.len = 2;
        plan.points[1] = PathPoint { x_m: 0.5, y_m: 0.0, speed_limit_m_s: 0.4 };
        let bytes = bytemuck::bytes_of(&plan);
        assert_eq!(bytes.len(), 48 + 12 * 4096);
        let back: PlanBuffer = bytemuck::pod_read_unaligned(bytes);
        assert_eq!(back.points(), plan.points());
    }

    #[test]
    fn unknown_enum_bytes_read_fail_safe() {
        let cmd = VelocityCommand { mode: 9, vx_m_s: 1.0, ..VelocityCommand::default() };
        assert_eq!(cmd.mode(), MotionMode::Stop);
        assert_eq!(DriverStatus { state: 200, ..DriverStatus::default() }.state(), DriverState::Fault);
        assert_eq!(FollowerStatus { state: 200, ..FollowerStatus::default() }.state(), FollowState::Fault);
        assert_eq!(Control { request: 77, ..Control::default() }.request(), ControlRequest::Stop);
        let mut p = PlanBuffer::EMPTY;
        p.len = u32::MAX;
        assert_eq!(p.points().len(), PLAN_CAPACITY);
    }
}
