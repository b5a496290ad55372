# Prometheus for the docker compose cluster (docker-compose.yml mounts this file and rules/).
# Every amprl role serves /metrics on port 9100 (AMPRL_METRICS_PORT). Actors are scaled with
# `docker compose up --scale actor=N`, so they are found through the compose DNS name `actor`,
# which resolves to every actor container.
global:
  scrape_interval: 5s
  evaluation_interval: 15s
rule_files:
  - rules/amprl.rules.yml
scrape_configs:
  - job_name: amprl
    static_configs:
      - targets: ["replay:9100", "learner:9100", "discriminator:9100"]
  - job_name: amprl-actors
    dns_sd_configs:
      - names: ["actor"]
        type: A
        port: 9100
        refresh_interval: 15s
