"""Score `dreamtonav camera` on the scenes of make_scenes.py: pitch, height and ground-position errors.

    python3 host-planner/scripts/camera/evaluate.py --scenes /tmp/camera-scenes [--bin target/debug/dreamtonav] [--out DIR]

For each scene it runs the estimate with the exact horizontal FOV: ``robot`` (the robot alone, found
by the detector), ``robot, render box`` (the robot alone, its box the render's visible pixels: the
estimate without the detector's misses and box errors), and on the scenes with a marker ``marker`` (the marker alone,
``--no-robot``) and ``robot+marker`` (the joint fit). Errors: estimate minus truth for pitch (degrees) and height (% of
the true height above the floor); the ground-position error is the distance between where the
true and the estimated camera put the ground point seen at the same pixel: the robot's own
position, and 2 m and 4 m ahead of the camera (when in view). Prints Markdown tables.
"""

from __future__ import annotations

import argparse
import glob
import json
import math
import os
import subprocess
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from make_scenes import ground_from_pixel, pixel_from_ground, in_view  # noqa: E402

ROOT = os.path.normpath(os.path.join(HERE, "..", "..", ".."))


def run(binary: str, scene_dir: str, truth: dict, mode: str, out_dir: str):
    cam = truth["camera"]
    img = os.path.join(scene_dir, truth["image"])
    robot_file = os.path.normpath(os.path.join(scene_dir, truth["robot"]["file"]))
    name = os.path.splitext(truth["image"])[0]
    args = [binary, "camera", "--image", img, "--robot", robot_file, "--hfov-deg", f"{cam['hfov_deg']:.6f}",
            "--out", os.path.join(out_dir, f"{name}.{mode}.toml"), "--json"]
    if mode in ("marker", "robot+marker"):
        args += ["--marker-size-m", str(truth["marker"]["side_m"])]
    if mode == "marker":
        args += ["--no-robot"]
    if mode == "robot, render box":
        args += ["--box", ",".join(f"{v:.1f}" for v in truth["robot"]["box_px"])]
    p = subprocess.run(args, capture_output=True, text=True, cwd=ROOT)
    try:
        res = json.loads(p.stdout.strip().splitlines()[-1])
    except (json.JSONDecodeError, IndexError):
        res = {"ok": False, "error": p.stderr.strip()[-300:]}
    return res


def ground_error(cam: dict, est_cam: dict, x: float, y: float):
    px = pixel_from_ground(cam, x, y)
    if not in_view(px, 0.0):
        return None
    g = ground_from_pixel(est_cam, px[0], px[1])
    if g is None:
        return None
    return float(math.hypot(g[0] - x, g[1] - y))


def stats(v):
    v = np.abs(np.asarray([x for x in v if x is not None], dtype=float))
    if len(v) == 0:
        return "–", "–", "–"
    return f"{np.median(v):.2f}", f"{np.percentile(v, 90):.2f}", f"{v.max():.2f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", required=True)
    ap.add_argument("--bin", default=os.path.join(ROOT, "target", "debug", "dreamtonav"))
    ap.add_argument("--out", default=None, help="where the estimated camera files go (default: SCENES/estimates)")
    a = ap.parse_args()
    out_dir = a.out or os.path.join(a.scenes, "estimates")
    os.makedirs(out_dir, exist_ok=True)
    rows = []
    for path in sorted(glob.glob(os.path.join(a.scenes, "scene_*.json"))):
        truth = json.load(open(path))
        cam = truth["camera"]
        modes = ["robot", "robot, render box"] + (["marker", "robot+marker"] if truth["marker"] else [])
        for mode in modes:
            res = run(a.bin, a.scenes, truth, mode, out_dir)
            row = dict(scene=truth["image"], mode=mode, robot=truth["robot"]["model"], band=truth["robot"]["band"],
                       h=cam["height_m"], pitch=cam["pitch_deg"], fov=cam["hfov_deg"], ok=res.get("ok", False))
            if row["ok"]:
                e = res["estimate"]
                est_cam = dict(cam, fx=e["f_px"], fy=e["f_px"], cx=e["cx"], cy=e["cy"], height_m=e["height_m"],
                               pitch_deg=e["pitch_deg"], roll_deg=e["roll_deg"])
                row.update(robot_used=e["robot"] is not None, dpitch=e["pitch_deg"] - cam["pitch_deg"], dh_pct=100 * (e["height_m"] / cam["height_m"] - 1),
                           droll=e["roll_deg"] - cam["roll_deg"], sig_pitch=e["pitch_sigma_deg"],
                           sig_h_pct=100 * e["height_sigma_m"] / e["height_m"],
                           g_robot=ground_error(cam, est_cam, truth["robot"]["x_m"], truth["robot"]["y_m"]),
                           g2=ground_error(cam, est_cam, 2.0, 0.0), g4=ground_error(cam, est_cam, 4.0, 0.0))
            else:
                row["error"] = res.get("error", "")
            rows.append(row)
            status = (f"pitch {row['dpitch']:+.2f}° (σ {row['sig_pitch']:.2f}), height {row['dh_pct']:+.1f} % (σ {row['sig_h_pct']:.1f}), "
                      f"ground @robot {row['g_robot'] if row['g_robot'] is None else round(row['g_robot'], 3)} m") if row["ok"] else f"refused: {row['error'][:160]}"
            print(f"{row['scene']} {mode:17s} h {row['h']:.2f} p {row['pitch']:.1f} fov {row['fov']:.0f} {row['robot']:5s} {row['band']:6s}: {status}", flush=True)
    json.dump(rows, open(os.path.join(out_dir, "results.json"), "w"), indent=1)
    goals = {"robot": (1.5, 5.0), "robot, render box": (1.5, 5.0), "marker": (0.5, 2.0), "robot+marker": (0.5, 2.0)}
    print("\n| estimate | scenes | refused | robot not found | pitch error ° (abs.) median / p90 / max | height error % (abs.) median / p90 / max | "
          "within goal (pitch, height) | ground err at robot, m median / p90 / max | at 2 m | at 4 m |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for mode in ["robot", "robot, render box", "marker", "robot+marker"]:
        rs = [r for r in rows if r["mode"] == mode]
        ok = [r for r in rs if r["ok"]]
        if not rs:
            continue
        gp, gh = goals[mode]
        within = sum(1 for r in ok if abs(r["dpitch"]) <= gp and abs(r["dh_pct"]) <= gh)
        sp, sh = stats([r["dpitch"] for r in ok]), stats([r["dh_pct"] for r in ok])
        g0, g2, g4 = stats([r["g_robot"] for r in ok]), stats([r["g2"] for r in ok]), stats([r["g4"] for r in ok])
        missed = sum(1 for r in rs if ("detector found no" in r.get("error", "")) or (r["ok"] and mode == "robot+marker" and not r["robot_used"]))
        print(f"| {mode} | {len(rs)} | {len(rs) - len(ok)} | {missed if mode != 'marker' else '–'} | {' / '.join(sp)} | {' / '.join(sh)} | {within}/{len(ok)} (≤ {gp}°, ≤ {gh} %) | "
              f"{' / '.join(g0)} | {' / '.join(g2)} | {' / '.join(g4)} |")
    print("\nRobot alone (render box), by robot and distance band (absolute pitch error ° / height error %, medians; estimated/scenes):\n")
    print("| robot | near | middle | far |")
    print("|---|---|---|---|")
    for model in ["husky", "a1"]:
        cells = []
        for band in ["near", "middle", "far"]:
            ok = [r for r in rows if r["mode"] == "robot, render box" and r["ok"] and r["robot"] == model and r["band"] == band]
            n = len([r for r in rows if r["mode"] == "robot, render box" and r["robot"] == model and r["band"] == band])
            cells.append(f"{np.median([abs(r['dpitch']) for r in ok]):.2f} / {np.median([abs(r['dh_pct']) for r in ok]):.1f} ({len(ok)}/{n})" if ok else f"– (0/{n})")
        print(f"| {model} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
