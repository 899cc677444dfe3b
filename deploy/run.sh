#!/usr/bin/env bash
# Builds `handclasp` if needed and runs an offline demo calibration on an
# example file (robot 1 on the floor, robot 2 on a wall; 12 handclasp points
# with 0.5 mm noise, generated from the paper's true pose), printing the
# result as a table, as JSON, and with the paper's estimator for comparison.
# Works from any directory.
# Usage: deploy/run.sh [EXAMPLE.csv [MODEL]]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${HANDCLASP_BUILD_DIR:-$root/build}"
points="${1:-$root/deploy/examples/floor_wall_12.csv}"
mount="${2:-floor:wall}"

"$root/deploy/build.sh" handclasp
handclasp="$build/client/cli/handclasp"

section() {
  printf '\n==== %s ====\n' "$1"
  printf '$ handclasp %s\n\n' "${*:2}"
}

echo "Offline demo calibration: $points (model $mount)"
echo "True pose of the example (from its header):"
grep '^# True pose' "$points" | sed 's/^# /  /' || true

section "optimal estimator (default), table" \
  solve --points "$points" --mount "$mount"
"$handclasp" solve --points "$points" --mount "$mount"

section "optimal estimator, JSON" \
  solve --points "$points" --mount "$mount" --format json
"$handclasp" solve --points "$points" --mount "$mount" --format json

section "paper estimator (Gan, Dai, Dong 2014), table" \
  solve --points "$points" --mount "$mount" --method paper
"$handclasp" solve --points "$points" --mount "$mount" --method paper
