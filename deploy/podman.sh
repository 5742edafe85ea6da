#!/usr/bin/env bash
# The cgps part of deploy/compose.yaml (a coordinator with its volume and N workers) with
# podman, for hosts without Docker:
#
#   export CGPS_AUTH_TOKEN="$(openssl rand -hex 32)"
#   deploy/image.sh                               # the image cgps:local
#   deploy/podman.sh up [--workers N]             # start, wait until every container is healthy
#   deploy/podman.sh submit CONFIG [ARGS...]      # `cgps submit CONFIG --wait ARGS` from a container
#   deploy/podman.sh status                       # containers and their health
#   deploy/podman.sh down [--volumes]             # stop and remove (--volumes: the checkpoints too)
#
# Names start with $CGPS_STACK (default cgps): the network and container DNS domain $CGPS_STACK,
# the volume $CGPS_STACK-data, the containers $CGPS_STACK-coordinator and $CGPS_STACK-worker-K.
# The coordinator's gRPC port is published on 127.0.0.1:$CGPS_PORT (default 50051), so
# `cgps submit CONFIG --coordinator http://127.0.0.1:50051` works from the host too.
#
# The cgps command lines and the worker's health check are those of the compose services (the
# coordinator answers to the name `coordinator` on the network, as in compose);
# tests/tests/deploy_entrypoint.rs checks that they stay equal. Jaeger, Prometheus and Grafana
# are left out: set OTEL_EXPORTER_OTLP_ENDPOINT to send traces to a collector you run.
set -euo pipefail
# shellcheck source=deploy/podman-lib.sh
source "$(dirname "$0")/podman-lib.sh"

stack="${CGPS_STACK:-cgps}"
image="${CGPS_IMAGE:-cgps:local}"
port="${CGPS_PORT:-50051}"

coordinator_args=(coordinator --listen 0.0.0.0:50051 --metrics-listen 0.0.0.0:9100 --data-dir /var/lib/cgps)
worker_args=(worker --coordinator http://coordinator:50051 --listen 0.0.0.0:50052 --metrics-listen 0.0.0.0:9101)
worker_health=(cgps health 127.0.0.1:50052)

usage() { sed -n '2,/^set -euo/p' "$0" | sed '$d; s/^# \{0,1\}//'; }

# Every container gets the token, JSON logs and the log filter, as in compose (in `env`).
set_env() {
    [[ -n "${CGPS_AUTH_TOKEN:-}" ]] || die "export CGPS_AUTH_TOKEN first (openssl rand -hex 32)"
    env=(-e CGPS_AUTH_TOKEN -e CGPS_LOG_FORMAT=json -e "RUST_LOG=${RUST_LOG:-info}")
    [[ -z "${OTEL_EXPORTER_OTLP_ENDPOINT:-}" ]] || env+=(-e OTEL_EXPORTER_OTLP_ENDPOINT)
}

# Some hosts (containers among them) refuse podman's default rlimits: try them once, and fall
# back to limits every host grants (in `limits`).
set_limits() {
    limits=()
    if [[ -n "${CGPS_PODMAN_ULIMITS:-}" ]]; then
        local u
        for u in $CGPS_PODMAN_ULIMITS; do limits+=(--ulimit "$u"); done
        return
    fi
    local out
    if out="$(pod run --rm "$image" --version 2>&1)"; then
        return
    fi
    grep -q 'setting rlimit' <<< "$out" || die "podman cannot run $image: $out"
    say "this host refuses podman's default rlimits; containers get nofile and nproc 1024"
    limits=(--ulimit nofile=1024:1024 --ulimit nproc=1024:1024)
}

wait_healthy() {
    local name="$1" deadline=$((SECONDS + 60))
    until pod healthcheck run "$name" > /dev/null 2>&1; do
        if [[ "$(pod inspect --format '{{.State.Running}}' "$name" 2> /dev/null)" != true ]]; then
            pod logs --tail 20 "$name" >&2 || true
            die "$name is not running"
        fi
        ((SECONDS < deadline)) || die "$name is not healthy after 60 s"
        sleep 1
    done
    say "$name: healthy"
}

up() {
    local workers=2
    while [[ $# -gt 0 ]]; do
        case "$1" in
            --workers) workers="${2:?--workers needs a number}"; shift 2 ;;
            *) die "unknown argument to up: $1" ;;
        esac
    done
    [[ "$workers" =~ ^[0-9]+$ ]] || die "--workers must be a number, not $workers"
    pod image exists "$image" || die "no image $image; build it with deploy/image.sh"
    [[ -z "$(status)" ]] || die "stack $stack has containers already (deploy/podman.sh status); take it down first"
    local env limits
    set_env
    set_limits
    pod network exists "$stack" || pod network create "$stack" > /dev/null
    pod volume exists "$stack-data" || pod volume create "$stack-data" > /dev/null
    # The coordinator's health check is the image's HEALTHCHECK; a worker's checks its own
    # port, as in compose. `wait_healthy` runs them (`podman healthcheck run`): podman's timer
    # for them needs systemd, which a host without it lacks.
    pod run -d --name "$stack-coordinator" --hostname "$stack-coordinator" \
        --network "$stack" --network-alias coordinator "${limits[@]}" "${env[@]}" \
        -e OTEL_SERVICE_NAME=cgps-coordinator \
        -v "$stack-data:/var/lib/cgps" -p "127.0.0.1:$port:50051" \
        --health-interval disable \
        "$image" "${coordinator_args[@]}" > /dev/null
    wait_healthy "$stack-coordinator"
    local k
    for ((k = 1; k <= workers; k++)); do
        # The worker advertises its hostname, which the network's DNS resolves.
        pod run -d --name "$stack-worker-$k" --hostname "$stack-worker-$k" \
            --network "$stack" "${limits[@]}" "${env[@]}" -e OTEL_SERVICE_NAME=cgps-worker \
            --health-cmd "$(json_array "${worker_health[@]}")" --health-interval disable \
            "$image" "${worker_args[@]}" > /dev/null
    done
    for ((k = 1; k <= workers; k++)); do wait_healthy "$stack-worker-$k"; done
    say "coordinator on 127.0.0.1:$port; $workers workers"
}

json_array() {
    local out="[" sep="" a
    for a in "$@"; do out+="$sep\"$a\""; sep=","; done
    printf '%s]' "$out"
}

submit() {
    [[ $# -ge 1 ]] || die "submit needs a run config"
    local config="$1"
    shift
    [[ -f "$config" ]] || die "no run config $config"
    local env limits
    set_env
    set_limits
    # A one-off client: no health check, as compose's `submit` service.
    pod run --rm --no-healthcheck --network "$stack" "${limits[@]}" "${env[@]}" \
        -v "$(cd "$(dirname "$config")" && pwd)/$(basename "$config"):/etc/cgps/run.toml:ro" \
        "$image" submit /etc/cgps/run.toml --coordinator http://coordinator:50051 --wait "$@"
}

status() {
    pod ps -a --filter "name=^$stack-" --format '{{.Names}}\t{{.Status}}'
}

down() {
    local volumes=0
    [[ "${1:-}" == --volumes ]] && volumes=1
    local names
    mapfile -t names < <(pod ps -a --filter "name=^$stack-" --format '{{.Names}}')
    # Workers drain for up to 60 s on SIGTERM (compose's stop_grace_period is 75 s).
    [[ ${#names[@]} -eq 0 ]] || pod rm -f -t 75 "${names[@]}" > /dev/null
    ! pod network exists "$stack" || pod network rm "$stack" > /dev/null
    if ((volumes)) && pod volume exists "$stack-data"; then pod volume rm "$stack-data" > /dev/null; fi
    say "stack $stack is down"
}

case "${1:-}" in
    up) shift; up "$@" ;;
    submit) shift; submit "$@" ;;
    status) status ;;
    down) shift; down "$@" ;;
    -h|--help|help) usage ;;
    *) usage >&2; exit 2 ;;
esac
