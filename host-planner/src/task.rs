//! The refined task: what a refiner hands to a dreamer (and what report.json's `task` holds).
//!
//! In: nothing (plain data). Out: [`RefinedTask`] — the refined prompt, the structured intent
//! (target, obstacles, clearance, speed, stop distance, turn) and the grounding (what was found
//! where: [`GroundedObject`], [`SceneObject`]). Frames and units: `image_px`/`bbox_px` are pixels
//! of the captured scene image (origin top-left, x right, y down); `ground_m` and `heading_rad`
//! are in the plan frame ([`crate::geometry::plan_frame`], m, rad); speeds m/s, distances m,
//! angles of the prompt's vocabulary in degrees. A module of its own so that the refiners, the
//! dreamers and the offline stand-ins' motion ([`crate::offline::motion`]) share it without
//! depending on each other; [`crate::refine`] re-exports it.

use serde::{Deserialize, Serialize};

/// Which way the motion bends.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TurnDirection {
    /// Curves or turns to the robot's left.
    Left,
    /// Curves or turns to the robot's right.
    Right,
    /// Essentially straight.
    Straight,
}

impl TurnDirection {
    /// The name used in JSON.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Left => "left",
            Self::Right => "right",
            Self::Straight => "straight",
        }
    }
}

/// An object in the scene as a refiner understood it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneObject {
    /// Short description, e.g. "blue box".
    pub label: String,
    /// Colour word if known ("blue").
    pub colour: Option<String>,
    /// Shape word if known ("box", "cylinder").
    pub shape: Option<String>,
    /// Where it is in the captured image: `[x, y]` px of its centre (or its ground contact point).
    pub image_px: Option<[f64; 2]>,
    /// Its bounding box in the captured image: `[x_min, y_min, x_max, y_max]` px.
    pub bbox_px: Option<[f64; 4]>,
    /// Where it is on the ground: `[x, y]` in the plan frame, m (when known).
    pub ground_m: Option<[f64; 2]>,
    /// Which way it faces on the ground, rad in the plan frame (counter-clockwise from +x): the
    /// robot's start heading, for a refiner that knows it (the built-in). Not part of the JSON
    /// (a VLM does not give it; the robot's label states it for people), so a task read back from
    /// a file has `None`.
    #[serde(skip)]
    pub heading_rad: Option<f64>,
}

impl SceneObject {
    /// An object known only by its label.
    pub fn labelled(label: impl Into<String>) -> Self {
        Self { label: label.into(), colour: None, shape: None, image_px: None, bbox_px: None, ground_m: None, heading_rad: None }
    }
}

/// The role an object plays in the task.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObjectRole {
    /// The robot itself.
    Robot,
    /// Where the robot should go.
    Target,
    /// Something to keep clear of.
    Obstacle,
    /// Seen, but not part of the task.
    Other,
}

/// One entry of the grounding: what was found where.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GroundedObject {
    /// Its role in the task.
    pub role: ObjectRole,
    /// The object.
    pub object: SceneObject,
}

/// Which backend and model produced a result, and (for a model server) how it was asked.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Provenance {
    /// Backend name (`"openai"`, `"builtin"`, …).
    pub backend: String,
    /// Model name as the backend knows it (`"Qwen/Qwen2.5-VL-7B-Instruct"`, …).
    pub model: String,
    /// What the scene became before the model saw it (size, conversion); every pixel coordinate
    /// in the task is already mapped back to the photo's pixels. `None` for the built-in.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scene_input: Option<crate::backend::scene::SceneInput>,
    /// How structured output was obtained from the server. `None` for the built-in.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub structured_output: Option<StructuredOutput>,
}

/// How a VLM server was made to answer JSON: the response-format ladder `json_schema` →
/// `json_object` → `none` (validated here either way), and what it took.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StructuredOutput {
    /// The rung the accepted reply was asked with: `json_schema`, `json_object` or `none`.
    pub used: String,
    /// Rungs the server refused (HTTP 400/422), in order.
    pub refused: Vec<RefusedFormat>,
    /// Replies that failed validation and were asked again with the error.
    pub invalid_replies: u32,
}

/// A response format a server refused.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RefusedFormat {
    /// The rung: `json_schema` or `json_object`.
    pub format: String,
    /// The HTTP status (400 or 422).
    pub status: u16,
    /// The start of the server's answer.
    pub message: String,
}

/// Where to stop relative to the target.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopSide {
    /// On the robot's side of the target ("to", "in front of"): the default.
    #[default]
    Front,
    /// Beside it ("next to", "beside"), on the side nearer the robot's way (the turn's side when
    /// one is asked).
    Beside,
    /// On its far side ("behind", "the far side of").
    Behind,
    /// Right at it ("stop at", "right at"): on the near side, 5 cm from it unless a stop distance
    /// is given.
    At,
}

impl StopSide {
    /// The word used in prompts and messages.
    pub fn as_str(self) -> &'static str {
        match self {
            StopSide::Front => "front",
            StopSide::Beside => "beside",
            StopSide::Behind => "behind",
            StopSide::At => "at",
        }
    }
}

/// The refined task: prompt text for the dreamer plus structured intent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RefinedTask {
    /// The user's command, verbatim.
    pub command: String,
    /// The refined motion description in the paper's style; this is the dreamer's prompt.
    pub prompt: String,
    /// Where to go, if the command names a destination.
    pub target: Option<SceneObject>,
    /// Objects to keep clear of.
    pub avoid: Vec<SceneObject>,
    /// Minimum clearance to obstacles, m.
    pub clearance_m: Option<f64>,
    /// Cruise speed, m/s (within the robot's `limits.max_linear_m_s`).
    pub speed_m_s: Option<f64>,
    /// Distance to stop short of the target, m.
    pub stop_distance_m: Option<f64>,
    /// Which side of the target to stop on (the built-in refiner's reading of "behind X", "next
    /// to X", "stop at X"; a VLM's reply leaves it at the default and says it in the prompt).
    #[serde(default)]
    pub stop_side: StopSide,
    /// "Come back", "towards the camera": no target; drive back towards the camera, stopping
    /// where the robot is still in view.
    #[serde(default)]
    pub come_back: bool,
    /// Which way the motion bends.
    pub turn: TurnDirection,
    /// How much it bends, degrees (magnitude, 0–180), if stated.
    pub turn_deg: Option<f64>,
    /// What was found where (robot, target, obstacles, others).
    pub grounding: Vec<GroundedObject>,
    /// Which backend and model produced this.
    pub provenance: Provenance,
}
