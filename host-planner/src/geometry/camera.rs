//! Pinhole camera with Brown–Conrady distortion, and intrinsics that follow an image resize and
//! centre crop.
//!
//! Frames and units: points in the **camera frame** (OpenCV: x right, y down, z forward, metres);
//! **normalised** image coordinates `(x/z, y/z)` (undistorted, unitless); **pixels** of the image
//! the intrinsics refer to, with pixel centres at integer coordinates (OpenCV convention).
//!
//! The distortion is OpenCV's five-coefficient model `[k1, k2, p1, p2, k3]` applied to normalised
//! coordinates:
//! `x_d = x (1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p1 x y + p2 (r² + 2x²)`,
//! `y_d = y (1 + k1 r² + k2 r⁴ + k3 r⁶) + p1 (r² + 2y²) + 2 p2 x y`.
//!
//! ```
//! use host_planner::geometry::camera::Camera;
//! use nalgebra::Point3;
//! let cam = Camera::pinhole(1280, 704, 1000.0, 1000.0, 640.0, 352.0);
//! let px = cam.project(&Point3::new(0.1, -0.2, 2.0)).unwrap();
//! let ray = cam.unproject(&px).unwrap();
//! assert!((ray.x - 0.05).abs() < 1e-12 && (ray.y + 0.1).abs() < 1e-12);
//! ```

use nalgebra::{Matrix2, Matrix3, Point2, Point3, Vector2, Vector3};

/// Errors of the camera model.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CameraError {
    /// A point at or behind the camera's centre cannot be projected.
    #[error("point is not in front of the camera (z = {z_m} m)")]
    BehindCamera {
        /// The point's depth, m.
        z_m: f64,
    },
    /// Iterative undistortion did not reach the tolerance.
    #[error("undistortion did not converge after {iterations} iterations (residual {residual} in normalised units)")]
    UndistortNotConverged {
        /// Iterations run.
        iterations: usize,
        /// Remaining `‖distort(x) − x_d‖`.
        residual: f64,
    },
    /// A resize/crop asks for an empty or larger-than-resized image.
    #[error("cannot crop {target_width}x{target_height} from a {resized_width}x{resized_height} resized image")]
    InvalidCrop {
        /// Requested width, px.
        target_width: u32,
        /// Requested height, px.
        target_height: u32,
        /// Width after resizing, px.
        resized_width: u32,
        /// Height after resizing, px.
        resized_height: u32,
    },
}

/// Brown–Conrady distortion coefficients (OpenCV order `k1, k2, p1, p2, k3`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Distortion {
    /// Radial r² coefficient.
    pub k1: f64,
    /// Radial r⁴ coefficient.
    pub k2: f64,
    /// Tangential coefficient 1.
    pub p1: f64,
    /// Tangential coefficient 2.
    pub p2: f64,
    /// Radial r⁶ coefficient.
    pub k3: f64,
}

impl Distortion {
    /// From `[k1, k2, p1, p2, k3]`.
    pub fn from_array(d: [f64; 5]) -> Self {
        Self { k1: d[0], k2: d[1], p1: d[2], p2: d[3], k3: d[4] }
    }

    /// As `[k1, k2, p1, p2, k3]`.
    pub fn to_array(self) -> [f64; 5] {
        [self.k1, self.k2, self.p1, self.p2, self.k3]
    }

    /// Whether every coefficient is zero (then distort/undistort are the identity).
    pub fn is_zero(&self) -> bool {
        self.to_array().iter().all(|&c| c == 0.0)
    }

    /// Distorts normalised coordinates.
    pub fn distort(&self, p: &Vector2<f64>) -> Vector2<f64> {
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        Vector2::new(
            x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x),
            y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y,
        )
    }

    /// The 2×2 Jacobian of [`Distortion::distort`] at `p`.
    pub fn distort_jacobian(&self, p: &Vector2<f64>) -> Matrix2<f64> {
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        // d radial / d r2
        let dradial = self.k1 + r2 * (2.0 * self.k2 + 3.0 * r2 * self.k3);
        let dxx = radial + x * dradial * 2.0 * x + 2.0 * self.p1 * y + self.p2 * 6.0 * x;
        let dxy = x * dradial * 2.0 * y + 2.0 * self.p1 * x + self.p2 * 2.0 * y;
        let dyx = y * dradial * 2.0 * x + self.p1 * 2.0 * x + 2.0 * self.p2 * y;
        let dyy = radial + y * dradial * 2.0 * y + self.p1 * 6.0 * y + 2.0 * self.p2 * x;
        Matrix2::new(dxx, dxy, dyx, dyy)
    }

    /// Inverts [`Distortion::distort`] by Newton's method from `x = x_d`; fails when the
    /// residual is still above `1e-14` (normalised units, ~1e-11 px) after 50 iterations.
    pub fn undistort(&self, pd: &Vector2<f64>) -> Result<Vector2<f64>, CameraError> {
        if self.is_zero() {
            return Ok(*pd);
        }
        const MAX_ITERATIONS: usize = 50;
        const TOLERANCE: f64 = 1e-14;
        let mut x = *pd;
        let mut residual = f64::INFINITY;
        for _ in 0..MAX_ITERATIONS {
            let e = self.distort(&x) - pd;
            residual = e.norm();
            if residual < TOLERANCE {
                return Ok(x);
            }
            let j = self.distort_jacobian(&x);
            let Some(ji) = j.try_inverse() else { break };
            let step = ji * e;
            if !step.x.is_finite() || !step.y.is_finite() {
                break;
            }
            x -= step;
        }
        let e = (self.distort(&x) - pd).norm();
        if e < TOLERANCE {
            return Ok(x);
        }
        Err(CameraError::UndistortNotConverged { iterations: MAX_ITERATIONS, residual: e.min(residual) })
    }
}

/// A pinhole camera with Brown–Conrady distortion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Image width, px.
    pub width_px: u32,
    /// Image height, px.
    pub height_px: u32,
    /// Focal length along x, px.
    pub fx: f64,
    /// Focal length along y, px.
    pub fy: f64,
    /// Principal point x, px.
    pub cx: f64,
    /// Principal point y, px.
    pub cy: f64,
    /// Lens distortion.
    pub distortion: Distortion,
}

impl Camera {
    /// A distortion-free camera.
    pub fn pinhole(width_px: u32, height_px: u32, fx: f64, fy: f64, cx: f64, cy: f64) -> Self {
        Self { width_px, height_px, fx, fy, cx, cy, distortion: Distortion::default() }
    }

    /// The camera a (validated) camera file describes.
    pub fn from_config(cfg: &hw_config::CameraConfig) -> Self {
        let k = &cfg.intrinsics;
        Self {
            width_px: cfg.image.width,
            height_px: cfg.image.height,
            fx: k.fx,
            fy: k.fy,
            cx: k.cx,
            cy: k.cy,
            distortion: Distortion::from_array(k.distortion),
        }
    }

    /// The intrinsic matrix `K` (pixels from normalised homogeneous coordinates).
    pub fn k_matrix(&self) -> Matrix3<f64> {
        Matrix3::new(self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }

    /// Pixels from (already distorted) normalised coordinates.
    pub fn pixel_from_distorted(&self, pd: &Vector2<f64>) -> Point2<f64> {
        Point2::new(self.fx * pd.x + self.cx, self.fy * pd.y + self.cy)
    }

    /// Pixels from undistorted normalised coordinates (applies the distortion).
    pub fn pixel_from_normalized(&self, p: &Vector2<f64>) -> Point2<f64> {
        self.pixel_from_distorted(&self.distortion.distort(p))
    }

    /// Projects a camera-frame point to pixels.
    pub fn project(&self, p_camera: &Point3<f64>) -> Result<Point2<f64>, CameraError> {
        if p_camera.z <= 0.0 || !p_camera.z.is_finite() {
            return Err(CameraError::BehindCamera { z_m: p_camera.z });
        }
        Ok(self.pixel_from_normalized(&Vector2::new(p_camera.x / p_camera.z, p_camera.y / p_camera.z)))
    }

    /// Undistorted normalised coordinates of a pixel.
    pub fn normalized_from_pixel(&self, px: &Point2<f64>) -> Result<Vector2<f64>, CameraError> {
        let pd = Vector2::new((px.x - self.cx) / self.fx, (px.y - self.cy) / self.fy);
        self.distortion.undistort(&pd)
    }

    /// The viewing ray of a pixel in the camera frame, scaled so that `z = 1`.
    pub fn unproject(&self, px: &Point2<f64>) -> Result<Vector3<f64>, CameraError> {
        let n = self.normalized_from_pixel(px)?;
        Ok(Vector3::new(n.x, n.y, 1.0))
    }

    /// Undistorts pixels into pixels of the same camera without distortion (`K · undistort`).
    pub fn undistort_pixel(&self, px: &Point2<f64>) -> Result<Point2<f64>, CameraError> {
        let n = self.normalized_from_pixel(px)?;
        Ok(self.pixel_from_distorted(&n))
    }

    /// The camera of the image after `transform` (see [`ResizeCrop`]).
    pub fn after(&self, transform: &ResizeCrop) -> Self {
        Self {
            width_px: transform.width_px,
            height_px: transform.height_px,
            fx: self.fx * transform.scale_x,
            fy: self.fy * transform.scale_y,
            cx: transform.map_x(self.cx),
            cy: transform.map_y(self.cy),
            distortion: self.distortion,
        }
    }

    /// The camera whose image became this one's by `transform` (the inverse of [`Self::after`]):
    /// `width_px × height_px` is that image's size.
    pub fn before(&self, transform: &ResizeCrop, width_px: u32, height_px: u32) -> Self {
        Self {
            width_px,
            height_px,
            fx: self.fx / transform.scale_x,
            fy: self.fy / transform.scale_y,
            cx: (self.cx + 0.5 + f64::from(transform.crop_x_px)) / transform.scale_x - 0.5,
            cy: (self.cy + 0.5 + f64::from(transform.crop_y_px)) / transform.scale_y - 0.5,
            distortion: self.distortion,
        }
    }

    /// The camera of this camera's image shrunk `k` times by `k × k` block means (pixel centres
    /// map as `u' = (u + ½)/k − ½`).
    pub fn shrunk(&self, k: u32) -> Self {
        let k = f64::from(k.max(1));
        Self {
            width_px: (f64::from(self.width_px) / k).floor().max(1.0) as u32,
            height_px: (f64::from(self.height_px) / k).floor().max(1.0) as u32,
            fx: self.fx / k,
            fy: self.fy / k,
            cx: (self.cx + 0.5) / k - 0.5,
            cy: (self.cy + 0.5) / k - 0.5,
            distortion: self.distortion,
        }
    }

    /// The camera of this camera's image after a video model resized its short side to cover
    /// `target_width × target_height` and centre-cropped it (see
    /// [`ResizeCrop::short_side_center_crop`]).
    pub fn resized_and_center_cropped(&self, target_width: u32, target_height: u32) -> Result<Self, CameraError> {
        Ok(self.after(&ResizeCrop::short_side_center_crop(self.width_px, self.height_px, target_width, target_height)?))
    }
}

/// An image transform made of a resize (to `resized_*`) followed by a crop (offset `crop_*`,
/// size `width_px × height_px`). Pixel centres map as `u' = (u + ½)·scale − ½ − crop`, the
/// convention of `cv2.resize`, PIL and torchvision (half-pixel centres, no corner alignment).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResizeCrop {
    /// Resized width / original width.
    pub scale_x: f64,
    /// Resized height / original height.
    pub scale_y: f64,
    /// Left edge of the crop in the resized image, px.
    pub crop_x_px: u32,
    /// Top edge of the crop in the resized image, px.
    pub crop_y_px: u32,
    /// Output width, px.
    pub width_px: u32,
    /// Output height, px.
    pub height_px: u32,
}

impl ResizeCrop {
    /// Resize so that the image covers `target_width × target_height` with its aspect ratio kept
    /// (the side that is short relative to the target becomes exactly the target size; the other
    /// is rounded to whole pixels), then crop the centre (offset `round((resized − target)/2)`,
    /// as torchvision's `CenterCrop`).
    pub fn short_side_center_crop(
        width_px: u32,
        height_px: u32,
        target_width: u32,
        target_height: u32,
    ) -> Result<Self, CameraError> {
        let (w, h) = (f64::from(width_px), f64::from(height_px));
        let (tw, th) = (f64::from(target_width), f64::from(target_height));
        let s = (tw / w).max(th / h);
        // The covering side is exact; the other side rounds.
        let (rw, rh) = if tw / w >= th / h {
            (target_width, (h * s).round() as u32)
        } else {
            ((w * s).round() as u32, target_height)
        };
        if target_width == 0 || target_height == 0 || rw < target_width || rh < target_height {
            return Err(CameraError::InvalidCrop {
                target_width,
                target_height,
                resized_width: rw,
                resized_height: rh,
            });
        }
        Ok(Self {
            scale_x: f64::from(rw) / w,
            scale_y: f64::from(rh) / h,
            crop_x_px: ((f64::from(rw - target_width)) / 2.0).round() as u32,
            crop_y_px: ((f64::from(rh - target_height)) / 2.0).round() as u32,
            width_px: target_width,
            height_px: target_height,
        })
    }

    /// Where an original x coordinate lands, px.
    pub fn map_x(&self, u: f64) -> f64 {
        (u + 0.5) * self.scale_x - 0.5 - f64::from(self.crop_x_px)
    }

    /// Where an original y coordinate lands, px.
    pub fn map_y(&self, v: f64) -> f64 {
        (v + 0.5) * self.scale_y - 0.5 - f64::from(self.crop_y_px)
    }

    /// Where an original pixel lands.
    pub fn map(&self, p: &Point2<f64>) -> Point2<f64> {
        Point2::new(self.map_x(p.x), self.map_y(p.y))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn distorted_camera() -> Camera {
        Camera {
            width_px: 1920,
            height_px: 1080,
            fx: 1400.0,
            fy: 1390.0,
            cx: 955.0,
            cy: 545.0,
            distortion: Distortion { k1: -0.28, k2: 0.09, p1: 0.0012, p2: -0.0007, k3: -0.01 },
        }
    }

    #[test]
    fn project_unproject_round_trip_is_exact() {
        let cam = distorted_camera();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for _ in 0..1000 {
            let p = Point3::new(rng.random_range(-1.0..1.0), rng.random_range(-0.6..0.6), rng.random_range(1.0..5.0));
            let px = cam.project(&p).unwrap();
            let ray = cam.unproject(&px).unwrap();
            assert!((ray.x - p.x / p.z).abs() < 1e-9 && (ray.y - p.y / p.z).abs() < 1e-9, "{p} {ray}");
        }
    }

    #[test]
    fn distortion_jacobian_matches_differences() {
        let d = distorted_camera().distortion;
        let p = Vector2::new(0.3, -0.2);
        let j = d.distort_jacobian(&p);
        let h = 1e-7;
        for k in 0..2 {
            let mut e = Vector2::zeros();
            e[k] = h;
            let col = (d.distort(&(p + e)) - d.distort(&(p - e))) / (2.0 * h);
            assert!((col - j.column(k)).norm() < 1e-7);
        }
    }

    #[test]
    fn behind_camera_is_an_error() {
        let cam = Camera::pinhole(640, 480, 500.0, 500.0, 320.0, 240.0);
        assert_eq!(cam.project(&Point3::new(0.0, 0.0, -1.0)), Err(CameraError::BehindCamera { z_m: -1.0 }));
    }

    #[test]
    fn undistort_reports_non_convergence() {
        // Non-finite input never converges (and must not loop or return garbage).
        let d = Distortion { k1: -0.3, k2: 0.0, p1: 0.0, p2: 0.0, k3: 0.0 };
        let r = d.undistort(&Vector2::new(f64::NAN, 0.1));
        assert!(matches!(r, Err(CameraError::UndistortNotConverged { iterations: 50, .. })), "{r:?}");
        // Past the radius where r(1 + k1 r²) turns back, Newton walks off and is reported.
        let r = d.undistort(&Vector2::new(1e6, 1e6));
        assert!(r.is_err() || (d.distort(&r.clone().unwrap()) - Vector2::new(1e6, 1e6)).norm() < 1e-6, "{r:?}");
    }

    #[test]
    fn intrinsics_follow_resize_and_center_crop() {
        // A 4032x3024 phone photo to the video model's 1280x704: scale 1280/4032, height 960,
        // crop 128 rows from the top.
        let cam = Camera { width_px: 4032, height_px: 3024, fx: 3000.0, fy: 3000.0, cx: 2016.0, cy: 1512.0, ..distorted_camera() };
        let t = ResizeCrop::short_side_center_crop(4032, 3024, 1280, 704).unwrap();
        assert_eq!((t.width_px, t.height_px, t.crop_x_px, t.crop_y_px), (1280, 704, 0, 128));
        let out = cam.after(&t);
        assert!((out.fx - 3000.0 * 1280.0 / 4032.0).abs() < 1e-9);
        assert!((out.cy - ((1512.0 + 0.5) * 960.0 / 3024.0 - 0.5 - 128.0)).abs() < 1e-9);
        // Projecting with the new camera equals projecting with the old and mapping the pixel.
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        for _ in 0..200 {
            let p = Point3::new(rng.random_range(-1.0..1.0), rng.random_range(-0.7..0.7), rng.random_range(1.0..5.0));
            let a = t.map(&cam.project(&p).unwrap());
            let b = out.project(&p).unwrap();
            assert!((a - b).norm() < 1e-9, "{a} {b}");
        }
        // And back: the photo's camera from the dream's.
        let back = out.before(&t, 4032, 3024);
        assert_eq!((back.width_px, back.height_px), (4032, 3024));
        for (a, b) in [(back.fx, cam.fx), (back.fy, cam.fy), (back.cx, cam.cx), (back.cy, cam.cy)] {
            assert!((a - b).abs() < 1e-9, "{back:?}");
        }
        // 2 × 2 block means: the pixel centre (u + ½)/2 − ½; a last odd column left out.
        let half = Camera { width_px: 1281, ..out }.shrunk(2);
        assert_eq!((half.width_px, half.height_px), (640, 352));
        assert!((half.fx - out.fx / 2.0).abs() < 1e-12 && (half.cx - ((out.cx + 0.5) / 2.0 - 0.5)).abs() < 1e-12);
        // Portrait input: the width is the covering side.
        let t = ResizeCrop::short_side_center_crop(1080, 1920, 1280, 704).unwrap();
        assert_eq!((t.scale_x, t.crop_y_px), (1280.0 / 1080.0, (2276 - 704) / 2));
        assert_eq!(cam.resized_and_center_cropped(1280, 704).unwrap(), out);
        assert!(matches!(ResizeCrop::short_side_center_crop(10, 10, 0, 5), Err(CameraError::InvalidCrop { .. })));
    }

    #[test]
    fn from_config_copies_every_field() {
        let cfg = hw_config::CameraConfig::from_toml_str(hw_config::profiles::CAMERA_ELEVATED_1280X704, "c.toml").unwrap();
        let cam = Camera::from_config(&cfg);
        assert_eq!((cam.width_px, cam.height_px), (cfg.image.width, cfg.image.height));
        assert_eq!([cam.fx, cam.fy, cam.cx, cam.cy], [cfg.intrinsics.fx, cfg.intrinsics.fy, cfg.intrinsics.cx, cfg.intrinsics.cy]);
        assert_eq!(cam.distortion.to_array(), cfg.intrinsics.distortion);
    }
}
