# uavtrack service image. Build from the repository root:
#   docker build -f docker/Dockerfile -t uavtrack .
# Stage "build" compiles the release binary; stage "onnxruntime" fetches the ONNX Runtime shared
# library (from the PyPI wheel, which ships it); the last stage is a slim runtime with ffmpeg
# and both. Offline, or without those base images (docker/build_image.sh does this with podman):
#   --build-arg ARTIFACTS=host      the binary and library staged on the host in target/docker/
#   --build-arg BASE=IMAGE          any Debian bookworm image as the runtime's base
ARG BASE=debian:bookworm-slim
ARG RUST_IMAGE=rust:1-bookworm
ARG PYTHON_IMAGE=python:3.12-slim-bookworm
ARG ARTIFACTS=compiled

FROM ${RUST_IMAGE} AS build
WORKDIR /src
COPY Cargo.toml Cargo.lock ./
COPY src ./src
COPY config ./config
COPY api ./api
# Cargo reads every target the manifest declares, benches and the load-generator example too.
COPY benches ./benches
COPY benchmarks/service_bench.rs ./benchmarks/
RUN cargo build --release --locked && strip target/release/uavtrack

FROM ${PYTHON_IMAGE} AS onnxruntime
# The version the project is tested with (scripts/setup.sh); ort's api-31 needs >= 1.31.
ARG ORT_VERSION=1.32.0
RUN pip download --no-deps --only-binary=:all: --dest /wheel "onnxruntime==${ORT_VERSION}" \
 && python -c "import glob, zipfile; z = zipfile.ZipFile(glob.glob('/wheel/*.whl')[0]); [z.extract(n, '/ort') for n in z.namelist() if '/capi/libonnxruntime.so' in n]" \
 && mkdir -p /out && cp /ort/onnxruntime/capi/libonnxruntime.so* /out/

# What the runtime gets: built above ("compiled"), or staged on the host ("host": the stripped
# release binary and the wheel's library in target/docker/, see docker/build_image.sh).
FROM scratch AS compiled
COPY --from=build /src/target/release/uavtrack /out/bin/uavtrack
COPY --from=onnxruntime /out/ /out/lib/
FROM scratch AS host
COPY target/docker/uavtrack /out/bin/uavtrack
COPY target/docker/lib/ /out/lib/
FROM ${ARTIFACTS} AS artifacts

FROM ${BASE}
RUN apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends ffmpeg ca-certificates \
 && rm -rf /var/lib/apt/lists/* \
 && useradd --system --uid 10001 --home /var/lib/uavtrack --create-home uavtrack
COPY --from=artifacts /out/lib/ /usr/local/lib/
# The wheel ships libonnxruntime.so.VERSION only: the name ORT_DYLIB_PATH gives points at it.
RUN for f in /usr/local/lib/libonnxruntime.so.*.*; do ln -sf "$f" /usr/local/lib/libonnxruntime.so; done \
 && ldconfig
ENV ORT_DYLIB_PATH=/usr/local/lib/libonnxruntime.so
COPY --from=artifacts /out/bin/uavtrack /usr/local/bin/uavtrack
COPY models /opt/uavtrack/models
USER uavtrack
# The default onnx.models_dir ("models") is /opt/uavtrack/models from here, whatever command runs.
WORKDIR /opt/uavtrack
EXPOSE 8080
# Tokens: set UAVTRACK_TOKENS (comma-separated) to require bearer auth on /v1. The service binds
# 0.0.0.0 in the container and refuses to start there without tokens (docs/security.md), unless
# run with --set server.auth.allow_public_bind_without_tokens=true.
ENTRYPOINT ["uavtrack"]
# Streams are saved in /var/lib/uavtrack/state (mount a volume there to keep them across
# containers).
CMD ["serve", "--bind", "0.0.0.0:8080", "--set", "server.state_dir=\"/var/lib/uavtrack/state\""]
HEALTHCHECK --interval=10s --timeout=3s CMD ["/bin/sh", "-c", "exec 3<>/dev/tcp/127.0.0.1/8080 && printf 'GET /healthz HTTP/1.0\\r\\n\\r\\n' >&3 && grep -q ok <&3"]
