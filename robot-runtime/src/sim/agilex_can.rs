//! The AgileX base side of CAN protocol v2: standby until 0x421 = CAN, 0x111 sets the
//! chassis velocity, the base's own 500 ms command timeout, 0x211 every 100 ms, 0x221 / 0x311 /
//! 0x251..0x254 every 20 ms, over a [`DiffDrivePlant`].

use hw_config::RobotConfig;
use hw_config::robot::DriverProtocol;

use super::plant::{DiffDrivePlant, SimControl, TruthLog};
use crate::clock::Clock;
use crate::codec::CanFrame;
use crate::codec::agilex::{
    ID_CONTROL_MODE, ID_ERROR_CLEAR, ID_MOTION_COMMAND, MODE_CAN, MODE_STANDBY, Message, VEHICLE_ESTOP, VEHICLE_NORMAL,
};
use crate::drivers::link::{CanBus, CanIdFilter, LinkError};

/// The base stops after this long without 0x111, s.
pub const COMMAND_TIMEOUT_S: f64 = 0.5;
/// 0x211 period, s.
pub const SYSTEM_STATE_S: f64 = 0.1;
/// 0x221 / 0x311 / 0x25x period, s.
pub const FEEDBACK_S: f64 = 0.02;
/// Simulated battery, 0.1 V.
pub const BATTERY_DV: u16 = 262;

/// The frames the base takes (motion command, control mode, error clear): its socket's
/// receive filter.
pub fn receive_filters() -> Vec<CanIdFilter> {
    [ID_MOTION_COMMAND, ID_CONTROL_MODE, ID_ERROR_CLEAR].into_iter().map(CanIdFilter::exact).collect()
}

/// The simulator.
pub struct AgilexSim {
    plant: DiffDrivePlant,
    signs: (f64, f64),
    mode: u8,
    target: (f64, f64),
    last_cmd_s: Option<f64>,
    next_state_s: f64,
    next_fb_s: f64,
    count: u8,
}

impl AgilexSim {
    /// A simulator for a robot file with `driver.protocol = "agilex-can"`.
    pub fn new(cfg: &RobotConfig, seed: u64) -> Result<Self, LinkError> {
        let bad = |m: &str| LinkError::new("agilex sim", m);
        let DriverProtocol::AgilexCan(_) = &cfg.driver.protocol else { return Err(bad("robot file is not agilex-can")) };
        let k = cfg.diff_drive().ok_or_else(|| bad("no kinematics"))?;
        Ok(Self {
            plant: DiffDrivePlant::new(*k, cfg.limits.max_accel_m_s2 * 2.0, seed),
            // The base counts forward travel up on both odometers (ugv_sdk's convention),
            // whatever the robot file believes: the driver must find a wrong file out.
            signs: (1.0, 1.0),
            mode: MODE_STANDBY,
            target: (0.0, 0.0),
            last_cmd_s: None,
            next_state_s: 0.0,
            next_fb_s: 0.0,
            count: 0,
        })
    }

    /// A base whose odometers count with these signs for forward travel (a base wired unlike
    /// AgileX's own convention of +1 on both sides, to test the driver's check).
    pub fn with_odometer_signs(mut self, left: f64, right: f64) -> Self {
        self.signs = (left, right);
        self
    }

    fn handle(&mut self, f: &CanFrame, t_s: f64) {
        match Message::try_from(f) {
            Ok(Message::ControlMode { mode }) => self.mode = mode,
            Ok(Message::MotionCommand { linear_mm_s, angular_mrad_s, .. }) if self.mode == MODE_CAN => {
                self.target = (f64::from(linear_mm_s) * 1e-3, f64::from(angular_mrad_s) * 1e-3);
                self.last_cmd_s = Some(t_s);
            }
            _ => {}
        }
    }

    /// Runs until `ctl.stop`.
    pub fn run(&mut self, bus: &mut dyn CanBus, clock: &dyn Clock, ctl: &SimControl, log: &mut TruthLog) -> Result<(), LinkError> {
        let t0 = clock.now_ns();
        let mut last_s = 0.0;
        while !ctl.stopping() {
            // Wait up to 1 ms for traffic, then advance the plant to now.
            let (t_s, frames) = super::can_io::receive_batch(bus, clock, t0);
            let paused = ctl.is_paused();
            if !paused {
                for f in &frames {
                    self.handle(f, t_s);
                }
            }
            // The base's own timeout: no 0x111 for 500 ms (or not in CAN mode) → speed 0.
            let estop = ctl.fault_injected();
            let active = !estop && self.mode == MODE_CAN && self.last_cmd_s.is_some_and(|c| t_s - c <= COMMAND_TIMEOUT_S);
            let (v, w) = if active { self.target } else { (0.0, 0.0) };
            let (tl, tr) = self.plant.motor_targets(v, w);
            let dt = (t_s - last_s).max(0.0);
            last_s = t_s;
            self.plant.step(tl, tr, dt);
            ctl.set_truth(self.plant.truth);
            log.record(&self.plant.truth);
            if paused {
                continue;
            }
            if t_s >= self.next_state_s && !ctl.heartbeat_silent() {
                self.next_state_s = t_s + SYSTEM_STATE_S;
                self.count = self.count.wrapping_add(1);
                let m = Message::SystemState {
                    vehicle_state: if estop { VEHICLE_ESTOP } else { VEHICLE_NORMAL },
                    control_mode: self.mode,
                    battery_dv: BATTERY_DV,
                    error_code: 0,
                    count: self.count,
                };
                let _ = bus.send(&CanFrame::from(m));
            }
            if t_s >= self.next_fb_s {
                self.next_fb_s = t_s + FEEDBACK_S;
                let (el, er) = self.plant.encoder_travel_m();
                let tpm = self.plant.turns_per_m();
                let k = *self.plant.kinematics();
                let vl = self.plant.left.vel_turns_s * k.left_direction.sign() / tpm;
                let vr = self.plant.right.vel_turns_s * k.right_direction.sign() / tpm;
                let sat = |x: f64| x.round().clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16;
                let msgs = [
                    Message::MotionState {
                        linear_mm_s: sat(500.0 * (vl + vr)),
                        angular_mrad_s: sat(1000.0 * (vr - vl) / k.track_width_m),
                        lateral_mm_s: 0,
                        steering_mrad: 0,
                    },
                    Message::Odometry {
                        left_mm: (el * 1000.0 * self.signs.0).round() as i32,
                        right_mm: (er * 1000.0 * self.signs.1).round() as i32,
                    },
                ];
                for m in msgs {
                    let _ = bus.send(&CanFrame::from(m));
                }
                for motor in 1..=4u8 {
                    let m = if motor % 2 == 1 { &self.plant.right } else { &self.plant.left };
                    let rpm = sat(m.vel_turns_s * 60.0);
                    let pulses = (m.pos_turns * 4096.0) as i32;
                    let _ = bus.send(&CanFrame::from(Message::ActuatorHs { motor, rpm, current_da: 0, pulses }));
                }
            }
        }
        log.flush();
        Ok(())
    }
}
