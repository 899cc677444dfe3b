#!/usr/bin/env bash
# Builds the libFuzzer targets of tests/fuzz (clang-14, ASan + UBSan) in
# ./build-fuzz and runs each for a bounded time, two at a time. Fails on any
# finding (crash, sanitizer report, failed invariant, timeout, out of memory)
# and says where the input that caused it was saved.
# Usage: deploy/fuzz.sh [seconds-per-target]   (default $HANDCLASP_FUZZ_SECONDS, else 60)
#   0 seconds: build, then run only the seed corpus and the regression inputs.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${HANDCLASP_FUZZ_BUILD_DIR:-$root/build-fuzz}"
jobs="${HANDCLASP_JOBS:-2}"
seconds="${1:-${HANDCLASP_FUZZ_SECONDS:-60}}"
targets=(fuzz_points_csv fuzz_pose fuzz_solve_request)

if ! [[ "$seconds" =~ ^[0-9]+$ ]]; then
  echo "usage: deploy/fuzz.sh [seconds-per-target]" >&2
  exit 2
fi

"$root/deploy/install-deps.sh"

export CCACHE_DIR="${CCACHE_DIR:-$HOME/.cache/ccache}"
# As in build.sh: worktrees side by side share the cache.
export CCACHE_BASEDIR="${CCACHE_BASEDIR:-$(dirname "$root")}"
if [ ! -f "$build/CMakeCache.txt" ]; then
  CC=clang-14 CXX=clang++-14 cmake -S "$root" -B "$build" -DHANDCLASP_FUZZ=ON \
    -DCMAKE_BUILD_TYPE=Debug
fi
# Only the fuzzers and what they link (core, io, proto, db, server); not the
# programs or the other tests.
cmake --build "$build" -j"$jobs" --target "${targets[@]}"

# The fuzzers add inputs to their first corpus folder: a scratch copy, so the
# repository's corpus changes only when someone commits to it.
work="$(mktemp -d "${TMPDIR:-/tmp}/handclasp-fuzz.XXXXXX")"
# The targets' scratch files (the SQLite store, fsync'ed per write) go to
# memory when there is /dev/shm, and away with the rest even after a crash.
scratch="$work"
if [ -d /dev/shm ] && [ -w /dev/shm ]; then
  scratch="$(mktemp -d /dev/shm/handclasp-fuzz.XXXXXX)"
fi
trap 'rm -rf "$work" "$scratch"' EXIT
export HANDCLASP_FUZZ_DIR="$scratch"
findings="$build/fuzz-findings"
mkdir -p "$findings"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1}"

run_target() {
  local target="$1"
  local corpus="$work/corpus/$target" artifacts="$findings/$target/"
  mkdir -p "$corpus" "$artifacts"
  cp -r "$root/tests/fuzz/corpus/$target/." "$corpus/"
  local inputs=("$corpus")
  if [ -d "$root/tests/fuzz/regressions/$target" ]; then
    inputs+=("$root/tests/fuzz/regressions/$target")
  fi
  local limits=(-rss_limit_mb=2048 -timeout=10 -print_final_stats=1
                -artifact_prefix="$artifacts")
  if [ -f "$root/tests/fuzz/$target.dict" ]; then
    limits+=(-dict="$root/tests/fuzz/$target.dict")
  fi
  if [ "$seconds" -eq 0 ]; then
    limits+=(-runs=0)
  else
    limits+=(-max_total_time="$seconds")
  fi
  (cd "$work" && "$build/tests/fuzz/$target" "${limits[@]}" "${inputs[@]}") \
    >"$work/$target.log" 2>&1
}

declare -A pid_of
for target in "${targets[@]}"; do
  while [ "$(jobs -rp | wc -l)" -ge "$jobs" ]; do wait -n || true; done
  echo "fuzz: $target for ${seconds}s"
  run_target "$target" &
  pid_of[$target]=$!
done

failed=()
for target in "${targets[@]}"; do
  if wait "${pid_of[$target]}"; then
    # The summary: coverage (cov, ft), corpus size, speed.
    grep -E '^#[0-9]+.*(DONE|INITED)|stat::number_of_executed_units|stat::average_exec_per_sec' \
      "$work/$target.log" | sed "s/^/fuzz: $target: /" || true
  else
    failed+=("$target")
    echo "fuzz: $target FAILED; the end of its log:" >&2
    tail -n 60 "$work/$target.log" >&2
    # What failed and where the input is, in case the trace pushed it out.
    grep -aE 'FUZZ_CHECK|ERROR: |runtime error|Assertion|Test unit written to' \
      "$work/$target.log" | sed "s/^/fuzz: $target: /" >&2 || true
  fi
done

if [ ${#failed[@]} -gt 0 ]; then
  echo "fuzz: findings in ${failed[*]}; inputs saved under $findings/<target>/." >&2
  echo "fuzz: add each to tests/fuzz/regressions/<target>/ with a note in its README.md," >&2
  echo "fuzz: fix it, and replay with build/tests/fuzz/<target>_replay FILE." >&2
  exit 1
fi
if [ "$seconds" -eq 0 ]; then
  echo "fuzz: no findings in the seeds and regression inputs of ${targets[*]}"
else
  echo "fuzz: no findings (${targets[*]}, ${seconds}s each)"
fi
