//! A small detector for a printed square marker on the floor (an ArUco or AprilTag's black outer
//! square, or any dark square on a light margin): the four image corners of its outer edge.
//!
//! In: an RGB image (`width × height × 3` bytes) and optionally a region to ignore (the robot's
//! box). Out: [`SquareCandidate`]s, largest first, each with its four corners in pixels (pixel
//! centres at integer coordinates) in hull order, refined to sub-pixel by a line fit on each side.
//!
//! The marker's identity is not decoded: the mount does not depend on which corner is which (a
//! square on the ground turned about its centre lies in the same plane), so the outer square is
//! all the estimate needs. Steps: local-mean threshold (dark = below the mean of a window by
//! [`MarkerConfig::contrast`]), 4-connected components, the convex hull of each component's
//! boundary, the largest-area quadrilateral in that hull, a quadrilateral test (the quad covers
//! at least [`MarkerConfig::min_quad_fill`] of the hull), then a total-least-squares line per side
//! through the boundary pixels near it, moved half a pixel outwards (a boundary pixel's centre
//! lies half a pixel inside the edge), and the corners as the lines' intersections.

use nalgebra::{Matrix2, Point2, Vector2};

/// Settings of [`find_squares`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerConfig {
    /// Threshold: a pixel is dark when its grey is below the window mean by this much (0–255).
    pub contrast: f64,
    /// Smallest side of a candidate quad, px.
    pub min_side_px: f64,
    /// Smallest ratio of the quad's area to its component hull's.
    pub min_quad_fill: f64,
    /// Smallest shortest-to-longest side ratio of a candidate (thinner ones are floor lines).
    pub min_side_ratio: f64,
}

impl Default for MarkerConfig {
    fn default() -> Self {
        Self { contrast: 20.0, min_side_px: 10.0, min_quad_fill: 0.93, min_side_ratio: 0.08 }
    }
}

/// A dark quadrilateral found in the image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SquareCandidate {
    /// Corners in hull order, px.
    pub corners: [Point2<f64>; 4],
    /// Its area, px².
    pub area_px2: f64,
    /// Shortest side over longest side.
    pub side_ratio: f64,
    /// The fraction of the quad's inner 60 % (its code area) that is light: brighter than halfway
    /// between the quad's dark edge and the floor just outside it (a marker's white cells: a fifth
    /// or more; a solid dark shape such as a robot's body: about 0).
    pub light_fraction: f64,
}

impl SquareCandidate {
    /// The centre of its corners, px.
    pub fn centre(&self) -> Point2<f64> {
        Point2::from(self.corners.iter().fold(Vector2::zeros(), |a, p| a + p.coords) / 4.0)
    }
}

/// Whether the image box `b` (`x0, y0, x1, y1`, px) is a marker rather than a robot: a square
/// candidate with a marker's light cells (a light fraction of at least 0.1) sits inside it and
/// covers at least a fifth of it. A detector trained on robots can take a printed marker for one.
pub fn box_holds_marker(b: Exclusion, squares: &[SquareCandidate]) -> bool {
    let (x0, y0, x1, y1) = b;
    let area = (x1 - x0).max(0.0) * (y1 - y0).max(0.0);
    squares.iter().any(|q| {
        let c = q.centre();
        c.x >= x0 && c.x <= x1 && c.y >= y0 && c.y <= y1 && q.light_fraction >= 0.1 && q.area_px2 >= 0.2 * area
    })
}

/// A rectangle to ignore, px: `(x0, y0, x1, y1)`.
pub type Exclusion = (f64, f64, f64, f64);

/// The dark squares of an image, largest first (see the module doc).
pub fn find_squares(width: u32, height: u32, rgb: &[u8], exclude: Option<Exclusion>, cfg: &MarkerConfig) -> Vec<SquareCandidate> {
    let (w, h) = (width as usize, height as usize);
    if rgb.len() < w * h * 3 || w < 8 || h < 8 {
        return Vec::new();
    }
    let grey: Vec<f64> = rgb.chunks_exact(3).take(w * h).map(|p| 0.299 * f64::from(p[0]) + 0.587 * f64::from(p[1]) + 0.114 * f64::from(p[2])).collect();
    // Integral image for the window means.
    let mut integral = vec![0.0f64; (w + 1) * (h + 1)];
    for y in 0..h {
        let mut row = 0.0;
        for x in 0..w {
            row += grey[y * w + x];
            integral[(y + 1) * (w + 1) + x + 1] = integral[y * (w + 1) + x + 1] + row;
        }
    }
    let r = (w.min(h) / 12).max(8);
    let mut dark = vec![false; w * h];
    for y in 0..h {
        let (y0, y1) = (y.saturating_sub(r), (y + r + 1).min(h));
        for x in 0..w {
            let (x0, x1) = (x.saturating_sub(r), (x + r + 1).min(w));
            let sum = integral[y1 * (w + 1) + x1] - integral[y0 * (w + 1) + x1] - integral[y1 * (w + 1) + x0] + integral[y0 * (w + 1) + x0];
            let mean = sum / ((y1 - y0) * (x1 - x0)) as f64;
            dark[y * w + x] = grey[y * w + x] < mean - cfg.contrast;
        }
    }
    let mut label = vec![0u32; w * h];
    let mut next = 0u32;
    let mut out = Vec::new();
    let mut stack = Vec::new();
    for start in 0..w * h {
        if !dark[start] || label[start] != 0 {
            continue;
        }
        next += 1;
        label[start] = next;
        stack.push(start);
        let mut pixels = Vec::new();
        while let Some(i) = stack.pop() {
            pixels.push(i);
            let (x, y) = (i % w, i / w);
            let mut visit = |j: usize| {
                if dark[j] && label[j] == 0 {
                    label[j] = next;
                    stack.push(j);
                }
            };
            if x > 0 {
                visit(i - 1);
            }
            if x + 1 < w {
                visit(i + 1);
            }
            if y > 0 {
                visit(i - w);
            }
            if y + 1 < h {
                visit(i + w);
            }
        }
        if pixels.len() < 40 {
            continue;
        }
        let inside = |j: usize| dark[j] && label[j] == next;
        let boundary: Vec<Point2<f64>> = pixels
            .iter()
            .filter(|&&i| {
                let (x, y) = (i % w, i / w);
                x == 0 || y == 0 || x + 1 == w || y + 1 == h || !inside(i - 1) || !inside(i + 1) || !inside(i - w) || !inside(i + w)
            })
            .map(|&i| Point2::new((i % w) as f64, (i / w) as f64))
            .collect();
        if let Some(mut c) = quad_of(&boundary, pixels.len(), cfg) {
            c.light_fraction = light_fraction(&grey, w, h, &c.corners);
            let centre = c.corners.iter().fold(Vector2::zeros(), |a, p| a + p.coords) / 4.0;
            let excluded = exclude.is_some_and(|(x0, y0, x1, y1)| centre.x >= x0 && centre.x <= x1 && centre.y >= y0 && centre.y <= y1);
            let touches_border = c.corners.iter().any(|p| p.x < 1.0 || p.y < 1.0 || p.x > (w - 2) as f64 || p.y > (h - 2) as f64);
            if !excluded && !touches_border {
                out.push(c);
            }
        }
    }
    out.sort_by(|a, b| b.area_px2.total_cmp(&a.area_px2));
    out
}

/// See [`SquareCandidate::light_fraction`]: samples on a 10 × 10 grid over the quad's inner 60 %
/// (bilinear in its corners), its edge 4 % inside the corners, the floor 12 % outside.
fn light_fraction(grey: &[f64], w: usize, h: usize, q: &[Point2<f64>; 4]) -> f64 {
    let at = |p: Vector2<f64>| {
        let (x, y) = (p.x.round(), p.y.round());
        (x >= 0.0 && y >= 0.0 && (x as usize) < w && (y as usize) < h).then(|| grey[y as usize * w + x as usize])
    };
    let bilinear = |s: f64, t: f64| q[0].coords * (1.0 - s) * (1.0 - t) + q[1].coords * s * (1.0 - t) + q[2].coords * s * t + q[3].coords * (1.0 - s) * t;
    let ring = |scale: f64| {
        let mut v = Vec::new();
        for k in 0..32 {
            let u = (f64::from(k) + 0.5) / 8.0;
            let (side, f) = ((u as usize) % 4, u.fract());
            let (s, t) = match side {
                0 => (f, 0.0),
                1 => (1.0, f),
                2 => (1.0 - f, 1.0),
                _ => (0.0, 1.0 - f),
            };
            v.extend(at(bilinear(0.5, 0.5) + (bilinear(s, t) - bilinear(0.5, 0.5)) * scale));
        }
        v.iter().sum::<f64>() / v.len().max(1) as f64
    };
    let (edge, floor) = (ring(0.96), ring(1.12));
    let mid = 0.5 * (edge + floor);
    let mut n = 0usize;
    let mut light = 0usize;
    for i in 0..10 {
        for j in 0..10 {
            let (s, t) = (0.2 + 0.6 * (f64::from(i) + 0.5) / 10.0, 0.2 + 0.6 * (f64::from(j) + 0.5) / 10.0);
            if let Some(g) = at(bilinear(s, t)) {
                n += 1;
                light += usize::from(g > mid);
            }
        }
    }
    light as f64 / n.max(1) as f64
}

fn cross(o: &Point2<f64>, a: &Point2<f64>, b: &Point2<f64>) -> f64 {
    (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x)
}

/// Andrew's monotone chain.
fn convex_hull(points: &[Point2<f64>]) -> Vec<Point2<f64>> {
    let mut p: Vec<Point2<f64>> = points.to_vec();
    p.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let mut hull: Vec<Point2<f64>> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &Point2<f64>>> = if pass == 0 { Box::new(p.iter()) } else { Box::new(p.iter().rev()) };
        for q in iter {
            while hull.len() >= start + 2 && cross(&hull[hull.len() - 2], &hull[hull.len() - 1], q) <= 0.0 {
                hull.pop();
            }
            hull.push(*q);
        }
        hull.pop();
    }
    hull
}

fn polygon_area(p: &[Point2<f64>]) -> f64 {
    let n = p.len();
    (0..n).map(|i| p[i].x * p[(i + 1) % n].y - p[(i + 1) % n].x * p[i].y).sum::<f64>().abs() / 2.0
}

/// The largest quad in the component's hull, refined, if the component is quad-shaped.
fn quad_of(boundary: &[Point2<f64>], pixel_count: usize, cfg: &MarkerConfig) -> Option<SquareCandidate> {
    let hull = convex_hull(boundary);
    let n = hull.len();
    if n < 4 {
        return None;
    }
    // The largest quad with vertices on the hull: every pair as its diagonal, with the farthest
    // vertex on each side (a flat quad's farthest pair can be a side, not a diagonal). Hulls of
    // pixel sets have few vertices; a long one is thinned to bound the cubic search.
    let step = n.div_ceil(120);
    let idx: Vec<usize> = (0..n).step_by(step).collect();
    let (mut best, mut quad) = (0.0, None);
    for (ii, &a) in idx.iter().enumerate() {
        for &c in &idx[ii + 1..] {
            let (mut b, mut bd, mut d, mut dd) = (a, 0.0, a, 0.0);
            for &k in &idx {
                let s = cross(&hull[a], &hull[c], &hull[k]);
                if s > bd {
                    (b, bd) = (k, s);
                }
                if -s > dd {
                    (d, dd) = (k, -s);
                }
            }
            if bd > 0.0 && dd > 0.0 && bd + dd > best {
                best = bd + dd;
                quad = Some((a, b, c, d));
            }
        }
    }
    let (a, b, c, d) = quad?;
    let rough = [hull[a], hull[b], hull[c], hull[d]];
    let hull_area = polygon_area(&hull);
    let quad_area = polygon_area(&rough);
    if quad_area < cfg.min_quad_fill * hull_area || quad_area.is_nan() || (pixel_count as f64) < 0.2 * quad_area {
        return None;
    }
    let corners = refine(&rough, boundary).unwrap_or(rough);
    let sides: Vec<f64> = (0..4).map(|i| (corners[(i + 1) % 4] - corners[i]).norm()).collect();
    let (lo, hi) = sides.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &s| (lo.min(s), hi.max(s)));
    let side_ratio = lo / hi;
    if lo < cfg.min_side_px || side_ratio < cfg.min_side_ratio {
        return None;
    }
    Some(SquareCandidate { corners, area_px2: polygon_area(&corners), side_ratio, light_fraction: 0.0 })
}

/// Sub-pixel corners: a line per side through the boundary pixels near it, moved half a pixel
/// outwards, intersected.
fn refine(rough: &[Point2<f64>; 4], boundary: &[Point2<f64>]) -> Option<[Point2<f64>; 4]> {
    let centre = rough.iter().fold(Vector2::zeros(), |a, p| a + p.coords) / 4.0;
    let mut lines = [(Vector2::zeros(), 0.0f64); 4];
    for i in 0..4 {
        let (p, q) = (rough[i], rough[(i + 1) % 4]);
        let len = (q - p).norm();
        let dir = (q - p) / len;
        let near: Vec<Vector2<f64>> = boundary
            .iter()
            .filter(|b| {
                let t = (*b - p).dot(&dir) / len;
                let off = cross(&p, &q, b).abs() / len;
                (0.1..=0.9).contains(&t) && off <= 2.5
            })
            .map(|b| b.coords)
            .collect();
        if near.len() < 4 {
            return None;
        }
        let mean = near.iter().fold(Vector2::zeros(), |a, v| a + v) / near.len() as f64;
        let cov = near.iter().fold(Matrix2::zeros(), |a, v| a + (v - mean) * (v - mean).transpose());
        let eig = cov.symmetric_eigen();
        let k = if eig.eigenvalues[0] < eig.eigenvalues[1] { 0 } else { 1 };
        let mut normal: Vector2<f64> = eig.eigenvectors.column(k).into_owned();
        // Outward: away from the quad's centre.
        if normal.dot(&(mean - centre)) < 0.0 {
            normal = -normal;
        }
        lines[i] = (normal, normal.dot(&mean) + 0.5);
    }
    let mut out = [Point2::origin(); 4];
    for i in 0..4 {
        // Corner i lies on side i−1 and side i.
        let (n1, d1) = lines[(i + 3) % 4];
        let (n2, d2) = lines[i];
        let m = Matrix2::new(n1.x, n1.y, n2.x, n2.y);
        let p = m.try_inverse()? * Vector2::new(d1, d2);
        if !(p.x.is_finite() && p.y.is_finite()) || (p - rough[i].coords).norm() > 4.0 {
            return None;
        }
        out[i] = Point2::from(p);
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A light-grey image with a black quad (anti-aliased by 4×4 supersampling) and a light inner
    /// square (a marker's border ring), corners `q` in px.
    fn image_with_quad(w: u32, h: u32, q: &[Point2<f64>; 4], inner: f64) -> Vec<u8> {
        let centre = q.iter().fold(Vector2::zeros(), |a, p| a + p.coords) / 4.0;
        let inside = |x: f64, y: f64, s: f64| {
            let pts: Vec<Point2<f64>> = q.iter().map(|p| Point2::from(centre + (p.coords - centre) * s)).collect();
            let t = Point2::new(x, y);
            let sg: Vec<f64> = (0..4).map(|i| cross(&pts[i], &pts[(i + 1) % 4], &t)).collect();
            sg.iter().all(|&v| v >= 0.0) || sg.iter().all(|&v| v <= 0.0)
        };
        let mut out = vec![0u8; (w * h * 3) as usize];
        for y in 0..h {
            for x in 0..w {
                let mut acc = 0.0f64;
                for sy in 0..4 {
                    for sx in 0..4 {
                        let (fx, fy) = (f64::from(x) - 0.375 + 0.25 * f64::from(sx), f64::from(y) - 0.375 + 0.25 * f64::from(sy));
                        acc += if inside(fx, fy, 1.0) && !(inner > 0.0 && inside(fx, fy, inner)) { 20.0 } else { 200.0 };
                    }
                }
                let v = (acc / 16.0).round() as u8;
                let i = ((y * w + x) * 3) as usize;
                out[i..i + 3].copy_from_slice(&[v, v, v]);
            }
        }
        out
    }

    #[test]
    fn finds_a_perspective_square_to_a_fraction_of_a_pixel() {
        let q = [Point2::new(100.3, 80.7), Point2::new(190.2, 84.1), Point2::new(205.6, 140.4), Point2::new(88.9, 135.2)];
        let img = image_with_quad(320, 200, &q, 0.6);
        let found = find_squares(320, 200, &img, None, &MarkerConfig::default());
        assert_eq!(found.len(), 1, "{found:?}");
        for t in &q {
            let nearest = found[0].corners.iter().map(|c| (c - t).norm()).fold(f64::INFINITY, f64::min);
            assert!(nearest < 0.35, "corner {t} off by {nearest} px: {:?}", found[0].corners);
        }
    }

    #[test]
    fn ignores_excluded_regions_thin_lines_and_blobs() {
        let q = [Point2::new(100.0, 80.0), Point2::new(190.0, 80.0), Point2::new(190.0, 150.0), Point2::new(100.0, 150.0)];
        let img = image_with_quad(320, 200, &q, 0.6);
        assert!(find_squares(320, 200, &img, Some((90.0, 70.0, 200.0, 160.0)), &MarkerConfig::default()).is_empty());
        // The ring is a marker; a box around it holds one, a box elsewhere does not.
        let found = find_squares(320, 200, &img, None, &MarkerConfig::default());
        assert!(found[0].light_fraction > 0.2, "{}", found[0].light_fraction);
        assert!(box_holds_marker((95.0, 75.0, 195.0, 155.0), &found));
        assert!(!box_holds_marker((200.0, 75.0, 300.0, 155.0), &found));
        // A solid dark quad (a robot's dark body) is not a marker.
        let solid = find_squares(320, 200, &image_with_quad(320, 200, &q, 0.0), None, &MarkerConfig::default());
        assert!(solid[0].light_fraction < 0.05 && !box_holds_marker((95.0, 75.0, 195.0, 155.0), &solid), "{}", solid[0].light_fraction);
        // A thin line.
        let line = [Point2::new(20.0, 100.0), Point2::new(300.0, 100.0), Point2::new(300.0, 103.0), Point2::new(20.0, 103.0)];
        let img = image_with_quad(320, 200, &line, 0.0);
        assert!(find_squares(320, 200, &img, None, &MarkerConfig::default()).is_empty());
        // A disc is not a quad.
        let (w, h) = (200u32, 200u32);
        let mut img = vec![200u8; (w * h * 3) as usize];
        for y in 0..h {
            for x in 0..w {
                if (f64::from(x) - 100.0).hypot(f64::from(y) - 100.0) < 40.0 {
                    let i = ((y * w + x) * 3) as usize;
                    img[i..i + 3].copy_from_slice(&[20, 20, 20]);
                }
            }
        }
        assert!(find_squares(w, h, &img, None, &MarkerConfig::default()).is_empty());
    }
}
