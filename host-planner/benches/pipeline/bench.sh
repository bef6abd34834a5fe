#!/usr/bin/env bash
# Speed per stage and peak RSS of `dreamtonav extract` (release build) on a 93-frame 1280x704
# rendered video (stages grouped: detection = model load + inference; the pipeline = probe,
# decode, camera motion, trajectory, path, outputs; annotated.mp4 = its second decode, drawing
# and encoding, reported apart since --no-video skips it), then on the same video played forward-backward (186 and 372 frames) to show
# that memory stays flat as videos get longer. Uses the shipped detector when it and ONNX
# Runtime are present, else the renderer's boxes (then "detect" is ~0 and says so).
#
#   host-planner/benches/pipeline/bench.sh [CASE_DIR]    (default host-planner/assets/eval/ugv-dolly)
set -euo pipefail
cd "$(dirname "$0")/../../.."
export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-target}
cargo build --release -q -p host-planner --bin dreamtonav
BIN=$CARGO_TARGET_DIR/release/dreamtonav
CASE=${1:-host-planner/assets/eval/ugv-dolly}
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
MODEL=host-planner/models/robot-yolo11n.onnx
if [ -f "$MODEL" ] && python3 -c "import onnxruntime" 2>/dev/null; then
  DET=(--model "$MODEL"); DETNAME="YOLO11n ONNX (CPU)"
else
  DET=(--boxes BOXES); DETNAME="renderer boxes (detector model or onnxruntime missing)"
fi
# Longer videos: forward, backward, forward, ... (the robot's path stays continuous).
python3 - "$CASE" "$WORK" <<'PY'
import subprocess, sys, os
case, work = sys.argv[1], sys.argv[2]
rows = open(os.path.join(case, "boxes.csv")).read().split("\n")[1:]
rows = [r for r in rows if r.strip()]
n = 93
by = {int(r.split(",")[0]): r.split(",", 1)[1] for r in rows}
for reps in (2, 4):
    order = []
    for k in range(reps):
        order += list(range(n)) if k % 2 == 0 else list(range(n - 1, -1, -1))
    with open(os.path.join(work, f"boxes{reps}.csv"), "w") as f:
        f.write("frame,x0,y0,x1,y1\n")
        for i, src in enumerate(order):
            if src in by:
                f.write(f"{i},{by[src]}\n")
    parts = "".join(f"[{'0' if k % 2 == 0 else 'r'}{k}]" for k in range(reps))
    split = f"[0]split={reps}" + "".join(f"[s{k}]" for k in range(reps)) + ";"
    chains = "".join(f"[s{k}]{'copy' if k % 2 == 0 else 'reverse'}[{'0' if k % 2 == 0 else 'r'}{k}];" for k in range(reps))
    fc = split + chains + parts + f"concat=n={reps}:v=1[v]"
    subprocess.run(["ffmpeg", "-y", "-loglevel", "error", "-i", os.path.join(case, "video.mp4"), "-filter_complex", fc, "-map", "[v]",
                    "-c:v", "libx264", "-crf", "18", "-pix_fmt", "yuv420p", os.path.join(work, f"video{reps}.mp4")], check=True)
PY
run() { # video boxes out [extra args]
  local args=("${DET[@]}")
  [ "${args[0]}" = "--boxes" ] && args=(--boxes "$2")
  /usr/bin/env time -f "%M" -o "$3.rss" "$BIN" extract --video "$1" --robot "$CASE/robot.toml" --camera "$CASE/camera.toml" \
    "${args[@]}" --out "$3" "${@:4}" --json > "$3.json" 2>/dev/null || { echo "extract failed on $1"; cat "$3.json"; exit 1; }
}
# Three runs of the 93-frame video with annotated.mp4 (the machine is shared: per stage, the
# fastest of the three is reported), then the longer videos without it, for memory.
for r in 1 2 3; do run "$CASE/video.mp4" "$CASE/boxes.csv" "$WORK/o1-$r"; done
run "$WORK/video2.mp4" "$WORK/boxes2.csv" "$WORK/o2" --no-video
run "$WORK/video4.mp4" "$WORK/boxes4.csv" "$WORK/o4" --no-video
echo "dreamtonav extract, release, $(nproc) cores (load average $(cut -d' ' -f1-3 /proc/loadavg)), detections: $DETNAME"
echo "video: $CASE/video.mp4 (93 frames, 1280x704); per stage the fastest of 3 runs"
python3 - "$WORK" <<'PY'
import json, sys, os
w = sys.argv[1]
runs = [json.load(open(os.path.join(w, f"o1-{r}", "report.json"))) for r in (1, 2, 3)]
n = runs[0]["video"]["frames"]
names = [s["stage"] for s in runs[0]["timings_s"]["stages"]]
st = {k: min(next(s["seconds"] for s in r["timings_s"]["stages"] if s["stage"] == k) for r in runs) for k in names}
groups = [
    ("detection", ["detector_load", "detect"]),
    ("pipeline", ["probe", "decode", "camera_motion", "trajectory", "path", "outputs"]),
    ("annotated.mp4", ["annotate_decode", "annotate_draw", "annotate_encode"]),
]
print(f"{'stage':<16} {'total s':>8} {'ms/frame':>9}")
for g, ks in groups:
    print(f"-- {g}")
    for k in ks:
        if k in st:
            print(f"{k:<16} {st[k]:>8.3f} {1000 * st[k] / n:>9.2f}")
det = st.get("detect", 0.0)
pipe = sum(st.get(k, 0.0) for k in groups[1][1])
ann = sum(st.get(k, 0.0) for k in groups[2][1])
if det > 0.05:
    print(f"all but detection, without annotated.mp4: {1000 * pipe / n:6.2f} ms/frame = {pipe / det:.2f}x detection (goal < 0.5x)")
    print(f"all but detection, with annotated.mp4:    {1000 * (pipe + ann) / n:6.2f} ms/frame = {(pipe + ann) / det:.2f}x detection")
    print(f"  (detection: {1000 * det / n:.2f} ms/frame, plus {st.get('detector_load', 0.0):.2f} s model load once)")
else:
    print(f"all but detection: {1000 * pipe / n:.2f} ms/frame without annotated.mp4, {1000 * (pipe + ann) / n:.2f} with")
for tag, frames in (("o1-1", 93), ("o2", 186), ("o4", 372)):
    kb = int(open(os.path.join(w, tag + ".rss")).read().split()[-1])
    print(f"peak RSS, {frames:>3} frames: {kb / 1024:.0f} MiB" + (" (with annotated.mp4)" if tag == "o1-1" else ""))
PY
