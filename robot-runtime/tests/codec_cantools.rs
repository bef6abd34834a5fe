//! Cross-check: python `cantools`, reading the DBC files shipped in `robot-runtime/dbc/`,
//! decodes the frames the project's codecs encode to the same values the codecs decode.
//!
//! Needs python3 with cantools (`pip install -r .ci/requirements.txt`). Without it the test
//! prints `SKIPPED: <reason>` and passes — unless the environment variable `CI` is set, where
//! a missing tool is a failure.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test harness code outside #[test] fns

#[path = "../../tests/support/ci.rs"]
mod ci;

use std::collections::BTreeMap;
use std::io::Write;
use std::path::PathBuf;
use std::process::{Command, Stdio};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use robot_runtime::codec::CanFrame;
use robot_runtime::codec::agilex;
use robot_runtime::codec::odrive_can::{Message, NodeId, OdriveFrame};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Whether cantools can run; prints SKIPPED (or fails under CI) otherwise.
fn cantools_available() -> bool {
    let ok = Command::new("python3")
        .args(["-c", "import cantools"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        let reason = "python3 with cantools not found (pip install -r .ci/requirements.txt)";
        if ci::ci() {
            panic!("{reason}, and CI is set");
        }
        println!("SKIPPED: {reason}");
    }
    ok
}

fn cantools_decode(dbc: &str, frames: &[CanFrame]) -> Vec<BTreeMap<String, f64>> {
    let mut child = Command::new("python3")
        .arg(root().join("scripts/cantools_decode.py"))
        .arg(root().join("dbc").join(dbc))
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    {
        let mut stdin = child.stdin.take().unwrap();
        for f in frames {
            let hex: String = f.data().iter().map(|b| format!("{b:02x}")).collect();
            writeln!(stdin, "{:x} {hex}", f.id()).unwrap();
        }
    }
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    text.lines()
        .map(|l| {
            assert!(!l.starts_with("ERROR"), "cantools: {l}");
            l.split_whitespace()
                .map(|kv| {
                    let (k, v) = kv.split_once('=').unwrap();
                    (k.to_string(), v.parse::<f64>().unwrap())
                })
                .collect()
        })
        .collect()
}

fn expect_eq(what: &str, got: &BTreeMap<String, f64>, want: &[(&str, f64)]) {
    assert_eq!(got.len(), want.len(), "{what}: cantools gave {got:?}, codec {want:?}");
    for (k, v) in want {
        let g = got.get(*k).unwrap_or_else(|| panic!("{what}: no signal {k} in {got:?}"));
        assert!((g - v).abs() <= 1e-9 * v.abs().max(1.0), "{what}: {k} cantools {g}, codec {v}");
    }
}

/// The values the ODrive codec decodes, named as in `dbc/odrive_can.dbc`.
fn odrive_signals(m: &Message) -> Vec<(&'static str, f64)> {
    match *m {
        Message::Heartbeat { axis_error, axis_state, motor_error_flag, encoder_error_flag, controller_flags } => vec![
            ("Axis_Error", f64::from(axis_error)),
            ("Axis_State", f64::from(axis_state)),
            ("Motor_Error_Flag", f64::from(motor_error_flag)),
            ("Encoder_Error_Flag", f64::from(encoder_error_flag)),
            ("Controller_Flags", f64::from(controller_flags)),
        ],
        Message::SetAxisState { state } => vec![("Axis_Requested_State", f64::from(state))],
        Message::EncoderEstimates { pos_turns, vel_turns_s } => {
            vec![("Pos_Estimate", f64::from(pos_turns)), ("Vel_Estimate", f64::from(vel_turns_s))]
        }
        Message::SetControllerModes { control_mode, input_mode } => {
            vec![("Control_Mode", f64::from(control_mode)), ("Input_Mode", f64::from(input_mode))]
        }
        Message::SetInputVel { vel_turns_s, torque_ff_nm } => {
            vec![("Input_Vel", f64::from(vel_turns_s)), ("Input_Torque_FF", f64::from(torque_ff_nm))]
        }
        Message::Estop | Message::ClearErrors => vec![],
    }
}

#[test]
fn cantools_decodes_odrive_frames_as_the_codec_does() {
    if !cantools_available() {
        return;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut msgs = Vec::new();
    for i in 0..300 {
        let node = NodeId::try_from((i % 2) as u8).unwrap();
        let msg = match i % 7 {
            0 => Message::Heartbeat {
                axis_error: rng.random(),
                axis_state: rng.random_range(0..=13),
                motor_error_flag: rng.random_range(0..=1),
                encoder_error_flag: rng.random_range(0..=1),
                controller_flags: rng.random(),
            },
            1 => Message::Estop,
            2 => Message::SetAxisState { state: rng.random_range(1..=8) },
            3 => Message::EncoderEstimates { pos_turns: rng.random_range(-1e4..1e4), vel_turns_s: rng.random_range(-100.0..100.0) },
            4 => Message::SetControllerModes { control_mode: rng.random_range(0..=3), input_mode: rng.random_range(0..=7) },
            5 => Message::SetInputVel { vel_turns_s: rng.random_range(-50.0..50.0), torque_ff_nm: rng.random_range(-2.0..2.0) },
            _ => Message::ClearErrors,
        };
        msgs.push(OdriveFrame { node, msg });
    }
    let frames: Vec<CanFrame> = msgs.iter().map(|m| CanFrame::from(*m)).collect();
    let decoded = cantools_decode("odrive_can.dbc", &frames);
    assert_eq!(decoded.len(), frames.len());
    for ((m, f), got) in msgs.iter().zip(&frames).zip(&decoded) {
        // The codec's own decoding is the reference the DBC must agree with.
        let back = OdriveFrame::try_from(f).unwrap();
        assert_eq!(back, *m);
        expect_eq(&format!("{f}"), got, &odrive_signals(&back.msg));
    }
    println!("cantools agreed with the ODrive codec on {} frames ({} command ids)", frames.len(), 7);
}

fn agilex_signals(m: &agilex::Message) -> Vec<(&'static str, f64)> {
    use agilex::Message as M;
    let s = |x: i16, k: f64| f64::from(x) * k;
    match *m {
        M::MotionCommand { linear_mm_s, angular_mrad_s, lateral_mm_s, steering_mrad }
        | M::MotionState { linear_mm_s, angular_mrad_s, lateral_mm_s, steering_mrad } => vec![
            ("Angular_Velocity", s(angular_mrad_s, 0.001)),
            ("Lateral_Velocity", s(lateral_mm_s, 0.001)),
            ("Linear_Velocity", s(linear_mm_s, 0.001)),
            ("Steering_Angle", s(steering_mrad, 0.001)),
        ],
        M::ControlMode { mode } => vec![("Control_Mode", f64::from(mode))],
        M::ErrorClear { code } => vec![("Error_Clear_Code", f64::from(code))],
        M::SystemState { vehicle_state, control_mode, battery_dv, error_code, count } => vec![
            ("Battery_Voltage", f64::from(battery_dv) * 0.1),
            ("Control_Mode", f64::from(control_mode)),
            ("Count", f64::from(count)),
            ("Error_Code", f64::from(error_code)),
            ("Vehicle_State", f64::from(vehicle_state)),
        ],
        M::ActuatorHs { rpm, current_da, pulses, .. } => vec![
            ("Motor_Current", s(current_da, 0.1)),
            ("Motor_Speed", f64::from(rpm)),
            ("Pulse_Count", f64::from(pulses)),
        ],
        M::Odometry { left_mm, right_mm } => vec![("Left_Wheel_Odometry", f64::from(left_mm)), ("Right_Wheel_Odometry", f64::from(right_mm))],
    }
}

#[test]
fn cantools_decodes_agilex_frames_as_the_codec_does() {
    if !cantools_available() {
        return;
    }
    use agilex::Message as M;
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut msgs = Vec::new();
    for i in 0..300 {
        let msg = match i % 7 {
            0 => M::MotionCommand { linear_mm_s: rng.random(), angular_mrad_s: rng.random(), lateral_mm_s: rng.random(), steering_mrad: rng.random() },
            1 => M::ControlMode { mode: rng.random_range(0..=2) },
            2 => M::ErrorClear { code: rng.random_range(0..=4) },
            3 => M::SystemState {
                vehicle_state: rng.random_range(0..=2),
                control_mode: rng.random_range(0..=2),
                battery_dv: rng.random(),
                error_code: rng.random(),
                count: rng.random(),
            },
            4 => M::MotionState { linear_mm_s: rng.random(), angular_mrad_s: rng.random(), lateral_mm_s: rng.random(), steering_mrad: rng.random() },
            5 => M::ActuatorHs { motor: rng.random_range(1..=4), rpm: rng.random(), current_da: rng.random(), pulses: rng.random() },
            _ => M::Odometry { left_mm: rng.random(), right_mm: rng.random() },
        };
        msgs.push(msg);
    }
    let frames: Vec<CanFrame> = msgs.iter().map(|m| CanFrame::from(*m)).collect();
    let decoded = cantools_decode("agilex_v2.dbc", &frames);
    assert_eq!(decoded.len(), frames.len());
    for ((m, f), got) in msgs.iter().zip(&frames).zip(&decoded) {
        let back = agilex::Message::try_from(f).unwrap();
        assert_eq!(back, *m);
        expect_eq(&format!("{f}"), got, &agilex_signals(&back));
    }
    println!("cantools agreed with the AgileX codec on {} frames", frames.len());
}
