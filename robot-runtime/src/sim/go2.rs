//! The Unitree Go2 robot side of the sport service, over DDS (feature `go2` for [`run`]; the
//! robot model [`Go2Robot`] is plain code).
//!
//! Written from the protocol's documented behaviour, not from the driver:
//! * motion switcher (`rt/api/motion_switcher/*`): CheckMode answers `{"form":"0","name":N}`
//!   (N empty when none runs), SelectMode `{"name":N}` starts N, ReleaseMode stops it. With no
//!   motion service the sport topics are silent: no state, no answers;
//! * sport service (`rt/api/sport/*`): StandUp raises the body over [`STAND_UP_S`] into mode 6,
//!   **joint lock**, where Move is silently ignored; BalanceStand (from standing) is mode 1;
//!   Move `{"x","y","z"}` (mode 1 or 3) walks in mode 3 and is **held for [`MOVE_HOLD_S`]**,
//!   then the robot stops by itself; StopMove stops (mode 1); StandDown lies down (mode 5),
//!   Damp is mode 7, RecoveryStand stands (mode 1). Answers echo the request's identity with
//!   code 0, or 3203 (not available in this mode) / 3204 (bad parameter); `noreply` requests
//!   get none;
//! * state on `rt/sportmodestate` at `state_rate_hz` (default 500) and `rt/lf/sportmodestate` at
//!   20 Hz: the robot's own drifting odometry (`position`, `imu_state.rpy[2]`, `velocity` in the
//!   odometry frame), mode, body height, `error_code`;
//! * the plant is [`QuadrupedPlant`] (velocity-tracking lag, acceleration limit, drift), the
//!   true pose goes to the truth CSV; `SimControl::paused` silences everything,
//!   `inject_fault` raises `error_code` and stops the robot.

use super::plant::QuadrupedPlant;
#[cfg(feature = "go2")]
use super::plant::{SimControl, TruthLog};
use crate::codec::go2::{
    API_BALANCE_STAND, API_CHECK_MODE, API_DAMP, API_MOVE, API_RECOVERY_STAND, API_RELEASE_MODE, API_SELECT_MODE, API_STAND_DOWN, API_STAND_UP,
    API_STOP_MOVE, CODE_BAD_PARAMETER, CODE_NOT_AVAILABLE, CODE_OK, ImuState, MODE_BALANCE_STAND, MODE_DAMPING, MODE_IDLE, MODE_JOINT_LOCK,
    MODE_LIE_DOWN, MODE_LOCOMOTION, Request, Response, SportModeState,
};

/// StandUp takes this long, s.
pub const STAND_UP_S: f64 = 1.0;
/// The firmware keeps walking this long after the last Move, s.
pub const MOVE_HOLD_S: f64 = 1.0;
/// Standing body height, m.
pub const STAND_HEIGHT_M: f64 = 0.32;
/// Lying body height, m.
pub const LIE_HEIGHT_M: f64 = 0.08;
/// The `error_code` an injected fault raises.
pub const FAULT_ERROR_CODE: u32 = 0x0000_0100;
/// Loop step, s.
pub const STEP_S: f64 = 0.002;
/// Move ranges (documented): vx −2.5..3.8 m/s, vy ±1 m/s, vyaw ±4 rad/s.
pub const MOVE_RANGE: [(f64, f64); 3] = [(-2.5, 3.8), (-1.0, 1.0), (-4.0, 4.0)];

/// The robot: motion switcher, sport service and plant.
pub struct Go2Robot {
    /// The plant.
    pub plant: QuadrupedPlant,
    /// The running motion service ("" = none).
    pub service: String,
    /// Mode.
    pub mode: u8,
    /// Body height, m.
    pub body_height_m: f64,
    height_from_m: f64,
    height_to_m: f64,
    height_t0_s: f64,
    height_dur_s: f64,
    /// The last Move (vx, vy, vyaw) and when it came, s.
    pub last_move: Option<((f64, f64, f64), f64)>,
    /// Controller fault raised.
    pub fault: bool,
    /// Moves obeyed, Moves ignored (joint lock or another mode), StopMoves.
    pub moves: u64,
    /// See `moves`.
    pub moves_ignored: u64,
    /// See `moves`.
    pub stop_moves: u64,
}

impl Go2Robot {
    /// A robot lying down, its motion service `service` running ("" for none).
    pub fn new(max_accel_m_s2: f64, seed: u64, service: &str) -> Self {
        Self {
            plant: QuadrupedPlant::new(max_accel_m_s2, seed),
            service: service.into(),
            mode: MODE_IDLE,
            body_height_m: LIE_HEIGHT_M,
            height_from_m: LIE_HEIGHT_M,
            height_to_m: LIE_HEIGHT_M,
            height_t0_s: 0.0,
            height_dur_s: 0.0,
            last_move: None,
            fault: false,
            moves: 0,
            moves_ignored: 0,
            stop_moves: 0,
        }
    }

    /// Whether the sport topics are live.
    pub fn sport_running(&self) -> bool {
        !self.service.is_empty()
    }

    fn answer(req: &Request, code: i32, data: String) -> Option<Response> {
        (!req.header.noreply).then(|| Response { id: req.header.id, api_id: req.header.api_id, code, data, binary: Vec::new() })
    }

    /// Handles a motion-switcher request at `t_s`.
    pub fn motion_switcher(&mut self, req: &Request, _t_s: f64) -> Option<Response> {
        match req.header.api_id {
            API_CHECK_MODE => Self::answer(req, CODE_OK, serde_json::json!({ "form": "0", "name": self.service }).to_string()),
            API_SELECT_MODE => {
                let v: Option<String> = serde_json::from_str::<serde_json::Value>(&req.parameter)
                    .ok()
                    .and_then(|v| v.get("name").and_then(|n| n.as_str()).map(String::from));
                match v {
                    Some(n) if !n.is_empty() => {
                        self.service = n;
                        Self::answer(req, CODE_OK, String::new())
                    }
                    _ => Self::answer(req, CODE_BAD_PARAMETER, String::new()),
                }
            }
            API_RELEASE_MODE => {
                self.service.clear();
                Self::answer(req, CODE_OK, String::new())
            }
            _ => Self::answer(req, CODE_NOT_AVAILABLE, String::new()),
        }
    }

    fn height_to(&mut self, to_m: f64, dur_s: f64, t_s: f64) {
        self.height_from_m = self.body_height_m;
        self.height_to_m = to_m;
        self.height_t0_s = t_s;
        self.height_dur_s = dur_s;
    }

    fn standing(&self) -> bool {
        self.body_height_m >= 0.75 * STAND_HEIGHT_M
    }

    /// Handles a sport request at `t_s` (the caller drops it when no service runs).
    pub fn sport(&mut self, req: &Request, t_s: f64) -> Option<Response> {
        let code = match req.header.api_id {
            API_STAND_UP => {
                self.mode = MODE_JOINT_LOCK;
                self.last_move = None;
                self.height_to(STAND_HEIGHT_M, STAND_UP_S, t_s);
                CODE_OK
            }
            API_BALANCE_STAND if self.standing() => {
                self.mode = MODE_BALANCE_STAND;
                CODE_OK
            }
            API_BALANCE_STAND => CODE_NOT_AVAILABLE,
            API_STOP_MOVE => {
                self.stop_moves += 1;
                self.last_move = None;
                if self.mode == MODE_LOCOMOTION {
                    self.mode = MODE_BALANCE_STAND;
                }
                CODE_OK
            }
            API_MOVE => match parse_move(&req.parameter) {
                Some(v) if matches!(self.mode, MODE_BALANCE_STAND | MODE_LOCOMOTION) => {
                    self.moves += 1;
                    self.last_move = Some((v, t_s));
                    self.mode = MODE_LOCOMOTION;
                    CODE_OK
                }
                Some(_) => {
                    // Joint lock (after StandUp) and the other modes ignore Move silently.
                    self.moves_ignored += 1;
                    CODE_OK
                }
                None => CODE_BAD_PARAMETER,
            },
            API_STAND_DOWN => {
                self.mode = MODE_LIE_DOWN;
                self.last_move = None;
                self.height_to(LIE_HEIGHT_M, STAND_UP_S, t_s);
                CODE_OK
            }
            API_DAMP => {
                self.mode = MODE_DAMPING;
                self.last_move = None;
                CODE_OK
            }
            API_RECOVERY_STAND => {
                self.mode = MODE_BALANCE_STAND;
                self.last_move = None;
                self.height_to(STAND_HEIGHT_M, STAND_UP_S, t_s);
                CODE_OK
            }
            _ => CODE_NOT_AVAILABLE,
        };
        Self::answer(req, code, String::new())
    }

    /// Advances to `t_s` by `dt_s`.
    pub fn step(&mut self, t_s: f64, dt_s: f64) {
        if self.height_dur_s > 0.0 {
            let a = ((t_s - self.height_t0_s) / self.height_dur_s).clamp(0.0, 1.0);
            self.body_height_m = self.height_from_m + (self.height_to_m - self.height_from_m) * a;
        } else {
            self.body_height_m = self.height_to_m;
        }
        let held = self.last_move.filter(|(_, at)| t_s - at <= MOVE_HOLD_S).map(|(v, _)| v);
        if held.is_none() && self.last_move.is_some() {
            self.last_move = None; // the hold expired: the robot stops by itself
        }
        let walking = !self.fault && self.mode == MODE_LOCOMOTION && held.is_some();
        self.plant.step(held.unwrap_or((0.0, 0.0, 0.0)), walking, dt_s);
        let (vx, vy, wz) = self.plant.reported_velocity();
        if self.mode == MODE_LOCOMOTION && held.is_none() && vx.abs() + vy.abs() + wz.abs() < 0.01 {
            self.mode = MODE_BALANCE_STAND;
        }
    }

    /// The state the robot publishes.
    pub fn state(&self, t_s: f64) -> SportModeState {
        let (ex, ey, eyaw) = self.plant.estimate;
        let (vx, vy, wz) = self.plant.reported_velocity();
        // `velocity` in the odometry frame.
        let (s, c) = eyaw.sin_cos();
        let half = 0.5 * eyaw;
        SportModeState {
            stamp_sec: t_s.floor() as i32,
            stamp_nanosec: ((t_s.fract()) * 1e9) as u32,
            error_code: if self.fault { FAULT_ERROR_CODE } else { 0 },
            imu_state: ImuState {
                quaternion: [half.cos() as f32, 0.0, 0.0, half.sin() as f32],
                accelerometer: [0.0, 0.0, 9.81],
                rpy: [0.0, 0.0, eyaw as f32],
                gyroscope: [0.0, 0.0, wz as f32],
                temperature: 35,
            },
            mode: self.mode,
            progress: 0.0,
            gait_type: u8::from(self.mode == MODE_LOCOMOTION),
            foot_raise_height: 0.08,
            position: [ex as f32, ey as f32, self.body_height_m as f32],
            body_height: self.body_height_m as f32,
            velocity: [(c * vx - s * vy) as f32, (s * vx + c * vy) as f32, 0.0],
            yaw_speed: wz as f32,
            range_obstacle: [5.0; 4],
            foot_force: [150; 4],
            ..SportModeState::default()
        }
    }
}

/// Parses a Move parameter `{"x":..,"y":..,"z":..}`, clamped to the documented ranges.
pub fn parse_move(parameter: &str) -> Option<(f64, f64, f64)> {
    let v: serde_json::Value = serde_json::from_str(parameter).ok()?;
    let get = |k: &str, (lo, hi): (f64, f64)| v.get(k)?.as_f64().filter(|x| x.is_finite()).map(|x| x.clamp(lo, hi));
    Some((get("x", MOVE_RANGE[0])?, get("y", MOVE_RANGE[1])?, get("z", MOVE_RANGE[2])?))
}

/// Options of `dtn-robot sim go2`.
#[derive(Debug, Clone)]
pub struct Go2SimOptions {
    /// DDS domain.
    pub domain_id: u16,
    /// Network interface.
    pub interface: String,
    /// The motion service running at start ("" for none: sport topics silent until SelectMode).
    pub service: String,
    /// `rt/sportmodestate` rate, Hz.
    pub state_rate_hz: f64,
    /// Every request received as CSV (`unix_s,api_id,noreply,code`), for rate and stop figures.
    pub requests_csv: Option<std::path::PathBuf>,
}

/// Runs the simulator until `ctl.stop`.
#[cfg(feature = "go2")]
pub fn run(
    robot: &mut Go2Robot,
    opts: &Go2SimOptions,
    clock: &dyn crate::clock::Clock,
    ctl: &SimControl,
    log: &mut TruthLog,
) -> Result<(), crate::drivers::link::LinkError> {
    use std::io::Write as _;

    use crate::codec::go2::{
        REQUEST_TYPE, RESPONSE_TYPE, SPORT_MODE_STATE_TYPE, TOPIC_LF_SPORT_MODE_STATE, TOPIC_MOTION_SWITCHER_REQUEST, TOPIC_MOTION_SWITCHER_RESPONSE,
        TOPIC_SPORT_MODE_STATE, TOPIC_SPORT_REQUEST, TOPIC_SPORT_RESPONSE,
    };
    use crate::drivers::dds;
    use crate::drivers::link::LinkError;

    let dp = dds::participant(opts.domain_id, &opts.interface)?;
    let mut sport_req = dds::reader::<Request>(&dp, TOPIC_SPORT_REQUEST, REQUEST_TYPE, 64)?;
    let mut switcher_req = dds::reader::<Request>(&dp, TOPIC_MOTION_SWITCHER_REQUEST, REQUEST_TYPE, 16)?;
    let sport_resp = dds::writer::<Response>(&dp, TOPIC_SPORT_RESPONSE, RESPONSE_TYPE, 32)?;
    let switcher_resp = dds::writer::<Response>(&dp, TOPIC_MOTION_SWITCHER_RESPONSE, RESPONSE_TYPE, 16)?;
    let state_w = dds::writer::<SportModeState>(&dp, TOPIC_SPORT_MODE_STATE, SPORT_MODE_STATE_TYPE, 1)?;
    let lf_state_w = dds::writer::<SportModeState>(&dp, TOPIC_LF_SPORT_MODE_STATE, SPORT_MODE_STATE_TYPE, 1)?;
    let mut csv = match &opts.requests_csv {
        Some(p) => {
            let mut w = std::io::BufWriter::new(std::fs::File::create(p).map_err(|e| LinkError::new(p.display().to_string(), e))?);
            let _ = writeln!(w, "unix_s,api_id,noreply,code");
            Some(w)
        }
        None => None,
    };
    let state_every_s = 1.0 / opts.state_rate_hz.clamp(1.0, 1000.0);
    let (mut next_state_s, mut next_lf_s, mut next_flush_s) = (0.0, 0.0, 1.0);
    let t0 = clock.now_ns();
    let mut last_s = 0.0;
    tracing::info!(domain = opts.domain_id, interface = %opts.interface, service = %robot.service, "sim go2: running");
    while !ctl.stopping() {
        std::thread::sleep(std::time::Duration::from_secs_f64(STEP_S));
        let t_s = clock.now_ns().saturating_sub(t0) as f64 * 1e-9;
        let paused = ctl.is_paused();
        robot.fault = ctl.fault_injected();
        let unix_s = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64());
        let record = |csv: &mut Option<std::io::BufWriter<std::fs::File>>, r: &Request, code: Option<i32>| {
            if let Some(w) = csv {
                let _ = writeln!(w, "{unix_s:.6},{},{},{}", r.header.api_id, u8::from(r.header.noreply), code.map_or(String::new(), |c| c.to_string()));
            }
        };
        while let Some(req) = dds::take(&mut switcher_req, TOPIC_MOTION_SWITCHER_REQUEST).unwrap_or_else(|e| {
            tracing::warn!(error = %e, "sim go2: bad motion switcher request");
            None
        }) {
            if paused {
                continue;
            }
            let a = robot.motion_switcher(&req, t_s);
            record(&mut csv, &req, a.as_ref().map(|a| a.code));
            if let Some(a) = a {
                let _ = switcher_resp.write(a, None);
            }
        }
        while let Some(req) = dds::take(&mut sport_req, TOPIC_SPORT_REQUEST).unwrap_or_else(|e| {
            tracing::warn!(error = %e, "sim go2: bad sport request");
            None
        }) {
            if paused || !robot.sport_running() {
                continue;
            }
            let a = robot.sport(&req, t_s);
            record(&mut csv, &req, a.as_ref().map(|a| a.code));
            if req.header.api_id == API_STOP_MOVE {
                tracing::info!(unix_s, "sim go2: StopMove");
            }
            if let Some(a) = a {
                let _ = sport_resp.write(a, None);
            }
        }
        let dt = (t_s - last_s).max(0.0);
        last_s = t_s;
        robot.step(t_s, dt);
        ctl.set_truth(robot.plant.truth);
        log.record(&robot.plant.truth);
        if !paused && robot.sport_running() {
            if t_s >= next_state_s {
                next_state_s = (next_state_s + state_every_s).max(t_s);
                let _ = state_w.write(robot.state(t_s), None);
            }
            if t_s >= next_lf_s {
                next_lf_s = (next_lf_s + 0.05f64).max(t_s);
                let _ = lf_state_w.write(robot.state(t_s), None);
            }
        }
        if t_s >= next_flush_s {
            next_flush_s = t_s + 1.0;
            if let Some(w) = &mut csv {
                let _ = w.flush();
            }
        }
    }
    if let Some(w) = &mut csv {
        let _ = w.flush();
    }
    log.flush();
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn req(api: i64, p: &str, noreply: bool) -> Request {
        Request::new(1, api, p, noreply)
    }

    #[test]
    fn stand_up_locks_joints_until_balance_stand_and_move_is_held_for_a_second() {
        let mut r = Go2Robot::new(1.0, 1, "mcf");
        assert_eq!(r.sport(&req(API_BALANCE_STAND, "{}", false), 0.0).unwrap().code, CODE_NOT_AVAILABLE); // lying
        assert_eq!(r.sport(&req(API_STAND_UP, "{}", false), 0.0).unwrap().code, CODE_OK);
        let mut t = 0.0;
        while t < 1.2 {
            t += STEP_S;
            r.step(t, STEP_S);
        }
        assert_eq!(r.mode, MODE_JOINT_LOCK);
        assert!((r.body_height_m - STAND_HEIGHT_M).abs() < 1e-9);
        // Joint lock: Move is ignored (no answer: noreply).
        assert!(r.sport(&req(API_MOVE, r#"{"x":0.5,"y":0,"z":0}"#, true), t).is_none());
        assert_eq!((r.moves, r.moves_ignored, r.mode), (0, 1, MODE_JOINT_LOCK));
        assert_eq!(r.sport(&req(API_BALANCE_STAND, "{}", false), t).unwrap().code, CODE_OK);
        assert!(r.sport(&req(API_MOVE, r#"{"x":0.5,"y":0,"z":0}"#, true), t).is_none());
        assert_eq!(r.mode, MODE_LOCOMOTION);
        let t_move = t;
        while t < t_move + 0.9 {
            t += STEP_S;
            r.step(t, STEP_S);
        }
        assert!(r.plant.truth.vx_m_s > 0.4, "{:?}", r.plant.truth);
        while t < t_move + 3.0 {
            t += STEP_S;
            r.step(t, STEP_S);
        }
        assert!(r.plant.truth.vx_m_s.abs() < 0.02, "the hold expired: {:?}", r.plant.truth);
        assert_eq!(r.mode, MODE_BALANCE_STAND);
        assert_eq!(r.sport(&req(API_MOVE, "{\"x\":1}", false), t).unwrap().code, CODE_BAD_PARAMETER);
    }

    #[test]
    fn motion_switcher_reports_selects_and_releases() {
        let mut r = Go2Robot::new(1.0, 1, "");
        assert!(!r.sport_running());
        let a = r.motion_switcher(&req(API_CHECK_MODE, "{}", false), 0.0).unwrap();
        assert_eq!(a.data, r#"{"form":"0","name":""}"#);
        assert_eq!(r.motion_switcher(&req(API_SELECT_MODE, r#"{"name":"mcf"}"#, false), 0.0).unwrap().code, CODE_OK);
        assert!(r.sport_running());
        assert_eq!(r.motion_switcher(&req(API_CHECK_MODE, "{}", false), 0.0).unwrap().data, r#"{"form":"0","name":"mcf"}"#);
        r.motion_switcher(&req(API_RELEASE_MODE, "{}", false), 0.0);
        assert!(!r.sport_running());
    }

    #[test]
    fn move_is_parsed_and_clamped_to_the_documented_ranges() {
        assert_eq!(parse_move(r#"{"x":9,"y":-3,"z":0.5}"#), Some((3.8, -1.0, 0.5)));
        assert_eq!(parse_move(r#"{"x":0.1,"y":0}"#), None);
    }
}
