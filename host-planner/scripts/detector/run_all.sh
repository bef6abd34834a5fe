#!/usr/bin/env bash
# Reproduce the shipped detector in five stages on CPU (seeds fixed; nothing is downloaded):
#   1. from random initialisation on the broad set (robots down to a few pixels, any occlusion),
#   2. fine-tuned on the operating-envelope set (every visible robot labelled, see make_dataset.py),
#   3. fine-tuned further on the same set at a 320-px input (small robots get 1.56x the pixels),
#   4. fine-tuned again on that set plus 1,600 envelope images from another seed,
#   5. fine-tuned on both sets plus 1,200 composites (robots cut from one render and pasted into
#      another with the artefacts of a composite or generated video; make_composites.py),
# each evaluated on the envelope set's held-out split (and the broad one; stage 5 also on the
# composites' held-out split); stage 5 is exported and installed into host-planner/models/.
# Usage: nohup nice -n 19 bash run_all.sh > runs/run_all.log 2>&1 &
# HOURS1..HOURS5 are the stages' wall-clock budgets (defaults 1.0, 1.0, 1.4, 1.6, 1.0 h: about
# 6 h of training on 2 cores, plus about 1 h of rendering). STOP_AFTER=3 ends after stage 3 and
# installs it instead (the model shipped before, mAP50 0.855 / 0.856; see models/robot-yolo11n.md).
# Score any stage where it matters with `eval_tracks.py runs/train/stageN/robot-yolo11n.onnx`
# (needs the release binary).
set -euo pipefail
cd "$(dirname "$0")"
mkdir -p runs
if [ ! -f runs/dataset/test.done ]; then
  python3 make_dataset.py --broad --out runs/dataset --train "${TRAIN1:-1909}" --val 200 --test 150
fi
if [ ! -f runs/stage1/weights/last.pt ]; then
  python3 train.py --data runs/dataset/data.yaml --hours "${HOURS1:-1.0}" --name stage1-run
  mkdir -p runs/stage1 && cp -r runs/train/stage1-run/weights runs/stage1/
fi
if [ ! -f runs/dataset2/test.done ]; then
  python3 make_dataset.py --out runs/dataset2 --train "${TRAIN2:-2400}" --val 150 --test 300
fi
if [ ! -f runs/train/stage2/weights/last.pt ]; then
  python3 train.py --data runs/dataset2/data.yaml --hours "${HOURS2:-1.0}" --name stage2 \
    --init runs/stage1/weights/last.pt --extra-test runs/dataset/data.yaml
fi
STOP_AFTER="${STOP_AFTER:-5}"
case "$STOP_AFTER" in 3 | 5) ;; *) echo "STOP_AFTER must be 3 or 5, got $STOP_AFTER" >&2; exit 2 ;; esac
install3=()
[ "$STOP_AFTER" = 3 ] && install3=(--install)
if [ ! -f runs/train/stage3/weights/last.pt ] || [ "$STOP_AFTER" = 3 ]; then
  python3 train.py --data runs/dataset2/data.yaml --imgsz 320 --hours "${HOURS3:-1.4}" --lr0 0.001 --close-mosaic 4 \
    --name stage3 --init runs/train/stage2/weights/last.pt --extra-test runs/dataset/data.yaml "${install3[@]}"
fi
[ "$STOP_AFTER" = 3 ] && exit 0
if [ ! -f runs/dataset3/train.done ]; then
  python3 make_dataset.py --out runs/dataset3 --splits train --train "${TRAIN3:-1600}" --seed 20261215
fi
# A data file training on TRAIN (folders under runs/); val and test are always dataset2's
# held-out splits, so every stage is scored on the same images.
envelope_yaml() {  # FILE TRAIN
  cat > "$1" <<YAML
path: $PWD/runs
train: [$2]
val: dataset2/images/val
test: dataset2/images/test
names:
  0: ugv
  1: quadruped
YAML
}
# Stage 4 trains on both envelope sets' train splits.
envelope_yaml runs/envelope-23.yaml "dataset2/images/train, dataset3/images/train"
if [ ! -f runs/train/stage4/weights/last.pt ]; then
  python3 train.py --data runs/envelope-23.yaml --imgsz 320 --hours "${HOURS4:-1.6}" --lr0 0.001 --close-mosaic 3 \
    --name stage4 --init runs/train/stage3/weights/last.pt --extra-test runs/dataset/data.yaml
fi
if [ ! -f runs/composites/test.done ]; then
  python3 make_composites.py --out runs/composites --train "${TRAIN5:-1200}" --test 300
fi
# Stage 5 adds the composites' train split; their own held-out split is reported beside.
envelope_yaml runs/envelope-23c.yaml "dataset2/images/train, dataset3/images/train, composites/images/train"
python3 train.py --data runs/envelope-23c.yaml --imgsz 320 --hours "${HOURS5:-1.0}" --lr0 0.0007 --close-mosaic 2 \
  --name stage5 --init runs/train/stage4/weights/last.pt --extra-test runs/dataset/data.yaml \
  --extra-test runs/composites/data.yaml --install
