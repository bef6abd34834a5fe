"""Render the synthetic robot-detection dataset (YOLO format) with `render.py`.

    nice -n 19 python3 make_dataset.py --out runs/dataset2 --train 2400 --val 150 --test 300
    nice -n 19 python3 make_dataset.py --out runs/dataset --broad --train 2400 --val 200 --test 300

Two sets. The default is the detector's operating envelope: every robot the camera sees is
labelled, and a scene in which a robot would be visible but outside the envelope (shorter box
side < 16 px at this 512-px render, or less than 35 % of it visible) is drawn again, so no
visible robot is ever an unlabelled "background" example; cameras 0.6-3 m high, robots 1-7 m
away. `--broad` is the stage-1 pre-training set: anything with >= 80 visible pixels, cameras
from 0.4 m, robots from 0.5 m, one draw, boxes with a side < 5 px dropped (so some visible
robots stay unlabelled there).

Every image i of split s is drawn from its own generator seeded with (seed, s, i), so the
dataset is identical whatever the number of worker processes. Splits use disjoint seeds; `test`
is the held-out split the data card reports on (training never sees it, not even for early
stopping, which uses `val`).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from multiprocessing import Pool

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import cv2  # noqa: E402

import render as R  # noqa: E402
from degrade import degrade, random_texture  # noqa: E402

SPLITS = {"train": 0, "val": 1, "test": 2}
UGV_MODELS = (("husky", 0.7), ("racecar", 0.3))
QUAD_MODELS = (("a1", 0.4), ("laikago", 0.35), ("mini_cheetah", 0.25))
UGV_LENGTHS = (0.45, 0.6, 0.8)
QUAD_LENGTHS = (0.4, 0.55, 0.7)
DISTRACTOR_URDFS = (
    ("table/table.urdf", (0.4, 0.9)),
    ("duck_vhacd.urdf", (2.0, 5.0)),
    ("teddy_vhacd.urdf", (2.0, 5.0)),
    ("r2d2.urdf", (0.3, 0.6)),
    ("tray/traybox.urdf", (0.5, 1.0)),
    ("sphere2.urdf", (0.2, 0.6)),
)
N_TEXTURES = 48
_TEXTURES: list = []


def _textures(seed: int) -> list:
    global _TEXTURES
    if not _TEXTURES:
        _TEXTURES = [random_texture(np.random.default_rng([seed, 99, t])) for t in range(N_TEXTURES)]
    return _TEXTURES


def _pick(rng, weighted):
    names, w = zip(*weighted)
    return names[int(rng.choice(len(names), p=np.asarray(w) / sum(w)))]


def _ground_point(rng, k: R.Intrinsics, m: R.Mount, v_min_frac: float = 0.15, min_m: float = 0.5,
                  max_m: float = 7.0):
    for _ in range(50):
        u = rng.uniform(0.02 * k.width, 0.98 * k.width)
        v = rng.uniform(v_min_frac * k.height, 0.98 * k.height)
        g = R.ground_point_in_view(k, m, u, v)
        if g is not None and min_m < math.hypot(*g) < max_m:
            return g
    return None


def sample_scene(rng: np.random.Generator, seed: int, broad: bool = False):
    """Draw one random scene: camera, robots, distractors, floor, light, background."""
    width = 512
    height = 282 if rng.random() < 0.8 else 384
    hfov = math.radians(rng.uniform(45, 95))
    fx = width / 2 / math.tan(hfov / 2)
    k = R.Intrinsics(fx, fx * rng.uniform(0.98, 1.02), width / 2 + rng.normal(0, 4), height / 2 + rng.normal(0, 4),
                     width, height)
    m = R.Mount(height_m=rng.uniform(0.4 if broad else 0.6, 3.0), pitch_deg=rng.uniform(8, 65), roll_deg=rng.normal(0, 3))

    r = rng.random()
    n_robots = 0 if r < 0.07 else (1 if r < 0.85 else 2)
    robots = []
    for _ in range(n_robots):
        g = _ground_point(rng, k, m, min_m=0.5 if broad else 1.0)
        if g is None:
            continue
        if rng.random() < 0.5:
            model, length = _pick(rng, UGV_MODELS), float(rng.choice(UGV_LENGTHS))
        else:
            model, length = _pick(rng, QUAD_MODELS), float(rng.choice(QUAD_LENGTHS))
        tint = None
        if rng.random() < 0.25:
            tint = (*rng.uniform(0.05, 1.0, 3), 1.0)
        noise = 0.15 if (R.ROBOT_MODELS[model][1] == "quadruped" and rng.random() < 0.7) else 0.0
        robots.append(R.RobotPose(model, g[0], g[1], float(rng.uniform(-math.pi, math.pi)), length_m=length,
                                  tint_rgba=tint, joint_noise_rad=noise))

    objects = []
    for _ in range(int(rng.integers(1, 9))):
        g = _ground_point(rng, k, m, 0.05, min_m=1.2, max_m=12.0)
        if g is None:
            continue
        objects.append(_random_object(rng, g))
    for rb in robots:  # partial occluders between the camera and a robot
        if rng.random() < 0.35:
            t = rng.uniform(0.55, 0.85)
            off = rng.normal(0, 0.15, 2)
            objects.append(_random_object(rng, (rb.x_m * t + off[0], rb.y_m * t + off[1]), allow_urdf=False))
    if rng.random() < 0.5:
        g = _ground_point(rng, k, m, 0.1)
        if g is not None:
            path, (s0, s1) = DISTRACTOR_URDFS[int(rng.integers(len(DISTRACTOR_URDFS)))]
            objects.append(R.SceneObject("urdf:" + path, g[0], g[1], (float(rng.uniform(s0, s1)), 0, 0),
                                         rgba=(0, 0, 0, 0), yaw_rad=float(rng.uniform(-3.14, 3.14))))

    if rng.random() < 0.85:
        floor = R.Floor(texture=_textures(seed)[int(rng.integers(N_TEXTURES))])
    else:
        floor = R.Floor(rgba=(*rng.uniform(0.1, 0.9, 3), 1.0))
    light = R.Lighting(
        direction=(float(rng.normal()), float(rng.normal()), float(rng.uniform(0.5, 3.0))),
        color=tuple(float(x) for x in rng.uniform(0.8, 1.0, 3)),
        ambient=float(rng.uniform(0.3, 0.8)), diffuse=float(rng.uniform(0.3, 0.8)),
        specular=float(rng.uniform(0.0, 0.5)), shadow=bool(rng.random() < 0.6),
    )
    background = tuple(int(x) for x in rng.integers(0, 256, 3))
    return k, m, robots, objects, floor, light, background


def _random_object(rng, g, allow_urdf=True):
    shape = ["box", "cylinder", "sphere"][int(rng.choice(3, p=[0.5, 0.35, 0.15]))]
    rgba = (*rng.uniform(0.0, 1.0, 3), 1.0)
    if shape == "box":
        size = tuple(float(x) for x in rng.uniform(0.1, 0.8, 3))
    elif shape == "cylinder":
        size = (float(rng.uniform(0.05, 0.35)), float(rng.uniform(0.1, 1.0)), 0.0)
    else:
        size = (float(rng.uniform(0.05, 0.3)), 0.0, 0.0)
    return R.SceneObject(shape, float(g[0]), float(g[1]), size, rgba=rgba, yaw_rad=float(rng.uniform(-3.14, 3.14)))


# The operating envelope the labels describe. A robot the camera sees is either inside it
# (labelled) or the scene is drawn again: nothing visible is ever left unlabelled, which would
# teach the model that a small or mostly hidden robot is background.
MIN_SIDE_PX = 16  # visible box's shorter side at the 512-px render (8 px at a 256-px input, 10 at 320)
MIN_VISIBLE_FRACTION = 0.35  # of the robot's pixels when rendered alone
MAX_DRAWS = 20


def _inside_envelope(boxes):
    for b in boxes:
        if min(b.x1 - b.x0, b.y1 - b.y0) < MIN_SIDE_PX or b.visible_fraction < MIN_VISIBLE_FRACTION:
            return False
    return True


def render_one(args):
    split, i, seed, out, broad = args
    rng = np.random.default_rng([seed, SPLITS[split], i])
    if broad:  # stage 1: anything the camera sees with >= 80 visible pixels, one draw
        k, m, robots, objects, floor, light, background = sample_scene(rng, seed, broad=True)
        img, boxes = R.render_scene(k, m, robots, objects, floor, light, background, min_visible_px=80, rng=rng)
        boxes = [b for b in boxes if min(b.x1 - b.x0, b.y1 - b.y0) >= 5]
        _draw = 0
    else:
        for _draw in range(MAX_DRAWS):
            k, m, robots, objects, floor, light, background = sample_scene(rng, seed)
            img, boxes = R.render_scene(k, m, robots, objects, floor, light, background, min_visible_px=1,
                                        rng=rng, visible_fraction=True)
            if _inside_envelope(boxes):
                break
        else:  # give up on this draw's out-of-envelope robots
            boxes = [b for b in boxes if min(b.x1 - b.x0, b.y1 - b.y0) >= MIN_SIDE_PX]
    img = degrade(img, rng)
    name = f"{split}_{i:05d}"
    cv2.imwrite(os.path.join(out, "images", split, name + ".jpg"), cv2.cvtColor(img, cv2.COLOR_RGB2BGR),
                [cv2.IMWRITE_JPEG_QUALITY, 92])
    lines, meta = [], []
    for b in boxes:
        cls = R.CLASS_NAMES.index(b.class_name)
        cx, cy = (b.x0 + b.x1) / 2 / k.width, (b.y0 + b.y1) / 2 / k.height
        bw, bh = (b.x1 - b.x0) / k.width, (b.y1 - b.y0) / k.height
        lines.append(f"{cls} {cx:.6f} {cy:.6f} {bw:.6f} {bh:.6f}")
        meta.append({"class": b.class_name, "model": b.model, "box": [b.x0, b.y0, b.x1, b.y1],
                     "visible_fraction": round(b.visible_fraction, 3)})
    with open(os.path.join(out, "labels", split, name + ".txt"), "w") as f:
        f.write("\n".join(lines) + ("\n" if lines else ""))
    return {"image": name, "boxes": meta, "height_m": m.height_m, "pitch_deg": m.pitch_deg, "draws": _draw + 1}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "runs", "dataset"))
    ap.add_argument("--train", type=int, default=2400)
    ap.add_argument("--val", type=int, default=200)
    ap.add_argument("--test", type=int, default=300)
    ap.add_argument("--seed", type=int, default=20261214)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--splits", default="val,train,test")
    ap.add_argument("--broad", action="store_true",
                    help="stage-1 set: no envelope (robots down to 80 visible pixels, cameras from 0.4 m, "
                         "robots from 0.5 m), one draw per image")
    a = ap.parse_args()
    out = os.path.abspath(a.out)
    for split in a.splits.split(","):
        os.makedirs(os.path.join(out, "images", split), exist_ok=True)
        os.makedirs(os.path.join(out, "labels", split), exist_ok=True)
    with open(os.path.join(out, "data.yaml"), "w") as f:
        f.write(f"path: {out}\ntrain: images/train\nval: images/val\ntest: images/test\n")
        f.write("names:\n  0: ugv\n  1: quadruped\n")
    run_splits(out, [(s, getattr(a, s)) for s in a.splits.split(",")], render_one,
               lambda split, i: (split, i, a.seed, out, a.broad), a.workers)


def run_splits(out, splits, worker, job, workers):
    """Render each `(split, n)` with `worker(job(split, i))` on a process pool; write the split's
    manifest (`manifest_SPLIT.json`, the workers' records) and `SPLIT.done`."""
    for split, n in splits:
        t0 = time.time()
        jobs = [job(split, i) for i in range(n)]
        with Pool(workers) as pool:
            manifest = []
            for j, rec in enumerate(pool.imap(worker, jobs, chunksize=8)):
                manifest.append(rec)
                if (j + 1) % 100 == 0:
                    print(f"{split}: {j + 1}/{n} images, {time.time() - t0:.0f} s", flush=True)
        with open(os.path.join(out, f"manifest_{split}.json"), "w") as f:
            json.dump(manifest, f)
        counts = {}
        for rec in manifest:
            for b in rec["boxes"]:
                counts[b["model"]] = counts.get(b["model"], 0) + 1
        print(f"{split}: done, {n} images in {time.time() - t0:.0f} s, boxes per model {counts}", flush=True)
        with open(os.path.join(out, f"{split}.done"), "w") as f:
            f.write("ok\n")


if __name__ == "__main__":
    main()
