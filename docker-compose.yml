# RoboBrain at scale: the KB on PostgreSQL, Neo4j 5 graph store, MinIO media store, two API
# replicas behind a standard proxy (nginx) and two graph-builder workers (one builds, one
# stands by and takes over).
#
#   cp .env.example .env     # then set the passwords and API keys in .env
#   docker compose up -d --build
#
# The API (through the proxy) listens on http://localhost:8000; presigned media URLs point at http://localhost:9000
# (set S3_PUBLIC_URL when robots reach this host under another name). docs/deploy.md explains
# every service, and tests/test_deploy.py checks this file against the Settings object.
name: robobrain

x-robobrain-env: &robobrain-env
  ROBOBRAIN_ENVIRONMENT: production  # refuses unsafe settings: API keys are required
  ROBOBRAIN_API_KEYS: ${API_KEYS:?set API_KEYS in .env, see .env.example}
  ROBOBRAIN_BUILDER_MODE: external   # the worker service applies the queue, not the API
  ROBOBRAIN_DATA_DIR: /data
  ROBOBRAIN_KB: postgresql://robobrain:${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD in .env, see .env.example}@postgres:5432/robobrain
  ROBOBRAIN_GRAPH: bolt://neo4j:7687/neo4j
  ROBOBRAIN_GRAPH_USER: neo4j
  ROBOBRAIN_GRAPH_PASSWORD: ${NEO4J_PASSWORD:?set NEO4J_PASSWORD in .env, see .env.example}
  ROBOBRAIN_MEDIA: s3://robobrain/media
  ROBOBRAIN_S3_ENDPOINT_URL: http://minio:9000
  ROBOBRAIN_S3_PUBLIC_ENDPOINT_URL: ${S3_PUBLIC_URL:-http://localhost:9000}
  ROBOBRAIN_S3_ACCESS_KEY_ID: ${MINIO_ROOT_USER:-robobrain}
  ROBOBRAIN_S3_SECRET_ACCESS_KEY: ${MINIO_ROOT_PASSWORD:?set MINIO_ROOT_PASSWORD in .env, see .env.example}
  ROBOBRAIN_S3_REGION: us-east-1
  ROBOBRAIN_MEDIA_MAX_BYTES: ${MEDIA_MAX_BYTES:-67108864}

# The API replicas and the workers run the same image. The KB (the single source of truth,
# with the builder's queue and lease) is the PostgreSQL database; the data volume holds what
# stays per host (the RQL definitions and golden-hold books, snapshots), shared here because
# every replica runs on this one host (docs/deploy.md).
x-robobrain: &robobrain
  build: .
  image: robobrain:latest
  restart: unless-stopped
  volumes:
    - robobrain-data:/data
  depends_on:
    postgres:
      condition: service_healthy
    neo4j:
      condition: service_healthy
    minio-init:
      condition: service_completed_successfully

services:
  postgres:
    image: postgres:15-bookworm
    restart: unless-stopped
    environment:
      POSTGRES_USER: robobrain
      POSTGRES_DB: robobrain
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD in .env, see .env.example}
    volumes:
      - postgres-data:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "robobrain", "-d", "robobrain"]
      interval: 5s
      timeout: 5s
      retries: 20
      start_period: 10s

  neo4j:
    image: neo4j:5
    restart: unless-stopped
    environment:
      NEO4J_AUTH: neo4j/${NEO4J_PASSWORD:?set NEO4J_PASSWORD in .env, see .env.example}
      NEO4J_server_memory_heap_initial__size: ${NEO4J_HEAP:-1G}
      NEO4J_server_memory_heap_max__size: ${NEO4J_HEAP:-1G}
      NEO4J_server_memory_pagecache_size: ${NEO4J_PAGECACHE:-1G}
    ports:
      - "127.0.0.1:7474:7474"  # Neo4j Browser, local only
      - "127.0.0.1:7687:7687"  # Bolt, local only (the services reach it as neo4j:7687)
    volumes:
      - neo4j-data:/data
      - neo4j-logs:/logs
    healthcheck:
      test: ["CMD", "cypher-shell", "-u", "neo4j", "-p", "${NEO4J_PASSWORD:?set NEO4J_PASSWORD in .env, see .env.example}", "RETURN 1"]
      interval: 10s
      timeout: 10s
      retries: 20
      start_period: 30s

  minio:
    image: minio/minio:RELEASE.2025-04-22T22-12-26Z
    restart: unless-stopped
    command: ["server", "/data", "--address", ":9000", "--console-address", ":9001"]
    environment:
      MINIO_ROOT_USER: ${MINIO_ROOT_USER:-robobrain}
      MINIO_ROOT_PASSWORD: ${MINIO_ROOT_PASSWORD:?set MINIO_ROOT_PASSWORD in .env, see .env.example}
    ports:
      - "9000:9000"            # S3 API: robots download media through presigned URLs
      - "127.0.0.1:9001:9001"  # MinIO console, local only
    volumes:
      - minio-data:/data
    healthcheck:
      test: ["CMD", "mc", "ready", "local"]
      interval: 5s
      timeout: 5s
      retries: 20
      start_period: 5s

  # One-shot: creates the media bucket (idempotent), then exits 0; the app waits for it.
  minio-init:
    image: minio/mc:RELEASE.2025-04-16T18-13-26Z
    restart: "no"
    depends_on:
      minio:
        condition: service_healthy
    environment:
      MINIO_ROOT_USER: ${MINIO_ROOT_USER:-robobrain}
      MINIO_ROOT_PASSWORD: ${MINIO_ROOT_PASSWORD:?set MINIO_ROOT_PASSWORD in .env, see .env.example}
    entrypoint: ["/bin/sh", "-ec"]
    command:
      - |
        mc alias set local http://minio:9000 "$$MINIO_ROOT_USER" "$$MINIO_ROOT_PASSWORD"
        mc mb --ignore-existing local/robobrain
        mc anonymous set none local/robobrain

  # Two API replicas (compose's own scaling); only the proxy reaches them.
  api:
    <<: *robobrain
    command: ["robobrain", "serve", "--host", "0.0.0.0"]
    deploy:
      replicas: 2
    environment:
      <<: *robobrain-env
      ROBOBRAIN_HOST: 0.0.0.0
      ROBOBRAIN_PORT: "8000"
      FORWARDED_ALLOW_IPS: "*"  # uvicorn: client addresses from the proxy's X-Forwarded-For
    expose:
      - "8000"
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/readyz', timeout=3)"]
      interval: 10s
      timeout: 5s
      retries: 12
      start_period: 300s  # the first start loads WordNet into Neo4j

  # The standard proxy in front of the replicas (deploy/nginx.conf).
  proxy:
    image: nginx:1.27-alpine
    restart: unless-stopped
    volumes:
      - ./deploy/nginx.conf:/etc/nginx/conf.d/default.conf:ro
    ports:
      - "8000:8000"
    depends_on:
      api:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "wget", "-q", "-O", "/dev/null", "http://127.0.0.1:8000/readyz"]
      interval: 10s
      timeout: 5s
      retries: 6

  # The graph builders: one holds the KB's builder lease and applies queued feeds to Neo4j;
  # the other waits (--wait) and takes over when the first stops or dies.
  worker:
    <<: *robobrain
    command: ["robobrain", "worker", "--forever", "--wait"]
    deploy:
      replicas: 2
    environment:
      <<: *robobrain-env

volumes:
  postgres-data:
  neo4j-data:
  neo4j-logs:
  minio-data:
  robobrain-data:
