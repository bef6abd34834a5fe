//! The planner's side of the host↔robot link: a TCP client that sends authenticated
//! `Plan` / `Cancel` / `Stop` / `Ping` frames and reads `Ack`, `Status` and `Pong` back.
//!
//! * In: the robot's address, the pre-shared key (a hex key file, as on the robot), a sender id.
//! * Out: [`RobotLink`] with blocking calls: [`RobotLink::request`] returns the robot's
//!   [`Ack`] for a message (skipping status frames that arrive meanwhile, which are kept for
//!   [`RobotLink::next_status`]).
//!
//! Sequence numbers start at the Unix time in microseconds
//! ([`SequenceCounter::starting_now`]), so a restarted planner is never taken for a replay.
//! [`RobotLink::connect`] authenticates at once with a `Ping` (the robot streams status only to
//! authenticated connections and closes a connection that sends nothing valid within its
//! deadline). When the robot answers a frame with an authenticated `Replay` refusal whose last
//! accepted number is at or above ours (this planner's clock was set back, or another process
//! used the same sender id), the counter moves above it and the frame is sent once more; any
//! other refusal is returned as [`LinkError::Refused`]. Plans are stamped with the time they are
//! sent (`created_unix_ms`), which a robot with a synchronized clock checks against its own.
//! Frames are read header-first with [`frame_len_from_header`] into a bounded buffer; a read
//! timeout never splits a frame.
//!
//! Plans come from JSON files ([`plan_file`]); `ros2` (feature `ros2`, default) publishes one on a ROS 2
//! graph instead (`send --ros2`).

pub mod plan_file;
#[cfg(feature = "ros2")]
pub mod ros2;

use std::collections::VecDeque;
use std::io::{ErrorKind, Read, Write};
use std::net::{TcpStream, ToSocketAddrs};
use std::path::Path;
use std::time::{Duration, Instant};

use shared_types::planner_to_robot::{Cancel, Ping, Plan, PlannerMessage, Stop};
use shared_types::names::PlanId;
use shared_types::robot_to_planner::{Ack, AckResult, Pong, RefusalReason, RobotMessage, Status};
use shared_types::wire::{
    AuthKey, FrameError, HEADER_LEN, MAX_FRAME_LEN, MAX_SEQUENCE, ReplayGuard, SenderId, SequenceCounter, frame_len_from_header,
};

/// Why a link operation failed.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// The key file was refused (unreadable, shared permissions, not a key, weak).
    #[error(transparent)]
    KeyFile(#[from] hw_config::key::KeyFileError),
    /// Connecting failed.
    #[error("cannot connect to the robot at {addr}: {source}")]
    Connect {
        /// The address as given.
        addr: String,
        /// The error.
        source: std::io::Error,
    },
    /// Reading or writing failed.
    #[error("link i/o: {0}")]
    Io(#[from] std::io::Error),
    /// The robot closed the connection.
    #[error("the robot closed the connection")]
    Closed,
    /// Nothing arrived in time.
    #[error("no answer from the robot within {0:?}")]
    Timeout(Duration),
    /// The robot refused the frame (its authenticated answer).
    #[error("the robot refused: {0}")]
    Refused(RefusalReason),
    /// A frame could not be encoded or the robot's frame could not be decoded.
    #[error("frame: {0}")]
    Frame(#[from] FrameError),
}

/// Reads a hex key file as the robot reads its `network.key_file`, with [`hw_config::key`]'s
/// checks (regular file, mode 0600 or stricter, a strong key); see [`load_key_with`].
pub fn load_key(path: &Path) -> Result<AuthKey, LinkError> {
    load_key_with(path, hw_config::key::KeyFilePolicy::default())
}

/// [`load_key`] with a policy; a tolerated permission problem is printed to stderr.
pub fn load_key_with(path: &Path, policy: hw_config::key::KeyFilePolicy) -> Result<AuthKey, LinkError> {
    let loaded = hw_config::key::load_key_file(path, policy)?;
    if let Some(w) = &loaded.warning {
        eprintln!("{w}");
    }
    Ok(loaded.key)
}

fn refusal(ack: &Ack) -> LinkError {
    match ack.result {
        AckResult::Refused(r) => LinkError::Refused(r),
        // A ping is answered by a Pong, never accepted by an Ack: say what came.
        AckResult::Accepted => LinkError::Refused(RefusalReason::Malformed),
    }
}

/// A connection to one robot's gateway.
#[derive(Debug)]
pub struct RobotLink {
    stream: TcpStream,
    key: AuthKey,
    seq: SequenceCounter,
    guard: ReplayGuard,
    buf: Vec<u8>,
    statuses: VecDeque<Status>,
}

/// Most status messages kept while waiting for an acknowledgement.
const STATUS_BACKLOG: usize = 64;

impl RobotLink {
    /// Connects and authenticates (a `Ping` answered by a `Pong`) within `timeout` each.
    pub fn connect(addr: &str, key: AuthKey, sender: SenderId, timeout: Duration) -> Result<Self, LinkError> {
        let mut link = Self::connect_unauthenticated(addr, key, sender, timeout)?;
        link.ping(0, timeout)?;
        Ok(link)
    }

    /// Opens the TCP connection only; the robot closes it unless a valid frame follows quickly.
    pub fn connect_unauthenticated(addr: &str, key: AuthKey, sender: SenderId, timeout: Duration) -> Result<Self, LinkError> {
        let conn_err = |source| LinkError::Connect { addr: addr.to_string(), source };
        let addrs: Vec<_> = addr.to_socket_addrs().map_err(conn_err)?.collect();
        let mut last = std::io::Error::new(ErrorKind::NotFound, "no address");
        for a in addrs {
            match TcpStream::connect_timeout(&a, timeout) {
                Ok(stream) => {
                    let _ = stream.set_nodelay(true);
                    return Ok(Self {
                        stream,
                        key,
                        seq: SequenceCounter::starting_now(sender),
                        guard: ReplayGuard::new(),
                        buf: Vec::with_capacity(4096),
                        statuses: VecDeque::new(),
                    });
                }
                Err(e) => last = e,
            }
        }
        Err(conn_err(last))
    }

    /// Sends a message; returns the sequence number it carried.
    pub fn send(&mut self, msg: &PlannerMessage) -> Result<u64, LinkError> {
        let seq = self.seq.peek();
        let bytes = msg.encode(&mut self.seq, &self.key)?;
        self.stream.write_all(&bytes)?;
        Ok(seq)
    }

    /// The next message from the robot, waiting at most `timeout` (`Ok(None)` on timeout).
    pub fn recv(&mut self, timeout: Duration) -> Result<Option<RobotMessage>, LinkError> {
        let deadline = Instant::now() + timeout;
        loop {
            if self.buf.len() >= HEADER_LEN {
                let mut header = [0u8; HEADER_LEN];
                header.copy_from_slice(&self.buf[..HEADER_LEN]);
                let len = frame_len_from_header(&header)?;
                if self.buf.len() >= len {
                    let frame: Vec<u8> = self.buf.drain(..len).collect();
                    let got = RobotMessage::decode(&frame, &self.key, &mut self.guard)?;
                    return Ok(Some(got.message));
                }
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(None);
            }
            self.stream.set_read_timeout(Some((deadline - now).max(Duration::from_millis(1))))?;
            let mut chunk = [0u8; 4096];
            match self.stream.read(&mut chunk) {
                Ok(0) => return Err(LinkError::Closed),
                Ok(n) => {
                    if self.buf.len() + n > 2 * MAX_FRAME_LEN {
                        return Err(LinkError::Frame(FrameError::Oversize { len: self.buf.len() + n, max: MAX_FRAME_LEN }));
                    }
                    self.buf.extend_from_slice(&chunk[..n]);
                }
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted) => {}
                Err(e) => return Err(e.into()),
            }
        }
    }

    fn keep_status(&mut self, s: Status) {
        if self.statuses.len() >= STATUS_BACKLOG {
            self.statuses.pop_front();
        }
        self.statuses.push_back(s);
    }

    /// Sends `msg` and waits for the acknowledgement of that frame (resending once after a
    /// `Replay` refusal that says our counter is behind; see the [module docs](self)).
    pub fn request(&mut self, msg: &PlannerMessage, timeout: Duration) -> Result<Ack, LinkError> {
        let ack = self.request_once(msg, timeout)?;
        if self.resync(&ack) { self.request_once(msg, timeout) } else { Ok(ack) }
    }

    fn request_once(&mut self, msg: &PlannerMessage, timeout: Duration) -> Result<Ack, LinkError> {
        let seq = self.send(msg)?;
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.recv(left)? {
                Some(RobotMessage::Ack(a)) if a.acked_seq == seq || a.acked_seq == 0 => return Ok(a),
                Some(RobotMessage::Status(s)) => self.keep_status(s),
                Some(_) => {}
                None => return Err(LinkError::Timeout(timeout)),
            }
        }
    }

    /// Moves the counter above the robot's last accepted number when `ack` refused ours as a
    /// replay; whether it moved.
    fn resync(&mut self, ack: &Ack) -> bool {
        match ack.result {
            // Above MAX_SEQUENCE the robot would refuse us anyway (SequenceAhead): no resend.
            AckResult::Refused(RefusalReason::Replay { last, got }) if got == ack.acked_seq && last >= got && last < MAX_SEQUENCE => {
                self.seq.resync_above(last)
            }
            _ => false,
        }
    }

    /// Sends a plan, stamped with the time it is sent; the robot's acknowledgement.
    pub fn send_plan(&mut self, plan: &Plan, timeout: Duration) -> Result<Ack, LinkError> {
        let mut plan = plan.clone();
        plan.created_unix_ms = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| u64::try_from(d.as_millis()).unwrap_or(u64::MAX));
        self.request(&PlannerMessage::Plan(plan), timeout)
    }

    /// Cancels a plan.
    pub fn cancel(&mut self, plan_id: PlanId, timeout: Duration) -> Result<Ack, LinkError> {
        self.request(&PlannerMessage::Cancel(Cancel { plan_id }), timeout)
    }

    /// Stops the robot.
    pub fn stop(&mut self, timeout: Duration) -> Result<Ack, LinkError> {
        self.request(&PlannerMessage::Stop(Stop {}), timeout)
    }

    /// Pings; the pong and the round-trip time. A refused ping is [`LinkError::Refused`] with
    /// the robot's reason (after one resend when the refusal was a replay of ours).
    pub fn ping(&mut self, nonce: u64, timeout: Duration) -> Result<(Pong, Duration), LinkError> {
        match self.ping_once(nonce, timeout)? {
            Ok(pong) => Ok(pong),
            Err(ack) if self.resync(&ack) => match self.ping_once(nonce, timeout)? {
                Ok(pong) => Ok(pong),
                Err(ack) => Err(refusal(&ack)),
            },
            Err(ack) => Err(refusal(&ack)),
        }
    }

    fn ping_once(&mut self, nonce: u64, timeout: Duration) -> Result<Result<(Pong, Duration), Ack>, LinkError> {
        let t0 = Instant::now();
        let seq = self.send(&PlannerMessage::Ping(Ping { nonce }))?;
        let deadline = t0 + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.recv(left)? {
                Some(RobotMessage::Pong(p)) if p.nonce == nonce => return Ok(Ok((p, t0.elapsed()))),
                Some(RobotMessage::Ack(a)) if a.acked_seq == seq || a.acked_seq == 0 => return Ok(Err(a)),
                Some(RobotMessage::Status(s)) => self.keep_status(s),
                Some(_) => {}
                None => return Err(LinkError::Timeout(timeout)),
            }
        }
    }

    /// The next status message (a kept one first).
    pub fn next_status(&mut self, timeout: Duration) -> Result<Status, LinkError> {
        if let Some(s) = self.statuses.pop_front() {
            return Ok(s);
        }
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.recv(left)? {
                Some(RobotMessage::Status(s)) => return Ok(s),
                Some(_) => {}
                None => return Err(LinkError::Timeout(timeout)),
            }
        }
    }
}
