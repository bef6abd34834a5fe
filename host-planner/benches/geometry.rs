//! Criterion benchmarks of the geometry core: IPPE (4 and 8 points, square), the 4-point and
//! n-point homography, the homography RANSAC (500 points, 30% outliers) and the ground fit.
//! `cargo bench -p host-planner --bench geometry`. Side by side with OpenCV:
//! `cargo bench -p host-planner --bench compare_opencv`.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // bench code

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use host_planner::geometry::camera::Camera;
use host_planner::geometry::ground_pose::{fit_ground_pose, BodyBox, GroundFitConfig, GroundPose};
use host_planner::geometry::homography::{find_homography_ransac, homography_4pt, homography_dlt, transfer, HomographyRansacConfig};
use host_planner::geometry::ippe::{solve_ippe, solve_ippe_square, square_model};
use host_planner::geometry::plan_frame::GroundPlane;
use nalgebra::{Isometry3, Matrix3, Point2, Point3, Translation3, UnitQuaternion, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn camera() -> Camera {
    Camera::pinhole(1280, 704, 1005.0, 1005.0, 640.0, 352.0)
}

fn pnp_problem(rng: &mut ChaCha8Rng, n: usize) -> (Vec<Point3<f64>>, Vec<Point2<f64>>) {
    let model: Vec<_> = if n == 4 {
        square_model(0.4).to_vec()
    } else {
        (0..n).map(|_| Point3::new(rng.random_range(-0.4..0.4), rng.random_range(-0.3..0.3), 0.0)).collect()
    };
    let pose = Isometry3::from_parts(Translation3::new(0.1, -0.05, 2.5), UnitQuaternion::from_scaled_axis(Vector3::new(0.3, -0.4, 0.1)));
    let pixels = model.iter().map(|m| camera().project(&(pose * m)).unwrap() + Vector2::new(rng.random_range(-0.5..0.5), rng.random_range(-0.5..0.5))).collect();
    (model, pixels)
}

fn homography_problem(rng: &mut ChaCha8Rng, n: usize, outliers: f64) -> (Vec<Point2<f64>>, Vec<Point2<f64>>) {
    let h = Matrix3::new(1.1, 0.05, 20.0, -0.03, 0.95, 10.0, 1e-4, -5e-5, 1.0);
    let src: Vec<_> = (0..n).map(|_| Point2::new(rng.random_range(0.0..1280.0), rng.random_range(0.0..704.0))).collect();
    let dst = src
        .iter()
        .map(|p| {
            if rng.random_bool(outliers) {
                Point2::new(rng.random_range(0.0..1280.0), rng.random_range(0.0..704.0))
            } else {
                transfer(&h, p).unwrap() + Vector2::new(rng.random_range(-0.5..0.5), rng.random_range(-0.5..0.5))
            }
        })
        .collect();
    (src, dst)
}

fn bench(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let cam = camera();
    for n in [4, 8] {
        let (model, pixels) = pnp_problem(&mut rng, n);
        c.bench_function(&format!("ippe_{n}pt"), |b| b.iter(|| solve_ippe(&cam, black_box(&model), black_box(&pixels)).unwrap()));
    }
    let (_, pixels) = pnp_problem(&mut rng, 4);
    let px = [pixels[0], pixels[1], pixels[2], pixels[3]];
    c.bench_function("ippe_square", |b| b.iter(|| solve_ippe_square(&cam, 0.4, black_box(&px)).unwrap()));

    let (src, dst) = homography_problem(&mut rng, 4, 0.0);
    let (s4, d4) = ([src[0], src[1], src[2], src[3]], [dst[0], dst[1], dst[2], dst[3]]);
    c.bench_function("homography_4pt", |b| b.iter(|| homography_4pt(black_box(&s4), black_box(&d4)).unwrap()));
    let (src, dst) = homography_problem(&mut rng, 100, 0.0);
    c.bench_function("homography_dlt_100", |b| b.iter(|| homography_dlt(black_box(&src), black_box(&dst)).unwrap()));
    let (src, dst) = homography_problem(&mut rng, 500, 0.3);
    let cfg = HomographyRansacConfig::default();
    c.bench_function("homography_ransac_500_30pct", |b| b.iter(|| find_homography_ransac(black_box(&src), black_box(&dst), &cfg).unwrap()));

    let plan = GroundPlane::from_mount(1.6, 35f64.to_radians(), 0.0).unwrap();
    let body = BodyBox::cuboid(0.6, 0.45, 0.3, 0.05);
    let bbox = body.image_box(&cam, &plan, &GroundPose { x_m: 3.0, y_m: 0.4, yaw_rad: 0.7 }).unwrap();
    c.bench_function("ground_fit", |b| b.iter(|| fit_ground_pose(&cam, &plan, &body, black_box(&bbox), &GroundFitConfig::default()).unwrap()));
}

criterion_group!(benches, bench);
criterion_main!(benches);
