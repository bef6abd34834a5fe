//! Stage 3b of the extraction, the dream check: the measurements of stages 1–3 become the
//! [`Evidence`] of [`crate::verify`], which says whether the video shows what a real robot of
//! this robot file could do, as asked.
//!
//! In: the [`Observed`] camera poses, the [`Located`] boxes and trajectory (plan frame, m, s,
//! rad), the [`Inputs`] (camera, body box), the robot's limits, and what the task expects (a
//! goal region, the objects' footprints) from the request. Out: a [`Verification`].
//!
//! Per frame: the smoothed position and heading; the raw measurement (also when the filter
//! rejected it: a teleport is what it would reject); whether the box was detected; the pose
//! fit's residual; the detected box's height over the height of the body box projected at the
//! fitted pose through that frame's camera (the apparent size); and whether the camera-motion fit
//! held (a tracked frame, the reference frame, or a scene too bare to show motion).

use super::extract::ExtractRequest;
use super::locate::Located;
use super::observe::{Inputs, Observed};
use crate::camera_motion::MotionStatus;
use crate::geometry::ground_pose::GroundPose;
use crate::trajectory::BoxSource;
use crate::verify::{verify, Evidence, FrameEvidence, Limits, ObjectEvidence, Verification};

/// Runs the dream check (see the module doc).
pub fn check(req: &ExtractRequest<'_>, inputs: &Inputs, seen: &Observed, found: &Located) -> Verification {
    let frames: Vec<FrameEvidence> = found
        .trajectory
        .points
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let obs = found.observations.get(i);
            let pose = seen.poses.get(i);
            let detected = obs.is_some_and(|o| o.source == BoxSource::Detected);
            let size_ratio = match (obs.and_then(|o| o.bbox), pose) {
                (Some(b), Some(c)) if detected => {
                    // The trajectory is of the reference point; the body box is about its centre.
                    let (rx, ry) = req.robot.body.reference_m();
                    let (sn, cs) = p.yaw_rad.sin_cos();
                    let fitted = GroundPose { x_m: p.x_m - (cs * rx - sn * ry), y_m: p.y_m - (sn * rx + cs * ry), yaw_rad: p.yaw_rad };
                    inputs.body.image_box(&inputs.camera, &c.plan_frame(), &fitted).map(|pred| {
                        let h = pred.v_max_px - pred.v_min_px;
                        if h > 1.0 { (b.v_max_px - b.v_min_px) / h } else { f64::NAN }
                    })
                }
                _ => None,
            };
            let (camera_held, camera_rms_px) = match pose.map(|c| (c.status, c.reprojection_rms_px)) {
                Some((MotionStatus::Tracked, rms)) => (true, Some(rms)),
                Some((MotionStatus::Reference | MotionStatus::Unobservable, _)) => (true, None),
                Some((MotionStatus::Lost, _)) | None => (false, None),
            };
            FrameEvidence {
                t_s: p.t_s,
                x_m: p.x_m,
                y_m: p.y_m,
                yaw_rad: p.yaw_rad,
                measured_xy_m: p.measured_xy_m,
                detected,
                // A box the tracker bridged is measured with a wider σ but was not seen: the
                // dream check's gaps count it as missing.
                measured: p.flag == crate::trajectory::PointFlag::Measured && detected,
                fit_rms_px: p.fit_rms_px,
                box_diag_px: obs.and_then(|o| o.bbox).filter(|_| detected).map(|b| (b.u_max_px - b.u_min_px).hypot(b.v_max_px - b.v_min_px)),
                size_ratio,
                camera_held,
                camera_rms_px,
            }
        })
        .collect();
    let objects = object_evidence(req, inputs, seen, found);
    let l = &req.robot.limits;
    let evidence = Evidence {
        frames: &frames,
        limits: Limits { max_linear_m_s: l.max_linear_m_s, max_angular_rad_s: l.max_angular_rad_s, max_accel_m_s2: l.max_accel_m_s2 },
        half_width_m: 0.5 * req.robot.body.width_m,
        goal: req.expect.goal,
        obstacles: &req.expect.obstacles,
        require_rest: req.expect.require_rest,
        objects: &objects,
        has_outline: req.robot.body.outline_m.is_some(),
    };
    verify(&evidence, &req.expect.thresholds)
}

/// The task's objects found again in the clip's last frame: segmented there (the robot's last box
/// left out), placed on the ground through that frame's camera, and matched by colour to where
/// the photo shows each. An object whose place falls outside the frame or inside the robot's box
/// is hidden, not judged.
fn object_evidence(req: &ExtractRequest<'_>, inputs: &Inputs, seen: &Observed, found: &Located) -> Vec<ObjectEvidence> {
    let known = &req.expect.objects;
    let (Some(rgb), Some(pose)) = (seen.last_rgb.as_ref(), seen.poses.last()) else { return Vec::new() };
    if known.is_empty() {
        return Vec::new();
    }
    let (w, h) = (inputs.info.width, inputs.info.height);
    let Some(img) = image::RgbImage::from_raw(w, h, rgb.clone()) else { return Vec::new() };
    let plane = pose.plan_frame();
    let robot_box = found.observations.last().and_then(|o| o.bbox).map(|b| {
        let (gx, gy) = (0.15 * (b.u_max_px - b.u_min_px), 0.15 * (b.v_max_px - b.v_min_px));
        [b.u_min_px - gx, b.v_min_px - gy, b.u_max_px + gx, b.v_max_px + gy]
    });
    let seg = crate::offline::scene::SegmentConfig { exclude_px: robot_box.into_iter().collect(), ..Default::default() };
    let objects = crate::offline::scene::find_objects(&img, &inputs.camera, &plane, &seg);
    known
        .iter()
        .map(|k| {
            let px = plane.pixel_from_ground(&inputs.camera, k.x_m, k.y_m).ok();
            let in_view = px.is_some_and(|p| p.x >= 0.0 && p.y >= 0.0 && p.x < f64::from(w) && p.y < f64::from(h));
            let behind_robot = match (px, robot_box) {
                (Some(p), Some(b)) => p.x >= b[0] && p.x <= b[2] && p.y >= b[1] && p.y <= b[3],
                _ => false,
            };
            let shift_m = objects
                .iter()
                .filter(|o| o.colour.as_str() == k.colour)
                .map(|o| {
                    let c = o.footprint.centre();
                    (c[0] - k.x_m).hypot(c[1] - k.y_m)
                })
                .min_by(f64::total_cmp);
            ObjectEvidence { name: k.name.clone(), shift_m, hidden: !in_view || (behind_robot && shift_m.is_none_or(|d| d > 0.25)) }
        })
        .collect()
}
