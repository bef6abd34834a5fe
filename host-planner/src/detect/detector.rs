//! The inference session around a YOLO model: letterbox → run → decode → frame pixels. ONNX
//! Runtime runs it, or OpenVINO for [`ExecutionProvider::OpenVino`] (the metadata is read by
//! ONNX Runtime either way).

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use ort::session::Session;
use ort::value::TensorRef;

use super::decode::{decode_nms, decode_raw, Candidate, OutputLayout};
use super::openvino::OpenVinoEngine;
use super::{runtime, BoxXyxy, Detection, DetectError, DetectorConfig, ExecutionProvider, Letterbox};
use crate::video::Frame;

/// Wall-clock time of the three stages of the last [`Detector::detect`] call.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct StageTimes {
    /// Letterbox + normalisation into the input tensor.
    pub preprocess: Duration,
    /// The runtime's run (ONNX Runtime's `Session::run`, or OpenVINO's `infer`).
    pub inference: Duration,
    /// Decoding, NMS and mapping boxes back to the frame.
    pub postprocess: Duration,
}

/// A loaded YOLO detector. Not `Sync`: one per thread.
#[derive(Debug)]
pub struct Detector {
    engine: Engine,
    model: PathBuf,
    input_w: u32,
    input_h: u32,
    /// The model takes any input height and width (a `dynamic=True` export).
    dynamic_size: bool,
    /// The model's largest stride (`stride` metadata, 32 when absent).
    stride: u32,
    names: Vec<String>,
    config: DetectorConfig,
    input: Vec<f32>,
    /// OpenVINO's output, copied out of its tensor.
    output: Vec<f32>,
    last_times: StageTimes,
    /// The last crop's RGB bytes (reused).
    crop: Vec<u8>,
}

/// What runs the network.
#[derive(Debug)]
enum Engine {
    Ort(Session),
    OpenVino(OpenVinoEngine),
}

fn rt_err<R>(path: &Path, stage: &'static str) -> impl Fn(ort::Error<R>) -> DetectError + use<R> {
    let path = path.to_path_buf();
    move |e| DetectError::Runtime { path: path.clone(), stage: stage.to_string(), message: e.to_string() }
}

impl Detector {
    /// Load ONNX Runtime (once per process) and the model.
    pub fn new(config: &DetectorConfig) -> Result<Self, DetectError> {
        config.validate()?;
        let model = config.model.clone();
        if !model.is_file() {
            return Err(DetectError::ModelNotFound { path: model });
        }
        let env = runtime::environment(config.onnxruntime.as_deref())?;
        let mut builder = Session::builder(&env).map_err(rt_err(&model, "create session options"))?;
        if let ExecutionProvider::OpenVino { bf16 } = config.execution_provider {
            let engine = OpenVinoEngine::new(&model, config.openvino.as_deref(), bf16, config.intra_threads)?;
            // ONNX Runtime reads the metadata (no optimisations: the session never runs).
            let meta = builder
                .with_optimization_level(ort::session::builder::GraphOptimizationLevel::Disable)
                .map_err(rt_err(&model, "create session options"))?
                .commit_from_file(&model)
                .map_err(rt_err(&model, "load model"))?;
            let info = ModelInfo::read(&meta, &model, config)?;
            return Ok(Self::assemble(Engine::OpenVino(engine), info, config));
        }
        if let Some(n) = config.intra_threads {
            builder = builder.with_intra_threads(n).map_err(rt_err(&model, "set intra-op threads"))?;
        }
        let eps = match &config.execution_provider {
            ExecutionProvider::Cpu => vec![ort::ep::CPU::default().build()],
            ExecutionProvider::Cuda { device_id } => {
                vec![ort::ep::CUDA::default().with_device_id(*device_id).build().error_on_failure()]
            }
            ExecutionProvider::TensorRt { device_id, fp16 } => vec![
                ort::ep::TensorRT::default().with_device_id(*device_id).with_fp16(*fp16).build().error_on_failure(),
                ort::ep::CUDA::default().with_device_id(*device_id).build(),
            ],
            ExecutionProvider::OpenVino { .. } => Vec::new(), // returned above
        };
        builder = builder
            .with_execution_providers(eps)
            .map_err(rt_err(&model, "register execution provider"))?;
        let session = builder.commit_from_file(&model).map_err(rt_err(&model, "load model"))?;
        let info = ModelInfo::read(&session, &model, config)?;
        Ok(Self::assemble(Engine::Ort(session), info, config))
    }

    fn assemble(engine: Engine, info: ModelInfo, config: &DetectorConfig) -> Self {
        let ModelInfo { size: InputSize { width: input_w, height: input_h, dynamic: dynamic_size }, stride, names } = info;
        Self {
            engine,
            model: config.model.clone(),
            input_w,
            input_h,
            dynamic_size,
            stride,
            names,
            config: config.clone(),
            input: vec![0.0; 3 * input_w as usize * input_h as usize],
            output: Vec::new(),
            last_times: StageTimes::default(),
            crop: Vec::new(),
        }
    }

    /// Class names, indexed by class id (empty if the model has no `names` metadata).
    pub fn class_names(&self) -> &[String] {
        &self.names
    }

    /// The model's nominal input size `(width, height)`, px: its fixed size, or for a model with
    /// dynamic sizes the `imgsz` it was trained at.
    pub fn input_size(&self) -> (u32, u32) {
        (self.input_w, self.input_h)
    }

    /// Whether the model accepts any input height and width.
    pub fn dynamic_size(&self) -> bool {
        self.dynamic_size
    }

    /// Where a `frame_w` x `frame_h` frame lands in the network input. A model with fixed sizes
    /// gets the full letterbox; one with dynamic sizes the stride-aligned minimal rectangle
    /// ([`Letterbox::min_rect`]) unless [`DetectorConfig::square_input`] asks for the full one.
    pub fn letterbox_for(&self, frame_w: u32, frame_h: u32) -> Letterbox {
        if self.dynamic_size && !self.config.square_input {
            Letterbox::min_rect(frame_w, frame_h, self.input_w, self.input_h, self.stride)
        } else {
            Letterbox::new(frame_w, frame_h, self.input_w, self.input_h)
        }
    }

    /// The model file.
    pub fn model_path(&self) -> &Path {
        &self.model
    }

    /// Stage timings of the last [`Detector::detect`] call.
    pub fn last_times(&self) -> StageTimes {
        self.last_times
    }

    /// Detect objects in an RGB frame; boxes in frame pixels, best first.
    pub fn detect(&mut self, frame: &Frame) -> Result<Vec<Detection>, DetectError> {
        self.detect_rgb(frame.index, frame.width, frame.height, &frame.data)
    }

    /// Detect objects in raw RGB8 bytes of `width` x `height`.
    pub fn detect_rgb(&mut self, index: u64, width: u32, height: u32, rgb: &[u8]) -> Result<Vec<Detection>, DetectError> {
        check_frame(index, width, height, rgb)?;
        let lb = self.letterbox_for(width, height);
        self.run(lb, rgb)
    }

    /// Whether [`Detector::detect_region`] can run other input sizes than the model's own
    /// (a model with dynamic sizes, not forced to its square).
    pub fn accepts_any_size(&self) -> bool {
        self.dynamic_size && !self.config.square_input
    }

    /// Input pixels per frame pixel of the whole-frame pass on a `frame_w` x `frame_h` frame.
    pub fn whole_frame_scale(&self, frame_w: u32, frame_h: u32) -> f32 {
        self.letterbox_for(frame_w, frame_h).scale
    }

    /// Detect objects in `region` of `frame` (the whole frame for `None`), letterboxed into a
    /// `input_px` x `input_px` input (the stride-aligned rectangle of that size, as
    /// [`Letterbox::min_rect`]) where the model takes any size, else into the model's own size;
    /// boxes in **frame** pixels, clipped to the region.
    pub fn detect_region(&mut self, frame: &Frame, region: Option<super::crop::Region>, input_px: Option<u32>) -> Result<Vec<Detection>, DetectError> {
        check_frame(frame.index, frame.width, frame.height, &frame.data)?;
        let full = super::crop::Region { x: 0, y: 0, width: frame.width, height: frame.height };
        let r = region.unwrap_or(full);
        if r.width == 0 || r.height == 0 || r.x + r.width > frame.width || r.y + r.height > frame.height {
            return Err(DetectError::BadFrame { frame: frame.index, width: r.width, height: r.height, expected: 0, found: frame.data.len() });
        }
        let lb = match input_px {
            Some(s) if self.accepts_any_size() => Letterbox::min_rect(r.width, r.height, s, s, self.stride),
            _ => self.letterbox_for(r.width, r.height),
        };
        if r == full {
            return self.run(lb, &frame.data);
        }
        let row = frame.width as usize * 3;
        let mut crop = std::mem::take(&mut self.crop);
        crop.clear();
        for y in r.y as usize..(r.y + r.height) as usize {
            let start = y * row + r.x as usize * 3;
            crop.extend_from_slice(&frame.data[start..start + r.width as usize * 3]);
        }
        let dets = self.run(lb, &crop);
        self.crop = crop;
        let (dx, dy) = (r.x as f32, r.y as f32);
        Ok(dets?
            .into_iter()
            .map(|mut d| {
                d.bbox = BoxXyxy { x0: d.bbox.x0 + dx, y0: d.bbox.y0 + dy, x1: d.bbox.x1 + dx, y1: d.bbox.y1 + dy };
                d
            })
            .collect())
    }

    /// Letterbox `rgb` (the letterbox's frame size) as `lb`, run, decode.
    fn run(&mut self, lb: Letterbox, rgb: &[u8]) -> Result<Vec<Detection>, DetectError> {
        let t0 = Instant::now();
        self.input.resize(lb.tensor_len(), 0.0);
        lb.fill_tensor(rgb, &mut self.input);
        let t1 = Instant::now();

        let (h, w) = (lb.input_h as usize, lb.input_w as usize);
        let ort_outputs;
        let (dims, data): (Vec<usize>, &[f32]) = match &mut self.engine {
            Engine::Ort(session) => {
                let tensor = TensorRef::from_array_view(([1usize, 3, h, w], self.input.as_slice())).map_err(rt_err(&self.model, "make input tensor"))?;
                ort_outputs = session.run(ort::inputs![tensor]).map_err(rt_err(&self.model, "run"))?;
                let (shape, data) = ort_outputs[0].try_extract_tensor::<f32>().map_err(rt_err(&self.model, "read output"))?;
                (shape.iter().map(|d| (*d).max(0) as usize).collect(), data)
            }
            Engine::OpenVino(engine) => (engine.run(h, w, &self.input, &mut self.output)?, &self.output),
        };
        let t2 = Instant::now();
        let dets = decode(&self.names, &self.config, &lb, &dims, data)?;
        self.last_times = StageTimes { preprocess: t1 - t0, inference: t2 - t1, postprocess: t2.elapsed() };
        Ok(dets)
    }
}

fn check_frame(index: u64, width: u32, height: u32, rgb: &[u8]) -> Result<(), DetectError> {
    let expected = width as usize * height as usize * 3;
    if rgb.len() != expected || width == 0 || height == 0 {
        return Err(DetectError::BadFrame { frame: index, width, height, expected, found: rgb.len() });
    }
    Ok(())
}

/// The network's first output (shape `dims`) to detections in frame pixels, best first.
fn decode(names: &[String], config: &DetectorConfig, lb: &Letterbox, dims: &[usize], data: &[f32]) -> Result<Vec<Detection>, DetectError> {
    let classes = (!names.is_empty()).then_some(names.len());
    let layout = OutputLayout::from_shape(dims, classes)?;
    let view = ndarray::ArrayView3::from_shape((dims[0], dims[1], dims[2]), data)
        .map_err(|e| DetectError::UnsupportedOutput { shape: dims.to_vec(), expected: e.to_string() })?;
    let cands: Vec<Candidate> = match layout {
        OutputLayout::Raw { .. } => decode_raw(view, config.confidence, config.iou, config.max_detections)?,
        OutputLayout::Nms { .. } => decode_nms(view, config.confidence, config.max_detections)?,
    };
    Ok(cands
        .into_iter()
        .map(|c| Detection {
            class_id: c.class_id,
            class_name: names.get(c.class_id).cloned().unwrap_or_else(|| format!("class{}", c.class_id)),
            score: c.score,
            bbox: lb.box_frame_from_input(c.bbox),
        })
        .filter(|d| d.bbox.area() > 0.0)
        .collect())
}

/// What the detector takes from the model file.
struct ModelInfo {
    size: InputSize,
    /// `stride` metadata (32 when absent).
    stride: u32,
    /// The config's class names, else the `names` metadata, else none.
    names: Vec<String>,
}

impl ModelInfo {
    fn read(session: &Session, model: &Path, config: &DetectorConfig) -> Result<Self, DetectError> {
        let size = input_size(session, model)?;
        let stride = session
            .metadata()
            .ok()
            .and_then(|m| m.custom("stride"))
            .and_then(|s| s.trim().parse::<u32>().ok())
            .filter(|s| *s > 0)
            .unwrap_or(32);
        let meta_names = session.metadata().ok().and_then(|m| m.custom("names")).and_then(|s| super::parse_names(&s));
        let names = config.class_names.clone().or(meta_names).unwrap_or_default();
        Ok(Self { size, stride, names })
    }
}

/// The nominal size of a `(N, 3, H, W)` float input.
struct InputSize {
    width: u32,
    height: u32,
    /// `H` and `W` are both symbolic.
    dynamic: bool,
}

/// `(W, H)` of a `(1, 3, H, W)` float input; dynamic sizes fall back to the `imgsz` metadata or 640.
fn input_size(session: &Session, model: &Path) -> Result<InputSize, DetectError> {
    let input = session
        .inputs()
        .first()
        .ok_or_else(|| DetectError::UnsupportedInput { path: model.to_path_buf(), found: "no inputs".to_string() })?;
    let dtype = input.dtype();
    let shape: Vec<i64> = dtype.tensor_shape().map(|s| s.to_vec()).unwrap_or_default();
    let is_f32 = matches!(dtype.tensor_type(), Some(ort::value::TensorElementType::Float32));
    if shape.len() != 4 || shape[1] != 3 || !is_f32 {
        return Err(DetectError::UnsupportedInput { path: model.to_path_buf(), found: format!("{dtype:?}") });
    }
    let meta = session.metadata().ok().and_then(|m| m.custom("imgsz")).and_then(|s| parse_imgsz(&s));
    let h = if shape[2] > 0 { shape[2] as u32 } else { meta.map_or(640, |m| m.1) };
    let w = if shape[3] > 0 { shape[3] as u32 } else { meta.map_or(640, |m| m.0) };
    Ok(InputSize { width: w, height: h, dynamic: shape[2] <= 0 && shape[3] <= 0 })
}

/// `[320, 320]` (ultralytics' `imgsz`, height first) → `(w, h)`.
fn parse_imgsz(s: &str) -> Option<(u32, u32)> {
    let v: Vec<u32> =
        s.trim_matches(|c| c == '[' || c == ']').split(',').filter_map(|x| x.trim().parse().ok()).collect();
    match v.as_slice() {
        [h, w] => Some((*w, *h)),
        [s] => Some((*s, *s)),
        _ => None,
    }
}
