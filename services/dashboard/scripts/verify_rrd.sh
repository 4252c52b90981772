#!/usr/bin/env bash
# Writes an .rrd with the dashboard (its integration test, on an in-process bus) and checks it with the
# `rerun` CLI of the same version (PyPI rerun-sdk==0.36.3). Uses $VENV (a virtualenv) when set.
#   bash services/dashboard/scripts/verify_rrd.sh [OUT.rrd]
set -euo pipefail
# `--workspace` (not `-p`): the same feature set as the build in scripts/test.sh, so nothing is recompiled.
cd "$(dirname "$0")/../../.."
PY="${VENV:+$VENV/bin/}python3"
RERUN="${VENV:+$VENV/bin/}rerun"
"$RERUN" --version 2>/dev/null | grep -q '0\.36\.3' || $PY -m pip install -q rerun-sdk==0.36.3
out="${1:-$(mktemp -d)/comanip-dashboard.rrd}"
rm -f "$out"
COMANIP_KEEP_RRD="$out" cargo test -q --release --workspace --test rrd
RERUN_ANALYTICS=0 "$RERUN" rrd verify "$out"
echo "rerun rrd verify: $out OK"
