//! Golden byte vectors: they pin the envelope and every message's field order.
//!
//! A failing test here means a protocol migration (bump `PROTOCOL_VERSION`), not a new vector.
//! The key, sender and sequence are fixed so the HMAC tag is fixed too.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code

mod common;

use shared_types::names::PlanId;
use shared_types::planner_to_robot::{Cancel, Ping, PlannerMessage, Stop};
use shared_types::robot_to_planner::{Ack, AckResult, PlanField, Pong, RefusalReason, RobotMessage};
use shared_types::wire::{ReplayGuard, HEADER_LEN, TAG_LEN};

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn planner_frame(m: &PlannerMessage) -> Vec<u8> {
    m.encode(&mut common::counter(0x1122_3344_5566_7788), &common::key()).unwrap()
}

fn robot_frame(m: &RobotMessage) -> Vec<u8> {
    m.encode(&mut common::counter(0x1122_3344_5566_7788), &common::key()).unwrap()
}

/// Checks the header by hand (independent of the encoder) and returns (body hex, tag hex).
fn split(frame: &[u8], kind: u8) -> (String, String) {
    assert_eq!(&frame[..2], b"DT", "magic");
    assert_eq!(frame[2], 1, "version");
    assert_eq!(frame[3], kind, "kind");
    assert_eq!(&frame[4..8], &[0x04, 0x03, 0x02, 0x01], "sender id, little-endian");
    assert_eq!(&frame[8..16], &[0x88, 0x77, 0x66, 0x55, 0x44, 0x33, 0x22, 0x11], "sequence, little-endian");
    let body_len = u16::from_le_bytes([frame[16], frame[17]]) as usize;
    assert_eq!(frame.len(), HEADER_LEN + body_len + TAG_LEN, "length field");
    let body = &frame[HEADER_LEN..HEADER_LEN + body_len];
    (hex(body), hex(&frame[HEADER_LEN + body_len..]))
}

fn decodes_back_planner(frame: &[u8], m: &PlannerMessage) {
    let got = PlannerMessage::decode(frame, &common::key(), &mut ReplayGuard::new()).unwrap();
    assert_eq!(&got.message, m);
}

fn decodes_back_robot(frame: &[u8], m: &RobotMessage) {
    let got = RobotMessage::decode(frame, &common::key(), &mut ReplayGuard::new()).unwrap();
    assert_eq!(&got.message, m);
}

#[test]
fn plan_golden() {
    let m = PlannerMessage::Plan(common::small_plan());
    let f = planner_frame(&m);
    let (body, tag) = split(&f, 0x01);
    // plan_id 07 | robot: len 0a, "ugv-odrive" | created 1765000000000 = 80e4ca91af33 |
    // frame: kind 00, 1600 = c00c, 611 zigzag 1222 = c609, -5 zigzag = 09 |
    // start: 2000 zz 4000 = a01f, -150 zz 299 = ab02, 1571 zz 3142 = c618 |
    // 04 deltas (dx, dy, dcap), zigzag: (0,0,0) = 000000; (20,10,400) = 28 14 a006;
    // (20,-5,-20) = 28 09 27; (19,-5,-380) = 26 09 f705 | tol 50 = 32 | max 500 = f403
    assert_eq!(
        body,
        "070a7567762d6f647269766580e4ca91af3300c00cc60909a01fab02c61804\
         0000002814a006280927\
         2609f705\
         32f403"
    );
    assert_eq!(tag, GOLDEN_PLAN_TAG);
    decodes_back_planner(&f, &m);
}

#[test]
fn cancel_stop_ping_golden() {
    let cancel = PlannerMessage::Cancel(Cancel { plan_id: PlanId(300) });
    let f = planner_frame(&cancel);
    assert_eq!(split(&f, 0x02).0, "ac02");
    decodes_back_planner(&f, &cancel);

    let stop = PlannerMessage::Stop(Stop {});
    let f = planner_frame(&stop);
    assert_eq!(split(&f, 0x03).0, "");
    decodes_back_planner(&f, &stop);

    let ping = PlannerMessage::Ping(Ping { nonce: 1 });
    let f = planner_frame(&ping);
    assert_eq!(split(&f, 0x04).0, "01");
    assert_eq!(hex(&f), GOLDEN_PING_FRAME);
    decodes_back_planner(&f, &ping);
}

#[test]
fn ack_status_pong_golden() {
    let ok = RobotMessage::Ack(Ack { acked_seq: 5, plan_id: Some(PlanId(7)), result: AckResult::Accepted });
    let f = robot_frame(&ok);
    assert_eq!(split(&f, 0x81).0, "05010700");
    decodes_back_robot(&f, &ok);

    let refused = RobotMessage::Ack(Ack {
        acked_seq: 6,
        plan_id: None,
        result: AckResult::Refused(RefusalReason::StartTooFar { distance_mm: 1200, max_mm: 500 }),
    });
    let f = robot_frame(&refused);
    // seq 06 | None 00 | Refused 01 | variant StartTooFar = 10 (0x0a) | 1200=b009 | 500=f403
    assert_eq!(split(&f, 0x81).0, "0600010ab009f403");
    decodes_back_robot(&f, &refused);

    // A variant appended later in version 1 (its index pins the appended order).
    let field = RobotMessage::Ack(Ack {
        acked_seq: 6,
        plan_id: None,
        result: AckResult::Refused(RefusalReason::FieldOutOfRange {
            field: PlanField::WaypointSpeedCap,
            index: Some(1),
            value: 0,
            min: 1,
            max: 10_000,
        }),
    });
    let f = robot_frame(&field);
    // seq 06 | None 00 | Refused 01 | variant FieldOutOfRange = 19 (0x13) | WaypointSpeedCap 09 |
    // Some 01, 01 | zigzag 0 = 00, 1 = 02, 10000 = a09c01
    assert_eq!(split(&f, 0x81).0, "060001130901010002a09c01");
    decodes_back_robot(&f, &field);

    let status = RobotMessage::Status(common::status());
    let f = robot_frame(&status);
    // Some 01, 07 | Following 01 | Ready 01 | f32 LE: 0.25 = 0000803e, 1.5 = 0000c03f,
    // -0.25 = 000080be, 0.5 = 0000003f, 0.4 = cdcccc3e, -0.1 = cdccccbd, 0.02 = 0ad7a33c | faults 00
    assert_eq!(
        split(&f, 0x82).0,
        "01070101\
         0000803e0000c03f000080be0000003fcdcccc3ecdccccbd0ad7a33c\
         00"
    );
    decodes_back_robot(&f, &status);

    let pong = RobotMessage::Pong(Pong { nonce: 1, uptime_ms: 1000 });
    let f = robot_frame(&pong);
    assert_eq!(split(&f, 0x83).0, "01e807");
    decodes_back_robot(&f, &pong);
}

// Tags computed by this encoder and checked independently with Python's `hmac` module
// (HMAC-SHA256, key b"dreamtonav-golden-test-key-0001!", over header + body).
const GOLDEN_PLAN_TAG: &str = "4fe866ef77c795971a025db1acb58ddcaeda5b94b546a64b893bac3ed147dc63";
const GOLDEN_PING_FRAME: &str = "4454010404030201887766554433221101000143b2e164d49f926f255533c1faa15cc5eb1a32376751dc327e0d0732a7ad6a37";
