# docker compose -f deploy/compose.yaml up
# First create deploy/tokens.txt ("token name" per line) readable by the image's
# user (uid 10001), e.g. chmod 0644: the daemon listens beyond loopback here and
# refuses to start without tokens.
services:
  varimesh:
    build:
      context: ..
      dockerfile: deploy/Dockerfile
    ports:
      - "127.0.0.1:8080:8080"
    environment:
      VARIMESH_TOKENS_FILE: /run/secrets/varimesh_tokens
      VARIMESH_WORKERS: "2"
      VARIMESH_JOB_TIME_LIMIT: "3600"
    command: ["--drain-seconds", "30", "--max-queue", "1000"]
    volumes:
      - varimesh-data:/var/lib/varimesh
    secrets:
      - varimesh_tokens
    stop_grace_period: 40s
secrets:
  varimesh_tokens:
    file: ./tokens.txt
volumes:
  varimesh-data:
