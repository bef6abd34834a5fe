//! Robot detection with a YOLOv8/YOLO11 ONNX model through ONNX Runtime, and the robot's track.
//!
//! In: RGB [`Frame`](crate::video::Frame)s and a [`DetectorConfig`] (model file, where the ONNX
//! Runtime library is, execution provider, thresholds). Out: [`Detection`]s per frame — class,
//! score and an axis-aligned box in **frame pixels** (x right, y down, origin at the top-left
//! corner of the top-left pixel) — and, across frames, a [`track::RobotTrack`] that follows the
//! robot class of the robot file with temporal gating and flags the gaps it bridges.
//! [`Detector::detect_region`] runs a crop of a frame (or the whole frame at another input size);
//! [`crop::CropTracker`] says where the extraction looks next (detect, then track).
//!
//! Pipeline per frame: [`Letterbox`] (pad 114, RGB, /255, NCHW) → ONNX Runtime → decode
//! ([`decode::decode_raw`] for the raw head `(1, 4+nc, N)`, [`decode::decode_nms`] for the
//! `nms=True` export `(1, 300, 6)`) → boxes mapped back through the letterbox. Class names come
//! from the model's `names` metadata (ultralytics writes `{0: 'ugv', 1: 'quadruped'}`).
//!
//! ONNX Runtime is loaded at run time from the shared library that the PyPI wheel ships
//! (`pip install onnxruntime==1.31.1`); see [`runtime`] for where it is looked for. CPU by
//! default; [`ExecutionProvider::Cuda`] and [`ExecutionProvider::TensorRt`] need a GPU build of
//! the library (`pip install onnxruntime-gpu==1.31.1`). [`ExecutionProvider::OpenVino`] runs the
//! same model through Intel's OpenVINO runtime on the CPU instead ([`openvino`]).
//!
//! The shipped model, `host-planner/models/robot-yolo11n.onnx`, is trained on rendered scenes by
//! `host-planner/scripts/detector/` (see its data card, `models/robot-yolo11n.md`).
//!
//! ```no_run
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! use host_planner::detect::{Detector, DetectorConfig};
//! let mut detector = Detector::new(&DetectorConfig::new("host-planner/models/robot-yolo11n.onnx"))?;
//! let frame = host_planner::video::read_image("scene.png")?;
//! for d in detector.detect(&frame)? {
//!     println!("{} {:.2} {:?}", d.class_name, d.score, d.bbox);
//! }
//! # Ok(())
//! # }
//! ```

pub mod decode;
mod detector;
mod letterbox;
mod names;
pub mod openvino;
pub mod runtime;
pub mod crop;
pub mod track;

use std::path::PathBuf;

pub use decode::OutputLayout;
pub use detector::{Detector, StageTimes};
pub use letterbox::{Letterbox, PAD_VALUE};
pub use names::parse_names;
pub use runtime::{find_onnxruntime, onnxruntime_available, PIP_PACKAGE};

/// The shipped model, relative to the workspace root.
pub const SHIPPED_MODEL: &str = "host-planner/models/robot-yolo11n.onnx";

/// An axis-aligned box, pixels: `(x0, y0)` top-left, `(x1, y1)` bottom-right.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BoxXyxy {
    /// Left edge, px.
    pub x0: f32,
    /// Top edge, px.
    pub y0: f32,
    /// Right edge, px.
    pub x1: f32,
    /// Bottom edge, px.
    pub y1: f32,
}

impl BoxXyxy {
    /// Width, px (0 for an inverted box).
    pub fn width(&self) -> f32 {
        (self.x1 - self.x0).max(0.0)
    }
    /// Height, px (0 for an inverted box).
    pub fn height(&self) -> f32 {
        (self.y1 - self.y0).max(0.0)
    }
    /// Area, px².
    pub fn area(&self) -> f32 {
        self.width() * self.height()
    }
    /// Centre `(x, y)`, px.
    pub fn center(&self) -> (f32, f32) {
        ((self.x0 + self.x1) / 2.0, (self.y0 + self.y1) / 2.0)
    }
    /// Length of the diagonal, px.
    pub fn diagonal(&self) -> f32 {
        self.width().hypot(self.height())
    }
    /// The middle of the bottom edge `(x, y1)`: where a ground robot touches the floor.
    pub fn bottom_center(&self) -> (f32, f32) {
        ((self.x0 + self.x1) / 2.0, self.y1)
    }
    /// Intersection over union with `other` (0 when either is empty).
    pub fn iou(&self, other: &BoxXyxy) -> f32 {
        let iw = (self.x1.min(other.x1) - self.x0.max(other.x0)).max(0.0);
        let ih = (self.y1.min(other.y1) - self.y0.max(other.y0)).max(0.0);
        let inter = iw * ih;
        let union = self.area() + other.area() - inter;
        if union > 0.0 {
            inter / union
        } else {
            0.0
        }
    }
    /// Linear interpolation `self + t (other - self)` of all four edges.
    pub fn lerp(&self, other: &BoxXyxy, t: f32) -> BoxXyxy {
        BoxXyxy {
            x0: self.x0 + t * (other.x0 - self.x0),
            y0: self.y0 + t * (other.y0 - self.y0),
            x1: self.x1 + t * (other.x1 - self.x1),
            y1: self.y1 + t * (other.y1 - self.y1),
        }
    }
}

/// One detected object in a frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Detection {
    /// Class index in the model.
    pub class_id: usize,
    /// Class name from the model's metadata (`class<N>` when it has none).
    pub class_name: String,
    /// Confidence in `[0, 1]`.
    pub score: f32,
    /// The box in frame pixels.
    pub bbox: BoxXyxy,
}

/// Which ONNX Runtime execution provider runs the model.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum ExecutionProvider {
    /// The CPU (default; what the PyPI `onnxruntime` wheel has).
    #[default]
    Cpu,
    /// NVIDIA CUDA (needs the `onnxruntime-gpu` library, CUDA and cuDNN).
    Cuda {
        /// GPU index.
        device_id: i32,
    },
    /// NVIDIA TensorRT (needs `onnxruntime-gpu` and TensorRT); CUDA and then CPU take what it cannot.
    TensorRt {
        /// GPU index.
        device_id: i32,
        /// Build FP16 engines.
        fp16: bool,
    },
    /// Not an ONNX Runtime provider: the same model through Intel's OpenVINO runtime on the CPU
    /// (`pip install openvino==2026.5.0`; see [`openvino`]).
    OpenVino {
        /// Run in BF16 where the CPU has it (AMX, AVX-512 BF16); FP32 otherwise.
        bf16: bool,
    },
}

impl ExecutionProvider {
    /// Parse `cpu`, `cuda`, `cuda:1`, `tensorrt`, `tensorrt:0`, `tensorrt-fp16:0` (config files).
    pub fn parse(text: &str) -> Result<Self, DetectError> {
        let t = text.trim().to_ascii_lowercase();
        let (name, id) = t.split_once(':').unwrap_or((t.as_str(), "0"));
        let bad = || DetectError::BadConfig {
            field: "execution_provider".to_string(),
            expected: "cpu, cuda[:N], tensorrt[:N], tensorrt-fp16[:N], openvino or openvino-bf16".to_string(),
            found: text.to_string(),
        };
        let device_id: i32 = id.parse().map_err(|_| bad())?;
        match name {
            "cpu" => Ok(Self::Cpu),
            "cuda" => Ok(Self::Cuda { device_id }),
            "tensorrt" | "trt" => Ok(Self::TensorRt { device_id, fp16: false }),
            "tensorrt-fp16" | "trt-fp16" => Ok(Self::TensorRt { device_id, fp16: true }),
            "openvino" if !t.contains(':') => Ok(Self::OpenVino { bf16: false }),
            "openvino-bf16" if !t.contains(':') => Ok(Self::OpenVino { bf16: true }),
            _ => Err(bad()),
        }
    }
}

/// How to build a [`Detector`].
#[derive(Debug, Clone, PartialEq)]
pub struct DetectorConfig {
    /// The ONNX model file.
    pub model: PathBuf,
    /// The ONNX Runtime library (file, or folder with it); `None` searches (see [`runtime`]).
    pub onnxruntime: Option<PathBuf>,
    /// Execution provider.
    pub execution_provider: ExecutionProvider,
    /// The OpenVINO C library (file, or folder with it) for [`ExecutionProvider::OpenVino`];
    /// `None` searches (see [`openvino`]).
    pub openvino: Option<PathBuf>,
    /// Minimum class score kept, `[0, 1]`.
    pub confidence: f32,
    /// IoU above which NMS drops a lower-scoring box of the same class, `[0, 1]`.
    pub iou: f32,
    /// At most this many detections per frame.
    pub max_detections: usize,
    /// ONNX Runtime intra-op threads (`None`: ONNX Runtime's default, one per physical core).
    pub intra_threads: Option<usize>,
    /// Class names overriding the model's metadata.
    pub class_names: Option<Vec<String>>,
    /// For a model with dynamic input sizes, pad every frame to the full `imgsz` square (as a
    /// fixed-size export would) instead of the smallest stride-aligned rectangle. Off by default:
    /// the rectangle sees the same pixels for less work.
    pub square_input: bool,
    /// Detect, then track ([`crop`]): after a confident detection, search a crop around the
    /// predicted box at a higher resolution. `None` searches every whole frame at the model's
    /// size (the path before crop tracking). Used by the extraction pipeline, not by
    /// [`Detector::detect`].
    pub crop: Option<crop::CropConfig>,
}

impl DetectorConfig {
    /// Defaults for `model`: CPU, confidence 0.25, IoU 0.45, 300 detections, crop tracking on.
    pub fn new(model: impl Into<PathBuf>) -> Self {
        Self {
            model: model.into(),
            onnxruntime: None,
            execution_provider: ExecutionProvider::Cpu,
            openvino: None,
            confidence: 0.25,
            iou: 0.45,
            max_detections: 300,
            intra_threads: None,
            class_names: None,
            square_input: false,
            crop: Some(crop::CropConfig::default()),
        }
    }

    /// Check value ranges.
    pub fn validate(&self) -> Result<(), DetectError> {
        let unit = |field: &str, v: f32| {
            if (0.0..=1.0).contains(&v) {
                Ok(())
            } else {
                Err(DetectError::BadConfig {
                    field: field.to_string(),
                    expected: "a number in [0, 1]".to_string(),
                    found: v.to_string(),
                })
            }
        };
        unit("confidence", self.confidence)?;
        unit("iou", self.iou)?;
        if self.max_detections == 0 {
            return Err(DetectError::BadConfig {
                field: "max_detections".to_string(),
                expected: "at least 1".to_string(),
                found: "0".to_string(),
            });
        }
        Ok(())
    }
}

/// Why detection could not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DetectError {
    /// The model file does not exist.
    #[error(
        "{path}: model file not found (the shipped detector is {SHIPPED_MODEL}; train your own with \
         host-planner/scripts/detector/run_all.sh)",
        path = path.display()
    )]
    ModelNotFound {
        /// The configured path.
        path: PathBuf,
    },
    /// No ONNX Runtime shared library was found.
    #[error(
        "ONNX Runtime library not found (looked in: {searched}). Install it with `pip install {PIP_PACKAGE}`, \
         or point ORT_DYLIB_PATH (or the detector's `onnxruntime` setting) at libonnxruntime.so.1.31.1",
        searched = searched.join("; ")
    )]
    OnnxRuntimeMissing {
        /// Every place that was searched.
        searched: Vec<String>,
    },
    /// The library was found but could not be loaded (wrong version, wrong architecture, …).
    #[error(
        "{path}: cannot load ONNX Runtime: {message} (install a matching one with `pip install {PIP_PACKAGE}`)",
        path = path.display()
    )]
    OnnxRuntimeLoad {
        /// The library file.
        path: PathBuf,
        /// What the loader said.
        message: String,
    },
    /// No OpenVINO library was found ([`ExecutionProvider::OpenVino`]).
    #[error(
        "OpenVINO library not found (looked in: {searched}). Install it with `pip install {pip}`, \
         or point OPENVINO_LIB_PATH (or the detector's `openvino` setting) at libopenvino_c.so",
        searched = searched.join("; "),
        pip = openvino::PIP_PACKAGE
    )]
    OpenVinoMissing {
        /// Where we looked.
        searched: Vec<String>,
    },
    /// The OpenVINO library was found but could not be loaded.
    #[error("{path}: could not load the OpenVINO library: {message}", path = path.display())]
    OpenVinoLoad {
        /// The library file.
        path: PathBuf,
        /// What the loader said.
        message: String,
    },
    /// ONNX Runtime refused the model, the provider or a run.
    #[error("{path}: {stage}: {message}", path = path.display())]
    Runtime {
        /// The model file.
        path: PathBuf,
        /// What was being done (`load model`, `register CUDA provider`, `run`, …).
        stage: String,
        /// ONNX Runtime's message.
        message: String,
    },
    /// The model's output is neither layout.
    #[error("model output has shape {shape:?}; expected {expected}")]
    UnsupportedOutput {
        /// The shape found.
        shape: Vec<usize>,
        /// What was expected.
        expected: String,
    },
    /// The model's input is not `(1, 3, H, W)` f32.
    #[error("{path}: model input {found}; expected (1, 3, H, W) float32", path = path.display())]
    UnsupportedInput {
        /// The model file.
        path: PathBuf,
        /// What it has.
        found: String,
    },
    /// A frame's buffer does not match its size.
    #[error("frame {frame}: {width}x{height} RGB needs {expected} bytes, got {found}")]
    BadFrame {
        /// Frame index.
        frame: u64,
        /// Width, px.
        width: u32,
        /// Height, px.
        height: u32,
        /// Bytes expected.
        expected: usize,
        /// Bytes found.
        found: usize,
    },
    /// A config value is out of range.
    #[error("detector config: {field} must be {expected}, got {found}")]
    BadConfig {
        /// The field.
        field: String,
        /// What it must be.
        expected: String,
        /// What it was.
        found: String,
    },
}
