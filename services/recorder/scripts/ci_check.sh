#!/usr/bin/env bash
# Decodes recorder output with an independent reader (PyPI `mcap` + `mcap-ros2-support`): a file the recorder
# wrote on an in-process bus, and a file recovered after a SIGKILLed `comanip record` (needs the release
# binary, `cargo build --release -p comanip`). Uses $VENV (a virtualenv) when set, else python3 as it is.
#   bash services/recorder/scripts/ci_check.sh
set -euo pipefail
# `--workspace` (not `-p`): the same feature set as the build in scripts/test.sh, so nothing is recompiled.
cd "$(dirname "$0")/../../.."
PY="${VENV:+$VENV/bin/}python3"
$PY -m pip install -q mcap mcap-ros2-support
out="$(mktemp -d)"
trap 'rm -rf "$out"' EXIT
COMANIP_KEEP_MCAP="$out/bus.mcap" cargo test -q --release --workspace --test bus
COMANIP_KEEP_RECOVERED="$out/recovered.mcap" cargo test -q --release --workspace --test record_e2e sigkilled
$PY services/recorder/scripts/decode_mcap.py "$out/bus.mcap" "$out/recovered.mcap" --min-messages 8000
