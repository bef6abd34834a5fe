//! The server's side of the robot: sending an approved run's plan over the authenticated link
//! ([`host_planner::link::RobotLink`], the key read from the server's key file on each
//! connection and never sent to a browser), then a thread that reads the robot's Status
//! stream into a [`LiveView`] the page polls; Stop and Cancel go over the same link.
//!
//! One session at a time: a new send replaces the last (its watcher ends). Positions are the
//! Status pose, plan frame (odometry aligned when the plan was accepted), m.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use host_planner::link::plan_file::PlanFile;
use host_planner::link::{load_key, LinkError, RobotLink};
use serde::Serialize;
use shared_types::names::PlanId;
use shared_types::robot_to_planner::{Ack, AckResult, Status};
use shared_types::state::FollowState;
use shared_types::wire::SenderId;

use super::runs::{lock, Refusal, Run, RunState};

/// Where approved plans go.
#[derive(Debug, Clone)]
pub struct RobotTarget {
    /// host:port of the gateway.
    pub addr: String,
    /// The key file (read on each connection; stays on the server).
    pub key_file: PathBuf,
    /// This planner's sender id.
    pub sender: u32,
}

/// Wait for the connection and each answer.
const LINK_TIMEOUT: Duration = Duration::from_secs(5);
/// Most track points kept for the page.
const TRACK_MAX: usize = 5000;

/// One Status, as the page shows it.
#[derive(Debug, Clone, Serialize)]
pub struct StatusView {
    /// The follower's state (`following`, `reached`, …).
    pub state: String,
    /// The plan it is on.
    pub plan_id: Option<u32>,
    /// The driver's state.
    pub driver: String,
    /// Fraction of the path done.
    pub progress: f32,
    /// Pose, plan frame, m and rad.
    pub x_m: f32,
    /// See `x_m`.
    pub y_m: f32,
    /// See `x_m`.
    pub yaw_rad: f32,
    /// m/s.
    pub speed_m_s: f32,
    /// Distance from the path, m.
    pub tracking_error_m: f32,
    /// Active faults.
    pub faults: String,
}

fn status_view(s: &Status) -> StatusView {
    StatusView {
        state: format!("{:?}", s.state).to_lowercase(),
        plan_id: s.plan_id.map(|p| p.0),
        driver: format!("{:?}", s.driver).to_lowercase(),
        progress: s.progress,
        x_m: s.pose.x_m,
        y_m: s.pose.y_m,
        yaw_rad: s.pose.yaw_rad,
        speed_m_s: s.speed_m_s,
        tracking_error_m: s.tracking_error_m,
        faults: s.faults.to_string(),
    }
}

/// What `GET /api/robot` returns.
#[derive(Debug, Clone, Default, Serialize)]
pub struct LiveView {
    /// Whether a robot is configured (`--robot`, `--key`).
    pub configured: bool,
    /// The robot's address.
    pub robot: Option<String>,
    /// The run whose plan was sent last.
    pub run_id: Option<u64>,
    /// That plan's id.
    pub plan_id: Option<u32>,
    /// The latest Status.
    pub status: Option<StatusView>,
    /// Reported positions since the send, `[x, y]` m (thinned past [`TRACK_MAX`]).
    pub track: Vec<[f32; 2]>,
    /// Status messages received.
    pub messages: u64,
    /// How the plan ended (`reached`, `aborted`, `stopped`, `fault`), once it has.
    pub ended: Option<String>,
    /// The last problem on the link.
    pub error: Option<String>,
    /// The last Stop or Cancel answer.
    pub last_command: Option<String>,
}

struct Session {
    link: Arc<Mutex<RobotLink>>,
    quit: Arc<AtomicBool>,
}

/// The robot session.
#[derive(Default)]
pub struct Live {
    view: Arc<Mutex<LiveView>>,
    session: Mutex<Option<Session>>,
}

fn link_refusal(e: &LinkError) -> Refusal {
    match e {
        LinkError::Refused(r) => Refusal { status: 409, message: format!("the robot refused: {r} ({r:?})") },
        LinkError::KeyFile(k) => Refusal { status: 500, message: format!("the server's key file: {k}") },
        other => Refusal { status: 502, message: format!("robot link: {other}") },
    }
}

fn connect(t: &RobotTarget) -> Result<RobotLink, Refusal> {
    let key = load_key(&t.key_file).map_err(|e| link_refusal(&e))?;
    RobotLink::connect(&t.addr, key, SenderId(t.sender), LINK_TIMEOUT).map_err(|e| link_refusal(&e))
}

fn ack_text(what: &str, ack: &Ack) -> Result<String, Refusal> {
    match ack.result {
        AckResult::Accepted => Ok(format!("{what}: accepted")),
        AckResult::Refused(r) => Err(Refusal { status: 409, message: format!("{what}: the robot refused: {r} ({r:?})") }),
    }
}

impl Live {
    /// The page's view.
    pub fn view(&self, target: Option<&RobotTarget>) -> LiveView {
        let mut v = lock(&self.view).clone();
        v.configured = target.is_some();
        v.robot = target.map(|t| t.addr.clone());
        v
    }

    /// Sends `run`'s plan (blocking): the robot's acceptance, or the refusal (not sendable, the
    /// robot's reason, no link).
    pub fn send(&self, target: Option<&RobotTarget>, run: &Run) -> Result<String, Refusal> {
        let Some(target) = target else {
            return Err(Refusal { status: 503, message: "no robot configured: start serve with --robot HOST:PORT --key FILE".into() });
        };
        if run.state != RunState::Done || !run.sendable {
            let why = match run.state {
                RunState::Rejected => "the dream check rejected this run's video, so its plan is not sendable (see the checks on the review page)",
                RunState::Failed => "this run failed; it has no plan",
                RunState::Queued | RunState::Running => "this run is still planning",
                RunState::Done => "this run's folder has no plan.json",
            };
            return Err(Refusal { status: 409, message: format!("run {}: {why}", run.id) });
        }
        let path = run.dir.join("plan.json");
        let file = path.display().to_string();
        let plan = PlanFile::load(&path).and_then(|p| p.to_plan(&file)).map_err(|e| Refusal { status: 409, message: e.to_string() })?;
        let mut link = connect(target)?;
        let ack = link.send_plan(&plan, LINK_TIMEOUT).map_err(|e| link_refusal(&e))?;
        let text = ack_text(&format!("plan {}", plan.plan_id.0), &ack)?;
        // Accepted: replace the session, start watching.
        if let Some(old) = lock(&self.session).take() {
            old.quit.store(true, Ordering::SeqCst);
        }
        *lock(&self.view) = LiveView { run_id: Some(run.id), plan_id: Some(plan.plan_id.0), ..LiveView::default() };
        let link = Arc::new(Mutex::new(link));
        let quit = Arc::new(AtomicBool::new(false));
        let (l, q, v, id) = (link.clone(), quit.clone(), self.view.clone(), plan.plan_id);
        std::thread::Builder::new()
            .name("serve-robot-watch".into())
            .spawn(move || watch(&l, &q, &v, id))
            .map_err(|e| Refusal { status: 500, message: format!("starting the status watcher: {e}") })?;
        *lock(&self.session) = Some(Session { link, quit });
        Ok(text)
    }

    /// Stop (blocking), over the session's link or a new one.
    pub fn stop(&self, target: Option<&RobotTarget>) -> Result<String, Refusal> {
        let Some(target) = target else { return Err(Refusal { status: 503, message: "no robot configured".into() }) };
        let shared = lock(&self.session).as_ref().map(|s| s.link.clone());
        let ack = match shared {
            Some(link) => lock(&link).stop(LINK_TIMEOUT),
            None => connect(target)?.stop(LINK_TIMEOUT),
        }
        .map_err(|e| link_refusal(&e))?;
        let text = ack_text("stop", &ack)?;
        lock(&self.view).last_command = Some(text.clone());
        Ok(text)
    }

    /// Cancel the sent plan (blocking).
    pub fn cancel(&self, target: Option<&RobotTarget>) -> Result<String, Refusal> {
        if target.is_none() {
            return Err(Refusal { status: 503, message: "no robot configured".into() });
        }
        let plan_id = lock(&self.view).plan_id;
        let shared = lock(&self.session).as_ref().map(|s| s.link.clone());
        let (Some(id), Some(link)) = (plan_id, shared) else {
            return Err(Refusal { status: 409, message: "no plan has been sent from this server".into() });
        };
        let ack = lock(&link).cancel(PlanId(id), LINK_TIMEOUT).map_err(|e| link_refusal(&e))?;
        let text = ack_text(&format!("cancel plan {id}"), &ack)?;
        lock(&self.view).last_command = Some(text.clone());
        Ok(text)
    }
}

/// Reads Status into `view` until `quit` (or the link fails); the lock on the link is held only
/// for one short read at a time, so Stop and Cancel get through.
fn watch(link: &Mutex<RobotLink>, quit: &AtomicBool, view: &Mutex<LiveView>, plan: PlanId) {
    let mut following_seen = false;
    let mut quiet = 0u32;
    while !quit.load(Ordering::SeqCst) {
        let got = lock(link).next_status(Duration::from_millis(300));
        match got {
            Ok(s) => {
                quiet = 0;
                let ours = s.plan_id == Some(plan);
                following_seen |= ours && s.state == FollowState::Following;
                let mut v = lock(view);
                v.messages += 1;
                if ours {
                    if v.track.len() >= TRACK_MAX {
                        let kept: Vec<[f32; 2]> = v.track.iter().step_by(2).copied().collect();
                        v.track = kept;
                    }
                    v.track.push([s.pose.x_m, s.pose.y_m]);
                    let ended = matches!(s.state, FollowState::Reached | FollowState::Aborted | FollowState::Stopped | FollowState::Fault);
                    if ended && (following_seen || v.messages > 5) && v.ended.is_none() {
                        v.ended = Some(format!("{:?}", s.state).to_lowercase());
                    }
                }
                v.status = Some(status_view(&s));
            }
            Err(LinkError::Timeout(_)) => {
                quiet += 1;
                if quiet == 20 {
                    lock(view).error = Some("no status from the robot for 6 s".into());
                }
            }
            Err(e) => {
                lock(view).error = Some(format!("robot link: {e}"));
                return;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(state: RunState, sendable: bool) -> Run {
        Run {
            id: 7,
            command: "go".into(),
            source: "example x".into(),
            created_unix_ms: 0,
            state,
            stages: Vec::new(),
            notes: Vec::new(),
            error: None,
            exit_code: None,
            plan_id: Some(1),
            sendable,
            dir: std::env::temp_dir().join("dtn-serve-no-such-run"),
        }
    }

    #[test]
    fn only_a_passed_plan_is_sent_and_nothing_without_a_robot() {
        let live = Live::default();
        // A port nothing listens on: a refusal must come before any connection is tried.
        let target = RobotTarget { addr: "127.0.0.1:9".into(), key_file: "/nonexistent/robot.key".into(), sender: 1 };
        let e = live.send(Some(&target), &run(RunState::Rejected, false)).unwrap_err();
        assert_eq!(e.status, 409);
        assert!(e.message.contains("rejected"), "{}", e.message);
        let e = live.send(Some(&target), &run(RunState::Running, false)).unwrap_err();
        assert!(e.message.contains("still planning"), "{}", e.message);
        let e = live.send(None, &run(RunState::Done, true)).unwrap_err();
        assert_eq!(e.status, 503);
        assert!(e.message.contains("--robot"), "{}", e.message);
        assert!(live.view(None).status.is_none() && !live.view(None).configured);
    }
}
