# syntax=docker/dockerfile:1
#
# One image for every role: `cgps coordinator`, `cgps worker`, `cgps submit`, ...
# Build from the repository root (the build context must hold the whole workspace):
#
#   docker build -f deploy/Dockerfile -t cgps:local .
#
# The builder and the runtime share one Debian release, so the binary links against the same
# glibc it was built with.

FROM rust:1.95-slim-bookworm AS builder
WORKDIR /src
COPY . .
# The cache mounts keep the registry and the target directory between builds; the binary is
# copied out of the cached target directory because a cache mount is not part of the layer.
RUN --mount=type=cache,target=/usr/local/cargo/registry \
    --mount=type=cache,target=/src/target \
    cargo build --release -p cgps --locked \
    && install -D -m 0755 target/release/cgps /out/cgps

FROM debian:bookworm-slim AS runtime
# A fixed numeric uid/gid, so Kubernetes `runAsUser`/`fsGroup` and volume ownership agree with
# the image without a lookup in /etc/passwd.
RUN groupadd --system --gid 10001 cgps \
    && useradd --system --uid 10001 --gid cgps --no-create-home --home-dir /var/lib/cgps \
       --shell /usr/sbin/nologin cgps \
    && mkdir -p /var/lib/cgps \
    && chown cgps:cgps /var/lib/cgps
COPY --from=builder /out/cgps /usr/local/bin/cgps

USER 10001:10001
WORKDIR /var/lib/cgps
# Checkpoints go to the volume mounted here; containers log JSON lines.
ENV CGPS_DATA_DIR=/var/lib/cgps \
    CGPS_LOG_FORMAT=json

# coordinator gRPC, coordinator metrics, worker gRPC, worker metrics
EXPOSE 50051 9100 50052 9101

# grpc.health.v1 Check against the coordinator's default port; a worker container overrides
# the address with 127.0.0.1:50052 (compose `healthcheck:`, Kubernetes probes).
HEALTHCHECK --interval=10s --timeout=5s --start-period=10s --retries=3 \
    CMD ["cgps", "health", "127.0.0.1:50051"]

ENTRYPOINT ["cgps"]
# The default command spells out the contract's default addresses, so
# `docker run -e CGPS_AUTH_TOKEN=... cgps:local` starts a coordinator (without a token it exits
# and asks for one, or for an explicit --no-auth), and tests/tests/deploy_entrypoint.rs can run
# this exact line.
CMD ["coordinator", "--listen", "0.0.0.0:50051", "--metrics-listen", "0.0.0.0:9100"]
