//! Camera motion on synthetic frames: a textured ground plane rendered through known camera
//! poses (static, slow dolly, pan, orbit), with a moving dark "robot" patch that the estimator is
//! told about. Tolerances: position within 1.5 cm (static: 2 mm), rotation within 0.25° (static:
//! 0.02°) over the whole sequence.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use host_planner::camera_motion::{CameraMotionConfig, CameraMotionEstimator, MotionStatus};
use host_planner::geometry::camera::Camera;
use host_planner::geometry::ground_pose::BoundingBox;
use host_planner::geometry::plan_frame::GroundPlane;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

const W: u32 = 640;
const H: u32 = 352;

fn camera() -> Camera {
    Camera::pinhole(W, H, 502.5, 502.5, 320.0, 176.0)
}

fn hash(ix: i64, iy: i64, seed: u64) -> f64 {
    let mut h = (ix as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ (iy as u64).wrapping_mul(0xc2b2_ae3d_27d4_eb4f) ^ seed;
    h ^= h >> 31;
    h = h.wrapping_mul(0xbf58_476d_1ce4_e5b9);
    h ^= h >> 29;
    (h >> 11) as f64 / (1u64 << 53) as f64
}

fn value_noise(x: f64, y: f64, cell: f64, seed: u64) -> f64 {
    let (gx, gy) = (x / cell, y / cell);
    let (ix, iy) = (gx.floor() as i64, gy.floor() as i64);
    let (fx, fy) = (gx - gx.floor(), gy - gy.floor());
    let (sx, sy) = (fx * fx * (3.0 - 2.0 * fx), fy * fy * (3.0 - 2.0 * fy));
    let a = hash(ix, iy, seed);
    let b = hash(ix + 1, iy, seed);
    let c = hash(ix, iy + 1, seed);
    let d = hash(ix + 1, iy + 1, seed);
    (a + sx * (b - a)) + sy * ((c + sx * (d - c)) - (a + sx * (b - a)))
}

fn ground_texture(x: f64, y: f64) -> f64 {
    40.0 + 140.0 * value_noise(x, y, 0.07, 1) + 60.0 * value_noise(x, y, 0.25, 2)
}

/// Renders the ground (2×2 supersampled) seen by `camera_from_plan`, and a dark square "robot"
/// of `robot` (pixel box) painted over it.
fn render(cam: &Camera, camera_from_plan: &Isometry3<f64>, robot: Option<&BoundingBox>) -> Vec<u8> {
    let plan_from_camera = camera_from_plan.inverse();
    let o = plan_from_camera.translation.vector;
    let mut rgb = vec![0u8; (W * H * 3) as usize];
    for v in 0..H {
        for u in 0..W {
            let mut acc = 0.0;
            for (du, dv) in [(-0.25, -0.25), (0.25, -0.25), (-0.25, 0.25), (0.25, 0.25)] {
                let ray = Vector3::new((f64::from(u) + du - cam.cx) / cam.fx, (f64::from(v) + dv - cam.cy) / cam.fy, 1.0);
                let d = plan_from_camera.rotation * ray;
                acc += if d.z < -1e-6 {
                    let s = -o.z / d.z;
                    let g = o + d * s;
                    ground_texture(g.x, g.y)
                } else {
                    200.0
                };
            }
            let mut val = acc / 4.0;
            if let Some(b) = robot
                && f64::from(u) >= b.u_min_px
                && f64::from(u) <= b.u_max_px
                && f64::from(v) >= b.v_min_px
                && f64::from(v) <= b.v_max_px
            {
                // A robot with its own texture, moving independently of the ground.
                val = 20.0 + 30.0 * ((f64::from(u) * 0.7).sin() * (f64::from(v) * 0.5).cos() + 1.0);
            }
            let i = ((v * W + u) * 3) as usize;
            let g = val.clamp(0.0, 255.0) as u8;
            rgb[i] = g;
            rgb[i + 1] = g;
            rgb[i + 2] = g;
        }
    }
    rgb
}

struct Result_ {
    max_pos_err_m: f64,
    max_rot_err_deg: f64,
    keyframes: usize,
}

fn run(name: &str, poses: &[Isometry3<f64>]) -> Result_ {
    let cam = camera();
    let first = GroundPlane::from_mount(1.6, 35f64.to_radians(), 0.0).unwrap();
    assert!((poses[0].to_homogeneous() - first.camera_from_plan.to_homogeneous()).norm() < 1e-12);
    let mut est = CameraMotionEstimator::new(&cam, &first, CameraMotionConfig::default());
    let (mut max_pos, mut max_rot, mut keyframes) = (0.0f64, 0.0f64, 0);
    for (k, truth) in poses.iter().enumerate() {
        // The robot patch drifts right across the lower image.
        let robot = BoundingBox { u_min_px: 200.0 + 4.0 * k as f64, v_min_px: 220.0, u_max_px: 280.0 + 4.0 * k as f64, v_max_px: 300.0 };
        let rgb = render(&cam, truth, Some(&robot));
        let e = est.push_rgb(W as usize, H as usize, &rgb, std::slice::from_ref(&robot)).unwrap();
        assert_eq!(e.frame, k);
        if k > 0 {
            assert_eq!(e.status, MotionStatus::Tracked, "{name}: frame {k} {e:?}");
            assert!(e.reprojection_rms_px < 1.0, "{name}: frame {k} rms {}", e.reprojection_rms_px);
        }
        keyframes += usize::from(e.is_keyframe);
        let c_true = truth.inverse() * Point3::origin();
        let c_est = e.camera_position();
        max_pos = max_pos.max((c_true - c_est).norm());
        max_rot = max_rot.max(e.camera_from_plan.rotation.angle_to(&truth.rotation).to_degrees());
    }
    println!("{name:<8} frames {:>3}  keyframes {keyframes:>2}  max position error {:.4} m  max rotation error {:.4} deg", poses.len(), max_pos, max_rot);
    Result_ { max_pos_err_m: max_pos, max_rot_err_deg: max_rot, keyframes }
}

/// `camera_from_plan` of a camera whose centre is at `c` (plan frame) with the first camera's
/// tilt, turned by `yaw` about the vertical.
fn pose_at(c: Vector3<f64>, yaw: f64) -> Isometry3<f64> {
    let first = GroundPlane::from_mount(1.6, 35f64.to_radians(), 0.0).unwrap();
    let r = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw) * first.plan_from_camera.rotation;
    Isometry3::from_parts(Translation3::from(c), r).inverse()
}

const FRAMES: usize = 20;

#[test]
fn static_camera_comes_out_static() {
    let poses: Vec<_> = (0..FRAMES).map(|_| pose_at(Vector3::new(0.0, 0.0, 1.6), 0.0)).collect();
    let r = run("static", &poses);
    assert!(r.max_pos_err_m < 0.002, "{}", r.max_pos_err_m);
    assert!(r.max_rot_err_deg < 0.02, "{}", r.max_rot_err_deg);
}

#[test]
fn slow_dolly_is_recovered() {
    // 0.5 m forward and 0.1 m down over the sequence.
    let poses: Vec<_> = (0..FRAMES)
        .map(|k| {
            let s = k as f64 / (FRAMES - 1) as f64;
            pose_at(Vector3::new(0.5 * s, 0.05 * s, 1.6 - 0.1 * s), 0.0)
        })
        .collect();
    let r = run("dolly", &poses);
    assert!(r.max_pos_err_m < 0.015, "{}", r.max_pos_err_m);
    assert!(r.max_rot_err_deg < 0.25, "{}", r.max_rot_err_deg);
}

#[test]
fn pan_is_recovered() {
    let poses: Vec<_> = (0..FRAMES).map(|k| pose_at(Vector3::new(0.0, 0.0, 1.6), 12f64.to_radians() * k as f64 / (FRAMES - 1) as f64)).collect();
    let r = run("pan", &poses);
    assert!(r.max_pos_err_m < 0.015, "{}", r.max_pos_err_m);
    assert!(r.max_rot_err_deg < 0.25, "{}", r.max_rot_err_deg);
}

#[test]
fn orbit_is_recovered_with_reanchoring() {
    // Orbit 20° around a point 2.5 m ahead on the ground, looking at it.
    let centre = Vector3::new(2.5, 0.0, 0.0);
    let poses: Vec<_> = (0..FRAMES)
        .map(|k| {
            let a = 20f64.to_radians() * k as f64 / (FRAMES - 1) as f64;
            let c = centre + Vector3::new(-2.5 * a.cos(), -2.5 * a.sin(), 1.6);
            pose_at(c, a)
        })
        .collect();
    let r = run("orbit", &poses);
    assert!(r.max_pos_err_m < 0.015, "{}", r.max_pos_err_m);
    assert!(r.max_rot_err_deg < 0.25, "{}", r.max_rot_err_deg);
    assert!(r.keyframes >= 2, "an orbit this large should re-anchor at least once");
}
