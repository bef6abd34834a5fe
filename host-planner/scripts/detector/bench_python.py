"""Time the shipped detector through ultralytics' predict and through onnxruntime-python with
numpy pre/post-processing, on the same 1280x704 frames as the Rust bench (benches/detect.rs).

    python3 bench_python.py [MODEL] [ITERATIONS]

Prints one line per path with per-frame medians in milliseconds. Both use the same ONNX file and
ONNX Runtime's default CPU session options (ultralytics builds its own session the same way).
"""

from __future__ import annotations

import glob
import os
import statistics
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
os.environ.setdefault("YOLO_CONFIG_DIR", os.path.join(HERE, "runs", "ultralytics_config"))
os.environ["YOLO_OFFLINE"] = "1"

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import onnxruntime as ort  # noqa: E402

CRATE = os.path.abspath(os.path.join(HERE, "..", ".."))


def frames_bgr():
    files = sorted(glob.glob(os.path.join(CRATE, "tests", "fixtures", "scene-*.png")))
    imgs = [cv2.imread(f) for f in files]
    imgs = [i for i in imgs if i is not None and i.shape[:2] == (704, 1280)]
    imgs.sort(key=lambda i: i.size)
    return imgs


def letterbox(img_rgb, size, stride=None):
    """ultralytics' LetterBox: the full `size` square, or with `stride` (a model with dynamic input
    sizes) the square with whole strides of its padding cut away (`auto=True`)."""
    h, w = img_rgb.shape[:2]
    r = min(size / h, size / w)
    nw, nh = int(round(w * r)), int(round(h * r))
    dw, dh = size - nw, size - nh
    if stride:
        dw, dh = dw % stride, dh % stride
    resized = cv2.resize(img_rgb, (nw, nh), interpolation=cv2.INTER_LINEAR)
    top = int(round(dh / 2 - 0.1))
    left = int(round(dw / 2 - 0.1))
    canvas = np.full((nh + dh, nw + dw, 3), 114, np.uint8)
    canvas[top:top + nh, left:left + nw] = resized
    x = canvas.transpose(2, 0, 1)[None].astype(np.float32) / 255.0
    return np.ascontiguousarray(x), r, left, top


def nms_numpy(boxes, scores, classes, iou_thr, max_det=300):
    order = scores.argsort()[::-1]
    keep = []
    # per-class: offset boxes by class so different classes never overlap
    off = boxes + classes[:, None] * 4096.0
    x0, y0, x1, y1 = off.T
    areas = (x1 - x0) * (y1 - y0)
    while order.size and len(keep) < max_det:
        i = order[0]
        keep.append(i)
        xx0 = np.maximum(x0[i], x0[order[1:]])
        yy0 = np.maximum(y0[i], y0[order[1:]])
        xx1 = np.minimum(x1[i], x1[order[1:]])
        yy1 = np.minimum(y1[i], y1[order[1:]])
        inter = np.clip(xx1 - xx0, 0, None) * np.clip(yy1 - yy0, 0, None)
        iou = inter / (areas[i] + areas[order[1:]] - inter + 1e-9)
        order = order[1:][iou <= iou_thr]
    return np.array(keep, dtype=np.int64)


def ort_numpy_detect(sess, name, img_bgr, size, stride=None, conf=0.25, iou=0.45):
    t0 = time.perf_counter()
    rgb = cv2.cvtColor(img_bgr, cv2.COLOR_BGR2RGB)
    x, r, left, top = letterbox(rgb, size, stride)
    t1 = time.perf_counter()
    out = sess.run(None, {name: x})[0][0]  # (4+nc, N)
    t2 = time.perf_counter()
    scores_all = out[4:]
    cls = scores_all.argmax(0)
    score = scores_all[cls, np.arange(out.shape[1])]
    m = score >= conf
    cx, cy, w, h = out[0, m], out[1, m], out[2, m], out[3, m]
    boxes = np.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], 1)
    score, cls = score[m], cls[m]
    k = nms_numpy(boxes, score, cls, iou)
    boxes = boxes[k]
    boxes[:, [0, 2]] = (boxes[:, [0, 2]] - left) / r
    boxes[:, [1, 3]] = (boxes[:, [1, 3]] - top) / r
    boxes[:, [0, 2]] = boxes[:, [0, 2]].clip(0, img_bgr.shape[1])
    boxes[:, [1, 3]] = boxes[:, [1, 3]].clip(0, img_bgr.shape[0])
    t3 = time.perf_counter()
    return boxes, score[k], cls[k], (t1 - t0, t2 - t1, t3 - t2, t3 - t0)


def med(v):
    return statistics.median(v) * 1e3


def main():
    model = sys.argv[1] if len(sys.argv) > 1 else os.path.join(CRATE, "models", "robot-yolo11n.onnx")
    iters = int(sys.argv[2]) if len(sys.argv) > 2 else 30
    frames = frames_bgr()
    if not frames:
        raise SystemExit("no 1280x704 fixtures")

    # onnxruntime-python + numpy
    sess = ort.InferenceSession(model, providers=["CPUExecutionProvider"])
    name = sess.get_inputs()[0].name
    size, stride = sess.get_inputs()[0].shape[2], None
    if not isinstance(size, int):  # dynamic height/width: the trained imgsz, minimal rectangles
        meta = sess.get_modelmeta().custom_metadata_map
        size = int(meta["imgsz"].strip("[]").split(",")[0])
        stride = int(meta.get("stride", 32))
    for f in frames:
        ort_numpy_detect(sess, name, f, size, stride)
    pre, inf, post, tot = [], [], [], []
    for _ in range(iters):
        for f in frames:
            *_, t = ort_numpy_detect(sess, name, f, size, stride)
            pre.append(t[0]), inf.append(t[1]), post.append(t[2]), tot.append(t[3])
    x_shape = letterbox(cv2.cvtColor(frames[0], cv2.COLOR_BGR2RGB), size, stride)[0].shape
    print(f"ort-python frames={len(frames)} runs={len(tot)} total_ms={med(tot):.2f} preprocess_ms={med(pre):.3f} "
          f"inference_ms={med(inf):.2f} postprocess_ms={med(post):.3f} input={x_shape[3]}x{x_shape[2]}")
    del sess

    # ultralytics predict on the same ONNX file (its ONNX backend is ONNX Runtime)
    time_ultralytics("ultralytics", model, size, frames, iters)
    # Optionally ultralytics on its own OpenVINO export of the same weights (a different file:
    # `YOLO(best.pt).export(format="openvino", dynamic=True)`), to see what the runtime alone does.
    ov_dir = os.environ.get("ULTRALYTICS_OPENVINO")
    if ov_dir:
        time_ultralytics("ultralytics-openvino", ov_dir, size, frames, iters)


def time_ultralytics(label, model, size, frames, iters):
    from ultralytics import YOLO

    model_u = YOLO(model, task="detect")
    for f in frames:
        model_u.predict(f, imgsz=size, conf=0.25, iou=0.45, verbose=False)
    shapes = set()  # the input tensors ultralytics actually runs (it picks square or rectangle)
    run = model_u.predictor.inference
    model_u.predictor.inference = lambda im, *a, **k: (shapes.add(tuple(im.shape[2:])), run(im, *a, **k))[1]
    pre, inf, post, tot = [], [], [], []
    for _ in range(iters):
        for f in frames:
            t0 = time.perf_counter()
            res = model_u.predict(f, imgsz=size, conf=0.25, iou=0.45, verbose=False)
            tot.append(time.perf_counter() - t0)
            s = res[0].speed
            pre.append(s["preprocess"] / 1e3), inf.append(s["inference"] / 1e3), post.append(s["postprocess"] / 1e3)
    inputs = ",".join(f"{w}x{h}" for h, w in sorted(shapes))
    print(f"{label} frames={len(frames)} runs={len(tot)} total_ms={med(tot):.2f} preprocess_ms={med(pre):.3f} "
          f"inference_ms={med(inf):.2f} postprocess_ms={med(post):.3f} input={inputs}")


if __name__ == "__main__":
    main()
