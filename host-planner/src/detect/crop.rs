//! Detect, then track: after a confident detection, the next frame is searched in a square crop
//! around the box predicted from the track, at a higher resolution than the whole-frame pass (more
//! pixels on a small robot, fewer on the background); the whole frame is searched again when the
//! crop finds no robot that fits the track.
//!
//! In: per frame, the frame's size and what the detector found in the crop or the whole frame
//! (frame pixels). Out: a [`Search`] for the next frame (the crop [`Region`] and its network input
//! size, or the whole frame at its usual size where there is no track or a crop would cost as much, and
//! then — where that found no robot — the whole frame at a larger input) and, for every frame, the detections to hand on to
//! [`super::track::track_robot`], with a box of the other robot class that fits the track
//! relabelled as the robot (the robot file says what the robot is; the detector only confuses the
//! two classes' looks) and counted.
//!
//! Pure state, no inference: [`crate::pipeline::observe`] runs the detector on what [`CropTracker::next`]
//! asks for and feeds the result to [`CropTracker::update`].
//!
//! Motion gate: the robot's centre is predicted from the last two accepted boxes (constant
//! velocity in pixels per frame); a candidate is accepted if its centre is within
//! `max_jump_diag * diagonal * k` px of the prediction (`k` frames since the last accepted box)
//! and its diagonal within a factor `max_scale^k` of the last one — the gate of
//! [`super::track`], so a box the crop accepts is one the track accepts.

use super::{BoxXyxy, Detection};

/// Crop-tracking settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CropConfig {
    /// Score a whole-frame detection needs to start a track.
    pub start_score: f32,
    /// Score a detection in the crop needs to be kept.
    pub min_score: f32,
    /// The crop's side over the predicted box's longer side.
    pub context: f32,
    /// The smallest network input side for a crop, px (a multiple of the model's stride).
    pub input_px: u32,
    /// The crop's resolution over the whole-frame pass's. 1 (the default) keeps the scale the
    /// model sees the robot at, and with it the boxes the robot's shape model was fitted to
    /// (on the quadruped demo, crops at 1.25–2.5× gave boxes 5–18 px off that shape); the
    /// crop then saves the background's pixels, not adds the robot's. Where the crop's input
    /// costs as many pixels as the whole frame's, the whole frame is searched instead.
    pub min_gain: f32,
    /// The input's longer side for the acquisition pass, px: the whole frame again at a larger
    /// size where the usual pass found no robot and there is no track (0: none).
    pub acquire_input_px: u32,
    /// Largest centre jump per frame, in diagonals of the last box.
    pub max_jump_diag: f32,
    /// Largest diagonal change per frame (> 1).
    pub max_scale: f32,
    /// Frames without an accepted box after which the track is dropped.
    pub max_lost_frames: usize,
}

impl Default for CropConfig {
    /// Start at score 0.5, keep ≥ 0.25, a crop 3× the box at the whole frame's resolution with an
    /// input of at least 128×128; acquisition at 640 after a miss; the tracker's gate
    /// (½ diagonal per frame, ×1.5 size per frame); the track dropped after 8 frames.
    fn default() -> Self {
        Self {
            start_score: 0.5,
            min_score: 0.25,
            context: 3.0,
            input_px: 128,
            min_gain: 1.0,
            acquire_input_px: 640,
            max_jump_diag: 0.5,
            max_scale: 1.5,
            max_lost_frames: 8,
        }
    }
}

/// A rectangle of a frame, whole pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Region {
    /// Left column.
    pub x: u32,
    /// Top row.
    pub y: u32,
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
}

impl Region {
    /// Whether a box touches the region's border where that border is not the frame's
    /// (the robot may reach out of the crop), within `margin` px.
    pub fn cuts(&self, b: &BoxXyxy, frame_w: u32, frame_h: u32, margin: f32) -> bool {
        let (x0, y0) = (self.x as f32, self.y as f32);
        let (x1, y1) = ((self.x + self.width) as f32, (self.y + self.height) as f32);
        (self.x > 0 && b.x0 <= x0 + margin)
            || (self.y > 0 && b.y0 <= y0 + margin)
            || (self.x + self.width < frame_w && b.x1 >= x1 - margin)
            || (self.y + self.height < frame_h && b.y1 >= y1 - margin)
    }
}

/// Where to look for the robot in the next frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Search {
    /// A crop, run at `input_px` × `input_px` (a square crop) through the network.
    Crop {
        /// The crop.
        region: Region,
        /// The network input's side, px.
        input_px: u32,
    },
    /// The whole frame at the detector's usual input size.
    Whole,
    /// The whole frame with the input's longer side at `input_px` (no track, and the usual pass
    /// found no robot).
    Acquire {
        /// The input's longer side, px.
        input_px: u32,
    },
}

/// How the frames were searched, for the report.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct CropStats {
    /// Frames whose robot came from a crop.
    pub crop_frames: usize,
    /// Crops that found no robot fitting the track (the whole frame was searched after).
    pub crop_misses: usize,
    /// Whole-frame passes at the usual size.
    pub whole_frame_passes: usize,
    /// Whole-frame passes at the acquisition size.
    pub acquire_passes: usize,
    /// Frames where a box of the other robot class fitted the track and was taken as the robot.
    pub relabelled: usize,
}

/// The tracker's state across frames (see the module doc).
#[derive(Debug, Clone)]
pub struct CropTracker {
    cfg: CropConfig,
    classes: Vec<String>,
    /// The last two accepted boxes, `(frame, box)`, latest last.
    last: Vec<(usize, BoxXyxy)>,
    /// Counts.
    pub stats: CropStats,
}

impl CropTracker {
    /// A tracker of the robot classes `classes` (the robot file's kind).
    pub fn new(cfg: CropConfig, classes: Vec<String>) -> Self {
        Self { cfg, classes, last: Vec::new(), stats: CropStats::default() }
    }

    /// The predicted box of frame `f` and the frames since the last accepted box, if tracking.
    fn predict(&self, f: usize) -> Option<(BoxXyxy, usize)> {
        let &(lf, lb) = self.last.last()?;
        let k = f.checked_sub(lf)?;
        if k == 0 || k > self.cfg.max_lost_frames {
            return None;
        }
        let (vx, vy) = match self.last.as_slice() {
            [(pf, pb), (lf, lb)] if pf < lf => {
                let dt = (lf - pf) as f32;
                let ((px, py), (lx, ly)) = (pb.center(), lb.center());
                ((lx - px) / dt, (ly - py) / dt)
            }
            _ => (0.0, 0.0),
        };
        let (dx, dy) = (vx * k as f32, vy * k as f32);
        Some((BoxXyxy { x0: lb.x0 + dx, y0: lb.y0 + dy, x1: lb.x1 + dx, y1: lb.y1 + dy }, k))
    }

    /// Where to search frame `f` of a `frame_w` × `frame_h` video whose whole-frame pass runs at
    /// `whole_scale` input pixels per frame pixel; `can_resize` says whether the model takes
    /// other input sizes (a fixed-size model gets crops and whole frames at its own size).
    pub fn next(&self, f: usize, frame_w: u32, frame_h: u32, whole_scale: f32, can_resize: bool) -> Search {
        let Some((pred, k)) = self.predict(f) else { return Search::Whole };
        let grow = 1.0 + self.cfg.max_jump_diag * (k as f32 - 1.0);
        let context = pred.width().max(pred.height()) * self.cfg.context * grow;
        // The crop at `min_gain` times the whole frame's resolution, its input at least
        // `input_px` (more context around a small robot), in whole multiples of 32 px.
        let scale = whole_scale * self.cfg.min_gain;
        let input_px = self.cfg.input_px.max((context * scale / 32.0).ceil() as u32 * 32);
        let side = ((input_px as f32 / scale).round() as u32).clamp(1, frame_w.min(frame_h));
        let whole_px = whole_scale * frame_w as f32 * whole_scale * frame_h as f32;
        // A crop that costs as much as the whole frame gains nothing.
        if !can_resize || (input_px * input_px) as f32 >= whole_px {
            return Search::Whole;
        }
        let (cx, cy) = pred.center();
        let place = |c: f32, len: u32| -> u32 { (c - side as f32 / 2.0).round().clamp(0.0, (len - side) as f32) as u32 };
        Search::Crop { region: Region { x: place(cx, frame_w), y: place(cy, frame_h), width: side, height: side }, input_px }
    }

    /// Whether frame `f` has a track to search a crop of (else a whole-frame pass that finds no
    /// robot is followed by [`Search::Acquire`] where the model takes other sizes).
    pub fn tracking(&self, f: usize) -> bool {
        self.predict(f).is_some()
    }

    /// The acquisition pass's input size, if any.
    pub fn acquire_input_px(&self) -> Option<u32> {
        (self.cfg.acquire_input_px > 0).then_some(self.cfg.acquire_input_px)
    }

    fn fits(&self, f: usize, d: &Detection) -> bool {
        let Some((pred, k)) = self.predict(f) else { return true };
        let ((ex, ey), (cx, cy)) = (pred.center(), d.bbox.center());
        let diag = pred.diagonal().max(1.0);
        let smax = self.cfg.max_scale.powi(k as i32);
        let ratio = d.bbox.diagonal().max(1e-3) / diag;
        (cx - ex).hypot(cy - ey) <= self.cfg.max_jump_diag * diag * k as f32 && ratio <= smax && ratio >= 1.0 / smax
    }

    /// The robot among `dets` (frame pixels) of frame `f` searched as `search` in `region` (for
    /// a crop): `Some(detections)` to keep for the frame — a box of the other robot class that
    /// fits the track relabelled as the robot — or `None` when a crop found no robot that fits
    /// (search the whole frame next, then call again with [`Search::Whole`]).
    pub fn update(&mut self, f: usize, search: Search, mut dets: Vec<Detection>, frame_w: u32, frame_h: u32) -> Option<Vec<Detection>> {
        let tracking = self.predict(f).is_some();
        let is_robot = |d: &Detection, classes: &[String]| classes.contains(&d.class_name);
        // The best robot-class box that fits; failing that, a box of another class that fits.
        let pick = |me: &Self, dets: &[Detection], own: bool, min: f32| -> Option<usize> {
            dets.iter()
                .enumerate()
                .filter(|(_, d)| d.score >= min && is_robot(d, &me.classes) == own && me.fits(f, d))
                .filter(|(_, d)| match search {
                    Search::Crop { region, .. } => !region.cuts(&d.bbox, frame_w, frame_h, 1.0),
                    _ => true,
                })
                .max_by(|a, b| a.1.score.total_cmp(&b.1.score))
                .map(|(i, _)| i)
        };
        let min = if tracking { self.cfg.min_score } else { self.cfg.start_score };
        let mut chosen = pick(self, &dets, true, min);
        if chosen.is_none() && tracking && let Some(i) = pick(self, &dets, false, min) {
            // The robot file says which robot this is: a box of the other robot class on the
            // track is the robot seen as the other class.
            if let Some(class) = self.classes.first() {
                dets[i].class_name = class.clone();
                self.stats.relabelled += 1;
                chosen = Some(i);
            }
        }
        match search {
            Search::Whole => self.stats.whole_frame_passes += 1,
            Search::Acquire { .. } => self.stats.acquire_passes += 1,
            Search::Crop { .. } => {}
        }
        match chosen {
            Some(i) => {
                let b = dets[i].bbox;
                self.last.push((f, b));
                if self.last.len() > 2 {
                    self.last.remove(0);
                }
                if matches!(search, Search::Crop { .. }) {
                    self.stats.crop_frames += 1;
                }
                Some(dets)
            }
            None if matches!(search, Search::Crop { .. }) => {
                self.stats.crop_misses += 1;
                None
            }
            // Lower-scored robot boxes stay for the track to judge (it has its own gate).
            None => Some(dets),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn det(class: &str, score: f32, x0: f32, y0: f32, x1: f32, y1: f32) -> Detection {
        Detection { class_id: 0, class_name: class.to_string(), score, bbox: BoxXyxy { x0, y0, x1, y1 } }
    }

    fn tracker() -> CropTracker {
        CropTracker::new(CropConfig::default(), vec!["ugv".to_string()])
    }

    #[test]
    fn crops_around_the_predicted_box_once_tracking() {
        let mut t = tracker();
        assert_eq!(t.next(0, 1280, 704, 0.25, true), Search::Whole);
        assert!(!t.tracking(0));
        // A weak box does not start a track.
        assert!(t.update(0, Search::Whole, vec![det("ugv", 0.3, 600.0, 300.0, 640.0, 330.0)], 1280, 704).is_some());
        assert!(!t.tracking(1));
        t.update(1, Search::Whole, vec![det("ugv", 0.9, 600.0, 300.0, 640.0, 330.0)], 1280, 704);
        t.update(2, Search::Whole, vec![det("ugv", 0.9, 610.0, 300.0, 650.0, 330.0)], 1280, 704);
        // Predicted at 620..660 (10 px/frame): the 128 px input at 0.25 px/px is a 512 px crop
        // centred on (640, 315), shifted to stay in the frame.
        match t.next(3, 1280, 704, 0.25, true) {
            Search::Crop { region, input_px } => {
                assert_eq!(input_px, 128);
                assert_eq!((region.width, region.height), (512, 512));
                assert_eq!((region.x, region.y), (384, 59));
            }
            other => panic!("expected a crop, got {other:?}"),
        }
        // A fixed-size model, or a crop that would cost the whole frame's pixels: the whole frame.
        assert_eq!(t.next(3, 1280, 704, 0.25, false), Search::Whole);
        assert_eq!(t.next(3, 160, 120, 0.5, true), Search::Whole);
        // A sharper pass (0.5 px/px): 3 x 40 px of context need 64 px, so the 128 px minimum.
        match t.next(3, 1280, 704, 0.5, true) {
            Search::Crop { region, input_px } => assert_eq!((input_px, region.width), (128, 256)),
            other => panic!("expected a crop, got {other:?}"),
        }
    }

    #[test]
    fn gate_rejects_a_jump_and_the_other_class_on_the_track_is_the_robot() {
        let mut t = tracker();
        t.update(0, Search::Whole, vec![det("ugv", 0.9, 600.0, 300.0, 640.0, 330.0)], 1280, 704);
        let crop = t.next(1, 1280, 704, 0.25, true);
        // Far from the prediction: a miss.
        assert_eq!(t.update(1, crop, vec![det("ugv", 0.9, 900.0, 300.0, 940.0, 330.0)], 1280, 704), None);
        assert_eq!(t.stats.crop_misses, 1);
        // On the track but labelled quadruped: taken as the robot, relabelled.
        let crop = t.next(1, 1280, 704, 0.25, true);
        let kept = t.update(1, crop, vec![det("quadruped", 0.6, 602.0, 301.0, 642.0, 331.0)], 1280, 704).unwrap();
        assert_eq!(kept[0].class_name, "ugv");
        assert_eq!((t.stats.relabelled, t.stats.crop_frames), (1, 1));
        // Without a track the other class is left alone (the wrong-kind check needs it).
        let mut fresh = tracker();
        let kept = fresh.update(0, Search::Whole, vec![det("quadruped", 0.9, 600.0, 300.0, 640.0, 330.0)], 1280, 704).unwrap();
        assert_eq!(kept[0].class_name, "quadruped");
    }

    #[test]
    fn a_box_cut_by_the_crop_is_a_miss_and_the_track_is_dropped_after_max_lost() {
        let mut t = tracker();
        t.update(0, Search::Whole, vec![det("ugv", 0.9, 600.0, 300.0, 640.0, 330.0)], 1280, 704);
        let Search::Crop { region, .. } = t.next(1, 1280, 704, 0.25, true) else { panic!("expected a crop") };
        let edge = region.x as f32;
        let cut = det("ugv", 0.9, edge, 300.0, edge + 40.0, 330.0);
        assert_eq!(t.update(1, Search::Crop { region, input_px: 160 }, vec![cut], 1280, 704), None);
        assert!(matches!(t.next(3, 1280, 704, 0.25, true), Search::Crop { .. }));
        assert_eq!(t.next(9, 1280, 704, 0.25, true), Search::Whole);
        assert!(!t.tracking(9));
    }
}
