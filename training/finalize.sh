#!/usr/bin/env bash
# From a finished checkpoint to a candidate model and its val figures (nothing is overwritten in
# models/ until you copy the candidate there):
#   bash training/finalize.sh checkpoints/uavdet_ir_v2b.pt runs/v2b
#   DATASET=rgb-drone bash training/finalize.sh checkpoints/uavdet_rgb.pt runs/rgb
# 1. raw export; 2. detections on 30 train drone videos; 3. box-size offset fitted on them;
# 4. export with the offset to RUN/model.onnx; 5. `uavtrack eval detect` figures on all of val
# (benchmarks/detector_eval.py, parts eval,stills,negatives) in RUN/eval/.
set -euo pipefail
cd "$(dirname "$0")"
CKPT=$1
RUN=$2
SHARED=${UAVTRACK_SHARED:-../../shared}
DATASET=${DATASET:-ir-drone}
TRAIN="$SHARED/data/$DATASET/train"
export OMP_NUM_THREADS=1
mkdir -p "$RUN"
# the bundled card gives the input layout, classes and history (same architecture); its figures
# are the old model's until make_card.py writes the new card
cp ../models/uavdet_ir.toml "$RUN/raw.toml"
cp ../models/uavdet_ir.toml "$RUN/model.toml"
.venv/bin/python export.py "$CKPT" "$RUN/raw.onnx" 2>&1 | grep -v -i warn
rm -rf "$RUN/train-dets"
../target/release/uavtrack detect --input $(ls "$TRAIN"/*_DRONE_*.mp4 | head -30) \
    --detector "$RUN/raw.onnx" --out "$RUN/train-dets" --set onnx.intra_threads=1 > /dev/null
.venv/bin/python fit_box_bias.py "$RUN/train-dets" --labels "$TRAIN" --json "$RUN/box_bias.json"
BIAS=$(.venv/bin/python -c "import json,sys; d=json.load(open(sys.argv[1])); print(*d['box_bias'])" "$RUN/box_bias.json")
.venv/bin/python export.py "$CKPT" "$RUN/model.onnx" --box-bias $BIAS 2>&1 | grep -v -i warn
python3 ../benchmarks/detector_eval.py --data "$DATASET" --model "$RUN/model.onnx" --out "$RUN/eval" --parts eval,stills,negatives
