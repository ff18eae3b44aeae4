# hiermap: the planning service. Build: docker build -t hiermap .
# Run:   docker run --rm -p 8080:8080 -v hiermap-data:/data hiermap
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
RUN apt-get update && apt-get install -y --no-install-recommends ca-certificates curl \
    && rm -rf /var/lib/apt/lists/* \
    && useradd --system --uid 10001 --home-dir /data --shell /usr/sbin/nologin hiermap \
    && mkdir -p /data && chown hiermap /data
COPY --from=build /src/target/release/hiermap /usr/local/bin/hiermap
USER hiermap
WORKDIR /data
VOLUME /data
# Inside the container the server binds every interface; the database lives on the volume.
ENV HIERMAP_ADDR=0.0.0.0:8080 \
    HIERMAP_DB=sqlite:///data/hiermap.db \
    HIERMAP_LOG=info
EXPOSE 8080
HEALTHCHECK --interval=30s --timeout=3s --start-period=5s --retries=3 \
    CMD curl -fsS http://127.0.0.1:8080/api/health || exit 1
ENTRYPOINT ["/usr/local/bin/hiermap"]
CMD ["serve"]
