#!/usr/bin/env bash
# The test command of the README and of CI: setup, format and lint checks, then every test
# (Rust, then the training code's fast Python tests).
# Tests on real data read ../shared (or $UAVTRACK_SHARED); under CI=true missing data fails.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
cargo fmt --check
cargo clippy --all-targets --locked -- -D warnings
# The bare library (and CLI) without the service and ONNX Runtime: no axum, tokio, reqwest, ort;
# linted, built, and its unit tests run.
cargo clippy --no-default-features --locked -- -D warnings
cargo test --no-default-features --lib --locked
cargo test --locked
# The training code's fast tests (numpy only; the training itself never runs in CI).
[ -x .venv-pytest/bin/pytest ] || {
  python3 -m venv .venv-pytest
  .venv-pytest/bin/pip install --quiet --disable-pip-version-check numpy pytest
}
.venv-pytest/bin/python -m pytest -q training/test_evaluate.py training/soar/test_policy.py
