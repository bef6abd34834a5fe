//! Video in and out: MP4 round trip, probing, streaming, frame folders, and the errors for
//! missing, corrupt and truncated files.
//!
//! Tests that need `ffmpeg` print `SKIPPED: ...` and pass when it is missing, except under CI
//! (`CI` set, and not empty, `0` or `false`), where a missing ffmpeg is a failure.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code

#[path = "../../tests/support/ci.rs"]
mod ci;

use std::io::Write;
use std::path::{Path, PathBuf};

use host_planner::video::{
    ffmpeg_available, open, probe, probe_folder, Frame, FolderReader, VideoError, VideoReader, VideoWriter, WriterOptions,
};

fn in_ci() -> bool {
    ci::ci()
}

fn need_ffmpeg(test: &str) -> bool {
    if ffmpeg_available() {
        return true;
    }
    let reason = format!("{test}: ffmpeg/ffprobe not on PATH; install with `apt-get install ffmpeg`");
    assert!(!in_ci(), "{reason} (CI is set, so this is a failure)");
    let _ = writeln!(std::io::stderr(), "SKIPPED: {reason}");
    false
}

/// A fresh temporary folder for one test.
fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("dtn-video-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Frame `i`: a grey background with a coloured square that moves 4 px per frame.
fn synthetic(i: u64, w: u32, h: u32) -> Frame {
    let mut f = Frame::filled(i, w, h, [90, 90, 90]);
    let x0 = 8 + 4 * i as u32;
    for y in 20..44 {
        for x in x0..x0 + 24 {
            let k = ((y * w + x) * 3) as usize;
            f.data[k..k + 3].copy_from_slice(&[230, 40, 40]);
        }
    }
    f
}

fn write_video(path: &Path, n: u64, w: u32, h: u32) {
    let mut wr = VideoWriter::create(path, w, h, &WriterOptions { fps: 16.0, ..WriterOptions::default() }).unwrap();
    for i in 0..n {
        wr.write(&synthetic(i, w, h)).unwrap();
    }
    assert_eq!(wr.finish().unwrap(), n);
}

#[test]
fn mp4_round_trip_probe_and_stream() {
    if !need_ffmpeg("mp4_round_trip_probe_and_stream") {
        return;
    }
    let dir = tmp_dir("roundtrip");
    let path = dir.join("dream.mp4");
    write_video(&path, 24, 160, 96);
    let info = probe(&path).unwrap();
    assert_eq!((info.width, info.height, info.frame_count), (160, 96, 24));
    assert!((info.fps - 16.0).abs() < 1e-6, "{info:?}");
    assert_eq!(info.codec, "h264");

    let reader = open(&path).unwrap();
    assert!(matches!(reader, VideoReader::File(_)));
    let mut n = 0;
    for (i, frame) in reader.enumerate() {
        let frame = frame.unwrap();
        assert_eq!(frame.index, i as u64);
        assert_eq!(frame.data.len(), 160 * 96 * 3);
        // The square is where it was drawn (lossy codec: compare roughly).
        let x = 8 + 4 * i as u32 + 12;
        let p = frame.pixel(x, 32).unwrap();
        assert!(p[0] > 180 && p[1] < 90 && p[2] < 90, "frame {i}: centre of square {p:?}");
        let bg = frame.pixel(150, 80).unwrap();
        assert!(bg.iter().all(|c| (70..=110).contains(c)), "frame {i}: background {bg:?}");
        n += 1;
    }
    assert_eq!(n, 24);
}

#[test]
fn odd_sizes_are_padded_and_bad_frames_refused() {
    if !need_ffmpeg("odd_sizes_are_padded_and_bad_frames_refused") {
        return;
    }
    let dir = tmp_dir("odd");
    let path = dir.join("odd.mp4");
    let mut wr = VideoWriter::create(&path, 65, 49, &WriterOptions::default()).unwrap();
    let err = wr.write(&Frame::filled(0, 64, 48, [0, 0, 0])).unwrap_err();
    assert!(matches!(err, VideoError::BadFrame { frame: 0, expected_w: 65, found_w: 64, .. }), "{err:?}");
    for i in 0..3 {
        wr.write(&Frame::filled(i, 65, 49, [200, 100, 50])).unwrap();
    }
    assert_eq!(wr.finish().unwrap(), 3);
    let info = probe(&path).unwrap();
    assert_eq!((info.width, info.height, info.frame_count), (66, 50, 3));
}

#[test]
fn missing_file_is_named() {
    let err = probe("/nonexistent/dream.mp4").unwrap_err();
    assert_eq!(err, VideoError::NotFound { path: PathBuf::from("/nonexistent/dream.mp4") });
    assert!(err.to_string().contains("/nonexistent/dream.mp4"));
    assert!(open("/nonexistent/dream.mp4").is_err());
    assert!(matches!(open("/nonexistent/frames/"), Err(VideoError::NotFound { .. })));
}

#[test]
fn corrupt_file_is_unreadable_naming_the_file() {
    if !need_ffmpeg("corrupt_file_is_unreadable_naming_the_file") {
        return;
    }
    let dir = tmp_dir("corrupt");
    let path = dir.join("garbage.mp4");
    // Seeded garbage: not a container ffprobe knows.
    let mut x: u32 = 12345;
    let bytes: Vec<u8> = (0..20_000)
        .map(|_| {
            x = x.wrapping_mul(1_103_515_245).wrapping_add(12345);
            (x >> 16) as u8
        })
        .collect();
    std::fs::write(&path, bytes).unwrap();
    let err = open(&path).unwrap_err();
    assert!(matches!(err, VideoError::Unreadable { ref path, .. } if path.ends_with("garbage.mp4")), "{err:?}");
    assert!(err.to_string().contains("garbage.mp4"), "{err}");
}

#[test]
fn truncated_file_errors_at_the_missing_frame() {
    if !need_ffmpeg("truncated_file_errors_at_the_missing_frame") {
        return;
    }
    let dir = tmp_dir("truncated");
    let full = dir.join("full.mp4");
    write_video(&full, 40, 160, 96);
    let bytes = std::fs::read(&full).unwrap();
    // +faststart puts the index first, so a cut file still opens but its data ends early.
    let cut = dir.join("cut.mp4");
    std::fs::write(&cut, &bytes[..bytes.len() * 55 / 100]).unwrap();
    let info = probe(&cut).unwrap();
    assert_eq!(info.frame_count, 40, "the index still declares every frame");
    let mut ok = 0u64;
    let mut failure = None;
    for f in open(&cut).unwrap() {
        match f {
            Ok(_) => ok += 1,
            Err(e) => {
                failure = Some(e);
                break;
            }
        }
    }
    let err = failure.expect("a truncated file must end in an error, not a clean end");
    assert!(ok < 40, "decoded {ok} frames");
    match &err {
        VideoError::Truncated { path, frame, expected, .. } => {
            assert!(path.ends_with("cut.mp4"));
            assert_eq!(*frame, ok, "the error names the first frame that is missing");
            assert_eq!(*expected, 40);
        }
        VideoError::Decode { path, frame, .. } => {
            assert!(path.ends_with("cut.mp4"));
            assert_eq!(*frame, ok);
        }
        other => panic!("unexpected error {other:?}"),
    }
    let msg = err.to_string();
    assert!(msg.contains("cut.mp4") && msg.contains(&format!("frame {ok}")), "{msg}");

    // A file cut before its index cannot even be opened.
    let head = dir.join("head.mp4");
    std::fs::write(&head, &bytes[..200.min(bytes.len())]).unwrap();
    assert!(matches!(open(&head), Err(VideoError::Unreadable { .. })));
}

fn save_png(path: &Path, f: &Frame) {
    image::RgbImage::from_raw(f.width, f.height, f.data.clone()).unwrap().save(path).unwrap();
}

#[test]
fn frame_folder_in_natural_order() {
    let dir = tmp_dir("folder");
    for i in [0u64, 1, 2, 10, 11] {
        save_png(&dir.join(format!("frame_{i}.png")), &synthetic(i, 64, 48));
    }
    std::fs::write(dir.join("notes.txt"), "not a frame").unwrap();
    let info = probe_folder(&dir, 16.0).unwrap();
    assert_eq!((info.width, info.height, info.frame_count, info.codec.as_str()), (64, 48, 5, "png"));
    let reader = FolderReader::open(&dir, 16.0).unwrap();
    let names: Vec<String> = reader.files().iter().map(|p| p.file_name().unwrap().to_string_lossy().into_owned()).collect();
    assert_eq!(names, ["frame_0.png", "frame_1.png", "frame_2.png", "frame_10.png", "frame_11.png"]);
    let frames: Vec<Frame> = reader.map(|f| f.unwrap()).collect();
    assert_eq!(frames.len(), 5);
    assert_eq!(frames[3], Frame { index: 3, ..synthetic(10, 64, 48) }, "PNG is lossless");
    // open() on a folder streams it too.
    assert_eq!(open(&dir).unwrap().count(), 5);
}

#[test]
fn frame_folder_errors_name_file_and_frame() {
    let dir = tmp_dir("folder-bad");
    assert!(matches!(probe(&dir), Err(VideoError::EmptyFolder { .. })));
    save_png(&dir.join("f0.png"), &synthetic(0, 64, 48));
    save_png(&dir.join("f1.png"), &Frame::filled(1, 32, 48, [0, 0, 0]));
    std::fs::write(dir.join("f2.jpg"), b"not a jpeg at all").unwrap();
    let results: Vec<Result<Frame, VideoError>> = open(&dir).unwrap().collect();
    assert!(results[0].is_ok());
    let e1 = results[1].as_ref().unwrap_err();
    assert!(matches!(e1, VideoError::SizeMismatch { frame: 1, found_w: 32, expected_w: 64, .. }), "{e1:?}");
    assert!(e1.to_string().contains("f1.png"));
    let e2 = results[2].as_ref().unwrap_err();
    assert!(matches!(e2, VideoError::Decode { frame: 2, path, .. } if path.ends_with("f2.jpg")), "{e2:?}");
    assert!(e2.to_string().contains("frame 2"));
}

#[test]
fn jpeg_frames_decode() {
    let dir = tmp_dir("jpeg");
    let f = synthetic(0, 64, 48);
    image::RgbImage::from_raw(64, 48, f.data.clone()).unwrap().save(dir.join("a_001.jpg")).unwrap();
    let info = probe(&dir).unwrap();
    assert_eq!(info.codec, "jpeg");
    let g = open(&dir).unwrap().next().unwrap().unwrap();
    let p = g.pixel(20, 30).unwrap();
    assert!(p[0] > 180 && p[1] < 90, "{p:?}");
}
