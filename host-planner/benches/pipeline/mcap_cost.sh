#!/usr/bin/env bash
# What run.mcap costs: whole `dreamtonav extract` runs (release build) with and without
# --no-mcap, alternated in one sitting so that the machine's noise falls on both alike; prints
# the wall-clock and CPU medians, their ratio and the median of the paired ratios.
#
#   host-planner/benches/pipeline/mcap_cost.sh [ROUNDS] [BIN ...]
#
# Default: 10 rounds on a built-in dream of the paper's quadruped course (planned first), the
# workspace's release binary. VIDEO, ROBOT and CAMERA (environment) measure another video. Give
# binaries (e.g. an older build's beside this one) to measure them in the same rounds.
set -euo pipefail
ROUNDS=${1:-10}
[[ $ROUNDS =~ ^[1-9][0-9]*$ ]] || { echo "mcap_cost.sh: ROUNDS must be a whole number > 0, got '$ROUNDS'" >&2; exit 2; }
shift $(( $# > 0 ? 1 : 0 ))
# Paths given relative to where the script was started from.
BINS=()
for b in "$@"; do BINS+=("$(realpath "$b")"); done
if [ -n "${VIDEO:-}" ]; then
  : "${ROBOT:?with VIDEO, set ROBOT (the robot file) too}" "${CAMERA:?with VIDEO, set CAMERA (the camera file) too}"
  VIDEO=$(realpath "$VIDEO") ROBOT=$(realpath "$ROBOT") CAMERA=$(realpath "$CAMERA")
fi
command -v /usr/bin/time > /dev/null || { echo "mcap_cost.sh: needs GNU time (apt-get install time)" >&2; exit 2; }
cd "$(dirname "$0")/../../.."
export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-target}
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
cargo build --release -q -p host-planner --bin dreamtonav
if [ -z "${VIDEO:-}" ]; then
  S=host-planner/eval/paper/quadruped-course
  "$CARGO_TARGET_DIR/release/dreamtonav" plan --image "$S/scene.png" --robot "$S/robot.toml" --camera "$S/camera.toml" \
    --prompt "$(sed -n 's/^prompt = "\(.*\)"/\1/p' "$S/scenario.toml")" --no-mcap --no-video --out "$WORK/dream" > /dev/null 2> "$WORK/plan.log" || { cat "$WORK/plan.log"; exit 1; }
  VIDEO=$(find "$WORK/dream" -name 'dream.mp4' -print -quit) ROBOT=$S/robot.toml CAMERA=$S/camera.toml
fi
[ ${#BINS[@]} -gt 0 ] || BINS=("$CARGO_TARGET_DIR/release/dreamtonav")
for r in $(seq 1 "$ROUNDS"); do
  for b in "${!BINS[@]}"; do
    for m in mcap no-mcap; do
      extra=(); [ $m = no-mcap ] && extra=(--no-mcap)
      /usr/bin/time -f "$b $m %e %U %S" -a -o "$WORK/times" "${BINS[$b]}" extract --video "$VIDEO" --robot "$ROBOT" \
        --camera "$CAMERA" --out "$WORK/out-$b-$m" "${extra[@]}" --json > /dev/null 2>&1 || { echo "extract failed (${BINS[$b]}, $m)"; exit 1; }
    done
  done
done
echo "dreamtonav extract with and without run.mcap, $ROUNDS rounds, $(nproc) cores (load average $(cut -d' ' -f1-3 /proc/loadavg))"
echo "video: $VIDEO ($(du -h "$WORK/out-0-mcap/run.mcap" | cut -f1) run.mcap)"
python3 - "$WORK/times" "${BINS[@]}" <<'PY'
import collections, statistics as st, sys
rows = collections.defaultdict(list)
for line in open(sys.argv[1]):
    b, m, e, u, s = line.split()
    rows[(int(b), m)].append((float(e), float(u) + float(s)))
for b, name in enumerate(sys.argv[2:]):
    for k, what in ((0, "wall"), (1, "CPU")):
        a = [x[k] for x in rows[(b, "mcap")]]
        c = [x[k] for x in rows[(b, "no-mcap")]]
        print(f"{name}: {what} median {st.median(a):.3f} s with run.mcap, {st.median(c):.3f} s without: "
              f"{100 * (st.median(a) / st.median(c) - 1):+.1f} % (paired median {100 * (st.median([x / y for x, y in zip(a, c)]) - 1):+.1f} %)")
PY
