"""Run `dreamtonav plan` on every unseen-style scene and score the plans against the truth.

    python3 host-planner/scripts/unseen/score.py [--bin target/release/dreamtonav]
        [--scenes host-planner/eval/unseen-scenes] [--out /tmp/unseen-score] [--only s03]

Per scene: whether a plan was made (exit 0 and a plan.json), the plan's end (its last waypoint)
against the truth's intended stopping point, the closest approach of the plan's path (the robot's
centre line, sampled every 2 cm) to each object's true footprint (negative: the path crosses it)
and of the robot's side (that minus half the robot file's width), and the error message when no
plan was made. Writes OUT/score.json and prints a table and the totals: plans made, end error
(median, 90th percentile, max, within the stopping radius), plans crossing a footprint.
Uses the truth only for scoring: the planner gets the image, the command, robot.toml and
camera.toml, as a user would give them.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.abspath(os.path.join(HERE, "..", "..", ".."))


def footprint_distance(o, pt):
    fp = o["footprint"]
    if fp["kind"] == "disc":
        return math.hypot(pt[0] - fp["centre_m"][0], pt[1] - fp["centre_m"][1]) - fp["radius_m"]
    c, s = math.cos(o["yaw_rad"]), math.sin(o["yaw_rad"])
    dx, dy = pt[0] - o["x_m"], pt[1] - o["y_m"]
    lx, ly = c * dx + s * dy, -s * dx + c * dy
    qx, qy = abs(lx) - o["size_m"][0] / 2, abs(ly) - o["size_m"][1] / 2
    return math.hypot(max(qx, 0), max(qy, 0)) + min(max(qx, qy), 0.0)


def densify(points, step=0.02):
    out = [points[0]]
    for a, b in zip(points, points[1:]):
        n = max(1, int(math.ceil(math.hypot(b[0] - a[0], b[1] - a[1]) / step)))
        out += [(a[0] + (b[0] - a[0]) * k / n, a[1] + (b[1] - a[1]) * k / n) for k in range(1, n + 1)]
    return out


def score_plan(truth, plan, half_width):
    pts = [(w["x_m"], w["y_m"]) for w in plan["waypoints"]]
    end = pts[-1]
    goal = truth["stop"]["point_m"]
    dense = densify(pts)
    approach = {}
    for o in truth["objects"]:
        approach[o["label"]] = min(footprint_distance(o, p) for p in dense)
    worst = min(approach.items(), key=lambda kv: kv[1])
    return dict(end_m=[round(end[0], 3), round(end[1], 3)],
                end_error_m=round(math.hypot(end[0] - goal[0], end[1] - goal[1]), 4),
                closest_object=worst[0], centre_clearance_m=round(worst[1], 3),
                side_clearance_m=round(worst[1] - half_width, 3), crosses_footprint=worst[1] < 0.0,
                path_length_m=round(sum(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(pts, pts[1:])), 3))


def robot_half_width(path):
    section = ""
    with open(path) as f:
        for line in f:
            s = line.strip()
            if s.startswith("["):
                section = s
            elif section == "[body]" and s.startswith("width_m"):
                return float(s.split("=")[1].split("#")[0]) / 2
    return 0.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bin", default=os.path.join(ROOT, "target", "release", "dreamtonav"))
    ap.add_argument("--scenes", default=os.path.join(ROOT, "host-planner", "eval", "unseen-scenes"))
    ap.add_argument("--out", default="/tmp/unseen-score")
    ap.add_argument("--only", default=None, help="scenes whose name starts with one of these (comma-separated)")
    args = ap.parse_args()
    names = sorted(d for d in os.listdir(args.scenes) if os.path.isfile(os.path.join(args.scenes, d, "truth.json")))
    if args.only:
        names = [n for n in names if any(n.startswith(o) for o in args.only.split(","))]
    rows = []
    for name in names:
        d = os.path.join(args.scenes, name)
        truth = json.load(open(os.path.join(d, "truth.json")))
        out = os.path.join(args.out, name)
        cmd = [args.bin, "plan", "--image", os.path.join(d, truth["image"]), "--prompt", truth["command"],
               "--robot", os.path.join(d, "robot.toml"), "--camera", os.path.join(d, "camera.toml"),
               "--out", out, "--no-cache"]
        t = time.time()
        r = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
        row = dict(scene=name, command=truth["command"], target=truth["target"], rc=r.returncode,
                   seconds=round(time.time() - t, 1))
        plan_file = os.path.join(out, "plan.json")
        if r.returncode == 0 and os.path.isfile(plan_file):
            row.update(made=True, **score_plan(truth, json.load(open(plan_file)), robot_half_width(os.path.join(d, "robot.toml"))))
            try:
                rep = json.load(open(os.path.join(out, "report.json")))
                row["refined_target"] = (rep.get("task") or {}).get("target", {}).get("label")
            except (OSError, ValueError, AttributeError):
                pass
        else:
            err = [l for l in (r.stderr + r.stdout).splitlines() if "error" in l.lower() or "rejected" in l.lower()]
            row.update(made=False, error=(err[-1] if err else (r.stderr.strip().splitlines() or ["?"])[-1])[:300])
        rows.append(row)
        if row["made"]:
            print(f"{name:28s} made  end error {row['end_error_m']:.3f} m  closest {row['closest_object']} "
                  f"{row['centre_clearance_m']:+.2f} m{'  CROSSES' if row['crosses_footprint'] else ''}", flush=True)
        else:
            print(f"{name:28s} FAIL  rc {row['rc']}: {row['error']}", flush=True)
    made = [r for r in rows if r["made"]]
    errs = sorted(r["end_error_m"] for r in made)
    pct = lambda q: errs[min(len(errs) - 1, int(round(q * (len(errs) - 1))))] if errs else None  # noqa: E731
    total = dict(scenes=len(rows), made=len(made), made_fraction=round(len(made) / max(1, len(rows)), 3),
                 end_error_median_m=pct(0.5), end_error_p90_m=pct(0.9), end_error_max_m=errs[-1] if errs else None,
                 within_0_10_m=sum(e <= 0.10 for e in errs),
                 crossing_a_footprint=sum(r["crosses_footprint"] for r in made),
                 side_within_footprint=sum(r["side_clearance_m"] < 0.0 for r in made))
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "score.json"), "w") as f:
        json.dump(dict(total=total, scenes=rows), f, indent=2)
    print(json.dumps(total, indent=2))


if __name__ == "__main__":
    sys.exit(main())
