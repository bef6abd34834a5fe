//! NVIDIA Cosmos-Predict 2.5 image-to-world, the paper's dreamer.
//!
//! Two ways to reach it:
//! * [`CosmosCommandDreamer`] runs the official `examples/inference.py` of a
//!   `cosmos-predict2.5` checkout ([`MIN_VERSION`] or later, checked from the checkout; several
//!   GPUs through `PYTHON -m torch.distributed.run`) on an inference spec it writes, streams the
//!   log with progress, and collects `OUTDIR/NAME.mp4`;
//! * [`CosmosHttpDreamer`] speaks NVIDIA's Cosmos NIM API: `GET /v1/health/ready`, then
//!   `POST /v1/infer` with the prompt and the image as base64, answered with `b64_video`. The NIMs
//!   serve Cosmos-Predict1 (and Transfer2.5, Cosmos3), not Predict 2.5; a Predict 2.5 model is
//!   reachable this way only behind a server of your own that speaks the same API.
//!
//! Both send the scene normalised to 8-bit RGB ([`crate::backend::scene`]) at the photo's size:
//! cosmos-predict2.5 opens its input without converting it to RGB.
//!
//! Both record the transform Cosmos applies to the input image ([`super::cosmos_input_transform`]:
//! resize so the image covers the target resolution, then centre-crop; native output 1280×704,
//! 93 frames at 16 fps), so intrinsics follow into the generated frames.
//!
//! The inference spec (`cosmos_predict2/config.py`, `InferenceArguments`, which forbids unknown
//! fields): `inference_type` (`"image2world"`), `name`, `prompt`, `input_path` (relative paths
//! resolve against the spec file's folder; we write absolute ones; the suffix must be one of
//! `.png .jpg .jpeg .webp`, case-sensitive), `seed` (default 0), `guidance` (integer 0–7, default 7),
//! `num_steps` (default 35), `resolution` (`"H,W"`, default `"none"` = the model's own, 704,1280
//! for 720p) and `negative_prompt` (default: Cosmos's long "ugly scenes, static with no motion…"
//! text). The script writes `OUTDIR/config.yaml`, `OUTDIR/NAME.json` (the arguments) and
//! `OUTDIR/NAME.mp4` (16 fps); when the guardrail blocks a prompt or video it logs
//! "Guardrail blocked" and, with the default `keep_going`, exits 0 without the video.

mod command;
mod server;

pub use command::{checkout_version, CosmosCommandConfig, CosmosCommandDreamer, LogEcho, MIN_VERSION};
pub use server::{CosmosHttpConfig, CosmosHttpDreamer, ImageEncoding, MAX_NIM_SEED};

use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use super::DreamError;

/// The longest timeout a Cosmos backend accepts (`timeout_s`, `connect_timeout_s`,
/// `request_timeout_s`), s: a week. NaN, negative and larger values are configuration errors,
/// not a panic in `Duration::from_secs_f64`.
pub const MAX_TIMEOUT_S: f64 = 7.0 * 86_400.0;

/// Generation settings both Cosmos backends share.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CosmosSettings {
    /// Model name: `2B/post-trained` (the command's `--model`) or the served model's name.
    pub model: String,
    /// Classifier-free guidance, 0–7 (Cosmos default 7).
    pub guidance: u8,
    /// Denoising steps (Cosmos default 35).
    pub num_steps: u32,
    /// Output width, px (native 1280).
    pub width: u32,
    /// Output height, px (native 704).
    pub height: u32,
    /// Negative prompt; `None` keeps the model's default.
    pub negative_prompt: Option<String>,
    /// Largest input image sent, pixels (`None`: the photo's own size). Cosmos shrinks the input
    /// to the output resolution anyway; a budget only makes the request smaller (a 12 MP PNG is
    /// ~35 MB of base64 to a server). The recorded transform includes the shrink.
    pub max_pixels: Option<u64>,
}

impl Default for CosmosSettings {
    fn default() -> Self {
        Self { model: "2B/post-trained".into(), guidance: 7, num_steps: 35, width: 1280, height: 704, negative_prompt: None, max_pixels: None }
    }
}

impl CosmosSettings {
    /// Set one field from text; `Ok(false)` if `key` is not a settings key.
    pub fn set(&mut self, key: &str, value: &str) -> Result<bool, DreamError> {
        let num = |v: &str| -> Result<u64, DreamError> {
            v.parse::<u64>().map_err(|_| DreamError::Config { field: key.into(), reason: format!("must be a whole number, got \"{v}\"") })
        };
        match key {
            "model" => self.model = value.to_string(),
            "guidance" => self.guidance = u8::try_from(num(value)?).unwrap_or(u8::MAX),
            "num_steps" | "steps" => self.num_steps = u32::try_from(num(value)?).unwrap_or(u32::MAX),
            "width" => self.width = u32::try_from(num(value)?).unwrap_or(u32::MAX),
            "height" => self.height = u32::try_from(num(value)?).unwrap_or(u32::MAX),
            "resolution" => {
                // "WxH", as people write it (the spec's own form is "H,W").
                let (w, h) = value.split_once('x').ok_or_else(|| DreamError::Config {
                    field: "resolution".into(),
                    reason: format!("must be WIDTHxHEIGHT, e.g. 1280x704, got \"{value}\""),
                })?;
                self.width = u32::try_from(num(w)?).unwrap_or(u32::MAX);
                self.height = u32::try_from(num(h)?).unwrap_or(u32::MAX);
            }
            "negative_prompt" => self.negative_prompt = (!value.is_empty()).then(|| value.to_string()),
            "max_pixels" => self.max_pixels = if value == "none" { None } else { Some(num(value)?) },
            _ => return Ok(false),
        }
        Ok(true)
    }

    /// Check every field.
    pub fn validate(&self) -> Result<(), DreamError> {
        let bad = |field: &str, reason: String| Err(DreamError::Config { field: field.into(), reason });
        if self.model.trim().is_empty() {
            return bad("model", "must not be empty".into());
        }
        if self.guidance > 7 {
            return bad("guidance", format!("must be 0–7 (Cosmos-Predict 2.5's range), got {}", self.guidance));
        }
        if self.num_steps == 0 || self.num_steps > 1000 {
            return bad("num_steps", format!("must be 1–1000, got {}", self.num_steps));
        }
        // The tokenizer works on 16-pixel blocks; Cosmos's own resolutions are multiples of 16.
        if self.width == 0 || self.height == 0 || !self.width.is_multiple_of(16) || !self.height.is_multiple_of(16) || self.width > 4096 || self.height > 4096 {
            return bad("resolution", format!("must be positive multiples of 16 up to 4096, got {}x{}", self.width, self.height));
        }
        if let Some(m) = self.max_pixels
            && m < u64::from(self.width) * u64::from(self.height)
        {
            return bad("max_pixels", format!("must be at least the output's {}x{} = {} px (or none), got {m}", self.width, self.height, u64::from(self.width) * u64::from(self.height)));
        }
        Ok(())
    }

    /// The inference spec for `examples/inference.py`.
    pub fn spec(&self, name: &str, prompt: &str, input_path: &str, seed: u64) -> Value {
        let mut spec = json!({
            "inference_type": "image2world",
            "name": name,
            "prompt": prompt,
            "input_path": input_path,
            "seed": seed,
            "guidance": self.guidance,
            "num_steps": self.num_steps,
            "resolution": format!("{},{}", self.height, self.width),
        });
        if let Some(n) = &self.negative_prompt {
            spec["negative_prompt"] = json!(n);
        }
        spec
    }

    /// A stable description of everything here, for cache keys.
    pub(crate) fn fingerprint(&self) -> Value {
        let mut f = json!({
            "model": self.model, "guidance": self.guidance, "num_steps": self.num_steps,
            "width": self.width, "height": self.height, "negative_prompt": self.negative_prompt,
        });
        // Only when set, so that existing cache entries (made at the photo's size) keep their keys.
        if let Some(m) = self.max_pixels {
            f["max_pixels"] = json!(m);
        }
        f
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spec_has_the_official_fields_only() {
        let s = CosmosSettings::default().spec("dream", "The robot drives forward.", "/tmp/x/input.png", 3);
        let mut keys: Vec<_> = s.as_object().unwrap().keys().cloned().collect();
        keys.sort();
        assert_eq!(keys, ["guidance", "inference_type", "input_path", "name", "num_steps", "prompt", "resolution", "seed"]);
        assert_eq!(s["resolution"], "704,1280");
        assert_eq!(s["inference_type"], "image2world");
        let mut c = CosmosSettings::default();
        c.set("negative_prompt", "blurry").unwrap();
        assert_eq!(c.spec("n", "p", "i.png", 0)["negative_prompt"], "blurry");
    }

    #[test]
    fn settings_parse_and_validate() {
        let mut c = CosmosSettings::default();
        assert!(c.set("resolution", "960x544").unwrap());
        assert_eq!((c.width, c.height), (960, 544));
        assert!(!c.set("checkout", "x").unwrap());
        c.set("guidance", "9").unwrap();
        assert!(matches!(c.validate(), Err(DreamError::Config { field, .. }) if field == "guidance"));
        let mut c = CosmosSettings::default();
        c.set("resolution", "1000x700").unwrap();
        assert!(c.validate().is_err());
    }
}

#[cfg(test)]
mod option_tests {
    use super::*;

    #[test]
    fn options_build_configs_like_flags_would() {
        let c = CosmosCommandConfig::default()
            .with_options(&["checkout=/opt/cosmos-predict2.5", "gpus=8", "model=14B/post-trained", "env=COSMOS_ENABLE_SAGE_ATTN=1"])
            .unwrap();
        assert_eq!((c.gpus, c.generation.model.as_str()), (8, "14B/post-trained"));
        assert_eq!(c.env.get("COSMOS_ENABLE_SAGE_ATTN").map(String::as_str), Some("1"));
        assert!(CosmosCommandConfig::default().with_options(&["gpus"]).is_err());
        let h = CosmosHttpConfig::default().with_options(&["base_url=http://gpu:8000", "send_video_params=true"]).unwrap();
        assert!(h.send_video_params);
        let r = crate::refine::openai::OpenAiConfig::default().with_options(&["dialect=ollama", "model=qwen2.5vl:7b"]).unwrap();
        assert_eq!(r.model, "qwen2.5vl:7b");
    }

    #[test]
    fn timeouts_that_are_not_a_finite_time_within_a_week_are_config_errors() {
        for bad in ["nan", "-1", "0", "inf", "1e300"] {
            let c = CosmosCommandConfig::default().with_options(&[format!("timeout_s={bad}")]);
            assert!(c.and_then(|c| c.validate()).is_err(), "cosmos timeout_s={bad}");
            for key in ["connect_timeout_s", "request_timeout_s"] {
                let h = CosmosHttpConfig::default().with_options(&[format!("{key}={bad}")]);
                assert!(h.and_then(|h| h.validate()).is_err(), "cosmos-http {key}={bad}");
            }
        }
        assert!(CosmosCommandConfig::default().with_options(&["timeout_s=86400"]).unwrap().validate().is_ok());
    }
}
