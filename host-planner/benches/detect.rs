//! Per-frame detection time of the Rust path (letterbox + ONNX Runtime + decode/NMS) on
//! 1280x704 frames. Run by `host-planner/benches/detect_compare.sh`, which also times the same
//! model through ultralytics' `predict` and through onnxruntime-python with numpy, in one run.
//!
//! `cargo bench -p host-planner --bench detect -- [MODEL] [ITERATIONS]`
//! Prints one `rust-ort` line with per-stage medians in milliseconds and the input it ran (a
//! model with dynamic sizes gets the minimal rectangle; `BENCH_SQUARE=1` pads to the full square;
//! `BENCH_THREADS=N` sets the runtime's threads). Skips (prints SKIPPED) without ONNX Runtime or
//! the model. With OpenVINO installed (`pip install openvino==2026.5.0`) it also prints
//! `rust-openvino` (FP32) and `rust-openvino-bf16` lines: the same model, the same letterbox and
//! decoding, OpenVINO's CPU runtime instead of ONNX Runtime (`BENCH_OPENVINO=0` skips them).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // bench code

use std::path::PathBuf;
use std::time::{Duration, Instant};

use host_planner::detect::openvino::openvino_available;
use host_planner::detect::{onnxruntime_available, Detector, DetectorConfig, ExecutionProvider, PIP_PACKAGE};
use host_planner::video::{read_image, Frame};

fn median_ms(v: &mut [Duration]) -> f64 {
    v.sort();
    v[v.len() / 2].as_secs_f64() * 1e3
}

fn main() {
    let crate_dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let args: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with("--")).collect();
    let model = args.first().map(PathBuf::from).unwrap_or_else(|| crate_dir.join("models/robot-yolo11n.onnx"));
    let iters: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(30);
    if !onnxruntime_available() {
        println!("SKIPPED: ONNX Runtime not found; pip install {PIP_PACKAGE}");
        return;
    }
    if !model.is_file() {
        println!("SKIPPED: no model at {}", model.display());
        return;
    }
    let fixtures = crate_dir.join("tests/fixtures");
    let mut frames: Vec<Frame> = std::fs::read_dir(&fixtures)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with("scene-") && n.ends_with(".png")))
        .map(|p| read_image(p).unwrap())
        .filter(|f| (f.width, f.height) == (1280, 704))
        .collect();
    frames.sort_by_key(|f| f.data.len());
    assert!(!frames.is_empty(), "no 1280x704 scene-*.png in {}", fixtures.display());

    let threads = std::env::var("BENCH_THREADS").ok().and_then(|s| s.parse().ok());
    let square = std::env::var_os("BENCH_SQUARE").is_some_and(|v| v == "1");
    let mut runs = vec![("rust-ort", ExecutionProvider::Cpu)];
    if std::env::var_os("BENCH_OPENVINO").is_none_or(|v| v != "0") {
        if openvino_available() {
            runs.push(("rust-openvino", ExecutionProvider::OpenVino { bf16: false }));
            runs.push(("rust-openvino-bf16", ExecutionProvider::OpenVino { bf16: true }));
        } else {
            println!("SKIPPED-openvino: OpenVINO not found; pip install {}", host_planner::detect::openvino::PIP_PACKAGE);
        }
    }
    for (label, provider) in runs {
        let mut cfg = DetectorConfig::new(&model);
        cfg.intra_threads = threads;
        cfg.square_input = square;
        cfg.execution_provider = provider;
        bench(label, &cfg, &frames, iters);
    }
}

fn bench(label: &str, cfg: &DetectorConfig, frames: &[Frame], iters: usize) {
    let mut det = Detector::new(cfg).unwrap();
    for f in frames {
        det.detect(f).unwrap(); // warm-up (OpenVINO compiles for the input size here)
    }
    let (mut pre, mut inf, mut post, mut total) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut found = 0usize;
    for i in 0..iters {
        for f in frames {
            let t = Instant::now();
            let d = det.detect(f).unwrap();
            total.push(t.elapsed());
            let s = det.last_times();
            pre.push(s.preprocess);
            inf.push(s.inference);
            post.push(s.postprocess);
            if i == 0 {
                found += usize::from(!d.is_empty());
            }
        }
    }
    let lb = det.letterbox_for(1280, 704);
    println!(
        "{label} frames={} runs={} total_ms={:.2} preprocess_ms={:.3} inference_ms={:.2} postprocess_ms={:.3} frames_with_detections={} input={}x{}",
        frames.len(),
        total.len(),
        median_ms(&mut total),
        median_ms(&mut pre),
        median_ms(&mut inf),
        median_ms(&mut post),
        found,
        lb.input_w,
        lb.input_h
    );
}
