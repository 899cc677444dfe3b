#!/usr/bin/env bash
# The finite demo (deploy/run.sh --demo runs it; it stops by itself, so CI
# and scripts may use it). Builds handclaspd and handclasp if needed, then:
#   1. an offline solve of a shipped example (robot 1 on the floor, robot 2 on
#      a wall; 12 handclasp points with 0.5 mm noise from the paper's pose);
#   2. starts handclaspd on loopback (a free port) with a fresh SQLite file
#      under ./var, creates a demo cell, opens a session, pushes the example
#      through the CLI (twice: the second import is a replay that stores
#      nothing), solves, activates the result and prints the history and the audit log;
#   3. stops the server (SIGTERM; it must exit 0), also on errors.
# Works from any directory.
# Usage: deploy/run.sh --demo [EXAMPLE.csv [MODEL]]    (MODEL default floor:wall)
#        deploy/demo.sh [EXAMPLE.csv [MODEL]]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
points_arg="${1:-$root/deploy/examples/floor_wall_12.csv}"
points="$(cd "$(dirname "$points_arg")" && pwd)/$(basename "$points_arg")"
model="${2:-floor:wall}"
mount1="${model%%:*}"
mount2="${model#*:}"

# shellcheck source=deploy/serve-common.sh
. "$root/deploy/serve-common.sh"
build_programs

section() {
  printf '\n==== %s ====\n' "$1"
}
# Prints and runs one CLI command against the demo server.
hc() {
  printf '\n$ handclasp %s\n' "$*"
  "$handclasp" --server "$server" "$@"
}

echo "Example: $points (model $model)"
grep '^# True pose' "$points" | sed 's/^# /  /' || true

section "1. offline solve (no server)"
printf '$ handclasp solve --points %s --mount %s --method optimal\n\n' "$points" "$model"
"$handclasp" solve --points "$points" --mount "$model" --method optimal

section "2. the service: handclaspd with an embedded SQLite file"
var="$root/var"
mkdir -p "$var"
rm -f "$var"/demo-*.db "$var"/demo-*.db-wal "$var"/demo-*.db-shm "$var"/demo-*.log
stamp="$(date +%Y%m%d-%H%M%S)"
db="$var/demo-$stamp.db"
log="$var/demo-$stamp.log"
out="$var/demo-$stamp.out"

server_pid=""
stop_server() {
  local status=$?
  if [ -n "$server_pid" ] && kill -0 "$server_pid" 2>/dev/null; then
    kill -TERM "$server_pid"
    local code=0
    wait "$server_pid" || code=$?
    server_pid=""
    if [ "$code" -ne 0 ]; then
      echo "handclaspd exited with status $code (log: $log)" >&2
      [ "$status" -eq 0 ] && status=1
    else
      echo "handclaspd stopped (SIGTERM, exit 0)"
    fi
  fi
  rm -f "$out"
  exit "$status"
}
trap stop_server EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

export HANDCLASP_ACTOR="${HANDCLASP_ACTOR:-demo}"
start_server "$out" "$log" --listen 127.0.0.1:0 --db "$db" || exit 1
echo "handclaspd (pid $server_pid) listening on $server, database $db"

hc cell create --cell demo --mount1 "$mount1" --mount2 "$mount2" \
  --model1 "robot 1" --model2 "robot 2"
printf '\n$ handclasp session open --cell demo --format json\n'
session_json="$("$handclasp" --server "$server" session open --cell demo --format json)"
echo "$session_json"
session="$(printf '%s\n' "$session_json" | sed -n 's/^  "session": "\([^"]*\)",\{0,1\}$/\1/p')"
[ -n "$session" ] || { echo "no session id in the answer" >&2; exit 1; }

hc point import --cell demo --session "$session" "$points"
hc point import --cell demo --session "$session" "$points" | sed -n 1,3p

printf '\n$ handclasp solve --cell demo --session %s --method optimal --format json\n' "$session"
solve_json="$("$handclasp" --server "$server" solve --cell demo --session "$session" \
  --method optimal --format json)"
version="$(printf '%s\n' "$solve_json" | sed -n 's/^  "version": \([0-9]*\),\{0,1\}$/\1/p')"
state="$(printf '%s\n' "$solve_json" | sed -n 's/^  "state": "\([A-Z]*\)",\{0,1\}$/\1/p')"
[ -n "$version" ] || { echo "no version in the answer" >&2; exit 1; }
echo "stored calibration version $version ($state)"

hc show --cell demo --version "$version"
hc activate --cell demo --version "$version" --reason "demo: first calibration"
hc history --cell demo
hc audit --cell demo

section "3. stop the server"
