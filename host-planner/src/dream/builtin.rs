//! The offline built-in dreamer — a **classical stand-in for Cosmos-Predict 2.5**, not a world
//! model: it plans the motion and draws it, so the pipeline runs (and can be scored) without a GPU.
//!
//! In: a [`DreamRequest`] (scene image, [`crate::refine::RefinedTask`] with the robot's grounding, camera and
//! robot files, seed, output folder). Out: a [`Dream`] — `dream.mp4` (H.264, by default 93 frames
//! at 16 fps, 1280×704: the shape of a Cosmos-Predict 2.5 output), the [`ResizeCrop`] from the
//! captured image to the frames (Cosmos's own, [`super::cosmos_input_transform`]), and
//! `ground_truth.csv` beside it: `frame,t,x,y,yaw` per frame (s, m, m, rad; plan frame, the
//! robot's body-box centre on the ground), so every run can be scored.
//!
//! Steps:
//! 1. **Scene** — the image is resized and cropped to the frame size; objects are segmented and
//!    fitted as solids on the ground ([`crate::offline::scene`]: colour, shape, footprint,
//!    height), the robot's pixels left out.
//! 2. **Motion** — [`crate::offline::motion::timing::plan_motion`]: the goal is the robot's centre
//!    on the line from its start to the target, `stop_distance_m` between its front and the
//!    target's footprint (or the nearest free bearing around it); every object's footprint is an
//!    obstacle inflated by the robot's half width plus a clearance (the task's `clearance_m` for
//!    the objects to avoid, 5 cm for the rest); ground the camera does not see is blocked; the
//!    robot drives off along its heading and comes in straight along the approach line; all
//!    within 90 % of the robot's limits. A task without a target drives 1.5 m along the asked
//!    turn. A motion that does not end (with 0.5 s at rest) within `frames` is dreamt at 0.4 m/s,
//!    else at 90 % of the robot's speed limit, else in a longer clip of up to `max_frames`
//!    frames that ends with 0.75 s at rest — a world model is asked to show the whole action.
//! 3. **Rendering** — the robot is removed (each row of its box, grown by a few pixels around the
//!    detection, filled from the floor beside it on the same row, i.e. at the same depth, with
//!    feathered seams); its appearance (the pixels inside its detected box that differ from that
//!    filled floor: a matte) is pasted at every frame's pose, its box drawn as the **body box
//!    projected at that pose** — perspective-correct size from the ground geometry, an extent that
//!    follows the heading (a robot turning sideways gets wider and shorter), and the box the
//!    extraction's ground fit expects there. The box mapped is the start pose's body box when it
//!    explains the detection (IoU ≥ 0.85: a robot file with the robot's outline; frame 0 is then
//!    the photo), else the detection itself, so that a tape-measured robot file still gives a
//!    dream whose robot is measured the way it is drawn (the robot then moves from its photo box
//!    to the start's body box in frame 0). What a 2-D composite cannot do: show the robot's side or
//!    front — the pixels are always those of the captured view, stretched. Objects nearer to the
//!    camera than the robot are drawn over it.
//! 4. **Generated-video look** (optional, seeded): a slow camera drift (sub-pixel shifts, so
//!    the frames are no longer exactly the first camera's, as in a generated video), Gaussian
//!    blur, sensor-like noise and stronger H.264 compression.

use std::f64::consts::PI;
use std::fmt::Write as _;
use std::path::Path;

use image::RgbImage;

use super::{cosmos_input_transform, Dream, DreamError, DreamRequest, Dreamer};
use crate::geometry::camera::ResizeCrop;
use crate::geometry::{Camera, GroundPlane};
use crate::offline::motion::timing::{plan_motion, MotionConfig};
use crate::offline::motion::PlannerConfig;
use shared_types::geometry::wrap_angle_rad as wrap;
use crate::offline::body_box_px;
use crate::refine::ObjectRole;
use crate::rng::SplitMix64 as SplitMix;
use crate::offline::scene::{find_objects, GroundObject, SegmentConfig};
use crate::video::{VideoWriter, WriterOptions};
use super::faults::{self, DreamFault, FaultPlan};

/// The model name in every [`Dream`] this backend makes.
pub const MODEL: &str = "builtin-classical (A* path + 2-D compositing; a classical stand-in for Cosmos-Predict 2.5, not a world model)";
/// Below this IoU between the photo's detected robot box and the start pose's body box, the
/// robot is drawn from its detected box (see the rendering step in the module doc).
const SOURCE_BOX_MIN_IOU: f64 = 0.85;

fn box_iou(a: [f64; 4], b: [f64; 4]) -> f64 {
    let iw = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let ih = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = iw * ih;
    let union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter;
    if union > 0.0 { inter / union } else { 0.0 }
}

/// Frames at rest a clip ends with when it is lengthened (0.75 s at 16 fps).
const REST_FRAMES: usize = 12;
/// The video file name in the output folder.
pub const VIDEO_FILE: &str = "dream.mp4";
/// The ground-truth file name in the output folder.
pub const GROUND_TRUTH_FILE: &str = "ground_truth.csv";
/// The camera-drift file name (written only with drift on).
pub const DRIFT_FILE: &str = "camera_drift.csv";

/// Generated-video-like degradations.
#[derive(Debug, Clone, PartialEq)]
pub struct Degradation {
    /// Gaussian blur σ, px (0: none).
    pub blur_sigma_px: f64,
    /// Additive noise σ, 8-bit levels (0: none).
    pub noise_sigma: f64,
    /// x264 CRF for the output (higher: stronger compression artefacts).
    pub crf: u8,
}

impl Default for Degradation {
    fn default() -> Self {
        Self { blur_sigma_px: 0.8, noise_sigma: 3.0, crf: 28 }
    }
}

/// Settings of the built-in dreamer.
#[derive(Debug, Clone, PartialEq)]
pub struct BuiltinDreamerConfig {
    /// Frame width, px.
    pub width: u32,
    /// Frame height, px.
    pub height: u32,
    /// Number of frames.
    pub frames: u32,
    /// A motion that does not fit in `frames` even at the robot's own pace (90 % of its speed
    /// limit) is dreamt in a longer clip, up to this many frames (the dream check's `at_rest`
    /// wants the robot to have stopped by the end; a world model is asked to show the whole action).
    pub max_frames: u32,
    /// Frames per second.
    pub fps: f64,
    /// Camera drift amplitude, px (0: a static camera). Writes `camera_drift.csv`.
    pub drift_px: f64,
    /// Degradations (`None`: clean frames at CRF 18).
    pub degradation: Option<Degradation>,
    /// Fraction of each robot limit the motion may use.
    pub limit_fraction: f64,
    /// Planner settings.
    pub planner: PlannerConfig,
    /// A failure to make on purpose ([`super::faults`]), for testing the dream check.
    pub faults: FaultPlan,
}

impl Default for BuiltinDreamerConfig {
    fn default() -> Self {
        Self {
            width: 1280,
            height: 704,
            frames: 93,
            max_frames: 186,
            fps: 16.0,
            drift_px: 0.0,
            degradation: None,
            limit_fraction: 0.9,
            planner: PlannerConfig::default(),
            faults: FaultPlan::default(),
        }
    }
}

impl BuiltinDreamerConfig {
    /// Applies `--dreamer-opt key=value` options: `fault=NAME` ([`DreamFault::name`]) and
    /// `fault-seeds=S,S,…` (the seeds the fault applies to; default all).
    pub fn with_options<S: AsRef<str>>(mut self, options: &[S]) -> Result<Self, DreamError> {
        super::apply_options(options, |k, v| {
            match k {
                "fault" => {
                    let names: Vec<&str> = DreamFault::ALL.iter().map(|f| f.name()).collect();
                    self.faults.fault = Some(DreamFault::from_name(v).ok_or_else(|| DreamError::Config {
                        field: "fault".into(),
                        reason: format!("unknown fault {v:?}; one of {}", names.join(", ")),
                    })?);
                }
                "fault-seeds" => {
                    let seeds = v
                        .split(',')
                        .map(|s| s.trim().parse::<u64>().map_err(|_| DreamError::Config { field: "fault-seeds".into(), reason: format!("{s:?} is not a seed") }))
                        .collect::<Result<Vec<_>, _>>()?;
                    self.faults.seeds = Some(seeds);
                }
                other => {
                    return Err(DreamError::Config { field: other.into(), reason: "the builtin dreamer takes fault=NAME and fault-seeds=S,S,…".into() });
                }
            }
            Ok(())
        })?;
        Ok(self)
    }
}

/// The built-in dreamer (`"builtin"`).
#[derive(Debug, Clone, Default)]
pub struct BuiltinDreamer {
    config: BuiltinDreamerConfig,
}

impl BuiltinDreamerConfig {
    /// The motion settings these dream settings imply.
    pub fn motion(&self) -> MotionConfig {
        MotionConfig { frames: self.frames, fps: self.fps, limit_fraction: self.limit_fraction, planner: self.planner.clone() }
    }
}

impl BuiltinDreamer {
    /// A dreamer with these settings.
    pub fn new(config: BuiltinDreamerConfig) -> Self {
        Self { config }
    }

    /// Its settings.
    pub fn config(&self) -> &BuiltinDreamerConfig {
        &self.config
    }
}

fn backend(message: impl Into<String>) -> DreamError {
    DreamError::Backend { backend: "builtin".into(), message: message.into() }
}


/// Resize + crop an image as `t` says (bilinear, half-pixel centres).
pub fn resample(img: &RgbImage, t: &ResizeCrop) -> RgbImage {
    let (w, h) = img.dimensions();
    if t.scale_x == 1.0 && t.scale_y == 1.0 && t.crop_x_px == 0 && t.crop_y_px == 0 && (w, h) == (t.width_px, t.height_px) {
        return img.clone();
    }
    let mut out = RgbImage::new(t.width_px, t.height_px);
    for (u, v, px) in out.enumerate_pixels_mut() {
        let x = (f64::from(u) + 0.5 + f64::from(t.crop_x_px)) / t.scale_x - 0.5;
        let y = (f64::from(v) + 0.5 + f64::from(t.crop_y_px)) / t.scale_y - 0.5;
        px.0 = bilinear(img, x, y);
    }
    out
}

fn bilinear(img: &RgbImage, x: f64, y: f64) -> [u8; 3] {
    let (w, h) = img.dimensions();
    let x = x.clamp(0.0, f64::from(w - 1));
    let y = y.clamp(0.0, f64::from(h - 1));
    let (x0, y0) = (x.floor() as u32, y.floor() as u32);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = (x - f64::from(x0), y - f64::from(y0));
    let p = |xx, yy| img.get_pixel(xx, yy).0;
    let (a, b, c, d) = (p(x0, y0), p(x1, y0), p(x0, y1), p(x1, y1));
    let mut out = [0u8; 3];
    for k in 0..3 {
        let top = f64::from(a[k]) * (1.0 - fx) + f64::from(b[k]) * fx;
        let bot = f64::from(c[k]) * (1.0 - fx) + f64::from(d[k]) * fx;
        out[k] = (top * (1.0 - fy) + bot * fy).round().clamp(0.0, 255.0) as u8;
    }
    out
}

/// Integer rectangle `[x0, y0, x1, y1)` clipped to the image.
fn clip_rect(b: [f64; 4], w: u32, h: u32) -> [u32; 4] {
    let c = |v: f64, hi: u32| v.floor().clamp(0.0, f64::from(hi)) as u32;
    [c(b[0], w), c(b[1], h), c(b[2].ceil(), w), c(b[3].ceil(), h)]
}

/// Fill `hole` row by row from the floor beside it (same rows, so the same depth), choosing per
/// image the side whose source strip avoids `keep_out` boxes; seams feathered over 6 px. Pixels
/// flagged in `protect` (row-major, one per pixel; e.g. objects reaching into the hole) keep
/// their colour; an empty slice protects nothing.
pub fn fill_from_sides(img: &mut RgbImage, hole: [u32; 4], keep_out: &[[u32; 4]], protect: &[bool]) {
    let (w, _) = img.dimensions();
    let [x0, y0, x1, y1] = hole;
    if x1 <= x0 || y1 <= y0 {
        return;
    }
    let hw = x1 - x0;
    let overlaps = |sx0: u32, sx1: u32| keep_out.iter().filter(|k| k[0] < sx1 && sx0 < k[2] && k[1] < y1 && y0 < k[3]).count();
    // Candidate shifts: from the left (source x0-hw-gap) or from the right.
    let gap = 4;
    let left_ok = x0 >= hw + gap;
    let right_ok = x1 + gap + hw <= w;
    let left_bad = if left_ok { overlaps(x0 - hw - gap, x0 - gap) } else { usize::MAX };
    let right_bad = if right_ok { overlaps(x1 + gap, x1 + gap + hw) } else { usize::MAX };
    // Two sources blended across the hole when both sides are usable and equally clean.
    let both = left_ok && right_ok && left_bad == right_bad;
    let feather = 6.0;
    for y in y0..y1 {
        for x in x0..x1 {
            if protect.get((y * w + x) as usize).copied().unwrap_or(false) {
                continue;
            }
            let from_left = left_ok.then(|| img.get_pixel(x - hw - gap, y).0);
            let from_right = right_ok.then(|| img.get_pixel(x + hw + gap, y).0);
            let fill = match (from_left, from_right) {
                (Some(l), Some(r)) if both => {
                    let t = (f64::from(x - x0) + 0.5) / f64::from(hw);
                    mix(l, r, t)
                }
                (Some(l), Some(r)) => {
                    if left_bad <= right_bad {
                        l
                    } else {
                        r
                    }
                }
                (Some(l), None) => l,
                (None, Some(r)) => r,
                (None, None) => img.get_pixel(x, y0.saturating_sub(1)).0,
            };
            // Feather towards the original at the hole's top and bottom edges.
            let edge = f64::from((y - y0).min(y1 - 1 - y));
            let a = (edge / feather).min(1.0);
            let orig = img.get_pixel(x, y).0;
            img.put_pixel(x, y, image::Rgb(mix(orig, fill, a)));
        }
    }
}

fn mix(a: [u8; 3], b: [u8; 3], t: f64) -> [u8; 3] {
    let mut o = [0u8; 3];
    for k in 0..3 {
        o[k] = (f64::from(a[k]) * (1.0 - t) + f64::from(b[k]) * t).round().clamp(0.0, 255.0) as u8;
    }
    o
}


/// The robot's appearance cut from the scene: pixels (frame coordinates) and alpha.
struct Sprite {
    rect: [u32; 4],
    rgb: Vec<[u8; 3]>,
    alpha: Vec<f32>,
}

fn cut_sprite(orig: &RgbImage, background: &RgbImage, rect: [u32; 4], protect: &[bool], keep: Option<[f64; 4]>) -> Sprite {
    let [x0, y0, x1, y1] = rect;
    let (w, h) = ((x1 - x0) as usize, (y1 - y0) as usize);
    let mut raw = vec![false; w * h];
    let mut rgb = vec![[0u8; 3]; w * h];
    for y in 0..h {
        for x in 0..w {
            let a = orig.get_pixel(x0 + x as u32, y0 + y as u32).0;
            let b = background.get_pixel(x0 + x as u32, y0 + y as u32).0;
            let diff: i32 = (0..3).map(|k| (i32::from(a[k]) - i32::from(b[k])).abs()).sum();
            let (fx, fy) = (x0 + x as u32, y0 + y as u32);
            let is_object = protect.get((fy * orig.width() + fx) as usize).copied().unwrap_or(false);
            // Only inside the robot's detected box (2 px of slack): what differs outside it is floor
            // the side fill did not reproduce (tiles, planks) or the robot's shadow.
            let in_keep = keep.is_none_or(|k| {
                let (px, py) = (f64::from(fx), f64::from(fy));
                px >= k[0] - 2.0 && px < k[2] + 2.0 && py >= k[1] - 2.0 && py < k[3] + 2.0
            });
            raw[y * w + x] = diff > 40 && !is_object && in_keep;
            rgb[y * w + x] = a;
        }
    }
    // Keep matte pixels with at least 3 matte neighbours (drops texture speckle); soften edges.
    let mut alpha = vec![0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            if !raw[y * w + x] {
                continue;
            }
            let mut n = 0;
            for dy in -1i64..=1 {
                for dx in -1i64..=1 {
                    let (xx, yy) = (x as i64 + dx, y as i64 + dy);
                    if (dx, dy) != (0, 0) && xx >= 0 && yy >= 0 && (xx as usize) < w && (yy as usize) < h && raw[yy as usize * w + xx as usize] {
                        n += 1;
                    }
                }
            }
            alpha[y * w + x] = if n >= 7 { 1.0 } else if n >= 3 { 0.6 } else { 0.0 };
        }
    }
    Sprite { rect, rgb, alpha }
}

struct Occluder {
    range_m: f64,
    pixels: Vec<u32>,
}

fn composite(frame: &mut RgbImage, sprite: &Sprite, from: [f64; 4], to: [f64; 4], occ: &[bool]) {
    let (w, h) = frame.dimensions();
    let sx = (to[2] - to[0]) / (from[2] - from[0]).max(1e-6);
    let sy = (to[3] - to[1]) / (from[3] - from[1]).max(1e-6);
    let [rx0, ry0, rx1, ry1] = sprite.rect.map(f64::from);
    // Where the sprite's rectangle lands.
    let d = [to[0] + (rx0 - from[0]) * sx, to[1] + (ry0 - from[1]) * sy, to[0] + (rx1 - from[0]) * sx, to[1] + (ry1 - from[1]) * sy];
    let dr = clip_rect(d, w, h);
    let (sw, sh) = ((sprite.rect[2] - sprite.rect[0]) as usize, (sprite.rect[3] - sprite.rect[1]) as usize);
    for v in dr[1]..dr[3] {
        for u in dr[0]..dr[2] {
            if occ.get((v * w + u) as usize).copied().unwrap_or(false) {
                continue;
            }
            // Inverse map to the sprite (nearest pixel).
            let x = from[0] + (f64::from(u) + 0.5 - to[0]) / sx - rx0 - 0.5;
            let y = from[1] + (f64::from(v) + 0.5 - to[1]) / sy - ry0 - 0.5;
            let (xi, yi) = (x.round(), y.round());
            if xi < 0.0 || yi < 0.0 || xi as usize >= sw || yi as usize >= sh {
                continue;
            }
            let k = yi as usize * sw + xi as usize;
            let a = f64::from(sprite.alpha[k]);
            if a <= 0.0 {
                continue;
            }
            let bg = frame.get_pixel(u, v).0;
            frame.put_pixel(u, v, image::Rgb(mix(bg, sprite.rgb[k], a)));
        }
    }
}

fn blur(img: &RgbImage, sigma: f64) -> RgbImage {
    // Separable Gaussian in 16.16 fixed point over the raw buffer (fast enough unoptimised).
    let r = (sigma * 2.5).ceil().max(1.0) as i64;
    let wf: Vec<f64> = (-r..=r).map(|k| (-(k * k) as f64 / (2.0 * sigma * sigma)).exp()).collect();
    let sum: f64 = wf.iter().sum();
    let weights: Vec<u32> = wf.iter().map(|w| (w / sum * 65536.0).round() as u32).collect();
    let (w, h) = (img.width() as i64, img.height() as i64);
    let pass = |src: &[u8], horizontal: bool| {
        let mut out = vec![0u8; src.len()];
        for y in 0..h {
            for x in 0..w {
                let mut acc = [0u32; 3];
                for (i, &wt) in weights.iter().enumerate() {
                    let o = i as i64 - r;
                    let (xx, yy) = if horizontal { ((x + o).clamp(0, w - 1), y) } else { (x, (y + o).clamp(0, h - 1)) };
                    let j = ((yy * w + xx) * 3) as usize;
                    acc[0] += wt * u32::from(src[j]);
                    acc[1] += wt * u32::from(src[j + 1]);
                    acc[2] += wt * u32::from(src[j + 2]);
                }
                let j = ((y * w + x) * 3) as usize;
                for k in 0..3 {
                    out[j + k] = ((acc[k] + 32768) >> 16).min(255) as u8;
                }
            }
        }
        out
    };
    let once = pass(img.as_raw(), true);
    let twice = pass(&once, false);
    RgbImage::from_raw(img.width(), img.height(), twice).unwrap_or_else(|| img.clone())
}

fn shift(img: &RgbImage, dx: f64, dy: f64) -> RgbImage {
    // Bilinear sub-pixel shift in 8-bit fixed point; borders replicate.
    let (w, h) = (img.width() as i64, img.height() as i64);
    let (ix, iy) = (dx.floor() as i64, dy.floor() as i64);
    let (fx, fy) = (((dx - dx.floor()) * 256.0).round() as u32, ((dy - dy.floor()) * 256.0).round() as u32);
    let src = img.as_raw();
    let mut out = vec![0u8; src.len()];
    let at = |x: i64, y: i64| (((y.clamp(0, h - 1)) * w + x.clamp(0, w - 1)) * 3) as usize;
    for y in 0..h {
        for x in 0..w {
            // Output (x, y) shows input (x − dx, y − dy).
            let (sx, sy) = (x - ix - 1, y - iy - 1);
            let (a, b, c, d) = (at(sx, sy), at(sx + 1, sy), at(sx, sy + 1), at(sx + 1, sy + 1));
            let j = ((y * w + x) * 3) as usize;
            for k in 0..3 {
                let top = u32::from(src[a + k]) * fx + u32::from(src[b + k]) * (256 - fx);
                let bot = u32::from(src[c + k]) * fx + u32::from(src[d + k]) * (256 - fx);
                out[j + k] = ((top * fy + bot * (256 - fy) + 32768) >> 16).min(255) as u8;
            }
        }
    }
    RgbImage::from_raw(img.width(), img.height(), out).unwrap_or_else(|| img.clone())
}

/// Add noise of σ `sigma` levels: each sample is a sum of four uniform bytes (Irwin–Hall, close to
/// Gaussian), two samples per 64-bit draw.
fn add_noise(img: &mut RgbImage, sigma: f64, rng: &mut SplitMix) {
    // σ of a sum of four uniform bytes: sqrt(4 · (256² − 1) / 12) ≈ 147.8.
    let scale = (sigma / 147.8 * 256.0).round() as i32;
    let buf: &mut [u8] = img;
    let mut pending: Option<i32> = None;
    for c in buf.iter_mut() {
        let n = match pending.take() {
            Some(n) => n,
            None => {
                let r = rng.next_u64().to_le_bytes();
                let s1 = i32::from(r[0]) + i32::from(r[1]) + i32::from(r[2]) + i32::from(r[3]) - 510;
                let s2 = i32::from(r[4]) + i32::from(r[5]) + i32::from(r[6]) + i32::from(r[7]) - 510;
                pending = Some(s2);
                s1
            }
        };
        *c = (i32::from(*c) + ((n * scale) >> 8)).clamp(0, 255) as u8;
    }
}

/// The task with its target swapped for the grounded object farthest from it (fault
/// `wrong-object`).
fn wrong_target(task: &crate::refine::RefinedTask) -> Option<crate::refine::RefinedTask> {
    let target = task.target.as_ref()?.ground_m?;
    let other = task
        .grounding
        .iter()
        .filter(|g| matches!(g.role, ObjectRole::Obstacle | ObjectRole::Other))
        .filter_map(|g| g.object.ground_m.map(|p| (g, (p[0] - target[0]).hypot(p[1] - target[1]))))
        .max_by(|a, b| a.1.total_cmp(&b.1))?;
    let mut t = task.clone();
    t.target = Some(other.0.object.clone());
    t.avoid.retain(|a| a.label != other.0.object.label);
    Some(t)
}

/// The object `fault=slide` moves: the first that is not the task's target (the target itself
/// when it is alone).
fn slide_object(objects: &[GroundObject], task: &crate::refine::RefinedTask) -> Option<usize> {
    let target = task.target.as_ref().and_then(|t| t.ground_m);
    let is_target = |o: &GroundObject| target.is_some_and(|g| {
        let c = o.footprint.centre();
        (c[0] - g[0]).hypot(c[1] - g[1]) < 0.25
    });
    objects.iter().position(|o| !is_target(o)).or(if objects.is_empty() { None } else { Some(0) })
}

fn write_text(path: &Path, text: &str) -> Result<(), DreamError> {
    std::fs::write(path, text).map_err(|e| DreamError::io(path, e))
}

impl Dreamer for BuiltinDreamer {
    fn name(&self) -> &str {
        "builtin"
    }

    /// Over 120 lines: the render loop and its set-up share the sprite, the occluders and the
    /// degradation state; split when it next grows.
    fn dream(&self, req: &DreamRequest<'_>) -> Result<Dream, DreamError> {
        let cfg = &self.config;
        if req.cancel.is_cancelled() {
            return Err(DreamError::Cancelled);
        }
        if cfg.frames == 0 || cfg.fps.is_nan() || cfg.fps <= 0.0 {
            return Err(DreamError::Config { field: "frames/fps".into(), reason: format!("must be > 0, got {} frames at {} fps", cfg.frames, cfg.fps) });
        }
        let (bytes, header) = super::read_scene(req.scene_path)?;
        if (header.width, header.height) != (req.camera.image.width, req.camera.image.height) {
            return Err(DreamError::Scene {
                path: req.scene_path.to_path_buf(),
                reason: format!(
                    "is {}x{} but the camera file {} describes {}x{} images",
                    header.width,
                    header.height,
                    req.camera.source.display(),
                    req.camera.image.width,
                    req.camera.image.height
                ),
            });
        }
        let captured = image::load_from_memory(&bytes)
            .map_err(|e| DreamError::Scene { path: req.scene_path.to_path_buf(), reason: e.to_string() })?
            .to_rgb8();
        let transform = cosmos_input_transform(header.width, header.height, cfg.width, cfg.height)?;
        let frame0 = resample(&captured, &transform);
        let camera = Camera::from_config(req.camera).after(&transform);
        let plan_frame = GroundPlane::from_config(req.camera).map_err(|e| DreamError::Config { field: "camera mount".into(), reason: e.to_string() })?;

        // The robot, from the task's grounding.
        let robot_g = req
            .task
            .grounding
            .iter()
            .find(|g| g.role == ObjectRole::Robot)
            .ok_or_else(|| backend("the task has no robot in its grounding (the built-in dreamer needs where the robot is)"))?;
        let start = robot_g.object.ground_m.ok_or_else(|| backend("the task's robot has no ground position"))?;
        // The robot's start heading (a refiner that does not know it leaves it out: facing +x).
        let start_yaw = robot_g.object.heading_rad.unwrap_or(0.0);
        let b0 = body_box_px(&camera, &plan_frame, req.robot, start[0], start[1], start_yaw)
            .ok_or_else(|| backend("the robot's start pose is not in front of the camera"))?;
        let detected = robot_g.object.bbox_px.map(|b| {
            let p = transform.map(&nalgebra::Point2::new(b[0], b[1]));
            let q = transform.map(&nalgebra::Point2::new(b[2], b[3]));
            [p.x, p.y, q.x, q.y]
        });
        let rb = detected.map_or(b0, |d| [d[0].min(b0[0]), d[1].min(b0[1]), d[2].max(b0[2]), d[3].max(b0[3])]);

        // Objects, segmented in the frame with the robot's box (grown) left out.
        let (gx, gy) = ((rb[2] - rb[0]) / 6.0, (rb[3] - rb[1]) / 6.0);
        let grown = [rb[0] - gx, rb[1] - gy, rb[2] + gx, rb[3] + gy];
        let seg = SegmentConfig { exclude_px: vec![[rb[0] - 6.0, rb[1] - 6.0, rb[2] + 6.0, rb[3] + 6.0]], ..SegmentConfig::default() };
        let fw = cfg.width;
        let objects: Vec<GroundObject> = find_objects(&frame0, &camera, &plan_frame, &seg)
            .into_iter()
            .filter(|o| {
                let inside = o.blob.pixels.iter().filter(|&&i| {
                    let (x, y) = (f64::from(i % fw), f64::from(i / fw));
                    x >= grown[0] && x < grown[2] && y >= grown[1] && y < grown[3]
                });
                inside.count() * 2 < o.blob.area_px
            })
            .collect();

        let fault = cfg.faults.for_seed(req.seed);
        let wrong;
        let task = if fault == Some(DreamFault::WrongObject) {
            wrong = wrong_target(req.task).ok_or_else(|| backend("fault=wrong-object needs another grounded object than the target"))?;
            &wrong
        } else {
            req.task
        };
        let mut motion = plan_motion(task, &objects, &camera, &plan_frame, req.robot, start, start_yaw, &cfg.motion())
            .map_err(|e| backend(e.to_string()))?;
        if !motion.completes_in_video {
            // A world model is asked to show the whole action in its clip: a slow cruise that does
            // not fit is dreamt at the built-in's default pace (0.4 m/s) or else at the robot's
            // own (90 % of its speed limit) — the plan's speed profile still takes the task's
            // speed — and one that does not fit even so in a longer clip (`max_frames`), ending
            // with 0.75 s at rest (the dream check's `at_rest` looks at the last 0.5 s).
            let paces = [None, Some(req.robot.limits.max_linear_m_s * cfg.limit_fraction)];
            let mut fitted = false;
            for pace in paces {
                let mut brisk = task.clone();
                brisk.speed_m_s = pace;
                if let Ok(m) = plan_motion(&brisk, &objects, &camera, &plan_frame, req.robot, start, start_yaw, &cfg.motion())
                    && m.completes_in_video
                {
                    motion = m;
                    fitted = true;
                    break;
                }
            }
            let longer = MotionConfig { frames: cfg.max_frames.max(cfg.frames), ..cfg.motion() };
            let mut brisk = task.clone();
            brisk.speed_m_s = paces[1];
            if !fitted && let Ok(mut l) = plan_motion(&brisk, &objects, &camera, &plan_frame, req.robot, start, start_yaw, &longer) {
                let n = (l.trajectory.len() + REST_FRAMES).clamp(cfg.frames as usize, longer.frames as usize);
                if let Some(&last) = l.frames.last() {
                    l.frames.truncate(n);
                    while l.frames.len() < n {
                        let t = l.frames.len() as f64 / cfg.fps;
                        l.frames.push(crate::offline::motion::TimedPose { t, ..last });
                    }
                }
                l.completes_in_video = l.trajectory.len() + REST_FRAMES <= n;
                eprintln!("builtin dreamer: the motion takes {:.1} s at the robot's pace; dreaming {n} frames instead of {}", l.trajectory.last().map_or(0.0, |p| p.t), cfg.frames);
                motion = l;
            }
        }
        if let Some(f) = fault {
            eprintln!("builtin dreamer: fault mode {} (seed {})", f.name(), req.seed);
            faults::apply_to_motion(f, &mut motion);
        }
        if !motion.completes_in_video {
            eprintln!(
                "WARNING: builtin dreamer: the motion takes {:.1} s; the {:.1} s video ends before the robot has been at rest for 0.5 s",
                motion.trajectory.last().map_or(0.0, |p| p.t),
                (motion.frames.len().max(1) - 1) as f64 / cfg.fps
            );
        }

        // Remove the robot: fill its (grown) box from the floor beside it.
        // Grown generously (a projected body box can miss a head, a mast or a wheel's edge);
        // objects reaching into it are protected pixel by pixel.
        // With a detection (the robot's visible pixels' box) a few pixels of margin do.
        let (mx, my) = match detected {
            Some(_) => (4.0 + 0.03 * (rb[2] - rb[0]), 4.0 + 0.04 * (rb[3] - rb[1])),
            None => (8.0 + 0.08 * (rb[2] - rb[0]), 8.0 + 0.12 * (rb[3] - rb[1])),
        };
        let hole = clip_rect([rb[0] - mx, rb[1] - my, rb[2] + mx, rb[3] + 6.0], cfg.width, cfg.height);
        let mut protect = vec![false; (cfg.width * cfg.height) as usize];
        for o in &objects {
            for &p in &o.blob.pixels {
                protect[p as usize] = true;
            }
        }
        let keep_out: Vec<[u32; 4]> = objects.iter().map(|o| clip_rect(o.bbox_px, cfg.width, cfg.height)).collect();
        let mut background = frame0.clone();
        fill_from_sides(&mut background, hole, &keep_out, &protect);
        let sprite = cut_sprite(&frame0, &background, hole, &protect, detected);
        // Which box of the photo is drawn as the body box of each pose (the box the extraction's
        // ground fit expects there): the start pose's body box when it explains the detection (a
        // robot file with the robot's outline: the first frame is then the photo), else the
        // detection itself — the robot's pixels span it — so that a robot file that is only a
        // tape-measured box still gives a dream whose robot is measured the way it is drawn.
        let overlap = detected.map_or(1.0, |d| box_iou(d, b0));
        let source_box = match detected {
            Some(d) if overlap < SOURCE_BOX_MIN_IOU => d,
            _ => b0,
        };
        eprintln!(
            "builtin dreamer: the robot's detected box and the start pose's body box overlap by IoU {overlap:.2}{}",
            if source_box == b0 { "" } else { "; drawing the robot from its detected box" }
        );
        // fault=slide: an object (not the target, when there is another) is cut out of the
        // background and drawn sliding sideways.
        let slider = (fault == Some(DreamFault::Slide)).then(|| slide_object(&objects, req.task)).flatten().map(|j| {
            let o = &objects[j];
            let rect = clip_rect([o.bbox_px[0] - 8.0, o.bbox_px[1] - 8.0, o.bbox_px[2] + 8.0, o.bbox_px[3] + 8.0], cfg.width, cfg.height);
            let mut others = vec![false; protect.len()];
            for (_, q) in objects.iter().enumerate().filter(|(k, _)| *k != j) {
                for &p in &q.blob.pixels {
                    others[p as usize] = true;
                }
            }
            let keep: Vec<[u32; 4]> = objects.iter().enumerate().filter(|(k, _)| *k != j).map(|(_, q)| clip_rect(q.bbox_px, cfg.width, cfg.height)).collect();
            let before = background.clone();
            fill_from_sides(&mut background, rect, &keep, &others);
            let sprite = cut_sprite(&before, &background, rect, &others, None);
            let r = [f64::from(rect[0]), f64::from(rect[1]), f64::from(rect[2]), f64::from(rect[3])];
            let away = if 0.5 * (r[0] + r[2]) < 0.5 * f64::from(cfg.width) { -1.0 } else { 1.0 };
            (sprite, r, away * (r[2] - r[0]))
        });
        let occluders: Vec<Occluder> = objects
            .iter()
            .map(|o| Occluder { range_m: o.footprint.centre()[0].hypot(o.footprint.centre()[1]), pixels: o.blob.pixels.clone() })
            .collect();

        std::fs::create_dir_all(req.out_dir).map_err(|e| DreamError::io(req.out_dir, e))?;
        let video_path = req.out_dir.join(VIDEO_FILE);
        let crf = cfg.degradation.as_ref().map_or(18, |d| d.crf);
        let mut writer = VideoWriter::create(&video_path, cfg.width, cfg.height, &WriterOptions { fps: cfg.fps, crf, preset: "veryfast".into() })
            .map_err(|e| backend(format!("cannot write the video: {e}")))?;
        let mut rng = SplitMix::new(req.seed ^ 0xD7EA_4D0C_0FFE_E000);
        let (mut drift_x, mut drift_y) = (0.0f64, 0.0f64);
        let (phase_x, phase_y) = (rng.uniform() * 2.0 * PI, rng.uniform() * 2.0 * PI);
        let mut drift_csv = String::from("frame,dx_px,dy_px\n");
        let npx = (cfg.width * cfg.height) as usize;
        for (i, pose) in motion.frames.iter().enumerate() {
            if req.cancel.is_cancelled() {
                return Err(DreamError::Cancelled);
            }
            let mut frame = background.clone();
            if let Some((s, r, width)) = &slider {
                let dx = width * faults::slide_fraction(i, motion.frames.len());
                composite(&mut frame, s, *r, [r[0] + dx, r[1], r[2] + dx, r[3]], &[]);
            }
            let robot_range = pose.x.hypot(pose.y);
            let mut occ = vec![false; npx];
            for o in occluders.iter().filter(|o| o.range_m < robot_range) {
                for &p in &o.pixels {
                    occ[p as usize] = true;
                }
            }
            let n = motion.frames.len();
            let draws = faults::draws_robot(fault, i, n);
            if let Some(to) = body_box_px(&camera, &plan_frame, req.robot, pose.x, pose.y, pose.yaw).filter(|_| draws) {
                composite(&mut frame, &sprite, source_box, faults::scale_box(to, faults::size_factor(fault, i, n)), &occ);
            }
            if cfg.drift_px > 0.0 {
                // A slow, smooth wander: two sines plus a little seeded jitter.
                let t = i as f64 / f64::from(cfg.frames.max(2) - 1);
                drift_x = cfg.drift_px * (2.0 * PI * 0.6 * t + phase_x).sin() + 0.1 * cfg.drift_px * rng.normal();
                drift_y = 0.5 * cfg.drift_px * (2.0 * PI * 0.4 * t + phase_y).sin() + 0.05 * cfg.drift_px * rng.normal();
                frame = shift(&frame, drift_x, drift_y);
            }
            if fault == Some(DreamFault::Shake) {
                frame = faults::wobble(&frame, 5.0, rng.uniform() * 2.0 * PI);
            }
            let _ = writeln!(drift_csv, "{i},{drift_x:.3},{drift_y:.3}");
            if let Some(d) = &cfg.degradation {
                if d.blur_sigma_px > 0.0 {
                    frame = blur(&frame, d.blur_sigma_px);
                }
                if d.noise_sigma > 0.0 {
                    add_noise(&mut frame, d.noise_sigma, &mut rng);
                }
            }
            writer.write_rgb(cfg.width, cfg.height, frame.as_raw()).map_err(|e| backend(format!("cannot write the video: {e}")))?;
        }
        let frame_count = writer.finish().map_err(|e| backend(format!("cannot write the video: {e}")))?;

        let mut gt = String::from("frame,t,x,y,yaw\n");
        for (i, p) in motion.frames.iter().enumerate() {
            let _ = writeln!(gt, "{i},{:.6},{:.6},{:.6},{:.6}", p.t, p.x, p.y, wrap(p.yaw));
        }
        let gt_path = req.out_dir.join(GROUND_TRUTH_FILE);
        write_text(&gt_path, &gt)?;
        if cfg.drift_px > 0.0 {
            write_text(&req.out_dir.join(DRIFT_FILE), &drift_csv)?;
        }
        eprintln!("builtin dreamer: {MODEL}");
        Ok(Dream {
            video: video_path,
            fps: cfg.fps,
            width: cfg.width,
            height: cfg.height,
            frame_count,
            transform,
            ground_truth: Some(gt_path),
            backend: "builtin".into(),
            model: MODEL.into(),
            from_cache: false,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splitmix_is_seeded_and_normal_is_centred() {
        let (mut a, mut b) = (SplitMix::new(7), SplitMix::new(7));
        assert_eq!(a.next_u64(), b.next_u64());
        let mut r = SplitMix::new(1);
        let xs: Vec<f64> = (0..20000).map(|_| r.normal()).collect();
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / xs.len() as f64;
        assert!(mean.abs() < 0.03 && (var - 1.0).abs() < 0.05, "{mean} {var}");
    }

    #[test]
    fn side_fill_restores_a_uniform_floor() {
        let mut img = RgbImage::from_pixel(100, 50, image::Rgb([120, 110, 100]));
        for y in 20..30 {
            for x in 40..60 {
                img.put_pixel(x, y, image::Rgb([0, 0, 0]));
            }
        }
        fill_from_sides(&mut img, [34, 14, 66, 36], &[], &[]);
        assert!(img.pixels().all(|p| p.0 == [120, 110, 100]));
    }

    #[test]
    fn shift_blur_and_noise_behave() {
        let img = RgbImage::from_fn(16, 8, |x, y| image::Rgb([(x * 10) as u8, (y * 20) as u8, 100]));
        let s = shift(&img, 2.0, 1.0);
        assert_eq!(s.get_pixel(5, 4).0, img.get_pixel(3, 3).0);
        let b = blur(&RgbImage::from_pixel(9, 9, image::Rgb([50, 60, 70])), 1.0);
        assert!(b.pixels().all(|p| p.0 == [50, 60, 70]));
        let mut n = RgbImage::from_pixel(200, 200, image::Rgb([128, 128, 128]));
        add_noise(&mut n, 3.0, &mut SplitMix::new(3));
        let v: Vec<f64> = n.as_raw().iter().map(|&c| f64::from(c) - 128.0).collect();
        let sd = (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
        assert!((sd - 3.0).abs() < 0.3, "{sd}");
    }

    #[test]
    fn resample_identity_and_downscale() {
        let img = RgbImage::from_fn(8, 4, |x, _| image::Rgb([x as u8 * 10, 0, 0]));
        let t = ResizeCrop { scale_x: 1.0, scale_y: 1.0, crop_x_px: 0, crop_y_px: 0, width_px: 8, height_px: 4 };
        assert_eq!(resample(&img, &t), img);
        let t = ResizeCrop { scale_x: 0.5, scale_y: 0.5, crop_x_px: 0, crop_y_px: 0, width_px: 4, height_px: 2 };
        let out = resample(&img, &t);
        assert_eq!(out.get_pixel(0, 0).0[0], 5); // mean of 0 and 10
    }
}
