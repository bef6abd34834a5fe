#!/usr/bin/env bash
# The detection benchmark in one run: the same ONNX model on the same 1280x704 frames
# (host-planner/tests/fixtures/scene-*.png) through
#   1. the Rust path (letterbox + ort + decode/NMS; benches/detect.rs, release build), and the
#      same Rust path with OpenVINO's CPU runtime in place of ONNX Runtime (FP32 and BF16) when
#      the openvino package is installed,
#   2. onnxruntime-python with numpy pre/post-processing,
#   3. ultralytics' predict,
# and the Rust speed-up over each. Per-frame medians in ms (pre + inference + post).
#
#   bash host-planner/benches/detect_compare.sh [MODEL] [ITERATIONS]
# ULTRALYTICS_OPENVINO=DIR adds ultralytics on its own OpenVINO export of the same weights (a
# different file; it shows what the runtime alone changes).
# Needs: onnxruntime==1.31.1 (all), openvino==2026.5.0 (the OpenVINO rows), ultralytics + opencv (Python paths; see
# scripts/detector/requirements.txt). Never run in CI: speed is reported, not asserted.
set -euo pipefail
cd "$(dirname "$0")/.."
MODEL="${1:-$PWD/models/robot-yolo11n.onnx}"
ITERS="${2:-30}"
out=$(mktemp)
cargo bench -q -p host-planner --bench detect -- "$MODEL" "$ITERS" 2>/dev/null | grep -E "^(rust-|SKIPPED)" | tee "$out"
python3 scripts/detector/bench_python.py "$MODEL" "$ITERS" 2>/dev/null | grep -E "^(ort-python|ultralytics)" | tee -a "$out"
python3 - "$out" <<'EOF'
import sys
rows = {}
for line in open(sys.argv[1]):
    parts = line.split()
    if len(parts) < 2 or "=" not in parts[1]:
        continue
    rows[parts[0]] = {k: v for k, v in (p.split("=", 1) for p in parts[1:] if "=" in p)}
for rust in ("rust-ort", "rust-openvino", "rust-openvino-bf16"):
    if rust not in rows:
        continue
    r = float(rows[rust]["total_ms"])
    for k in ("ort-python", "ultralytics", "ultralytics-openvino"):
        if k in rows:
            print(f"speed-up of {rust} over {k}: {float(rows[k]['total_ms']) / r:.2f}x "
                  f"(inputs: rust {rows[rust].get('input', '?')}, {k} {rows[k].get('input', '?')})")
EOF
rm -f "$out"
