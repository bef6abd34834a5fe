//! The intrinsics of a photo: from its EXIF focal length (35 mm equivalent, or the focal length
//! with the focal-plane resolution), or from a field of view or focal length the user gives.
//!
//! In: the image file's bytes (for EXIF), its size in pixels, and the user's [`FocalHint`]. Out:
//! [`IntrinsicsEstimate`]: `fx = fy` in pixels, the principal point at the image centre
//! (`((w − 1)/2, (h − 1)/2)`, pixel centres at integers), no distortion, and what was assumed.
//!
//! A given hint wins over EXIF (the user knows the lens better than a phone's metadata); EXIF
//! wins over nothing. The 35 mm equivalent focal length is defined on the diagonal (CIPA
//! DC-008: a 36 × 24 mm frame, diagonal 43.27 mm), so `f_px = f35 · diagonal_px / 43.27`.

use std::io::Cursor;

use super::CameraEstimateError;

/// The diagonal of a 36 × 24 mm frame, mm.
pub const FULL_FRAME_DIAGONAL_MM: f64 = 43.266_615_305_567_87;

/// What the user said about the lens.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FocalHint {
    /// Nothing: EXIF or an error.
    None,
    /// Horizontal field of view, degrees.
    HfovDeg(f64),
    /// Focal length and sensor width, mm.
    FocalMm {
        /// Focal length, mm.
        focal_mm: f64,
        /// Sensor width (along the image's x), mm.
        sensor_width_mm: f64,
    },
}

/// Where the focal length came from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FocalSource {
    /// EXIF `FocalLengthIn35mmFilm`, mm.
    Exif35mm {
        /// The 35 mm equivalent focal length, mm.
        focal_35mm: f64,
    },
    /// EXIF `FocalLength` with `FocalPlaneXResolution` (pixels per unit on the sensor).
    ExifFocalPlane {
        /// Focal length, mm.
        focal_mm: f64,
        /// Sensor pixels per mm.
        pixels_per_mm: f64,
    },
    /// The user's horizontal field of view, degrees.
    HfovDeg(f64),
    /// The user's focal length and sensor width, mm.
    FocalMm {
        /// Focal length, mm.
        focal_mm: f64,
        /// Sensor width, mm.
        sensor_width_mm: f64,
    },
}

/// The intrinsics and how they were found.
#[derive(Debug, Clone, PartialEq)]
pub struct IntrinsicsEstimate {
    /// Image width, px.
    pub width_px: u32,
    /// Image height, px.
    pub height_px: u32,
    /// Focal length, px (square pixels assumed).
    pub f_px: f64,
    /// Principal point x, px.
    pub cx: f64,
    /// Principal point y, px.
    pub cy: f64,
    /// Where `f_px` came from.
    pub source: FocalSource,
    /// What was assumed, one sentence each.
    pub assumptions: Vec<String>,
}

impl IntrinsicsEstimate {
    /// The horizontal field of view, degrees.
    pub fn hfov_deg(&self) -> f64 {
        2.0 * (f64::from(self.width_px) / (2.0 * self.f_px)).atan().to_degrees()
    }

    /// The pinhole camera (no distortion).
    pub fn camera(&self) -> crate::geometry::Camera {
        crate::geometry::Camera::pinhole(self.width_px, self.height_px, self.f_px, self.f_px, self.cx, self.cy)
    }
}

/// The EXIF focal length of an image file's bytes, if it has one.
pub fn exif_focal(bytes: &[u8]) -> Option<FocalSource> {
    let exif = exif::Reader::new().read_from_container(&mut Cursor::new(bytes)).ok()?;
    let field = |tag| exif.get_field(tag, exif::In::PRIMARY);
    if let Some(f) = field(exif::Tag::FocalLengthIn35mmFilm)
        && let Some(v) = f.value.get_uint(0)
        && v > 0
    {
        return Some(FocalSource::Exif35mm { focal_35mm: f64::from(v) });
    }
    let rational = |tag| match field(tag).map(|f| &f.value) {
        Some(exif::Value::Rational(v)) if !v.is_empty() && v[0].denom != 0 => Some(v[0].to_f64()),
        _ => None,
    };
    let focal_mm = rational(exif::Tag::FocalLength)?;
    let per_unit = rational(exif::Tag::FocalPlaneXResolution)?;
    // ResolutionUnit: 2 = inch (the default), 3 = cm, 4 = mm (4 and 5 are in later EXIF).
    let unit_mm = match field(exif::Tag::FocalPlaneResolutionUnit).and_then(|f| f.value.get_uint(0)) {
        Some(3) => 10.0,
        Some(4) => 1.0,
        Some(5) => 1e-3,
        _ => 25.4,
    };
    let pixels_per_mm = per_unit / unit_mm;
    (focal_mm > 0.0 && pixels_per_mm > 0.0).then_some(FocalSource::ExifFocalPlane { focal_mm, pixels_per_mm })
}

/// The intrinsics of a `width_px × height_px` image from the user's hint or the file's EXIF.
pub fn estimate_intrinsics(file_bytes: &[u8], width_px: u32, height_px: u32, hint: FocalHint) -> Result<IntrinsicsEstimate, CameraEstimateError> {
    let (w, h) = (f64::from(width_px), f64::from(height_px));
    let exif = exif_focal(file_bytes);
    let mut assumptions = Vec::new();
    let source = match hint {
        FocalHint::HfovDeg(d) => {
            if !(d > 1.0 && d < 170.0) {
                return Err(CameraEstimateError::BadFocal { what: "--hfov-deg", value: d, expected: "within 1..170 degrees" });
            }
            FocalSource::HfovDeg(d)
        }
        FocalHint::FocalMm { focal_mm, sensor_width_mm } => {
            if !(focal_mm > 0.0 && focal_mm.is_finite()) {
                return Err(CameraEstimateError::BadFocal { what: "--focal-mm", value: focal_mm, expected: "a focal length > 0 mm" });
            }
            if !(sensor_width_mm > 0.0 && sensor_width_mm.is_finite()) {
                return Err(CameraEstimateError::BadFocal { what: "--sensor-width-mm", value: sensor_width_mm, expected: "a sensor width > 0 mm" });
            }
            FocalSource::FocalMm { focal_mm, sensor_width_mm }
        }
        FocalHint::None => exif.ok_or(CameraEstimateError::NoFocalLength)?,
    };
    if let (FocalHint::HfovDeg(_) | FocalHint::FocalMm { .. }, Some(e)) = (hint, exif) {
        assumptions.push(format!("the photo's EXIF also gives a focal length ({e:?}); the one given on the command line was used"));
    }
    let f_px = match source {
        FocalSource::Exif35mm { focal_35mm } => {
            assumptions.push(format!(
                "focal length from EXIF FocalLengthIn35mmFilm = {focal_35mm} mm, taken on the image diagonal (CIPA: 43.27 mm full-frame diagonal); the photo is assumed uncropped"
            ));
            focal_35mm * (w * w + h * h).sqrt() / FULL_FRAME_DIAGONAL_MM
        }
        FocalSource::ExifFocalPlane { focal_mm, pixels_per_mm } => {
            assumptions.push(format!("focal length from EXIF FocalLength = {focal_mm} mm at FocalPlaneXResolution {pixels_per_mm:.1} px/mm; the photo is assumed not resized"));
            focal_mm * pixels_per_mm
        }
        FocalSource::HfovDeg(d) => w / (2.0 * (d.to_radians() / 2.0).tan()),
        FocalSource::FocalMm { focal_mm, sensor_width_mm } => {
            assumptions.push("the sensor width spans the image's full width (no crop)".into());
            focal_mm / sensor_width_mm * w
        }
    };
    assumptions.push("square pixels (fy = fx), principal point at the image centre, no lens distortion".into());
    Ok(IntrinsicsEstimate { width_px, height_px, f_px, cx: (w - 1.0) / 2.0, cy: (h - 1.0) / 2.0, source, assumptions })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fov_and_focal_give_the_pinhole_focal_length() {
        let k = estimate_intrinsics(&[], 1280, 704, FocalHint::HfovDeg(90.0)).unwrap();
        assert!((k.f_px - 640.0).abs() < 1e-9 && (k.hfov_deg() - 90.0).abs() < 1e-9);
        assert_eq!((k.cx, k.cy), (639.5, 351.5));
        let k = estimate_intrinsics(&[], 4000, 3000, FocalHint::FocalMm { focal_mm: 4.0, sensor_width_mm: 6.4 }).unwrap();
        assert!((k.f_px - 2500.0).abs() < 1e-9);
    }

    #[test]
    fn no_focal_anywhere_and_bad_values_are_refused() {
        assert_eq!(estimate_intrinsics(&[1, 2, 3], 640, 480, FocalHint::None), Err(CameraEstimateError::NoFocalLength));
        assert!(matches!(estimate_intrinsics(&[], 640, 480, FocalHint::HfovDeg(f64::NAN)), Err(CameraEstimateError::BadFocal { what: "--hfov-deg", .. })));
        assert!(matches!(
            estimate_intrinsics(&[], 640, 480, FocalHint::FocalMm { focal_mm: 4.0, sensor_width_mm: 0.0 }),
            Err(CameraEstimateError::BadFocal { what: "--sensor-width-mm", .. })
        ));
    }

    /// A minimal JPEG: SOI, an APP1 "Exif" segment with a little-endian TIFF holding IFD0 →
    /// ExifIFD with FocalLengthIn35mmFilm (0xA405, SHORT) = 26.
    fn jpeg_with_focal_35mm(f: u16) -> Vec<u8> {
        let mut tiff: Vec<u8> = vec![b'I', b'I', 42, 0, 8, 0, 0, 0];
        // IFD0 at 8: one entry, ExifIFDPointer (0x8769, LONG, 1, offset 26).
        tiff.extend_from_slice(&[1, 0, 0x69, 0x87, 4, 0, 1, 0, 0, 0, 26, 0, 0, 0, 0, 0, 0, 0]);
        // Exif IFD at 26: one entry.
        tiff.extend_from_slice(&[1, 0, 0x05, 0xA4, 3, 0, 1, 0, 0, 0]);
        tiff.extend_from_slice(&f.to_le_bytes());
        tiff.extend_from_slice(&[0, 0, 0, 0, 0, 0]);
        let mut app1 = b"Exif\0\0".to_vec();
        app1.extend_from_slice(&tiff);
        let len = (app1.len() + 2) as u16;
        let mut out = vec![0xFF, 0xD8, 0xFF, 0xE1];
        out.extend_from_slice(&len.to_be_bytes());
        out.extend_from_slice(&app1);
        out.extend_from_slice(&[0xFF, 0xD9]);
        out
    }

    #[test]
    fn exif_35mm_focal_length_is_read_and_used_on_the_diagonal() {
        let jpeg = jpeg_with_focal_35mm(26);
        assert_eq!(exif_focal(&jpeg), Some(FocalSource::Exif35mm { focal_35mm: 26.0 }));
        let k = estimate_intrinsics(&jpeg, 4000, 3000, FocalHint::None).unwrap();
        assert!((k.f_px - 26.0 * 5000.0 / FULL_FRAME_DIAGONAL_MM).abs() < 1e-9, "{}", k.f_px);
        // A given FOV wins and the EXIF one is mentioned.
        let k = estimate_intrinsics(&jpeg, 4000, 3000, FocalHint::HfovDeg(70.0)).unwrap();
        assert_eq!(k.source, FocalSource::HfovDeg(70.0));
        assert!(k.assumptions.iter().any(|a| a.contains("EXIF also")));
    }
}
