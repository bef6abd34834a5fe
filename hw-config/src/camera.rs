//! Camera files (`cameras/*.toml`): image size, intrinsics, distortion, mount.
//!
//! ```toml
//! [image]
//! width = 1280            # pixels
//! height = 704
//!
//! [intrinsics]            # pixels, OpenCV convention (x right, y down, z forward)
//! fx = 1000.0
//! fy = 1000.0
//! cx = 640.0
//! cy = 352.0
//! distortion = [0.0, 0.0, 0.0, 0.0, 0.0]   # Brown–Conrady k1, k2, p1, p2, k3
//!
//! [mount]
//! height_m = 1.6          # optical centre above the ground
//! pitch_deg = 30.0        # downward tilt of the optical axis below horizontal
//! roll_deg = 0.0          # about the optical axis, right-handed about the camera's +z:
//!                         # clockwise seen from behind the camera (the scene then appears
//!                         # turned counter-clockwise in the image)
//! ```
//!
//! The mount defines the plan frame (`shared_types::geometry`): the ground under this camera.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::error::ConfigError;
use crate::validate::{fmt_f, Validator};

/// Image size in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImageSize {
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
}

/// Pinhole intrinsics with Brown–Conrady distortion.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Intrinsics {
    /// Focal length along x, px.
    pub fx: f64,
    /// Focal length along y, px.
    pub fy: f64,
    /// Principal point x, px.
    pub cx: f64,
    /// Principal point y, px.
    pub cy: f64,
    /// `[k1, k2, p1, p2, k3]`.
    pub distortion: [f64; 5],
}

/// How the camera is mounted above the ground.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mount {
    /// Height of the optical centre above the ground, m.
    pub height_m: f64,
    /// Downward tilt of the optical axis below horizontal, degrees.
    pub pitch_deg: f64,
    /// Roll about the optical axis, degrees.
    pub roll_deg: f64,
}

/// A validated camera file.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraConfig {
    /// The file it came from (for messages).
    pub source: PathBuf,
    /// Optional free text.
    pub description: Option<String>,
    /// Image size the intrinsics refer to.
    pub image: ImageSize,
    /// Intrinsics.
    pub intrinsics: Intrinsics,
    /// Mount.
    pub mount: Mount,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCamera {
    description: Option<String>,
    image: ImageSize,
    intrinsics: Intrinsics,
    mount: Mount,
}

impl CameraConfig {
    /// Reads and validates a camera file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ConfigError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path)
            .map_err(|source| ConfigError::Io { file: path.to_path_buf(), source })?;
        Self::from_toml_str(&text, path)
    }

    /// Parses and validates camera TOML; `source` names it in errors.
    pub fn from_toml_str(text: &str, source: impl AsRef<Path>) -> Result<Self, ConfigError> {
        let source = source.as_ref().to_path_buf();
        let raw: RawCamera =
            toml::from_str(text).map_err(|e| ConfigError::from_toml(source.clone(), text, &e))?;
        let cfg = CameraConfig {
            source,
            description: raw.description,
            image: raw.image,
            intrinsics: raw.intrinsics,
            mount: raw.mount,
        };
        cfg.validate()?;
        Ok(cfg)
    }

    fn validate(&self) -> Result<(), ConfigError> {
        let mut v = Validator::new();
        let (w, h) = (self.image.width, self.image.height);
        v.int_within("image.width", i64::from(w), 16, 16384);
        v.int_within("image.height", i64::from(h), 16, 16384);
        let k = &self.intrinsics;
        v.positive("intrinsics.fx", k.fx);
        v.positive("intrinsics.fy", k.fy);
        v.within("intrinsics.cx", k.cx, 0.0, f64::from(w));
        v.within("intrinsics.cy", k.cy, 0.0, f64::from(h));
        for (i, (name, d)) in ["k1", "k2", "p1", "p2", "k3"].iter().zip(k.distortion).enumerate() {
            let field = format!("intrinsics.distortion[{i}] ({name})");
            if !d.is_finite() {
                v.fail(field, "a finite number", fmt_f(d));
            } else if d.abs() > 10.0 {
                v.fail(field, "within -10..=10", fmt_f(d));
            }
        }
        v.above_at_most("mount.height_m", self.mount.height_m, 0.0, 100.0);
        v.within("mount.pitch_deg", self.mount.pitch_deg, 0.0, 90.0);
        v.within("mount.roll_deg", self.mount.roll_deg, -45.0, 45.0);
        v.finish(&self.source)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_camera_parses() {
        let c = CameraConfig::from_toml_str(crate::profiles::CAMERA_ELEVATED_1280X704, "c.toml").unwrap();
        assert_eq!(c.image.width, 1280);
    }

    #[test]
    fn nan_and_bad_pitch_name_their_fields() {
        let text = crate::profiles::CAMERA_ELEVATED_1280X704
            .replace("fx = ", "fx = nan #")
            .replace("pitch_deg = ", "pitch_deg = -5.0 #");
        let e = CameraConfig::from_toml_str(&text, "cameras/bad.toml").unwrap_err();
        let s = e.to_string();
        assert!(s.contains("cameras/bad.toml: intrinsics.fx must be a finite number, got nan"), "{s}");
        assert!(s.contains("cameras/bad.toml: mount.pitch_deg must be within 0..=90, got -5"), "{s}");
    }
}
