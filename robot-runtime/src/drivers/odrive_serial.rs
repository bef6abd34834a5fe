//! Differential drive on one ODrive (two axes) over the ASCII protocol on a serial port
//! ([`crate::codec::odrive_ascii`]).
//!
//! Every cycle: `v <axis> <turns/s>` for both axes (feeds the watchdog; zero while not ready)
//! and `f <axis>` for both (encoder feedback → odometry); every [`STATUS_EVERY`] cycles one of
//! `r axisN.error` / `r axisN.current_state` in turn, and now and then `r vbus_voltage`.
//! `unknown command` lines (the empty-line quirk) are skipped. Lines end with `\n` only.
//!
//! **Matching replies to requests.** ODrive ASCII replies carry no request id, and a late,
//! lost or duplicated line must never be taken for another request's reply (a late `f 1`
//! taken for the next `f 0` would give the left wheel the right wheel's position). A reply is
//! attributed by its *shape* (two numbers answer `f`, one answers `r`) and its *tag*: the
//! protocol's reply carries a `*checksum` exactly when its command did, so a request sent with
//! a checksum and one sent without can never be confused. That gives four reply [`Slot`]s, and
//! each holds **at most one request in flight**: the left axis's `f` is always sent with a
//! checksum, the right axis's without; the `r` reads alternate between the two value slots.
//! A request is sent only into a free slot, so a reply in a slot belongs to that slot's one
//! request, however late it comes (its position is then simply an older sample of the right
//! axis). A slot's request unanswered after [`REPLY_TIMEOUT_NS`] is given up (counted); a
//! reply for an empty slot (a duplicate, or the answer to a request given up) cannot be
//! attributed and is discarded and counted ([`OdriveSerialPlatform::discarded`]).
//! Odometry integrates only a *pair*: both axes' replies to the requests of the same cycle
//! (the encoder positions are absolute, so a cycle without a pair loses no distance), stamped
//! with that cycle's send time. When more than [`MAX_FAILED_FRACTION`] of the last
//! [`FAILURE_WINDOW`] feedback requests failed (given up, or a discarded reply), the driver
//! reports `ODOMETRY_UNTRUSTED`, so the follower ends its plan instead of reporting "Reached"
//! on odometry it cannot trust. The `driver.checksum` setting governs every other command
//! (`v`, `w`, `sc`): the set-points the robot moves by.
//!
//! Start-up (and recovery): `sc` (clear errors), `w axisN.controller.config.control_mode 2`
//! (velocity; the firmware default is position), `w axisN.requested_state 8`, repeated every
//! [`RETRY_NS`] until both axes read closed loop with no error. Faults: no reply for
//! `heartbeat_timeout_s` or an I/O error (unplugged; the port is reopened every
//! [`REOPEN_NS`]) → serial lost; a non-zero axis error → controller error.
//! Shut-down: zero velocity, then `w axisN.requested_state 1` (idle).

use std::collections::VecDeque;
use std::time::Duration;

use hw_config::RobotConfig;
use hw_config::robot::DriverProtocol;
use shared_types::faults::Faults;
use shared_types::ipc::OdometrySource;

use super::DriverError;
use super::link::{LineSplitter, SerialLink};
use super::motion::{DiffDrive, DiffOdometry, Setpoint};
use super::platform::{LinkCounters, OdometrySample, Platform};
use crate::clock::Clock;
use crate::codec::odrive_ascii::{Command, LineBuf, Property, Reply, decode_tagged_reply, encode_command};
use crate::codec::odrive_can::{AXIS_STATE_CLOSED_LOOP, AXIS_STATE_IDLE, CONTROL_MODE_VELOCITY};

/// Loop period, ns (50 Hz).
pub const PERIOD_NS: u64 = 20_000_000;
/// Start-up retry interval, ns.
pub const RETRY_NS: u64 = 500_000_000;
/// Reopen interval of a lost port, ns.
pub const REOPEN_NS: u64 = 1_000_000_000;
/// Cycles between property reads.
pub const STATUS_EVERY: u64 = 3;
/// A request unanswered for this long is given up and its slot freed, at the second cycle
/// after it was sent (the ODrive answers within a few ms; a reply 25 ms late is still read in
/// time). Short, because an axis whose slot is busy is not sampled, and the follower stops on
/// odometry older than `safety.odometry_timeout_s`. A reply later than this may land in the
/// slot's next request of the same axis: an older sample of the same wheel (positions are
/// absolute, so it costs no distance), never another wheel's; that request's own reply is
/// then discarded.
pub const REPLY_TIMEOUT_NS: u64 = 35_000_000;
/// Feedback requests over which failures are counted (1 s at 50 Hz, two axes: 0.5 s).
pub const FAILURE_WINDOW: usize = 50;
/// Above this fraction of failed feedback requests in the window the odometry is untrusted.
pub const MAX_FAILED_FRACTION: f64 = 0.5;
/// Samples kept per axis while waiting for the other axis's reply of the same cycle.
const SAMPLES_KEPT: usize = 4;

/// What a slot's request asked for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Expect {
    Feedback(usize),
    Error(usize),
    State(usize),
    Vbus,
}

/// A reply slot: the reply's shape (`f`: two numbers, `r`: one) and tag (checksum or not).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Slot {
    /// `f` sent with a checksum (the left axis).
    FeedbackTagged = 0,
    /// `f` sent without (the right axis).
    FeedbackPlain = 1,
    /// `r` sent with a checksum.
    ValueTagged = 2,
    /// `r` sent without.
    ValuePlain = 3,
}

impl Slot {
    fn of_reply(reply: &Reply, tagged: bool) -> Option<Slot> {
        match (reply, tagged) {
            (Reply::Feedback { .. }, true) => Some(Slot::FeedbackTagged),
            (Reply::Feedback { .. }, false) => Some(Slot::FeedbackPlain),
            (Reply::Value(_), true) => Some(Slot::ValueTagged),
            (Reply::Value(_), false) => Some(Slot::ValuePlain),
            (Reply::UnknownCommand, _) => None,
        }
    }

    fn tagged(self) -> bool {
        matches!(self, Slot::FeedbackTagged | Slot::ValueTagged)
    }

    fn feedback_of_axis(i: usize) -> Slot {
        if i == 0 { Slot::FeedbackTagged } else { Slot::FeedbackPlain }
    }
}

/// The one request in flight in a slot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct InFlight {
    expect: Expect,
    sent_ns: u64,
    cycle: u64,
}

/// An axis's `f` reply, attributed to the cycle whose request it answers.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Sample {
    cycle: u64,
    sent_ns: u64,
    pos_turns: f64,
    vel_turns_s: f64,
}

#[derive(Debug, Clone, Default)]
struct AxisState {
    samples: VecDeque<Sample>,
    error: Option<u32>,
    state: Option<u8>,
}

/// The ODrive ASCII platform.
pub struct OdriveSerialPlatform<S: SerialLink> {
    port: S,
    axis_ids: [u8; 2],
    checksum: bool,
    dd: DiffDrive,
    odo: DiffOdometry,
    axes: [AxisState; 2],
    slots: [Option<InFlight>; 4],
    /// The cycle of the last integrated pair.
    last_pair_cycle: Option<u64>,
    /// Outcome of the recent feedback requests (true: answered and attributed).
    outcomes: VecDeque<bool>,
    discarded: u64,
    untrusted: bool,
    value_tag: bool,
    status_reads: u64,
    splitter: LineSplitter,
    down: bool,
    last_reopen_ns: u64,
    last_reply_ns: Option<u64>,
    first_tx_ns: Option<u64>,
    heartbeat_timeout_ns: u64,
    last_attempt_ns: Option<u64>,
    cycle: u64,
    vbus_v: f32,
    counters: LinkCounters,
    dry_run: bool,
    odom_out: Option<OdometrySample>,
    line: LineBuf,
}

impl<S: SerialLink> OdriveSerialPlatform<S> {
    /// The platform for a robot whose driver protocol is `odrive-serial`, on `port`.
    pub fn new(cfg: &RobotConfig, port: S) -> Result<Self, DriverError> {
        let DriverProtocol::OdriveSerial(c) = &cfg.driver.protocol else {
            return Err(DriverError::Config(format!("{}: driver.protocol is not odrive-serial", cfg.source.display())));
        };
        let k = cfg.diff_drive().ok_or_else(|| DriverError::Config("odrive-serial needs [kinematics]".into()))?;
        Ok(Self {
            port,
            axis_ids: [c.left_axis, c.right_axis],
            checksum: c.checksum,
            dd: DiffDrive::new(*k),
            odo: DiffOdometry::new(k.track_width_m),
            axes: [AxisState::default(), AxisState::default()],
            slots: [None; 4],
            last_pair_cycle: None,
            outcomes: VecDeque::with_capacity(FAILURE_WINDOW + 1),
            discarded: 0,
            untrusted: false,
            value_tag: false,
            status_reads: 0,
            splitter: LineSplitter::default(),
            down: false,
            last_reopen_ns: 0,
            last_reply_ns: None,
            first_tx_ns: None,
            heartbeat_timeout_ns: (cfg.safety.heartbeat_timeout_s * 1e9) as u64,
            last_attempt_ns: None,
            cycle: 0,
            vbus_v: f32::NAN,
            counters: LinkCounters::default(),
            dry_run: cfg.driver.dry_run,
            odom_out: None,
            line: LineBuf::default(),
        })
    }

    /// Feedback requests given up or replies discarded since start (neither ever reaches the
    /// odometry).
    pub fn discarded(&self) -> u64 {
        self.discarded
    }

    /// Sends a command that gets no reply (`driver.checksum` decides its checksum).
    fn send(&mut self, cmd: Command, now_ns: u64) {
        let ck = self.checksum;
        self.transmit(cmd, ck, now_ns);
    }

    /// Sends a request into `slot` (which must be free); false when it was not sent.
    fn request(&mut self, cmd: Command, slot: Slot, expect: Expect, now_ns: u64) -> bool {
        if self.slots[slot as usize].is_some() || !self.transmit(cmd, slot.tagged(), now_ns) {
            return false;
        }
        self.slots[slot as usize] = Some(InFlight { expect, sent_ns: now_ns, cycle: self.cycle });
        true
    }

    fn transmit(&mut self, cmd: Command, with_checksum: bool, now_ns: u64) -> bool {
        if self.down {
            return false;
        }
        if encode_command(&cmd, with_checksum, &mut self.line).is_err() {
            self.counters.io_errors += 1;
            return false;
        }
        match self.port.write_all(self.line.as_bytes()) {
            Ok(()) => {
                self.counters.sent += 1;
                self.first_tx_ns.get_or_insert(now_ns);
                return true;
            }
            Err(e) if e.transient => self.counters.io_errors += 1,
            Err(e) => {
                tracing::warn!(error = %e, "odrive serial: write failed, port lost");
                self.lost(now_ns);
            }
        }
        false
    }

    fn lost(&mut self, now_ns: u64) {
        self.counters.io_errors += 1;
        self.down = true;
        self.last_reopen_ns = now_ns;
        self.slots = [None; 4];
        self.axes = [AxisState::default(), AxisState::default()];
        self.last_pair_cycle = None;
        self.outcomes.clear();
        self.untrusted = false;
        self.odo.rereference();
    }

    /// Records a feedback request's outcome and updates the trust in the odometry.
    fn feedback_outcome(&mut self, ok: bool) {
        if !ok {
            self.discarded += 1;
            self.counters.io_errors += 1;
        }
        self.outcomes.push_back(ok);
        while self.outcomes.len() > FAILURE_WINDOW {
            self.outcomes.pop_front();
        }
        let failed = self.outcomes.iter().filter(|o| !**o).count();
        let untrusted = failed as f64 > MAX_FAILED_FRACTION * FAILURE_WINDOW as f64;
        if untrusted != self.untrusted {
            if untrusted {
                tracing::warn!(failed, window = FAILURE_WINDOW, "odrive serial: too many feedback replies lost or unattributable: odometry untrusted");
            } else {
                tracing::info!(failed, window = FAILURE_WINDOW, "odrive serial: feedback replies back to normal");
            }
        }
        self.untrusted = untrusted;
    }

    /// Gives up the requests older than [`REPLY_TIMEOUT_NS`], freeing their slots.
    fn expire(&mut self, now_ns: u64) {
        for k in 0..self.slots.len() {
            let Some(f) = self.slots[k] else { continue };
            if now_ns.saturating_sub(f.sent_ns) > REPLY_TIMEOUT_NS {
                self.slots[k] = None;
                if matches!(f.expect, Expect::Feedback(_)) {
                    self.feedback_outcome(false);
                } else {
                    self.discarded += 1;
                    self.counters.io_errors += 1;
                }
            }
        }
    }

    /// Integrates the newest cycle both axes have a reply for, if it is newer than the last.
    fn integrate_pair(&mut self) {
        let newest = self.axes[0]
            .samples
            .iter()
            .rev()
            .find_map(|l| self.axes[1].samples.iter().find(|r| r.cycle == l.cycle).map(|r| (*l, *r)));
        let Some((l, r)) = newest else { return };
        if self.last_pair_cycle.is_some_and(|c| l.cycle <= c) {
            return;
        }
        self.last_pair_cycle = Some(l.cycle);
        let t_ns = l.sent_ns.max(r.sent_ns);
        self.odo.update(self.dd.left_m_from_motor_turns(l.pos_turns), self.dd.right_m_from_motor_turns(r.pos_turns), t_ns, 0.5);
        let twist =
            self.dd.twist_from_wheels(self.dd.left_m_from_motor_turns(l.vel_turns_s), self.dd.right_m_from_motor_turns(r.vel_turns_s));
        self.odom_out = Some(OdometrySample { t_ns, pose: self.odo.pose, twist, source: OdometrySource::Wheel });
    }

    fn reply_fresh(&self, now_ns: u64) -> bool {
        match self.last_reply_ns {
            Some(t) => now_ns.saturating_sub(t) <= self.heartbeat_timeout_ns,
            None => false,
        }
    }

    fn on_line(&mut self, line: &str, now_ns: u64) {
        if line.trim().is_empty() {
            return;
        }
        let (reply, tagged) = match decode_tagged_reply(line) {
            Ok(r) => r,
            Err(_) => {
                self.counters.io_errors += 1;
                return;
            }
        };
        self.last_reply_ns = Some(now_ns);
        let Some(slot) = Slot::of_reply(&reply, tagged) else { return };
        let Some(req) = self.slots[slot as usize].take() else {
            // No request of this shape and tag in flight: a duplicate, or the answer to a
            // request given up. It cannot be attributed: discard it.
            tracing::debug!(?slot, "odrive serial: reply discarded (no request in flight for it)");
            if matches!(slot, Slot::FeedbackTagged | Slot::FeedbackPlain) {
                self.feedback_outcome(false);
            } else {
                self.discarded += 1;
                self.counters.io_errors += 1;
            }
            return;
        };
        self.counters.received += 1;
        match (req.expect, reply) {
            (Expect::Feedback(i), Reply::Feedback { pos_turns, vel_turns_s }) => {
                self.feedback_outcome(true);
                let a = &mut self.axes[i];
                a.samples.push_back(Sample {
                    cycle: req.cycle,
                    sent_ns: req.sent_ns,
                    pos_turns: f64::from(pos_turns),
                    vel_turns_s: f64::from(vel_turns_s),
                });
                while a.samples.len() > SAMPLES_KEPT {
                    a.samples.pop_front();
                }
            }
            (Expect::Error(i), Reply::Value(v)) => self.axes[i].error = Some(v.max(0.0) as u32),
            (Expect::State(i), Reply::Value(v)) => self.axes[i].state = Some(v.clamp(0.0, 255.0) as u8),
            (Expect::Vbus, Reply::Value(v)) => self.vbus_v = v as f32,
            // A slot only ever holds requests of its own shape.
            _ => self.counters.io_errors += 1,
        }
    }
}

impl<S: SerialLink> Platform for OdriveSerialPlatform<S> {
    fn name(&self) -> &'static str {
        "odrive-serial"
    }

    fn period_ns(&self) -> u64 {
        PERIOD_NS
    }

    fn poll(&mut self, now_ns: u64) {
        if self.down {
            if now_ns.saturating_sub(self.last_reopen_ns) < REOPEN_NS {
                return;
            }
            self.last_reopen_ns = now_ns;
            if self.port.reopen().is_err() {
                return;
            }
            tracing::info!("odrive serial: port back");
            self.down = false;
            self.last_attempt_ns = None;
            self.first_tx_ns = None;
            self.last_reply_ns = None;
        }
        let mut buf = [0u8; 1024];
        let mut lines = Vec::new();
        for _ in 0..16 {
            match self.port.read(&mut buf, Duration::ZERO) {
                Ok(0) => break,
                Ok(n) => self.splitter.feed(&buf[..n], |l| lines.push(l.to_string())),
                Err(e) => {
                    tracing::warn!(error = %e, "odrive serial: read failed, port lost");
                    self.lost(now_ns);
                    return;
                }
            }
        }
        // After a silent spell the cached axis state is unknown: re-read it before moving.
        if self.first_tx_ns.is_some() && !self.reply_fresh(now_ns) {
            for a in &mut self.axes {
                a.error = None;
                a.state = None;
            }
            // The silence is reported as such (serial lost); the failures it caused say
            // nothing about the replies to come.
            self.outcomes.clear();
            self.untrusted = false;
        }
        for l in lines {
            self.on_line(&l, now_ns);
        }
        self.integrate_pair();
    }

    fn actuate(&mut self, now_ns: u64, sp: &Setpoint) {
        if self.down {
            return;
        }
        self.expire(now_ns);
        self.cycle += 1;
        let ready = self.ready();
        if !ready && self.last_attempt_ns.is_none_or(|t| now_ns.saturating_sub(t) >= RETRY_NS) {
            self.last_attempt_ns = Some(now_ns);
            tracing::info!("odrive serial: start-up: clear errors, velocity mode, closed loop");
            self.send(Command::ClearErrors, now_ns);
            for a in self.axis_ids {
                self.send(Command::Write { property: Property::ControlMode(a), value: CONTROL_MODE_VELOCITY }, now_ns);
                self.send(Command::Write { property: Property::RequestedState(a), value: AXIS_STATE_CLOSED_LOOP }, now_ns);
            }
        }
        let w = if ready { self.dd.motors_from_twist(&sp.twist) } else { Default::default() };
        let [l, r] = self.axis_ids;
        self.send(Command::SetVelocity { axis: l, vel_turns_s: w.left_turns_s as f32, torque_ff_nm: None }, now_ns);
        self.send(Command::SetVelocity { axis: r, vel_turns_s: w.right_turns_s as f32, torque_ff_nm: None }, now_ns);
        // One `f` per axis in flight at most: an axis whose last reply is still due skips
        // this cycle (that cycle then has no pair; no distance is lost).
        for (i, axis) in [l, r].into_iter().enumerate() {
            self.request(Command::Feedback { axis }, Slot::feedback_of_axis(i), Expect::Feedback(i), now_ns);
        }
        if self.cycle.is_multiple_of(STATUS_EVERY) {
            let k = (self.status_reads) % 5;
            let (cmd, e) = match k {
                0 => (Command::Read { property: Property::AxisError(l) }, Expect::Error(0)),
                1 => (Command::Read { property: Property::AxisError(r) }, Expect::Error(1)),
                2 => (Command::Read { property: Property::CurrentState(l) }, Expect::State(0)),
                3 => (Command::Read { property: Property::CurrentState(r) }, Expect::State(1)),
                _ => (Command::Read { property: Property::VbusVoltage }, Expect::Vbus),
            };
            // Alternate the value slots; a read whose slot is busy waits for the next turn.
            let slot = if self.value_tag { Slot::ValueTagged } else { Slot::ValuePlain };
            if self.request(cmd, slot, e, now_ns) {
                self.value_tag = !self.value_tag;
                self.status_reads += 1;
            }
        }
    }

    fn ready(&self) -> bool {
        !self.down
            && self.last_reply_ns.is_some()
            && self.axes.iter().all(|a| a.error == Some(0) && a.state == Some(AXIS_STATE_CLOSED_LOOP as u8))
    }

    fn faults(&self, now_ns: u64) -> Faults {
        if self.down {
            return Faults::SERIAL_LOST;
        }
        let waited = self.first_tx_ns.is_some_and(|t| now_ns.saturating_sub(t) > self.heartbeat_timeout_ns);
        if waited && !self.reply_fresh(now_ns) {
            return Faults::SERIAL_LOST;
        }
        if self.axes.iter().any(|a| a.error.is_some_and(|e| e != 0)) {
            return Faults::CONTROLLER_ERROR;
        }
        if self.untrusted {
            return Faults::ODOMETRY_UNTRUSTED;
        }
        Faults::NONE
    }

    fn take_odometry(&mut self) -> Option<OdometrySample> {
        self.odom_out.take()
    }

    fn battery_v(&self) -> f32 {
        self.vbus_v
    }

    fn counters(&self) -> LinkCounters {
        self.counters
    }

    fn dry_run(&self) -> bool {
        self.dry_run
    }

    fn shutdown(&mut self, clock: &dyn Clock) {
        let now = clock.now_ns();
        for _ in 0..3 {
            for a in self.axis_ids {
                self.send(Command::SetVelocity { axis: a, vel_turns_s: 0.0, torque_ff_nm: None }, now);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        for a in self.axis_ids {
            self.send(Command::Write { property: Property::RequestedState(a), value: AXIS_STATE_IDLE }, now);
        }
        tracing::info!("odrive serial: axes idle");
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use std::sync::{Arc, Mutex};

    use super::*;
    use crate::codec::odrive_ascii::encode_reply;
    use crate::drivers::link::LinkError;
    use crate::drivers::motion::Twist;

    /// A port the test writes replies into and reads the driver's requests from.
    #[derive(Clone, Default)]
    struct Script(Arc<Mutex<(Vec<u8>, Vec<u8>)>>);

    impl Script {
        /// The request lines written since the last call, with their checksum flag.
        fn requests(&self) -> Vec<(Command, bool)> {
            let mut g = self.0.lock().unwrap();
            let text = String::from_utf8(std::mem::take(&mut g.1)).unwrap();
            text.lines().map(|l| Command::parse(l).unwrap()).collect()
        }
        fn reply(&self, text: &str, tagged: bool) {
            let mut b = LineBuf::default();
            encode_reply(text, tagged, &mut b).unwrap();
            self.0.lock().unwrap().0.extend_from_slice(b.as_bytes());
        }
    }

    impl SerialLink for Script {
        fn write_all(&mut self, bytes: &[u8]) -> Result<(), LinkError> {
            self.0.lock().unwrap().1.extend_from_slice(bytes);
            Ok(())
        }
        fn read(&mut self, buf: &mut [u8], _timeout: Duration) -> Result<usize, LinkError> {
            let mut g = self.0.lock().unwrap();
            let n = g.0.len().min(buf.len());
            buf[..n].copy_from_slice(&g.0[..n]);
            g.0.drain(..n);
            Ok(n)
        }
    }

    const MS: u64 = 1_000_000;

    fn platform() -> (OdriveSerialPlatform<Script>, Script) {
        let cfg = RobotConfig::from_toml_str(hw_config::profiles::ROBOT_UGV_ODRIVE_SERIAL, "ugv-odrive-serial.toml").unwrap();
        let s = Script::default();
        (OdriveSerialPlatform::new(&cfg, s.clone()).unwrap(), s)
    }

    fn stop() -> Setpoint {
        Setpoint { twist: Twist::ZERO, mode: shared_types::ipc::MotionMode::Stop, stale: false }
    }

    /// The `f` requests of the last actuate: (axis, tagged).
    fn feedback_requests(s: &Script) -> Vec<(u8, bool)> {
        s.requests().into_iter().filter_map(|(c, ck)| if let Command::Feedback { axis } = c { Some((axis, ck)) } else { None }).collect()
    }

    #[test]
    fn the_axes_are_asked_with_different_tags() {
        let (mut p, s) = platform();
        p.actuate(0, &stop());
        assert_eq!(feedback_requests(&s), vec![(0, true), (1, false)]);
    }

    #[test]
    fn a_late_reply_is_never_taken_for_the_other_axis_and_no_distance_is_lost() {
        let (mut p, s) = platform();
        // Left wheel at 10 turns, right at -10 (reversed motor): both 10 turns forward.
        let (mut l, mut r) = (10.0f64, -10.0f64);
        p.actuate(0, &stop());
        s.requests();
        s.reply(&format!("{l:.6} 0.000000"), true);
        s.reply(&format!("{r:.6} 0.000000"), false);
        p.poll(20 * MS);
        assert!(p.take_odometry().is_some(), "first pair sets the reference");
        // Cycle 2: the right axis's reply comes a cycle late, after cycle 3's left reply.
        l += 0.1;
        r -= 0.1;
        p.actuate(20 * MS, &stop());
        assert_eq!(feedback_requests(&s), vec![(0, true), (1, false)]);
        s.reply(&format!("{l:.6} 0.000000"), true);
        p.poll(40 * MS);
        assert!(p.take_odometry().is_none(), "no pair without the right axis");
        p.actuate(40 * MS, &stop());
        // The right axis's request is still in flight: only the left one is asked again.
        assert_eq!(feedback_requests(&s), vec![(0, true)]);
        s.reply(&format!("{r:.6} 0.000000"), false); // cycle 2's, late
        s.reply(&format!("{:.6} 0.000000", l + 0.1), true); // cycle 3's left
        p.poll(60 * MS);
        let o = p.take_odometry().expect("cycle 2's pair");
        let d = 0.1 / (2.0 * std::f64::consts::PI * 0.0825);
        assert!((o.pose.x_m - 0.1 * 2.0 * std::f64::consts::PI * 0.0825).abs() < 1e-5, "x {} (expected {})", o.pose.x_m, d);
        assert!(o.pose.yaw_rad.abs() < 1e-5);
        assert_eq!(o.t_ns, 20 * MS, "stamped with the send time of its cycle");
        assert_eq!(p.discarded(), 0);
        assert_eq!(p.faults(60 * MS), Faults::NONE);
    }

    #[test]
    fn duplicates_and_replies_to_given_up_requests_are_discarded_and_counted() {
        let (mut p, s) = platform();
        p.actuate(0, &stop());
        s.requests();
        s.reply("1.000000 0.000000", true);
        s.reply("1.000000 0.000000", true); // duplicate
        s.reply("-1.000000 0.000000", false);
        p.poll(20 * MS);
        assert_eq!(p.discarded(), 1);
        assert!(p.take_odometry().is_some());
        // Nothing answers for longer than the reply timeout: both requests are given up.
        let mut t = 20 * MS;
        while t <= 20 * MS + REPLY_TIMEOUT_NS + 20 * MS {
            p.actuate(t, &stop());
            t += 20 * MS;
            p.poll(t);
        }
        assert_eq!(p.discarded(), 3);
        s.requests();
        // The answer to a request given up arrives after the new one was sent: the new one
        // takes it (same wheel: an older sample of the right axis, never the other axis's).
        s.reply("1.5 0.0", true);
        s.reply("1.6 0.0", true);
        p.poll(t);
        assert_eq!(p.discarded(), 4);
    }

    #[test]
    fn a_high_rate_of_lost_replies_makes_the_odometry_untrusted() {
        let (mut p, s) = platform();
        let mut t = 0;
        let mut pos = 0.0;
        let mut untrusted_at = None;
        let mut n = 0u64;
        for cycle in 0..200 {
            p.actuate(t, &stop());
            let reqs = feedback_requests(&s);
            t += 20 * MS;
            // Answer one request in three.
            for (axis, ck) in reqs {
                n += 1;
                if n.is_multiple_of(3) {
                    s.reply(&format!("{:.6} 0.000000", if axis == 0 { pos } else { -pos }), ck);
                }
            }
            pos += 0.01;
            p.poll(t);
            if p.faults(t) == Faults::ODOMETRY_UNTRUSTED && untrusted_at.is_none() {
                untrusted_at = Some(cycle);
            }
        }
        assert!(untrusted_at.is_some(), "never reported untrusted; discarded {}", p.discarded());
        // Back to every reply answered: trusted again once the window has passed.
        for _ in 0..60 {
            p.actuate(t, &stop());
            for (axis, ck) in feedback_requests(&s) {
                s.reply(&format!("{:.6} 0.000000", if axis == 0 { pos } else { -pos }), ck);
            }
            t += 20 * MS;
            p.poll(t);
        }
        assert_eq!(p.faults(t), Faults::NONE);
    }
}
