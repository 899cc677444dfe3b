#!/usr/bin/env bash
# Builds the concurrent parts of handclasp with ThreadSanitizer (clang-14,
# -DHANDCLASP_SANITIZE=thread) in ./build-tsan and runs their tests: the store
# (group commit, concurrent writers), handclaspd under the end-to-end tests
# with concurrency (watch streams, concurrent activations, retried and
# concurrent AddPoints, the CLI's spool). Fails on any TSan report, in a test
# process or in a handclaspd / handclasp child it started, and on any failed
# test. README, "ThreadSanitizer".
# Usage: deploy/tsan.sh
#   HANDCLASP_TSAN_BUILD_DIR  the build folder (default ./build-tsan)
#   HANDCLASP_TSAN_TIMEOUT    seconds per test program (default 600)
#   HANDCLASP_TSAN_TEST_JOBS  test programs at a time (default 1)
#   HANDCLASP_TSAN_CANARY=1   also run the canary (tests/tsan) as one of the
#                             tests: its deliberate race must then fail the run
#                             (the proof that a report fails it).
# Every run first checks that TSan reports the canary's race, in-process and in
# a child whose exit status is ignored; a run where it does not fails.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${HANDCLASP_TSAN_BUILD_DIR:-$root/build-tsan}"
jobs="${HANDCLASP_JOBS:-2}"
# The test programs run one at a time by default: under TSan every process is
# 5-15x slower, and two e2e programs side by side on 2 cores made calls miss
# their deadlines (about 2.5 minutes in all, one at a time).
test_jobs="${HANDCLASP_TSAN_TEST_JOBS:-1}"
timeout_s="${HANDCLASP_TSAN_TIMEOUT:-600}"
suppressions="$root/deploy/tsan.supp"

# Each test program and its GoogleTest filter: only the cases with threads
# or concurrent clients, so that the cold build and the run stay within about
# 12 minutes on 2 cores (README, "ThreadSanitizer").
#   db_store_test         every store test: the group-commit writer
#                         (GroupCommitTest), many threads reading and writing,
#                         concurrent retries landing once, concurrent opens
#   e2e_test              the watch stream beside writes (WholeWorkflow),
#                         retries, restarts, kill -9 while pushing, SIGTERM
#   hostile_e2e_test      concurrent activations and rejections, 300 watch
#                         streams open at once
#   spool_e2e_test        the CLI's spool and its lock, a flush killed midway
#   idempotency_e2e_test  lost answers retried, exactly once
#   db_postgres_test      the PostgreSQL engine: its pool and watchdog, the
#                         activation listener, two stores racing (with the
#                         test cluster of deploy/test.sh; db_store_test runs
#                         the contract tests on it too)
tests=(
  "db_store_test tests/db/db_store_test *"
  "db_postgres_test tests/db/db_postgres_test *"
  "e2e_test tests/e2e/e2e_test *"
  "hostile_concurrency tests/e2e/hostile_e2e_test HostileTest.Concurrent*:HostileTest.ManyWatchStreams*"
  "spool_e2e_test tests/e2e/spool_e2e_test *"
  "idempotency_e2e_test tests/e2e/idempotency_e2e_test *"
)
targets=(db_store_test db_postgres_test handclaspd handclasp e2e_test hostile_e2e_test spool_e2e_test
         idempotency_e2e_test tsan_canary_test)

"$root/deploy/install-deps.sh"

export CCACHE_DIR="${CCACHE_DIR:-$HOME/.cache/ccache}"
# As in build.sh: worktrees side by side share the cache.
export CCACHE_BASEDIR="${CCACHE_BASEDIR:-$(dirname "$root")}"
if [ ! -f "$build/CMakeCache.txt" ]; then
  CC=clang-14 CXX=clang++-14 cmake -S "$root" -B "$build" -DHANDCLASP_SANITIZE=thread \
    -DCMAKE_BUILD_TYPE=RelWithDebInfo
fi
cmake --build "$build" -j"$jobs" --target "${targets[@]}"

# Reports go to files, one per process (log_path: <prefix>.<pid>), so that
# those of the handclaspd and handclasp children, which inherit TSAN_OPTIONS
# and whose stderr the tests keep in temporary folders they delete, are seen
# too; a child also stops at its first report with status 66 (halt_on_error),
# which the test sees as a server gone. Kept until the next run.
reports="$build/tsan-reports"
logs="$build/tsan-logs"
rm -rf "$reports" "$logs"
mkdir -p "$reports" "$logs"
tsan_options() {  # log-path prefix
  echo "halt_on_error=1 exitcode=66 second_deadlock_stack=1 suppressions=$suppressions log_path=$1"
}
# LLVM 14's TSan does not cope with the wider mmap randomization of newer
# kernels (vm.mmap_rnd_bits > 28: "unexpected memory mapping"); without ASLR
# (inherited by the children) it works everywhere. Where personality() is
# refused (some container seccomp profiles), run as is.
no_aslr=()
if setarch "$(uname -m)" -R true 2>/dev/null; then no_aslr=(setarch "$(uname -m)" -R); fi

# The canary: TSan must report its race, else this run would prove nothing.
canary="$build/tests/tsan/tsan_canary_test"
canary_reports="$build/tsan-canary"
rm -rf "$canary_reports"
mkdir -p "$canary_reports"
set +e
TSAN_OPTIONS="$(tsan_options "$canary_reports/in-process")" "${no_aslr[@]}" "$canary" \
  >"$logs/canary.log" 2>&1
in_process=$?
TSAN_OPTIONS="$(tsan_options "$canary_reports/child")" "${no_aslr[@]}" "$canary" --child \
  >>"$logs/canary.log" 2>&1
child=$?
set -e
if [ "$in_process" != 66 ] || ! grep -qs 'tsan_canary_test.cc' "$canary_reports"/in-process.* ||
   [ "$child" != 0 ] || ! grep -qs 'tsan_canary_test.cc' "$canary_reports"/child.*; then
  echo "tsan: the canary's race was not reported (exit $in_process, expected 66; child" \
       "variant exit $child, expected 0 with a report file): TSan is not active" >&2
  cat "$logs/canary.log" >&2
  ls -l "$canary_reports" >&2
  exit 1
fi
echo "tsan: canary reported as it must be (TSan active, child reports found)"
if [ "${HANDCLASP_TSAN_CANARY:-0}" = 1 ]; then
  tests+=("canary tests/tsan/tsan_canary_test -" "canary_child tests/tsan/tsan_canary_test --child")
fi

run_test() {  # name binary filter
  local name="$1" binary="$build/$2" filter="$3" args=()
  case "$filter" in
    -) ;;
    --*) args=("$filter") ;;
    *) args=("--gtest_filter=$filter") ;;
  esac
  local start=$SECONDS status=0
  TSAN_OPTIONS="$(tsan_options "$reports/$name")" \
    timeout --kill-after=10 "$timeout_s" "${no_aslr[@]}" "$binary" "${args[@]}" \
    >"$logs/$name.log" 2>&1 || status=$?
  echo "$status $((SECONDS - start))" >"$logs/$name.status"
}

declare -A pid_of
for entry in "${tests[@]}"; do
  read -r name binary filter <<<"$entry"
  while [ "$(jobs -rp | wc -l)" -ge "$test_jobs" ]; do wait -n || true; done
  echo "tsan: $name"
  run_test "$name" "$binary" "$filter" &
  pid_of[$name]=$!
done

failed=()
for entry in "${tests[@]}"; do
  read -r name _ _ <<<"$entry"
  wait "${pid_of[$name]}" || true
  read -r status took <"$logs/$name.status"
  # A report can also reach a log (a process whose log_path failed to open).
  if [ "$status" != 0 ] || grep -q 'ThreadSanitizer' "$logs/$name.log" ||
     compgen -G "$reports/$name.*" >/dev/null; then
    failed+=("$name")
    echo "tsan: $name FAILED (exit $status, ${took}s); the end of its log:" >&2
    tail -n 40 "$logs/$name.log" >&2
  else
    echo "tsan: $name passed (${took}s; $(grep -E '^\[  PASSED  \]' "$logs/$name.log" || true))"
  fi
done

shopt -s nullglob
report_files=("$reports"/*)
for f in "${report_files[@]}"; do
  echo "tsan: report $f:" >&2
  head -n 80 "$f" >&2
done
if [ ${#failed[@]} -gt 0 ] || [ ${#report_files[@]} -gt 0 ]; then
  echo "tsan: failed: ${failed[*]}; ${#report_files[@]} report file(s) in $reports" \
       "(<test>.<pid>: the test or a server/CLI child it started); logs in $logs." >&2
  exit 1
fi
echo "tsan: no reports (${#tests[@]} test programs)"
