#!/usr/bin/env bash
# Installs what uavtrack needs at run time and in tests, on Debian (as root or with sudo):
# - ffmpeg/ffprobe for video decoding;
# - ONNX Runtime for the ONNX detector: the shared library of the PyPI wheel onnxruntime==1.32.0,
#   installed project-locally into .onnxruntime/ (git-ignored) with pip; the detector looks
#   there after ORT_DYLIB_PATH (see src/detect/onnx/runtime.rs);
# - chromium, node/npm and playwright-core (tests/web) for the web page test; prometheus and
#   promtool for the docker/ checks.
# Does nothing for what is already there. `--runtime`: only what the service needs to run (ffmpeg
# and ONNX Runtime), not the test tools.
set -euo pipefail
cd "$(dirname "$0")/.."
RUNTIME_ONLY=0
[ "${1:-}" = "--runtime" ] && RUNTIME_ONLY=1
ORT_WHEEL="onnxruntime==1.32.0"
ORT_DIR=".onnxruntime"

have_ort() {
  [ -n "${ORT_DYLIB_PATH:-}" ] && [ -f "$ORT_DYLIB_PATH" ] && return 0
  compgen -G "$ORT_DIR/onnxruntime/capi/libonnxruntime.so*" >/dev/null
}

need=()
command -v ffmpeg >/dev/null 2>&1 && command -v ffprobe >/dev/null 2>&1 || need+=(ffmpeg)
if ! have_ort && ! python3 -m pip --version >/dev/null 2>&1; then
  need+=(python3 python3-pip)
fi
if [ $RUNTIME_ONLY = 0 ]; then
  [ -x /usr/bin/chromium ] || need+=(chromium)
  command -v promtool >/dev/null 2>&1 && command -v prometheus >/dev/null 2>&1 || need+=(prometheus)
  command -v node >/dev/null 2>&1 || need+=(nodejs)
  command -v npm >/dev/null 2>&1 || need+=(npm)
  # The TLS test makes a certificate with openssl and talks to the server with curl.
  command -v openssl >/dev/null 2>&1 || need+=(openssl)
  command -v curl >/dev/null 2>&1 || need+=(curl)
fi
if [ ${#need[@]} -gt 0 ]; then
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  echo "setup: installing ${need[*]} (Debian packages)" >&2
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${need[@]}" >/dev/null
fi
if ! have_ort; then
  echo "setup: installing ONNX Runtime ($ORT_WHEEL) into $ORT_DIR/" >&2
  # --target keeps it out of every Python environment; --no-deps: only the C library is used.
  python3 -m pip install --quiet --disable-pip-version-check --root-user-action=ignore \
    --no-deps --target "$ORT_DIR" "$ORT_WHEEL"
fi
if [ $RUNTIME_ONLY = 0 ] && [ ! -d tests/web/node_modules/playwright-core ]; then
  echo "setup: installing playwright-core (npm, tests/web)" >&2
  npm install --prefix tests/web --no-audit --no-fund --silent
fi
