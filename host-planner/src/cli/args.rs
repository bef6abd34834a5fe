//! Options shared by several subcommands, and the parsers that check a flag's value before any
//! work: a duration, a speed or a tolerance that is not a finite number in its range is a usage
//! error (exit 2) naming the flag and the range, never a panic or a silent clamp.

use std::path::PathBuf;

use host_planner::detect::{DetectError, DetectorConfig, ExecutionProvider, SHIPPED_MODEL};
use host_planner::pipeline::resolve_model;
use host_planner::trajectory::PoseMethod;
use shared_types::planner_to_robot::MAX_SPEED_MM_S;

/// A finite number within `min..=max`, or a message that states the range and what was given.
fn number_within(text: &str, min: f64, max: f64, unit: &str) -> Result<f64, String> {
    let v: f64 = text.trim().parse().map_err(|_| format!("expected a number of {unit} within {min}..={max}, got `{text}`"))?;
    if v.is_finite() && (min..=max).contains(&v) {
        Ok(v)
    } else {
        Err(format!("must be a finite number of {unit} within {min}..={max}, got {v}"))
    }
}

/// Shortest and longest `--timeout-s`, s.
pub const TIMEOUT_RANGE_S: (f64, f64) = (0.1, 3600.0);

/// `--timeout-s`: seconds within [`TIMEOUT_RANGE_S`].
pub fn timeout_s(text: &str) -> Result<f64, String> {
    number_within(text, TIMEOUT_RANGE_S.0, TIMEOUT_RANGE_S.1, "seconds")
}

/// Largest `--speed-m-s`: the protocol's speed limit, m/s.
pub const MAX_SPEED_M_S: f64 = MAX_SPEED_MM_S as f64 / 1000.0;

/// `--speed-m-s`: m/s above 0 and at most [`MAX_SPEED_M_S`] (the plan is also capped at the
/// robot's `limits.max_linear_m_s`).
pub fn speed_m_s(text: &str) -> Result<f64, String> {
    let v = number_within(text, 0.0, MAX_SPEED_M_S, "m/s")?;
    if v > 0.0 { Ok(v) } else { Err(format!("must be above 0 m/s (and at most {MAX_SPEED_M_S}), got {v}")) }
}

/// Smallest and largest `--goal-tolerance-m` (what the plan's millimetre field holds), m.
pub const GOAL_TOLERANCE_RANGE_M: (f64, f64) = (0.001, 5.0);

/// `--goal-tolerance-m`: m within [`GOAL_TOLERANCE_RANGE_M`].
pub fn goal_tolerance_m(text: &str) -> Result<f64, String> {
    number_within(text, GOAL_TOLERANCE_RANGE_M.0, GOAL_TOLERANCE_RANGE_M.1, "m")
}

/// The detector's model and runtime (every subcommand that detects, `demo` included).
#[derive(Debug, Clone, clap::Args)]
pub struct ModelArgs {
    /// The YOLO ONNX model.
    #[arg(long, value_name = "FILE", default_value = SHIPPED_MODEL)]
    pub model: PathBuf,
    /// The ONNX Runtime library (file or folder); default: ORT_DYLIB_PATH, then pip's onnxruntime.
    #[arg(long, value_name = "PATH")]
    pub onnxruntime: Option<PathBuf>,
    /// The OpenVINO C library (file or folder) for `--provider openvino`; default:
    /// OPENVINO_LIB_PATH, then pip's openvino.
    #[arg(long, value_name = "PATH")]
    pub openvino: Option<PathBuf>,
    /// Execution provider: cpu, cuda[:N], tensorrt[:N], tensorrt-fp16[:N] (ONNX Runtime), or
    /// openvino / openvino-bf16 (the same model through Intel's OpenVINO runtime on the CPU;
    /// `pip install openvino==2026.5.0`).
    #[arg(long, default_value = "cpu")]
    pub provider: String,
}

/// The refiner and dreamer backends by name with their options (`plan`, `eval`).
#[derive(Debug, Clone, clap::Args)]
pub struct BackendArgs {
    /// Refiner backend: builtin (offline) or openai (a VLM server; see --refiner-opt).
    #[arg(long, default_value = "builtin")]
    pub refiner: String,
    /// Refiner setting `key=value` (repeatable), e.g. base_url=http://gpu:8000/v1.
    #[arg(long = "refiner-opt", value_name = "KEY=VALUE")]
    pub refiner_opts: Vec<String>,
    /// Dreamer backend: builtin (offline), cosmos (a local cosmos-predict2.5 checkout, 1.3.1 or
    /// later) or cosmos-http (NVIDIA's Cosmos NIM API, POST /v1/infer).
    #[arg(long, default_value = "builtin")]
    pub dreamer: String,
    /// Dreamer setting `key=value` (repeatable).
    #[arg(long = "dreamer-opt", value_name = "KEY=VALUE")]
    pub dreamer_opts: Vec<String>,
    /// A dream server to run candidates on, in parallel with the others (repeatable):
    /// `LABEL[:KEY=VALUE,...]`, the options added to the --dreamer-opt ones for that server, e.g.
    /// `--dream-server a:base_url=http://gpu1:8000 --dream-server b:base_url=http://gpu2:8000`.
    /// Each server dreams one candidate at a time; the report names each candidate's server.
    #[arg(long = "dream-server", value_name = "LABEL[:KEY=VALUE,...]")]
    pub dream_servers: Vec<String>,
    /// A VLM judge of each dream beside the geometric checks: `openai` (an OpenAI-compatible
    /// server, configured like the openai refiner with --judge-opt). Off by default.
    #[arg(long, value_name = "BACKEND")]
    pub judge: Option<String>,
    /// Judge setting `key=value` (repeatable; the openai refiner's keys: base_url, model,
    /// dialect, api_key_env, …).
    #[arg(long = "judge-opt", value_name = "KEY=VALUE")]
    pub judge_opts: Vec<String>,
}

impl BackendArgs {
    /// The built-in refiner and dreamer.
    pub fn builtin() -> Self {
        Self { refiner: "builtin".into(), refiner_opts: Vec::new(), dreamer: "builtin".into(), dreamer_opts: Vec::new(), dream_servers: Vec::new(), judge: None, judge_opts: Vec::new() }
    }

    /// The refiner's choice.
    pub fn refiner(&self) -> host_planner::pipeline::from_scene::BackendChoice<'_> {
        host_planner::pipeline::from_scene::BackendChoice { name: &self.refiner, options: &self.refiner_opts }
    }

    /// The judge, if one is asked for; a bad name or option is the user's error (exit 3).
    pub fn judge(&self) -> Result<Option<Box<dyn host_planner::verify::judge::DreamJudge>>, String> {
        match self.judge.as_deref() {
            None => Ok(None),
            Some("openai") => {
                let cfg = host_planner::refine::openai::OpenAiConfig::default().with_options(&self.judge_opts).map_err(|e| format!("--judge-opt: {e}"))?;
                let judge = host_planner::verify::judge::OpenAiJudge::new(cfg).map_err(|e| format!("--judge openai: {e}"))?;
                Ok(Some(Box::new(judge)))
            }
            Some(other) => Err(format!("--judge {other}: unknown judge (openai)")),
        }
    }

    /// The dreamer's choice.
    pub fn dreamer(&self) -> host_planner::pipeline::from_scene::BackendChoice<'_> {
        host_planner::pipeline::from_scene::BackendChoice { name: &self.dreamer, options: &self.dreamer_opts }
    }
}

/// Detector options shared by `plan` and `extract`.
#[derive(Debug, Clone, clap::Args)]
pub struct DetectorArgs {
    /// The model and runtime.
    #[command(flatten)]
    pub runtime: ModelArgs,
    /// Pad every frame to the model's full square input even when it accepts any size (the
    /// default for such a model is the smallest stride-aligned rectangle: same pixels, less work).
    #[arg(long)]
    pub square_input: bool,
    /// Search every whole frame at the model's size instead of tracking the robot in a crop
    /// around its predicted box (the default: whole frames only until the robot is found, when
    /// the crop misses, and where a crop would be no sharper).
    #[arg(long)]
    pub whole_frame: bool,
    /// Take the robot's boxes from a CSV (`frame,x0,y0,x1,y1[,class[,score]]`, pixels) instead of
    /// running the detector.
    #[arg(long, value_name = "CSV")]
    pub boxes: Option<PathBuf>,
}

impl DetectorArgs {
    /// The detector these options describe (a `--provider` that is not one is an error).
    pub fn config(&self) -> Result<DetectorConfig, DetectError> {
        let mut cfg = DetectorConfig::new(resolve_model(&self.runtime.model));
        cfg.onnxruntime = self.runtime.onnxruntime.clone();
        cfg.openvino = self.runtime.openvino.clone();
        cfg.execution_provider = ExecutionProvider::parse(&self.runtime.provider)?;
        cfg.square_input = self.square_input;
        if self.whole_frame {
            cfg.crop = None;
        }
        Ok(cfg)
    }
}

/// Extraction options shared by the subcommands.
#[derive(Debug, Clone, clap::Args)]
pub struct ExtractionArgs {
    /// How the robot's ground position is measured from its box.
    #[arg(long, value_enum, default_value = "ground-fit")]
    pub method: MethodArg,
    /// Longest run of frames without the robot that is interpolated.
    #[arg(long, default_value_t = 8)]
    pub max_gap_frames: usize,
    /// Goal tolerance written into the plan, m (0.001 to 5).
    #[arg(long, default_value_t = 0.05, value_parser = goal_tolerance_m)]
    pub goal_tolerance_m: f64,
    /// Speed cap for the plan, m/s, above 0 and at most 10 (default: the robot's limit, or the
    /// task's speed; the robot's limit caps it).
    #[arg(long, value_parser = speed_m_s)]
    pub speed_m_s: Option<f64>,
    /// Do not write annotated.mp4.
    #[arg(long)]
    pub no_video: bool,
    /// Do not write run.mcap (the run as an MCAP recording for Foxglove, Rerun and ROS 2 tools).
    #[arg(long)]
    pub no_mcap: bool,
    /// Print one JSON object with the outcome on stdout.
    #[arg(long)]
    pub json: bool,
}

impl ExtractionArgs {
    /// The extraction's settings these options describe (`plan`, `eval`), with the plan's id
    /// from its creation time.
    pub fn settings(&self, created_unix_ms: u64) -> host_planner::pipeline::from_scene::ExtractSettings {
        host_planner::pipeline::from_scene::ExtractSettings {
            trajectory: host_planner::trajectory::TrajectoryConfig { method: self.method.into(), max_gap_frames: self.max_gap_frames, ..Default::default() },
            camera_motion: host_planner::camera_motion::CameraMotionConfig::default(),
            annotate_video: !self.no_video,
            record_mcap: !self.no_mcap,
            speed_m_s: self.speed_m_s,
            goal_tolerance_m: self.goal_tolerance_m,
            plan_id: (created_unix_ms / 1000) as u32,
            created_unix_ms,
        }
    }
}

/// `--method` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum MethodArg {
    /// The ground-constrained fit of the body box (default).
    GroundFit,
    /// The paper's IPPE on the detection's corners.
    IppeBbox,
}

impl From<MethodArg> for PoseMethod {
    fn from(m: MethodArg) -> Self {
        match m {
            MethodArg::GroundFit => PoseMethod::GroundFit,
            MethodArg::IppeBbox => PoseMethod::IppeBbox,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flag_values_outside_their_range_are_refused() {
        assert_eq!(timeout_s("5"), Ok(5.0));
        for bad in ["nan", "NaN", "inf", "-1", "0", "1e300", "x"] {
            assert!(timeout_s(bad).is_err(), "{bad}");
        }
        assert_eq!(speed_m_s("0.4"), Ok(0.4));
        for bad in ["nan", "0", "-0.1", "11", "1e300"] {
            assert!(speed_m_s(bad).is_err(), "{bad}");
        }
        assert_eq!(goal_tolerance_m("0.05"), Ok(0.05));
        for bad in ["nan", "0", "5.1", "-1"] {
            assert!(goal_tolerance_m(bad).is_err(), "{bad}");
        }
        assert!(timeout_s("nan").unwrap_err().contains("0.1..=3600"));
    }
}
