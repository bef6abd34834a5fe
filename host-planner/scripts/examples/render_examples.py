"""Render DreamToNav's shipped example scenes (host-planner/examples/<scene>/).

    nice -n 19 python3 host-planner/scripts/examples/render_examples.py [--out host-planner/examples]

Each scene folder gets:

* ``scene.png``   -- the captured image from the elevated third-person camera (pybullet TinyRenderer,
  through the detection engineer's renderer module ``scripts/detector/render.py``);
* ``camera.toml`` -- a valid hw-config camera file describing that render exactly (intrinsics,
  mount; no distortion);
* ``robot.toml``  -- a valid hw-config robot file whose body box is the rendered robot's measured
  axis-aligned box and whose ``outline_m`` is its meshes' convex outline (``robot_outline.py``;
  the shipped ``ugv-odrive`` / ``go1`` profiles with the body replaced);
* ``scene.json``  -- the rendered truth (robot pose and box, every object's colour, shape, size,
  ground position and image box). For tests and scoring only: the built-in refiner never reads it;
* ``commands.txt`` and ``README.md`` are written by hand, not by this script.

Frames: the plan frame of the README's "Frames and units" (ground under the camera, +x along the optical axis, +y left,
+z up; metres, radians). Poses in ``scene.json`` are of the robot's **body-box centre** on the
ground (the model's base is shifted so that its measured box is centred there).

Deterministic: the only randomness (the floor texture) is drawn from a generator seeded per scene.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "detector"))

import cv2  # noqa: E402
import pybullet as p  # noqa: E402

import render as R  # noqa: E402
import robot_outline as O  # noqa: E402

SEED = 20261214
CAMERA = dict(width=1280, height=704, fx=1005.0, fy=1005.0, cx=640.0, cy=352.0, height_m=1.6, pitch_deg=35.0,
              roll_deg=0.0)
COLOURS = {
    "red": (0.85, 0.08, 0.08, 1.0),
    "blue": (0.10, 0.22, 0.90, 1.0),
    "green": (0.10, 0.70, 0.15, 1.0),
    "yellow": (0.92, 0.82, 0.10, 1.0),
    "orange": (0.95, 0.45, 0.05, 1.0),
    "purple": (0.55, 0.15, 0.75, 1.0),
}

# name -> robot (model, length_m or None, profile, x, y, yaw), objects [(colour, shape, size, x, y)]
SCENES = {
    "ugv-red-blue": dict(
        robot=("husky", 0.6, "ugv-odrive", 1.6, 0.0, 0.0),
        objects=[("red", "box", (0.3, 0.3, 0.3), 3.7, 0.75), ("blue", "box", (0.3, 0.3, 0.3), 3.7, -0.75)],
        description="A Husky-type UGV with a red and a blue square target (the paper's first setup).",
    ),
    "ugv-cylinder": dict(
        robot=("husky", 0.6, "ugv-odrive", 1.6, 0.35, 0.0),
        objects=[("green", "cylinder", (0.17, 0.45, 0.0), 2.75, 0.15), ("blue", "box", (0.3, 0.3, 0.3), 4.0, -0.35),
                 ("yellow", "box", (0.3, 0.3, 0.3), 3.4, 1.1)],
        description="A Husky-type UGV, a green cylinder in the way of a blue box, a yellow box to the left.",
    ),
    "quadruped-obstacles": dict(
        robot=("a1", None, "go1", 1.45, 0.0, 0.0),
        objects=[("yellow", "cylinder", (0.13, 0.4, 0.0), 2.4, 0.38), ("purple", "box", (0.26, 0.26, 0.35), 3.0, -0.45),
                 ("green", "cylinder", (0.13, 0.4, 0.0), 3.6, 0.42), ("red", "box", (0.3, 0.3, 0.3), 4.3, 0.0)],
        description="A Unitree A1 quadruped with three obstacles between it and its goal, a red box.",
    ),
}


def floor_texture(rng: np.random.Generator, size: int = 1024) -> np.ndarray:
    """Light concrete: smooth low-contrast noise and faint tile joints every 0.5 m (40 m floor)."""
    base = np.array([168.0, 163.0, 152.0])
    small = rng.random((64, 64)).astype(np.float32)
    noise = cv2.resize(small, (size, size), interpolation=cv2.INTER_CUBIC) - 0.5
    img = base[None, None, :] + noise[..., None] * 14.0
    cell = size / 80.0  # 80 tiles over 40 m
    yy, xx = np.mgrid[0:size, 0:size]
    joint = ((xx % cell) < 1.0) | ((yy % cell) < 1.0)
    img[joint] -= 10.0
    return np.clip(img, 0, 255).astype(np.uint8)


def project(points, cam):
    """Pinhole projection of plan-frame points (N x 3) with the mount of `cam` (roll 0)."""
    pitch = math.radians(cam["pitch_deg"])
    # Camera axes in the plan frame (host_planner::geometry::plan_frame).
    x_c = np.array([0.0, -1.0, 0.0])
    y_c = np.array([-math.sin(pitch), 0.0, -math.cos(pitch)])
    z_c = np.array([math.cos(pitch), 0.0, -math.sin(pitch)])
    rel = np.asarray(points, dtype=float) - np.array([0.0, 0.0, cam["height_m"]])
    xc, yc, zc = rel @ x_c, rel @ y_c, rel @ z_c
    return np.stack([cam["fx"] * xc / zc + cam["cx"], cam["fy"] * yc / zc + cam["cy"]], axis=1)


def box_corners(x, y, yaw, lx, ly, z0, z1):
    c, s = math.cos(yaw), math.sin(yaw)
    pts = []
    for dx in (-lx / 2, lx / 2):
        for dy in (-ly / 2, ly / 2):
            for z in (z0, z1):
                pts.append((x + c * dx - s * dy, y + s * dx + c * dy, z))
    return pts


def bbox_of(points, cam):
    uv = project(points, cam)
    return [float(uv[:, 0].min()), float(uv[:, 1].min()), float(uv[:, 0].max()), float(uv[:, 1].max())]


def measure_robot(model: str, length_m):
    """The model's axis-aligned box at yaw 0 in its base frame: (min xyz, max xyz)."""
    s = R._session()
    uid = R._place_robot(s, R.RobotPose(model, 0.0, 0.0, 0.0, length_m=length_m), 0, None)
    lo = np.full(3, np.inf)
    hi = -lo
    for link in range(-1, p.getNumJoints(uid, physicsClientId=s.client)):
        a, b = p.getAABB(uid, link, physicsClientId=s.client)
        lo, hi = np.minimum(lo, a), np.maximum(hi, b)
    R._hide(s, uid)
    return lo, hi


def measure_footprint(model: str, length_m):
    """A legged model's ground-contact rectangle at yaw 0: (length, width, offset of its centre
    ahead of the measured box's centre), from the foot links' centres; None for wheeled models."""
    s = R._session()
    uid = R._place_robot(s, R.RobotPose(model, 0.0, 0.0, 0.0, length_m=length_m), 0, None)
    feet = []
    for j in range(p.getNumJoints(uid, physicsClientId=s.client)):
        if "toe" in p.getJointInfo(uid, j, physicsClientId=s.client)[12].decode():
            a, b = p.getAABB(uid, j, physicsClientId=s.client)
            feet.append(((a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0))
    R._hide(s, uid)
    if not feet:
        return None
    lo, hi = measure_robot(model, length_m)
    f = np.array(feet)
    return (float(f[:, 0].max() - f[:, 0].min()), float(f[:, 1].max() - f[:, 1].min()),
            float((f[:, 0].max() + f[:, 0].min()) / 2.0 - (lo[0] + hi[0]) / 2.0))


def robot_toml(profile: str, name: str, dims, description: str, footprint=None) -> str:
    src = os.path.join(HERE, "..", "..", "..", "hw-config", "robots", f"{profile}.toml")
    out, section = [], ""
    with open(src) as f:
        for line in f:
            stripped = line.strip()
            if stripped.startswith("["):
                section = stripped
            key = stripped.split("=")[0].strip()
            if section == "" and key == "name":
                line = f'name = "{name}"\n'
            elif section == "" and key == "description":
                line = f'description = "{description}"\n'
            elif section == "[body]" and key in ("length_m", "width_m", "height_m", "base_height_m"):
                line = f"{key} = {dims[key]:.3f}\n"
                if key == "base_height_m" and footprint is not None:
                    line += ("# The feet's contact rectangle, measured on the rendered model (foot-link centres, standing).\n"
                             f"footprint_length_m = {footprint[0]:.3f}\nfootprint_width_m = {footprint[1]:.3f}\n"
                             f"footprint_offset_x_m = {footprint[2]:.3f}\n")
            elif section == "[body]" and key.startswith("footprint_"):
                continue
            out.append(line)
    head = (f"# Written by host-planner/scripts/examples/render_examples.py from hw-config/robots/{profile}.toml:\n"
            f"# the body box is the measured box of the rendered model; everything else is the shipped profile.\n")
    return head + "".join(out)


def camera_toml(cam) -> str:
    return f"""# Written by host-planner/scripts/examples/render_examples.py: the exact pinhole camera of scene.png
# (pybullet TinyRenderer, no lens distortion).
description = "Example-scene camera, {cam['width']}x{cam['height']}, {cam['height_m']} m high, {cam['pitch_deg']} deg down"

[image]
width = {cam['width']}
height = {cam['height']}

[intrinsics]
fx = {cam['fx']}
fy = {cam['fy']}
cx = {cam['cx']}
cy = {cam['cy']}
distortion = [0.0, 0.0, 0.0, 0.0, 0.0]

[mount]
height_m = {cam['height_m']}
pitch_deg = {cam['pitch_deg']}
roll_deg = {cam['roll_deg']}
"""


def render_one(name: str, spec: dict, out_dir: str, index: int) -> None:
    cam = CAMERA
    rng = np.random.default_rng([SEED, index])
    model, length_m, profile, x, y, yaw = spec["robot"]
    lo, hi = measure_robot(model, length_m)
    centre = (lo + hi) / 2.0
    dims = dict(length_m=float(hi[0] - lo[0]), width_m=float(hi[1] - lo[1]), height_m=float(hi[2] - lo[2]),
                base_height_m=0.0)
    # Base position such that the measured box's centre lies at (x, y).
    c, s = math.cos(yaw), math.sin(yaw)
    bx = x - (c * centre[0] - s * centre[1])
    by = y - (s * centre[0] + c * centre[1])
    pose = R.RobotPose(model, bx, by, yaw, length_m=length_m)
    objects, truth_objects = [], []
    for colour, shape, size, ox, oy in spec["objects"]:
        objects.append(R.SceneObject(shape, ox, oy, size, rgba=COLOURS[colour]))
        if shape == "box":
            footprint = (size[0], size[1])
            height = size[2]
        else:
            footprint = (2 * size[0], 2 * size[0])
            height = size[1]
        corners = box_corners(ox, oy, 0.0, footprint[0], footprint[1], 0.0, height)
        truth_objects.append(dict(label=f"{colour} {shape}", colour=colour, shape=shape,
                                  footprint_m=list(footprint), height_m=height, x_m=ox, y_m=oy, yaw_rad=0.0,
                                  bbox_px=bbox_of(corners, cam)))
    k = R.Intrinsics(cam["fx"], cam["fy"], cam["cx"], cam["cy"], cam["width"], cam["height"])
    mount = R.Mount(cam["height_m"], cam["pitch_deg"], cam["roll_deg"])
    floor = R.Floor(texture=floor_texture(rng))
    light = R.Lighting(direction=(0.4, 0.3, 3.0), ambient=0.65, diffuse=0.45, specular=0.1, shadow=False)
    img, boxes = R.render_scene(k, mount, [pose], objects, floor=floor, lighting=light,
                                background_rgb=(200, 210, 225), rng=rng)
    folder = os.path.join(out_dir, name)
    os.makedirs(folder, exist_ok=True)
    cv2.imwrite(os.path.join(folder, "scene.png"), cv2.cvtColor(img, cv2.COLOR_RGB2BGR),
                [cv2.IMWRITE_PNG_COMPRESSION, 9])
    robot_bbox = [boxes[0].x0, boxes[0].y0, boxes[0].x1, boxes[0].y1] if boxes else None
    kind = R.ROBOT_MODELS[model][1]
    truth = dict(
        scene=name,
        description=spec["description"],
        seed=SEED,
        renderer="pybullet TinyRenderer via host-planner/scripts/detector/render.py",
        note="Rendered truth for tests and scoring only; the built-in refiner never reads this file.",
        frame="plan frame (README, Frames and units): ground under the camera, +x along the optical axis, +y left; m, rad",
        camera_file="camera.toml",
        robot_file="robot.toml",
        robot=dict(model=model, detector_class=kind, x_m=x, y_m=y, yaw_rad=yaw, body=dims,
                   base_position_m=[bx, by], bbox_px=robot_bbox),
        objects=truth_objects,
    )
    with open(os.path.join(folder, "scene.json"), "w") as f:
        json.dump(truth, f, indent=2)
        f.write("\n")
    with open(os.path.join(folder, "camera.toml"), "w") as f:
        f.write(camera_toml(cam))
    robot_name = f"{name}-{model}"
    with open(os.path.join(folder, "robot.toml"), "w") as f:
        f.write(robot_toml(profile, robot_name, dims, f"{model} as rendered in examples/{name} ({profile} profile)",
                           measure_footprint(model, length_m)))
    O.write(os.path.join(folder, "robot.toml"), O.toml_line(O.outline(model, length_m, O.DEFAULT_POINTS)[0]), model)
    print(f"{name}: {os.path.getsize(os.path.join(folder, 'scene.png')) / 1e3:.0f} kB, robot box {robot_bbox}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=os.path.join(HERE, "..", "..", "examples"))
    ap.add_argument("--only", default=None, help="render one scene")
    args = ap.parse_args()
    for i, (name, spec) in enumerate(SCENES.items()):
        if args.only and args.only != name:
            continue
        render_one(name, spec, os.path.abspath(args.out), i)


if __name__ == "__main__":
    main()
