#!/usr/bin/env bash
# Renders a `handclasp report` HTML file in a real browser (Debian's
# chromium, headless) to a PNG, to check how it looks. Not part of CI
# (chromium is a big package); run it by hand after changing the report.
#
#   deploy/check-report.sh [REPORT.html] [OUT.png]
#   deploy/check-report.sh --all [OUT.png]
#
# Without REPORT.html it first makes a demo: builds handclaspd and handclasp
# if needed, starts handclaspd on loopback (a free port, a fresh SQLite file in
# a temporary folder), records a small history in a cell (three sessions,
# four versions a few seconds apart, two activations, one rejection, one
# point knocked by 25 mm and solved robustly) and writes its report next to
# OUT.png. OUT.png defaults to ./report.png. With --all it records a demo
# plant instead (four cells: calibrated, a candidate waiting, a rejected
# recalibration, never calibrated), writes `handclasp report --all` next to
# OUT.png, checks the page's order (most urgent first) and its links, and
# renders it. Installs chromium with apt-get
# when it is missing (idempotent; needs root or sudo). Works from any folder.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${HANDCLASP_BUILD_DIR:-$root/build}"
all=0
if [ "${1:-}" = "--all" ]; then
  all=1
  shift
  set -- "" "$@"
fi
report="${1:-}"
png="$(realpath -m "${2:-report.png}")"

if ! command -v chromium >/dev/null 2>&1; then
  echo "installing Debian's chromium (once)"
  sudo_cmd=""
  [ "$(id -u)" -ne 0 ] && sudo_cmd="sudo"
  $sudo_cmd apt-get update
  DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y --no-install-recommends chromium
fi

tmp="$(mktemp -d)"
server_pid=""
cleanup() {
  local status=$?
  if [ -n "$server_pid" ] && kill -0 "$server_pid" 2>/dev/null; then
    kill -TERM "$server_pid"
    wait "$server_pid" || true
  fi
  rm -rf "$tmp"
  exit "$status"
}
trap cleanup EXIT

if [ -z "$report" ]; then
  "$root/deploy/build.sh" handclaspd handclasp
  handclaspd="$build/server/handclaspd"
  handclasp="$build/client/cli/handclasp"
  "$handclaspd" --listen 127.0.0.1:0 --db "$tmp/demo.db" >"$tmp/server.out" 2>"$tmp/server.log" &
  server_pid=$!
  server=""
  for _ in $(seq 1 300); do
    server="$(sed -n 's/^listening on \(.*\)$/\1/p' "$tmp/server.out" | head -n 1)"
    [ -n "$server" ] && break
    kill -0 "$server_pid" 2>/dev/null || { cat "$tmp/server.log" >&2; exit 1; }
    sleep 0.1
  done
  [ -n "$server" ] || { echo "handclaspd did not start" >&2; exit 1; }
  export HANDCLASP_ACTOR="${HANDCLASP_ACTOR:-check-report}"
  hc() { "$handclasp" --server "$server" "$@"; }
  json_field() { sed -n "s/^  \"$1\": \"\{0,1\}\([^\",]*\)\"\{0,1\},\{0,1\}$/\1/p" | head -n 1; }
  for _ in $(seq 1 100); do hc --timeout 1 cell list >/dev/null 2>&1 && break; sleep 0.1; done

  example="$root/deploy/examples/floor_wall_12.csv"
  session() { hc --format json session open --cell "$1" | json_field session; }
  if [ "$all" = 1 ]; then
    for c in ok-line-1 waiting-line-2 rejected-line-4 new-line-5; do
      hc cell create --cell "$c" --mount1 floor --mount2 wall --display-name "Cell <$c>" >/dev/null
    done
    s="$(session ok-line-1)"
    hc point import --cell ok-line-1 --session "$s" "$example" >/dev/null
    hc solve --cell ok-line-1 --session "$s" --method optimal >/dev/null
    hc activate --cell ok-line-1 --version 1 --reason commissioning >/dev/null
    hc solve --cell ok-line-1 --session "$s" --method paper >/dev/null
    hc activate --cell ok-line-1 --version 2 --reason "paper check" >/dev/null
    s="$(session waiting-line-2)"
    hc point import --cell waiting-line-2 --session "$s" "$example" >/dev/null
    hc solve --cell waiting-line-2 --session "$s" >/dev/null
    s="$(session rejected-line-4)"
    hc point import --cell rejected-line-4 --session "$s" "$example" >/dev/null
    hc solve --cell rejected-line-4 --session "$s" >/dev/null
    hc activate --cell rejected-line-4 --version 1 --reason commissioning >/dev/null
    hc solve --cell rejected-line-4 --session "$s" --method paper >/dev/null
    hc reject --cell rejected-line-4 --version 2 --reason "drift beyond 0.5 mm <limit>" >/dev/null
    report="$(dirname "$png")/$(basename "$png" .png).html"
    hc report --all -o "$report" >/dev/null
    # Most urgent first: a candidate with nothing active, the rejected
    # recalibration, the new cell, then the calibrated one.
    order="$(grep -o 'data-cell="[^"]*"' "$report" | sed 's/data-cell="\(.*\)"/\1/' | tr '\n' ' ')"
    expected="waiting-line-2 rejected-line-4 new-line-5 ok-line-1 "
    [ "$order" = "$expected" ] || { echo "order: '$order', expected '$expected'" >&2; exit 1; }
    for c in ok-line-1 waiting-line-2 rejected-line-4 new-line-5; do
      f="$(dirname "$report")/$(basename "$report" .html).$c.html"
      grep -q "href=\"$(basename "$f")\"" "$report" || { echo "no link to $f" >&2; exit 1; }
      [ -s "$f" ] || { echo "no cell report $f" >&2; exit 1; }
    done
    grep -q 'Cell &lt;ok-line-1&gt;' "$report" || { echo "display name not escaped" >&2; exit 1; }
  fi
fi
if [ -z "$report" ]; then
  hc cell create --cell demo-line-3 --mount1 floor --mount2 wall --model1 "IRB 6700" \
    --model2 "IRB 4600" --name1 "R1 floor" --name2 "R2 wall" \
    --display-name "Line 3 <welding>" >/dev/null
  session() { hc --format json session open --cell demo-line-3 | json_field session; }
  s1="$(session)"
  hc point import --cell demo-line-3 --session "$s1" "$example" >/dev/null
  hc solve --cell demo-line-3 --session "$s1" --method optimal --label commissioning >/dev/null
  hc activate --cell demo-line-3 --version 1 --reason "commissioning" >/dev/null
  sleep 3
  # A second campaign: every reading shifted by 0.8 mm in robot 1's x.
  s2="$(session)"
  awk -F, 'BEGIN{OFS=","} /^#/ || /^point/ {print; next} {$2 = $2 + 0.8; print}' \
    "$example" >"$tmp/shifted.csv"
  hc point import --cell demo-line-3 --session "$s2" "$tmp/shifted.csv" >/dev/null
  hc solve --cell demo-line-3 --session "$s2" --method paper --label "paper check" >/dev/null
  hc reject --cell demo-line-3 --version 2 --reason "paper estimator <only for traceability>" \
    >/dev/null
  sleep 2
  hc solve --cell demo-line-3 --session "$s2" --method optimal --label "after gripper swap" \
    >/dev/null
  hc activate --cell demo-line-3 --version 3 --reason "after gripper swap" >/dev/null
  sleep 3
  # A third: point 5 knocked by 25 mm, solved robustly (an outlier).
  s3="$(session)"
  awk -F, 'BEGIN{OFS=","} /^#/ || /^point/ {print; next} $1 == 5 {$4 = $4 + 25} {print}' \
    "$example" >"$tmp/knocked.csv"
  hc point import --cell demo-line-3 --session "$s3" "$tmp/knocked.csv" >/dev/null
  hc solve --cell demo-line-3 --session "$s3" --method robust --label "monthly check" >/dev/null
  report="$(dirname "$png")/$(basename "$png" .png).html"
  hc report --cell demo-line-3 -o "$report"
fi

report="$(realpath "$report")"
chromium --headless --no-sandbox --disable-gpu --disable-quic --no-first-run \
  --disable-background-networking --disable-component-update --disable-sync \
  --user-data-dir="$tmp/chromium" --hide-scrollbars --screenshot="$png" \
  --window-size=1200,3400 "file://$report" 2>"$tmp/chromium.log" || {
  cat "$tmp/chromium.log" >&2
  exit 1
}
[ -s "$png" ] || { echo "chromium wrote no screenshot" >&2; exit 1; }
echo "rendered $report -> $png"
