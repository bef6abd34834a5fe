//! Planner → robot messages: `Plan`, `Cancel`, `Stop`, `Ping`.
//!
//! Units on the wire: millimetres for positions, milliradians for angles, mm/s for speeds,
//! milliseconds since the Unix epoch for times. The typed API offers metric constructors and
//! accessors ([`Waypoint::from_metres`], [`PoseMm::from_metres`]).
//!
//! ## `Plan` body (postcard; varints are LEB128, signed ones zigzag)
//!
//! ```text
//!  plan_id            varint u32
//!  robot              varint length + UTF-8, 1..=32 bytes of [a-z0-9_-]
//!  created_unix_ms    varint u64
//!  frame              kind (varint enum), camera_height_mm (varint u16),
//!                     camera_pitch_mrad, camera_roll_mrad (zigzag i16)
//!  start              x_mm, y_mm (zigzag i32), yaw_mrad (zigzag i16)
//!  waypoints          varint count, then per waypoint three zigzag i32 deltas:
//!                       dx_mm, dy_mm   from the previous waypoint (the first from `start`)
//!                       dcap_mm_s      change of the speed cap, 0 = "no cap", from the
//!                                      previous waypoint's (the first from 0)
//!  goal_tolerance_mm  varint u16
//!  max_speed_mm_s     varint u16
//! ```
//!
//! A 3 m path at 2 cm spacing costs about 3 bytes per waypoint: each delta is below 64 and fits
//! one varint byte.
//!
//! ## Validation (on encode and on decode)
//! 1 to [`MAX_WAYPOINTS`] waypoints; every coordinate within ±[`COORD_LIMIT_MM`]; speeds within
//! `1..=`[`MAX_SPEED_MM_S`]; angles within ±[`PI_MRAD`]; goal tolerance within
//! [`GOAL_TOLERANCE_MM`]. A refusal is a [`ValidationError`] naming the field.

use alloc::string::String;
use alloc::vec::Vec;
use core::num::NonZeroU16;

use serde::{Deserialize, Serialize};

use crate::names::{PlanId, RobotName};
use crate::wire::frame::{decode_exact, encode_body, invalid};
use crate::wire::{FrameError, Message, ValidationError};
use crate::wire::FieldPath;

/// Most waypoints one plan may carry.
pub const MAX_WAYPOINTS: usize = 4096;
/// Bound on every coordinate, in millimetres (±1000 m).
pub const COORD_LIMIT_MM: i64 = 1_000_000;
/// Bound on every speed, in mm/s (10 m/s).
pub const MAX_SPEED_MM_S: i64 = 10_000;
/// π in milliradians, rounded up: the bound on angles.
pub const PI_MRAD: i64 = 3142;
/// Allowed goal tolerance, in millimetres.
pub const GOAL_TOLERANCE_MM: core::ops::RangeInclusive<i64> = 1..=5_000;

/// Kind byte of [`Plan`].
pub const KIND_PLAN: u8 = 0x01;
/// Kind byte of [`Cancel`].
pub const KIND_CANCEL: u8 = 0x02;
/// Kind byte of [`Stop`].
pub const KIND_STOP: u8 = 0x03;
/// Kind byte of [`Ping`].
pub const KIND_PING: u8 = 0x04;

/// Which frame a plan's coordinates are in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum PlanFrameKind {
    /// The ground plane under the first (captured) camera ([`crate::geometry`]): origin below the camera
    /// centre, +x along the optical axis projected on the ground, +y left, +z up.
    GroundUnderFirstCamera,
}

/// The plan frame and the camera mount it was derived from (for the robot's logs and checks).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct PlanFrame {
    /// The frame.
    pub kind: PlanFrameKind,
    /// Height of the first camera's optical centre above the ground, mm.
    pub camera_height_mm: u16,
    /// Downward tilt of its optical axis below horizontal, mrad.
    pub camera_pitch_mrad: i16,
    /// Its roll about the optical axis, mrad.
    pub camera_roll_mrad: i16,
}

/// A planar pose in millimetres and milliradians.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct PoseMm {
    /// x, mm.
    pub x_mm: i32,
    /// y, mm.
    pub y_mm: i32,
    /// Heading, mrad, counter-clockwise about +z, within ±π.
    pub yaw_mrad: i16,
}

impl PoseMm {
    /// Quantises a metric pose (rounding to the nearest mm / mrad; yaw is wrapped into (-π, π]).
    pub fn from_metres(x_m: f64, y_m: f64, yaw_rad: f64) -> Result<Self, ValidationError> {
        let x_mm = quantise_coord(x_m, FieldPath::field("start.x"))?;
        let y_mm = quantise_coord(y_m, FieldPath::field("start.y"))?;
        if !yaw_rad.is_finite() {
            return Err(ValidationError::NonFinite { field: FieldPath::field("start.yaw") });
        }
        let yaw = crate::geometry::wrap_angle_rad(yaw_rad);
        let yaw_mrad = libm::round(yaw * 1000.0).clamp(-PI_MRAD as f64, PI_MRAD as f64) as i16;
        Ok(Self { x_mm, y_mm, yaw_mrad })
    }

    /// x in metres.
    pub fn x_m(&self) -> f64 {
        f64::from(self.x_mm) / 1000.0
    }
    /// y in metres.
    pub fn y_m(&self) -> f64 {
        f64::from(self.y_mm) / 1000.0
    }
    /// Heading in radians.
    pub fn yaw_rad(&self) -> f64 {
        f64::from(self.yaw_mrad) / 1000.0
    }
}

/// One waypoint of a plan, in the plan frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Waypoint {
    /// x, mm.
    pub x_mm: i32,
    /// y, mm.
    pub y_mm: i32,
    /// Speed cap from this waypoint on, mm/s; `None` = the plan's `max_speed_mm_s`.
    pub speed_cap_mm_s: Option<NonZeroU16>,
}

impl Waypoint {
    /// Quantises a metric waypoint (nearest mm, nearest mm/s; a cap rounding to 0 is refused).
    pub fn from_metres(x_m: f64, y_m: f64, speed_cap_m_s: Option<f64>) -> Result<Self, ValidationError> {
        let x_mm = quantise_coord(x_m, FieldPath::field("waypoint.x"))?;
        let y_mm = quantise_coord(y_m, FieldPath::field("waypoint.y"))?;
        let speed_cap_mm_s = match speed_cap_m_s {
            None => None,
            Some(v) => Some(quantise_speed(v, FieldPath::field("waypoint.speed_cap"))?),
        };
        Ok(Self { x_mm, y_mm, speed_cap_mm_s })
    }

    /// x in metres.
    pub fn x_m(&self) -> f64 {
        f64::from(self.x_mm) / 1000.0
    }
    /// y in metres.
    pub fn y_m(&self) -> f64 {
        f64::from(self.y_mm) / 1000.0
    }
    /// Speed cap in m/s, if any.
    pub fn speed_cap_m_s(&self) -> Option<f64> {
        self.speed_cap_mm_s.map(|v| f64::from(v.get()) / 1000.0)
    }
}

/// Quantises a speed in m/s to a non-zero mm/s value within the bound.
pub fn quantise_speed(v_m_s: f64, field: FieldPath) -> Result<NonZeroU16, ValidationError> {
    if !v_m_s.is_finite() {
        return Err(ValidationError::NonFinite { field });
    }
    let mm_s = libm::round(v_m_s * 1000.0);
    if !(1.0..=MAX_SPEED_MM_S as f64).contains(&mm_s) {
        return Err(ValidationError::SpeedOutOfBounds {
            field,
            value_mm_s: mm_s.clamp(i64::MIN as f64, i64::MAX as f64) as i64,
            max_mm_s: MAX_SPEED_MM_S,
        });
    }
    NonZeroU16::new(mm_s as u16).ok_or(ValidationError::SpeedOutOfBounds {
        field,
        value_mm_s: 0,
        max_mm_s: MAX_SPEED_MM_S,
    })
}

fn quantise_coord(v_m: f64, field: FieldPath) -> Result<i32, ValidationError> {
    if !v_m.is_finite() {
        return Err(ValidationError::NonFinite { field });
    }
    let mm = libm::round(v_m * 1000.0);
    if mm.abs() > COORD_LIMIT_MM as f64 {
        return Err(ValidationError::CoordinateOutOfBounds {
            field,
            value_mm: mm.clamp(i64::MIN as f64, i64::MAX as f64) as i64,
            limit_mm: COORD_LIMIT_MM,
        });
    }
    Ok(mm as i32)
}

/// A path for the robot to follow, in the plan frame.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Plan {
    /// The planner's id for this plan.
    pub plan_id: PlanId,
    /// The robot it is meant for (the gateway refuses a plan for another robot).
    pub robot: RobotName,
    /// When the planner made it, ms since the Unix epoch.
    pub created_unix_ms: u64,
    /// The frame of every coordinate.
    pub frame: PlanFrame,
    /// Where the robot stands at the start, in the plan frame.
    pub start: PoseMm,
    /// The path, 1..=4096 waypoints.
    pub waypoints: Vec<Waypoint>,
    /// How close to the last waypoint counts as reached, mm.
    pub goal_tolerance_mm: u16,
    /// Speed limit for the whole plan, mm/s.
    pub max_speed_mm_s: u16,
}

impl Plan {
    /// Checks every bound (see the module docs).
    pub fn validate(&self) -> Result<(), ValidationError> {
        let n = self.waypoints.len();
        if n == 0 {
            return Err(ValidationError::NoWaypoints);
        }
        if n > MAX_WAYPOINTS {
            return Err(ValidationError::TooManyWaypoints { max: MAX_WAYPOINTS, actual: n });
        }
        check_coord(i64::from(self.start.x_mm), FieldPath::field("start.x"))?;
        check_coord(i64::from(self.start.y_mm), FieldPath::field("start.y"))?;
        check_angle(i64::from(self.start.yaw_mrad), FieldPath::field("start.yaw"))?;
        check_angle(i64::from(self.frame.camera_pitch_mrad), FieldPath::field("frame.camera_pitch"))?;
        check_angle(i64::from(self.frame.camera_roll_mrad), FieldPath::field("frame.camera_roll"))?;
        check_speed(i64::from(self.max_speed_mm_s), FieldPath::field("max_speed"))?;
        let tol = i64::from(self.goal_tolerance_mm);
        if !GOAL_TOLERANCE_MM.contains(&tol) {
            return Err(ValidationError::ToleranceOutOfBounds {
                value_mm: tol,
                min_mm: *GOAL_TOLERANCE_MM.start(),
                max_mm: *GOAL_TOLERANCE_MM.end(),
            });
        }
        for (i, w) in self.waypoints.iter().enumerate() {
            let i = i as u32;
            check_coord(i64::from(w.x_mm), FieldPath::element("waypoints", i, "x"))?;
            check_coord(i64::from(w.y_mm), FieldPath::element("waypoints", i, "y"))?;
            if let Some(cap) = w.speed_cap_mm_s {
                check_speed(i64::from(cap.get()), FieldPath::element("waypoints", i, "speed_cap"))?;
            }
        }
        Ok(())
    }

    /// Total path length from the start through every waypoint, in metres.
    pub fn path_length_m(&self) -> f64 {
        let mut prev = (self.start.x_m(), self.start.y_m());
        let mut len = 0.0;
        for w in &self.waypoints {
            let p = (w.x_m(), w.y_m());
            len += libm::sqrt((p.0 - prev.0) * (p.0 - prev.0) + (p.1 - prev.1) * (p.1 - prev.1));
            prev = p;
        }
        len
    }

    fn to_wire(&self) -> PlanWire {
        let mut prev = (i64::from(self.start.x_mm), i64::from(self.start.y_mm), 0i64);
        let deltas = self
            .waypoints
            .iter()
            .map(|w| {
                let cur = (
                    i64::from(w.x_mm),
                    i64::from(w.y_mm),
                    i64::from(w.speed_cap_mm_s.map_or(0, NonZeroU16::get)),
                );
                // Coordinates are within ±1e6 and caps within u16, so every delta fits an i32.
                let d = [(cur.0 - prev.0) as i32, (cur.1 - prev.1) as i32, (cur.2 - prev.2) as i32];
                prev = cur;
                d
            })
            .collect();
        PlanWire {
            plan_id: self.plan_id.0,
            robot: String::from(self.robot.as_str()),
            created_unix_ms: self.created_unix_ms,
            frame: self.frame,
            start: self.start,
            deltas,
            goal_tolerance_mm: self.goal_tolerance_mm,
            max_speed_mm_s: self.max_speed_mm_s,
        }
    }

    fn from_wire(w: PlanWire) -> Result<Self, ValidationError> {
        let robot = RobotName::try_from(w.robot)?;
        if w.deltas.is_empty() {
            return Err(ValidationError::NoWaypoints);
        }
        if w.deltas.len() > MAX_WAYPOINTS {
            return Err(ValidationError::TooManyWaypoints { max: MAX_WAYPOINTS, actual: w.deltas.len() });
        }
        check_coord(i64::from(w.start.x_mm), FieldPath::field("start.x"))?;
        check_coord(i64::from(w.start.y_mm), FieldPath::field("start.y"))?;
        let mut cur = (i64::from(w.start.x_mm), i64::from(w.start.y_mm), 0i64);
        let mut waypoints = Vec::with_capacity(w.deltas.len());
        for (i, d) in w.deltas.iter().enumerate() {
            let i = i as u32;
            cur = (cur.0 + i64::from(d[0]), cur.1 + i64::from(d[1]), cur.2 + i64::from(d[2]));
            let x_mm = check_coord(cur.0, FieldPath::element("waypoints", i, "x"))?;
            let y_mm = check_coord(cur.1, FieldPath::element("waypoints", i, "y"))?;
            let speed_cap_mm_s = if cur.2 == 0 {
                None
            } else {
                let field = FieldPath::element("waypoints", i, "speed_cap");
                check_speed(cur.2, field)?;
                NonZeroU16::new(cur.2 as u16)
            };
            waypoints.push(Waypoint { x_mm, y_mm, speed_cap_mm_s });
        }
        let plan = Plan {
            plan_id: PlanId(w.plan_id),
            robot,
            created_unix_ms: w.created_unix_ms,
            frame: w.frame,
            start: w.start,
            waypoints,
            goal_tolerance_mm: w.goal_tolerance_mm,
            max_speed_mm_s: w.max_speed_mm_s,
        };
        plan.validate()?;
        Ok(plan)
    }
}

fn check_coord(v: i64, field: FieldPath) -> Result<i32, ValidationError> {
    if v.abs() > COORD_LIMIT_MM {
        return Err(ValidationError::CoordinateOutOfBounds { field, value_mm: v, limit_mm: COORD_LIMIT_MM });
    }
    Ok(v as i32)
}

fn check_angle(v: i64, field: FieldPath) -> Result<(), ValidationError> {
    if v.abs() > PI_MRAD {
        return Err(ValidationError::AngleOutOfRange { field, value_mrad: v, limit_mrad: PI_MRAD });
    }
    Ok(())
}

fn check_speed(v: i64, field: FieldPath) -> Result<(), ValidationError> {
    if !(1..=MAX_SPEED_MM_S).contains(&v) {
        return Err(ValidationError::SpeedOutOfBounds { field, value_mm_s: v, max_mm_s: MAX_SPEED_MM_S });
    }
    Ok(())
}

/// The postcard layout of a plan body (field order is the protocol).
#[derive(Serialize, Deserialize)]
struct PlanWire {
    plan_id: u32,
    robot: String,
    created_unix_ms: u64,
    frame: PlanFrame,
    start: PoseMm,
    deltas: Vec<[i32; 3]>,
    goal_tolerance_mm: u16,
    max_speed_mm_s: u16,
}

/// Give up the plan with this id (ignored by the robot if another plan is active).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Cancel {
    /// The plan to cancel.
    pub plan_id: PlanId,
}

/// Stop now, whatever the robot is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Stop {}

/// Liveness probe; the robot answers with a `Pong` carrying the same nonce.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Ping {
    /// Echoed back.
    pub nonce: u64,
}

/// Every planner → robot message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PlannerMessage {
    /// A path to follow.
    Plan(Plan),
    /// Give up a plan.
    Cancel(Cancel),
    /// Stop now.
    Stop(Stop),
    /// Liveness probe.
    Ping(Ping),
}

impl Message for PlannerMessage {
    fn is_own_direction(kind: u8) -> bool {
        kind & 0x80 == 0
    }

    fn kind(&self) -> u8 {
        match self {
            Self::Plan(_) => KIND_PLAN,
            Self::Cancel(_) => KIND_CANCEL,
            Self::Stop(_) => KIND_STOP,
            Self::Ping(_) => KIND_PING,
        }
    }

    fn encode_body(&self) -> Result<Vec<u8>, FrameError> {
        let kind = self.kind();
        match self {
            Self::Plan(p) => {
                p.validate().map_err(invalid)?;
                encode_body(kind, &p.to_wire())
            }
            Self::Cancel(c) => encode_body(kind, c),
            Self::Stop(s) => encode_body(kind, s),
            Self::Ping(p) => encode_body(kind, p),
        }
    }

    fn decode_body(kind: u8, body: &[u8]) -> Result<Self, FrameError> {
        match kind {
            KIND_PLAN => {
                let wire: PlanWire = decode_exact(kind, body)?;
                Ok(Self::Plan(Plan::from_wire(wire).map_err(invalid)?))
            }
            KIND_CANCEL => Ok(Self::Cancel(decode_exact(kind, body)?)),
            KIND_STOP => Ok(Self::Stop(decode_exact(kind, body)?)),
            KIND_PING => Ok(Self::Ping(decode_exact(kind, body)?)),
            other if Self::is_own_direction(other) => Err(FrameError::UnknownKind { kind: other }),
            other => Err(FrameError::WrongDirection { kind: other }),
        }
    }
}

impl PlannerMessage {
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
