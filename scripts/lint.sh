#!/usr/bin/env bash
# Formatting and clippy over the whole workspace, warnings as errors. Run before committing.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$PWD/target}"
cargo fmt --all -- --check
cargo clippy --release --workspace --all-targets -- -D warnings
