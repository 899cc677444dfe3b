#!/usr/bin/env bash
# The test command: installs what is missing, builds, runs every test through
# CTest and prints the output of the failures, tests the Debian packages
# (deploy/package_test.sh), then fuzzes (deploy/fuzz.sh).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${HANDCLASP_BUILD_DIR:-$root/build}"

"$root/deploy/build.sh"

# Lints the project's own code before the tests: clang-format, then
# clang-tidy (.clang-tidy; about 9 min on 2 cores), see deploy/lint.sh.
# HANDCLASP_TIDY=0 skips clang-tidy, HANDCLASP_LINT=0 both.
if [ "${HANDCLASP_LINT:-1}" != 0 ]; then
  HANDCLASP_TIDY="${HANDCLASP_TIDY:-1}" "$root/deploy/lint.sh" "$build"
fi

(cd "$build" && ctest --output-on-failure -j"${HANDCLASP_JOBS:-2}" --timeout 600 "$@")

# The Debian packages on this machine: build, install, run, a consumer
# build, purge (deploy/package_test.sh; root or sudo). HANDCLASP_PACKAGE_TEST=0
# skips it.
if [ "${HANDCLASP_PACKAGE_TEST:-1}" != 0 ]; then
  "$root/deploy/package_test.sh"
fi

# Then every fuzzer for HANDCLASP_FUZZ_SECONDS (default 60; 0 skips), in its
# own clang build (README, "Fuzzing").
fuzz_seconds="${HANDCLASP_FUZZ_SECONDS:-60}"
if [ "$fuzz_seconds" != 0 ]; then
  "$root/deploy/fuzz.sh" "$fuzz_seconds"
fi
