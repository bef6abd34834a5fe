"""Score detector candidates where it matters: the planner's tracks, not only box mAP.

    python3 eval_tracks.py MODEL.onnx [MODEL.onnx ...] [--provider cpu,openvino] [--bin target/release/dreamtonav]

For every model, runs `dreamtonav extract --model MODEL --ground-truth ...` on
- the four rendered eval videos (host-planner/assets/eval/*: a static and a moving camera, a UGV
  and an A1), and
- the three shipped examples through `dreamtonav demo --model MODEL` (the built-in refiner
  grounds the robot with the same detector, and the built-in dreamer cuts the robot out along
  that detection, so each model gets its own dream: scoring a model on another model's dreams
  hides what it does to the demo),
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


def eval_videos():
    out = []
    eval_dir = os.path.join(PLANNER, "assets", "eval")
    for name in sorted(os.listdir(eval_dir)):
        c = os.path.join(eval_dir, name)
        if os.path.isfile(os.path.join(c, "video.mp4")):
            out.append((name, os.path.join(c, "video.mp4"), os.path.join(c, "camera.toml"),
                        os.path.join(c, "robot.toml"), os.path.join(c, "truth.csv")))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("models", nargs="+")
    ap.add_argument("--bin", default=os.path.join(ROOT, "target", "release", "dreamtonav"))
    ap.add_argument("--provider", default="cpu", help="comma-separated `extract --provider` values to score each model with")
    a = ap.parse_args()
    if not os.path.isfile(a.bin):
        sys.exit(f"{a.bin} not found: build it with `cargo build --release -p host-planner`")
    with tempfile.TemporaryDirectory(prefix="dtn-eval-tracks-") as work:
        print(f"{'model':<44} {'provider':<14} {'case':<28} {'ATE m':>7} {'final m':>8} {'detected':>9} {'fit px':>7}")
        for m in a.models:
            for provider in a.provider.split(","):
                runs = []
                for name, video, camera, robot, truth in eval_videos():
                    runs.append((name, [a.bin, "extract", "--video", video, "--camera", camera, "--robot", robot,
                                        "--ground-truth", truth]))
                for ex in EXAMPLES:
                    runs.append(("demo:" + ex, [a.bin, "demo", "--example", ex]))
                for name, cmd in runs:
                    r = _json_out(cmd + ["--model", os.path.abspath(m), "--provider", provider,
                                         "--out", os.path.join(work, "x"), "--json"])
                    g, t = r["ground_truth"], r["trajectory"]
                    print(f"{os.path.relpath(m, ROOT)[-44:]:<44} {provider:<14} {name:<28} {g['ate_rmse_m']:7.3f} "
                          f"{g['final_position_error_m']:8.3f} {t['detected']:>4}/{t['frames']:<4} "
                          f"{t['mean_fit_rms_px']:7.2f}", flush=True)


if __name__ == "__main__":
    main()
