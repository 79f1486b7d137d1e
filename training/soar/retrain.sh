#!/usr/bin/env bash
# Retrains both SOAR policies for the bundled thermal detector, from scratch, in one command:
#   bash training/soar/retrain.sh            (from the repository root; ~50 min on 2 cores)
# 1. exports the two cross-validation detectors (training/checkpoints/uavdet_ir_v3_fold{0,1}.pt)
#    with the bundled card's box offset and the activation output, so each collects on the train
#    videos it never saw (in-sample detections would make every size look good);
# 2. `uavtrack soar collect` on those videos (both folds at once, one thread each);
# 3. train_policy.py for the conservative and the aggressive mode over 256x192 / 320x256 (the
#    records hold 160x128 too) -> models/soar-*.onnx + cards.
# FOLDS="0" collects on fold 0's 110 videos only (half the time).
set -euo pipefail
cd "$(dirname "$0")/.."
SHARED=${UAVTRACK_SHARED:-../../shared}
TRAIN="$SHARED/data/ir-drone/train"
FOLDS=${FOLDS:-"0 1"}
.venv/bin/python -c "import d3rlpy" 2>/dev/null || .venv/bin/pip install --quiet d3rlpy==2.8.1
(cd .. && cargo build --release --quiet)
BIAS=$(sed -n 's/^box_bias = \[\(.*\), \(.*\)\].*/\1 \2/p' ../models/uavdet_ir.toml)
mkdir -p runs/soar
COLLECTED=()
for k in $FOLDS; do
  if [ ! -f "runs/soar/fold$k.onnx" ]; then
    OMP_NUM_THREADS=1 .venv/bin/python export.py "checkpoints/uavdet_ir_v3_fold$k.pt" "runs/soar/fold$k.onnx" \
        --box-bias $BIAS 2>&1 | grep -v -i warn
  fi
  cp ../models/uavdet_ir.toml "runs/soar/fold$k.toml"
  VIDEOS=$(sed "s|.*|$TRAIN/&.mp4|" "../benchmarks/results/fold$k-held-out.txt")
  if [ ! -s "runs/soar/fold$k.jsonl" ]; then
    ../target/release/uavtrack soar collect --input $VIDEOS --labels "$TRAIN" \
        --detector "runs/soar/fold$k.onnx" --out "runs/soar/fold$k.jsonl" \
        --set onnx.intra_threads=1 > "runs/soar/fold$k.log" 2>&1 &
  fi
  COLLECTED+=("runs/soar/fold$k.jsonl")
done
wait
for mode in conservative aggressive; do
  OMP_NUM_THREADS=1 .venv/bin/python soar/train_policy.py --collect "${COLLECTED[@]}" --mode $mode \
      --sizes 256x192 320x256 --out "../models/soar-$mode.onnx" &
done
wait
