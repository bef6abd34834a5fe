//! The VLM refiner: any vision-language model behind an OpenAI-compatible chat API.
//!
//! In: a [`RefineRequest`]. Out: a [`RefinedTask`] whose structured part the model wrote under a
//! JSON schema ([`super::schema::reply_schema`]) and which was validated here anyway; ground
//! positions (plan frame) are then filled from the pixels with the camera file
//! ([`super::ground::fill_ground`]).
//!
//! One `POST` per attempt:
//! * [`Dialect::OpenAi`] (vLLM, SGLang, OpenAI, Ollama's `/v1`): `{base_url}/chat/completions`
//!   with `response_format: {"type": "json_schema", "json_schema": {"name", "schema", "strict": true}}`;
//! * [`Dialect::LlamaCpp`] (`llama-server`): `{base_url}/chat/completions` with
//!   `response_format: {"type": "json_object", "schema": …}` (llama.cpp's form: the schema directly
//!   under `response_format`);
//! * [`Dialect::Ollama`] (native API): `{base_url}/api/chat` with `format: <schema>`, the image in
//!   the message's `images` list and `stream: false`.
//!
//! The scene is first normalised ([`crate::backend::scene`]): decoded, converted to 8-bit RGB and,
//! above `max_pixels` (default [`DEFAULT_MAX_PIXELS`]), shrunk, so that a server neither refuses it
//! for its context length (vLLM answers HTTP 400) nor shrinks it silently (Ollama's Qwen2.5-VL
//! above 4,014,080 px) and answers coordinates in a frame the client never saw. The model is told
//! the size it was sent and answers in it; every `image_px` and `bbox_px` is then mapped back to
//! the photo's pixels, and the transform is recorded in the task's provenance (`scene_input`).
//!
//! Response-format ladder: the first request asks for the dialect's schema-constrained form
//! (`json_schema`); if the server refuses it with HTTP 400 or 422 the same request is sent again
//! with plain JSON mode (`json_object`: OpenAI's `{"type": "json_object"}`, Ollama's
//! `format: "json"`), then with no response format at all (`none`; the schema is in the prompt
//! either way). Every reply is validated whichever rung produced it, and invalid ones are re-asked
//! with the error. The rung used and the refusals are recorded in the provenance
//! (`structured_output`). A 400 that says the prompt exceeds the model's context length does not
//! descend the ladder: it fails at once with advice to lower `max_pixels`.
//!
//! The scene goes as a `data:image/…;base64,` URL (OpenAI, llama.cpp) or raw base64 (Ollama); the
//! system prompt carries the paper's three steps (scene grounding, reference resolution, motion
//! decomposition into direction, speed and clearance) and the viewpoint (an elevated third-person
//! view of the robot). Temperature 0 and a fixed seed make a given request repeatable.
//!
//! Failures and retries: HTTP 408/429/5xx, timeouts, refused connections and replies that fail
//! validation are retried up to `retries` times with exponential backoff (a failed reply is shown
//! back to the model with the validation error, so the retry is not the same request); 400 and 422
//! step down the response-format ladder (without using up a retry) and fail once it is exhausted;
//! other 4xx statuses (401, 404: the server rejected the request itself) fail at once. The API key
//! is read from the environment variable named by `api_key_env`, sent only as a bearer token, and
//! never printed: [`ApiKey`]'s `Debug` shows `***`.
//!
//! ```no_run
//! use host_planner::refine::openai::{OpenAiConfig, OpenAiRefiner};
//! let mut config = OpenAiConfig::default(); // vLLM on 127.0.0.1:8000, Qwen2.5-VL-7B-Instruct
//! config.set("base_url", "http://gpu-box:8000/v1").unwrap(); // what `--refiner-opt k=v` does
//! let refiner = OpenAiRefiner::new(config).unwrap();
//! ```

use std::time::Duration;

use base64::Engine as _;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

pub use crate::backend::ApiKey;
use crate::backend::http::{self, Client, Failure};
use crate::backend::scene::{self, SceneInput};
use super::schema::{parse_reply, reply_schema, ReplyLimits};
use super::{Provenance, RefineError, RefineRequest, RefinedTask, Refiner, RefusedFormat, SceneObject, StructuredOutput};
use crate::backend::excerpt;

/// Which request shape the server speaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Dialect {
    /// OpenAI / vLLM / SGLang / Ollama-`/v1`: `response_format` `json_schema` with `strict`.
    #[serde(rename = "openai")]
    OpenAi,
    /// llama.cpp `llama-server`: `response_format` `json_object` with the schema inside.
    #[serde(rename = "llamacpp")]
    LlamaCpp,
    /// Ollama's native `/api/chat` with `format`.
    Ollama,
}

impl Dialect {
    /// Parse `openai`, `vllm`, `llamacpp`/`llama.cpp`/`llama-server` or `ollama`.
    pub fn parse(s: &str) -> Option<Self> {
        match s.to_ascii_lowercase().as_str() {
            "openai" | "vllm" | "sglang" => Some(Self::OpenAi),
            "llamacpp" | "llama.cpp" | "llama-cpp" | "llama-server" => Some(Self::LlamaCpp),
            "ollama" => Some(Self::Ollama),
            _ => None,
        }
    }

    /// The path appended to `base_url`.
    pub fn endpoint(self) -> &'static str {
        match self {
            Self::OpenAi | Self::LlamaCpp => "chat/completions",
            Self::Ollama => "api/chat",
        }
    }
}

/// Settings of the VLM refiner (a `[refiner.openai]` table or `--refiner-opt key=value` flags).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OpenAiConfig {
    /// Server base URL including the API prefix: `http://host:8000/v1` (vLLM, llama.cpp's
    /// `llama-server`) or `http://host:11434` (Ollama native).
    pub base_url: String,
    /// Model name as the server knows it.
    pub model: String,
    /// Request shape.
    pub dialect: Dialect,
    /// Name of the environment variable holding the API key (`None`: no `Authorization` header).
    pub api_key_env: Option<String>,
    /// TCP connect timeout, s.
    pub connect_timeout_s: f64,
    /// Whole-request timeout (send, generate, receive), s.
    pub request_timeout_s: f64,
    /// Extra attempts after the first.
    pub retries: u32,
    /// First backoff between attempts, s (doubles each time).
    pub backoff_s: f64,
    /// Longest backoff, s.
    pub max_backoff_s: f64,
    /// Generation limit, tokens.
    pub max_tokens: u32,
    /// Sampling temperature (0: greedy).
    pub temperature: f64,
    /// Sampling seed, if the server honours one.
    pub seed: Option<u64>,
    /// How far outside the image (fraction of its size) a reported pixel may lie.
    pub pixel_tolerance: f64,
    /// Largest image sent, pixels (`None`: the photo's own size, however large). Larger photos are
    /// shrunk (aspect kept) and the model's coordinates mapped back.
    pub max_pixels: Option<u64>,
    /// The first rung of the response-format ladder (`json_schema`, `json_object` or `none`).
    pub response_format: ResponseFormat,
}

/// Default `max_pixels`: 4096 Qwen2.5-VL visual tokens of 28×28 px (3,211,264 px, e.g. 2069×1552).
/// Fits vLLM's `--max-model-len 16384` with the prompt (~2k tokens) and `max_tokens` beside it,
/// and stays under Ollama's Qwen2.5-VL limit of 28·28·4·1280 = 4,014,080 px, above which it
/// shrinks the image itself.
pub const DEFAULT_MAX_PIXELS: u64 = 4096 * 28 * 28;

/// A rung of the response-format ladder.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ResponseFormat {
    /// The dialect's schema-constrained form (OpenAI `json_schema` with `strict`, llama.cpp
    /// `json_object` + `schema`, Ollama `format: <schema>`).
    JsonSchema,
    /// Plain JSON mode (OpenAI/llama.cpp `{"type": "json_object"}`, Ollama `format: "json"`).
    JsonObject,
    /// No response format; the schema is only in the prompt.
    None,
}

impl ResponseFormat {
    /// The name used in options and records.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::JsonSchema => "json_schema",
            Self::JsonObject => "json_object",
            Self::None => "none",
        }
    }

    /// Parse `json_schema`, `json_object` or `none`.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "json_schema" => Some(Self::JsonSchema),
            "json_object" => Some(Self::JsonObject),
            "none" => Some(Self::None),
            _ => None,
        }
    }

    /// The next rung down, if any.
    pub fn next(self) -> Option<Self> {
        match self {
            Self::JsonSchema => Some(Self::JsonObject),
            Self::JsonObject => Some(Self::None),
            Self::None => None,
        }
    }
}

impl Default for OpenAiConfig {
    fn default() -> Self {
        Self {
            base_url: "http://127.0.0.1:8000/v1".into(),
            model: "Qwen/Qwen2.5-VL-7B-Instruct".into(),
            dialect: Dialect::OpenAi,
            api_key_env: None,
            connect_timeout_s: 10.0,
            request_timeout_s: 180.0,
            retries: 2,
            backoff_s: 1.0,
            max_backoff_s: 16.0,
            max_tokens: 1500,
            temperature: 0.0,
            seed: Some(0),
            pixel_tolerance: 0.02,
            max_pixels: Some(DEFAULT_MAX_PIXELS),
            response_format: ResponseFormat::JsonSchema,
        }
    }
}

fn parse_f64(field: &str, value: &str) -> Result<f64, RefineError> {
    value.parse::<f64>().ok().filter(|v| v.is_finite()).ok_or_else(|| RefineError::Config {
        field: field.into(),
        reason: format!("must be a number, got \"{value}\""),
    })
}

fn parse_u64(field: &str, value: &str) -> Result<u64, RefineError> {
    value.parse::<u64>().map_err(|_| RefineError::Config { field: field.into(), reason: format!("must be a whole number ≥ 0, got \"{value}\"") })
}

impl OpenAiConfig {
    /// Set one field from its text form (for `--refiner-opt key=value`). Keys are the field
    /// names; `api_key_env=` (empty) and `seed=none` clear the optional ones.
    pub fn set(&mut self, key: &str, value: &str) -> Result<(), RefineError> {
        match key {
            "base_url" | "url" => self.base_url = value.to_string(),
            "model" => self.model = value.to_string(),
            "dialect" => {
                self.dialect = Dialect::parse(value).ok_or_else(|| RefineError::Config {
                    field: "dialect".into(),
                    reason: format!("must be openai, llamacpp or ollama, got \"{value}\""),
                })?
            }
            "api_key_env" => self.api_key_env = (!value.is_empty()).then(|| value.to_string()),
            "connect_timeout_s" => self.connect_timeout_s = parse_f64(key, value)?,
            "request_timeout_s" | "timeout_s" => self.request_timeout_s = parse_f64(key, value)?,
            "retries" => self.retries = u32::try_from(parse_u64(key, value)?).unwrap_or(u32::MAX),
            "backoff_s" => self.backoff_s = parse_f64(key, value)?,
            "max_backoff_s" => self.max_backoff_s = parse_f64(key, value)?,
            "max_tokens" => self.max_tokens = u32::try_from(parse_u64(key, value)?).unwrap_or(u32::MAX),
            "temperature" => self.temperature = parse_f64(key, value)?,
            "seed" => self.seed = if value == "none" { None } else { Some(parse_u64(key, value)?) },
            "pixel_tolerance" => self.pixel_tolerance = parse_f64(key, value)?,
            "max_pixels" => self.max_pixels = if value == "none" { None } else { Some(parse_u64(key, value)?) },
            "response_format" => {
                self.response_format = ResponseFormat::parse(value).ok_or_else(|| RefineError::Config {
                    field: "response_format".into(),
                    reason: format!("must be json_schema, json_object or none, got \"{value}\""),
                })?
            }
            other => {
                return Err(RefineError::Config {
                    field: other.into(),
                    reason: "is not a setting of the openai refiner (base_url, model, dialect, api_key_env, connect_timeout_s, request_timeout_s, retries, backoff_s, max_backoff_s, max_tokens, temperature, seed, pixel_tolerance, max_pixels, response_format)".into(),
                })
            }
        }
        Ok(())
    }

    /// Apply `key=value` options in order (`--refiner-opt base_url=http://gpu:8000/v1 …`).
    pub fn with_options<S: AsRef<str>>(mut self, options: &[S]) -> Result<Self, RefineError> {
        for o in options {
            let o = o.as_ref();
            let (k, v) = super::split_option(o)
                .ok_or_else(|| RefineError::Config { field: o.into(), reason: "must be key=value".into() })?;
            self.set(k, v)?;
        }
        Ok(self)
    }

    /// Check every field; the first problem is reported.
    pub fn validate(&self) -> Result<(), RefineError> {
        let bad = |field: &str, reason: String| Err(RefineError::Config { field: field.into(), reason });
        if let Err(reason) = http::check_base_url(&self.base_url) {
            return bad("base_url", reason);
        }
        if self.dialect == Dialect::Ollama && self.base_url.trim_end_matches('/').ends_with("/v1") {
            return bad(
                "base_url",
                format!("is {} but dialect ollama uses the native API at the server root (http://host:11434); use dialect openai for Ollama's /v1", self.base_url),
            );
        }
        if self.model.trim().is_empty() {
            return bad("model", "must not be empty".into());
        }
        for (field, v) in [("connect_timeout_s", self.connect_timeout_s), ("request_timeout_s", self.request_timeout_s)] {
            if !(v.is_finite() && v > 0.0 && v <= 86_400.0) {
                return bad(field, format!("must be in (0, 86400] s, got {v}"));
            }
        }
        for (field, v) in [("backoff_s", self.backoff_s), ("max_backoff_s", self.max_backoff_s)] {
            if !(v.is_finite() && (0.0..=3600.0).contains(&v)) {
                return bad(field, format!("must be in [0, 3600] s, got {v}"));
            }
        }
        if self.retries > 20 {
            return bad("retries", format!("must be ≤ 20, got {}", self.retries));
        }
        if self.max_tokens == 0 {
            return bad("max_tokens", "must be > 0".into());
        }
        if !(self.temperature.is_finite() && (0.0..=2.0).contains(&self.temperature)) {
            return bad("temperature", format!("must be in [0, 2], got {}", self.temperature));
        }
        if !(self.pixel_tolerance.is_finite() && (0.0..=0.5).contains(&self.pixel_tolerance)) {
            return bad("pixel_tolerance", format!("must be in [0, 0.5], got {}", self.pixel_tolerance));
        }
        if let Some(m) = self.max_pixels
            && m < scene::MIN_MAX_PIXELS
        {
            return bad("max_pixels", format!("must be at least {} (a 64x64 image) or none, got {m}", scene::MIN_MAX_PIXELS));
        }
        Ok(())
    }
}

impl ApiKey {
    /// Read the key from `var`; an unset or empty variable is an error naming it.
    pub fn from_env(var: &str) -> Result<Self, RefineError> {
        match std::env::var(var) {
            Ok(v) if !v.trim().is_empty() => Ok(Self::new(v.trim())),
            _ => Err(RefineError::MissingApiKey { var: var.into() }),
        }
    }
}

/// The refiner. Construct once, call [`Refiner::refine`] per request.
#[derive(Debug, Clone)]
pub struct OpenAiRefiner {
    config: OpenAiConfig,
    key: Option<ApiKey>,
    client: Client,
}

/// The system prompt: the paper's three steps and the viewpoint.
pub const SYSTEM_PROMPT: &str = "\
You are the task refiner of DreamToNav, a robot navigation system that plans by generating a video \
of the robot carrying out a command and then following the robot's path in that video.

You see one photograph of the scene taken from an elevated third-person viewpoint: a fixed camera \
above the floor, looking down at it at an angle, with the robot itself visible in the image. You turn \
the user's command into a precise, grounded description of the robot's motion that a video \
generation model can render and the robot can follow.

Work in three steps.
1. Scene grounding: find the robot and every object that matters for the command. For each give a \
short label, its colour and shape if visible, its centre in image pixels [x, y] and its bounding box \
[x_min, y_min, x_max, y_max] (origin at the top-left corner, x to the right, y down, in the pixel size \
of the image stated in the request).
2. Reference resolution: decide which object the command means as the destination (\"the blue box\", \
\"it\", \"the one on the left\") and which objects must be avoided: those the user names, and any \
obstacle on or near the direct line between the robot and the destination.
3. Motion decomposition: describe the motion from the robot's own point of view: direction (forward, \
curving left or right and by about how many degrees), speed in m/s (never above the robot's maximum \
speed), the clearance to keep from obstacles in metres, and where to stop (the distance in front of \
the destination in metres).

Write `prompt` as one or two plain sentences in this style: \"The robot drives forward at 0.4 m/s, \
curving left by 30° to avoid the green cylinder, then stops 0.3 m in front of the blue box.\" \
Describe only the robot's motion in the scene as it is: the camera stays still, nothing else moves, \
no objects appear or disappear.

Answer with a single JSON object that follows the given schema exactly: no prose, no Markdown. Use \
null for what you do not know. `target` is null only when the command names no destination; `turn` \
is \"straight\" when no bend is needed. List the robot in `grounding` with role \"robot\".";

#[derive(Debug, Clone)]
struct Message {
    role: &'static str,
    text: String,
    with_image: bool,
}

/// Turns a reply's text into the answer, or says what is wrong with it: `Err((what to tell the
/// model, e.g. "at target: must be an object", the error for the record))`.
pub type ReplyParser<'a, T> = dyn Fn(&str) -> Result<T, (String, String)> + 'a;

enum Attempt<T> {
    Done(Box<T>),
    /// Retry after backoff; the failure is remembered for the final error.
    Retry(LastFailure),
    /// HTTP 400/422: the server refused the request; step down the response-format ladder.
    Refused { status: u16, body: String },
    Fatal(RefineError),
}

/// Whether a 400 says the prompt (image included) does not fit the model's context: vLLM's
/// "This model's maximum context length is N tokens" and "… is longer than the maximum model
/// length of N", llama.cpp's "exceeds the available context size".
fn is_context_overflow(body: &str) -> bool {
    let b = body.to_ascii_lowercase();
    ["maximum context length", "maximum model length", "max_model_len", "context size", "context length"].iter().any(|w| b.contains(w))
}

/// Map every pixel coordinate of a task from the sent image back to the photo.
fn map_to_photo(task: &mut RefinedTask, input: &SceneInput) {
    if input.same_size() {
        return;
    }
    let map = |o: &mut SceneObject| {
        o.image_px = o.image_px.map(|p| input.photo_from_sent(p));
        o.bbox_px = o.bbox_px.map(|b| input.photo_box_from_sent(b));
    };
    if let Some(t) = task.target.as_mut() {
        map(t);
    }
    task.avoid.iter_mut().for_each(map);
    task.grounding.iter_mut().for_each(|g| map(&mut g.object));
}

#[derive(Debug, Clone)]
enum LastFailure {
    Timeout,
    Unreachable(String),
    Http { status: u16, body: String },
    Invalid { reason: String, excerpt: String },
    /// The last request was refused (400/422) and the ladder moved down; nothing else failed.
    Refused,
}

impl OpenAiRefiner {
    /// Validate the config and read the API key (if one is configured).
    pub fn new(config: OpenAiConfig) -> Result<Self, RefineError> {
        Self::with_key_lookup(config, |var| std::env::var(var).ok())
    }

    /// As [`OpenAiRefiner::new`], reading the key variable through `lookup` instead of the
    /// process environment (for tests and for callers with their own secret store).
    pub fn with_key_lookup(config: OpenAiConfig, lookup: impl Fn(&str) -> Option<String>) -> Result<Self, RefineError> {
        config.validate()?;
        let key = match config.api_key_env.as_deref() {
            None => None,
            Some(var) => match lookup(var) {
                Some(v) if !v.trim().is_empty() => Some(ApiKey::new(v.trim())),
                _ => return Err(RefineError::MissingApiKey { var: var.into() }),
            },
        };
        let client = Client::new(
            Duration::from_secs_f64(config.connect_timeout_s),
            Duration::from_secs_f64(config.request_timeout_s),
            64 << 20,
        );
        Ok(Self { config, key, client })
    }

    /// The settings in use.
    pub fn config(&self) -> &OpenAiConfig {
        &self.config
    }

    fn url(&self) -> String {
        http::join_url(&self.config.base_url, self.config.dialect.endpoint())
    }

    /// The user-turn text: command, image size, robot and camera facts, the schema.
    fn user_text(req: &RefineRequest<'_>, width: u32, height: u32) -> String {
        let r = req.robot;
        let m = &req.camera.mount;
        format!(
            "Command: {command}\n\
             Image: {width}x{height} pixels (answer pixel coordinates in this size).\n\
             Robot: a {kind} robot (\"{name}\"), body {len:.2} m long and {wid:.2} m wide, maximum speed {vmax:.2} m/s.\n\
             Camera: fixed, {h:.2} m above the floor, tilted {pitch:.1}° below horizontal.\n\
             Reply with JSON following this schema:\n{schema}",
            command = req.command.trim(),
            kind = r.kind.as_str().replace('_', " "),
            name = r.name.as_str(),
            len = r.body.length_m,
            wid = r.body.width_m,
            vmax = r.limits.max_linear_m_s,
            h = m.height_m,
            pitch = m.pitch_deg,
            schema = reply_schema(),
        )
    }

    /// The JSON request body for `messages` in this refiner's dialect, asking for `format` with
    /// `schema` (named `schema_name`).
    fn body(&self, messages: &[Message], mime: &str, image_b64: &str, format: ResponseFormat, schema: &Value, schema_name: &str) -> Value {
        let c = &self.config;
        match c.dialect {
            Dialect::OpenAi | Dialect::LlamaCpp => {
                let msgs: Vec<Value> = messages
                    .iter()
                    .map(|m| {
                        if m.with_image {
                            json!({"role": m.role, "content": [
                                {"type": "image_url", "image_url": {"url": format!("data:{mime};base64,{image_b64}")}},
                                {"type": "text", "text": m.text},
                            ]})
                        } else {
                            json!({"role": m.role, "content": m.text})
                        }
                    })
                    .collect();
                let response_format = match (format, c.dialect) {
                    (ResponseFormat::JsonSchema, Dialect::OpenAi) => {
                        Some(json!({"type": "json_schema", "json_schema": {"name": schema_name, "schema": schema, "strict": true}}))
                    }
                    (ResponseFormat::JsonSchema, _) => Some(json!({"type": "json_object", "schema": schema})),
                    (ResponseFormat::JsonObject, _) => Some(json!({"type": "json_object"})),
                    (ResponseFormat::None, _) => None,
                };
                let mut body = json!({
                    "model": c.model,
                    "messages": msgs,
                    "temperature": c.temperature,
                    "max_tokens": c.max_tokens,
                    "stream": false,
                });
                if let Some(rf) = response_format {
                    body["response_format"] = rf;
                }
                if let Some(seed) = c.seed {
                    body["seed"] = json!(seed);
                }
                body
            }
            Dialect::Ollama => {
                let msgs: Vec<Value> = messages
                    .iter()
                    .map(|m| {
                        if m.with_image {
                            json!({"role": m.role, "content": m.text, "images": [image_b64]})
                        } else {
                            json!({"role": m.role, "content": m.text})
                        }
                    })
                    .collect();
                let mut options = json!({"temperature": c.temperature, "num_predict": c.max_tokens});
                if let Some(seed) = c.seed {
                    options["seed"] = json!(seed);
                }
                let mut body = json!({"model": c.model, "messages": msgs, "stream": false, "options": options});
                match format {
                    ResponseFormat::JsonSchema => body["format"] = schema.clone(),
                    ResponseFormat::JsonObject => body["format"] = json!("json"),
                    ResponseFormat::None => {}
                }
                body
            }
        }
    }

    /// The assistant's text from a 200 reply, or why there is none.
    fn content(&self, body: &[u8]) -> Result<String, String> {
        let v: Value = serde_json::from_slice(body).map_err(|e| format!("the response body is not JSON ({e})"))?;
        let (content, finish) = match self.config.dialect {
            Dialect::OpenAi | Dialect::LlamaCpp => {
                let choice = v.get("choices").and_then(|c| c.get(0)).ok_or("the response has no choices[0]")?;
                let msg = choice.get("message").ok_or("choices[0] has no message")?;
                if let Some(refusal) = msg.get("refusal").and_then(Value::as_str) {
                    return Err(format!("the model refused: {refusal}"));
                }
                (msg.get("content").and_then(Value::as_str), choice.get("finish_reason").and_then(Value::as_str))
            }
            Dialect::Ollama => (
                v.get("message").and_then(|m| m.get("content")).and_then(Value::as_str),
                v.get("done_reason").and_then(Value::as_str),
            ),
        };
        let content = content.ok_or("the reply has no text content")?;
        if finish == Some("length") {
            return Err(format!("the reply was cut off at max_tokens = {} (raise max_tokens)", self.config.max_tokens));
        }
        Ok(content.to_string())
    }

    /// One request; `parse` turns the reply's text into the answer or says what is wrong with it
    /// (`Err((what to tell the model, the error for the record))`).
    fn attempt<T>(&self, body: &Value, messages: &mut Vec<Message>, cancel: &crate::cancel::CancelToken, parse: &ReplyParser<'_, T>) -> Attempt<T> {
        let url = self.url();
        let bytes = match serde_json::to_vec(body) {
            Ok(b) => b,
            Err(e) => return Attempt::Fatal(RefineError::Backend { backend: "openai".into(), message: format!("cannot encode the request: {e}") }),
        };
        let resp = match self.client.post_json(&url, &http::bearer(self.key.as_ref()), bytes, cancel) {
            Ok(r) => r,
            Err(Failure::Cancelled) => return Attempt::Fatal(RefineError::Cancelled),
            Err(Failure::Timeout) => return Attempt::Retry(LastFailure::Timeout),
            Err(Failure::TlsNotBuilt) => {
                return Attempt::Fatal(RefineError::Config {
                    field: "base_url".into(),
                    reason: format!("is https ({url}) but this build has no TLS: rebuild with `--features https`, or reach the server over http (e.g. an ssh tunnel)"),
                })
            }
            Err(Failure::Transport(detail)) => return Attempt::Retry(LastFailure::Unreachable(detail)),
        };
        let text = String::from_utf8_lossy(&resp.body).into_owned();
        match resp.status {
            200..=299 => {}
            408 | 429 | 500..=599 => return Attempt::Retry(LastFailure::Http { status: resp.status, body: text }),
            400 | 422 => return Attempt::Refused { status: resp.status, body: text },
            status => {
                return Attempt::Fatal(RefineError::Http { url, status, body_excerpt: excerpt(&text, 400), attempts: 0 });
            }
        }
        let content = match self.content(&resp.body) {
            Ok(c) => c,
            Err(reason) => return Attempt::Retry(LastFailure::Invalid { reason, excerpt: excerpt(&text, 300) }),
        };
        match parse(&content) {
            Ok(answer) => Attempt::Done(Box::new(answer)),
            Err((tell, reason)) => {
                // Show the model its reply and what was wrong with it, so the retry can differ.
                messages.push(Message { role: "assistant", text: content.clone(), with_image: false });
                messages.push(Message { role: "user", text: format!("That reply is invalid {tell}. Reply again with only the corrected JSON object."), with_image: false });
                Attempt::Retry(LastFailure::Invalid { reason, excerpt: excerpt(&content, 300) })
            }
        }
    }

    /// Asks the server for one JSON answer: the system and user turns (the user's with the
    /// image), the response-format ladder from the configured rung on a 400/422, retries with
    /// backoff on timeouts, 5xx and invalid replies (the model shown its reply and the error),
    /// `parse` validating each reply. What structured output took is returned beside the answer.
    /// Over 120 lines: the retry loop's branches share the ladder's state; split when it grows.
    #[allow(clippy::too_many_arguments)]
    pub fn ask_json<T>(
        &self,
        system: &str,
        user: &str,
        image: (&str, &[u8]),
        schema_name: &str,
        schema: &Value,
        parse: &ReplyParser<'_, T>,
        cancel: &crate::cancel::CancelToken,
        image_size: (u32, u32),
    ) -> Result<(T, StructuredOutput), RefineError> {
        let (mime, image_bytes) = image;
        let image_b64 = base64::engine::general_purpose::STANDARD.encode(image_bytes);
        let mut messages = vec![
            Message { role: "system", text: system.to_string(), with_image: false },
            Message { role: "user", text: user.to_string(), with_image: true },
        ];
        let mut format = self.config.response_format;
        let mut record = StructuredOutput { used: format.as_str().into(), refused: vec![], invalid_replies: 0 };
        let attempts = self.config.retries.saturating_add(1);
        let mut last = LastFailure::Timeout;
        let mut attempt = 1;
        let mut requests = 0u32;
        while attempt <= attempts {
            if attempt > 1 && requests > 0 && !matches!(last, LastFailure::Refused) {
                let wait = http::backoff(
                    Duration::from_secs_f64(self.config.backoff_s),
                    Duration::from_secs_f64(self.config.max_backoff_s),
                    attempt - 1,
                );
                if cancel.sleep(wait) {
                    return Err(RefineError::Cancelled);
                }
            }
            requests += 1;
            let body = self.body(&messages, mime, &image_b64, format, schema, schema_name);
            match self.attempt(&body, &mut messages, cancel, parse) {
                Attempt::Done(answer) => {
                    record.used = format.as_str().into();
                    return Ok((*answer, record));
                }
                Attempt::Refused { status, body } => {
                    let url = self.url();
                    if status == 400 && is_context_overflow(&body) {
                        return Err(RefineError::Http {
                            url,
                            status,
                            body_excerpt: format!(
                                "{} (the {}x{} image and prompt exceed the model's context: lower the refiner's max_pixels, now {}, or raise the server's context length, e.g. vLLM --max-model-len)",
                                excerpt(&body, 300),
                                image_size.0,
                                image_size.1,
                                self.config.max_pixels.map_or("none".to_string(), |m| m.to_string()),
                            ),
                            attempts: attempt,
                        });
                    }
                    let Some(lower) = format.next() else {
                        let tried: Vec<String> = record.refused.iter().map(|r| format!("{} (HTTP {})", r.format, r.status)).collect();
                        return Err(RefineError::Http {
                            url,
                            status,
                            body_excerpt: format!(
                                "{} (refused with every response format: {}none)",
                                excerpt(&body, 400),
                                tried.iter().map(|t| format!("{t}, ")).collect::<String>(),
                            ),
                            attempts: attempt,
                        });
                    };
                    record.refused.push(RefusedFormat { format: format.as_str().into(), status, message: excerpt(&body, 200) });
                    format = lower;
                    last = LastFailure::Refused;
                    // A refusal does not use up an attempt: the next rung is a new request shape.
                    continue;
                }
                Attempt::Fatal(RefineError::Http { url, status, body_excerpt, .. }) => {
                    return Err(RefineError::Http { url, status, body_excerpt, attempts: attempt })
                }
                Attempt::Fatal(e) => return Err(e),
                Attempt::Retry(f) => {
                    if matches!(f, LastFailure::Invalid { .. }) {
                        record.invalid_replies += 1;
                    }
                    last = f;
                }
            }
            attempt += 1;
        }
        let url = self.url();
        Err(match last {
            LastFailure::Timeout | LastFailure::Refused => RefineError::Timeout { url, timeout_s: self.config.request_timeout_s, attempts },
            LastFailure::Unreachable(detail) => RefineError::Unreachable { url, detail },
            LastFailure::Http { status, body } => RefineError::Http { url, status, body_excerpt: excerpt(&body, 400), attempts },
            LastFailure::Invalid { reason, excerpt } => RefineError::InvalidReply { attempts, reason, excerpt },
        })
    }
}

impl Refiner for OpenAiRefiner {
    fn name(&self) -> &str {
        "openai"
    }

    fn refine(&self, req: &RefineRequest<'_>) -> Result<RefinedTask, RefineError> {
        let scene = scene::normalise(req.scene_bytes, self.config.max_pixels)
            .map_err(|e| RefineError::Scene { path: req.scene_path.to_path_buf(), reason: e.to_string() })?;
        let header = scene.header;
        if req.command.trim().is_empty() {
            return Err(RefineError::Config { field: "command".into(), reason: "must not be empty".into() });
        }
        // The model sees (and answers in) the sent image's pixels.
        let limits = ReplyLimits {
            image_width: header.width,
            image_height: header.height,
            pixel_tolerance: self.config.pixel_tolerance,
            max_speed_m_s: req.robot.limits.max_linear_m_s,
        };
        let command = req.command;
        let provenance = Provenance { backend: self.name().to_string(), model: self.config.model.clone(), ..Provenance::default() };
        let parse = |content: &str| -> Result<RefinedTask, (String, String)> {
            parse_reply(content, &limits).map(|reply| reply.into_task(command, provenance.clone())).map_err(|v| (format!("at {}: {}", v.path, v.message), v.to_string()))
        };
        let user = Self::user_text(req, header.width, header.height);
        let (mut task, record) =
            self.ask_json(SYSTEM_PROMPT, &user, (header.mime, &scene.bytes), "refined_task", &reply_schema(), &parse, req.cancel, (header.width, header.height))?;
        map_to_photo(&mut task, &scene.input);
        task.provenance.scene_input = Some(scene.input.clone());
        task.provenance.structured_output = Some(record);
        super::ground::fill_ground(&mut task, req.camera, scene.input.photo_width, scene.input.photo_height);
        Ok(task)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn set_parses_and_refuses() {
        let mut c = OpenAiConfig::default();
        c.set("dialect", "llama-server").unwrap();
        assert_eq!(c.dialect, Dialect::LlamaCpp);
        c.set("retries", "5").unwrap();
        c.set("seed", "none").unwrap();
        assert_eq!((c.retries, c.seed), (5, None));
        assert!(matches!(c.set("retries", "-1"), Err(RefineError::Config { .. })));
        assert!(matches!(c.set("colour", "x"), Err(RefineError::Config { .. })));
        c.set("dialect", "ollama").unwrap();
        assert!(matches!(c.validate(), Err(RefineError::Config { field, .. }) if field == "base_url"), "default /v1 URL with ollama");
        c.set("base_url", "http://127.0.0.1:11434").unwrap();
        c.validate().unwrap();
        c.set("base_url", "localhost:8000").unwrap();
        assert!(matches!(c.validate(), Err(RefineError::Config { field, .. }) if field == "base_url"));
    }

    #[test]
    fn config_reads_from_toml_style_json_with_defaults() {
        let c: OpenAiConfig = serde_json::from_str(r#"{"model": "qwen2.5vl:7b", "dialect": "ollama"}"#).unwrap();
        assert_eq!((c.dialect, c.retries), (Dialect::Ollama, 2));
        assert!(serde_json::from_str::<OpenAiConfig>(r#"{"modle": "x"}"#).is_err());
    }

    #[test]
    fn api_key_is_never_in_debug_output() {
        let k = ApiKey::new("sk-secret-123");
        assert_eq!(format!("{k:?}"), "ApiKey(***)");
        assert!(matches!(ApiKey::from_env("DTN_SURELY_UNSET_VAR_8731"), Err(RefineError::MissingApiKey { .. })));
    }
}
