#!/usr/bin/env bash
# Builds the local Debian base image `comanip-base:bookworm` without a registry: a debootstrap minbase rootfs
# of bookworm with the runtime libraries the comanip binary links (Bullet in double precision), imported with
# `docker import`. Uses the same apt mirror as this host's /etc/apt/sources.list(.d) (override: MIRROR=URL).
# Does nothing when the image already exists (FORCE=1 rebuilds). Needs root (debootstrap, chroot).
# Usage: deploy/base-image.sh [IMAGE]
set -euo pipefail
image="${1:-comanip-base:bookworm}"
suite="bookworm"
# Runtime packages: libbullet3.24 provides the libBullet*-float64.so.3.24 the binary links (see `ldd`).
packages="libbullet3.24"

if [ "${FORCE:-0}" != 1 ] && docker image inspect "$image" >/dev/null 2>&1; then
    echo "base-image: $image exists (FORCE=1 rebuilds)" >&2
    exit 0
fi

SUDO=""
[ "$(id -u)" -eq 0 ] || SUDO="sudo"
command -v debootstrap >/dev/null 2>&1 || {
    echo "base-image: installing debootstrap" >&2
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends debootstrap
}

# The host's Debian mirror: the first URI of a deb822 .sources file or a one-line sources.list entry whose
# suite is the plain release (not -security).
host_mirror() {
    local f
    for f in /etc/apt/sources.list.d/*.sources; do
        [ -f "$f" ] || continue
        awk '/^URIs:/ {u=$2} /^Suites:/ && $2 !~ /security/ && u != "" {print u; exit}' "$f"
    done | head -n1
    if [ -f /etc/apt/sources.list ]; then
        awk '$1 == "deb" && $0 !~ /security/ && $0 !~ /^#/ { for (i = 2; i <= NF; i++) if ($i ~ /^https?:/) { print $i; exit } }' \
            /etc/apt/sources.list
    fi
}
mirror="${MIRROR:-$(host_mirror | grep -i debian | head -n1)}"
mirror="${mirror:-http://deb.debian.org/debian}"
echo "base-image: debootstrap --variant=minbase $suite from $mirror (+ $packages)" >&2

root="$(mktemp -d /tmp/comanip-rootfs.XXXXXX)"
trap '$SUDO rm -rf "$root"' EXIT
$SUDO debootstrap --variant=minbase --include="${packages// /,}" "$suite" "$root" "$mirror" >&2
# Smaller image: no apt lists, caches, docs or man pages.
$SUDO chroot "$root" apt-get clean
$SUDO rm -rf "$root"/var/lib/apt/lists/* "$root"/usr/share/doc/* "$root"/usr/share/man/* \
    "$root"/usr/share/locale/* "$root"/var/cache/debconf/*-old "$root"/var/log/*
$SUDO tar -C "$root" -c . | docker import \
    --change 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
    --change 'CMD ["/bin/bash"]' - "$image" >/dev/null
echo "base-image: imported $image ($(docker image inspect -f '{{.Size}}' "$image") bytes)" >&2
