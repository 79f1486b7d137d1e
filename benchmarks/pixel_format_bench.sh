#!/usr/bin/env bash
# What `source.video_pixel_format` costs: wall time of decoding real videos with each format,
# measured by `uavtrack track` with an empty replay detector and SORT (no model, no pixels
# used), so the time is ffmpeg's decode, the pipe, and uavtrack's frame conversion (the
# flat-chroma check of `auto`, and its YCbCr -> RGB for colour frames). Rounds alternate the
# formats; prints the median per frame.
#
#   bash benchmarks/pixel_format_bench.sh            # 5 thermal + 5 visible-light val videos, 3 rounds
#
# Environment: UAVTRACK_SHARED (default ../shared), ROUNDS (3), VIDEOS (per set, 5).
set -euo pipefail
cd "$(dirname "$0")/.."
SHARED=${UAVTRACK_SHARED:-../shared}
ROUNDS=${ROUNDS:-3}
N=${VIDEOS:-5}
cargo build --release --quiet
BIN=target/release/uavtrack
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
echo "$(nproc) CPU cores, load average $(cut -d' ' -f1-3 /proc/loadavg) at the start"
echo
echo "| videos | frames | gray ms/frame | auto ms/frame | rgb ms/frame | auto / gray |"
echo "|---|---|---|---|---|---|"
for set in ir-drone rgb-drone; do
  videos=($(ls "$SHARED/data/$set/val/"*.mp4 | head -n "$N"))
  mkdir -p "$out/$set/dets"
  for v in "${videos[@]}"; do : > "$out/$set/dets/$(basename "$v" .mp4).txt"; done
  for r in $(seq "$ROUNDS"); do
    for fmt in gray auto rgb; do
      rm -rf "$out/run"
      s=$(date +%s.%N)
      "$BIN" track --input "${videos[@]}" --detector "replay:$out/$set/dets" --tracker sort \
        --set "source.video_pixel_format=\"$fmt\"" --out "$out/run" > /dev/null 2> "$out/log" \
        || { cat "$out/log" >&2; exit 1; }
      e=$(date +%s.%N)
      echo "$fmt $(echo "$e - $s" | bc)" >> "$out/$set/times"
    done
  done
  frames=$(python3 -c "import json,sys; print(sum(json.load(open(f))['frames'] for f in sys.argv[1:]))" \
    $(for v in "${videos[@]}"; do echo "${v%.mp4}.json"; done))
  python3 - "$out/$set/times" "$set" "$frames" <<'PY'
import statistics, sys
times = {}
for line in open(sys.argv[1]):
    fmt, t = line.split()
    times.setdefault(fmt, []).append(float(t))
frames = int(sys.argv[3])
ms = {f: statistics.median(v) * 1000 / frames for f, v in times.items()}
print(f"| {sys.argv[2]} val | {frames} | {ms['gray']:.2f} | {ms['auto']:.2f} | {ms['rgb']:.2f} | {ms['auto'] / ms['gray']:.2f} |")
PY
done
