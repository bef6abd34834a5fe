//! Grayscale buffers and image pyramids for feature detection and tracking.
//!
//! Intensities are `f32` in `0..=255` (BT.601 luma of 8-bit RGB); pixel centres at integer
//! coordinates, `(0, 0)` the top-left pixel, x right, y down (the same convention as the camera
//! model). Sampling outside the image clamps to the border.

/// BT.601 luma of one 8-bit RGB pixel.
#[inline(always)]
fn luma(r: u8, g: u8, b: u8) -> f32 {
    0.299 * f32::from(r) + 0.587 * f32::from(g) + 0.114 * f32::from(b)
}

/// A single-channel `f32` image, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct GrayImage {
    /// Width, px.
    pub width: usize,
    /// Height, px.
    pub height: usize,
    /// `width * height` intensities, row-major.
    pub data: Vec<f32>,
}

impl GrayImage {
    /// An image of zeros.
    pub fn zeros(width: usize, height: usize) -> Self {
        Self { width, height, data: vec![0.0; width * height] }
    }

    /// BT.601 luma of an 8-bit RGB buffer (`width * height * 3` bytes; `None` if the size is wrong).
    pub fn from_rgb(width: usize, height: usize, rgb: &[u8]) -> Option<Self> {
        let mut g = Self { width: 0, height: 0, data: Vec::new() };
        g.set_from_rgb(width, height, rgb).then_some(g)
    }

    /// [`GrayImage::from_rgb`] into this image's buffer (no allocation when the size is
    /// unchanged); `false` (and unchanged) if the size is wrong.
    pub fn set_from_rgb(&mut self, width: usize, height: usize, rgb: &[u8]) -> bool {
        if rgb.len() != width * height * 3 || width == 0 || height == 0 {
            return false;
        }
        self.width = width;
        self.height = height;
        self.data.resize(width * height, 0.0);
        // Blocks of 16 pixels with fixed-size arrays: the compiler unrolls this without bounds
        // checks (the plain per-pixel loop over `chunks_exact(3)` ran at ~2 ns a pixel); the
        // same formula, so the same result. (Per-channel lookup tables were slower.)
        const B: usize = 16;
        let mut out = self.data.chunks_exact_mut(B);
        let mut inp = rgb.chunks_exact(3 * B);
        for (o, c) in (&mut out).zip(&mut inp) {
            // Exact chunks: the conversions cannot fail.
            let (Ok(o), Ok(c)) = (<&mut [f32; B]>::try_from(o), <&[u8; 3 * B]>::try_from(c)) else { continue };
            for i in 0..B {
                o[i] = luma(c[3 * i], c[3 * i + 1], c[3 * i + 2]);
            }
        }
        for (o, c) in out.into_remainder().iter_mut().zip(inp.remainder().chunks_exact(3)) {
            *o = luma(c[0], c[1], c[2]);
        }
        true
    }

    /// The intensity at integer coordinates, clamped to the border.
    #[inline]
    pub fn at(&self, x: isize, y: isize) -> f32 {
        let xi = x.clamp(0, self.width as isize - 1) as usize;
        let yi = y.clamp(0, self.height as isize - 1) as usize;
        self.data[yi * self.width + xi]
    }

    /// Bilinear sample at `(x, y)`, clamped to the border.
    #[inline]
    pub fn sample(&self, x: f32, y: f32) -> f32 {
        let xf = x.floor();
        let yf = y.floor();
        let (ax, ay) = (x - xf, y - yf);
        let (x0, y0) = (xf as isize, yf as isize);
        if x0 >= 0 && y0 >= 0 && (x0 as usize) + 1 < self.width && (y0 as usize) + 1 < self.height {
            let i = y0 as usize * self.width + x0 as usize;
            let (a, b) = (self.data[i], self.data[i + 1]);
            let (c, d) = (self.data[i + self.width], self.data[i + self.width + 1]);
            let top = a + ax * (b - a);
            let bot = c + ax * (d - c);
            return top + ay * (bot - top);
        }
        let a = self.at(x0, y0);
        let b = self.at(x0 + 1, y0);
        let c = self.at(x0, y0 + 1);
        let d = self.at(x0 + 1, y0 + 1);
        let top = a + ax * (b - a);
        let bot = c + ax * (d - c);
        top + ay * (bot - top)
    }

    /// Blurs with the binomial kernel `[1 4 6 4 1]/16` and keeps every second pixel (half size,
    /// rounded up). A pixel `(x, y)` of the result sits at `(2x, 2y)` of this image.
    pub fn pyr_down(&self) -> Self {
        let mut out = Self { width: 0, height: 0, data: Vec::new() };
        self.pyr_down_into(&mut out, &mut Vec::new());
        out
    }

    /// [`GrayImage::pyr_down`] into `out`, with `tmp` as the scratch row buffer (both reused:
    /// no allocation when the sizes are unchanged).
    pub fn pyr_down_into(&self, out_img: &mut Self, tmp: &mut Vec<f32>) {
        const K: [f32; 5] = [1.0 / 16.0, 4.0 / 16.0, 6.0 / 16.0, 4.0 / 16.0, 1.0 / 16.0];
        let (w, h) = (self.width, self.height);
        let (nw, nh) = (w.div_ceil(2), h.div_ceil(2));
        out_img.width = nw;
        out_img.height = nh;
        out_img.data.resize(nw * nh, 0.0);
        // Per kept row: the vertical pass first, over the whole row (contiguous: vectorised),
        // then the horizontal pass at the kept (even) columns only. Vertical-first does the
        // strided work on half the rows that horizontal-first would.
        tmp.resize(w, 0.0);
        for ny in 0..nh {
            let y = (2 * ny) as isize;
            let rows: [&[f32]; 5] = std::array::from_fn(|k| {
                let r = (y + k as isize - 2).clamp(0, h as isize - 1) as usize;
                &self.data[r * w..(r + 1) * w]
            });
            for (x, t) in tmp.iter_mut().enumerate() {
                *t = K[0] * rows[0][x] + K[1] * rows[1][x] + K[2] * rows[2][x] + K[3] * rows[3][x] + K[4] * rows[4][x];
            }
            let out_row = &mut out_img.data[ny * nw..(ny + 1) * nw];
            for (nx, o) in out_row.iter_mut().enumerate() {
                let x = 2 * nx;
                *o = if x >= 2 && x + 2 < w {
                    K[0] * tmp[x - 2] + K[1] * tmp[x - 1] + K[2] * tmp[x] + K[3] * tmp[x + 1] + K[4] * tmp[x + 2]
                } else {
                    let at = |i: isize| tmp[i.clamp(0, w as isize - 1) as usize];
                    let xi = x as isize;
                    K[0] * at(xi - 2) + K[1] * at(xi - 1) + K[2] * at(xi) + K[3] * at(xi + 1) + K[4] * at(xi + 2)
                };
            }
        }
    }
}

/// An image pyramid: level 0 the full image, each next level half the size.
#[derive(Debug, Clone, PartialEq)]
pub struct Pyramid {
    /// The levels, finest first.
    pub levels: Vec<GrayImage>,
}

impl Pyramid {
    /// Up to `levels` levels (at least one), stopping before a level would be smaller than
    /// `min_size` pixels on a side.
    pub fn new(base: GrayImage, levels: usize, min_size: usize) -> Self {
        let mut out = vec![base];
        while out.len() < levels.max(1) {
            let Some(last) = out.last() else { break };
            if last.width / 2 < min_size || last.height / 2 < min_size {
                break;
            }
            let next = last.pyr_down();
            out.push(next);
        }
        Self { levels: out }
    }

    /// Rebuilds this pyramid in place from an RGB frame (the buffers of a pyramid that is no
    /// longer needed are reused: no allocation per frame); `false` if the size is wrong.
    pub fn set_from_rgb(&mut self, width: usize, height: usize, rgb: &[u8], levels: usize, min_size: usize, tmp: &mut Vec<f32>) -> bool {
        if self.levels.is_empty() {
            self.levels.push(GrayImage::zeros(0, 0));
        }
        if !self.levels[0].set_from_rgb(width, height, rgb) {
            return false;
        }
        let mut n = 1;
        while n < levels.max(1) {
            let (w, h) = (self.levels[n - 1].width, self.levels[n - 1].height);
            if w / 2 < min_size || h / 2 < min_size {
                break;
            }
            if self.levels.len() <= n {
                self.levels.push(GrayImage::zeros(0, 0));
            }
            let (done, rest) = self.levels.split_at_mut(n);
            done[n - 1].pyr_down_into(&mut rest[0], tmp);
            n += 1;
        }
        self.levels.truncate(n);
        true
    }

    /// The full-resolution image.
    pub fn base(&self) -> &GrayImage {
        &self.levels[0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn luma_bilinear_and_pyramid() {
        let rgb: Vec<u8> = (0..4 * 3 * 3).map(|i| (i * 7 % 256) as u8).collect();
        let g = GrayImage::from_rgb(4, 3, &rgb).unwrap();
        assert!((g.data[0] - (0.299 * 0.0 + 0.587 * 7.0 + 0.114 * 14.0)).abs() < 1e-4);
        assert!(GrayImage::from_rgb(4, 4, &rgb).is_none());
        // Bilinear sampling of a linear ramp is exact, inside and clamped at the border.
        let mut ramp = GrayImage::zeros(10, 8);
        for y in 0..8 {
            for x in 0..10 {
                ramp.data[y * 10 + x] = 2.0 * x as f32 + 3.0 * y as f32;
            }
        }
        assert!((ramp.sample(3.25, 4.5) - (6.5 + 13.5)).abs() < 1e-4);
        assert!((ramp.sample(-3.0, 0.0) - 0.0).abs() < 1e-4);
        let p = Pyramid::new(ramp, 5, 3);
        assert_eq!(p.levels.len(), 2);
        assert_eq!((p.levels[1].width, p.levels[1].height), (5, 4));
        // A ramp stays a ramp (away from the border): level-1 pixel (2, 2) sits at (4, 4).
        assert!((p.levels[1].data[2 * 5 + 2] - (8.0 + 12.0)).abs() < 1e-3);
    }
}
