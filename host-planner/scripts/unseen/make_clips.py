"""Renders an unseen-style clip set for `dreamtonav extract`: footage built unlike the shipped
examples and the detector's training set, to measure extraction as a new user would meet it.

What differs from the examples (TinyRenderer, one noise floor, a 0.6 m Husky, a 1.6 m / 35 deg
static camera, robot files with mesh outlines):

* renderer: Mesa OpenGL through pybullet's EGL plugin (``render.use_opengl()``);
* floors: tiles, wood planks, concrete, grass-like noise, each in its own colours; light from
  other directions;
* robots at their real sizes: Husky 0.99 m, A1, Laikago (legs jittered per frame);
* cameras 2.0-3.2 m high, 30-48 deg down, 64-74 deg horizontal FOV; static, dolly, pan, orbit;
* one clip with an occluder crossing the robot, three degraded encodes (low bitrate);
* robot files written with a tape measure: the body box rounded to the centimetre with a
  seeded error of up to 1.5 cm, no ``outline_m``, no footprint;
* the robot stands still for the first half second (frame 0 is the scene photo), then drives.

Each clip folder gets ``video.mp4`` (93 frames, 16 fps, H.264), ``camera.toml`` (the first frame's
camera), ``robot.toml``, ``truth.csv`` (``frame,t,x,y,yaw`` of the body box's centre, plan frame of
the first frame), ``camera_truth.csv`` (``frame,x,y,z,yaw``), ``boxes.csv`` (the renderer's
visible-pixel boxes) and ``clip.json`` (what the clip is: robot, camera motion, degraded).

    nice -n 19 python3 host-planner/scripts/unseen/make_clips.py OUT_DIR            # the 14 clips, 1280x704
    python3 host-planner/scripts/unseen/make_clips.py OUT_DIR --ci                  # the CI slice, 640x352
    python3 host-planner/scripts/unseen/make_clips.py OUT_DIR --only a1-pan-wood   # one clip

Everything is seeded (clip index and the base seed); the same command writes the same frames.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shutil
import subprocess
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "detector"))
sys.path.insert(0, os.path.join(HERE, "..", "examples"))

import cv2  # noqa: E402
import pybullet as p  # noqa: E402

import render as R  # noqa: E402
from render_examples import measure_robot  # noqa: E402

SEED = 20261224
FPS = 16.0
FRAMES = 93
REST_FRAMES = 8  # the robot stands still this long at the start
EXAMPLES = os.path.join(HERE, "..", "..", "examples")

# name: robot model, camera motion, floor, (height m, pitch deg, hfov deg), path (length m,
# start yaw rad, turn amplitude rad), start (u, v) as fractions of the image, degraded source
CLIPS = {
    "husky-static-tiles": ("husky", "static", "tiles", (2.4, 38.0, 70.0), (1.8, 0.4, 0.5), (0.42, 0.62)),
    "husky-dolly-wood": ("husky", "dolly", "wood", (2.8, 34.0, 66.0), (2.0, -0.3, 0.4), (0.45, 0.60)),
    "husky-pan-concrete": ("husky", "pan", "concrete", (2.0, 42.0, 72.0), (1.6, 1.2, 0.6), (0.40, 0.70)),
    "husky-orbit-grass": ("husky", "orbit", "grass", (3.0, 36.0, 68.0), (1.8, 0.0, -0.5), (0.45, 0.62)),
    "a1-static-concrete": ("a1", "static", "concrete", (2.2, 44.0, 64.0), (1.3, 0.8, 0.6), (0.40, 0.65)),
    "a1-dolly-tiles": ("a1", "dolly", "tiles", (2.6, 40.0, 70.0), (1.4, -0.6, 0.5), (0.50, 0.62)),
    "a1-pan-wood": ("a1", "pan", "wood", (3.2, 30.0, 74.0), (1.5, 0.3, -0.4), (0.40, 0.60)),
    "a1-orbit-grass": ("a1", "orbit", "grass", (2.4, 48.0, 66.0), (1.2, 2.2, 0.5), (0.62, 0.42)),
    "laikago-static-wood": ("laikago", "static", "wood", (2.0, 36.0, 68.0), (1.5, -0.2, 0.5), (0.40, 0.62)),
    "laikago-orbit-toward": ("laikago", "orbit", "tiles", (3.0, 38.0, 72.0), (1.6, math.pi, 0.3), (0.50, 0.45)),
    "laikago-dolly-concrete": ("laikago", "dolly", "concrete", (2.6, 32.0, 64.0), (1.6, 0.5, -0.5), (0.42, 0.60)),
    "husky-occluded-tiles": ("husky", "static", "tiles", (2.4, 40.0, 70.0), (2.0, 0.0, 0.0), (0.30, 0.62)),
}
# Degraded encodes: a clip re-encoded at a low bitrate (kbit/s).
DEGRADED = {
    "husky-pan-concrete-lowbr": ("husky-pan-concrete", 120),
    "a1-static-concrete-lowbr": ("a1-static-concrete", 90),
    "laikago-dolly-concrete-lowbr": ("laikago-dolly-concrete", 100),
}
# The CI slice: small and quick, rendered at 640x352.
CI_CLIPS = ("husky-occluded-tiles", "a1-orbit-grass", "laikago-dolly-concrete-lowbr")

PROFILES = {"husky": "ugv-red-blue", "a1": "quadruped-obstacles", "laikago": "quadruped-obstacles"}

_VIEW = {"eye": (0.0, 0.0, 2.0), "yaw": 0.0, "pitch": 35.0}


def _view(_mount):
    pitch = math.radians(_VIEW["pitch"])
    yaw = _VIEW["yaw"]
    cz, sz = math.cos(yaw), math.sin(yaw)
    f0 = np.array([math.cos(pitch), 0.0, -math.sin(pitch)])
    u0 = np.array([math.sin(pitch), 0.0, math.cos(pitch)])
    rz = np.array([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]])
    eye = np.array(_VIEW["eye"])
    return p.computeViewMatrix(eye.tolist(), (eye + rz @ f0).tolist(), (rz @ u0).tolist())


R.view_from_mount = _view


def _set_floor(sess, floor):
    """The floor as a textured quad mesh with UVs 0..1 over its 40 m, one texture pixel = 2 cm as in
    TinyRenderer. OpenGL draws the renderer's box floor untextured and textures a mesh only
    through its material, so each texture gets a floor of its own (material, mesh, URDF)."""
    c = sess.client
    key = id(floor.texture)
    if _FLOOR.get("key") == key:
        return sess.floor_uid
    if sess.floor_uid >= 0:
        p.removeBody(sess.floor_uid, physicsClientId=c)
    n = len(_FLOOR.setdefault("made", []))
    _FLOOR["made"].append(floor.texture)  # keep it alive so id() stays unique
    half, x0 = 20.0, 18.0
    png, mtl, obj, urdf = (os.path.join(sess.tmpdir, f"floor{n}.{e}") for e in ("png", "mtl", "obj", "urdf"))
    cv2.imwrite(png, cv2.cvtColor(floor.texture, cv2.COLOR_RGB2BGR))
    with open(mtl, "w") as f:
        f.write(f"newmtl Floor\nKa 0 0 0\nKd 1 1 1\nKs 0 0 0\nillum 2\nmap_Kd {os.path.basename(png)}\n")
    with open(obj, "w") as f:
        f.write(f"mtllib {os.path.basename(mtl)}\no Floor\nv {x0 + half} {-half} 0\nv {x0 + half} {half} 0\nv {x0 - half} {half} 0\n"
                f"v {x0 - half} {-half} 0\nvt 1 0\nvt 1 1\nvt 0 1\nvt 0 0\nusemtl Floor\ns off\nf 1/1 2/2 3/3\nf 1/1 3/3 4/4\n")
    with open(urdf, "w") as f:
        f.write('<?xml version="1.0"?><robot name="floor"><link name="floor"><visual><geometry>'
                f'<mesh filename="{obj}" scale="1 1 1"/></geometry></visual></link></robot>')
    sess.floor_uid = p.loadURDF(urdf, useFixedBase=True, physicsClientId=c)
    _FLOOR["key"] = key
    return sess.floor_uid


_FLOOR: dict = {}
R._set_floor = _set_floor


def floor_texture(kind: str, rng: np.random.Generator) -> np.ndarray:
    n = 2048
    noise = lambda cells: cv2.resize(rng.uniform(0, 1, (cells, cells)).astype(np.float32), (n, n), interpolation=cv2.INTER_CUBIC)  # noqa: E731
    if kind == "tiles":
        tile = 64  # 40 m / 2048 px * 64 = 1.25 m tiles... scaled to 0.6 m below
        idx = (np.arange(n) // (tile // 2))
        checker = ((idx[:, None] + idx[None, :]) % 2).astype(np.float32)
        grout = ((np.arange(n) % (tile // 2)) < 2)
        base = np.where(checker[:, :, None] > 0, np.array([205, 200, 190]), np.array([150, 120, 95])).astype(np.float32)
        base *= (0.9 + 0.2 * noise(300))[:, :, None]
        base[grout, :] = 80
        base[:, grout] = 80
        return base.clip(0, 255).astype(np.uint8)
    if kind == "wood":
        rows = np.arange(n)[:, None] // 20
        plank = rng.uniform(0.75, 1.15, (n // 20 + 1,))[rows]
        grain = 0.85 + 0.3 * np.sin(np.arange(n)[None, :] * 0.05 + noise(40) * 12.0)
        v = plank * grain
        img = np.array([160, 110, 70], dtype=np.float32)[None, None, :] * v[:, :, None]
        img[(np.arange(n) % 20) == 0, :] *= 0.5
        return img.clip(0, 255).astype(np.uint8)
    if kind == "concrete":
        v = 0.5 * noise(60) + 0.5 * noise(900)
        img = np.array([120, 122, 125], dtype=np.float32)[None, None, :] * (0.7 + 0.6 * v[:, :, None])
        return img.clip(0, 255).astype(np.uint8)
    # grass-like: green noise with darker patches
    v = 0.4 * noise(30) + 0.6 * noise(1200)
    img = np.array([70, 120, 50], dtype=np.float32)[None, None, :] * (0.6 + 0.8 * v[:, :, None])
    return img.clip(0, 255).astype(np.uint8)


def intrinsics(width: int, height: int, hfov_deg: float) -> R.Intrinsics:
    f = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
    return R.Intrinsics(f, f, width / 2.0, height / 2.0, width, height)


def camera_pose(motion: str, s: float, h: float, pitch: float):
    """Camera centre (x, y, z) and yaw at progress s in [0, 1], plan frame of the first frame."""
    if motion == "static":
        return (0.0, 0.0, h), 0.0
    if motion == "dolly":
        return (0.45 * s, -0.25 * s, h - 0.10 * s), 0.08 * s
    if motion == "pan":
        return (0.0, 0.0, h), 0.30 * math.sin(0.5 * math.pi * s)
    d = h / math.tan(math.radians(pitch))  # orbit about the ground point at the image centre
    a = math.radians(18.0) * s
    return (d - d * math.cos(a), -d * math.sin(a), h), a


def progress(k: int, n: int) -> float:
    """Fraction of the path done at frame k: rest, a smooth start and stop, rest 4 frames."""
    t0, t1 = REST_FRAMES, n - 5
    if k <= t0:
        return 0.0
    if k >= t1:
        return 1.0
    u = (k - t0) / (t1 - t0)
    return u - math.sin(2.0 * math.pi * u) / (2.0 * math.pi)


def robot_path(start, length, yaw0, turn, n_steps=2000):
    """Sampled (d, x, y, yaw) along a path whose heading is yaw0 + turn sin(pi d / L)."""
    ds = length / n_steps
    x, y = start
    out = [(0.0, x, y, yaw0)]
    for i in range(1, n_steps + 1):
        d = i * ds
        yaw = yaw0 + turn * math.sin(math.pi * (d - 0.5 * ds) / length)
        x += ds * math.cos(yaw)
        y += ds * math.sin(yaw)
        out.append((d, x, y, yaw0 + turn * math.sin(math.pi * d / length)))
    return out


def project(k: R.Intrinsics, eye, yaw, pitch_deg, xyz):
    """Pixel of a plan-frame point in the camera at (eye, yaw, pitch), or None behind it."""
    pitch = math.radians(pitch_deg)
    cz, sz = math.cos(yaw), math.sin(yaw)
    rz = np.array([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]])
    fwd = rz @ np.array([math.cos(pitch), 0.0, -math.sin(pitch)])
    down = rz @ np.array([-math.sin(pitch), 0.0, -math.cos(pitch)])
    right = rz @ np.array([0.0, -1.0, 0.0])
    d = np.asarray(xyz) - np.asarray(eye)
    z = d @ fwd
    if z <= 0.1:
        return None
    return k.cx + k.fx * (d @ right) / z, k.cy + k.fy * (d @ down) / z


def tape_measured_robot(model: str, length_m, rng: np.random.Generator, name: str) -> tuple[str, np.ndarray]:
    """robot.toml text (the example profile's, body box replaced by a tape measure's reading, no
    outline or footprint) and the measured box's centre in the model's base frame."""
    lo, hi = measure_robot(model, length_m)
    size = hi - lo
    tape = np.round(size + rng.uniform(-0.015, 0.015, 3), 2)
    with open(os.path.join(EXAMPLES, PROFILES[model], "robot.toml")) as f:
        text = f.read()
    body = (
        "[body]\n"
        f"# Tape-measured: the robot's overall length, width and height, rounded to the cm.\n"
        f"length_m = {tape[0]:.2f}\nwidth_m = {tape[1]:.2f}\nheight_m = {tape[2]:.2f}\nbase_height_m = 0.0\n\n"
    )
    text = re.sub(r"\[body\]\n.*?(?=\n\[)", body.rstrip("\n") + "\n", text, flags=re.S)
    text = re.sub(r'^name = ".*"$', f'name = "unseen-{name}"', text, count=1, flags=re.M)
    text = re.sub(r'^description = ".*"$', f'description = "{model} at its real size, body box by tape measure (unseen clip {name})"', text, count=1, flags=re.M)
    text = "\n".join(line for line in text.split("\n") if not line.startswith("# Written by") and "measured box of the rendered" not in line)
    return text, (lo + hi) / 2.0


def camera_toml(k: R.Intrinsics, h: float, pitch: float, name: str) -> str:
    return (
        f'# Written by host-planner/scripts/unseen/make_clips.py: the first frame\'s camera of clip {name}\n'
        f'# (pybullet OpenGL through EGL, no lens distortion).\n'
        f'description = "Unseen clip {name}, {k.width}x{k.height}, {h} m high, {pitch} deg down"\n\n'
        f"[image]\nwidth = {k.width}\nheight = {k.height}\n\n"
        f"[intrinsics]\nfx = {k.fx:.3f}\nfy = {k.fy:.3f}\ncx = {k.cx:.1f}\ncy = {k.cy:.1f}\ndistortion = [0.0, 0.0, 0.0, 0.0, 0.0]\n\n"
        f"[mount]\nheight_m = {h}\npitch_deg = {pitch}\nroll_deg = 0.0\n"
    )


def render_clip(name: str, index: int, out: str, width: int, height: int, crf: int) -> None:
    model, motion, floor, (h, pitch, hfov), (length, yaw0, turn), (u0, v0) = CLIPS[name]
    rng = np.random.default_rng(SEED + 101 * index)
    k = intrinsics(width, height, hfov)
    d = os.path.join(out, name)
    frames_dir = os.path.join(d, "frames")
    os.makedirs(frames_dir, exist_ok=True)
    robot_text, centre = tape_measured_robot(model, None, rng, name)
    with open(os.path.join(d, "robot.toml"), "w") as f:
        f.write(robot_text)
    with open(os.path.join(d, "camera.toml"), "w") as f:
        f.write(camera_toml(k, h, pitch, name))
    tex = floor_texture(floor, rng)
    light = R.Lighting(direction=tuple(rng.uniform([-2, -2, 1.5], [2, 2, 3.5])), ambient=float(rng.uniform(0.45, 0.7)),
                       diffuse=float(rng.uniform(0.4, 0.7)), specular=0.15, shadow=True)
    start = R.ground_point_in_view(k, R.Mount(h, pitch), u0 * width, v0 * height)
    path = robot_path(start, length, yaw0, turn)
    dists = np.array([q[0] for q in path])
    objects = [R.SceneObject("box", x_m=start[0] + 2.5, y_m=start[1] + 1.2, size_m=(0.4, 0.4, 0.4), rgba=(0.8, 0.2, 0.1, 1.0)),
               R.SceneObject("cylinder", x_m=start[0] + 0.3, y_m=start[1] - 1.6, size_m=(0.2, 0.5, 0), rgba=(0.2, 0.3, 0.8, 1.0))]
    truth, boxes, cams = ["frame,t,x,y,yaw"], ["frame,x0,y0,x1,y1"], ["frame,x,y,z,yaw"]
    outside = []
    for f_i in range(FRAMES):
        s = f_i / (FRAMES - 1)
        eye, cyaw = camera_pose(motion, s, h, pitch)
        _VIEW["eye"], _VIEW["yaw"], _VIEW["pitch"] = eye, cyaw, pitch
        j = int(np.searchsorted(dists, progress(f_i, FRAMES) * length).clip(0, len(path) - 1))
        _, x, y, ryaw = path[j]
        bx = x - (math.cos(ryaw) * centre[0] - math.sin(ryaw) * centre[1])
        by = y - (math.sin(ryaw) * centre[0] + math.cos(ryaw) * centre[1])
        objs = list(objects)
        if name == "husky-occluded-tiles":
            # A tall panel between the camera and the middle of the path.
            mx, my = path[len(path) // 2][1], path[len(path) // 2][2]
            objs.append(R.SceneObject("box", x_m=0.55 * mx, y_m=0.55 * my, size_m=(0.06, 0.5, 0.9), rgba=(0.35, 0.35, 0.3, 1.0)))
        noise = 0.12 if model != "husky" else 0.0
        img, bxs = R.render_scene(k, R.Mount(h, pitch), [R.RobotPose(model, x_m=bx, y_m=by, yaw_rad=ryaw, joint_noise_rad=noise)],
                                  objs, floor=R.Floor(texture=tex), lighting=light, background_rgb=(185, 200, 215), rng=rng)
        cv2.imwrite(os.path.join(frames_dir, f"{f_i:06d}.png"), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
        truth.append(f"{f_i},{f_i / FPS:.6f},{x:.6f},{y:.6f},{ryaw:.6f}")
        if bxs:
            b = bxs[0]
            boxes.append(f"{f_i},{b.x0:.1f},{b.y0:.1f},{b.x1 - 1:.1f},{b.y1 - 1:.1f}")
        cams.append(f"{f_i},{eye[0]:.6f},{eye[1]:.6f},{eye[2]:.6f},{cyaw:.6f}")
        px = project(k, eye, cyaw, pitch, (x, y, 0.0))
        if px is None or not (0 <= px[0] < width and 0 <= px[1] < height):
            outside.append(f_i)
    for fname, rows in (("truth.csv", truth), ("boxes.csv", boxes), ("camera_truth.csv", cams)):
        with open(os.path.join(d, fname), "w") as f:
            f.write("\n".join(rows) + "\n")
    subprocess.run(["ffmpeg", "-y", "-loglevel", "error", "-framerate", str(FPS), "-i", os.path.join(frames_dir, "%06d.png"),
                    "-c:v", "libx264", "-crf", str(crf), "-pix_fmt", "yuv420p", os.path.join(d, "video.mp4")], check=True)
    shutil.rmtree(frames_dir)
    meta = dict(robot=model, camera_motion=motion, moving_camera=motion != "static", floor=floor, height_m=h, pitch_deg=pitch,
                hfov_deg=hfov, width=width, height=height, frames=FRAMES, fps=FPS, degraded=None, occluded=name == "husky-occluded-tiles",
                robot_centre_outside_frames=outside, truth_start_yaw_rad=yaw0)
    with open(os.path.join(d, "clip.json"), "w") as f:
        json.dump(meta, f, indent=1)
    print(f"{name}: {FRAMES} frames {width}x{height} -> {d}" + (f" (robot centre outside in frames {outside})" if outside else ""), flush=True)


def degrade(name: str, out: str) -> None:
    src, kbps = DEGRADED[name]
    s, d = os.path.join(out, src), os.path.join(out, name)
    os.makedirs(d, exist_ok=True)
    for f in ("camera.toml", "robot.toml", "truth.csv", "camera_truth.csv", "boxes.csv"):
        shutil.copy(os.path.join(s, f), os.path.join(d, f))
    subprocess.run(["ffmpeg", "-y", "-loglevel", "error", "-i", os.path.join(s, "video.mp4"), "-c:v", "libx264", "-b:v", f"{kbps}k",
                    "-maxrate", f"{kbps}k", "-bufsize", f"{2 * kbps}k", "-pix_fmt", "yuv420p", os.path.join(d, "video.mp4")], check=True)
    with open(os.path.join(s, "clip.json")) as f:
        meta = json.load(f)
    meta["degraded"] = f"re-encoded at {kbps} kbit/s"
    with open(os.path.join(d, "clip.json"), "w") as f:
        json.dump(meta, f, indent=1)
    print(f"{name}: {src} at {kbps} kbit/s -> {d}", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out")
    ap.add_argument("--ci", action="store_true", help="only the CI slice, at 640x352")
    ap.add_argument("--only", default="", help="comma-separated clip names")
    ap.add_argument("--tiny-renderer", action="store_true", help="TinyRenderer instead of OpenGL (EGL missing)")
    args = ap.parse_args()
    if not args.tiny_renderer:
        R.use_opengl()
    width, height, crf = (640, 352, 26) if args.ci else (1280, 704, 20)
    names = list(CLIPS) + list(DEGRADED)
    if args.ci:
        names = list(CI_CLIPS)
    if args.only:
        names = [n for n in names if n in args.only.split(",")]
    need = sorted({DEGRADED[n][0] if n in DEGRADED else n for n in names}, key=list(CLIPS).index)
    for name in need:
        render_clip(name, list(CLIPS).index(name), args.out, width, height, crf)
    for name in names:
        if name in DEGRADED:
            degrade(name, args.out)
    for name in need:
        if name not in names:
            shutil.rmtree(os.path.join(args.out, name))


if __name__ == "__main__":
    main()
