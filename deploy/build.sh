#!/usr/bin/env bash
# Configures (once) and builds handclasp in ./build, Release, two jobs.
# Usage: deploy/build.sh [cmake --build target...]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${HANDCLASP_BUILD_DIR:-$root/build}"
jobs="${HANDCLASP_JOBS:-2}"

"$root/deploy/install-deps.sh"

export CCACHE_DIR="${CCACHE_DIR:-$HOME/.cache/ccache}"
# Paths below the parent folder hash as relative ones, so clones and worktrees
# side by side share the cache.
export CCACHE_BASEDIR="${CCACHE_BASEDIR:-$(dirname "$root")}"
if [ ! -f "$build/CMakeCache.txt" ]; then
  cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=Release
fi
if [ $# -gt 0 ]; then
  targets=()
  for t in "$@"; do targets+=(--target "$t"); done
  cmake --build "$build" -j"$jobs" "${targets[@]}"
else
  cmake --build "$build" -j"$jobs"
fi
