//! Stage 4 of the extraction, the outputs: the files of [`crate::report`]'s table but
//! `report.json` and `plan.json` (stage 5 writes those last), into the run's staging folder.
//!
//! In: the [`Inputs`], what stages 1–3 made ([`Observed`], [`Located`], [`Routed`]). Out: a
//! [`Staged`] run — the [`Staging`] folder holding `trajectory.csv`, `plan.bin`, `overlay.png`,
//! `plot.png` and (when asked and ffmpeg is there) `annotated.mp4`, drawn from a second pass
//! over the video (written at half size for frames from [`ANNOTATE_HALF_FROM_PX`] wide); pixels
//! of the video's frames, positions in the plan frame (m).

use super::extract::{ExtractRequest, Timer};
use super::locate::Located;
use super::observe::{Inputs, Observed};
use super::route::Routed;
use super::PipelineError;
use crate::report::draw::Canvas;
use crate::report::plot::{render_plot, Series};
use crate::report::{plan_body, save_png, trajectory_csv, write_bytes, ReportError, Staging};
use crate::trajectory::{pixel_in_frame, BoxSource};
use crate::video::{self, VideoWriter, WriterOptions};

/// The staged files of a run, before report.json and the plan.
pub struct Staged {
    /// The staging folder.
    pub staging: Staging,
    /// Whether annotated.mp4 was written.
    pub annotated: bool,
    /// Why an output was left out.
    pub note: Option<&'static str>,
}

/// annotated.mp4 is written at half size from this frame width up, px.
pub const ANNOTATE_HALF_FROM_PX: u32 = 960;

/// `out` (half `frame`'s even size) = the 2×2 means of `frame`.
fn halve(frame: &video::Frame, out: &mut video::Frame) {
    let (w, ow, oh) = (frame.width as usize, out.width as usize, out.height as usize);
    out.index = frame.index;
    for y in 0..oh {
        let (r0, r1) = (&frame.data[2 * y * w * 3..(2 * y + 1) * w * 3], &frame.data[(2 * y + 1) * w * 3..(2 * y + 2) * w * 3]);
        let row = &mut out.data[y * ow * 3..(y + 1) * ow * 3];
        for x in 0..ow {
            for c in 0..3 {
                let i = 6 * x + c;
                let sum = u16::from(r0[i]) + u16::from(r0[i + 3]) + u16::from(r1[i]) + u16::from(r1[i + 3]);
                row[3 * x + c] = ((sum + 2) / 4) as u8;
            }
        }
    }
}

/// The plot's and the overlay's colours (RGB).
const TRAJECTORY_RGB: [u8; 3] = [40, 120, 255];
const PATH_RGB: [u8; 3] = [255, 140, 0];

/// Runs stage 4 (see the module doc).
/// With `rejected` (the dream check failed) `plan.bin` goes under `rejected/`.
pub fn write_outputs(req: &mut ExtractRequest<'_>, inputs: &Inputs, seen: &mut Observed, found: &Located, routed: &Routed, rejected: bool, timer: &mut Timer) -> Result<Staged, PipelineError> {
    let t = timer.start();
    let staging = Staging::new(req.out)?;
    write_bytes(&staging.path("trajectory.csv"), trajectory_csv(&found.trajectory.points).as_bytes())?;
    write_bytes(&staging.plan_path("plan.bin", rejected)?, &plan_body(&routed.plan)?)?;
    let path_xy: Vec<(f64, f64)> = routed.path.points.iter().map(|p| (p.x_m, p.y_m)).collect();
    if let Some(rgb) = seen.first_rgb.take() {
        overlay(&staging, inputs, seen, found, &path_xy, rgb)?;
    }
    plot(&staging, req, inputs, seen, found, &path_xy)?;
    timer.add("outputs", t);
    let mut staged = Staged { staging, annotated: false, note: None };
    if req.annotate_video {
        annotate(req, inputs, seen, found, &mut staged, timer)?;
    }
    Ok(staged)
}

/// `overlay.png`: the trajectory and the path on the first frame.
fn overlay(staging: &Staging, inputs: &Inputs, seen: &Observed, found: &Located, path_xy: &[(f64, f64)], mut rgb: Vec<u8>) -> Result<(), PipelineError> {
    let (w, h) = (inputs.info.width, inputs.info.height);
    let traj_xy = found.trajectory.xy();
    let mut c = Canvas { width: w, height: h, data: &mut rgb };
    let project = |xy: &[(f64, f64)]| -> Vec<(f64, f64)> { xy.iter().filter_map(|&(x, y)| pixel_in_frame(&inputs.camera, &seen.poses[0], x, y)).collect() };
    c.polyline(&project(&traj_xy), 2.0, TRAJECTORY_RGB);
    c.polyline(&project(path_xy), 4.0, PATH_RGB);
    if let (Some(s), Some(g)) = (project(path_xy).first().copied(), project(path_xy).last().copied()) {
        c.disc(s.0, s.1, 7.0, [30, 200, 60]);
        c.disc(g.0, g.1, 7.0, [230, 30, 30]);
    }
    save_png(&staging.path("overlay.png"), w, h, &rgb)?;
    Ok(())
}

/// `plot.png`: top-down path, trajectory, measurements, truth and the cameras.
fn plot(staging: &Staging, req: &ExtractRequest<'_>, inputs: &Inputs, seen: &Observed, found: &Located, path_xy: &[(f64, f64)]) -> Result<(), PipelineError> {
    let traj_xy = found.trajectory.xy();
    let measured: Vec<(f64, f64)> = found.trajectory.points.iter().filter_map(|p| p.measured_xy_m).collect();
    let truth_xy: Vec<(f64, f64)> = inputs.truth.as_ref().map(|t| t.iter().map(|&(_, x, y)| (x, y)).collect()).unwrap_or_default();
    let camera_xy: Vec<(f64, f64)> = seen
        .poses
        .iter()
        .map(|p| {
            let c = p.camera_position();
            (c.x, c.y)
        })
        .collect();
    let mut series = vec![
        Series { label: "planned path", points: path_xy, rgb: (255, 140, 0), line: true },
        Series { label: "smoothed trajectory", points: &traj_xy, rgb: (40, 120, 255), line: true },
        Series { label: "per-frame measurement", points: &measured, rgb: (120, 120, 120), line: false },
    ];
    if !truth_xy.is_empty() {
        series.push(Series { label: "ground truth", points: &truth_xy, rgb: (20, 160, 60), line: true });
    }
    let video_name = req.video.file_name().map_or_else(String::new, |f| f.to_string_lossy().into_owned());
    let title = format!("{} — {} ({})", req.robot.name.as_str(), video_name, found.trajectory.method.as_str());
    let plot = render_plot(1000, 720, &title, &series, &camera_xy).map_err(|message| ReportError::Render { file: "plot.png", message })?;
    save_png(&staging.path("plot.png"), 1000, 720, &plot)?;
    Ok(())
}

/// `annotated.mp4`: a second pass over the video with the box, the trajectory so far and the
/// robot's position drawn on every frame.
fn annotate(req: &mut ExtractRequest<'_>, inputs: &Inputs, seen: &Observed, found: &Located, staged: &mut Staged, timer: &mut Timer) -> Result<(), PipelineError> {
    let t = timer.start();
    if !video::ffmpeg_available() {
        staged.note = Some("annotated.mp4 not written: ffmpeg is not installed (apt-get install ffmpeg)");
        timer.add("annotate_encode", t);
        return Ok(());
    }
    let (w, h) = (inputs.info.width, inputs.info.height);
    let n = seen.per_frame.len();
    let traj_xy = found.trajectory.xy();
    // x264 "ultrafast": half veryfast's encode time here (a bigger file; a visualisation, not
    // the product). Frames wider than ANNOTATE_HALF_FROM_PX are drawn at full size and written
    // at half: a quarter of the pixels to encode.
    let half = w >= ANNOTATE_HALF_FROM_PX && w % 2 == 0 && h % 2 == 0;
    let (ow, oh) = if half { (w / 2, h / 2) } else { (w, h) };
    let mut writer = VideoWriter::create(staged.staging.path("annotated.mp4"), ow, oh, &WriterOptions { fps: inputs.fps(), preset: "ultrafast".into(), ..WriterOptions::default() })?;
    let mut small = video::Frame { index: 0, width: ow, height: oh, data: vec![0; ow as usize * oh as usize * 3] };
    timer.add("annotate_encode", t);
    let mut reader = video::Prefetch::new(video::open(req.video)?, 2);
    for k in 0.. {
        if req.cancel.is_cancelled() {
            return Err(PipelineError::Cancelled);
        }
        // The video is decoded a second time here rather than kept from pass 1 (that
        // would hold every frame in memory); the decode is timed on its own.
        let t = timer.start();
        let Some(frame) = reader.next() else { break };
        let mut frame = frame?;
        timer.add("annotate_decode", t);
        if k >= n {
            break;
        }
        let t = timer.start();
        let mut c = Canvas { width: frame.width, height: frame.height, data: &mut frame.data };
        if let Some(o) = found.observations.get(k)
            && let Some(b) = o.bbox
        {
            let col = if o.source == BoxSource::Detected { [40, 220, 60] } else { [250, 220, 0] };
            c.rect(b.u_min_px, b.v_min_px, b.u_max_px, b.v_max_px, 2.0, col);
        }
        let so_far: Vec<(f64, f64)> = traj_xy[..=k].iter().filter_map(|&(x, y)| pixel_in_frame(&inputs.camera, &seen.poses[k], x, y)).collect();
        c.polyline(&so_far, 3.0, [40, 120, 255]);
        if let Some((u, v)) = pixel_in_frame(&inputs.camera, &seen.poses[k], traj_xy[k].0, traj_xy[k].1) {
            c.disc(u, v, 6.0, [230, 30, 30]);
        }
        timer.add("annotate_draw", t);
        let t = timer.start();
        if half {
            halve(&frame, &mut small);
            writer.write(&small)?;
        } else {
            writer.write(&frame)?;
        }
        timer.add("annotate_encode", t);
        (req.progress)("annotated video", k as u64 + 1, n as u64);
    }
    let t = timer.start();
    writer.finish()?;
    timer.add("annotate_encode", t);
    staged.annotated = true;
    Ok(())
}
