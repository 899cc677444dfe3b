#!/usr/bin/env bash
# The test command: installs what is missing, builds, runs every test through
# CTest and prints the output of the failures.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${HANDCLASP_BUILD_DIR:-$root/build}"

"$root/deploy/build.sh"

cd "$build"
ctest --output-on-failure -j"${HANDCLASP_JOBS:-2}" --timeout 600 "$@"
