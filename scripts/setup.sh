#!/usr/bin/env bash
# Installs what building and testing comanip needs on a Debian/Ubuntu machine, where it is missing.
# Safe to run again: it only installs what is not there. Needs root (or sudo) for apt-get.
set -euo pipefail

need_apt=()
command -v pkg-config >/dev/null 2>&1 || need_apt+=(pkg-config)
command -v g++ >/dev/null 2>&1 || need_apt+=(g++)
command -v make >/dev/null 2>&1 || need_apt+=(make)
# Bullet in double precision for the simulator (sim/build.rs links it through pkg-config bullet-float64).
pkg-config --exists bullet-float64 2>/dev/null || need_apt+=(libbullet-dev)
# The deployment's fault tests (tests/deploy/faults.sh): debootstrap for the image's local Debian base,
# openssl for the certificates, docker-compose (Debian's) for the stack. Docker Engine itself is not installed
# here (scripts/test.sh stops when it is missing unless COMANIP_SKIP_DEPLOY=1).
command -v debootstrap >/dev/null 2>&1 || [ -x /usr/sbin/debootstrap ] || need_apt+=(debootstrap)
command -v openssl >/dev/null 2>&1 || need_apt+=(openssl)
# tc (netem delay and loss on the stack's links) and nsenter (to reach a container's interfaces from the host).
{ command -v tc >/dev/null 2>&1 || [ -x /usr/sbin/tc ] || [ -x /sbin/tc ]; } || need_apt+=(iproute2)
command -v nsenter >/dev/null 2>&1 || need_apt+=(util-linux)
if command -v docker >/dev/null 2>&1 && ! command -v docker-compose >/dev/null 2>&1; then
    need_apt+=(docker-compose)
fi
# The independent readers (scripts/python-checks.sh) run in a private virtualenv: python3 with venv and
# ensurepip (Debian splits them into python3-venv).
command -v python3 >/dev/null 2>&1 || need_apt+=(python3)
python3 -c "import ensurepip, venv" >/dev/null 2>&1 || need_apt+=(python3-venv)
# `nice` (coreutils) is used by `comanip bench bus`; it is always there on Debian.

if [ ${#need_apt[@]} -gt 0 ]; then
    echo "setup: installing ${need_apt[*]}" >&2
    SUDO=""
    [ "$(id -u)" -eq 0 ] || SUDO="sudo"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${need_apt[@]}"
fi

if ! command -v cargo >/dev/null 2>&1; then
    echo "setup: cargo not found; install Rust 1.95 or newer (https://rustup.rs) and run again" >&2
    exit 1
fi
