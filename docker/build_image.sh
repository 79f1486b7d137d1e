#!/usr/bin/env bash
# Builds the service image with podman, offline from container registries: the runtime's base is
# a Debian bookworm made here with debootstrap from the machine's own apt source (podman import),
# and the binary and ONNX Runtime library are the host's (ARTIFACTS=host). Then, with --smoke,
# runs it and checks /readyz and one frame from the host; with --compose, also builds a
# Prometheus image from Debian's package and runs docker/compose.offline.yaml (podman-compose),
# checking that Prometheus scrapes the service.
#   bash docker/build_image.sh [--smoke] [--compose]
# Needs root (debootstrap), podman, runc, debootstrap (Debian packages). Checked on podman 4.3
# with runc (crun fails on this VM's cgroups) and the ulimits below.
set -euo pipefail
cd "$(dirname "$0")/.."
BASE=${BASE:-localhost/bookworm-minbase:latest}
TAG=${TAG:-localhost/uavtrack:dev}
PODMAN=(podman --runtime runc)
export CONTAINERS_CONF=$PWD/docker/containers.conf  # podman-compose: runc too
LIMITS=(--ulimit nofile=20000:20000 --ulimit nproc=32768:32768)
if ! podman image exists "$BASE"; then
  mirror=$(grep -hoE 'https?://[^ ]*debian/?' /etc/apt/sources.list /etc/apt/sources.list.d/* 2>/dev/null | head -1)
  root=$(mktemp -d)
  echo "build_image: debootstrap bookworm from ${mirror:-deb.debian.org} -> $BASE" >&2
  debootstrap --variant=minbase bookworm "$root" "${mirror:-http://deb.debian.org/debian}" > /dev/null
  tar -C "$root" -c . | podman import - "$BASE" > /dev/null
  rm -rf "$root"
fi
bash scripts/setup.sh --runtime
cargo build --release --locked --quiet --bin uavtrack
rm -rf target/docker && mkdir -p target/docker/lib
strip -o target/docker/uavtrack target/release/uavtrack
cp .onnxruntime/onnxruntime/capi/libonnxruntime.so.* target/docker/lib/
"${PODMAN[@]}" build "${LIMITS[@]}" --format docker --network host -f docker/Dockerfile \
  --build-arg ARTIFACTS=host --build-arg BASE="$BASE" -t "$TAG" . >&2
echo "build_image: built $TAG" >&2
smoke=0; compose=0
for a in "$@"; do
  case $a in --smoke) smoke=1 ;; --compose) compose=1 ;; *) echo "unknown option $a" >&2; exit 2 ;; esac
done

if [ $smoke = 1 ]; then
PORT=${PORT:-18480}
name="uavtrack-smoke-$$"
"${PODMAN[@]}" run "${LIMITS[@]}" -d --rm --name "$name" -p "127.0.0.1:$PORT:8080" \
  -e UAVTRACK_TOKENS=smoke-token "$TAG" > /dev/null
trap '"${PODMAN[@]}" rm -f "$name" > /dev/null 2>&1 || true' EXIT
url="http://127.0.0.1:$PORT"
for _ in $(seq 100); do curl -sf "$url/readyz" > /dev/null && break; sleep 0.2; done
curl -sf "$url/readyz"; echo
auth=(-H "Authorization: Bearer smoke-token")
curl -sf "${auth[@]}" -X POST "$url/v1/streams" -H 'content-type: application/json' \
  -d '{"id": "smoke"}' > /dev/null
# One 320x256 grey frame (a bright square on a dark sky) through the bundled detector.
python3 -c "import sys; sys.stdout.buffer.write(bytes(200 if 100 <= x < 116 and 80 <= y < 92 else 40 for y in range(256) for x in range(320)))" \
  | curl -sf "${auth[@]}" -X POST "$url/v1/streams/smoke/frames" -H 'content-type: application/octet-stream' \
      -H 'x-frame-format: gray8' -H 'x-frame-width: 320' -H 'x-frame-height: 256' --data-binary @-
echo
echo "build_image: $TAG serves /readyz and a frame" >&2
"${PODMAN[@]}" rm -f "$name" > /dev/null
trap - EXIT
fi

[ $compose = 1 ] || exit 0
"${PODMAN[@]}" build "${LIMITS[@]}" --format docker --network host -f docker/prometheus.Dockerfile \
  --build-arg BASE="$BASE" -t localhost/prometheus-debian:dev . > /dev/null
export UAVTRACK_PORT=${UAVTRACK_PORT:-18481} PROMETHEUS_PORT=${PROMETHEUS_PORT:-19490}
trap 'podman-compose -f docker/compose.offline.yaml down > /dev/null 2>&1 || true' EXIT
podman-compose -f docker/compose.offline.yaml up -d > /dev/null 2>&1
for _ in $(seq 150); do curl -sf "http://127.0.0.1:$UAVTRACK_PORT/readyz" > /dev/null && break; sleep 0.2; done
curl -sf "http://127.0.0.1:$UAVTRACK_PORT/readyz"; echo
query="http://127.0.0.1:$PROMETHEUS_PORT/api/v1/query?query=uavtrack_frames_processed_total"
for _ in $(seq 60); do curl -sf "$query" | grep -q '"stream":"demo"' && break; sleep 1; done
curl -sf "$query"; echo
curl -sf "$query" | grep -q '"stream":"demo"'
echo "build_image: compose up, Prometheus scrapes uavtrack" >&2
