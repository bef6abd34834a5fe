//! The ground geometry an evaluation scores with: the robot's body box as a polygon at a pose,
//! the gap between two convex polygons, and whether they overlap. Plan frame, m, rad.

/// The robot's body-box footprint (length along its heading, width across) at a pose, as four
/// corners counter-clockwise.
pub fn body_polygon(x_m: f64, y_m: f64, yaw_rad: f64, length_m: f64, width_m: f64) -> Vec<(f64, f64)> {
    let (c, s) = (yaw_rad.cos(), yaw_rad.sin());
    let (hl, hw) = (0.5 * length_m, 0.5 * width_m);
    [(hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw)].iter().map(|(a, b)| (x_m + c * a - s * b, y_m + s * a + c * b)).collect()
}

fn segment_distance(p: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 { (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / len2).clamp(0.0, 1.0) } else { 0.0 };
    (p.0 - a.0 - t * dx).hypot(p.1 - a.1 - t * dy)
}

/// Whether two convex polygons overlap (separating-axis test; touching counts as overlap).
pub fn overlaps(a: &[(f64, f64)], b: &[(f64, f64)]) -> bool {
    if a.len() < 3 || b.len() < 3 {
        return false;
    }
    for poly in [a, b] {
        for i in 0..poly.len() {
            let (p, q) = (poly[i], poly[(i + 1) % poly.len()]);
            let axis = (q.1 - p.1, p.0 - q.0);
            let proj = |v: &[(f64, f64)]| {
                v.iter().map(|w| w.0 * axis.0 + w.1 * axis.1).fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| (lo.min(x), hi.max(x)))
            };
            let ((a0, a1), (b0, b1)) = (proj(a), proj(b));
            if a1 < b0 || b1 < a0 {
                return false;
            }
        }
    }
    true
}

/// The gap between two convex polygons, m: 0 when they overlap.
pub fn gap(a: &[(f64, f64)], b: &[(f64, f64)]) -> f64 {
    if overlaps(a, b) {
        return 0.0;
    }
    let mut best = f64::INFINITY;
    for (p, q) in [(a, b), (b, a)] {
        for &v in p {
            for i in 0..q.len() {
                best = best.min(segment_distance(v, q[i], q[(i + 1) % q.len()]));
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_and_overlaps_of_boxes() {
        let robot = body_polygon(0.0, 0.0, 0.0, 0.6, 0.4);
        let square = |x: f64, y: f64| vec![(x - 0.2, y - 0.2), (x + 0.2, y - 0.2), (x + 0.2, y + 0.2), (x - 0.2, y + 0.2)];
        assert!((gap(&robot, &square(1.0, 0.0)) - 0.5).abs() < 1e-12);
        assert!(overlaps(&robot, &square(0.4, 0.0)) && gap(&robot, &square(0.4, 0.0)) == 0.0);
        // Turned a quarter: the robot's 0.6 m length lies across.
        let turned = body_polygon(0.0, 0.0, std::f64::consts::FRAC_PI_2, 0.6, 0.4);
        assert!((gap(&turned, &square(1.0, 0.0)) - 0.6).abs() < 1e-9);
        assert!(!overlaps(&robot, &square(0.0, 0.6)));
    }
}
