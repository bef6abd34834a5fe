#!/usr/bin/env python3
"""Writes the evaluation scenarios of the paper's three tasks from the shipped examples.

Each scenario folder gets the example's scene.png, camera.toml and robot.toml, and a
scenario.toml whose robot start and object footprints come from the example's rendered truth
(scene.json; the planner never reads it). The clearance is the stop distance the command asks
for (0.3 m unless it names one), the tolerance 0.10 m.

    python3 host-planner/scripts/eval/paper_scenarios.py [OUT]   # default host-planner/eval/paper
"""
import json
import shutil
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parents[2]
TASKS = [
    # (scenario, example, command, target, clearance_m)
    ("ugv-blue-target", "ugv-red-blue", "drive to the blue box", "blue box", 0.3),
    ("ugv-red-target", "ugv-red-blue", "go to the red box slowly and stop 0.5 m before it", "red box", 0.5),
    ("quadruped-course", "quadruped-obstacles", "walk to the red box and avoid the obstacles", "red box", 0.3),
]


def toml_object(o):
    lines = ["[[object]]", f'name = "{o["label"]}"', f'shape = "{o["shape"]}"', f'color = "{o["colour"]}"',
             f'x_m = {o["x_m"]}', f'y_m = {o["y_m"]}']
    if o["shape"] == "box":
        l, w = o["footprint_m"]
        lines += [f'yaw_rad = {o["yaw_rad"]}', f'size_m = [{l}, {w}, {o["height_m"]}]']
    else:
        lines += [f'radius_m = {o["footprint_m"][0] / 2}', f'height_m = {o["height_m"]}']
    return "\n".join(lines)


def main():
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else HERE / "eval" / "paper"
    for name, example, command, target, clearance in TASKS:
        src = HERE / "examples" / example
        dst = out / name
        dst.mkdir(parents=True, exist_ok=True)
        for f in ("scene.png", "camera.toml", "robot.toml"):
            shutil.copyfile(src / f, dst / f)
        truth = json.loads((src / "scene.json").read_text())
        r = truth["robot"]
        text = [
            f"# {name}: the paper's task on the {example} example (truth from its scene.json)",
            f'prompt = "{command}"',
            "[robot_start]", f'x_m = {r["x_m"]}', f'y_m = {r["y_m"]}', f'yaw_rad = {r["yaw_rad"]}',
            "[goal]", f'target = "{target}"', f"clearance_m = {clearance}", "tolerance_m = 0.10",
        ]
        text += [toml_object(o) for o in truth["objects"]]
        (dst / "scenario.toml").write_text("\n".join(text) + "\n")
        print(dst)


if __name__ == "__main__":
    main()
