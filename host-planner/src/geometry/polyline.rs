//! Polylines in the plane (metres): their length and the distance of a point to them.

/// Length of the polyline through `points`, m (0 for fewer than two points).
pub fn length(points: impl IntoIterator<Item = (f64, f64)>) -> f64 {
    let mut it = points.into_iter();
    let Some(mut a) = it.next() else { return 0.0 };
    it.map(|b| {
        let d = (b.0 - a.0).hypot(b.1 - a.1);
        a = b;
        d
    })
    .sum()
}

/// Distance from `p` to the polyline `path`, m: to its one point when it has one, infinite when
/// it is empty.
pub fn distance_to(p: (f64, f64), path: &[(f64, f64)]) -> f64 {
    if let [only] = path {
        return (p.0 - only.0).hypot(p.1 - only.1);
    }
    path.windows(2)
        .map(|w| {
            let (a, b) = (w[0], w[1]);
            let (dx, dy) = (b.0 - a.0, b.1 - a.1);
            let l2 = dx * dx + dy * dy;
            let t = if l2 > 0.0 { (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / l2).clamp(0.0, 1.0) } else { 0.0 };
            (p.0 - a.0 - t * dx).hypot(p.1 - a.1 - t * dy)
        })
        .fold(f64::INFINITY, f64::min)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn length_and_distance_of_an_l() {
        let p = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0)];
        assert!((length(p) - 2.0).abs() < 1e-12);
        assert_eq!(length([(3.0, 4.0)]), 0.0);
        assert!((distance_to((0.5, 0.2), &p) - 0.2).abs() < 1e-12);
        assert!((distance_to((1.3, 0.5), &p) - 0.3).abs() < 1e-12);
        assert!((distance_to((-1.0, 0.0), &p) - 1.0).abs() < 1e-12);
        assert!((distance_to((3.0, 4.0), &[(0.0, 0.0)]) - 5.0).abs() < 1e-12);
        assert!(distance_to((0.0, 0.0), &[]).is_infinite());
    }
}
