# Local stack: the service, Prometheus scraping /metrics, Grafana with the keygrasp dashboard.
#   KEYGRASP_ADMIN_TOKEN=$(openssl rand -hex 24) docker compose -f deploy/compose.yaml up --build
# gRPC on :50051, REST + dashboard on :8080, Prometheus on :9090, Grafana on :3000 (admin/admin).
services:
  keygrasp:
    build:
      context: ..
      dockerfile: Dockerfile
    image: keygrasp:latest
    ports: ["50051:50051", "8080:8080"]
    environment:
      KEYGRASP_ADMIN_TOKEN: ${KEYGRASP_ADMIN_TOKEN:-}
      KEYGRASP_LOG_FORMAT: json
    volumes:
      # Named volume: uploaded exemplars and retrained models survive restarts. Docker seeds
      # it from the image's models/ on first use.
      - models:/srv/keygrasp/models
    stop_grace_period: 30s
  prometheus:
    image: prom/prometheus:v2.53.0
    volumes:
      - ./prometheus/prometheus.yml:/etc/prometheus/prometheus.yml:ro
    ports: ["9090:9090"]
  grafana:
    image: grafana/grafana:11.1.0
    environment:
      GF_SECURITY_ADMIN_PASSWORD: admin
    volumes:
      - ./grafana/provisioning:/etc/grafana/provisioning:ro
      - ./grafana/dashboards:/var/lib/grafana/dashboards:ro
    ports: ["3000:3000"]
    depends_on: [prometheus]
volumes:
  models: {}
