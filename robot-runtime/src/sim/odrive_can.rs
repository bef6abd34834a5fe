//! The ODrive CAN Simple controller side: two axes (the robot file's node ids) driving a
//! [`DiffDrivePlant`], heartbeats every 100 ms and encoder estimates every 10 ms, the axis
//! watchdog, position mode at power-up.

use hw_config::RobotConfig;
use hw_config::robot::DriverProtocol;

use super::odrive_axis::{AxisSim, ENCODER_CPR};
use super::plant::{DiffDrivePlant, SimControl, TruthLog};
use crate::clock::Clock;
use crate::codec::CanFrame;
use crate::codec::odrive_can::{Message, NodeId, OdriveFrame};
use crate::drivers::link::{CanBus, LinkError};

/// Heartbeat period, s.
pub const HEARTBEAT_S: f64 = 0.1;
/// Encoder estimate period, s.
pub const ENCODER_S: f64 = 0.01;
/// Default watchdog timeout of the simulated axes, s.
pub const WATCHDOG_S: f64 = 0.5;

/// The simulator.
pub struct OdriveCanSim {
    plant: DiffDrivePlant,
    nodes: [NodeId; 2],
    axes: [AxisSim; 2],
    next_hb_s: f64,
    next_enc_s: f64,
}

impl OdriveCanSim {
    /// A simulator for a robot file with `driver.protocol = "odrive-can"`.
    pub fn new(cfg: &RobotConfig, seed: u64, watchdog_s: Option<f64>) -> Result<Self, LinkError> {
        let bad = |m: &str| LinkError::new("odrive-can sim", m);
        let DriverProtocol::OdriveCan(c) = &cfg.driver.protocol else { return Err(bad("robot file is not odrive-can")) };
        let k = cfg.diff_drive().ok_or_else(|| bad("no kinematics"))?;
        let node = |n: u8| NodeId::try_from(n).map_err(|e| bad(&e.to_string()));
        Ok(Self {
            plant: DiffDrivePlant::new(*k, cfg.limits.max_accel_m_s2 * 2.0, seed),
            nodes: [node(c.left_node_id)?, node(c.right_node_id)?],
            axes: [AxisSim::new(watchdog_s), AxisSim::new(watchdog_s)],
            next_hb_s: 0.0,
            next_enc_s: 0.0,
        })
    }

    fn pos(&self, i: usize) -> f64 {
        if i == 0 { self.plant.left.pos_turns } else { self.plant.right.pos_turns }
    }

    fn handle(&mut self, f: &CanFrame, t_s: f64) {
        let Ok(of) = OdriveFrame::try_from(f) else { return };
        let Some(i) = self.nodes.iter().position(|n| *n == of.node) else { return };
        self.axes[i].feed(t_s);
        let pos = self.pos(i);
        let a = &mut self.axes[i];
        match of.msg {
            Message::SetAxisState { state } => a.request_state(state, pos, t_s),
            Message::SetControllerModes { control_mode, input_mode } => {
                a.control_mode = control_mode;
                a.input_mode = input_mode;
            }
            Message::SetInputVel { vel_turns_s, .. } => a.input_vel = f64::from(vel_turns_s),
            Message::Estop => a.estop(),
            // Clear_Errors clears both axes of the board.
            Message::ClearErrors => {
                for a in &mut self.axes {
                    a.error = 0;
                }
            }
            _ => {}
        }
    }

    /// Runs until `ctl.stop`, logging the truth to `log`.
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
            let dt = (t_s - last_s).max(0.0);
            last_s = t_s;
            let fault = ctl.fault_injected();
            let tl = self.axes[0].update(self.plant.left.pos_turns, t_s, fault);
            let tr = self.axes[1].update(self.plant.right.pos_turns, t_s, fault);
            self.plant.step(tl, tr, dt);
            ctl.set_truth(self.plant.truth);
            log.record(&self.plant.truth);
            if paused {
                continue;
            }
            if t_s >= self.next_enc_s {
                self.next_enc_s = t_s + ENCODER_S;
                for i in 0..2 {
                    let m = if i == 0 { &self.plant.left } else { &self.plant.right };
                    let msg = Message::EncoderEstimates { pos_turns: m.encoder_turns(ENCODER_CPR) as f32, vel_turns_s: m.vel_turns_s as f32 };
                    let _ = bus.send(&CanFrame::from(OdriveFrame { node: self.nodes[i], msg }));
                }
            }
            if t_s >= self.next_hb_s && !ctl.heartbeat_silent() {
                self.next_hb_s = t_s + HEARTBEAT_S;
                for i in 0..2 {
                    let a = &self.axes[i];
                    let msg = Message::Heartbeat {
                        axis_error: a.error,
                        axis_state: a.state as u8,
                        motor_error_flag: u8::from(a.error & super::odrive_axis::AXIS_ERROR_MOTOR_FAILED != 0),
                        encoder_error_flag: 0,
                        controller_flags: 0,
                    };
                    let _ = bus.send(&CanFrame::from(OdriveFrame { node: self.nodes[i], msg }));
                }
            }
        }
        log.flush();
        Ok(())
    }
}
