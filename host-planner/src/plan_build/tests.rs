use std::f64::consts::PI;

use super::*;

fn limits() -> SpeedLimits {
    SpeedLimits { max_speed_m_s: 0.5, max_accel_m_s2: 0.5, max_decel_m_s2: 1.0, max_yaw_rate_rad_s: 1.0 }
}

fn arc(radius: f64, angle: f64, n: usize) -> Vec<(f64, f64)> {
    (0..=n).map(|i| {
        let t = angle * i as f64 / n as f64;
        (radius * t.sin(), radius * (1.0 - t.cos()))
    }).collect()
}

#[test]
fn straight_line_resamples_and_ramps_within_limits() {
    let traj: Vec<(f64, f64)> = (0..=93).map(|i| (i as f64 * 3.0 / 93.0, 0.0)).collect();
    let p = build_path(&traj, &limits(), &PathSettings::default()).unwrap();
    assert!((p.length_m() - 3.0).abs() < 1e-9, "{}", p.length_m());
    assert_eq!(p.points.len(), 151);
    assert_eq!((p.points[0].x_m, p.points[150].x_m), (0.0, 3.0), "endpoints kept exactly");
    assert!(p.start_yaw_rad.abs() < 1e-12);
    let lim = limits();
    for w in p.points.windows(2) {
        let ds = w[1].s_m - w[0].s_m;
        assert!((ds - 0.02).abs() < 1e-9, "spacing {ds}");
        let accel = (w[1].speed_m_s.powi(2) - w[0].speed_m_s.powi(2)) / (2.0 * ds);
        assert!(accel <= lim.max_accel_m_s2 + 1e-9 && accel >= -lim.max_decel_m_s2 - 1e-9, "accel {accel}");
    }
    let vmax = p.points.iter().map(|q| q.speed_m_s).fold(0.0, f64::max);
    assert!((vmax - 0.5).abs() < 1e-12, "reaches the speed limit on a 3 m straight: {vmax}");
    assert!((p.points[0].speed_m_s - 0.05).abs() < 1e-12 && (p.points[150].speed_m_s - 0.05).abs() < 1e-12);
    // 3 m with 0.25 m to accelerate and 0.125 m to brake: about 6.6 s.
    assert!((p.duration_s() - 6.6).abs() < 0.3, "{}", p.duration_s());
}

#[test]
fn curves_respect_the_yaw_rate_limit() {
    let traj = arc(0.4, PI / 2.0, 200);
    let p = build_path(&traj, &limits(), &PathSettings::default()).unwrap();
    // Pinned endpoints flatten the first and last few waypoints (slower there, never faster);
    // the interior keeps the arc's curvature.
    let n = p.points.len();
    for q in &p.points[n / 3..2 * n / 3] {
        assert!((q.curvature_per_m - 2.5).abs() < 0.075, "κ {}", q.curvature_per_m);
    }
    // Fidelity: every waypoint stays within 5 mm of the input arc (radius 0.4 m about (0, 0.4)).
    for q in &p.points {
        let r = q.x_m.hypot(q.y_m - 0.4);
        assert!((r - 0.4).abs() < 0.005, "off the arc by {}", r - 0.4);
    }
    for q in &p.points {
        assert!(q.speed_m_s * q.curvature_per_m.abs() <= 1.0 + 1e-3, "yaw rate {}", q.speed_m_s * q.curvature_per_m);
    }
    assert!((p.start_yaw_rad - 0.125).abs() < 0.05, "heading along the start of the arc: {}", p.start_yaw_rad);
}

#[test]
fn smoothing_keeps_endpoints_and_removes_jitter() {
    // A straight line with alternating ±1 cm noise (as a detector would give).
    let traj: Vec<(f64, f64)> = (0..=150).map(|i| (i as f64 * 0.02, if i % 2 == 0 { 0.01 } else { -0.01 })).collect();
    let p = build_path(&traj, &limits(), &PathSettings::default()).unwrap();
    assert_eq!((p.points[0].x_m, p.points[0].y_m), traj[0]);
    let last = p.points.last().unwrap();
    assert_eq!((last.x_m, last.y_m), traj[150]);
    let interior_max = p.points[10..p.points.len() - 10].iter().map(|q| q.y_m.abs()).fold(0.0, f64::max);
    assert!(interior_max < 0.004, "jitter left: {interior_max}");
}

#[test]
fn standing_still_and_bad_input_are_errors() {
    assert_eq!(build_path(&[(1.0, 1.0); 40], &limits(), &PathSettings::default()), Err(PathError::TooFewPoints { actual: 1 }));
    assert_eq!(build_path(&[(0.0, 0.0), (0.03, 0.0)], &limits(), &PathSettings::default()), Err(PathError::TooShort { length_m: 0.03, min_m: 0.05 }));
    assert_eq!(build_path(&[(0.0, 0.0), (f64::NAN, 0.0)], &limits(), &PathSettings::default()), Err(PathError::NonFinite { index: 1 }));
    let mut l = limits();
    l.max_decel_m_s2 = 0.0;
    assert_eq!(build_path(&[(0.0, 0.0), (1.0, 0.0)], &l, &PathSettings::default()), Err(PathError::BadSetting { name: "max_decel_m_s2", value: 0.0 }));
    let long: Vec<(f64, f64)> = vec![(0.0, 0.0), (100.0, 0.0)];
    assert!(matches!(build_path(&long, &limits(), &PathSettings::default()), Err(PathError::TooManyWaypoints { needed: 5001, max: 4096, .. })));
}

#[test]
fn plan_round_trips_through_the_wire_protocol() {
    use shared_types::planner_to_robot::PlannerMessage;
    use shared_types::wire::{AuthKey, ReplayGuard, SenderId, SequenceCounter};

    let traj = arc(1.0, PI / 3.0, 120);
    let p = build_path(&traj, &limits(), &PathSettings::default()).unwrap();
    let mount = hw_config::camera::Mount { height_m: 1.6, pitch_deg: 35.0, roll_deg: 0.0 };
    let meta = PlanMeta {
        plan_id: PlanId(11),
        robot: RobotName::try_from("ugv-odrive").unwrap(),
        created_unix_ms: 1,
        frame: PlanMeta::frame_from_mount(&mount),
        goal_tolerance_m: 0.05,
    };
    assert_eq!(meta.frame.camera_pitch_mrad, 611);
    let plan = p.to_plan(&meta).unwrap();
    assert_eq!(plan.waypoints.len(), p.points.len());
    assert_eq!(plan.max_speed_mm_s, 500);
    for (w, q) in plan.waypoints.iter().zip(&p.points) {
        assert!((w.x_m() - q.x_m).abs() <= 0.0005 && (w.y_m() - q.y_m).abs() <= 0.0005);
        assert!((w.speed_cap_m_s().unwrap() - q.speed_m_s).abs() <= 0.0005);
    }
    let key = AuthKey::new([3u8; 32]).unwrap();
    let frame = PlannerMessage::Plan(plan.clone()).encode(&mut SequenceCounter::new(SenderId(1), 1), &key).unwrap();
    let back = PlannerMessage::decode(&frame, &key, &mut ReplayGuard::new()).unwrap();
    assert_eq!(back.message, PlannerMessage::Plan(plan));
}
