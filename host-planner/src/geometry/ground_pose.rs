//! The ground-constrained robot pose: `(x, y, yaw)` of a box-shaped robot standing on the ground
//! of the plan frame, such that the image bounding box of its 3-D body box matches a detection.
//!
//! In: the first camera ([`Camera`], pixels) and its [`GroundPlane`], the robot's body box (metres,
//! robot frame x forward, y left, z up; bottom `base_height_m` above the ground) and a detection
//! box (pixels). Out: [`GroundPose`] in the plan frame (m, rad; yaw from plan +x towards +y) with a
//! 3×3 covariance for the filter.
//!
//! The fit is Levenberg–Marquardt over the three unknowns on the four box-edge residuals
//! (pixels, divided by the detector's σ), from several yaw starts; an optional yaw prior (e.g. the
//! direction of motion) adds a residual `wrap(yaw − prior)/σ_prior`. The shape is the robot's
//! convex outline when its robot file gives one (the hull of its meshes, `body.outline_m`), else
//! the body box, or for a robot with a ground [`ContactRect`] (a quadruped's feet) the hull of the
//! box's top face and the footprint ([`BodyBox`] says why). The body box is symmetric
//! under `yaw + π` (up to a footprint offset), so without a prior its yaw is reported in
//! `[−π/2, π/2)`; an outline need not be, so its starts cover the whole circle and its yaw is
//! reported in `(−π, π]`. A bounding box also barely constrains yaw near the symmetric views,
//! which the covariance shows.
//!
//! [`ippe_bbox_position`] is the paper's estimator for comparison: IPPE on the four box corners
//! taken as a camera-facing rectangle of the robot's size.

use std::sync::Arc;

use nalgebra::{DMatrix, Isometry3, Matrix2, Matrix3, Point2, Point3, SVector, Vector3};

use super::camera::Camera;
use super::ippe::{solve_ippe, IppeError};
use super::lm::{minimize, LeastSquares, LmConfig};
use super::plan_frame::{GroundPlane, PlanFrameError};

/// Errors of the ground fit.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GroundPoseError {
    /// The detection box is empty or not finite.
    #[error("invalid detection box: u {u_min_px}..{u_max_px}, v {v_min_px}..{v_max_px}")]
    InvalidBox {
        /// Left, px.
        u_min_px: f64,
        /// Top, px.
        v_min_px: f64,
        /// Right, px.
        u_max_px: f64,
        /// Bottom, px.
        v_max_px: f64,
    },
    /// The body box has a non-positive dimension.
    #[error("invalid body box: {length_m} x {width_m} x {height_m} m")]
    InvalidBody {
        /// Length, m.
        length_m: f64,
        /// Width, m.
        width_m: f64,
        /// Height, m.
        height_m: f64,
    },
    /// No start converged to a pose with the whole body in front of the camera.
    #[error("no yaw start converged ({starts} tried)")]
    NoConvergence {
        /// Starts tried.
        starts: usize,
    },
    /// The box's bottom-centre ray does not reach the ground (no initial position).
    #[error(transparent)]
    GroundPlane(#[from] PlanFrameError),
    /// The IPPE baseline failed.
    #[error(transparent)]
    Ippe(#[from] IppeError),
}

/// An axis-aligned image box, pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoundingBox {
    /// Left, px.
    pub u_min_px: f64,
    /// Top, px.
    pub v_min_px: f64,
    /// Right, px.
    pub u_max_px: f64,
    /// Bottom, px.
    pub v_max_px: f64,
}

impl BoundingBox {
    fn as_array(&self) -> [f64; 4] {
        [self.u_min_px, self.v_min_px, self.u_max_px, self.v_max_px]
    }

    fn is_valid(&self) -> bool {
        self.as_array().iter().all(|v| v.is_finite()) && self.u_max_px > self.u_min_px && self.v_max_px > self.v_min_px
    }
}

/// The rectangle on the ground spanned by a robot's ground contacts (a legged robot's feet),
/// robot frame, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactRect {
    /// Along robot x, m.
    pub length_m: f64,
    /// Along robot y, m.
    pub width_m: f64,
    /// Its centre ahead (+x) of the body box's centre, m.
    pub offset_x_m: f64,
}

/// The robot's visible shape, metres: its convex outline when the robot file gives one, else its
/// body box, or — with a [`ContactRect`] — the hull of the box's top face and the footprint on the
/// ground.
///
/// Why an outline: a detector's box is the image box of what the robot looks like, and for a
/// rigid robot that is the image box of its convex hull's vertices. A cuboid's corners are not
/// that hull: a Husky's rounded bumpers and wheels leave its envelope's corners empty, so at
/// oblique headings the box of the cuboid's projected corners is 10–20 px wider and taller than
/// the robot's at 2–4 m (measured against rendered masks by `scripts/examples/robot_outline.py
/// --check`; the outline's edges are within 0.6 px on average), and a fit to the cuboid slides the
/// pose to make up for it — by a different amount for every detector, since each draws its box a
/// little differently.
///
/// Why the footprint: a box model puts the bottom edge of the robot's image box at the box's
/// near-bottom corner. A quadruped's feet stand well inside its envelope (the A1's contact
/// rectangle is 0.37 × 0.26 m inside a 0.57 × 0.30 m envelope), so its lowest visible point is a
/// foot, ~30 px higher in the image at 2 m, and a box fit places the robot ~10 cm too far. The
/// hull of the top face and the contact rectangle has its bottom at the feet and its top at the
/// body's top, which is what a detector's box spans. The footprint comes from the robot file
/// (the robot's geometry), not from the videos it is judged on.
#[derive(Debug, Clone, PartialEq)]
pub struct BodyBox {
    /// Along robot x, m.
    pub length_m: f64,
    /// Along robot y, m.
    pub width_m: f64,
    /// Along z, m.
    pub height_m: f64,
    /// Bottom above the ground, m.
    pub base_height_m: f64,
    /// The ground contacts' rectangle (`None`: the box's bottom face is the lower outline).
    pub footprint: Option<ContactRect>,
    /// The convex outline's points in the robot frame (x forward, y left, z up from the ground,
    /// origin under the box's centre); when given, it is the shape and the box and footprint
    /// only size the search.
    pub outline: Option<Arc<[Point3<f64>]>>,
}

impl From<&hw_config::robot::Body> for BodyBox {
    fn from(b: &hw_config::robot::Body) -> Self {
        Self {
            length_m: b.length_m,
            width_m: b.width_m,
            height_m: b.height_m,
            base_height_m: b.base_height_m,
            footprint: b.footprint().map(|(length_m, width_m, offset_x_m)| ContactRect { length_m, width_m, offset_x_m }),
            outline: b.outline_m.as_ref().map(|o| o.iter().map(|p| Point3::new(p[0], p[1], p[2])).collect()),
        }
    }
}

/// The shape's points in the robot frame: the eight vertices of the box (or box-and-footprint
/// hull), or the outline.
enum ShapePoints<'a> {
    Vertices([Point3<f64>; 8]),
    Outline(&'a [Point3<f64>]),
}

impl ShapePoints<'_> {
    fn as_slice(&self) -> &[Point3<f64>] {
        match self {
            Self::Vertices(v) => v,
            Self::Outline(o) => o,
        }
    }
}

impl BodyBox {
    /// A plain box (no footprint, no outline).
    pub fn cuboid(length_m: f64, width_m: f64, height_m: f64, base_height_m: f64) -> Self {
        Self { length_m, width_m, height_m, base_height_m, footprint: None, outline: None }
    }

    /// The shape's points in the robot frame.
    fn shape_points(&self) -> ShapePoints<'_> {
        if let Some(o) = &self.outline {
            return ShapePoints::Outline(o);
        }
        let top = (self.length_m / 2.0, self.width_m / 2.0, 0.0, self.base_height_m + self.height_m);
        let bottom = match self.footprint {
            Some(f) => (f.length_m / 2.0, f.width_m / 2.0, f.offset_x_m, 0.0),
            None => (self.length_m / 2.0, self.width_m / 2.0, 0.0, self.base_height_m),
        };
        let mut out = [Point3::origin(); 8];
        let mut i = 0;
        for (hl, hw, off, z) in [bottom, top] {
            for (px, py) in [(hl + off, hw), (hl + off, -hw), (-hl + off, -hw), (-hl + off, hw)] {
                out[i] = Point3::new(px, py, z);
                i += 1;
            }
        }
        ShapePoints::Vertices(out)
    }

    /// The visible shape's points in the plan frame for a robot at `pose`: the outline's, or
    /// the eight vertices — the lower outline (the footprint on the ground, else the box's
    /// bottom face), then the top face.
    pub fn vertices_plan(&self, pose: &GroundPose) -> Vec<Point3<f64>> {
        let (s, c) = pose.yaw_rad.sin_cos();
        let to_plan = |q: &Point3<f64>| Point3::new(pose.x_m + c * q.x - s * q.y, pose.y_m + s * q.x + c * q.y, q.z);
        self.shape_points().as_slice().iter().map(to_plan).collect()
    }

    /// The image bounding box of the body at `pose` (`None` if a point is behind the camera).
    pub fn image_box(&self, camera: &Camera, plan: &GroundPlane, pose: &GroundPose) -> Option<BoundingBox> {
        let x = SVector::<f64, 3>::new(pose.x_m, pose.y_m, pose.yaw_rad);
        let ([u_min_px, v_min_px, u_max_px, v_max_px], _) = ShapeProjector::new(camera, plan, self).image_box(&x)?;
        Some(BoundingBox { u_min_px, v_min_px, u_max_px, v_max_px })
    }
}

/// A pose on the ground of the plan frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundPose {
    /// Plan x, m.
    pub x_m: f64,
    /// Plan y, m.
    pub y_m: f64,
    /// Heading from plan +x towards +y, rad.
    pub yaw_rad: f64,
}

/// A prior on the heading (e.g. the direction of motion from neighbouring frames).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct YawPrior {
    /// Expected heading, rad.
    pub yaw_rad: f64,
    /// Its standard deviation, rad.
    pub sigma_rad: f64,
}

/// Settings of [`fit_ground_pose`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundFitConfig {
    /// Standard deviation of each detected box edge, px.
    pub edge_sigma_px: f64,
    /// Number of yaw starts spread over `[0, π)` (twice as many over `[0, 2π)` for an outline;
    /// plus the prior's, if any).
    pub yaw_starts: usize,
    /// Optional heading prior.
    pub yaw_prior: Option<YawPrior>,
    /// The solver.
    pub lm: LmConfig,
}

impl Default for GroundFitConfig {
    fn default() -> Self {
        Self { edge_sigma_px: 2.0, yaw_starts: 4, yaw_prior: None, lm: LmConfig { max_iterations: 60, ..LmConfig::default() } }
    }
}

/// A fitted ground pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundFit {
    /// The pose.
    pub pose: GroundPose,
    /// Covariance of `(x_m, y_m, yaw_rad)` from `(JᵀJ)⁻¹` of the σ-weighted residuals.
    pub covariance: Matrix3<f64>,
    /// Whether the yaw was determined (else its variance is set to `(π/2)²` and decoupled).
    pub yaw_observable: bool,
    /// RMS of the four edge residuals, px.
    pub rms_px: f64,
}

impl GroundFit {
    /// The 2×2 position covariance, m² (for the ground-plane filter).
    pub fn position_covariance(&self) -> Matrix2<f64> {
        self.covariance.fixed_view::<2, 2>(0, 0).into_owned()
    }
}

/// Wraps an angle to `(−π, π]`: the workspace's one convention, [`shared_types::geometry::wrap_angle_rad`].
pub use shared_types::geometry::wrap_angle_rad as wrap_angle;

/// Fits the ground pose of a robot with body `body` to the detection `detection`.
pub fn fit_ground_pose(
    camera: &Camera,
    plan: &GroundPlane,
    body: &BodyBox,
    detection: &BoundingBox,
    cfg: &GroundFitConfig,
) -> Result<GroundFit, GroundPoseError> {
    if !detection.is_valid() {
        let [u_min_px, v_min_px, u_max_px, v_max_px] = detection.as_array();
        return Err(GroundPoseError::InvalidBox { u_min_px, v_min_px, u_max_px, v_max_px });
    }
    if !(body.length_m > 0.0 && body.width_m > 0.0 && body.height_m > 0.0) {
        return Err(GroundPoseError::InvalidBody { length_m: body.length_m, width_m: body.width_m, height_m: body.height_m });
    }
    // Start: the ground under the box's bottom centre, pushed back by a quarter of the footprint
    // along the viewing direction (the bottom edge is the body's near side).
    let bottom = Point2::new(0.5 * (detection.u_min_px + detection.u_max_px), detection.v_max_px);
    let g = plan.ground_from_pixel(camera, &bottom)?;
    let dir = Vector3::new(g.x, g.y, 0.0).try_normalize(1e-12).unwrap_or_else(Vector3::x);
    let g = g + dir * 0.25 * (body.length_m + body.width_m);
    let sigma = cfg.edge_sigma_px.max(f64::MIN_POSITIVE);
    let mut problem = EdgeProblem::new(camera, plan, body, detection, [sigma; 4], cfg.yaw_prior);
    // A box is symmetric under yaw + π, so starts over [0, π) cover it; an outline (a head, a
    // mast off-centre) need not be, so its starts go round the whole circle at the same spacing.
    let symmetric = body.outline.is_none();
    let (span, n) = if symmetric { (std::f64::consts::PI, cfg.yaw_starts.max(1)) } else { (std::f64::consts::TAU, 2 * cfg.yaw_starts.max(1)) };
    let mut starts: Vec<f64> = (0..n).map(|k| span * k as f64 / n as f64).collect();
    if let Some(prior) = &cfg.yaw_prior {
        // With a prior, both branches of the π symmetry are distinct solutions: start near it.
        for s in starts.iter_mut() {
            *s = prior.yaw_rad + wrap_angle(*s - prior.yaw_rad).clamp(-std::f64::consts::FRAC_PI_2, std::f64::consts::FRAC_PI_2);
        }
        starts.push(prior.yaw_rad);
    }
    let mut best: Option<super::lm::LmOutcome<3>> = None;
    for &yaw0 in &starts {
        let x0 = SVector::<f64, 3>::new(g.x, g.y, yaw0);
        if let Some(out) = minimize(&mut problem, x0, &cfg.lm)
            && best.as_ref().is_none_or(|b| out.cost < b.cost)
        {
            best = Some(out);
        }
    }
    let Some(best) = best else { return Err(GroundPoseError::NoConvergence { starts: starts.len() }) };
    let mut yaw = wrap_angle(best.params[2]);
    if cfg.yaw_prior.is_none() && symmetric {
        // Report the π-symmetric yaw in [−π/2, π/2).
        yaw = wrap_angle(2.0 * yaw) / 2.0;
        if yaw >= std::f64::consts::FRAC_PI_2 {
            yaw -= std::f64::consts::PI;
        }
    }
    let info = best.information;
    let (covariance, yaw_observable) = covariance_from_information(&info);
    // Edge residuals only (the prior's is not pixels).
    let mut r = vec![0.0; problem.len()];
    let rms_px = if problem.residuals(&best.params, &mut r) { (r[..4].iter().map(|v| v * v).sum::<f64>() / 4.0).sqrt() * sigma } else { f64::INFINITY };
    Ok(GroundFit { pose: GroundPose { x_m: best.params[0], y_m: best.params[1], yaw_rad: yaw }, covariance, yaw_observable, rms_px })
}

/// A shape's points projected into the first camera for a pose `(x_m, y_m, yaw_rad)`, with the
/// camera's rotation taken once as a matrix (a point costs one 3×3 product and the
/// projection). [`BodyBox::image_box`] and the fit's [`EdgeProblem`] both project through it.
struct ShapeProjector<'a> {
    camera: &'a Camera,
    points: ShapePoints<'a>,
    rotation: Matrix3<f64>,
    translation: Vector3<f64>,
}

impl<'a> ShapeProjector<'a> {
    fn new(camera: &'a Camera, plan: &GroundPlane, body: &'a BodyBox) -> Self {
        let iso = &plan.camera_from_plan;
        Self { camera, points: body.shape_points(), rotation: iso.rotation.to_rotation_matrix().into_inner(), translation: iso.translation.vector }
    }

    /// The camera-frame transform of a robot-frame point at `x`: `(A, b)` with `p = A q + b`.
    fn pose_transform(&self, x: &SVector<f64, 3>) -> (Matrix3<f64>, Vector3<f64>) {
        let (s, c) = x[2].sin_cos();
        let yaw = Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0);
        (self.rotation * yaw, self.rotation * Vector3::new(x[0], x[1], 0.0) + self.translation)
    }

    fn pixel(&self, a: &Matrix3<f64>, b: &Vector3<f64>, q: &Point3<f64>) -> Option<Point2<f64>> {
        self.camera.project(&Point3::from(a * q.coords + b)).ok()
    }

    /// The image box `[u_min, v_min, u_max, v_max]` at `x` and the index of the point on each
    /// edge (`None` if a point is behind the camera).
    fn image_box(&self, x: &SVector<f64, 3>) -> Option<([f64; 4], [usize; 4])> {
        let (a, b) = self.pose_transform(x);
        let mut edges = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
        let mut at = [0usize; 4];
        for (i, q) in self.points.as_slice().iter().enumerate() {
            let p = self.pixel(&a, &b, q)?;
            for (k, lower, v) in [(0, true, p.x), (1, true, p.y), (2, false, p.x), (3, false, p.y)] {
                let further = if lower { v < edges[k] } else { v > edges[k] };
                if further {
                    edges[k] = v;
                    at[k] = i;
                }
            }
        }
        Some((edges, at))
    }
}

/// The ground fit's least-squares problem over `(x_m, y_m, yaw_rad)`: the four edges of the
/// shape's image box against a detection, each divided by its σ, plus an optional yaw-prior
/// residual.
///
/// Each edge of the image box is the projection of one shape point (the extreme one), so its
/// derivative is that point's: the Jacobian differentiates only the (up to) four extreme points
/// instead of re-projecting the whole shape per parameter — with a 40-point outline, 16
/// projections instead of 120 (a tie between two extreme points is a kink, where either
/// point's derivative is a valid one-sided slope, as a forward difference's is).
pub(crate) struct EdgeProblem<'a> {
    shape: ShapeProjector<'a>,
    target: [f64; 4],
    inv_sigma: [f64; 4],
    prior: Option<YawPrior>,
    /// The extreme points (u_min, v_min, u_max, v_max) of the last residual evaluation, and where.
    last: Option<(SVector<f64, 3>, [usize; 4])>,
}

impl<'a> EdgeProblem<'a> {
    /// The problem for `detection`, with per-edge σ `sigmas_px` (left, top, right, bottom).
    pub(crate) fn new(camera: &'a Camera, plan: &GroundPlane, body: &'a BodyBox, detection: &BoundingBox, sigmas_px: [f64; 4], prior: Option<YawPrior>) -> Self {
        Self {
            shape: ShapeProjector::new(camera, plan, body),
            target: detection.as_array(),
            inv_sigma: sigmas_px.map(|s| 1.0 / s.max(f64::MIN_POSITIVE)),
            prior,
            last: None,
        }
    }
}

impl LeastSquares<3> for EdgeProblem<'_> {
    fn len(&self) -> usize {
        if self.prior.is_some() { 5 } else { 4 }
    }

    fn residuals(&mut self, x: &SVector<f64, 3>, r: &mut [f64]) -> bool {
        let Some((edges, at)) = self.shape.image_box(x) else { return false };
        for k in 0..4 {
            r[k] = (edges[k] - self.target[k]) * self.inv_sigma[k];
        }
        if let Some(p) = &self.prior {
            r[4] = wrap_angle(x[2] - p.yaw_rad) / p.sigma_rad.max(f64::MIN_POSITIVE);
        }
        self.last = Some((*x, at));
        true
    }

    fn jacobian(&mut self, x: &SVector<f64, 3>, _r: &[f64], jac: &mut DMatrix<f64>) -> bool {
        let shape = &self.shape;
        let at = match self.last {
            Some((lx, at)) if lx == *x => at,
            _ => match shape.image_box(x) {
                Some((_, at)) => at,
                None => return false,
            },
        };
        let points = shape.points.as_slice();
        // The edge coordinate of point `at[k]` under the transform `(a, b)`.
        let edges = |a: &Matrix3<f64>, b: &Vector3<f64>| -> Option<[f64; 4]> {
            let mut e = [0.0; 4];
            for (k, ek) in e.iter_mut().enumerate() {
                let p = shape.pixel(a, b, &points[at[k]])?;
                *ek = if k % 2 == 0 { p.x } else { p.y };
            }
            Some(e)
        };
        let (a, b) = shape.pose_transform(x);
        let Some(e0) = edges(&a, &b) else { return false };
        for j in 0..3 {
            let h = f64::EPSILON.sqrt() * x[j].abs().max(1e-3);
            // Forward, or backward where the forward step leaves the domain.
            let stepped = [h, -h].into_iter().find_map(|step| {
                let mut xh = *x;
                xh[j] += step;
                let (ah, bh) = shape.pose_transform(&xh);
                edges(&ah, &bh).map(|e| (e, xh[j] - x[j]))
            });
            let Some((e1, hh)) = stepped else { return false };
            for k in 0..4 {
                jac[(k, j)] = (e1[k] - e0[k]) / hh * self.inv_sigma[k];
            }
        }
        if let Some(p) = &self.prior {
            jac[(4, 0)] = 0.0;
            jac[(4, 1)] = 0.0;
            jac[(4, 2)] = 1.0 / p.sigma_rad.max(f64::MIN_POSITIVE);
        }
        true
    }
}

/// `(JᵀJ)⁻¹`, or, when the yaw direction is (near) unobservable, the position block inverted on
/// its own and yaw variance `(π/2)²`.
fn covariance_from_information(info: &Matrix3<f64>) -> (Matrix3<f64>, bool) {
    let scale = info.diagonal().max().max(f64::MIN_POSITIVE);
    let eig = info.symmetric_eigen();
    let min_eig = eig.eigenvalues.min();
    if min_eig > 1e-10 * scale
        && let Some(inv) = info.try_inverse()
    {
        return (inv, true);
    }
    let pos: Matrix2<f64> = info.fixed_view::<2, 2>(0, 0).into_owned();
    let mut cov = Matrix3::zeros();
    if let Some(pinv) = pos.try_inverse() {
        cov.fixed_view_mut::<2, 2>(0, 0).copy_from(&pinv);
    } else {
        cov[(0, 0)] = f64::MAX.sqrt();
        cov[(1, 1)] = f64::MAX.sqrt();
    }
    cov[(2, 2)] = std::f64::consts::FRAC_PI_2.powi(2);
    (cov, false)
}

/// The paper's estimator: IPPE on the detection's four corners, taken as a camera-facing
/// rectangle `rect_width_m × body.height_m` (TL, TR, BR, BL), its centre mapped to the plan frame
/// and dropped onto the ground. Returns `(x_m, y_m)` and the `camera_from_rectangle` pose.
pub fn ippe_bbox_position(
    camera: &Camera,
    plan: &GroundPlane,
    body: &BodyBox,
    rect_width_m: f64,
    detection: &BoundingBox,
) -> Result<((f64, f64), Isometry3<f64>), GroundPoseError> {
    let (hw, hh) = (rect_width_m / 2.0, body.height_m / 2.0);
    let model = [Point3::new(-hw, -hh, 0.0), Point3::new(hw, -hh, 0.0), Point3::new(hw, hh, 0.0), Point3::new(-hw, hh, 0.0)];
    let d = detection;
    let pixels = [
        Point2::new(d.u_min_px, d.v_min_px),
        Point2::new(d.u_max_px, d.v_min_px),
        Point2::new(d.u_max_px, d.v_max_px),
        Point2::new(d.u_min_px, d.v_max_px),
    ];
    let c = solve_ippe(camera, &model, &pixels)?;
    let pose = c[0].camera_from_model;
    let centre = plan.plan_from_camera * Point3::from(pose.translation.vector);
    Ok(((centre.x, centre.y), pose))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn setup() -> (Camera, GroundPlane, BodyBox) {
        let cam = Camera::pinhole(1280, 704, 1005.0, 1005.0, 640.0, 352.0);
        let plan = GroundPlane::from_mount(1.6, 35f64.to_radians(), 0.0).unwrap();
        (cam, plan, BodyBox::cuboid(0.6, 0.45, 0.3, 0.05))
    }

    fn angle_mod_pi(a: f64, b: f64) -> f64 {
        (wrap_angle(2.0 * (a - b)) / 2.0).abs()
    }

    #[test]
    fn noise_free_fit_recovers_position_exactly() {
        let (cam, plan, body) = setup();
        let mut rng = ChaCha8Rng::seed_from_u64(41);
        let mut tested = 0;
        for _ in 0..100 {
            let truth = GroundPose { x_m: rng.random_range(2.0..5.0), y_m: rng.random_range(-1.0..1.0), yaw_rad: rng.random_range(-3.0..3.0) };
            let bbox = body.image_box(&cam, &plan, &truth).unwrap();
            // With the true heading as a (tight) prior the solution is unique.
            let cfg = GroundFitConfig { yaw_prior: Some(YawPrior { yaw_rad: truth.yaw_rad, sigma_rad: 0.05 }), ..GroundFitConfig::default() };
            let fit = fit_ground_pose(&cam, &plan, &body, &bbox, &cfg).unwrap();
            let e = (fit.pose.x_m - truth.x_m).hypot(fit.pose.y_m - truth.y_m);
            assert!(e < 1e-9, "{truth:?} {:?} {e}", fit.pose);
            assert!(fit.rms_px < 1e-6);
            tested += 1;
        }
        assert_eq!(tested, 100);
    }

    #[test]
    fn footprint_shape_is_fitted_exactly_and_a_box_model_is_biased() {
        let (cam, plan, _) = setup();
        // An A1-like quadruped: feet inside the envelope, footprint ahead of the box centre.
        let legged = BodyBox { footprint: Some(ContactRect { length_m: 0.37, width_m: 0.26, offset_x_m: 0.04 }), ..BodyBox::cuboid(0.57, 0.30, 0.37, 0.0) };
        let as_box = BodyBox { footprint: None, ..legged.clone() };
        let truth = GroundPose { x_m: 2.2, y_m: -0.2, yaw_rad: 0.3 };
        let bbox = legged.image_box(&cam, &plan, &truth).unwrap();
        let cfg = GroundFitConfig { yaw_prior: Some(YawPrior { yaw_rad: truth.yaw_rad, sigma_rad: 0.05 }), ..GroundFitConfig::default() };
        let fit = fit_ground_pose(&cam, &plan, &legged, &bbox, &cfg).unwrap();
        assert!((fit.pose.x_m - truth.x_m).hypot(fit.pose.y_m - truth.y_m) < 1e-9, "{:?}", fit.pose);
        // The same box fitted with the plain box model lands several cm too far away.
        let biased = fit_ground_pose(&cam, &plan, &as_box, &bbox, &cfg).unwrap();
        assert!(biased.pose.x_m - truth.x_m > 0.05, "{:?}", biased.pose);
        // Without a footprint the lower outline is the box's bottom face.
        let c = as_box.vertices_plan(&truth);
        assert!(c[..4].iter().all(|p| p.z == 0.0) && c[4..].iter().all(|p| (p.z - 0.37).abs() < 1e-12));
    }

    #[test]
    fn outline_shape_is_fitted_exactly_and_its_envelope_box_is_biased() {
        let (cam, plan, body) = setup();
        // A rounded body: an octagonal prism inside the 0.6 x 0.45 box whose top is chamfered,
        // so the box's corners are empty (as a Husky's bumpers and wheels leave them).
        let mut pts = Vec::new();
        for k in 0..8 {
            let a = std::f64::consts::TAU * (k as f64 + 0.5) / 8.0;
            let (x, y) = (0.3 * a.cos() / (std::f64::consts::PI / 8.0).cos(), 0.225 * a.sin() / (std::f64::consts::PI / 8.0).cos());
            let (x, y) = (x.clamp(-0.3, 0.3), y.clamp(-0.225, 0.225));
            pts.push(Point3::new(x, y, 0.05));
            pts.push(Point3::new(0.8 * x, 0.8 * y, 0.35));
        }
        let rounded = BodyBox { outline: Some(pts.into()), ..body.clone() };
        let mut rng = ChaCha8Rng::seed_from_u64(43);
        let mut biased = 0usize;
        for _ in 0..40 {
            let truth = GroundPose { x_m: rng.random_range(2.0..4.0), y_m: rng.random_range(-0.8..0.8), yaw_rad: rng.random_range(-3.0..3.0) };
            let bbox = rounded.image_box(&cam, &plan, &truth).unwrap();
            // The box of the outline's projection is that of its plan-frame vertices.
            let v = rounded.vertices_plan(&truth);
            assert_eq!(v.len(), 16);
            let cfg = GroundFitConfig { yaw_prior: Some(YawPrior { yaw_rad: truth.yaw_rad, sigma_rad: 0.05 }), ..GroundFitConfig::default() };
            let fit = fit_ground_pose(&cam, &plan, &rounded, &bbox, &cfg).unwrap();
            assert!((fit.pose.x_m - truth.x_m).hypot(fit.pose.y_m - truth.y_m) < 1e-6, "{truth:?} {:?}", fit.pose);
            assert!(fit.rms_px < 1e-4, "{}", fit.rms_px);
            // The envelope box fitted to the same detection leaves a residual and moves.
            let env = fit_ground_pose(&cam, &plan, &body, &bbox, &cfg).unwrap();
            if (env.pose.x_m - truth.x_m).hypot(env.pose.y_m - truth.y_m) > 0.01 {
                biased += 1;
            }
        }
        assert!(biased >= 20, "the envelope box was off by > 1 cm on only {biased} of 40 poses");
    }

    #[test]
    fn asymmetric_outline_without_prior_is_found_on_the_whole_circle() {
        let (cam, plan, body) = setup();
        // A low nose and a tall mast at the back: not symmetric under yaw + π.
        let mut pts = vec![Point3::new(0.3, 0.1, 0.0), Point3::new(0.3, -0.1, 0.0), Point3::new(0.3, 0.1, 0.08), Point3::new(0.3, -0.1, 0.08)];
        for (x, z) in [(-0.3, 0.0), (-0.3, 0.35), (0.0, 0.0), (0.0, 0.2)] {
            pts.push(Point3::new(x, 0.225, z));
            pts.push(Point3::new(x, -0.225, z));
        }
        let shape = BodyBox { outline: Some(pts.into()), ..body };
        let mut rng = ChaCha8Rng::seed_from_u64(45);
        let (mut exact, mut far_yaw) = (0, 0);
        for _ in 0..40 {
            let truth = GroundPose { x_m: rng.random_range(2.0..4.0), y_m: rng.random_range(-0.8..0.8), yaw_rad: rng.random_range(-3.1..3.1) };
            let bbox = shape.image_box(&cam, &plan, &truth).unwrap();
            let fit = fit_ground_pose(&cam, &plan, &shape, &bbox, &GroundFitConfig::default()).unwrap();
            if (fit.pose.x_m - truth.x_m).hypot(fit.pose.y_m - truth.y_m) < 0.01 {
                exact += 1;
            }
            // Reported on the whole circle, not folded into [−π/2, π/2).
            if fit.pose.yaw_rad.abs() > std::f64::consts::FRAC_PI_2 {
                far_yaw += 1;
            }
        }
        assert!(exact >= 34, "only {exact} of 40 noise-free fits within 1 cm");
        assert!(far_yaw > 5, "{far_yaw}");
    }

    #[test]
    fn edge_jacobian_equals_the_full_forward_difference() {
        let (cam, plan, body) = setup();
        let pts: Vec<Point3<f64>> = (0..12)
            .map(|k| {
                let a = std::f64::consts::TAU * f64::from(k) / 12.0 + 0.1;
                Point3::new(0.28 * a.cos(), 0.2 * a.sin(), if k % 2 == 0 { 0.02 } else { 0.31 })
            })
            .collect();
        let shape = BodyBox { outline: Some(pts.into()), ..body };
        let det = BoundingBox { u_min_px: 500.0, v_min_px: 300.0, u_max_px: 640.0, v_max_px: 400.0 };
        let prior = Some(YawPrior { yaw_rad: 0.4, sigma_rad: 0.2 });
        let mut rng = ChaCha8Rng::seed_from_u64(44);
        for _ in 0..20 {
            let x = SVector::<f64, 3>::new(rng.random_range(2.0..4.0), rng.random_range(-0.7..0.7), rng.random_range(-3.0..3.0));
            let mut p = EdgeProblem::new(&cam, &plan, &shape, &det, [2.0, 1.5, 2.0, 3.0], prior);
            let mut r = vec![0.0; 5];
            assert!(p.residuals(&x, &mut r));
            let mut fast = DMatrix::zeros(5, 3);
            assert!(p.jacobian(&x, &r, &mut fast));
            // The trait's default: every point re-projected per parameter.
            let mut q = EdgeProblem::new(&cam, &plan, &shape, &det, [2.0, 1.5, 2.0, 3.0], prior);
            let mut full = DMatrix::zeros(5, 3);
            let mut fd = super::super::lm::FnProblem { m: 5, f: |x: &SVector<f64, 3>, r: &mut [f64]| q.residuals(x, r) };
            assert!(LeastSquares::<3>::jacobian(&mut fd, &x, &r, &mut full));
            let scale = full.amax().max(1.0);
            assert!((&fast - &full).amax() < 1e-5 * scale, "{fast} vs {full}");
        }
    }

    #[test]
    fn noisy_fit_error_is_bounded_and_covariance_is_sane() {
        let (cam, plan, body) = setup();
        let mut rng = ChaCha8Rng::seed_from_u64(42);
        let mut errs = Vec::new();
        for _ in 0..100 {
            let truth = GroundPose { x_m: rng.random_range(2.0..5.0), y_m: rng.random_range(-1.0..1.0), yaw_rad: rng.random_range(-3.0..3.0) };
            let mut bbox = body.image_box(&cam, &plan, &truth).unwrap();
            bbox.u_min_px += rng.random_range(-1.5..1.5);
            bbox.u_max_px += rng.random_range(-1.5..1.5);
            bbox.v_min_px += rng.random_range(-1.5..1.5);
            bbox.v_max_px += rng.random_range(-1.5..1.5);
            let fit = fit_ground_pose(&cam, &plan, &body, &bbox, &GroundFitConfig::default()).unwrap();
            errs.push((fit.pose.x_m - truth.x_m).hypot(fit.pose.y_m - truth.y_m));
            let c = fit.position_covariance();
            assert!(c[(0, 0)] > 0.0 && c[(1, 1)] > 0.0 && c.determinant() > 0.0);
            assert!(fit.pose.yaw_rad >= -std::f64::consts::FRAC_PI_2 && fit.pose.yaw_rad < std::f64::consts::FRAC_PI_2);
            let _ = angle_mod_pi(fit.pose.yaw_rad, truth.yaw_rad);
        }
        errs.sort_by(f64::total_cmp);
        // ±1.5 px box edges at 2–5 m: median position error below 10 cm.
        assert!(errs[50] < 0.10, "median {}", errs[50]);
    }

    #[test]
    fn invalid_inputs_are_errors() {
        let (cam, plan, body) = setup();
        let bad = BoundingBox { u_min_px: 10.0, v_min_px: 10.0, u_max_px: 5.0, v_max_px: 20.0 };
        assert!(matches!(fit_ground_pose(&cam, &plan, &body, &bad, &GroundFitConfig::default()), Err(GroundPoseError::InvalidBox { .. })));
        let sky = BoundingBox { u_min_px: 600.0, v_min_px: 0.0, u_max_px: 700.0, v_max_px: 10.0 };
        assert!(matches!(
            fit_ground_pose(&cam, &GroundPlane::from_mount(1.6, 0.05, 0.0).unwrap(), &body, &sky, &GroundFitConfig::default()),
            Err(GroundPoseError::GroundPlane(PlanFrameError::RayMissesPlane { .. }))
        ));
        let flat = BodyBox { height_m: 0.0, ..body.clone() };
        let ok = body.image_box(&cam, &plan, &GroundPose { x_m: 3.0, y_m: 0.0, yaw_rad: 0.0 }).unwrap();
        assert!(matches!(fit_ground_pose(&cam, &plan, &flat, &ok, &GroundFitConfig::default()), Err(GroundPoseError::InvalidBody { .. })));
        assert!((wrap_angle(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
    }
}
