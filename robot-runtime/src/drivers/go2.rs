//! Unitree Go2 sport-mode driver over DDS ([`crate::codec::go2`]; the DDS link is
//! [`super::dds::DdsSportLink`], behind [`SportLink`] so tests drive it in memory).
//!
//! In: the ramped set-point of [`super::platform::run_platform`] every [`PERIOD_NS`]. Out: sport
//! requests on `rt/api/sport/request` (and the motion switcher's), odometry from
//! `rt/sportmodestate`.
//!
//! Start-up, each step with a timeout and an error that says what was expected:
//! 0. discovery: the motion switcher's request reader must be matched (requests are volatile);
//! 1. CheckMode (motion switcher): a motion service must run; if none (or another one) runs and
//!    `driver.motion_service` names one, SelectMode it;
//! 2. the state stream must flow (with no motion service the sport topics are silent);
//! 3. if the robot already stands in balance stand or walks (a restarted driver), it is ready;
//!    else StandUp, wait for mode 6 (joint lock) and the body height, then BalanceStand and wait
//!    for mode 1 — StandUp alone locks the joints and the robot ignores Move.
//!
//! A failed step is a `CONTROLLER_ERROR` fault, and start-up is retried after [`RETRY_NS`].
//!
//! Ready: while the set-point moves (or a fresh velocity command holds zero) one Move per cycle,
//! `noreply`; on the first cycle that must not move — a stale command, a stale state stream, a
//! fault, a stop — one StopMove, whose answer is checked (resent after [`ANSWER_TIMEOUT_NS`],
//! up to [`STOP_TRIES`] times). The robot's own ~1 s Move hold is never relied on. Shut-down
//! sends StopMove and waits for its answer; the robot is left standing (balance stand).
//!
//! Faults: no state for `heartbeat_timeout_s` → `CONTROLLER_HEARTBEAT_LOST`; a non-zero
//! `error_code`, a non-zero answer code, a mode other than balance stand / locomotion after
//! start-up, or a failed start-up → `CONTROLLER_ERROR`.
//!
//! Odometry: the robot's `position` and `imu_state.rpy[2]`, re-expressed in the frame of the
//! first state (the driver's start); `velocity` (odometry frame) rotated into the body frame,
//! `yaw_speed` as the yaw rate. `dry_run`: requests are decoded and logged, never written;
//! start-up is skipped (ready once state arrives).

use hw_config::RobotConfig;
use hw_config::robot::DriverProtocol;
use shared_types::faults::Faults;
use shared_types::geometry::wrap_angle_rad;
use shared_types::ipc::{MotionMode, OdometrySource};

use super::DriverError;
use super::link::LinkError;
use super::motion::{Pose, Setpoint, Twist};
use super::platform::{LinkCounters, OdometrySample, Platform};
use crate::clock::Clock;
use crate::codec::go2::{
    API_BALANCE_STAND, API_CHECK_MODE, API_MOVE, API_SELECT_MODE, API_STAND_UP, API_STOP_MOVE, CODE_OK, MODE_BALANCE_STAND,
    MODE_JOINT_LOCK, MODE_LOCOMOTION, Request, Response, SportModeState, move_parameter,
};

/// Loop period, ns (50 Hz Move stream; Unitree's example sends every 5 ms, ≥ 10 Hz is enough).
pub const PERIOD_NS: u64 = 20_000_000;
/// An answer not received within this is a timeout (the SDK's default, code 3104), ns.
pub const ANSWER_TIMEOUT_NS: u64 = 1_000_000_000;
/// The robot's request readers must be discovered within this, ns.
pub const DISCOVERY_TIMEOUT_NS: u64 = 10_000_000_000;
/// CheckMode / SelectMode tries before start-up fails.
pub const SWITCHER_TRIES: u32 = 3;
/// The state stream must start within this after the motion service runs, ns.
pub const STATE_WAIT_NS: u64 = 3_000_000_000;
/// StandUp must reach joint lock at [`STAND_HEIGHT_M`] within this, ns.
pub const STAND_UP_TIMEOUT_NS: u64 = 5_000_000_000;
/// BalanceStand must reach mode 1 within this, ns.
pub const BALANCE_TIMEOUT_NS: u64 = 3_000_000_000;
/// The body height that counts as standing, m (the Go2 stands at about 0.32 m).
pub const STAND_HEIGHT_M: f32 = 0.25;
/// A failed start-up is retried after this, ns.
pub const RETRY_NS: u64 = 3_000_000_000;
/// StopMove sends before giving up on its answer.
pub const STOP_TRIES: u32 = 3;
/// A non-zero answer code is reported for this long (or until an answer succeeds), ns.
pub const ANSWER_FAULT_HOLD_NS: u64 = 2_000_000_000;

/// Which service a request goes to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Service {
    /// `rt/api/sport/*`.
    Sport,
    /// `rt/api/motion_switcher/*`.
    MotionSwitcher,
}

/// The sport service's DDS topics, as the driver needs them.
pub trait SportLink: Send {
    /// Writes a request.
    fn send(&mut self, service: Service, request: &Request) -> Result<(), LinkError>;
    /// The next answer received on either response topic, without blocking.
    fn recv_response(&mut self) -> Result<Option<(Service, Response)>, LinkError>;
    /// The newest state received since the last call, without blocking.
    fn recv_state(&mut self) -> Result<Option<SportModeState>, LinkError>;
    /// Whether a reader of `service`'s requests has been discovered (a request written before
    /// is lost: the topics are volatile).
    fn request_matched(&mut self, _service: Service) -> bool {
        true
    }
}

impl SportLink for Box<dyn SportLink> {
    fn send(&mut self, service: Service, request: &Request) -> Result<(), LinkError> {
        (**self).send(service, request)
    }
    fn recv_response(&mut self) -> Result<Option<(Service, Response)>, LinkError> {
        (**self).recv_response()
    }
    fn recv_state(&mut self) -> Result<Option<SportModeState>, LinkError> {
        (**self).recv_state()
    }
    fn request_matched(&mut self, service: Service) -> bool {
        (**self).request_matched(service)
    }
}

/// Wraps a link so requests are logged and dropped (`dry_run`); answers and state pass.
pub struct DrySportLink<L: SportLink> {
    inner: L,
    /// Requests that would have been written.
    pub suppressed: u64,
}

impl<L: SportLink> DrySportLink<L> {
    /// Wraps `inner`.
    pub fn new(inner: L) -> Self {
        Self { inner, suppressed: 0 }
    }
}

impl<L: SportLink> SportLink for DrySportLink<L> {
    fn send(&mut self, service: Service, request: &Request) -> Result<(), LinkError> {
        self.suppressed += 1;
        // Log what the robot would get, decoded from the bytes that would be written.
        match Request::decode(&request.encode()) {
            Ok(r) => tracing::debug!(?service, api_id = r.header.api_id, parameter = %r.parameter, "go2 dry run: not sent"),
            Err(e) => tracing::warn!(error = %e, "go2 dry run: request does not round-trip"),
        }
        Ok(())
    }
    fn recv_response(&mut self) -> Result<Option<(Service, Response)>, LinkError> {
        self.inner.recv_response()
    }
    fn recv_state(&mut self) -> Result<Option<SportModeState>, LinkError> {
        self.inner.recv_state()
    }
    fn request_matched(&mut self, service: Service) -> bool {
        self.inner.request_matched(service)
    }
}

/// Where start-up is.
#[derive(Debug, Clone, PartialEq)]
enum Phase {
    Discover { since_ns: u64 },
    CheckMode { tries: u32 },
    SelectMode { tries: u32 },
    WaitState { since_ns: u64 },
    StandUp { since_ns: u64 },
    BalanceStand { since_ns: u64 },
    Ready,
    Failed { at_ns: u64 },
}

/// A request waiting for its answer.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Pending {
    service: Service,
    id: i64,
    api_id: i64,
    sent_ns: u64,
}

/// The Go2 platform.
pub struct Go2Platform<L: SportLink> {
    link: L,
    motion_service: Option<String>,
    heartbeat_timeout_ns: u64,
    dry_run: bool,
    phase: Phase,
    next_id: i64,
    pending: Option<Pending>,
    /// The answer to `pending`, once received: (api_id, code, data).
    answer: Option<(i64, i32, String)>,
    state: Option<SportModeState>,
    last_state_ns: Option<u64>,
    origin: Option<(f64, f64, f64)>,
    odom_out: Option<OdometrySample>,
    counters: LinkCounters,
    /// True once StopMove was sent since the robot last moved.
    stopped: bool,
    stop_tries: u32,
    answer_fault_until_ns: Option<u64>,
    send_failing: bool,
    /// StopMoves sent.
    pub stop_moves_sent: u64,
    /// StopMoves answered with code 0.
    pub stop_moves_acknowledged: u64,
    /// Moves sent.
    pub moves_sent: u64,
    /// State samples that did not decode.
    pub state_decode_errors: u64,
}

impl<L: SportLink> Go2Platform<L> {
    /// The platform for a robot whose driver protocol is `unitree-go2-dds`, on `link`.
    pub fn new(cfg: &RobotConfig, link: L) -> Result<Self, DriverError> {
        let DriverProtocol::UnitreeGo2Dds(c) = &cfg.driver.protocol else {
            return Err(DriverError::Config(format!("{}: driver.protocol is not unitree-go2-dds", cfg.source.display())));
        };
        // Every client sees every answer: start request ids at this process's wall-clock
        // microseconds so two drivers (or a driver and an app) do not pick the same ids.
        let seed = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(1, |d| d.as_micros() as i64);
        Ok(Self {
            link,
            motion_service: c.motion_service.clone(),
            heartbeat_timeout_ns: (cfg.safety.heartbeat_timeout_s * 1e9) as u64,
            dry_run: cfg.driver.dry_run,
            phase: Phase::Discover { since_ns: 0 },
            next_id: seed,
            pending: None,
            answer: None,
            state: None,
            last_state_ns: None,
            origin: None,
            odom_out: None,
            counters: LinkCounters::default(),
            stopped: true,
            stop_tries: 0,
            answer_fault_until_ns: None,
            send_failing: false,
            stop_moves_sent: 0,
            stop_moves_acknowledged: 0,
            moves_sent: 0,
            state_decode_errors: 0,
        })
    }

    /// The link (tests inspect their in-memory one).
    pub fn link(&self) -> &L {
        &self.link
    }

    fn send(&mut self, service: Service, req: &Request) {
        match self.link.send(service, req) {
            Ok(()) => {
                self.counters.sent += 1;
                self.send_failing = false;
            }
            Err(e) => {
                self.counters.io_errors += 1;
                if !self.send_failing {
                    tracing::warn!(error = %e, "go2: request not written");
                }
                self.send_failing = true;
            }
        }
    }

    /// Sends a request that expects an answer; the answer lands in `self.answer`.
    fn call(&mut self, service: Service, api_id: i64, parameter: String, now_ns: u64) {
        self.next_id = self.next_id.wrapping_add(1);
        let req = Request::new(self.next_id, api_id, parameter, false);
        self.pending = Some(Pending { service, id: self.next_id, api_id, sent_ns: now_ns });
        self.answer = None;
        self.send(service, &req);
    }

    fn send_move(&mut self, t: &Twist) {
        self.next_id = self.next_id.wrapping_add(1);
        let p = move_parameter(t.vx_m_s as f32, t.vy_m_s as f32, t.yaw_rate_rad_s as f32);
        self.send(Service::Sport, &Request::new(self.next_id, API_MOVE, p, true));
        self.moves_sent += 1;
    }

    fn send_stop(&mut self, now_ns: u64) {
        self.call(Service::Sport, API_STOP_MOVE, "{}".into(), now_ns);
        self.stop_moves_sent += 1;
        self.stop_tries += 1;
    }

    fn fresh(&self, now_ns: u64) -> bool {
        self.last_state_ns.is_some_and(|t| now_ns.saturating_sub(t) <= self.heartbeat_timeout_ns)
    }

    fn answer_timed_out(&self, now_ns: u64) -> bool {
        self.pending.is_some_and(|p| now_ns.saturating_sub(p.sent_ns) > ANSWER_TIMEOUT_NS)
    }

    fn fail(&mut self, now_ns: u64, why: String) {
        tracing::error!("go2: start-up failed: {why}; retrying in {} s", RETRY_NS / 1_000_000_000);
        self.pending = None;
        self.answer = None;
        self.phase = Phase::Failed { at_ns: now_ns };
    }

    fn on_state(&mut self, s: SportModeState, now_ns: u64) {
        self.last_state_ns = Some(now_ns);
        let (x, y, yaw) = (f64::from(s.position[0]), f64::from(s.position[1]), f64::from(s.yaw_rad()));
        let (x0, y0, yaw0) = *self.origin.get_or_insert((x, y, yaw));
        let (dx, dy) = (x - x0, y - y0);
        let (c0, s0) = (yaw0.cos(), yaw0.sin());
        let pose = Pose { x_m: c0 * dx + s0 * dy, y_m: -s0 * dx + c0 * dy, yaw_rad: wrap_angle_rad(yaw - yaw0) };
        // `velocity` is in the odometry frame: rotate it into the body frame.
        let (vx, vy) = (f64::from(s.velocity[0]), f64::from(s.velocity[1]));
        let (c, sn) = (yaw.cos(), yaw.sin());
        let twist = Twist { vx_m_s: c * vx + sn * vy, vy_m_s: -sn * vx + c * vy, yaw_rate_rad_s: f64::from(s.yaw_speed) };
        self.odom_out = Some(OdometrySample { t_ns: now_ns, pose, twist, source: OdometrySource::Platform });
        self.state = Some(s);
    }

    fn on_response(&mut self, service: Service, r: Response, now_ns: u64) {
        let Some(p) = self.pending else { return };
        // Every client sees every answer: ours match the id, then the api id.
        if p.service != service || p.id != r.id || p.api_id != r.api_id {
            return;
        }
        self.pending = None;
        if r.code == CODE_OK {
            self.answer_fault_until_ns = None;
            if r.api_id == API_STOP_MOVE && service == Service::Sport {
                self.stop_moves_acknowledged += 1;
            }
        } else {
            tracing::warn!(?service, api_id = r.api_id, code = r.code, "go2: request refused ({})", code_meaning(r.code));
            self.answer_fault_until_ns = Some(now_ns + ANSWER_FAULT_HOLD_NS);
        }
        self.answer = Some((r.api_id, r.code, r.data));
    }

    fn mode(&self) -> Option<u8> {
        self.state.map(|s| s.mode)
    }

    /// One step of start-up.
    fn start_up(&mut self, now_ns: u64) {
        let answer = self.answer.take();
        match self.phase.clone() {
            Phase::Discover { since_ns } => {
                let since_ns = if since_ns == 0 { now_ns.max(1) } else { since_ns };
                if self.link.request_matched(Service::MotionSwitcher) {
                    self.phase = Phase::CheckMode { tries: 0 };
                    self.start_up(now_ns);
                } else if now_ns.saturating_sub(since_ns) > DISCOVERY_TIMEOUT_NS {
                    self.fail(
                        now_ns,
                        format!(
                            "no reader of rt/api/motion_switcher/request discovered within {} s (is the robot on driver.interface, in driver.domain_id?)",
                            DISCOVERY_TIMEOUT_NS / 1_000_000_000
                        ),
                    );
                } else {
                    self.phase = Phase::Discover { since_ns };
                }
            }
            Phase::CheckMode { tries } | Phase::SelectMode { tries } => {
                let select = matches!(self.phase, Phase::SelectMode { .. });
                let (api, what) = if select { (API_SELECT_MODE, "SelectMode") } else { (API_CHECK_MODE, "CheckMode") };
                if let Some((_, code, data)) = answer {
                    if code != CODE_OK {
                        return self.fail(now_ns, format!("motion switcher {what} answered code {code} ({})", code_meaning(code)));
                    }
                    if select {
                        self.phase = Phase::CheckMode { tries: 0 };
                        return;
                    }
                    let name = service_name(&data);
                    match (&self.motion_service, name.as_deref()) {
                        (Some(want), Some(run)) if want == run => self.phase = Phase::WaitState { since_ns: now_ns },
                        (None, Some(run)) if !run.is_empty() => self.phase = Phase::WaitState { since_ns: now_ns },
                        (Some(want), run) => {
                            tracing::info!(running = ?run, select = %want, "go2: selecting the motion service");
                            if tries >= SWITCHER_TRIES {
                                return self.fail(now_ns, format!("motion service {want:?} does not run after SelectMode (CheckMode: {data:?})"));
                            }
                            self.phase = Phase::SelectMode { tries: tries + 1 };
                            let want = want.clone();
                            self.call(Service::MotionSwitcher, API_SELECT_MODE, serde_json::json!({ "name": want }).to_string(), now_ns);
                        }
                        (None, _) => {
                            return self.fail(
                                now_ns,
                                format!("no motion service runs (CheckMode answered {data:?}); set driver.motion_service (e.g. \"mcf\") to select one"),
                            );
                        }
                    }
                    return;
                }
                if self.pending.is_none() || self.answer_timed_out(now_ns) {
                    if self.pending.is_some() && tries >= SWITCHER_TRIES {
                        return self.fail(
                            now_ns,
                            format!("no answer to {what} on rt/api/motion_switcher/response after {tries} tries of {} s (is the robot on driver.interface, in driver.domain_id?)", ANSWER_TIMEOUT_NS / 1_000_000_000),
                        );
                    }
                    let param = if select { serde_json::json!({ "name": self.motion_service.clone().unwrap_or_default() }).to_string() } else { "{}".into() };
                    self.phase = if select { Phase::SelectMode { tries: tries + 1 } } else { Phase::CheckMode { tries: tries + 1 } };
                    self.call(Service::MotionSwitcher, api, param, now_ns);
                }
            }
            Phase::WaitState { since_ns } => {
                if self.fresh(now_ns) {
                    match self.mode() {
                        Some(MODE_BALANCE_STAND | MODE_LOCOMOTION) => {
                            tracing::info!(mode = ?self.mode(), "go2: already standing; ready");
                            self.phase = Phase::Ready;
                        }
                        _ => {
                            tracing::info!(mode = ?self.mode(), "go2: StandUp");
                            self.phase = Phase::StandUp { since_ns: now_ns };
                            self.call(Service::Sport, API_STAND_UP, "{}".into(), now_ns);
                        }
                    }
                } else if now_ns.saturating_sub(since_ns) > STATE_WAIT_NS {
                    let why = if self.state_decode_errors > 0 {
                        format!(
                            "; {} samples on it did not decode as the SDK's layout (a writer with the ROS 2 .msg layout, without path_point?)",
                            self.state_decode_errors
                        )
                    } else {
                        String::new()
                    };
                    self.fail(now_ns, format!("no SportModeState on rt/sportmodestate within {} s{why}", STATE_WAIT_NS / 1_000_000_000));
                }
            }
            Phase::StandUp { since_ns } => {
                if let Some((_, code, _)) = answer
                    && code != CODE_OK
                {
                    return self.fail(now_ns, format!("StandUp answered code {code} ({})", code_meaning(code)));
                }
                let s = self.state.unwrap_or_default();
                if self.fresh(now_ns) && s.mode == MODE_JOINT_LOCK && s.body_height >= STAND_HEIGHT_M {
                    tracing::info!(body_height_m = s.body_height, "go2: stood up (joints locked); BalanceStand");
                    self.phase = Phase::BalanceStand { since_ns: now_ns };
                    self.call(Service::Sport, API_BALANCE_STAND, "{}".into(), now_ns);
                } else if self.answer_timed_out(now_ns) {
                    self.fail(now_ns, format!("no answer to StandUp within {} s", ANSWER_TIMEOUT_NS / 1_000_000_000));
                } else if now_ns.saturating_sub(since_ns) > STAND_UP_TIMEOUT_NS {
                    self.fail(
                        now_ns,
                        format!(
                            "StandUp: mode {} and body_height {:.3} m after {} s, expected mode {MODE_JOINT_LOCK} and >= {STAND_HEIGHT_M} m",
                            s.mode,
                            s.body_height,
                            STAND_UP_TIMEOUT_NS / 1_000_000_000
                        ),
                    );
                }
            }
            Phase::BalanceStand { since_ns } => {
                if let Some((_, code, _)) = answer
                    && code != CODE_OK
                {
                    return self.fail(now_ns, format!("BalanceStand answered code {code} ({})", code_meaning(code)));
                }
                let mode = self.mode().unwrap_or_default();
                if self.fresh(now_ns) && mode == MODE_BALANCE_STAND && self.pending.is_none() {
                    tracing::info!("go2: balance stand; ready");
                    self.phase = Phase::Ready;
                } else if self.answer_timed_out(now_ns) {
                    self.fail(now_ns, format!("no answer to BalanceStand within {} s", ANSWER_TIMEOUT_NS / 1_000_000_000));
                } else if now_ns.saturating_sub(since_ns) > BALANCE_TIMEOUT_NS {
                    self.fail(now_ns, format!("BalanceStand: mode {mode} after {} s, expected {MODE_BALANCE_STAND}", BALANCE_TIMEOUT_NS / 1_000_000_000));
                }
            }
            Phase::Failed { at_ns } => {
                if now_ns.saturating_sub(at_ns) >= RETRY_NS {
                    self.phase = Phase::Discover { since_ns: 0 };
                }
            }
            Phase::Ready => {}
        }
    }
}

/// The motion service's name in a CheckMode answer (`{"form":"0","name":"mcf"}`).
fn service_name(data: &str) -> Option<String> {
    let v: serde_json::Value = serde_json::from_str(data).ok()?;
    v.get("name")?.as_str().map(String::from)
}

/// What an answer code means (the SDK's internal_error.hpp).
pub fn code_meaning(code: i32) -> &'static str {
    match code {
        0 => "ok",
        3104 => "client timeout",
        3203 => "API not available in this mode",
        3204 => "bad parameter",
        3205 => "lease denied",
        _ => "unknown code",
    }
}

impl<L: SportLink> Platform for Go2Platform<L> {
    fn name(&self) -> &'static str {
        "unitree-go2-dds"
    }

    fn period_ns(&self) -> u64 {
        PERIOD_NS
    }

    fn poll(&mut self, now_ns: u64) {
        // The link hands over the newest state; a few calls at most per cycle.
        for _ in 0..4 {
            match self.link.recv_state() {
                Ok(Some(s)) => {
                    self.counters.received += 1;
                    self.on_state(s, now_ns);
                }
                Ok(None) => break,
                Err(e) => {
                    self.counters.io_errors += 1;
                    self.state_decode_errors += 1;
                    if self.state_decode_errors == 1 {
                        tracing::warn!(error = %e, "go2: SportModeState not decoded (check the type layout)");
                    }
                    break;
                }
            }
        }
        for _ in 0..64 {
            match self.link.recv_response() {
                Ok(Some((service, r))) => {
                    self.counters.received += 1;
                    self.on_response(service, r, now_ns);
                }
                Ok(None) => break,
                Err(e) => {
                    self.counters.io_errors += 1;
                    tracing::debug!(error = %e, "go2: answer not decoded");
                    break;
                }
            }
        }
    }

    fn actuate(&mut self, now_ns: u64, sp: &Setpoint) {
        if self.dry_run {
            if self.last_state_ns.is_some() {
                self.phase = Phase::Ready;
            }
        } else if self.phase != Phase::Ready {
            self.start_up(now_ns);
            return;
        }
        let moving = !sp.stale && (!sp.twist.is_zero() || sp.mode == MotionMode::Velocity);
        if moving {
            self.send_move(&sp.twist);
            self.stopped = false;
            self.stop_tries = 0;
            if self.pending.is_some_and(|p| p.api_id == API_STOP_MOVE) {
                self.pending = None;
            }
            return;
        }
        if !self.stopped {
            tracing::info!(stale = sp.stale, mode = ?sp.mode, "go2: StopMove");
            self.stopped = true;
            self.stop_tries = 0;
            self.send_stop(now_ns);
        } else if self.answer_timed_out(now_ns) {
            if self.stop_tries < STOP_TRIES {
                tracing::warn!(tries = self.stop_tries, "go2: no answer to StopMove; sending it again");
                self.send_stop(now_ns);
            } else {
                tracing::error!(tries = self.stop_tries, "go2: StopMove never answered");
                self.pending = None;
                self.answer_fault_until_ns = Some(now_ns + ANSWER_FAULT_HOLD_NS);
            }
        }
        self.answer = None;
    }

    fn ready(&self) -> bool {
        self.phase == Phase::Ready
    }

    fn faults(&self, now_ns: u64) -> Faults {
        let mut f = Faults::NONE;
        if matches!(self.phase, Phase::Failed { .. }) {
            f = f.with(Faults::CONTROLLER_ERROR);
        }
        if self.answer_fault_until_ns.is_some_and(|t| now_ns < t) {
            f = f.with(Faults::CONTROLLER_ERROR);
        }
        if self.phase == Phase::Ready || self.dry_run {
            if !self.fresh(now_ns) {
                f = f.with(Faults::CONTROLLER_HEARTBEAT_LOST);
            }
            if let Some(s) = self.state {
                if s.error_code != 0 {
                    f = f.with(Faults::CONTROLLER_ERROR);
                }
                if !self.dry_run && !matches!(s.mode, MODE_BALANCE_STAND | MODE_LOCOMOTION) {
                    f = f.with(Faults::CONTROLLER_ERROR);
                }
            }
        }
        f
    }

    fn take_odometry(&mut self) -> Option<OdometrySample> {
        self.odom_out.take()
    }

    fn counters(&self) -> LinkCounters {
        self.counters
    }

    fn dry_run(&self) -> bool {
        self.dry_run
    }

    fn shutdown(&mut self, clock: &dyn Clock) {
        if self.phase != Phase::Ready {
            tracing::info!("go2: shut down before start-up finished; nothing to stop");
            return;
        }
        for attempt in 1..=2 {
            let t0 = clock.now_ns();
            self.send_stop(t0);
            loop {
                std::thread::sleep(std::time::Duration::from_millis(5));
                let now = clock.now_ns();
                self.poll(now);
                if let Some((API_STOP_MOVE, code, _)) = self.answer.take() {
                    if code == CODE_OK {
                        tracing::info!(attempt, "go2: StopMove acknowledged; left in balance stand");
                    } else {
                        tracing::error!(code, "go2: StopMove refused at shut-down ({})", code_meaning(code));
                    }
                    return;
                }
                if now.saturating_sub(t0) > ANSWER_TIMEOUT_NS || self.dry_run {
                    break;
                }
            }
            if self.dry_run {
                return;
            }
        }
        tracing::error!("go2: StopMove not answered at shut-down");
    }
}
