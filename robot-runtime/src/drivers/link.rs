//! The hardware behind small traits, so drivers and simulators share one protocol code path
//! over real links and in-memory ones:
//!
//! | trait          | real                                   | in memory / test       |
//! |----------------|----------------------------------------|------------------------|
//! | [`CanBus`]     | [`SocketCanBus`] (socketcan 4, raw)    | [`MemCanHub`] endpoints |
//! | [`SerialLink`] | [`TtySerial`] (termios raw, any tty/pty); [`FdSerial`] (a pty master) | [`MemSerial`] pair |
//! | [`GaitLink`]   | [`UdpGaitLink`] (std UDP)              | loopback UDP            |
//!
//! Every `recv`/`read` takes a timeout (zero: do not wait) and returns `Ok(None)`/`Ok(0)` when
//! nothing arrived; an `Err` means the link is down (interface gone, bus off, port unplugged),
//! after which the driver reports the fault and calls `reopen` until it works again.
//! [`DryRun`] wraps any link: it logs what would be sent and never transmits.

use std::collections::VecDeque;
use std::net::{SocketAddr, UdpSocket};
use std::os::fd::{AsFd, OwnedFd};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use crate::codec::CanFrame;

/// A link is down or could not be opened.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{link}: {reason}")]
pub struct LinkError {
    /// Which link ("can0", "/dev/ttyACM0", "udp 192.168.123.161:8082").
    pub link: String,
    /// What happened.
    pub reason: String,
    /// True when the link is up but could not take the data now (a full transmit buffer):
    /// the data was dropped, the link need not be reopened.
    pub transient: bool,
}

impl LinkError {
    /// A link-down error.
    pub fn new(link: impl Into<String>, reason: impl std::fmt::Display) -> Self {
        Self { link: link.into(), reason: reason.to_string(), transient: false }
    }

    /// A transient error (data dropped, link still up).
    pub fn transient(link: impl Into<String>, reason: impl std::fmt::Display) -> Self {
        Self { link: link.into(), reason: reason.to_string(), transient: true }
    }
}

/// A CAN bus carrying classic standard-id frames.
pub trait CanBus: Send {
    /// Transmits a frame.
    fn send(&mut self, frame: &CanFrame) -> Result<(), LinkError>;
    /// The next received frame, waiting at most `timeout`.
    fn recv(&mut self, timeout: Duration) -> Result<Option<CanFrame>, LinkError>;
    /// Tries to reopen the link after an error.
    fn reopen(&mut self) -> Result<(), LinkError> {
        Ok(())
    }
}

impl CanBus for Box<dyn CanBus> {
    fn send(&mut self, frame: &CanFrame) -> Result<(), LinkError> {
        (**self).send(frame)
    }
    fn recv(&mut self, timeout: Duration) -> Result<Option<CanFrame>, LinkError> {
        (**self).recv(timeout)
    }
    fn reopen(&mut self) -> Result<(), LinkError> {
        (**self).reopen()
    }
}

/// A byte stream to a serial device.
pub trait SerialLink: Send {
    /// Writes all of `bytes`.
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), LinkError>;
    /// Reads what is available into `buf`, waiting at most `timeout` for the first byte;
    /// `Ok(0)` when nothing arrived.
    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, LinkError>;
    /// Tries to reopen the device after an error (a re-plugged USB port).
    fn reopen(&mut self) -> Result<(), LinkError> {
        Ok(())
    }
}

impl SerialLink for Box<dyn SerialLink> {
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), LinkError> {
        (**self).write_all(bytes)
    }
    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, LinkError> {
        (**self).read(buf, timeout)
    }
    fn reopen(&mut self) -> Result<(), LinkError> {
        (**self).reopen()
    }
}

/// A datagram link to a legged robot's high-level controller.
pub trait GaitLink: Send {
    /// Sends one packet.
    fn send(&mut self, packet: &[u8]) -> Result<(), LinkError>;
    /// Receives one packet into `buf`, waiting at most `timeout`; `Ok(None)` when none.
    fn recv(&mut self, buf: &mut [u8], timeout: Duration) -> Result<Option<usize>, LinkError>;
}

impl GaitLink for Box<dyn GaitLink> {
    fn send(&mut self, packet: &[u8]) -> Result<(), LinkError> {
        (**self).send(packet)
    }
    fn recv(&mut self, buf: &mut [u8], timeout: Duration) -> Result<Option<usize>, LinkError> {
        (**self).recv(buf, timeout)
    }
}

fn timespec(d: Duration) -> rustix::event::Timespec {
    rustix::event::Timespec { tv_sec: d.as_secs() as _, tv_nsec: d.subsec_nanos() as _ }
}

/// Waits until `fd` is readable or `timeout` passes; true when readable (or hung up, so the
/// following read reports the error).
fn wait_readable(fd: impl AsFd, timeout: Duration) -> std::io::Result<bool> {
    use rustix::event::{PollFd, PollFlags, poll};
    let mut fds = [PollFd::new(&fd, PollFlags::IN)];
    let n = poll(&mut fds, Some(&timespec(timeout))).map_err(std::io::Error::from)?;
    Ok(n > 0)
}

// ---------------------------------------------------------------- CAN

/// A receive filter on standard ids: a frame is taken when `id & mask == self.id & mask`
/// (SocketCAN's `can_filter`, applied in the kernel).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CanIdFilter {
    /// The id to match (11 bits).
    pub id: u16,
    /// Which id bits must match (0x7FF: exactly `id`).
    pub mask: u16,
}

impl CanIdFilter {
    /// Exactly `id`.
    pub const fn exact(id: u16) -> Self {
        Self { id, mask: 0x7FF }
    }
}

/// A SocketCAN raw socket on an interface (`can0`, `vcan0`), opened lazily and reopened after
/// errors. Error frames are enabled so bus-off is reported as the link being down.
///
/// With receive filters ([`SocketCanBus::with_filters`]) the kernel delivers only the ids the
/// owner decodes: another node flooding the bus with other ids then costs nothing and cannot
/// overflow the socket's receive queue (which would drop the feedback that matters).
pub struct SocketCanBus {
    iface: String,
    sock: Option<socketcan::CanSocket>,
    filters: Option<Vec<CanIdFilter>>,
}

impl std::fmt::Debug for SocketCanBus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "SocketCanBus({}, open: {})", self.iface, self.sock.is_some())
    }
}

impl SocketCanBus {
    /// A bus on `iface`; tries to open it now (a failure is retried by [`CanBus::reopen`]).
    pub fn new(iface: &str) -> Self {
        Self::with_filters(iface, None)
    }

    /// As [`SocketCanBus::new`], receiving only frames that match one of `filters` (None:
    /// every frame). The filters are installed again on every reopen.
    pub fn with_filters(iface: &str, filters: Option<Vec<CanIdFilter>>) -> Self {
        let mut b = Self { iface: iface.to_string(), sock: None, filters };
        if let Err(e) = b.reopen() {
            tracing::warn!(error = %e, "can: interface not available yet");
        }
        b
    }

    /// Opens `iface` now, failing if it does not exist.
    pub fn open(iface: &str) -> Result<Self, LinkError> {
        Self::open_filtered(iface, None)
    }

    /// Opens `iface` now with receive filters (see [`SocketCanBus::with_filters`]).
    pub fn open_filtered(iface: &str, filters: Option<Vec<CanIdFilter>>) -> Result<Self, LinkError> {
        let mut b = Self { iface: iface.to_string(), sock: None, filters };
        b.reopen()?;
        Ok(b)
    }

    fn down(&mut self, e: impl std::fmt::Display) -> LinkError {
        self.sock = None;
        LinkError::new(self.iface.clone(), e)
    }
}

impl CanBus for SocketCanBus {
    fn send(&mut self, frame: &CanFrame) -> Result<(), LinkError> {
        use socketcan::{EmbeddedFrame, Socket, StandardId};
        let Some(sock) = &self.sock else { return Err(LinkError::new(self.iface.clone(), "not open")) };
        let id = StandardId::new(frame.id()).ok_or_else(|| LinkError::new(self.iface.clone(), "bad id"))?;
        let f = socketcan::CanFrame::new(id, frame.data()).ok_or_else(|| LinkError::new(self.iface.clone(), "bad frame"))?;
        match sock.write_frame(&f) {
            Ok(()) => Ok(()),
            // A full transmit queue (no one acknowledging) is not a dead link by itself.
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => Err(LinkError::transient(self.iface.clone(), "tx queue full")),
            Err(e) => Err(self.down(e)),
        }
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<CanFrame>, LinkError> {
        use socketcan::{EmbeddedFrame, Id, Socket};
        let deadline = Instant::now() + timeout;
        loop {
            let Some(sock) = &self.sock else { return Err(LinkError::new(self.iface.clone(), "not open")) };
            let left = deadline.saturating_duration_since(Instant::now());
            match wait_readable(sock, left) {
                Ok(false) => return Ok(None),
                Ok(true) => {}
                Err(e) => return Err(self.down(e)),
            }
            let frame = match sock.read_frame() {
                Ok(f) => f,
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => return Ok(None),
                Err(e) => return Err(self.down(e)),
            };
            match frame {
                socketcan::CanFrame::Data(d) => {
                    if let Id::Standard(id) = d.id()
                        && let Ok(f) = CanFrame::new(id.as_raw(), d.data())
                    {
                        return Ok(Some(f));
                    }
                }
                socketcan::CanFrame::Remote(_) => {}
                socketcan::CanFrame::Error(e) => {
                    let err = e.into_error();
                    if err.causes().any(|c| matches!(c, socketcan::errors::ErrorCause::BusOff)) {
                        return Err(self.down("bus off"));
                    }
                    tracing::warn!(error = %err, "can: error frame");
                }
            }
            if Instant::now() >= deadline {
                return Ok(None);
            }
        }
    }

    fn reopen(&mut self) -> Result<(), LinkError> {
        use socketcan::{Socket, SocketOptions};
        let sock = socketcan::CanSocket::open(&self.iface).map_err(|e| LinkError::new(self.iface.clone(), e))?;
        sock.set_nonblocking(true).map_err(|e| LinkError::new(self.iface.clone(), e))?;
        sock.set_error_filter_accept_all().map_err(|e| LinkError::new(self.iface.clone(), e))?;
        if let Some(filters) = &self.filters {
            // Standard data frames only: the EFF and RTR flags are in the mask and must be 0.
            const FLAGS: u32 = socketcan::id::CAN_EFF_FLAG | socketcan::id::CAN_RTR_FLAG;
            let f: Vec<socketcan::CanFilter> =
                filters.iter().map(|f| socketcan::CanFilter::new(u32::from(f.id & 0x7FF), u32::from(f.mask & 0x7FF) | FLAGS)).collect();
            sock.set_filters(&f).map_err(|e| LinkError::new(self.iface.clone(), e))?;
        }
        self.sock = Some(sock);
        Ok(())
    }
}

#[derive(Debug, Default)]
struct HubState {
    queues: Vec<VecDeque<CanFrame>>,
    down: bool,
    dropped: u64,
}

/// An in-memory CAN bus: every frame sent by one endpoint is received by all the others, as on
/// a real bus. [`MemCanHub::set_down`] simulates an unplugged or bus-off interface.
#[derive(Debug, Clone, Default)]
pub struct MemCanHub {
    inner: Arc<(Mutex<HubState>, Condvar)>,
}

/// Frames each endpoint queues before the oldest is dropped (and counted).
pub const MEM_CAN_QUEUE_DEPTH: usize = 1024;

impl MemCanHub {
    /// A bus with no endpoints.
    pub fn new() -> Self {
        Self::default()
    }

    fn lock(&self) -> MutexGuard<'_, HubState> {
        self.inner.0.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// A new node on the bus.
    pub fn endpoint(&self) -> MemCanBus {
        let mut s = self.lock();
        s.queues.push(VecDeque::new());
        MemCanBus { hub: self.clone(), index: s.queues.len() - 1 }
    }

    /// Takes the bus down (every send and receive fails) or brings it back.
    pub fn set_down(&self, down: bool) {
        let mut s = self.lock();
        s.down = down;
        if down {
            for q in &mut s.queues {
                q.clear();
            }
        }
        self.inner.1.notify_all();
    }

    /// Frames dropped because an endpoint's queue was full.
    pub fn dropped(&self) -> u64 {
        self.lock().dropped
    }
}

/// One node of a [`MemCanHub`].
#[derive(Debug)]
pub struct MemCanBus {
    hub: MemCanHub,
    index: usize,
}

impl CanBus for MemCanBus {
    fn send(&mut self, frame: &CanFrame) -> Result<(), LinkError> {
        let mut s = self.hub.lock();
        if s.down {
            return Err(LinkError::new("memcan", "bus down"));
        }
        let mut dropped = 0;
        for (i, q) in s.queues.iter_mut().enumerate() {
            if i != self.index {
                if q.len() >= MEM_CAN_QUEUE_DEPTH {
                    q.pop_front();
                    dropped += 1;
                }
                q.push_back(*frame);
            }
        }
        s.dropped += dropped;
        self.hub.inner.1.notify_all();
        Ok(())
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<CanFrame>, LinkError> {
        let deadline = Instant::now() + timeout;
        let mut s = self.hub.lock();
        loop {
            if s.down {
                return Err(LinkError::new("memcan", "bus down"));
            }
            if let Some(f) = s.queues.get_mut(self.index).and_then(|q| q.pop_front()) {
                return Ok(Some(f));
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(None);
            }
            s = self.hub.inner.1.wait_timeout(s, left).map(|(g, _)| g).unwrap_or_else(|p| p.into_inner().0);
        }
    }

    fn reopen(&mut self) -> Result<(), LinkError> {
        if self.hub.lock().down { Err(LinkError::new("memcan", "bus down")) } else { Ok(()) }
    }
}

// ---------------------------------------------------------------- serial

fn fd_read(fd: &OwnedFd, name: &str, buf: &mut [u8], timeout: Duration) -> Result<usize, LinkError> {
    match wait_readable(fd, timeout) {
        Ok(false) => return Ok(0),
        Ok(true) => {}
        Err(e) => return Err(LinkError::new(name, e)),
    }
    match rustix::io::read(fd, buf) {
        Ok(0) => Err(LinkError::new(name, "end of file (device gone)")),
        Ok(n) => Ok(n),
        Err(rustix::io::Errno::AGAIN) => Ok(0),
        Err(e) => Err(LinkError::new(name, e)),
    }
}

fn fd_write_all(fd: &OwnedFd, name: &str, mut bytes: &[u8]) -> Result<(), LinkError> {
    let deadline = Instant::now() + Duration::from_millis(5);
    while !bytes.is_empty() {
        match rustix::io::write(fd, bytes) {
            Ok(n) => bytes = &bytes[n..],
            Err(rustix::io::Errno::AGAIN) if Instant::now() < deadline => std::thread::sleep(Duration::from_micros(200)),
            // The peer is not reading: drop the rest rather than block the control loop.
            Err(rustix::io::Errno::AGAIN) => return Err(LinkError::transient(name, "transmit buffer full")),
            Err(e) => return Err(LinkError::new(name, e)),
        }
    }
    Ok(())
}

/// A serial device (USB CDC-ACM, UART, or a pseudo-terminal's slave side), raw mode at the
/// configured baud rate, opened lazily and reopened after errors.
#[derive(Debug)]
pub struct TtySerial {
    path: PathBuf,
    baud: u32,
    fd: Option<OwnedFd>,
    name: String,
}

impl TtySerial {
    /// A port on `path`; tries to open it now (a failure is retried by [`SerialLink::reopen`]).
    pub fn new(path: &Path, baud: u32) -> Self {
        let mut s = Self { path: path.to_path_buf(), baud, fd: None, name: path.display().to_string() };
        if let Err(e) = s.reopen() {
            tracing::warn!(error = %e, "serial: port not available yet");
        }
        s
    }

    fn down(&mut self, e: LinkError) -> LinkError {
        self.fd = None;
        e
    }
}

/// Puts a terminal into raw mode (no echo, no line editing, no CR/LF translation) at `baud`.
pub fn make_raw(fd: impl AsFd, baud: u32) -> std::io::Result<()> {
    use rustix::termios::{OptionalActions, tcgetattr, tcsetattr};
    let mut t = tcgetattr(&fd)?;
    t.make_raw();
    t.set_speed(baud)?;
    tcsetattr(&fd, OptionalActions::Now, &t)?;
    Ok(())
}

impl SerialLink for TtySerial {
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), LinkError> {
        let Some(fd) = &self.fd else { return Err(LinkError::new(self.name.clone(), "not open")) };
        match fd_write_all(fd, &self.name, bytes) {
            Err(e) if !e.transient => Err(self.down(e)),
            other => other,
        }
    }

    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, LinkError> {
        let Some(fd) = &self.fd else { return Err(LinkError::new(self.name.clone(), "not open")) };
        fd_read(fd, &self.name, buf, timeout).map_err(|e| self.down(e))
    }

    fn reopen(&mut self) -> Result<(), LinkError> {
        use rustix::fs::{Mode, OFlags, open};
        let fd = open(&self.path, OFlags::RDWR | OFlags::NOCTTY | OFlags::NONBLOCK | OFlags::CLOEXEC, Mode::empty())
            .map_err(|e| LinkError::new(self.name.clone(), e))?;
        make_raw(&fd, self.baud).map_err(|e| LinkError::new(self.name.clone(), e))?;
        self.fd = Some(fd);
        Ok(())
    }
}

/// A serial link over an already open descriptor (the simulator's pty master).
#[derive(Debug)]
pub struct FdSerial {
    fd: OwnedFd,
    name: String,
}

impl FdSerial {
    /// Wraps `fd` (set non-blocking by the caller or not; reads wait with poll first).
    pub fn new(fd: OwnedFd, name: impl Into<String>) -> Self {
        Self { fd, name: name.into() }
    }
}

impl SerialLink for FdSerial {
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), LinkError> {
        fd_write_all(&self.fd, &self.name, bytes)
    }
    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, LinkError> {
        fd_read(&self.fd, &self.name, buf, timeout)
    }
}

/// A pseudo-terminal: the master as a [`FdSerial`] for the simulator, and the path of the
/// slave (`/dev/pts/N`) for the driver. The slave is opened once in raw mode and held open so
/// the master keeps working while no driver is attached.
#[derive(Debug)]
pub struct Pty {
    /// The master side.
    pub master: FdSerial,
    /// The slave's path.
    pub slave_path: PathBuf,
    _slave: OwnedFd,
}

impl Pty {
    /// Opens a new pseudo-terminal pair.
    pub fn open() -> Result<Self, LinkError> {
        use rustix::fs::{Mode, OFlags, open};
        use rustix::pty::{OpenptFlags, grantpt, openpt, ptsname, unlockpt};
        let err = |e: rustix::io::Errno| LinkError::new("pty", e);
        let master = openpt(OpenptFlags::RDWR | OpenptFlags::NOCTTY | OpenptFlags::CLOEXEC).map_err(err)?;
        grantpt(&master).map_err(err)?;
        unlockpt(&master).map_err(err)?;
        let name = ptsname(&master, Vec::new()).map_err(err)?;
        let slave_path = PathBuf::from(name.to_string_lossy().into_owned());
        let slave = open(&slave_path, OFlags::RDWR | OFlags::NOCTTY | OFlags::CLOEXEC, Mode::empty()).map_err(err)?;
        make_raw(&slave, 115_200).map_err(|e| LinkError::new("pty", e))?;
        Ok(Self { master: FdSerial::new(master, "pty master"), slave_path, _slave: slave })
    }
}

#[derive(Debug, Default)]
struct Pipe {
    bytes: VecDeque<u8>,
    closed: bool,
}

/// One end of an in-memory serial cable ([`MemSerial::pair`]).
#[derive(Debug)]
pub struct MemSerial {
    rx: PipeRef,
    tx: PipeRef,
}

impl MemSerial {
    /// Both ends of a cable.
    pub fn pair() -> (MemSerial, MemSerial) {
        let a = Arc::new((Mutex::new(Pipe::default()), Condvar::new()));
        let b = Arc::new((Mutex::new(Pipe::default()), Condvar::new()));
        (MemSerial { rx: a.clone(), tx: b.clone() }, MemSerial { rx: b, tx: a })
    }

    /// A handle that unplugs and re-plugs this cable from elsewhere (fault injection).
    pub fn plug(&self) -> MemSerialPlug {
        MemSerialPlug { pipes: [Arc::clone(&self.rx), Arc::clone(&self.tx)] }
    }

    /// Unplugs (or re-plugs) the cable: both ends fail while unplugged.
    pub fn set_unplugged(&self, unplugged: bool) {
        self.plug().set_unplugged(unplugged);
    }
}

type PipeRef = Arc<(Mutex<Pipe>, Condvar)>;

/// Unplugs and re-plugs a [`MemSerial`] cable.
#[derive(Debug, Clone)]
pub struct MemSerialPlug {
    pipes: [PipeRef; 2],
}

impl MemSerialPlug {
    /// Unplugs (or re-plugs) the cable: both ends fail while unplugged.
    pub fn set_unplugged(&self, unplugged: bool) {
        for p in &self.pipes {
            let mut g = p.0.lock().unwrap_or_else(|e| e.into_inner());
            g.closed = unplugged;
            g.bytes.clear();
            p.1.notify_all();
        }
    }
}

impl SerialLink for MemSerial {
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), LinkError> {
        let mut g = self.tx.0.lock().unwrap_or_else(|e| e.into_inner());
        if g.closed {
            return Err(LinkError::new("memserial", "unplugged"));
        }
        g.bytes.extend(bytes);
        self.tx.1.notify_all();
        Ok(())
    }

    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, LinkError> {
        let deadline = Instant::now() + timeout;
        let mut g = self.rx.0.lock().unwrap_or_else(|e| e.into_inner());
        loop {
            if g.closed {
                return Err(LinkError::new("memserial", "unplugged"));
            }
            if !g.bytes.is_empty() {
                let n = buf.len().min(g.bytes.len());
                for (i, b) in g.bytes.drain(..n).enumerate() {
                    buf[i] = b;
                }
                return Ok(n);
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(0);
            }
            g = self.rx.1.wait_timeout(g, left).map(|(g, _)| g).unwrap_or_else(|p| p.into_inner().0);
        }
    }

    fn reopen(&mut self) -> Result<(), LinkError> {
        let closed = self.rx.0.lock().unwrap_or_else(|e| e.into_inner()).closed;
        if closed { Err(LinkError::new("memserial", "unplugged")) } else { Ok(()) }
    }
}

// ---------------------------------------------------------------- UDP

/// A UDP socket bound to a local address, sending to the robot's address and accepting
/// packets from it only.
#[derive(Debug)]
pub struct UdpGaitLink {
    sock: UdpSocket,
    peer: SocketAddr,
    name: String,
}

impl UdpGaitLink {
    /// Binds `local` and talks to `peer`.
    pub fn bind(local: SocketAddr, peer: SocketAddr) -> Result<Self, LinkError> {
        let name = format!("udp {peer}");
        let sock = UdpSocket::bind(local).map_err(|e| LinkError::new(name.clone(), format!("bind {local}: {e}")))?;
        sock.set_nonblocking(true).map_err(|e| LinkError::new(name.clone(), e))?;
        Ok(Self { sock, peer, name })
    }

    /// The bound local address.
    pub fn local_addr(&self) -> Option<SocketAddr> {
        self.sock.local_addr().ok()
    }
}

impl GaitLink for UdpGaitLink {
    fn send(&mut self, packet: &[u8]) -> Result<(), LinkError> {
        match self.sock.send_to(packet, self.peer) {
            Ok(_) => Ok(()),
            // No route / refused are transient on UDP: report, the driver keeps trying.
            Err(e) => Err(LinkError::new(self.name.clone(), e)),
        }
    }

    fn recv(&mut self, buf: &mut [u8], timeout: Duration) -> Result<Option<usize>, LinkError> {
        let deadline = Instant::now() + timeout;
        loop {
            match self.sock.recv_from(buf) {
                Ok((n, from)) if from == self.peer => return Ok(Some(n)),
                Ok(_) => {} // another sender: ignore
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                    let left = deadline.saturating_duration_since(Instant::now());
                    if left.is_zero() {
                        return Ok(None);
                    }
                    if !wait_readable(&self.sock, left).map_err(|e| LinkError::new(self.name.clone(), e))? {
                        return Ok(None);
                    }
                }
                // ECONNREFUSED from an earlier send's ICMP: the robot is not there (yet).
                Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => return Ok(None),
                Err(e) => return Err(LinkError::new(self.name.clone(), e)),
            }
        }
    }
}

// ---------------------------------------------------------------- dry run

/// Decodes and logs, never transmits: wraps a link and swallows everything sent through it
/// (counted), while receiving normally.
#[derive(Debug)]
pub struct DryRun<L> {
    inner: L,
    /// Transmissions suppressed.
    pub suppressed: u64,
}

impl<L> DryRun<L> {
    /// Wraps `inner`.
    pub fn new(inner: L) -> Self {
        Self { inner, suppressed: 0 }
    }
}

impl<L: CanBus> CanBus for DryRun<L> {
    fn send(&mut self, frame: &CanFrame) -> Result<(), LinkError> {
        self.suppressed += 1;
        tracing::info!(frame = %frame, "dry run: not sent");
        Ok(())
    }
    fn recv(&mut self, timeout: Duration) -> Result<Option<CanFrame>, LinkError> {
        self.inner.recv(timeout)
    }
    fn reopen(&mut self) -> Result<(), LinkError> {
        self.inner.reopen()
    }
}

impl<L: SerialLink> SerialLink for DryRun<L> {
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), LinkError> {
        self.suppressed += 1;
        tracing::info!(line = %String::from_utf8_lossy(bytes).trim_end(), "dry run: not sent");
        Ok(())
    }
    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, LinkError> {
        self.inner.read(buf, timeout)
    }
    fn reopen(&mut self) -> Result<(), LinkError> {
        self.inner.reopen()
    }
}

impl<L: GaitLink> GaitLink for DryRun<L> {
    fn send(&mut self, packet: &[u8]) -> Result<(), LinkError> {
        self.suppressed += 1;
        tracing::debug!(len = packet.len(), "dry run: packet not sent");
        Ok(())
    }
    fn recv(&mut self, buf: &mut [u8], timeout: Duration) -> Result<Option<usize>, LinkError> {
        self.inner.recv(buf, timeout)
    }
}

/// `bus`, wrapped in [`DryRun`] when `dry_run`.
pub fn maybe_dry_can<L: CanBus + 'static>(bus: L, dry_run: bool) -> Box<dyn CanBus> {
    if dry_run { Box::new(DryRun::new(bus)) } else { Box::new(bus) }
}

/// `port`, wrapped in [`DryRun`] when `dry_run`.
pub fn maybe_dry_serial<L: SerialLink + 'static>(port: L, dry_run: bool) -> Box<dyn SerialLink> {
    if dry_run { Box::new(DryRun::new(port)) } else { Box::new(port) }
}

/// `link`, wrapped in [`DryRun`] when `dry_run`.
pub fn maybe_dry_gait(link: Box<dyn GaitLink>, dry_run: bool) -> Box<dyn GaitLink> {
    if dry_run { Box::new(DryRun::new(link)) } else { link }
}

/// Splits a byte stream into lines ending at `\r`, `\n` or `!` (the ODrive's terminators);
/// empty lines are reported as empty strings (the protocol answers them).
#[derive(Debug, Default)]
pub struct LineSplitter {
    buf: Vec<u8>,
    /// Bytes dropped because a line grew beyond the limit.
    pub overflow: u64,
}

impl LineSplitter {
    /// Longest line kept.
    pub const MAX: usize = 256;

    /// Feeds bytes; calls `on_line` for each complete line (without its terminator).
    /// A `\r\n` pair yields one line and then an empty one, as the ODrive sees it.
    pub fn feed(&mut self, bytes: &[u8], mut on_line: impl FnMut(&str)) {
        for &b in bytes {
            if b == b'\r' || b == b'\n' || b == b'!' {
                let line = String::from_utf8_lossy(&self.buf).into_owned();
                self.buf.clear();
                on_line(&line);
            } else if self.buf.len() < Self::MAX {
                self.buf.push(b);
            } else {
                self.overflow += 1;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mem_can_hub_broadcasts_and_goes_down() {
        let hub = MemCanHub::new();
        let (mut a, mut b, mut c) = (hub.endpoint(), hub.endpoint(), hub.endpoint());
        let f = CanFrame::new(0x111, &[1, 2]).unwrap();
        a.send(&f).unwrap();
        assert_eq!(b.recv(Duration::ZERO).unwrap(), Some(f));
        assert_eq!(c.recv(Duration::ZERO).unwrap(), Some(f));
        assert_eq!(a.recv(Duration::from_millis(5)).unwrap(), None);
        hub.set_down(true);
        assert!(a.send(&f).is_err());
        assert!(b.recv(Duration::ZERO).is_err());
        hub.set_down(false);
        assert!(b.reopen().is_ok());
    }

    #[test]
    fn pty_carries_bytes_both_ways() {
        let mut pty = match Pty::open() {
            Ok(p) => p,
            Err(e) => {
                println!("SKIPPED: no pseudo-terminals here ({e})");
                return;
            }
        };
        let mut port = TtySerial::new(&pty.slave_path, 115_200);
        port.write_all(b"f 0\n").unwrap();
        let mut buf = [0u8; 64];
        let n = pty.master.read(&mut buf, Duration::from_secs(2)).unwrap();
        assert_eq!(&buf[..n], b"f 0\n");
        pty.master.write_all(b"1.0 2.0\r\n").unwrap();
        let n = port.read(&mut buf, Duration::from_secs(2)).unwrap();
        assert_eq!(&buf[..n], b"1.0 2.0\r\n");
    }

    #[test]
    fn line_splitter_sees_the_empty_line_of_crlf() {
        let mut s = LineSplitter::default();
        let mut lines = Vec::new();
        s.feed(b"f 0\r\nv 0 1", |l| lines.push(l.to_string()));
        s.feed(b"\n", |l| lines.push(l.to_string()));
        assert_eq!(lines, vec!["f 0", "", "v 0 1"]);
    }

    #[test]
    fn mem_serial_unplug() {
        let (mut a, mut b) = MemSerial::pair();
        a.write_all(b"x").unwrap();
        let mut buf = [0u8; 4];
        assert_eq!(b.read(&mut buf, Duration::ZERO).unwrap(), 1);
        a.set_unplugged(true);
        assert!(b.read(&mut buf, Duration::ZERO).is_err());
        assert!(a.write_all(b"x").is_err());
        a.set_unplugged(false);
        assert!(b.reopen().is_ok());
    }
}
