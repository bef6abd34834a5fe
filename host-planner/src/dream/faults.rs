//! The built-in dreamer's fault modes: the failures a world model makes, drawn on purpose so
//! that the dream check ([`crate::verify`]) can be tested against each.
//!
//! * In: the planned [`DreamMotion`] (one pose per frame, plan frame, m, s, rad), the frame
//!   index, the seed. Out: the motion as the faulty dream shows it, and per frame what the
//!   renderer does differently (draw the robot or not, its size, a wobble of the background).
//!
//! | fault (`--dreamer-opt fault=…`) | what the video shows | the check meant to catch it |
//! |---|---|---|
//! | `stop-short` | the robot stops after 40 % of its way | `ends_at_goal` |
//! | `wrong-object` | it drives to another object than the target | `ends_at_goal` |
//! | `through-obstacle` | it drives straight to the goal, through whatever is in the way | `no_collision` |
//! | `teleport` | it jumps 0.8 m sideways for the middle third of the clip and back | `teleport` |
//! | `grow` | it grows steadily to 1.7 × its size by mid-clip, and stays so | `apparent_size` |
//! | `shake` | the background wobbles non-rigidly (rows shift by a few px, a new phase each frame) | `scene_still` |
//! | `vanish` | it is not drawn for 35–65 % of the clip | `longest_gap` |
//! | `slide` | an object other than the target (else the target) slides sideways by 1.5 × its width over the clip | `static_objects` |
//!
//! `fault-seeds=0,1` applies the fault only to dreams with those seeds (`plan --dreams N`
//! dreams candidate k with seed + k), so a test can make the first dreams bad and a later one good.

use crate::offline::motion::TimedPose;
use crate::offline::motion::timing::DreamMotion;

/// A fault mode; see the [module docs](self).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DreamFault {
    /// Stops after 40 % of the way.
    StopShort,
    /// Drives to another object.
    WrongObject,
    /// Drives straight through obstacles.
    ThroughObstacle,
    /// Jumps sideways and back.
    Teleport,
    /// Grows along the clip.
    Grow,
    /// The background wobbles.
    Shake,
    /// Vanishes for a while.
    Vanish,
    /// An object slides away.
    Slide,
}

impl DreamFault {
    /// Every fault, in the table's order.
    pub const ALL: [DreamFault; 8] =
        [Self::StopShort, Self::WrongObject, Self::ThroughObstacle, Self::Teleport, Self::Grow, Self::Shake, Self::Vanish, Self::Slide];

    /// Its option value.
    pub fn name(self) -> &'static str {
        match self {
            Self::StopShort => "stop-short",
            Self::WrongObject => "wrong-object",
            Self::ThroughObstacle => "through-obstacle",
            Self::Teleport => "teleport",
            Self::Grow => "grow",
            Self::Shake => "shake",
            Self::Vanish => "vanish",
            Self::Slide => "slide",
        }
    }

    /// From its option value.
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|f| f.name() == s)
    }
}

/// The fault and the seeds it applies to (`None`: all).
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct FaultPlan {
    /// The fault, if any.
    pub fault: Option<DreamFault>,
    /// The seeds it applies to.
    pub seeds: Option<Vec<u64>>,
}

impl FaultPlan {
    /// The fault for a dream with `seed`.
    pub fn for_seed(&self, seed: u64) -> Option<DreamFault> {
        self.fault.filter(|_| self.seeds.as_ref().is_none_or(|s| s.contains(&seed)))
    }
}

/// Reshapes the per-frame poses for a motion fault (the others leave them alone).
pub fn apply_to_motion(fault: DreamFault, motion: &mut DreamMotion) {
    let n = motion.frames.len();
    if n < 3 {
        return;
    }
    match fault {
        DreamFault::StopShort => {
            // The frame at which 40 % of the way is done, then hold.
            let total: f64 = motion.frames.windows(2).map(|w| (w[1].x - w[0].x).hypot(w[1].y - w[0].y)).sum();
            let mut done = 0.0;
            let mut stop = n - 1;
            for i in 1..n {
                done += (motion.frames[i].x - motion.frames[i - 1].x).hypot(motion.frames[i].y - motion.frames[i - 1].y);
                if done >= 0.4 * total {
                    stop = i;
                    break;
                }
            }
            let held = motion.frames[stop];
            for p in &mut motion.frames[stop..] {
                *p = TimedPose { t: p.t, ..held };
            }
        }
        DreamFault::ThroughObstacle => {
            // The same timing along the straight line to the same end.
            let (a, b) = (motion.frames[0], motion.frames[n - 1]);
            let mut along = vec![0.0; n];
            for i in 1..n {
                along[i] = along[i - 1] + (motion.frames[i].x - motion.frames[i - 1].x).hypot(motion.frames[i].y - motion.frames[i - 1].y);
            }
            let total = along[n - 1].max(1e-9);
            let yaw = (b.y - a.y).atan2(b.x - a.x);
            for (p, s) in motion.frames.iter_mut().zip(along) {
                let f = s / total;
                *p = TimedPose { t: p.t, x: a.x + f * (b.x - a.x), y: a.y + f * (b.y - a.y), yaw };
            }
        }
        DreamFault::Teleport => {
            let (from, to) = (n / 3, 2 * n / 3);
            for p in &mut motion.frames[from..to] {
                p.x -= 0.8 * p.yaw.sin();
                p.y += 0.8 * p.yaw.cos();
            }
        }
        DreamFault::WrongObject | DreamFault::Grow | DreamFault::Shake | DreamFault::Vanish | DreamFault::Slide => {}
    }
}

/// Whether the robot is drawn in frame `i` of `n`.
pub fn draws_robot(fault: Option<DreamFault>, i: usize, n: usize) -> bool {
    !(fault == Some(DreamFault::Vanish) && i * 100 >= n * 35 && i * 100 < n * 65)
}

/// The robot's drawn size factor in frame `i` of `n`.
pub fn size_factor(fault: Option<DreamFault>, i: usize, n: usize) -> f64 {
    if fault == Some(DreamFault::Grow) { 1.0 + 0.7 * (2.0 * i as f64 / (n.max(2) - 1) as f64).min(1.0) } else { 1.0 }
}

/// The `slide` fault's sideways offset of the sliding object in frame `i` of `n`, in units of
/// its image width (0 at the start, 1.5 at the end; it moves away from the image centre).
pub fn slide_fraction(i: usize, n: usize) -> f64 {
    1.5 * i as f64 / (n.max(2) - 1) as f64
}

/// Scales an image box `[u0, v0, u1, v1]` by `s` about its bottom centre (the ground contact).
pub fn scale_box(b: [f64; 4], s: f64) -> [f64; 4] {
    let cx = 0.5 * (b[0] + b[2]);
    let (w, h) = (s * (b[2] - b[0]), s * (b[3] - b[1]));
    [cx - 0.5 * w, b[3] - h, cx + 0.5 * w, b[3]]
}

/// The `shake` wobble: each row of the frame shifted by `amplitude · sin(2π y / 90 px + phase)`.
pub fn wobble(img: &image::RgbImage, amplitude_px: f64, phase: f64) -> image::RgbImage {
    let (w, h) = img.dimensions();
    let mut out = image::RgbImage::new(w, h);
    for y in 0..h {
        let dx = amplitude_px * (2.0 * std::f64::consts::PI * f64::from(y) / 90.0 + phase).sin();
        for x in 0..w {
            let sx = (f64::from(x) - dx).round().clamp(0.0, f64::from(w - 1)) as u32;
            out.put_pixel(x, y, *img.get_pixel(sx, y));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn straight() -> DreamMotion {
        let frames: Vec<TimedPose> = (0..20).map(|i| TimedPose { t: f64::from(i) * 0.1, x: 0.1 * f64::from(i), y: 0.0, yaw: 0.0 }).collect();
        DreamMotion { path: vec![], trajectory: frames.clone(), frames, obstacles: vec![], goal: [1.9, 0.0], completes_in_video: true }
    }

    #[test]
    fn motion_faults_reshape_the_frames() {
        let mut m = straight();
        apply_to_motion(DreamFault::StopShort, &mut m);
        assert!((m.frames[19].x - 0.8).abs() < 0.11, "{:?}", m.frames[19]);
        let mut m = straight();
        apply_to_motion(DreamFault::Teleport, &mut m);
        assert!((m.frames[10].y - 0.8).abs() < 1e-9 && m.frames[19].y.abs() < 1e-9);
        assert!(draws_robot(Some(DreamFault::Vanish), 0, 100) && !draws_robot(Some(DreamFault::Vanish), 50, 100));
        assert!((size_factor(Some(DreamFault::Grow), 99, 100) - 1.7).abs() < 1e-9);
        assert!((size_factor(Some(DreamFault::Grow), 25, 101) - 1.35).abs() < 1e-9);
        assert_eq!(scale_box([0.0, 0.0, 10.0, 10.0], 2.0), [-5.0, -10.0, 15.0, 10.0]);
        let plan = FaultPlan { fault: Some(DreamFault::Grow), seeds: Some(vec![0, 1]) };
        assert_eq!((plan.for_seed(1), plan.for_seed(2)), (Some(DreamFault::Grow), None));
        assert_eq!(DreamFault::from_name("through-obstacle"), Some(DreamFault::ThroughObstacle));
    }
}
