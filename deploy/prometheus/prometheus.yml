# Prometheus for the compose stack: scrapes the coordinator and every worker replica.
global:
  scrape_interval: 5s
  evaluation_interval: 15s

scrape_configs:
  - job_name: cgps-coordinator
    static_configs:
      - targets: ["coordinator:9100"]

  # `docker compose --scale worker=N` puts N containers behind the DNS name `worker`; an A-record
  # lookup returns every replica, so scaling up or down needs no config change.
  - job_name: cgps-worker
    dns_sd_configs:
      - names: ["worker"]
        type: A
        port: 9101
        refresh_interval: 10s
