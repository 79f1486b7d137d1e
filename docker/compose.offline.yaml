# uavtrack + Prometheus from images built here (docker/build_image.sh --compose), for machines
# without registry access; docker/compose.yaml is the full stack with Grafana.
#   CONTAINERS_CONF=docker/containers.conf podman-compose -f docker/compose.offline.yaml up -d
name: uavtrack-offline
services:
  uavtrack:
    image: localhost/uavtrack:dev
    # Inside the container the service binds 0.0.0.0; the port is published on loopback only.
    command: ["serve", "--bind", "0.0.0.0:8080", "--demo", "--demo-dir", "/tmp/demo",
              "--set", "server.auth.allow_public_bind_without_tokens=true",
              # Prometheus scrapes it by its service name (with auth off, only IPs, localhost
              # and these names are answered: docs/security.md).
              "--set", "server.allowed_hosts=[\"uavtrack\"]",
              "--set", "server.state_dir=\"/var/lib/uavtrack/state\""]
    ulimits:
      nofile: {soft: 20000, hard: 20000}
      nproc: {soft: 32768, hard: 32768}
    ports:
      - "127.0.0.1:${UAVTRACK_PORT:-18481}:8080"
  prometheus:
    image: localhost/prometheus-debian:dev
    command: ["--config.file=/etc/prometheus/prometheus.yml", "--storage.tsdb.path=/prometheus"]
    volumes:
      - ./prometheus.yml:/etc/prometheus/prometheus.yml:ro
    ulimits:
      nofile: {soft: 20000, hard: 20000}
      nproc: {soft: 32768, hard: 32768}
    ports:
      - "127.0.0.1:${PROMETHEUS_PORT:-19490}:9090"
    depends_on: [uavtrack]
