//! Stage 2 of the extraction, the robot trajectory: the per-frame detections become one track
//! of the robot ([`crate::detect::track`]), and the track, through each frame's camera, becomes
//! the robot's filtered ground trajectory ([`crate::trajectory`]).
//!
//! In: [`Observed`] (detections in pixels, camera poses), the [`Inputs`] (camera, body box,
//! classes, fps). Out: [`Located`] — the tracked box of every frame ([`Observation`], pixels,
//! s) and the [`Trajectory`] in the plan frame (m, s, rad), or
//! [`PipelineError::WrongRobotKind`] when the video shows another kind of robot than the robot
//! file.

use std::collections::BTreeMap;

use super::extract::ExtractRequest;
use super::observe::{Inputs, Observed};
use super::{to_bbox, PipelineError};
use crate::detect::track::{track_robot, TrackConfig, TrackState};
use crate::trajectory::{extract_trajectory, BoxSource, Observation, Trajectory, TrajectoryConfig, TrajectoryError};

/// Detections at or above this score count as "seen" when naming another robot kind.
const SEEN_MIN_SCORE: f32 = 0.25;

/// What stage 2 found.
pub struct Located {
    /// The robot's box in every frame.
    pub observations: Vec<Observation>,
    /// The robot's ground trajectory.
    pub trajectory: Trajectory,
    /// Frames with the robot detected.
    pub detected: usize,
    /// Frames bridged by the tracker.
    pub bridged: usize,
}

/// Runs stage 2 (see the module doc).
pub fn locate(req: &ExtractRequest<'_>, inputs: &Inputs, seen: &Observed) -> Result<Located, PipelineError> {
    let track = track_robot(&seen.per_frame, &TrackConfig::for_kind(req.robot.kind));
    let (detected, bridged, _missing) = track.counts();
    if detected == 0 {
        // Another robot kind in view is the likely reason.
        if let Some(e) = wrong_kind(req, inputs, seen) {
            return Err(e);
        }
    }
    let fps = inputs.fps();
    let observations: Vec<Observation> = track
        .points
        .iter()
        .map(|p| Observation {
            frame: p.frame,
            t_s: p.frame as f64 / fps,
            bbox: p.bbox.as_ref().map(to_bbox),
            source: match p.state {
                TrackState::Detected { .. } => BoxSource::Detected,
                TrackState::Bridged => BoxSource::Bridged,
                TrackState::Missing => BoxSource::Missing,
            },
        })
        .collect();
    // A gap longer than the settings interpolate is bridged all the same and left to the dream
    // check ([`super::check`]), which rejects a video whose longest gap is over its bound and
    // names the frames: a dream with a long gap is a bad dream, not a failed run.
    let trajectory = match extract_trajectory(&observations, &seen.poses, &inputs.camera, &inputs.body, &req.trajectory) {
        Err(TrajectoryError::LongGap { .. }) => {
            let bridging = TrajectoryConfig { max_gap_frames: observations.len(), ..req.trajectory };
            extract_trajectory(&observations, &seen.poses, &inputs.camera, &inputs.body, &bridging)
        }
        other => other,
    }
    .map_err(|source| PipelineError::Trajectory { video: req.video.to_path_buf(), source })?;
    Ok(Located { observations, trajectory, detected, bridged })
}

/// The robot kind seen in at least a quarter of the frames instead of the robot file's, if any.
fn wrong_kind(req: &ExtractRequest<'_>, inputs: &Inputs, seen: &Observed) -> Option<PipelineError> {
    let n = seen.per_frame.len();
    let mut other: BTreeMap<String, usize> = BTreeMap::new();
    for dets in &seen.per_frame {
        let mut kinds: Vec<&str> = dets.iter().filter(|d| d.score >= SEEN_MIN_SCORE && !inputs.classes.contains(&d.class_name)).map(|d| d.class_name.as_str()).collect();
        kinds.dedup();
        for c in kinds {
            *other.entry(c.to_string()).or_insert(0) += 1;
        }
    }
    let (found, frames) = other.into_iter().max_by_key(|(_, c)| *c)?;
    (frames * 4 >= n).then(|| PipelineError::WrongRobotKind {
        robot_file: req.robot_file.to_path_buf(),
        kind: req.robot.kind.as_str().to_string(),
        expected: inputs.classes.clone(),
        found,
        frames,
        total: n,
    })
}
