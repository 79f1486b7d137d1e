#!/usr/bin/env bash
# A cross-validation checkpoint on the train videos it never saw: raw export, `uavtrack detect`
# on its held-out videos, `uavtrack eval detect` on those detections (train-only figures, for
# choosing between training recipes without looking at val):
#   bash training/heldout_eval.sh checkpoints/uavdet_ir_fold0_hard.pt runs/fold0_hard ../benchmarks/results/fold0-held-out.txt
# DATASET=rgb-drone takes the visible-light videos and uavdet_rgb's card; SIZE=WxH sets the card's
# native size (the input the model was trained for, e.g. 480x384 for a rgb-drone-480 model);
# SMOOTH=SIGMA sets the card's input.smooth_sigma (Gaussian smoothing before the model);
# HISTORY=0 the card's history (a model trained on rgb-drone-colour sees one RGB frame).
# Writes RUN/raw.onnx, RUN/heldout-dets-raw/, RUN/heldout-eval.json (score >= detector.score_thresh);
# with INSAMPLE=1 also RUN/insample-dets-raw/: the first 30 train drone videos it trained on
# (what finalize.sh fits the size offset on; ../benchmarks/box_bias_cv.py compares the two).
set -euo pipefail
cd "$(dirname "$0")"
CKPT=$1
RUN=$2
LIST=$3
SHARED=${UAVTRACK_SHARED:-../../shared}
DATASET=${DATASET:-ir-drone}
TRAIN="$SHARED/data/$DATASET/train"
CARD=../models/uavdet_ir.toml
[ "$DATASET" = rgb-drone ] && CARD=../models/uavdet_rgb.toml
export OMP_NUM_THREADS=1
mkdir -p "$RUN"
cp "$CARD" "$RUN/raw.toml"
if [ -n "${SIZE:-}" ]; then
  sed -i "s/^native_size = .*/native_size = \"$SIZE\"/" "$RUN/raw.toml"
fi
if [ -n "${HISTORY:-}" ]; then
  sed -i "s/^history = .*/history = $HISTORY/" "$RUN/raw.toml"
fi
if [ -n "${SMOOTH:-}" ]; then
  sed -i "/^smooth_sigma = /d; s/^history = .*/&\nsmooth_sigma = $SMOOTH/" "$RUN/raw.toml"
fi
if [ ! -f "$RUN/raw.onnx" ]; then
  .venv/bin/python export.py "$CKPT" "$RUN/raw.onnx" 2>&1 | grep -v -i warn
fi
VIDEOS=$(sed "s|.*|$TRAIN/&.mp4|" "$LIST")
if [ ! -f "$RUN/heldout-dets-raw/summary.json" ]; then
  ../target/release/uavtrack detect --input $VIDEOS --detector "$RUN/raw.onnx" \
      --out "$RUN/heldout-dets-raw" --set onnx.intra_threads=1 > /dev/null
fi
if [ "${INSAMPLE:-0}" = 1 ] && [ ! -f "$RUN/insample-dets-raw/summary.json" ]; then
  OWN=$(ls "$TRAIN"/*_DRONE_*.mp4 | grep -v -F -f <(sed 's|.*|/&.mp4|' "$LIST") | awk 'NR <= 30')
  ../target/release/uavtrack detect --input $OWN --detector "$RUN/raw.onnx" \
      --out "$RUN/insample-dets-raw" --set onnx.intra_threads=1 > /dev/null
fi
../target/release/uavtrack eval detect --input $VIDEOS --labels "$TRAIN" \
    --detector "replay:$RUN/heldout-dets-raw" --json > "$RUN/heldout-eval.json"
python3 -c "
import json, sys
d = json.load(open(sys.argv[1]))['classes']['drone']
print(sys.argv[1], ' '.join(f'{k} {d[k]:.4f}' for k in ['ap50', 'ap50_95', 'precision', 'recall', 'f1', 'mean_iou']))
" "$RUN/heldout-eval.json"
