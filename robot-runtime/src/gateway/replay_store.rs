//! The replay guard on disk: what the gateway has accepted survives a restart of the gateway,
//! of the whole runtime, and of the machine.
//!
//! * In: `network.state_dir` and the robot's name; each frame's sender, sequence number and the
//!   ceiling the gateway allows now.
//! * Out: accept or refuse ([`FrameError::Replay`], [`FrameError::SequenceAhead`]); on accept
//!   the new state is on disk **before** the caller acts on the frame.
//!
//! The file is `<state_dir>/replay-<robot>.state`, text, one line per sender:
//!
//! ```text
//! dreamtonav-replay-guard 1
//! floor 0
//! sender 1 1766361600000000
//! ```
//!
//! It is replaced atomically (write a temporary file, fsync it, rename it over the old one,
//! fsync the folder), so a crash or power loss leaves the old state or the new one, never a
//! torn file. A file that does not parse stops the gateway with an error naming the line: the
//! gateway never starts with a guard it could not read (deleting the file re-opens replays of
//! frames recorded before, bounded by the plan-age check when `network.clock` is
//! synchronized). A missing file is a first start: the guard starts empty.

use std::io::Write;
use std::path::{Path, PathBuf};

use shared_types::names::RobotName;
use shared_types::wire::{FrameError, ReplayGuard, SenderId};

const MAGIC: &str = "dreamtonav-replay-guard 1";

/// Why the replay state could not be opened or kept.
#[derive(Debug, thiserror::Error)]
pub enum ReplayStoreError {
    /// The folder or file could not be created, read or written.
    #[error("{}: {what}: {source} (network.state_dir must be a writable folder on persistent storage)", path.display())]
    Io {
        /// The path.
        path: PathBuf,
        /// What was being done.
        what: &'static str,
        /// The error.
        source: std::io::Error,
    },
    /// The file does not parse.
    #[error("{}:{line}: {detail} (the replay guard cannot be trusted; inspect the file, or delete it to start empty)", path.display())]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// What is wrong.
        detail: String,
    },
}

/// Why a frame was not admitted.
#[derive(Debug)]
pub enum AdmitError {
    /// Refused by the guard (replay, or a sequence number above the ceiling).
    Refused(FrameError),
    /// The new state could not be written: the frame is refused (fail closed).
    Persist(ReplayStoreError),
}

/// A [`ReplayGuard`] kept in a file.
#[derive(Debug)]
pub struct ReplayStore {
    path: PathBuf,
    guard: ReplayGuard,
}

impl ReplayStore {
    /// The state file of `robot` under `state_dir`.
    pub fn path_for(state_dir: &Path, robot: &RobotName) -> PathBuf {
        state_dir.join(format!("replay-{robot}.state"))
    }

    /// Opens (creating the folder, mode 0700, if needed) and loads the robot's state.
    pub fn open(state_dir: &Path, robot: &RobotName) -> Result<Self, ReplayStoreError> {
        use std::os::unix::fs::DirBuilderExt;
        std::fs::DirBuilder::new().recursive(true).mode(0o700).create(state_dir).map_err(|source| ReplayStoreError::Io {
            path: state_dir.to_path_buf(),
            what: "cannot create the state folder",
            source,
        })?;
        let path = Self::path_for(state_dir, robot);
        let mut guard = ReplayGuard::new();
        match std::fs::read_to_string(&path) {
            Ok(text) => {
                let (floor, entries) = parse(&path, &text)?;
                guard.restore(floor, entries);
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(source) => return Err(ReplayStoreError::Io { path, what: "cannot read the replay state", source }),
        }
        let store = Self { path, guard };
        // Prove the folder is writable now, not at the first plan.
        store.save()?;
        Ok(store)
    }

    /// The guard as loaded and updated.
    pub fn guard(&self) -> &ReplayGuard {
        &self.guard
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Checks `seq` from `sender` against the guard and `ceiling`; when it passes, writes the
    /// new state to disk and only then records it.
    pub fn admit(&mut self, sender: SenderId, seq: u64, ceiling: u64) -> Result<(), AdmitError> {
        self.guard.check(sender, seq, ceiling).map_err(AdmitError::Refused)?;
        let mut next = self.guard.clone();
        next.record(sender, seq);
        write_atomically(&self.path, &render(&next)).map_err(AdmitError::Persist)?;
        self.guard = next;
        Ok(())
    }

    fn save(&self) -> Result<(), ReplayStoreError> {
        write_atomically(&self.path, &render(&self.guard))
    }
}

fn render(g: &ReplayGuard) -> String {
    let mut s = format!("{MAGIC}\nfloor {}\n", g.floor());
    for (sender, last) in g.entries() {
        s.push_str(&format!("sender {} {last}\n", sender.0));
    }
    s
}

type Parsed = (u64, Vec<(SenderId, u64)>);

fn parse(path: &Path, text: &str) -> Result<Parsed, ReplayStoreError> {
    let bad = |line: usize, detail: String| ReplayStoreError::Corrupt { path: path.to_path_buf(), line, detail };
    let mut lines = text.lines().enumerate();
    match lines.next() {
        Some((_, l)) if l.trim() == MAGIC => {}
        Some((_, l)) => return Err(bad(1, format!("expected {MAGIC:?}, found {l:?}"))),
        None => return Err(bad(1, "empty file".into())),
    }
    let mut floor = None;
    let mut entries = Vec::new();
    for (i, l) in lines {
        let n = i + 1;
        let words: Vec<&str> = l.split_whitespace().collect();
        let num = |w: &str| w.parse::<u64>().map_err(|_| bad(n, format!("{w:?} is not a number")));
        match words.as_slice() {
            [] => {}
            ["floor", v] => floor = Some(num(v)?),
            ["sender", s, v] => {
                let s = u32::try_from(num(s)?).map_err(|_| bad(n, format!("sender {s} is not a u32")))?;
                entries.push((SenderId(s), num(v)?));
            }
            _ => return Err(bad(n, format!("expected `floor N` or `sender ID N`, found {l:?}"))),
        }
    }
    let floor = floor.ok_or_else(|| bad(2, "no `floor` line".into()))?;
    Ok((floor, entries))
}

fn write_atomically(path: &Path, text: &str) -> Result<(), ReplayStoreError> {
    use std::os::unix::fs::OpenOptionsExt;
    let io = |what, source| ReplayStoreError::Io { path: path.to_path_buf(), what, source };
    let tmp = path.with_extension("state.tmp");
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .mode(0o600)
        .open(&tmp)
        .map_err(|e| io("cannot write the replay state", e))?;
    f.write_all(text.as_bytes()).and_then(|()| f.sync_all()).map_err(|e| io("cannot write the replay state", e))?;
    drop(f);
    std::fs::rename(&tmp, path).map_err(|e| io("cannot replace the replay state", e))?;
    if let Some(dir) = path.parent() {
        std::fs::File::open(dir).and_then(|d| d.sync_all()).map_err(|e| io("cannot sync the state folder", e))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use shared_types::wire::MAX_SEQUENCE;

    fn dir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("dtn-replay-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    fn robot() -> RobotName {
        RobotName::try_from("ugv-odrive").unwrap()
    }

    #[test]
    fn what_was_accepted_stays_refused_after_reopening() {
        let d = dir("reopen");
        let mut s = ReplayStore::open(&d, &robot()).unwrap();
        s.admit(SenderId(1), 1_000, MAX_SEQUENCE).unwrap();
        s.admit(SenderId(2), 5, MAX_SEQUENCE).unwrap();
        drop(s);
        let mut s = ReplayStore::open(&d, &robot()).unwrap();
        assert!(matches!(s.admit(SenderId(1), 1_000, MAX_SEQUENCE), Err(AdmitError::Refused(FrameError::Replay { last: 1_000, .. }))));
        assert!(matches!(s.admit(SenderId(2), 4, MAX_SEQUENCE), Err(AdmitError::Refused(FrameError::Replay { .. }))));
        s.admit(SenderId(1), 1_001, MAX_SEQUENCE).unwrap();
        let text = std::fs::read_to_string(s.path()).unwrap();
        assert_eq!(text, "dreamtonav-replay-guard 1\nfloor 0\nsender 1 1001\nsender 2 5\n");
    }

    #[test]
    fn a_refused_frame_changes_nothing_on_disk() {
        let d = dir("refused");
        let mut s = ReplayStore::open(&d, &robot()).unwrap();
        s.admit(SenderId(1), 10, MAX_SEQUENCE).unwrap();
        let before = std::fs::read_to_string(s.path()).unwrap();
        assert!(matches!(s.admit(SenderId(1), u64::MAX, MAX_SEQUENCE), Err(AdmitError::Refused(FrameError::SequenceAhead { .. }))));
        assert_eq!(std::fs::read_to_string(s.path()).unwrap(), before);
    }

    #[test]
    fn a_corrupt_file_stops_the_gateway_naming_the_line() {
        let d = dir("corrupt");
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(ReplayStore::path_for(&d, &robot()), "dreamtonav-replay-guard 1\nfloor 0\nsender one 5\n").unwrap();
        let e = ReplayStore::open(&d, &robot()).unwrap_err();
        assert!(matches!(e, ReplayStoreError::Corrupt { line: 3, .. }), "{e}");
        std::fs::write(ReplayStore::path_for(&d, &robot()), "").unwrap();
        assert!(matches!(ReplayStore::open(&d, &robot()), Err(ReplayStoreError::Corrupt { line: 1, .. })));
    }

    #[test]
    fn an_unwritable_state_folder_is_an_error_at_open() {
        let e = ReplayStore::open(Path::new("/proc/dtn-no-such-state"), &robot()).unwrap_err();
        assert!(matches!(e, ReplayStoreError::Io { .. }), "{e}");
    }
}
