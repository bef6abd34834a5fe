//! Metric camera pose from a ground-plane homography.
//!
//! For ground points `(x, y, 0)` of the plan frame and a pinhole camera `K` (undistorted pixels),
//! `p ~ K [r₁ r₂ t] (x, y, 1)ᵀ` where `[r₁ r₂ r₃ | t] = camera_from_plan`. So given
//! `H_pixel_from_plan` (metric, because the first camera's height fixes the plan frame's scale),
//! `M = K⁻¹ H` is `λ [r₁ r₂ t]`: `λ` from the column norms, its sign from a ground point's
//! depth being positive, `R` the nearest rotation to `[m₁ m₂ m₁×m₂]` (SVD), `t = m₃`. No
//! four-fold ambiguity as in the general decomposition: the plane's normal and distance in the
//! first camera are known from the mount.
//!
//! [`refine_pose`] then minimises the reprojection error of the ground points (pixels) over the
//! six pose parameters with Levenberg–Marquardt.

// `!(x > limit)` is deliberate: it rejects NaN along with the out-of-range values.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use nalgebra::{Isometry3, Matrix3, Point2, Point3, Rotation3, Translation3, UnitQuaternion, Vector3, Vector6};

use crate::geometry::lm::{levenberg_marquardt, LmConfig};

/// `H_pixel_from_plan = K [r₁ r₂ t]` of a camera pose (maps ground `(x, y, 1)` to pixels).
pub fn ground_homography(k: &Matrix3<f64>, camera_from_plan: &Isometry3<f64>) -> Matrix3<f64> {
    let r = camera_from_plan.rotation.to_rotation_matrix();
    let t = camera_from_plan.translation.vector;
    let m = Matrix3::from_columns(&[r.matrix().column(0).into_owned(), r.matrix().column(1).into_owned(), t]);
    k * m
}

/// `camera_from_plan` from `H_pixel_from_plan` (see the module doc); `sample` is a ground point
/// `(x, y)` known to be in front of the camera (e.g. the centroid of the tracked ground points).
/// `None` when `K` or `H` is singular.
pub fn pose_from_ground_homography(k: &Matrix3<f64>, h_pixel_from_plan: &Matrix3<f64>, sample: &Point2<f64>) -> Option<Isometry3<f64>> {
    let k_inv = k.try_inverse()?;
    let mut m = k_inv * h_pixel_from_plan;
    let n1 = m.column(0).norm();
    let n2 = m.column(1).norm();
    let lambda = 0.5 * (n1 + n2);
    if !(lambda > 0.0) || !lambda.is_finite() {
        return None;
    }
    m /= lambda;
    if (m * Vector3::new(sample.x, sample.y, 1.0)).z < 0.0 {
        m = -m;
    }
    let r1 = m.column(0).into_owned();
    let r2 = m.column(1).into_owned();
    let r3 = r1.cross(&r2);
    let approx = Matrix3::from_columns(&[r1, r2, r3]);
    let svd = approx.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let mut r = u * vt;
    if r.determinant() < 0.0 {
        let mut u2 = u;
        u2.column_mut(2).neg_mut();
        r = u2 * vt;
    }
    let t = m.column(2).into_owned();
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    Some(Isometry3::from_parts(Translation3::from(t), rot))
}

/// RMS reprojection error, px, of ground points `(x, y, 0)` against undistorted pixels.
pub fn reprojection_rms(k: &Matrix3<f64>, camera_from_plan: &Isometry3<f64>, ground: &[Point2<f64>], pixels: &[Point2<f64>]) -> f64 {
    let mut s = 0.0;
    for (g, p) in ground.iter().zip(pixels) {
        let c = camera_from_plan * Point3::new(g.x, g.y, 0.0);
        if c.z <= 0.0 {
            return f64::INFINITY;
        }
        let u = k[(0, 0)] * c.x / c.z + k[(0, 2)];
        let v = k[(1, 1)] * c.y / c.z + k[(1, 2)];
        s += (u - p.x).powi(2) + (v - p.y).powi(2);
    }
    (s / ground.len().max(1) as f64).sqrt()
}

fn perturb(base: &Isometry3<f64>, x: &Vector6<f64>) -> Isometry3<f64> {
    let dr = UnitQuaternion::from_scaled_axis(Vector3::new(x[0], x[1], x[2]));
    Isometry3::from_parts(Translation3::from(base.translation.vector + Vector3::new(x[3], x[4], x[5])), dr * base.rotation)
}

/// Refines `camera_from_plan` on ground points ↔ undistorted pixels by Levenberg–Marquardt over
/// a rotation-vector and translation increment. Returns the input when it cannot improve it.
pub fn refine_pose(
    k: &Matrix3<f64>,
    camera_from_plan: &Isometry3<f64>,
    ground: &[Point2<f64>],
    pixels: &[Point2<f64>],
    cfg: &LmConfig,
) -> Isometry3<f64> {
    if ground.len() < 4 || ground.len() != pixels.len() {
        return *camera_from_plan;
    }
    let (fx, fy, cx, cy) = (k[(0, 0)], k[(1, 1)], k[(0, 2)], k[(1, 2)]);
    let residuals = |x: &Vector6<f64>, r: &mut [f64]| {
        let pose = perturb(camera_from_plan, x);
        for (i, (g, p)) in ground.iter().zip(pixels).enumerate() {
            let c = pose * Point3::new(g.x, g.y, 0.0);
            if c.z <= 1e-9 {
                return false;
            }
            r[2 * i] = fx * c.x / c.z + cx - p.x;
            r[2 * i + 1] = fy * c.y / c.z + cy - p.y;
        }
        true
    };
    match levenberg_marquardt(Vector6::zeros(), 2 * ground.len(), residuals, cfg) {
        Some(out) if out.cost <= out.initial_cost => perturb(camera_from_plan, &out.params),
        _ => *camera_from_plan,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::plan_frame::GroundPlane;

    #[test]
    fn decomposition_inverts_the_ground_homography() {
        let k = Matrix3::new(1005.0, 0.0, 640.0, 0.0, 1005.0, 352.0, 0.0, 0.0, 1.0);
        let first = GroundPlane::from_mount(1.6, 35f64.to_radians(), 0.0).unwrap().camera_from_plan;
        // A moved camera: 0.3 m forward, 0.2 m left, 0.1 m lower, panned 8°, rolled 2°.
        let motion = Isometry3::from_parts(
            Translation3::new(0.3, 0.2, -0.1),
            UnitQuaternion::from_euler_angles(0.03, -0.02, 0.14),
        );
        let truth = first * motion;
        for scale in [1.0, -3.7] {
            let h = ground_homography(&k, &truth) * scale;
            let got = pose_from_ground_homography(&k, &h, &Point2::new(3.0, 0.0)).unwrap();
            assert!((got.translation.vector - truth.translation.vector).norm() < 1e-9);
            assert!(got.rotation.angle_to(&truth.rotation) < 1e-9);
        }
        // Refinement from a perturbed start converges back.
        let ground: Vec<Point2<f64>> = (0..30).map(|i| Point2::new(2.0 + 0.1 * i as f64, -1.0 + 0.07 * i as f64 * (i % 3) as f64)).collect();
        let pixels: Vec<Point2<f64>> = ground
            .iter()
            .map(|g| {
                let c = truth * Point3::new(g.x, g.y, 0.0);
                Point2::new(1005.0 * c.x / c.z + 640.0, 1005.0 * c.y / c.z + 352.0)
            })
            .collect();
        let start = perturb(&truth, &Vector6::new(0.01, -0.01, 0.005, 0.02, -0.01, 0.01));
        assert!(reprojection_rms(&k, &start, &ground, &pixels) > 1.0);
        let refined = refine_pose(&k, &start, &ground, &pixels, &LmConfig::default());
        assert!(reprojection_rms(&k, &refined, &ground, &pixels) < 1e-6);
        assert!((refined.translation.vector - truth.translation.vector).norm() < 1e-6);
    }
}
