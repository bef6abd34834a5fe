#!/usr/bin/env bash
# The detection benchmark in one run: the same ONNX model on the same 1280x704 frames
# (host-planner/tests/fixtures/scene-*.png) through
#   1. the Rust path (letterbox + ort + decode/NMS; benches/detect.rs, release build),
#   2. onnxruntime-python with numpy pre/post-processing,
#   3. ultralytics' predict,
# and the Rust speed-up over each. Per-frame medians in ms (pre + inference + post).
#
#   bash host-planner/benches/detect_compare.sh [MODEL] [ITERATIONS]
# Needs: onnxruntime==1.31.1 (all), ultralytics + opencv (Python paths; see
# scripts/detector/requirements.txt). Never run in CI: speed is reported, not asserted.
set -euo pipefail
cd "$(dirname "$0")/.."
MODEL="${1:-$PWD/models/robot-yolo11n.onnx}"
ITERS="${2:-30}"
out=$(mktemp)
cargo bench -q -p host-planner --bench detect -- "$MODEL" "$ITERS" 2>/dev/null | grep -E "^(rust-ort|SKIPPED)" | tee "$out"
python3 scripts/detector/bench_python.py "$MODEL" "$ITERS" 2>/dev/null | grep -E "^(ort-python|ultralytics)" | tee -a "$out"
python3 - "$out" <<'EOF'
import sys
rows = {}
for line in open(sys.argv[1]):
    parts = line.split()
    if len(parts) < 2 or "=" not in parts[1]:
        continue
    rows[parts[0]] = {k: v for k, v in (p.split("=", 1) for p in parts[1:] if "=" in p)}
if "rust-ort" in rows:
    r = float(rows["rust-ort"]["total_ms"])
    for k in ("ort-python", "ultralytics"):
        if k in rows:
            print(f"speed-up of rust-ort over {k}: {float(rows[k]['total_ms']) / r:.2f}x "
                  f"(inputs: rust {rows['rust-ort'].get('input', '?')}, {k} {rows[k].get('input', '?')})")
EOF
rm -f "$out"
