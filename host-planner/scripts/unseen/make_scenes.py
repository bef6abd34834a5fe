"""Render DreamToNav's unseen-style scene set (host-planner/eval/unseen-scenes/<scene>/).

    nice -n 19 python3 host-planner/scripts/unseen/make_scenes.py [--out host-planner/eval/unseen-scenes] [--count 36]

A yardstick for the built-in refiner and dreamer on photos unlike the shipped examples
(``scripts/examples/render_examples.py``). What differs, on purpose:

* **Renderer** -- Mesa OpenGL through pybullet's EGL plugin (``render.use_opengl()``), not the
  TinyRenderer that drew the examples and the detector's training set: another rasteriser, light
  model and texture filtering.
* **Floors** -- procedural, drawn in metres: ceramic tiles with grout, concrete with stains and
  saw-cut joints, wood planks with grain, carpet tiles, painted (epoxy) floors with lane lines.
* **Lighting** -- a moving OpenGL light, then what a camera and a room add: exposure, a white
  balance cast, a light pool (a smooth brightness gradient), vignetting, soft cast shadows of the
  objects and the robot on the floor, sensor noise; most images are JPEGs (as a phone writes).
* **Cameras** -- 2.0-3.2 m high, pitched 30-48 deg down, a horizontal field of view of 64-74 deg,
  a small roll and an off-centre principal point, several image sizes around 960x544.
* **Objects** -- 2-4 per scene: boxes (not square, any yaw), cylinders, spheres and cones
  (a mesh) of varied sizes and colours.
* **Robots** -- at their real size (the URDFs as shipped: Husky 0.99 m, A1, Laikago; a few MIT
  racecars and Mini Cheetahs), at start poses across the lower part of the view, heading within
  +-20 deg of straight away from the camera (the built-in refiner's stated assumption).
* **Robot files** -- "tape-measure" files: the shipped profile with the body box measured on the
  model and rounded to the centimetre; no ``outline_m`` and no legged footprint.

Each scene folder gets ``scene.jpg`` (or ``scene.png``), ``camera.toml`` (the exact pinhole camera
of the image), ``robot.toml``, ``command.txt`` (one plain command) and ``truth.json``: every
object's colour, shape, centre, yaw, size, footprint (polygon for boxes, radius otherwise) and
height; the robot's model, detector class, pose and body box; the camera; the command and the
**intended stopping point**. That point is computed from the geometry and the built-in refiner's
*documented* meaning of a command, never from the planner's output: the robot's body-box centre on
the straight line from its start to the target's footprint centre, where the robot's front (half
its measured length ahead of the centre) is the stop distance from the target's footprint
(the command's "stop N m before it", else the documented default of 0.30 m); a radius of 0.10 m
around it is the stopping region.

Frames: the plan frame of the README's "Frames and units" (ground under the camera, +x along the
optical axis, +y left, +z up; m, rad). Deterministic: every random draw comes from a generator
seeded with (SEED, scene index); scenes that fail a check (something outside the view, objects
overlapping in the image, no room to stop or pass) are redrawn from the same generator. The
layouts and truth.json are reproduced exactly; the images to within rendering noise (Mesa's
llvmpipe rasteriser is not bit-exact from run to run).
"""

from __future__ import annotations

import argparse
import heapq
import json
import math
import os
import shutil
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "detector"))

import cv2  # noqa: E402
import pybullet as p  # noqa: E402

import render as R  # noqa: E402

SEED = 20261223
DEFAULT_STOP_M = 0.30  # refine::builtin::BuiltinRefinerConfig::default_stop_m
STOP_RADIUS_M = 0.10
FLOOR_TEXTURE_PX = 4096  # over the 24 m floor: ~6 mm a texel
FLOOR_M = 24.0  # the floor square: x from -1 to 23 m, y from -12 to 12 m

# Colour name -> base RGB (0-1); each object jitters it a little.
COLOURS = {
    "red": (0.82, 0.09, 0.08),
    "blue": (0.10, 0.24, 0.88),
    "green": (0.12, 0.66, 0.18),
    "yellow": (0.92, 0.80, 0.10),
    "orange": (0.96, 0.46, 0.06),
    "purple": (0.52, 0.16, 0.74),
    "cyan": (0.08, 0.72, 0.80),
    "pink": (0.92, 0.20, 0.62),
}
COLOUR_WEIGHTS = {"red": 3, "blue": 3, "green": 3, "yellow": 2, "orange": 2, "purple": 2, "cyan": 1, "pink": 1}
SHAPE_WEIGHTS = {"box": 0.45, "cylinder": 0.33, "sphere": 0.11, "cone": 0.11}
# model -> (hw-config profile, how the command moves it)
ROBOTS = {
    "husky": ("ugv-odrive", "drive"),
    "a1": ("go1", "walk"),
    "laikago": ("go1", "walk"),
    "racecar": ("ugv-odrive", "drive"),
    "mini_cheetah": ("go1", "walk"),
}
ROBOT_CYCLE = ["husky", "a1", "laikago", "husky", "a1", "laikago", "husky", "laikago", "a1",
               "racecar", "mini_cheetah", "husky"]
FLOORS = ["tiles", "concrete", "wood", "carpet", "painted"]
IMAGE_SIZES = [(960, 544), (1024, 576), (896, 512), (960, 540), (848, 480)]


# ---------------------------------------------------------------------------------------------
# Floors: textures over a FLOOR_M x FLOOR_M floor box (texture row/column = metres / FLOOR_M).

def _smooth_noise(rng, size, cells, octaves=4, persistence=0.55):
    """Multi-octave value noise in [-1, 1] (float32, size x size)."""
    out = np.zeros((size, size), np.float32)
    amp, total = 1.0, 0.0
    for o in range(octaves):
        n = max(2, cells * 2 ** o)
        small = rng.random((n, n)).astype(np.float32) * 2.0 - 1.0
        out += amp * cv2.resize(small, (size, size), interpolation=cv2.INTER_CUBIC)
        total += amp
        amp *= persistence
    return out / total


def _hsv_rgb(h_deg, s, v):
    """RGB 0-255 floats of an HSV colour."""
    c = v * s
    x = c * (1 - abs((h_deg / 60.0) % 2 - 1))
    m = v - c
    r, g, b = [(c, x, 0), (x, c, 0), (0, c, x), (0, x, c), (x, 0, c), (c, 0, x)][int(h_deg // 60) % 6]
    return np.array([(r + m) * 255, (g + m) * 255, (b + m) * 255], np.float32)


def floor_tiles(rng, size):
    px_m = size / FLOOR_M
    tile_m = float(rng.choice([0.3, 0.4, 0.45, 0.5, 0.6]))
    grout_m = float(rng.uniform(0.005, 0.011))
    base = _hsv_rgb(rng.uniform(20, 50), rng.uniform(0.04, 0.18), rng.uniform(0.62, 0.86))
    grout = base * rng.uniform(0.55, 0.8) if rng.random() < 0.7 else base * 0.35 + 40
    n = int(math.ceil(FLOOR_M / tile_m))
    jitter = rng.normal(0.0, 0.035, (n, n, 1)).astype(np.float32)
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float32) / px_m
    ti, tj = (yy // tile_m).astype(int).clip(0, n - 1), (xx // tile_m).astype(int).clip(0, n - 1)
    img = base[None, None, :] * (1.0 + jitter[ti, tj]) + 7.0 * _smooth_noise(rng, size, 256, 2)[..., None]
    fy, fx = yy % tile_m, xx % tile_m
    joint = (np.minimum(fy, tile_m - fy) < grout_m / 2) | (np.minimum(fx, tile_m - fx) < grout_m / 2)
    img[joint] = grout
    return img, dict(kind="tiles", tile_m=tile_m, grout_m=round(grout_m, 4))


def floor_concrete(rng, size):
    base = _hsv_rgb(rng.uniform(25, 60), rng.uniform(0.03, 0.12), rng.uniform(0.48, 0.72))
    n1 = _smooth_noise(rng, size, 8, 6, 0.6)
    n2 = _smooth_noise(rng, size, 400, 1)
    img = base[None, None, :] * (1.0 + 0.10 * n1[..., None]) + 9.0 * n2[..., None]
    # Stains: a few dark blotches.
    stains = np.clip(_smooth_noise(rng, size, 20, 3) - 0.35, 0, 1)
    img *= (1.0 - 0.45 * stains)[..., None]
    # Saw-cut joints every 3-5 m.
    px_m = size / FLOOR_M
    pitch_m = float(rng.uniform(3.0, 5.0))
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float32) / px_m
    joint = (np.abs((yy + 0.3) % pitch_m) < 0.006) | (np.abs((xx + 0.7) % pitch_m) < 0.006)
    img[joint] *= 0.55
    return img, dict(kind="concrete", joint_pitch_m=round(pitch_m, 2))


def floor_wood(rng, size):
    px_m = size / FLOOR_M
    plank_w = float(rng.uniform(0.09, 0.2))
    plank_l = float(rng.uniform(0.9, 2.4))
    hue = rng.uniform(24, 38)
    sat = rng.uniform(0.28, 0.5)
    val = rng.uniform(0.42, 0.78)
    base = _hsv_rgb(hue, sat, val)
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float32) / px_m
    row = (yy // plank_w).astype(int)
    offset = (row * 0.37 * plank_l) % plank_l  # staggered butt joints
    col = ((xx + offset) // plank_l).astype(int)
    ids = row * 1000 + col
    plank_rng = np.random.default_rng(int(rng.integers(1 << 31)))
    shade = plank_rng.normal(0, 0.08, 1 << 16).astype(np.float32)
    img = base[None, None, :] * (1.0 + shade[ids % (1 << 16)])[..., None]
    # Grain: noise stretched along the planks (x).
    small = rng.random((size // 2, 24)).astype(np.float32) - 0.5
    grain = cv2.resize(small, (size, size), interpolation=cv2.INTER_CUBIC)
    img *= (1.0 + 0.16 * grain)[..., None]
    gap = (np.minimum(yy % plank_w, plank_w - yy % plank_w) < 0.0015) | \
          (np.minimum((xx + offset) % plank_l, plank_l - (xx + offset) % plank_l) < 0.0015)
    img[gap] *= 0.5
    return img, dict(kind="wood", plank_width_m=round(plank_w, 3), plank_length_m=round(plank_l, 2),
                     hue_deg=round(float(hue), 1), saturation=round(float(sat), 2))


def floor_carpet(rng, size):
    px_m = size / FLOOR_M
    base = _hsv_rgb(rng.choice([30.0, 210.0, 200.0, 40.0, 0.0]), rng.uniform(0.05, 0.25), rng.uniform(0.3, 0.62))
    pile = rng.normal(0, 1, (size, size)).astype(np.float32)
    pile = cv2.GaussianBlur(pile, (0, 0), 0.8)
    img = base[None, None, :] * (1.0 + 0.12 * pile[..., None]) * (1.0 + 0.06 * _smooth_noise(rng, size, 30, 2)[..., None])
    # Carpet tiles laid quarter-turned: alternating sheen.
    t = 0.5
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float32) / px_m
    checker = ((yy // t).astype(int) + (xx // t).astype(int)) % 2
    img *= (1.0 + rng.uniform(0.03, 0.08) * (checker[..., None] * 2 - 1))
    return img, dict(kind="carpet", tile_m=t)


def floor_painted(rng, size):
    px_m = size / FLOOR_M
    base = _hsv_rgb(rng.choice([140.0, 200.0, 30.0, 0.0]), rng.uniform(0.0, 0.22), rng.uniform(0.4, 0.66))
    img = base[None, None, :] * (1.0 + 0.05 * _smooth_noise(rng, size, 60, 3)[..., None]) + 4.0 * _smooth_noise(rng, size, 500, 1)[..., None]
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float32) / px_m
    lines = []
    # Lanes along the plan's x axis (texture columns) and crossing ones (rows), white paint.
    lane_w = float(rng.uniform(0.05, 0.1))
    spacing = float(rng.uniform(2.5, 4.0))
    for k, axis in enumerate(["x", "y"]):
        coord = yy if axis == "x" else xx
        phase = float(rng.uniform(0, spacing))
        d = np.abs((coord - phase + spacing / 2) % spacing - spacing / 2)
        mask = d < lane_w / 2
        img[mask] = np.array([228, 228, 222], np.float32) * rng.uniform(0.85, 1.0)
        lines.append(dict(axis=axis, spacing_m=round(spacing, 2), width_m=round(lane_w, 3), colour="white"))
    return img, dict(kind="painted", lines=lines)


FLOOR_MAKERS = {"tiles": floor_tiles, "concrete": floor_concrete, "wood": floor_wood, "carpet": floor_carpet,
                "painted": floor_painted}


# ---------------------------------------------------------------------------------------------
# Geometry.

def camera_axes(cam):
    """Camera axes (x right, y down, z forward) in the plan frame for pitch and roll."""
    pitch, roll = math.radians(cam["pitch_deg"]), math.radians(cam["roll_deg"])
    fwd = np.array([math.cos(pitch), 0.0, -math.sin(pitch)])
    down0 = np.array([-math.sin(pitch), 0.0, -math.cos(pitch)])
    right0 = np.array([0.0, -1.0, 0.0])
    # Roll: right-handed about the optical axis (hw-config's convention, render.view_from_mount).
    cr, sr = math.cos(roll), math.sin(roll)
    right = cr * right0 + sr * down0
    down = -sr * right0 + cr * down0
    return right, down, fwd


def project(points, cam):
    """Plan-frame points (N x 3) -> pixels (N x 2); NaN behind the camera."""
    right, down, fwd = camera_axes(cam)
    rel = np.asarray(points, float).reshape(-1, 3) - np.array([0.0, 0.0, cam["height_m"]])
    xc, yc, zc = rel @ right, rel @ down, rel @ fwd
    zc = np.where(zc > 1e-6, zc, np.nan)
    return np.stack([cam["fx"] * xc / zc + cam["cx"], cam["fy"] * yc / zc + cam["cy"]], axis=1)


def ground_from_pixel(cam, u, v):
    right, down, fwd = camera_axes(cam)
    d = fwd + (u - cam["cx"]) / cam["fx"] * right + (v - cam["cy"]) / cam["fy"] * down
    if d[2] >= -1e-6:
        return None
    t = cam["height_m"] / -d[2]
    return float(t * d[0]), float(t * d[1])


def box_corners_2d(x, y, yaw, lx, ly):
    c, s = math.cos(yaw), math.sin(yaw)
    return [(x + c * dx - s * dy, y + s * dx + c * dy) for dx, dy in
            ((lx / 2, ly / 2), (-lx / 2, ly / 2), (-lx / 2, -ly / 2), (lx / 2, -ly / 2))]


def object_points_3d(o, n=24):
    """Points on an object's surface hull (for its image box and shadow)."""
    if o["shape"] == "box":
        lx, ly, lz = o["size_m"]
        return [(px, py, z) for px, py in box_corners_2d(o["x_m"], o["y_m"], o["yaw_rad"], lx, ly) for z in (0.0, lz)]
    r, h = o["radius_m"], o["height_m"]
    pts = []
    for k in range(n):
        a = 2 * math.pi * k / n
        if o["shape"] == "cylinder":
            pts += [(o["x_m"] + r * math.cos(a), o["y_m"] + r * math.sin(a), z) for z in (0.0, h)]
        elif o["shape"] == "cone":
            pts.append((o["x_m"] + r * math.cos(a), o["y_m"] + r * math.sin(a), 0.0))
        else:  # sphere
            for el in (-1.2, -0.6, 0.0, 0.6, 1.2):
                pts.append((o["x_m"] + r * math.cos(a) * math.cos(el), o["y_m"] + r * math.sin(a) * math.cos(el),
                            r + r * math.sin(el)))
    if o["shape"] == "cone":
        pts.append((o["x_m"], o["y_m"], h))
    if o["shape"] == "sphere":
        pts += [(o["x_m"], o["y_m"], 0.0), (o["x_m"], o["y_m"], 2 * r)]
    return pts


def footprint_distance(o, pt):
    """Signed distance from a ground point to an object's footprint (negative inside), m."""
    if o["shape"] == "box":
        c, s = math.cos(o["yaw_rad"]), math.sin(o["yaw_rad"])
        dx, dy = pt[0] - o["x_m"], pt[1] - o["y_m"]
        lx, ly = c * dx + s * dy, -s * dx + c * dy
        qx, qy = abs(lx) - o["size_m"][0] / 2, abs(ly) - o["size_m"][1] / 2
        return math.hypot(max(qx, 0), max(qy, 0)) + min(max(qx, qy), 0.0)
    return math.hypot(pt[0] - o["x_m"], pt[1] - o["y_m"]) - o["radius_m"]


def bbox_px(points, cam):
    uv = project(points, cam)
    if np.isnan(uv).any():
        return None
    return [float(uv[:, 0].min()), float(uv[:, 1].min()), float(uv[:, 0].max()), float(uv[:, 1].max())]


def boxes_overlap(a, b, margin):
    return a[0] - margin < b[2] and b[0] - margin < a[2] and a[1] - margin < b[3] and b[1] - margin < a[3]


def stop_point(robot_xy, target, stop_m, half_length_m):
    """The intended stopping point: on the line from the robot's start to the target's centre,
    the body-box centre where the robot's front is `stop_m` from the target's footprint."""
    c = np.array([target["x_m"], target["y_m"]])
    s = np.array(robot_xy)
    u = (c - s) / np.linalg.norm(c - s)
    lo, hi = 0.0, 2.0
    for _ in range(60):  # centre-to-surface distance along -u
        m = (lo + hi) / 2
        if footprint_distance(target, c - m * u) < 0:
            lo = m
        else:
            hi = m
    d = hi + stop_m + half_length_m
    g = c - d * u
    return [float(g[0]), float(g[1])], float(math.atan2(u[1], u[0]))


def path_exists(start, goal, objects, inflate, bounds, res=0.05):
    """Grid A* on the ground: is there a way from start to goal keeping `inflate` from every footprint?"""
    (x0, y0), (x1, y1) = bounds
    nx, ny = int((x1 - x0) / res) + 1, int((y1 - y0) / res) + 1
    xs = x0 + np.arange(nx) * res
    ys = y0 + np.arange(ny) * res
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    free = np.ones((nx, ny), bool)
    for o in objects:
        if o["shape"] == "box":
            c, s = math.cos(o["yaw_rad"]), math.sin(o["yaw_rad"])
            dx, dy = gx - o["x_m"], gy - o["y_m"]
            lx, ly = c * dx + s * dy, -s * dx + c * dy
            qx, qy = np.abs(lx) - o["size_m"][0] / 2, np.abs(ly) - o["size_m"][1] / 2
            d = np.hypot(np.maximum(qx, 0), np.maximum(qy, 0)) + np.minimum(np.maximum(qx, qy), 0)
        else:
            d = np.hypot(gx - o["x_m"], gy - o["y_m"]) - o["radius_m"]
        free &= d >= inflate
    cell = lambda p_: (int(round((p_[0] - x0) / res)), int(round((p_[1] - y0) / res)))  # noqa: E731
    s, g = cell(start), cell(goal)
    if not (0 <= s[0] < nx and 0 <= s[1] < ny and 0 <= g[0] < nx and 0 <= g[1] < ny) or not free[g]:
        return False
    free[s] = True
    seen = np.zeros_like(free)
    heap = [(0.0, s)]
    while heap:
        _, (i, j) = heapq.heappop(heap)
        if (i, j) == g:
            return True
        if seen[i, j]:
            continue
        seen[i, j] = True
        for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)):
            a, b = i + di, j + dj
            if 0 <= a < nx and 0 <= b < ny and free[a, b] and not seen[a, b]:
                heapq.heappush(heap, (math.hypot(a - g[0], b - g[1]), (a, b)))
    return False


# ---------------------------------------------------------------------------------------------
# Robots.

_MEASURED = {}


def measure_robot(model):
    """The model's axis-aligned box at yaw 0 in its base frame, as shipped: (min xyz, max xyz)."""
    if model not in _MEASURED:
        s = R._session()
        uid = R._place_robot(s, R.RobotPose(model, 0.0, 0.0, 0.0), 0, None)
        lo = np.full(3, np.inf)
        hi = -lo
        for link in range(-1, p.getNumJoints(uid, physicsClientId=s.client)):
            a, b = p.getAABB(uid, link, physicsClientId=s.client)
            lo, hi = np.minimum(lo, a), np.maximum(hi, b)
        R._hide(s, uid)
        _MEASURED[model] = (lo, hi)
    return _MEASURED[model]


def robot_toml(profile, name, dims, description):
    """A tape-measure robot file: the shipped profile with the body box replaced (cm), no
    footprint, no outline."""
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
                line = f"{key} = {dims[key]:.2f}\n"
            elif section == "[body]" and (key.startswith("footprint_") or key == "outline_m"):
                continue
            out.append(line)
    head = (f"# Written by host-planner/scripts/unseen/make_scenes.py from hw-config/robots/{profile}.toml: a\n"
            "# tape-measure file -- the body box is the rendered model's envelope to the centimetre (no\n"
            "# outline_m, no footprint); everything else is the shipped profile.\n")
    return head + "".join(out)


def camera_toml(cam, image_name):
    return f"""# Written by host-planner/scripts/unseen/make_scenes.py: the exact pinhole camera of {image_name}
# (pybullet's OpenGL renderer through EGL, no lens distortion).
description = "Unseen-style scene camera, {cam['width']}x{cam['height']}, {cam['height_m']:.2f} m high, {cam['pitch_deg']:.1f} deg down, HFOV {cam['hfov_deg']:.1f} deg"

[image]
width = {cam['width']}
height = {cam['height']}

[intrinsics]
fx = {cam['fx']:.3f}
fy = {cam['fy']:.3f}
cx = {cam['cx']:.3f}
cy = {cam['cy']:.3f}
distortion = [0.0, 0.0, 0.0, 0.0, 0.0]

[mount]
height_m = {cam['height_m']:.3f}
pitch_deg = {cam['pitch_deg']:.3f}
roll_deg = {cam['roll_deg']:.3f}
"""


# ---------------------------------------------------------------------------------------------
# A scene: draw, check, render.

def weighted(rng, table):
    keys = list(table)
    w = np.array([table[k] for k in keys], float)
    return keys[int(rng.choice(len(keys), p=w / w.sum()))]


def draw_camera(rng):
    w, h = IMAGE_SIZES[int(rng.integers(len(IMAGE_SIZES)))]
    hfov = float(rng.uniform(64.0, 74.0))
    f = (w / 2.0) / math.tan(math.radians(hfov) / 2.0)
    return dict(width=w, height=h, fx=f, fy=f, cx=w / 2.0 + float(rng.uniform(-6, 6)),
                cy=h / 2.0 + float(rng.uniform(-6, 6)), height_m=float(rng.uniform(2.0, 3.2)),
                pitch_deg=float(rng.uniform(30.0, 48.0)), roll_deg=float(rng.uniform(-2.0, 2.0)), hfov_deg=hfov)


def draw_object(rng, colour, shape, x, y):
    rgb = np.clip(np.array(COLOURS[colour]) * rng.uniform(0.85, 1.1) + rng.normal(0, 0.02, 3), 0, 1)
    o = dict(colour=colour, shape=shape, x_m=float(x), y_m=float(y), yaw_rad=0.0, rgb=[float(c) for c in rgb])
    if shape == "box":
        lx, ly = float(rng.uniform(0.2, 0.6)), float(rng.uniform(0.2, 0.6))
        o.update(size_m=[lx, ly, float(rng.uniform(0.2, 0.6))], yaw_rad=float(rng.uniform(-math.pi / 2, math.pi / 2)))
        o["height_m"] = o["size_m"][2]
    elif shape == "cylinder":
        o.update(radius_m=float(rng.uniform(0.08, 0.25)), height_m=float(rng.uniform(0.25, 0.8)))
    elif shape == "sphere":
        r = float(rng.uniform(0.12, 0.25))
        o.update(radius_m=r, height_m=2 * r)
    else:
        o.update(radius_m=float(rng.uniform(0.12, 0.25)), height_m=float(rng.uniform(0.3, 0.6)))
    return o


def bounding_radius(o):
    return math.hypot(o["size_m"][0], o["size_m"][1]) / 2 if o["shape"] == "box" else o["radius_m"]


def label(o):
    return f"{o['colour']} {o['shape']}"


def draw_scene(rng, index):
    """Draw one scene's layout and command until every check passes."""
    model = ROBOT_CYCLE[index % len(ROBOT_CYCLE)]
    profile, verb = ROBOTS[model]
    lo, hi = measure_robot(model)
    length, width, height = (float(v) for v in (hi - lo))
    half_l, half_w = length / 2, width / 2
    for attempt in range(4000):
        cam = draw_camera(rng)
        w, h = cam["width"], cam["height"]
        # The robot: its centre seen in the lower third of the image, heading within +-20 deg.
        g = ground_from_pixel(cam, rng.uniform(0.3 * w, 0.7 * w), rng.uniform(0.62 * h, 0.8 * h))
        if g is None:
            continue
        rx, ry = g
        ryaw = float(rng.uniform(-math.radians(20), math.radians(20)))
        rbox = bbox_px([(px, py, z) for px, py in box_corners_2d(rx, ry, ryaw, length, width) for z in (0.0, height)], cam)
        if rbox is None or rbox[0] < 0.04 * w or rbox[2] > 0.96 * w or rbox[3] > 0.97 * h:
            continue
        # The target: ahead of the robot, 1.4-4 m, within +-45 deg of its heading.
        n_obj = 2 + index % 3
        colours, objects = [], []
        for k in range(n_obj):
            while True:
                c = weighted(rng, COLOUR_WEIGHTS)
                if colours.count(c) == 0 or (colours.count(c) == 1 and rng.random() < 0.15):
                    break
            shape = weighted(rng, SHAPE_WEIGHTS) if k > 0 else ("box" if rng.random() < 0.58 else "cylinder")
            # Never two objects of one colour and one shape: the plain commands name colour and shape.
            if any(o["colour"] == c and o["shape"] == shape for o in objects):
                shape = "box" if shape != "box" else "cylinder"
            if k == 0:
                dist, bearing = rng.uniform(1.4, 4.0), ryaw + rng.uniform(-0.8, 0.8)
                ox, oy = rx + dist * math.cos(bearing), ry + dist * math.sin(bearing)
            elif k == 1 and rng.random() < 0.45:
                # Something between the robot and the target (a reason to go around).
                t = objects[0]
                f = rng.uniform(0.4, 0.65)
                lat = rng.normal(0, 0.12)
                dx, dy = t["x_m"] - rx, t["y_m"] - ry
                n = math.hypot(dx, dy)
                ox, oy = rx + f * dx - lat * dy / n, ry + f * dy + lat * dx / n
            else:
                gp = ground_from_pixel(cam, rng.uniform(0.08 * w, 0.92 * w), rng.uniform(0.12 * h, 0.7 * h))
                if gp is None:
                    break
                ox, oy = gp
            objects.append(draw_object(rng, c, shape, ox, oy))
            colours.append(c)
        if len(objects) != n_obj:
            continue
        target = objects[0]
        # Checks: in view, apart in the image and on the ground, room to stop and to pass.
        boxes = [bbox_px(object_points_3d(o), cam) for o in objects]
        if any(b is None or b[0] < 0.02 * w or b[2] > 0.98 * w or b[1] < 0.03 * h or b[3] > 0.97 * h for b in boxes):
            continue
        if any(boxes_overlap(boxes[i], boxes[j], 6) for i in range(n_obj) for j in range(i)):
            continue
        if any(boxes_overlap(b, rbox, 10) for b in boxes):
            continue
        if any(footprint_distance(o, (rx, ry)) < max(half_l, half_w) + 0.35 for o in objects):
            continue
        if any(math.hypot(a["x_m"] - b["x_m"], a["y_m"] - b["y_m"]) < bounding_radius(a) + bounding_radius(b) + 0.25
               for i, a in enumerate(objects) for b in objects[:i]):
            continue
        if min(o["height_m"] for o in objects) < 0.15:
            continue
        # The command.
        between = [o for o in objects[1:] if _blocks(o, (rx, ry), target, half_w)]
        others = objects[1:]
        r = rng.random()
        stop_m = DEFAULT_STOP_M
        if between and r < 0.35:
            o = between[0]
            cmd = f"{verb.capitalize()} around the {label(o)} to the {label(target)}."
            avoid = [o]
            form = "around"
        elif between and r < 0.75:
            o = between[0]
            cmd = f"{verb} to the {label(target)}, keep clear of the {label(o)}"
            avoid = [o]
            form = "keep-clear"
        elif between:
            cmd = f"go to the {label(target)} and avoid the obstacles"
            avoid = others
            form = "avoid-all"
        else:
            choice = int(rng.integers(6))
            avoid = []
            if choice == 0:
                cmd, form = f"{verb} to the {label(target)}", "plain"
            elif choice == 1:
                stop_m = float(rng.choice([0.4, 0.5, 0.6]))
                cmd, form = f"go to the {label(target)} and stop {stop_m:.1f} m before it", "stop-m"
            elif choice == 2:
                stop_m = float(rng.choice([0.25, 0.4, 0.5]))
                cmd, form = f"move towards the {label(target)} and stop {round(stop_m * 100)} cm in front of it", "stop-cm"
            elif choice == 3:
                cmd, form = f"head to the {label(target)} slowly", "slow"
            elif choice == 4 and others:
                cmd, form = f"navigate to the {label(target)}, keep clear of the {label(others[0])}", "keep-clear"
                avoid = [others[0]]
            else:
                cmd, form = f"{verb} straight to the {label(target)}", "plain"
        goal, approach = stop_point((rx, ry), target, stop_m, half_l)
        # The stopping point: in view, free (the robot's half width + 0.15 m from anything but
        # the target), reachable with the clearances the refiner documents.
        gpx = project([(goal[0], goal[1], 0.0)], cam)[0]
        if np.isnan(gpx).any() or not (0.08 * w < gpx[0] < 0.92 * w and 0.12 * h < gpx[1] < 0.95 * h):
            continue
        if any(footprint_distance(o, goal) < half_w + 0.2 for o in objects[1:]):
            continue
        if footprint_distance(target, goal) < half_l + stop_m - 0.02:
            continue
        if math.hypot(goal[0] - rx, goal[1] - ry) < 0.5:
            continue
        inflate = half_w + 0.2
        xs = [rx, goal[0]] + [o["x_m"] for o in objects]
        ys = [ry, goal[1]] + [o["y_m"] for o in objects]
        bounds = ((min(xs) - 1.5, min(ys) - 1.5), (max(xs) + 1.5, max(ys) + 1.5))
        if not path_exists((rx, ry), goal, objects[1:], inflate, bounds):
            continue
        robot = dict(model=model, profile=profile, detector_class=R.ROBOT_MODELS[model][1], x_m=rx, y_m=ry,
                     yaw_rad=ryaw, body=dict(length_m=length, width_m=width, height_m=height, base_height_m=0.0),
                     base_centre_offset_m=[float((lo[0] + hi[0]) / 2), float((lo[1] + hi[1]) / 2)])
        return dict(camera=cam, robot=robot, objects=objects, command=cmd, command_form=form, target=target,
                    avoid=avoid, stop_m=stop_m, goal=goal, approach_yaw=approach, attempts=attempt + 1)
    raise RuntimeError(f"scene {index}: no valid layout in 4000 draws")


def _blocks(o, start, target, half_w):
    """Whether `o` lies across the straight way from `start` to `target`."""
    s = np.array(start)
    t = np.array([target["x_m"], target["y_m"]])
    c = np.array([o["x_m"], o["y_m"]])
    d = t - s
    n = np.linalg.norm(d)
    u = d / n
    along = float((c - s) @ u)
    lat = float(-(c - s)[0] * u[1] + (c - s)[1] * u[0])
    return 0.3 < along < n - 0.3 and abs(lat) < bounding_radius(o) + half_w + 0.1


_CONES = {}


def _cone_visual(sess, radius, height):
    key = (round(radius, 4), round(height, 4))
    if key not in _CONES:
        n = 64
        path = os.path.join(sess.tmpdir, f"cone_{len(_CONES)}.obj")
        lines = ["o cone", f"v 0 0 {height:.5f}"]
        lines += [f"v {radius * math.cos(2 * math.pi * i / n):.5f} {radius * math.sin(2 * math.pi * i / n):.5f} 0" for i in range(n)]
        lines.append("v 0 0 0")
        hyp = math.hypot(radius, height)
        for i in range(n):
            a = 2 * math.pi * (i + 0.5) / n
            lines.append(f"vn {height / hyp * math.cos(a):.5f} {height / hyp * math.sin(a):.5f} {radius / hyp:.5f}")
        lines.append("vn 0 0 -1")
        for i in range(n):
            j = (i + 1) % n
            lines.append(f"f 1//{i + 1} {i + 2}//{i + 1} {j + 2}//{i + 1}")
            lines.append(f"f {n + 2}//{n + 1} {j + 2}//{n + 1} {i + 2}//{n + 1}")
        with open(path, "w") as f:
            f.write("\n".join(lines) + "\n")
        _CONES[key] = path
    return _CONES[key]


def add_object(sess, o):
    c = sess.client
    rgba = list(o["rgb"]) + [1.0]
    q = p.getQuaternionFromEuler([0.0, 0.0, o["yaw_rad"]])
    if o["shape"] == "box":
        lx, ly, lz = o["size_m"]
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=[lx / 2, ly / 2, lz / 2], rgbaColor=rgba, physicsClientId=c)
        z = lz / 2
    elif o["shape"] == "cylinder":
        vis = p.createVisualShape(p.GEOM_CYLINDER, radius=o["radius_m"], length=o["height_m"], rgbaColor=rgba, physicsClientId=c)
        z = o["height_m"] / 2
    elif o["shape"] == "sphere":
        vis = p.createVisualShape(p.GEOM_SPHERE, radius=o["radius_m"], rgbaColor=rgba, physicsClientId=c)
        z = o["radius_m"]
    else:
        vis = p.createVisualShape(p.GEOM_MESH, fileName=_cone_visual(sess, o["radius_m"], o["height_m"]), rgbaColor=rgba,
                                  physicsClientId=c)
        z = 0.0
    return p.createMultiBody(baseMass=0, baseVisualShapeIndex=vis, basePosition=[o["x_m"], o["y_m"], z],
                             baseOrientation=q, physicsClientId=c)


def _convex_hull_px(points):
    pts = np.asarray(points, np.float32).reshape(-1, 1, 2)
    return cv2.convexHull(pts).reshape(-1, 2)


def shadows(cam, shapes, light_dir, shape_hw):
    """A soft shadow mask (0-1): each 3-D point set pushed along the light onto the floor."""
    h, w = shape_hw
    mask = np.zeros((h, w), np.float32)
    lx, ly, lz = light_dir
    for pts in shapes:
        pts = np.asarray(pts, float)
        t = pts[:, 2:3] / lz
        ground = np.concatenate([pts[:, :2] - t * np.array([[lx, ly]]), np.zeros((len(pts), 1))], axis=1)
        both = np.concatenate([ground, np.concatenate([pts[:, :2], np.zeros((len(pts), 1))], axis=1)])
        uv = project(both, cam)
        if np.isnan(uv).any():
            continue
        hull = _convex_hull_px(uv)
        cv2.fillConvexPoly(mask, np.round(hull * 8).astype(np.int32), 1.0, lineType=cv2.LINE_AA, shift=3)
    sigma = max(1.5, 0.006 * w)
    return cv2.GaussianBlur(mask, (0, 0), sigma)


_FLOOR = {}


def load_floors(indices):
    """Make every scene's floor texture and load it, and the floor mesh, before any robot: pybullet's
    EGL renderer mis-assigns textures loaded after a URDF with its own textures (the floor then
    renders flat white or grey). Returns {index: (texture id, floor info)}."""
    sess = R._session()
    c = sess.client
    half = FLOOR_M / 2
    obj = os.path.join(sess.tmpdir, "floor.obj")
    with open(obj, "w") as f:
        f.write(f"o floor\nv -1 {half} 0\nv {FLOOR_M - 1} {half} 0\nv {FLOOR_M - 1} {-half} 0\nv -1 {-half} 0\n"
                "vt 0 1\nvt 1 1\nvt 1 0\nvt 0 0\nvn 0 0 1\nf 1/1/1 4/4/1 3/3/1\nf 1/1/1 3/3/1 2/2/1\n")
    vis = p.createVisualShape(p.GEOM_MESH, fileName=obj, physicsClientId=c)
    _FLOOR["uid"] = p.createMultiBody(baseMass=0, baseVisualShapeIndex=vis, basePosition=[0, 0, 0], physicsClientId=c)
    out = {}
    for i in indices:
        kind = FLOORS[i % len(FLOORS)]
        tex, info = FLOOR_MAKERS[kind](np.random.default_rng([SEED, 1000 + i]), FLOOR_TEXTURE_PX)
        path = os.path.join(sess.tmpdir, f"floor_{i}.png")
        cv2.imwrite(path, cv2.cvtColor(np.clip(tex, 0, 255).astype(np.uint8), cv2.COLOR_RGB2BGR))
        out[i] = (p.loadTexture(path, physicsClientId=c), info)
        os.remove(path)
    return out


def _floor(sess, texture_id):
    """The floor: a FLOOR_M square (x from -1 m) as a mesh with explicit texture coordinates (the
    OpenGL renderer maps a box's faces unevenly); texture row 0 at y = +FLOOR_M/2, column 0 at
    x = -1 m."""
    p.changeVisualShape(_FLOOR["uid"], -1, textureUniqueId=texture_id, rgbaColor=[1, 1, 1, 1], physicsClientId=sess.client)
    return _FLOOR["uid"]


def render(spec, rng, floor_tex, max_noise=3.5):
    """Render a scene: the RGB image (post-processed), the robot's visible box, the lighting used."""
    sess = R._session()
    c = sess.client
    cam = spec["camera"]
    k = R.Intrinsics(cam["fx"], cam["fy"], cam["cx"], cam["cy"], cam["width"], cam["height"])
    mount = R.Mount(cam["height_m"], cam["pitch_deg"], cam["roll_deg"])
    floor_uid = _floor(sess, floor_tex)
    for uid, _q, _c in sess.robots.values():
        R._hide(sess, uid)
    rb = spec["robot"]
    # The base such that the measured box's centre lies at the pose.
    ox, oy = rb["base_centre_offset_m"]
    cy_, sy_ = math.cos(rb["yaw_rad"]), math.sin(rb["yaw_rad"])
    bx = rb["x_m"] - (cy_ * ox - sy_ * oy)
    by = rb["y_m"] - (sy_ * ox + cy_ * oy)
    robot_uid = R._place_robot(sess, R.RobotPose(rb["model"], bx, by, rb["yaw_rad"]), 0, None)
    uids = [add_object(sess, o) for o in spec["objects"]]
    # The OpenGL light: azimuth anywhere, 25-80 deg up.
    az = float(rng.uniform(-math.pi, math.pi))
    el = float(rng.uniform(math.radians(25), math.radians(80)))
    light_dir = (math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el))
    p.configureDebugVisualizer(lightPosition=[5.0 + 8 * light_dir[0], 8 * light_dir[1], 8 * light_dir[2]], physicsClientId=c)
    img, seg = R._render(sess, k, R.view_from_mount(mount), R.projection_from_intrinsics(k), R.Lighting())
    for uid in uids:
        p.removeBody(uid, physicsClientId=c)
    img = img.astype(np.float32)
    hh, ww = seg.shape
    sky = seg < 0
    img[sky] = np.array([205, 210, 218], np.float32)
    # Cast shadows (floor pixels only), along the light's direction.
    body = rb["body"]
    robot_pts = [(px, py, z) for px, py in box_corners_2d(rb["x_m"], rb["y_m"], rb["yaw_rad"], body["length_m"] * 0.9,
                                                          body["width_m"] * 0.9) for z in (0.0, body["height_m"] * 0.85)]
    shadow_strength = float(rng.uniform(0.15, 0.45))
    smask = shadows(cam, [object_points_3d(o) for o in spec["objects"]] + [robot_pts], light_dir, (hh, ww))
    on_floor = (seg == floor_uid).astype(np.float32)
    img *= (1.0 - shadow_strength * smask * on_floor)[..., None]
    # Room light: exposure, white balance, a light pool, vignetting.
    exposure = float(rng.uniform(0.78, 1.22))
    wb = np.array([rng.uniform(0.9, 1.1), 1.0, rng.uniform(0.88, 1.1)], np.float32)
    yy, xx = np.mgrid[0:hh, 0:ww].astype(np.float32)
    pcx, pcy = rng.uniform(0, ww), rng.uniform(0, hh)
    pool_r = rng.uniform(0.5, 1.2) * ww
    pool_gain = float(rng.uniform(0.0, 0.3))
    pool = 1.0 - pool_gain + pool_gain * 2.0 * np.exp(-((xx - pcx) ** 2 + (yy - pcy) ** 2) / (2 * pool_r ** 2))
    rr = np.hypot((xx - ww / 2) / (ww / 2), (yy - hh / 2) / (hh / 2)) / math.sqrt(2)
    vig_gain = float(rng.uniform(0.0, 0.25))
    vignette = 1.0 - vig_gain * rr ** 2
    img = img * exposure * wb[None, None, :] * (pool * vignette)[..., None]
    noise_sigma = float(rng.uniform(0.8, 3.5)) * max_noise / 3.5
    img += rng.normal(0.0, noise_sigma, img.shape).astype(np.float32)
    out = np.clip(img, 0, 255).astype(np.uint8)
    mask = seg == robot_uid
    ys_, xs_ = np.nonzero(mask)
    robot_bbox = [float(xs_.min()), float(ys_.min()), float(xs_.max() + 1), float(ys_.max() + 1)] if len(xs_) else None
    lighting = dict(light_azimuth_deg=round(math.degrees(az), 1), light_elevation_deg=round(math.degrees(el), 1),
                    shadow_strength=round(shadow_strength, 2), exposure=round(exposure, 3),
                    white_balance_rgb=[round(float(v), 3) for v in wb], light_pool_gain=round(pool_gain, 3),
                    vignette=round(vig_gain, 3), noise_sigma=round(noise_sigma, 2))
    # Visible pixels per object (to check nothing hides another).
    visible = [int((seg == uid).sum()) for uid in uids]
    return out, robot_bbox, lighting, visible


def truth_object(o, cam):
    t = dict(label=label(o), colour=o["colour"], shape=o["shape"], x_m=round(o["x_m"], 4), y_m=round(o["y_m"], 4),
             height_m=round(o["height_m"], 4), rgb=[round(v, 3) for v in o["rgb"]])
    if o["shape"] == "box":
        t.update(yaw_rad=round(o["yaw_rad"], 4), size_m=[round(v, 4) for v in o["size_m"]],
                 footprint=dict(kind="polygon", points_m=[[round(a, 4), round(b, 4)] for a, b in
                                                          box_corners_2d(o["x_m"], o["y_m"], o["yaw_rad"], o["size_m"][0], o["size_m"][1])]))
    else:
        t.update(radius_m=round(o["radius_m"], 4),
                 footprint=dict(kind="disc", centre_m=[round(o["x_m"], 4), round(o["y_m"], 4)], radius_m=round(o["radius_m"], 4)))
    t["bbox_px"] = [round(v, 1) for v in bbox_px(object_points_3d(o), cam)]
    return t


def make_scene(index, out_dir, floor):
    rng = np.random.default_rng([SEED, index])
    spec = draw_scene(rng, index)
    tex, floor_info = floor
    floor_kind = floor_info["kind"]
    as_png = index % 9 == 4
    # A PNG is a clean render (little sensor noise, so the file stays small).
    img, robot_bbox, lighting, visible = render(spec, rng, tex, max_noise=0.6 if as_png else 3.5)
    cam = spec["camera"]
    name = f"s{index:02d}-{spec['robot']['model'].replace('_', '')}-{floor_kind}"
    folder = os.path.join(out_dir, name)
    if os.path.isdir(folder):
        shutil.rmtree(folder)
    os.makedirs(folder)
    image_name = "scene.png" if as_png else "scene.jpg"
    jpeg_q = int(rng.integers(82, 94))
    bgr = cv2.cvtColor(img, cv2.COLOR_RGB2BGR)
    if as_png:
        cv2.imwrite(os.path.join(folder, image_name), bgr, [cv2.IMWRITE_PNG_COMPRESSION, 9])
    else:
        cv2.imwrite(os.path.join(folder, image_name), bgr, [cv2.IMWRITE_JPEG_QUALITY, jpeg_q])
    rb = spec["robot"]
    body = rb["body"]
    dims = dict(length_m=round(body["length_m"], 2), width_m=round(body["width_m"], 2), height_m=round(body["height_m"], 2),
                base_height_m=0.0)
    with open(os.path.join(folder, "robot.toml"), "w") as f:
        f.write(robot_toml(rb["profile"], f"unseen-{name}", dims,
                           f"{rb['model']} (real size) in eval/unseen-scenes/{name}, tape-measured ({rb['profile']} profile)"))
    with open(os.path.join(folder, "camera.toml"), "w") as f:
        f.write(camera_toml(cam, image_name))
    with open(os.path.join(folder, "command.txt"), "w") as f:
        f.write(spec["command"] + "\n")
    t = spec["target"]
    truth = dict(
        scene=name,
        seed=[SEED, index],
        generator="host-planner/scripts/unseen/make_scenes.py",
        renderer="pybullet OpenGL (Mesa, EGL plugin) via host-planner/scripts/detector/render.py use_opengl()",
        note="Rendered truth for scoring only; the planner never reads this file.",
        frame="plan frame (README, Frames and units): ground under the camera, +x along the optical axis, +y left; m, rad",
        image=image_name,
        image_format="png" if as_png else f"jpeg q{jpeg_q}",
        camera={k_: (round(v, 4) if isinstance(v, float) else v) for k_, v in cam.items()},
        floor=floor_info,
        lighting=lighting,
        robot=dict(model=rb["model"], detector_class=rb["detector_class"], profile=rb["profile"],
                   x_m=round(rb["x_m"], 4), y_m=round(rb["y_m"], 4), yaw_rad=round(rb["yaw_rad"], 4),
                   body_measured_m={k_: round(v, 4) for k_, v in body.items()}, body_in_robot_file_m=dims,
                   bbox_px=robot_bbox),
        objects=[truth_object(o, cam) for o in spec["objects"]],
        objects_visible_px=visible,
        command=spec["command"],
        command_form=spec["command_form"],
        target=label(t),
        avoid=[label(o) for o in spec["avoid"]],
        stop=dict(
            definition=("the robot's body-box centre on the straight line from its start to the target's footprint "
                        "centre, where its front (half its measured length ahead of the centre) is stop_distance_m "
                        "from the target's footprint"),
            stop_distance_m=spec["stop_m"],
            point_m=[round(spec["goal"][0], 4), round(spec["goal"][1], 4)],
            radius_m=STOP_RADIUS_M,
            approach_yaw_rad=round(spec["approach_yaw"], 4),
        ),
    )
    with open(os.path.join(folder, "truth.json"), "w") as f:
        json.dump(truth, f, indent=2)
        f.write("\n")
    kb = os.path.getsize(os.path.join(folder, image_name)) / 1e3
    print(f"{name}: {cam['width']}x{cam['height']} {kb:.0f} kB, {len(spec['objects'])} objects, "
          f"\"{spec['command']}\" (draw {spec['attempts']}), robot box {robot_bbox}, visible px {visible}", flush=True)
    return name


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=os.path.join(HERE, "..", "..", "eval", "unseen-scenes"))
    ap.add_argument("--count", type=int, default=36)
    ap.add_argument("--only", type=int, default=None, help="render one scene index")
    args = ap.parse_args()
    out = os.path.abspath(args.out)
    os.makedirs(out, exist_ok=True)
    R.use_opengl()
    indices = [i for i in range(args.count) if args.only is None or i == args.only]
    floors = load_floors(indices)
    names = [make_scene(i, out, floors[i]) for i in indices]
    if args.only is None:
        with open(os.path.join(out, "index.json"), "w") as f:
            json.dump(dict(generator="host-planner/scripts/unseen/make_scenes.py", seed=SEED, scenes=sorted(names)), f, indent=2)
            f.write("\n")


if __name__ == "__main__":
    main()
