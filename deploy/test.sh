#!/usr/bin/env bash
# The test command: installs what is missing, builds, runs every test through
# CTest and prints the output of the failures, then fuzzes (deploy/fuzz.sh).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${HANDCLASP_BUILD_DIR:-$root/build}"

"$root/deploy/build.sh"

(cd "$build" && ctest --output-on-failure -j"${HANDCLASP_JOBS:-2}" --timeout 600 "$@")

# Then every fuzzer for HANDCLASP_FUZZ_SECONDS (default 60; 0 skips), in its
# own clang build (README, "Fuzzing").
fuzz_seconds="${HANDCLASP_FUZZ_SECONDS:-60}"
if [ "$fuzz_seconds" != 0 ]; then
  "$root/deploy/fuzz.sh" "$fuzz_seconds"
fi
