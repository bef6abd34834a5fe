//! Stage 4 of the extraction, the outputs: the files of [`crate::report`]'s table but
//! `report.json` and `plan.json` (stage 5 writes those last), into the run's staging folder.
//!
//! In: the [`Inputs`], what stages 1–3 made ([`Observed`], [`Located`], [`Routed`]). Out: a
//! [`Staged`] run — the [`Staging`] folder holding `trajectory.csv`, `plan.bin`, `overlay.png`,
//! `plot.png`, (when asked and ffmpeg is there) `annotated.mp4`, drawn from a second pass
//! over the video (written at half size for frames from [`ANNOTATE_HALF_FROM_PX`] wide), and
//! (when asked) `run.mcap` ([`crate::record`]), whose pictures come from that same pass where
//! there is one; pixels of the video's frames, positions in the plan frame (m).

use super::extract::{record_data, ExtractRequest, Timer, RUN_MCAP};
use crate::record::{Recorder, RunRecord};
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
    /// `run.mcap`, when asked for ([`crate::record`]).
    pub recording: Option<crate::record::Recorded>,
}

/// annotated.mp4 is written at half size from this frame width up, px.
pub const ANNOTATE_HALF_FROM_PX: u32 = 960;

/// run.mcap could not be written: an output error naming the file.
fn recording_failed(path: &std::path::Path, message: String) -> PipelineError {
    PipelineError::Report(ReportError::Io { path: path.to_path_buf(), message })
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
    let mcap_path = staging.path(RUN_MCAP);
    let mut staged = Staged { staging, annotated: false, note: None, recording: None };
    // run.mcap: its pictures from the annotated video's pass over the frames where there is one
    // (no third decode), else from a decode of its own.
    let data = req.record_mcap.then(|| record_data(req, seen, found, routed));
    let scene = req.dreamed.as_ref().map(|d| (d.scene_image.clone(), d.dream.transform));
    let run = data.as_ref().map(|d| RunRecord {
        video: req.video,
        camera: &inputs.camera,
        scene_image: scene.as_ref().map(|(p, t)| (p.as_path(), *t)),
        frames: &d.frames,
        plan: &d.plan,
        start_unix_ns: d.start_unix_ns,
    });
    let record_err = |e: crate::record::RecordError| recording_failed(&mcap_path, e.to_string());
    let mut recorder = match &run {
        Some(run) => {
            let t = timer.start();
            let rec = Recorder::create(&mcap_path, run).map_err(record_err)?;
            timer.add("mcap", t);
            Some(rec)
        }
        None => None,
    };
    if req.annotate_video {
        annotate(req, inputs, seen, found, &mut staged, recorder.as_mut(), timer)?;
    }
    if let Some(mut rec) = recorder {
        let t = timer.start();
        if !staged.annotated {
            rec.images_from_video().map_err(record_err)?;
        }
        staged.recording = Some(rec.finish().map_err(record_err)?);
        timer.add("mcap", t);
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
/// With a `recorder`, each clean frame is also shrunk here and handed to a thread that encodes
/// and writes it into run.mcap.
fn annotate(req: &mut ExtractRequest<'_>, inputs: &Inputs, seen: &Observed, found: &Located, staged: &mut Staged, recorder: Option<&mut Recorder<'_>>, timer: &mut Timer) -> Result<(), PipelineError> {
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
    // the product). Frames wider than ANNOTATE_HALF_FROM_PX are halved and drawn on at half
    // scale: a quarter of the pixels to draw and encode.
    let half = w >= ANNOTATE_HALF_FROM_PX && w % 2 == 0 && h % 2 == 0;
    let (ow, oh) = if half { (w / 2, h / 2) } else { (w, h) };
    let mut writer = VideoWriter::create(staged.staging.path("annotated.mp4"), ow, oh, &WriterOptions { fps: inputs.fps(), preset: "ultrafast".into(), ..WriterOptions::default() })?;
    let mut small = video::Frame { index: 0, width: ow, height: oh, data: vec![0; ow as usize * oh as usize * 3] };
    timer.add("annotate_encode", t);
    let mut reader = video::Prefetch::new(video::open(req.video)?, 2);
    let k_record = recorder.as_ref().map(|r| r.shrink_factor());
    // A few pictures (0.7 MB each at 640 px) may wait for the encoder.
    let (tx, rx) = std::sync::mpsc::sync_channel::<Option<image::RgbImage>>(4);
    std::thread::scope(|scope| -> Result<(), PipelineError> {
        let worker = recorder.map(|rec| {
            scope.spawn(move || -> Result<(), crate::record::RecordError> {
                for picture in rx {
                    rec.image(picture)?;
                }
                Ok(())
            })
        });
        let mut frames = || -> Result<(), PipelineError> {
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
                // Frames written at half size are halved before the drawing (once: the
                // recording's 640-px picture of a 1280-px frame is the same half frame, clean)
                // and drawn at half scale, a quarter of the pixels to draw on.
                let t = timer.start();
                if half {
                    video::halve(&frame, &mut small);
                }
                timer.add("annotate_encode", t);
                if let Some(kr) = k_record {
                    // The clean frame; a send fails only when the recording thread has stopped
                    // on an error, which its join below reports.
                    let t = timer.start();
                    let picture = if half && kr == 2 { image::RgbImage::from_raw(small.width, small.height, small.data.clone()) } else { Recorder::picture(kr, &frame) };
                    let _ = tx.send(picture);
                    timer.add("mcap", t);
                }
                let (out, scale) = if half { (&mut small, 0.5) } else { (&mut frame, 1.0) };
                // A full-size pixel position on the output frame (block means: (u + ½)·s − ½).
                let px = |u: f64| (u + 0.5) * scale - 0.5;
                let t = timer.start();
                let mut c = Canvas { width: out.width, height: out.height, data: &mut out.data };
                if let Some(o) = found.observations.get(k)
                    && let Some(b) = o.bbox
                {
                    let col = if o.source == BoxSource::Detected { [40, 220, 60] } else { [250, 220, 0] };
                    c.rect(px(b.u_min_px), px(b.v_min_px), px(b.u_max_px), px(b.v_max_px), (2.0 * scale).max(1.0), col);
                }
                let at = |x: f64, y: f64| pixel_in_frame(&inputs.camera, &seen.poses[k], x, y).map(|(u, v)| (px(u), px(v)));
                let so_far: Vec<(f64, f64)> = traj_xy[..=k].iter().filter_map(|&(x, y)| at(x, y)).collect();
                c.polyline(&so_far, 3.0 * scale, [40, 120, 255]);
                if let Some((u, v)) = at(traj_xy[k].0, traj_xy[k].1) {
                    c.disc(u, v, 6.0 * scale, [230, 30, 30]);
                }
                timer.add("annotate_draw", t);
                let t = timer.start();
                writer.write(out)?;
                timer.add("annotate_encode", t);
                (req.progress)("annotated video", k as u64 + 1, n as u64);
            }
            Ok(())
        };
        let frames = frames();
        drop(tx);
        let recorded = worker.map(|w| w.join());
        frames?;
        match recorded {
            Some(Ok(Err(e))) => Err(recording_failed(&staged.staging.path(RUN_MCAP), e.to_string())),
            Some(Err(_)) => Err(recording_failed(&staged.staging.path(RUN_MCAP), "the recording thread panicked".into())),
            _ => Ok(()),
        }
    })?;
    let t = timer.start();
    writer.finish()?;
    timer.add("annotate_encode", t);
    staged.annotated = true;
    Ok(())
}
