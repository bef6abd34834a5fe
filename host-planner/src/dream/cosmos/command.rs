//! The Cosmos command backend: write the spec, run `examples/inference.py`, collect the video.
//!
//! Layout under the request's `out_dir`:
//! ```text
//! out_dir/
//!   dream.mp4                  the collected video (moved from cosmos/outputs/dream.mp4)
//!   cosmos/input.png           the scene as 8-bit RGB (the photo's own bytes when it already is,
//!                              with a lower-case extension Cosmos accepts; else a converted PNG)
//!   cosmos/spec.json           the inference spec
//!   cosmos/outputs/            the script's OUTDIR (config.yaml, dream.json)
//!   cosmos/cosmos.log          everything the command printed (stdout and stderr)
//! ```
//!
//! Supported upstream: cosmos-predict2.5 [`MIN_VERSION`] or later (the version is read from the
//! checkout's `cosmos_predict2/__about__.py`, or `pyproject.toml` for releases without it; see
//! [`checkout_version`]). The first release (pyproject 1.0.9) takes the spec file positionally and
//! a `samples` spec without `name`/`num_steps`; it is refused before anything runs.
//! Several GPUs run `PYTHON -m torch.distributed.run --nproc_per_node=N` with the configured
//! interpreter (the same as `torchrun`, without needing the venv's `bin/` on `PATH`).
//!
//! The child runs in its own process group in the checkout; on cancellation or timeout the whole
//! group (torchrun and its workers included) gets SIGTERM, then SIGKILL after a grace period.

use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::os::unix::process::CommandExt as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use serde_json::json;

use super::CosmosSettings;
use crate::cancel::CancelToken;
use crate::dream::{probe_video, read_scene_rgb, Dream, DreamError, DreamRequest, Dreamer};

/// The oldest cosmos-predict2.5 release this backend is written for: its `examples/inference.py`
/// takes `-i SPEC -o OUTDIR --model NAME` and its `InferenceArguments` have `name`, `num_steps`,
/// `guidance` 0–7 and `resolution "H,W"` (read at upstream commit e52f2760, `__version__ = "1.3.1"`).
pub const MIN_VERSION: (u32, u32, u32) = (1, 3, 1);

/// The cosmos-predict2.5 version of a checkout: `__version__` in `cosmos_predict2/__about__.py`
/// (1.3.1 and later; the package's `pyproject.toml` reads its version from there), else a static
/// `version = "…"` in `pyproject.toml` (the first release, 1.0.9). `Err` says what was found.
pub fn checkout_version(checkout: &Path) -> Result<(u32, u32, u32), String> {
    let parse = |v: &str| -> Option<(u32, u32, u32)> {
        let mut it = v.trim().split('.').map(|p| p.chars().take_while(char::is_ascii_digit).collect::<String>().parse::<u32>().ok());
        Some((it.next()??, it.next().flatten().unwrap_or(0), it.next().flatten().unwrap_or(0)))
    };
    let quoted = |line: &str| line.split_once('=').map(|(_, v)| v.trim().trim_matches(|c| c == '"' || c == '\'').to_string());
    if let Ok(text) = std::fs::read_to_string(checkout.join("cosmos_predict2/__about__.py")) {
        let v = text.lines().find(|l| l.trim_start().starts_with("__version__")).and_then(quoted);
        return v.as_deref().and_then(parse).ok_or_else(|| format!("unreadable (cosmos_predict2/__about__.py has no __version__ = \"X.Y.Z\": {v:?})"));
    }
    match std::fs::read_to_string(checkout.join("pyproject.toml")) {
        Ok(text) => {
            let v = text.lines().find(|l| l.trim_start().starts_with("version") && l.contains('=')).and_then(quoted);
            v.as_deref().and_then(parse).ok_or_else(|| "unknown (no cosmos_predict2/__about__.py, and pyproject.toml states no version)".to_string())
        }
        Err(_) => Err("unknown (neither cosmos_predict2/__about__.py nor pyproject.toml is there)".to_string()),
    }
}

/// How much of the child's log goes to stderr (all of it always goes to `cosmos.log`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LogEcho {
    /// Nothing.
    Off,
    /// Denoising progress ("cosmos: step 14/35") and error lines.
    Progress,
    /// Every line.
    All,
}

/// Settings of the command backend (a `[dreamer.cosmos]` table or `--dreamer-opt key=value`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CosmosCommandConfig {
    /// The `cosmos-predict2.5` checkout (the command's working directory).
    pub checkout: PathBuf,
    /// Python interpreter (the checkout's environment, e.g. `.venv/bin/python`).
    pub python: String,
    /// The inference script, relative to the checkout.
    pub script: PathBuf,
    /// GPUs: more than 1 runs `PYTHON -m torch.distributed.run --nproc_per_node=N` (context
    /// parallelism), with the configured interpreter.
    pub gpus: u32,
    /// Check the checkout's cosmos-predict2.5 version against [`MIN_VERSION`] before running
    /// (not done for a custom `command`).
    pub version_check: bool,
    /// A full command instead of the default, with `{spec}`, `{out_dir}`, `{model}` and
    /// `{checkout}` replaced; the first element is the program.
    pub command: Option<Vec<String>>,
    /// Extra arguments appended to the default command (e.g. `--disable-guardrails`,
    /// `--offload-diffusion-model`).
    pub extra_args: Vec<String>,
    /// Extra environment variables (e.g. `COSMOS_ENABLE_SAGE_ATTN=1`, `CUDA_VISIBLE_DEVICES`).
    pub env: BTreeMap<String, String>,
    /// Longest allowed run, s (model loading included).
    pub timeout_s: f64,
    /// Grace period between SIGTERM and SIGKILL, s.
    pub kill_grace_s: f64,
    /// What to echo to stderr.
    pub log_echo: LogEcho,
    /// Model and generation settings.
    pub generation: CosmosSettings,
}

impl Default for CosmosCommandConfig {
    fn default() -> Self {
        Self {
            checkout: PathBuf::from("cosmos-predict2.5"),
            python: "python".into(),
            script: PathBuf::from("examples/inference.py"),
            gpus: 1,
            version_check: true,
            command: None,
            extra_args: vec![],
            env: BTreeMap::new(),
            timeout_s: 3600.0,
            kill_grace_s: 10.0,
            log_echo: LogEcho::Progress,
            generation: CosmosSettings::default(),
        }
    }
}

impl CosmosCommandConfig {
    /// Set one field from text (for `--dreamer-opt key=value`); generation keys (`model`,
    /// `guidance`, `num_steps`, `resolution`, …) included. `extra_args` and `command` split on
    /// whitespace; `env` takes `NAME=VALUE` and adds one variable.
    pub fn set(&mut self, key: &str, value: &str) -> Result<(), DreamError> {
        let num = |v: &str| -> Result<f64, DreamError> {
            v.parse::<f64>().ok().filter(|x| x.is_finite()).ok_or_else(|| DreamError::Config { field: key.into(), reason: format!("must be a number, got \"{v}\"") })
        };
        match key {
            "checkout" => self.checkout = PathBuf::from(value),
            "python" => self.python = value.to_string(),
            "script" => self.script = PathBuf::from(value),
            "gpus" => {
                self.gpus = value.parse().map_err(|_| DreamError::Config { field: "gpus".into(), reason: format!("must be a whole number ≥ 1, got \"{value}\"") })?
            }
            "version_check" => {
                self.version_check = match value {
                    "true" | "yes" | "1" => true,
                    "false" | "no" | "0" => false,
                    other => return Err(DreamError::Config { field: "version_check".into(), reason: format!("must be true or false, got \"{other}\"") }),
                }
            }
            "command" => self.command = (!value.trim().is_empty()).then(|| value.split_whitespace().map(str::to_string).collect()),
            "extra_args" => self.extra_args = value.split_whitespace().map(str::to_string).collect(),
            "env" => {
                let (k, v) = value.split_once('=').ok_or_else(|| DreamError::Config { field: "env".into(), reason: format!("must be NAME=VALUE, got \"{value}\"") })?;
                self.env.insert(k.to_string(), v.to_string());
            }
            "timeout_s" => self.timeout_s = num(value)?,
            "kill_grace_s" => self.kill_grace_s = num(value)?,
            "log_echo" => {
                self.log_echo = match value {
                    "off" => LogEcho::Off,
                    "progress" => LogEcho::Progress,
                    "all" => LogEcho::All,
                    other => return Err(DreamError::Config { field: "log_echo".into(), reason: format!("must be off, progress or all, got \"{other}\"") }),
                }
            }
            other => {
                if !self.generation.set(other, value)? {
                    return Err(DreamError::Config {
                        field: other.into(),
                        reason: "is not a setting of the cosmos dreamer (checkout, python, script, gpus, version_check, command, extra_args, env, timeout_s, kill_grace_s, log_echo, model, guidance, num_steps, resolution, negative_prompt, max_pixels)".into(),
                    });
                }
            }
        }
        Ok(())
    }

    /// Apply `key=value` options in order (`--dreamer-opt …`).
    pub fn with_options<S: AsRef<str>>(mut self, options: &[S]) -> Result<Self, DreamError> {
        crate::dream::apply_options(options, |k, v| self.set(k, v))?;
        Ok(self)
    }

    /// Check every field (not the checkout's existence: that is checked when dreaming).
    pub fn validate(&self) -> Result<(), DreamError> {
        self.generation.validate()?;
        let bad = |field: &str, reason: String| Err(DreamError::Config { field: field.into(), reason });
        if self.gpus == 0 || self.gpus > 64 {
            return bad("gpus", format!("must be 1–64, got {}", self.gpus));
        }
        if !(self.timeout_s.is_finite() && self.timeout_s > 0.0 && self.timeout_s <= super::MAX_TIMEOUT_S) {
            return bad("timeout_s", format!("must be in (0, {}] s, got {}", super::MAX_TIMEOUT_S, self.timeout_s));
        }
        if !(self.kill_grace_s.is_finite() && self.kill_grace_s >= 0.0 && self.kill_grace_s <= 600.0) {
            return bad("kill_grace_s", format!("must be in [0, 600], got {}", self.kill_grace_s));
        }
        if let Some(c) = &self.command
            && c.is_empty()
        {
            return bad("command", "must name a program".into());
        }
        Ok(())
    }

    /// The argument vector for one run.
    pub fn argv(&self, spec: &Path, out_dir: &Path) -> Vec<String> {
        let spec_s = spec.display().to_string();
        let out_s = out_dir.display().to_string();
        if let Some(template) = &self.command {
            return template
                .iter()
                .map(|a| {
                    a.replace("{spec}", &spec_s)
                        .replace("{out_dir}", &out_s)
                        .replace("{model}", &self.generation.model)
                        .replace("{checkout}", &self.checkout.display().to_string())
                })
                .collect();
        }
        let mut argv = vec![self.python.clone()];
        if self.gpus > 1 {
            // `torchrun` is this module's console script; through the configured interpreter it
            // runs in the checkout's environment even when that venv is not activated.
            argv.extend(["-m".to_string(), "torch.distributed.run".to_string(), format!("--nproc_per_node={}", self.gpus)]);
        }
        argv.push(self.script.display().to_string());
        argv.extend(["-i".to_string(), spec_s, "-o".to_string(), out_s, "--model".to_string(), self.generation.model.clone()]);
        argv.extend(self.extra_args.iter().cloned());
        argv
    }
}

/// The Cosmos-Predict 2.5 command backend.
#[derive(Debug, Clone)]
pub struct CosmosCommandDreamer {
    config: CosmosCommandConfig,
}

/// Name of the sample in the spec, and so of the video (`NAME.mp4`).
const SAMPLE_NAME: &str = "dream";
/// Lines of log kept for error messages.
const TAIL_LINES: usize = 25;

impl CosmosCommandDreamer {
    /// Validate the config.
    pub fn new(config: CosmosCommandConfig) -> Result<Self, DreamError> {
        config.validate()?;
        Ok(Self { config })
    }

    /// The settings in use.
    pub fn config(&self) -> &CosmosCommandConfig {
        &self.config
    }

    fn check_checkout(&self) -> Result<PathBuf, DreamError> {
        let c = &self.config.checkout;
        if !c.is_dir() {
            return Err(DreamError::MissingCheckout { path: c.clone(), reason: "the folder does not exist".into() });
        }
        if self.config.command.is_none() && !c.join(&self.config.script).is_file() {
            return Err(DreamError::MissingCheckout {
                path: c.clone(),
                reason: format!("it has no {} (is this a cosmos-predict2.5 checkout?)", self.config.script.display()),
            });
        }
        if self.config.command.is_none() && self.config.version_check {
            let supported = format!("{}.{}.{} or later", MIN_VERSION.0, MIN_VERSION.1, MIN_VERSION.2);
            match checkout_version(c) {
                Ok(v) if v >= MIN_VERSION => {}
                Ok(v) => return Err(DreamError::CheckoutVersion { path: c.clone(), found: format!("{}.{}.{}", v.0, v.1, v.2), supported }),
                Err(found) => return Err(DreamError::CheckoutVersion { path: c.clone(), found, supported }),
            }
        }
        std::fs::canonicalize(c).map_err(|e| DreamError::io(c, e))
    }
}

/// Read a stream, splitting on `\n` and `\r` (tqdm redraws its bar with `\r`), sending lines.
fn pump(mut r: impl Read, tx: mpsc::Sender<String>) {
    let mut buf = [0u8; 4096];
    let mut line = Vec::new();
    loop {
        match r.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(n) => {
                for &b in &buf[..n] {
                    if b == b'\n' || b == b'\r' {
                        if !line.is_empty() {
                            let _ = tx.send(String::from_utf8_lossy(&line).into_owned());
                            line.clear();
                        }
                    } else {
                        line.push(b);
                    }
                }
            }
        }
    }
    if !line.is_empty() {
        let _ = tx.send(String::from_utf8_lossy(&line).into_owned());
    }
}

/// A tqdm-style `N/M [` progress count in a log line.
pub(crate) fn parse_progress(line: &str) -> Option<(u64, u64)> {
    let idx = line.find('|').map_or(0, |i| i + 1);
    let rest = &line[idx..];
    let bracket = rest.find(" [")?;
    let token = rest[..bracket].split_whitespace().last()?;
    let (a, b) = token.split_once('/')?;
    let (a, b) = (a.parse().ok()?, b.parse().ok()?);
    (b > 0 && a <= b).then_some((a, b))
}

fn is_alarming(line: &str) -> bool {
    ["ERROR", "CRITICAL", "Error", "Traceback", "Guardrail blocked", "Saved video"].iter().any(|w| line.contains(w))
}

/// Signal the child's process group.
fn signal_group(child: &Child, sig: nix::sys::signal::Signal) {
    if let Ok(pid) = i32::try_from(child.id()) {
        let _ = nix::sys::signal::killpg(nix::unistd::Pid::from_raw(pid), sig);
    }
}

/// SIGTERM the group, wait up to `grace`, then SIGKILL; reap the child.
fn stop_group(child: &mut Child, grace: Duration) {
    signal_group(child, nix::sys::signal::Signal::SIGTERM);
    let until = Instant::now() + grace;
    while Instant::now() < until {
        if matches!(child.try_wait(), Ok(Some(_))) {
            // The leader is gone; make sure no worker outlives it.
            signal_group(child, nix::sys::signal::Signal::SIGKILL);
            return;
        }
        std::thread::sleep(CancelToken::POLL_INTERVAL);
    }
    signal_group(child, nix::sys::signal::Signal::SIGKILL);
    let _ = child.kill();
    let _ = child.wait();
}

fn tail(lines: &std::collections::VecDeque<String>) -> String {
    lines.iter().cloned().collect::<Vec<_>>().join("\n")
}

fn listing(dir: &Path) -> String {
    match std::fs::read_dir(dir) {
        Ok(entries) => {
            let mut names: Vec<String> = entries.filter_map(Result::ok).map(|e| e.file_name().to_string_lossy().into_owned()).collect();
            names.sort();
            if names.is_empty() {
                "an empty folder".into()
            } else {
                names.join(", ")
            }
        }
        Err(_) => format!("no folder {}", dir.display()),
    }
}

impl Dreamer for CosmosCommandDreamer {
    fn name(&self) -> &str {
        "cosmos"
    }

    fn cache_fingerprint(&self) -> Option<String> {
        // The checkout and command matter only through the model they run; the GPU count does not
        // change the video (context parallelism splits frames, same seed, same result).
        Some(json!({"backend": "cosmos-command", "generation": self.config.generation.fingerprint()}).to_string())
    }

    /// Over 120 lines: spec, process group, log echo, timeout and cancel polling, output checks in
    /// the order they happen, sharing the child and its log; split when it next grows.
    fn dream(&self, req: &DreamRequest<'_>) -> Result<Dream, DreamError> {
        let cfg = &self.config;
        let g = &cfg.generation;
        let checkout = self.check_checkout()?;
        let (scene, transform) = read_scene_rgb(req.scene_path, g.max_pixels, g.width, g.height)?;
        let (bytes, header) = (&scene.bytes, scene.header);
        if req.cancel.is_cancelled() {
            return Err(DreamError::Cancelled);
        }

        std::fs::create_dir_all(req.out_dir).map_err(|e| DreamError::io(req.out_dir, e))?;
        let out_dir = std::fs::canonicalize(req.out_dir).map_err(|e| DreamError::io(req.out_dir, e))?;
        let work = out_dir.join("cosmos");
        let outputs = work.join("outputs");
        std::fs::create_dir_all(&outputs).map_err(|e| DreamError::io(&outputs, e))?;
        let input = work.join(format!("input.{}", header.extension));
        std::fs::write(&input, bytes).map_err(|e| DreamError::io(&input, e))?;
        let expected = outputs.join(format!("{SAMPLE_NAME}.mp4"));
        if expected.exists() {
            std::fs::remove_file(&expected).map_err(|e| DreamError::io(&expected, e))?;
        }
        let spec_path = work.join("spec.json");
        let spec = g.spec(SAMPLE_NAME, &req.task.prompt, &input.display().to_string(), req.seed);
        let spec_text = serde_json::to_string_pretty(&spec).map_err(|e| DreamError::io(&spec_path, e))?;
        std::fs::write(&spec_path, spec_text).map_err(|e| DreamError::io(&spec_path, e))?;

        let argv = cfg.argv(&spec_path, &outputs);
        let Some((program, args)) = argv.split_first() else {
            return Err(DreamError::Config { field: "command".into(), reason: "must name a program".into() });
        };
        let log_path = work.join("cosmos.log");
        let mut log = std::fs::File::create(&log_path).map_err(|e| DreamError::io(&log_path, e))?;
        let _ = writeln!(log, "$ (cd {} && {})", checkout.display(), argv.join(" "));

        let mut cmd = Command::new(program);
        cmd.args(args)
            .current_dir(&checkout)
            .envs(&cfg.env)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .process_group(0);
        let mut child = cmd.spawn().map_err(|e| DreamError::CommandNotFound { program: program.clone(), reason: e.to_string() })?;

        let (tx, rx) = mpsc::channel();
        let mut pumps = vec![];
        if let Some(out) = child.stdout.take() {
            let tx = tx.clone();
            pumps.push(std::thread::spawn(move || pump(out, tx)));
        }
        if let Some(err) = child.stderr.take() {
            let tx = tx.clone();
            pumps.push(std::thread::spawn(move || pump(err, tx)));
        }
        drop(tx);

        let started = Instant::now();
        let timeout = Duration::from_secs_f64(cfg.timeout_s);
        let grace = Duration::from_secs_f64(cfg.kill_grace_s);
        let mut last_lines = std::collections::VecDeque::with_capacity(TAIL_LINES);
        let mut last_step = None;
        let mut guardrail = false;
        let mut status = None;
        let mut streams_open = true;
        loop {
            match rx.recv_timeout(CancelToken::POLL_INTERVAL) {
                Ok(line) => {
                    let _ = writeln!(log, "{line}");
                    guardrail |= line.contains("Guardrail blocked");
                    let progress = parse_progress(&line);
                    match cfg.log_echo {
                        LogEcho::Off => {}
                        LogEcho::All => eprintln!("cosmos | {line}"),
                        LogEcho::Progress => {
                            if let Some((a, b)) = progress {
                                if last_step != progress {
                                    eprintln!("cosmos: step {a}/{b}");
                                }
                            } else if is_alarming(&line) {
                                eprintln!("cosmos | {line}");
                            }
                        }
                    }
                    if progress.is_some() {
                        last_step = progress;
                    }
                    if last_lines.len() == TAIL_LINES {
                        last_lines.pop_front();
                    }
                    last_lines.push_back(line);
                }
                Err(mpsc::RecvTimeoutError::Disconnected) => streams_open = false,
                Err(mpsc::RecvTimeoutError::Timeout) => {}
            }
            if req.cancel.is_cancelled() {
                let _ = writeln!(log, "[dreamtonav] cancelled: stopping the process group");
                stop_group(&mut child, grace);
                return Err(DreamError::Cancelled);
            }
            if started.elapsed() > timeout {
                let _ = writeln!(log, "[dreamtonav] timeout after {} s: stopping the process group", cfg.timeout_s);
                stop_group(&mut child, grace);
                return Err(DreamError::Timeout { what: format!("`{}` (log {})", argv.join(" "), log_path.display()), timeout_s: cfg.timeout_s });
            }
            if status.is_none() {
                status = child.try_wait().map_err(|e| DreamError::io(&log_path, e))?;
            }
            if let Some(s) = status {
                if !streams_open {
                    // Exited and both pipes drained.
                    for p in pumps {
                        let _ = p.join();
                    }
                    if !s.success() {
                        // Workers of a failed torchrun may linger in the group.
                        signal_group(&child, nix::sys::signal::Signal::SIGKILL);
                        return Err(DreamError::CommandFailed { status: s.to_string(), log: log_path, log_tail: tail(&last_lines) });
                    }
                    break;
                }
                // Grandchildren may hold the pipes open after the leader exits; do not wait forever.
                if started.elapsed() > timeout {
                    break;
                }
            }
        }
        let _ = log.flush();

        if !expected.is_file() {
            let mut log_tail = tail(&last_lines);
            if guardrail {
                log_tail = format!("(the Cosmos guardrail blocked the prompt or the video; rephrase, or pass --disable-guardrails in extra_args)\n{log_tail}");
            }
            return Err(DreamError::OutputMissing { expected, found: listing(&outputs), log_tail });
        }
        let video = out_dir.join("dream.mp4");
        std::fs::rename(&expected, &video).map_err(|e| DreamError::io(&video, e))?;
        let info = probe_video(&video, g.width, g.height)?;
        Ok(Dream {
            video,
            fps: info.fps,
            width: info.width,
            height: info.height,
            frame_count: info.frame_count,
            transform,
            ground_truth: None,
            backend: self.name().to_string(),
            model: format!("Cosmos-Predict2.5/{}", g.model),
            from_cache: false,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn argv_default_torchrun_and_template() {
        let mut c = CosmosCommandConfig::default();
        let argv = c.argv(Path::new("/w/spec.json"), Path::new("/w/out"));
        assert_eq!(argv, ["python", "examples/inference.py", "-i", "/w/spec.json", "-o", "/w/out", "--model", "2B/post-trained"]);
        c.set("gpus", "8").unwrap();
        c.set("extra_args", "--disable-guardrails").unwrap();
        let argv = c.argv(Path::new("s"), Path::new("o"));
        assert_eq!(&argv[..5], ["python", "-m", "torch.distributed.run", "--nproc_per_node=8", "examples/inference.py"]);
        c.set("python", "/opt/cosmos/.venv/bin/python").unwrap();
        assert_eq!(c.argv(Path::new("s"), Path::new("o"))[0], "/opt/cosmos/.venv/bin/python", "multi-GPU runs use the configured Python");
        assert_eq!(argv.last().map(String::as_str), Some("--disable-guardrails"));
        c.set("command", "bash run.sh {spec} {out_dir} {model}").unwrap();
        assert_eq!(c.argv(Path::new("s"), Path::new("o")), ["bash", "run.sh", "s", "o", "2B/post-trained"]);
        assert!(c.set("gpus", "two").is_err());
        c.set("gpus", "0").unwrap();
        assert!(c.validate().is_err());
    }

    #[test]
    fn progress_lines_parse() {
        assert_eq!(parse_progress(" 40%|████      | 14/35 [00:10<00:15,  1.40it/s]"), Some((14, 35)));
        assert_eq!(parse_progress("100%|██████████| 35/35 [00:25<00:00,  1.39it/s]"), Some((35, 35)));
        assert_eq!(parse_progress("[12-14 20:00:00|INFO] Generating 1 samples: ['dream']"), None);
        assert_eq!(parse_progress("loaded 3/2 [weird]"), None);
    }
}
