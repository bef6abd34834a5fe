#!/usr/bin/env bash
# End-to-end speed of `dreamtonav extract` as a user runs it (release build, the shipped detector,
# the default outputs including annotated.mp4), against the clip's duration and against the
# previous whole-frame detection path (`--whole-frame`), measured in the same run, alternating the
# two so that the shared machine's load falls on both alike. Prints, per clip, the median wall
# time of each path, the ratio to real time, the speed-up over the whole-frame path, and the
# median seconds per stage (report.json's timings).
#
#   host-planner/benches/extract_speed.sh [CLIP_DIR ...] [-- EXTRA_EXTRACT_FLAGS]
#       (default: the CI slice of the unseen-style clips, host-planner/tests/fixtures/unseen-clips/*)
#   RUNS=5 host-planner/benches/extract_speed.sh ...     (runs per path; default 3)
#   BASELINE_BIN=/path/to/older/dreamtonav ...           (also time an older build, same flags)
set -euo pipefail
cd "$(dirname "$0")/../.."
export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-target}
cargo build --release -q -p host-planner --bin dreamtonav
BIN=$CARGO_TARGET_DIR/release/dreamtonav
CLIPS=()
EXTRA=()
while [ $# -gt 0 ]; do
  if [ "$1" = "--" ]; then shift; EXTRA=("$@"); break; fi
  CLIPS+=("$1"); shift
done
[ ${#CLIPS[@]} -eq 0 ] && CLIPS=(host-planner/tests/fixtures/unseen-clips/*/)
RUNS=${RUNS:-3}
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
echo "dreamtonav extract, release, $(nproc) cores, load average $(cut -d' ' -f1-3 /proc/loadavg); $RUNS runs per path, alternating"
for clip in "${CLIPS[@]}"; do
  clip=${clip%/}
  for r in $(seq "$RUNS"); do
    for path in crop whole ${BASELINE_BIN:+baseline}; do
      flags=()
      bin=$BIN
      [ "$path" = whole ] && flags=(--whole-frame)
      [ "$path" = baseline ] && bin=$BASELINE_BIN
      out="$WORK/$(basename "$clip")-$path-$r"
      start=$(date +%s.%N)
      "$bin" extract --video "$clip/video.mp4" --camera "$clip/camera.toml" --robot "$clip/robot.toml" --out "$out" \
        "${flags[@]}" "${EXTRA[@]}" --json > "$out.json" 2> "$out.err" || true
      end=$(date +%s.%N)
      echo "$start $end" > "$out.wall"
    done
  done
  python3 - "$WORK" "$clip" "$RUNS" <<'PY'
import json, os, statistics, subprocess, sys
work, clip, runs = sys.argv[1], sys.argv[2], int(sys.argv[3])
name = os.path.basename(clip)
probe = subprocess.run(["ffprobe", "-v", "error", "-select_streams", "v:0", "-count_frames", "-show_entries",
                        "stream=nb_read_frames,r_frame_rate,width,height", "-of", "json", os.path.join(clip, "video.mp4")],
                       capture_output=True, text=True, check=True)
st = json.loads(probe.stdout)["streams"][0]
num, den = st["r_frame_rate"].split("/")
duration = int(st["nb_read_frames"]) / (float(num) / float(den))
res = {}
paths = ["crop", "whole"] + (["baseline"] if os.path.exists(os.path.join(work, f"{name}-baseline-1.wall")) else [])
for path in paths:
    walls, stages = [], {}
    for r in range(1, runs + 1):
        base = os.path.join(work, f"{name}-{path}-{r}")
        a, b = map(float, open(base + ".wall").read().split())
        walls.append(b - a)
        rep = os.path.join(base, "report.json")
        if os.path.exists(rep):
            for s in json.load(open(rep))["timings_s"]["stages"]:
                stages.setdefault(s["stage"], []).append(s["seconds"])
    res[path] = (statistics.median(walls), {k: statistics.median(v) for k, v in stages.items()})
(wc, sc), (ww, sw) = res["crop"], res["whole"]
print(f"{name}: {st['width']}x{st['height']}, {st['nb_read_frames']} frames, {duration:.2f} s")
print(f"  crop tracking (default): {wc:6.2f} s = {duration / wc:5.2f}x real time, {ww / wc:4.2f}x the whole-frame path")
print(f"  whole frame (--whole-frame): {ww:6.2f} s = {duration / ww:5.2f}x real time")
if "baseline" in res:
    wb = res["baseline"][0]
    print(f"  baseline (BASELINE_BIN):   {wb:6.2f} s = {duration / wb:5.2f}x real time; crop tracking is {wb / wc:4.2f}x faster")
keys = sorted(set(sc) | set(sw))
print("  stage              crop s   whole s")
for k in keys:
    print(f"  {k:<17} {sc.get(k, 0.0):7.3f}  {sw.get(k, 0.0):7.3f}")
PY
done
