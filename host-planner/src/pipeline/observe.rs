//! Stage 1 of the extraction, detect + camera motion: every frame of the video is decoded once,
//! the robot's boxes come from the detector (or a box file), and the camera's pose comes from
//! tracked ground features ([`crate::camera_motion`]), with the robot's boxes masked out. With
//! the detector, a frame is searched where [`crate::detect::crop`] says: a crop around the
//! robot's predicted box once it is tracked, the whole frame when the crop misses or there is no
//! track.
//!
//! In: the checked inputs ([`Inputs::check`]: the video's size matches the camera file; the
//! first frame's camera and plan frame; the robot's body box and detector classes; the ground
//! truth when given) and the [`DetectionSource`]. Out: [`Observed`] — per frame, the detections
//! (pixels of that frame) and the camera pose (`camera_from_plan`, m), and the first frame's
//! RGB for the overlay.

use std::collections::BTreeMap;

use super::extract::{ExtractRequest, Timer};
use super::{read_boxes_csv, read_truth_csv, resolve_model, to_bbox, DetectionSource, PipelineError};
use crate::camera_motion::{CameraMotionEstimator, CameraPoseEstimate};
use crate::detect::crop::{CropStats, CropTracker, Search};
use crate::detect::track::classes_for_kind;
use crate::detect::{Detection, Detector};
use crate::geometry::camera::Camera;
use crate::geometry::ground_pose::{BodyBox, BoundingBox};
use crate::geometry::plan_frame::GroundPlane;
use crate::video::{self, VideoInfo};

/// Frames the detector thread runs ahead of the camera motion.
const DETECT_AHEAD: usize = 2;

/// A decoded frame and its boxes, from the detector thread.
struct Detected {
    frame: video::Frame,
    dets: Vec<Detection>,
    decode_s: f64,
    detect_s: f64,
}

/// Detections below this score are not masked out of the camera-motion features.
const MASK_MIN_SCORE: f32 = 0.25;

/// The inputs, checked before any work.
pub struct Inputs {
    /// The video's size, rate and length.
    pub info: VideoInfo,
    /// The camera of the video's frames.
    pub camera: Camera,
    /// The plan frame: the ground under the first frame's camera.
    pub first: GroundPlane,
    /// The robot's body box.
    pub body: BodyBox,
    /// The detector classes of the robot file's kind.
    pub classes: Vec<String>,
    /// The ground truth `(frame, x_m, y_m)`, when given.
    pub truth: Option<Vec<(usize, f64, f64)>>,
}

impl Inputs {
    /// Probes the video and reads the side files; fails on what the user can fix.
    pub fn check(req: &ExtractRequest<'_>) -> Result<Self, PipelineError> {
        let info = video::probe(req.video)?;
        if info.width != req.camera.image.width || info.height != req.camera.image.height {
            return Err(PipelineError::CameraMismatch {
                camera_file: req.camera_file.to_path_buf(),
                camera_width: req.camera.image.width,
                camera_height: req.camera.image.height,
                video: req.video.to_path_buf(),
                video_width: info.width,
                video_height: info.height,
            });
        }
        let camera = Camera::from_config(req.camera);
        let first = GroundPlane::from_config(req.camera).map_err(|e| PipelineError::BadFile { path: req.camera_file.to_path_buf(), line: 0, message: e.to_string() })?;
        let body = BodyBox::from(&req.robot.body);
        let classes: Vec<String> = classes_for_kind(req.robot.kind).iter().map(|s| s.to_string()).collect();
        let truth = match req.ground_truth {
            Some(p) => Some(read_truth_csv(p)?),
            None => None,
        };
        Ok(Self { info, camera, first, body, classes, truth })
    }

    /// Frames per second (a frame folder's default when the video has none).
    pub fn fps(&self) -> f64 {
        if self.info.fps > 0.0 { self.info.fps } else { video::DEFAULT_FOLDER_FPS }
    }
}

/// What stage 1 saw.
pub struct Observed {
    /// The detections of every frame.
    pub per_frame: Vec<Vec<Detection>>,
    /// The camera of every frame.
    pub poses: Vec<CameraPoseEstimate>,
    /// The first frame, RGB.
    pub first_rgb: Option<Vec<u8>>,
    /// The last frame, RGB (the dream check looks for the scene's objects in it).
    pub last_rgb: Option<Vec<u8>>,
    /// How the crop tracker searched the frames (`None`: whole frames only, or a box file).
    pub crop: Option<CropStats>,
}

/// Where a frame's detections come from.
enum Boxes {
    /// The detector, with the crop tracker when [`crate::detect::DetectorConfig::crop`] asks for it.
    Model(Box<Detector>, Option<CropTracker>),
    File(BTreeMap<usize, Vec<Detection>>),
}

impl Boxes {
    fn of_frame(&mut self, k: usize, frame: &video::Frame) -> Result<Vec<Detection>, PipelineError> {
        Ok(match self {
            Self::Model(d, None) => d.detect(frame)?,
            Self::Model(d, Some(tracker)) => {
                let (w, h) = (frame.width, frame.height);
                let search = tracker.next(k, w, h, d.whole_frame_scale(w, h), d.accepts_any_size());
                let dets = match search {
                    Search::Crop { region, input_px } => d.detect_region(frame, Some(region), Some(input_px))?,
                    Search::Whole => d.detect(frame)?,
                    Search::Acquire { input_px } => d.detect_region(frame, None, Some(input_px))?,
                };
                let dets = match tracker.update(k, search, dets, w, h) {
                    Some(dets) => dets,
                    // The crop missed: the whole frame.
                    None => {
                        let dets = d.detect(frame)?;
                        tracker.update(k, Search::Whole, dets, w, h).unwrap_or_default()
                    }
                };
                // No track and the usual pass found none: the whole frame at a larger input.
                match tracker.acquire_input_px() {
                    Some(input_px) if !tracker.tracking(k + 1) && d.accepts_any_size() => {
                        let search = Search::Acquire { input_px };
                        let more = d.detect_region(frame, None, Some(input_px))?;
                        tracker.update(k, search, more, w, h).unwrap_or_default()
                    }
                    _ => dets,
                }
            }
            Self::File(map) => map.get(&k).cloned().unwrap_or_default(),
        })
    }

    fn crop_stats(&self) -> Option<CropStats> {
        match self {
            Self::Model(_, Some(t)) => Some(t.stats),
            _ => None,
        }
    }
}

/// Runs stage 1 (see the module doc).
pub fn observe(req: &mut ExtractRequest<'_>, inputs: &Inputs, timer: &mut Timer) -> Result<Observed, PipelineError> {
    // Decoded two frames ahead on a thread of its own, overlapping detection (the "decode"
    // stage is then the time spent waiting for a frame; four were no better). Started before the model loads, so
    // ffmpeg's start-up and the first frames overlap the load instead of waiting after it.
    let t = timer.start();
    let mut reader = video::Prefetch::new(video::open(req.video)?, 2);
    timer.add("decode", t);
    // Loading the model and making the ONNX Runtime session is detection's own cost.
    let t = timer.start();
    let mut boxes = match &req.detections {
        DetectionSource::Model(cfg) => {
            let mut cfg = cfg.clone();
            cfg.model = resolve_model(&cfg.model);
            let tracker = cfg.crop.map(|c| CropTracker::new(c, inputs.classes.clone()));
            Boxes::Model(Box::new(Detector::new(&cfg)?), tracker)
        }
        DetectionSource::BoxesFile(p) => Boxes::File(read_boxes_csv(p, inputs.classes.first().map_or("robot", |s| s.as_str()))?),
    };
    timer.add("detector_load", t);
    let t = timer.start();
    let total = inputs.info.frame_count;
    let mut motion = CameraMotionEstimator::new(&inputs.camera, &inputs.first, req.camera_motion);
    let mut seen = Observed { per_frame: Vec::new(), poses: Vec::new(), first_rgb: None, last_rgb: None, crop: None };
    // The decoder was opened above; this is the estimator's set-up.
    timer.add("camera_motion", t);
    // Two stages on two threads: decode + detect frame k+1 while the camera motion of frame k
    // runs (it needs frame k's boxes for its mask). A bounded channel of DETECT_AHEAD frames
    // each way; "detect_wait" is the time the camera motion waited for the detector.
    let (to_main, from_detector) = std::sync::mpsc::sync_channel::<Result<Detected, PipelineError>>(DETECT_AHEAD);
    let cancel = req.cancel;
    let outcome = std::thread::scope(|scope| -> Result<(), PipelineError> {
        let detector = scope.spawn(move || {
            for k in 0.. {
                if cancel.is_cancelled() {
                    break;
                }
                let t0 = std::time::Instant::now();
                let Some(frame) = reader.next() else { break };
                let t1 = std::time::Instant::now();
                let item = frame.map_err(PipelineError::from).and_then(|frame| {
                    let dets = boxes.of_frame(k, &frame)?;
                    Ok(Detected { frame, dets, decode_s: (t1 - t0).as_secs_f64(), detect_s: t1.elapsed().as_secs_f64() })
                });
                let failed = item.is_err();
                if to_main.send(item).is_err() || failed {
                    break;
                }
            }
            boxes.crop_stats()
        });
        let mut result = Ok(());
        loop {
            if req.cancel.is_cancelled() {
                result = Err(PipelineError::Cancelled);
                break;
            }
            let t = timer.start();
            let Ok(item) = from_detector.recv() else { break };
            timer.add("detect_wait", t);
            let Detected { frame, dets, decode_s, detect_s } = match item {
                Ok(d) => d,
                Err(e) => {
                    result = Err(e);
                    break;
                }
            };
            timer.add_seconds("decode", decode_s);
            timer.add_seconds("detect", detect_s);
            let t = timer.start();
            let masks: Vec<BoundingBox> = dets.iter().filter(|d| d.score >= MASK_MIN_SCORE).map(|d| to_bbox(&d.bbox)).collect();
            let pose = match motion.push_rgb(frame.width as usize, frame.height as usize, &frame.data, &masks) {
                Ok(p) => p,
                Err(e) => {
                    result = Err(e.into());
                    break;
                }
            };
            timer.add("camera_motion", t);
            if seen.first_rgb.is_none() {
                seen.first_rgb = Some(frame.data.clone());
            }
            seen.last_rgb = Some(frame.data);
            seen.per_frame.push(dets);
            seen.poses.push(pose);
            (req.progress)("detect + camera motion", seen.per_frame.len() as u64, total);
        }
        // Unblocks the detector thread if it is waiting to send.
        drop(from_detector);
        seen.crop = detector.join().unwrap_or_default();
        result
    });
    outcome?;
    if seen.per_frame.is_empty() {
        return Err(PipelineError::EmptyVideo { video: req.video.to_path_buf() });
    }
    Ok(seen)
}
