"""Train DreamToNav's robot detector (YOLO11n from its architecture file, no pretrained weights),
evaluate it on the held-out rendered split and export it to ONNX.

    nice -n 19 python3 train.py --data runs/dataset/data.yaml --hours 1.0

Nothing is downloaded: the model is built from `yolo11n.yaml` (shipped inside ultralytics), AMP is
off (CPU), plots are off, and a local DejaVu font stands in for the Arial that ultralytics would
otherwise fetch. Outputs (all under --project, git-ignored) and, with --install, the ONNX files
and metrics copied to host-planner/models/.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
CONFIG_DIR = os.path.join(HERE, "runs", "ultralytics_config")
os.makedirs(CONFIG_DIR, exist_ok=True)
os.environ.setdefault("YOLO_CONFIG_DIR", CONFIG_DIR)
os.environ["YOLO_OFFLINE"] = "1"
for font in ("Arial.ttf", "Arial.Unicode.ttf"):
    dst = os.path.join(CONFIG_DIR, font)
    src = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf"
    if not os.path.exists(dst) and os.path.exists(src):
        shutil.copy(src, dst)


def per_class(metrics, names):
    """Per-class precision, recall, mAP50 and mAP50-95 from an ultralytics DetMetrics."""
    out = {}
    box = metrics.box
    for i, c in enumerate(box.ap_class_index):
        p, r, ap50, ap = box.class_result(i)
        out[names[int(c)]] = {"precision": round(float(p), 4), "recall": round(float(r), 4),
                              "mAP50": round(float(ap50), 4), "mAP50_95": round(float(ap), 4)}
    out["all"] = {"precision": round(float(box.mp), 4), "recall": round(float(box.mr), 4),
                  "mAP50": round(float(box.map50), 4), "mAP50_95": round(float(box.map), 4)}
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=os.path.join(HERE, "runs", "dataset", "data.yaml"))
    ap.add_argument("--project", default=os.path.join(HERE, "runs", "train"))
    ap.add_argument("--name", default="yolo11n-robots")
    ap.add_argument("--imgsz", type=int, default=256)
    ap.add_argument("--epochs", type=int, default=30)
    ap.add_argument("--hours", type=float, default=0.0, help="wall-clock budget; overrides --epochs when > 0")
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--val-each-epoch", action="store_true", help="validate after every epoch (slower)")
    ap.add_argument("--install", action="store_true", help="copy ONNX + metrics into host-planner/models/")
    ap.add_argument("--eval-only", default="", help="skip training; evaluate/export this .pt")
    ap.add_argument("--init", default="", help="start from this project's own .pt (e.g. stage 1) instead of random")
    ap.add_argument("--lr0", type=float, default=0.002)
    ap.add_argument("--extra-test", action="append", default=[],
                    help="also report the ONNX model on this data.yaml's test split (repeatable)")
    ap.add_argument("--close-mosaic", type=int, default=3)
    a = ap.parse_args()

    import torch
    from ultralytics import YOLO

    torch.set_num_threads(max(1, os.cpu_count() or 1))
    t0 = time.time()
    if a.eval_only:
        best = a.eval_only
    else:
        # Architecture only (random init, nothing downloaded), or this project's stage-1 weights.
        model = YOLO(a.init) if a.init else YOLO("yolo11n.yaml")
        kw = dict(data=a.data, imgsz=a.imgsz, epochs=a.epochs, batch=a.batch, device="cpu", workers=2,
                  project=a.project, name=a.name, exist_ok=True, pretrained=bool(a.init), amp=False, plots=False,
                  seed=a.seed, deterministic=True, cache="disk", patience=1000, close_mosaic=a.close_mosaic,
                  optimizer="AdamW", lr0=a.lr0, warmup_epochs=0.5, nbs=a.batch, cos_lr=False, verbose=True, val=a.val_each_epoch)
        if a.hours > 0:
            kw["time"] = a.hours
        model.train(**kw)
        weights = os.path.join(a.project, a.name, "weights")
        best = os.path.join(weights, "best.pt")
        if not os.path.exists(best):  # without per-epoch validation only last.pt is written
            best = os.path.join(weights, "last.pt")
    train_s = time.time() - t0

    model = YOLO(best)
    names = model.names
    m_val = model.val(data=a.data, split="val", imgsz=a.imgsz, batch=16, device="cpu", plots=False,
                      project=a.project, name="val", exist_ok=True)
    m_test = model.val(data=a.data, split="test", imgsz=a.imgsz, batch=16, device="cpu", plots=False,
                       project=a.project, name="test", exist_ok=True)

    # Dynamic height and width: the detector letterboxes a 16:9 frame into the smallest
    # stride-aligned rectangle (320x192 for imgsz 320) instead of the padded square.
    raw = model.export(format="onnx", imgsz=a.imgsz, simplify=True, dynamic=True, nms=False, opset=17)
    os.makedirs(os.path.join(a.project, a.name), exist_ok=True)  # --eval-only has no training run
    raw_dst = os.path.join(a.project, a.name, "robot-yolo11n.onnx")
    shutil.move(raw, raw_dst)
    nms_dst = os.path.join(a.project, a.name, "robot-yolo11n-nms.onnx")
    try:
        nms = YOLO(best).export(format="onnx", imgsz=a.imgsz, simplify=True, dynamic=False, nms=True, opset=17)
        shutil.move(nms, nms_dst)
    except Exception as e:  # the NMS variant is optional
        print(f"nms=True export failed: {e}", file=sys.stderr)
        nms_dst = ""

    # The exported ONNX model itself on the held-out split (same letterbox + NMS as ultralytics).
    m_onnx = YOLO(raw_dst, task="detect").val(data=a.data, split="test", imgsz=a.imgsz, batch=1, device="cpu",
                                              plots=False, project=a.project, name="test_onnx", exist_ok=True)

    extras = []
    for data in a.extra_test:
        m_extra = YOLO(raw_dst, task="detect").val(data=data, split="test", imgsz=a.imgsz, batch=1,
                                                   device="cpu", plots=False, project=a.project,
                                                   name="extra_test_onnx", exist_ok=True)
        extras.append({"data": os.path.relpath(data, HERE), **per_class(m_extra, names)})

    report = {
        "model": "YOLO11n (ultralytics yolo11n.yaml), trained from random initialisation"
                 + (f", then fine-tuned from {os.path.relpath(a.init, HERE)}" if a.init else ""),
        "imgsz": a.imgsz,
        "train_wall_s": None if a.eval_only else round(train_s),
        "epochs_run": _epochs_run(os.path.join(a.project, a.name)),
        "seed": a.seed,
        "val": per_class(m_val, names),
        "test_heldout_pt": per_class(m_test, names),
        "test_heldout_onnx": per_class(m_onnx, names),
    }
    if extras:  # the first under its old key (the broad set in run_all.sh), all of them in a list
        report["extra_test_onnx"] = extras[0]
        report["extra_tests_onnx"] = extras
    out_json = os.path.join(a.project, a.name, "metrics.json")
    with open(out_json, "w") as f:
        json.dump(report, f, indent=2)
    print(json.dumps(report, indent=2))
    if a.install:
        models = os.path.join(HERE, "..", "..", "models")
        os.makedirs(models, exist_ok=True)
        shutil.copy(raw_dst, os.path.join(models, "robot-yolo11n.onnx"))
        shutil.copy(out_json, os.path.join(models, "robot-yolo11n.metrics.json"))
        print("installed into", os.path.abspath(models))


def _epochs_run(run_dir):
    try:
        with open(os.path.join(run_dir, "results.csv")) as f:
            return max(0, sum(1 for _ in f) - 1)
    except OSError:
        return None


if __name__ == "__main__":
    main()
