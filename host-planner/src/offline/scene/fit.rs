//! Fitting a solid on the ground to an object's image region: the silhouette of a box, cylinder,
//! sphere or cone standing on the known ground plane, projected through the known camera, against
//! the convex hull of the blob (analysis by synthesis).
//!
//! In: the blob's convex hull (pixels, the OpenCV convention of pixel centres at integer
//! coordinates), the camera and its [`GroundPlane`]. Out: for each solid the parameters that
//! minimise the area of the symmetric difference between the two silhouettes, as a fraction of the
//! blob's hull area ([`Fit::cost`]), with the footprint on the ground (plan frame, m) and the height.
//!
//! Why this tells the shapes apart: the solids are convex, so the silhouette of each is the convex
//! hull of its projected outline — a box's is a polygon with straight edges and corners (its 8
//! corners), a cylinder's two elliptical arcs joined by straight sides, a sphere's an ellipse, a
//! cone's a rounded base with an apex. Projected through the real camera they carry the
//! perspective of the view (a post near the image edge leans, a box's far edge is shorter), so the
//! solid that explains the region best is the object's shape, and its parameters are its ground
//! footprint and height in metres. The optimiser is Nelder–Mead (from several starts for the box's
//! yaw); parameters are the footprint centre, log sizes and the box's yaw.

use nalgebra::{Point2, Point3};

use super::ObstacleShape;
use crate::geometry::{Camera, GroundPlane};

/// A solid on the ground.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Solid {
    /// A box: centre, yaw of its x side, side lengths and height, m / rad.
    Box {
        /// Centre, plan frame, m.
        centre: [f64; 2],
        /// Yaw of its `lx` side, rad.
        yaw_rad: f64,
        /// Side along its own x, m.
        lx_m: f64,
        /// Side along its own y, m.
        ly_m: f64,
        /// Height, m.
        h_m: f64,
    },
    /// An upright cylinder.
    Cylinder {
        /// Centre, m.
        centre: [f64; 2],
        /// Radius, m.
        r_m: f64,
        /// Height, m.
        h_m: f64,
    },
    /// A sphere resting on the floor.
    Sphere {
        /// Centre's ground point, m.
        centre: [f64; 2],
        /// Radius, m.
        r_m: f64,
    },
    /// An upright cone on its base.
    Cone {
        /// Centre, m.
        centre: [f64; 2],
        /// Base radius, m.
        r_m: f64,
        /// Height, m.
        h_m: f64,
    },
}

impl Solid {
    /// Its footprint on the ground.
    pub fn footprint(&self) -> ObstacleShape {
        match *self {
            Self::Box { centre, yaw_rad, lx_m, ly_m, .. } => {
                ObstacleShape::Rect { centre, half_depth_m: lx_m / 2.0, half_width_m: ly_m / 2.0, yaw_rad }
            }
            Self::Cylinder { centre, r_m, .. } | Self::Sphere { centre, r_m } | Self::Cone { centre, r_m, .. } => {
                ObstacleShape::Disc { centre, radius_m: r_m }
            }
        }
    }

    /// Its height, m.
    pub fn height_m(&self) -> f64 {
        match *self {
            Self::Box { h_m, .. } | Self::Cylinder { h_m, .. } | Self::Cone { h_m, .. } => h_m,
            Self::Sphere { r_m, .. } => 2.0 * r_m,
        }
    }

    /// 3-D points whose projections' convex hull is the silhouette (plan frame, m).
    fn outline(&self, eye: [f64; 3], n: usize) -> Vec<[f64; 3]> {
        let circle = |c: [f64; 2], r: f64, z: f64, out: &mut Vec<[f64; 3]>| {
            for k in 0..n {
                let a = std::f64::consts::TAU * k as f64 / n as f64;
                out.push([c[0] + r * a.cos(), c[1] + r * a.sin(), z]);
            }
        };
        let mut pts = Vec::with_capacity(2 * n + 8);
        match *self {
            Self::Box { centre, yaw_rad, lx_m, ly_m, h_m } => {
                let (s, c) = yaw_rad.sin_cos();
                for (dx, dy) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
                    let (ax, ay) = (dx * lx_m / 2.0, dy * ly_m / 2.0);
                    let p = [centre[0] + c * ax - s * ay, centre[1] + s * ax + c * ay];
                    pts.push([p[0], p[1], 0.0]);
                    pts.push([p[0], p[1], h_m]);
                }
            }
            Self::Cylinder { centre, r_m, h_m } => {
                circle(centre, r_m, 0.0, &mut pts);
                circle(centre, r_m, h_m, &mut pts);
            }
            Self::Cone { centre, r_m, h_m } => {
                circle(centre, r_m, 0.0, &mut pts);
                pts.push([centre[0], centre[1], h_m]);
            }
            Self::Sphere { centre, r_m } => {
                // The circle along which the eye's rays graze the sphere.
                let c = [centre[0], centre[1], r_m];
                let d = [c[0] - eye[0], c[1] - eye[1], c[2] - eye[2]];
                let dd = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                if dd <= r_m * r_m {
                    return pts;
                }
                let k = r_m * r_m / dd;
                let cc = [c[0] - k * d[0], c[1] - k * d[1], c[2] - k * d[2]];
                let rr = r_m * (1.0 - k).sqrt();
                let dn = dd.sqrt();
                let w = [d[0] / dn, d[1] / dn, d[2] / dn];
                // Two unit vectors orthogonal to w.
                let a = if w[2].abs() < 0.9 { [0.0, 0.0, 1.0] } else { [1.0, 0.0, 0.0] };
                let u = normalize(cross(w, a));
                let v = cross(w, u);
                for i in 0..n {
                    let t = std::f64::consts::TAU * i as f64 / n as f64;
                    let (st, ct) = t.sin_cos();
                    pts.push([cc[0] + rr * (ct * u[0] + st * v[0]), cc[1] + rr * (ct * u[1] + st * v[1]), cc[2] + rr * (ct * u[2] + st * v[2])]);
                }
            }
        }
        pts
    }

    /// The silhouette in the image: a convex polygon (counter-clockwise in pixel coordinates with
    /// y down, i.e. the order [`convex_hull`] returns), or `None` if part of it is behind the camera.
    pub fn silhouette(&self, camera: &Camera, plan: &GroundPlane) -> Option<Vec<[f64; 2]>> {
        let eye = [0.0, 0.0, plan.height_m];
        let mut px = Vec::new();
        for p in self.outline(eye, 32) {
            let q = plan.pixel_from_plan(camera, &Point3::new(p[0], p[1], p[2])).ok()?;
            if !q.x.is_finite() || !q.y.is_finite() {
                return None;
            }
            px.push([q.x, q.y]);
        }
        (px.len() >= 3).then(|| convex_hull(px))
    }
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

fn normalize(a: [f64; 3]) -> [f64; 3] {
    let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt().max(1e-12);
    [a[0] / n, a[1] / n, a[2] / n]
}

/// Convex hull (Andrew's monotone chain); the hull's vertices in order, no collinear points.
pub fn convex_hull(mut pts: Vec<[f64; 2]>) -> Vec<[f64; 2]> {
    pts.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let turn = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(2 * pts.len());
    for &p in &pts {
        while hull.len() >= 2 && turn(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0 {
            hull.pop();
        }
        hull.push(p);
    }
    let lower = hull.len() + 1;
    for &p in pts.iter().rev().skip(1) {
        while hull.len() >= lower && turn(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0 {
            hull.pop();
        }
        hull.push(p);
    }
    hull.pop();
    hull
}

/// The area of a simple polygon (positive for the hull's vertex order).
pub fn area(poly: &[[f64; 2]]) -> f64 {
    let n = poly.len();
    if n < 3 {
        return 0.0;
    }
    let mut a = 0.0;
    for i in 0..n {
        let (p, q) = (poly[i], poly[(i + 1) % n]);
        a += p[0] * q[1] - q[0] * p[1];
    }
    (a / 2.0).abs()
}

/// The intersection of a polygon with a convex polygon (Sutherland–Hodgman; `clip` in the
/// [`convex_hull`] order).
pub fn clip(subject: &[[f64; 2]], clip: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut out = subject.to_vec();
    let n = clip.len();
    for i in 0..n {
        if out.is_empty() {
            break;
        }
        let (a, b) = (clip[i], clip[(i + 1) % n]);
        let inside = |p: [f64; 2]| (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]) >= 0.0;
        let cut = |p: [f64; 2], q: [f64; 2]| {
            let (dx, dy) = (q[0] - p[0], q[1] - p[1]);
            let den = (b[0] - a[0]) * dy - (b[1] - a[1]) * dx;
            let t = if den.abs() < 1e-12 { 0.0 } else { ((b[1] - a[1]) * (p[0] - a[0]) - (b[0] - a[0]) * (p[1] - a[1])) / den };
            [p[0] + t * dx, p[1] + t * dy]
        };
        let input = std::mem::take(&mut out);
        let m = input.len();
        for j in 0..m {
            let (p, q) = (input[j], input[(j + 1) % m]);
            match (inside(p), inside(q)) {
                (true, true) => out.push(q),
                (true, false) => out.push(cut(p, q)),
                (false, true) => {
                    out.push(cut(p, q));
                    out.push(q);
                }
                (false, false) => {}
            }
        }
    }
    out
}

/// Nelder–Mead minimisation of `f` from `x0` with initial steps `step`, at most `evals`
/// evaluations; the best point and value.
pub fn nelder_mead(f: &mut dyn FnMut(&[f64]) -> f64, x0: &[f64], step: &[f64], evals: usize) -> (Vec<f64>, f64) {
    let n = x0.len();
    let mut simplex: Vec<(Vec<f64>, f64)> = Vec::with_capacity(n + 1);
    simplex.push((x0.to_vec(), f(x0)));
    for i in 0..n {
        let mut x = x0.to_vec();
        x[i] += step[i];
        let v = f(&x);
        simplex.push((x, v));
    }
    let mut used = n + 1;
    while used < evals {
        simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
        let spread = simplex[n].1 - simplex[0].1;
        if spread.abs() < 1e-9 && used > 4 * n {
            break;
        }
        let centroid: Vec<f64> = (0..n).map(|j| simplex[..n].iter().map(|s| s.0[j]).sum::<f64>() / n as f64).collect();
        let along = |t: f64, worst: &[f64]| -> Vec<f64> { (0..n).map(|j| centroid[j] + t * (worst[j] - centroid[j])).collect() };
        let worst = simplex[n].0.clone();
        let xr = along(-1.0, &worst);
        let fr = f(&xr);
        used += 1;
        if fr < simplex[0].1 {
            let xe = along(-2.0, &worst);
            let fe = f(&xe);
            used += 1;
            simplex[n] = if fe < fr { (xe, fe) } else { (xr, fr) };
        } else if fr < simplex[n - 1].1 {
            simplex[n] = (xr, fr);
        } else {
            let (xc, fc) = if fr < simplex[n].1 {
                let x = along(-0.5, &worst);
                let v = f(&x);
                (x, v)
            } else {
                let x = along(0.5, &worst);
                let v = f(&x);
                (x, v)
            };
            used += 1;
            if fc < simplex[n].1.min(fr) {
                simplex[n] = (xc, fc);
            } else {
                // Shrink towards the best.
                let best = simplex[0].0.clone();
                for s in simplex.iter_mut().skip(1) {
                    for (x, b) in s.0.iter_mut().zip(&best) {
                        *x = b + 0.5 * (*x - b);
                    }
                    s.1 = f(&s.0);
                }
                used += n;
            }
        }
    }
    simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
    let (x, v) = simplex.swap_remove(0);
    (x, v)
}

/// A fitted solid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fit {
    /// The solid.
    pub solid: Solid,
    /// Area of the symmetric difference between its silhouette and the blob's hull, as a
    /// fraction of the hull's area (0: a perfect fit).
    pub cost: f64,
}

/// What the fits start from, measured on the blob.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Start {
    /// The ground point under the blob's lowest pixels (the object's front on the floor), m.
    pub front: [f64; 2],
    /// Horizontal unit vector from the camera away through `front`.
    pub away: [f64; 2],
    /// The blob's width at the floor, m.
    pub width_m: f64,
    /// A height guess, m.
    pub height_m: f64,
}

/// The silhouette mismatch of `solid` against `hull` (area `hull_area`), both clipped to `bounds`
/// (the image rectangle, convex, hull order).
fn mismatch(solid: &Solid, camera: &Camera, plan: &GroundPlane, hull: &[[f64; 2]], hull_area: f64, bounds: &[[f64; 2]]) -> f64 {
    let Some(sil) = solid.silhouette(camera, plan) else { return 10.0 };
    let sil = clip(&sil, bounds);
    let a = area(&sil);
    let inter = area(&clip(&sil, hull));
    (a + hull_area - 2.0 * inter) / hull_area.max(1e-9)
}

/// Which solid a fit is of.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// [`Solid::Box`].
    Box,
    /// [`Solid::Cylinder`].
    Cylinder,
    /// [`Solid::Sphere`].
    Sphere,
    /// [`Solid::Cone`].
    Cone,
}

/// Fit one kind of solid to `hull` (the blob's convex hull, in the image `camera` sees).
pub fn fit(kind: Kind, hull: &[[f64; 2]], camera: &Camera, plan: &GroundPlane, start: &Start) -> Fit {
    let (w, h) = (f64::from(camera.width_px), f64::from(camera.height_px));
    let bounds = convex_hull(vec![[-0.5, -0.5], [w - 0.5, -0.5], [w - 0.5, h - 0.5], [-0.5, h - 0.5]]);
    let hull_area = area(hull);
    let s = start;
    let half = (s.width_m / 2.0).max(0.02);
    let ahead = |d: f64| [s.front[0] + s.away[0] * d, s.front[1] + s.away[1] * d];
    let view_yaw = s.away[1].atan2(s.away[0]);
    let cost = |solid: &Solid| mismatch(solid, camera, plan, hull, hull_area, &bounds);
    // Parameters → solid (sizes as logs, so they stay positive).
    let make = |kind: Kind, x: &[f64]| -> Solid {
        let e = |v: f64| v.clamp(-6.0, 2.0).exp();
        match kind {
            Kind::Box => Solid::Box { centre: [x[0], x[1]], yaw_rad: x[2], lx_m: e(x[3]), ly_m: e(x[4]), h_m: e(x[5]) },
            Kind::Cylinder => Solid::Cylinder { centre: [x[0], x[1]], r_m: e(x[2]), h_m: e(x[3]) },
            Kind::Sphere => Solid::Sphere { centre: [x[0], x[1]], r_m: e(x[2]) },
            Kind::Cone => Solid::Cone { centre: [x[0], x[1]], r_m: e(x[2]), h_m: e(x[3]) },
        }
    };
    let hl = s.height_m.max(0.05).ln();
    let pos_step = (0.3 * half).max(0.02);
    let starts: Vec<(Vec<f64>, Vec<f64>)> = match kind {
        Kind::Box => (0..4)
            .map(|k| {
                let yaw = view_yaw + f64::from(k) * std::f64::consts::FRAC_PI_8;
                // A box turned by `a` from the view shows its diagonal: sides of width / (|cos a| + |sin a|).
                let d = yaw - view_yaw;
                let side = (2.0 * half / (d.cos().abs() + d.sin().abs())).max(0.04);
                let c = ahead(side / 2.0);
                (vec![c[0], c[1], yaw, side.ln(), side.ln(), hl], vec![pos_step, pos_step, 0.25, 0.25, 0.25, 0.25])
            })
            .collect(),
        Kind::Cylinder | Kind::Cone => {
            let c = ahead(half);
            vec![(vec![c[0], c[1], half.ln(), hl], vec![pos_step, pos_step, 0.25, 0.25])]
        }
        Kind::Sphere => {
            let c = ahead(half);
            vec![(vec![c[0], c[1], half.ln()], vec![pos_step, pos_step, 0.25])]
        }
    };
    let mut best: Option<(Vec<f64>, f64)> = None;
    for (x0, step) in starts {
        let mut f = |x: &[f64]| cost(&make(kind, x));
        let (x, v) = nelder_mead(&mut f, &x0, &step, 700);
        // One restart from the optimum with a fresh, smaller simplex (Nelder–Mead can stall).
        let small: Vec<f64> = step.iter().map(|d| d * 0.3).collect();
        let (x, v2) = nelder_mead(&mut f, &x, &small, 400);
        let v = v.min(v2);
        if best.as_ref().is_none_or(|b| v < b.1) {
            best = Some((x, v));
        }
    }
    let (x, v) = best.unwrap_or_else(|| (vec![s.front[0], s.front[1], 0.0, 0.0, 0.0, 0.0], 10.0));
    let mut solid = make(kind, &x);
    if let Solid::Box { yaw_rad, lx_m, ly_m, centre, h_m } = solid {
        // Canonical form: yaw in (-π/2, π/2].
        let y = (yaw_rad + std::f64::consts::FRAC_PI_2).rem_euclid(std::f64::consts::PI) - std::f64::consts::FRAC_PI_2;
        solid = Solid::Box { centre, yaw_rad: y, lx_m, ly_m, h_m };
    }
    Fit { solid, cost: v }
}

/// The blob's measurements the fits start from (`hull` in pixels; `bottom` the lowest pixel row's
/// centre x and row, `x_range` the blob's leftmost and rightmost pixel edges).
pub fn start_from(camera: &Camera, plan: &GroundPlane, bottom: [f64; 2], x_range: [f64; 2], top_row: f64) -> Option<Start> {
    let g = |u: f64, v: f64| plan.ground_from_pixel(camera, &Point2::new(u, v)).ok().map(|p| [p.x, p.y]);
    let front = g(bottom[0], bottom[1] + 0.5)?;
    let l = g(x_range[0], bottom[1] + 0.5)?;
    let r = g(x_range[1], bottom[1] + 0.5)?;
    let n = front[0].hypot(front[1]).max(1e-9);
    let away = [front[0] / n, front[1] / n];
    let width_m = (r[0] - l[0]).hypot(r[1] - l[1]).max(0.02);
    // Height: the point above the footprint's centre whose projection is on the top row.
    let c = [front[0] + away[0] * width_m / 2.0, front[1] + away[1] * width_m / 2.0];
    let (mut lo, mut hi) = (0.0_f64, 4.0_f64);
    for _ in 0..40 {
        let mid = (lo + hi) / 2.0;
        let v = plan.pixel_from_plan(camera, &Point3::new(c[0], c[1], mid)).map_or(f64::NEG_INFINITY, |p| p.y);
        if v > top_row {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(Start { front, away, width_m, height_m: (lo + hi) / 2.0 })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rig() -> (Camera, GroundPlane) {
        let camera = Camera::pinhole(960, 544, 700.0, 700.0, 480.0, 272.0);
        let plan = GroundPlane::from_mount(2.5, 38f64.to_radians(), 0.0).unwrap();
        (camera, plan)
    }

    #[test]
    fn polygon_helpers() {
        let sq = convex_hull(vec![[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0], [1.0, 1.0]]);
        assert_eq!(sq.len(), 4);
        assert!((area(&sq) - 4.0).abs() < 1e-12);
        let other = convex_hull(vec![[1.0, 1.0], [3.0, 1.0], [3.0, 3.0], [1.0, 3.0]]);
        assert!((area(&clip(&sq, &other)) - 1.0).abs() < 1e-12);
        let mut f = |x: &[f64]| (x[0] - 1.0).powi(2) + 10.0 * (x[1] + 2.0).powi(2);
        let (x, v) = nelder_mead(&mut f, &[0.0, 0.0], &[0.5, 0.5], 2000);
        assert!(v < 1e-8 && (x[0] - 1.0).abs() < 1e-3 && (x[1] + 2.0).abs() < 1e-3, "{x:?} {v}");
    }

    /// Every solid, rendered as its own silhouette, is fitted back by its own kind within
    /// millimetres and explained worse by the other kinds.
    #[test]
    fn solids_are_recovered_from_their_silhouettes() {
        let (camera, plan) = rig();
        let truths = [
            Solid::Box { centre: [3.6, 0.5], yaw_rad: 0.6, lx_m: 0.45, ly_m: 0.3, h_m: 0.35 },
            Solid::Cylinder { centre: [3.2, -0.7], r_m: 0.15, h_m: 0.5 },
            Solid::Sphere { centre: [4.0, -0.2], r_m: 0.2 },
            Solid::Cone { centre: [3.0, 0.9], r_m: 0.18, h_m: 0.45 },
        ];
        for (i, truth) in truths.iter().enumerate() {
            let hull = truth.silhouette(&camera, &plan).unwrap();
            let ys = hull.iter().map(|p| p[1]).fold(f64::NEG_INFINITY, f64::max);
            let top = hull.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min);
            let xs = [hull.iter().map(|p| p[0]).fold(f64::INFINITY, f64::min), hull.iter().map(|p| p[0]).fold(f64::NEG_INFINITY, f64::max)];
            let bottom_x = hull.iter().copied().fold([0.0, f64::NEG_INFINITY], |a, p| if p[1] > a[1] { p } else { a })[0];
            let start = start_from(&camera, &plan, [bottom_x, ys - 0.5], xs, top).unwrap();
            let kinds = [Kind::Box, Kind::Cylinder, Kind::Sphere, Kind::Cone];
            let fits: Vec<Fit> = kinds.iter().map(|&k| fit(k, &hull, &camera, &plan, &start)).collect();
            let own = fits[i];
            let c = own.solid.footprint().centre();
            let tc = truth.footprint().centre();
            assert!(own.cost < 0.01, "{truth:?}: own fit cost {} ({:?})", own.cost, own.solid);
            assert!((c[0] - tc[0]).hypot(c[1] - tc[1]) < 0.01, "{truth:?} → {:?}", own.solid);
            assert!((own.solid.height_m() - truth.height_m()).abs() < 0.01, "{truth:?} → {:?}", own.solid);
            for (j, f) in fits.iter().enumerate() {
                if j != i {
                    assert!(f.cost > own.cost + 0.01, "{truth:?}: {:?} explains it as well ({} vs {})", kinds[j], f.cost, own.cost);
                }
            }
        }
    }
}
