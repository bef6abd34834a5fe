//! Robot → planner messages: `Ack`, `Status`, `Pong`.
//!
//! `Status` carries telemetry as `f32` in SI units (m, rad, m/s); the decoder refuses
//! non-finite values and a progress outside `0..=1`.

use alloc::vec::Vec;

use serde::{Deserialize, Serialize};

use crate::faults::Faults;
use crate::geometry::Pose2;
use crate::names::PlanId;
use crate::state::{DriverState, FollowState};
use crate::wire::FieldPath;
use crate::wire::frame::{decode_exact, encode_body, invalid};
use crate::wire::{FrameError, Message, ValidationError};

/// Kind byte of [`Ack`].
pub const KIND_ACK: u8 = 0x81;
/// Kind byte of [`Status`].
pub const KIND_STATUS: u8 = 0x82;
/// Kind byte of [`Pong`].
pub const KIND_PONG: u8 = 0x83;

/// Why the robot refused a frame or a plan. Sent back in [`Ack`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum RefusalReason {
    /// The authentication tag did not match.
    BadTag,
    /// The sequence number was not above the last accepted one.
    Replay {
        /// Last accepted.
        last: u64,
        /// Received.
        got: u64,
    },
    /// The protocol versions differ.
    UnsupportedVersion {
        /// The robot's version.
        ours: u8,
        /// The frame's version.
        theirs: u8,
    },
    /// The frame exceeded the size cap.
    Oversize {
        /// Its length.
        len: u32,
        /// The cap.
        max: u32,
    },
    /// The frame or body is malformed (magic, length, trailing bytes, encoding).
    Malformed,
    /// The message kind is unknown or of the wrong direction.
    UnknownKind {
        /// The kind byte.
        kind: u8,
    },
    /// Too many waypoints.
    TooManyWaypoints {
        /// The limit.
        max: u32,
        /// Received.
        actual: u32,
    },
    /// No waypoints.
    NoWaypoints,
    /// A coordinate, angle or tolerance out of its bounds.
    OutOfBounds,
    /// A speed beyond the protocol's or this robot's limit.
    SpeedAboveLimit {
        /// The limit, mm/s.
        limit_mm_s: u32,
        /// Requested, mm/s.
        requested_mm_s: u32,
    },
    /// The plan's start is too far from where the robot is.
    StartTooFar {
        /// Distance between the plan's start and the robot, mm.
        distance_mm: u32,
        /// The allowed distance, mm.
        max_mm: u32,
    },
    /// The path is longer than this robot accepts.
    PathTooLong {
        /// The path's length, mm.
        length_mm: u32,
        /// The limit, mm.
        max_mm: u32,
    },
    /// The plan names another robot.
    WrongRobot,
    /// The robot cannot move now (faults, driver not ready).
    NotReady {
        /// The faults that stand in the way.
        faults: Faults,
    },
    /// A `Cancel` for a plan that is not the active one.
    UnknownPlan {
        /// The plan id in the request.
        plan_id: PlanId,
    },
    /// The robot tracks too many senders.
    TooManySenders,
    /// The robot could not hand the plan on (internal IPC failure).
    Internal,
    // Variants below were added after the first release of protocol version 1; they are
    // appended so that every earlier encoding keeps its bytes (postcard numbers variants).
    /// The sequence number is above the highest the robot accepts now (the sender's clock is
    /// ahead of the robot's, or its counter is corrupt); nothing was recorded.
    SequenceAhead {
        /// Received.
        got: u64,
        /// The ceiling.
        max: u64,
    },
    /// The plan was created too long ago, or in the future, by the robot's clock.
    PlanNotFresh {
        /// The plan's `created_unix_ms`.
        created_unix_ms: u64,
        /// The robot's clock when the plan arrived.
        robot_unix_ms: u64,
        /// The allowed difference either way (`network.max_plan_age_s`), ms.
        max_age_ms: u64,
    },
    /// A value of the plan outside its bounds, naming the field (in the field's wire unit:
    /// mm, mrad or mm/s).
    FieldOutOfRange {
        /// The field.
        field: PlanField,
        /// The waypoint's index, for a waypoint's field.
        index: Option<u32>,
        /// The value received.
        value: i64,
        /// The smallest value allowed.
        min: i64,
        /// The largest value allowed.
        max: i64,
    },
    /// The robot already serves `network.max_clients` authenticated planners.
    TooManyClients {
        /// The limit.
        max: u32,
    },
}

/// A field of a `Plan`, as a [`RefusalReason::FieldOutOfRange`] names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum PlanField {
    /// `start.x`, mm.
    StartX,
    /// `start.y`, mm.
    StartY,
    /// `start.yaw`, mrad.
    StartYaw,
    /// `frame.camera_pitch`, mrad.
    CameraPitch,
    /// `frame.camera_roll`, mrad.
    CameraRoll,
    /// `max_speed`, mm/s.
    MaxSpeed,
    /// `goal_tolerance`, mm.
    GoalTolerance,
    /// `waypoints[i].x`, mm.
    WaypointX,
    /// `waypoints[i].y`, mm.
    WaypointY,
    /// `waypoints[i].speed_cap`, mm/s.
    WaypointSpeedCap,
    /// Another field.
    Other,
}

impl PlanField {
    /// The field a validation error's path names.
    pub fn from_path(path: &FieldPath) -> Self {
        match (path.name, path.component) {
            ("start.x", _) => Self::StartX,
            ("start.y", _) => Self::StartY,
            ("start.yaw", _) => Self::StartYaw,
            ("frame.camera_pitch", _) => Self::CameraPitch,
            ("frame.camera_roll", _) => Self::CameraRoll,
            ("max_speed", _) => Self::MaxSpeed,
            ("goal_tolerance", _) => Self::GoalTolerance,
            ("waypoints", Some("x")) | ("waypoint.x", _) => Self::WaypointX,
            ("waypoints", Some("y")) | ("waypoint.y", _) => Self::WaypointY,
            ("waypoints", Some("speed_cap")) | ("waypoint.speed_cap", _) => Self::WaypointSpeedCap,
            _ => Self::Other,
        }
    }

    /// The field's name and unit, for messages.
    pub fn name_and_unit(self) -> (&'static str, &'static str) {
        match self {
            Self::StartX => ("start.x", "mm"),
            Self::StartY => ("start.y", "mm"),
            Self::StartYaw => ("start.yaw", "mrad"),
            Self::CameraPitch => ("frame.camera_pitch", "mrad"),
            Self::CameraRoll => ("frame.camera_roll", "mrad"),
            Self::MaxSpeed => ("max_speed", "mm/s"),
            Self::GoalTolerance => ("goal_tolerance", "mm"),
            Self::WaypointX => ("waypoints.x", "mm"),
            Self::WaypointY => ("waypoints.y", "mm"),
            Self::WaypointSpeedCap => ("waypoints.speed_cap", "mm/s"),
            Self::Other => ("a field", ""),
        }
    }
}

impl From<&FrameError> for RefusalReason {
    fn from(e: &FrameError) -> Self {
        match *e {
            FrameError::BadTag => Self::BadTag,
            FrameError::Replay { last, got, .. } => Self::Replay { last, got },
            FrameError::UnsupportedVersion { ours, theirs } => Self::UnsupportedVersion { ours, theirs },
            FrameError::Oversize { len, max } => Self::Oversize {
                len: u32::try_from(len).unwrap_or(u32::MAX),
                max: u32::try_from(max).unwrap_or(u32::MAX),
            },
            FrameError::UnknownKind { kind } | FrameError::WrongDirection { kind } => {
                Self::UnknownKind { kind }
            }
            FrameError::TooManySenders { .. } => Self::TooManySenders,
            FrameError::SequenceAhead { got, max, .. } => Self::SequenceAhead { got, max },
            FrameError::TooShort { .. }
            | FrameError::BadMagic { .. }
            | FrameError::Truncated { .. }
            | FrameError::TrailingBytes { .. }
            | FrameError::MalformedBody { .. }
            | FrameError::BodyTrailingBytes { .. } => Self::Malformed,
            FrameError::Invalid(ref v) => Self::from(v),
        }
    }
}

impl From<&ValidationError> for RefusalReason {
    fn from(e: &ValidationError) -> Self {
        match *e {
            ValidationError::TooManyWaypoints { max, actual } => Self::TooManyWaypoints {
                max: u32::try_from(max).unwrap_or(u32::MAX),
                actual: u32::try_from(actual).unwrap_or(u32::MAX),
            },
            ValidationError::NoWaypoints => Self::NoWaypoints,
            ValidationError::SpeedOutOfBounds { field, value_mm_s, max_mm_s } => {
                Self::out_of_range(&field, value_mm_s, 1, max_mm_s)
            }
            ValidationError::CoordinateOutOfBounds { field, value_mm, limit_mm } => {
                Self::out_of_range(&field, value_mm, -limit_mm, limit_mm)
            }
            ValidationError::AngleOutOfRange { field, value_mrad, limit_mrad } => {
                Self::out_of_range(&field, value_mrad, -limit_mrad, limit_mrad)
            }
            ValidationError::ToleranceOutOfBounds { value_mm, min_mm, max_mm } => {
                Self::out_of_range(&FieldPath::field("goal_tolerance"), value_mm, min_mm, max_mm)
            }
            ValidationError::NonFinite { .. } | ValidationError::OutOfRange { .. } => Self::OutOfBounds,
            ValidationError::RobotName(_) => Self::Malformed,
        }
    }
}

impl RefusalReason {
    fn out_of_range(field: &FieldPath, value: i64, min: i64, max: i64) -> Self {
        Self::FieldOutOfRange { field: PlanField::from_path(field), index: field.index, value, min, max }
    }
}

impl core::fmt::Display for RefusalReason {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::BadTag => f.write_str("authentication failed (wrong key or altered frame)"),
            Self::Replay { last, got } => write!(f, "replayed or old sequence {got} (last accepted {last})"),
            Self::UnsupportedVersion { ours, theirs } => {
                write!(f, "robot speaks protocol version {ours}, the frame is version {theirs}")
            }
            Self::Oversize { len, max } => write!(f, "frame of {len} bytes exceeds {max}"),
            Self::Malformed => f.write_str("malformed frame or body"),
            Self::UnknownKind { kind } => write!(f, "unknown message kind {kind:#04x}"),
            Self::TooManyWaypoints { max, actual } => write!(f, "{actual} waypoints, at most {max}"),
            Self::NoWaypoints => f.write_str("plan has no waypoints"),
            Self::OutOfBounds => f.write_str("a coordinate, angle or tolerance is out of bounds"),
            Self::SpeedAboveLimit { limit_mm_s, requested_mm_s } => {
                write!(f, "speed {requested_mm_s} mm/s above the limit {limit_mm_s} mm/s")
            }
            Self::StartTooFar { distance_mm, max_mm } => {
                write!(f, "plan starts {distance_mm} mm from the robot, at most {max_mm} mm allowed")
            }
            Self::PathTooLong { length_mm, max_mm } => {
                write!(f, "path of {length_mm} mm exceeds the {max_mm} mm limit")
            }
            Self::WrongRobot => f.write_str("plan is for another robot"),
            Self::NotReady { faults } => write!(f, "robot not ready: {faults}"),
            Self::UnknownPlan { plan_id } => write!(f, "{plan_id} is not the active plan"),
            Self::TooManySenders => f.write_str("robot tracks too many senders"),
            Self::Internal => f.write_str("robot-internal failure handing the plan on"),
            Self::SequenceAhead { got, max } => write!(
                f,
                "sequence {got} is above the highest the robot accepts now ({max}): the planner's clock is ahead of the robot's, or its counter is corrupt"
            ),
            Self::PlanNotFresh { created_unix_ms, robot_unix_ms, max_age_ms } => {
                let ahead = i128::from(*created_unix_ms) - i128::from(*robot_unix_ms);
                if ahead > 0 {
                    write!(f, "plan created {ahead} ms in the future by the robot's clock (at most {max_age_ms} ms allowed): check both clocks")
                } else {
                    write!(f, "plan created {} ms ago by the robot's clock, at most {max_age_ms} ms allowed: a recorded plan, or a clock off", -ahead)
                }
            }
            Self::FieldOutOfRange { field, index, value, min, max } => {
                let (name, unit) = field.name_and_unit();
                match (index, name.split_once('.')) {
                    (Some(i), Some((list, comp))) => write!(f, "{list}[{i}].{comp}")?,
                    _ => f.write_str(name)?,
                }
                write!(f, " = {value} {unit} is outside {min}..={max} {unit}")
            }
            Self::TooManyClients { max } => write!(f, "the robot already serves {max} planners (network.max_clients)"),
        }
    }
}

/// The outcome of a request.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum AckResult {
    /// Accepted.
    Accepted,
    /// Refused, with the reason.
    Refused(RefusalReason),
}

/// The robot's answer to each `Plan`, `Cancel` and `Stop` (and to frames it refused).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Ack {
    /// Sequence number of the frame answered (0 if it could not be read).
    pub acked_seq: u64,
    /// The plan concerned, when known.
    pub plan_id: Option<PlanId>,
    /// The outcome.
    pub result: AckResult,
}

/// Periodic state of the robot.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Status {
    /// The active (or last) plan.
    pub plan_id: Option<PlanId>,
    /// The follower's state.
    pub state: FollowState,
    /// The driver's state.
    pub driver: DriverState,
    /// Fraction of the path done, 0..=1.
    pub progress: f32,
    /// Pose in the plan frame (odometry aligned at plan acceptance).
    pub pose: Pose2,
    /// Forward speed, m/s.
    pub speed_m_s: f32,
    /// Yaw rate, rad/s.
    pub yaw_rate_rad_s: f32,
    /// Distance from the path, m.
    pub tracking_error_m: f32,
    /// Active faults.
    pub faults: Faults,
}

impl Status {
    /// Checks that every value is finite and progress is within 0..=1.
    pub fn validate(&self) -> Result<(), ValidationError> {
        let checks = [
            (self.progress, "progress"),
            (self.pose.x_m, "pose.x"),
            (self.pose.y_m, "pose.y"),
            (self.pose.yaw_rad, "pose.yaw"),
            (self.speed_m_s, "speed"),
            (self.yaw_rate_rad_s, "yaw_rate"),
            (self.tracking_error_m, "tracking_error"),
        ];
        for (v, name) in checks {
            if !v.is_finite() {
                return Err(ValidationError::NonFinite { field: FieldPath::field(name) });
            }
        }
        if !(0.0..=1.0).contains(&self.progress) {
            return Err(ValidationError::OutOfRange { field: FieldPath::field("progress") });
        }
        if self.tracking_error_m < 0.0 {
            return Err(ValidationError::OutOfRange { field: FieldPath::field("tracking_error") });
        }
        Ok(())
    }
}

/// Answer to a `Ping`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Pong {
    /// The ping's nonce.
    pub nonce: u64,
    /// Time since the gateway started, ms.
    pub uptime_ms: u64,
}

/// Every robot → planner message.
#[derive(Debug, Clone, PartialEq)]
pub enum RobotMessage {
    /// Answer to a request.
    Ack(Ack),
    /// Periodic state.
    Status(Status),
    /// Answer to a ping.
    Pong(Pong),
}

impl Message for RobotMessage {
    fn is_own_direction(kind: u8) -> bool {
        kind & 0x80 != 0
    }

    fn kind(&self) -> u8 {
        match self {
            Self::Ack(_) => KIND_ACK,
            Self::Status(_) => KIND_STATUS,
            Self::Pong(_) => KIND_PONG,
        }
    }

    fn encode_body(&self) -> Result<Vec<u8>, FrameError> {
        let kind = self.kind();
        match self {
            Self::Ack(a) => encode_body(kind, a),
            Self::Status(s) => {
                s.validate().map_err(invalid)?;
                encode_body(kind, s)
            }
            Self::Pong(p) => encode_body(kind, p),
        }
    }

    fn decode_body(kind: u8, body: &[u8]) -> Result<Self, FrameError> {
        match kind {
            KIND_ACK => Ok(Self::Ack(decode_exact(kind, body)?)),
            KIND_STATUS => {
                let s: Status = decode_exact(kind, body)?;
                s.validate().map_err(invalid)?;
                Ok(Self::Status(s))
            }
            KIND_PONG => Ok(Self::Pong(decode_exact(kind, body)?)),
            other if Self::is_own_direction(other) => Err(FrameError::UnknownKind { kind: other }),
            other => Err(FrameError::WrongDirection { kind: other }),
        }
    }
}

impl RobotMessage {
    /// Encodes into a complete authenticated frame; see [`Message::encode`].
    pub fn encode(
        &self,
        seq: &mut crate::wire::SequenceCounter,
        key: &crate::wire::AuthKey,
    ) -> Result<Vec<u8>, FrameError> {
        <Self as Message>::encode(self, seq, key)
    }

    /// Decodes one complete frame; see [`Message::decode`].
    pub fn decode(
        bytes: &[u8],
        key: &crate::wire::AuthKey,
        guard: &mut crate::wire::ReplayGuard,
    ) -> Result<crate::wire::Received<Self>, FrameError> {
        <Self as Message>::decode(bytes, key, guard)
    }
}
