#!/usr/bin/env bash
# Stops the stack deploy/up.sh started; extra arguments go to `docker-compose down` (-v also removes the
# recordings volume).
set -euo pipefail
cd "$(dirname "$0")/.."
compose="docker-compose"
command -v docker-compose >/dev/null 2>&1 || compose="docker compose"
$compose -p "${COMANIP_PROJECT:-comanip}" -f deploy/compose.yaml down "$@"
