#!/usr/bin/env bash
# The test command: installs what is missing, builds, runs every test through
# CTest and prints the output of the failures, runs the concurrent tests under
# ThreadSanitizer (deploy/tsan.sh), tests the Debian packages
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

# A throw-away PostgreSQL cluster (deploy/pg-cluster.sh): the store contract
# suite, the PostgreSQL engine's own tests and the end-to-end tests marked
# for it run against it too. Stopped and removed when this script ends, also
# on failure or Ctrl-C. HANDCLASP_TEST_PG_URI set already: that cluster is
# used instead (and left alone).
if [ -z "${HANDCLASP_TEST_PG_URI:-}" ]; then
  pg_dir="$(mktemp -d /tmp/handclasp-pg.XXXXXX)"
  trap '"$root/deploy/pg-cluster.sh" stop "$pg_dir"' EXIT
  trap 'exit 130' INT TERM
  "$root/deploy/pg-cluster.sh" start "$pg_dir"
  # shellcheck source=/dev/null
  . "$pg_dir/env"
fi

(cd "$build" && ctest --output-on-failure -j"${HANDCLASP_JOBS:-2}" --timeout 600 "$@")

# Under CI (CI=true) a skipped test fails the run: a guarantee whose test
# skipped (a tmpfs it could not mount, a build without the test failpoints)
# was not proven. CTest counts a GoogleTest skip as passed, so the log says.
if [ "${CI:-}" = true ]; then
  skipped="$(grep -E '^\[  SKIPPED \] [A-Za-z]' "$build/Testing/Temporary/LastTest.log" |
    sort -u || true)"
  if [ -n "$skipped" ]; then
    echo "test.sh: CI=true and these tests skipped (a skip is a failure in CI):" >&2
    echo "$skipped" >&2
    exit 1
  fi
fi

# ThreadSanitizer: the store, handclaspd and the end-to-end tests with
# concurrency, in their own clang build (deploy/tsan.sh, README
# "ThreadSanitizer"; cold about 20 min on the shared 2-core machine (18 min of
# CPU), warm 2-5 min). Any TSan report fails the run, and so does a canary
# race it does not report.
# HANDCLASP_TSAN=0 skips it.
if [ "${HANDCLASP_TSAN:-1}" != 0 ]; then
  "$root/deploy/tsan.sh"
fi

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
