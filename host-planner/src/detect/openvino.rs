//! The same ONNX model through Intel's OpenVINO runtime instead of ONNX Runtime
//! ([`super::ExecutionProvider::OpenVino`], `--provider openvino`).
//!
//! Why a second runtime: on the x86 CPUs the planner runs on, OpenVINO's CPU plugin runs this
//! YOLO11n in well under ONNX Runtime's time at the same FP32 precision (oneDNN kernels with
//! AVX-512/AMX; `benches/detect_compare.sh` measures both on the same file), and with
//! `openvino-bf16` faster again on CPUs with AMX or AVX-512 BF16. ONNX Runtime stays the default;
//! its OpenVINO execution provider would be the tidier route, but the PyPI build of it
//! (`onnxruntime-openvino`, 1.24) is older than the 1.31 API ort speaks.
//!
//! The model's metadata (class names, stride, `imgsz`) is still read by ONNX Runtime (a session
//! without optimisations, dropped at once), so one parser reads every model.
//!
//! Where the library (`libopenvino_c`) is looked for, in order:
//! 1. the path in the detector config (a library file, or a folder holding one, or an `openvino`
//!    Python package folder with `libs/` inside);
//! 2. the `OPENVINO_LIB_PATH` environment variable (same forms);
//! 3. the `openvino` package of `python3` on `PATH`;
//! 4. `site-packages`/`dist-packages` of the usual Python installations.
//!
//! The PyPI wheel `openvino==2026.5.0` ships `openvino/libs/libopenvino_c.so.2650`. The library
//! is loaded once per process.

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use openvino::{CompiledModel, Core, DeviceType, ElementType, InferRequest, Model, PartialShape, RwPropertyKey, Shape, Tensor};

use super::DetectError;

/// The pinned Python package that carries the library.
pub const PIP_PACKAGE: &str = "openvino==2026.5.0";

/// The library this process loaded (the OpenVINO bindings hold it once per process).
static LOADED: Mutex<Option<PathBuf>> = Mutex::new(None);

fn is_library_name(name: &str) -> bool {
    name.starts_with("libopenvino_c.so") || name.eq_ignore_ascii_case("openvino_c.dll") || name == "libopenvino_c.dylib"
}

/// The library inside `dir` (or `dir/libs`, `dir/openvino/libs`), highest version first.
fn library_in_dir(dir: &Path) -> Option<PathBuf> {
    super::runtime::newest_library([dir.to_path_buf(), dir.join("libs"), dir.join("openvino").join("libs")], is_library_name)
}

const OPENVINO: super::runtime::LibrarySearch =
    super::runtime::LibrarySearch { env_var: "OPENVINO_LIB_PATH", package: "openvino", package_subdir: "libs", library_in: library_in_dir };

/// Find the OpenVINO C library (see the module doc for the order). Pure search: loads nothing.
pub fn find_openvino(configured: Option<&Path>) -> Result<PathBuf, DetectError> {
    OPENVINO.find(configured).map_err(|searched| DetectError::OpenVinoMissing { searched })
}

/// Whether an OpenVINO library can be found (for tests and benches that skip without one).
pub fn openvino_available() -> bool {
    LOADED.lock().ok().is_some_and(|g| g.is_some()) || find_openvino(None).is_ok()
}

fn load(configured: Option<&Path>) -> Result<(), DetectError> {
    let mut guard = LOADED.lock().map_err(|_| DetectError::OpenVinoLoad { path: PathBuf::new(), message: "lock poisoned".to_string() })?;
    if guard.is_some() {
        if let Some(p) = configured {
            find_openvino(Some(p))?; // still report a wrong explicit path
        }
        return Ok(());
    }
    let path = find_openvino(configured)?;
    openvino_sys::library::load_from(path.clone()).map_err(|message| DetectError::OpenVinoLoad { path: path.clone(), message })?;
    *guard = Some(path);
    Ok(())
}

/// A [`DetectError::Runtime`] for `model` at an OpenVINO `stage`.
fn runtime_error(model: &Path, stage: &str, message: impl ToString) -> DetectError {
    DetectError::Runtime { path: model.to_path_buf(), stage: format!("OpenVINO: {stage}"), message: message.to_string() }
}

/// `map_err` for an OpenVINO call at `stage`.
fn ov_err(model: &Path, stage: &'static str) -> impl Fn(openvino::InferenceError) -> DetectError + use<> {
    let model = model.to_path_buf();
    move |e| runtime_error(&model, stage, e)
}

/// A model compiled for OpenVINO's CPU plugin, recompiled when the input size changes (once
/// per video: every frame of a video has the same letterbox).
pub(crate) struct OpenVinoEngine {
    // Field order is drop order: what was compiled goes before the model and the core.
    compiled: Option<Compiled>,
    model: Model,
    core: Core,
    model_path: PathBuf,
    /// The model's input has symbolic dimensions (it is reshaped to each input size).
    dynamic: bool,
}

struct Compiled {
    h: usize,
    w: usize,
    // Field order matters: the request goes before the model it came from.
    request: InferRequest,
    input: Tensor,
    _model: CompiledModel,
}

impl std::fmt::Debug for OpenVinoEngine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OpenVinoEngine").field("model", &self.model_path).field("dynamic", &self.dynamic).finish_non_exhaustive()
    }
}

impl OpenVinoEngine {
    /// Load the library (once per process), read `model_path` and set the CPU plugin up:
    /// latency mode, FP32 (or BF16) inference precision, `threads` inference threads.
    pub(crate) fn new(model_path: &Path, library: Option<&Path>, bf16: bool, threads: Option<usize>) -> Result<Self, DetectError> {
        load(library)?;
        let err = |stage| ov_err(model_path, stage);
        let mut core = Core::new().map_err(|e| runtime_error(model_path, "create core", e))?;
        let cpu = DeviceType::CPU;
        core.set_property(&cpu, &RwPropertyKey::HintPerformanceMode, "LATENCY").map_err(err("set PERFORMANCE_HINT"))?;
        core.set_property(&cpu, &RwPropertyKey::HintInferencePrecision, if bf16 { "bf16" } else { "f32" })
            .map_err(err("set INFERENCE_PRECISION_HINT"))?;
        if let Some(n) = threads {
            core.set_property(&cpu, &RwPropertyKey::InferenceNumThreads, &n.to_string()).map_err(err("set INFERENCE_NUM_THREADS"))?;
        }
        let bytes = std::fs::read(model_path).map_err(|e| runtime_error(model_path, "read model", e))?;
        // An ONNX file carries its weights: the weights tensor is empty.
        let no_weights = Tensor::new(ElementType::U8, &Shape::new(&[0]).map_err(err("make weights tensor"))?).map_err(err("make weights tensor"))?;
        let model = core.read_model_from_buffer(&bytes, Some(&no_weights)).map_err(err("read model"))?;
        let dynamic = model.is_dynamic();
        Ok(Self { compiled: None, model, core, model_path: model_path.to_path_buf(), dynamic })
    }

    fn compile(&mut self, h: usize, w: usize) -> Result<Compiled, DetectError> {
        let err = |stage| ov_err(&self.model_path, stage);
        let dims = [1i64, 3, h as i64, w as i64];
        if self.dynamic {
            let shape = PartialShape::new_static(4, &dims).map_err(err("make input shape"))?;
            self.model.reshape_single_input(&shape).map_err(err("reshape input"))?;
        }
        let mut model = self.core.compile_model(&self.model, DeviceType::CPU).map_err(err("compile model"))?;
        let request = model.create_infer_request().map_err(err("create infer request"))?;
        let input = Tensor::new(ElementType::F32, &Shape::new(&dims).map_err(err("make input tensor"))?).map_err(err("make input tensor"))?;
        Ok(Compiled { h, w, request, input, _model: model })
    }

    /// Run one `(1, 3, h, w)` input; the first output goes into `out` (its shape is returned).
    pub(crate) fn run(&mut self, h: usize, w: usize, input: &[f32], out: &mut Vec<f32>) -> Result<Vec<usize>, DetectError> {
        let compiled = match self.compiled.take() {
            Some(c) if c.h == h && c.w == w => c,
            _ => self.compile(h, w)?,
        };
        let err = |stage| ov_err(&self.model_path, stage);
        let c = self.compiled.insert(compiled);
        let raw = c.input.get_raw_data_mut().map_err(err("write input"))?;
        let bytes: &[u8] = bytemuck::cast_slice(input);
        if raw.len() != bytes.len() {
            return Err(runtime_error(&self.model_path, "write input", format!("input tensor holds {} bytes, the letterbox made {}", raw.len(), bytes.len())));
        }
        raw.copy_from_slice(bytes);
        c.request.set_input_tensor(&c.input).map_err(err("set input"))?;
        c.request.infer().map_err(err("run"))?;
        let output = c.request.get_output_tensor_by_index(0).map_err(err("read output"))?;
        let dims: Vec<usize> = output.get_shape().map_err(err("read output shape"))?.get_dimensions().iter().map(|d| (*d).max(0) as usize).collect();
        if output.get_element_type().map_err(err("read output type"))? != ElementType::F32 {
            return Err(runtime_error(&self.model_path, "read output", "the first output is not float32"));
        }
        out.clear();
        out.extend(output.get_raw_data().map_err(err("read output"))?.chunks_exact(4).map(|b| f32::from_ne_bytes([b[0], b[1], b[2], b[3]])));
        Ok(dims)
    }
}
