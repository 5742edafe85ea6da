# The cgps stack on one host: a coordinator, N workers, Jaeger (traces), Prometheus (metrics)
# and Grafana (dashboards). See deploy/README.md.
#
#   export CGPS_AUTH_TOKEN="$(openssl rand -hex 32)"
#   docker compose -f deploy/compose.yaml up -d --build --scale worker=4
#
# Only loopback ports are published: the coordinator's gRPC port (for `cgps submit` from the
# host) and the three UIs. The bearer token guards every cgps call.
#
# Each cgps command line is a one-line list, so tests/tests/deploy_entrypoint.rs can run the
# very same commands against real processes.

name: cgps

services:
  coordinator:
    image: cgps:local
    build:
      context: ..
      dockerfile: deploy/Dockerfile
    command: ["coordinator", "--listen", "0.0.0.0:50051", "--metrics-listen", "0.0.0.0:9100", "--data-dir", "/var/lib/cgps"]
    init: true
    environment:
      CGPS_AUTH_TOKEN: "${CGPS_AUTH_TOKEN:?export CGPS_AUTH_TOKEN first, see deploy/README.md}"
      CGPS_LOG_FORMAT: "json"
      RUST_LOG: "${RUST_LOG:-info}"
      OTEL_EXPORTER_OTLP_ENDPOINT: "http://jaeger:4317"
      OTEL_SERVICE_NAME: "cgps-coordinator"
    volumes:
      - cgps-data:/var/lib/cgps
    ports:
      - "127.0.0.1:50051:50051"
    healthcheck:
      test: ["CMD", "cgps", "health", "127.0.0.1:50051"]
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 10s
    depends_on:
      jaeger:
        condition: service_healthy
    restart: unless-stopped

  # Scale with `--scale worker=N`. No container name and no host ports, so replicas never clash;
  # each worker advertises http://<container hostname>:50052, which Docker's DNS resolves on the
  # project network (the contract's default for --advertise).
  worker:
    image: cgps:local
    build:
      context: ..
      dockerfile: deploy/Dockerfile
    command: ["worker", "--coordinator", "http://coordinator:50051", "--listen", "0.0.0.0:50052", "--metrics-listen", "0.0.0.0:9101"]
    init: true
    # SIGTERM drains a worker for up to 60 s (--drain-timeout) before it exits.
    stop_grace_period: 75s
    environment:
      CGPS_AUTH_TOKEN: "${CGPS_AUTH_TOKEN:?export CGPS_AUTH_TOKEN first, see deploy/README.md}"
      CGPS_LOG_FORMAT: "json"
      RUST_LOG: "${RUST_LOG:-info}"
      OTEL_EXPORTER_OTLP_ENDPOINT: "http://jaeger:4317"
      OTEL_SERVICE_NAME: "cgps-worker"
    healthcheck:
      test: ["CMD", "cgps", "health", "127.0.0.1:50052"]
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 10s
    depends_on:
      coordinator:
        condition: service_healthy
      jaeger:
        condition: service_healthy
    restart: unless-stopped

  # A one-off client, started on demand only:
  #   docker compose -f deploy/compose.yaml run --rm submit
  # submits deploy/k8s/components/submit-example/run.toml (the small run the Kubernetes example
  # Job submits too) and streams its events until the run ends.
  submit:
    image: cgps:local
    build:
      context: ..
      dockerfile: deploy/Dockerfile
    profiles: ["submit"]
    command: ["submit", "/etc/cgps/run.toml", "--coordinator", "http://coordinator:50051", "--wait"]
    init: true
    environment:
      CGPS_AUTH_TOKEN: "${CGPS_AUTH_TOKEN:?export CGPS_AUTH_TOKEN first, see deploy/README.md}"
      RUST_LOG: "${RUST_LOG:-info}"
    volumes:
      - ./k8s/components/submit-example/run.toml:/etc/cgps/run.toml:ro
    healthcheck:
      disable: true
    depends_on:
      coordinator:
        condition: service_healthy
      worker:
        condition: service_healthy

  jaeger:
    image: jaegertracing/jaeger:2.10.0
    ports:
      - "127.0.0.1:16686:16686"
      - "127.0.0.1:4317:4317"
    healthcheck:
      test: ["CMD", "wget", "-q", "-O", "/dev/null", "http://127.0.0.1:13133/status"]
      interval: 10s
      timeout: 5s
      retries: 5
      start_period: 10s
    restart: unless-stopped

  prometheus:
    image: prom/prometheus:v3.5.0
    command: ["--config.file=/etc/prometheus/prometheus.yml", "--storage.tsdb.path=/prometheus", "--storage.tsdb.retention.time=7d"]
    volumes:
      - ./prometheus/prometheus.yml:/etc/prometheus/prometheus.yml:ro
      - prometheus-data:/prometheus
    ports:
      - "127.0.0.1:9090:9090"
    healthcheck:
      test: ["CMD", "wget", "-q", "-O", "/dev/null", "http://127.0.0.1:9090/-/ready"]
      interval: 10s
      timeout: 5s
      retries: 5
      start_period: 10s
    depends_on:
      coordinator:
        condition: service_healthy
    restart: unless-stopped

  grafana:
    image: grafana/grafana:12.3.1
    environment:
      GF_SECURITY_ADMIN_PASSWORD: "${GRAFANA_ADMIN_PASSWORD:-admin}"
      GF_AUTH_ANONYMOUS_ENABLED: "true"
      GF_AUTH_ANONYMOUS_ORG_ROLE: "Viewer"
      GF_DASHBOARDS_DEFAULT_HOME_DASHBOARD_PATH: "/etc/grafana/dashboards/cgps.json"
    volumes:
      - ./grafana/provisioning:/etc/grafana/provisioning:ro
      - ./grafana/dashboards:/etc/grafana/dashboards:ro
      - grafana-data:/var/lib/grafana
    ports:
      - "127.0.0.1:3000:3000"
    healthcheck:
      test: ["CMD", "wget", "-q", "-O", "/dev/null", "http://127.0.0.1:3000/api/health"]
      interval: 10s
      timeout: 5s
      retries: 5
      start_period: 20s
    depends_on:
      prometheus:
        condition: service_healthy
      jaeger:
        condition: service_healthy
    restart: unless-stopped

volumes:
  cgps-data:
  prometheus-data:
  grafana-data:
