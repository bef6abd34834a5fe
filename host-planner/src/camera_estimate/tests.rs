//! Synthetic ground truth: the robot drawn as its outline's projected hull, a marker as a dark
//! square ring on a tiled floor, at known mounts; the estimate must find the mount.

use nalgebra::Point2;

use super::*;
use crate::geometry::BodyBox;

const W: u32 = 960;
const H: u32 = 540;

fn husky() -> BodyBox {
    let cfg = hw_config::RobotConfig::from_toml_str(include_str!("../../examples/ugv-red-blue/robot.toml"), "robot.toml").unwrap();
    BodyBox::from(&cfg.body)
}

fn cross(o: &Point2<f64>, a: &Point2<f64>, b: &Point2<f64>) -> f64 {
    (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x)
}

fn hull(mut p: Vec<Point2<f64>>) -> Vec<Point2<f64>> {
    p.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    let mut h: Vec<Point2<f64>> = Vec::new();
    for pass in 0..2 {
        let start = h.len();
        let it: Vec<Point2<f64>> = if pass == 0 { p.clone() } else { p.iter().rev().copied().collect() };
        for q in it {
            while h.len() >= start + 2 && cross(&h[h.len() - 2], &h[h.len() - 1], &q) <= 0.0 {
                h.pop();
            }
            h.push(q);
        }
        h.pop();
    }
    h
}

fn inside_convex(poly: &[Point2<f64>], q: &Point2<f64>) -> bool {
    let n = poly.len();
    (0..n).all(|i| cross(&poly[i], &poly[(i + 1) % n], q) >= 0.0) || (0..n).all(|i| cross(&poly[i], &poly[(i + 1) % n], q) <= 0.0)
}

/// Paints a convex polygon with 4×4 supersampling.
fn paint(img: &mut [u8], poly: &[Point2<f64>], rgb: [f64; 3]) {
    let (x0, x1) = poly.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p.x), b.max(p.x)));
    let (y0, y1) = poly.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p.y), b.max(p.y)));
    for y in (y0.floor().max(0.0) as u32)..=(y1.ceil().min(f64::from(H - 1)) as u32) {
        for x in (x0.floor().max(0.0) as u32)..=(x1.ceil().min(f64::from(W - 1)) as u32) {
            let mut n = 0.0;
            for sy in 0..4 {
                for sx in 0..4 {
                    let q = Point2::new(f64::from(x) - 0.375 + 0.25 * f64::from(sx), f64::from(y) - 0.375 + 0.25 * f64::from(sy));
                    if inside_convex(poly, &q) {
                        n += 1.0 / 16.0;
                    }
                }
            }
            let i = ((y * W + x) * 3) as usize;
            for c in 0..3 {
                img[i + c] = (f64::from(img[i + c]) * (1.0 - n) + rgb[c] * n).round() as u8;
            }
        }
    }
}

struct Scene {
    frame: Frame,
    detection: BoundingBox,
}

fn scene(mount: [f64; 3], f_px: f64, pose: GroundPose, marker: Option<(f64, f64, f64)>) -> Scene {
    let camera = Camera::pinhole(W, H, f_px, f_px, (f64::from(W) - 1.0) / 2.0, (f64::from(H) - 1.0) / 2.0);
    let plane = GroundPlane::from_mount(mount[0], mount[1], mount[2]).unwrap();
    let mut img = vec![0u8; (W * H * 3) as usize];
    for y in 0..H {
        for x in 0..W {
            let i = ((y * W + x) * 3) as usize;
            // A floor with grout lines every 0.5 m.
            let c = match plane.ground_from_pixel(&camera, &Point2::new(f64::from(x), f64::from(y))) {
                Ok(g) if (g.x.rem_euclid(0.5) < 0.02) || (g.y.rem_euclid(0.5) < 0.02) => [170, 165, 155],
                _ => [200, 195, 185],
            };
            img[i..i + 3].copy_from_slice(&c);
        }
    }
    if let Some((mx, my, side)) = marker {
        let corners = |s: f64| -> Vec<Point2<f64>> {
            [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
                .iter()
                .map(|(a, b)| plane.pixel_from_ground(&camera, mx + a * s / 2.0, my + b * s / 2.0).unwrap())
                .collect()
        };
        paint(&mut img, &corners(side * 1.4), [250.0, 250.0, 250.0]);
        paint(&mut img, &corners(side), [15.0, 15.0, 15.0]);
        paint(&mut img, &corners(side * 4.0 / 6.0), [250.0, 250.0, 250.0]);
        paint(&mut img, &corners(side * 2.0 / 6.0), [15.0, 15.0, 15.0]);
    }
    let body = husky();
    let pts: Vec<Point2<f64>> = body.vertices_plan(&pose).iter().map(|p| plane.pixel_from_plan(&camera, p).unwrap()).collect();
    let poly = hull(pts.clone());
    paint(&mut img, &poly, [220.0, 210.0, 20.0]);
    let (u0, u1) = pts.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p.x), b.max(p.x)));
    let (v0, v1) = pts.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p.y), b.max(p.y)));
    // A detector's box: a couple of pixels loose.
    let detection = BoundingBox { u_min_px: u0 - 2.0, v_min_px: v0 - 1.5, u_max_px: u1 + 2.5, v_max_px: v1 + 1.0 };
    Scene { frame: Frame { index: 0, width: W, height: H, data: img }, detection }
}

fn hfov(f_px: f64) -> FocalHint {
    FocalHint::HfovDeg(2.0 * (f64::from(W) / (2.0 * f_px)).atan().to_degrees())
}

#[test]
fn robot_alone_gives_the_mount() {
    let body = husky();
    for (mount, f, pose) in [
        ([1.6, 35f64.to_radians(), 0.0], 800.0, GroundPose { x_m: 2.4, y_m: 0.2, yaw_rad: 0.7 }),
        ([2.8, 50f64.to_radians(), 0.03], 650.0, GroundPose { x_m: 2.6, y_m: -0.4, yaw_rad: -0.4 }),
    ] {
        let s = scene(mount, f, pose, None);
        let est = estimate_camera(&EstimateRequest {
            frame: &s.frame,
            file_bytes: &[],
            focal: hfov(f),
            robot: Some((&body, s.detection)),
            marker_side_m: None,
            known_height_m: None,
        })
        .unwrap();
        let dp = est.pitch_deg - mount[1].to_degrees();
        let dh = est.height_m / mount[0] - 1.0;
        assert!(dp.abs() < 1.5 && dh.abs() < 0.05, "pitch off {dp:.2}°, height off {:.1} %: {est:?}", dh * 100.0);
        assert!(est.pitch_sigma_deg > 0.0 && est.height_sigma_m > 0.0);
        assert_eq!(est.ground_errors.len(), 4);
        // The robot's own place is where it stands.
        let r = est.robot.as_ref().unwrap();
        assert!((r.pose[0] - pose.x_m * est.height_m / mount[0]).abs() < 0.15, "{:?}", r.pose);
    }
}

#[test]
fn marker_alone_and_jointly_give_the_mount_closely() {
    let body = husky();
    let mount = [2.2, 42f64.to_radians(), -0.04];
    let s = scene(mount, 700.0, GroundPose { x_m: 3.0, y_m: 0.5, yaw_rad: 0.3 }, Some((2.2, -0.5, 0.3)));
    for robot in [None, Some((&body, s.detection))] {
        let est = estimate_camera(&EstimateRequest { frame: &s.frame, file_bytes: &[], focal: hfov(700.0), robot, marker_side_m: Some(0.3), known_height_m: None }).unwrap();
        let dp = est.pitch_deg - mount[1].to_degrees();
        let dh = est.height_m / mount[0] - 1.0;
        let dr = est.roll_deg - mount[2].to_degrees();
        assert!(dp.abs() < 0.5 && dh.abs() < 0.02 && dr.abs() < 0.5, "{} off: pitch {dp:.2}°, height {:.2} %, roll {dr:.2}°", est.method(), dh * 100.0);
        let m = est.marker.as_ref().unwrap();
        assert!((m.centre_m[0] - 2.2).abs() < 0.05 && (m.centre_m[1] + 0.5).abs() < 0.05, "{m:?}");
    }
}

#[test]
fn a_given_height_fixes_it() {
    let body = husky();
    let mount = [1.9, 30f64.to_radians(), 0.0];
    let s = scene(mount, 750.0, GroundPose { x_m: 3.2, y_m: 0.0, yaw_rad: 1.2 }, None);
    let est = estimate_camera(&EstimateRequest { frame: &s.frame, file_bytes: &[], focal: hfov(750.0), robot: Some((&body, s.detection)), marker_side_m: None, known_height_m: Some(1.9) }).unwrap();
    assert!(est.height_given && (est.height_m - 1.9).abs() < 0.01);
    assert!((est.pitch_deg - 30.0).abs() < 1.5, "{}", est.pitch_deg);
    let toml = est.camera_toml("dreamtonav camera --image s.png");
    let cfg = hw_config::CameraConfig::from_toml_str(&toml, "camera.toml").unwrap();
    assert!((cfg.mount.pitch_deg - est.pitch_deg).abs() < 1e-3 && toml.contains("# Estimated from the photo"));
}

#[test]
fn bad_inputs_are_refused_with_their_cause() {
    let body = husky();
    // A robot far away: a few pixels.
    let s = scene([1.6, 20f64.to_radians(), 0.0], 300.0, GroundPose { x_m: 14.0, y_m: 0.0, yaw_rad: 0.0 }, None);
    let e = estimate_camera(&EstimateRequest { frame: &s.frame, file_bytes: &[], focal: hfov(300.0), robot: Some((&body, s.detection)), marker_side_m: None, known_height_m: None });
    assert!(matches!(e, Err(CameraEstimateError::RobotTooSmall { .. })), "{e:?}");
    // A marker announced but absent.
    let s = scene([1.6, 35f64.to_radians(), 0.0], 800.0, GroundPose { x_m: 2.4, y_m: 0.2, yaw_rad: 0.7 }, None);
    let e = estimate_camera(&EstimateRequest { frame: &s.frame, file_bytes: &[], focal: hfov(800.0), robot: None, marker_side_m: Some(0.2), known_height_m: None });
    assert_eq!(e, Err(CameraEstimateError::MarkerNotFound { side_m: 0.2 }));
    // A marker seen nearly edge-on (a low camera, the marker far away).
    let s = scene([0.5, 8f64.to_radians(), 0.0], 900.0, GroundPose { x_m: 30.0, y_m: 5.0, yaw_rad: 0.0 }, Some((3.2, 0.0, 0.5)));
    let e = estimate_camera(&EstimateRequest { frame: &s.frame, file_bytes: &[], focal: hfov(900.0), robot: None, marker_side_m: Some(0.5), known_height_m: None });
    assert!(matches!(e, Err(CameraEstimateError::MarkerEdgeOn { .. })), "{e:?}");
    // The wrong robot file: a robot twice as long does not fit the silhouette.
    let s = scene([1.6, 35f64.to_radians(), 0.0], 800.0, GroundPose { x_m: 2.4, y_m: 0.2, yaw_rad: 0.7 }, None);
    let wrong = BodyBox::cuboid(1.3, 0.2, 0.9, 0.0);
    let e = estimate_camera(&EstimateRequest { frame: &s.frame, file_bytes: &[], focal: hfov(800.0), robot: Some((&wrong, s.detection)), marker_side_m: None, known_height_m: None });
    assert!(matches!(e, Err(CameraEstimateError::ResidualTooLarge { .. } | CameraEstimateError::TooUncertain { .. } | CameraEstimateError::OutOfRange { .. })), "{e:?}");
    // Nothing to go on.
    let e = estimate_camera(&EstimateRequest { frame: &s.frame, file_bytes: &[], focal: hfov(800.0), robot: None, marker_side_m: None, known_height_m: None });
    assert_eq!(e, Err(CameraEstimateError::NoEvidence));
    // No focal length.
    let e = estimate_camera(&EstimateRequest { frame: &s.frame, file_bytes: &[], focal: FocalHint::None, robot: Some((&body, s.detection)), marker_side_m: None, known_height_m: None });
    assert_eq!(e, Err(CameraEstimateError::NoFocalLength));
}

