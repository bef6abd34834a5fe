"""Runs `dreamtonav extract` on every clip of a `make_clips.py` set, for both pose methods, and
prints the issue's table: clips that end in an error (and the error), mean ATE with a static and a
moving camera, the median final-position error, the start-yaw error of the plan and of the
trajectory's first frame, and the wall time against the clip's duration.

    python3 host-planner/scripts/unseen/eval_clips.py CLIPS_DIR [--bin target/release/dreamtonav]
        [--extra "--no-video"] [--json OUT.json]

Run as a user runs `extract` (annotated.mp4 included unless --extra says otherwise).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time


def wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def run_clip(binary: str, clip: str, method: str, extra: list[str], out: str) -> dict:
    meta = json.load(open(os.path.join(clip, "clip.json")))
    truth = [line.split(",") for line in open(os.path.join(clip, "truth.csv")).read().split("\n")[1:] if line.strip()]
    cmd = [binary, "extract", "--video", os.path.join(clip, "video.mp4"), "--camera", os.path.join(clip, "camera.toml"),
           "--robot", os.path.join(clip, "robot.toml"), "--ground-truth", os.path.join(clip, "truth.csv"), "--out", out,
           "--method", method, "--json"] + extra
    t0 = time.monotonic()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.monotonic() - t0
    row = dict(clip=os.path.basename(clip), method=method, rc=proc.returncode, wall_s=wall,
               duration_s=meta["frames"] / meta["fps"], moving=meta["moving_camera"], error=None)
    report_path = os.path.join(out, "report.json")
    if proc.returncode not in (0, 11) or not os.path.exists(report_path):
        err = proc.stderr.strip().split("\n")[-1] if proc.stderr.strip() else proc.stdout.strip()[-300:]
        row["error"] = err
        return row
    rep = json.load(open(report_path))
    if proc.returncode == 11:
        failed = [c["check"] for c in (rep.get("verification") or {}).get("checks", []) if not c.get("passed", True)]
        row["error"] = "dream rejected: " + ", ".join(failed)
    g = rep.get("ground_truth") or {}
    row["ate_m"] = g.get("ate_rmse_m")
    row["final_m"] = g.get("final_position_error_m")
    row["max_m"] = g.get("max_error_m")
    yaw_truth = float(truth[0][4])
    start = rep["path"]["start"].get("yaw_rad")
    row["plan_start_yaw_err"] = wrap(start - yaw_truth) if start is not None else None
    row["fit_start_yaw_err"] = wrap(rep["per_frame"][0]["yaw"] - yaw_truth)
    row["detected"] = rep["detection"]["detected"]
    row["bridged"] = rep["detection"]["bridged"]
    row["stages"] = {s["stage"]: s["seconds"] for s in rep["timings_s"]["stages"]}
    row["search"] = rep["detection"].get("search")
    return row


def summarize(rows: list[dict]) -> None:
    for method in sorted({r["method"] for r in rows}):
        rs = [r for r in rows if r["method"] == method]
        ok = [r for r in rs if r.get("ate_m") is not None]
        errors = [r for r in rs if r["error"]]
        st = [r["ate_m"] for r in ok if not r["moving"]]
        mv = [r["ate_m"] for r in ok if r["moving"]]
        fin = [r["final_m"] for r in ok]
        ratio = [r["duration_s"] / r["wall_s"] for r in rs]
        plan_yaw = [abs(r["plan_start_yaw_err"]) for r in ok if r["plan_start_yaw_err"] is not None]
        fit_yaw = [abs(r["fit_start_yaw_err"]) for r in ok]
        f = lambda v: f"{v:.3f}" if v is not None else "-"  # noqa: E731
        print(f"== {method}")
        print(f"clips that end in an error: {len(errors)} of {len(rs)}" + "".join(f"\n   {r['clip']}: {r['error']}" for r in errors))
        print(f"mean ATE, static camera: {f(statistics.mean(st) if st else None)} m over {len(st)} clips")
        print(f"mean ATE, moving camera: {f(statistics.mean(mv) if mv else None)} m over {len(mv)} clips"
              + (f" (worst {max(ok, key=lambda r: r['ate_m'] if r['moving'] else -1)['clip']}: {max(mv):.3f} m)" if mv else ""))
        print(f"median final-position error: {f(statistics.median(fin) if fin else None)} m")
        print(f"start yaw |error|: plan mean {f(statistics.mean(plan_yaw) if plan_yaw else None)} max {f(max(plan_yaw) if plan_yaw else None)} rad;"
              f" trajectory frame 0 mean {f(statistics.mean(fit_yaw) if fit_yaw else None)} max {f(max(fit_yaw) if fit_yaw else None)} rad")
        print(f"wall time: {min(r['wall_s'] for r in rs):.2f}-{max(r['wall_s'] for r in rs):.2f} s for {rs[0]['duration_s']:.1f} s clips,"
              f" {min(ratio):.2f}-{max(ratio):.2f}x real time (median {statistics.median(ratio):.2f}x)")
        for r in rs:
            print(f"   {r['clip']:<30} rc {r['rc']:>2} ATE {f(r.get('ate_m'))} final {f(r.get('final_m'))} det {r.get('detected', '-')}"
                  f" bridged {r.get('bridged', '-')} yaw0 plan {f(r.get('plan_start_yaw_err'))} fit {f(r.get('fit_start_yaw_err'))} wall {r['wall_s']:.2f} s")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("clips")
    ap.add_argument("--bin", default="target/release/dreamtonav")
    ap.add_argument("--methods", default="ground-fit,ippe-bbox")
    ap.add_argument("--extra", default="", help="more extract flags, space-separated")
    ap.add_argument("--json", default="")
    args = ap.parse_args()
    clips = sorted(os.path.join(args.clips, d) for d in os.listdir(args.clips) if os.path.exists(os.path.join(args.clips, d, "clip.json")))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for method in args.methods.split(","):
            for c in clips:
                rows.append(run_clip(args.bin, c, method, args.extra.split(), os.path.join(tmp, f"{os.path.basename(c)}-{method}")))
                print(f"{rows[-1]['clip']} {method}: rc {rows[-1]['rc']} {rows[-1].get('ate_m')}", file=sys.stderr, flush=True)
    summarize(rows)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
