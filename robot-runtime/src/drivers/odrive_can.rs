//! Differential drive on two ODrive axes over CAN Simple ([`crate::codec::odrive_can`]).
//!
//! Start-up (and recovery after any fault): Clear_Errors → Set_Controller_Modes(velocity,
//! passthrough) — the firmware defaults to *position* control, in which velocity set-points
//! barely move the wheels — → Set_Axis_Requested_State(closed loop); repeated every
//! [`RETRY_NS`] until both heartbeats report closed loop without errors. Then Set_Input_Vel for
//! both axes every cycle (which also feeds the ODrive watchdog). Odometry integrates the
//! encoder estimates (0x009, 100 Hz). Faults: a heartbeat older than `heartbeat_timeout_s`,
//! axis error / motor / encoder / controller flags, the bus down. Shut-down: zero velocity,
//! then idle.

use hw_config::RobotConfig;
use hw_config::robot::DriverProtocol;
use shared_types::faults::Faults;
use shared_types::ipc::OdometrySource;

use super::DriverError;
use super::can_port::CanPort;
use super::link::{CanBus, CanIdFilter};
use super::motion::{DiffDrive, DiffOdometry, Setpoint};
use super::platform::{LinkCounters, OdometrySample, Platform};
use crate::clock::Clock;
use crate::codec::CanFrame;
use crate::codec::odrive_can::{
    AXIS_STATE_CLOSED_LOOP, AXIS_STATE_IDLE, CONTROL_MODE_VELOCITY, INPUT_MODE_PASSTHROUGH, Message, NodeId, OdriveFrame,
};

/// Start-up retry interval, ns.
pub const RETRY_NS: u64 = 500_000_000;
/// Loop period, ns (50 Hz).
pub const PERIOD_NS: u64 = 20_000_000;

#[derive(Debug, Clone, Copy)]
struct Axis {
    node: NodeId,
    last_heartbeat_ns: Option<u64>,
    axis_error: u32,
    axis_state: u8,
    flags_error: bool,
    pos_turns: Option<f64>,
    vel_turns_s: f64,
    fresh_estimate: bool,
}

impl Axis {
    fn new(node: NodeId) -> Self {
        Self { node, last_heartbeat_ns: None, axis_error: 0, axis_state: 0, flags_error: false, pos_turns: None, vel_turns_s: 0.0, fresh_estimate: false }
    }
}

/// Every frame of the two axes' node ids (`node << 5 | any cmd`): the driver's socket's kernel
/// receive filter, so other traffic on the bus never reaches the driver.
pub fn receive_filters(c: &hw_config::robot::OdriveCan) -> Vec<CanIdFilter> {
    [c.left_node_id, c.right_node_id].into_iter().map(|n| CanIdFilter { id: u16::from(n & 0x3F) << 5, mask: 0x7E0 }).collect()
}

/// The ODrive CAN Simple platform.
pub struct OdriveCanPlatform<B: CanBus> {
    port: CanPort<B>,
    dd: DiffDrive,
    odo: DiffOdometry,
    axes: [Axis; 2],
    heartbeat_timeout_ns: u64,
    last_attempt_ns: Option<u64>,
    dry_run: bool,
    odom_out: Option<OdometrySample>,
}

impl<B: CanBus> OdriveCanPlatform<B> {
    /// The platform for a robot whose driver protocol is `odrive-can`, on `bus`.
    pub fn new(cfg: &RobotConfig, bus: B) -> Result<Self, DriverError> {
        let DriverProtocol::OdriveCan(c) = &cfg.driver.protocol else {
            return Err(DriverError::Config(format!("{}: driver.protocol is not odrive-can", cfg.source.display())));
        };
        let k = cfg.diff_drive().ok_or_else(|| DriverError::Config("odrive-can needs [kinematics]".into()))?;
        let node = |n: u8| NodeId::try_from(n).map_err(|e| DriverError::Config(e.to_string()));
        Ok(Self {
            port: CanPort::new(bus, "odrive-can"),
            dd: DiffDrive::new(*k),
            odo: DiffOdometry::new(k.track_width_m),
            axes: [Axis::new(node(c.left_node_id)?), Axis::new(node(c.right_node_id)?)],
            heartbeat_timeout_ns: (cfg.safety.heartbeat_timeout_s * 1e9) as u64,
            last_attempt_ns: None,
            dry_run: cfg.driver.dry_run,
            odom_out: None,
        })
    }

    fn send(&mut self, node: NodeId, msg: Message) {
        self.port.send(&CanFrame::from(OdriveFrame { node, msg }));
    }

    fn axis_ok(&self, a: &Axis, now_ns: u64) -> bool {
        a.last_heartbeat_ns.is_some_and(|t| now_ns.saturating_sub(t) <= self.heartbeat_timeout_ns)
    }

    fn handle(&mut self, f: OdriveFrame, now_ns: u64) {
        let Some(i) = self.axes.iter().position(|a| a.node == f.node) else { return };
        let a = &mut self.axes[i];
        match f.msg {
            Message::Heartbeat { axis_error, axis_state, motor_error_flag, encoder_error_flag, controller_flags } => {
                a.last_heartbeat_ns = Some(now_ns);
                a.axis_error = axis_error;
                a.axis_state = axis_state;
                a.flags_error = motor_error_flag != 0 || encoder_error_flag != 0 || controller_flags & 1 != 0;
            }
            Message::EncoderEstimates { pos_turns, vel_turns_s } => {
                a.pos_turns = Some(f64::from(pos_turns));
                a.vel_turns_s = f64::from(vel_turns_s);
                a.fresh_estimate = true;
            }
            _ => {}
        }
    }
}

impl<B: CanBus> Platform for OdriveCanPlatform<B> {
    fn name(&self) -> &'static str {
        "odrive-can"
    }

    fn period_ns(&self) -> u64 {
        PERIOD_NS
    }

    fn poll(&mut self, now_ns: u64) {
        let mut frames = Vec::new();
        if self.port.poll(now_ns, |f| frames.push(*f)) {
            self.last_attempt_ns = None;
        }
        for frame in frames {
            // Other traffic on a shared bus is not an error.
            if let Ok(f) = OdriveFrame::try_from(&frame) {
                self.port.counters.received += 1;
                self.handle(f, now_ns);
            }
        }
        if self.axes.iter().all(|a| a.fresh_estimate)
            && let (Some(l), Some(r)) = (self.axes[0].pos_turns, self.axes[1].pos_turns)
        {
            let (lm, rm) = (self.dd.left_m_from_motor_turns(l), self.dd.right_m_from_motor_turns(r));
            self.odo.update(lm, rm, now_ns, 0.5);
            for a in &mut self.axes {
                a.fresh_estimate = false;
            }
            // The twist from the ODrive's own velocity estimates (smoother than differencing
            // positions sampled at the driver's rate).
            let twist = self.dd.twist_from_wheels(
                self.dd.left_m_from_motor_turns(self.axes[0].vel_turns_s),
                self.dd.right_m_from_motor_turns(self.axes[1].vel_turns_s),
            );
            self.odom_out = Some(OdometrySample { t_ns: now_ns, pose: self.odo.pose, twist, source: OdometrySource::Wheel });
        }
    }

    fn actuate(&mut self, now_ns: u64, sp: &Setpoint) {
        if !self.ready() {
            if self.last_attempt_ns.is_none_or(|t| now_ns.saturating_sub(t) >= RETRY_NS) {
                self.last_attempt_ns = Some(now_ns);
                tracing::info!("odrive can: start-up: clear errors, velocity mode, closed loop");
                let nodes = [self.axes[0].node, self.axes[1].node];
                for n in nodes {
                    self.send(n, Message::ClearErrors);
                    self.send(n, Message::SetControllerModes { control_mode: CONTROL_MODE_VELOCITY, input_mode: INPUT_MODE_PASSTHROUGH });
                    self.send(n, Message::SetInputVel { vel_turns_s: 0.0, torque_ff_nm: 0.0 });
                    self.send(n, Message::SetAxisState { state: AXIS_STATE_CLOSED_LOOP });
                }
            } else {
                // Zero set-points keep the ODrive watchdog fed while waiting.
                for n in [self.axes[0].node, self.axes[1].node] {
                    self.send(n, Message::SetInputVel { vel_turns_s: 0.0, torque_ff_nm: 0.0 });
                }
            }
            return;
        }
        let w = self.dd.motors_from_twist(&sp.twist);
        let (l, r) = (self.axes[0].node, self.axes[1].node);
        self.send(l, Message::SetInputVel { vel_turns_s: w.left_turns_s as f32, torque_ff_nm: 0.0 });
        self.send(r, Message::SetInputVel { vel_turns_s: w.right_turns_s as f32, torque_ff_nm: 0.0 });
    }

    fn ready(&self) -> bool {
        !self.port.is_down()
            && self.axes.iter().all(|a| {
                a.last_heartbeat_ns.is_some() && a.axis_state == AXIS_STATE_CLOSED_LOOP as u8 && a.axis_error == 0 && !a.flags_error
            })
    }

    fn faults(&self, now_ns: u64) -> Faults {
        let mut f = Faults::NONE;
        if self.port.is_down() {
            f = f.with(Faults::BUS_DOWN);
        }
        for a in &self.axes {
            if !self.axis_ok(a, now_ns) {
                f = f.with(Faults::CONTROLLER_HEARTBEAT_LOST);
            } else if a.axis_error != 0 || a.flags_error {
                f = f.with(Faults::CONTROLLER_ERROR);
            }
        }
        f
    }

    fn take_odometry(&mut self) -> Option<OdometrySample> {
        self.odom_out.take()
    }

    fn counters(&self) -> LinkCounters {
        self.port.counters
    }

    fn dry_run(&self) -> bool {
        self.dry_run
    }

    fn shutdown(&mut self, clock: &dyn Clock) {
        let (l, r) = (self.axes[0].node, self.axes[1].node);
        for _ in 0..3 {
            self.send(l, Message::SetInputVel { vel_turns_s: 0.0, torque_ff_nm: 0.0 });
            self.send(r, Message::SetInputVel { vel_turns_s: 0.0, torque_ff_nm: 0.0 });
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        self.send(l, Message::SetAxisState { state: AXIS_STATE_IDLE });
        self.send(r, Message::SetAxisState { state: AXIS_STATE_IDLE });
        tracing::info!(t_ns = clock.now_ns(), "odrive can: axes idle");
    }
}
