//! Camera motion per frame on a rendered 1280x704 evaluation video (decoded once into memory
//! first, so decode is not in the figures): grayscale conversion, pyramid, and the whole
//! estimator (tracking, RANSAC, pose, keyframes), minimum and median over repetitions.
//!
//! `cargo bench -p host-planner --bench camera_motion -- [CASE] [REPETITIONS]`
//! (CASE: a folder of `host-planner/assets/eval`, default `ugv-dolly`). Prints SKIPPED without
//! ffmpeg.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // bench code

use std::path::PathBuf;
use std::time::{Duration, Instant};

use host_planner::camera_motion::image::{GrayImage, Pyramid};
use host_planner::camera_motion::{summarize, CameraMotionConfig, CameraMotionEstimator};
use host_planner::geometry::camera::Camera;
use host_planner::geometry::ground_pose::BoundingBox;
use host_planner::geometry::plan_frame::GroundPlane;
use host_planner::pipeline::read_boxes_csv;

/// This thread's time on a CPU (`/proc/thread-self/schedstat`, ns; Linux): much less disturbed
/// by other processes on a shared machine than wall time. Zero where unavailable.
fn thread_cpu() -> Duration {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse().ok()))
        .map_or(Duration::ZERO, Duration::from_nanos)
}

fn ms(d: Duration, n: usize) -> f64 {
    d.as_secs_f64() * 1e3 / n as f64
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with("--")).collect();
    let case = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/eval").join(args.first().map_or("ugv-dolly", String::as_str));
    let reps: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(5);
    if !host_planner::video::ffmpeg_available() {
        println!("SKIPPED: ffmpeg not installed");
        return;
    }
    let frames: Vec<_> = host_planner::video::open(case.join("video.mp4")).unwrap().map(Result::unwrap).collect();
    let boxes = read_boxes_csv(&case.join("boxes.csv"), "robot").unwrap();
    let cfg = hw_config::CameraConfig::load(case.join("camera.toml")).unwrap();
    let camera = Camera::from_config(&cfg);
    let first = GroundPlane::from_config(&cfg).unwrap();
    let n = frames.len();
    let mcfg = CameraMotionConfig::default();
    let (mut gray_t, mut pyr_t, mut all_t, mut cpu_t) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut summary = None;
    for _ in 0..reps {
        let t = Instant::now();
        let grays: Vec<GrayImage> = frames.iter().map(|f| GrayImage::from_rgb(f.width as usize, f.height as usize, &f.data).unwrap()).collect();
        gray_t.push(t.elapsed());
        let t = Instant::now();
        for g in &grays {
            std::hint::black_box(Pyramid::new(g.clone(), mcfg.lk.levels, 2 * mcfg.lk.window_radius + 2));
        }
        pyr_t.push(t.elapsed());
        let mut est = CameraMotionEstimator::new(&camera, &first, mcfg);
        let mut poses = Vec::with_capacity(n);
        let t = Instant::now();
        let c = thread_cpu();
        for (k, f) in frames.iter().enumerate() {
            let masks: Vec<BoundingBox> = boxes.get(&k).into_iter().flatten().map(|d| BoundingBox {
                u_min_px: f64::from(d.bbox.x0),
                v_min_px: f64::from(d.bbox.y0),
                u_max_px: f64::from(d.bbox.x1),
                v_max_px: f64::from(d.bbox.y1),
            }).collect();
            poses.push(est.push_rgb(f.width as usize, f.height as usize, &f.data, &masks).unwrap());
        }
        all_t.push(t.elapsed());
        cpu_t.push(thread_cpu().saturating_sub(c));
        summary = Some(summarize(&poses));
    }
    for v in [&mut gray_t, &mut pyr_t, &mut all_t, &mut cpu_t] {
        v.sort();
    }
    let s = summary.unwrap();
    println!("camera motion, {} ({n} frames {}x{}), {reps} repetitions, ms/frame min / median", case.display(), frames[0].width, frames[0].height);
    println!("  grayscale      {:6.2} / {:6.2}", ms(gray_t[0], n), ms(gray_t[reps / 2], n));
    println!("  pyramid        {:6.2} / {:6.2}   (+ the copy of the gray image)", ms(pyr_t[0], n), ms(pyr_t[reps / 2], n));
    println!("  whole stage    {:6.2} / {:6.2}   (grayscale, pyramid, tracking, RANSAC, pose, keyframes)", ms(all_t[0], n), ms(all_t[reps / 2], n));
    println!("  whole stage, CPU time of the thread {:6.2} / {:6.2}", ms(cpu_t[0], n), ms(cpu_t[reps / 2], n));
    println!("  keyframes {}, lost {}, mean inliers {:.0}, mean reprojection {:.2} px", s.keyframes, s.lost_frames, s.mean_inliers, s.mean_reprojection_rms_px);
}
