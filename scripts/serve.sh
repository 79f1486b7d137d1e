#!/usr/bin/env bash
# The README's run command: installs what the service needs (ffmpeg, ONNX Runtime; see setup.sh),
# then runs `uavtrack serve --demo` on the bundled defaults (our detector uavdet_ir, MDTC) with a
# demo stream: a real thermal video of ../shared (or $UAVTRACK_SHARED) looped in real time.
# Extra arguments go to `uavtrack serve` (e.g. --bind 0.0.0.0:8080, --config FILE).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh --runtime
exec cargo run --release --locked -- serve --demo "$@"
