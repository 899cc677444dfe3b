#!/usr/bin/env bash
# Checks the systemd units of deploy/systemd (or of DIR) with systemd's own
# tools; needs no running systemd:
#   systemd-analyze security --offline=yes   each service's exposure score,
#                                            which must stay below 2.0
#   systemd-analyze verify                   syntax, references, and that the
#                                            commands exist (so only where the
#                                            packages are installed: pass
#                                            --verify, as deploy/package_test.sh
#                                            does after installing them)
# Usage: deploy/check-units.sh [--verify] [DIR]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
verify=0
if [ "${1:-}" = --verify ]; then
  verify=1
  shift
fi
dir="${1:-$root/deploy/systemd}"
max_exposure=2.0

if ! command -v systemd-analyze >/dev/null; then
  echo "check-units: systemd-analyze is missing (apt-get install systemd)" >&2
  exit 1
fi
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT

status=0
for unit in "$dir"/*.service; do
  name="$(basename "$unit")"
  # A template is scored as one of its instances.
  scored="$tmp/${name/@./@check.}"
  cp "$unit" "$scored"
  out="$(systemd-analyze security --offline=yes --no-pager "$scored" 2>&1)" || true
  score="$(printf '%s\n' "$out" | sed -n 's/^→ Overall exposure level for .*: \([0-9.]*\) .*$/\1/p')"
  if [ -z "$score" ]; then
    echo "check-units: FAIL $name: no exposure score from systemd-analyze security:" >&2
    printf '%s\n' "$out" >&2
    status=1
  elif awk -v s="$score" -v m="$max_exposure" 'BEGIN { exit !(s >= m) }'; then
    echo "check-units: FAIL $name: exposure $score >= $max_exposure" >&2
    printf '%s\n' "$out" | grep '✗' >&2 || true
    status=1
  else
    echo "check-units: $name exposure $score (< $max_exposure)"
  fi
done

if [ "$verify" = 1 ]; then
  for unit in "$dir"/*.service "$dir"/*.timer; do
    if out="$(systemd-analyze verify --man=no "$unit" 2>&1)" && [ -z "$out" ]; then
      echo "check-units: $(basename "$unit") verify OK"
    else
      echo "check-units: FAIL $(basename "$unit"): systemd-analyze verify says:" >&2
      printf '%s\n' "$out" >&2
      status=1
    fi
  done
fi
exit "$status"
