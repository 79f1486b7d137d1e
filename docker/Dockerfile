# uavtrack service image. Build from the repository root:
#   docker build -f docker/Dockerfile -t uavtrack .
# Stage 1 builds the release binary; stage 2 fetches the ONNX Runtime shared library (from the
# PyPI wheel, which ships it); stage 3 is a slim runtime with ffmpeg and that library.

FROM rust:1-bookworm AS build
WORKDIR /src
COPY Cargo.toml Cargo.lock ./
COPY src ./src
COPY config ./config
COPY api ./api
# Cargo reads every target the manifest declares, benches and the load-generator example too.
COPY benches ./benches
COPY benchmarks/service_bench.rs ./benchmarks/
RUN cargo build --release --locked && strip target/release/uavtrack

FROM python:3.12-slim-bookworm AS onnxruntime
# The version the project is tested with (scripts/setup.sh); ort's api-31 needs >= 1.31.
ARG ORT_VERSION=1.32.0
RUN pip download --no-deps --only-binary=:all: --dest /wheel "onnxruntime==${ORT_VERSION}" \
 && python -c "import glob, zipfile; z = zipfile.ZipFile(glob.glob('/wheel/*.whl')[0]); [z.extract(n, '/ort') for n in z.namelist() if '/capi/libonnxruntime.so' in n]" \
 && mkdir -p /out && cp /ort/onnxruntime/capi/libonnxruntime.so* /out/

FROM debian:bookworm-slim
RUN apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends ffmpeg ca-certificates \
 && rm -rf /var/lib/apt/lists/* \
 && useradd --system --uid 10001 --home /var/lib/uavtrack --create-home uavtrack
COPY --from=onnxruntime /out/ /usr/local/lib/
RUN ldconfig
ENV ORT_DYLIB_PATH=/usr/local/lib/libonnxruntime.so
COPY --from=build /src/target/release/uavtrack /usr/local/bin/uavtrack
COPY models /opt/uavtrack/models
USER uavtrack
WORKDIR /var/lib/uavtrack
EXPOSE 8080
# Tokens: set UAVTRACK_TOKENS (comma-separated) to require bearer auth on /v1. The service binds
# 0.0.0.0 in the container and refuses to start there without tokens (docs/security.md), unless
# run with --set server.auth.allow_public_bind_without_tokens=true.
ENTRYPOINT ["uavtrack"]
# The bundled models (the default detector uavdet_ir) live in /opt/uavtrack/models; streams are
# saved in /var/lib/uavtrack/state (mount a volume there to keep them across containers).
CMD ["serve", "--bind", "0.0.0.0:8080", "--set", "onnx.models_dir=\"/opt/uavtrack/models\"", \
     "--set", "server.state_dir=\"/var/lib/uavtrack/state\""]
HEALTHCHECK --interval=10s --timeout=3s CMD ["/bin/sh", "-c", "exec 3<>/dev/tcp/127.0.0.1/8080 && printf 'GET /healthz HTTP/1.0\\r\\n\\r\\n' >&3 && grep -q ok <&3"]
