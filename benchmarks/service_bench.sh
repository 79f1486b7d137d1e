#!/usr/bin/env bash
# Service throughput, latency, overload and memory on real thermal frames (see service.md).
# Usage: [DETECTOR=SPEC] [KEEP_AWAKE=1] bash benchmarks/service_bench.sh [SOAK_SECONDS] [SOAK_FPS]
#   DETECTOR: a model (default uavdet_ir, our detector) or `replay` (detections simulated from the
#   labels: the service overhead alone). SOAK_SECONDS default 120 (the issue's figure is 1800),
#   SOAK_FPS per stream (default 30 with replay, 10 with a model: below what one core sustains).
#   KEEP_AWAKE=1 runs a nice-19 busy loop on each core for the whole run: a core never idles, so
#   the VM's slow wake-up from idle (while the other core waits out an inference) is left out;
#   the loops yield at once to the server and the client. Results go to DETECTOR-awake/.
# Needs ../shared/data/ir-drone (or $UAVTRACK_SHARED), ffmpeg, ONNX Runtime for models
# (scripts/setup.sh --runtime). Everything runs on 127.0.0.1.
set -euo pipefail
cd "$(dirname "$0")/.."
SOAK=${1:-120}
DETECTOR=${DETECTOR:-uavdet_ir}
SHARED=${UAVTRACK_SHARED:-../shared}
VAL="$SHARED/data/ir-drone/val"
WORK=${BENCH_DIR:-out/service-bench}
RESULTS="$WORK/$DETECTOR${KEEP_AWAKE:+-awake}"
mkdir -p "$RESULTS"
PORT=${BENCH_PORT:-18431}
VIDEOS=(IR_DRONE_054 IR_DRONE_022 IR_DRONE_045 IR_DRONE_058)
cargo build --release --quiet --bin uavtrack --example service_bench
BIN=target/release/uavtrack
BENCH_BIN=target/release/examples/service_bench
mkdir -p "$WORK/labels" "$WORK/jpeg"
for v in "${VIDEOS[@]}"; do
  [ -f "$VAL/$v.mp4" ] || { echo "missing $VAL/$v.mp4" >&2; exit 1; }
  cp "$VAL/$v.json" "$WORK/labels/"
  if [ ! -d "$WORK/jpeg/$v" ]; then
    mkdir -p "$WORK/jpeg/$v"
    # The real thermal frames as grey JPEGs (quality ~90), as a camera or recorder would post them.
    ffmpeg -v error -i "$VAL/$v.mp4" -pix_fmt gray -q:v 3 "$WORK/jpeg/$v/%06d.jpg"
  fi
done
if [ "$DETECTOR" = replay ]; then
  $BIN simulate-detections --labels "$WORK/labels" --out "$WORK/dets" >/dev/null
  DET_ARGS=(--dets "$WORK/dets")
  SOAK_FPS=${2:-30}
else
  DET_ARGS=(--detector "$DETECTOR")
  SOAK_FPS=${2:-10}
fi
jpegs() { local IFS=,; local d=(); for v in "$@"; do d+=("$WORK/jpeg/$v"); done; echo "${d[*]}"; }
# The server on CPU 0 and the load generator on CPU 1 (when there are two), so the generator can
# offer more than the server sustains and the figures are the server's, not the client's. One
# detection worker and one ONNX Runtime thread: the server's one core.
PIN_SERVER=() PIN_CLIENT=()
if command -v taskset >/dev/null && [ "$(nproc)" -ge 2 ]; then PIN_SERVER=(taskset -c 0); PIN_CLIENT=(taskset -c 1); fi
ONE_CORE=(--set server.workers=1 --set onnx.intra_threads=1)
if [ "$DETECTOR" != replay ]; then
  echo "== the detector alone on the same frames (uavtrack detect, same core and thread)"
  for v in "${VIDEOS[@]}"; do
    "${PIN_SERVER[@]}" $BIN detect --input "$WORK/jpeg/$v" --detector "$DETECTOR" "${ONE_CORE[@]}" --out "$RESULTS/alone" >/dev/null 2>&1
    python3 -c "import json,sys; s=json.load(open('$RESULTS/alone/summary.json'))['$v']; print('$v', json.dumps({k: s[k] for k in s if k.startswith('detector_ms') or k == 'frames'}))"
  done | tee "$RESULTS/alone.txt"
fi
"${PIN_SERVER[@]}" $BIN serve --bind 127.0.0.1:$PORT "${ONE_CORE[@]}" --set server.limits.queue_depth=8 > "$RESULTS/server.log" 2>&1 &
SERVER=$!
SPINNERS=()
if [ -n "${KEEP_AWAKE:-}" ]; then
  for cpu in $(seq 0 $(( $(nproc) - 1 ))); do
    nice -n 19 taskset -c "$cpu" sh -c 'while :; do :; done' & SPINNERS+=($!)
  done
fi
trap 'kill $SERVER "${SPINNERS[@]}" 2>/dev/null || true; wait $SERVER 2>/dev/null || true' EXIT
for _ in $(seq 100); do curl -sf "http://127.0.0.1:$PORT/readyz" >/dev/null && break; sleep 0.1; done
URL="http://127.0.0.1:$PORT"
BENCH() { "${PIN_CLIENT[@]}" $BENCH_BIN "$@"; }
rss() { curl -s "$URL/metrics" | awk '/^process_resident_memory_bytes/ {printf "%.1f", $2/1048576}'; }
echo "rss_start_mib $(rss)"
echo "== 1 stream, closed loop (as fast as answered), 20 s"
BENCH --server "$URL" --jpegs "$(jpegs IR_DRONE_054)" "${DET_ARGS[@]}" --mode closed --seconds 20 | tee "$RESULTS/closed1.json"
echo "== 4 streams, closed loop, 20 s"
BENCH --server "$URL" --jpegs "$(jpegs "${VIDEOS[@]}")" "${DET_ARGS[@]}" --mode closed --seconds 20 | tee "$RESULTS/closed4.json"
RATE=$(python3 -c "import json; r=json.load(open('$RESULTS/closed4.json')); print(round(2*r['fps']/r['streams'], 1))")
echo "== overload: 4 streams offered 2x the sustainable rate ($RATE fps each), 20 s"
BENCH --server "$URL" --jpegs "$(jpegs "${VIDEOS[@]}")" "${DET_ARGS[@]}" --mode open --rate "$RATE" --seconds 20 | tee "$RESULTS/overload.json"
echo "== soak: 4 streams at $SOAK_FPS fps each for $SOAK s"
echo "rss_before_soak_mib $(rss)"
BENCH --server "$URL" --jpegs "$(jpegs "${VIDEOS[@]}")" "${DET_ARGS[@]}" --mode open --rate "$SOAK_FPS" --seconds "$SOAK" > "$RESULTS/soak.json"
echo "rss_after_soak_mib $(rss)"
python3 -c "import json; r=json.load(open('$RESULTS/soak.json')); print('soak processed_fps', round(r['processed_fps'],1))"
