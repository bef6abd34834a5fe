//! # host-planner
//!
//! The DreamToNav planner library (the `dreamtonav` CLI in `src/cli/` only turns command lines
//! into the requests of [`pipeline`], [`execute`] and [`link`]):
//!
//! * [`geometry`] — camera model, plan frame, homography and RANSAC, IPPE PnP, the
//!   ground-constrained robot pose (pure code over nalgebra, no I/O);
//! * [`camera_estimate`] — the camera file from the photo itself (`dreamtonav camera`): intrinsics
//!   from EXIF or a given FOV, the mount fitted to the robot's silhouette and a floor marker;
//! * [`camera_motion`] — the dream's camera pose in every frame from tracked ground features and
//!   the metric ground homography (the paper's ORB-SLAM3 step);
//! * [`filter`] — the constant-velocity EKF and the Rauch–Tung–Striebel smoother;
//! * [`link`] — the planner's side of the host↔robot protocol (send a plan, watch status);
//! * [`video`] — reading and writing videos and frame folders;
//! * [`detect`] — robot detection with a YOLO ONNX model through ONNX Runtime;
//! * [`task`] — the refined task a refiner hands to a dreamer (re-exported by [`refine`]);
//! * [`refine`] — command + scene → refined, grounded task ([`refine::Refiner`]; the VLM backend
//!   over OpenAI-compatible servers in [`refine::openai`]);
//! * [`offline`] — what only the offline stand-ins use: the scene's colour segmentation
//!   ([`offline::scene`]) and the built-in dreamer's A* motion ([`offline::motion`]);
//! * [`backend`] — the toolbox both model backends share (HTTP client, image header, API keys);
//! * [`dream`] — scene + refined task → generated video ([`dream::Dreamer`]; Cosmos-Predict 2.5
//!   by command or HTTP in [`dream::cosmos`], the content-addressed [`dream::cache`]);
//! * [`rng`] — the one seeded random number generator (RANSAC's samples, the built-in
//!   dreamer's degradations);
//! * [`cancel`] — the [`cancel::CancelToken`] that Ctrl-C sets and long stages poll;
//! * [`trajectory`] — the robot's per-frame ground position (ground fit or the paper's IPPE),
//!   through each frame's camera, filtered, smoothed, with heading and gap handling;
//! * [`pipeline`] — the stages: refine → dream → extract, the extraction as detect + camera
//!   motion → robot trajectory → plan → outputs and report ([`pipeline::extract()`]), and the
//!   whole run from a scene photo ([`pipeline::from_scene::plan_from_scene`]);
//! * [`execute`] — a plan run on a simulated robot with the `dtn-robot` binary
//!   (`demo --execute`): rig, run, score;
//! * [`report`] — the output folder: plan.json/plan.bin, trajectory.csv, overlay, annotated
//!   video, plot, report.json, written atomically;
//! * [`plan_build`] — from a recovered ground trajectory to the wire plan (resampling, smoothing,
//!   speed profile within the robot's limits, start pose).

pub mod backend;
pub mod camera_estimate;
pub mod camera_motion;
pub mod cancel;
pub mod detect;
pub mod dream;
pub mod eval;
pub mod execute;
pub mod filter;
pub mod geometry;
pub mod link;
pub mod offline;
pub mod plan_build;
pub mod pipeline;
pub mod record;
pub mod refine;
pub mod report;
pub mod task;
pub mod rng;
pub mod trajectory;
pub mod verify;
pub mod video;
