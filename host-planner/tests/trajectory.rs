//! Trajectory extraction on synthetic detections: the body box of a robot driving an arc,
//! projected through a moving camera, with box noise, a short detection gap, a bridged stretch
//! and an outlier; then a long gap and a never-seen robot as errors.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use host_planner::camera_motion::{CameraPoseEstimate, MotionStatus};
use host_planner::geometry::camera::Camera;
use host_planner::geometry::ground_pose::{BodyBox, GroundPose};
use host_planner::geometry::plan_frame::GroundPlane;
use host_planner::trajectory::{compare_with_truth, extract_trajectory, BoxSource, Observation, PointFlag, PoseMethod, TrajectoryConfig, TrajectoryError};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random_range(f64::EPSILON..1.0);
    let u2: f64 = rng.random_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

struct Scenario {
    camera: Camera,
    body: BodyBox,
    poses: Vec<CameraPoseEstimate>,
    truth: Vec<GroundPose>,
    obs: Vec<Observation>,
}

fn scenario(moving_camera: bool, seed: u64) -> Scenario {
    let camera = Camera::pinhole(1280, 704, 1005.0, 1005.0, 640.0, 352.0);
    let first = GroundPlane::from_mount(1.6, 35f64.to_radians(), 0.0).unwrap();
    let body = BodyBox::cuboid(0.61, 0.42, 0.25, 0.0);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = 93;
    let (mut poses, mut truth, mut obs) = (Vec::new(), Vec::new(), Vec::new());
    for k in 0..n {
        let t = k as f64 / 16.0;
        let s = k as f64 / (n - 1) as f64;
        // The robot drives 1.6 m forward from (1.8, 0) while curving left 0.5 m, at constant speed.
        let yaw = 0.6 * s;
        let x = 1.8 + 1.6 * s;
        let y = 0.5 * s * s;
        let heading = (1.0f64).atan2(0.0) * 0.0 + (y - 0.5 * (s - 0.01).powi(2)).atan2(0.016);
        let _ = yaw;
        let truth_pose = GroundPose { x_m: x, y_m: y, yaw_rad: heading };
        let cam_pose = if moving_camera {
            let motion = Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.0), UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.1 * s));
            let plan_from_cam = Isometry3::from_parts(Translation3::new(0.4 * s, 0.1 * s, 1.6), motion.rotation * first.plan_from_camera.rotation);
            plan_from_cam.inverse()
        } else {
            first.camera_from_plan
        };
        let est = CameraPoseEstimate {
            frame: k,
            camera_from_plan: cam_pose,
            status: if k == 0 { MotionStatus::Reference } else { MotionStatus::Tracked },
            keyframe: 0,
            tracked: 100,
            inliers: 100,
            reprojection_rms_px: 0.1,
            is_keyframe: k == 0,
        };
        let plan = est.plan_frame();
        let mut b = body.image_box(&camera, &plan, &truth_pose).unwrap();
        b.u_min_px += 1.0 * gaussian(&mut rng);
        b.u_max_px += 1.0 * gaussian(&mut rng);
        b.v_min_px += 1.0 * gaussian(&mut rng);
        b.v_max_px += 1.0 * gaussian(&mut rng);
        let mut o = Observation { frame: k, t_s: t, bbox: Some(b), source: BoxSource::Detected };
        if (30..34).contains(&k) {
            o = Observation { bbox: None, source: BoxSource::Missing, ..o };
        }
        if (50..53).contains(&k) {
            o.source = BoxSource::Bridged;
        }
        if k == 70 {
            // A wild box (another object): 150 px off.
            let bb = o.bbox.as_mut().unwrap();
            bb.u_min_px += 150.0;
            bb.u_max_px += 150.0;
        }
        poses.push(est);
        truth.push(truth_pose);
        obs.push(o);
    }
    Scenario { camera, body, poses, truth, obs }
}

#[test]
fn trajectory_is_accurate_and_flags_gaps_and_outliers() {
    for moving in [false, true] {
        for method in [PoseMethod::GroundFit, PoseMethod::IppeBbox] {
            let sc = scenario(moving, 7);
            let cfg = TrajectoryConfig { method, ..TrajectoryConfig::default() };
            let tr = extract_trajectory(&sc.obs, &sc.poses, &sc.camera, &sc.body, &cfg).unwrap();
            assert_eq!(tr.points.len(), 93);
            let truth: Vec<(usize, f64, f64)> = sc.truth.iter().enumerate().map(|(k, p)| (k, p.x_m, p.y_m)).collect();
            let e = compare_with_truth(&tr.points, &truth).unwrap();
            println!(
                "camera {:<7} {:<10} ATE RMSE {:.4} m  final {:.4} m  interpolated {} rejected {}",
                if moving { "moving" } else { "static" },
                method.as_str(),
                e.ate_rmse_m,
                e.final_position_error_m,
                tr.stats.interpolated,
                tr.stats.rejected
            );
            assert!((30..34).all(|k| tr.points[k].flag == PointFlag::Interpolated));
            if method == PoseMethod::GroundFit {
                assert_eq!(tr.points[70].flag, PointFlag::Rejected, "the wild box must be gated out");
                assert!(e.ate_rmse_m < 0.03, "{e:?}");
                assert!(e.final_position_error_m < 0.05, "{e:?}");
                // Heading follows the direction of travel (0 → about atan(1/1.6·…)) within 0.15 rad mid-path.
                let mid = &tr.points[60];
                assert!((mid.yaw_rad - sc.truth[60].yaw_rad).abs() < 0.15, "{} vs {}", mid.yaw_rad, sc.truth[60].yaw_rad);
            }
        }
    }
}

#[test]
fn long_gaps_and_absent_robots_are_errors() {
    let mut sc = scenario(false, 8);
    for k in 40..52 {
        sc.obs[k].bbox = None;
        sc.obs[k].source = BoxSource::Missing;
    }
    let r = extract_trajectory(&sc.obs, &sc.poses, &sc.camera, &sc.body, &TrajectoryConfig::default());
    assert_eq!(r, Err(TrajectoryError::LongGap { first_frame: 40, last_frame: 51, count: 12, max: 8 }));
    let msg = r.unwrap_err().to_string();
    assert!(msg.contains("40..=51"), "{msg}");
    for o in &mut sc.obs {
        o.bbox = None;
    }
    assert_eq!(
        extract_trajectory(&sc.obs, &sc.poses, &sc.camera, &sc.body, &TrajectoryConfig::default()),
        Err(TrajectoryError::RobotNeverFound { frames: 93 })
    );
}
