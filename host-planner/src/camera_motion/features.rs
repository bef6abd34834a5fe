//! Shi–Tomasi corners and pyramidal Lucas–Kanade tracking (Bouguet's formulation) over
//! [`GrayImage`]s.
//!
//! In: grayscale frames (pixels, `0..=255`). Out: corner positions and their tracked positions in
//! another frame, pixels of that frame (sub-pixel, `f32`). No allocation per tracked point beyond
//! the window buffers kept in [`LkTracker`].

// `!(x > limit)` is deliberate: it rejects NaN along with the out-of-range values.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::image::{GrayImage, Pyramid};

/// Settings of [`detect_corners`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CornerConfig {
    /// Most corners returned.
    pub max_corners: usize,
    /// Keep corners whose score is at least this fraction of the strongest one.
    pub quality: f32,
    /// Smallest distance between two corners, px.
    pub min_distance_px: f32,
    /// Corners closer than this to the image border are dropped, px.
    pub border_px: usize,
}

impl Default for CornerConfig {
    fn default() -> Self {
        Self { max_corners: 600, quality: 0.005, min_distance_px: 10.0, border_px: 12 }
    }
}

/// A corner: position in pixels and its Shi–Tomasi score (smallest eigenvalue of the structure
/// tensor over a 5×5 window of Sobel gradients).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Corner {
    /// x, px.
    pub x: f32,
    /// y, px.
    pub y: f32,
    /// Score.
    pub score: f32,
}

/// Shi–Tomasi corners of `img` where `allowed(x, y)` holds, strongest first, spread out by
/// `min_distance_px` (greedy, on a grid of that cell size).
pub fn detect_corners(img: &GrayImage, cfg: &CornerConfig, allowed: impl Fn(usize, usize) -> bool) -> Vec<Corner> {
    let (w, h) = (img.width, img.height);
    if w < 8 || h < 8 {
        return Vec::new();
    }
    // Sobel gradients (interior), products.
    let n = w * h;
    let (mut ixx, mut iyy, mut ixy) = (vec![0.0f32; n], vec![0.0f32; n], vec![0.0f32; n]);
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            let p = |dx: isize, dy: isize| img.data[(y as isize + dy) as usize * w + (x as isize + dx) as usize];
            let gx = (p(1, -1) + 2.0 * p(1, 0) + p(1, 1)) - (p(-1, -1) + 2.0 * p(-1, 0) + p(-1, 1));
            let gy = (p(-1, 1) + 2.0 * p(0, 1) + p(1, 1)) - (p(-1, -1) + 2.0 * p(0, -1) + p(1, -1));
            let i = y * w + x;
            ixx[i] = gx * gx;
            iyy[i] = gy * gy;
            ixy[i] = gx * gy;
        }
    }
    let box5 = |src: &[f32]| -> Vec<f32> {
        let mut tmp = vec![0.0f32; n];
        for y in 0..h {
            let row = &src[y * w..(y + 1) * w];
            let mut s: f32 = row[..5.min(w)].iter().sum();
            for x in 2..w.saturating_sub(2) {
                tmp[y * w + x] = s;
                if x + 3 < w {
                    s += row[x + 3] - row[x - 2];
                }
            }
        }
        let mut out = vec![0.0f32; n];
        for x in 0..w {
            let mut s: f32 = (0..5.min(h)).map(|y| tmp[y * w + x]).sum();
            for y in 2..h.saturating_sub(2) {
                out[y * w + x] = s;
                if y + 3 < h {
                    s += tmp[(y + 3) * w + x] - tmp[(y - 2) * w + x];
                }
            }
        }
        out
    };
    let (sxx, syy, sxy) = (box5(&ixx), box5(&iyy), box5(&ixy));
    let mut score = vec![0.0f32; n];
    let mut max_score = 0.0f32;
    let b = cfg.border_px.max(3);
    for y in b..h.saturating_sub(b) {
        for x in b..w.saturating_sub(b) {
            let i = y * w + x;
            let (a, c, bb) = (sxx[i], syy[i], sxy[i]);
            let l = 0.5 * (a + c) - (0.25 * (a - c) * (a - c) + bb * bb).sqrt();
            score[i] = l;
            if l > max_score && allowed(x, y) {
                max_score = l;
            }
        }
    }
    if !(max_score > 0.0) {
        return Vec::new();
    }
    let threshold = cfg.quality * max_score;
    let mut candidates = Vec::new();
    for y in b..h.saturating_sub(b) {
        for x in b..w.saturating_sub(b) {
            let i = y * w + x;
            let s = score[i];
            if s < threshold {
                continue;
            }
            // 3×3 local maximum.
            let mut is_max = true;
            'nb: for dy in [-1isize, 0, 1] {
                for dx in [-1isize, 0, 1] {
                    if (dx, dy) != (0, 0) && score[(y as isize + dy) as usize * w + (x as isize + dx) as usize] > s {
                        is_max = false;
                        break 'nb;
                    }
                }
            }
            if is_max && allowed(x, y) {
                candidates.push(Corner { x: x as f32, y: y as f32, score: s });
            }
        }
    }
    candidates.sort_by(|a, b| b.score.total_cmp(&a.score));
    let cell = cfg.min_distance_px.max(1.0);
    let (gw, gh) = ((w as f32 / cell).ceil() as usize + 1, (h as f32 / cell).ceil() as usize + 1);
    let mut grid: Vec<Vec<(f32, f32)>> = vec![Vec::new(); gw * gh];
    let mut out = Vec::new();
    let d2 = cell * cell;
    for c in candidates {
        if out.len() >= cfg.max_corners {
            break;
        }
        let (gx, gy) = ((c.x / cell) as usize, (c.y / cell) as usize);
        let mut ok = true;
        'g: for yy in gy.saturating_sub(1)..(gy + 2).min(gh) {
            for xx in gx.saturating_sub(1)..(gx + 2).min(gw) {
                for &(px, py) in &grid[yy * gw + xx] {
                    if (px - c.x).powi(2) + (py - c.y).powi(2) < d2 {
                        ok = false;
                        break 'g;
                    }
                }
            }
        }
        if ok {
            grid[gy * gw + gx].push((c.x, c.y));
            out.push(c);
        }
    }
    out
}

/// Settings of the pyramidal Lucas–Kanade tracker.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LkConfig {
    /// Half window size, px (the window is `2r + 1` square).
    pub window_radius: usize,
    /// Pyramid levels used (1 = no pyramid).
    pub levels: usize,
    /// Iterations per level.
    pub max_iterations: usize,
    /// Stop iterating when the update is below this, px.
    pub epsilon_px: f32,
    /// Smallest eigenvalue of the window's gradient matrix, per window pixel (intensity² units);
    /// below it the window is textureless and the point is lost.
    pub min_eigen: f32,
}

impl Default for LkConfig {
    fn default() -> Self {
        Self { window_radius: 7, levels: 4, max_iterations: 20, epsilon_px: 0.01, min_eigen: 1.0 }
    }
}

/// A point's windows on every pyramid level of the image it was found in: intensities, central-
/// difference gradients and the inverse-compositional normal matrix. Made once per keyframe point
/// by [`LkTracker::template`]; tracking the point into any later frame reuses it, so each frame
/// costs only the windows sampled in that frame.
#[derive(Debug, Clone)]
pub struct PointTemplate {
    /// The point, pixels of the image it was made from.
    pub p: (f32, f32),
    /// Per level (finest first): `[intensity, gx, gy]` windows, each `(2r+1)²`, concatenated.
    data: Vec<f32>,
    /// Per level `(gxx, gyy, gxy)`, or `None` where the window is textureless.
    normal: Vec<Option<(f32, f32, f32)>>,
}

/// A reusable pyramidal Lucas–Kanade tracker.
#[derive(Debug, Clone)]
pub struct LkTracker {
    cfg: LkConfig,
    /// `(2r+3)²` samples (the window with a one-pixel ring for the gradients).
    ring: Vec<f32>,
    scratch: PointTemplate,
}

/// Bilinear samples of the `side × side` window whose top-left sample sits at `(x, y)` (pixels,
/// sub-pixel), written row-major into `out`. All samples share one fractional offset, so the
/// interior case is four multiply-adds per sample on contiguous rows; a window touching the
/// border falls back to clamped sampling.
#[inline]
fn sample_window(img: &GrayImage, x: f32, y: f32, side: usize, out: &mut [f32]) {
    let (xf, yf) = (x.floor(), y.floor());
    let (ax, ay) = (x - xf, y - yf);
    let (x0, y0) = (xf as isize, yf as isize);
    let w = img.width;
    if x0 >= 0 && y0 >= 0 && (x0 as usize) + side < w && (y0 as usize) + side < img.height {
        let (w00, w01, w10, w11) = ((1.0 - ax) * (1.0 - ay), ax * (1.0 - ay), (1.0 - ax) * ay, ax * ay);
        let d = &img.data;
        for (j, row) in out.chunks_exact_mut(side).take(side).enumerate() {
            let i0 = (y0 as usize + j) * w + x0 as usize;
            let top = &d[i0..i0 + side + 1];
            let bot = &d[i0 + w..i0 + w + side + 1];
            for (i, o) in row.iter_mut().enumerate() {
                *o = w00 * top[i] + w01 * top[i + 1] + w10 * bot[i] + w11 * bot[i + 1];
            }
        }
        return;
    }
    for (j, row) in out.chunks_exact_mut(side).take(side).enumerate() {
        for (i, o) in row.iter_mut().enumerate() {
            *o = img.sample(x + i as f32, y + j as f32);
        }
    }
}

impl LkTracker {
    /// A tracker with `cfg`.
    pub fn new(cfg: LkConfig) -> Self {
        let side = 2 * cfg.window_radius + 1;
        let levels = cfg.levels.max(1);
        let scratch = PointTemplate { p: (0.0, 0.0), data: vec![0.0; 3 * side * side * levels], normal: vec![None; levels] };
        Self { cfg, ring: vec![0.0; (side + 2) * (side + 2)], scratch }
    }

    /// The settings.
    pub fn config(&self) -> &LkConfig {
        &self.cfg
    }

    fn levels_of(&self, a: &Pyramid, b: &Pyramid) -> usize {
        self.cfg.levels.max(1).min(a.levels.len()).min(b.levels.len())
    }

    /// Fills `tpl` with the windows of `p` in `from` on `levels` levels.
    fn fill_template(cfg: &LkConfig, ring: &mut [f32], from: &Pyramid, p: (f32, f32), levels: usize, tpl: &mut PointTemplate) {
        let r = cfg.window_radius;
        let side = 2 * r + 1;
        let n = side * side;
        tpl.p = p;
        tpl.data.resize(3 * n * levels, 0.0);
        tpl.normal.clear();
        let npix = n as f32;
        for l in 0..levels {
            let s = (1u32 << l) as f32;
            let (px, py) = (p.0 / s, p.1 / s);
            sample_window(&from.levels[l], px - r as f32 - 1.0, py - r as f32 - 1.0, side + 2, ring);
            let block = &mut tpl.data[3 * n * l..3 * n * (l + 1)];
            let (t, rest) = block.split_at_mut(n);
            let (gx, gy) = rest.split_at_mut(n);
            let (mut gxx, mut gyy, mut gxy) = (0.0f32, 0.0f32, 0.0f32);
            let rs = side + 2;
            for j in 0..side {
                for i in 0..side {
                    let c = (j + 1) * rs + i + 1;
                    let k = j * side + i;
                    let ix = 0.5 * (ring[c + 1] - ring[c - 1]);
                    let iy = 0.5 * (ring[c + rs] - ring[c - rs]);
                    t[k] = ring[c];
                    gx[k] = ix;
                    gy[k] = iy;
                    gxx += ix * ix;
                    gyy += iy * iy;
                    gxy += ix * iy;
                }
            }
            let det = gxx * gyy - gxy * gxy;
            let min_eig = 0.5 * (gxx + gyy) - (0.25 * (gxx - gyy).powi(2) + gxy * gxy).sqrt();
            let textured = min_eig / npix >= cfg.min_eigen && det.abs() > 0.0;
            tpl.normal.push(textured.then_some((gxx, gyy, gxy)));
        }
    }

    /// The windows of `p` in `from`, for [`LkTracker::track_template`].
    pub fn template(&mut self, from: &Pyramid, p: (f32, f32)) -> PointTemplate {
        let levels = self.cfg.levels.max(1).min(from.levels.len());
        let mut tpl = PointTemplate { p, data: Vec::new(), normal: Vec::new() };
        Self::fill_template(&self.cfg, &mut self.ring, from, p, levels, &mut tpl);
        tpl
    }

    /// Tracks the point `p` of `from` into `to`, starting from the guess `guess` (pixels of `to`).
    /// `None` when the window is textureless at the finest level or the result leaves the image.
    pub fn track(&mut self, from: &Pyramid, to: &Pyramid, p: (f32, f32), guess: (f32, f32)) -> Option<(f32, f32)> {
        let levels = self.levels_of(from, to);
        self.track_on(from, to, p, guess, levels)
    }

    /// [`LkTracker::track`] on the finest level only: a cheap check when the guess is already
    /// within a pixel or two (the forward–backward test, whose backward guess is the start).
    pub fn track_finest(&mut self, from: &Pyramid, to: &Pyramid, p: (f32, f32), guess: (f32, f32)) -> Option<(f32, f32)> {
        self.track_on(from, to, p, guess, 1)
    }

    fn track_on(&mut self, from: &Pyramid, to: &Pyramid, p: (f32, f32), guess: (f32, f32), levels: usize) -> Option<(f32, f32)> {
        let mut tpl = std::mem::replace(&mut self.scratch, PointTemplate { p, data: Vec::new(), normal: Vec::new() });
        Self::fill_template(&self.cfg, &mut self.ring, from, p, levels, &mut tpl);
        let out = self.track_levels(&tpl, to, guess, levels);
        self.scratch = tpl;
        out
    }

    /// Like [`LkTracker::track`], with the point's windows made earlier by
    /// [`LkTracker::template`] (from a pyramid with at least as many levels as `to`'s used).
    pub fn track_template(&mut self, tpl: &PointTemplate, to: &Pyramid, guess: (f32, f32)) -> Option<(f32, f32)> {
        let levels = self.cfg.levels.max(1).min(tpl.normal.len()).min(to.levels.len());
        self.track_levels(tpl, to, guess, levels)
    }

    fn track_levels(&mut self, tpl: &PointTemplate, to: &Pyramid, guess: (f32, f32), levels: usize) -> Option<(f32, f32)> {
        if levels == 0 || tpl.normal.len() < levels {
            return None;
        }
        let r = self.cfg.window_radius;
        let side = 2 * r + 1;
        let n = side * side;
        let p = tpl.p;
        let top_scale = (1u32 << (levels - 1)) as f32;
        let mut g = ((guess.0 - p.0) / top_scale, (guess.1 - p.1) / top_scale);
        let win = &mut self.ring[..n];
        for l in (0..levels).rev() {
            let s = (1u32 << l) as f32;
            let (px, py) = (p.0 / s, p.1 / s);
            let b = &to.levels[l];
            let Some((gxx, gyy, gxy)) = tpl.normal[l] else {
                if l == 0 {
                    return None;
                }
                // Too coarse to see texture here: pass the guess down unchanged.
                g = (2.0 * g.0, 2.0 * g.1);
                continue;
            };
            let det = gxx * gyy - gxy * gxy;
            let block = &tpl.data[3 * n * l..3 * n * (l + 1)];
            let (t, rest) = block.split_at(n);
            let (gx, gy) = rest.split_at(n);
            let mut nu = (0.0f32, 0.0f32);
            for _ in 0..self.cfg.max_iterations {
                let (ox, oy) = (px + g.0 + nu.0, py + g.1 + nu.1);
                sample_window(b, ox - r as f32, oy - r as f32, side, win);
                let (mut bx, mut by) = (0.0f32, 0.0f32);
                for k in 0..n {
                    let diff = t[k] - win[k];
                    bx += diff * gx[k];
                    by += diff * gy[k];
                }
                let ex = (gyy * bx - gxy * by) / det;
                let ey = (gxx * by - gxy * bx) / det;
                if !ex.is_finite() || !ey.is_finite() {
                    return None;
                }
                nu = (nu.0 + ex, nu.1 + ey);
                if ex * ex + ey * ey < self.cfg.epsilon_px * self.cfg.epsilon_px {
                    break;
                }
            }
            if l > 0 {
                g = (2.0 * (g.0 + nu.0), 2.0 * (g.1 + nu.1));
            } else {
                g = (g.0 + nu.0, g.1 + nu.1);
            }
        }
        let out = (p.0 + g.0, p.1 + g.1);
        let base = to.base();
        if !(out.0 >= 0.0 && out.1 >= 0.0 && out.0 <= (base.width - 1) as f32 && out.1 <= (base.height - 1) as f32) {
            return None;
        }
        Some(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A smooth blobby texture with corners everywhere.
    fn texture(x: f32, y: f32) -> f32 {
        let v = (x * 0.21).sin() * (y * 0.17).cos() + 0.5 * (x * 0.05 + y * 0.11).sin() + 0.3 * ((x - y) * 0.09).cos();
        128.0 + 60.0 * v
    }

    fn image(w: usize, h: usize, shift: (f32, f32)) -> GrayImage {
        let mut g = GrayImage::zeros(w, h);
        for y in 0..h {
            for x in 0..w {
                g.data[y * w + x] = texture(x as f32 - shift.0, y as f32 - shift.1);
            }
        }
        g
    }

    #[test]
    fn corners_respect_mask_and_spacing() {
        let img = image(160, 120, (0.0, 0.0));
        let cfg = CornerConfig { max_corners: 50, min_distance_px: 10.0, ..CornerConfig::default() };
        let c = detect_corners(&img, &cfg, |x, _| x < 80);
        assert!(c.len() > 10, "{}", c.len());
        assert!(c.iter().all(|c| c.x < 80.0));
        for (i, a) in c.iter().enumerate() {
            for b in &c[i + 1..] {
                assert!((a.x - b.x).hypot(a.y - b.y) >= 10.0);
            }
        }
        // A flat image has none.
        assert!(detect_corners(&GrayImage::zeros(64, 64), &cfg, |_, _| true).is_empty());
    }

    #[test]
    fn lk_recovers_a_large_subpixel_shift() {
        let shift = (13.3f32, -7.6f32);
        let a = Pyramid::new(image(200, 160, (0.0, 0.0)), 4, 16);
        let b = Pyramid::new(image(200, 160, shift), 4, 16);
        let mut lk = LkTracker::new(LkConfig::default());
        let corners = detect_corners(a.base(), &CornerConfig::default(), |x, y| x > 30 && x < 170 && y > 30 && y < 130);
        assert!(corners.len() > 5);
        for c in corners {
            let (x, y) = lk.track(&a, &b, (c.x, c.y), (c.x, c.y)).unwrap();
            assert!((x - c.x - shift.0).abs() < 0.05 && (y - c.y - shift.1).abs() < 0.05, "{c:?} -> {x} {y}");
        }
        // A textureless window is lost.
        let flat = Pyramid::new(GrayImage::zeros(64, 64), 3, 8);
        assert!(lk.track(&flat, &flat, (32.0, 32.0), (32.0, 32.0)).is_none());
    }
}
