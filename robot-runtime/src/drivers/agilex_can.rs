//! Differential drive on an AgileX base (Scout, Scout Mini, Tracer) over CAN protocol v2
//! ([`crate::codec::agilex`]).
//!
//! Start-up: 0x421 (CAN mode) every [`RETRY_NS`] until 0x211 reports control mode CAN (the base
//! powers up in standby and ignores 0x111 until then). Then one 0x111 per cycle at
//! `driver.command_rate_hz`, at least 60 Hz (the base wants ≥ 50 Hz and stops by itself after
//! 500 ms without one; the margin absorbs scheduling jitter).
//! Odometry: the 0x311 odometers (mm, per-side signs from the robot file: +1 on both sides on
//! AgileX bases, as ugv_sdk's parser reads them) integrated as a diff drive, velocities from
//! 0x221. **Odometer check:** while moving, each side's odometer travel must agree in sign and
//! magnitude (ratio within [`ODOMETER_RATIO_MIN`]..=[`ODOMETER_RATIO_MAX`], judged over
//! [`ODOMETER_CHECK_M`] of expected travel) with the travel 0x221's linear and angular speed
//! imply; otherwise the driver faults (`CONFIG` + `ODOMETRY_UNTRUSTED`, latched until restart)
//! with an error naming the field, e.g. `driver.odometry_right_sign`. Faults: 0x211 older than `heartbeat_timeout_s` (heartbeat
//! lost), vehicle state e-stop / exception, error bits (cleared with 0x441 once a second), bus
//! down. Shut-down: zero 0x111 for 100 ms, then standby (0x421 = 0).

use hw_config::RobotConfig;
use hw_config::robot::DriverProtocol;
use shared_types::faults::Faults;
use shared_types::ipc::OdometrySource;

use super::DriverError;
use super::can_port::CanPort;
use super::link::{CanBus, CanIdFilter};
use super::motion::{DiffOdometry, Setpoint, Twist};
use super::platform::{LinkCounters, OdometrySample, Platform};
use crate::clock::Clock;
use crate::codec::CanFrame;
use crate::codec::agilex::{
    CLEAR_ALL, ID_MOTION_STATE, ID_ODOMETRY, ID_SYSTEM_STATE, MODE_CAN, MODE_STANDBY, Message, VEHICLE_ESTOP, VEHICLE_NORMAL,
};

/// Start-up retry interval, ns.
pub const RETRY_NS: u64 = 500_000_000;
/// Error-clear interval, ns.
pub const CLEAR_NS: u64 = 1_000_000_000;
/// The base wants 0x111 at at least this rate, Hz.
pub const MIN_COMMAND_RATE_HZ: f64 = 50.0;
/// The driver runs at least this much above [`MIN_COMMAND_RATE_HZ`] (60 Hz, 0.6 % of a
/// 500 kbit/s bus): scheduling jitter only ever makes a cycle late, so a loop aimed exactly at
/// 50 Hz averages just below it.
pub const RATE_MARGIN: f64 = 1.2;

/// Expected travel of one side over which its odometer is judged, m (long enough that frames
/// arriving in bursts, as on a loaded computer, average out).
pub const ODOMETER_CHECK_M: f64 = 0.2;
/// Smallest odometer / motion-state travel ratio accepted.
pub const ODOMETER_RATIO_MIN: f64 = 0.5;
/// Largest odometer / motion-state travel ratio accepted.
pub const ODOMETER_RATIO_MAX: f64 = 2.0;

/// The robot-file fields of the two odometers' signs.
const SIGN_FIELDS: [&str; 2] = ["driver.odometry_left_sign", "driver.odometry_right_sign"];

/// Compares, per side, the 0x311 odometers' travel with the travel 0x221's speeds imply.
///
/// The expected travel integrates the latest motion state over the driver's own clock (poll
/// to poll); the measured one adds up odometer differences frame by frame. Neither depends on
/// when a frame happened to be read, so frames read in bursts do not skew the ratio.
#[derive(Debug, Clone, Default)]
struct OdometerCheck {
    last_odometer: Option<(f64, f64)>,
    last_poll_ns: Option<u64>,
    expected_m: [f64; 2],
    measured_m: [f64; 2],
}

impl OdometerCheck {
    fn restart(&mut self) {
        self.expected_m = [0.0; 2];
        self.measured_m = [0.0; 2];
    }

    /// Time passes with `motion` (at every poll).
    fn advance(&mut self, now_ns: u64, motion: &Twist, track_m: f64) {
        let Some(t0) = self.last_poll_ns.replace(now_ns) else { return };
        let dt = now_ns.saturating_sub(t0) as f64 * 1e-9;
        if dt > 0.2 {
            // A silent spell: start the comparison over.
            self.restart();
            return;
        }
        let half = 0.5 * track_m * motion.yaw_rate_rad_s;
        self.expected_m[0] += (motion.vx_m_s - half) * dt;
        self.expected_m[1] += (motion.vx_m_s + half) * dt;
    }

    /// One odometer frame (signed metres); returns the side (0 left, 1 right) and the measured
    /// and expected travel when a side disagrees.
    fn odometer(&mut self, l: f64, r: f64) -> Option<(usize, f64, f64)> {
        let (l0, r0) = self.last_odometer.replace((l, r))?;
        let meas = [l - l0, r - r0];
        if meas.iter().any(|d| d.abs() > 0.5) {
            // A reset or a reconnect: start the comparison over.
            self.restart();
            return None;
        }
        for (side, d) in meas.into_iter().enumerate() {
            self.measured_m[side] += d;
        }
        for side in 0..2 {
            if self.expected_m[side].abs() >= ODOMETER_CHECK_M {
                let (m, e) = (self.measured_m[side], self.expected_m[side]);
                self.expected_m[side] = 0.0;
                self.measured_m[side] = 0.0;
                let ratio = m / e;
                if !(ODOMETER_RATIO_MIN..=ODOMETER_RATIO_MAX).contains(&ratio) {
                    return Some((side, m, e));
                }
            }
        }
        None
    }
}

/// The frames the driver decodes (system state, motion state, odometry): its socket's kernel
/// receive filter, so other traffic on the bus never reaches the driver.
pub fn receive_filters() -> Vec<CanIdFilter> {
    [ID_SYSTEM_STATE, ID_MOTION_STATE, ID_ODOMETRY].into_iter().map(CanIdFilter::exact).collect()
}

/// The AgileX v2 platform.
pub struct AgilexPlatform<B: CanBus> {
    port: CanPort<B>,
    odo: DiffOdometry,
    left_sign: f64,
    right_sign: f64,
    period_ns: u64,
    heartbeat_timeout_ns: u64,
    last_state_ns: Option<u64>,
    vehicle_state: u8,
    control_mode: u8,
    error_code: u16,
    battery_v: f32,
    motion: Twist,
    last_attempt_ns: Option<u64>,
    last_clear_ns: Option<u64>,
    dry_run: bool,
    odom_out: Option<OdometrySample>,
    track_width_m: f64,
    check: OdometerCheck,
    odometer_fault: Option<&'static str>,
}

impl<B: CanBus> AgilexPlatform<B> {
    /// The platform for a robot whose driver protocol is `agilex-can`, on `bus`.
    pub fn new(cfg: &RobotConfig, bus: B) -> Result<Self, DriverError> {
        let DriverProtocol::AgilexCan(c) = &cfg.driver.protocol else {
            return Err(DriverError::Config(format!("{}: driver.protocol is not agilex-can", cfg.source.display())));
        };
        let k = cfg.diff_drive().ok_or_else(|| DriverError::Config("agilex-can needs [kinematics]".into()))?;
        Ok(Self {
            port: CanPort::new(bus, "agilex-can"),
            odo: DiffOdometry::new(k.track_width_m),
            left_sign: c.odometry_left_sign,
            right_sign: c.odometry_right_sign,
            period_ns: (1e9 / c.command_rate_hz.max(MIN_COMMAND_RATE_HZ * RATE_MARGIN)) as u64,
            heartbeat_timeout_ns: (cfg.safety.heartbeat_timeout_s * 1e9) as u64,
            last_state_ns: None,
            vehicle_state: VEHICLE_NORMAL,
            control_mode: MODE_STANDBY,
            error_code: 0,
            battery_v: f32::NAN,
            motion: Twist::ZERO,
            last_attempt_ns: None,
            last_clear_ns: None,
            dry_run: cfg.driver.dry_run,
            odom_out: None,
            track_width_m: k.track_width_m,
            check: OdometerCheck::default(),
            odometer_fault: None,
        })
    }

    /// The robot-file field whose odometer disagreed with the motion state, once one did.
    pub fn odometer_fault(&self) -> Option<&'static str> {
        self.odometer_fault
    }

    fn state_fresh(&self, now_ns: u64) -> bool {
        self.last_state_ns.is_some_and(|t| now_ns.saturating_sub(t) <= self.heartbeat_timeout_ns)
    }

    fn send(&mut self, m: Message) {
        self.port.send(&CanFrame::from(m));
    }

    fn has_error(&self) -> bool {
        self.error_code != 0 || (self.vehicle_state != VEHICLE_NORMAL && self.vehicle_state != VEHICLE_ESTOP)
    }
}

impl<B: CanBus> Platform for AgilexPlatform<B> {
    fn name(&self) -> &'static str {
        "agilex-can"
    }

    fn period_ns(&self) -> u64 {
        self.period_ns
    }

    fn poll(&mut self, now_ns: u64) {
        let mut frames = Vec::new();
        if self.port.poll(now_ns, |f| frames.push(*f)) {
            self.last_attempt_ns = None;
            self.odo.rereference();
            self.check = OdometerCheck::default();
        }
        self.check.advance(now_ns, &self.motion, self.track_width_m);
        for f in frames {
            let Ok(m) = Message::try_from(&f) else { continue };
            self.port.counters.received += 1;
            match m {
                Message::SystemState { vehicle_state, control_mode, battery_dv, error_code, .. } => {
                    self.last_state_ns = Some(now_ns);
                    self.vehicle_state = vehicle_state;
                    self.control_mode = control_mode;
                    self.error_code = error_code;
                    self.battery_v = f32::from(battery_dv) * 0.1;
                }
                Message::MotionState { linear_mm_s, angular_mrad_s, .. } => {
                    self.motion = Twist {
                        vx_m_s: f64::from(linear_mm_s) * 1e-3,
                        vy_m_s: 0.0,
                        yaw_rate_rad_s: f64::from(angular_mrad_s) * 1e-3,
                    };
                }
                Message::Odometry { left_mm, right_mm } => {
                    let l = f64::from(left_mm) * 1e-3 * self.left_sign;
                    let r = f64::from(right_mm) * 1e-3 * self.right_sign;
                    if let Some((side, measured, expected)) = self.check.odometer(l, r)
                        && self.odometer_fault.is_none()
                    {
                        let field = SIGN_FIELDS[side];
                        self.odometer_fault = Some(field);
                        tracing::error!(
                            field,
                            measured_m = measured,
                            expected_m = expected,
                            "agilex: {field} looks wrong: the 0x311 odometer moved {measured:.3} m where 0x221 (motion state) implies {expected:.3} m; \
                             check the robot file (AgileX bases count forward travel up on both sides: +1)"
                        );
                    }
                    self.odo.update(l, r, now_ns, 0.5);
                    self.odom_out = Some(OdometrySample { t_ns: now_ns, pose: self.odo.pose, twist: self.motion, source: OdometrySource::Platform });
                }
                _ => {}
            }
        }
    }

    fn actuate(&mut self, now_ns: u64, sp: &Setpoint) {
        if self.port.is_down() {
            return;
        }
        if (self.control_mode != MODE_CAN || !self.state_fresh(now_ns))
            && self.last_attempt_ns.is_none_or(|t| now_ns.saturating_sub(t) >= RETRY_NS)
        {
            self.last_attempt_ns = Some(now_ns);
            tracing::info!("agilex: start-up: request CAN control mode (0x421)");
            self.send(Message::ControlMode { mode: MODE_CAN });
        }
        if self.has_error() && self.last_clear_ns.is_none_or(|t| now_ns.saturating_sub(t) >= CLEAR_NS) {
            self.last_clear_ns = Some(now_ns);
            tracing::warn!(error_code = self.error_code, state = self.vehicle_state, "agilex: clearing errors (0x441)");
            self.send(Message::ErrorClear { code: CLEAR_ALL });
        }
        // Every cycle, 0x111: the set-point when ready, else zero (the base ignores it in standby).
        let t = if self.ready() { sp.twist } else { Twist::ZERO };
        let m = Message::motion_command(t.vx_m_s, t.yaw_rate_rad_s).unwrap_or(Message::MotionCommand {
            linear_mm_s: 0,
            angular_mrad_s: 0,
            lateral_mm_s: 0,
            steering_mrad: 0,
        });
        self.send(m);
    }

    fn ready(&self) -> bool {
        !self.port.is_down()
            && self.last_state_ns.is_some()
            && self.control_mode == MODE_CAN
            && self.vehicle_state == VEHICLE_NORMAL
            && self.error_code == 0
    }

    fn faults(&self, now_ns: u64) -> Faults {
        let mut f = Faults::NONE;
        if self.port.is_down() {
            return f.with(Faults::BUS_DOWN);
        }
        if !self.state_fresh(now_ns) {
            return f.with(Faults::CONTROLLER_HEARTBEAT_LOST);
        }
        if self.vehicle_state == VEHICLE_ESTOP {
            f = f.with(Faults::EMERGENCY_STOP);
        }
        if self.has_error() {
            f = f.with(Faults::CONTROLLER_ERROR);
        }
        if self.odometer_fault.is_some() {
            f = f.with(Faults::CONFIG).with(Faults::ODOMETRY_UNTRUSTED);
        }
        f
    }

    fn take_odometry(&mut self) -> Option<OdometrySample> {
        self.odom_out.take()
    }

    fn battery_v(&self) -> f32 {
        self.battery_v
    }

    fn counters(&self) -> LinkCounters {
        self.port.counters
    }

    fn dry_run(&self) -> bool {
        self.dry_run
    }

    fn shutdown(&mut self, clock: &dyn Clock) {
        for _ in 0..5 {
            self.send(Message::MotionCommand { linear_mm_s: 0, angular_mrad_s: 0, lateral_mm_s: 0, steering_mrad: 0 });
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        self.send(Message::ControlMode { mode: MODE_STANDBY });
        tracing::info!(t_ns = clock.now_ns(), "agilex: standby");
    }
}
