//! The plan frame (`shared_types::geometry`, the README's "Frames and units") and the ground plane seen from the first camera.
//!
//! **Plan frame**: origin on the ground directly below the first camera's optical centre, +x along
//! the optical axis projected onto the ground, +y to its left, +z up; metres. The camera sits at
//! `(0, 0, height_m)`.
//!
//! **Mount angles** (from the camera file): `pitch` is the downward tilt of the optical axis below
//! horizontal; `roll` rotates the camera about its optical axis, positive clockwise as seen from
//! behind the camera (the photographer's view), i.e. a positive right-handed rotation about the
//! camera's +z: the image's +x axis turns towards its +y (down), so the scene appears rotated
//! counter-clockwise in the image. Pitch `π/2` (looking straight down) keeps the same formula: the
//! plan +x is then the image's "up" direction.
//!
//! `R_plan_from_camera = R0(pitch) · Rz(roll)` with the columns of `R0` being the camera axes in the
//! plan frame: `x_cam = (0, −1, 0)`, `y_cam = (−sin p, 0, −cos p)`, `z_cam = (cos p, 0, −sin p)`.

use nalgebra::{Isometry3, Matrix3, Point2, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

use super::camera::{Camera, CameraError};

/// Errors of the plan-frame operations.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanFrameError {
    /// The pixel's ray does not go down to the plane (it points at or above the horizon).
    #[error("the ray of pixel ({u_px}, {v_px}) does not reach the plane z = {plane_z_m} m (ray z component {ray_dz})")]
    RayMissesPlane {
        /// Pixel x.
        u_px: f64,
        /// Pixel y.
        v_px: f64,
        /// Plane height, m.
        plane_z_m: f64,
        /// The ray direction's z in the plan frame (unit ray).
        ray_dz: f64,
    },
    /// The mount puts the camera on or below the plane.
    #[error("camera height must be > 0 m, got {height_m}")]
    InvalidHeight {
        /// The height, m.
        height_m: f64,
    },
    /// A camera-model failure (undistortion, point behind the camera).
    #[error(transparent)]
    Camera(#[from] CameraError),
}

/// The rigid transform between the first camera and the plan frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundPlane {
    /// Maps plan-frame points (m) to camera-frame points (m).
    pub camera_from_plan: Isometry3<f64>,
    /// Maps camera-frame points (m) to plan-frame points (m); the inverse of `camera_from_plan`.
    pub plan_from_camera: Isometry3<f64>,
    /// Height of the optical centre above the ground, m.
    pub height_m: f64,
}

impl GroundPlane {
    /// From a mount: optical centre `height_m` above the ground, `pitch_rad` below horizontal,
    /// `roll_rad` about the optical axis (conventions in the module doc).
    pub fn from_mount(height_m: f64, pitch_rad: f64, roll_rad: f64) -> Result<Self, PlanFrameError> {
        if !(height_m > 0.0) || !height_m.is_finite() {
            return Err(PlanFrameError::InvalidHeight { height_m });
        }
        let (sp, cp) = pitch_rad.sin_cos();
        let r0 = Matrix3::new(
            0.0, -sp, cp, //
            -1.0, 0.0, 0.0, //
            0.0, -cp, -sp,
        );
        let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), roll_rad);
        let r = Rotation3::from_matrix_unchecked(r0) * rz;
        let plan_from_camera =
            Isometry3::from_parts(Translation3::new(0.0, 0.0, height_m), UnitQuaternion::from_rotation_matrix(&r));
        Ok(Self { camera_from_plan: plan_from_camera.inverse(), plan_from_camera, height_m })
    }

    /// From a camera file's mount (degrees there, radians here).
    pub fn from_config(cfg: &hw_config::CameraConfig) -> Result<Self, PlanFrameError> {
        Self::from_mount(cfg.mount.height_m, cfg.mount.pitch_deg.to_radians(), cfg.mount.roll_deg.to_radians())
    }

    /// Where a pixel's viewing ray meets the horizontal plane `z = plane_z_m` (plan frame).
    pub fn intersect_plane(&self, camera: &Camera, px: &Point2<f64>, plane_z_m: f64) -> Result<Point3<f64>, PlanFrameError> {
        let ray_camera = camera.unproject(px)?;
        let d = self.plan_from_camera.rotation * ray_camera;
        let origin = self.plan_from_camera.translation.vector;
        let dz_unit = d.z / d.norm();
        // The plane must lie ahead along the ray: (plane_z − origin_z) / d_z > 0.
        let t = (plane_z_m - origin.z) / d.z;
        if !(t > 0.0) || !t.is_finite() || dz_unit.abs() < 1e-12 {
            return Err(PlanFrameError::RayMissesPlane { u_px: px.x, v_px: px.y, plane_z_m, ray_dz: dz_unit });
        }
        Ok(Point3::from(origin + d * t))
    }

    /// Where a pixel's viewing ray meets the ground (`z = 0`).
    pub fn ground_from_pixel(&self, camera: &Camera, px: &Point2<f64>) -> Result<Point3<f64>, PlanFrameError> {
        self.intersect_plane(camera, px, 0.0)
    }

    /// Projects a plan-frame point into the first camera's image.
    pub fn pixel_from_plan(&self, camera: &Camera, p_plan: &Point3<f64>) -> Result<Point2<f64>, PlanFrameError> {
        Ok(camera.project(&(self.camera_from_plan * p_plan))?)
    }

    /// Projects a ground point `(x_m, y_m, 0)` into the first camera's image.
    pub fn pixel_from_ground(&self, camera: &Camera, x_m: f64, y_m: f64) -> Result<Point2<f64>, PlanFrameError> {
        self.pixel_from_plan(camera, &Point3::new(x_m, y_m, 0.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn cam() -> Camera {
        Camera {
            distortion: super::super::camera::Distortion { k1: -0.1, k2: 0.01, p1: 0.0005, p2: 0.0002, k3: 0.0 },
            ..Camera::pinhole(1280, 704, 1000.0, 1000.0, 640.0, 352.0)
        }
    }

    #[test]
    fn axes_follow_the_design_definition() {
        let pf = GroundPlane::from_mount(1.6, 30f64.to_radians(), 0.0).unwrap();
        // Camera centre directly above the origin.
        let c = pf.plan_from_camera * Point3::origin();
        assert!((c - Point3::new(0.0, 0.0, 1.6)).norm() < 1e-12);
        // Optical axis points forward (+x) and 30° down.
        let z = pf.plan_from_camera.rotation * Vector3::z();
        assert!((z - Vector3::new(30f64.to_radians().cos(), 0.0, -30f64.to_radians().sin())).norm() < 1e-12);
        // Image right is plan −y (plan +y is to the left).
        let x = pf.plan_from_camera.rotation * Vector3::x();
        assert!((x - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-12);
        // The principal point's ray hits the ground at h / tan(pitch) ahead.
        let p = pf.ground_from_pixel(&Camera::pinhole(1280, 704, 1000.0, 1000.0, 640.0, 352.0), &Point2::new(640.0, 352.0)).unwrap();
        assert!((p - Point3::new(1.6 / 30f64.to_radians().tan(), 0.0, 0.0)).norm() < 1e-12, "{p}");
        // A point to the left of the axis appears on the image's left.
        let px = pf.pixel_from_ground(&cam(), 3.0, 0.5).unwrap();
        assert!(px.x < 640.0);
    }

    #[test]
    fn roll_keeps_optical_axis_and_turns_image_x_down() {
        let pf = GroundPlane::from_mount(2.0, 0.4, 0.2).unwrap();
        let z = pf.plan_from_camera.rotation * Vector3::z();
        assert!((z - Vector3::new(0.4f64.cos(), 0.0, -0.4f64.sin())).norm() < 1e-12);
        // Positive roll: the camera's x axis tilts towards the ground.
        let x = pf.plan_from_camera.rotation * Vector3::x();
        assert!(x.z < 0.0 && (x.z - (-0.2f64.sin() * 0.4f64.cos())).abs() < 1e-12, "{x}");
    }

    #[test]
    fn ground_round_trip_is_exact() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..50 {
            let pf = GroundPlane::from_mount(rng.random_range(0.5..3.0), rng.random_range(0.2..1.4), rng.random_range(-0.3..0.3)).unwrap();
            for _ in 0..20 {
                let g = Point3::new(rng.random_range(1.0..6.0), rng.random_range(-1.0..1.0), 0.0);
                let Ok(px) = pf.pixel_from_plan(&cam(), &g) else { continue };
                let back = pf.ground_from_pixel(&cam(), &px).unwrap();
                assert!((back - g).norm() < 1e-9, "{g} {back}");
                let top = Point3::new(g.x, g.y, 0.3);
                if let Ok(px) = pf.pixel_from_plan(&cam(), &top) {
                    let back = pf.intersect_plane(&cam(), &px, 0.3).unwrap();
                    assert!((back - top).norm() < 1e-9);
                }
            }
        }
    }

    #[test]
    fn rays_above_the_horizon_miss() {
        let pf = GroundPlane::from_mount(1.6, 0.1, 0.0).unwrap();
        let r = pf.ground_from_pixel(&Camera::pinhole(1280, 704, 1000.0, 1000.0, 640.0, 352.0), &Point2::new(640.0, 0.0));
        assert!(matches!(r, Err(PlanFrameError::RayMissesPlane { v_px: 0.0, .. })), "{r:?}");
        assert_eq!(GroundPlane::from_mount(0.0, 0.1, 0.0), Err(PlanFrameError::InvalidHeight { height_m: 0.0 }));
    }
}
