#!/usr/bin/env bash
# Builds the comanip image from the host's release binary: the local Debian base first when it is missing
# (deploy/base-image.sh), then deploy/Dockerfile over a small staged context. Builds the binary with cargo
# when it is missing or COMANIP_BIN names none.
#   deploy/build.sh                        # image comanip:local on comanip-base:bookworm
#   BASE=debian:bookworm-slim deploy/build.sh   # on a registry base instead
#   COMANIP_IMAGE=NAME COMANIP_BIN=PATH deploy/build.sh
set -euo pipefail
cd "$(dirname "$0")/.."
image="${COMANIP_IMAGE:-comanip:local}"
base="${BASE:-comanip-base:bookworm}"
bin="${COMANIP_BIN:-${CARGO_TARGET_DIR:-$PWD/target}/release/comanip}"

if [ ! -x "$bin" ]; then
    echo "build: $bin missing; cargo build --release -p comanip" >&2
    cargo build --release -p comanip
fi
if [ "$base" = comanip-base:bookworm ]; then
    deploy/base-image.sh "$base"
fi

ctx="$(mktemp -d /tmp/comanip-image.XXXXXX)"
trap 'rm -rf "$ctx"' EXIT
cp "$bin" "$ctx/comanip"
mkdir -p "$ctx/models"
cp cell/models/*.json "$ctx/models/"
cp -r deploy/config deploy/zenoh "$ctx/"
cp deploy/Dockerfile "$ctx/Dockerfile"
echo "build: image $image on $base" >&2
docker build -q --build-arg BASE="$base" -t "$image" "$ctx" >/dev/null
echo "build: $image $(docker image inspect -f '{{.Id}}' "$image" | cut -c1-19)" >&2
