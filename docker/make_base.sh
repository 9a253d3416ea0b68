#!/bin/sh
# Build a local stand-in for the python:3.12-slim base image and import it into podman.
#
#   docker/make_base.sh IMAGE [CACHE_DIR]
#
# Where no image registry is reachable, this makes a minimal Debian bookworm root filesystem
# with python3 (3.11), python3-venv, python3-pip and ca-certificates by debootstrap from a
# Debian mirror (DFCN_DEBIAN_MIRROR, default http://deb.debian.org/debian), adds this host's
# extra CA certificates (/usr/local/share/ca-certificates/*.crt, e.g. an egress proxy's CA, so
# that pip inside `podman build` reaches the package index), and imports it as IMAGE.
#
# The pristine debootstrap tarball is cached in CACHE_DIR (default: $TMPDIR or /tmp, under
# dfcn-container-cache/) under a key made of this script's content and the mirror, so a rerun
# on the same machine takes seconds; a clean machine builds it from scratch (about a minute).
# Needs root (debootstrap, chroot), debootstrap, tar and podman.
set -eu

[ $# -ge 1 ] && [ $# -le 2 ] || { echo "usage: $0 IMAGE [CACHE_DIR]" >&2; exit 64; }
image=$1
cache_dir=${2:-${TMPDIR:-/tmp}/dfcn-container-cache}
suite=bookworm
mirror=${DFCN_DEBIAN_MIRROR:-http://deb.debian.org/debian}
packages=python3,python3-venv,python3-pip,ca-certificates

key=$( { cat "$0"; echo "$mirror"; } | sha256sum | cut -c1-16)
tarball="$cache_dir/debian-$suite-python-$key.tar"
mkdir -p "$cache_dir"
work=$(mktemp -d "$cache_dir/work.XXXXXX")
trap 'rm -rf "$work"' EXIT INT TERM

if [ ! -s "$tarball" ]; then
    echo "make_base: debootstrap $suite ($packages) from $mirror" >&2
    debootstrap --variant=minbase --include="$packages" "$suite" "$work/rootfs" "$mirror" \
        > "$work/debootstrap.log" 2>&1 || { tail -n 30 "$work/debootstrap.log" >&2; exit 1; }
    rm -rf "$work"/rootfs/var/cache/apt/archives/*.deb "$work"/rootfs/var/lib/apt/lists/*
    tar -C "$work/rootfs" -cf "$work/rootfs.tar" .
    mv "$work/rootfs.tar" "$tarball"  # atomic: a cached tarball is always complete
    rm -rf "$work/rootfs"
else
    echo "make_base: using cached $tarball" >&2
fi

mkdir "$work/rootfs"
tar -C "$work/rootfs" -xf "$tarball"
for cert in /usr/local/share/ca-certificates/*.crt; do
    if [ -e "$cert" ]; then cp "$cert" "$work/rootfs/usr/local/share/ca-certificates/"; fi
done
chroot "$work/rootfs" update-ca-certificates > "$work/ca.log" 2>&1 || { cat "$work/ca.log" >&2; exit 1; }
tar -C "$work/rootfs" -c . | podman import --quiet \
    --change 'ENV=PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
    --change 'ENV=LANG=C.UTF-8' \
    --change 'CMD=["python3"]' \
    - "$image" > /dev/null
echo "make_base: imported $image" >&2
