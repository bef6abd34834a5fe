//! Scene understanding for the offline built-in backends: colour segmentation of the captured
//! image and the objects it finds, fitted as solids standing on the known ground plane.
//!
//! In: an RGB image (8-bit, row-major, top-left origin) of the captured scene, the camera that
//! took it ([`Camera`] + [`GroundPlane`] from the camera file) and regions to leave out (the
//! robot's box). Out: [`Blob`]s (pixel regions of one saturated colour, [`segment`]) and
//! [`GroundObject`]s ([`ground_objects`]): colour, shape (`box` / `cylinder` / `sphere` / `cone`,
//! or `object` when no solid explains the region), the box in image pixels, and the object's
//! **footprint on the ground** in the **plan frame** (m; the README's "Frames and units") —
//! centre, side lengths and yaw for a box, radius for the round ones — with its height (m). The
//! built-in dreamer's motion planner keeps the robot clear of these footprints.
//!
//! Method (classical, no learned model):
//! * **Colour** — every pixel is converted to HSV. A pixel is an object pixel when its saturation
//!   is at least [`SegmentConfig::min_saturation`] and its value at least
//!   [`SegmentConfig::min_value`] — and, on a *coloured* floor (wood, a tinted epoxy: a 30°
//!   hue window holding at least a quarter of the image), pixels of the floor's hue need more
//!   saturation than the floor's own 95th percentile plus [`FLOOR_SATURATION_MARGIN`]. Hue is
//!   brightness-invariant, so shading, cast shadows and a light pool leave the colour name alone;
//!   a white-balance cast moves hues by a few degrees, well inside the sectors. The object pixels
//!   form 4-connected regions whatever their hue; a region is named by the hue sector most of its
//!   pixels fall in, and split by sector when two sectors far apart each hold a fifth of it (two
//!   objects touching in the image). Floors, walls, shadows, white lines and black/grey/white
//!   robots are unsaturated and drop out; regions in [`SegmentConfig::exclude_px`] (the robot)
//!   are ignored. **Colour names**: red, orange, yellow, green, cyan, blue, purple, pink
//!   ([`ColourName`]; synonyms in [`ColourName::parse`]).
//! * **Shape, footprint and height** — the region's convex hull is compared with the silhouettes
//!   of a box, an upright cylinder, a sphere on the floor and an upright cone standing on the
//!   ground plane, projected through the camera ([`fit`]): each solid's centre, size (and a box's
//!   yaw) are fitted by minimising the area where the silhouettes differ, and the solid that
//!   leaves the least mismatch names the shape. Straight edges and corners (a box), elliptical
//!   arcs (a cylinder's base and top), a full ellipse (a sphere) and an apex (a cone) are told
//!   apart this way under the view's real perspective, at any yaw of a box. When even the best
//!   solid leaves more than [`MAX_SHAPE_MISMATCH`] of the region unexplained the shape is
//!   [`ShapeName::Object`] (its footprint is then the best solid's, as a disc around it).
//!
//! Assumptions, stated because they bound what the built-in can do: objects stand on the floor,
//! are strongly coloured, are one of the four solids (or are treated as a disc), and are not hidden
//! behind each other or the robot; an object cut by the image border is fitted to what is seen
//! (its silhouette clipped to the image the same way).

pub mod fit;

use image::RgbImage;
use nalgebra::Point2;

use crate::geometry::{Camera, GroundPlane, PlanFrameError};
use fit::{Fit, Kind, Solid};

/// A colour name the segmentation assigns (hue sectors in degrees, see [`ColourName::from_hue_deg`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ColourName {
    /// Hue < 12° or ≥ 340°.
    Red,
    /// 12°–40°.
    Orange,
    /// 40°–70°.
    Yellow,
    /// 70°–170°.
    Green,
    /// 170°–200°.
    Cyan,
    /// 200°–255°.
    Blue,
    /// 255°–300°.
    Purple,
    /// 300°–340°.
    Pink,
}

impl ColourName {
    /// Every colour name.
    pub const ALL: [ColourName; 8] = [
        ColourName::Red,
        ColourName::Orange,
        ColourName::Yellow,
        ColourName::Green,
        ColourName::Cyan,
        ColourName::Blue,
        ColourName::Purple,
        ColourName::Pink,
    ];

    /// The word used in labels and prompts.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Red => "red",
            Self::Orange => "orange",
            Self::Yellow => "yellow",
            Self::Green => "green",
            Self::Cyan => "cyan",
            Self::Blue => "blue",
            Self::Purple => "purple",
            Self::Pink => "pink",
        }
    }

    /// Parse a colour word (with a few synonyms: violet, magenta, turquoise).
    pub fn parse(word: &str) -> Option<Self> {
        Some(match word {
            "red" => Self::Red,
            "orange" => Self::Orange,
            "yellow" => Self::Yellow,
            "green" => Self::Green,
            "cyan" | "turquoise" | "teal" => Self::Cyan,
            "blue" => Self::Blue,
            "purple" | "violet" => Self::Purple,
            "pink" | "magenta" => Self::Pink,
            _ => return None,
        })
    }

    /// The colour name of a hue in degrees `[0, 360)`.
    pub fn from_hue_deg(h: f32) -> Self {
        match h {
            h if !(12.0..340.0).contains(&h) => Self::Red,
            h if h < 40.0 => Self::Orange,
            h if h < 70.0 => Self::Yellow,
            h if h < 170.0 => Self::Green,
            h if h < 200.0 => Self::Cyan,
            h if h < 255.0 => Self::Blue,
            h if h < 300.0 => Self::Purple,
            _ => Self::Pink,
        }
    }

    /// The middle of its hue sector, degrees.
    fn hue_centre_deg(self) -> f32 {
        match self {
            Self::Red => 356.0,
            Self::Orange => 26.0,
            Self::Yellow => 55.0,
            Self::Green => 120.0,
            Self::Cyan => 185.0,
            Self::Blue => 227.0,
            Self::Purple => 277.0,
            Self::Pink => 320.0,
        }
    }
}

/// The shapes the fit tells apart.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ShapeName {
    /// Straight outlines and corners: a box, cube or block.
    Box,
    /// Straight sides and elliptical ends: a cylinder, post or barrel.
    Cylinder,
    /// An ellipse all round: a sphere or ball.
    Sphere,
    /// A round base and an apex: a cone.
    Cone,
    /// None of the solids explains the region (labelled "object").
    Object,
}

impl ShapeName {
    /// The word used in labels and prompts.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Box => "box",
            Self::Cylinder => "cylinder",
            Self::Sphere => "sphere",
            Self::Cone => "cone",
            Self::Object => "object",
        }
    }

    /// Parse a shape word (box, cube, block, square, crate; cylinder, post, pillar, column,
    /// barrel, can, pole; sphere, ball, globe; cone, pylon). "object", "thing" and other
    /// generic nouns are not shapes (they match any shape).
    pub fn parse(word: &str) -> Option<Self> {
        Some(match word {
            "box" | "boxes" | "cube" | "cubes" | "block" | "blocks" | "square" | "squares" | "crate" | "crates" => Self::Box,
            "cylinder" | "cylinders" | "post" | "posts" | "pillar" | "pillars" | "column" | "columns" | "barrel"
            | "barrels" | "can" | "cans" | "pole" | "poles" => Self::Cylinder,
            "sphere" | "spheres" | "ball" | "balls" | "globe" | "globes" => Self::Sphere,
            "cone" | "cones" | "pylon" | "pylons" => Self::Cone,
            _ => return None,
        })
    }
}

/// Largest mismatch ([`fit::Fit::cost`]: the fraction of the region's hull area where it and the
/// best solid's silhouette differ) that still names a shape; above it the shape is
/// [`ShapeName::Object`]. The four solids fit rendered objects to 0.01–0.05 (JPEG edges, shading
/// at the rim); the wrong solid of the four leaves 0.04–0.3.
pub const MAX_SHAPE_MISMATCH: f64 = 0.12;
/// Extra saturation object pixels of a coloured floor's hue need above the floor's own 90th
/// percentile.
pub const FLOOR_SATURATION_MARGIN: f32 = 0.12;
/// Rows above the lowest that still count as the flat bottom, px (at least 2 % of the blob height;
/// [`Blob::flat_bottom_fraction`]).
pub const FLAT_TOLERANCE_PX: f64 = 2.0;

/// Segmentation thresholds.
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentConfig {
    /// Minimum HSV saturation `[0, 1]` of an object pixel.
    pub min_saturation: f32,
    /// Minimum HSV value `[0, 1]` of an object pixel.
    pub min_value: f32,
    /// Smallest blob kept, px.
    pub min_area_px: usize,
    /// Pixel boxes `[x0, y0, x1, y1]` to ignore (the robot).
    pub exclude_px: Vec<[f64; 4]>,
    /// Raise the saturation needed by pixels of a coloured floor's hue (see the module doc).
    pub floor_model: bool,
}

impl Default for SegmentConfig {
    fn default() -> Self {
        Self { min_saturation: 0.45, min_value: 0.12, min_area_px: 150, exclude_px: Vec::new(), floor_model: true }
    }
}

/// One connected region of one colour.
#[derive(Debug, Clone, PartialEq)]
pub struct Blob {
    /// Its colour name.
    pub colour: ColourName,
    /// Number of pixels.
    pub area_px: usize,
    /// `[x0, y0, x1, y1]`, px; `x1`, `y1` exclusive.
    pub bbox_px: [u32; 4],
    /// Mean pixel position `(x, y)`.
    pub centroid_px: [f64; 2],
    /// Per column `x0..x1`: the topmost pixel row, or `None` if the column is empty.
    pub top_px: Vec<Option<u32>>,
    /// Per column `x0..x1`: the bottom-most pixel row.
    pub bottom_px: Vec<Option<u32>>,
    /// The pixels of the blob as indices `y * width + x` into the image.
    pub pixels: Vec<u32>,
    /// The image width the indices refer to.
    pub image_width: u32,
}

/// HSV of an RGB pixel: hue in degrees `[0, 360)`, saturation and value in `[0, 1]`.
pub fn hsv(rgb: [u8; 3]) -> (f32, f32, f32) {
    let [r, g, b] = rgb.map(|c| f32::from(c) / 255.0);
    let max = r.max(g).max(b);
    let min = r.min(g).min(b);
    let d = max - min;
    let s = if max > 0.0 { d / max } else { 0.0 };
    let h = if d <= 0.0 {
        0.0
    } else if max == r {
        60.0 * ((g - b) / d).rem_euclid(6.0)
    } else if max == g {
        60.0 * ((b - r) / d + 2.0)
    } else {
        60.0 * ((r - g) / d + 4.0)
    };
    (h.rem_euclid(360.0), s, max)
}

fn hue_distance(a: f32, b: f32) -> f32 {
    let d = (a - b).rem_euclid(360.0);
    d.min(360.0 - d)
}

/// A coloured floor: its hue (degrees) and the saturation its pixels stay below.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FloorColour {
    /// The centre of the floor's hue window, degrees.
    pub hue_deg: f32,
    /// The 90th percentile of the saturation of pixels within 20° of it.
    pub saturation_p90: f32,
}

/// The floor's colour, when the floor is coloured: the 30° hue window (of pixels with saturation
/// ≥ 0.15) holding the most pixels, if it holds at least a quarter of all considered pixels.
pub fn floor_colour(hsv_px: &[(f32, f32, f32)], usable: &[bool], min_value: f32) -> Option<FloorColour> {
    let mut hist = [0usize; 72];
    let mut total = 0usize;
    for (p, &ok) in hsv_px.iter().zip(usable) {
        if !ok || p.2 < min_value {
            continue;
        }
        total += 1;
        if p.1 >= 0.15 {
            hist[((p.0 / 5.0) as usize).min(71)] += 1;
        }
    }
    let (best, count) = (0..72).map(|i| (i, (0..6).map(|k| hist[(i + k) % 72]).sum::<usize>())).max_by_key(|&(_, c)| c)?;
    if total == 0 || count * 4 < total {
        return None;
    }
    let hue = (best as f32 * 5.0 + 15.0).rem_euclid(360.0);
    let mut sats: Vec<f32> = hsv_px
        .iter()
        .zip(usable)
        .filter(|(p, ok)| **ok && p.2 >= min_value && hue_distance(p.0, hue) <= 20.0)
        .map(|(p, _)| p.1)
        .collect();
    if sats.is_empty() {
        return None;
    }
    let k = ((sats.len() - 1) as f32 * 0.9) as usize;
    let (_, p90, _) = sats.select_nth_unstable_by(k, f32::total_cmp);
    Some(FloorColour { hue_deg: hue, saturation_p90: *p90 })
}

/// Which pixels are object pixels (see the module doc).
fn object_pixels(img: &RgbImage, cfg: &SegmentConfig) -> (Vec<(f32, f32, f32)>, Vec<bool>) {
    let (w, h) = img.dimensions();
    let mut px = Vec::with_capacity(w as usize * h as usize);
    let mut usable = Vec::with_capacity(px.capacity());
    for (x, y, p) in img.enumerate_pixels() {
        let (fx, fy) = (f64::from(x), f64::from(y));
        usable.push(!cfg.exclude_px.iter().any(|b| fx >= b[0] && fx < b[2] && fy >= b[1] && fy < b[3]));
        px.push(hsv(p.0));
    }
    let floor = if cfg.floor_model { floor_colour(&px, &usable, cfg.min_value) } else { None };
    let mask = px
        .iter()
        .zip(&usable)
        .map(|(&(hue, s, v), &ok)| {
            let need = match floor {
                Some(f) if hue_distance(hue, f.hue_deg) <= 25.0 => cfg.min_saturation.max(f.saturation_p90 + FLOOR_SATURATION_MARGIN).min(0.8),
                _ => cfg.min_saturation,
            };
            ok && v >= cfg.min_value && s >= need
        })
        .collect();
    (px, mask)
}

/// 4-connected components of `mask` (pixel indices), in scan order.
fn components(mask: &[bool], w: u32, h: u32) -> Vec<Vec<u32>> {
    let mut seen = vec![false; mask.len()];
    let mut out = Vec::new();
    let mut stack = Vec::new();
    for start in 0..mask.len() {
        if seen[start] || !mask[start] {
            continue;
        }
        let mut pixels = Vec::new();
        seen[start] = true;
        stack.push(start as u32);
        while let Some(i) = stack.pop() {
            pixels.push(i);
            let (x, y) = (i % w, i / w);
            let mut visit = |j: u32| {
                let j = j as usize;
                if !seen[j] && mask[j] {
                    seen[j] = true;
                    stack.push(j as u32);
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
        out.push(pixels);
    }
    out
}

/// Segment an image into coloured blobs, largest first.
pub fn segment(img: &RgbImage, cfg: &SegmentConfig) -> Vec<Blob> {
    let (w, h) = img.dimensions();
    let (px, mask) = object_pixels(img, cfg);
    let mut blobs = Vec::new();
    for region in components(&mask, w, h) {
        if region.len() < cfg.min_area_px {
            continue;
        }
        // Colour names of the region's pixels.
        let mut counts = [0usize; 8];
        let names: Vec<usize> = region
            .iter()
            .map(|&i| {
                let c = ColourName::from_hue_deg(px[i as usize].0);
                let k = ColourName::ALL.iter().position(|&n| n == c).unwrap_or(0);
                counts[k] += 1;
                k
            })
            .collect();
        let mut order: Vec<usize> = (0..8).collect();
        order.sort_by_key(|&k| std::cmp::Reverse(counts[k]));
        let (first, second) = (order[0], order[1]);
        let far = hue_distance(ColourName::ALL[first].hue_centre_deg(), ColourName::ALL[second].hue_centre_deg()) >= 45.0;
        if far && counts[second] * 5 >= region.len() {
            // Two objects of different colours touching in the image: split by name.
            for k in [first, second] {
                let mut sub = vec![false; mask.len()];
                for (&i, &n) in region.iter().zip(&names) {
                    if n == k {
                        sub[i as usize] = true;
                    }
                }
                for part in components(&sub, w, h) {
                    if part.len() >= cfg.min_area_px {
                        blobs.push(make_blob(ColourName::ALL[k], part, w));
                    }
                }
            }
        } else {
            blobs.push(make_blob(ColourName::ALL[first], region, w));
        }
    }
    blobs.sort_by_key(|b| std::cmp::Reverse(b.area_px));
    blobs
}

fn make_blob(colour: ColourName, mut pixels: Vec<u32>, w: u32) -> Blob {
    pixels.sort_unstable();
    let (mut x0, mut y0, mut x1, mut y1) = (u32::MAX, u32::MAX, 0, 0);
    let (mut sx, mut sy) = (0.0, 0.0);
    for &i in &pixels {
        let (x, y) = (i % w, i / w);
        x0 = x0.min(x);
        y0 = y0.min(y);
        x1 = x1.max(x + 1);
        y1 = y1.max(y + 1);
        sx += f64::from(x);
        sy += f64::from(y);
    }
    let cols = (x1 - x0) as usize;
    let mut top = vec![None; cols];
    let mut bottom: Vec<Option<u32>> = vec![None; cols];
    for &i in &pixels {
        let (x, y) = (i % w, i / w);
        let k = (x - x0) as usize;
        top[k] = Some(top[k].map_or(y, |t: u32| t.min(y)));
        bottom[k] = Some(bottom[k].map_or(y, |b| b.max(y)));
    }
    let n = pixels.len() as f64;
    Blob { colour, area_px: pixels.len(), bbox_px: [x0, y0, x1, y1], centroid_px: [sx / n, sy / n], top_px: top, bottom_px: bottom, pixels, image_width: w }
}

impl Blob {
    /// The fraction of the blob's columns whose bottom lies within [`FLAT_TOLERANCE_PX`] of the
    /// lowest row (a box seen square-on has a flat front edge; a diagnostic, not the classifier).
    pub fn flat_bottom_fraction(&self) -> f64 {
        let rows: Vec<u32> = self.bottom_px.iter().flatten().copied().collect();
        let Some(&lowest) = rows.iter().max() else { return 0.0 };
        let tol = FLAT_TOLERANCE_PX.max(0.02 * f64::from(self.bbox_px[3] - self.bbox_px[1]));
        rows.iter().filter(|&&y| f64::from(lowest - y) <= tol).count() as f64 / rows.len() as f64
    }

    /// The convex hull of the blob's pixel squares (pixel `(x, y)` covers `[x − ½, x + ½]`).
    pub fn hull_px(&self) -> Vec<[f64; 2]> {
        let w = self.image_width.max(1);
        let [_, y0, _, y1] = self.bbox_px;
        let rows = (y1 - y0) as usize;
        let mut span: Vec<Option<(u32, u32)>> = vec![None; rows];
        for &i in &self.pixels {
            let (x, y) = (i % w, i / w);
            let k = (y - y0) as usize;
            span[k] = Some(span[k].map_or((x, x), |(a, b)| (a.min(x), b.max(x))));
        }
        let mut pts = Vec::with_capacity(rows * 4);
        for (k, s) in span.iter().enumerate() {
            if let Some((a, b)) = s {
                let y = f64::from(y0) + k as f64;
                let (l, r) = (f64::from(*a) - 0.5, f64::from(*b) + 0.5);
                pts.extend([[l, y - 0.5], [l, y + 0.5], [r, y - 0.5], [r, y + 0.5]]);
            }
        }
        fit::convex_hull(pts)
    }
}

/// An object's footprint on the ground, plan frame, m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ObstacleShape {
    /// A disc (cylinders, spheres, cones).
    Disc {
        /// Centre, m.
        centre: [f64; 2],
        /// Radius, m.
        radius_m: f64,
    },
    /// An oriented rectangle (boxes).
    Rect {
        /// Centre, m.
        centre: [f64; 2],
        /// Half extent along its own x, m.
        half_depth_m: f64,
        /// Half extent along its own y, m.
        half_width_m: f64,
        /// Orientation of its own x axis in the plan frame, rad.
        yaw_rad: f64,
    },
}

impl ObstacleShape {
    /// Centre, m.
    pub fn centre(&self) -> [f64; 2] {
        match *self {
            Self::Disc { centre, .. } | Self::Rect { centre, .. } => centre,
        }
    }

    /// Signed distance from a ground point to the footprint's boundary, m (negative inside).
    pub fn distance(&self, p: [f64; 2]) -> f64 {
        match *self {
            Self::Disc { centre, radius_m } => (p[0] - centre[0]).hypot(p[1] - centre[1]) - radius_m,
            Self::Rect { centre, half_depth_m, half_width_m, yaw_rad } => {
                let (s, c) = yaw_rad.sin_cos();
                let (dx, dy) = (p[0] - centre[0], p[1] - centre[1]);
                let (lx, ly) = (c * dx + s * dy, -s * dx + c * dy);
                let qx = lx.abs() - half_depth_m;
                let qy = ly.abs() - half_width_m;
                let outside = qx.max(0.0).hypot(qy.max(0.0));
                outside + qx.max(qy).min(0.0)
            }
        }
    }

    /// The radius of the smallest disc around the centre that holds the footprint, m.
    pub fn bounding_radius_m(&self) -> f64 {
        match *self {
            Self::Disc { radius_m, .. } => radius_m,
            Self::Rect { half_depth_m, half_width_m, .. } => half_depth_m.hypot(half_width_m),
        }
    }

    /// The footprint's outline as a polygon (a rectangle's 4 corners; a disc as a 32-gon that
    /// holds the disc), counter-clockwise, m.
    pub fn polygon_m(&self) -> Vec<[f64; 2]> {
        match *self {
            Self::Disc { centre, radius_m } => {
                let n = 32;
                let r = radius_m / (std::f64::consts::PI / f64::from(n)).cos();
                (0..n)
                    .map(|k| {
                        let a = std::f64::consts::TAU * f64::from(k) / f64::from(n);
                        [centre[0] + r * a.cos(), centre[1] + r * a.sin()]
                    })
                    .collect()
            }
            Self::Rect { centre, half_depth_m, half_width_m, yaw_rad } => {
                let (s, c) = yaw_rad.sin_cos();
                [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)]
                    .iter()
                    .map(|(a, b)| {
                        let (dx, dy) = (a * half_depth_m, b * half_width_m);
                        [centre[0] + c * dx - s * dy, centre[1] + s * dx + c * dy]
                    })
                    .collect()
            }
        }
    }
}

/// A segmented object placed on the ground.
#[derive(Debug, Clone, PartialEq)]
pub struct GroundObject {
    /// "blue box".
    pub label: String,
    /// Colour name.
    pub colour: ColourName,
    /// Shape.
    pub shape: ShapeName,
    /// The blob's box in image pixels `[x0, y0, x1, y1]`.
    pub bbox_px: [f64; 4],
    /// The footprint centre's projection into the image, px.
    pub image_px: [f64; 2],
    /// The footprint on the ground (plan frame, m): what the motion planner keeps clear of.
    pub footprint: ObstacleShape,
    /// Estimated height, m.
    pub height_m: f64,
    /// The fitted solid (for [`ShapeName::Object`]: the best of the four).
    pub solid: Solid,
    /// Every solid's mismatch ([`fit::Fit::cost`]), best first.
    pub shape_costs: Vec<(ShapeName, f64)>,
    /// The blob it came from.
    pub blob: Blob,
}

/// Why objects could not be placed on the ground.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SceneError {
    /// An outline point's ray misses the ground (the object is above the horizon).
    #[error("the {label} at pixel box {bbox_px:?} cannot be placed on the ground: {source}")]
    OffGround {
        /// The object's label.
        label: String,
        /// Its pixel box.
        bbox_px: [u32; 4],
        /// The geometry error.
        source: PlanFrameError,
    },
}

/// Place one blob on the ground: fit the four solids and keep the best (see the module doc).
pub fn ground_object(blob: &Blob, camera: &Camera, plan: &GroundPlane) -> Result<GroundObject, SceneError> {
    let [bx0, by0, bx1, by1] = blob.bbox_px.map(f64::from);
    let fallback_label = format!("{} object", blob.colour.as_str());
    // The lowest row's pixels: their middle is the front of the object on the floor.
    let lowest = by1 - 1.0;
    let w = blob.image_width.max(1);
    let xs: Vec<f64> = blob.pixels.iter().filter(|&&i| f64::from(i / w) == lowest).map(|&i| f64::from(i % w)).collect();
    let bottom_x = if xs.is_empty() { (bx0 + bx1) / 2.0 } else { xs.iter().sum::<f64>() / xs.len() as f64 };
    let start = fit::start_from(camera, plan, [bottom_x, lowest], [bx0 - 0.5, bx1 - 0.5], by0 - 0.5).ok_or_else(|| {
        let source = plan
            .ground_from_pixel(camera, &Point2::new(bottom_x, lowest + 0.5))
            .err()
            .unwrap_or(PlanFrameError::RayMissesPlane { u_px: bottom_x, v_px: lowest + 0.5, plane_z_m: 0.0, ray_dz: 0.0 });
        SceneError::OffGround { label: fallback_label.clone(), bbox_px: blob.bbox_px, source }
    })?;
    let hull = blob.hull_px();
    let mut fits: Vec<(ShapeName, Fit)> = [(ShapeName::Box, Kind::Box), (ShapeName::Cylinder, Kind::Cylinder), (ShapeName::Sphere, Kind::Sphere), (ShapeName::Cone, Kind::Cone)]
        .into_iter()
        .map(|(name, kind)| (name, fit::fit(kind, &hull, camera, plan, &start)))
        .collect();
    fits.sort_by(|a, b| a.1.cost.total_cmp(&b.1.cost));
    let (best_name, best) = fits[0];
    let shape = if best.cost <= MAX_SHAPE_MISMATCH { best_name } else { ShapeName::Object };
    let footprint = match shape {
        ShapeName::Object => ObstacleShape::Disc { centre: best.solid.footprint().centre(), radius_m: best.solid.footprint().bounding_radius_m() },
        _ => best.solid.footprint(),
    };
    let label = format!("{} {}", blob.colour.as_str(), shape.as_str());
    let centre = footprint.centre();
    let image_px = plan.pixel_from_ground(camera, centre[0], centre[1]).map(|p| [p.x, p.y]).unwrap_or([(bx0 + bx1) / 2.0, by1]);
    Ok(GroundObject {
        label,
        colour: blob.colour,
        shape,
        bbox_px: [bx0, by0, bx1, by1],
        image_px,
        footprint,
        height_m: best.solid.height_m(),
        solid: best.solid,
        shape_costs: fits.iter().map(|(n, f)| (*n, f.cost)).collect(),
        blob: blob.clone(),
    })
}

/// Place every blob on the ground (objects above the horizon are skipped).
pub fn ground_objects(blobs: &[Blob], camera: &Camera, plan: &GroundPlane) -> Vec<GroundObject> {
    blobs.iter().filter_map(|b| ground_object(b, camera, plan).ok()).collect()
}

/// Segment `img` and place what it finds on the ground.
pub fn find_objects(img: &RgbImage, camera: &Camera, plan: &GroundPlane, cfg: &SegmentConfig) -> Vec<GroundObject> {
    ground_objects(&segment(img, cfg), camera, plan)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hue_sectors_name_colours() {
        assert_eq!(ColourName::from_hue_deg(hsv([220, 20, 20]).0), ColourName::Red);
        assert_eq!(ColourName::from_hue_deg(hsv([25, 56, 230]).0), ColourName::Blue);
        assert_eq!(ColourName::from_hue_deg(hsv([25, 180, 40]).0), ColourName::Green);
        assert_eq!(ColourName::from_hue_deg(hsv([235, 210, 25]).0), ColourName::Yellow);
        assert_eq!(ColourName::from_hue_deg(hsv([140, 40, 190]).0), ColourName::Purple);
        let (_, s, _) = hsv([168, 163, 152]);
        assert!(s < 0.2, "concrete floor is unsaturated: {s}");
        assert_eq!(ShapeName::parse("ball"), Some(ShapeName::Sphere));
        assert_eq!(ShapeName::parse("cones"), Some(ShapeName::Cone));
        assert_eq!(ShapeName::parse("object"), None);
    }

    #[test]
    fn regions_are_split_by_colour_and_counted() {
        // A 40x40 square and a disc of radius 25 on grey, and a red and a green square touching.
        let mut img = RgbImage::from_pixel(300, 100, image::Rgb([128, 128, 128]));
        for y in 30..70 {
            for x in 20..60 {
                img.put_pixel(x, y, image::Rgb([200, 20, 20]));
            }
        }
        for y in 0..100u32 {
            for x in 100..200u32 {
                if (f64::from(x) - 150.0).hypot(f64::from(y) - 50.0) <= 25.0 {
                    img.put_pixel(x, y, image::Rgb([20, 40, 210]));
                }
            }
        }
        for y in 30..60 {
            for x in 220..280 {
                img.put_pixel(x, y, if x < 250 { image::Rgb([200, 20, 20]) } else { image::Rgb([20, 180, 30]) });
            }
        }
        let blobs = segment(&img, &SegmentConfig::default());
        assert_eq!(blobs.len(), 4, "{:?}", blobs.iter().map(|b| (b.colour, b.bbox_px)).collect::<Vec<_>>());
        let red = blobs.iter().find(|b| b.colour == ColourName::Red && b.bbox_px[0] == 20).unwrap();
        assert_eq!((red.area_px, red.bbox_px), (1600, [20, 30, 60, 70]));
        assert!((fit::area(&red.hull_px()) - 1600.0).abs() < 1e-9);
        assert!(blobs.iter().any(|b| b.colour == ColourName::Green && b.bbox_px == [250, 30, 280, 60]));
        // Excluding the square's region removes it.
        let cfg = SegmentConfig { exclude_px: vec![[0.0, 0.0, 100.0, 100.0]], ..SegmentConfig::default() };
        assert_eq!(segment(&img, &cfg).len(), 3);
    }

    #[test]
    fn a_coloured_floor_is_not_an_object_but_a_stronger_colour_on_it_is() {
        // An orange-brown "wood" floor (saturation 0.45-0.52) with an orange square (0.95) on it.
        let mut img = RgbImage::from_fn(300, 200, |x, y| {
            let k = ((x * 7 + y * 13) % 10) as u8;
            image::Rgb([150 + k, 105 + k / 2, 75 + k / 3])
        });
        for y in 40..80 {
            for x in 80..120 {
                img.put_pixel(x, y, image::Rgb([240, 115, 12]));
            }
        }
        let blobs = segment(&img, &SegmentConfig::default());
        assert_eq!(blobs.len(), 1, "{:?}", blobs.iter().map(|b| (b.colour, b.bbox_px, b.area_px)).collect::<Vec<_>>());
        assert_eq!((blobs[0].colour, blobs[0].bbox_px), (ColourName::Orange, [80, 40, 120, 80]));
        let off = SegmentConfig { floor_model: false, ..SegmentConfig::default() };
        assert!(segment(&img, &off)[0].area_px > 10_000, "without the floor model the floor is a blob");
    }

    #[test]
    fn footprint_distances_and_polygons() {
        let d = ObstacleShape::Disc { centre: [1.0, 0.0], radius_m: 0.5 };
        assert!((d.distance([3.0, 0.0]) - 1.5).abs() < 1e-12);
        assert!(d.polygon_m().iter().all(|p| d.distance(*p) >= -1e-12));
        let r = ObstacleShape::Rect { centre: [0.0, 0.0], half_depth_m: 1.0, half_width_m: 0.5, yaw_rad: std::f64::consts::FRAC_PI_2 };
        assert!((r.distance([0.0, 2.0]) - 1.0).abs() < 1e-12);
        assert!((r.distance([1.5, 0.0]) - 1.0).abs() < 1e-12);
        assert!((r.distance([0.0, 0.0]) + 0.5).abs() < 1e-12);
        assert!(r.polygon_m().iter().all(|p| r.distance(*p).abs() < 1e-12));
    }
}
