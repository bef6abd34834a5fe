"""Score detector candidates where it matters: the planner's tracks, not only box mAP.

    python3 eval_tracks.py MODEL.onnx [MODEL.onnx ...] [--bin target/release/dreamtonav]

For every model, runs `dreamtonav extract --model MODEL --ground-truth ...` on
- the four rendered eval videos (host-planner/assets/eval/*: a static and a moving camera, a UGV
  and an A1), and
- the built-in dreams of the three shipped examples (made once with `dreamtonav demo`; the dream
  does not depend on the detector, so every model sees the same frames),
and prints each track's ATE and final-position error against the truth (m), the frames detected
and the mean box-fit residual (px). Build the binary first: `cargo build --release -p host-planner`.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
PLANNER = os.path.abspath(os.path.join(HERE, "..", ".."))
ROOT = os.path.dirname(PLANNER)
EXAMPLES = ("ugv-red-blue", "ugv-cylinder", "quadruped-obstacles")


def _json_out(cmd):
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed ({p.returncode}):\n{p.stderr[-2000:]}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def cases(binary, work):
    out = []
    eval_dir = os.path.join(PLANNER, "assets", "eval")
    for name in sorted(os.listdir(eval_dir)):
        c = os.path.join(eval_dir, name)
        if os.path.isfile(os.path.join(c, "video.mp4")):
            out.append((name, os.path.join(c, "video.mp4"), os.path.join(c, "camera.toml"),
                        os.path.join(c, "robot.toml"), os.path.join(c, "truth.csv")))
    for ex in EXAMPLES:
        d = os.path.join(work, "demo-" + ex)
        _json_out([binary, "demo", "--example", ex, "--out", d, "--json"])
        e = os.path.join(PLANNER, "examples", ex)
        out.append(("dream:" + ex, os.path.join(d, "dream", "dream.mp4"), os.path.join(e, "camera.toml"),
                    os.path.join(e, "robot.toml"), os.path.join(d, "dream", "ground_truth.csv")))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("models", nargs="+")
    ap.add_argument("--bin", default=os.path.join(ROOT, "target", "release", "dreamtonav"))
    a = ap.parse_args()
    if not os.path.isfile(a.bin):
        sys.exit(f"{a.bin} not found: build it with `cargo build --release -p host-planner`")
    with tempfile.TemporaryDirectory(prefix="dtn-eval-tracks-") as work:
        cs = cases(a.bin, work)
        print(f"{'model':<44} {'case':<28} {'ATE m':>7} {'final m':>8} {'detected':>9} {'fit px':>7}")
        for m in a.models:
            for name, video, camera, robot, truth in cs:
                r = _json_out([a.bin, "extract", "--video", video, "--camera", camera, "--robot", robot,
                               "--ground-truth", truth, "--model", os.path.abspath(m),
                               "--out", os.path.join(work, "x"), "--json"])
                g, t = r["ground_truth"], r["trajectory"]
                print(f"{os.path.relpath(m, ROOT)[-44:]:<44} {name:<28} {g['ate_rmse_m']:7.3f} "
                      f"{g['final_position_error_m']:8.3f} {t['detected']:>4}/{t['frames']:<4} "
                      f"{t['mean_fit_rms_px']:7.2f}", flush=True)


if __name__ == "__main__":
    main()
