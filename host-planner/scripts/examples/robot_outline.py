"""The convex outline of a rendered robot model, for a robot file's `body.outline_m`.

    python3 host-planner/scripts/examples/robot_outline.py MODEL [--length-m L] [--points 40] [--check 200]
    python3 host-planner/scripts/examples/robot_outline.py MODEL ... --write ROBOT.toml

A detector's box is the image box of the robot's *visible outline*, which for a rigid robot is the
image box of the convex hull of its visual meshes (a projection's extreme pixels are projections
of hull vertices). A cuboid's corners are not that outline: a Husky's rounded bumpers and wheels
leave its envelope box's corners empty, so the box of the cuboid's projected corners is a few
pixels wider than the robot's at oblique headings, and the pose fit pays for it.

This script loads MODEL (a key of `scripts/detector/render.py`'s `ROBOT_MODELS`) exactly as the
renderer places it (standing pose, yaw 0, lowest point on the ground), reads every visual mesh
(STL binary/ASCII, OBJ) and primitive, transforms the vertices to the robot frame of the robot
files (x forward, y left, z up; origin on the ground under the measured box's centre, as
`render_examples.py` measures it), takes their 3-D convex hull, and keeps the hull vertices
that are extreme in a fixed set of directions (`--points` of them, the support points of a
Fibonacci sphere), so that the kept set's projected box stays within a fraction of a pixel of
the full hull's.

`--check N` renders the model at N seeded random poses with the renderer's own camera and
compares the projected boxes of (a) the kept outline and (b) the body box with the rendered
segmentation mask's box: the largest edge error in pixels, printed. `--write` replaces (or adds)
the `outline_m = [...]` line of a robot file's `[body]` section.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import struct
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "detector"))
sys.path.insert(0, HERE)

import pybullet as p  # noqa: E402
import pybullet_data  # noqa: E402
from scipy.spatial import ConvexHull  # noqa: E402

import render as R  # noqa: E402

DEFAULT_POINTS = 40


def read_mesh(path: str) -> np.ndarray:
    """Vertices (N x 3) of an STL (binary or ASCII) or OBJ file."""
    with open(path, "rb") as f:
        data = f.read()
    if path.lower().endswith(".obj"):
        v = [list(map(float, line.split()[1:4])) for line in data.decode(errors="replace").splitlines()
             if line.startswith("v ")]
        return np.array(v, dtype=float)
    if len(data) >= 84:
        n = struct.unpack_from("<I", data, 80)[0]
        if 84 + 50 * n == len(data):
            rec = np.frombuffer(data, dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]),
                                count=n, offset=84)
            return rec["v"].reshape(-1, 3).astype(float)
    text = data.decode(errors="replace")
    v = re.findall(r"vertex\s+(\S+)\s+(\S+)\s+(\S+)", text)
    if not v:
        raise ValueError(f"{path}: neither a binary nor an ASCII STL")
    return np.array(v, dtype=float)


def primitive(geom: int, dims) -> np.ndarray:
    """Surface points of a URDF primitive in its own frame."""
    if geom == p.GEOM_BOX:
        h = np.asarray(dims[:3]) / 2.0
        return np.array([[sx * h[0], sy * h[1], sz * h[2]] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    a = np.linspace(0.0, 2.0 * math.pi, 48, endpoint=False)
    if geom in (p.GEOM_CYLINDER, p.GEOM_CAPSULE):
        length, r = dims[0], dims[1]
        ring = np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
        out = [np.column_stack([ring, np.full(len(a), z)]) for z in (-length / 2, length / 2)]
        return np.vstack(out)
    if geom == p.GEOM_SPHERE:
        r = dims[0]
        g = fibonacci(200)
        return r * g
    raise ValueError(f"unsupported visual geometry type {geom}")


def fibonacci(n: int) -> np.ndarray:
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    r = np.sqrt(1.0 - z * z)
    t = math.pi * (3.0 - math.sqrt(5.0)) * i
    return np.stack([r * np.cos(t), r * np.sin(t), z], axis=1)


def transform(points: np.ndarray, pos, quat) -> np.ndarray:
    m = np.array(p.getMatrixFromQuaternion(quat)).reshape(3, 3)
    return points @ m.T + np.asarray(pos)


def _examples():
    """`render_examples` (imported late: it imports this module)."""
    import render_examples

    return render_examples


def model_vertices(model: str, length_m) -> np.ndarray:
    """World vertices (N x 3) of MODEL's visual shapes, placed by the renderer at the origin, yaw 0."""
    s = R._session()
    uid = R._place_robot(s, R.RobotPose(model, 0.0, 0.0, 0.0, length_m=length_m), 0, None)
    c = s.client
    urdf_dir = os.path.dirname(os.path.join(pybullet_data.getDataPath(), R.ROBOT_MODELS[model][0]))
    pts = []
    for d in p.getVisualShapeData(uid, physicsClientId=c):
        link, geom, dims, mesh = d[1], d[2], d[3], d[4].decode()
        lpos, lquat = d[5], d[6]
        # The visual frame is given in the link's URDF frame (not its inertial frame).
        if link == -1:
            bpos, bquat = p.getBasePositionAndOrientation(uid, physicsClientId=c)  # the base's inertial frame
            dyn = p.getDynamicsInfo(uid, -1, physicsClientId=c)
            ipos, iquat = p.invertTransform(dyn[3], dyn[4])
            wpos, wquat = p.multiplyTransforms(bpos, bquat, ipos, iquat)
        else:
            st = p.getLinkState(uid, link, computeForwardKinematics=True, physicsClientId=c)
            wpos, wquat = st[4], st[5]
        if geom == p.GEOM_MESH:
            path = mesh if os.path.isabs(mesh) else os.path.join(urdf_dir, mesh)
            local = read_mesh(path) * np.asarray(dims)  # dims = the mesh scale (already globally scaled)
        else:
            local = primitive(geom, dims)
        pts.append(transform(transform(local, lpos, lquat), wpos, wquat))
    R._hide(s, uid)
    return np.vstack(pts)


def outline(model: str, length_m, n_points: int):
    """(outline points in the robot frame (K x 3), and the measured box's min and max xyz that
    the example robot files' body boxes come from (`render_examples.measure_robot`))."""
    v = model_vertices(model, length_m)
    lo, hi = _examples().measure_robot(model, length_m)
    centre = (lo + hi) / 2.0
    v = v - np.array([centre[0], centre[1], 0.0])
    v[:, 2] -= lo[2]
    hull = v[ConvexHull(v).vertices]
    keep = sorted({int(np.argmax(hull @ d)) for d in fibonacci(n_points * 4)})
    # Farthest-point thinning of the support set to at most n_points (deterministic).
    pts = hull[keep]
    if len(pts) > n_points:
        chosen = [int(np.argmax(pts[:, 2]))]
        dist = np.linalg.norm(pts - pts[chosen[0]], axis=1)
        while len(chosen) < n_points:
            k = int(np.argmax(dist))
            chosen.append(k)
            dist = np.minimum(dist, np.linalg.norm(pts - pts[k], axis=1))
        pts = pts[sorted(chosen)]
    return pts, lo, hi


def check(model: str, length_m, pts: np.ndarray, lo, hi, n: int) -> None:
    """Rendered mask box vs projected boxes at n seeded poses: largest and mean edge errors."""
    E = _examples()  # the examples' camera and projection
    cam = E.CAMERA
    k = R.Intrinsics(cam["fx"], cam["fy"], cam["cx"], cam["cy"], cam["width"], cam["height"])
    mount = R.Mount(cam["height_m"], cam["pitch_deg"], cam["roll_deg"])
    rng = np.random.default_rng(7)
    centre = (lo + hi) / 2.0
    dims = hi - lo
    errs = {"outline": [], "body box": []}
    for _ in range(n):
        x, y, yaw = rng.uniform(1.6, 4.0), rng.uniform(-0.8, 0.8), rng.uniform(-math.pi, math.pi)
        c, s = math.cos(yaw), math.sin(yaw)
        bx, by = x - (c * centre[0] - s * centre[1]), y - (s * centre[0] + c * centre[1])
        _, boxes = R.render_scene(k, mount, [R.RobotPose(model, bx, by, yaw, length_m=length_m)], [],
                                  floor=R.Floor(rgba=(0.5, 0.5, 0.5, 1.0)), rng=None)
        if not boxes:
            continue
        b = boxes[0]
        truth = np.array([b.x0, b.y0, b.x1, b.y1])  # pixel edges (x1, y1 exclusive)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        corners = E.box_corners(x, y, yaw, dims[0], dims[1], 0.0, dims[2])
        for name, plan_pts in (("outline", pts @ rot.T + np.array([x, y, 0.0])), ("body box", corners)):
            uv = E.project(plan_pts, cam)
            box = np.array([uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max()])
            errs[name].append(np.abs(box - truth))
    for name, e in errs.items():
        e = np.array(e)
        print(f"  {name:<9} {len(e)} renders: edge error mean {e.mean():.2f} px, 95th pct {np.percentile(e, 95):.2f} px, "
              f"max {e.max():.2f} px (left/top/right/bottom means {', '.join(f'{m:.2f}' for m in e.mean(axis=0))})")


def toml_line(pts: np.ndarray) -> str:
    return "outline_m = [" + ", ".join(f"[{x:.3f}, {y:.3f}, {z:.3f}]" for x, y, z in pts) + "]\n"


def write(path: str, line: str, model: str) -> None:
    """Replaces (or adds) the outline at the end of the file's `[body]` section."""
    comment = [f"# The robot's convex outline (hull of the {model} model's visual meshes, robot frame, m), written\n",
               "# by host-planner/scripts/examples/robot_outline.py: the pose fit projects these points.\n"]
    with open(path) as f:
        lines = [ln for ln in f if not (ln.startswith("outline_m") or ln.startswith("# The robot's convex outline")
                                        or ln.startswith("# by host-planner/scripts/examples/robot_outline.py"))]
    heads = [i for i, ln in enumerate(lines) if ln.strip().startswith("[")]
    body = [i for i in heads if lines[i].strip() == "[body]"]
    if not body:
        raise SystemExit(f"{path}: no [body] section")
    end = next((i for i in heads if i > body[0]), len(lines))
    while end > body[0] + 1 and not lines[end - 1].strip():
        end -= 1
    lines[end:end] = comment + [line]
    with open(path, "w") as f:
        f.write("".join(lines))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("model", choices=sorted(R.ROBOT_MODELS))
    ap.add_argument("--length-m", type=float, default=None, help="scale the model to this length (as the renders do)")
    ap.add_argument("--points", type=int, default=DEFAULT_POINTS)
    ap.add_argument("--check", type=int, default=0, help="renders to compare the boxes on")
    ap.add_argument("--write", action="append", default=[], help="robot file(s) to write the outline into")
    a = ap.parse_args()
    pts, lo, hi = outline(a.model, a.length_m, a.points)
    dims = hi - lo
    line = toml_line(pts)
    print(f"{a.model}: {len(pts)} outline points, measured box {dims[0]:.3f} x {dims[1]:.3f} x {dims[2]:.3f} m")
    if a.check:
        written = [[float(x) for x in t.split(",")] for t in re.findall(r"\[([^\[\]]+)\]", line)]
        check(a.model, a.length_m, np.array(written), lo, hi, a.check)  # the rounded points, as written
    for path in a.write:
        write(path, line, a.model)
        print(f"wrote {path}")
    if not a.write:
        sys.stdout.write(line)


if __name__ == "__main__":
    main()
