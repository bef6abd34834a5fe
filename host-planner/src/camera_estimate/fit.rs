//! The mount fit: camera height, pitch and roll, jointly with the robot's ground pose and the
//! marker's, by Levenberg–Marquardt on pixel residuals.
//!
//! Parameters (plan frame of the estimated mount; m and rad): `[height, pitch, roll]`, then the
//! robot's `[x, y, yaw]` when the robot is used, then the marker's `[x, y, yaw]` (its centre and
//! the direction of its first corner) when a marker is. Residuals, each divided by its σ:
//! * the robot: the model silhouette's support function (the robot file's outline, or its box,
//!   projected) minus the measured one at [`super::silhouette::DIRECTIONS`] directions
//!   ([`SILHOUETTE_SIGMA_PX`]);
//! * the marker: its four projected corners minus the detected ones ([`CORNER_SIGMA_PX`]);
//! * priors: the roll about 0 with [`ROLL_PRIOR_SIGMA_RAD`] when no marker fixes it; a given height
//!   with σ = [`KNOWN_HEIGHT_REL_SIGMA`] of it.
//!
//! The covariance is `(JᵀJ)⁻¹` of the whitened residuals, scaled up by the reduced χ² when the
//! residuals are larger than their σ says (never down). With both the robot and a marker, each
//! group's σ is then raised to its own residual RMS and the fit repeated ([`reweighted_fit`]): a
//! robot file that describes its robot only to a pixel or two must not pull the marker's
//! sub-pixel corners off.

use nalgebra::{DMatrix, Point2, Point3, SMatrix, SVector};

use crate::geometry::lm::{minimize, LeastSquares, LmConfig};
use crate::geometry::{BodyBox, Camera, GroundPlane, GroundPose};

use super::silhouette::{support_of_points, DIRECTIONS};

/// σ of one support-function value of the silhouette, px.
pub const SILHOUETTE_SIGMA_PX: f64 = 1.5;
/// σ of a marker corner, px.
pub const CORNER_SIGMA_PX: f64 = 0.2;
/// σ of the roll prior (about 0) when only the robot is seen, rad (10°).
pub const ROLL_PRIOR_SIGMA_RAD: f64 = 0.174_532_925_199_432_95;
/// σ of a given height, as a fraction of it.
pub const KNOWN_HEIGHT_REL_SIGMA: f64 = 1e-3;

/// The marker as the fit sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerObservation {
    /// Detected corners, px, in hull order.
    pub corners: [Point2<f64>; 4],
    /// Side length, m.
    pub side_m: f64,
    /// +1 when the corners go counter-clockwise on the ground (seen from above), −1 otherwise.
    pub winding: f64,
}

/// What the fit is given.
pub struct MountProblem<'a> {
    /// The camera (intrinsics).
    pub camera: &'a Camera,
    /// The robot's shape and its silhouette's support function.
    pub robot: Option<(&'a BodyBox, [f64; DIRECTIONS])>,
    /// The marker.
    pub marker: Option<MarkerObservation>,
    /// A given height, m.
    pub known_height_m: Option<f64>,
    /// σ of the silhouette's support values, px ([`SILHOUETTE_SIGMA_PX`] unless reweighted).
    pub silhouette_sigma_px: f64,
    /// σ of the marker's corners, px ([`CORNER_SIGMA_PX`] unless reweighted).
    pub corner_sigma_px: f64,
}

impl MountProblem<'_> {
    /// Index of the robot's parameters.
    pub const ROBOT: usize = 3;

    /// Index of the marker's parameters.
    pub fn marker_index(&self) -> usize {
        if self.robot.is_some() { 6 } else { 3 }
    }

    /// The parameter count.
    pub fn params(&self) -> usize {
        3 + 3 * usize::from(self.robot.is_some()) + 3 * usize::from(self.marker.is_some())
    }

    fn count(&self) -> usize {
        DIRECTIONS * usize::from(self.robot.is_some()) + 8 * usize::from(self.marker.is_some()) + usize::from(self.marker.is_none()) + usize::from(self.known_height_m.is_some())
    }

    /// The model silhouette's support function for a mount and robot pose (`None` if a point is
    /// behind the camera).
    pub fn model_support(&self, plane: &GroundPlane, body: &BodyBox, pose: &GroundPose) -> Option<[f64; DIRECTIONS]> {
        let pts: Option<Vec<(f64, f64)>> = body.vertices_plan(pose).iter().map(|p| plane.pixel_from_plan(self.camera, p).ok().map(|q| (q.x, q.y))).collect();
        Some(support_of_points(pts?.into_iter()))
    }

    /// The marker's model corners on the ground for `(x, y, yaw)`, m.
    pub fn marker_corners(m: &MarkerObservation, x: f64, y: f64, yaw: f64) -> [Point3<f64>; 4] {
        let r = m.side_m / std::f64::consts::SQRT_2;
        std::array::from_fn(|j| {
            let a = yaw + m.winding * j as f64 * std::f64::consts::FRAC_PI_2;
            Point3::new(x + r * a.cos(), y + r * a.sin(), 0.0)
        })
    }

    /// Fills the residuals for parameters `x`; `false` outside the domain.
    fn fill(&self, x: &[f64], out: &mut [f64]) -> bool {
        let Ok(plane) = GroundPlane::from_mount(x[0], x[1], x[2]) else { return false };
        let mut i = 0;
        if let Some((body, measured)) = &self.robot {
            let pose = GroundPose { x_m: x[3], y_m: x[4], yaw_rad: x[5] };
            let Some(model) = self.model_support(&plane, body, &pose) else { return false };
            for k in 0..DIRECTIONS {
                out[i] = (model[k] - measured[k]) / self.silhouette_sigma_px;
                i += 1;
            }
        }
        if let Some(m) = &self.marker {
            let o = self.marker_index();
            for (j, c) in Self::marker_corners(m, x[o], x[o + 1], x[o + 2]).iter().enumerate() {
                let Ok(p) = plane.pixel_from_plan(self.camera, c) else { return false };
                out[i] = (p.x - m.corners[j].x) / self.corner_sigma_px;
                out[i + 1] = (p.y - m.corners[j].y) / self.corner_sigma_px;
                i += 2;
            }
        } else {
            out[i] = x[2] / ROLL_PRIOR_SIGMA_RAD;
            i += 1;
        }
        if let Some(h) = self.known_height_m {
            out[i] = (x[0] - h) / (KNOWN_HEIGHT_REL_SIGMA * h);
        }
        true
    }

    /// The RMS of the robot's and of the marker's residuals at `x`, px (`None` for what is not
    /// used, or outside the domain).
    pub fn group_rms_px(&self, x: &[f64]) -> (Option<f64>, Option<f64>) {
        let Some(r) = self.residuals_at(x) else { return (None, None) };
        let rms = |s: &[f64], sigma: f64| (s.iter().map(|v| v * v).sum::<f64>() / s.len().max(1) as f64).sqrt() * sigma;
        let n = if self.robot.is_some() { DIRECTIONS } else { 0 };
        let robot = self.robot.is_some().then(|| rms(&r[..n], self.silhouette_sigma_px));
        let marker = self.marker.is_some().then(|| rms(&r[n..n + 8], self.corner_sigma_px));
        (robot, marker)
    }

    /// The residuals at `x` (whitened), or `None` outside the domain.
    pub fn residuals_at(&self, x: &[f64]) -> Option<Vec<f64>> {
        let mut r = vec![0.0; self.count()];
        self.fill(x, &mut r).then_some(r)
    }
}

impl<const P: usize> LeastSquares<P> for MountProblem<'_> {
    fn len(&self) -> usize {
        self.count()
    }
    fn residuals(&mut self, x: &SVector<f64, P>, r: &mut [f64]) -> bool {
        self.fill(x.as_slice(), r)
    }
}

/// A finished fit.
#[derive(Debug, Clone, PartialEq)]
pub struct FitResult {
    /// The parameters.
    pub params: Vec<f64>,
    /// Their covariance (scaled by the reduced χ² when above 1).
    pub covariance: DMatrix<f64>,
    /// `½‖r‖²` of the whitened residuals.
    pub cost: f64,
}

fn solve<const P: usize>(problem: &mut MountProblem<'_>, starts: &[Vec<f64>], cfg: &LmConfig) -> Option<FitResult> {
    let mut best: Option<crate::geometry::lm::LmOutcome<P>> = None;
    for s in starts {
        let x0 = SVector::<f64, P>::from_iterator(s.iter().copied());
        if let Some(out) = minimize(problem, x0, cfg)
            && best.as_ref().is_none_or(|b| out.cost < b.cost)
        {
            best = Some(out);
        }
    }
    let best = best?;
    let m = LeastSquares::<P>::len(problem);
    let info: SMatrix<f64, P, P> = best.information;
    let inv = info.try_inverse()?;
    let dof = m.saturating_sub(P);
    let scale = if dof > 0 { (2.0 * best.cost / dof as f64).max(1.0) } else { 1.0 };
    let covariance = DMatrix::from_iterator(P, P, inv.iter().map(|v| v * scale));
    Some(FitResult { params: best.params.as_slice().to_vec(), covariance, cost: best.cost })
}

/// Fits from each start (each of [`MountProblem::params`] values); the lowest cost wins. `None`
/// when no start converges or the information matrix is singular.
pub fn fit(problem: &mut MountProblem<'_>, starts: &[Vec<f64>]) -> Option<FitResult> {
    let cfg = LmConfig { max_iterations: 200, ..LmConfig::default() };
    if starts.iter().any(|s| s.len() != problem.params()) {
        return None;
    }
    match problem.params() {
        3 => solve::<3>(problem, starts, &cfg),
        6 => solve::<6>(problem, starts, &cfg),
        9 => solve::<9>(problem, starts, &cfg),
        _ => None,
    }
}

/// [`fit`], then, when both the robot and a marker are used, each group's σ raised to its
/// residual RMS and the fit repeated from the solution (twice).
pub fn reweighted_fit(problem: &mut MountProblem<'_>, starts: &[Vec<f64>]) -> Option<FitResult> {
    let mut result = fit(problem, starts)?;
    if problem.robot.is_none() || problem.marker.is_none() {
        return Some(result);
    }
    for _ in 0..2 {
        let (Some(robot), Some(marker)) = problem.group_rms_px(&result.params) else { break };
        problem.silhouette_sigma_px = robot.max(SILHOUETTE_SIGMA_PX);
        problem.corner_sigma_px = marker.max(CORNER_SIGMA_PX);
        result = fit(problem, std::slice::from_ref(&result.params))?;
    }
    Some(result)
}

/// The 1σ ground-position error (m, RMS of the 2-D error) that a mount covariance `cov`
/// (`[height, pitch, roll]`, m and rad) causes at the ground point seen at pixel `px`.
pub fn ground_sigma_m(camera: &Camera, mount: [f64; 3], cov: &SMatrix<f64, 3, 3>, px: &Point2<f64>) -> Option<f64> {
    let at = |m: [f64; 3]| GroundPlane::from_mount(m[0], m[1], m[2]).ok()?.ground_from_pixel(camera, px).ok();
    let g0 = at(mount)?;
    let mut j = SMatrix::<f64, 2, 3>::zeros();
    for k in 0..3 {
        let h = if k == 0 { 1e-5 * mount[0].max(0.1) } else { 1e-6 };
        let mut m = mount;
        m[k] += h;
        let g = at(m)?;
        j[(0, k)] = (g.x - g0.x) / h;
        j[(1, k)] = (g.y - g0.y) / h;
    }
    let c = j * cov * j.transpose();
    Some((c[(0, 0)] + c[(1, 1)]).max(0.0).sqrt())
}
