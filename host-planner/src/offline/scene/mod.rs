//! Scene understanding for the offline built-in backends: colour segmentation of the captured
//! image and the objects it finds, placed on the ground.
//!
//! In: an RGB image (8-bit, row-major, top-left origin) of the captured scene, the camera that
//! took it ([`Camera`] + [`GroundPlane`] from the camera file) and regions to leave out (the
//! robot's box). Out: [`Blob`]s (pixel regions of one saturated colour, [`segment`]) and
//! [`GroundObject`]s ([`ground_objects`]): colour, shape (`box` / `cylinder`), the box in image
//! pixels, and the footprint on the ground in the **plan frame** (m; the README's "Frames and units").
//!
//! Method (classical, no learned model):
//! * **Segmentation** — every pixel is converted to HSV; pixels with saturation ≥
//!   [`SegmentConfig::min_saturation`] and value ≥ [`SegmentConfig::min_value`] get the colour
//!   name of their hue ([`ColourName::from_hue_deg`]); 4-connected components of one colour name
//!   with at least [`SegmentConfig::min_area_px`] pixels become blobs. Floors, walls, shadows and
//!   black/grey/white robots are unsaturated and drop out; regions in
//!   [`SegmentConfig::exclude_px`] (the robot) are ignored.
//! * **Shape** — the blob's bottom outline (last pixel of each column): a box's front edge is a
//!   straight, nearly horizontal line across most of its width, a cylinder's base an elliptical
//!   arc that touches its lowest row only near the middle ([`Blob::flat_bottom_fraction`] ≥
//!   [`BOX_MIN_FLAT_FRACTION`] means box). Boxes turned by more than about 30° towards the
//!   camera therefore read as cylinders.
//! * **Ground placement** — the lowest outline point touches the floor (the front of the object);
//!   its ray meets the ground plane ([`GroundPlane::ground_from_pixel`]). A box's front edge (its
//!   longer bottom segment) gives its width and orientation, a cylinder's silhouette width its
//!   diameter; the footprint is assumed square (boxes) or round (cylinders), so the centre lies
//!   half a width behind the front. The height is the one that puts the back-top edge on the
//!   blob's top row.
//!
//! Assumptions, stated because they bound what the built-in can do: objects stand on the floor,
//! are strongly coloured, and their footprints are about as deep as they are wide.

use image::RgbImage;
use nalgebra::{Point2, Point3, Vector2};

use crate::geometry::{Camera, GroundPlane, PlanFrameError};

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
}

/// The shapes the outline test tells apart.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ShapeName {
    /// Straight outlines: a box, cube or block.
    Box,
    /// Curved outlines: a cylinder, post or barrel.
    Cylinder,
}

impl ShapeName {
    /// The word used in labels and prompts.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Box => "box",
            Self::Cylinder => "cylinder",
        }
    }

    /// Parse a shape word (box, cube, block, square, crate; cylinder, post, pillar, column, barrel, can).
    pub fn parse(word: &str) -> Option<Self> {
        Some(match word {
            "box" | "boxes" | "cube" | "cubes" | "block" | "blocks" | "square" | "squares" | "crate" | "crates" => Self::Box,
            "cylinder" | "cylinders" | "post" | "posts" | "pillar" | "pillars" | "column" | "columns" | "barrel"
            | "barrels" | "can" | "cans" | "pole" | "poles" => Self::Cylinder,
            _ => return None,
        })
    }
}

/// Smallest [`Blob::flat_bottom_fraction`] of a box (measured on the shipped examples: boxes
/// 0.72–0.95, cylinders 0.22–0.52).
pub const BOX_MIN_FLAT_FRACTION: f64 = 0.62;
/// Rows above the lowest that still count as the flat bottom, px (at least 2 % of the blob height).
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
}

impl Default for SegmentConfig {
    fn default() -> Self {
        Self { min_saturation: 0.45, min_value: 0.18, min_area_px: 150, exclude_px: Vec::new() }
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

const NONE: u8 = u8::MAX;

/// Colour class of each pixel (`u8::MAX` for none), honouring the exclusions.
fn classify(img: &RgbImage, cfg: &SegmentConfig) -> Vec<u8> {
    let (w, h) = img.dimensions();
    let mut out = vec![NONE; w as usize * h as usize];
    for (x, y, p) in img.enumerate_pixels() {
        let (fx, fy) = (f64::from(x), f64::from(y));
        if cfg.exclude_px.iter().any(|b| fx >= b[0] && fx < b[2] && fy >= b[1] && fy < b[3]) {
            continue;
        }
        let (hue, s, v) = hsv(p.0);
        if s >= cfg.min_saturation && v >= cfg.min_value {
            let c = ColourName::from_hue_deg(hue);
            let idx = ColourName::ALL.iter().position(|&k| k == c).unwrap_or(0);
            out[(y * w + x) as usize] = idx as u8;
        }
    }
    out
}

/// Segment an image into coloured blobs, largest first.
pub fn segment(img: &RgbImage, cfg: &SegmentConfig) -> Vec<Blob> {
    let (w, h) = img.dimensions();
    let class = classify(img, cfg);
    let mut seen = vec![false; class.len()];
    let mut blobs = Vec::new();
    let mut stack = Vec::new();
    for start in 0..class.len() {
        if seen[start] || class[start] == NONE {
            continue;
        }
        let c = class[start];
        let mut pixels = Vec::new();
        seen[start] = true;
        stack.push(start as u32);
        while let Some(i) = stack.pop() {
            pixels.push(i);
            let (x, y) = (i % w, i / w);
            let mut visit = |j: u32| {
                let j = j as usize;
                if !seen[j] && class[j] == c {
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
        if pixels.len() < cfg.min_area_px {
            continue;
        }
        blobs.push(make_blob(ColourName::ALL[usize::from(c)], pixels, w));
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
    Blob { colour, area_px: pixels.len(), bbox_px: [x0, y0, x1, y1], centroid_px: [sx / n, sy / n], top_px: top, bottom_px: bottom, pixels }
}

/// Least-squares line fit `y = a + b x`; returns (a, b, sum of squared residuals).
fn line_fit(pts: &[(f64, f64)]) -> (f64, f64, f64) {
    let n = pts.len() as f64;
    if pts.len() < 2 {
        return (pts.first().map_or(0.0, |p| p.1), 0.0, 0.0);
    }
    let (mx, my) = (pts.iter().map(|p| p.0).sum::<f64>() / n, pts.iter().map(|p| p.1).sum::<f64>() / n);
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let b = if sxx > 0.0 { sxy / sxx } else { 0.0 };
    let a = my - b * mx;
    let sse = pts.iter().map(|p| (p.1 - a - b * p.0).powi(2)).sum();
    (a, b, sse)
}

/// The best fit of an outline by two straight segments.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TwoSegmentFit {
    /// RMS residual, px.
    pub rms_px: f64,
    /// Index of the first point of the second segment.
    pub split: usize,
    /// First segment `(a, b)` of `y = a + b x`.
    pub first: (f64, f64),
    /// Second segment.
    pub second: (f64, f64),
}

/// Fit an outline (points `(x, y)` sorted by x) with two straight segments of at least 3 points.
pub fn two_segment_fit(pts: &[(f64, f64)]) -> TwoSegmentFit {
    let n = pts.len();
    let (a, b, sse) = line_fit(pts);
    let mut best = TwoSegmentFit { rms_px: (sse / n.max(1) as f64).sqrt(), split: n, first: (a, b), second: (a, b) };
    if n < 6 {
        return best;
    }
    for k in 3..=n - 3 {
        let (a1, b1, e1) = line_fit(&pts[..k]);
        let (a2, b2, e2) = line_fit(&pts[k..]);
        let rms = ((e1 + e2) / n as f64).sqrt();
        if rms < best.rms_px {
            best = TwoSegmentFit { rms_px: rms, split: k, first: (a1, b1), second: (a2, b2) };
        }
    }
    best
}

fn outline(blob: &Blob, bottom: bool) -> Vec<(f64, f64)> {
    let prof = if bottom { &blob.bottom_px } else { &blob.top_px };
    let n = prof.len();
    // Drop the outermost 4 % of columns at each end (anti-aliasing, silhouette tips).
    let trim = (n as f64 * 0.04).ceil() as usize;
    prof.iter()
        .enumerate()
        .skip(trim)
        .take(n.saturating_sub(2 * trim))
        .filter_map(|(k, y)| y.map(|y| (f64::from(blob.bbox_px[0]) + k as f64, f64::from(y))))
        .collect()
}

impl Blob {
    /// The fraction of the blob's columns whose bottom lies within [`FLAT_TOLERANCE_PX`] of the
    /// lowest row: a box's flat front edge spans most columns, a cylinder's elliptical base
    /// touches the lowest row only near its middle.
    pub fn flat_bottom_fraction(&self) -> f64 {
        let rows: Vec<u32> = self.bottom_px.iter().flatten().copied().collect();
        let Some(&lowest) = rows.iter().max() else { return 0.0 };
        let tol = FLAT_TOLERANCE_PX.max(0.02 * f64::from(self.bbox_px[3] - self.bbox_px[1]));
        rows.iter().filter(|&&y| f64::from(lowest - y) <= tol).count() as f64 / rows.len() as f64
    }

    /// Box if the outlines are straight, cylinder if they are curved.
    pub fn shape(&self) -> ShapeName {
        if self.flat_bottom_fraction() >= BOX_MIN_FLAT_FRACTION {
            ShapeName::Box
        } else {
            ShapeName::Cylinder
        }
    }
}

/// An object's footprint on the ground, plan frame, m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ObstacleShape {
    /// A disc (cylinders).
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
        /// Half extent along its own x (depth, away from the camera), m.
        half_depth_m: f64,
        /// Half extent along its own y (the front edge), m.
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
    /// The footprint on the ground.
    pub footprint: ObstacleShape,
    /// Estimated height, m.
    pub height_m: f64,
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

fn ground(camera: &Camera, plan: &GroundPlane, x: f64, y: f64) -> Result<[f64; 2], PlanFrameError> {
    let g = plan.ground_from_pixel(camera, &Point2::new(x, y))?;
    Ok([g.x, g.y])
}

/// Place one blob on the ground.
pub fn ground_object(blob: &Blob, camera: &Camera, plan: &GroundPlane) -> Result<GroundObject, SceneError> {
    let shape = blob.shape();
    let label = format!("{} {}", blob.colour.as_str(), shape.as_str());
    let err = |source| SceneError::OffGround { label: label.clone(), bbox_px: blob.bbox_px, source };
    let bottom = outline(blob, true);
    let [bx0, by0, bx1, by1] = blob.bbox_px.map(f64::from);
    // The lowest outline point: the front of the object on the floor (pixel centre at +0.5).
    let y_max = by1 - 0.5;
    let (front_mid, front_dir, width_m) = match shape {
        ShapeName::Box => {
            let fit = two_segment_fit(&bottom);
            // The front edge: the longer of the two bottom segments.
            let (seg, (a, b)) = if fit.split * 2 >= bottom.len() {
                (&bottom[..fit.split.min(bottom.len())], fit.first)
            } else {
                (&bottom[fit.split..], fit.second)
            };
            let (xa, xb) = (seg.first().map_or(bx0, |p| p.0), seg.last().map_or(bx1, |p| p.0 + 1.0));
            let ga = ground(camera, plan, xa, a + b * xa + 0.5).map_err(err)?;
            let gb = ground(camera, plan, xb, a + b * xb + 0.5).map_err(err)?;
            let e = Vector2::new(gb[0] - ga[0], gb[1] - ga[1]);
            let mid = [(ga[0] + gb[0]) / 2.0, (ga[1] + gb[1]) / 2.0];
            // Normal of the front edge pointing away from the camera (the camera is at the origin).
            let mut n = Vector2::new(-e.y, e.x).normalize();
            if n.dot(&Vector2::new(mid[0], mid[1])) < 0.0 {
                n = -n;
            }
            (mid, n, e.norm())
        }
        ShapeName::Cylinder => {
            // Nearest point: the lowest outline column; diameter: the silhouette's width there.
            let (xf, _) = bottom.iter().copied().fold((bx0, -1.0), |acc, p| if p.1 > acc.1 { p } else { acc });
            let front = ground(camera, plan, xf + 0.5, y_max + 0.5).map_err(err)?;
            let gl = ground(camera, plan, bx0, y_max).map_err(err)?;
            let gr = ground(camera, plan, bx1, y_max).map_err(err)?;
            let d = (gr[0] - gl[0]).hypot(gr[1] - gl[1]);
            let n = Vector2::new(front[0], front[1]).normalize();
            (front, n, d)
        }
    };
    let half = width_m / 2.0;
    let centre = [front_mid[0] + front_dir.x * half, front_mid[1] + front_dir.y * half];
    let footprint = match shape {
        ShapeName::Box => ObstacleShape::Rect {
            centre,
            half_depth_m: half,
            half_width_m: half,
            yaw_rad: front_dir.y.atan2(front_dir.x),
        },
        ShapeName::Cylinder => ObstacleShape::Disc { centre, radius_m: half },
    };
    // Height: the back-top edge at `centre + half · dir` projects onto the blob's top row.
    let back = Point3::new(centre[0] + front_dir.x * half, centre[1] + front_dir.y * half, 0.0);
    let top_row = by0;
    let (mut lo, mut hi) = (0.0_f64, 5.0_f64);
    for _ in 0..50 {
        let mid = (lo + hi) / 2.0;
        let v = plan.pixel_from_plan(camera, &Point3::new(back.x, back.y, mid)).map(|p| p.y).unwrap_or(f64::NEG_INFINITY);
        if v > top_row {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let image_px = plan
        .pixel_from_ground(camera, centre[0], centre[1])
        .map(|p| [p.x, p.y])
        .unwrap_or([(bx0 + bx1) / 2.0, y_max]);
    Ok(GroundObject {
        label,
        colour: blob.colour,
        shape,
        bbox_px: [bx0, by0, bx1, by1],
        image_px,
        footprint,
        height_m: (lo + hi) / 2.0,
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
    }

    #[test]
    fn squares_and_discs_are_told_apart_and_counted() {
        // A 40x40 square and a disc of radius 25 on grey.
        let mut img = RgbImage::from_pixel(200, 100, image::Rgb([128, 128, 128]));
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
        let blobs = segment(&img, &SegmentConfig::default());
        assert_eq!(blobs.len(), 2);
        let red = blobs.iter().find(|b| b.colour == ColourName::Red).unwrap();
        assert_eq!((red.area_px, red.bbox_px), (1600, [20, 30, 60, 70]));
        assert_eq!(red.shape(), ShapeName::Box);
        let blue = blobs.iter().find(|b| b.colour == ColourName::Blue).unwrap();
        assert_eq!(blue.shape(), ShapeName::Cylinder, "flat {}", blue.flat_bottom_fraction());
        // Excluding the square's region removes it.
        let cfg = SegmentConfig { exclude_px: vec![[0.0, 0.0, 100.0, 100.0]], ..SegmentConfig::default() };
        assert_eq!(segment(&img, &cfg).len(), 1);
    }

    #[test]
    fn footprint_distances() {
        let d = ObstacleShape::Disc { centre: [1.0, 0.0], radius_m: 0.5 };
        assert!((d.distance([3.0, 0.0]) - 1.5).abs() < 1e-12);
        let r = ObstacleShape::Rect { centre: [0.0, 0.0], half_depth_m: 1.0, half_width_m: 0.5, yaw_rad: std::f64::consts::FRAC_PI_2 };
        assert!((r.distance([0.0, 2.0]) - 1.0).abs() < 1e-12);
        assert!((r.distance([1.5, 0.0]) - 1.0).abs() < 1e-12);
        assert!((r.distance([0.0, 0.0]) + 0.5).abs() < 1e-12);
    }
}
