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
//! Frames are read header-first with [`frame_len_from_header`] into a bounded buffer; a read
//! timeout never splits a frame.
//!
//! Plans come from JSON files ([`plan_file`]).

pub mod plan_file;

use std::collections::VecDeque;
use std::io::{ErrorKind, Read, Write};
use std::net::{TcpStream, ToSocketAddrs};
use std::path::Path;
use std::time::{Duration, Instant};

use shared_types::planner_to_robot::{Cancel, Ping, Plan, PlannerMessage, Stop};
use shared_types::names::PlanId;
use shared_types::robot_to_planner::{Ack, AckResult, Pong, RobotMessage, Status};
use shared_types::wire::{
    AuthKey, FrameError, HEADER_LEN, KeyError, MAX_FRAME_LEN, ReplayGuard, SenderId, SequenceCounter,
    frame_len_from_header,
};

/// Why a link operation failed.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// The key file could not be read.
    #[error("{}: cannot read the key file: {source}", path.display())]
    KeyFile {
        /// The file.
        path: std::path::PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// The key file does not hold a hex key.
    #[error("{}: not a valid key: {source}", path.display())]
    Key {
        /// The file.
        path: std::path::PathBuf,
        /// The error.
        source: KeyError,
    },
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
    /// A frame could not be encoded or the robot's frame could not be decoded.
    #[error("frame: {0}")]
    Frame(#[from] FrameError),
    /// The robot answered a request that has no acknowledgement of its own (a ping) with a
    /// refusal: its [`Ack`], with the reason.
    #[error("the robot refused the frame: {}", refusal(.0))]
    Refused(Ack),
}

fn refusal(ack: &Ack) -> String {
    match ack.result {
        AckResult::Refused(reason) => reason.to_string(),
        AckResult::Accepted => "accepted".to_string(),
    }
}

/// Reads a hex key file (whitespace ignored), as the robot's `network.key_file`.
pub fn load_key(path: &Path) -> Result<AuthKey, LinkError> {
    let text = std::fs::read_to_string(path).map_err(|source| LinkError::KeyFile { path: path.to_path_buf(), source })?;
    AuthKey::from_hex(&text).map_err(|source| LinkError::Key { path: path.to_path_buf(), source })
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
    /// Connects within `timeout`.
    pub fn connect(addr: &str, key: AuthKey, sender: SenderId, timeout: Duration) -> Result<Self, LinkError> {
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

    /// Sends `msg` and waits for the acknowledgement of that frame.
    pub fn request(&mut self, msg: &PlannerMessage, timeout: Duration) -> Result<Ack, LinkError> {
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

    /// Sends a plan; the robot's acknowledgement.
    pub fn send_plan(&mut self, plan: &Plan, timeout: Duration) -> Result<Ack, LinkError> {
        self.request(&PlannerMessage::Plan(plan.clone()), timeout)
    }

    /// Cancels a plan.
    pub fn cancel(&mut self, plan_id: PlanId, timeout: Duration) -> Result<Ack, LinkError> {
        self.request(&PlannerMessage::Cancel(Cancel { plan_id }), timeout)
    }

    /// Stops the robot.
    pub fn stop(&mut self, timeout: Duration) -> Result<Ack, LinkError> {
        self.request(&PlannerMessage::Stop(Stop {}), timeout)
    }

    /// Pings; the pong and the round-trip time. A robot that refuses the ping (a replayed or
    /// old sequence number, a bad tag) answers with an [`Ack`] instead: [`LinkError::Refused`].
    pub fn ping(&mut self, nonce: u64, timeout: Duration) -> Result<(Pong, Duration), LinkError> {
        let t0 = Instant::now();
        let seq = self.send(&PlannerMessage::Ping(Ping { nonce }))?;
        let deadline = t0 + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.recv(left)? {
                Some(RobotMessage::Pong(p)) if p.nonce == nonce => return Ok((p, t0.elapsed())),
                Some(RobotMessage::Ack(a)) if (a.acked_seq == seq || a.acked_seq == 0) && matches!(a.result, AckResult::Refused(_)) => return Err(LinkError::Refused(a)),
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
