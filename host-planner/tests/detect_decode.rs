//! Decoding both YOLO output layouts from hand-built tensors, NMS, the letterbox round trip and
//! the robot track. Pure code: needs neither ONNX Runtime nor a model.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code

use host_planner::detect::decode::{decode_nms, decode_raw, nms, Candidate};
use host_planner::detect::track::{classes_for_kind, track_robot, TrackConfig, TrackState};
use host_planner::detect::{parse_names, BoxXyxy, Detection, ExecutionProvider, Letterbox, OutputLayout, PAD_VALUE};
use hw_config::robot::RobotKind;
use ndarray::Array3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A raw head (1, 4+nc, n) with the given anchors `(cx, cy, w, h, [scores])`, zeros elsewhere.
fn raw_head(nc: usize, n: usize, anchors: &[(usize, [f32; 4], Vec<f32>)]) -> Array3<f32> {
    let mut t = Array3::<f32>::zeros((1, 4 + nc, n));
    for (j, b, s) in anchors {
        for k in 0..4 {
            t[[0, k, *j]] = b[k];
        }
        for (c, v) in s.iter().enumerate() {
            t[[0, 4 + c, *j]] = *v;
        }
    }
    t
}

fn close(a: f32, b: f32, tol: f32) -> bool {
    (a - b).abs() <= tol
}

#[test]
fn raw_head_best_class_threshold_and_xyxy() {
    let t = raw_head(
        2,
        2100,
        &[
            (3, [100.0, 50.0, 20.0, 10.0], vec![0.1, 0.8]), // quadruped
            (9, [200.0, 150.0, 40.0, 60.0], vec![0.9, 0.3]), // ugv
            (11, [10.0, 10.0, 4.0, 4.0], vec![0.2, 0.24]),  // below 0.25
        ],
    );
    let c = decode_raw(t.view(), 0.25, 0.45, 300).unwrap();
    assert_eq!(c.len(), 2, "{c:?}");
    assert_eq!(c[0].class_id, 0);
    assert!(close(c[0].score, 0.9, 1e-6));
    assert_eq!(c[0].bbox, BoxXyxy { x0: 180.0, y0: 120.0, x1: 220.0, y1: 180.0 });
    assert_eq!(c[1].class_id, 1);
    assert_eq!(c[1].bbox, BoxXyxy { x0: 90.0, y0: 45.0, x1: 110.0, y1: 55.0 });
}

#[test]
fn raw_head_nms_is_per_class() {
    // Two overlapping ugv boxes (IoU ~0.8) and a quadruped box on top of them.
    let t = raw_head(
        2,
        64,
        &[
            (0, [100.0, 100.0, 50.0, 50.0], vec![0.9, 0.0]),
            (1, [103.0, 102.0, 50.0, 50.0], vec![0.8, 0.0]),
            (2, [101.0, 101.0, 50.0, 50.0], vec![0.0, 0.7]),
        ],
    );
    let c = decode_raw(t.view(), 0.25, 0.45, 300).unwrap();
    let classes: Vec<usize> = c.iter().map(|c| c.class_id).collect();
    assert_eq!(classes, vec![0, 1], "the weaker ugv goes, the quadruped stays: {c:?}");
    // With a loose IoU threshold the weaker box survives.
    let c = decode_raw(t.view(), 0.25, 0.95, 300).unwrap();
    assert_eq!(c.len(), 3);
    // max_det caps the count.
    assert_eq!(decode_raw(t.view(), 0.25, 0.95, 1).unwrap().len(), 1);
}

#[test]
fn raw_head_ignores_nan_and_degenerate_boxes() {
    let t = raw_head(
        1,
        8,
        &[(0, [10.0, 10.0, 0.0, 5.0], vec![0.9]), (1, [10.0, 10.0, 5.0, 5.0], vec![f32::NAN]), (2, [5.0, 5.0, 2.0, 2.0], vec![0.5])],
    );
    let c = decode_raw(t.view(), 0.25, 0.45, 300).unwrap();
    assert_eq!(c.len(), 1);
    assert_eq!(c[0].bbox, BoxXyxy { x0: 4.0, y0: 4.0, x1: 6.0, y1: 6.0 });
}

#[test]
fn nms_export_rows() {
    let mut t = Array3::<f32>::zeros((1, 300, 6));
    let rows = [[10.0, 20.0, 30.0, 60.0, 0.5, 1.0], [100.0, 100.0, 150.0, 140.0, 0.95, 0.0], [1.0, 1.0, 2.0, 2.0, 0.1, 0.0]];
    for (i, r) in rows.iter().enumerate() {
        for k in 0..6 {
            t[[0, i, k]] = r[k];
        }
    }
    let c = decode_nms(t.view(), 0.25, 300).unwrap();
    assert_eq!(
        c,
        vec![
            Candidate { bbox: BoxXyxy { x0: 100.0, y0: 100.0, x1: 150.0, y1: 140.0 }, score: 0.95, class_id: 0 },
            Candidate { bbox: BoxXyxy { x0: 10.0, y0: 20.0, x1: 30.0, y1: 60.0 }, score: 0.5, class_id: 1 },
        ]
    );
    assert!(decode_nms(Array3::<f32>::zeros((1, 300, 7)).view(), 0.25, 300).is_err());
}

#[test]
fn layout_from_shape() {
    assert_eq!(OutputLayout::from_shape(&[1, 6, 2100], Some(2)).unwrap(), OutputLayout::Raw { classes: 2, anchors: 2100 });
    assert_eq!(OutputLayout::from_shape(&[1, 300, 6], Some(2)).unwrap(), OutputLayout::Nms { rows: 300 });
    assert_eq!(OutputLayout::from_shape(&[1, 84, 8400], None).unwrap(), OutputLayout::Raw { classes: 80, anchors: 8400 });
    assert_eq!(OutputLayout::from_shape(&[1, 300, 6], None).unwrap(), OutputLayout::Nms { rows: 300 });
    assert!(OutputLayout::from_shape(&[1, 7, 2100], Some(2)).is_err());
    assert!(OutputLayout::from_shape(&[2, 6, 2100], Some(2)).is_err());
    assert!(OutputLayout::from_shape(&[6, 2100], Some(2)).is_err());
}

#[test]
fn nms_keeps_best_first() {
    let b = |x: f32, s: f32, c: usize| Candidate { bbox: BoxXyxy { x0: x, y0: 0.0, x1: x + 10.0, y1: 10.0 }, score: s, class_id: c };
    let kept = nms(vec![b(0.0, 0.5, 0), b(1.0, 0.9, 0), b(30.0, 0.7, 0)], 0.45, 10);
    assert_eq!(kept, vec![b(1.0, 0.9, 0), b(30.0, 0.7, 0)]);
}

#[test]
fn letterbox_geometry_matches_ultralytics() {
    // 1280x704 into 320x320: r = 0.25, resized 320x176, dh = 72 -> top = round(71.9) = 72.
    let lb = Letterbox::new(1280, 704, 320, 320);
    assert!(close(lb.scale, 0.25, 1e-7));
    assert_eq!((lb.resized_w, lb.resized_h, lb.pad_left, lb.pad_top), (320, 176, 0, 72));
    // 640x480 into 320x320: r = 0.5, 320x240, dh = 40.
    let lb = Letterbox::new(640, 480, 320, 320);
    assert_eq!((lb.resized_w, lb.resized_h, lb.pad_left, lb.pad_top), (320, 240, 0, 40));
    // A tall frame pads left/right; odd padding goes to the right (round(dw - 0.1)).
    let lb = Letterbox::new(100, 321, 320, 320);
    assert_eq!(lb.resized_h, 320);
    assert_eq!(lb.resized_w, 100);
    assert_eq!(lb.pad_left, 110);
}

#[test]
fn min_rect_letterbox_matches_ultralytics_auto() {
    // 1280x704, imgsz 320, stride 32: r = 0.25, resized 320x176, dh = 144 % 32 = 16 -> 320x192, top 8.
    let lb = Letterbox::min_rect(1280, 704, 320, 320, 32);
    assert!(close(lb.scale, 0.25, 1e-7));
    assert_eq!((lb.input_w, lb.input_h, lb.resized_w, lb.resized_h, lb.pad_left, lb.pad_top), (320, 192, 320, 176, 0, 8));
    assert_eq!(lb.tensor_len(), 3 * 320 * 192);
    // 640x480: 320x240, dh = 80 % 32 = 16 -> 320x256, top 8.
    let lb = Letterbox::min_rect(640, 480, 320, 320, 32);
    assert_eq!((lb.input_w, lb.input_h, lb.pad_top), (320, 256, 8));
    // A tall frame: 100x321 -> 100x320, dw = 220 % 32 = 28 -> 128x320, left round(13.9) = 14.
    let lb = Letterbox::min_rect(100, 321, 320, 320, 32);
    assert_eq!((lb.input_w, lb.input_h, lb.resized_w, lb.pad_left), (128, 320, 100, 14));
    // Odd padding: 1000x562 -> 320x180 (179.84 rounds up), dh = 140 % 32 = 12 -> 192, top 6.
    let lb = Letterbox::min_rect(1000, 562, 320, 320, 32);
    assert_eq!((lb.input_h, lb.resized_h, lb.pad_top), (192, 180, 6));
    // The full square when the stride does not divide the padding away, and stride 0 taken as 1.
    let lb = Letterbox::min_rect(1280, 704, 320, 320, 1);
    assert_eq!((lb.input_w, lb.input_h), (320, 176));
    assert_eq!(Letterbox::min_rect(1280, 704, 320, 320, 0), lb);
    // The same scale and frame pixels as the square letterbox, only less padding.
    let sq = Letterbox::new(1280, 704, 320, 320);
    let re = Letterbox::min_rect(1280, 704, 320, 320, 32);
    assert_eq!((sq.scale, sq.resized_w, sq.resized_h), (re.scale, re.resized_w, re.resized_h));
}

/// A frame point lands inside the network input and maps back to itself.
fn assert_point_round_trip(lb: &Letterbox, x: f32, y: f32) {
    let (ix, iy) = lb.input_from_frame(x, y);
    let size = (lb.frame_w, lb.frame_h, lb.input_w, lb.input_h);
    assert!((0.0..=lb.input_w as f32).contains(&ix) && (0.0..=lb.input_h as f32).contains(&iy), "{size:?}: ({ix}, {iy})");
    let (bx, by) = lb.frame_from_input(ix, iy);
    assert!(close(bx, x, 1e-2 * (1.0 + x.abs() * 1e-3)) && close(by, y, 1e-2 * (1.0 + y.abs() * 1e-3)), "{size:?}");
}

#[test]
fn min_rect_round_trip_stays_inside_the_input() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for _ in 0..200 {
        let fw = rng.random_range(16..2000);
        let fh = rng.random_range(16..2000);
        let lb = Letterbox::min_rect(fw, fh, 320, 320, 32);
        assert!(lb.input_w <= 320 && lb.input_h <= 320 && lb.input_w >= lb.resized_w && lb.input_h >= lb.resized_h);
        assert!(lb.input_w.is_multiple_of(32) && lb.input_h.is_multiple_of(32), "{fw}x{fh}: {lb:?}");
        let (x, y) = (rng.random_range(0.0..fw as f32), rng.random_range(0.0..fh as f32));
        assert_point_round_trip(&lb, x, y);
        // The tensor fills without a size mismatch.
        let rgb = vec![200u8; (fw * fh * 3) as usize];
        let mut t = vec![0.0f32; lb.tensor_len()];
        assert!(lb.fill_tensor(&rgb, &mut t));
    }
}

#[test]
fn letterbox_round_trip_points_and_boxes() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for _ in 0..200 {
        let fw = rng.random_range(16..2000);
        let fh = rng.random_range(16..2000);
        let lb = Letterbox::new(fw, fh, 320, 320);
        let x = rng.random_range(0.0..fw as f32);
        let y = rng.random_range(0.0..fh as f32);
        assert_point_round_trip(&lb, x, y);
        let b = BoxXyxy { x0: x * 0.5, y0: y * 0.5, x1: x, y1: y };
        let (a0, b0) = lb.input_from_frame(b.x0, b.y0);
        let (a1, b1) = lb.input_from_frame(b.x1, b.y1);
        let back = lb.box_frame_from_input(BoxXyxy { x0: a0, y0: b0, x1: a1, y1: b1 });
        assert!(back.iou(&b) > 0.999 || b.area() < 1.0, "{b:?} -> {back:?}");
    }
}

#[test]
fn letterbox_tensor_pads_with_114_and_keeps_colours() {
    // A 64x32 frame: left half red, right half blue; into 32x32 -> resized 32x16, pad 8 top/bottom.
    let (w, h) = (64u32, 32u32);
    let mut rgb = vec![0u8; (w * h * 3) as usize];
    for y in 0..h {
        for x in 0..w {
            let i = ((y * w + x) * 3) as usize;
            if x < w / 2 {
                rgb[i] = 255;
            } else {
                rgb[i + 2] = 255;
            }
        }
    }
    let lb = Letterbox::new(w, h, 32, 32);
    assert_eq!((lb.resized_w, lb.resized_h, lb.pad_top), (32, 16, 8));
    let mut t = vec![0.0f32; lb.tensor_len()];
    assert!(lb.fill_tensor(&rgb, &mut t));
    let at = |c: usize, y: usize, x: usize| t[c * 32 * 32 + y * 32 + x];
    let pad = PAD_VALUE as f32 / 255.0;
    for c in 0..3 {
        assert!(close(at(c, 0, 5), pad, 1e-6) && close(at(c, 31, 20), pad, 1e-6) && close(at(c, 7, 0), pad, 1e-6));
    }
    // Inside: red on the left, blue on the right, in [0, 1].
    assert!(close(at(0, 16, 3), 1.0, 1e-5) && close(at(2, 16, 3), 0.0, 1e-5));
    assert!(close(at(0, 16, 28), 0.0, 1e-5) && close(at(2, 16, 28), 1.0, 1e-5));
    // The column straddling the edge blends (bilinear).
    assert!(at(0, 16, 15) > 0.0 && at(2, 16, 16) > 0.0);
    // Wrong sizes are refused.
    assert!(!lb.fill_tensor(&rgb[1..], &mut t));
}

#[test]
fn letterbox_bilinear_matches_opencv_reference_on_a_ramp() {
    // A horizontal ramp 0..255 over 256 px, halved to 128 px: OpenCV INTER_LINEAR gives the mean
    // of each pixel pair, i.e. 2k + 0.5 for output column k (cross-checked with cv2.resize).
    let (w, h) = (256u32, 2u32);
    let mut rgb = vec![0u8; (w * h * 3) as usize];
    for y in 0..h {
        for x in 0..w {
            let i = ((y * w + x) * 3) as usize;
            rgb[i] = x as u8;
            rgb[i + 1] = x as u8;
            rgb[i + 2] = x as u8;
        }
    }
    let lb = Letterbox::new(w, h, 128, 1);
    let mut t = vec![0.0f32; lb.tensor_len()];
    assert!(lb.fill_tensor(&rgb, &mut t));
    for k in [0usize, 1, 50, 127] {
        assert!(close(t[k] * 255.0, 2.0 * k as f32 + 0.5, 1e-3), "column {k}: {}", t[k] * 255.0);
    }
}

#[test]
fn class_names_and_providers() {
    assert_eq!(parse_names("{0: 'ugv', 1: 'quadruped'}").unwrap(), vec!["ugv", "quadruped"]);
    assert_eq!(ExecutionProvider::parse("cpu").unwrap(), ExecutionProvider::Cpu);
    assert_eq!(ExecutionProvider::parse("CUDA:1").unwrap(), ExecutionProvider::Cuda { device_id: 1 });
    assert_eq!(ExecutionProvider::parse("tensorrt-fp16").unwrap(), ExecutionProvider::TensorRt { device_id: 0, fp16: true });
    assert!(ExecutionProvider::parse("tpu").is_err());
}

fn det(class: &str, score: f32, cx: f32, cy: f32, size: f32) -> Detection {
    Detection {
        class_id: usize::from(class != "ugv"),
        class_name: class.to_string(),
        score,
        bbox: BoxXyxy { x0: cx - size / 2.0, y0: cy - size / 2.0, x1: cx + size / 2.0, y1: cy + size / 2.0 },
    }
}

#[test]
fn track_follows_the_robot_class_and_bridges_short_gaps() {
    assert_eq!(classes_for_kind(RobotKind::DiffDrive), &["ugv"]);
    assert_eq!(classes_for_kind(RobotKind::Quadruped), &["quadruped"]);
    let cfg = TrackConfig::for_kind(RobotKind::DiffDrive);
    // The ugv moves 10 px/frame to the right; a quadruped distractor scores higher; frames 4-5
    // have no ugv; frame 7 has a far-away ugv false positive plus the real one.
    let mut frames: Vec<Vec<Detection>> = Vec::new();
    for f in 0..10 {
        let x = 100.0 + 10.0 * f as f32;
        let mut d = vec![det("quadruped", 0.95, 600.0, 300.0, 80.0)];
        if f != 4 && f != 5 {
            d.push(det("ugv", 0.8, x, 200.0, 60.0));
        }
        if f == 7 {
            d.push(det("ugv", 0.99, 900.0, 600.0, 60.0));
        }
        frames.push(d);
    }
    let track = track_robot(&frames, &cfg);
    assert_eq!(track.points.len(), 10);
    assert_eq!(track.counts(), (8, 2, 0));
    for p in &track.points {
        let b = p.bbox.unwrap();
        let (cx, _) = b.center();
        assert!(close(cx, 100.0 + 10.0 * p.frame as f32, 1e-3), "frame {}: {cx} ({:?})", p.frame, p.state);
    }
    assert_eq!(track.points[4].state, TrackState::Bridged);
    assert_eq!(track.points[5].state, TrackState::Bridged);
    assert!(matches!(track.points[7].state, TrackState::Detected { score } if close(score, 0.8, 1e-6)));
}

#[test]
fn track_leaves_long_gaps_and_ends_missing_and_reacquires() {
    let mut cfg = TrackConfig::for_kind(RobotKind::Quadruped);
    cfg.max_gap_frames = 2;
    let mut frames: Vec<Vec<Detection>> = vec![Vec::new(); 12];
    frames[1] = vec![det("quadruped", 0.9, 100.0, 100.0, 50.0)];
    frames[2] = vec![det("quadruped", 0.9, 105.0, 100.0, 50.0)];
    // frames 3..=6 empty: a gap of 4 > 2
    frames[7] = vec![det("quadruped", 0.9, 400.0, 300.0, 50.0)]; // far away, but after a long gap: re-acquired
    frames[8] = vec![det("quadruped", 0.9, 405.0, 300.0, 50.0), det("ugv", 0.99, 405.0, 300.0, 50.0)];
    let track = track_robot(&frames, &cfg);
    let states: Vec<&TrackState> = track.points.iter().map(|p| &p.state).collect();
    assert_eq!(*states[0], TrackState::Missing);
    assert!(matches!(states[1], TrackState::Detected { .. }));
    for p in &track.points[3..=6] {
        assert_eq!(p.state, TrackState::Missing, "frame {}", p.frame);
        assert!(p.bbox.is_none());
    }
    assert!(matches!(states[7], TrackState::Detected { .. }));
    assert!(matches!(states[8], TrackState::Detected { .. }));
    assert_eq!(*states[11], TrackState::Missing);
}

#[test]
fn track_gate_rejects_jumps_and_size_changes() {
    let cfg = TrackConfig::for_kind(RobotKind::DiffDrive);
    let frames = vec![
        vec![det("ugv", 0.9, 100.0, 100.0, 40.0)],
        vec![det("ugv", 0.9, 160.0, 100.0, 40.0)], // 60 px > 0.5 * 56.6 px: rejected
        vec![det("ugv", 0.9, 104.0, 100.0, 120.0)], // 3x larger: rejected
        vec![det("ugv", 0.9, 106.0, 100.0, 42.0)],
    ];
    let track = track_robot(&frames, &cfg);
    assert_eq!(track.points[1].state, TrackState::Bridged);
    assert_eq!(track.points[2].state, TrackState::Bridged);
    assert!(matches!(track.points[3].state, TrackState::Detected { .. }));
}
