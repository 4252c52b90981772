#!/usr/bin/env bash
# Checks comanip's output files with independent readers from PyPI, in a private virtualenv:
# MCAP logs with `mcap` + `mcap-ros2-support`, Rerun recordings with `rerun rrd verify`.
# Run by scripts/test.sh after the release build; each check adds itself below when its tool exists.
set -euo pipefail
cd "$(dirname "$0")/.."
checks=(scripts/checks/*.sh)
[ -e "${checks[0]}" ] || { echo "python checks: none yet"; exit 0; }
VENV="${COMANIP_VENV:-${CARGO_TARGET_DIR:-$PWD/target}/pyenv}"
if [ ! -x "$VENV/bin/python" ]; then
    python3 -m venv "$VENV" 2>/dev/null || { python3 -m pip install -q virtualenv && python3 -m virtualenv -q "$VENV"; }
fi
export VENV
for check in "${checks[@]}"; do
    echo "-- $check"
    bash "$check"
done
