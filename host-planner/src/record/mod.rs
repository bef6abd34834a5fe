//! `run.mcap`: a planning run as an MCAP file that Foxglove, Rerun and the ROS 2 tools open.
//!
//! In: what the extraction measured ([`RunRecord`]: the dream video, its frames' camera poses,
//! the robot's boxes and measured and smoothed positions, the plan, the intrinsics; plan frame,
//! m, s, rad) and a start time. Out: the file, and what it holds ([`Recorded`]).
//!
//! Channels (ROS 2 messages, `ros2msg` schemas, CDR; [`ros2`]), stamped with the dream's time
//! from `start_unix_ns`:
//!
//! | topic | type | what |
//! |---|---|---|
//! | `/dreamtonav/scene/compressed`, `/dreamtonav/scene/camera_info` | `sensor_msgs/msg/CompressedImage`, `CameraInfo` | the scene photo as it was given (PNG or JPEG) and its intrinsics, frame `scene_camera_optical`, at t = 0 (only when planning from one) |
//! | `/tf_static` | `tf2_msgs/msg/TFMessage` | `plan` → `scene_camera_optical` (the camera of the dream's first frame; with the photo) |
//! | `/dreamtonav/dream/compressed` | `sensor_msgs/msg/CompressedImage` | every frame of the video, JPEG, at most 640 px wide |
//! | `/dreamtonav/dream/camera_info` | `sensor_msgs/msg/CameraInfo` | the intrinsics of those frames, once per frame |
//! | `/tf` | `tf2_msgs/msg/TFMessage` | per frame `plan` → `camera_optical` (the camera-motion fit) and `plan` → `base_link` (the smoothed robot pose) |
//! | `/dreamtonav/robot/measured` | `geometry_msgs/msg/PointStamped` | the raw ground measurement of each frame that has one |
//! | `/dreamtonav/trajectory` | `nav_msgs/msg/Path` | the smoothed trajectory, once, stamped at the start (a viewer shows it from the first frame) |
//! | `/dreamtonav/plan` | `nav_msgs/msg/Path` | the plan (start and waypoints as sent), once, stamped at the start |
//! | `/dreamtonav/trajectory/points`, `/dreamtonav/plan/points` | `sensor_msgs/msg/PointCloud2` | the same points as clouds (x, y, z `float32`), for viewers that draw no `nav_msgs/Path` (Rerun's MCAP importer) |
//! | `/dreamtonav/detections` | `foxglove.ImageAnnotations` (JSON) | the robot's box in each frame, on the dream images |
//!
//! Frames: `plan` is the plan frame (README, "Frames and units": the ground under the first
//! camera, x forward, y left, z up — a REP-103 frame), `camera_optical` the camera in the
//! OpenCV/ROS optical convention (x right, y down, z forward; `scene_camera_optical` the same for
//! the photo), `base_link` the robot's body-box
//! centre on the ground. Chunked and indexed (the `mcap` crate's defaults, uncompressed: the
//! images are JPEG already), with a summary written at the end.

/// The ROS 2 messages, shared with the robot's recorder (`shared_types::ros2`).
pub use shared_types::ros2;

use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use mcap::records::MessageHeader;
use nalgebra::{Isometry3, UnitQuaternion};
use serde_json::json;

use crate::geometry::camera::{Camera, ResizeCrop};
use ros2::{CameraInfo, CompressedImage, Header, Point, PointStamped, Pose, PoseStamped, Quaternion, RegionOfInterest, TfMessage, Time, Transform, TransformStamped, Vector3};

/// The widest dream frame stored, px (wider ones are scaled down; the camera info says so).
pub const MAX_IMAGE_WIDTH_PX: u32 = 640;
/// JPEG quality of the stored frames.
pub const JPEG_QUALITY: u8 = 80;

/// One frame's measurements.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameRecord {
    /// Time since the video's start, s.
    pub t_s: f64,
    /// The plan frame → this frame's camera.
    pub camera_from_plan: Isometry3<f64>,
    /// The smoothed robot pose (x m, y m, yaw rad).
    pub robot: (f64, f64, f64),
    /// The raw ground measurement, m.
    pub measured_xy_m: Option<(f64, f64)>,
    /// The robot's box, px `[u0, v0, u1, v1]` of the full-size frame.
    pub bbox_px: Option<[f64; 4]>,
}

/// What a run recording is made of.
pub struct RunRecord<'a> {
    /// The video (the dream), decoded again for the images.
    pub video: &'a Path,
    /// The camera of its frames.
    pub camera: &'a Camera,
    /// The scene photo, when planning from one, and the resize and crop that made the dream's
    /// frames of it (the photo's camera is [`Self::camera`] with it undone).
    pub scene_image: Option<(&'a Path, ResizeCrop)>,
    /// Per frame, in order.
    pub frames: &'a [FrameRecord],
    /// The plan's start and waypoints, m (plan frame), with headings, rad.
    pub plan: &'a [(f64, f64, f64)],
    /// The recording's time origin, ns since the Unix epoch.
    pub start_unix_ns: u64,
}

/// What was written.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Recorded {
    /// The file.
    pub path: PathBuf,
    /// Its size, bytes.
    pub bytes: u64,
    /// Messages written.
    pub messages: u64,
    /// Channels.
    pub topics: Vec<String>,
}

/// Why the recording could not be written.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The file could not be written.
    #[error("{path}: {message}", path = path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// A message could not be encoded.
    #[error(transparent)]
    Encode(#[from] ros2::EncodeError),
}

const PLAN_FRAME: &str = "plan";
const CAMERA_FRAME: &str = "camera_optical";
const SCENE_FRAME: &str = "scene_camera_optical";
const ROBOT_FRAME: &str = "base_link";

struct Out {
    w: mcap::Writer<BufWriter<std::fs::File>>,
    path: PathBuf,
    channels: BTreeMap<&'static str, u16>,
    sequence: u32,
    messages: u64,
}

impl Out {
    fn err(&self, e: impl std::fmt::Display) -> RecordError {
        RecordError::Io { path: self.path.clone(), message: e.to_string() }
    }

    fn channel(&mut self, topic: &'static str, type_name: &str, encoding: &str, schema: &str, message_encoding: &str) -> Result<(), RecordError> {
        let schema_id = self.w.add_schema(type_name, encoding, schema.as_bytes()).map_err(|e| self.err(e))?;
        let id = self.w.add_channel(schema_id, topic, message_encoding, &BTreeMap::new()).map_err(|e| self.err(e))?;
        self.channels.insert(topic, id);
        Ok(())
    }

    fn ros2(&mut self, topic: &'static str, type_name: &str) -> Result<(), RecordError> {
        let schema = ros2::schema_text(type_name).ok_or_else(|| self.err(format!("no schema for {type_name}")))?;
        self.channel(topic, type_name, "ros2msg", &schema, "cdr")
    }

    fn write(&mut self, topic: &'static str, time_ns: u64, data: &[u8]) -> Result<(), RecordError> {
        let Some(&channel_id) = self.channels.get(topic) else { return Err(self.err(format!("no channel {topic}"))) };
        self.sequence += 1;
        let header = MessageHeader { channel_id, sequence: self.sequence, log_time: time_ns, publish_time: time_ns };
        self.w.write_to_known_channel(&header, data).map_err(|e| self.err(e))?;
        self.messages += 1;
        Ok(())
    }
}

fn header(ns: u64, frame: &str) -> Header {
    Header { stamp: Time::from_ns(ns), frame_id: frame.to_string() }
}

fn transform(parent_from_child: &Isometry3<f64>, ns: u64, parent: &str, child: &str) -> TransformStamped {
    let t = parent_from_child.translation.vector;
    let q: UnitQuaternion<f64> = parent_from_child.rotation;
    TransformStamped {
        header: header(ns, parent),
        child_frame_id: child.to_string(),
        transform: Transform { translation: Vector3 { x: t.x, y: t.y, z: t.z }, rotation: Quaternion { x: q.i, y: q.j, z: q.k, w: q.w } },
    }
}

/// The camera info of `camera`'s images (its size, intrinsics and distortion).
fn camera_info(camera: &Camera, ns: u64, frame: &str) -> CameraInfo {
    let (fx, fy, cx, cy) = (camera.fx, camera.fy, camera.cx, camera.cy);
    CameraInfo {
        header: header(ns, frame),
        height: camera.height_px,
        width: camera.width_px,
        distortion_model: "plumb_bob".into(),
        d: camera.distortion.to_array().to_vec(),
        k: [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
        r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
        binning_x: 0,
        binning_y: 0,
        roi: RegionOfInterest::default(),
    }
}

fn path_msg(points: &[(f64, f64, f64)], ns: u64) -> ros2::Path {
    ros2::Path {
        header: header(ns, PLAN_FRAME),
        poses: points
            .iter()
            .map(|&(x, y, yaw)| PoseStamped { header: header(ns, PLAN_FRAME), pose: Pose { position: Point { x, y, z: 0.0 }, orientation: Quaternion::from_yaw(yaw) } })
            .collect(),
    }
}

/// `frame` shrunk `k` times: each pixel the mean of a `k` × `k` block (a last partial row or
/// column of blocks is left out); `None` for a frame smaller than one block or whose data is short.
fn shrink(frame: &crate::video::Frame, k: u32) -> Option<image::RgbImage> {
    let (w, h, k) = (frame.width as usize, frame.height as usize, k as usize);
    let (ow, oh) = (w / k, h / k);
    if ow == 0 || oh == 0 || frame.data.len() < w * h * 3 {
        return None;
    }
    let mut out = vec![0u8; ow * oh * 3];
    if k == 2 {
        // Cosmos's 1280-px frames: the common case, without the general loop's overhead.
        let mut half = crate::video::Frame { index: frame.index, width: ow as u32, height: oh as u32, data: out };
        crate::video::halve(frame, &mut half);
        return image::RgbImage::from_raw(half.width, half.height, half.data);
    }
    let mut sums = vec![0u32; ow * 3];
    let half = (k * k / 2) as u32;
    for oy in 0..oh {
        sums.iter_mut().for_each(|s| *s = 0);
        for row in frame.data[oy * k * w * 3..(oy + 1) * k * w * 3].chunks_exact(w * 3) {
            for (ox, block) in row[..ow * k * 3].chunks_exact(k * 3).enumerate() {
                for px in block.chunks_exact(3) {
                    sums[3 * ox] += u32::from(px[0]);
                    sums[3 * ox + 1] += u32::from(px[1]);
                    sums[3 * ox + 2] += u32::from(px[2]);
                }
            }
        }
        let n = (k * k) as u32;
        for (o, s) in out[oy * ow * 3..(oy + 1) * ow * 3].iter_mut().zip(&sums) {
            *o = ((s + half) / n) as u8;
        }
    }
    image::RgbImage::from_raw(ow as u32, oh as u32, out)
}

fn jpeg(img: &image::RgbImage) -> Result<Vec<u8>, String> {
    let (w, h) = (u16::try_from(img.width()), u16::try_from(img.height()));
    let (Ok(w), Ok(h)) = (w, h) else { return Err(format!("{}x{} px is too large for a JPEG", img.width(), img.height())) };
    let mut out = Vec::with_capacity(img.as_raw().len() / 8);
    jpeg_encoder::Encoder::new(&mut out, JPEG_QUALITY).encode(img.as_raw(), w, h, jpeg_encoder::ColorType::Rgb).map_err(|e| e.to_string())?;
    Ok(out)
}

/// A `run.mcap` being written: [`Recorder::create`] (the channels, the scene photo),
/// [`Recorder::image`] for each frame's picture in order, then [`Recorder::finish`] (the poses,
/// measurements, trajectory and plan). The pictures come from [`Recorder::images_from_video`],
/// which decodes the video itself, or from the extraction's annotated-video pass, which hands
/// over the frames it decodes anyway ([`crate::pipeline`]), so the video is not decoded a third
/// time.
pub struct Recorder<'a> {
    out: Out,
    run: &'a RunRecord<'a>,
    /// The whole factor frames are shrunk by.
    k: u32,
    /// Frames handed to [`Self::image`] so far.
    next: usize,
}

impl<'a> Recorder<'a> {
    /// Opens `path` and writes the channels and the scene photo.
    pub fn create(path: &Path, run: &'a RunRecord<'a>) -> Result<Self, RecordError> {
        let file = std::fs::File::create(path).map_err(|e| RecordError::Io { path: path.to_path_buf(), message: e.to_string() })?;
        let w = mcap::WriteOptions::new().compression(None).profile("ros2").create(BufWriter::new(file)).map_err(|e| RecordError::Io { path: path.to_path_buf(), message: e.to_string() })?;
        let mut out = Out { w, path: path.to_path_buf(), channels: BTreeMap::new(), sequence: 0, messages: 0 };
        if run.scene_image.is_some() {
            out.ros2("/dreamtonav/scene/compressed", "sensor_msgs/msg/CompressedImage")?;
            out.ros2("/dreamtonav/scene/camera_info", "sensor_msgs/msg/CameraInfo")?;
            out.ros2("/tf_static", "tf2_msgs/msg/TFMessage")?;
        }
        let topics: [(&'static str, &str); 8] = [
            ("/dreamtonav/dream/compressed", "sensor_msgs/msg/CompressedImage"),
            ("/dreamtonav/dream/camera_info", "sensor_msgs/msg/CameraInfo"),
            ("/tf", "tf2_msgs/msg/TFMessage"),
            ("/dreamtonav/robot/measured", "geometry_msgs/msg/PointStamped"),
            ("/dreamtonav/trajectory", "nav_msgs/msg/Path"),
            ("/dreamtonav/plan", "nav_msgs/msg/Path"),
            ("/dreamtonav/trajectory/points", "sensor_msgs/msg/PointCloud2"),
            ("/dreamtonav/plan/points", "sensor_msgs/msg/PointCloud2"),
        ];
        for (topic, ty) in topics {
            out.ros2(topic, ty)?;
        }
        let annotations_schema = json!({"type": "object", "title": "foxglove.ImageAnnotations", "properties": {"circles": {"type": "array"}, "points": {"type": "array"}, "texts": {"type": "array"}}});
        out.channel("/dreamtonav/detections", "foxglove.ImageAnnotations", "jsonschema", &annotations_schema.to_string(), "json")?;
        let t0 = run.start_unix_ns;
        if let Some((scene, resize)) = run.scene_image {
            let bytes = std::fs::read(scene).map_err(|e| RecordError::Io { path: scene.to_path_buf(), message: e.to_string() })?;
            let photo = crate::backend::image::read_header(&bytes).map_err(|e| RecordError::Io { path: scene.to_path_buf(), message: e.to_string() })?;
            let format = if photo.extension == "jpg" { "jpeg" } else { photo.extension };
            let scene_camera = run.camera.before(&resize, photo.width, photo.height);
            // The photo as given, in a camera frame of its own (the camera of the dream's first
            // frame, which the plan frame is defined by) with its own intrinsics: a viewer then
            // draws it apart from the smaller dream frames instead of mixing two image sizes
            // under one camera.
            let plan_from_scene = run.frames.first().map_or_else(Isometry3::identity, |f| f.camera_from_plan.inverse());
            out.write("/tf_static", t0, &ros2::encode(&TfMessage { transforms: vec![transform(&plan_from_scene, t0, PLAN_FRAME, SCENE_FRAME)] })?)?;
            out.write("/dreamtonav/scene/camera_info", t0, &ros2::encode(&camera_info(&scene_camera, t0, SCENE_FRAME))?)?;
            let msg = CompressedImage { header: header(t0, SCENE_FRAME), format: format.into(), data: bytes };
            out.write("/dreamtonav/scene/compressed", t0, &ros2::encode(&msg)?)?;
        }
        // Frames are shrunk by the smallest whole factor that makes them at most
        // MAX_IMAGE_WIDTH_PX wide (k × k means: exact, and fast, where a general resampler costs
        // more than the JPEG encoding).
        let k = run.camera.width_px.div_ceil(MAX_IMAGE_WIDTH_PX).max(1);
        Ok(Self { out, run, k, next: 0 })
    }

    /// The frames still wanted (the run's frame records not yet given a picture).
    pub fn frames_wanted(&self) -> usize {
        self.run.frames.len().saturating_sub(self.next)
    }

    /// The picture to store for a decoded frame: `frame` shrunk (see [`Self::create`]);
    /// `None` where it is too small or short. Needs no `&mut`: run it on any thread.
    pub fn picture(k: u32, frame: &crate::video::Frame) -> Option<image::RgbImage> {
        if k > 1 {
            shrink(frame, k)
        } else {
            image::RgbImage::from_raw(frame.width, frame.height, frame.data.clone())
        }
    }

    /// The shrink factor for [`Self::picture`].
    pub fn shrink_factor(&self) -> u32 {
        self.k
    }

    /// The next frame's picture (from [`Self::picture`]; `None`: none stored for it), with its
    /// camera info and the robot's box.
    pub fn image(&mut self, picture: Option<image::RgbImage>) -> Result<(), RecordError> {
        let i = self.next;
        self.next += 1;
        let (Some(rec), Some(img)) = (self.run.frames.get(i), picture) else { return Ok(()) };
        let ns = self.at(rec.t_s);
        let data = jpeg(&img).map_err(|e| RecordError::Io { path: self.run.video.to_path_buf(), message: format!("frame {i}: {e}") })?;
        self.out.write("/dreamtonav/dream/compressed", ns, &ros2::encode(&CompressedImage { header: header(ns, CAMERA_FRAME), format: "jpeg".into(), data })?)?;
        let info = self.camera_info(ns);
        self.out.write("/dreamtonav/dream/camera_info", ns, &ros2::encode(&info)?)?;
        if let Some(b) = rec.bbox_px {
            let scale = 1.0 / f64::from(self.k);
            let p = |u: f64, v: f64| json!({"x": u * scale, "y": v * scale});
            let ann = json!({"circles": [], "texts": [], "points": [{
                "timestamp": {"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000},
                "type": 2,
                "points": [p(b[0], b[1]), p(b[2], b[1]), p(b[2], b[3]), p(b[0], b[3])],
                "outline_color": {"r": 1.0, "g": 0.55, "b": 0.0, "a": 1.0},
                "outline_colors": [], "fill_color": {"r": 0.0, "g": 0.0, "b": 0.0, "a": 0.0},
                "thickness": 2.0
            }]});
            self.out.write("/dreamtonav/detections", ns, ann.to_string().as_bytes())?;
        }
        Ok(())
    }

    fn at(&self, t_s: f64) -> u64 {
        self.run.start_unix_ns.saturating_add((t_s.max(0.0) * 1e9).round() as u64)
    }

    fn camera_info(&self, ns: u64) -> CameraInfo {
        camera_info(&self.run.camera.shrunk(self.k), ns, CAMERA_FRAME)
    }

    /// Writes the poses, measurements, trajectory and plan, and closes the file.
    pub fn finish(mut self) -> Result<Recorded, RecordError> {
        let run = self.run;
        for rec in run.frames {
            let ns = self.at(rec.t_s);
            let plan_from_camera = rec.camera_from_plan.inverse();
            let (x, y, yaw) = rec.robot;
            let plan_from_robot = Isometry3::new(nalgebra::Vector3::new(x, y, 0.0), nalgebra::Vector3::new(0.0, 0.0, yaw));
            let tf = TfMessage { transforms: vec![transform(&plan_from_camera, ns, PLAN_FRAME, CAMERA_FRAME), transform(&plan_from_robot, ns, PLAN_FRAME, ROBOT_FRAME)] };
            self.out.write("/tf", ns, &ros2::encode(&tf)?)?;
            if let Some((mx, my)) = rec.measured_xy_m {
                self.out.write("/dreamtonav/robot/measured", ns, &ros2::encode(&PointStamped { header: header(ns, PLAN_FRAME), point: Point { x: mx, y: my, z: 0.0 } })?)?;
            }
        }
        // The paths hold for the whole run: stamped at its start, so that a viewer playing the
        // recording draws them from the first frame on.
        let t0 = run.start_unix_ns;
        let smoothed: Vec<(f64, f64, f64)> = run.frames.iter().map(|f| f.robot).collect();
        self.out.write("/dreamtonav/trajectory", t0, &ros2::encode(&path_msg(&smoothed, t0))?)?;
        self.out.write("/dreamtonav/plan", t0, &ros2::encode(&path_msg(run.plan, t0))?)?;
        let cloud = |points: &[(f64, f64, f64)]| ros2::PointCloud2::xyz(header(t0, PLAN_FRAME), &points.iter().map(|&(x, y, _)| (x, y, 0.0)).collect::<Vec<_>>());
        self.out.write("/dreamtonav/trajectory/points", t0, &ros2::encode(&cloud(&smoothed))?)?;
        self.out.write("/dreamtonav/plan/points", t0, &ros2::encode(&cloud(run.plan))?)?;
        let Out { mut w, path, channels, messages, .. } = self.out;
        w.finish().map_err(|e| RecordError::Io { path: path.clone(), message: e.to_string() })?;
        drop(w);
        let bytes = std::fs::metadata(&path).map_err(|e| RecordError::Io { path: path.clone(), message: e.to_string() })?.len();
        Ok(Recorded { path, bytes, messages, topics: channels.keys().map(|t| t.to_string()).collect() })
    }

    /// Decodes the video for the pictures still wanted: the decoding and shrinking on a thread
    /// of their own, a frame or two ahead of the JPEG encoding and writing here.
    pub fn images_from_video(&mut self) -> Result<(), RecordError> {
        let video = self.run.video;
        let mut reader = crate::video::open(video).map_err(|e| RecordError::Io { path: video.to_path_buf(), message: e.to_string() })?;
        for _ in 0..self.next {
            if reader.next().is_none() {
                return Ok(());
            }
        }
        let (k, wanted) = (self.k, self.frames_wanted());
        let (tx, rx) = std::sync::mpsc::sync_channel::<Result<Option<image::RgbImage>, String>>(2);
        std::thread::scope(|scope| -> Result<(), RecordError> {
            scope.spawn(move || {
                for frame in reader.take(wanted) {
                    let item = frame.map_err(|e| e.to_string()).map(|f| Recorder::picture(k, &f));
                    let failed = item.is_err();
                    if tx.send(item).is_err() || failed {
                        break;
                    }
                }
            });
            for item in rx {
                self.image(item.map_err(|message| RecordError::Io { path: video.to_path_buf(), message })?)?;
            }
            Ok(())
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frame_shrinks_by_block_means() {
        // 5 × 3 pixels, k = 2: a 2 × 1 image; the fifth column and third row are left out.
        let data: Vec<u8> = (0..5 * 3).flat_map(|i| [i as u8 * 10, 100, 255 - i as u8]).collect();
        let frame = crate::video::Frame { index: 0, width: 5, height: 3, data };
        let img = shrink(&frame, 2).unwrap();
        assert_eq!(img.dimensions(), (2, 1));
        // Block (0,0): pixels 0, 1, 5, 6 → red (0 + 10 + 50 + 60) / 4 = 30.
        assert_eq!(img.get_pixel(0, 0).0, [30, 100, 252]);
        assert_eq!(img.get_pixel(1, 0).0, [50, 100, 250]);
        assert!(shrink(&crate::video::Frame { index: 0, width: 1, height: 1, data: vec![0; 3] }, 2).is_none());
        // k = 3 (the general loop): the same block means.
        let frame3 = crate::video::Frame { index: 0, width: 7, height: 4, data: (0..7 * 4).flat_map(|i| [i as u8, 7, 200]).collect() };
        let img3 = shrink(&frame3, 3).unwrap();
        assert_eq!(img3.dimensions(), (2, 1));
        // Block (0,0): pixels 0, 1, 2, 7, 8, 9, 14, 15, 16 → mean 8.
        assert_eq!(img3.get_pixel(0, 0).0, [8, 7, 200]);
        assert!(shrink(&crate::video::Frame { index: 0, width: 4, height: 4, data: vec![0; 3] }, 2).is_none(), "short data");
    }
}
