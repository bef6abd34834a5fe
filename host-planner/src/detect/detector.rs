//! The ONNX Runtime session around a YOLO model: letterbox → run → decode → frame pixels.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use ort::session::Session;
use ort::value::TensorRef;

use super::decode::{decode_nms, decode_raw, Candidate, OutputLayout};
use super::{runtime, Detection, DetectError, DetectorConfig, ExecutionProvider, Letterbox};
use crate::video::Frame;

/// Wall-clock time of the three stages of the last [`Detector::detect`] call.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct StageTimes {
    /// Letterbox + normalisation into the input tensor.
    pub preprocess: Duration,
    /// `Session::run`.
    pub inference: Duration,
    /// Decoding, NMS and mapping boxes back to the frame.
    pub postprocess: Duration,
}

/// A loaded YOLO detector. Not `Sync`: one per thread.
#[derive(Debug)]
pub struct Detector {
    session: Session,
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
    last_times: StageTimes,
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
        };
        builder = builder
            .with_execution_providers(eps)
            .map_err(rt_err(&model, "register execution provider"))?;
        let session = builder.commit_from_file(&model).map_err(rt_err(&model, "load model"))?;

        let InputSize { width: input_w, height: input_h, dynamic: dynamic_size } = input_size(&session, &model)?;
        let stride = session
            .metadata()
            .ok()
            .and_then(|m| m.custom("stride"))
            .and_then(|s| s.trim().parse::<u32>().ok())
            .filter(|s| *s > 0)
            .unwrap_or(32);
        let meta_names = session.metadata().ok().and_then(|m| m.custom("names")).and_then(|s| super::parse_names(&s));
        let names = config.class_names.clone().or(meta_names).unwrap_or_default();
        let input = vec![0.0; 3 * input_w as usize * input_h as usize];
        Ok(Self {
            session,
            model,
            input_w,
            input_h,
            dynamic_size,
            stride,
            names,
            config: config.clone(),
            input,
            last_times: StageTimes::default(),
        })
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
        let t0 = Instant::now();
        let expected = width as usize * height as usize * 3;
        if rgb.len() != expected || width == 0 || height == 0 {
            return Err(DetectError::BadFrame { frame: index, width, height, expected, found: rgb.len() });
        }
        let lb = self.letterbox_for(width, height);
        self.input.resize(lb.tensor_len(), 0.0);
        lb.fill_tensor(rgb, &mut self.input);
        let t1 = Instant::now();

        let shape = [1usize, 3, lb.input_h as usize, lb.input_w as usize];
        let tensor = TensorRef::from_array_view((shape, self.input.as_slice())).map_err(rt_err(&self.model, "make input tensor"))?;
        let outputs = self.session.run(ort::inputs![tensor]).map_err(rt_err(&self.model, "run"))?;
        let t2 = Instant::now();
        let (out_shape, data) = outputs[0].try_extract_tensor::<f32>().map_err(rt_err(&self.model, "read output"))?;
        let dims: Vec<usize> = out_shape.iter().map(|d| (*d).max(0) as usize).collect();
        let classes = (!self.names.is_empty()).then_some(self.names.len());
        let layout = OutputLayout::from_shape(&dims, classes)?;
        let view = ndarray::ArrayView3::from_shape((dims[0], dims[1], dims[2]), data)
            .map_err(|e| DetectError::UnsupportedOutput { shape: dims.clone(), expected: e.to_string() })?;
        let cands = match layout {
            OutputLayout::Raw { .. } => decode_raw(view, self.config.confidence, self.config.iou, self.config.max_detections)?,
            OutputLayout::Nms { .. } => decode_nms(view, self.config.confidence, self.config.max_detections)?,
        };
        drop(outputs);
        let dets = self.to_frame(&lb, cands);
        let t3 = Instant::now();
        self.last_times = StageTimes { preprocess: t1 - t0, inference: t2 - t1, postprocess: t3 - t2 };
        Ok(dets)
    }

    fn to_frame(&self, lb: &Letterbox, cands: Vec<Candidate>) -> Vec<Detection> {
        cands
            .into_iter()
            .map(|c| Detection {
                class_id: c.class_id,
                class_name: self.names.get(c.class_id).cloned().unwrap_or_else(|| format!("class{}", c.class_id)),
                score: c.score,
                bbox: lb.box_frame_from_input(c.bbox),
            })
            .filter(|d| d.bbox.area() > 0.0)
            .collect()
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
