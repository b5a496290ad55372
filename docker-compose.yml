# A local amprl cluster: `docker compose up` trains the default task (style, builtin:walk) with one
# image for every role (deploy/docker/Dockerfile). More actors: `docker compose up --scale actor=8`.
# Dashboard: http://localhost:3000 (Grafana, provisioned), metrics: http://localhost:9090 (Prometheus).
# The run folder lives in the `runs` volume (/runs/compose); the token comes from deploy/compose/amprl.env.
# tests/integration/test_deploy.py runs every amprl service's command and environment below as a
# local process, so this file cannot drift from the CLI.

x-amprl: &amprl
  image: amprl:latest
  build:
    context: .
    dockerfile: deploy/docker/Dockerfile
  env_file:
    - deploy/compose/amprl.env
  restart: unless-stopped

x-env: &env
  AMPRL_REDIS_URL: redis://redis:6379/0
  AMPRL_RUN_ID: compose
  AMPRL_HOST: 0.0.0.0
  AMPRL_METRICS_PORT: "9100"

services:
  redis:
    image: redis:7.2-alpine
    command: ["redis-server", "--save", "", "--appendonly", "no"]
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 2s
      timeout: 2s
      retries: 30

  learner:
    <<: *amprl
    command: ["learner", "--out", "/runs/compose", "--resume-existing"]
    environment:
      <<: *env
      AMPRL_PORT: "50052"
      AMPRL_REPLAY_ADDRESS: replay:50051
    volumes:
      - runs:/runs
    depends_on:
      redis:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "amprl", "health", "127.0.0.1:50052"]
      interval: 5s
      timeout: 4s
      retries: 30
      start_period: 60s

  replay:
    <<: *amprl
    command: ["replay"]
    environment:
      <<: *env
      AMPRL_PORT: "50051"
    depends_on:
      learner:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "amprl", "health", "127.0.0.1:50051"]
      interval: 5s
      timeout: 4s
      retries: 30
      start_period: 30s

  discriminator:
    <<: *amprl
    command: ["discriminator"]
    environment:
      <<: *env
      AMPRL_PORT: "50053"
      AMPRL_REPLAY_ADDRESS: replay:50051
    volumes:
      - runs:/runs
    depends_on:
      replay:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "amprl", "health", "127.0.0.1:50053"]
      interval: 5s
      timeout: 4s
      retries: 30
      start_period: 30s

  actor:
    <<: *amprl
    command: ["actor"]
    environment:
      <<: *env
      AMPRL_REPLAY_ADDRESS: replay:50051
    depends_on:
      replay:
        condition: service_healthy

  prometheus:
    image: prom/prometheus:v2.53.0
    command: ["--config.file=/etc/prometheus/prometheus.yml", "--storage.tsdb.path=/prometheus"]
    volumes:
      - ./deploy/prometheus:/etc/prometheus:ro
    ports:
      - "9090:9090"
    depends_on:
      - learner
    healthcheck:
      test: ["CMD", "wget", "-q", "-O", "-", "http://127.0.0.1:9090/-/ready"]
      interval: 5s
      retries: 30

  grafana:
    image: grafana/grafana:11.1.0
    environment:
      GF_AUTH_ANONYMOUS_ENABLED: "true"
      GF_AUTH_ANONYMOUS_ORG_ROLE: Viewer
      GF_DASHBOARDS_DEFAULT_HOME_DASHBOARD_PATH: /var/lib/grafana/dashboards/amprl.json
    volumes:
      - ./deploy/grafana/provisioning:/etc/grafana/provisioning:ro
      - ./deploy/grafana/dashboards:/var/lib/grafana/dashboards:ro
    ports:
      - "3000:3000"
    depends_on:
      prometheus:
        condition: service_healthy

volumes:
  runs: {}
