#!/usr/bin/env bash
# Reproduce the shipped detector in three stages on CPU (seeds fixed; nothing is downloaded):
#   1. from random initialisation on the broad set (robots down to a few pixels, any occlusion),
#   2. fine-tuned on the operating-envelope set (every visible robot labelled, see make_dataset.py),
#   3. fine-tuned further on the same set at a 320-px input (small robots get 1.56x the pixels),
# then evaluate on the envelope set's held-out split (and the broad one), export and install.
# Usage: nohup nice -n 19 bash run_all.sh > runs/run_all.log 2>&1 &
# HOURS1 / HOURS2 (default 1.0 each) and HOURS3 (default 1.4) are the stages' wall-clock budgets.
# STAGE4=1 also runs an experiment that was not shipped (see models/robot-yolo11n.md): stage 3
# fine-tuned again on that set plus 1,600 envelope images from another seed (HOURS4, default
# 1.6), evaluated but not installed. STAGE5=1 runs stage 4 and then fine-tunes it on both sets
# plus 1,200 composites (robots cut from one render and pasted into another with the artefacts
# of a composite or generated video; make_composites.py; HOURS5, default 1.0), evaluated on the
# envelope, broad and composite held-out splits, not installed either. Score any of them where it
# matters with `eval_tracks.py runs/train/stageN/robot-yolo11n.onnx` (needs the release binary).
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
python3 train.py --data runs/dataset2/data.yaml --imgsz 320 --hours "${HOURS3:-1.4}" --lr0 0.001 --close-mosaic 4 \
  --name stage3 --init runs/train/stage2/weights/last.pt --extra-test runs/dataset/data.yaml --install
[ "${STAGE4:-0}" = 1 ] || [ "${STAGE5:-0}" = 1 ] || exit 0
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
[ "${STAGE5:-0}" = 1 ] || exit 0
if [ ! -f runs/composites/test.done ]; then
  python3 make_composites.py --out runs/composites --train "${TRAIN5:-1200}" --test 300
fi
# Stage 5 adds the composites' train split; their own held-out split is reported beside.
envelope_yaml runs/envelope-23c.yaml "dataset2/images/train, dataset3/images/train, composites/images/train"
python3 train.py --data runs/envelope-23c.yaml --imgsz 320 --hours "${HOURS5:-1.0}" --lr0 0.0007 --close-mosaic 2 \
  --name stage5 --init runs/train/stage4/weights/last.pt --extra-test runs/dataset/data.yaml \
  --extra-test runs/composites/data.yaml
