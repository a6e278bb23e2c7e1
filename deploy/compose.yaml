# Prefect server + Postgres + one CPU and one GPU worker for rigor, sharing one artifact store volume.
#   docker compose -f deploy/compose.yaml up -d --build
#   docker compose -f deploy/compose.yaml --profile setup run --rm deployer   # pools + deployments
# UI and API: http://localhost:4200 (PREFECT_API_URL=http://localhost:4200/api for clients on the host).
name: rigor

x-rigor-env: &rigor-env
  PREFECT_API_URL: http://server:4200/api
  DO_NOT_TRACK: "1"
  PREFECT_LOGGING_EXTRA_LOGGERS: rigor
  RIGOR_SRC: /opt/rigor
  MPLBACKEND: Agg

services:
  postgres:
    image: postgres:16-alpine
    environment:
      POSTGRES_USER: prefect
      POSTGRES_PASSWORD: prefect        # change for anything reachable from outside this host
      POSTGRES_DB: prefect
    volumes: [pgdata:/var/lib/postgresql/data]
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U prefect -d prefect"]
      interval: 5s
      timeout: 5s
      retries: 20
    restart: unless-stopped

  server:
    image: prefecthq/prefect:3.9.4-python3.11
    command: prefect server start --host 0.0.0.0 --port 4200
    environment:
      PREFECT_API_DATABASE_CONNECTION_URL: postgresql+asyncpg://prefect:prefect@postgres:5432/prefect
      PREFECT_SERVER_ANALYTICS_ENABLED: "false"
      DO_NOT_TRACK: "1"
      # task-run events inserted in batches, not one transaction each (flows/settings.py, docs/deployment.md)
      PREFECT_SERVER_SERVICES_TASK_RUN_RECORDER_BATCH_SIZE: "200"
      PREFECT_SERVER_SERVICES_TASK_RUN_RECORDER_READ_BATCH_SIZE: "200"
      PREFECT_SERVER_SERVICES_TASK_RUN_RECORDER_FLUSH_INTERVAL: "1"
    ports: ["4200:4200"]
    depends_on:
      postgres: {condition: service_healthy}
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:4200/api/health')"]
      interval: 5s
      timeout: 5s
      retries: 30
    restart: unless-stopped

  worker-cpu:
    build: {context: .., dockerfile: Dockerfile, args: {TORCH_VARIANT: cpu}}
    image: rigor:cpu
    command: prefect worker start --pool rigor-cpu --type process --limit 2
    environment: *rigor-env
    volumes: [rigor-data:/data]
    depends_on:
      server: {condition: service_healthy}
    restart: unless-stopped

  worker-gpu:
    build: {context: .., dockerfile: Dockerfile, args: {TORCH_VARIANT: cu128}}
    image: rigor:gpu
    command: prefect worker start --pool rigor-gpu --type process --limit 1
    environment:
      <<: *rigor-env
      NVIDIA_VISIBLE_DEVICES: all
    volumes: [rigor-data:/data, "${RIGOR_WEIGHTS:-./weights}:/weights:ro"]
    deploy:
      resources:
        reservations:
          devices:
            - driver: nvidia
              count: 1
              capabilities: [gpu]
    depends_on:
      server: {condition: service_healthy}
    restart: unless-stopped

  deployer:  # one-off: create the pools and register deploy/prefect.yaml
    image: rigor:cpu
    profiles: [setup]
    working_dir: /opt/rigor
    environment: *rigor-env
    entrypoint: ["sh", "-c"]
    command:
      - >-
        prefect work-pool create rigor-cpu --type process --overwrite &&
        prefect work-pool create rigor-gpu --type process --overwrite &&
        prefect --no-prompt deploy --all --prefect-file deploy/prefect.yaml
    depends_on:
      server: {condition: service_healthy}

volumes:
  pgdata:
  rigor-data:   # /data: drop/ (incoming captures), runs/ (outputs), store/ (artifact store)
