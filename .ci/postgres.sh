#!/usr/bin/env bash
# A throwaway PostgreSQL cluster for the tests: `.ci/postgres.sh start` installs Debian's
# postgresql package when it is missing, starts a cluster in a temporary folder on a free
# port and prints two lines: the folder, and the URL of an empty database `hiermap` in it.
# `.ci/postgres.sh db FOLDER NAME` makes another empty database NAME in it and prints its URL.
# `.ci/postgres.sh stop FOLDER` stops it and removes the folder. Works as root without
# systemd (the cluster runs as the `postgres` user, its socket in the folder).
set -euo pipefail

as_postgres() { (cd / && runuser -u postgres -- "$@"); }

case "${1:-}" in
start)
  if ! ls -d /usr/lib/postgresql/*/bin >/dev/null 2>&1; then
    as_root=""
    [ "$(id -u)" -ne 0 ] && as_root="sudo"
    $as_root apt-get update -qq >&2
    DEBIAN_FRONTEND=noninteractive $as_root apt-get install -y -qq postgresql >/dev/null
  fi
  pgbin=$(ls -d /usr/lib/postgresql/*/bin | sort -V | tail -n 1)
  port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
  dir=$(mktemp -d /tmp/hiermap-pg.XXXXXX)
  chmod 755 "$dir"
  chown postgres:postgres "$dir"
  as_postgres "$pgbin/initdb" -D "$dir/data" -A trust -U postgres --no-sync >/dev/null
  as_postgres "$pgbin/pg_ctl" -D "$dir/data" -w -l "$dir/log" \
    -o "-p $port -k $dir -c listen_addresses=127.0.0.1 -c fsync=off" start >/dev/null
  as_postgres "$pgbin/createdb" -h 127.0.0.1 -p "$port" -U postgres hiermap
  echo "$port" >"$dir/port"
  echo "$dir"
  echo "postgres://postgres@127.0.0.1:$port/hiermap"
  ;;
db)
  dir="${2:?the folder start printed}"
  name="${3:?a database name}"
  pgbin=$(ls -d /usr/lib/postgresql/*/bin | sort -V | tail -n 1)
  port=$(cat "$dir/port")
  as_postgres "$pgbin/createdb" -h 127.0.0.1 -p "$port" -U postgres "$name"
  echo "postgres://postgres@127.0.0.1:$port/$name"
  ;;
stop)
  dir="${2:?the folder start printed}"
  pgbin=$(ls -d /usr/lib/postgresql/*/bin | sort -V | tail -n 1)
  as_postgres "$pgbin/pg_ctl" -D "$dir/data" -w stop -m fast >/dev/null || true
  rm -rf "$dir"
  ;;
*)
  echo "usage: .ci/postgres.sh start | db FOLDER NAME | stop FOLDER" >&2
  exit 2
  ;;
esac
