//! Property tests: every valid message survives encode → decode unchanged, and the quantising
//! constructors stay within half a unit of their input.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code

mod common;

use std::num::NonZeroU16;

use proptest::prelude::*;
use shared_types::faults::Faults;
use shared_types::geometry::Pose2;
use shared_types::names::{PlanId, RobotName};
use shared_types::planner_to_robot::{
    Cancel, Ping, Plan, PlanFrame, PlanFrameKind, PlannerMessage, PoseMm, Stop, Waypoint,
};
use shared_types::robot_to_planner::{Ack, AckResult, Pong, RefusalReason, RobotMessage, Status};
use shared_types::state::{DriverState, FollowState};
use shared_types::wire::ReplayGuard;

fn coord() -> impl Strategy<Value = i32> {
    -1_000_000i32..=1_000_000
}

fn waypoint() -> impl Strategy<Value = Waypoint> {
    (coord(), coord(), proptest::option::of(1u16..=10_000)).prop_map(|(x_mm, y_mm, cap)| Waypoint {
        x_mm,
        y_mm,
        speed_cap_mm_s: cap.and_then(NonZeroU16::new),
    })
}

fn plan() -> impl Strategy<Value = Plan> {
    (
        any::<u32>(),
        "[a-z0-9_-]{1,32}",
        any::<u64>(),
        (any::<u16>(), -3142i16..=3142, -3142i16..=3142),
        (coord(), coord(), -3142i16..=3142),
        proptest::collection::vec(waypoint(), 1..200),
        1u16..=5000,
        1u16..=10_000,
    )
        .prop_map(|(id, name, t, (h, pitch, roll), (sx, sy, syaw), waypoints, tol, vmax)| Plan {
            plan_id: PlanId(id),
            robot: RobotName::try_from(name.as_str()).unwrap(),
            created_unix_ms: t,
            frame: PlanFrame {
                kind: PlanFrameKind::GroundUnderFirstCamera,
                camera_height_mm: h,
                camera_pitch_mrad: pitch,
                camera_roll_mrad: roll,
            },
            start: PoseMm { x_mm: sx, y_mm: sy, yaw_mrad: syaw },
            waypoints,
            goal_tolerance_mm: tol,
            max_speed_mm_s: vmax,
        })
}

fn finite() -> impl Strategy<Value = f32> {
    -1.0e6f32..1.0e6
}

fn status() -> impl Strategy<Value = Status> {
    (
        proptest::option::of(any::<u32>()),
        0u8..=5,
        0u8..=6,
        0.0f32..=1.0,
        (finite(), finite(), -3.2f32..3.2),
        (finite(), finite(), 0.0f32..1.0e3),
        any::<u32>(),
    )
        .prop_map(|(id, st, dr, progress, (x, y, yaw), (v, w, e), faults)| Status {
            plan_id: id.map(PlanId),
            state: FollowState::try_from(st).unwrap(),
            driver: DriverState::try_from(dr).unwrap(),
            progress,
            pose: Pose2::new(x, y, yaw),
            speed_m_s: v,
            yaw_rate_rad_s: w,
            tracking_error_m: e,
            faults: Faults(faults),
        })
}

fn refusal() -> impl Strategy<Value = RefusalReason> {
    prop_oneof![
        Just(RefusalReason::BadTag),
        (any::<u64>(), any::<u64>()).prop_map(|(last, got)| RefusalReason::Replay { last, got }),
        (any::<u32>(), any::<u32>()).prop_map(|(d, m)| RefusalReason::StartTooFar { distance_mm: d, max_mm: m }),
        any::<u32>().prop_map(|f| RefusalReason::NotReady { faults: Faults(f) }),
        Just(RefusalReason::WrongRobot),
        (any::<u64>(), any::<u64>()).prop_map(|(got, max)| RefusalReason::SequenceAhead { got, max }),
        (any::<u64>(), any::<u64>(), any::<u64>()).prop_map(|(c, r, m)| RefusalReason::PlanNotFresh {
            created_unix_ms: c,
            robot_unix_ms: r,
            max_age_ms: m,
        }),
        (any::<Option<u32>>(), any::<i64>(), any::<i64>(), any::<i64>()).prop_map(|(index, value, min, max)| {
            RefusalReason::FieldOutOfRange { field: shared_types::robot_to_planner::PlanField::WaypointSpeedCap, index, value, min, max }
        }),
        any::<u32>().prop_map(|max| RefusalReason::TooManyClients { max }),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, rng_seed: proptest::test_runner::RngSeed::Fixed(0xD7E4), ..ProptestConfig::default() })]

    #[test]
    fn planner_messages_round_trip(p in plan(), nonce in any::<u64>(), id in any::<u32>(), seq in 1u64..=shared_types::wire::MAX_SEQUENCE) {
        let key = common::key();
        for m in [
            PlannerMessage::Plan(p.clone()),
            PlannerMessage::Cancel(Cancel { plan_id: PlanId(id) }),
            PlannerMessage::Stop(Stop {}),
            PlannerMessage::Ping(Ping { nonce }),
        ] {
            let bytes = m.encode(&mut common::counter(seq), &key).unwrap();
            let got = PlannerMessage::decode(&bytes, &key, &mut ReplayGuard::new()).unwrap();
            prop_assert_eq!(got.seq, seq);
            prop_assert_eq!(got.message, m);
        }
    }

    #[test]
    fn robot_messages_round_trip(s in status(), r in refusal(), acked in any::<u64>(), nonce in any::<u64>()) {
        let key = common::key();
        for m in [
            RobotMessage::Status(s),
            RobotMessage::Ack(Ack { acked_seq: acked, plan_id: None, result: AckResult::Refused(r) }),
            RobotMessage::Ack(Ack { acked_seq: acked, plan_id: Some(PlanId(3)), result: AckResult::Accepted }),
            RobotMessage::Pong(Pong { nonce, uptime_ms: acked }),
        ] {
            let bytes = m.encode(&mut common::counter(1), &key).unwrap();
            let got = RobotMessage::decode(&bytes, &key, &mut ReplayGuard::new()).unwrap();
            prop_assert_eq!(got.message, m);
        }
    }

    #[test]
    fn metric_quantisation_is_within_half_a_unit(x in -999.0f64..999.0, y in -999.0f64..999.0, v in 0.001f64..9.99) {
        let w = Waypoint::from_metres(x, y, Some(v)).unwrap();
        prop_assert!((w.x_m() - x).abs() <= 0.0005 + 1e-12);
        prop_assert!((w.y_m() - y).abs() <= 0.0005 + 1e-12);
        prop_assert!((w.speed_cap_m_s().unwrap() - v).abs() <= 0.0005 + 1e-12);
    }
}
