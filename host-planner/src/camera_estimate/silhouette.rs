//! The robot's silhouette inside its detection box, and its support function.
//!
//! In: an RGB image and the robot's detection box (pixels). Out: a [`Silhouette`]: the boundary
//! pixels of what differs from the floor around the box, and its support function
//! `h(θ) = max_p (p · (cos θ, sin θ))` at [`DIRECTIONS`] evenly spaced directions (pixels, over the
//! mask pixels' centres; see [`SUPPORT_EXTENT`]).
//!
//! Why the support function: the convex hull of a rigid robot's silhouette is the hull of its
//! outline's projected points, whatever the robot's shape, and the support function of a convex
//! set is a handful of numbers that the fit can compare with the model's projection. At the
//! four axis directions it is the bounding box; the diagonals add what a box cannot say (how
//! much of the top face shows, how the outline turns), which is what fixes the camera's pitch.
//!
//! The floor model: the colours of a ring of pixels around the box (a margin of
//! [`RING_MARGIN`] of the box's size), clustered into [`CLUSTERS`] colours; a pixel inside the box
//! is the robot's when its colour is farther from every floor colour than the ring's own 98th
//! percentile distance (and at least [`MIN_THRESHOLD`] grey levels). Components smaller than 1 %
//! of the box are dropped.

use crate::geometry::BoundingBox;

/// Support directions over the full circle.
pub const DIRECTIONS: usize = 16;
/// The floor ring's width, as a fraction of the box's larger side.
pub const RING_MARGIN: f64 = 0.15;
/// Floor colour clusters.
pub const CLUSTERS: usize = 4;
/// How far past a mask pixel's centre its edge is taken to lie, px (times `|cos θ| + |sin θ|`).
/// 0: an edge pixel enters the mask when the robot covers only part of it (anti-aliasing, JPEG),
/// so on average its centre, not its outer side, is at the edge. Measured on the seed-24 scenes of
/// `scripts/camera/make_scenes.py` (robot alone, the render's box): with a whole pixel's extent
/// (0.5) 11 of 22 estimates met the goal, with 0 15 of 21, with −0.3 15 of 21.
pub const SUPPORT_EXTENT: f64 = 0.0;
/// Smallest colour distance that counts as "not floor" (RGB Euclidean, 0–441).
pub const MIN_THRESHOLD: f64 = 28.0;

/// The robot's silhouette.
#[derive(Debug, Clone, PartialEq)]
pub struct Silhouette {
    /// Support function at `θ_k = 2πk / DIRECTIONS`, px.
    pub support_px: [f64; DIRECTIONS],
    /// The mask's bounding box, px (pixel edges).
    pub bbox: BoundingBox,
    /// Mask pixels.
    pub pixels: usize,
    /// The fraction of the box's pixels in the mask.
    pub fill: f64,
}

/// The unit direction of support index `k`.
pub fn direction(k: usize) -> (f64, f64) {
    let t = std::f64::consts::TAU * k as f64 / DIRECTIONS as f64;
    (t.cos(), t.sin())
}

/// The support function of a point set (pixel centres, no extent), px.
pub fn support_of_points(points: impl Iterator<Item = (f64, f64)> + Clone) -> [f64; DIRECTIONS] {
    let mut out = [f64::NEG_INFINITY; DIRECTIONS];
    for (k, o) in out.iter_mut().enumerate() {
        let (c, s) = direction(k);
        for (x, y) in points.clone() {
            *o = o.max(x * c + y * s);
        }
    }
    out
}

fn dist2(a: [f64; 3], b: [f64; 3]) -> f64 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)
}

/// The silhouette of the robot in `detection` (see the module doc); `None` when nothing in the
/// box stands out from the floor around it.
pub fn silhouette(width: u32, height: u32, rgb: &[u8], detection: &BoundingBox) -> Option<Silhouette> {
    let (w, h) = (width as i64, height as i64);
    if rgb.len() < (w * h * 3) as usize {
        return None;
    }
    let px = |x: i64, y: i64| {
        let i = ((y * w + x) * 3) as usize;
        [f64::from(rgb[i]), f64::from(rgb[i + 1]), f64::from(rgb[i + 2])]
    };
    let size = (detection.u_max_px - detection.u_min_px).max(detection.v_max_px - detection.v_min_px);
    let pad = 2.0 + 0.03 * size;
    let margin = RING_MARGIN * size + pad;
    let clamp_x = |v: f64| (v.floor() as i64).clamp(0, w - 1);
    let clamp_y = |v: f64| (v.floor() as i64).clamp(0, h - 1);
    let (bx0, by0, bx1, by1) = (clamp_x(detection.u_min_px - pad), clamp_y(detection.v_min_px - pad), clamp_x(detection.u_max_px + pad), clamp_y(detection.v_max_px + pad));
    let (rx0, ry0, rx1, ry1) = (clamp_x(detection.u_min_px - margin), clamp_y(detection.v_min_px - margin), clamp_x(detection.u_max_px + margin), clamp_y(detection.v_max_px + margin));
    let mut ring = Vec::new();
    for y in ry0..=ry1 {
        for x in rx0..=rx1 {
            if x < bx0 || x > bx1 || y < by0 || y > by1 {
                ring.push(px(x, y));
            }
        }
    }
    if ring.len() < 50 {
        return None;
    }
    // k-means on the ring's colours, started at grey-level quantiles (deterministic).
    let mut by_grey: Vec<[f64; 3]> = ring.clone();
    by_grey.sort_by(|a, b| (a[0] + a[1] + a[2]).total_cmp(&(b[0] + b[1] + b[2])));
    let mut centres: Vec<[f64; 3]> = (0..CLUSTERS).map(|k| by_grey[(by_grey.len() - 1) * (2 * k + 1) / (2 * CLUSTERS)]).collect();
    for _ in 0..8 {
        let mut sums = [([0.0; 3], 0usize); CLUSTERS];
        for c in &ring {
            let k = (0..CLUSTERS).min_by(|&a, &b| dist2(*c, centres[a]).total_cmp(&dist2(*c, centres[b]))).unwrap_or(0);
            for (acc, v) in sums[k].0.iter_mut().zip(c) {
                *acc += v;
            }
            sums[k].1 += 1;
        }
        for (k, (s, n)) in sums.iter().enumerate() {
            if *n > 0 {
                centres[k] = [s[0] / *n as f64, s[1] / *n as f64, s[2] / *n as f64];
            }
        }
    }
    let nearest = |c: [f64; 3]| centres.iter().map(|m| dist2(c, *m)).fold(f64::INFINITY, f64::min).sqrt();
    let mut ring_d: Vec<f64> = ring.iter().map(|c| nearest(*c)).collect();
    ring_d.sort_by(f64::total_cmp);
    let threshold = ring_d[(ring_d.len() - 1) * 98 / 100].max(MIN_THRESHOLD);
    let (bw, bh) = ((bx1 - bx0 + 1) as usize, (by1 - by0 + 1) as usize);
    let mut mask = vec![false; bw * bh];
    for y in 0..bh {
        for x in 0..bw {
            mask[y * bw + x] = nearest(px(bx0 + x as i64, by0 + y as i64)) > threshold;
        }
    }
    // Drop small components (8-connected).
    let mut label = vec![0u32; bw * bh];
    let mut next = 0;
    let mut keep = vec![false; bw * bh];
    let min_component = (bw * bh / 100).max(4);
    let mut stack = Vec::new();
    for s in 0..bw * bh {
        if !mask[s] || label[s] != 0 {
            continue;
        }
        next += 1;
        label[s] = next;
        stack.push(s);
        let mut members = Vec::new();
        while let Some(i) = stack.pop() {
            members.push(i);
            let (x, y) = ((i % bw) as i64, (i / bw) as i64);
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let (nx, ny) = (x + dx, y + dy);
                    if nx < 0 || ny < 0 || nx >= bw as i64 || ny >= bh as i64 {
                        continue;
                    }
                    let j = ny as usize * bw + nx as usize;
                    if mask[j] && label[j] == 0 {
                        label[j] = next;
                        stack.push(j);
                    }
                }
            }
        }
        if members.len() >= min_component {
            for i in members {
                keep[i] = true;
            }
        }
    }
    let pixels = keep.iter().filter(|&&k| k).count();
    if pixels == 0 {
        return None;
    }
    let coords = || {
        keep.iter().enumerate().filter(|(_, k)| **k).map(move |(i, _)| ((bx0 + (i % bw) as i64) as f64, (by0 + (i / bw) as i64) as f64))
    };
    let mut support = support_of_points(coords());
    for (k, s) in support.iter_mut().enumerate() {
        let (c, sn) = direction(k);
        *s += SUPPORT_EXTENT * (c.abs() + sn.abs());
    }
    let (mut u0, mut v0, mut u1, mut v1) = (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
    for (x, y) in coords() {
        u0 = u0.min(x - 0.5);
        v0 = v0.min(y - 0.5);
        u1 = u1.max(x + 0.5);
        v1 = v1.max(y + 0.5);
    }
    Some(Silhouette { support_px: support, bbox: BoundingBox { u_min_px: u0, v_min_px: v0, u_max_px: u1, v_max_px: v1 }, pixels, fill: pixels as f64 / (bw * bh) as f64 })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_square_on_a_striped_floor_has_the_square_s_support() {
        let (w, h) = (200u32, 160u32);
        let mut img = vec![0u8; (w * h * 3) as usize];
        for y in 0..h {
            for x in 0..w {
                let floor = if x % 20 < 3 { [150, 150, 140] } else { [190, 185, 175] };
                let robot = (60..100).contains(&x) && (50..90).contains(&y);
                let c = if robot { [230, 220, 20] } else { floor };
                let i = ((y * w + x) * 3) as usize;
                img[i..i + 3].copy_from_slice(&c);
            }
        }
        let det = BoundingBox { u_min_px: 57.0, v_min_px: 47.0, u_max_px: 103.0, v_max_px: 93.0 };
        let s = silhouette(w, h, &img, &det).unwrap();
        assert_eq!(s.pixels, 1600);
        assert_eq!(s.bbox, BoundingBox { u_min_px: 59.5, v_min_px: 49.5, u_max_px: 99.5, v_max_px: 89.5 });
        // Direction 0 is +x: the rightmost pixel centre; direction 2 (45°) the corner pixel's
        // centre (99, 89)·(1,1)/√2.
        assert!((s.support_px[0] - 99.0).abs() < 1e-9);
        assert!((s.support_px[2] - (99.0 + 89.0) / 2f64.sqrt()).abs() < 1e-9);
    }

    #[test]
    fn nothing_but_floor_gives_none() {
        let (w, h) = (100u32, 100u32);
        let img = vec![128u8; (w * h * 3) as usize];
        let det = BoundingBox { u_min_px: 30.0, v_min_px: 30.0, u_max_px: 60.0, v_max_px: 60.0 };
        assert_eq!(silhouette(w, h, &img, &det), None);
    }
}
