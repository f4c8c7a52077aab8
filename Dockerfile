# Multi-stage build: compile with the Rust toolchain, run from a small Debian image as a non-root user.
FROM rust:1.95-slim-bookworm AS build
WORKDIR /src
COPY Cargo.toml Cargo.lock rustfmt.toml ./
COPY src ./src
COPY config ./config
COPY api ./api
COPY benches ./benches
# The SQL migrations are embedded in the binary at build time.
COPY migrations ./migrations
RUN cargo build --release --locked --bin spall && strip target/release/spall

FROM debian:bookworm-slim
# curl serves the HEALTHCHECK only.
RUN apt-get update \
 && apt-get install -y --no-install-recommends curl ca-certificates \
 && rm -rf /var/lib/apt/lists/* \
 && useradd --system --uid 10001 --no-create-home --shell /usr/sbin/nologin spall \
 && mkdir -p /var/lib/spall && chown spall /var/lib/spall
COPY --from=build /src/target/release/spall /usr/local/bin/spall
USER spall
# The default store is an SQLite file on this volume: mount it to keep jobs across containers, or set
# SPALL_STORE__BACKEND=postgres and SPALL_STORE__URL to run several replicas on one database.
VOLUME /var/lib/spall
# On a network address the service needs API keys (auth.mode = "api_key"); make the first admin key with
# `docker run --rm -v spall-data:/var/lib/spall spall keys create --tenant ops --role admin`.
ENV SPALL_SERVER__BIND=0.0.0.0:8080 \
    SPALL_AUTH__MODE=api_key \
    SPALL_LOG__FORMAT=json \
    SPALL_STORE__PATH=/var/lib/spall/spall.db
EXPOSE 8080
HEALTHCHECK --interval=15s --timeout=3s --start-period=5s --retries=3 \
  CMD curl -fsS http://127.0.0.1:8080/healthz || exit 1
STOPSIGNAL SIGTERM
ENTRYPOINT ["/usr/local/bin/spall"]
CMD ["serve"]
