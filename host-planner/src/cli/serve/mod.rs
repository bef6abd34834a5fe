//! `dreamtonav serve`: a local web app to plan, review, approve and watch from a browser.
//!
//! In: the address to listen on (loopback by default; any other address needs `--token`), the
//! robot to send approved plans to (`--robot HOST:PORT --key FILE`; the key stays in this
//! process, the browser never sees it), the backends and detector as for `plan`, and a folder
//! for the runs. Out: an HTTP server (axum on tokio) with the app's page and a JSON API; each run
//! is a `plan` into its own folder `RUNS/<id>/` (report.html and the other outputs), listed
//! and reopenable while the server runs and, from their folders, after a restart.
//!
//! | route | what |
//! |---|---|
//! | `GET /` | the app (embedded [`assets`]) |
//! | `GET /api/examples` | the shipped examples and their commands |
//! | `POST /api/uploads` | a scene photo as the request body (PNG, JPEG or WebP, at most `--max-upload-mb`); its id |
//! | `POST /api/runs` | start a plan: `{example | upload, command, robot_toml?, camera_toml? or camera_example: "auto" with camera_hfov_deg? camera_height_m?, seed?, dreams?}` |
//! | `GET /api/runs`, `GET /api/runs/{id}` | the runs; one run's state, stage progress and notes |
//! | `GET /runs/{id}/{file}` | a run's report.html, annotated.mp4, plan.json, PNGs |
//! | `POST /api/runs/{id}/approve` | send the run's plan to the robot (refused unless the dream check passed) |
//! | `GET /api/robot` | the robot's latest status and its reported path since the last send |
//! | `POST /api/robot/stop`, `POST /api/robot/cancel` | stop the robot; cancel the sent plan |
//!
//! Security: with `--token`, every request must carry it (`Authorization: Bearer TOKEN`, or the
//! `dtn_token` cookie that `GET /?token=TOKEN` sets, HttpOnly and SameSite=Strict), compared in
//! constant time; without it the server refuses to listen anywhere but loopback. Uploads are
//! limited in size and must decode as an image, else a 400 naming what is wrong.

mod api;
mod assets;
mod robot;
mod runs;

use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;

use host_planner::pipeline::exit_code;

use super::args::{BackendArgs, ModelArgs};
use super::output::fail;

/// `dreamtonav serve`.
#[derive(Debug, Clone, clap::Args)]
pub struct ServeArgs {
    /// Address to listen on. Anything but a loopback address needs --token.
    #[arg(long, default_value = "127.0.0.1:7460")]
    pub listen: SocketAddr,
    /// The access token every request must carry (required off loopback; at least 16 characters).
    /// Prefer --token-file: a command line is visible to other users of the machine.
    #[arg(long, value_name = "TOKEN", conflicts_with = "token_file")]
    pub token: Option<String>,
    /// A file holding the access token (its first line).
    #[arg(long, value_name = "FILE")]
    pub token_file: Option<PathBuf>,
    /// The robot gateway approved plans go to (host:port).
    #[arg(long, requires = "key")]
    pub robot: Option<String>,
    /// The robot's pre-shared key file (hex, mode 0600), as for `dreamtonav send`.
    #[arg(long, requires = "robot")]
    pub key: Option<PathBuf>,
    /// This planner's sender id on the robot link.
    #[arg(long, default_value_t = 1)]
    pub sender: u32,
    /// Folder of the runs (one sub-folder per run).
    #[arg(long, value_name = "DIR", default_value = "dreamtonav-runs")]
    pub runs: PathBuf,
    /// Largest upload, MB (1 to 200).
    #[arg(long, default_value_t = 25, value_parser = clap::value_parser!(u64).range(1..=200))]
    pub max_upload_mb: u64,
    /// Plans run at the same time (more wait their turn).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u64).range(1..=16))]
    pub max_concurrent: u64,
    /// The refiner and dreamer, as for `plan`.
    #[command(flatten)]
    pub backends: BackendArgs,
    /// The detector's model and runtime.
    #[command(flatten)]
    pub runtime: ModelArgs,
}

/// Shortest accepted token.
const MIN_TOKEN_LEN: usize = 16;

/// The token from --token or --token-file, checked; or the error.
fn token(a: &ServeArgs) -> Result<Option<String>, String> {
    let t = match (&a.token, &a.token_file) {
        (Some(t), _) => Some(t.trim().to_string()),
        (None, Some(f)) => {
            let text = std::fs::read_to_string(f).map_err(|e| format!("--token-file {}: {e}", f.display()))?;
            Some(text.lines().next().unwrap_or("").trim().to_string())
        }
        (None, None) => None,
    };
    match t {
        Some(t) if t.len() < MIN_TOKEN_LEN => Err(format!("the token must be at least {MIN_TOKEN_LEN} characters, got {}", t.len())),
        Some(t) if !t.chars().all(|c| c.is_ascii_graphic()) => Err("the token must be printable ASCII without spaces".into()),
        other => Ok(other),
    }
}

/// Runs `dreamtonav serve` until Ctrl-C.
pub fn run(a: &ServeArgs) -> ExitCode {
    let token = match token(a) {
        Ok(t) => t,
        Err(m) => return fail(false, exit_code::USAGE, &m),
    };
    if token.is_none() && !a.listen.ip().is_loopback() {
        return fail(false, exit_code::USAGE, &format!("--listen {}: not a loopback address; serving beyond this machine needs --token or --token-file", a.listen));
    }
    if let Err(e) = std::fs::create_dir_all(&a.runs) {
        return fail(false, exit_code::OUTPUT_FAILED, &format!("--runs {}: {e}", a.runs.display()));
    }
    let robot = match (&a.robot, &a.key) {
        (Some(addr), Some(key)) => match host_planner::link::load_key(key) {
            // Checked now, so that a bad key file is an error at start-up, not at the first send.
            Ok(_) => Some(robot::RobotTarget { addr: addr.clone(), key_file: key.clone(), sender: a.sender }),
            Err(e) => return fail(false, exit_code::BAD_INPUT, &e.to_string()),
        },
        _ => None,
    };
    let state = match runs::AppState::new(a, token, robot) {
        Ok(s) => Arc::new(s),
        Err(m) => return fail(false, exit_code::OUTPUT_FAILED, &m),
    };
    let rt = match tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build() {
        Ok(rt) => rt,
        Err(e) => return fail(false, exit_code::INTERNAL, &format!("tokio runtime: {e}")),
    };
    rt.block_on(async move {
        let listener = match tokio::net::TcpListener::bind(a.listen).await {
            Ok(l) => l,
            Err(e) => return fail(false, exit_code::USAGE, &format!("--listen {}: {e}", a.listen)),
        };
        let local = listener.local_addr().map_or_else(|_| a.listen.to_string(), |l| l.to_string());
        // The first line on stdout (tests and scripts read the port from it with --listen …:0).
        println!("dreamtonav serve: listening on http://{local}/ (runs in {})", a.runs.display());
        let app = api::router(state);
        let shutdown = async {
            let _ = tokio::signal::ctrl_c().await;
        };
        match axum::serve(listener, app).with_graceful_shutdown(shutdown).await {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => fail(false, exit_code::INTERNAL, &format!("server: {e}")),
        }
    })
}
