//! The TCP server: one task per planner connection (a reader, a writer and a status ticker),
//! at most `network.max_clients` of them.
//!
//! Bounded everywhere: a frame is read header-first and refused before its body is read if
//! the header announces more than `MAX_FRAME_LEN`; the rest of a frame must arrive within
//! [`GatewayOptions::frame_timeout`]; an idle connection is closed after
//! [`GatewayOptions::idle_timeout`]; each connection's outbox holds
//! [`GatewayOptions::outbox_depth`] messages — status updates that do not fit are dropped and
//! counted, and a client that does not take its acknowledgements is disconnected. None of it
//! touches the follower or the driver: the control path only ever sees accepted plans.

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
use shared_types::wire::{AuthKey, FrameError, HEADER_LEN, ReplayGuard, SenderId, SequenceCounter, frame_len_from_header};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{Semaphore, mpsc, watch};

use super::bridge::{BridgeHandle, Publish};
use super::validate::{Freshness, StartCheck, check_plan, plan_buffer, status};
use crate::clock::monotonic_now_ns;

/// The robot's sender id on the wire.
pub const ROBOT_SENDER: SenderId = SenderId(0x8000_0001);

/// Tunables that are not in the robot file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GatewayOptions {
    /// Overrides the robot file's `safety.start_check` (tests, bring-up); `None` = the file's.
    pub start_check: Option<StartCheck>,
    /// Time allowed for the rest of a frame once its first byte arrived.
    pub frame_timeout: Duration,
    /// An idle connection is closed after this.
    pub idle_timeout: Duration,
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
            idle_timeout: Duration::from_secs(600),
            outbox_depth: 32,
            write_timeout: Duration::from_secs(2),
        }
    }
}

/// Takes a connection off [`GatewayCounters::open_connections`] when dropped.
struct OpenConnection(Arc<Shared>);

impl Drop for OpenConnection {
    fn drop(&mut self) {
        self.0.counters.open_connections.fetch_sub(1, Ordering::Relaxed);
    }
}

/// Counters, shared by every connection.
#[derive(Debug, Default)]
pub struct GatewayCounters {
    /// Connections accepted.
    pub connections: AtomicU64,
    /// Connections refused because `max_clients` were connected.
    pub refused_connections: AtomicU64,
    /// Connections holding a `max_clients` slot now (a slot is free again once this drops).
    pub open_connections: AtomicU64,
    /// Frames received.
    pub frames: AtomicU64,
    /// Frames or plans refused.
    pub refusals: AtomicU64,
    /// Plans accepted and published.
    pub plans: AtomicU64,
    /// Status messages dropped because a client's outbox was full.
    pub status_dropped: AtomicU64,
}

pub(super) struct Shared {
    pub cfg: RobotConfig,
    pub key: AuthKey,
    pub guard: Mutex<ReplayGuard>,
    pub bridge: BridgeHandle,
    pub opts: GatewayOptions,
    pub fresh: Freshness,
    pub started_ns: u64,
    pub counters: Arc<GatewayCounters>,
}

/// Accepts connections until `shutdown` turns true.
pub(super) async fn serve(listener: TcpListener, shared: Arc<Shared>, mut shutdown: watch::Receiver<bool>) {
    let max = usize::try_from(shared.cfg.network.max_clients).unwrap_or(1).max(1);
    let slots = Arc::new(Semaphore::new(max));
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
                let Ok(permit) = slots.clone().try_acquire_owned() else {
                    shared.counters.refused_connections.fetch_add(1, Ordering::Relaxed);
                    tracing::warn!(%peer, max, "gateway: connection refused, network.max_clients reached");
                    drop(stream);
                    continue;
                };
                shared.counters.connections.fetch_add(1, Ordering::Relaxed);
                shared.counters.open_connections.fetch_add(1, Ordering::Relaxed);
                let shared = shared.clone();
                let shutdown = shutdown.clone();
                tokio::spawn(async move {
                    // Declared first, dropped last: the count goes down only after the slot is free.
                    let _open = OpenConnection(shared.clone());
                    let _permit = permit;
                    tracing::info!(%peer, "gateway: planner connected");
                    connection(stream, peer, shared, shutdown).await;
                    tracing::info!(%peer, "gateway: planner disconnected");
                });
            }
        }
    }
}

async fn connection(stream: TcpStream, peer: SocketAddr, shared: Arc<Shared>, mut shutdown: watch::Receiver<bool>) {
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

    // Status ticker.
    let rate = shared.cfg.network.status_rate_hz;
    let period = Duration::from_secs_f64(if rate.is_finite() && rate > 0.0 { 1.0 / rate } else { 0.1 });
    let ticker_tx = out_tx.clone();
    let ticker_shared = shared.clone();
    let ticker = tokio::spawn(async move {
        let mut iv = tokio::time::interval(period);
        iv.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        loop {
            iv.tick().await;
            let st = status(&ticker_shared.bridge.view(), monotonic_now_ns(), &ticker_shared.fresh);
            match ticker_tx.try_send(RobotMessage::Status(st)) {
                Ok(()) => {}
                Err(mpsc::error::TrySendError::Full(_)) => {
                    ticker_shared.counters.status_dropped.fetch_add(1, Ordering::Relaxed);
                }
                Err(mpsc::error::TrySendError::Closed(_)) => break,
            }
        }
    });

    loop {
        if closed.load(Ordering::Relaxed) {
            break;
        }
        let frame = tokio::select! {
            _ = shutdown.changed() => break,
            f = read_frame(&mut rd, &shared.opts) => f,
        };
        let reply = match frame {
            Ok(bytes) => {
                shared.counters.frames.fetch_add(1, Ordering::Relaxed);
                handle_frame(&bytes, &shared).await
            }
            Err(ReadError::Closed) => break,
            Err(ReadError::Timeout) => {
                tracing::info!(%peer, "gateway: read timeout, closing");
                break;
            }
            Err(ReadError::Header { seq, error }) => {
                // The stream cannot be resynchronised after a bad header: answer, then close.
                shared.counters.refusals.fetch_add(1, Ordering::Relaxed);
                tracing::warn!(%peer, %error, "gateway: bad frame header");
                let ack = Ack { acked_seq: seq, plan_id: None, result: AckResult::Refused(RefusalReason::from(&error)) };
                let _ = tokio::time::timeout(shared.opts.write_timeout, out_tx.send(RobotMessage::Ack(ack))).await;
                break;
            }
        };
        if let Some(msg) = reply {
            // Acknowledgements are not dropped: a client that does not read them is cut off.
            if tokio::time::timeout(shared.opts.write_timeout, out_tx.send(msg)).await.is_err() {
                tracing::warn!(%peer, "gateway: client does not read its acknowledgements, closing");
                break;
            }
        }
    }
    ticker.abort();
    drop(out_tx);
    let _ = tokio::time::timeout(Duration::from_secs(1), writer).await;
}

enum ReadError {
    Closed,
    Timeout,
    Header { seq: u64, error: FrameError },
}

async fn read_frame(rd: &mut tokio::net::tcp::OwnedReadHalf, opts: &GatewayOptions) -> Result<Vec<u8>, ReadError> {
    let mut header = [0u8; HEADER_LEN];
    match tokio::time::timeout(opts.idle_timeout, rd.read_exact(&mut header[..1])).await {
        Ok(Ok(_)) => {}
        Ok(Err(_)) => return Err(ReadError::Closed),
        Err(_) => return Err(ReadError::Timeout),
    }
    match tokio::time::timeout(opts.frame_timeout, rd.read_exact(&mut header[1..])).await {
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
    match tokio::time::timeout(opts.frame_timeout, rd.read_exact(&mut buf[HEADER_LEN..])).await {
        Ok(Ok(_)) => Ok(buf),
        Ok(Err(_)) => Err(ReadError::Closed),
        Err(_) => Err(ReadError::Timeout),
    }
}

fn refused(shared: &Shared, acked_seq: u64, plan_id: Option<PlanId>, reason: RefusalReason) -> Option<RobotMessage> {
    shared.counters.refusals.fetch_add(1, Ordering::Relaxed);
    tracing::warn!(acked_seq, ?plan_id, %reason, "gateway: refused");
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

async fn handle_frame(bytes: &[u8], shared: &Shared) -> Option<RobotMessage> {
    let header_seq = bytes.get(8..16).and_then(|b| <[u8; 8]>::try_from(b).ok()).map_or(0, u64::from_le_bytes);
    let decoded = match shared.guard.lock() {
        Ok(mut g) => PlannerMessage::decode(bytes, &shared.key, &mut g),
        Err(_) => return refused(shared, header_seq, None, RefusalReason::Internal),
    };
    let received = match decoded {
        Ok(r) => r,
        Err(e) => return refused(shared, header_seq, None, RefusalReason::from(&e)),
    };
    let seq = received.seq;
    match received.message {
        PlannerMessage::Ping(p) => {
            let uptime_ms = monotonic_now_ns().saturating_sub(shared.started_ns) / 1_000_000;
            Some(RobotMessage::Pong(Pong { nonce: p.nonce, uptime_ms }))
        }
        PlannerMessage::Plan(plan) => {
            let id = Some(plan.plan_id);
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
