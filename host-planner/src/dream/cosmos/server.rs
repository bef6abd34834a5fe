//! The Cosmos HTTP backend: NVIDIA's Cosmos NIM API (`/v1/infer`).
//!
//! Which servers speak it: the NVIDIA NIM for Cosmos WFM containers. Their documentation lists
//! Cosmos-Predict1 (e.g. `nvidia/cosmos-predict1-7b-video2world`, 121 frames at 24 fps by
//! default), Cosmos-Transfer2.5 and Cosmos3 — not Cosmos-Predict 2.5, whose repository ships a
//! Gradio app (`gradio_app/`), not this API. So this backend reaches a Predict 2.5 model only
//! through a server of your own that speaks the NIM shape below; with a NIM it runs Predict1.
//! The generated video's own frame count and rate are what the [`Dream`] records (read from the
//! file), whatever was asked.
//!
//! `GET {base_url}/v1/health/ready` must answer 200 (NIM: `{"status": "ready"}`), then one
//! `POST {base_url}/v1/infer` with
//! `{"prompt", "image": "data:image/png;base64,…", "seed", "guidance_scale", "steps",
//!   "prompt_upsampling": false, "negative_prompt"?,
//!   "video_params"?: {"height", "width", "frames_count"?, "frames_per_sec"?}}`
//! is answered `{"b64_video": "<base64 MP4>", …}`. The NIM rewrites the prompt with its own
//! upsampler unless `prompt_upsampling` is false (its default is true), which would replace the
//! refiner's carefully grounded prompt; it is sent false unless `prompt_upsampling=true`. Seeds
//! must lie in [0, 4294967295] (the NIM's documented range); a larger one is a configuration error
//! before any request. The image is the scene normalised to 8-bit RGB. The video is decoded, checked to be an MP4
//! (an `ftyp` box first), written to `out_dir/dream.mp4` and probed; a base64 string cut short
//! in transit fails either the decoding or the probe, with an error saying which.
//!
//! Generation is expensive, so a failed `infer` is not retried automatically (the dream cache
//! makes a manual re-run cheap for everything that did succeed). The server is assumed to map the
//! input image to the output resolution the way Cosmos's own code does (cover, then centre-crop);
//! that is the transform recorded.

use std::path::PathBuf;
use std::time::Duration;

use base64::Engine as _;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use super::CosmosSettings;
use crate::dream::{probe_video, read_scene_rgb, Dream, DreamError, DreamRequest, Dreamer};

/// The largest seed the Cosmos NIM accepts (its sampling parameters: `[0, 4294967295]`).
pub const MAX_NIM_SEED: u64 = u32::MAX as u64;
use crate::backend::excerpt;
use crate::backend::http::{self, Client, Failure};
use crate::backend::ApiKey;

/// How the image goes into the request's `image` field.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ImageEncoding {
    /// `data:image/png;base64,…` (NIM's form).
    DataUrl,
    /// Bare base64.
    Base64,
}

/// Settings of the HTTP backend (a `[dreamer.cosmos_http]` table or `--dreamer-opt key=value`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CosmosHttpConfig {
    /// Server root, e.g. `http://gpu-box:8000` (paths `/v1/...` are appended).
    pub base_url: String,
    /// Environment variable holding a bearer token, if the server wants one.
    pub api_key_env: Option<String>,
    /// TCP connect timeout, s.
    pub connect_timeout_s: f64,
    /// Whole `infer` request timeout, s (generation takes minutes).
    pub request_timeout_s: f64,
    /// Whether to check `/v1/health/ready` first.
    pub check_health: bool,
    /// Send `video_params` (some deployments reject fields they do not know).
    pub send_video_params: bool,
    /// Frames requested in `video_params` (`None`: the server's own default, e.g. 121 for a
    /// Predict1 NIM); the dream records the video's actual count either way.
    pub frames: Option<u32>,
    /// Frame rate requested in `video_params` (`None`: the server's own, e.g. 24 fps).
    pub fps: Option<u32>,
    /// Let the server rewrite the prompt with its upsampler (NIM default true; sent false here
    /// unless set, so the refined prompt is what conditions the video).
    pub prompt_upsampling: bool,
    /// Image field encoding.
    pub image_encoding: ImageEncoding,
    /// Largest accepted response, bytes.
    pub max_response_bytes: u64,
    /// Model and generation settings (`model` is the served model's name, for the record).
    pub generation: CosmosSettings,
}

impl Default for CosmosHttpConfig {
    fn default() -> Self {
        Self {
            base_url: "http://127.0.0.1:8000".into(),
            api_key_env: None,
            connect_timeout_s: 10.0,
            request_timeout_s: 3600.0,
            check_health: true,
            send_video_params: false,
            frames: None,
            fps: None,
            prompt_upsampling: false,
            image_encoding: ImageEncoding::DataUrl,
            max_response_bytes: 1 << 30,
            generation: CosmosSettings { model: "nvidia/cosmos-predict1-7b-video2world".into(), ..CosmosSettings::default() },
        }
    }
}

impl CosmosHttpConfig {
    /// Set one field from text (for `--dreamer-opt key=value`), generation keys included.
    pub fn set(&mut self, key: &str, value: &str) -> Result<(), DreamError> {
        let cfg_err = |reason: String| DreamError::Config { field: key.into(), reason };
        let num = |v: &str| v.parse::<f64>().ok().filter(|x| x.is_finite()).ok_or_else(|| cfg_err(format!("must be a number, got \"{v}\"")));
        let boolean = |v: &str| match v {
            "true" | "yes" | "1" => Ok(true),
            "false" | "no" | "0" => Ok(false),
            _ => Err(cfg_err(format!("must be true or false, got \"{v}\""))),
        };
        let whole = |v: &str| v.parse::<u32>().map_err(|_| cfg_err(format!("must be a whole number, got \"{v}\"")));
        let whole_or_server = |v: &str| if v == "server" || v == "none" { Ok(None) } else { whole(v).map(Some) };
        match key {
            "base_url" | "url" => self.base_url = value.to_string(),
            "api_key_env" => self.api_key_env = (!value.is_empty()).then(|| value.to_string()),
            "connect_timeout_s" => self.connect_timeout_s = num(value)?,
            "request_timeout_s" | "timeout_s" => self.request_timeout_s = num(value)?,
            "check_health" => self.check_health = boolean(value)?,
            "send_video_params" => self.send_video_params = boolean(value)?,
            "frames" => self.frames = whole_or_server(value)?,
            "fps" => self.fps = whole_or_server(value)?,
            "prompt_upsampling" => self.prompt_upsampling = boolean(value)?,
            "image_encoding" => {
                self.image_encoding = match value {
                    "data_url" => ImageEncoding::DataUrl,
                    "base64" => ImageEncoding::Base64,
                    _ => return Err(cfg_err(format!("must be data_url or base64, got \"{value}\""))),
                }
            }
            other => {
                if !self.generation.set(other, value)? {
                    return Err(cfg_err("is not a setting of the cosmos-http dreamer (base_url, api_key_env, connect_timeout_s, request_timeout_s, check_health, send_video_params, frames, fps, prompt_upsampling, image_encoding, model, guidance, num_steps, resolution, negative_prompt, max_pixels)".into()));
                }
            }
        }
        Ok(())
    }

    /// Apply `key=value` options in order (`--dreamer-opt …`).
    pub fn with_options<S: AsRef<str>>(mut self, options: &[S]) -> Result<Self, DreamError> {
        crate::dream::apply_options(options, |k, v| self.set(k, v))?;
        Ok(self)
    }

    /// Check every field.
    pub fn validate(&self) -> Result<(), DreamError> {
        self.generation.validate()?;
        let bad = |field: &str, reason: String| Err(DreamError::Config { field: field.into(), reason });
        if let Err(reason) = http::check_base_url(&self.base_url) {
            return bad("base_url", reason);
        }
        for (field, v) in [("connect_timeout_s", self.connect_timeout_s), ("request_timeout_s", self.request_timeout_s)] {
            if !(v.is_finite() && v > 0.0 && v <= super::MAX_TIMEOUT_S) {
                return bad(field, format!("must be in (0, {}] s, got {v}", super::MAX_TIMEOUT_S));
            }
        }
        if self.frames == Some(0) || self.fps == Some(0) {
            return bad("frames", format!("frames and fps must be > 0 (or server), got {:?} and {:?}", self.frames, self.fps));
        }
        Ok(())
    }
}

/// The Cosmos HTTP backend.
#[derive(Debug, Clone)]
pub struct CosmosHttpDreamer {
    config: CosmosHttpConfig,
    key: Option<ApiKey>,
    infer: Client,
    health: Client,
}

impl CosmosHttpDreamer {
    /// Validate the config and read the API key (if one is configured).
    pub fn new(config: CosmosHttpConfig) -> Result<Self, DreamError> {
        Self::with_key_lookup(config, |v| std::env::var(v).ok())
    }

    /// As [`CosmosHttpDreamer::new`], reading the key variable through `lookup`.
    pub fn with_key_lookup(config: CosmosHttpConfig, lookup: impl Fn(&str) -> Option<String>) -> Result<Self, DreamError> {
        config.validate()?;
        let key = match config.api_key_env.as_deref() {
            None => None,
            Some(var) => match lookup(var) {
                Some(v) if !v.trim().is_empty() => Some(ApiKey::new(v.trim())),
                _ => {
                    return Err(DreamError::Config {
                        field: "api_key_env".into(),
                        reason: format!("names {var}, which is not set (or empty)"),
                    })
                }
            },
        };
        let connect = Duration::from_secs_f64(config.connect_timeout_s);
        let infer = Client::new(connect, Duration::from_secs_f64(config.request_timeout_s), config.max_response_bytes);
        let health = Client::new(connect, connect.saturating_mul(2), 1 << 20);
        Ok(Self { config, key, infer, health })
    }

    /// The settings in use.
    pub fn config(&self) -> &CosmosHttpConfig {
        &self.config
    }

    fn transport_error(&self, url: &str, f: Failure, what: &str) -> DreamError {
        match f {
            Failure::Cancelled => DreamError::Cancelled,
            Failure::Timeout => DreamError::Timeout { what: format!("{what} at {url}"), timeout_s: self.config.request_timeout_s },
            Failure::TlsNotBuilt => DreamError::Config {
                field: "base_url".into(),
                reason: format!("is https ({url}) but this build has no TLS: rebuild with `--features https`, or reach the server over http"),
            },
            Failure::Transport(detail) => DreamError::ServerUnavailable { url: url.to_string(), detail },
        }
    }

    fn check_ready(&self, req: &DreamRequest<'_>) -> Result<(), DreamError> {
        let url = http::join_url(&self.config.base_url, "v1/health/ready");
        let resp = self.health.get(&url, &http::bearer(self.key.as_ref()), req.cancel).map_err(|f| match f {
            Failure::Timeout => DreamError::ServerUnavailable { url: url.clone(), detail: "the health check timed out".into() },
            other => self.transport_error(&url, other, "the health check"),
        })?;
        if resp.status != 200 {
            return Err(DreamError::ServerUnavailable {
                url,
                detail: format!("not ready (HTTP {}: {})", resp.status, excerpt(&String::from_utf8_lossy(&resp.body), 200)),
            });
        }
        Ok(())
    }
}

impl Dreamer for CosmosHttpDreamer {
    fn name(&self) -> &str {
        "cosmos-http"
    }

    fn cache_fingerprint(&self) -> Option<String> {
        let c = &self.config;
        Some(
            json!({
                "backend": "cosmos-http", "generation": c.generation.fingerprint(),
                "video_params": c.send_video_params.then(|| json!([c.frames, c.fps])),
                "prompt_upsampling": c.prompt_upsampling,
            })
            .to_string(),
        )
    }

    fn dream(&self, req: &DreamRequest<'_>) -> Result<Dream, DreamError> {
        let c = &self.config;
        let g = &c.generation;
        if req.seed > MAX_NIM_SEED {
            return Err(DreamError::Config {
                field: "seed".into(),
                reason: format!("must be in 0..={MAX_NIM_SEED} for the Cosmos NIM API, got {}", req.seed),
            });
        }
        let (scene, transform) = read_scene_rgb(req.scene_path, g.max_pixels, g.width, g.height)?;
        let (bytes, header) = (&scene.bytes, scene.header);
        if c.check_health {
            self.check_ready(req)?;
        }
        let b64 = base64::engine::general_purpose::STANDARD.encode(bytes);
        let image = match c.image_encoding {
            ImageEncoding::DataUrl => format!("data:{};base64,{b64}", header.mime),
            ImageEncoding::Base64 => b64,
        };
        let mut body = json!({
            "prompt": req.task.prompt,
            "image": image,
            "seed": req.seed,
            "guidance_scale": f64::from(g.guidance),
            "steps": g.num_steps,
            "prompt_upsampling": c.prompt_upsampling,
        });
        if let Some(n) = &g.negative_prompt {
            body["negative_prompt"] = json!(n);
        }
        if c.send_video_params {
            let mut vp = json!({"height": g.height, "width": g.width});
            if let Some(f) = c.frames {
                vp["frames_count"] = json!(f);
            }
            if let Some(f) = c.fps {
                vp["frames_per_sec"] = json!(f);
            }
            body["video_params"] = vp;
        }
        let url = http::join_url(&c.base_url, "v1/infer");
        let payload = serde_json::to_vec(&body).map_err(|e| DreamError::Backend { backend: self.name().into(), message: e.to_string() })?;
        let resp = self
            .infer
            .post_json(&url, &http::bearer(self.key.as_ref()), payload, req.cancel)
            .map_err(|f| self.transport_error(&url, f, "video generation"))?;
        let text_excerpt = || excerpt(&String::from_utf8_lossy(&resp.body[..resp.body.len().min(2000)]), 300);
        if resp.status != 200 {
            return Err(DreamError::Http { url, status: resp.status, body_excerpt: text_excerpt() });
        }
        let v: Value = serde_json::from_slice(&resp.body)
            .map_err(|e| DreamError::InvalidReply { url: url.clone(), reason: format!("not JSON ({e})"), excerpt: text_excerpt() })?;
        let Some(b64_video) = v.get("b64_video").and_then(Value::as_str) else {
            return Err(DreamError::InvalidReply { url, reason: "no \"b64_video\" string in the answer".into(), excerpt: text_excerpt() });
        };
        let cleaned: String = b64_video.chars().filter(|c| !c.is_ascii_whitespace()).collect();
        let mp4 = base64::engine::general_purpose::STANDARD.decode(cleaned.as_bytes()).map_err(|e| DreamError::InvalidReply {
            url: url.clone(),
            reason: format!("\"b64_video\" is not valid base64 ({e}; {} characters — truncated?)", cleaned.len()),
            excerpt: excerpt(&cleaned, 60),
        })?;
        if mp4.get(4..8) != Some(b"ftyp") {
            return Err(DreamError::InvalidReply {
                url,
                reason: format!("\"b64_video\" decodes to {} bytes that are not an MP4 (no ftyp box)", mp4.len()),
                excerpt: excerpt(&cleaned, 60),
            });
        }
        std::fs::create_dir_all(req.out_dir).map_err(|e| DreamError::io(req.out_dir, e))?;
        let video: PathBuf = req.out_dir.join("dream.mp4");
        std::fs::write(&video, &mp4).map_err(|e| DreamError::io(&video, e))?;
        if let Some(p) = v.get("upsampled_prompt").and_then(Value::as_str) {
            let side = req.out_dir.join("upsampled_prompt.txt");
            std::fs::write(&side, p).map_err(|e| DreamError::io(&side, e))?;
        }
        let info = probe_video(&video, g.width, g.height)?;
        Ok(Dream {
            video,
            fps: info.fps,
            width: info.width,
            height: info.height,
            frame_count: info.frame_count,
            transform,
            ground_truth: None,
            backend: self.name().to_string(),
            model: g.model.clone(),
            from_cache: false,
        })
    }
}
