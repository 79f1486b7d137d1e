#!/usr/bin/env bash
# Restart-to-ready time with saved streams: STREAMS streams (default 16) on our detector are
# created through the API with server.state_dir, the server is killed (SIGKILL), and the time from
# starting it again until /readyz answers 200 with every stream back is measured, RUNS times.
# Usage: [STREAMS=16] [RUNS=5] [DETECTOR=uavdet_ir] bash benchmarks/restart_bench.sh
# Needs ONNX Runtime (scripts/setup.sh --runtime). Prints one line per run and the median.
set -euo pipefail
cd "$(dirname "$0")/.."
STREAMS=${STREAMS:-16}
RUNS=${RUNS:-5}
DETECTOR=${DETECTOR:-uavdet_ir}
PORT=${BENCH_PORT:-18433}
WORK=$(mktemp -d)
trap 'kill -9 $SERVER 2>/dev/null || true; rm -rf "$WORK"' EXIT
cargo build --release --quiet --bin uavtrack
BIN=target/release/uavtrack
URL="http://127.0.0.1:$PORT"
serve() {
  UAVTRACK_TOKENS="" $BIN serve --bind 127.0.0.1:$PORT --set "server.state_dir=\"$WORK/state\"" \
    > "$WORK/server.log" 2>&1 &
  SERVER=$!
}
ready() { # /readyz is 200 and every stream is listed
  curl -sf "$URL/readyz" > /dev/null &&
    [ "$(curl -sf "$URL/v1/streams" | grep -o '"id":"s[0-9]*"' | wc -l)" -eq "$STREAMS" ]
}
serve
for _ in $(seq 300); do curl -sf "$URL/readyz" > /dev/null && break; sleep 0.05; done
for i in $(seq "$STREAMS"); do
  curl -sf -o /dev/null -X POST "$URL/v1/streams" -H 'content-type: application/json' \
    -d "{\"id\": \"s$i\", \"detector\": \"$DETECTOR\"}"
done
ready || { echo "streams not created"; exit 1; }
times=()
for run in $(seq "$RUNS"); do
  kill -9 $SERVER; wait $SERVER 2>/dev/null || true
  t0=$(date +%s%N)
  serve
  until ready; do sleep 0.005; done
  ms=$(( ($(date +%s%N) - t0) / 1000000 ))
  times+=("$ms")
  echo "run $run: $STREAMS saved streams back and /readyz 200 after $ms ms"
done
printf '%s\n' "${times[@]}" | sort -n | awk '{a[NR]=$1} END {print "median", a[int((NR+1)/2)], "ms over", NR, "runs"}'
