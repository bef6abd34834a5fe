//! Bad input through the real `dreamtonav` binary: every case gets its documented exit code
//! (`dreamtonav --help`, the README's table) and a message that names what is wrong — never a
//! panic (exit 101), a silent clamp, or a code that means something else.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code

use std::io::{Read, Write};
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use shared_types::planner_to_robot::PlannerMessage;
use shared_types::robot_to_planner::{Ack, AckResult, RefusalReason, RobotMessage};
use shared_types::wire::{AuthKey, HEADER_LEN, ReplayGuard, SenderId, SequenceCounter, frame_len_from_header};

const KEY: [u8; 32] = *b"dtn-bad-input-test-key-01234567!";

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_dreamtonav"))
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dtn-bad-input-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The robot and camera files of a shipped example, and a key file.
fn files(dir: &Path) -> (PathBuf, PathBuf, PathBuf) {
    let robot = dir.join("robot.toml");
    std::fs::write(&robot, hw_config::profiles::ROBOT_UGV_ODRIVE).unwrap();
    let camera = dir.join("camera.toml");
    std::fs::write(&camera, hw_config::profiles::CAMERA_ELEVATED_1280X704).unwrap();
    let key = dir.join("robot.key");
    hw_config::key::write_key_file(&key, &hex(&KEY)).unwrap();
    (robot, camera, key)
}

fn hex(b: &[u8]) -> String {
    b.iter().map(|v| format!("{v:02x}")).collect()
}

/// A port nothing listens on.
fn closed_port() -> String {
    let l = TcpListener::bind("127.0.0.1:0").unwrap();
    l.local_addr().unwrap().to_string()
}

#[test]
fn durations_speeds_and_tolerances_out_of_range_are_usage_errors_naming_the_flag() {
    let dir = scratch("ranges");
    let (robot, camera, key) = files(&dir);
    let addr = closed_port();
    for bad in ["nan", "-1", "0", "inf", "1e300"] {
        for sub in ["ping", "stop", "watch"] {
            let o = bin().args([sub, "--robot", &addr, "--key"]).arg(&key).arg(format!("--timeout-s={bad}")).output().unwrap();
            assert_eq!(o.status.code(), Some(2), "{sub} --timeout-s {bad}: {}", text(&o));
            let t = text(&o);
            assert!(t.contains("--timeout-s") && t.contains("0.1..=3600"), "{sub} --timeout-s {bad}: {t}");
        }
    }
    // `--flag=value`, so that a negative value reaches the flag's parser.
    let extract = |flag: &str, value: &str| {
        bin().args(["extract", "--video", "v.mp4", "--robot"]).arg(&robot).arg("--camera").arg(&camera).arg("--out").arg(dir.join("o")).arg(format!("{flag}={value}")).output().unwrap()
    };
    for bad in ["nan", "0", "-0.5", "10.5", "1e300"] {
        let o = extract("--speed-m-s", bad);
        assert_eq!(o.status.code(), Some(2), "--speed-m-s {bad}: {}", text(&o));
        assert!(text(&o).contains("--speed-m-s") && text(&o).contains("m/s"), "{}", text(&o));
    }
    for bad in ["nan", "0", "-1", "5.5", "1e300"] {
        let o = extract("--goal-tolerance-m", bad);
        assert_eq!(o.status.code(), Some(2), "--goal-tolerance-m {bad}: {}", text(&o));
        assert!(text(&o).contains("--goal-tolerance-m") && text(&o).contains("0.001..=5"), "{}", text(&o));
    }
    let o = bin().args(["plan", "--image", "x.png", "--prompt", "go", "--robot"]).arg(&robot).arg("--camera").arg(&camera).args(["--out", "o", "--speed-m-s", "NaN"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_scene_that_is_not_an_image_is_bad_input() {
    let dir = scratch("image");
    let (robot, camera, _) = files(&dir);
    let not_image = dir.join("scene.png");
    std::fs::write(&not_image, "this is a text file, not a PNG\n").unwrap();
    let o = bin()
        .args(["plan", "--json", "--prompt", "drive to the blue box", "--image"])
        .arg(&not_image)
        .arg("--robot")
        .arg(&robot)
        .arg("--camera")
        .arg(&camera)
        .arg("--out")
        .arg(dir.join("out"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(3), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["exit_code"], 3);
    assert!(v["error"].as_str().unwrap().contains("scene.png"), "{v}");
    assert!(!dir.join("out").join("dream").exists(), "nothing is dreamed from a non-image");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_output_folder_that_cannot_be_written_is_exit_7_before_any_backend_runs() {
    let dir = scratch("out");
    let (robot, camera, _) = files(&dir);
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/ugv-red-blue/scene.png");
    let file = dir.join("a-file");
    std::fs::write(&file, "").unwrap();
    // Below a regular file, and on /proc (where nothing can be made): not writable even as root.
    for out in [file.join("out"), PathBuf::from("/proc/dreamtonav-out")] {
        let o = bin()
            .args(["plan", "--prompt", "drive to the blue box", "--image"])
            .arg(&scene)
            .arg("--robot")
            .arg(&robot)
            .arg("--camera")
            .arg(&camera)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(7), "{}: {}", out.display(), text(&o));
        assert!(text(&o).contains(&out.display().to_string()), "{}", text(&o));
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn link_commands_have_documented_codes() {
    let dir = scratch("link");
    let (_, _, key) = files(&dir);
    let addr = closed_port();
    // No robot listening: 10 (link failed), not 1.
    for sub in ["ping", "stop"] {
        let o = bin().args([sub, "--robot", &addr, "--key"]).arg(&key).args(["--timeout-s", "1"]).output().unwrap();
        assert_eq!(o.status.code(), Some(10), "{sub}: {}", text(&o));
        assert!(text(&o).contains(&addr), "{}", text(&o));
    }
    // A key file that is not a key, a plan file that is not a plan: 3 (bad input).
    let bad_key = dir.join("bad.key");
    std::fs::write(&bad_key, "not hex").unwrap();
    let o = bin().args(["ping", "--robot", &addr, "--key"]).arg(&bad_key).output().unwrap();
    assert_eq!(o.status.code(), Some(3), "{}", text(&o));
    assert!(text(&o).contains("bad.key"), "{}", text(&o));
    let bad_plan = dir.join("plan.json");
    std::fs::write(&bad_plan, "{}").unwrap();
    let o = bin().args(["send", "--robot", &addr, "--key"]).arg(&key).arg(&bad_plan).output().unwrap();
    assert_eq!(o.status.code(), Some(3), "{}", text(&o));
    assert!(text(&o).contains("plan.json"), "{}", text(&o));
    // The help lists every code.
    let o = bin().arg("--help").output().unwrap();
    let help = String::from_utf8_lossy(&o.stdout);
    for code in ["0 ", "2 ", "3 ", "4 ", "5 ", "6 ", "7 ", "8 ", "9 ", "10 ", "11 ", "130 "] {
        assert!(help.contains(&format!("\n  {code}")), "--help lacks exit code {code}: {help}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A robot that refuses every frame with `reason` (as a gateway does a replayed or old sequence
/// number), answering one connection.
fn refusing_robot(listener: TcpListener, reason: RefusalReason) -> std::thread::JoinHandle<usize> {
    std::thread::spawn(move || {
        let key = AuthKey::new(KEY).unwrap();
        let mut guard = ReplayGuard::new();
        let (mut s, _) = listener.accept().unwrap();
        let mut seq = SequenceCounter::starting_now(SenderId(0x8000_0001));
        let mut answered = 0;
        loop {
            let mut h = [0u8; HEADER_LEN];
            if s.read_exact(&mut h).is_err() {
                break;
            }
            let mut buf = vec![0u8; frame_len_from_header(&h).unwrap()];
            buf[..HEADER_LEN].copy_from_slice(&h);
            s.read_exact(&mut buf[HEADER_LEN..]).unwrap();
            let got = PlannerMessage::decode(&buf, &key, &mut guard).unwrap();
            let ack = RobotMessage::Ack(Ack { acked_seq: got.seq, plan_id: None, result: AckResult::Refused(reason) });
            s.write_all(&ack.encode(&mut seq, &key).unwrap()).unwrap();
            answered += 1;
        }
        answered
    })
}

#[test]
fn a_refused_ping_prints_the_refusal_not_no_answer() {
    let dir = scratch("refused");
    let (_, _, key) = files(&dir);
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap().to_string();
    let reason = RefusalReason::Replay { last: u64::MAX, got: 1_700_000_000_000_000 };
    let robot = refusing_robot(listener, reason);
    let o = bin().args(["ping", "--robot", &addr, "--key"]).arg(&key).args(["--timeout-s", "3"]).output().unwrap();
    assert_eq!(o.status.code(), Some(9), "{}", text(&o));
    let t = text(&o);
    assert!(t.contains("REFUSED") && t.contains(&reason.to_string()) && t.contains("Replay"), "{t}");
    assert!(!t.contains("no answer"), "{t}");
    assert_eq!(robot.join().unwrap(), 1);
    // The same for stop: the robot's refusal, code 9 (it was 2, clap's usage code).
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap().to_string();
    let robot = refusing_robot(listener, RefusalReason::BadTag);
    let o = bin().args(["stop", "--robot", &addr, "--key"]).arg(&key).output().unwrap();
    assert_eq!(o.status.code(), Some(9), "{}", text(&o));
    assert!(text(&o).contains("REFUSED"), "{}", text(&o));
    robot.join().unwrap();
    let _ = std::fs::remove_dir_all(&dir);
}
