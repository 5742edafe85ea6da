# shellcheck shell=bash
# Shared by deploy/image.sh and deploy/podman.sh (sourced, not run).

say() { printf '== %s\n' "$*" >&2; }
die() { printf 'error: %s\n' "$*" >&2; exit 1; }

command -v podman > /dev/null || die "podman is not installed (Debian: apt-get install podman runc)"

# Debian's default OCI runtime, crun, refuses some cgroup layouts that runc accepts; use runc
# when it is installed, or the runtime named in CGPS_PODMAN_RUNTIME.
podman_runtime="${CGPS_PODMAN_RUNTIME:-$(command -v runc || true)}"
pod() { podman ${podman_runtime:+--runtime "$podman_runtime"} "$@"; }

# The image's runtime stage starts FROM this base; image.sh builds it when it is missing.
deploy_dir="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
runtime_base="$(sed -n 's/^FROM \([^ ]*\) AS runtime$/\1/p' "$deploy_dir/Dockerfile")"
[[ -n "$runtime_base" ]] || die "deploy/Dockerfile has no 'FROM <image> AS runtime' line"
