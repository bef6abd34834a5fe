//! Stage 2 of the extraction, the robot trajectory: the per-frame detections become one track
//! of the robot ([`crate::detect::track`]), and the track, through each frame's camera, becomes
//! the robot's filtered ground trajectory ([`crate::trajectory`]).
//!
//! In: [`Observed`] (detections in pixels, camera poses), the [`Inputs`] (camera, body box,
//! classes, fps). Out: [`Located`] — the tracked box of every frame ([`Observation`], pixels,
//! s) and the [`Trajectory`] in the plan frame (m, s, rad) of the robot file's reference point
//! ([`to_reference_point`]; the body box's centre by default), or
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
    let trajectory = to_reference_point(trajectory, req.robot.body.reference_m());
    Ok(Located { observations, trajectory, detected, bridged })
}

/// The trajectory of the robot file's reference point (`body.reference_x_m`, `reference_y_m`:
/// the point its odometry tracks, robot frame, m, relative to the body box's centre) instead of
/// the body box's centre: each position (smoothed and measured) moved by the offset turned by
/// that frame's heading. The velocities stay the box centre's (the same up to the turn rate
/// times the offset).
pub fn to_reference_point(mut trajectory: Trajectory, (rx, ry): (f64, f64)) -> Trajectory {
    if rx == 0.0 && ry == 0.0 {
        return trajectory;
    }
    for p in &mut trajectory.points {
        let (s, c) = p.yaw_rad.sin_cos();
        let (dx, dy) = (c * rx - s * ry, s * rx + c * ry);
        p.x_m += dx;
        p.y_m += dy;
        p.measured_xy_m = p.measured_xy_m.map(|(x, y)| (x + dx, y + dy));
    }
    trajectory.stats.length_m = trajectory.points.windows(2).map(|w| (w[1].x_m - w[0].x_m).hypot(w[1].y_m - w[0].y_m)).sum();
    trajectory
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trajectory::{PointFlag, TrajectoryPoint, TrajectoryStats, PoseMethod};

    #[test]
    fn the_reference_point_turns_with_the_heading() {
        let point = |x_m: f64, yaw_rad: f64| TrajectoryPoint {
            frame: 0,
            t_s: 0.0,
            x_m,
            y_m: 0.0,
            yaw_rad,
            vx_m_s: 0.0,
            vy_m_s: 0.0,
            sigma_m: 0.01,
            flag: PointFlag::Measured,
            measured_xy_m: Some((x_m, 0.0)),
            fit_rms_px: None,
            fit_yaw: None,
        };
        let t = Trajectory { points: vec![point(1.0, 0.0), point(2.0, std::f64::consts::FRAC_PI_2)], stats: TrajectoryStats::default(), method: PoseMethod::GroundFit, start_heading: None };
        assert_eq!(to_reference_point(t.clone(), (0.0, 0.0)), t);
        let moved = to_reference_point(t, (-0.1, 0.0));
        // Facing +x: 0.1 m behind is -x; facing +y: 0.1 m behind is -y.
        assert!((moved.points[0].x_m - 0.9).abs() < 1e-12 && moved.points[0].y_m.abs() < 1e-12);
        assert!((moved.points[1].x_m - 2.0).abs() < 1e-12 && (moved.points[1].y_m + 0.1).abs() < 1e-12);
        assert_eq!(moved.points[1].measured_xy_m.map(|m| (m.0 - 2.0).abs() < 1e-12 && (m.1 + 0.1).abs() < 1e-12), Some(true));
    }
}
