#!/usr/bin/env bash
# Memory over a long run: 4 streams of real thermal JPEGs for SECONDS (default 1800), RSS sampled
# every 60 s from the server's own process_resident_memory_bytes.
# Usage: [DETECTOR=SPEC] bash benchmarks/service_soak.sh [SECONDS] [FPS_PER_STREAM]
#   DETECTOR: a model (default uavdet_ir) or `replay`; FPS default 10 with a model (one core keeps
#   up), 30 with replay. Run benchmarks/service_bench.sh first (it prepares out/service-bench).
set -euo pipefail
cd "$(dirname "$0")/.."
SECS=${1:-1800}
DETECTOR=${DETECTOR:-uavdet_ir}
WORK=${BENCH_DIR:-out/service-bench}
RESULTS="$WORK/$DETECTOR"
PORT=${BENCH_PORT:-18432}
[ -d "$WORK/jpeg" ] || { echo "run benchmarks/service_bench.sh first (it prepares $WORK)" >&2; exit 1; }
if [ "$DETECTOR" = replay ]; then DET_ARGS=(--dets "$WORK/dets"); FPS=${2:-30}; else DET_ARGS=(--detector "$DETECTOR"); FPS=${2:-10}; fi
mkdir -p "$RESULTS"
cargo build --release --quiet --bin uavtrack --example service_bench
PIN_SERVER=() PIN_CLIENT=()
if command -v taskset >/dev/null && [ "$(nproc)" -ge 2 ]; then PIN_SERVER=(taskset -c 0); PIN_CLIENT=(taskset -c 1); fi
"${PIN_SERVER[@]}" target/release/uavtrack serve --bind 127.0.0.1:$PORT --set server.workers=1 --set onnx.intra_threads=1 > "$RESULTS/soak-server.log" 2>&1 &
SERVER=$!
trap 'kill $SERVER 2>/dev/null || true; wait $SERVER 2>/dev/null || true' EXIT
URL="http://127.0.0.1:$PORT"
for _ in $(seq 300); do curl -sf "$URL/readyz" >/dev/null && break; sleep 0.1; done
rss() { curl -s "$URL/metrics" | awk '/^process_resident_memory_bytes/ {printf "%.1f", $2/1048576}'; }
DIRS=$(ls -d "$WORK"/jpeg/* | paste -sd,)
echo "t_s rss_mib" | tee "$RESULTS/soak-rss.txt"
echo "0 $(rss)" | tee -a "$RESULTS/soak-rss.txt"
"${PIN_CLIENT[@]}" target/release/examples/service_bench --server "$URL" --jpegs "$DIRS" "${DET_ARGS[@]}" --mode open --rate "$FPS" --seconds "$SECS" > "$RESULTS/soak-long.json" &
GEN=$!
for t in $(seq 60 60 "$SECS"); do sleep 60; echo "$t $(rss)" | tee -a "$RESULTS/soak-rss.txt"; done
wait $GEN
python3 -c "import json; r=json.load(open('$RESULTS/soak-long.json')); print('processed_fps', round(r['processed_fps'],1), 'offered_fps', round(r['offered_fps'],1)); print('accepted_and_not_processed', sum(s['accepted_and_not_processed'] for s in r['per_stream']))"
