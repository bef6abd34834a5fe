//! The ground-constrained pose against the paper's IPPE-on-bounding-box estimator on the same
//! synthetic detections (shipped camera `elevated-1280x704`, robot `ugv-odrive`).
//!
//! Run with `cargo test -p host-planner --test geometry_ground_vs_ippe -- --nocapture` to see the
//! error distributions. The test fails if the ground fit's median position error is not below
//! IPPE's at every noise level.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code

use host_planner::geometry::camera::Camera;
use host_planner::geometry::ground_pose::{fit_ground_pose, ippe_bbox_position, BodyBox, GroundFitConfig, GroundPose, YawPrior};
use host_planner::geometry::plan_frame::GroundPlane;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random_range(f64::EPSILON..1.0);
    let u2: f64 = rng.random_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

fn stats(mut v: Vec<f64>) -> (f64, f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
    (v.iter().sum::<f64>() / v.len() as f64, q(0.5), q(0.9), q(1.0))
}

#[test]
fn ground_fit_beats_ippe_on_bounding_boxes() {
    let cam_cfg = hw_config::CameraConfig::from_toml_str(hw_config::profiles::CAMERA_ELEVATED_1280X704, "cameras/elevated-1280x704.toml").unwrap();
    let robot = hw_config::RobotConfig::from_toml_str(hw_config::profiles::ROBOT_UGV_ODRIVE, "robots/ugv-odrive.toml").unwrap();
    let camera = Camera::from_config(&cam_cfg);
    let plan = GroundPlane::from_config(&cam_cfg).unwrap();
    let body = BodyBox::from(&robot.body);
    let rect_width_m = 0.5 * (body.length_m + body.width_m);
    let mut rng = ChaCha8Rng::seed_from_u64(2014);
    // Poses whose whole box is in the image.
    let mut poses = Vec::new();
    while poses.len() < 300 {
        let p = GroundPose { x_m: rng.random_range(1.5..6.0), y_m: rng.random_range(-1.5..1.5), yaw_rad: rng.random_range(-std::f64::consts::PI..std::f64::consts::PI) };
        if let Some(b) = body.image_box(&camera, &plan, &p)
            && b.u_min_px >= 0.0
            && b.v_min_px >= 0.0
            && b.u_max_px < 1280.0
            && b.v_max_px < 704.0
        {
            poses.push(p);
        }
    }
    println!("ground fit vs IPPE on bbox corners ({} poses, x 1.5-6 m, camera 1.6 m high, 35 deg down; IPPE rectangle {rect_width_m:.3} x {:.2} m)", poses.len(), body.height_m);
    println!("{:>8} {:<26} {:>8} {:>8} {:>8} {:>8}", "sigma", "method", "mean", "median", "p90", "max");
    for sigma_px in [0.0, 1.0, 2.0, 4.0] {
        let (mut e_fit, mut e_prior, mut e_ippe) = (Vec::new(), Vec::new(), Vec::new());
        for truth in &poses {
            let mut b = body.image_box(&camera, &plan, truth).unwrap();
            b.u_min_px += sigma_px * gaussian(&mut rng);
            b.v_min_px += sigma_px * gaussian(&mut rng);
            b.u_max_px += sigma_px * gaussian(&mut rng);
            b.v_max_px += sigma_px * gaussian(&mut rng);
            let cfg = GroundFitConfig { edge_sigma_px: sigma_px.max(0.5), ..GroundFitConfig::default() };
            let fit = fit_ground_pose(&camera, &plan, &body, &b, &cfg).unwrap();
            e_fit.push((fit.pose.x_m - truth.x_m).hypot(fit.pose.y_m - truth.y_m));
            let prior = YawPrior { yaw_rad: truth.yaw_rad + 0.2 * gaussian(&mut rng), sigma_rad: 0.3 };
            let fit = fit_ground_pose(&camera, &plan, &body, &b, &GroundFitConfig { yaw_prior: Some(prior), ..cfg }).unwrap();
            e_prior.push((fit.pose.x_m - truth.x_m).hypot(fit.pose.y_m - truth.y_m));
            let ((x, y), _) = ippe_bbox_position(&camera, &plan, &body, rect_width_m, &b).unwrap();
            e_ippe.push((x - truth.x_m).hypot(y - truth.y_m));
        }
        let rows = [("ground fit", stats(e_fit)), ("ground fit + yaw prior", stats(e_prior)), ("IPPE bbox (paper)", stats(e_ippe))];
        for (name, (mean, med, p90, max)) in rows {
            println!("{sigma_px:>6.1}px {name:<26} {mean:>7.3}m {med:>7.3}m {p90:>7.3}m {max:>7.3}m");
        }
        assert!(rows[0].1 .1 < rows[2].1 .1, "sigma {sigma_px}: ground-fit median {} not below IPPE's {}", rows[0].1 .1, rows[2].1 .1);
        // A prior 0.2 rad off on average may cost a little where the box alone is exact.
        assert!(rows[1].1 .1 <= rows[0].1 .1 * 1.05 + 0.005, "the yaw prior should not hurt the median");
    }
}

