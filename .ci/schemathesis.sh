#!/usr/bin/env bash
# Fuzzes the live HTTP API against its own OpenAPI document with schemathesis (from PyPI).
#
#   .ci/schemathesis.sh path/to/hiermap
#
# Builds nothing: it starts `hiermap serve` from the given binary on a free loopback port with
# a temporary SQLite file, waits for /api/health, runs schemathesis against
# /api/openapi.json (no 5xx, responses conform to the documented statuses, content types and
# schemas), then stops the server. Exits non-zero on any failure.
#
# Environment: SCHEMATHESIS_MAX_EXAMPLES (per operation, default 60), SCHEMATHESIS_SEED
# (default: a random seed, printed so a failure can be replayed), SCHEMATHESIS_MAX_TIME
# (seconds, default 150), SCHEMATHESIS_DB (the server's base, default a temporary SQLite
# file; a postgres:// URL fuzzes the server on PostgreSQL).
set -euo pipefail

if [ $# -ne 1 ] || [ ! -x "$1" ]; then
  echo "usage: $0 path/to/hiermap (an executable built beforehand)" >&2
  exit 2
fi
bin="$(cd "$(dirname "$1")" && pwd)/$(basename "$1")"

if ! command -v schemathesis >/dev/null 2>&1; then
  echo "schemathesis is not installed: pip install schemathesis" >&2
  exit 2
fi

max_examples="${SCHEMATHESIS_MAX_EXAMPLES:-60}"
max_time="${SCHEMATHESIS_MAX_TIME:-150}"
seed="${SCHEMATHESIS_SEED:-$((RANDOM * 32768 + RANDOM))}"

work="$(mktemp -d /tmp/hiermap-schemathesis-XXXXXX)"
server_pid=""
cleanup() {
  rc=$?
  if [ -n "$server_pid" ] && kill -0 "$server_pid" 2>/dev/null; then
    kill -TERM "$server_pid" 2>/dev/null || true
    for _ in $(seq 1 100); do
      kill -0 "$server_pid" 2>/dev/null || break
      sleep 0.1
    done
    kill -KILL "$server_pid" 2>/dev/null || true
    wait "$server_pid" 2>/dev/null || true
  fi
  if [ "$rc" -ne 0 ] && [ -f "$work/server.log" ]; then
    echo "--- the server's last log lines ---"
    tail -n 40 "$work/server.log"
  fi
  rm -rf "$work"
  exit "$rc"
}
trap cleanup EXIT

# A free port: bound by the kernel, then released for the server.
port="$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1]); s.close()')"
base="http://127.0.0.1:$port"

db="${SCHEMATHESIS_DB:-sqlite://$work/fuzz.db}"
HIERMAP_LOG=warn "$bin" serve --addr "127.0.0.1:$port" --db "$db" --workers 2 \
  --grace-s 2 >"$work/server.log" 2>&1 &
server_pid=$!

for _ in $(seq 1 100); do
  if curl -fsS "$base/api/health" >/dev/null 2>&1; then
    break
  fi
  if ! kill -0 "$server_pid" 2>/dev/null; then
    echo "the server exited before it answered /api/health" >&2
    exit 1
  fi
  sleep 0.1
done
curl -fsS "$base/api/health" >/dev/null

echo "schemathesis $(schemathesis --version | awk '{print $NF}') against $base (seed $seed, at most $max_examples examples per operation)"
cd "$work"
schemathesis run "$base/api/openapi.json" \
  --checks not_a_server_error,status_code_conformance,content_type_conformance,response_schema_conformance \
  --phases examples,coverage,fuzzing,stateful \
  --max-examples "$max_examples" \
  --max-time "$max_time" \
  --seed "$seed" \
  --workers 1 \
  --request-timeout 30 \
  --generation-database none \
  --suppress-health-check all \
  --no-color

if ! kill -0 "$server_pid" 2>/dev/null; then
  echo "the server died during the run" >&2
  exit 1
fi
