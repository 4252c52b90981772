#!/usr/bin/env bash
# Builds comanip (installing what is missing) and runs `comanip demo` with any arguments given.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$PWD/target}"
cargo build --release -p comanip
exec "$CARGO_TARGET_DIR/release/comanip" demo "$@"
