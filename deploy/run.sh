#!/usr/bin/env bash
# The main job, run the way it runs in a plant: builds handclaspd and
# handclasp if needed, starts handclaspd with the packaged config
# (deploy/packaging/handclaspd.toml) on the embedded SQLite file
# ./var/handclasp.db, loads a demo cell on the first start (the example
# points through the CLI, solved and activated), prints the CLI commands to
# try and keeps serving until Ctrl-C, which stops it cleanly (SIGTERM: calls
# drain, exit 0). The database stays in ./var for the next start.
#
# Usage: deploy/run.sh [--listen HOST:PORT]     serve (default 127.0.0.1:50051)
#        deploy/run.sh --demo [EXAMPLE.csv [MODEL]]
#                                               the finite demo (deploy/demo.sh):
#                                               a fresh database, stops by itself
# Works from any directory. The server's log: ./var/handclaspd.log.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
if [ "${1:-}" = --demo ]; then
  shift
  exec "$root/deploy/demo.sh" "$@"
fi
listen="127.0.0.1:50051"
while [ $# -gt 0 ]; do
  case "$1" in
    --listen)
      [ $# -ge 2 ] || { echo "run.sh: --listen needs HOST:PORT" >&2; exit 2; }
      listen="$2"
      shift 2
      ;;
    *)
      echo "usage: deploy/run.sh [--listen HOST:PORT] | --demo [EXAMPLE.csv [MODEL]]" >&2
      exit 2
      ;;
  esac
done
# shellcheck source=deploy/serve-common.sh
. "$root/deploy/serve-common.sh"
build_programs
config="$root/deploy/packaging/handclaspd.toml"

var="$root/var"
db="$var/handclasp.db"
log="$var/handclaspd.log"
out="$var/handclaspd.out"
mkdir -p "$var"
first_start=0
[ -e "$db" ] || first_start=1

server_pid=""
tail_pid=""
stop() {
  local status=$?
  trap - EXIT INT TERM
  [ -n "$tail_pid" ] && kill "$tail_pid" 2>/dev/null
  if [ -n "$server_pid" ] && kill -0 "$server_pid" 2>/dev/null; then
    echo
    echo "stopping handclaspd (SIGTERM) ..."
    kill -TERM "$server_pid"
    local code=0
    wait "$server_pid" || code=$?
    if [ "$code" -ne 0 ]; then
      echo "handclaspd exited with status $code (log: $log)" >&2
      [ "$status" -eq 0 ] && status=1
    else
      echo "handclaspd stopped (exit 0); the database stays in $db"
    fi
  fi
  rm -f "$out"
  exit "$status"
}
trap stop EXIT
# Ctrl-C: a clean stop, exit 0.
trap 'exit 0' INT
trap 'exit 143' TERM

# The packaged config; the flags put the database and the address here
# (flags win over the file). `kill -HUP PID` re-reads it.
start_server "$out" "$log" --config "$config" --db "$db" --listen "$listen" || exit 1
export HANDCLASP_ACTOR="${HANDCLASP_ACTOR:-plant-operator}"
hc() { "$handclasp" --server "$server" "$@"; }

if [ "$first_start" = 1 ]; then
  echo "First start: loading the demo cell (deploy/examples/floor_wall_12.csv) ..."
  hc cell create --cell demo --mount1 floor --mount2 wall --model1 "robot 1" --model2 "robot 2" \
    >/dev/null
  session="$(hc session open --cell demo --format json |
    sed -n 's/^  "session": "\([^"]*\)",\{0,1\}$/\1/p')"
  [ -n "$session" ] || { echo "no session id in the answer" >&2; exit 1; }
  hc point import --cell demo --session "$session" "$root/deploy/examples/floor_wall_12.csv" \
    >/dev/null
  version="$(hc solve --cell demo --session "$session" --method optimal --format json |
    sed -n 's/^  "version": \([0-9]*\),\{0,1\}$/\1/p')"
  [ -n "$version" ] || { echo "no version in the solve's answer" >&2; exit 1; }
  hc activate --cell demo --version "$version" --reason "demo: first calibration" >/dev/null
  echo "  cell demo, session $session, calibration version $version active"
else
  session="$(hc session list --cell demo --format json 2>/dev/null |
    sed -n 's/^ *"session": "\([^"]*\)",\{0,1\}$/\1/p' | head -n 1)" || true
fi
session="${session:-SESSION}"

cli="$handclasp --server $server"
[ "$handclasp" = "$root/build/client/cli/handclasp" ] && cli="build/client/cli/handclasp --server $server"
cat <<EOF

handclaspd (pid $server_pid) serves on $server, database $db.
Try, in another terminal (from $root):

  $cli cell list
  $cli history --cell demo
  $cli show --cell demo --active
  $cli export --cell demo --active --convention kuka
  $cli solve --cell demo --session $session --method robust
  $cli compare --cell demo --from 1 --to 2
  $cli audit --cell demo
  $cli report --cell demo -o var/demo.html
  $cli watch --cell demo          (then activate a version elsewhere)

Re-read the config (log level, tokens): kill -HUP $server_pid
Stop: Ctrl-C. The server's log follows ($log):

EOF
tail -n 0 -f --pid="$server_pid" "$log" &
tail_pid=$!
code=0
wait "$server_pid" || code=$?
server_pid=""
echo "handclaspd exited by itself with status $code (log: $log)" >&2
exit 1
