#!/usr/bin/env bash
# Builds and starts the comanip stack in one command: the release binary (when missing), the local Debian base
# and the image (deploy/build.sh), the cell's certificates (deploy/certs.sh, kept in deploy/certs/), then
# `docker-compose up -d` of deploy/compose.yaml. Extra arguments go to `up` (e.g. `--profile dashboard` is
# given as COMPOSE_PROFILES=dashboard deploy/up.sh). Stop it with deploy/down.sh.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
deploy/build.sh
deploy/certs.sh
compose="docker-compose"
command -v docker-compose >/dev/null 2>&1 || compose="docker compose"
$compose -p "${COMANIP_PROJECT:-comanip}" -f deploy/compose.yaml up -d "$@"
$compose -p "${COMANIP_PROJECT:-comanip}" -f deploy/compose.yaml ps
cat <<MSG

The cell is up. Watch it:
  docker-compose -p ${COMANIP_PROJECT:-comanip} -f deploy/compose.yaml logs -f sim driver
  docker run --rm --network ${COMANIP_PROJECT:-comanip}_cell -v \$PWD/deploy/certs/recorder:/certs:ro ${COMANIP_IMAGE:-comanip:local} echo driver/status -n 3
Stop it: deploy/down.sh (the recordings volume stays; deploy/down.sh -v removes it).
MSG
