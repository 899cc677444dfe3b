#!/usr/bin/env bash
# The Debian packages as a plant server meets them, on this machine:
#   1. checks the systemd units' exposure (deploy/check-units.sh);
#   2. builds what the packages hold and the packages (`cpack` in the build
#      folder: handclasp-server, handclasp-client in build/packages/);
#   3. installs both (apt-get install ./*.deb), checks the system user, the
#      conffile, the Depends from dpkg-shlibdeps, and verifies the installed
#      units (systemd-analyze verify);
#   4. runs the installed handclaspd with the packaged config: under systemd
#      when systemd is PID 1 (a drop-in moves it to a free port), otherwise
#      the binary itself as user handclasp with
#      --config /etc/handclasp/handclaspd.toml --listen 127.0.0.1:0, with tokens;
#   5. builds tests/package/consumer against the installed CMake package
#      (find_package(handclasp), handclasp::client) and runs it: it creates
#      a cell and reads it back;
#   6. runs the installed recalibration job script the way
#      handclasp-recalibrate@CELL.service does (the job token as a systemd
#      credential file), which must activate a new calibration;
#   7. stops the server, purges both packages and checks that the data
#      folder /var/lib/handclasp is kept; then installs and purges the server
#      once more with HANDCLASP_PURGE_DATA=yes, which must remove it.
# Needs root (apt-get, dpkg): as another user it uses sudo when it can, and
# otherwise skips, except with CI=true, where that is a failure. Idempotent;
# everything it installed or made is removed again, also on failure (trap).
# It refuses to run where handclasp-server was installed by someone else.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${HANDCLASP_BUILD_DIR:-$root/build}"
marker=/var/lib/handclasp/.handclasp-package-test

step() { printf '\n== package_test: %s (at %d s)\n' "$*" "$SECONDS"; }
fail() {
  echo "package_test: FAIL: $*" >&2
  exit 1
}

if [ "$(id -u)" -eq 0 ]; then
  SUDO=()
elif command -v sudo >/dev/null && sudo -n true 2>/dev/null; then
  SUDO=(sudo -n)
elif [ "${CI:-}" = true ]; then
  fail "installing packages needs root or password-less sudo, and CI=true"
else
  echo "package_test: SKIPPED: installing packages needs root or password-less sudo"
  exit 0
fi
as_root() { "${SUDO[@]}" "$@"; }

installed() { dpkg-query -W -f='${Status}' "$1" 2>/dev/null | grep -q 'install ok installed'; }

# Outside $tmp: under systemd the service has its own /tmp (PrivateTmp=).
tokens=/etc/handclasp/package-test.tokens
dropin=/run/systemd/system/handclaspd.service.d/package-test.conf

# Everything this script installs or makes on the system, gone again.
remove_everything() {
  as_root rm -f "$tokens"
  for p in handclasp-client handclasp-server; do
    if dpkg-query -W "$p" >/dev/null 2>&1; then
      as_root env DEBIAN_FRONTEND=noninteractive HANDCLASP_PURGE_DATA=yes \
        dpkg --purge "$p" >/dev/null
    fi
  done
  as_root rm -rf /var/lib/handclasp
  as_root rmdir /etc/handclasp 2>/dev/null || true
  if getent passwd handclasp >/dev/null; then
    as_root deluser --system --quiet handclasp >/dev/null 2>&1 || true
  fi
  if getent group handclasp >/dev/null; then
    as_root delgroup --system --quiet handclasp >/dev/null 2>&1 || true
  fi
}

# A leftover of an earlier run of this script (its marker in the data
# folder) is removed; a real installation, or data kept from one, is not
# touched.
if installed handclasp-server || installed handclasp-client || [ -e /var/lib/handclasp ]; then
  if [ -e "$marker" ]; then
    step "removing what an earlier run left"
    remove_everything
  else
    fail "handclasp is or was installed on this machine (packages or /var/lib/handclasp);" \
      "this test would remove it: purge it yourself first"
  fi
fi

tmp="$(mktemp -d /tmp/handclasp-package-test.XXXXXX)"
server_pid=""
systemd_run=0
touched_system=0

cleanup() {
  local status=$?
  set +e
  if [ -n "$server_pid" ] && kill -0 "$server_pid" 2>/dev/null; then
    as_root kill -TERM "$server_pid"
    wait "$server_pid" 2>/dev/null
  fi
  if [ "$systemd_run" = 1 ]; then
    as_root systemctl stop handclaspd.service
    as_root rm -f "$dropin"
    as_root systemctl daemon-reload
  fi
  [ "$touched_system" = 1 ] && remove_everything
  rm -rf "$tmp"
  if [ "$status" -eq 0 ]; then
    echo "package_test: PASS ($SECONDS s)"
  else
    echo "package_test: FAIL (status $status; cleaned up)" >&2
  fi
  exit "$status"
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

step "1. the units' exposure (systemd-analyze security --offline=yes)"
"$root/deploy/check-units.sh"

step "2. build and cpack"
"$root/deploy/build.sh" handclaspd handclasp handclasp_client
rm -rf "$build/packages"
(cd "$build" && cpack -G DEB) >"$tmp/cpack.log" 2>&1 || {
  cat "$tmp/cpack.log" >&2
  fail "cpack"
}
server_deb="$(ls "$build"/packages/handclasp-server_*.deb)"
client_deb="$(ls "$build"/packages/handclasp-client_*.deb)"
for deb in "$server_deb" "$client_deb"; do
  echo "$(basename "$deb"): $(du -h "$deb" | cut -f1)"
done

step "3. install"
touched_system=1
as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$server_deb" "$client_deb" \
  >"$tmp/apt.log" 2>&1 || {
  cat "$tmp/apt.log" >&2
  fail "apt-get install"
}
as_root touch "$marker"  # kept by purge with the data, so a later run knows it
getent passwd handclasp >/dev/null || fail "no system user handclasp after the install"
[ "$(stat -c %U /var/lib/handclasp)" = handclasp ] || fail "/var/lib/handclasp is not handclasp's"
dpkg-query -W -f='${Conffiles}\n' handclasp-server | grep -q '/etc/handclasp/handclaspd.toml' ||
  fail "/etc/handclasp/handclaspd.toml is not a conffile"
for dep in libgrpc++ libprotobuf libsqlite3 adduser; do
  dpkg-query -W -f='${Depends}\n' handclasp-server | grep -q "$dep" ||
    fail "handclasp-server does not depend on $dep: $(dpkg-query -W -f='${Depends}' handclasp-server)"
done
dpkg-query -W -f='${Depends}\n' handclasp-client | grep -q libgrpc++ ||
  fail "handclasp-client does not depend on libgrpc++"
echo "handclasp-server depends on: $(dpkg-query -W -f='${Depends}' handclasp-server)"
tmp_units="$tmp/units"
mkdir -p "$tmp_units"
cp /lib/systemd/system/handclaspd.service /lib/systemd/system/handclasp-recalibrate@.service \
  /lib/systemd/system/handclasp-recalibrate@.timer "$tmp_units/"
"$root/deploy/check-units.sh" --verify "$tmp_units"

step "4. the installed handclaspd with the packaged config"
# Tokens: an admin for the consumer, a job token for the recalibration job.
admin_token="$(openssl rand -hex 32)"
job_token="$(openssl rand -hex 32)"
{
  echo "$(printf '%s\n' "$admin_token" | /usr/bin/handclaspd hash-token) admin name=package-test"
  echo "$(printf '%s\n' "$job_token" | /usr/bin/handclaspd hash-token) job name=recalibration-job"
} | as_root tee "$tokens" >/dev/null
as_root chgrp handclasp "$tokens"
as_root chmod 640 "$tokens"
if [ -d /run/systemd/system ]; then
  # A port nothing answers on (the packaged 50051 may be taken).
  port=""
  for p in $(seq 50151 50250); do
    if ! (exec 3<>"/dev/tcp/127.0.0.1/$p") 2>/dev/null; then
      port="$p"
      break
    fi
  done
  [ -n "$port" ] || fail "no free port in 50151-50250"
  as_root mkdir -p "$(dirname "$dropin")"
  printf '[Service]\nExecStart=\nExecStart=/usr/bin/handclaspd --config /etc/handclasp/handclaspd.toml --listen 127.0.0.1:%s --tokens %s\n' \
    "$port" "$tokens" | as_root tee "$dropin" >/dev/null
  systemd_run=1
  as_root systemctl daemon-reload
  as_root systemctl restart handclaspd.service || {
    as_root journalctl -u handclaspd --no-pager -n 50 >&2
    fail "systemctl restart handclaspd"
  }
  # Type=notify: `restart` returns once handclaspd said READY=1.
  server="127.0.0.1:$port"
  echo "handclaspd.service active (systemd), serving on $server"
else
  echo "(no systemd as PID 1 here: running the installed binary as user handclasp)"
  # Not through as_root: a function run with & is a subshell, and $! would
  # be its pid. setpriv execs handclaspd, so $! is handclaspd's (or sudo's,
  # which passes the signals on).
  "${SUDO[@]}" setpriv --reuid=handclasp --regid=handclasp --init-groups \
    /usr/bin/handclaspd --config /etc/handclasp/handclaspd.toml \
    --listen 127.0.0.1:0 --tokens "$tokens" >"$tmp/server.out" 2>"$tmp/server.log" &
  server_pid=$!
  server=""
  for _ in $(seq 1 200); do
    server="$(sed -n 's/^listening on \(.*\)$/\1/p' "$tmp/server.out" | head -n 1)"
    [ -n "$server" ] && break
    kill -0 "$server_pid" 2>/dev/null || {
      cat "$tmp/server.log" >&2
      fail "the installed handclaspd did not start"
    }
    sleep 0.1
  done
  [ -n "$server" ] || fail "the installed handclaspd printed no address in 20 s"
  grep -q "config /etc/handclasp/handclaspd.toml: .* overridden by flags: listen" \
    "$tmp/server.log" || fail "handclaspd did not log the packaged config: $(cat "$tmp/server.log")"
  grep -q "store: .*/var/lib/handclasp/handclasp.db" "$tmp/server.log" ||
    fail "handclaspd does not use the packaged db path: $(cat "$tmp/server.log")"
  echo "handclaspd (pid $server_pid, user handclasp) serving on $server"
fi

step "5. a consumer project against the installed CMake package"
cmake -S "$root/tests/package/consumer" -B "$tmp/consumer" -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_PREFIX_PATH=/usr >"$tmp/consumer.log" 2>&1 &&
  cmake --build "$tmp/consumer" -j2 >>"$tmp/consumer.log" 2>&1 || {
  cat "$tmp/consumer.log" >&2
  fail "the consumer project does not build against the installed package"
}
grep -q "handclasp_DIR:PATH=/usr/lib/.*cmake/handclasp" "$tmp/consumer/CMakeCache.txt" ||
  fail "the consumer did not find the installed package: $(grep handclasp_DIR "$tmp/consumer/CMakeCache.txt")"
HANDCLASP_TOKEN="$admin_token" "$tmp/consumer/consumer" "$server" pkgtest
hc() { HANDCLASP_TOKEN="$admin_token" /usr/bin/handclasp --server "$server" "$@"; }
hc cell get --cell pkgtest | head -n 3

step "6. the recalibration job (as handclasp-recalibrate@pkgtest.service runs it)"
session="$(hc session open --cell pkgtest --format json | sed -n 's/^  "session": "\([^"]*\)",\{0,1\}$/\1/p')"
[ -n "$session" ] || fail "no session id"
hc point import --cell pkgtest --session "$session" "$root/deploy/examples/floor_wall_12.csv" |
  head -n 1
mkdir -p "$tmp/credentials"
printf '%s\n' "$job_token" >"$tmp/credentials/token"
job() {
  env -i PATH=/usr/bin:/bin HANDCLASP_SESSION="$session" HANDCLASP_SERVER="$server" \
    HANDCLASP_RECALIBRATE_ARGS="--max-rms-mm 5 --activate" "$@" \
    /usr/libexec/handclasp/recalibrate-job pkgtest
}
code=0
job >"$tmp/job-no-token.out" 2>&1 || code=$?
[ "$code" = 6 ] || fail "the job without its credential exited $code, expected 6 (not authenticated)"
job CREDENTIALS_DIRECTORY="$tmp/credentials" || fail "the recalibration job failed"
hc history --cell pkgtest | grep -q ACTIVE || fail "the job activated no calibration"
hc audit --cell pkgtest | grep -q recalibration-job || fail "the audit log does not name the job"

step "7. stop, purge, and the data folder"
if [ "$systemd_run" = 1 ]; then
  as_root systemctl stop handclaspd.service
else
  as_root kill -TERM "$server_pid"
  code=0
  wait "$server_pid" || code=$?
  server_pid=""
  [ "$code" = 0 ] || fail "handclaspd exited $code on SIGTERM"
fi
as_root rm -f "$tokens"
as_root env DEBIAN_FRONTEND=noninteractive apt-get purge -y -qq handclasp-server handclasp-client \
  >"$tmp/purge.log" 2>&1 || {
  cat "$tmp/purge.log" >&2
  fail "apt-get purge"
}
grep 'kept the calibration data' "$tmp/purge.log" || fail "purge did not say it kept the data"
[ -s /var/lib/handclasp/handclasp.db ] || fail "purge removed /var/lib/handclasp/handclasp.db"
[ ! -e /etc/handclasp/handclaspd.toml ] || fail "purge left the conffile"
[ ! -e /usr/bin/handclaspd ] && [ ! -e /usr/bin/handclasp ] || fail "purge left the programs"
echo "purged; /var/lib/handclasp/handclasp.db kept ($(du -h /var/lib/handclasp/handclasp.db | cut -f1))"
as_root env DEBIAN_FRONTEND=noninteractive dpkg -i "$server_deb" >"$tmp/dpkg.log" 2>&1 || {
  cat "$tmp/dpkg.log" >&2
  fail "dpkg -i handclasp-server"
}
as_root env HANDCLASP_PURGE_DATA=yes dpkg --purge handclasp-server >"$tmp/purge2.log" 2>&1 || {
  cat "$tmp/purge2.log" >&2
  fail "dpkg --purge with HANDCLASP_PURGE_DATA=yes"
}
[ ! -e /var/lib/handclasp ] || fail "HANDCLASP_PURGE_DATA=yes purge kept /var/lib/handclasp"
echo "purged with HANDCLASP_PURGE_DATA=yes: /var/lib/handclasp removed"
