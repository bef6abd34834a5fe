//! The optional VLM judge of a dream (`plan --judge openai`): a vision-language model looks at a
//! contact sheet of the dream and says whether it shows the command being carried out, beside the
//! geometric checks of [`super::verify`].
//!
//! * In: the dream video, the user's command and the refined prompt. Out: a [`JudgeVerdict`]
//!   (pass/fail, the model's reason, how structured output was obtained), which the extraction
//!   adds to the verification as the `judge` check.
//! * The contact sheet ([`contact_sheet`]): [`SHEET_FRAMES`] frames spread evenly over the clip
//!   (the first and the last included), each scaled to [`TILE_WIDTH_PX`] wide, in a grid of four
//!   columns, in time order left to right, top to bottom; sent as a PNG.
//! * The request goes through [`crate::refine::openai::OpenAiRefiner::ask_json`], so the judge
//!   speaks every dialect the refiner does (vLLM, llama.cpp, Ollama), walks the same
//!   response-format ladder and re-asks with the error on an invalid reply. The reply must be
//!   `{"pass": bool, "reason": string}` ([`judge_schema`]).
//!
//! The judge is a further check, never a substitute: a dream it passes must still pass every
//! geometric check, and one it fails is rejected whatever they say.

use std::path::Path;

use image::RgbImage;
use serde_json::{json, Value};

use crate::cancel::CancelToken;
use crate::refine::openai::{OpenAiConfig, OpenAiRefiner};
use crate::refine::{RefineError, StructuredOutput};

/// Frames on the contact sheet.
pub const SHEET_FRAMES: usize = 8;
/// Width of one frame on the sheet, px.
pub const TILE_WIDTH_PX: u32 = 320;
/// Columns of the sheet.
pub const SHEET_COLUMNS: usize = 4;

/// The judge's system prompt.
pub const JUDGE_SYSTEM: &str = "\
You check videos generated for DreamToNav, a robot navigation system that plans by generating a video \
of the robot carrying out a command and then following the robot's path in that video. You see a \
contact sheet: frames of one generated video from a fixed elevated camera, in time order, left to \
right and top to bottom. Decide whether the video shows the robot carrying out the command: it \
reaches the destination the command names and stops there, it keeps clear of the objects it must \
avoid and drives through none, it stays one robot of constant size and shape and never jumps, and the \
scene stays still (objects do not move, appear or vanish). Answer with a single JSON object that \
follows the given schema: `pass` true only if all of this holds, and `reason` one sentence saying why.";

/// The reply's schema.
pub fn judge_schema() -> Value {
    json!({
        "type": "object",
        "properties": {
            "pass": {"type": "boolean"},
            "reason": {"type": "string"}
        },
        "required": ["pass", "reason"],
        "additionalProperties": false
    })
}

/// What the judge said.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct JudgeVerdict {
    /// Whether the video shows the command carried out.
    pub passed: bool,
    /// The model's reason.
    pub reason: String,
    /// The model asked.
    pub model: String,
    /// How structured output was obtained.
    pub structured_output: StructuredOutput,
}

/// Why the judge gave no verdict.
#[derive(Debug, thiserror::Error)]
pub enum JudgeError {
    /// The dream video could not be read.
    #[error("judge: cannot read the dream {path}: {message}", path = path.display())]
    Video {
        /// The video.
        path: std::path::PathBuf,
        /// Why.
        message: String,
    },
    /// The server gave no usable answer.
    #[error("judge: {0}")]
    Server(#[from] RefineError),
}

/// A judge of dreams.
pub trait DreamJudge: Send + Sync {
    /// Its name and model, for the report: "openai (Qwen/Qwen2.5-VL-7B-Instruct)".
    fn describe(&self) -> String;

    /// Judges the dream `video` against the command and the refined prompt.
    fn judge(&self, video: &Path, command: &str, prompt: &str, cancel: &CancelToken) -> Result<JudgeVerdict, JudgeError>;
}

/// The contact sheet of `video` (see the module doc).
pub fn contact_sheet(video: &Path) -> Result<RgbImage, JudgeError> {
    let bad = |m: String| JudgeError::Video { path: video.to_path_buf(), message: m };
    let frames: Vec<crate::video::Frame> = crate::video::open(video).map_err(|e| bad(e.to_string()))?.collect::<Result<_, _>>().map_err(|e| bad(e.to_string()))?;
    if frames.is_empty() {
        return Err(bad("it has no frames".into()));
    }
    let n = frames.len();
    let picks: Vec<usize> = (0..SHEET_FRAMES).map(|k| if SHEET_FRAMES == 1 { 0 } else { k * (n - 1) / (SHEET_FRAMES - 1) }).collect();
    let (w, h) = (frames[0].width, frames[0].height);
    let tile_h = (f64::from(TILE_WIDTH_PX) * f64::from(h) / f64::from(w.max(1))).round().max(1.0) as u32;
    let rows = SHEET_FRAMES.div_ceil(SHEET_COLUMNS);
    let mut sheet = RgbImage::new(TILE_WIDTH_PX * SHEET_COLUMNS as u32, tile_h * rows as u32);
    for (slot, &i) in picks.iter().enumerate() {
        let f = &frames[i];
        let Some(img) = RgbImage::from_raw(f.width, f.height, f.data.clone()) else { return Err(bad(format!("frame {i} has a wrong size"))) };
        let tile = image::DynamicImage::ImageRgb8(img).resize_exact(TILE_WIDTH_PX, tile_h, image::imageops::FilterType::Triangle).into_rgb8();
        let (col, row) = ((slot % SHEET_COLUMNS) as u32, (slot / SHEET_COLUMNS) as u32);
        image::imageops::replace(&mut sheet, &tile, i64::from(col * TILE_WIDTH_PX), i64::from(row * tile_h));
    }
    Ok(sheet)
}

/// The judge behind an OpenAI-compatible server (`--judge openai --judge-opt KEY=VALUE`, the
/// refiner's options: base_url, model, dialect, api_key_env, …).
pub struct OpenAiJudge {
    client: OpenAiRefiner,
}

impl OpenAiJudge {
    /// Checks the settings and reads the API key, as the refiner does.
    pub fn new(config: OpenAiConfig) -> Result<Self, RefineError> {
        Ok(Self { client: OpenAiRefiner::new(config)? })
    }
}

/// The judge's user turn.
fn user_text(command: &str, prompt: &str, frames: usize) -> String {
    format!(
        "Command: {command}\nThe video was asked to show: {prompt}\nThe contact sheet shows {frames} frames of the video, first to last. \
         Reply with JSON following this schema:\n{schema}",
        command = command.trim(),
        schema = judge_schema()
    )
}

/// Parses a reply: `{"pass": bool, "reason": string}`.
fn parse_verdict(content: &str) -> Result<(bool, String), (String, String)> {
    let text = content.trim().trim_start_matches("```json").trim_start_matches("```").trim_end_matches("```").trim();
    let v: Value = serde_json::from_str(text).map_err(|e| (format!("(not JSON: {e})"), format!("not JSON: {e}")))?;
    let pass = v.get("pass").and_then(Value::as_bool).ok_or_else(|| ("at pass: must be a boolean".to_string(), "`pass` is not a boolean".to_string()))?;
    let reason = v.get("reason").and_then(Value::as_str).ok_or_else(|| ("at reason: must be a string".to_string(), "`reason` is not a string".to_string()))?;
    Ok((pass, reason.to_string()))
}

impl DreamJudge for OpenAiJudge {
    fn describe(&self) -> String {
        format!("openai ({})", self.client.config().model)
    }

    fn judge(&self, video: &Path, command: &str, prompt: &str, cancel: &CancelToken) -> Result<JudgeVerdict, JudgeError> {
        let sheet = contact_sheet(video)?;
        let mut png = Vec::new();
        image::DynamicImage::ImageRgb8(sheet.clone())
            .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
            .map_err(|e| JudgeError::Video { path: video.to_path_buf(), message: format!("cannot encode the contact sheet: {e}") })?;
        let user = user_text(command, prompt, SHEET_FRAMES);
        let ((passed, reason), structured_output) =
            self.client.ask_json(JUDGE_SYSTEM, &user, ("image/png", &png), "dream_verdict", &judge_schema(), &parse_verdict, cancel, sheet.dimensions())?;
        Ok(JudgeVerdict { passed, reason, model: self.client.config().model.clone(), structured_output })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn verdicts_parse_and_bad_ones_say_why() {
        assert_eq!(parse_verdict("{\"pass\": true, \"reason\": \"reaches the box\"}"), Ok((true, "reaches the box".into())));
        assert_eq!(parse_verdict("```json\n{\"pass\": false, \"reason\": \"stops short\"}\n```"), Ok((false, "stops short".into())));
        assert!(parse_verdict("{\"pass\": \"yes\", \"reason\": \"x\"}").unwrap_err().0.contains("pass"));
        assert!(parse_verdict("{\"pass\": true}").unwrap_err().0.contains("reason"));
        assert!(parse_verdict("looks fine").is_err());
    }
}
