//! The robot's heading at the start of the clip, where a plan begins: the direction of its first
//! stretch of motion and the box fit's yaw over the frames where it still stands, each weighted
//! by its uncertainty.
//!
//! In: the smoothed track ([`TrajectoryPoint`]s, plan frame, m, m/s) and, per frame, the ground
//! fit's yaw and σ where the fit observed it (first pass, no heading prior; rad). Out: a
//! [`StartHeading`] (rad, counter-clockwise from plan +x) with its σ and both ingredients.
//!
//! * **Motion.** The rest position is the mean of the leading frames slower than the heading's
//!   minimum speed (the first [`MOVING_PIN_FRAMES`] if the robot moves at once). In the frame of the chord from it to
//!   the first point `chord_m` away, the track up to `chord_m` is fitted with `y = a x + b x²`
//!   (through the rest position): the initial tangent is the chord's direction plus `atan(a)`. A
//!   chord alone is biased by the path's curvature (half the heading change along it — 0.1–0.2
//!   rad on a gentle curve over 0.3 m); the quadratic removes that to first order. σ from the
//!   fit's normal equations with the track's position σ, floored at 0.02 rad.
//! * **Fit.** The body box is symmetric: its yaw is known up to a half turn, so each still frame's
//!   yaw is taken to the half turn nearest the motion's direction, then averaged with weights
//!   1/σ²; σ is the larger of the average's own and the spread of the frames (a static view
//!   repeats the same bias in every frame, so frames are not independent), floored at 0.05 rad.
//! * **Together.** The inverse-variance mean of the two; either alone where the other is missing
//!   (a robot that never moves: the fit's, ambiguous by a half turn).

use nalgebra::{Matrix2, Vector2};

use super::TrajectoryPoint;
use crate::geometry::ground_pose::wrap_angle;

/// The start heading and how it was found.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct StartHeading {
    /// The heading, rad.
    pub yaw_rad: f64,
    /// Its σ, rad.
    pub sigma_rad: f64,
    /// The direction of the first motion and its σ, rad.
    pub motion: Option<(f64, f64)>,
    /// The fit's yaw over the still frames and its σ, rad.
    pub fit: Option<(f64, f64)>,
    /// Leading frames where the robot stands.
    pub still_frames: usize,
}

/// The frames whose mean position pins the motion's curve when the robot moves from frame 0.
/// Five: on the 34 unseen-style scenes the motion's error against the dream's truth fell from
/// median 0.158 to 0.077 rad (three: 0.104), on the paper's quadruped course from 0.164 to 0.076
/// (the track's frame 0 sits 1.4 cm off the next frames'), and on the held-out unseen clips
/// (`tests/unseen_clips.rs`, another renderer) from 0.37 / 0.20 / 0.13 (the test's figures of 24 Dec) to 0.16 / 0.13 / 0.02 rad;
/// over the first five frames a robot starting from rest moves 2–4 cm.
pub const MOVING_PIN_FRAMES: usize = 5;

/// Estimates the start heading (see the module doc); `fit_yaw[k]` is frame `k`'s fitted yaw and σ.
pub fn estimate(points: &[TrajectoryPoint], fit_yaw: &[Option<(f64, f64)>], min_speed_m_s: f64, chord_m: f64) -> Option<StartHeading> {
    let first = points.first()?;
    let still = points.iter().take_while(|p| p.vx_m_s.hypot(p.vy_m_s) < min_speed_m_s).count();
    // A robot that moves at once: the curve is pinned to the mean of its first frames, not to
    // frame 0 alone, whose one position error would tilt the fitted tangent.
    let rest_n = if still == 0 { MOVING_PIN_FRAMES.min(points.len()) } else { still };
    let rest = points[..rest_n].iter().fold((0.0, 0.0), |a, p| (a.0 + p.x_m / rest_n as f64, a.1 + p.y_m / rest_n as f64));
    let motion = motion_direction(points, rest, still, chord_m, first.sigma_m);
    let fit = fit_direction(&fit_yaw[..still.min(fit_yaw.len())], motion.map(|m| m.0));
    let (yaw_rad, sigma_rad) = match (motion, fit) {
        (Some((m, sm)), Some((f, sf))) => {
            let (wm, wf) = (1.0 / (sm * sm), 1.0 / (sf * sf));
            let yaw = m + wrap_angle(f - m) * wf / (wm + wf);
            (wrap_angle(yaw), (1.0 / (wm + wf)).sqrt())
        }
        (Some(m), None) | (None, Some(m)) => m,
        (None, None) => return None,
    };
    Some(StartHeading { yaw_rad, sigma_rad, motion, fit, still_frames: still })
}

fn motion_direction(points: &[TrajectoryPoint], rest: (f64, f64), still: usize, chord_m: f64, sigma0: f64) -> Option<(f64, f64)> {
    let far = points.iter().skip(still).find(|p| (p.x_m - rest.0).hypot(p.y_m - rest.1) >= chord_m)?;
    let chord = (far.y_m - rest.1).atan2(far.x_m - rest.0);
    let (c, s) = (chord.cos(), chord.sin());
    // y = a x + b x² over the moving points up to the chord's end, in the chord's frame.
    let mut ata = Matrix2::zeros();
    let mut atb = Vector2::zeros();
    let mut sigma2 = sigma0 * sigma0;
    let mut n = 0usize;
    for p in points.iter().skip(still) {
        let (dx, dy) = (p.x_m - rest.0, p.y_m - rest.1);
        let (x, y) = (c * dx + s * dy, -s * dx + c * dy);
        if x <= 1e-3 {
            continue;
        }
        let row = Vector2::new(x, x * x);
        ata += row * row.transpose();
        atb += row * y;
        sigma2 += p.sigma_m * p.sigma_m;
        n += 1;
        if std::ptr::eq(p, far) {
            break;
        }
    }
    let sigma_pos = (sigma2 / (n + 1) as f64).sqrt().max(1e-3);
    let (a, sigma_a) = match ata.try_inverse() {
        Some(inv) if n >= 3 => ((inv * atb)[0], sigma_pos * inv[(0, 0)].max(0.0).sqrt()),
        // Too few points for the curve: the chord, with its curvature bias unknown.
        _ => (0.0, sigma_pos * std::f64::consts::SQRT_2 / chord_m + 0.1),
    };
    Some((wrap_angle(chord + a.atan()), sigma_a.max(0.02)))
}

fn fit_direction(yaws: &[Option<(f64, f64)>], near: Option<f64>) -> Option<(f64, f64)> {
    let ys: Vec<(f64, f64)> = yaws.iter().flatten().copied().filter(|(y, s)| y.is_finite() && s.is_finite() && *s > 0.0).collect();
    let reference = near.or_else(|| ys.first().map(|y| y.0))?;
    // Each to the half turn nearest the reference.
    let aligned: Vec<(f64, f64)> = ys
        .iter()
        .map(|&(y, s)| {
            let d = wrap_angle(y - reference);
            let d = if d > std::f64::consts::FRAC_PI_2 { d - std::f64::consts::PI } else if d < -std::f64::consts::FRAC_PI_2 { d + std::f64::consts::PI } else { d };
            (d, s)
        })
        .collect();
    if aligned.is_empty() {
        return None;
    }
    let w: f64 = aligned.iter().map(|(_, s)| 1.0 / (s * s)).sum();
    let mean = aligned.iter().map(|(d, s)| d / (s * s)).sum::<f64>() / w;
    let spread = (aligned.iter().map(|(d, _)| (d - mean).powi(2)).sum::<f64>() / aligned.len() as f64).sqrt();
    let sigma = (1.0 / w).sqrt().max(spread).max(0.05);
    Some((wrap_angle(reference + mean), sigma))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trajectory::PointFlag;

    /// A robot that stands for `still` frames at the origin, then drives an arc of curvature
    /// `kappa` starting at heading `yaw0`, 2 cm per frame.
    fn track(still: usize, yaw0: f64, kappa: f64) -> Vec<TrajectoryPoint> {
        let mut out = Vec::new();
        let (mut x, mut y, mut yaw) = (0.0, 0.0, yaw0);
        for k in 0..still + 60 {
            let moving = k >= still;
            if moving {
                x += 0.02 * (yaw + 0.01 * kappa).cos();
                y += 0.02 * (yaw + 0.01 * kappa).sin();
                yaw += 0.02 * kappa;
            }
            let v = if moving { 0.32 } else { 0.0 };
            out.push(TrajectoryPoint {
                frame: k,
                t_s: k as f64 / 16.0,
                x_m: x,
                y_m: y,
                yaw_rad: 0.0,
                vx_m_s: v * yaw.cos(),
                vy_m_s: v * yaw.sin(),
                sigma_m: 0.01,
                flag: PointFlag::Measured,
                measured_xy_m: Some((x, y)),
                fit_rms_px: None,
                fit_yaw: None,
            });
        }
        out
    }

    #[test]
    fn the_curve_is_taken_out_of_the_chord() {
        // 0.8 rad/m over 0.3 m: the chord alone would be 0.12 rad off.
        let pts = track(8, 0.4, 0.8);
        let h = estimate(&pts, &[], 0.04, 0.3).unwrap();
        assert_eq!(h.still_frames, 8);
        assert!((h.yaw_rad - 0.4).abs() < 0.02, "start heading {}", h.yaw_rad);
        assert!(h.fit.is_none());
    }

    #[test]
    fn the_fit_is_taken_to_the_motion_half_turn_and_weighted_in() {
        let pts = track(8, 0.4, 0.0);
        // The fit says 0.5 - π (the box's back) with σ 0.05: the mean lands between 0.4 and 0.5.
        let fit: Vec<Option<(f64, f64)>> = vec![Some((0.5 - std::f64::consts::PI, 0.05)); 8];
        let h = estimate(&pts, &fit, 0.04, 0.3).unwrap();
        let (f, _) = h.fit.unwrap();
        assert!((f - 0.5).abs() < 1e-9, "fit aligned to {f}");
        assert!(h.yaw_rad > 0.4 && h.yaw_rad < 0.5, "{}", h.yaw_rad);
        // A robot that never moves: the fit's heading alone.
        let standing = track(60, 0.0, 0.0);
        let h = estimate(&standing[..50], &fit, 0.04, 0.3).unwrap();
        assert!(h.motion.is_none());
        assert!((h.yaw_rad - wrap_angle(0.5 - std::f64::consts::PI)).abs() < 1e-9);
    }

    #[test]
    fn one_wrong_first_position_does_not_tilt_a_robot_that_moves_at_once() {
        // Straight along +x from frame 0; frame 0's position 1.5 cm to the side (a tracker's
        // first frame). Pinned to frame 0 alone the curve's tangent turned by 0.12 rad.
        let mut pts = track(0, 0.0, 0.0);
        pts[0].y_m += 0.015;
        let h = estimate(&pts, &[], 0.04, 0.5).unwrap();
        assert!(h.yaw_rad.abs() < 0.03, "start heading {}", h.yaw_rad);
    }
}
