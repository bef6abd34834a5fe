"""Where a detector misses robots: recall on a rendered split's manifest, by box size, visible
fraction and robot model, at the planner's confidence threshold.

    python3 recall_breakdown.py MODEL.onnx [--data runs/dataset2] [--split test] [--imgsz 320]

A ground-truth box counts as found when a detection of the same class overlaps it with IoU >= 0.5
(one detection may serve one box). "wrong class" counts boxes only found under the other class.
Prints a table and, with --json FILE, writes the same numbers.
"""

from __future__ import annotations

import argparse
import json
import os

HERE = os.path.dirname(os.path.abspath(__file__))
os.environ.setdefault("YOLO_CONFIG_DIR", os.path.join(HERE, "runs", "ultralytics_config"))
os.environ["YOLO_OFFLINE"] = "1"

SIDE_EDGES = [0, 24, 32, 48, 64, 128, 10_000]  # shorter box side at the 512-px render, px
VISIBLE_EDGES = [0.0, 0.5, 0.7, 0.9, 1.01]


def iou(a, b):
    x0, y0, x1, y1 = max(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), min(a[3], b[3])
    inter = max(0.0, x1 - x0) * max(0.0, y1 - y0)
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


def match(truth, dets):
    """Greedy: each truth box takes the best unused same-class detection with IoU >= 0.5."""
    used, out = set(), []
    for t in truth:
        best, best_i, other = 0.0, None, False
        for i, (box, cls) in enumerate(dets):
            v = iou(t["box"], box)
            if v < 0.5:
                continue
            if cls != t["class"]:
                other = True
            elif i not in used and v > best:
                best, best_i = v, i
        if best_i is not None:
            used.add(best_i)
        out.append({**t, "found": best_i is not None, "wrong_class": best_i is None and other})
    return out


def table(rows, key, edges, fmt):
    lines = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        s = [r for r in rows if lo <= key(r) < hi]
        if s:
            lines.append({"bin": fmt(lo, hi), "boxes": len(s), "recall": round(sum(r["found"] for r in s) / len(s), 3),
                          "wrong_class": sum(r["wrong_class"] for r in s)})
    return lines


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("model")
    ap.add_argument("--data", default=os.path.join(HERE, "runs", "dataset2"))
    ap.add_argument("--split", default="test")
    ap.add_argument("--imgsz", type=int, default=320)
    ap.add_argument("--conf", type=float, default=0.25, help="the planner's default threshold")
    ap.add_argument("--json", default="")
    a = ap.parse_args()

    from ultralytics import YOLO

    model = YOLO(a.model, task="detect")
    with open(os.path.join(a.data, f"manifest_{a.split}.json")) as f:
        manifest = json.load(f)
    rows = []
    for rec in manifest:
        img = os.path.join(a.data, "images", a.split, rec["image"] + ".jpg")
        r = model.predict(img, imgsz=a.imgsz, conf=a.conf, verbose=False)[0]
        dets = [(b.tolist(), r.names[int(c)]) for b, c in zip(r.boxes.xyxy.numpy(), r.boxes.cls.numpy())]
        rows += match(rec["boxes"], dets)
    side = lambda r: min(r["box"][2] - r["box"][0], r["box"][3] - r["box"][1])  # noqa: E731
    report = {"model": os.path.abspath(a.model), "split": f"{a.data}:{a.split}", "conf": a.conf, "classes": {}}
    for cls in sorted({r["class"] for r in rows}):
        s = [r for r in rows if r["class"] == cls]
        report["classes"][cls] = {
            "boxes": len(s),
            "recall": round(sum(r["found"] for r in s) / len(s), 3),
            "by_shorter_side_px": table(s, side, SIDE_EDGES, lambda lo, hi: f"{lo}-{hi}"),
            "by_visible_fraction": table(s, lambda r: r["visible_fraction"], VISIBLE_EDGES,
                                         lambda lo, hi: f"{lo:.1f}-{min(hi, 1.0):.1f}"),
            "by_robot": [{"bin": m, "boxes": len(t), "recall": round(sum(r["found"] for r in t) / len(t), 3),
                          "wrong_class": sum(r["wrong_class"] for r in t)}
                         for m in sorted({r["model"] for r in s}) for t in [[r for r in s if r["model"] == m]]],
        }
    for cls, c in report["classes"].items():
        print(f"{cls}: {c['boxes']} boxes, recall {c['recall']:.3f} at conf {a.conf}")
        for title in ("by_shorter_side_px", "by_visible_fraction", "by_robot"):
            print(f"  {title}: " + ", ".join(f"{b['bin']} {b['recall']:.2f} (n={b['boxes']}, wrong class {b['wrong_class']})"
                                             for b in c[title]))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(report, f, indent=2)


if __name__ == "__main__":
    main()
