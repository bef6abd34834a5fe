//! The planner's link against a scripted robot on loopback: plan files load and quantise,
//! acknowledgements are matched to their frame while status frames interleave, refusals come
//! back typed, pings round-trip, and a restarted link is not a replay.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code

use std::io::{Read, Write};
use std::net::TcpListener;
use std::time::Duration;

use host_planner::link::plan_file::PlanFile;
use host_planner::link::{LinkError, RobotLink};
use shared_types::faults::Faults;
use shared_types::geometry::Pose2;
use shared_types::names::PlanId;
use shared_types::planner_to_robot::PlannerMessage;
use shared_types::robot_to_planner::{Ack, AckResult, Pong, RefusalReason, RobotMessage, Status};
use shared_types::state::{DriverState, FollowState};
use shared_types::wire::{AuthKey, HEADER_LEN, ReplayGuard, SenderId, SequenceCounter, frame_len_from_header};

const KEY: [u8; 32] = [3; 32];

const PLAN_JSON: &str = r#"{
  "plan_id": 12,
  "robot": "ugv-odrive",
  "start": { "x_m": 0.0, "y_m": 0.0, "yaw_rad": 0.0 },
  "waypoints": [ { "x_m": 0.0204, "y_m": 0.0 }, { "x_m": 0.04, "y_m": 0.001, "speed_cap_m_s": 0.3 } ],
  "goal_tolerance_m": 0.05,
  "max_speed_m_s": 0.5
}"#;

fn status(progress: f32) -> Status {
    Status {
        plan_id: Some(PlanId(12)),
        state: FollowState::Following,
        driver: DriverState::Ready,
        progress,
        pose: Pose2::new(0.1, 0.0, 0.0),
        speed_m_s: 0.3,
        yaw_rate_rad_s: 0.0,
        tracking_error_m: 0.01,
        faults: Faults::default(),
    }
}

/// A scripted robot: for each frame, two status frames, then the answer.
fn fake_robot(listener: TcpListener, connections: usize) -> std::thread::JoinHandle<Vec<PlannerMessage>> {
    std::thread::spawn(move || {
        let key = AuthKey::new(KEY).unwrap();
        let mut guard = ReplayGuard::new();
        let mut got = Vec::new();
        for _ in 0..connections {
            let (mut s, _) = listener.accept().unwrap();
            let mut seq = SequenceCounter::starting_now(SenderId(0x8000_0001));
            loop {
                let mut h = [0u8; HEADER_LEN];
                if s.read_exact(&mut h).is_err() {
                    break;
                }
                let mut buf = vec![0u8; frame_len_from_header(&h).unwrap()];
                buf[..HEADER_LEN].copy_from_slice(&h);
                s.read_exact(&mut buf[HEADER_LEN..]).unwrap();
                let reply = match PlannerMessage::decode(&buf, &key, &mut guard) {
                    Ok(r) => {
                        let m = match &r.message {
                            PlannerMessage::Ping(p) => RobotMessage::Pong(Pong { nonce: p.nonce, uptime_ms: 5 }),
                            PlannerMessage::Plan(p) if p.robot.as_str() == "ugv-odrive" => RobotMessage::Ack(Ack {
                                acked_seq: r.seq,
                                plan_id: Some(p.plan_id),
                                result: AckResult::Accepted,
                            }),
                            PlannerMessage::Plan(p) => RobotMessage::Ack(Ack {
                                acked_seq: r.seq,
                                plan_id: Some(p.plan_id),
                                result: AckResult::Refused(RefusalReason::WrongRobot),
                            }),
                            _ => RobotMessage::Ack(Ack { acked_seq: r.seq, plan_id: None, result: AckResult::Accepted }),
                        };
                        got.push(r.message);
                        m
                    }
                    Err(e) => RobotMessage::Ack(Ack { acked_seq: 0, plan_id: None, result: AckResult::Refused((&e).into()) }),
                };
                for p in [0.1, 0.2] {
                    s.write_all(&RobotMessage::Status(status(p)).encode(&mut seq, &key).unwrap()).unwrap();
                }
                // Written in two pieces, so the client must reassemble a split frame.
                let bytes = reply.encode(&mut seq, &key).unwrap();
                s.write_all(&bytes[..7]).unwrap();
                s.flush().unwrap();
                std::thread::sleep(Duration::from_millis(20));
                s.write_all(&bytes[7..]).unwrap();
            }
        }
        got
    })
}

#[test]
fn plan_file_round_trips_and_refuses_bad_values() {
    let f = PlanFile::from_json(PLAN_JSON, "plan.json").unwrap();
    let plan = f.to_plan("plan.json").unwrap();
    assert_eq!(plan.plan_id, PlanId(12));
    assert_eq!(plan.waypoints.len(), 2);
    assert_eq!(plan.waypoints[0].x_mm, 20, "quantised to mm");
    assert_eq!(plan.waypoints[1].speed_cap_mm_s.map(|c| c.get()), Some(300));
    assert_eq!((plan.goal_tolerance_mm, plan.max_speed_mm_s), (50, 500));
    let back = PlanFile::from_plan(&plan).to_plan("x").unwrap();
    assert_eq!(back.waypoints, plan.waypoints);
    let bad = PLAN_JSON.replace("\"x_m\": 0.04", "\"x_m\": 4000.0");
    assert!(PlanFile::from_json(&bad, "bad.json").unwrap().to_plan("bad.json").is_err());
    let typo = PLAN_JSON.replace("goal_tolerance_m", "goal_tolerance");
    let e = PlanFile::from_json(&typo, "typo.json").unwrap_err().to_string();
    assert!(e.starts_with("typo.json:"), "{e}");
}

#[test]
fn link_matches_acks_keeps_statuses_and_pings() {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap().to_string();
    let robot = fake_robot(listener, 2);
    let plan = PlanFile::from_json(PLAN_JSON, "p").unwrap().to_plan("p").unwrap();
    let t = Duration::from_secs(20);
    {
        let mut link = RobotLink::connect(&addr, AuthKey::new(KEY).unwrap(), SenderId(7), t).unwrap();
        let ack = link.send_plan(&plan, t).unwrap();
        assert_eq!(ack.result, AckResult::Accepted);
        assert_eq!(ack.plan_id, Some(PlanId(12)));
        // The statuses that arrived before the ack are kept.
        assert!((link.next_status(t).unwrap().progress - 0.1).abs() < 1e-6);
        assert!((link.next_status(t).unwrap().progress - 0.2).abs() < 1e-6);
        let mut other = plan.clone();
        other.robot = "go1".try_into().unwrap();
        assert_eq!(link.send_plan(&other, t).unwrap().result, AckResult::Refused(RefusalReason::WrongRobot));
        let (pong, _rtt) = link.ping(99, t).unwrap();
        assert_eq!(pong.nonce, 99);
        assert_eq!(link.stop(t).unwrap().result, AckResult::Accepted);
    }
    // A second session of the same sender starts above the first: not a replay.
    std::thread::sleep(Duration::from_millis(5));
    let mut link = RobotLink::connect(&addr, AuthKey::new(KEY).unwrap(), SenderId(7), t).unwrap();
    assert_eq!(link.cancel(PlanId(12), t).unwrap().result, AckResult::Accepted);
    drop(link);
    let got = robot.join().unwrap();
    // Each connect authenticates with a ping: 2 of them, plus the 5 requests.
    assert_eq!(got.len(), 7);
    assert!(matches!(got[0], PlannerMessage::Ping(_)) && matches!(got[6], PlannerMessage::Cancel(_)));
}

#[test]
fn connect_failure_and_wrong_key_are_reported() {
    // Nothing listens on a just-released port.
    let port = TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let e = RobotLink::connect(&format!("127.0.0.1:{port}"), AuthKey::new(KEY).unwrap(), SenderId(1), Duration::from_secs(5))
        .unwrap_err();
    assert!(matches!(e, LinkError::Connect { .. }), "{e}");
    // Wrong key: the robot answers BadTag (with acked_seq 0), which the link returns as the ack.
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap().to_string();
    let robot = fake_robot(listener, 1);
    // The robot's replies are signed with the right key, which this link does not have: the
    // connect's authenticating ping already fails.
    let r = RobotLink::connect(&addr, AuthKey::new([9u8; 32]).unwrap(), SenderId(1), Duration::from_secs(20));
    assert!(matches!(r, Err(LinkError::Frame(_))), "{r:?}");
    let _ = robot.join();
}

/// A robot that says it has seen a higher number from this sender: the link moves its counter
/// above it and resends once; any other refusal of a ping comes back as `LinkError::Refused`.
#[test]
fn a_replay_refusal_resyncs_once_and_other_refusals_are_returned() {
    use shared_types::wire::Message as _;
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap().to_string();
    let robot = std::thread::spawn(move || {
        let key = AuthKey::new(KEY).unwrap();
        let (mut s, _) = listener.accept().unwrap();
        let mut seq = SequenceCounter::starting_now(SenderId(0x8000_0001));
        let mut seen = Vec::new();
        let mut last = 0u64;
        for i in 0..3 {
            let mut h = [0u8; HEADER_LEN];
            s.read_exact(&mut h).unwrap();
            let mut buf = vec![0u8; frame_len_from_header(&h).unwrap()];
            buf[..HEADER_LEN].copy_from_slice(&h);
            s.read_exact(&mut buf[HEADER_LEN..]).unwrap();
            let opened = PlannerMessage::open(&buf, &key).unwrap();
            seen.push(opened.seq);
            let reply = match (i, opened.message.unwrap()) {
                (0, _) => {
                    last = opened.seq + 5_000_000;
                    RobotMessage::Ack(Ack { acked_seq: opened.seq, plan_id: None, result: AckResult::Refused(RefusalReason::Replay { last, got: opened.seq }) })
                }
                (1, PlannerMessage::Ping(p)) if opened.seq > last => RobotMessage::Pong(Pong { nonce: p.nonce, uptime_ms: 1 }),
                _ => RobotMessage::Ack(Ack { acked_seq: opened.seq, plan_id: None, result: AckResult::Refused(RefusalReason::TooManyClients { max: 1 }) }),
            };
            s.write_all(&reply.encode(&mut seq, &key).unwrap()).unwrap();
        }
        seen
    });
    let t = Duration::from_secs(20);
    let mut link = RobotLink::connect(&addr, AuthKey::new(KEY).unwrap(), SenderId(3), t).unwrap();
    let r = link.ping(2, t);
    assert!(matches!(r, Err(LinkError::Refused(RefusalReason::TooManyClients { max: 1 }))), "{r:?}");
    let seen = robot.join().unwrap();
    assert!(seen[1] > seen[0] + 5_000_000, "{seen:?}");
}
