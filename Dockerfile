# One image for both roles of the reachability service:
#   docker run -p 8080:8080 -v ignition-data:/var/lib/ignition/data \
#     -e IGNITION_SERVER__WORKER_TOKEN=secret IMAGE            (server)
#   docker run -v "$PWD/token:/run/secrets/ignition-token:ro" IMAGE \
#     work --server http://HOST:8080 --token-file /run/secrets/ignition-token --threads 8   (worker)
# deploy/k8s runs this image for both roles: the server with its database on a
# volume at /var/lib/ignition/data, as the numeric user below (Kubernetes'
# runAsNonRoot can only check a numeric USER).

FROM rust:1-slim-bookworm AS build
# The source commit for `ignition --version` and /v1/version (the build
# context may have no .git): docker build --build-arg IGNITION_COMMIT=$(git rev-parse --short=12 HEAD) .
ARG IGNITION_COMMIT=
ENV IGNITION_COMMIT=${IGNITION_COMMIT}
# An image for known worker nodes may target their CPU, e.g.
# --build-arg RUSTFLAGS="-C target-cpu=x86-64-v3" (AVX2, FMA): reach tasks
# about 1.1x faster again; such a binary stops with SIGILL on an older CPU
# (docs/capacity.md, "Building for the workers' CPU").
ARG RUSTFLAGS=
WORKDIR /src
COPY . .
RUN cargo build --release --locked --bin ignition

FROM debian:bookworm-slim
# The system's certificate roots: workers and the client verify an https://
# server against them unless given a private CA (ca_file).
RUN apt-get update && apt-get install -y --no-install-recommends ca-certificates \
    && rm -rf /var/lib/apt/lists/*
RUN groupadd --system --gid 10001 ignition \
    && useradd --system --uid 10001 --gid 10001 --create-home --home-dir /var/lib/ignition ignition \
    && mkdir -p /var/lib/ignition/data && chown 10001:10001 /var/lib/ignition/data
COPY --from=build /src/target/release/ignition /usr/local/bin/ignition
COPY configs/ /etc/ignition/
USER 10001:10001
WORKDIR /var/lib/ignition
ENV IGNITION_SERVER__BIND=0.0.0.0:8080 \
    IGNITION_SERVER__DATABASE=/var/lib/ignition/data/ignition.sqlite
EXPOSE 8080
VOLUME ["/var/lib/ignition/data"]
ENTRYPOINT ["ignition"]
CMD ["serve", "--config", "/etc/ignition/server.toml"]
