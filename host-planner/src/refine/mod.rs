//! Refine: the user's command and the scene image → a precise, grounded motion description.
//!
//! In: a [`RefineRequest`] — the captured scene (path and encoded file bytes, PNG/JPEG/WebP), the
//! user's command, the robot and camera files, and a [`CancelToken`]. Out: a [`RefinedTask`] —
//! the refined prompt text in the paper's style ("The robot drives forward at 0.4 m/s, curving
//! left by 30° to avoid the green cylinder, then stops 0.3 m in front of the blue box") plus the
//! structured intent the rest of the planner uses: the target, the objects to avoid, clearance,
//! speed, stop distance, turn direction, and the grounding (what was found where).
//!
//! Frames and units: `image_px` and `bbox_px` are pixels of the **captured** scene image (not of a
//! generated frame; see [`crate::dream::Dream::transform`] for that mapping), origin top-left,
//! x right, y down. `ground_m` is `(x, y)` in the **plan frame** (metres; [`crate::geometry::plan_frame`]), filled only
//! by a backend that can project to the ground (the pipeline may fill it later from `image_px`
//! with the camera file). Speeds in m/s, distances in m, angles in degrees (they are prompt
//! vocabulary, not control inputs).
//!
//! Backends implement [`Refiner`]:
//! * [`openai`] — any vision-language model behind an OpenAI-compatible chat API (vLLM,
//!   llama.cpp's `llama-server`, Ollama); the paper used Qwen2.5-VL-7B-Instruct;
//! * the offline built-in (another module) — deterministic parsing and colour grounding.
//!
//! [`RefinedTask`] is serialised into `plan.json`; the JSON schema a VLM must follow
//! ([`schema::reply_schema`]) describes its model-produced part ([`TaskReply`]).

pub mod builtin;
pub mod command;
pub mod ground;
pub mod openai;
pub mod schema;


use std::path::{Path, PathBuf};

use hw_config::{CameraConfig, RobotConfig};
use serde::{Deserialize, Serialize};

pub use crate::backend::split_option;
pub use crate::task::{GroundedObject, ObjectRole, Provenance, RefinedTask, RefusedFormat, SceneObject, StructuredOutput, TurnDirection};
pub use crate::cancel::CancelToken;

/// Everything a refiner may look at.
#[derive(Debug, Clone, Copy)]
pub struct RefineRequest<'a> {
    /// Where the scene image came from (for messages and records).
    pub scene_path: &'a Path,
    /// The encoded image file (PNG, JPEG or WebP bytes, exactly as on disk).
    pub scene_bytes: &'a [u8],
    /// The user's command, e.g. "drive to the blue box and keep clear of the chairs".
    pub command: &'a str,
    /// The robot (kind, body box, limits).
    pub robot: &'a RobotConfig,
    /// The camera that took the scene (intrinsics and mount).
    pub camera: &'a CameraConfig,
    /// Set when the user asks to stop.
    pub cancel: &'a CancelToken,
}


/// The part of a [`RefinedTask`] a vision-language model writes; the JSON schema sent to the
/// server ([`schema::reply_schema`]) describes exactly this type (no `ground_m`: a VLM sees
/// pixels, not the plan frame).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskReply {
    /// The refined motion description.
    pub prompt: String,
    /// The destination, if any.
    pub target: Option<ReplyObject>,
    /// Objects to keep clear of.
    pub avoid: Vec<ReplyObject>,
    /// Clearance, m.
    pub clearance_m: Option<f64>,
    /// Speed, m/s.
    pub speed_m_s: Option<f64>,
    /// Stop distance, m.
    pub stop_distance_m: Option<f64>,
    /// Turn direction.
    pub turn: TurnDirection,
    /// Turn magnitude, degrees.
    pub turn_deg: Option<f64>,
    /// Everything the model found in the scene.
    pub grounding: Vec<ReplyGrounded>,
}

/// An object as a VLM reports it (pixels only).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReplyObject {
    /// Short description.
    pub label: String,
    /// Colour word or null.
    pub colour: Option<String>,
    /// Shape word or null.
    pub shape: Option<String>,
    /// `[x, y]` px in the scene image, or null.
    pub image_px: Option<[f64; 2]>,
    /// `[x_min, y_min, x_max, y_max]` px, or null.
    pub bbox_px: Option<[f64; 4]>,
}

/// A grounding entry as a VLM reports it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReplyGrounded {
    /// Role in the task.
    pub role: ObjectRole,
    /// Short description.
    pub label: String,
    /// Colour word or null.
    pub colour: Option<String>,
    /// Shape word or null.
    pub shape: Option<String>,
    /// `[x, y]` px, or null.
    pub image_px: Option<[f64; 2]>,
    /// `[x_min, y_min, x_max, y_max]` px, or null.
    pub bbox_px: Option<[f64; 4]>,
}

impl From<ReplyObject> for SceneObject {
    fn from(o: ReplyObject) -> Self {
        Self { label: o.label, colour: o.colour, shape: o.shape, image_px: o.image_px, bbox_px: o.bbox_px, ground_m: None, heading_rad: None }
    }
}

impl TaskReply {
    /// The full task, with the user's command and who produced it.
    pub fn into_task(self, command: &str, provenance: Provenance) -> RefinedTask {
        RefinedTask {
            command: command.to_string(),
            prompt: self.prompt,
            target: self.target.map(SceneObject::from),
            avoid: self.avoid.into_iter().map(SceneObject::from).collect(),
            clearance_m: self.clearance_m,
            speed_m_s: self.speed_m_s,
            stop_distance_m: self.stop_distance_m,
            stop_side: crate::task::StopSide::Front,
            come_back: false,
            turn: self.turn,
            turn_deg: self.turn_deg,
            grounding: self
                .grounding
                .into_iter()
                .map(|g| GroundedObject {
                    role: g.role,
                    object: SceneObject {
                        label: g.label,
                        colour: g.colour,
                        shape: g.shape,
                        image_px: g.image_px,
                        bbox_px: g.bbox_px,
                        ground_m: None,
                        heading_rad: None,
                    },
                })
                .collect(),
            provenance,
        }
    }
}

/// Why refinement failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RefineError {
    /// The user cancelled.
    #[error("refinement cancelled")]
    Cancelled,
    /// The scene image cannot be used.
    #[error("scene image {path}: {reason}")]
    Scene {
        /// The image file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A configuration value is unusable.
    #[error("refiner config: {field} {reason}")]
    Config {
        /// The field, e.g. `base_url`.
        field: String,
        /// What was expected and found.
        reason: String,
    },
    /// The API key variable named in the config is not set.
    #[error("the API key variable {var} is not set (or empty); export it or drop `api_key_env` from the config")]
    MissingApiKey {
        /// The environment variable's name.
        var: String,
    },
    /// The server could not be reached at all.
    #[error("cannot reach the model server at {url}: {detail} (is it running? see BACKENDS.md)")]
    Unreachable {
        /// The URL tried.
        url: String,
        /// The transport error.
        detail: String,
    },
    /// No reply within the configured timeout, on every attempt.
    #[error("the model server at {url} did not answer within {timeout_s} s ({attempts} attempts)")]
    Timeout {
        /// The URL tried.
        url: String,
        /// The per-request timeout, s.
        timeout_s: f64,
        /// Attempts made.
        attempts: u32,
    },
    /// The server answered with an HTTP error status.
    #[error("the model server at {url} answered HTTP {status} ({attempts} attempts): {body_excerpt}")]
    Http {
        /// The URL tried.
        url: String,
        /// HTTP status code.
        status: u16,
        /// The start of the response body.
        body_excerpt: String,
        /// Attempts made.
        attempts: u32,
    },
    /// Every reply failed validation against the schema (or was not JSON at all).
    #[error("the model's reply did not follow the schema after {attempts} attempts: {reason}; reply began: {excerpt}")]
    InvalidReply {
        /// Attempts made.
        attempts: u32,
        /// The last validation error (JSON path and what was expected).
        reason: String,
        /// The start of the last reply.
        excerpt: String,
    },
    /// The command names something the scene does not contain.
    #[error("{missing}; found: {}", if found.is_empty() { "nothing".to_string() } else { found.join(", ") })]
    NotGrounded {
        /// What could not be found, e.g. "no blue object found in the scene".
        missing: String,
        /// What was found instead.
        found: Vec<String>,
    },
    /// Any other backend-specific failure.
    #[error("{backend} refiner: {message}")]
    Backend {
        /// The backend's name.
        backend: String,
        /// What went wrong.
        message: String,
    },
}

/// The refiner backends [`backend_by_name`] knows, as named on the command line.
pub const BACKENDS: [&str; 2] = ["builtin", "openai"];

/// Why [`backend_by_name`] could not make a refiner.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BackendError {
    /// No backend has this name.
    #[error("--refiner {name}: unknown backend (builtin or openai)")]
    Unknown {
        /// The name asked for.
        name: String,
    },
    /// The backend's options are unusable.
    #[error(transparent)]
    Setup(#[from] RefineError),
}

/// The refiner called `name` ([`BACKENDS`]) with its `key=value` options: `builtin` (offline;
/// it finds the robot in the scene with `detector`, the same detector the extraction uses) or
/// `openai` (a VLM behind an OpenAI-compatible server, [`openai::OpenAiConfig::with_options`]).
pub fn backend_by_name(name: &str, options: &[String], detector: &crate::detect::DetectorConfig) -> Result<Box<dyn Refiner>, BackendError> {
    use builtin::{BuiltinRefiner, BuiltinRefinerConfig};
    use openai::{OpenAiConfig, OpenAiRefiner};
    match name {
        "builtin" => Ok(Box::new(BuiltinRefiner::new(BuiltinRefinerConfig { detector: Some(detector.clone()), ..BuiltinRefinerConfig::default() }))),
        "openai" => Ok(Box::new(OpenAiRefiner::new(OpenAiConfig::default().with_options(options)?)?)),
        other => Err(BackendError::Unknown { name: other.to_string() }),
    }
}

/// A refinement backend.
///
/// Implementations must be deterministic for a fixed request where their model allows it
/// (temperature 0, fixed seed), honour `req.cancel`, and return a [`RefinedTask`] whose
/// `speed_m_s` lies within the robot's `limits.max_linear_m_s`.
pub trait Refiner {
    /// Backend name, as used on the command line (`"openai"`, `"builtin"`).
    fn name(&self) -> &str;
    /// Refine the request's command against its scene.
    fn refine(&self, req: &RefineRequest<'_>) -> Result<RefinedTask, RefineError>;
}

impl<T: Refiner + ?Sized> Refiner for Box<T> {
    fn name(&self) -> &str {
        (**self).name()
    }
    fn refine(&self, req: &RefineRequest<'_>) -> Result<RefinedTask, RefineError> {
        (**self).refine(req)
    }
}


#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> RefinedTask {
        TaskReply {
            prompt: "The robot drives forward at 0.4 m/s, curving left by 30° to avoid the green cylinder, then stops 0.3 m in front of the blue box.".into(),
            target: Some(ReplyObject { label: "blue box".into(), colour: Some("blue".into()), shape: Some("box".into()), image_px: Some([800.0, 300.0]), bbox_px: None }),
            avoid: vec![ReplyObject { label: "green cylinder".into(), colour: Some("green".into()), shape: Some("cylinder".into()), image_px: Some([600.0, 400.0]), bbox_px: Some([570.0, 340.0, 630.0, 460.0]) }],
            clearance_m: Some(0.3),
            speed_m_s: Some(0.4),
            stop_distance_m: Some(0.3),
            turn: TurnDirection::Left,
            turn_deg: Some(30.0),
            grounding: vec![ReplyGrounded { role: ObjectRole::Robot, label: "robot".into(), colour: None, shape: None, image_px: Some([640.0, 600.0]), bbox_px: None }],
        }
        .into_task("go to the blue box", Provenance { backend: "openai".into(), model: "m".into(), ..Provenance::default() })
    }

    #[test]
    fn refined_task_round_trips_through_json() {
        let t = sample();
        let json = serde_json::to_string(&t).unwrap();
        let back: RefinedTask = serde_json::from_str(&json).unwrap();
        assert_eq!(back, t);
        assert_eq!(t.grounding[0].role, ObjectRole::Robot);
        assert!(json.contains("\"turn\":\"left\""));
    }

    #[test]
    fn not_grounded_lists_what_was_found() {
        let e = RefineError::NotGrounded { missing: "no blue object found in the scene".into(), found: vec!["red box".into(), "green cylinder".into()] };
        assert_eq!(e.to_string(), "no blue object found in the scene; found: red box, green cylinder");
    }
}
