//! Dream: the scene image and the refined task → a generated video of the robot doing it.
//!
//! In: a [`DreamRequest`] — the captured scene image, the [`RefinedTask`] (its `prompt` is what a
//! video model is conditioned on), the camera and robot files, a seed, an output folder and a
//! [`CancelToken`]. Out: a [`Dream`] — the video file, its frame rate, size and frame count, and the
//! image transform from the captured image to the generated frames ([`ResizeCrop`]), so that the
//! camera's intrinsics follow (`Camera::after(&dream.transform)`). A built-in dreamer that knows the
//! true path writes it beside the video (`ground_truth`); real models do not.
//!
//! Backends implement [`Dreamer`]:
//! * [`cosmos`] — NVIDIA Cosmos-Predict 2.5 image-to-world, run as the official
//!   `examples/inference.py` in a checkout ([`cosmos::CosmosCommandDreamer`]) or called over HTTP
//!   with NVIDIA's Cosmos NIM API ([`cosmos::CosmosHttpDreamer`]);
//! * the offline built-in (another module) — a classical planner plus a renderer.
//!
//! [`cache::CachedDreamer`] wraps any backend that reports a [`Dreamer::cache_fingerprint`] in a
//! content-addressed cache, so re-planning the same request does not pay for generation twice.
//!
//! Frames and units: `width` × `height` are pixels of the generated frames; `fps` in frames per
//! second; the transform maps captured-image pixels to frame pixels (half-pixel centres, see
//! [`ResizeCrop`]).

pub mod builtin;
pub mod cache;
pub mod faults;
pub mod cosmos;

use std::path::{Path, PathBuf};

use hw_config::{CameraConfig, RobotConfig};
use serde::{Deserialize, Serialize};

pub use crate::cancel::CancelToken;
use crate::geometry::camera::ResizeCrop;
use crate::refine::RefinedTask;

/// Everything a dreamer may look at.
#[derive(Debug, Clone, Copy)]
pub struct DreamRequest<'a> {
    /// The captured scene image (PNG, JPEG or WebP).
    pub scene_path: &'a Path,
    /// The refined task; `task.prompt` conditions the video model.
    pub task: &'a RefinedTask,
    /// The camera that took the scene.
    pub camera: &'a CameraConfig,
    /// The robot.
    pub robot: &'a RobotConfig,
    /// Generation seed (same request + seed → same video, where the model allows).
    pub seed: u64,
    /// Folder for the video and any side files (created if missing).
    pub out_dir: &'a Path,
    /// Set when the user asks to stop.
    pub cancel: &'a CancelToken,
}

/// A generated video and how its frames relate to the captured image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Dream {
    /// The video file (MP4/H.264) in the request's `out_dir`.
    pub video: PathBuf,
    /// Frames per second.
    pub fps: f64,
    /// Frame width, px.
    pub width: u32,
    /// Frame height, px.
    pub height: u32,
    /// Number of frames.
    pub frame_count: u64,
    /// Captured image → generated frame (resize, then crop).
    #[serde(with = "resize_crop_serde")]
    pub transform: ResizeCrop,
    /// The true path, when the dreamer knows it (the built-in one writes it; real models don't).
    pub ground_truth: Option<PathBuf>,
    /// Backend name (`"cosmos"`, `"cosmos-http"`, `"builtin"`).
    pub backend: String,
    /// Model name (`"Cosmos-Predict2.5-2B/post-trained"`, …).
    pub model: String,
    /// Whether the video came from the dream cache instead of a new generation.
    #[serde(default)]
    pub from_cache: bool,
}

/// Serde for [`ResizeCrop`] (a geometry type without serde derives), as a flat object.
pub mod resize_crop_serde {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    use crate::geometry::camera::ResizeCrop;

    #[derive(Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Flat {
        scale_x: f64,
        scale_y: f64,
        crop_x_px: u32,
        crop_y_px: u32,
        width_px: u32,
        height_px: u32,
    }

    /// Serialise.
    pub fn serialize<S: Serializer>(t: &ResizeCrop, s: S) -> Result<S::Ok, S::Error> {
        Flat {
            scale_x: t.scale_x,
            scale_y: t.scale_y,
            crop_x_px: t.crop_x_px,
            crop_y_px: t.crop_y_px,
            width_px: t.width_px,
            height_px: t.height_px,
        }
        .serialize(s)
    }

    /// Deserialise.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<ResizeCrop, D::Error> {
        let f = Flat::deserialize(d)?;
        Ok(ResizeCrop {
            scale_x: f.scale_x,
            scale_y: f.scale_y,
            crop_x_px: f.crop_x_px,
            crop_y_px: f.crop_y_px,
            width_px: f.width_px,
            height_px: f.height_px,
        })
    }
}

/// Why dreaming failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DreamError {
    /// The user cancelled (a child process was killed, a request abandoned).
    #[error("dreaming cancelled")]
    Cancelled,
    /// The scene image cannot be used.
    #[error("scene image {path}: {reason}")]
    Scene {
        /// The image.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A configuration value is unusable.
    #[error("dreamer config: {field} {reason}")]
    Config {
        /// The field.
        field: String,
        /// What was expected and found.
        reason: String,
    },
    /// The Cosmos checkout (or its inference script) is not where the config says.
    #[error("no Cosmos-Predict 2.5 checkout at {path}: {reason} (clone it and set `checkout`, see BACKENDS.md)")]
    MissingCheckout {
        /// The configured checkout.
        path: PathBuf,
        /// What is missing.
        reason: String,
    },
    /// The checkout is a cosmos-predict2.5 version this backend was not written for.
    #[error("the cosmos-predict2.5 checkout at {path} is version {found}; DreamToNav's command and spec need {supported} (update it with `git pull` and its setup steps, or set version_check=false if you know it takes `-i SPEC -o DIR --model NAME`)")]
    CheckoutVersion {
        /// The checkout.
        path: PathBuf,
        /// The version found (or what was found instead of one).
        found: String,
        /// The versions supported.
        supported: String,
    },
    /// The program to run was not found.
    #[error("cannot run `{program}`: {reason}")]
    CommandNotFound {
        /// Program name.
        program: String,
        /// The OS error.
        reason: String,
    },
    /// The generation command exited unsuccessfully.
    #[error("the generation command failed ({status}); log {log}; last lines:\n{log_tail}")]
    CommandFailed {
        /// Exit status as text ("exit status 1", "signal 9").
        status: String,
        /// The full log file.
        log: PathBuf,
        /// The last lines of the log.
        log_tail: String,
    },
    /// Generation took longer than the configured timeout.
    #[error("{what} did not finish within {timeout_s} s")]
    Timeout {
        /// What timed out.
        what: String,
        /// The limit, s.
        timeout_s: f64,
    },
    /// The command succeeded but the expected video is not there.
    #[error("expected the video {expected}, but it is not there (found: {found}); last log lines:\n{log_tail}")]
    OutputMissing {
        /// Where the video should be.
        expected: PathBuf,
        /// What the output folder holds.
        found: String,
        /// The last lines of the log.
        log_tail: String,
    },
    /// The video exists but is unusable (not decodable, truncated, wrong size).
    #[error("generated video {path}: {reason}")]
    BadVideo {
        /// The video.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The model server is not reachable or not ready.
    #[error("the video model server at {url} is not available: {detail} (is it running? see BACKENDS.md)")]
    ServerUnavailable {
        /// The URL tried.
        url: String,
        /// What happened.
        detail: String,
    },
    /// The model server answered with an HTTP error.
    #[error("the video model server at {url} answered HTTP {status}: {body_excerpt}")]
    Http {
        /// The URL.
        url: String,
        /// Status code.
        status: u16,
        /// The start of the body.
        body_excerpt: String,
    },
    /// The model server's 200 answer is unusable (not JSON, no video, bad base64).
    #[error("the video model server at {url} sent an unusable answer: {reason}; it began: {excerpt}")]
    InvalidReply {
        /// The URL.
        url: String,
        /// What is wrong.
        reason: String,
        /// The start of the body.
        excerpt: String,
    },
    /// A file could not be read or written.
    #[error("{path}: {reason}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The OS error.
        reason: String,
    },
    /// Any other backend-specific failure.
    #[error("{backend} dreamer: {message}")]
    Backend {
        /// Backend name.
        backend: String,
        /// What went wrong.
        message: String,
    },
}

impl DreamError {
    pub(crate) fn io(path: &Path, e: impl std::fmt::Display) -> Self {
        Self::Io { path: path.to_path_buf(), reason: e.to_string() }
    }
}

/// The dreamer backends [`backend_by_name`] knows, as named on the command line.
pub const BACKENDS: [&str; 3] = ["builtin", "cosmos", "cosmos-http"];

/// Why [`backend_by_name`] could not make a dreamer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BackendError {
    /// No backend has this name.
    #[error("--dreamer {name}: unknown backend (builtin, cosmos or cosmos-http)")]
    Unknown {
        /// The name asked for.
        name: String,
    },
    /// The backend's options are unusable.
    #[error(transparent)]
    Setup(#[from] DreamError),
}

/// The dreamer called `name` ([`BACKENDS`]) with its `key=value` options: `builtin` (offline),
/// `cosmos` (a local Cosmos-Predict 2.5 checkout, [`cosmos::CosmosCommandConfig::with_options`])
/// or `cosmos-http` (the Cosmos NIM API, [`cosmos::CosmosHttpConfig::with_options`]).
pub fn backend_by_name(name: &str, options: &[String]) -> Result<Box<dyn Dreamer>, BackendError> {
    use builtin::{BuiltinDreamer, BuiltinDreamerConfig};
    use cosmos::{CosmosCommandConfig, CosmosCommandDreamer, CosmosHttpConfig, CosmosHttpDreamer};
    match name {
        "builtin" => Ok(Box::new(BuiltinDreamer::new(BuiltinDreamerConfig::default().with_options(options)?))),
        "cosmos" => Ok(Box::new(CosmosCommandDreamer::new(CosmosCommandConfig::default().with_options(options)?)?)),
        "cosmos-http" => Ok(Box::new(CosmosHttpDreamer::new(CosmosHttpConfig::default().with_options(options)?)?)),
        other => Err(BackendError::Unknown { name: other.to_string() }),
    }
}

/// A dreaming backend.
pub trait Dreamer: Send + Sync {
    /// Backend name, as used on the command line (`"cosmos"`, `"builtin"`).
    fn name(&self) -> &str;

    /// Generate the video for the request into `req.out_dir`.
    fn dream(&self, req: &DreamRequest<'_>) -> Result<Dream, DreamError>;

    /// Everything besides the scene, prompt and seed that changes this backend's output (model,
    /// steps, guidance, resolution, …) as a stable string, or `None` if its dreams should not be
    /// cached (e.g. because they are cheap). [`cache::CachedDreamer`] keys on it.
    fn cache_fingerprint(&self) -> Option<String> {
        None
    }
}

impl<T: Dreamer + ?Sized> Dreamer for Box<T> {
    fn name(&self) -> &str {
        (**self).name()
    }
    fn dream(&self, req: &DreamRequest<'_>) -> Result<Dream, DreamError> {
        (**self).dream(req)
    }
    fn cache_fingerprint(&self) -> Option<String> {
        (**self).cache_fingerprint()
    }
}

/// Apply `key=value` options in order through `set` (`--dreamer-opt checkout=… --dreamer-opt gpus=8`).
pub fn apply_options<S: AsRef<str>>(options: &[S], mut set: impl FnMut(&str, &str) -> Result<(), DreamError>) -> Result<(), DreamError> {
    for o in options {
        let o = o.as_ref();
        let (k, v) = crate::backend::split_option(o)
            .ok_or_else(|| DreamError::Config { field: o.into(), reason: "must be key=value".into() })?;
        set(k, v)?;
    }
    Ok(())
}

/// Cosmos-Predict 2.5's input transform for an image of `width` × `height` and a target
/// resolution, exactly as its `resize_input` does it: scale by
/// `max(target_w / w, target_h / h)`, resize to `(ceil(s·h), ceil(s·w))` (Python float
/// arithmetic, which `f64` reproduces), then torchvision's `center_crop` (offset
/// `int(round((resized − target) / 2))`, Python's round-half-to-even). This can differ by a pixel
/// from [`ResizeCrop::short_side_center_crop`], which rounds instead of taking the ceiling.
pub fn cosmos_input_transform(width: u32, height: u32, target_width: u32, target_height: u32) -> Result<ResizeCrop, DreamError> {
    if width == 0 || height == 0 || target_width == 0 || target_height == 0 {
        return Err(DreamError::Config {
            field: "resolution".into(),
            reason: format!("cannot map a {width}x{height} image to {target_width}x{target_height}"),
        });
    }
    let (w, h) = (f64::from(width), f64::from(height));
    let s = (f64::from(target_width) / w).max(f64::from(target_height) / h);
    let rh = (s * h).ceil();
    let rw = (s * w).ceil();
    let crop_x = ((rw - f64::from(target_width)) / 2.0).round_ties_even();
    let crop_y = ((rh - f64::from(target_height)) / 2.0).round_ties_even();
    // rw ≥ target_width and rh ≥ target_height by construction of s (the ceiling never lowers).
    Ok(ResizeCrop {
        scale_x: rw / w,
        scale_y: rh / h,
        crop_x_px: crop_x.max(0.0) as u32,
        crop_y_px: crop_y.max(0.0) as u32,
        width_px: target_width,
        height_px: target_height,
    })
}

/// Read a scene and normalise it to 8-bit RGB for a video model, shrunk to `max_pixels` if set
/// (`None`: the photo's size; the models resize the input themselves), with the transform from the
/// **photo** to the generated frames: our shrink (a pure scale, pixel centres onto pixel centres)
/// composed with Cosmos's cover-and-crop of the image sent, so intrinsics follow either way.
pub(crate) fn read_scene_rgb(
    path: &Path,
    max_pixels: Option<u64>,
    target_width: u32,
    target_height: u32,
) -> Result<(crate::backend::scene::NormalisedScene, ResizeCrop), DreamError> {
    let bytes = std::fs::read(path).map_err(|e| DreamError::Scene { path: path.to_path_buf(), reason: e.to_string() })?;
    let scene = crate::backend::scene::normalise(&bytes, max_pixels).map_err(|e| DreamError::Scene { path: path.to_path_buf(), reason: e.to_string() })?;
    let mut t = cosmos_input_transform(scene.header.width, scene.header.height, target_width, target_height)?;
    let (sx, sy) = scene.input.scale();
    t.scale_x *= sx;
    t.scale_y *= sy;
    Ok((scene, t))
}

/// Read an image file's bytes and header, as a [`DreamError::Scene`] on failure.
pub(crate) fn read_scene(path: &Path) -> Result<(Vec<u8>, crate::backend::image::ImageHeader), DreamError> {
    let bytes = std::fs::read(path).map_err(|e| DreamError::Scene { path: path.to_path_buf(), reason: e.to_string() })?;
    let header = crate::backend::image::read_header(&bytes).map_err(|e| DreamError::Scene { path: path.to_path_buf(), reason: e.to_string() })?;
    Ok((bytes, header))
}

/// Probe a generated video and check it against what the model should have produced.
pub(crate) fn probe_video(path: &Path, expect_width: u32, expect_height: u32) -> Result<crate::video::VideoInfo, DreamError> {
    let info = crate::video::probe(path).map_err(|e| DreamError::BadVideo { path: path.to_path_buf(), reason: e.to_string() })?;
    if (info.width, info.height) != (expect_width, expect_height) {
        return Err(DreamError::BadVideo {
            path: path.to_path_buf(),
            reason: format!("frames are {}x{}, expected {expect_width}x{expect_height} (the resolution the input was mapped to)", info.width, info.height),
        });
    }
    if info.frame_count == 0 || !(info.fps.is_finite() && info.fps > 0.0) {
        return Err(DreamError::BadVideo { path: path.to_path_buf(), reason: format!("no frames or no frame rate ({} frames, {} fps)", info.frame_count, info.fps) });
    }
    Ok(info)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cosmos_transform_matches_the_shared_one_on_exact_sizes() {
        for (w, h) in [(1280, 704), (2560, 1408), (1920, 1080), (4032, 3024), (1080, 1920), (640, 480)] {
            let c = cosmos_input_transform(w, h, 1280, 704).unwrap();
            let g = ResizeCrop::short_side_center_crop(w, h, 1280, 704).unwrap();
            assert_eq!((c.width_px, c.height_px), (1280, 704));
            // The same up to the one pixel that ceil vs round may move.
            assert!((c.scale_x - g.scale_x).abs() * f64::from(w) <= 1.0 + 1e-9, "{w}x{h}: {c:?} vs {g:?}");
            assert!((c.scale_y - g.scale_y).abs() * f64::from(h) <= 1.0 + 1e-9, "{w}x{h}: {c:?} vs {g:?}");
            assert!(c.crop_x_px.abs_diff(g.crop_x_px) <= 1 && c.crop_y_px.abs_diff(g.crop_y_px) <= 1);
        }
        // 1920x1080 → s = 2/3, resized 1280x720, crop 8 rows top.
        let c = cosmos_input_transform(1920, 1080, 1280, 704).unwrap();
        assert_eq!((c.crop_x_px, c.crop_y_px), (0, 8));
        assert!((c.scale_y - 720.0 / 1080.0).abs() < 1e-12);
        // Identity at the native size.
        let c = cosmos_input_transform(1280, 704, 1280, 704).unwrap();
        assert_eq!((c.scale_x, c.scale_y, c.crop_x_px, c.crop_y_px), (1.0, 1.0, 0, 0));
    }

    #[test]
    fn cosmos_transform_takes_the_ceiling_where_round_would_not() {
        // 1000x562: s = 1.28, s·h = 719.36 → Cosmos resizes to 720 rows (round would give 719).
        let c = cosmos_input_transform(1000, 562, 1280, 704).unwrap();
        assert!((c.scale_y * 562.0 - 720.0).abs() < 1e-9);
        assert_eq!(c.crop_y_px, 8);
        // Half-pixel offsets round to even: 1000x561 → 719 rows (ceil 718.08), (719−704)/2 = 7.5 → 8.
        let c = cosmos_input_transform(1000, 561, 1280, 704).unwrap();
        assert!((c.scale_y * 561.0 - 719.0).abs() < 1e-9);
        assert_eq!(c.crop_y_px, 8);
        assert!(cosmos_input_transform(0, 5, 1280, 704).is_err());
    }

    #[test]
    fn dream_round_trips_through_json() {
        let d = Dream {
            video: "out/dream.mp4".into(),
            fps: 16.0,
            width: 1280,
            height: 704,
            frame_count: 93,
            transform: cosmos_input_transform(1920, 1080, 1280, 704).unwrap(),
            ground_truth: None,
            backend: "cosmos".into(),
            model: "2B/post-trained".into(),
            from_cache: false,
        };
        let s = serde_json::to_string(&d).unwrap();
        assert!(s.contains("\"crop_y_px\":8"));
        assert_eq!(serde_json::from_str::<Dream>(&s).unwrap(), d);
    }
}
