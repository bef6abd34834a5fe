"""Render composite robot images (YOLO format): robots cut out of one render and pasted into another.

    nice -n 19 python3 make_composites.py --out runs/composites --train 1200 --val 0 --test 300

Why: a generated video is not a render. A video world model keeps the robot's appearance from
the captured photo and moves it over the scene, and the planner's built-in dreamer does the
same with a 2-D composite. Both stretch the robot unevenly, leave soft or haloed edges, light it
unlike the floor under it, smear the place it left, and drop its shadow. The pybullet renders of
`make_dataset.py` never show any of that, and a model trained on them alone scores higher on
renders but fits worse on such footage (see the data card's stage 4).

Each image: a background scene from `make_dataset.sample_scene` rendered without robots, then one
(80 %) or two robots, each rendered alone in its own random scene (its own camera, floor and
light) and pasted with:
- a matte: the robot's segmentation mask, feathered by 0-1.5 px, sometimes grown into a halo
  of its old background (what a loose matte leaves);
- uneven scale (x and y scaled independently by up to 1.3x against each other), an optional
  mirror, a small in-plane rotation;
- colour that may be pulled toward the background's (harmonisation), or left unlike it;
- an optional soft contact shadow;
- an optional occluder drawn over part of it (a patch of another render, or a solid shape).
Then a "vacated" smear (a robot-sized rectangle filled row by row from its left and right edges,
as the dreamer's inpainting leaves it) in 40 % of images, and `degrade.degrade`'s generated-video
chain. Every pasted robot is labelled with the box of its visible matte (alpha >= 0.5); a paste
outside the envelope of `make_dataset.py` (shorter side < 16 px, or < 35 % of it visible) is drawn
again, so no visible robot is unlabelled. Seeds are per image ((seed, 10 + split, i)), disjoint from
`make_dataset.py`'s, so the set is the same whatever the number of workers.
"""

from __future__ import annotations

import argparse
import math
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import cv2  # noqa: E402

import make_dataset as D  # noqa: E402
import render as R  # noqa: E402
from degrade import degrade  # noqa: E402

SPLITS = {"train": 0, "val": 1, "test": 2}
MAX_TRIES = 20


def _robot_cutout(rng: np.random.Generator, seed: int):
    """Render one robot alone in a random scene; return (rgb crop, alpha crop, class, model) or None."""
    for _ in range(MAX_TRIES):
        k, m, robots, _objects, floor, light, background = D.sample_scene(rng, seed)
        if not robots:
            continue
        img, boxes, masks = R.render_scene(k, m, robots[:1], (), floor, light, background, min_visible_px=1,
                                           rng=rng, return_masks=True)
        if not boxes:
            continue
        b, mask = boxes[0], masks[0]
        if min(b.x1 - b.x0, b.y1 - b.y0) < 12 or b.x0 <= 0 or b.y0 <= 0 or b.x1 >= k.width or b.y1 >= k.height:
            continue  # too small to resample, or cut by the frame (the matte would have a straight edge)
        pad = 4
        x0, y0 = int(b.x0) - pad, int(b.y0) - pad
        x1, y1 = int(b.x1) + pad, int(b.y1) + pad
        x0, y0, x1, y1 = max(0, x0), max(0, y0), min(k.width, x1), min(k.height, y1)
        alpha = mask[y0:y1, x0:x1].astype(np.float32)
        if rng.random() < 0.25:  # a loose matte: a rim of the old background comes along
            r = int(rng.integers(1, 3))
            alpha = cv2.dilate(alpha, np.ones((2 * r + 1, 2 * r + 1), np.uint8))
        return img[y0:y1, x0:x1].astype(np.float32), alpha, b.class_name, b.model
    return None


def _transform(rng, rgb, alpha, target_short_px):
    """Scale (unevenly), mirror and rotate a cutout; return (rgb, alpha) with alpha feathered."""
    h, w = alpha.shape
    ys, xs = np.nonzero(alpha > 0.5)
    short = min(xs.max() - xs.min() + 1, ys.max() - ys.min() + 1)
    s = target_short_px / short
    a = math.exp(rng.uniform(-0.13, 0.13))  # x/y scale ratio up to ~1.3
    sx, sy = s * a, s / a
    nw, nh = max(2, int(round(w * sx))), max(2, int(round(h * sy)))
    interp = cv2.INTER_AREA if s < 1 else cv2.INTER_LINEAR
    rgb = cv2.resize(rgb, (nw, nh), interpolation=interp)
    alpha = cv2.resize(alpha, (nw, nh), interpolation=cv2.INTER_LINEAR)
    if rng.random() < 0.5:
        rgb, alpha = rgb[:, ::-1], alpha[:, ::-1]
    if rng.random() < 0.5:
        ang = rng.normal(0, 4)
        diag = int(math.ceil(math.hypot(nw, nh)))
        px, py = (diag - nw) // 2, (diag - nh) // 2
        rgb = cv2.copyMakeBorder(np.ascontiguousarray(rgb), py, diag - nh - py, px, diag - nw - px,
                                 cv2.BORDER_REPLICATE)
        alpha = cv2.copyMakeBorder(np.ascontiguousarray(alpha), py, diag - nh - py, px, diag - nw - px,
                                   cv2.BORDER_CONSTANT, value=0)
        rot = cv2.getRotationMatrix2D((diag / 2, diag / 2), ang, 1.0)
        rgb = cv2.warpAffine(rgb, rot, (diag, diag), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        alpha = cv2.warpAffine(alpha, rot, (diag, diag), flags=cv2.INTER_LINEAR)
    feather = rng.uniform(0, 1.5)
    if feather > 0.2:
        alpha = cv2.GaussianBlur(alpha, (0, 0), feather)
    return np.ascontiguousarray(rgb, dtype=np.float32), np.clip(alpha, 0, 1).astype(np.float32)


def _paste(canvas, owner, rgb, alpha, x0, y0, ident):
    """Alpha-blend rgb into canvas at (x0, y0); mark owner where alpha >= 0.5. Returns pixels inside."""
    H, W = owner.shape
    h, w = alpha.shape
    cx0, cy0, cx1, cy1 = max(0, x0), max(0, y0), min(W, x0 + w), min(H, y0 + h)
    if cx1 <= cx0 or cy1 <= cy0:
        return 0
    a = alpha[cy0 - y0:cy1 - y0, cx0 - x0:cx1 - x0, None]
    src = rgb[cy0 - y0:cy1 - y0, cx0 - x0:cx1 - x0]
    region = canvas[cy0:cy1, cx0:cx1]
    canvas[cy0:cy1, cx0:cx1] = src * a + region * (1 - a)
    if ident is not None:
        own = owner[cy0:cy1, cx0:cx1]
        own[a[..., 0] >= 0.5] = ident
    return int((a >= 0.5).sum())


def _shadow(rng, canvas, x0, y0, w, h):
    """A soft dark ellipse under a pasted robot's bottom edge."""
    H, W = canvas.shape[:2]
    m = np.zeros((H, W), np.float32)
    cx, cy = int(x0 + w / 2 + rng.normal(0, w * 0.08)), int(y0 + h * rng.uniform(0.85, 1.0))
    cv2.ellipse(m, (cx, cy), (max(2, int(w * rng.uniform(0.4, 0.6))), max(1, int(h * rng.uniform(0.06, 0.18)))),
                0, 0, 360, 1.0, -1)
    m = cv2.GaussianBlur(m, (0, 0), max(1.0, h * 0.05))
    canvas *= 1 - rng.uniform(0.2, 0.5) * m[..., None]


def _smear(rng, canvas, owner):
    """Fill a robot-sized rectangle row by row from the pixels beside it (the dreamer's inpainting)."""
    H, W = owner.shape
    w, h = int(rng.uniform(0.06, 0.25) * W), int(rng.uniform(0.05, 0.2) * H)
    for _ in range(10):
        x0, y0 = int(rng.integers(1, max(2, W - w - 1))), int(rng.integers(int(0.3 * H), max(int(0.3 * H) + 1, H - h)))
        if not (owner[max(0, y0 - 2):y0 + h + 2, max(0, x0 - 2):x0 + w + 2] > 0).any():
            break
    else:
        return
    left, right = canvas[y0:y0 + h, x0 - 1], canvas[y0:y0 + h, min(W - 1, x0 + w)]
    t = np.linspace(0, 1, w, dtype=np.float32)[None, :, None]
    fill = left[:, None] * (1 - t) + right[:, None] * t
    fill += rng.normal(0, 2.0, fill.shape).astype(np.float32)
    canvas[y0:y0 + h, x0:x0 + w] = cv2.GaussianBlur(fill, (0, 0), 1.0)


def _occluder(rng, canvas, owner, box, patch_src):
    """Draw an occluder over part of `box` (x0, y0, x1, y1): a patch of another render, or a solid shape."""
    x0, y0, x1, y1 = box
    bw, bh = x1 - x0, y1 - y0
    H, W = owner.shape
    m = np.zeros((H, W), np.float32)
    side = rng.integers(4)
    frac = rng.uniform(0.2, 0.55)
    if side == 0:  # from below (an object in front on the ground)
        r = (x0 - bw * 0.2, y1 - bh * frac, x1 + bw * 0.2, y1 + bh * 0.1)
    elif side == 1:
        r = (x0 - bw * 0.1, y0 - bh * 0.1, x0 + bw * frac, y1 + bh * 0.1)
    elif side == 2:
        r = (x1 - bw * frac, y0 - bh * 0.1, x1 + bw * 0.1, y1 + bh * 0.1)
    else:  # a post in front
        c = rng.uniform(x0 + bw * 0.2, x1 - bw * 0.2)
        r = (c - bw * frac * 0.3, y0 - bh * 0.5, c + bw * frac * 0.3, y1 + bh * 0.2)
    rx0, ry0, rx1, ry1 = (int(round(v)) for v in r)
    rx0, ry0, rx1, ry1 = max(0, rx0), max(0, ry0), min(W, rx1), min(H, ry1)
    if rx1 - rx0 < 2 or ry1 - ry0 < 2:
        return
    if rng.random() < 0.5:
        cv2.rectangle(m, (rx0, ry0), (rx1 - 1, ry1 - 1), 1.0, -1)
    else:
        cv2.ellipse(m, ((rx0 + rx1) // 2, (ry0 + ry1) // 2), ((rx1 - rx0) // 2, (ry1 - ry0) // 2), 0, 0, 360, 1.0, -1)
    if rng.random() < 0.5:
        ph, pw = patch_src.shape[:2]
        py, px = int(rng.integers(0, max(1, ph - (ry1 - ry0)))), int(rng.integers(0, max(1, pw - (rx1 - rx0))))
        tex = cv2.resize(patch_src[py:py + (ry1 - ry0), px:px + (rx1 - rx0)], (rx1 - rx0, ry1 - ry0))
    else:
        col = rng.uniform(0, 255, 3).astype(np.float32)
        shade = np.linspace(rng.uniform(0.7, 1.0), rng.uniform(0.7, 1.0), ry1 - ry0, dtype=np.float32)
        tex = col[None, None, :] * shade[:, None, None] * np.ones((1, rx1 - rx0, 1), np.float32)
    sub = m[ry0:ry1, rx0:rx1, None]
    canvas[ry0:ry1, rx0:rx1] = tex * sub + canvas[ry0:ry1, rx0:rx1] * (1 - sub)
    owner[ry0:ry1, rx0:rx1][sub[..., 0] >= 0.5] = -1


def compose_one(args):
    split, i, seed, out = args
    rng = np.random.default_rng([seed, 10 + SPLITS[split], i])
    k, m, _robots, objects, floor, light, background = D.sample_scene(rng, seed)
    bg, _ = R.render_scene(k, m, (), objects, floor, light, background, rng=rng)
    H, W = bg.shape[:2]
    n = 1 if rng.random() < 0.8 else 2
    for _draw in range(MAX_TRIES):
        canvas = bg.astype(np.float32)
        owner = np.zeros((H, W), np.int32)
        pasted = []  # (ident, class, model, pixels inside the frame, total pixels)
        patch_src = None
        for j in range(n):
            cut = _robot_cutout(rng, seed)
            if cut is None:
                continue
            rgb, alpha, cls, model = cut
            if patch_src is None:
                patch_src = rgb
            short = float(np.exp(rng.uniform(math.log(18), math.log(130))))
            rgb, alpha = _transform(rng, rgb, alpha, short)
            h, w = alpha.shape
            if h >= H * 0.9 or w >= W * 0.9:
                continue
            x0 = int(rng.integers(-w // 4, W - 3 * w // 4))
            y_bottom = int(rng.uniform(0.35 * H, H + 0.2 * h))
            y0 = y_bottom - h
            if rng.random() < 0.6:  # harmonise toward the background around the paste
                around = canvas[max(0, y0):max(1, min(H, y0 + h)), max(0, x0):max(1, min(W, x0 + w))].reshape(-1, 3)
                if len(around):
                    g = (around.mean(0) + 1) / (rgb.reshape(-1, 3).mean(0) + 1)
                    rgb = rgb * np.clip(g, 0.6, 1.6) ** rng.uniform(0.1, 0.5)
            rgb = rgb * rng.uniform(0.85, 1.15, 3)
            if rng.random() < 0.5:
                _shadow(rng, canvas, x0, y0, w, h)
            total = int((alpha >= 0.5).sum())
            inside = _paste(canvas, owner, rgb, alpha, x0, y0, j + 1)
            pasted.append((j + 1, cls, model, inside, total))
        if not pasted:
            continue
        for ident, *_ in pasted:
            if rng.random() < 0.3 and patch_src is not None:
                ys, xs = np.nonzero(owner == ident)
                if len(xs):
                    _occluder(rng, canvas, owner, (xs.min(), ys.min(), xs.max() + 1, ys.max() + 1), bg.astype(np.float32))
        boxes, ok = [], True
        for ident, cls, model, _inside, total in pasted:
            ys, xs = np.nonzero(owner == ident)
            vis = len(xs) / max(1, total)
            if len(xs) == 0 or vis < D.MIN_VISIBLE_FRACTION:
                ok = False
                break
            b = (float(xs.min()), float(ys.min()), float(xs.max() + 1), float(ys.max() + 1))
            if min(b[2] - b[0], b[3] - b[1]) < D.MIN_SIDE_PX:
                ok = False
                break
            boxes.append((cls, model, b, vis))
        if ok:
            break
    else:
        boxes = []  # give up: an image with nothing pasted
        canvas = bg.astype(np.float32)
    if rng.random() < 0.4:
        _smear(rng, canvas, owner if boxes else np.zeros((H, W), np.int32))
    img = degrade(np.clip(canvas, 0, 255).astype(np.uint8), rng)
    name = f"{split}_{i:05d}"
    cv2.imwrite(os.path.join(out, "images", split, name + ".jpg"), cv2.cvtColor(img, cv2.COLOR_RGB2BGR),
                [cv2.IMWRITE_JPEG_QUALITY, 92])
    lines, meta = [], []
    for cls, model, (x0, y0, x1, y1), vis in boxes:
        lines.append(f"{R.CLASS_NAMES.index(cls)} {(x0 + x1) / 2 / W:.6f} {(y0 + y1) / 2 / H:.6f} "
                     f"{(x1 - x0) / W:.6f} {(y1 - y0) / H:.6f}")
        meta.append({"class": cls, "model": model, "box": [x0, y0, x1, y1], "visible_fraction": round(vis, 3)})
    with open(os.path.join(out, "labels", split, name + ".txt"), "w") as f:
        f.write("\n".join(lines) + ("\n" if lines else ""))
    return {"image": name, "boxes": meta, "draws": _draw + 1}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "runs", "composites"))
    ap.add_argument("--train", type=int, default=1200)
    ap.add_argument("--val", type=int, default=0)
    ap.add_argument("--test", type=int, default=300)
    ap.add_argument("--seed", type=int, default=20261214)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--splits", default="train,test")
    a = ap.parse_args()
    out = os.path.abspath(a.out)
    splits = [s for s in a.splits.split(",") if getattr(a, s) > 0]
    for split in splits:
        os.makedirs(os.path.join(out, "images", split), exist_ok=True)
        os.makedirs(os.path.join(out, "labels", split), exist_ok=True)
    with open(os.path.join(out, "data.yaml"), "w") as f:
        f.write(f"path: {out}\ntrain: images/train\nval: images/test\ntest: images/test\n")
        f.write("names:\n  0: ugv\n  1: quadruped\n")
    D.run_splits(out, [(s, getattr(a, s)) for s in splits], compose_one, lambda split, i: (split, i, a.seed, out),
                 a.workers)


if __name__ == "__main__":
    main()
