//! Every refusal of the envelope and of plan validation, as exact typed errors.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code

mod common;

use std::num::NonZeroU16;

use shared_types::planner_to_robot::{Ping, PlannerMessage, PoseMm, Waypoint, MAX_WAYPOINTS};
use shared_types::robot_to_planner::{PlanField, RefusalReason, RobotMessage};
use shared_types::wire::{
    encode_frame, AuthKey, FieldPath, FrameError, ReplayGuard, SenderId, ValidationError, HEADER_LEN,
    MAX_FRAME_LEN, TAG_LEN,
};

fn ping_frame(seq: u64) -> Vec<u8> {
    PlannerMessage::Ping(Ping { nonce: 9 }).encode(&mut common::counter(seq), &common::key()).unwrap()
}

fn decode(frame: &[u8]) -> Result<PlannerMessage, FrameError> {
    PlannerMessage::decode(frame, &common::key(), &mut ReplayGuard::new()).map(|r| r.message)
}

/// Re-signs a frame whose header or body was edited, so only the edit is under test.
fn resign(mut frame: Vec<u8>) -> Vec<u8> {
    frame.truncate(frame.len() - TAG_LEN);
    let kind = frame[3];
    let sender = u32::from_le_bytes(frame[4..8].try_into().unwrap());
    let seq = u64::from_le_bytes(frame[8..16].try_into().unwrap());
    encode_frame(kind, SenderId(sender), seq, &frame[HEADER_LEN..], &common::key()).unwrap()
}

#[test]
fn bad_tag_wrong_key_and_tampering() {
    let f = ping_frame(1);
    let other = AuthKey::new([1u8; 32]).unwrap();
    assert_eq!(PlannerMessage::decode(&f, &other, &mut ReplayGuard::new()), Err(FrameError::BadTag));
    let mut tampered = f.clone();
    tampered[HEADER_LEN] ^= 0x01;
    assert_eq!(decode(&tampered), Err(FrameError::BadTag));
    let mut tag_flip = f;
    let last = tag_flip.len() - 1;
    tag_flip[last] ^= 0x80;
    assert_eq!(decode(&tag_flip), Err(FrameError::BadTag));
}

#[test]
fn replay_and_old_sequences_are_refused() {
    let mut guard = ReplayGuard::new();
    let key = common::key();
    let a = ping_frame(100);
    assert!(PlannerMessage::decode(&a, &key, &mut guard).is_ok());
    assert_eq!(
        PlannerMessage::decode(&a, &key, &mut guard),
        Err(FrameError::Replay { sender: 0x0102_0304, last: 100, got: 100 })
    );
    assert_eq!(
        PlannerMessage::decode(&ping_frame(99), &key, &mut guard),
        Err(FrameError::Replay { sender: 0x0102_0304, last: 100, got: 99 })
    );
    assert!(PlannerMessage::decode(&ping_frame(101), &key, &mut guard).is_ok());
    // A forged frame never advances the guard.
    let mut forged = ping_frame(5000);
    forged[HEADER_LEN] ^= 1;
    assert_eq!(PlannerMessage::decode(&forged, &key, &mut guard), Err(FrameError::BadTag));
    assert_eq!(guard.last(SenderId(0x0102_0304)), Some(101));
}

#[test]
fn version_magic_length_and_trailing_bytes() {
    let f = ping_frame(1);
    let mut v2 = f.clone();
    v2[2] = 2;
    // The version is checked before the tag (a peer of another version may sign differently).
    assert_eq!(decode(&v2), Err(FrameError::UnsupportedVersion { ours: 1, theirs: 2 }));
    let msg = FrameError::UnsupportedVersion { ours: 1, theirs: 2 }.to_string();
    assert!(msg.contains("version 2") && msg.contains("version 1"), "{msg}");

    let mut magic = f.clone();
    magic[0] = b'X';
    assert_eq!(decode(&magic), Err(FrameError::BadMagic { expected: *b"DT", found: *b"XT" }));

    let mut trailing = f.clone();
    trailing.push(0);
    assert_eq!(decode(&trailing), Err(FrameError::TrailingBytes { expected: f.len(), extra: 1 }));

    assert_eq!(
        decode(&f[..f.len() - 1]),
        Err(FrameError::Truncated { expected: f.len(), actual: f.len() - 1 })
    );
    assert_eq!(decode(&f[..10]), Err(FrameError::TooShort { min: HEADER_LEN + TAG_LEN, actual: 10 }));

    let big = vec![0u8; MAX_FRAME_LEN + 1];
    assert_eq!(decode(&big), Err(FrameError::Oversize { len: MAX_FRAME_LEN + 1, max: MAX_FRAME_LEN }));
    // A header announcing a body that cannot fit is refused before reading it.
    let mut hdr = [0u8; HEADER_LEN];
    hdr[..HEADER_LEN].copy_from_slice(&f[..HEADER_LEN]);
    hdr[16..18].copy_from_slice(&u16::MAX.to_le_bytes());
    assert_eq!(
        shared_types::wire::frame_len_from_header(&hdr),
        Err(FrameError::Oversize { len: HEADER_LEN + u16::MAX as usize + TAG_LEN, max: MAX_FRAME_LEN })
    );
}

#[test]
fn body_trailing_bytes_wrong_direction_and_unknown_kind() {
    let mut f = ping_frame(1);
    // Append a byte to the body and fix the length field.
    f.truncate(f.len() - TAG_LEN);
    f.push(0x00);
    let len = (f.len() - HEADER_LEN) as u16;
    f[16..18].copy_from_slice(&len.to_le_bytes());
    f.extend_from_slice(&[0u8; TAG_LEN]);
    assert_eq!(decode(&resign(f)), Err(FrameError::BodyTrailingBytes { kind: 0x04, extra: 1 }));

    let status = RobotMessage::Status(common::status()).encode(&mut common::counter(1), &common::key()).unwrap();
    assert_eq!(decode(&status), Err(FrameError::WrongDirection { kind: 0x82 }));
    let mut unknown = ping_frame(2);
    unknown[3] = 0x7e;
    assert_eq!(decode(&resign(unknown)), Err(FrameError::UnknownKind { kind: 0x7e }));
}

#[test]
fn plan_bounds_are_enforced_on_encode_and_decode() {
    let key = common::key();
    let enc = |p: shared_types::planner_to_robot::Plan| PlannerMessage::Plan(p).encode(&mut common::counter(1), &key);

    let mut p = common::small_plan();
    p.waypoints.clear();
    assert_eq!(enc(p), Err(FrameError::Invalid(ValidationError::NoWaypoints)));

    let mut p = common::small_plan();
    p.waypoints = vec![Waypoint { x_mm: 0, y_mm: 0, speed_cap_mm_s: None }; MAX_WAYPOINTS + 1];
    assert_eq!(
        enc(p),
        Err(FrameError::Invalid(ValidationError::TooManyWaypoints { max: 4096, actual: 4097 }))
    );

    let mut p = common::small_plan();
    p.waypoints[2].x_mm = 1_000_001;
    assert_eq!(
        enc(p),
        Err(FrameError::Invalid(ValidationError::CoordinateOutOfBounds {
            field: FieldPath::element("waypoints", 2, "x"),
            value_mm: 1_000_001,
            limit_mm: 1_000_000,
        }))
    );

    let mut p = common::small_plan();
    p.waypoints[1].speed_cap_mm_s = NonZeroU16::new(10_001);
    assert_eq!(
        enc(p),
        Err(FrameError::Invalid(ValidationError::SpeedOutOfBounds {
            field: FieldPath::element("waypoints", 1, "speed_cap"),
            value_mm_s: 10_001,
            max_mm_s: 10_000,
        }))
    );

    assert_eq!(
        Waypoint::from_metres(f64::NAN, 0.0, None),
        Err(ValidationError::NonFinite { field: FieldPath::field("waypoint.x") })
    );
    assert_eq!(
        PoseMm::from_metres(0.0, f64::INFINITY, 0.0),
        Err(ValidationError::NonFinite { field: FieldPath::field("start.y") })
    );

    // Decode side: a body whose deltas walk past the bound, signed with the right key.
    let mut p = common::small_plan();
    p.waypoints = vec![Waypoint { x_mm: 999_000, y_mm: 0, speed_cap_mm_s: None }; 2];
    let good = PlannerMessage::Plan(p).encode(&mut common::counter(1), &key).unwrap();
    // Second waypoint's dx is 0 (zigzag 0x00): make it +1500 mm (zigzag 3000 = b8 17 → needs 2
    // bytes), so rebuild by hand: replace the last delta triple 00 00 00 with b817 00 00.
    let body = &good[HEADER_LEN..good.len() - TAG_LEN];
    let tail = body.len() - 3 - 3; // tol (1 byte 0x32) and max speed (2 bytes f403) follow the deltas
    assert_eq!(&body[tail..tail + 3], &[0, 0, 0]);
    let mut edited = body[..tail].to_vec();
    edited.extend_from_slice(&[0xb8, 0x17, 0x00, 0x00]);
    edited.extend_from_slice(&body[tail + 3..]);
    let forged = encode_frame(0x01, SenderId(1), 2, &edited, &key).unwrap();
    assert_eq!(
        decode(&forged),
        Err(FrameError::Invalid(ValidationError::CoordinateOutOfBounds {
            field: FieldPath::element("waypoints", 1, "x"),
            value_mm: 1_000_500,
            limit_mm: 1_000_000,
        }))
    );
}

#[test]
fn every_frame_error_maps_to_a_refusal_reason() {
    assert_eq!(RefusalReason::from(&FrameError::BadTag), RefusalReason::BadTag);
    assert_eq!(
        RefusalReason::from(&FrameError::Replay { sender: 1, last: 5, got: 4 }),
        RefusalReason::Replay { last: 5, got: 4 }
    );
    assert_eq!(
        RefusalReason::from(&FrameError::Invalid(ValidationError::TooManyWaypoints { max: 4096, actual: 5000 })),
        RefusalReason::TooManyWaypoints { max: 4096, actual: 5000 }
    );
    assert_eq!(
        RefusalReason::from(&FrameError::UnsupportedVersion { ours: 1, theirs: 3 }),
        RefusalReason::UnsupportedVersion { ours: 1, theirs: 3 }
    );
    assert_eq!(
        RefusalReason::from(&FrameError::SequenceAhead { sender: 1, got: u64::MAX, max: 9 }),
        RefusalReason::SequenceAhead { got: u64::MAX, max: 9 }
    );
}

#[test]
fn out_of_range_values_are_refused_naming_the_field() {
    // A zero speed is outside 1..=10000 (not "above the limit"), and the refusal names the field.
    let zero = ValidationError::SpeedOutOfBounds { field: FieldPath::field("max_speed"), value_mm_s: 0, max_mm_s: 10_000 };
    let r = RefusalReason::from(&zero);
    assert_eq!(r, RefusalReason::FieldOutOfRange { field: PlanField::MaxSpeed, index: None, value: 0, min: 1, max: 10_000 });
    assert_eq!(r.to_string(), "max_speed = 0 mm/s is outside 1..=10000 mm/s");
    let far = ValidationError::CoordinateOutOfBounds {
        field: FieldPath::element("waypoints", 12, "x"),
        value_mm: 1_000_001,
        limit_mm: 1_000_000,
    };
    assert_eq!(RefusalReason::from(&far).to_string(), "waypoints[12].x = 1000001 mm is outside -1000000..=1000000 mm");
    let tol = ValidationError::ToleranceOutOfBounds { value_mm: 0, min_mm: 1, max_mm: 5000 };
    assert_eq!(
        RefusalReason::from(&tol),
        RefusalReason::FieldOutOfRange { field: PlanField::GoalTolerance, index: None, value: 0, min: 1, max: 5000 }
    );
}

#[test]
fn status_with_non_finite_values_is_refused() {
    let mut s = common::status();
    s.pose.x_m = f32::NAN;
    assert_eq!(
        RobotMessage::Status(s).encode(&mut common::counter(1), &common::key()),
        Err(FrameError::Invalid(ValidationError::NonFinite { field: FieldPath::field("pose.x") }))
    );
    let mut s = common::status();
    s.progress = 1.5;
    assert_eq!(
        RobotMessage::Status(s).encode(&mut common::counter(1), &common::key()),
        Err(FrameError::Invalid(ValidationError::OutOfRange { field: FieldPath::field("progress") }))
    );
}
