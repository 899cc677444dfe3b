# Shared by deploy/run.sh and deploy/demo.sh (sourced, not run): building the
# two programs and starting handclaspd in the background. Expects $root.

# Builds handclaspd and handclasp if needed (deploy/build.sh) and sets
# $build, $handclaspd and $handclasp. The service targets need
# HANDCLASP_BUILD_SERVICE=ON (the default); a build folder configured without
# it is switched on once.
build_programs() {
  build="${HANDCLASP_BUILD_DIR:-$root/build}"
  if [ -f "$build/CMakeCache.txt" ] &&
    grep -q '^HANDCLASP_BUILD_SERVICE:BOOL=OFF' "$build/CMakeCache.txt"; then
    cmake -S "$root" -B "$build" -DHANDCLASP_BUILD_SERVICE=ON >/dev/null
  fi
  "$root/deploy/build.sh" handclaspd handclasp
  handclaspd="$build/server/handclaspd"
  handclasp="$build/client/cli/handclasp"
}

# start_server OUT LOG ARG...: starts "$handclaspd ARG..." in the background,
# its stdout to OUT, its stderr appended to LOG; sets $server_pid and, once
# it printed "listening on ADDRESS", $server; then waits (at most 10 s) until
# the CLI gets an answer from it. Returns 1, with the end of LOG, when the
# server exits or prints no address within 30 s ($server_pid is then empty
# or still set to the process to stop).
start_server() {
  local out="$1" log="$2"
  shift 2
  "$handclaspd" "$@" >"$out" 2>>"$log" &
  server_pid=$!
  server=""
  for _ in $(seq 1 300); do
    server="$(sed -n 's/^listening on \(.*\)$/\1/p' "$out" | head -n 1)"
    [ -n "$server" ] && break
    if ! kill -0 "$server_pid" 2>/dev/null; then
      server_pid=""
      echo "handclaspd did not start; the end of $log:" >&2
      tail -n 20 "$log" >&2
      return 1
    fi
    sleep 0.1
  done
  if [ -z "$server" ]; then
    echo "handclaspd printed no address within 30 s (log: $log)" >&2
    return 1
  fi
  for _ in $(seq 1 100); do
    "$handclasp" --server "$server" --timeout 1 cell list >/dev/null 2>&1 && return 0
    sleep 0.1
  done
  return 0
}
