# Several hiermap servers sharing one experience base: PostgreSQL, two servers and a small
# reverse proxy in front of them. Run: docker compose up --build (then curl localhost:8080).
# Each server marks the unfinished plans of a peer that died `interrupted` once its lease
# (--lease-s, 20 s by default) has expired; a plan saved through one is reused through the
# other at once.
name: hiermap

services:
  postgres:
    image: postgres:16-bookworm
    environment:
      POSTGRES_USER: hiermap
      POSTGRES_PASSWORD: hiermap
      # The database exists; hiermap builds its schema in it on first start.
      POSTGRES_DB: hiermap
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "hiermap", "-d", "hiermap"]
      interval: 2s
      timeout: 3s
      retries: 30

  hiermap-a: &server
    build: .
    environment:
      HIERMAP_DB: postgres://hiermap:hiermap@postgres:5432/hiermap
      HIERMAP_ADDR: 0.0.0.0:8080
    depends_on:
      postgres:
        condition: service_healthy
    restart: unless-stopped
    # Longer than HIERMAP_GRACE_S (8 s): running plans finish or are marked before the kill.
    stop_grace_period: 12s

  hiermap-b: *server

  proxy:
    image: nginx:1.27-alpine
    ports:
      - "8080:8080"
    configs:
      - source: proxy
        target: /etc/nginx/conf.d/default.conf
    depends_on:
      - hiermap-a
      - hiermap-b

configs:
  proxy:
    content: |
      upstream hiermap {
        server hiermap-a:8080 max_fails=1 fail_timeout=5s;
        server hiermap-b:8080 max_fails=1 fail_timeout=5s;
      }
      server {
        listen 8080;
        client_max_body_size 64m;
        location / {
          proxy_pass http://hiermap;
          proxy_http_version 1.1;
          proxy_set_header Host $$host;
          proxy_set_header Connection "";
          # Event streams (GET /api/plans/{id}/events) pass through unbuffered.
          proxy_buffering off;
          proxy_read_timeout 1h;
          # A server that is down or stopping: the request goes to the other.
          proxy_next_upstream error timeout http_502 http_503;
        }
      }

volumes:
  pgdata:
