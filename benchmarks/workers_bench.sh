#!/usr/bin/env bash
# Inference parallelism of the service: frames/s of 2 streams (real thermal JPEGs, our detector)
# with 1 detection worker and with 2, on an unpinned server. The issue's figure is the ratio
# (>= 1.7x on 2 cores). Each worker's inference has one ONNX Runtime thread and a model session of
# its own (onnx.max_sessions = workers).
# Two loads: "saturated" offers each stream RATE frames/s (default 150, more than 2 cores
# process) and counts the frames processed; "closed" sends a stream's next frame when the last
# is answered, so with one frame in flight per stream a worker idles during its stream's round
# trip, and the ratio is bounded by detect / (detect + round trip).
# Usage: [DETECTOR=uavdet_ir] [SECONDS=20] [RATE=150] bash benchmarks/workers_bench.sh
# Needs ../shared/data/ir-drone (or $UAVTRACK_SHARED), ffmpeg, ONNX Runtime (scripts/setup.sh
# --runtime). Take it on an otherwise idle machine: the load generator shares the cores.
set -euo pipefail
cd "$(dirname "$0")/.."
DETECTOR=${DETECTOR:-uavdet_ir}
SECONDS_EACH=${SECONDS:-20}
RATE=${RATE:-150}
SHARED=${UAVTRACK_SHARED:-../shared}
VAL="$SHARED/data/ir-drone/val"
WORK=${BENCH_DIR:-out/service-bench}
RESULTS="$WORK/workers-$DETECTOR"
PORT=${BENCH_PORT:-18432}
VIDEOS=(IR_DRONE_054 IR_DRONE_022)
mkdir -p "$RESULTS" "$WORK/jpeg"
cargo build --release --quiet --bin uavtrack --example service_bench
BIN=target/release/uavtrack
for v in "${VIDEOS[@]}"; do
  if [ ! -d "$WORK/jpeg/$v" ]; then
    mkdir -p "$WORK/jpeg/$v"
    ffmpeg -v error -i "$VAL/$v.mp4" -pix_fmt gray -q:v 3 "$WORK/jpeg/$v/%06d.jpg"
  fi
done
JPEGS="$WORK/jpeg/${VIDEOS[0]},$WORK/jpeg/${VIDEOS[1]}"
for workers in 1 2; do
  $BIN serve --bind 127.0.0.1:$PORT --set server.workers=$workers --set onnx.max_sessions=$workers \
    --set onnx.intra_threads=1 > "$RESULTS/server-$workers.log" 2>&1 &
  SERVER=$!
  trap 'kill $SERVER 2>/dev/null || true' EXIT
  for _ in $(seq 100); do curl -sf "http://127.0.0.1:$PORT/readyz" >/dev/null && break; sleep 0.1; done
  target/release/examples/service_bench --server "http://127.0.0.1:$PORT" --jpegs "$JPEGS" \
    --detector "$DETECTOR" --mode open --rate "$RATE" --seconds "$SECONDS_EACH" > "$RESULTS/saturated2-workers$workers.json"
  target/release/examples/service_bench --server "http://127.0.0.1:$PORT" --jpegs "$JPEGS" \
    --detector "$DETECTOR" --mode closed --seconds "$SECONDS_EACH" > "$RESULTS/closed2-workers$workers.json"
  kill $SERVER; wait $SERVER 2>/dev/null || true
done
python3 - "$RESULTS" <<'PY'
import json, sys
from pathlib import Path
d = Path(sys.argv[1])
for load, key in (("saturated", "processed_fps"), ("closed", "fps")):
    fps = {w: json.loads((d / f"{load}2-workers{w}.json").read_text())[key] for w in (1, 2)}
    print(f"2 streams, {load}: 1 worker {fps[1]:.1f} frames/s, 2 workers {fps[2]:.1f} frames/s, "
          f"ratio {fps[2] / fps[1]:.2f}x")
PY
