//! Letterboxing an RGB frame into a YOLO input tensor, and mapping boxes back.
//!
//! The same geometry as ultralytics' `LetterBox(auto=False, center=True)` and `scale_boxes`:
//! scale by `r = min(in_h / h, in_w / w)`, resize to `(round(w r), round(h r))` with bilinear
//! interpolation (half-pixel centres, like OpenCV's `INTER_LINEAR`), centre it with
//! `top = round(dh - 0.1)`, `left = round(dw - 0.1)` and pad with 114. The tensor is NCHW, RGB,
//! `f32` in `[0, 1]` (pixel / 255). Python rounds halves to even, Rust away from zero: the two
//! agree except when `w r` lands exactly on `.5`, a one-pixel difference.

use super::BoxXyxy;

/// The pad value ultralytics uses (grey 114 in every channel).
pub const PAD_VALUE: u8 = 114;

/// Where a frame lands inside the network input: scale and offsets in input pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Letterbox {
    /// Source frame width, px.
    pub frame_w: u32,
    /// Source frame height, px.
    pub frame_h: u32,
    /// Network input width, px.
    pub input_w: u32,
    /// Network input height, px.
    pub input_h: u32,
    /// Scale from frame pixels to input pixels.
    pub scale: f32,
    /// Width of the resized frame inside the input, px.
    pub resized_w: u32,
    /// Height of the resized frame inside the input, px.
    pub resized_h: u32,
    /// Left padding, px.
    pub pad_left: u32,
    /// Top padding, px.
    pub pad_top: u32,
}

impl Letterbox {
    /// The letterbox that fits a `frame_w` x `frame_h` frame into `input_w` x `input_h`.
    pub fn new(frame_w: u32, frame_h: u32, input_w: u32, input_h: u32) -> Self {
        Self::fit(frame_w, frame_h, input_w, input_h, None)
    }

    /// The `target_w` x `target_h` letterbox with whole multiples of `stride` of its padding cut
    /// away: the same scale, the smallest input the network's strides allow (ultralytics'
    /// `LetterBox(auto=True)`, what its `predict` does for a model with dynamic input sizes). A
    /// 1280x704 frame and a 320-px model give a 320x192 input instead of 320x320: the same pixels
    /// of the frame, 40 % less padding to run through the network. `stride` 0 is taken as 1.
    pub fn min_rect(frame_w: u32, frame_h: u32, target_w: u32, target_h: u32, stride: u32) -> Self {
        Self::fit(frame_w, frame_h, target_w, target_h, Some(stride.max(1)))
    }

    /// Scale into `target_w` x `target_h`; keep all the padding (`None`) or only what is left
    /// after whole multiples of the stride are cut away.
    fn fit(frame_w: u32, frame_h: u32, target_w: u32, target_h: u32, stride: Option<u32>) -> Self {
        let fw = frame_w.max(1) as f64;
        let fh = frame_h.max(1) as f64;
        let r = (target_h as f64 / fh).min(target_w as f64 / fw);
        let resized_w = ((fw * r).round() as u32).clamp(1, target_w.max(1));
        let resized_h = ((fh * r).round() as u32).clamp(1, target_h.max(1));
        let (mut dw, mut dh) = (target_w - resized_w, target_h - resized_h);
        if let Some(s) = stride {
            (dw, dh) = (dw % s, dh % s);
        }
        // ultralytics splits the padding as round(d/2 - 0.1) before and round(d/2 + 0.1) after.
        let before = |d: u32| (d as f64 / 2.0 - 0.1).round().max(0.0) as u32;
        Self {
            frame_w,
            frame_h,
            input_w: resized_w + dw,
            input_h: resized_h + dh,
            scale: r as f32,
            resized_w,
            resized_h,
            pad_left: before(dw),
            pad_top: before(dh),
        }
    }

    /// A point in frame pixels → input pixels.
    pub fn input_from_frame(&self, x: f32, y: f32) -> (f32, f32) {
        (x * self.scale + self.pad_left as f32, y * self.scale + self.pad_top as f32)
    }

    /// A point in input pixels → frame pixels (not clipped).
    pub fn frame_from_input(&self, x: f32, y: f32) -> (f32, f32) {
        ((x - self.pad_left as f32) / self.scale, (y - self.pad_top as f32) / self.scale)
    }

    /// A box in input pixels → frame pixels, clipped to the frame.
    pub fn box_frame_from_input(&self, b: BoxXyxy) -> BoxXyxy {
        let (x0, y0) = self.frame_from_input(b.x0, b.y0);
        let (x1, y1) = self.frame_from_input(b.x1, b.y1);
        let (w, h) = (self.frame_w as f32, self.frame_h as f32);
        BoxXyxy { x0: x0.clamp(0.0, w), y0: y0.clamp(0.0, h), x1: x1.clamp(0.0, w), y1: y1.clamp(0.0, h) }
    }

    /// Number of `f32` values in the input tensor (`3 * input_h * input_w`).
    pub fn tensor_len(&self) -> usize {
        3 * self.input_h as usize * self.input_w as usize
    }

    /// Fill `out` (NCHW, length [`Letterbox::tensor_len`]) from an RGB8 frame (`frame_w * frame_h * 3`
    /// bytes). Returns `false` (and leaves `out` alone) if the buffer sizes do not match.
    pub fn fill_tensor(&self, rgb: &[u8], out: &mut [f32]) -> bool {
        let (fw, fh) = (self.frame_w as usize, self.frame_h as usize);
        let (iw, ih) = (self.input_w as usize, self.input_h as usize);
        if rgb.len() != fw * fh * 3 || out.len() != 3 * iw * ih || fw == 0 || fh == 0 {
            return false;
        }
        const INV: f32 = 1.0 / 255.0;
        let pad = PAD_VALUE as f32 * INV;
        let plane = iw * ih;
        let (rw, rh) = (self.resized_w as usize, self.resized_h as usize);
        let (left, top) = (self.pad_left as usize, self.pad_top as usize);

        // Horizontal taps: source byte offsets and weight of the right tap, per output column.
        let sx = fw as f32 / rw as f32;
        let mut xt: Vec<(usize, usize, f32)> = Vec::with_capacity(rw);
        for dx in 0..rw {
            let s = ((dx as f32 + 0.5) * sx - 0.5).max(0.0);
            let x0 = (s.floor() as usize).min(fw - 1);
            let x1 = (x0 + 1).min(fw - 1);
            xt.push((x0 * 3, x1 * 3, s - x0 as f32));
        }
        let sy = fh as f32 / rh as f32;
        let (r_plane, rest) = out.split_at_mut(plane);
        let (g_plane, b_plane) = rest.split_at_mut(plane);
        for y in 0..ih {
            let row = y * iw;
            if y < top || y >= top + rh {
                r_plane[row..row + iw].fill(pad);
                g_plane[row..row + iw].fill(pad);
                b_plane[row..row + iw].fill(pad);
                continue;
            }
            let s = (((y - top) as f32 + 0.5) * sy - 0.5).max(0.0);
            let y0 = (s.floor() as usize).min(fh - 1);
            let y1 = (y0 + 1).min(fh - 1);
            let wy = s - y0 as f32;
            let r0 = &rgb[y0 * fw * 3..(y0 + 1) * fw * 3];
            let r1 = &rgb[y1 * fw * 3..(y1 + 1) * fw * 3];
            for x in 0..left {
                r_plane[row + x] = pad;
                g_plane[row + x] = pad;
                b_plane[row + x] = pad;
            }
            for x in left + rw..iw {
                r_plane[row + x] = pad;
                g_plane[row + x] = pad;
                b_plane[row + x] = pad;
            }
            // Vertical weights, pre-divided by 255.
            let top_w = (1.0 - wy) * INV;
            let bot_w = wy * INV;
            for (dx, &(a, b, wx)) in xt.iter().enumerate() {
                let o = row + left + dx;
                let a00 = (1.0 - wx) * top_w;
                let a01 = wx * top_w;
                let a10 = (1.0 - wx) * bot_w;
                let a11 = wx * bot_w;
                r_plane[o] = a00 * r0[a] as f32 + a01 * r0[b] as f32 + a10 * r1[a] as f32 + a11 * r1[b] as f32;
                g_plane[o] =
                    a00 * r0[a + 1] as f32 + a01 * r0[b + 1] as f32 + a10 * r1[a + 1] as f32 + a11 * r1[b + 1] as f32;
                b_plane[o] =
                    a00 * r0[a + 2] as f32 + a01 * r0[b + 2] as f32 + a10 * r1[a + 2] as f32 + a11 * r1[b + 2] as f32;
            }
        }
        true
    }
}
