#!/usr/bin/env bash
# Builds the cgps image with podman, without an image registry:
#
#   deploy/image.sh [--binary PATH] [--tag NAME]
#
# 1. The base image of deploy/Dockerfile's runtime stage (debian:bookworm-slim), when podman
#    does not have it: `debootstrap --variant=minbase` of that Debian release from the Debian
#    mirror, trimmed as the slim images are (no apt lists, caches, docs, man pages, locales),
#    imported with `podman import` under the exact name the Dockerfile uses. The file system is
#    cached as a tarball in $CGPS_IMAGE_CACHE (default /var/cache/cgps), so a second build
#    needs no mirror. Needs root (debootstrap).
# 2. The image: deploy/Dockerfile.prebuilt (deploy/Dockerfile's runtime stage around a binary
#    built on the host), in Docker format so that its HEALTHCHECK is kept. The binary is
#    --binary, else target/release/cgps, built with `cargo build --release -p cgps --locked`
#    when missing. It must be built on the base's Debian release (glibc).
#
# With a registry, `docker build -f deploy/Dockerfile -t cgps:local .` builds the same image
# from source instead (see deploy/README.md).
set -euo pipefail
# shellcheck source=deploy/podman-lib.sh
source "$(dirname "$0")/podman-lib.sh"

binary=""
tag="cgps:local"
while [[ $# -gt 0 ]]; do
    case "$1" in
        --binary) binary="${2:?--binary needs a path}"; shift 2 ;;
        --tag) tag="${2:?--tag needs a name}"; shift 2 ;;
        -h|--help) sed -n '2,/^set -euo/p' "$0" | sed '$d; s/^# \{0,1\}//'; exit 0 ;;
        *) die "unknown argument $1 (see --help)" ;;
    esac
done
repo="$(cd "$deploy_dir/.." && pwd)"
started=$SECONDS

# --- the base image -----------------------------------------------------------------------
# A short name such as debian:bookworm-slim means docker.io/library/debian:bookworm-slim to
# both Docker and podman; importing under the long name makes `FROM` find it locally.
case "$runtime_base" in
    */*/*) base_ref="$runtime_base" ;;
    */*) base_ref="docker.io/$runtime_base" ;;
    *) base_ref="docker.io/library/$runtime_base" ;;
esac
release="${runtime_base##*:}"
release="${release%-slim}"
if pod image exists "$base_ref"; then
    say "base image $base_ref: present"
else
    cache="${CGPS_IMAGE_CACHE:-/var/cache/cgps}"
    tarball="$cache/debian-$release-minbase.tar"
    if [[ ! -s "$tarball" ]]; then
        [[ "$(id -u)" == 0 ]] || die "building the base file system needs root (debootstrap)"
        command -v debootstrap > /dev/null \
            || die "debootstrap is not installed (Debian: apt-get install debootstrap)"
        mkdir -p "$cache"
        rootfs="$(mktemp -d "$cache/rootfs.XXXXXX")"
        trap 'rm -rf "$rootfs"' EXIT
        say "debootstrap --variant=minbase $release (once; cached in $tarball)"
        debootstrap --variant=minbase "$release" "$rootfs" \
            "${CGPS_DEBIAN_MIRROR:-http://deb.debian.org/debian}" > "$cache/debootstrap.log" \
            || die "debootstrap failed; see $cache/debootstrap.log"
        rm -rf "$rootfs"/var/cache/apt/* "$rootfs"/var/lib/apt/lists/* "$rootfs"/usr/share/doc/* \
            "$rootfs"/usr/share/man/* "$rootfs"/usr/share/locale/* "$rootfs"/var/log/*
        tar -C "$rootfs" --numeric-owner -cf "$tarball.partial" .
        mv "$tarball.partial" "$tarball"
    fi
    say "podman import $tarball as $base_ref"
    pod import --quiet --change 'CMD ["bash"]' "$tarball" "$base_ref" > /dev/null
fi

# --- the image ----------------------------------------------------------------------------
if [[ -z "$binary" ]]; then
    binary="$repo/target/release/cgps"
    if [[ ! -x "$binary" ]]; then
        say "cargo build --release -p cgps --locked"
        (cd "$repo" && cargo build --release -p cgps --locked)
    fi
fi
[[ -x "$binary" ]] || die "$binary is not an executable"
context="$(mktemp -d)"
trap 'rm -rf "$context" "${rootfs:-}"' EXIT
cp "$binary" "$context/cgps"
previous="$(pod image inspect --format '{{.Id}}' "$tag" 2> /dev/null || true)"
say "podman build -f deploy/Dockerfile.prebuilt -t $tag"
pod build --quiet --layers=false --format docker -f "$deploy_dir/Dockerfile.prebuilt" -t "$tag" "$context" > /dev/null
# The image the tag named before is now untagged; drop it unless a container still uses it.
if [[ -n "$previous" && "$previous" != "$(pod image inspect --format '{{.Id}}' "$tag")" ]]; then
    pod rmi "$previous" > /dev/null 2>&1 || true
fi
size="$(pod image inspect --format '{{.Size}}' "$tag")"
say "built $tag: $((size / 1000000)) MB in $((SECONDS - started)) s"
