#!/usr/bin/env python3
"""How much of each eval trial's final error the plan's start pose explains.

For every trial of a `dreamtonav eval` run that made a plan: the plan's start pose (plan.json
`start`) against the scenario's true robot start (scenario.toml `[robot_start]`), and the end
the plan would reach if the robot followed it perfectly from its true start — the follower ties
the plan's start pose to the robot, so a start yaw δ off turns the whole plan about the start.
Printed beside the trial's measured final position error (eval.json `final_error_m`): where the
two agree, the start pose is the error and the tracking is not.

    python3 host-planner/scripts/eval/start_pose_error.py EVAL_OUT SCENARIOS
"""
import json
import math
import sys
import tomllib
from pathlib import Path


def wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    out, scenarios = Path(sys.argv[1]), Path(sys.argv[2])
    trials = json.loads((out / "eval.json").read_text())["trials"]
    print(f"{'trial':30s} {'ok':5s} {'start pos':>9s} {'start yaw':>9s} {'length':>6s} {'yaw only':>8s} {'predicted':>9s} {'measured':>8s}")
    for t in trials:
        plan_file = Path(t["folder"]) / "plan.json"
        if not plan_file.is_file():
            continue
        plan = json.loads(plan_file.read_text())
        truth = tomllib.loads((scenarios / t["scenario"] / "scenario.toml").read_text())["robot_start"]
        s, goal = plan["start"], plan["waypoints"][-1]
        d_pos = math.hypot(s["x_m"] - truth["x_m"], s["y_m"] - truth["y_m"])
        d_yaw = wrap(s["yaw_rad"] - truth["yaw_rad"])
        gx, gy = goal["x_m"] - s["x_m"], goal["y_m"] - s["y_m"]
        c, n = math.cos(-d_yaw), math.sin(-d_yaw)
        rx, ry = c * gx - n * gy, n * gx + c * gy
        yaw_only = math.hypot(s["x_m"] + rx - goal["x_m"], s["y_m"] + ry - goal["y_m"])
        predicted = math.hypot(truth["x_m"] + rx - goal["x_m"], truth["y_m"] + ry - goal["y_m"])
        measured = t.get("final_error_m")
        name = f"{t['scenario']} #{t['trial']}"
        print(f"{name:30s} {str(t['success']):5s} {d_pos:9.3f} {d_yaw:+9.3f} {math.hypot(gx, gy):6.2f} {yaw_only:8.3f} {predicted:9.3f} "
              f"{measured if measured is not None else float('nan'):8.3f}")


if __name__ == "__main__":
    main()
