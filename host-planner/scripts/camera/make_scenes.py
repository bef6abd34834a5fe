"""Rendered scenes for `dreamtonav camera`: known mounts, both robot kinds, with and without a floor marker.

    nice -n 19 python3 host-planner/scripts/camera/make_scenes.py --out /tmp/camera-scenes [--n 40] [--seed 24]

Each scene ``scene_NNN.jpg`` (JPEG, as a phone writes) comes with ``scene_NNN.json``: the exact
camera (intrinsics, mount), the robot model, its robot file (the shipped examples': their outline
is the rendered model's), the robot's ground position and rendered box, and the marker (side, centre)
when there is one. ``evaluate.py`` runs the estimate on them and prints the tables.

Built unlike the examples: rendered with Mesa OpenGL through pybullet's EGL plugin
(``render.use_opengl()``, another rasteriser, lighting and shadow map than the examples'
TinyRenderer), 960x540, camera height 1.2-3.5 m, pitch 20-60 deg, roll within +-3 deg,
horizontal FOV 50-90 deg, a Husky-type UGV or an A1 quadruped at a random heading in the near,
middle or far part of the view, and on every other scene a printed 4x4 ArUco marker (cv2.aruco,
with a white margin) on the floor, built of boxes 3 mm high (its top is 3 mm above the floor;
the tables compare with the height above the floor).

Frames: the plan frame of the README's "Frames and units" (ground under the camera, +x along the
optical axis, +y left, +z up; metres). Seeded: the same seed gives the same scenes.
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
sys.path.insert(0, os.path.join(HERE, "..", "examples"))

import cv2  # noqa: E402
import pybullet as p  # noqa: E402

import render as R  # noqa: E402
from render_examples import floor_texture  # noqa: E402

EXAMPLES = os.path.normpath(os.path.join(HERE, "..", "..", "examples"))
ROBOTS = {
    # model -> (length_m passed to the renderer, robot file with the rendered model's outline)
    "husky": (0.6, os.path.join(EXAMPLES, "ugv-red-blue", "robot.toml")),
    "a1": (None, os.path.join(EXAMPLES, "quadruped-obstacles", "robot.toml")),
}
WIDTH, HEIGHT = 960, 540
SHADOW = False


def rotation_plan_from_camera(pitch: float, roll: float) -> np.ndarray:
    """R0(pitch) Rz(roll) (host_planner::geometry::plan_frame)."""
    sp, cp = math.sin(pitch), math.cos(pitch)
    r0 = np.array([[0.0, -sp, cp], [-1.0, 0.0, 0.0], [0.0, -cp, -sp]])
    c, s = math.cos(roll), math.sin(roll)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return r0 @ rz


def ground_from_pixel(cam: dict, u: float, v: float):
    """Where pixel (u, v)'s ray meets the ground (None above the horizon)."""
    r = rotation_plan_from_camera(math.radians(cam["pitch_deg"]), math.radians(cam["roll_deg"]))
    d = r @ np.array([(u - cam["cx"]) / cam["fx"], (v - cam["cy"]) / cam["fy"], 1.0])
    if d[2] >= -1e-9:
        return None
    t = cam["height_m"] / -d[2]
    return np.array([t * d[0], t * d[1]])


def pixel_from_ground(cam: dict, x: float, y: float):
    r = rotation_plan_from_camera(math.radians(cam["pitch_deg"]), math.radians(cam["roll_deg"]))
    pc = r.T @ (np.array([x, y, 0.0]) - np.array([0.0, 0.0, cam["height_m"]]))
    if pc[2] <= 0:
        return None
    return np.array([cam["fx"] * pc[0] / pc[2] + cam["cx"], cam["fy"] * pc[1] / pc[2] + cam["cy"]])


def marker_cells(marker_id: int) -> np.ndarray:
    """The 6 x 6 cells of a 4x4 ArUco marker (its black border included), 1 = white."""
    aruco = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    img = cv2.aruco.generateImageMarker(aruco, marker_id, 6 * 10)
    return (img[5::10, 5::10] > 127).astype(np.uint8)


MARKER_THICKNESS_M = 0.003


def add_marker(side_m: float, x: float, y: float, yaw: float, marker_id: int) -> list:
    """A printed ArUco marker on the floor, built from coloured boxes 3 mm high that tile it
    without overlapping: its 36 cells (black border included) and four white margin strips.
    Geometry, not a texture: the EGL renderer samples a coarse mip level of small textured
    objects; tiles, not stacked layers: its depth buffer cannot separate layers a millimetre apart."""
    c = R._session().client
    q = p.getQuaternionFromEuler([0.0, 0.0, yaw])
    cs, sn = math.cos(yaw), math.sin(yaw)
    t = MARKER_THICKNESS_M
    uids = []

    def box(cx_m, cy_m, hx, hy, rgba):
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=[hx, hy, t / 2], rgbaColor=list(rgba), specularColor=[0, 0, 0], physicsClientId=c)
        pos = [x + cs * cx_m - sn * cy_m, y + sn * cx_m + cs * cy_m, t / 2]
        uids.append(p.createMultiBody(baseMass=0, baseVisualShapeIndex=vis, basePosition=pos, baseOrientation=q, physicsClientId=c))

    white, black = (0.95, 0.95, 0.95, 1.0), (0.03, 0.03, 0.03, 1.0)
    m = 0.2 * side_m  # the margin
    box(0.0, 0.5 * side_m + m / 2, 0.5 * side_m + m, m / 2, white)
    box(0.0, -0.5 * side_m - m / 2, 0.5 * side_m + m, m / 2, white)
    box(0.5 * side_m + m / 2, 0.0, m / 2, 0.5 * side_m, white)
    box(-0.5 * side_m - m / 2, 0.0, m / 2, 0.5 * side_m, white)
    cells = marker_cells(marker_id)
    cell = side_m / 6.0
    for i in range(6):
        for j in range(6):
            box((j - 2.5) * cell, (2.5 - i) * cell, cell / 2.0, cell / 2.0, white if cells[i, j] else black)
    return uids


def in_view(px, margin: float = 8.0) -> bool:
    return px is not None and margin <= px[0] <= WIDTH - 1 - margin and margin <= px[1] <= HEIGHT - 1 - margin


def make_scene(rng: np.random.Generator, index: int, with_marker: bool):
    """One scene's camera, robot and marker (None if this draw puts something out of view)."""
    hfov = float(rng.uniform(50.0, 90.0))
    f = WIDTH / 2.0 / math.tan(math.radians(hfov) / 2.0)
    cam = dict(width=WIDTH, height=HEIGHT, fx=f, fy=f, cx=(WIDTH - 1) / 2.0, cy=(HEIGHT - 1) / 2.0,
               height_m=float(rng.uniform(1.2, 3.5)), pitch_deg=float(rng.uniform(20.0, 60.0)),
               roll_deg=float(rng.uniform(-3.0, 3.0)), hfov_deg=hfov)
    model = "husky" if index % 2 == 0 else "a1"
    band = ["near", "middle", "far"][(index // 2) % 3]
    v_frac = {"near": 0.82, "middle": 0.65, "far": 0.48}[band] + float(rng.uniform(-0.04, 0.04))
    u_frac = float(rng.uniform(0.35, 0.65))
    g = ground_from_pixel(cam, u_frac * WIDTH, v_frac * HEIGHT)
    if g is None:
        return None
    robot = dict(model=model, x_m=float(g[0]), y_m=float(g[1]), yaw_rad=float(rng.uniform(-math.pi, math.pi)), band=band)
    marker = None
    if with_marker:
        side = 0.3 if cam["height_m"] < 2.2 else 0.5
        mu = 0.18 if u_frac > 0.5 else 0.82
        gm = ground_from_pixel(cam, mu * WIDTH, float(rng.uniform(0.6, 0.85)) * HEIGHT)
        if gm is None:
            return None
        marker = dict(side_m=side, x_m=float(gm[0]), y_m=float(gm[1]), yaw_rad=float(rng.uniform(0, math.pi / 2)), id=int(index % 50))
        half = side * 1.4 / 2 * math.sqrt(2)
        for a in range(4):
            ang = marker["yaw_rad"] + math.pi / 4 + a * math.pi / 2
            if not in_view(pixel_from_ground(cam, gm[0] + half * math.cos(ang), gm[1] + half * math.sin(ang))):
                return None
    return cam, robot, marker


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--n", type=int, default=40, help="scenes to render")
    ap.add_argument("--seed", type=int, default=24)
    ap.add_argument("--tinyrenderer", action="store_true", help="render with TinyRenderer instead of OpenGL")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    if not a.tinyrenderer:
        R.use_opengl()
    # A nearer clipping plane than the renderer's 5 cm gives the depth buffer the resolution to
    # keep the marker's top (3 mm) off the floor at 5 m; nothing here is nearer than 0.5 m.
    projection = R.projection_from_intrinsics
    R.projection_from_intrinsics = lambda k: projection(k, near=0.5)
    rng = np.random.default_rng(a.seed)
    floor_rng = np.random.default_rng(a.seed + 1)
    floors = [R.Floor(texture=floor_texture(floor_rng)) for _ in range(3)]
    index, tries = 0, 0
    while index < a.n and tries < 50 * a.n:
        tries += 1
        drawn = make_scene(rng, index, with_marker=index % 4 in (1, 2))
        if drawn is None:
            continue
        cam, robot, marker = drawn
        k = R.Intrinsics(cam["fx"], cam["fy"], cam["cx"] + 0.5, cam["cy"] + 0.5, WIDTH, HEIGHT)
        mount = R.Mount(cam["height_m"], cam["pitch_deg"], cam["roll_deg"])
        length_m, robot_file = ROBOTS[robot["model"]]
        pose = R.RobotPose(robot["model"], robot["x_m"], robot["y_m"], robot["yaw_rad"], length_m=length_m)
        uids = []
        if marker is not None:
            uids = add_marker(marker["side_m"], marker["x_m"], marker["y_m"], marker["yaw_rad"], marker["id"])
        light = R.Lighting(direction=tuple(rng.uniform([-1, -1, 2], [1, 1, 4])), shadow=SHADOW)
        img, boxes = R.render_scene(k, mount, [pose], floor=floors[index % 3], lighting=light, background_rgb=(200, 210, 225))
        for uid in uids:
            p.removeBody(uid, physicsClientId=R._session().client)
        if not boxes:
            continue
        b = boxes[0]
        if b.x0 < 2 or b.y0 < 2 or b.x1 > WIDTH - 2 or b.y1 > HEIGHT - 2:
            continue  # the robot is cut by the image's edge
        name = f"scene_{index:03d}"
        cv2.imwrite(os.path.join(a.out, name + ".jpg"), cv2.cvtColor(img, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 92])
        truth = dict(image=name + ".jpg", camera=cam, robot=dict(robot, file=os.path.relpath(robot_file, a.out), box_px=[b.x0, b.y0, b.x1, b.y1]),
                     marker=marker, renderer="tinyrenderer" if a.tinyrenderer else "opengl-egl", seed=a.seed)
        with open(os.path.join(a.out, name + ".json"), "w") as fh:
            json.dump(truth, fh, indent=1)
        print(f"{name}: h {cam['height_m']:.2f} m, pitch {cam['pitch_deg']:.1f}, roll {cam['roll_deg']:.1f}, fov {cam['hfov_deg']:.0f}, "
              f"{robot['model']} {robot['band']} at ({robot['x_m']:.2f}, {robot['y_m']:.2f}), box {b.x1 - b.x0:.0f}x{b.y1 - b.y0:.0f} px"
              + (f", marker {marker['side_m']} m" if marker else ""))
        index += 1


if __name__ == "__main__":
    main()
