//! Plan files: the JSON form of a [`Plan`] that `dreamtonav send` reads (and the planner writes
//! as `plan.json`). Metres, radians and m/s; quantised to the wire's millimetres on load.
//!
//! ```json
//! {
//!   "plan_id": 12,
//!   "robot": "ugv-odrive",
//!   "frame": { "camera_height_m": 1.5, "camera_pitch_rad": 0.6, "camera_roll_rad": 0.0 },
//!   "start": { "x_m": 0.0, "y_m": 0.0, "yaw_rad": 0.0 },
//!   "waypoints": [ { "x_m": 0.02, "y_m": 0.0 }, { "x_m": 0.04, "y_m": 0.0, "speed_cap_m_s": 0.3 } ],
//!   "goal_tolerance_m": 0.05,
//!   "max_speed_m_s": 0.5
//! }
//! ```
//! `plan_id` (default: the Unix time in seconds, modulo 2³²) and `frame` (default: unknown
//! mount, zeros) may be left out.

use serde::{Deserialize, Serialize};
use shared_types::names::{PlanId, RobotName};
use shared_types::planner_to_robot::{Plan, PlanFrame, PlanFrameKind, PoseMm, Waypoint, quantise_speed};
use shared_types::wire::{FieldPath, ValidationError};

/// A planar pose in a plan file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseFile {
    /// x, m.
    pub x_m: f64,
    /// y, m.
    pub y_m: f64,
    /// Heading, rad.
    pub yaw_rad: f64,
}

/// A waypoint in a plan file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WaypointFile {
    /// x, m.
    pub x_m: f64,
    /// y, m.
    pub y_m: f64,
    /// Speed cap from here on, m/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed_cap_m_s: Option<f64>,
}

/// The camera mount the plan frame came from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrameFile {
    /// Height of the first camera above the ground, m.
    pub camera_height_m: f64,
    /// Its downward pitch, rad.
    pub camera_pitch_rad: f64,
    /// Its roll, rad.
    pub camera_roll_rad: f64,
}

/// A plan file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanFile {
    /// The plan id.
    #[serde(default)]
    pub plan_id: Option<u32>,
    /// The robot's name.
    pub robot: String,
    /// The plan frame's camera mount.
    #[serde(default)]
    pub frame: Option<FrameFile>,
    /// The robot's start pose in the plan frame.
    pub start: PoseFile,
    /// The path.
    pub waypoints: Vec<WaypointFile>,
    /// Goal tolerance, m.
    pub goal_tolerance_m: f64,
    /// Speed limit, m/s.
    pub max_speed_m_s: f64,
    /// Set when the dream check rejected the dream this plan came from: why. Such a file is
    /// kept for inspection (under `rejected/`), and [`PlanFile::to_plan`] refuses it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rejected: Option<String>,
}

/// Why a plan file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum PlanFileError {
    /// Not JSON of the expected shape.
    #[error("{file}:{line}:{column}: {message}")]
    Parse {
        /// The file.
        file: String,
        /// Line.
        line: usize,
        /// Column.
        column: usize,
        /// What serde said.
        message: String,
    },
    /// A value out of the protocol's bounds.
    #[error("{file}: {source}")]
    Invalid {
        /// The file.
        file: String,
        /// The problem.
        source: ValidationError,
    },
    /// The plan comes from a dream the dream check rejected.
    #[error("{file}: not sendable: the dream it came from was rejected ({reason}); see report.json's verification, or plan again")]
    Rejected {
        /// The file.
        file: String,
        /// Why the dream was rejected.
        reason: String,
    },
    /// The file could not be read.
    #[error("{file}: {source}")]
    Io {
        /// The file.
        file: String,
        /// The error.
        source: std::io::Error,
    },
}

fn mrad(v: f64, field: &'static str) -> Result<i16, ValidationError> {
    if !v.is_finite() {
        return Err(ValidationError::NonFinite { field: FieldPath::field(field) });
    }
    Ok((v * 1000.0).round().clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16)
}

impl PlanFile {
    /// Parses JSON text; `file` names it in errors.
    pub fn from_json(text: &str, file: &str) -> Result<Self, PlanFileError> {
        serde_json::from_str(text).map_err(|e| PlanFileError::Parse {
            file: file.into(),
            line: e.line(),
            column: e.column(),
            message: e.to_string(),
        })
    }

    /// Reads a file.
    pub fn load(path: &std::path::Path) -> Result<Self, PlanFileError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| PlanFileError::Io { file: file.clone(), source })?;
        Self::from_json(&text, &file)
    }

    /// The JSON text (pretty).
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// The wire plan (quantised and validated); `file` names the file in errors.
    pub fn to_plan(&self, file: &str) -> Result<Plan, PlanFileError> {
        if let Some(reason) = &self.rejected {
            return Err(PlanFileError::Rejected { file: file.into(), reason: reason.clone() });
        }
        let inv = |source| PlanFileError::Invalid { file: file.into(), source };
        let robot = RobotName::try_from(self.robot.as_str()).map_err(|e| inv(ValidationError::RobotName(e)))?;
        let start = PoseMm::from_metres(self.start.x_m, self.start.y_m, self.start.yaw_rad).map_err(inv)?;
        let waypoints = self
            .waypoints
            .iter()
            .map(|w| Waypoint::from_metres(w.x_m, w.y_m, w.speed_cap_m_s))
            .collect::<Result<Vec<_>, _>>()
            .map_err(inv)?;
        let frame = match self.frame {
            Some(f) => PlanFrame {
                kind: PlanFrameKind::GroundUnderFirstCamera,
                camera_height_mm: (f.camera_height_m * 1000.0).round().clamp(0.0, f64::from(u16::MAX)) as u16,
                camera_pitch_mrad: mrad(f.camera_pitch_rad, "frame.camera_pitch").map_err(inv)?,
                camera_roll_mrad: mrad(f.camera_roll_rad, "frame.camera_roll").map_err(inv)?,
            },
            None => PlanFrame {
                kind: PlanFrameKind::GroundUnderFirstCamera,
                camera_height_mm: 0,
                camera_pitch_mrad: 0,
                camera_roll_mrad: 0,
            },
        };
        let tol = self.goal_tolerance_m * 1000.0;
        if !tol.is_finite() {
            return Err(inv(ValidationError::NonFinite { field: FieldPath::field("goal_tolerance") }));
        }
        let max_speed = quantise_speed(self.max_speed_m_s, FieldPath::field("max_speed")).map_err(inv)?;
        let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap_or_default();
        let plan = Plan {
            plan_id: PlanId(self.plan_id.unwrap_or((now.as_secs() % (1u64 << 32)) as u32)),
            robot,
            created_unix_ms: now.as_millis() as u64,
            frame,
            start,
            waypoints,
            goal_tolerance_mm: tol.round().clamp(0.0, f64::from(u16::MAX)) as u16,
            max_speed_mm_s: max_speed.get(),
        };
        plan.validate().map_err(inv)?;
        Ok(plan)
    }

    /// The file form of a wire plan.
    pub fn from_plan(plan: &Plan) -> Self {
        Self {
            plan_id: Some(plan.plan_id.0),
            robot: plan.robot.to_string(),
            frame: Some(FrameFile {
                camera_height_m: f64::from(plan.frame.camera_height_mm) / 1000.0,
                camera_pitch_rad: f64::from(plan.frame.camera_pitch_mrad) / 1000.0,
                camera_roll_rad: f64::from(plan.frame.camera_roll_mrad) / 1000.0,
            }),
            start: PoseFile { x_m: plan.start.x_m(), y_m: plan.start.y_m(), yaw_rad: plan.start.yaw_rad() },
            waypoints: plan
                .waypoints
                .iter()
                .map(|w| WaypointFile { x_m: w.x_m(), y_m: w.y_m(), speed_cap_m_s: w.speed_cap_m_s() })
                .collect(),
            goal_tolerance_m: f64::from(plan.goal_tolerance_mm) / 1000.0,
            max_speed_m_s: f64::from(plan.max_speed_mm_s) / 1000.0,
            rejected: None,
        }
    }
}
