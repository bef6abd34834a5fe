//! The files a planning run leaves in `--out DIR`, written so that a failed run never leaves a
//! plan that looks whole.
//!
//! In: the trajectory, the built path and plan, the first frame, per-stage figures. Out, in the
//! output folder:
//!
//! | file | content |
//! |---|---|
//! | `plan.json` | the plan as a [`crate::link::plan_file::PlanFile`], the form `dreamtonav send` reads (metres, radians, m/s) |
//! | `plan.bin` | the postcard-encoded `Plan` message **body** only (no envelope: the kind byte 0x01, header, sequence number and MAC are added when it is sent) |
//! | `trajectory.csv` | header exactly `frame,t,x,y,yaw`; one row per video frame; plan frame, s, m, rad |
//! | `overlay.png` | the planned path drawn on the first frame (the scene as the video model saw it) |
//! | `annotated.mp4` | every frame with the detection box, the ground contact point and the path so far |
//! | `plot.png` | top-down x–y view: trajectory, planned path, measurements, truth, first camera's axes |
//! | `report.json` | everything else: inputs, per-stage timings, detection rate, camera motion and reprojection errors, filter counts, the path, and the error against ground truth when the dream has it |
//! | `report.html` | the review page of all of the above, self-contained, opens offline ([`html`]); written after the others are in place |
//!
//! Everything is written into a hidden staging folder inside `DIR` ([`Staging`]) and renamed into
//! place at the end, `plan.json` last; a run that fails removes the staging folder, and any
//! `plan.json`/`plan.bin` of an earlier run is removed when a run starts ([`Staging::new`]), so the
//! plan in `DIR` is always a whole plan of the latest successful run.

pub mod draw;
pub mod html;
pub mod plot;

use std::io::Write;
use std::path::{Path, PathBuf};

use shared_types::planner_to_robot::{Plan, PlannerMessage};
use shared_types::wire::Message;

use crate::trajectory::TrajectoryPoint;

/// Errors writing outputs.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A file could not be written.
    #[error("{path}: {message}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// The plan could not be encoded.
    #[error("plan could not be encoded: {0}")]
    Encode(String),
    /// A picture could not be made.
    #[error("{file}: {message}")]
    Render {
        /// Which file.
        file: &'static str,
        /// What went wrong.
        message: String,
    },
}

fn io_err(path: &Path, e: impl std::fmt::Display) -> ReportError {
    ReportError::Io { path: path.to_path_buf(), message: e.to_string() }
}

/// The staging folder of one run.
#[derive(Debug)]
pub struct Staging {
    out: PathBuf,
    dir: PathBuf,
    committed: bool,
}

/// Files that make up the plan (removed at the start of a run, renamed into place last).
pub const PLAN_FILES: [&str; 2] = ["plan.bin", "plan.json"];
/// Where a run whose dream the check rejected keeps its plan files (not sendable).
pub const REJECTED_DIR: &str = "rejected";

/// Removes an earlier run's plan files from `out` (a run calls this before anything can fail,
/// so that a failed run never leaves a plan behind that looks like its own).
pub fn remove_plan_files(out: &Path) -> Result<(), ReportError> {
    for f in PLAN_FILES {
        let p = out.join(f);
        if p.exists() {
            std::fs::remove_file(&p).map_err(|e| io_err(&p, e))?;
        }
    }
    let rejected = out.join(REJECTED_DIR);
    if rejected.is_dir() {
        std::fs::remove_dir_all(&rejected).map_err(|e| io_err(&rejected, e))?;
    }
    Ok(())
}

impl Staging {
    /// Creates `out` if needed, removes an earlier run's plan files, and makes the staging folder.
    pub fn new(out: &Path) -> Result<Self, ReportError> {
        std::fs::create_dir_all(out).map_err(|e| io_err(out, e))?;
        remove_plan_files(out)?;
        let dir = out.join(format!(".dreamtonav-partial-{}", std::process::id()));
        if dir.exists() {
            let _ = std::fs::remove_dir_all(&dir);
        }
        std::fs::create_dir_all(&dir).map_err(|e| io_err(&dir, e))?;
        Ok(Self { out: out.to_path_buf(), dir, committed: false })
    }

    /// Where to write `name` for now.
    pub fn path(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    /// Where to write plan file `name` for now: beside the others, or under [`REJECTED_DIR`]
    /// (created) when the dream was rejected.
    pub fn plan_path(&self, name: &str, rejected: bool) -> Result<PathBuf, ReportError> {
        if !rejected {
            return Ok(self.path(name));
        }
        let dir = self.dir.join(REJECTED_DIR);
        std::fs::create_dir_all(&dir).map_err(|e| io_err(&dir, e))?;
        Ok(dir.join(name))
    }

    /// The final folder.
    pub fn out_dir(&self) -> &Path {
        &self.out
    }

    /// Renames every staged file into the output folder (plan files last) and removes the
    /// staging folder. Returns the final paths.
    pub fn commit(mut self) -> Result<Vec<PathBuf>, ReportError> {
        let mut names: Vec<String> = std::fs::read_dir(&self.dir)
            .map_err(|e| io_err(&self.dir, e))?
            .filter_map(|e| e.ok().map(|e| e.file_name().to_string_lossy().into_owned()))
            .collect();
        names.sort_by_key(|n| (PLAN_FILES.iter().position(|p| p == n).map_or(0, |i| i + 1), n.clone()));
        let mut out = Vec::new();
        for n in names {
            let (from, to) = (self.dir.join(&n), self.out.join(&n));
            std::fs::rename(&from, &to).map_err(|e| io_err(&to, e))?;
            out.push(to);
        }
        let _ = std::fs::remove_dir_all(&self.dir);
        self.committed = true;
        Ok(out)
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}

/// Writes bytes to a file.
pub fn write_bytes(path: &Path, bytes: &[u8]) -> Result<(), ReportError> {
    let mut f = std::fs::File::create(path).map_err(|e| io_err(path, e))?;
    f.write_all(bytes).map_err(|e| io_err(path, e))?;
    f.sync_all().map_err(|e| io_err(path, e))
}

/// Writes `bytes` to a new file beside `path` and renames it over `path`, so that a reader sees
/// the old file or the new one, never a part.
pub fn replace_file(path: &Path, bytes: &[u8]) -> Result<(), ReportError> {
    let name = path.file_name().map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    let tmp = path.with_file_name(format!(".{name}.partial-{}", std::process::id()));
    write_bytes(&tmp, bytes)?;
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        io_err(path, e)
    })
}

/// Checks that `out` can be written (creating it when missing): a run fails here, before any
/// backend spends time, rather than at its first output.
pub fn check_writable(out: &Path) -> Result<(), ReportError> {
    std::fs::create_dir_all(out).map_err(|e| io_err(out, e))?;
    let probe = out.join(format!(".dreamtonav-write-check-{}", std::process::id()));
    write_bytes(&probe, b"").map_err(|e| match e {
        ReportError::Io { message, .. } => ReportError::Io { path: out.to_path_buf(), message: format!("the output folder is not writable: {message}") },
        other => other,
    })?;
    std::fs::remove_file(&probe).map_err(|e| io_err(&probe, e))
}

/// `trajectory.csv`: header `frame,t,x,y,yaw`, one row per point.
pub fn trajectory_csv(points: &[TrajectoryPoint]) -> String {
    let mut s = String::from("frame,t,x,y,yaw\n");
    for p in points {
        s.push_str(&format!("{},{:.6},{:.6},{:.6},{:.6}\n", p.frame, p.t_s, p.x_m, p.y_m, p.yaw_rad));
    }
    s
}

/// `plan.bin`: the postcard body of the `Plan` message.
pub fn plan_body(plan: &Plan) -> Result<Vec<u8>, ReportError> {
    PlannerMessage::Plan(plan.clone()).encode_body().map_err(|e| ReportError::Encode(e.to_string()))
}

/// Saves an RGB buffer as PNG.
pub fn save_png(path: &Path, width: u32, height: u32, rgb: &[u8]) -> Result<(), ReportError> {
    image::save_buffer_with_format(path, rgb, width, height, image::ExtendedColorType::Rgb8, image::ImageFormat::Png).map_err(|e| io_err(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn staging_commits_plan_last_and_cleans_up_on_failure() {
        let base = std::env::temp_dir().join(format!("dtn-report-test-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&base);
        std::fs::create_dir_all(&base).unwrap();
        std::fs::write(base.join("plan.json"), "old").unwrap();
        {
            let s = Staging::new(&base).unwrap();
            assert!(!base.join("plan.json").exists(), "an old plan is removed when a run starts");
            write_bytes(&s.path("plan.json"), b"{}").unwrap();
            // Dropped without commit: nothing appears.
        }
        assert!(!base.join("plan.json").exists());
        assert_eq!(std::fs::read_dir(&base).unwrap().count(), 0);
        let s = Staging::new(&base).unwrap();
        write_bytes(&s.path("plan.json"), b"{}").unwrap();
        write_bytes(&s.path("trajectory.csv"), b"frame,t,x,y,yaw\n").unwrap();
        let files = s.commit().unwrap();
        assert_eq!(files.last().unwrap().file_name().unwrap(), "plan.json");
        assert_eq!(std::fs::read_dir(&base).unwrap().count(), 2);
        let _ = std::fs::remove_dir_all(&base);
    }
}
