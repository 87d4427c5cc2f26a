# FDT Navigator deployment (docs/operations.md).
#   docker compose up -d                          single node: the service on SQLite (named volume)
#   docker compose --profile demo up sim          + the simulator: trains, evaluates, writes ./demo-output
#   docker compose --profile cluster up -d lb     PostgreSQL, two replicas, HAProxy on :8080
# Settings come from the environment (or an .env file beside this one); see docs/operations.md.

name: fdt-navigator

# Every service setting (service/settings.py) the host may set; a key without a value is passed
# through from the host environment when set there and left to the service default otherwise.
# One set but empty (an .env line "FDT_MAX_BATCH=") is passed as "", which the settings take for
# unset (service/settings.py, env_ignore_empty), so it means the default too (FDT_DATABASE_URL,
# which alone is refused empty, is set below).
x-fdt-settings: &fdt-settings
  FDT_TOKENS:
  FDT_PUBLIC_READ:
  FDT_MAX_BATCH:
  FDT_MAX_BODY_BYTES:
  FDT_DECISION_RETENTION:
  FDT_MAX_ROBOTS:
  FDT_DECISION_FLUSH_INTERVAL:
  FDT_SNAPSHOT_EVERY:
  FDT_SYNC_INTERVAL:
  FDT_SYNC_LISTEN:
  FDT_VERIFY_ON_START:
  FDT_HISTORY_CACHE_SIZE:
  FDT_SQLITE_BUSY_TIMEOUT_MS:
  FDT_PG_IDLE_IN_TRANSACTION_TIMEOUT_MS:
  FDT_PG_KEEPALIVES_IDLE:
  FDT_PG_CONNECT_TIMEOUT:
  FDT_SQLITE_SYNCHRONOUS:
  FDT_DEFAULT_KB_MODE:
  FDT_LOG_LEVEL:
  FDT_AUTO_MIGRATE:
  FDT_WORKERS: ${FDT_WORKERS:-1}
  FDT_METRICS_DIR:
  FDT_ROOT_PATH:

x-api-common: &api-common
  build:
    context: .
    target: service
  image: fdt-navigator:${FDT_IMAGE_TAG:-local}
  restart: unless-stopped
  stop_grace_period: 20s
  healthcheck:
    test: ["CMD", "python", "/app/deploy/healthcheck.py", "/ready"]
    interval: 10s
    timeout: 5s
    retries: 3
    start_period: 30s

# The password stays out of the URL (where it would need URL-encoding, and the server would be
# given the encoded text): libpq, under psycopg, reads it from PGPASSWORD as it is.
x-cluster-database: &cluster-database
  FDT_DATABASE_URL: postgresql+psycopg://fdt@postgres:5432/fdt
  PGPASSWORD: ${FDT_PG_PASSWORD:-fdt}

x-api-replica: &api-replica
  <<: *api-common
  profiles: [cluster]
  environment:
    <<: [*fdt-settings, *cluster-database]
  depends_on:
    migrate:
      condition: service_completed_successfully

services:
  api:
    <<: *api-common
    environment:
      <<: *fdt-settings
      FDT_DATABASE_URL: sqlite:////data/fdt.sqlite3
    volumes:
      - fdt-data:/data
    ports:
      - "${FDT_BIND:-127.0.0.1}:${FDT_API_PORT:-8000}:8000"

  sim:
    profiles: [demo]
    build:
      context: .
      target: sim
    image: fdt-navigator-sim:${FDT_IMAGE_TAG:-local}
    # The report folder is a bind mount: run as its owner (FDT_UID=$(id -u) FDT_GID=$(id -g)).
    user: "${FDT_UID:-10001}:${FDT_GID:-10001}"
    init: true
    command: ["python", "-m", "sim_client", "demo", "--url", "http://api:8000", "--output", "/report"]
    environment:
      # A token with the admin scope when api has FDT_TOKENS (the demo reads it without --token).
      FDT_DEMO_TOKEN:
    volumes:
      - ./demo-output:/report
    depends_on:
      api:
        condition: service_healthy

  postgres:
    profiles: [cluster]
    image: postgres:16-alpine
    restart: unless-stopped
    environment:
      POSTGRES_USER: fdt
      POSTGRES_PASSWORD: ${FDT_PG_PASSWORD:-fdt}
      POSTGRES_DB: fdt
    volumes:
      - fdt-pg:/var/lib/postgresql/data
    healthcheck:
      # -h 127.0.0.1: over TCP, as the replicas connect; the image's first-run init server
      # listens on the socket only, and a socket check passes during it
      test: ["CMD-SHELL", "pg_isready -h 127.0.0.1 -U fdt -d fdt"]
      interval: 5s
      timeout: 3s
      retries: 10
      start_period: 10s

  # Runs the migrations once before the replicas start, so that they never race to do it.
  # -x newer=leave, as the entrypoint and `make serve`: a schema a later release already migrated
  # (a rolling upgrade, an image tag set back) is left as it is with one warning, exit 0, and the
  # replicas, which serve it, start; without it Alembic failed ("Can't locate revision", exit
  # 255) and kept them from starting at all (docs/operations.md, "Upgrades and migrations").
  migrate:
    <<: *api-common
    profiles: [cluster]
    restart: "no"
    command: ["alembic", "-x", "newer=leave", "upgrade", "head"]
    # the settings too: Alembic connects with the service's engine (FDT_PG_CONNECT_TIMEOUT,
    # FDT_PG_KEEPALIVES_IDLE, FDT_LOG_LEVEL …), and a setting the replicas would refuse stops it
    environment:
      <<: [*fdt-settings, *cluster-database]
    healthcheck:
      disable: true
    depends_on:
      postgres:
        condition: service_healthy

  api-1:
    <<: *api-replica

  api-2:
    <<: *api-replica

  lb:
    profiles: [cluster]
    image: haproxy:3.0-alpine
    restart: unless-stopped
    volumes:
      - ./deploy/haproxy.cfg:/usr/local/etc/haproxy/haproxy.cfg:ro
    ports:
      - "${FDT_BIND:-127.0.0.1}:${FDT_LB_PORT:-8080}:8080"
    # started, not healthy: HAProxy itself keeps a replica that is not ready out of rotation, and
    # waiting for both to be healthy kept the balancer down when only one of them failed
    depends_on:
      api-1:
        condition: service_started
      api-2:
        condition: service_started

volumes:
  fdt-data:
  fdt-pg:
