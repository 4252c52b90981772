#!/usr/bin/env bash
# Runs every check comanip's CI runs: formatting, the release build, all tests and the independent readers.
# Lints (clippy, which would compile everything a second time in check mode) are scripts/lint.sh.
# Installs what is missing first (scripts/setup.sh). Usage: scripts/test.sh
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$PWD/target}"
export CARGO_TERM_COLOR=never

step() { echo; echo "== $* ($(date +%T))"; }

step "cargo fmt --check"
cargo fmt --all -- --check

step "release build (the demo, the benchmarks and the slow tests all use it)"
cargo build --release --workspace --all-targets

step "tests"
cargo test --release --workspace --no-fail-fast

step "independent checks (Python readers of our files)"
scripts/python-checks.sh

step "deployment fault tests (the compose stack in Docker, built from this release binary)"
if [ "${COMANIP_SKIP_DEPLOY:-0}" = 1 ]; then
    echo "skipped (COMANIP_SKIP_DEPLOY=1)"
elif ! docker info >/dev/null 2>&1; then
    echo "tests/deploy/faults.sh needs a running Docker Engine (COMANIP_SKIP_DEPLOY=1 skips this step)" >&2
    exit 1
else
    tests/deploy/faults.sh
fi

echo; echo "all checks passed ($(date +%T))"
