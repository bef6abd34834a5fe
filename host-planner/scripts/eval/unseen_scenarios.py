#!/usr/bin/env python3
"""Writes closed-loop evaluation scenarios from the unseen-style scene set.

Each scene folder of ``host-planner/eval/unseen-scenes/`` (made by ``scripts/unseen/make_scenes.py``
with another renderer, floors, lights, cameras and real-size robots than the examples) becomes a
scenario folder for ``dreamtonav eval``: its photo, camera.toml and robot.toml copied, and a
scenario.toml whose command, robot start, target, clearance (the stop distance the scene's truth
intends) and object footprints come from the scene's ``truth.json`` (the planner never reads it).
Objects the scenario format cannot describe (spheres, cones) are written as the cylinder of their
footprint. The tolerance is 0.10 m, as for the paper's tasks.

    python3 host-planner/scripts/eval/unseen_scenarios.py [SCENES] [OUT]
    # defaults: host-planner/eval/unseen-scenes, host-planner/eval/unseen
"""
import json
import shutil
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parents[2]


def toml_str(s):
    return json.dumps(s)  # a TOML basic string is a JSON string for these texts


def toml_object(o):
    lines = ["[[object]]", f"name = {toml_str(o['label'])}", f"color = {toml_str(o['colour'])}",
             f"x_m = {o['x_m']}", f"y_m = {o['y_m']}"]
    if o["shape"] == "box":
        l, w, h = o["size_m"]
        lines += ['shape = "box"', f"yaw_rad = {o.get('yaw_rad', 0.0)}", f"size_m = [{l}, {w}, {h}]"]
    else:
        fp = o.get("footprint", {})
        r = fp.get("radius_m") or o.get("radius_m") or 0.5 * max(o.get("size_m", [0.2])[:2])
        lines += ['shape = "cylinder"', f"radius_m = {r}", f"height_m = {o['height_m']}"]
    return "\n".join(lines)


def main():
    scenes = Path(sys.argv[1]) if len(sys.argv) > 1 else HERE / "eval" / "unseen-scenes"
    out = Path(sys.argv[2]) if len(sys.argv) > 2 else HERE / "eval" / "unseen"
    n = 0
    for truth_path in sorted(scenes.glob("*/truth.json")):
        src = truth_path.parent
        t = json.loads(truth_path.read_text())
        if not t.get("target"):
            continue  # a command with no target (a turn, a come-back) has no gap to score
        dst = out / src.name
        dst.mkdir(parents=True, exist_ok=True)
        photo = t.get("image", "scene.png")
        shutil.copy(src / photo, dst / photo)
        for f in ("camera.toml", "robot.toml"):
            shutil.copy(src / f, dst / f)
        r = t["robot"]
        stop = t["stop"]
        text = [f"# {src.name}: written by scripts/eval/unseen_scenarios.py from {src.name}/truth.json",
                f"prompt = {toml_str(t['command'])}", "[robot_start]", f"x_m = {r['x_m']}", f"y_m = {r['y_m']}",
                f"yaw_rad = {r['yaw_rad']}", "[goal]", f"target = {toml_str(t['target'])}",
                f"clearance_m = {stop['stop_distance_m']}", "tolerance_m = 0.10"]
        text += [toml_object(o) for o in t["objects"]]
        (dst / "scenario.toml").write_text("\n".join(text) + "\n")
        n += 1
    print(f"wrote {n} scenarios under {out}")


if __name__ == "__main__":
    main()
