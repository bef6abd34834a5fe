//! The TCP server: one task per planner connection (a reader, a writer and, once the
//! connection has authenticated, a status ticker).
//!
//! Bounded everywhere, so that a peer without the key can neither starve the planner nor fill
//! memory or the disk:
//! * connections are admitted by [`super::admission`]: a connection must send a frame that
//!   authenticates (valid tag, sequence number admitted by the replay guard) within
//!   [`GatewayOptions::auth_timeout`] of connecting, or it is closed; until then it is
//!   *pending*, and a new connection displaces the oldest pending one (of its address first)
//!   when the pending pool is full; authenticated connections hold one of
//!   `network.max_clients` slots and are never displaced;
//! * a frame is read header-first and refused before its body is read if the header announces
//!   more than `MAX_FRAME_LEN`; the whole frame must arrive within
//!   [`GatewayOptions::frame_timeout`] of its first byte;
//! * an idle authenticated connection is closed after [`GatewayOptions::idle_timeout`];
//! * each connection's outbox holds [`GatewayOptions::outbox_depth`] messages — status updates
//!   that do not fit are dropped and counted, and a client that does not take its
//!   acknowledgements is disconnected;
//! * refusals and connection events are logged through a [`LogLimiter`] (a burst, then a count).
//!
//! Status is streamed only to authenticated connections. None of it touches the follower or
//! the driver: the control path only ever sees accepted plans.

use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use hw_config::RobotConfig;
use shared_types::ipc::{Control, ControlRequest};
use shared_types::names::PlanId;
use shared_types::planner_to_robot::PlannerMessage;
use shared_types::robot_to_planner::{Ack, AckResult, Pong, RefusalReason, RobotMessage};
use shared_types::state::FollowState;
use shared_types::wire::{AuthKey, FrameError, HEADER_LEN, Message, SenderId, SequenceCounter, frame_len_from_header};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{Notify, mpsc, watch};

use super::admission::{Admission, ConnId, Limits, PromoteError};
use super::bridge::{BridgeHandle, Publish};
use super::log_limit::{LogLimiter, Verdict};
use super::replay_store::{AdmitError, ReplayStore};
use super::validate::{Freshness, StartCheck, check_freshness, check_plan, plan_buffer, sequence_ceiling, status};
use crate::clock::{monotonic_now_ns, unix_now_us};

/// The robot's sender id on the wire.
pub const ROBOT_SENDER: SenderId = SenderId(0x8000_0001);

/// Tunables that are not in the robot file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GatewayOptions {
    /// Overrides the robot file's `safety.start_check` (tests, bring-up); `None` = the file's.
    pub start_check: Option<StartCheck>,
    /// Time allowed for a whole frame once its first byte arrived.
    pub frame_timeout: Duration,
    /// A connection that has not sent an authenticated frame this long after connecting is closed.
    pub auth_timeout: Duration,
    /// An idle authenticated connection is closed after this.
    pub idle_timeout: Duration,
    /// Connections that have not authenticated yet, in all.
    pub max_pending: usize,
    /// Connections that have not authenticated yet, from one address.
    pub max_pending_per_addr: usize,
    /// Refusal and connection log lines per 10 s before they are counted instead.
    pub log_burst: u32,
    /// Outgoing messages queued per connection.
    pub outbox_depth: usize,
    /// Time allowed for one write to a client.
    pub write_timeout: Duration,
}

impl Default for GatewayOptions {
    fn default() -> Self {
        Self {
            start_check: None,
            frame_timeout: Duration::from_secs(2),
            auth_timeout: Duration::from_secs(2),
            idle_timeout: Duration::from_secs(600),
            max_pending: 64,
            max_pending_per_addr: 32,
            log_burst: 20,
            outbox_depth: 32,
            write_timeout: Duration::from_secs(2),
        }
    }
}

/// Takes a connection off the admission pools and [`GatewayCounters::open_connections`] when
/// dropped.
struct OpenConnection(Arc<Shared>, ConnId);

impl Drop for OpenConnection {
    fn drop(&mut self) {
        if let Ok(mut r) = self.0.registry.lock() {
            r.admission.close(self.1);
            r.kicks.remove(&self.1);
        }
        self.0.counters.open_connections.fetch_sub(1, Ordering::Relaxed);
    }
}

/// Counters, shared by every connection.
#[derive(Debug, Default)]
pub struct GatewayCounters {
    /// Connections accepted.
    pub connections: AtomicU64,
    /// Connections refused because `max_clients` authenticated connections were open.
    pub refused_connections: AtomicU64,
    /// Pending connections dropped to make room for newer ones.
    pub displaced_connections: AtomicU64,
    /// Connections closed because they did not authenticate in time.
    pub auth_timeouts: AtomicU64,
    /// Connections open now, pending or authenticated (a slot is free again once this drops).
    pub open_connections: AtomicU64,
    /// Connections that have authenticated now.
    pub authenticated_connections: AtomicU64,
    /// Log lines not written because of the rate limit.
    pub log_suppressed: AtomicU64,
    /// Frames received.
    pub frames: AtomicU64,
    /// Frames or plans refused.
    pub refusals: AtomicU64,
    /// Plans accepted and published.
    pub plans: AtomicU64,
    /// Status messages dropped because a client's outbox was full.
    pub status_dropped: AtomicU64,
}

/// The admission pools and the handle that drops each connection.
pub(super) struct Registry {
    pub admission: Admission,
    pub kicks: std::collections::HashMap<ConnId, Arc<Notify>>,
}

impl Registry {
    pub(super) fn new(cfg: &RobotConfig, opts: &GatewayOptions) -> Self {
        let limits = Limits {
            max_authenticated: usize::try_from(cfg.network.max_clients).unwrap_or(1),
            max_pending: opts.max_pending,
            max_pending_per_addr: opts.max_pending_per_addr,
        };
        Self { admission: Admission::new(limits), kicks: std::collections::HashMap::new() }
    }
}

pub(super) struct Shared {
    pub cfg: RobotConfig,
    pub key: AuthKey,
    pub store: Mutex<ReplayStore>,
    pub registry: Mutex<Registry>,
    pub log: Mutex<LogLimiter>,
    pub bridge: BridgeHandle,
    pub opts: GatewayOptions,
    pub fresh: Freshness,
    pub started_ns: u64,
    pub counters: Arc<GatewayCounters>,
}

impl Shared {
    /// Logs a peer-caused line unless the rate limit says to count it instead.
    fn limited(&self, line: impl FnOnce(u64)) {
        let verdict = match self.log.lock() {
            Ok(mut l) => l.check(monotonic_now_ns()),
            Err(_) => Verdict::Log { suppressed: 0 },
        };
        match verdict {
            Verdict::Log { suppressed } => line(suppressed),
            Verdict::Suppress => {
                self.counters.log_suppressed.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
}

/// Accepts connections until `shutdown` turns true.
pub(super) async fn serve(listener: TcpListener, shared: Arc<Shared>, mut shutdown: watch::Receiver<bool>) {
    loop {
        tokio::select! {
            _ = shutdown.changed() => break,
            accepted = listener.accept() => {
                let (stream, peer) = match accepted {
                    Ok(x) => x,
                    Err(e) => {
                        tracing::warn!(error = %e, "gateway: accept failed");
                        tokio::time::sleep(Duration::from_millis(50)).await;
                        continue;
                    }
                };
                let kick = Arc::new(Notify::new());
                let id = {
                    let Ok(mut r) = shared.registry.lock() else { continue };
                    let admitted = r.admission.admit(peer.ip());
                    if let Some(old) = admitted.evict
                        && let Some(k) = r.kicks.remove(&old)
                    {
                        shared.counters.displaced_connections.fetch_add(1, Ordering::Relaxed);
                        k.notify_one();
                    }
                    r.kicks.insert(admitted.id, kick.clone());
                    admitted.id
                };
                shared.counters.connections.fetch_add(1, Ordering::Relaxed);
                shared.counters.open_connections.fetch_add(1, Ordering::Relaxed);
                let shared = shared.clone();
                let shutdown = shutdown.clone();
                tokio::spawn(async move {
                    let _open = OpenConnection(shared.clone(), id);
                    tracing::debug!(%peer, "gateway: connection opened");
                    connection(stream, peer, id, kick, shared, shutdown).await;
                    tracing::debug!(%peer, "gateway: connection closed");
                });
            }
        }
    }
}

async fn connection(
    stream: TcpStream,
    peer: SocketAddr,
    id: ConnId,
    kick: Arc<Notify>,
    shared: Arc<Shared>,
    mut shutdown: watch::Receiver<bool>,
) {
    let _ = stream.set_nodelay(true);
    let (mut rd, mut wr) = stream.into_split();
    let (out_tx, mut out_rx) = mpsc::channel::<RobotMessage>(shared.opts.outbox_depth.max(2));
    let closed = Arc::new(AtomicBool::new(false));

    // Writer: encodes with this connection's sequence counter.
    let key = shared.key.clone();
    let write_timeout = shared.opts.write_timeout;
    let writer_closed = closed.clone();
    let writer = tokio::spawn(async move {
        let mut seq = SequenceCounter::starting_now(ROBOT_SENDER);
        while let Some(msg) = out_rx.recv().await {
            let bytes = match msg.encode(&mut seq, &key) {
                Ok(b) => b,
                Err(e) => {
                    tracing::warn!(error = %e, "gateway: cannot encode a reply");
                    continue;
                }
            };
            match tokio::time::timeout(write_timeout, wr.write_all(&bytes)).await {
                Ok(Ok(())) => {}
                _ => break,
            }
        }
        writer_closed.store(true, Ordering::Relaxed);
        let _ = wr.shutdown().await;
    });

    let auth_deadline = tokio::time::Instant::now() + shared.opts.auth_timeout;
    let mut ticker: Option<tokio::task::JoinHandle<()>> = None;
    loop {
        if closed.load(Ordering::Relaxed) {
            break;
        }
        let first_byte_deadline = if ticker.is_some() { tokio::time::Instant::now() + shared.opts.idle_timeout } else { auth_deadline };
        let frame = tokio::select! {
            _ = shutdown.changed() => break,
            () = kick.notified() => {
                shared.limited(|suppressed| tracing::info!(%peer, suppressed, "gateway: unauthenticated connection dropped for a newer one"));
                break;
            }
            f = read_frame(&mut rd, first_byte_deadline, &shared.opts) => f,
        };
        let Outcome { reply, newly_authenticated, close_after_reply } = match frame {
            Ok(bytes) => {
                shared.counters.frames.fetch_add(1, Ordering::Relaxed);
                handle_frame(&bytes, &shared, id, peer, ticker.is_some()).await
            }
            Err(ReadError::Closed) => break,
            Err(ReadError::Timeout) => {
                if ticker.is_none() {
                    shared.counters.auth_timeouts.fetch_add(1, Ordering::Relaxed);
                    shared.limited(|suppressed| tracing::info!(%peer, suppressed, "gateway: no authenticated frame in time, closing"));
                } else {
                    tracing::info!(%peer, "gateway: read timeout, closing");
                }
                break;
            }
            Err(ReadError::Header { seq, error }) => {
                // The stream cannot be resynchronised after a bad header: answer, then close.
                shared.counters.refusals.fetch_add(1, Ordering::Relaxed);
                shared.limited(|suppressed| tracing::warn!(%peer, %error, suppressed, "gateway: bad frame header"));
                let ack = Ack { acked_seq: seq, plan_id: None, result: AckResult::Refused(RefusalReason::from(&error)) };
                let _ = tokio::time::timeout(shared.opts.write_timeout, out_tx.send(RobotMessage::Ack(ack))).await;
                break;
            }
        };
        if newly_authenticated {
            ticker = Some(spawn_ticker(out_tx.clone(), shared.clone()));
        }
        if let Some(msg) = reply {
            // Acknowledgements are not dropped: a client that does not read them is cut off.
            if tokio::time::timeout(shared.opts.write_timeout, out_tx.send(msg)).await.is_err() {
                tracing::warn!(%peer, "gateway: client does not read its acknowledgements, closing");
                break;
            }
        }
        if close_after_reply {
            break;
        }
    }
    if let Some(t) = ticker {
        t.abort();
        shared.counters.authenticated_connections.fetch_sub(1, Ordering::Relaxed);
        tracing::info!(%peer, "gateway: planner disconnected");
    }
    drop(out_tx);
    let _ = tokio::time::timeout(Duration::from_secs(1), writer).await;
}

/// What one frame led to.
struct Outcome {
    /// The answer.
    reply: Option<RobotMessage>,
    /// The frame authenticated its connection, which now holds a `max_clients` slot.
    newly_authenticated: bool,
    /// Close the connection once the answer is out.
    close_after_reply: bool,
}

impl Outcome {
    fn reply(reply: Option<RobotMessage>) -> Self {
        Self { reply, newly_authenticated: false, close_after_reply: false }
    }
}

/// Streams `Status` at `network.status_rate_hz` into a connection's outbox.
fn spawn_ticker(tx: mpsc::Sender<RobotMessage>, shared: Arc<Shared>) -> tokio::task::JoinHandle<()> {
    // The rate is validated (0.1..=100 Hz); the fallback only guards a hand-built config.
    let rate = shared.cfg.network.status_rate_hz;
    let period = Duration::from_secs_f64(if rate.is_finite() && (0.1..=100.0).contains(&rate) { 1.0 / rate } else { 0.1 });
    tokio::spawn(async move {
        let mut iv = tokio::time::interval(period);
        iv.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        loop {
            iv.tick().await;
            let st = status(&shared.bridge.view(), monotonic_now_ns(), &shared.fresh);
            match tx.try_send(RobotMessage::Status(st)) {
                Ok(()) => {}
                Err(mpsc::error::TrySendError::Full(_)) => {
                    shared.counters.status_dropped.fetch_add(1, Ordering::Relaxed);
                }
                Err(mpsc::error::TrySendError::Closed(_)) => break,
            }
        }
    })
}

enum ReadError {
    Closed,
    Timeout,
    Header { seq: u64, error: FrameError },
}

/// Reads one frame: its first byte by `first_byte_deadline`, the whole of it within
/// `opts.frame_timeout` of that byte.
async fn read_frame(
    rd: &mut tokio::net::tcp::OwnedReadHalf,
    first_byte_deadline: tokio::time::Instant,
    opts: &GatewayOptions,
) -> Result<Vec<u8>, ReadError> {
    let mut header = [0u8; HEADER_LEN];
    match tokio::time::timeout_at(first_byte_deadline, rd.read_exact(&mut header[..1])).await {
        Ok(Ok(_)) => {}
        Ok(Err(_)) => return Err(ReadError::Closed),
        Err(_) => return Err(ReadError::Timeout),
    }
    let frame_deadline = tokio::time::Instant::now() + opts.frame_timeout;
    match tokio::time::timeout_at(frame_deadline, rd.read_exact(&mut header[1..])).await {
        Ok(Ok(_)) => {}
        Ok(Err(_)) => return Err(ReadError::Closed),
        Err(_) => return Err(ReadError::Timeout),
    }
    let mut seq = [0u8; 8];
    seq.copy_from_slice(&header[8..16]);
    let len = frame_len_from_header(&header)
        .map_err(|error| ReadError::Header { seq: u64::from_le_bytes(seq), error })?;
    let mut buf = vec![0u8; len];
    buf[..HEADER_LEN].copy_from_slice(&header);
    match tokio::time::timeout_at(frame_deadline, rd.read_exact(&mut buf[HEADER_LEN..])).await {
        Ok(Ok(_)) => Ok(buf),
        Ok(Err(_)) => Err(ReadError::Closed),
        Err(_) => Err(ReadError::Timeout),
    }
}

fn refused(shared: &Shared, acked_seq: u64, plan_id: Option<PlanId>, reason: RefusalReason) -> Option<RobotMessage> {
    shared.counters.refusals.fetch_add(1, Ordering::Relaxed);
    shared.limited(|suppressed| tracing::warn!(acked_seq, ?plan_id, %reason, suppressed, "gateway: refused"));
    Some(RobotMessage::Ack(Ack { acked_seq, plan_id, result: AckResult::Refused(reason) }))
}

fn accepted(acked_seq: u64, plan_id: Option<PlanId>) -> Option<RobotMessage> {
    Some(RobotMessage::Ack(Ack { acked_seq, plan_id, result: AckResult::Accepted }))
}

async fn publish(shared: &Shared, request: impl FnOnce(tokio::sync::oneshot::Sender<Result<(), String>>) -> Publish) -> Result<(), String> {
    let (tx, rx) = tokio::sync::oneshot::channel();
    shared.bridge.requests.try_send(request(tx)).map_err(|e| format!("ipc queue: {e}"))?;
    match tokio::time::timeout(Duration::from_secs(1), rx).await {
        Ok(Ok(r)) => r,
        Ok(Err(_)) => Err("ipc thread gone".into()),
        Err(_) => Err("ipc thread did not answer within 1 s".into()),
    }
}

/// Answers one frame. A frame authenticates its connection when its tag is valid and the
/// replay guard admitted (and wrote to disk) its sequence number; the first such frame of a
/// pending connection claims one of `network.max_clients` slots before it is acted on, and is
/// refused with `TooManyClients` (then the connection closes) when none is free.
async fn handle_frame(bytes: &[u8], shared: &Shared, id: ConnId, peer: SocketAddr, authenticated: bool) -> Outcome {
    let header_seq = bytes.get(8..16).and_then(|b| <[u8; 8]>::try_from(b).ok()).map_or(0, u64::from_le_bytes);
    let opened = match PlannerMessage::open(bytes, &shared.key) {
        Ok(o) => o,
        Err(e) => return failed_authentication(shared, id, authenticated, refused(shared, header_seq, None, RefusalReason::from(&e))),
    };
    let ceiling = sequence_ceiling(&shared.cfg, unix_now_us());
    let admitted = match shared.store.lock() {
        Ok(mut store) => store.admit(opened.sender, opened.seq, ceiling),
        Err(_) => return Outcome::reply(refused(shared, header_seq, None, RefusalReason::Internal)),
    };
    match admitted {
        Ok(()) => {}
        Err(AdmitError::Refused(e)) => {
            return failed_authentication(shared, id, authenticated, refused(shared, opened.seq, None, RefusalReason::from(&e)));
        }
        Err(AdmitError::Persist(e)) => {
            tracing::error!(error = %e, "gateway: cannot persist the replay guard; refusing the frame");
            return Outcome::reply(refused(shared, opened.seq, None, RefusalReason::Internal));
        }
    }
    let seq = opened.seq;
    let mut newly_authenticated = false;
    if !authenticated {
        let promoted = match shared.registry.lock() {
            Ok(mut r) => r.admission.promote(id),
            Err(_) => Err(PromoteError::Unknown),
        };
        match promoted {
            Ok(()) => {
                newly_authenticated = true;
                shared.counters.authenticated_connections.fetch_add(1, Ordering::Relaxed);
                tracing::info!(%peer, "gateway: planner connected");
            }
            Err(e) => {
                shared.counters.refused_connections.fetch_add(1, Ordering::Relaxed);
                let max = match e {
                    PromoteError::Full { max } => u32::try_from(max).unwrap_or(u32::MAX),
                    PromoteError::Unknown => shared.cfg.network.max_clients,
                };
                shared.limited(|suppressed| tracing::warn!(%peer, max, suppressed, "gateway: connection refused, network.max_clients reached"));
                let reply = Some(RobotMessage::Ack(Ack { acked_seq: seq, plan_id: None, result: AckResult::Refused(RefusalReason::TooManyClients { max }) }));
                return Outcome { reply, newly_authenticated: false, close_after_reply: true };
            }
        }
    }
    let reply = match opened.message {
        Ok(m) => answer(m, seq, shared).await,
        Err(e) => refused(shared, seq, None, RefusalReason::from(&e)),
    };
    Outcome { reply, newly_authenticated, close_after_reply: false }
}

/// A pending connection may send at most this many frames that fail to authenticate.
const MAX_PENDING_FAILURES: u32 = 3;

/// The outcome of a frame that did not authenticate: counted against a pending connection,
/// which is closed after [`MAX_PENDING_FAILURES`] of them (it will not get the key right).
fn failed_authentication(shared: &Shared, id: ConnId, authenticated: bool, reply: Option<RobotMessage>) -> Outcome {
    if authenticated {
        return Outcome::reply(reply);
    }
    let failures = shared.registry.lock().map_or(MAX_PENDING_FAILURES, |mut r| r.admission.note_failure(id));
    Outcome { reply, newly_authenticated: false, close_after_reply: failures >= MAX_PENDING_FAILURES }
}

async fn answer(message: PlannerMessage, seq: u64, shared: &Shared) -> Option<RobotMessage> {
    match message {
        PlannerMessage::Ping(p) => {
            let uptime_ms = monotonic_now_ns().saturating_sub(shared.started_ns) / 1_000_000;
            Some(RobotMessage::Pong(Pong { nonce: p.nonce, uptime_ms }))
        }
        PlannerMessage::Plan(plan) => {
            let id = Some(plan.plan_id);
            if let Err(reason) = check_freshness(&plan, &shared.cfg, unix_now_us() / 1000) {
                return refused(shared, seq, id, reason);
            }
            let now = monotonic_now_ns();
            let view = shared.bridge.view();
            if let Err(reason) = check_plan(&plan, &shared.cfg, &view, now, shared.opts.start_check.unwrap_or(shared.cfg.safety.start_check)) {
                return refused(shared, seq, id, reason);
            }
            let buf = Box::new(plan_buffer(&plan, &shared.cfg));
            match publish(shared, |tx| Publish::Plan(buf, tx)).await {
                Ok(()) => {
                    shared.counters.plans.fetch_add(1, Ordering::Relaxed);
                    tracing::info!(plan = plan.plan_id.0, waypoints = plan.waypoints.len(), "gateway: plan accepted");
                    accepted(seq, id)
                }
                Err(e) => {
                    tracing::error!(error = %e, "gateway: cannot hand the plan to the follower");
                    refused(shared, seq, id, RefusalReason::Internal)
                }
            }
        }
        PlannerMessage::Cancel(c) => {
            let view = shared.bridge.view();
            let active = view
                .fresh_follower(monotonic_now_ns(), &shared.fresh)
                .filter(|f| f.state() == FollowState::Following)
                .and_then(|f| f.plan_id());
            if active != Some(c.plan_id) {
                return refused(shared, seq, Some(c.plan_id), RefusalReason::UnknownPlan { plan_id: c.plan_id });
            }
            let ctl = Control { plan_id: c.plan_id.0, request: ControlRequest::Cancel as u8, ..Control::default() };
            match publish(shared, |tx| Publish::Control(ctl, tx)).await {
                Ok(()) => accepted(seq, Some(c.plan_id)),
                Err(_) => refused(shared, seq, Some(c.plan_id), RefusalReason::Internal),
            }
        }
        PlannerMessage::Stop(_) => {
            let ctl = Control { request: ControlRequest::Stop as u8, ..Control::default() };
            match publish(shared, |tx| Publish::Control(ctl, tx)).await {
                Ok(()) => accepted(seq, None),
                Err(_) => refused(shared, seq, None, RefusalReason::Internal),
            }
        }
    }
}
