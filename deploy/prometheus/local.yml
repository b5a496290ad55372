# Prometheus for `amprl cluster up` on one machine. Each local cluster writes its roles' metrics
# addresses (free ports) to RUN/prometheus_targets.json and refreshes it as actors come and go;
# put that file (or a link to it) in targets/ next to this config:
#   ln -s "$PWD/runs/my-run/prometheus_targets.json" deploy/prometheus/targets/my-run.json
#   prometheus --config.file=deploy/prometheus/local.yml
global:
  scrape_interval: 2s
  evaluation_interval: 5s
rule_files:
  - rules/amprl.rules.yml
scrape_configs:
  - job_name: amprl
    file_sd_configs:
      - files: ["targets/*.json"]
        refresh_interval: 5s
