# uavtrack + Prometheus + Grafana (dashboard provisioned). From the repository root:
#   docker compose -f docker/compose.yaml up --build
# Then: the web page at http://localhost:8080/, Prometheus at :9090, Grafana at :3000 (admin/admin).
name: uavtrack
services:
  uavtrack:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    # --demo loops a generated clip so the dashboard has data; drop it for real cameras.
    # Inside the container the service must bind 0.0.0.0; without tokens it then refuses to
    # start unless told it may: here the port is published on the host's loopback only. Set
    # UAVTRACK_TOKENS (and drop the opt-in) before publishing it anywhere else.
    command: ["serve", "--bind", "0.0.0.0:8080", "--demo", "--demo-dir", "/tmp/demo",
              "--set", "server.auth.allow_public_bind_without_tokens=true",
              # Prometheus scrapes it by its service name (with auth off, only IPs, localhost
              # and these names are answered: docs/security.md).
              "--set", "server.allowed_hosts=[\"uavtrack\"]",
              "--set", "server.state_dir=\"/var/lib/uavtrack/state\""]
    environment:
      RUST_LOG: info
      # UAVTRACK_TOKENS: "change-me"
    ports:
      - "127.0.0.1:8080:8080"
    restart: unless-stopped
  prometheus:
    image: prom/prometheus:v3.4.1
    command: ["--config.file=/etc/prometheus/prometheus.yml", "--storage.tsdb.retention.time=7d"]
    volumes:
      - ./prometheus.yml:/etc/prometheus/prometheus.yml:ro
    ports:
      - "9090:9090"
    depends_on: [uavtrack]
  grafana:
    image: grafana/grafana:12.0.2
    environment:
      GF_AUTH_ANONYMOUS_ENABLED: "true"
      GF_AUTH_ANONYMOUS_ORG_ROLE: Viewer
    volumes:
      - ./grafana/provisioning:/etc/grafana/provisioning:ro
      - ./grafana/dashboards:/var/lib/grafana/dashboards:ro
    ports:
      - "3000:3000"
    depends_on: [prometheus]
