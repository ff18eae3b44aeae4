# hiermap: the planning service. Build: docker build -t hiermap .
# Run:   docker run --rm -p 8080:8080 -v hiermap-data:/data hiermap
# The server lets running plans finish for HIERMAP_GRACE_S (8 s) when stopped, within
# Docker's default stop timeout (10 s); give `docker stop --stop-timeout` more if you raise it.
FROM rust:1.95-slim-bookworm AS build
WORKDIR /src
# Dependencies first, so that source changes do not rebuild them.
COPY Cargo.toml Cargo.lock ./
RUN mkdir src && echo 'fn main() {}' > src/main.rs && echo '' > src/lib.rs \
    && cargo build --release --locked \
    && rm -rf src target/release/deps/*hiermap* target/release/.fingerprint/hiermap-* target/release/hiermap*
COPY build.rs ./
COPY src src
COPY migrations migrations
COPY examples examples
COPY api api
# The web page, embedded in the binary.
COPY web web
RUN cargo build --release --locked --bin hiermap && strip target/release/hiermap

FROM debian:bookworm-slim
RUN apt-get update && apt-get install -y --no-install-recommends ca-certificates \
    && rm -rf /var/lib/apt/lists/* \
    && groupadd --system --gid 10001 hiermap \
    && useradd --system --uid 10001 --gid 10001 --home-dir /data --shell /usr/sbin/nologin hiermap \
    && mkdir -p /data && chown 10001:10001 /data
COPY --from=build /src/target/release/hiermap /usr/local/bin/hiermap
# By number, so that a platform checking for a non-root user sees one.
USER 10001:10001
WORKDIR /data
VOLUME /data
# Inside the container the server binds every interface; the database lives on the volume.
ENV HIERMAP_ADDR=0.0.0.0:8080 \
    HIERMAP_DB=sqlite:///data/hiermap.db \
    HIERMAP_LOG=info \
    HIERMAP_GRACE_S=8 \
    NO_COLOR=1
EXPOSE 8080
# The binary asks the server itself (the image has no HTTP client): 0 while it answers 200.
HEALTHCHECK --interval=30s --timeout=4s --start-period=5s --retries=3 \
    CMD ["/usr/local/bin/hiermap", "health", "--timeout-s", "3"]
ENTRYPOINT ["/usr/local/bin/hiermap"]
CMD ["serve"]
