#!/usr/bin/env bash
# A throw-away PostgreSQL cluster for the tests (Debian's postgresql package).
#
#   deploy/pg-cluster.sh start DIR   initdb in DIR/data, start it on a free
#                                    loopback port and a Unix socket in DIR,
#                                    create the role `handclasp` (password in
#                                    DIR/password, a libpq password file in
#                                    DIR/pgpass) and write DIR/env, which sets
#                                    HANDCLASP_TEST_PG_URI and PGPASSFILE
#   deploy/pg-cluster.sh stop DIR    stop it (immediately) and remove DIR
#
# As root the server runs as the `postgres` user (initdb refuses root).
# Connections over TCP need the password (scram-sha-256), so the tests use
# the same password file path an operator would; the socket is trusted for
# the cluster's own superuser only. fsync stays on: the crash tests and the
# write benchmark measure a durable database.
set -euo pipefail

pg_bin="${HANDCLASP_PG_BIN:-$(ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -1)}"
if [ -z "$pg_bin" ] || [ ! -x "$pg_bin/initdb" ]; then
  echo "pg-cluster: no PostgreSQL server binaries (apt-get install postgresql)" >&2
  exit 1
fi

cmd="${1:-}"
dir="${2:-}"
if [ -z "$cmd" ] || [ -z "$dir" ]; then
  echo "usage: deploy/pg-cluster.sh start|stop DIR" >&2
  exit 2
fi

as_owner() {
  if [ "$(id -u)" -eq 0 ]; then
    runuser -u postgres -- "$@"
  else
    "$@"
  fi
}

free_port() {
  python3 - <<'EOF'
import socket
s = socket.socket()
s.bind(("127.0.0.1", 0))
print(s.getsockname()[1])
s.close()
EOF
}

case "$cmd" in
start)
  mkdir -p "$dir"
  dir="$(cd "$dir" && pwd)"
  if [ "$(id -u)" -eq 0 ]; then chown postgres: "$dir"; fi
  chmod 700 "$dir"
  as_owner "$pg_bin/initdb" -D "$dir/data" -U postgres --auth-local=trust \
    --auth-host=scram-sha-256 -E UTF8 --locale=C.UTF-8 >"$dir/initdb.log" 2>&1 || {
    cat "$dir/initdb.log" >&2
    exit 1
  }
  port="$(free_port)"
  cat >>"$dir/data/postgresql.conf" <<EOF
listen_addresses = '127.0.0.1'
port = $port
unix_socket_directories = '$dir'
max_connections = 400
shared_buffers = 128MB
fsync = on
synchronous_commit = on
log_min_messages = warning
EOF
  as_owner "$pg_bin/pg_ctl" -D "$dir/data" -l "$dir/server.log" -w -t 60 start >/dev/null || {
    cat "$dir/server.log" >&2
    exit 1
  }
  password="$(head -c 18 /dev/urandom | base64 | tr -d '/+=')"
  as_owner "$pg_bin/psql" -h "$dir" -p "$port" -U postgres -d postgres -qAt \
    -c "CREATE ROLE handclasp LOGIN CREATEDB PASSWORD '$password'" >/dev/null
  umask 077
  printf '%s\n' "$password" >"$dir/password"
  printf '127.0.0.1:%s:*:handclasp:%s\n' "$port" "$password" >"$dir/pgpass"
  if [ "$(id -u)" -eq 0 ]; then chown root: "$dir/password" "$dir/pgpass"; chmod 755 "$dir"; fi
  cat >"$dir/env" <<EOF
export HANDCLASP_TEST_PG_URI='postgresql://handclasp@127.0.0.1:$port/postgres'
export HANDCLASP_TEST_PG_DIR='$dir'
export HANDCLASP_TEST_PG_BIN='$pg_bin'
export PGPASSFILE='$dir/pgpass'
EOF
  echo "pg-cluster: PostgreSQL $("$pg_bin/postgres" --version | awk '{print $3}') on 127.0.0.1:$port ($dir)"
  ;;
stop)
  if [ -d "$dir/data" ]; then
    as_owner "$pg_bin/pg_ctl" -D "$dir/data" -m immediate -w stop >/dev/null 2>&1 || true
  fi
  rm -rf "$dir"
  ;;
*)
  echo "usage: deploy/pg-cluster.sh start|stop DIR" >&2
  exit 2
  ;;
esac
