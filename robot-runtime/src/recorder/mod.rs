//! The robot's recorder (`dtn-robot record`, and `dtn-robot up --record DIR`): the IPC services
//! written to an MCAP file as ROS 2 messages that Foxglove, Rerun and the ROS 2 tools open.
//!
//! In: the robot file (its name goes into the file's metadata), the IPC settings, a target (one
//! file, or a folder of files rotated by size), an optional duration, the stop flag (SIGINT /
//! SIGTERM). Out: the file(s) and a [`RecordSummary`].
//!
//! | IPC service           | topic                         | type                                  | frame             |
//! |-----------------------|-------------------------------|---------------------------------------|-------------------|
//! | `dtn/plan`            | `/dreamtonav/plan`            | `nav_msgs/msg/Path`                   | `map`             |
//! | `dtn/cmd`             | `/cmd_vel`                    | `geometry_msgs/msg/TwistStamped`      | `base_link`       |
//! | `dtn/odom`            | `/odom`                       | `nav_msgs/msg/Odometry`               | `odom` → `base_link` |
//! | `dtn/odom`            | `/tf`                         | `tf2_msgs/msg/TFMessage`              | `odom` → `base_link` |
//! | `dtn/pose`            | `/dreamtonav/external_pose`   | `nav_msgs/msg/Odometry`               | `map` → `base_link` |
//! | `dtn/driver_status`   | `/dreamtonav/driver_status`   | `dreamtonav_msgs/msg/DriverStatus`    | `base_link`       |
//! | `dtn/follower_status` | `/dreamtonav/follower_status` | `dreamtonav_msgs/msg/FollowerStatus`  | `map`             |
//!
//! Frames per REP-105 ([`convert`]). Times: a message's header stamp and MCAP `publish_time`
//! are the sample's own monotonic stamp moved to Unix time (one clock offset read at start,
//! kept in the file's `dreamtonav` metadata); `log_time` is when the recorder read it.
//!
//! **Zero-copy, bounded.** The IPC thread reads through [`Tap`]s — no event listener, so a
//! publisher's `notify` wakes no one more — polling every [`poll_period`]; each sample is
//! borrowed in shared memory, encoded to CDR and released. The encoded message goes over a
//! queue of [`QUEUE_DEPTH`] to the writer thread (a full queue drops the message and counts it:
//! a slow disk never stalls the reads); IPC queue overflows show as `lost`.
//!
//! **A file that survives.** The writer is chunked ([`CHUNK_BYTES`]) and closes the current
//! chunk and flushes it to the file every [`FLUSH_PERIOD`], so a `kill -9` loses at most that
//! much: the file then has no summary and no footer, and a streaming reader (Python
//! `mcap.stream_reader`, `mcap recover`) reads every closed chunk. On SIGINT / SIGTERM, at the
//! end of `--duration`, and at each rotation the file is finished: summary (schemas, channels,
//! statistics, chunk indexes) and footer. Memory: one chunk, the queue, and one chunk index per
//! flushed chunk (about 100 bytes a second; a rotation starts afresh).
//!
//! **Rotation** (`--dir DIR --max-mb N`): files are named by their start time in UTC,
//! `DIR/<robot>-YYYYMMDDTHHMMSSZ.mcap`; once a file's messages reach about N MB it is finished
//! and the next one begins.

pub mod convert;

use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError};
use std::time::{Duration, Instant};

use hw_config::RobotConfig;
use mcap::records::MessageHeader;
use shared_types::ipc::{DriverStatus, FollowerStatus, Odometry, PlanBuffer, VelocityCommand};
use shared_types::ros2;

use crate::clock::monotonic_now_ns;
use crate::ipc::{IpcContext, IpcError, IpcSettings, Tap, Topic, TopicCounters};
use convert::WallClock;

/// Encoded messages waiting for the writer, at most.
pub const QUEUE_DEPTH: usize = 4096;
/// Target size of a chunk, bytes.
pub const CHUNK_BYTES: u64 = 256 * 1024;
/// Longest time a message waits in an open chunk before it is on disk.
pub const FLUSH_PERIOD: Duration = Duration::from_secs(1);

/// The recorded channels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Channel {
    /// `/dreamtonav/plan`.
    Plan,
    /// `/cmd_vel`.
    CmdVel,
    /// `/odom`.
    Odom,
    /// `/tf`.
    Tf,
    /// `/dreamtonav/external_pose`.
    ExternalPose,
    /// `/dreamtonav/driver_status`.
    DriverStatus,
    /// `/dreamtonav/follower_status`.
    FollowerStatus,
}

impl Channel {
    /// Every channel.
    pub const ALL: [Channel; 7] = [Channel::Plan, Channel::CmdVel, Channel::Odom, Channel::Tf, Channel::ExternalPose, Channel::DriverStatus, Channel::FollowerStatus];

    /// The topic.
    pub fn topic(self) -> &'static str {
        match self {
            Channel::Plan => "/dreamtonav/plan",
            Channel::CmdVel => "/cmd_vel",
            Channel::Odom => "/odom",
            Channel::Tf => "/tf",
            Channel::ExternalPose => "/dreamtonav/external_pose",
            Channel::DriverStatus => "/dreamtonav/driver_status",
            Channel::FollowerStatus => "/dreamtonav/follower_status",
        }
    }

    /// The ROS 2 type.
    pub fn type_name(self) -> &'static str {
        match self {
            Channel::Plan => "nav_msgs/msg/Path",
            Channel::CmdVel => "geometry_msgs/msg/TwistStamped",
            Channel::Odom | Channel::ExternalPose => "nav_msgs/msg/Odometry",
            Channel::Tf => "tf2_msgs/msg/TFMessage",
            Channel::DriverStatus => "dreamtonav_msgs/msg/DriverStatus",
            Channel::FollowerStatus => "dreamtonav_msgs/msg/FollowerStatus",
        }
    }
}

/// Where the recording goes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Target {
    /// One file.
    File(PathBuf),
    /// Files in a folder, named by start time, rotated at `max_bytes` when given.
    Dir {
        /// The folder (created if missing).
        dir: PathBuf,
        /// Rotate once a file holds about this many bytes of messages.
        max_bytes: Option<u64>,
    },
}

/// What `record` needs.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordOptions {
    /// Where.
    pub target: Target,
    /// Stop after this long (else at SIGINT / SIGTERM).
    pub duration: Option<Duration>,
}

/// What was recorded.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct RecordSummary {
    /// The files, in order.
    pub files: Vec<PathBuf>,
    /// Messages written, per topic.
    pub messages: BTreeMap<&'static str, u64>,
    /// Messages dropped because the writer's queue was full.
    pub dropped: u64,
    /// Samples lost on IPC (queue overflow: gaps in the sequence numbers), all services.
    pub lost: u64,
}

impl RecordSummary {
    /// One line per file and the totals.
    pub fn render(&self) -> String {
        let mut s = String::new();
        for f in &self.files {
            s.push_str(&format!("recorded {}\n", f.display()));
        }
        let total: u64 = self.messages.values().sum();
        let per: Vec<String> = self.messages.iter().map(|(t, n)| format!("{t} {n}")).collect();
        s.push_str(&format!("{total} messages ({}); {} dropped (writer queue full), {} lost on IPC\n", per.join(", "), self.dropped, self.lost));
        s
    }
}

/// Why the recording failed.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// IPC failed.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// A file could not be created or written.
    #[error("{path}: {message}", path = path.display())]
    File {
        /// The file or folder.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// A message could not be encoded.
    #[error(transparent)]
    Encode(#[from] ros2::EncodeError),
    /// The writer thread could not be started or ended abnormally.
    #[error("recorder writer thread: {0}")]
    Writer(String),
}

/// How often the IPC thread reads the taps: often enough that the smallest subscriber queue
/// (`dtn/cmd`, 4 deep, one command per follower period) cannot fill between two reads —
/// 1.5 follower periods — and at most 10 ms, at least 1 ms.
pub fn poll_period(follower_rate_hz: f64) -> Duration {
    let s = 1.5 / follower_rate_hz.max(1.0);
    Duration::from_secs_f64(s.clamp(0.001, 0.010))
}

/// `<robot>-YYYYMMDDTHHMMSSZ.mcap` for a Unix time, s (UTC, proleptic Gregorian).
pub fn file_name(robot: &str, unix_s: u64) -> String {
    let days = (unix_s / 86_400) as i64;
    let secs = unix_s % 86_400;
    // Howard Hinnant's civil_from_days.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{robot}-{y:04}{m:02}{d:02}T{:02}{:02}{:02}Z.mcap", secs / 3600, secs / 60 % 60, secs % 60)
}

struct Encoded {
    channel: Channel,
    log_ns: u64,
    publish_ns: u64,
    data: Vec<u8>,
}

/// One open MCAP file.
struct McapFile {
    w: mcap::Writer<BufWriter<std::fs::File>>,
    path: PathBuf,
    ids: BTreeMap<Channel, u16>,
    sequence: u32,
    bytes: u64,
}

impl McapFile {
    fn create(path: &Path, robot: &RobotConfig, settings: &IpcSettings, clock: &WallClock) -> Result<Self, RecordError> {
        let err = |e: &dyn std::fmt::Display| RecordError::File { path: path.to_path_buf(), message: e.to_string() };
        let file = std::fs::File::create(path).map_err(|e| err(&format!("cannot create the recording: {e}")))?;
        let mut w = mcap::WriteOptions::new()
            .compression(None)
            .profile("ros2")
            .library(concat!("dtn-robot ", env!("CARGO_PKG_VERSION")))
            .chunk_size(Some(CHUNK_BYTES))
            .create(BufWriter::new(file))
            .map_err(|e| err(&e))?;
        let mut ids = BTreeMap::new();
        let mut schemas: BTreeMap<&str, u16> = BTreeMap::new();
        for ch in Channel::ALL {
            let ty = ch.type_name();
            let schema_id = match schemas.get(ty) {
                Some(&id) => id,
                None => {
                    let text = ros2::schema_text(ty).ok_or_else(|| err(&format!("no schema for {ty}")))?;
                    let id = w.add_schema(ty, "ros2msg", text.as_bytes()).map_err(|e| err(&e))?;
                    schemas.insert(ty, id);
                    id
                }
            };
            let id = w.add_channel(schema_id, ch.topic(), "cdr", &BTreeMap::new()).map_err(|e| err(&e))?;
            ids.insert(ch, id);
        }
        let metadata = BTreeMap::from([
            ("robot".to_string(), robot.name.to_string()),
            ("kind".to_string(), robot.kind.as_str().to_string()),
            ("robot_file".to_string(), robot.source.display().to_string()),
            ("ipc_root".to_string(), settings.root.clone()),
            ("frames".to_string(), "REP-105: map = the plan frame, odom = the driver's odometry frame, base_link = the body".to_string()),
            ("unix_minus_monotonic_ns".to_string(), clock.offset_ns.to_string()),
        ]);
        w.write_metadata(&mcap::records::Metadata { name: "dreamtonav".into(), metadata }).map_err(|e| err(&e))?;
        // Schemas, channels and metadata on disk at once: a file killed before its first
        // message still opens.
        w.flush().map_err(|e| err(&e))?;
        Ok(Self { w, path: path.to_path_buf(), ids, sequence: 0, bytes: 0 })
    }

    fn err(&self, e: impl std::fmt::Display) -> RecordError {
        RecordError::File { path: self.path.clone(), message: e.to_string() }
    }

    fn write(&mut self, m: &Encoded) -> Result<(), RecordError> {
        let Some(&channel_id) = self.ids.get(&m.channel) else { return Err(self.err(format!("no channel for {}", m.channel.topic()))) };
        self.sequence = self.sequence.wrapping_add(1);
        let header = MessageHeader { channel_id, sequence: self.sequence, log_time: m.log_ns, publish_time: m.publish_ns };
        self.w.write_to_known_channel(&header, &m.data).map_err(|e| self.err(e))?;
        // The message record: opcode, length, channel id, sequence, two times, the data.
        self.bytes += 31 + m.data.len() as u64;
        Ok(())
    }

    fn flush(&mut self) -> Result<(), RecordError> {
        self.w.flush().map_err(|e| self.err(e))
    }

    fn finish(mut self) -> Result<PathBuf, RecordError> {
        self.w.finish().map_err(|e| self.err(e))?;
        Ok(self.path)
    }
}

/// The writer thread's state: the open file and what opens the next.
struct Sink {
    target: Target,
    robot: RobotConfig,
    settings: IpcSettings,
    clock: WallClock,
    current: Option<McapFile>,
    files: Vec<PathBuf>,
    counts: BTreeMap<&'static str, u64>,
}

impl Sink {
    fn next_path(&self) -> PathBuf {
        match &self.target {
            Target::File(p) => p.clone(),
            Target::Dir { dir, .. } => {
                let unix_s = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
                let name = file_name(self.robot.name.as_str(), unix_s);
                let mut p = dir.join(&name);
                let mut k = 1;
                while p.exists() || self.files.contains(&p) {
                    p = dir.join(name.replace(".mcap", &format!("-{k}.mcap")));
                    k += 1;
                }
                p
            }
        }
    }

    fn open(&mut self) -> Result<(), RecordError> {
        let path = self.next_path();
        let f = McapFile::create(&path, &self.robot, &self.settings, &self.clock)?;
        tracing::info!(file = %path.display(), "recorder: writing");
        self.files.push(path);
        self.current = Some(f);
        Ok(())
    }

    fn write(&mut self, m: &Encoded) -> Result<(), RecordError> {
        if self.current.is_none() {
            self.open()?;
        }
        if let Some(f) = self.current.as_mut() {
            f.write(m)?;
            *self.counts.entry(m.channel.topic()).or_default() += 1;
            if let Target::Dir { max_bytes: Some(max), .. } = self.target
                && f.bytes >= max
                && let Some(full) = self.current.take()
            {
                let done = full.finish()?;
                tracing::info!(file = %done.display(), "recorder: file full, rotating");
                self.open()?;
            }
        }
        Ok(())
    }

    fn flush(&mut self) -> Result<(), RecordError> {
        self.current.as_mut().map_or(Ok(()), McapFile::flush)
    }

    fn finish(&mut self) -> Result<(), RecordError> {
        if let Some(f) = self.current.take() {
            f.finish()?;
        }
        Ok(())
    }
}

fn writer_loop(mut sink: Sink, rx: &Receiver<Encoded>) -> Result<Sink, RecordError> {
    sink.open()?;
    let mut last_flush = Instant::now();
    loop {
        match rx.recv_timeout(FLUSH_PERIOD / 4) {
            Ok(m) => sink.write(&m)?,
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => break,
        }
        if last_flush.elapsed() >= FLUSH_PERIOD {
            sink.flush()?;
            last_flush = Instant::now();
        }
    }
    sink.finish()?;
    Ok(sink)
}

/// The taps and the encoder on the IPC thread.
struct Taps {
    plan: Tap<PlanBuffer>,
    cmd: Tap<VelocityCommand>,
    odom: Tap<Odometry>,
    pose: Tap<Odometry>,
    driver: Tap<DriverStatus>,
    follower: Tap<FollowerStatus>,
}

impl Taps {
    fn open(ctx: &IpcContext) -> Result<Self, IpcError> {
        Ok(Self {
            plan: ctx.tap(Topic::Plan)?,
            cmd: ctx.tap(Topic::Cmd)?,
            odom: ctx.tap(Topic::Odom)?,
            pose: ctx.tap(Topic::Pose)?,
            driver: ctx.tap(Topic::DriverStatus)?,
            follower: ctx.tap(Topic::FollowerStatus)?,
        })
    }

    fn lost(&self) -> u64 {
        let c: [TopicCounters; 6] = [self.plan.counters(), self.cmd.counters(), self.odom.counters(), self.pose.counters(), self.driver.counters(), self.follower.counters()];
        c.iter().map(|c| c.lost).sum()
    }

    /// Reads every tap once; each sample is encoded in place and queued.
    fn poll(&mut self, clock: &WallClock, tx: &SyncSender<Encoded>, dropped: &mut u64) -> Result<(), RecordError> {
        let log_ns = clock.unix_ns(monotonic_now_ns());
        let mut first_error: Option<ros2::EncodeError> = None;
        let mut send = |channel: Channel, stamp: u64, r: Result<Vec<u8>, ros2::EncodeError>| match r {
            Ok(data) => {
                if let Err(TrySendError::Full(_)) = tx.try_send(Encoded { channel, log_ns, publish_ns: clock.unix_ns(stamp), data }) {
                    *dropped += 1;
                }
            }
            Err(e) => {
                first_error.get_or_insert(e);
            }
        };
        self.plan.drain_borrowed(|p| send(Channel::Plan, p.timestamp_ns, ros2::encode(&convert::path(p, clock))))?;
        self.cmd.drain_borrowed(|c| send(Channel::CmdVel, c.timestamp_ns, ros2::encode(&convert::twist(c, clock))))?;
        self.odom.drain_borrowed(|o| {
            send(Channel::Odom, o.timestamp_ns, ros2::encode(&convert::odometry(o, convert::ODOM_FRAME, clock)));
            send(Channel::Tf, o.timestamp_ns, ros2::encode(&convert::tf(o, clock)));
        })?;
        self.pose.drain_borrowed(|o| send(Channel::ExternalPose, o.timestamp_ns, ros2::encode(&convert::odometry(o, convert::MAP_FRAME, clock))))?;
        self.driver.drain_borrowed(|d| send(Channel::DriverStatus, d.timestamp_ns, ros2::encode(&convert::driver_status(d, clock))))?;
        self.follower.drain_borrowed(|f| send(Channel::FollowerStatus, f.timestamp_ns, ros2::encode(&convert::follower_status(f, clock))))?;
        first_error.map_or(Ok(()), |e| Err(e.into()))
    }
}

/// Records until `stop` is set or the duration passes; the file(s) are finished either way
/// (see the module doc).
pub fn run(robot: &RobotConfig, settings: &IpcSettings, opts: &RecordOptions, stop: &AtomicBool) -> Result<RecordSummary, RecordError> {
    if let Target::Dir { dir, .. } = &opts.target {
        std::fs::create_dir_all(dir).map_err(|e| RecordError::File { path: dir.clone(), message: format!("cannot create the recording folder: {e}") })?;
    }
    let ctx = IpcContext::open("recorder", settings)?;
    let mut taps = Taps::open(&ctx)?;
    let clock = WallClock::now();
    let (tx, rx) = std::sync::mpsc::sync_channel::<Encoded>(QUEUE_DEPTH);
    let sink = Sink { target: opts.target.clone(), robot: robot.clone(), settings: settings.clone(), clock, current: None, files: Vec::new(), counts: BTreeMap::new() };
    let writer = std::thread::Builder::new().name("recorder-writer".into()).spawn(move || writer_loop(sink, &rx)).map_err(|e| RecordError::Writer(e.to_string()))?;
    let period_ns = poll_period(robot.follower.rate_hz).as_nanos() as u64;
    let started = Instant::now();
    let mut dropped = 0u64;
    let mut next = monotonic_now_ns();
    let mut result = Ok(());
    while !stop.load(Ordering::Relaxed) && opts.duration.is_none_or(|d| started.elapsed() < d) && !writer.is_finished() {
        if let Err(e) = taps.poll(&clock, &tx, &mut dropped) {
            result = Err(e);
            break;
        }
        next += period_ns;
        crate::ipc::sleep_until_ns(next);
    }
    if result.is_ok() {
        // What arrived during the last period.
        result = taps.poll(&clock, &tx, &mut dropped);
    }
    drop(tx);
    let sink = writer.join().map_err(|_| RecordError::Writer("panicked".into()))??;
    result?;
    Ok(RecordSummary { files: sink.files, messages: sink.counts, dropped, lost: taps.lost() })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn files_are_named_by_their_utc_start() {
        assert_eq!(file_name("go1", 0), "go1-19700101T000000Z.mcap");
        // 2026-12-25 01:45:36 UTC.
        assert_eq!(file_name("ugv", 1_798_163_136), "ugv-20261225T014536Z.mcap");
        // A leap day.
        assert_eq!(file_name("a", 951_782_400), "a-20000229T000000Z.mcap");
    }

    #[test]
    fn the_poll_period_keeps_the_command_queue_from_filling() {
        assert_eq!(poll_period(50.0), Duration::from_millis(10));
        assert_eq!(poll_period(500.0), Duration::from_millis(3));
        assert_eq!(poll_period(5000.0), Duration::from_millis(1));
    }

    #[test]
    fn every_channel_has_a_schema() {
        for ch in Channel::ALL {
            assert!(ros2::schema_text(ch.type_name()).is_some(), "{}", ch.topic());
        }
    }
}
