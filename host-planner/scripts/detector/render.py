"""Synthetic scene renderer for DreamToNav's robot detector (pybullet: CPU TinyRenderer, or OpenGL via EGL after ``use_opengl()``).

Reusable module: the detector's dataset generator (`make_dataset.py`) uses it, and so can the
example scenes (render a `scene.png` with a camera file's intrinsics and mount).

Frames and units follow the README's "Frames and units":

* **Plan frame** -- the ground under the camera: origin directly below the optical centre,
  +x along the optical axis projected onto the ground, +y to its left, +z up; metres, radians.
* Camera: pinhole, OpenCV convention (x right, y down, z forward); intrinsics in pixels.
* Mount: ``height_m`` above the ground, ``pitch_deg`` downward tilt of the optical axis,
  ``roll_deg`` about the optical axis: a right-handed rotation about the camera's +z (clockwise
  as seen from behind the camera), so the scene appears turned counter-clockwise in the image —
  the convention of ``hw-config`` and ``host_planner::geometry::plan_frame``.

Main entry point::

    from render import Intrinsics, Mount, RobotPose, SceneObject, render_scene
    img, boxes = render_scene(Intrinsics(1005, 1005, 640, 352, 1280, 704),
                              Mount(1.6, 35.0, 0.0),
                              [RobotPose("husky", x_m=2.5, y_m=0.0, yaw_rad=0.3)],
                              [SceneObject("box", x_m=3.0, y_m=0.8, size_m=(0.3, 0.3, 0.3),
                                           rgba=(0.1, 0.2, 0.9, 1.0))])

``img`` is an ``H x W x 3`` uint8 RGB array and ``boxes`` a list of :class:`GroundTruthBox` (class
name, visible-pixel box in image pixels, visible fraction) computed from the segmentation mask,
so partial occlusion gives the box of what is actually visible.
"""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np
import pybullet as p
import pybullet_data

# Robot models shipped with pybullet_data: name -> (urdf, class, base orientation quaternion,
# nominal length in m used to scale to the requested size).
ROBOT_MODELS = {
    "husky": ("husky/husky.urdf", "ugv", (0.0, 0.0, 0.0, 1.0), 0.99),
    "racecar": ("racecar/racecar.urdf", "ugv", (0.0, 0.0, 0.0, 1.0), 0.50),
    "a1": ("a1/a1.urdf", "quadruped", (0.0, 0.0, 0.0, 1.0), 0.55),
    "laikago": ("laikago/laikago_toes.urdf", "quadruped", (0.5, 0.5, 0.5, 0.5), 0.60),
    "mini_cheetah": ("mini_cheetah/mini_cheetah.urdf", "quadruped", (0.0, 0.0, 0.0, 1.0), 0.45),
}
CLASS_NAMES = ("ugv", "quadruped")


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels and the image size."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int


@dataclass(frozen=True)
class Mount:
    """Camera mount over the plan frame's origin."""

    height_m: float
    pitch_deg: float
    roll_deg: float = 0.0


@dataclass(frozen=True)
class RobotPose:
    """A robot on the ground, in the plan frame."""

    model: str  # a key of ROBOT_MODELS
    x_m: float
    y_m: float
    yaw_rad: float
    length_m: Optional[float] = None  # scale the model to this length (None: as shipped)
    tint_rgba: Optional[tuple] = None  # recolour every link (None: the URDF's colours)
    joint_noise_rad: float = 0.0  # random joint offsets (quadruped legs), needs `rng`


@dataclass(frozen=True)
class SceneObject:
    """A distractor object standing on the ground, in the plan frame."""

    shape: str  # "box" | "cylinder" | "sphere"
    x_m: float
    y_m: float
    size_m: tuple  # box: (lx, ly, lz); cylinder: (radius, height, _); sphere: (radius, _, _)
    rgba: tuple = (0.5, 0.5, 0.5, 1.0)
    yaw_rad: float = 0.0
    z_m: float = 0.0  # height of the object's bottom above the ground


@dataclass
class Lighting:
    """TinyRenderer light settings."""

    direction: tuple = (1.0, 1.0, 3.0)
    color: tuple = (1.0, 1.0, 1.0)
    ambient: float = 0.6
    diffuse: float = 0.5
    specular: float = 0.2
    shadow: bool = True


@dataclass
class Floor:
    """Floor appearance: an RGB texture image (H x W x 3 uint8) stretched over the 40 m floor, or a colour."""

    texture: Optional[np.ndarray] = None
    rgba: tuple = (0.6, 0.6, 0.6, 1.0)
    extent_m: float = 40.0


@dataclass(frozen=True)
class GroundTruthBox:
    """A robot's visible box in image pixels (x0, y0 inclusive top-left; x1, y1 exclusive)."""

    class_name: str
    x0: float
    y0: float
    x1: float
    y1: float
    visible_fraction: float  # visible pixels / pixels of the same robot rendered alone
    model: str = ""


@dataclass
class _Session:
    client: int
    tmpdir: str
    texture_cache: dict = field(default_factory=dict)
    floor_uid: int = -1
    # (model, length_mm, instance) -> (uid, base_q, [(link, rgba), ...] original colours)
    robots: dict = field(default_factory=dict)
    tinted: set = field(default_factory=set)


_SESSION: Optional[_Session] = None
_HIDDEN_Z = -500.0
# Which pybullet renderer draws the images: the CPU TinyRenderer (the default; it made the shipped
# examples and the detector's training set) or, after `use_opengl()`, Mesa's OpenGL through the EGL
# plugin (another rasteriser, lighting model and shadow map: what the unseen-style test sets use).
_RENDERER = p.ER_TINY_RENDERER


def use_opengl() -> None:
    """Render with OpenGL through pybullet's EGL plugin (headless Mesa llvmpipe works) instead of
    TinyRenderer. Call once, before the first render. Raises RuntimeError if the plugin cannot load."""
    global _RENDERER
    import pkgutil

    sess = _session()
    loader = pkgutil.get_loader("eglRenderer")
    if loader is None:
        raise RuntimeError("pybullet's eglRenderer plugin is not installed")
    plugin = p.loadPlugin(loader.get_filename(), "_eglRendererPlugin", physicsClientId=sess.client)
    if plugin < 0:
        raise RuntimeError("pybullet could not load the EGL renderer plugin (is Mesa's libEGL installed?)")
    _RENDERER = p.ER_BULLET_HARDWARE_OPENGL


def _session() -> _Session:
    """One pybullet DIRECT client per process; robots are loaded once and reused (mesh loading
    costs up to ~1 s per robot, rendering ~0.1-0.3 s)."""
    global _SESSION
    if _SESSION is None:
        client = p.connect(p.DIRECT)
        p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=client)
        p.configureDebugVisualizer(p.COV_ENABLE_GUI, 0, physicsClientId=client)
        _SESSION = _Session(client=client, tmpdir=tempfile.mkdtemp(prefix="dtn_render_"))
    return _SESSION


def projection_from_intrinsics(k: Intrinsics, near: float = 0.05, far: float = 100.0) -> list:
    """OpenGL projection matrix (column-major, as pybullet wants) equal to the pinhole `k`."""
    w, h = float(k.width), float(k.height)
    m = np.array(
        [
            [2.0 * k.fx / w, 0.0, 1.0 - 2.0 * k.cx / w, 0.0],
            [0.0, 2.0 * k.fy / h, 2.0 * k.cy / h - 1.0, 0.0],
            [0.0, 0.0, -(far + near) / (far - near), -2.0 * far * near / (far - near)],
            [0.0, 0.0, -1.0, 0.0],
        ]
    )
    return list(m.T.reshape(-1))


def view_from_mount(mount: Mount) -> list:
    """pybullet view matrix of a camera at (0, 0, height) looking along +x, pitched down."""
    pitch = math.radians(mount.pitch_deg)
    roll = math.radians(mount.roll_deg)
    forward = np.array([math.cos(pitch), 0.0, -math.sin(pitch)])
    up0 = np.array([math.sin(pitch), 0.0, math.cos(pitch)])
    right0 = np.cross(forward, up0)  # image +x (to the right), = -y of the plan frame
    # Positive roll rotates the camera clockwise about its optical axis as seen from behind
    # (right-handed about the camera's +z): R_plan_from_camera = R0(pitch) Rz(roll), so the
    # camera's up vector -y' = cos(roll) up0 + sin(roll) right0.
    up = math.cos(roll) * up0 + math.sin(roll) * right0
    eye = np.array([0.0, 0.0, mount.height_m])
    target = eye + forward
    return p.computeViewMatrix(eye.tolist(), target.tolist(), up.tolist())


def _texture_id(sess: _Session, texture: np.ndarray) -> int:
    key = id(texture)
    if key in sess.texture_cache:
        return sess.texture_cache[key][0]
    import cv2  # only needed for floor textures

    path = os.path.join(sess.tmpdir, f"tex_{len(sess.texture_cache)}.png")
    cv2.imwrite(path, cv2.cvtColor(texture, cv2.COLOR_RGB2BGR))
    tid = p.loadTexture(path, physicsClientId=sess.client)
    sess.texture_cache[key] = (tid, texture)  # keep `texture` alive so id() stays unique
    return tid


def _set_floor(sess: _Session, floor: Floor) -> int:
    c = sess.client
    if sess.floor_uid < 0:
        half = 20.0
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=[half, half, 0.005], physicsClientId=c)
        sess.floor_uid = p.createMultiBody(baseMass=0, baseVisualShapeIndex=vis,
                                           basePosition=[half - 2.0, 0, -0.005], physicsClientId=c)
    if floor.texture is not None:
        p.changeVisualShape(sess.floor_uid, -1, textureUniqueId=_texture_id(sess, floor.texture),
                            rgbaColor=[1, 1, 1, 1], physicsClientId=c)
    else:
        p.changeVisualShape(sess.floor_uid, -1, textureUniqueId=-1, rgbaColor=list(floor.rgba),
                            physicsClientId=c)
    return sess.floor_uid


def _robot_body(sess: _Session, pose: RobotPose, instance: int):
    c = sess.client
    urdf, _cls, base_q, nominal_len = ROBOT_MODELS[pose.model]
    length_mm = 0 if pose.length_m is None else int(round(pose.length_m * 1000))
    key = (pose.model, length_mm, instance)
    if key not in sess.robots:
        scale = 1.0 if pose.length_m is None else pose.length_m / nominal_len
        uid = p.loadURDF(urdf, basePosition=[0, 0, _HIDDEN_Z], baseOrientation=list(base_q),
                         globalScaling=scale, useFixedBase=True, physicsClientId=c)
        colours = [(d[1], d[7]) for d in p.getVisualShapeData(uid, physicsClientId=c)]
        sess.robots[key] = (uid, base_q, colours)
    return sess.robots[key]


def _place_robot(sess: _Session, pose: RobotPose, instance: int, rng: Optional[np.random.Generator]) -> int:
    c = sess.client
    uid, base_q, colours = _robot_body(sess, pose, instance)
    for j in range(p.getNumJoints(uid, physicsClientId=c)):
        info = p.getJointInfo(uid, j, physicsClientId=c)
        if info[2] != p.JOINT_REVOLUTE:
            continue
        name = info[1].decode()
        q = 0.0
        if pose.model == "a1":  # a standing pose (zero angles are straight legs)
            q = 0.8 if "upper" in name else (-1.5 if "lower" in name else 0.0)
        if pose.joint_noise_rad > 0.0 and rng is not None:
            q += float(rng.normal(0.0, pose.joint_noise_rad))
        p.resetJointState(uid, j, q, physicsClientId=c)
    if pose.tint_rgba is not None:
        for link, _rgba in colours:
            p.changeVisualShape(uid, link, rgbaColor=list(pose.tint_rgba), physicsClientId=c)
        sess.tinted.add(uid)
    elif uid in sess.tinted:
        for link, rgba in colours:
            p.changeVisualShape(uid, link, rgbaColor=list(rgba), physicsClientId=c)
        sess.tinted.discard(uid)
    # Rotate by yaw about the world z axis, then drop it onto the ground (lowest point at z = 0).
    yaw_q = p.getQuaternionFromEuler([0.0, 0.0, pose.yaw_rad])
    _, q = p.multiplyTransforms([0, 0, 0], yaw_q, [0, 0, 0], list(base_q))
    p.resetBasePositionAndOrientation(uid, [0, 0, 2.0], q, physicsClientId=c)
    p.performCollisionDetection(physicsClientId=c)
    zmin = min(
        p.getAABB(uid, link, physicsClientId=c)[0][2] for link in range(-1, p.getNumJoints(uid, physicsClientId=c))
    )
    p.resetBasePositionAndOrientation(uid, [pose.x_m, pose.y_m, 2.0 - zmin], q, physicsClientId=c)
    return uid


def _hide(sess: _Session, uid: int) -> None:
    pos, q = p.getBasePositionAndOrientation(uid, physicsClientId=sess.client)
    if pos[2] > _HIDDEN_Z / 2:
        p.resetBasePositionAndOrientation(uid, [pos[0], pos[1], _HIDDEN_Z], q, physicsClientId=sess.client)


def _load_object(sess: _Session, obj: SceneObject) -> int:
    c = sess.client
    q = p.getQuaternionFromEuler([0.0, 0.0, obj.yaw_rad])
    if obj.shape.startswith("urdf:"):  # a pybullet_data model, size_m[0] = global scaling
        uid = p.loadURDF(obj.shape[5:], basePosition=[obj.x_m, obj.y_m, 2.0], baseOrientation=q,
                         globalScaling=obj.size_m[0], useFixedBase=True, physicsClientId=c)
        p.performCollisionDetection(physicsClientId=c)
        zmin = min(p.getAABB(uid, l, physicsClientId=c)[0][2] for l in range(-1, p.getNumJoints(uid, physicsClientId=c)))
        p.resetBasePositionAndOrientation(uid, [obj.x_m, obj.y_m, 2.0 - zmin + obj.z_m], q, physicsClientId=c)
        if obj.rgba is not None and len(obj.rgba) == 4 and obj.rgba[3] > 0:
            for l in range(-1, p.getNumJoints(uid, physicsClientId=c)):
                p.changeVisualShape(uid, l, rgbaColor=list(obj.rgba), physicsClientId=c)
        return uid
    if obj.shape == "box":
        lx, ly, lz = obj.size_m
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=[lx / 2, ly / 2, lz / 2], rgbaColor=list(obj.rgba),
                                  physicsClientId=c)
        z = obj.z_m + lz / 2
    elif obj.shape == "cylinder":
        r, hgt = obj.size_m[0], obj.size_m[1]
        vis = p.createVisualShape(p.GEOM_CYLINDER, radius=r, length=hgt, rgbaColor=list(obj.rgba),
                                  physicsClientId=c)
        z = obj.z_m + hgt / 2
    elif obj.shape == "sphere":
        r = obj.size_m[0]
        vis = p.createVisualShape(p.GEOM_SPHERE, radius=r, rgbaColor=list(obj.rgba), physicsClientId=c)
        z = obj.z_m + r
    else:
        raise ValueError(f"unknown object shape {obj.shape!r} (expected box, cylinder, sphere or urdf:PATH)")
    return p.createMultiBody(baseMass=0, baseVisualShapeIndex=vis, basePosition=[obj.x_m, obj.y_m, z],
                             baseOrientation=q, physicsClientId=c)


def _render(sess: _Session, k: Intrinsics, view: list, proj: list, light: Lighting):
    w, h, rgba, _depth, seg = p.getCameraImage(
        k.width, k.height, viewMatrix=view, projectionMatrix=proj,
        lightDirection=list(light.direction), lightColor=list(light.color),
        lightAmbientCoeff=light.ambient, lightDiffuseCoeff=light.diffuse, lightSpecularCoeff=light.specular,
        shadow=1 if light.shadow else 0, renderer=_RENDERER, physicsClientId=sess.client,
    )
    img = np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)[:, :, :3].copy()
    seg = np.asarray(seg, dtype=np.int64).reshape(h, w)
    return img, seg


def _bbox(mask: np.ndarray):
    ys, xs = np.nonzero(mask)
    if len(xs) == 0:
        return None
    return float(xs.min()), float(ys.min()), float(xs.max() + 1), float(ys.max() + 1)


def render_scene(
    intrinsics: Intrinsics,
    mount: Mount,
    robots: Sequence[RobotPose],
    objects: Sequence[SceneObject] = (),
    floor: Optional[Floor] = None,
    lighting: Optional[Lighting] = None,
    background_rgb: Optional[tuple] = None,
    min_visible_px: int = 12,
    rng: Optional[np.random.Generator] = None,
    visible_fraction: bool = False,
    return_masks: bool = False,
):
    """Render one scene and return ``(rgb_image, [GroundTruthBox, ...])``.

    Boxes come from the segmentation mask (visible pixels only); robots with fewer than
    ``min_visible_px`` visible pixels get no box. With ``visible_fraction`` each robot is also
    rendered alone to report how much of it is occluded (one more render per robot; otherwise
    the fraction is reported as 1.0). ``background_rgb`` fills pixels that show no object (the
    sky); ``rng`` drives joint noise. Robot models are loaded once per process and reused.
    With ``return_masks`` a third value is returned: each boxed robot's visible-pixel mask.
    """
    sess = _session()
    c = sess.client
    floor = floor or Floor()
    light = lighting or Lighting()
    view = view_from_mount(mount)
    proj = projection_from_intrinsics(intrinsics)

    _set_floor(sess, floor)
    for uid, _q, _c in sess.robots.values():
        _hide(sess, uid)
    used = {}
    robot_uids = []
    for r in robots:
        key = (r.model, r.length_m)
        used[key] = used.get(key, -1) + 1
        robot_uids.append(_place_robot(sess, r, used[key], rng))
    object_uids = [_load_object(sess, o) for o in objects]
    img, seg = _render(sess, intrinsics, view, proj, light)

    if background_rgb is not None:
        img[seg < 0] = np.asarray(background_rgb, dtype=np.uint8)

    boxes, masks = [], []
    for r, uid in zip(robots, robot_uids):
        mask = seg == uid
        n_vis = int(mask.sum())
        if n_vis < min_visible_px:
            continue
        bb = _bbox(mask)
        frac = 1.0
        if visible_fraction:
            alone = _alone_pixels(sess, intrinsics, view, proj, uid)
            frac = n_vis / alone if alone > 0 else 0.0
        boxes.append(GroundTruthBox(ROBOT_MODELS[r.model][1], *bb, visible_fraction=min(1.0, frac), model=r.model))
        masks.append(mask)
    for uid in object_uids:
        p.removeBody(uid, physicsClientId=c)
    if return_masks:
        return img, boxes, masks
    return img, boxes


def _alone_pixels(sess, k, view, proj, uid) -> int:
    """Pixels the robot `uid` covers with every other body moved out of view."""
    c = sess.client
    saved = []
    for other in range(p.getNumBodies(physicsClientId=c)):
        b = p.getBodyUniqueId(other, physicsClientId=c)
        if b == uid:
            continue
        pos, q = p.getBasePositionAndOrientation(b, physicsClientId=c)
        saved.append((b, pos, q))
        p.resetBasePositionAndOrientation(b, [pos[0], pos[1], pos[2] + _HIDDEN_Z], q, physicsClientId=c)
    _, seg = _render(sess, k, view, proj, Lighting(shadow=False))
    for b, pos, q in saved:
        p.resetBasePositionAndOrientation(b, pos, q, physicsClientId=c)
    return int((seg == uid).sum())


def ground_point_in_view(k: Intrinsics, mount: Mount, u: float, v: float):
    """The plan-frame ground point (x_m, y_m) seen at pixel (u, v), or None above the horizon."""
    pitch = math.radians(mount.pitch_deg)
    roll = math.radians(mount.roll_deg)
    # Ray in the camera frame (OpenCV), rotated by Rz(roll) into the unrolled camera, then
    # camera -> plan (R_plan_from_camera = R0(pitch) Rz(roll)).
    xc, yc = (u - k.cx) / k.fx, (v - k.cy) / k.fy
    cr, sr = math.cos(roll), math.sin(roll)
    xr, yr = cr * xc - sr * yc, sr * xc + cr * yc
    # camera axes in plan frame: x_img = -y_plan, y_img = down-ish, z = forward.
    fwd = np.array([math.cos(pitch), 0.0, -math.sin(pitch)])
    down = np.array([-math.sin(pitch), 0.0, -math.cos(pitch)])
    right = np.array([0.0, -1.0, 0.0])
    d = fwd + xr * right + yr * down
    if d[2] >= -1e-6:
        return None
    t = mount.height_m / -d[2]
    return float(t * d[0]), float(t * d[1])
