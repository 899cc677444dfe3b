#!/usr/bin/env bash
# Lints the project's own C++ code:
#   1. clang-format: every tracked *.cc/*.h must already be formatted as
#      .clang-format says (a dry run; nothing is rewritten);
#   2. clang-tidy: every project translation unit of the build's
#      compile_commands.json, with the checks of .clang-tidy (any finding is
#      an error there).
# Generated code (the protoc output in the build folder), third-party code and
# the fuzz corpus are not linted. Exits non-zero, with the findings, when
# either part finds anything; says how long each part took.
# Usage: deploy/lint.sh [build-dir]   (default $HANDCLASP_BUILD_DIR, else ./build)
#   HANDCLASP_TIDY=0 runs only the clang-format part. clang-tidy takes 20-50 s
#   per translation unit here when each runs alone (Eigen, Ceres, gRPC and
#   GoogleTest headers); deploy/tidy.py checks a folder's sources together.
#   The build must be configured and built (deploy/build.sh): clang-tidy reads
#   its compile_commands.json and needs the generated proto headers.
#   HANDCLASP_JOBS (default 2) clang-tidy processes run at a time.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${1:-${HANDCLASP_BUILD_DIR:-$root/build}}"
jobs="${HANDCLASP_JOBS:-2}"
if [ -d "$build" ]; then build="$(cd "$build" && pwd)"; fi

# Paths (relative to the repository) that are not the project's own code.
not_ours='^(tests/fuzz/corpus/|third_party/|build[^/]*/)|\.pb\.(cc|h)$'

# The Debian 12 LLVM 14 tools (deploy/install-deps.sh installs them); their
# output is what the committed code is held to, so another version is only a
# fallback.
first_of() {
  local t
  for t in "$@"; do
    if command -v "$t" >/dev/null 2>&1; then echo "$t"; return 0; fi
  done
  return 1
}
clang_format="$(first_of clang-format-14 clang-format)" ||
  { echo "lint: clang-format-14 is missing (deploy/install-deps.sh)" >&2; exit 2; }
clang_tidy="$(first_of clang-tidy-14 clang-tidy)" ||
  { echo "lint: clang-tidy-14 is missing (deploy/install-deps.sh)" >&2; exit 2; }

now() { date +%s.%N; }
took() { awk -v a="$1" -v b="$(now)" 'BEGIN { printf "%.1fs", b - a }'; }

work="$(mktemp -d "${TMPDIR:-/tmp}/handclasp-lint.XXXXXX")"
trap 'rm -rf "$work"' EXIT
failed=()

# --- 1. clang-format ---------------------------------------------------------
t0="$(now)"
cd "$root"
if git rev-parse --is-inside-work-tree >/dev/null 2>&1; then
  git ls-files -- '*.cc' '*.h' >"$work/format-files"
else  # an export without .git: the project folders
  find core db server client tests -name '*.cc' -o -name '*.h' | sort >"$work/format-files"
fi
grep -Ev "$not_ours" "$work/format-files" >"$work/format-ours" || true
mapfile -t format_files <"$work/format-ours"
format_rc=0
if [ ${#format_files[@]} -gt 0 ]; then
  "$clang_format" --style=file --dry-run --Werror "${format_files[@]}" \
    >"$work/format.log" 2>&1 || format_rc=$?
fi
# One line per file: the lines that differ (ranges a-b).
grep -E '^[^ :]+:[0-9]+:[0-9]+: (error|warning):' "$work/format.log" | cut -d: -f1,2 | uniq |
  awk -F: '
    function flush() { if (f != "") printf "%s: %d lines (%s)\n", f, n, r (b > a ? "-" b : "") }
    $1 != f { flush(); f = $1; n = 1; r = $2; a = b = $2; next }
    { n++; if ($2 == b + 1) { b = $2 } else { r = r (b > a ? "-" b : "") ", " $2; a = b = $2 } }
    END { flush() }' >"$work/format-summary" || true
if [ "$format_rc" -ne 0 ] || [ -s "$work/format-summary" ]; then
  echo "lint: clang-format: $(wc -l <"$work/format-summary") of ${#format_files[@]} files are not formatted:"
  sed 's/^/lint:   /' "$work/format-summary"
  # It failed without saying where (a file it could not read, a bad .clang-format).
  if [ ! -s "$work/format-summary" ]; then sed 's/^/lint:   /' "$work/format.log"; fi
  echo "lint: clang-format: fix with: $clang_format -i FILE... (or git clang-format-14 on a branch)"
  failed+=(clang-format)
fi
echo "lint: clang-format: ${#format_files[@]} files in $(took "$t0")"

# --- 2. clang-tidy -----------------------------------------------------------
if [ "${HANDCLASP_TIDY:-1}" = 0 ]; then
  echo "lint: clang-tidy: skipped (HANDCLASP_TIDY=0)"
  if [ ${#failed[@]} -gt 0 ]; then
    echo "lint: FAILED: ${failed[*]}" >&2
    exit 1
  fi
  echo "lint: clean (clang-format)"
  exit 0
fi
t0="$(now)"
db="$build/compile_commands.json"
if [ ! -f "$db" ]; then
  echo "lint: clang-tidy: no $db; build first (deploy/build.sh)" >&2
  exit 2
fi
# The project's translation units: under the repository, not in the build
# folder (the generated proto sources), each once (a source compiled into
# several targets appears once per target).
python3 - "$db" "$root" "$build" >"$work/tidy-files" <<'EOF'
import json, os, sys
db, root, build = sys.argv[1:4]
seen = set()
for entry in json.load(open(db)):
    path = os.path.normpath(os.path.join(entry["directory"], entry["file"]))
    rel = os.path.relpath(path, root)
    if rel == ".." or rel.startswith("../") or not path.endswith(".cc"):
        continue
    if os.path.commonpath([path, build]) == build or rel in seen:
        continue
    seen.add(rel)
    print(rel)
EOF
grep -Ev "$not_ours" "$work/tidy-files" | sort >"$work/tidy-ours" || true
mapfile -t tidy_files <"$work/tidy-ours"
if [ ${#tidy_files[@]} -eq 0 ]; then
  echo "lint: clang-tidy: $db lists no source of $root" >&2
  exit 2
fi

# deploy/tidy.py checks the sources of each folder together (one clang-tidy
# run shares the cost of the Eigen/Ceres/gRPC headers) and moves a source that
# does not compile with the others to a next group; the findings are those of
# file-by-file runs. HANDCLASP_TIDY_ONE_BY_ONE=1 runs file by file (slow).
tidy_rc=0
one_by_one=()
if [ "${HANDCLASP_TIDY_ONE_BY_ONE:-0}" = 1 ]; then one_by_one=(--one-by-one); fi
python3 "$root/deploy/tidy.py" --clang-tidy "$clang_tidy" --build "$build" --root "$root" \
  --jobs "$jobs" "${one_by_one[@]}" "${tidy_files[@]}" >"$work/tidy.log" 2>&1 || tidy_rc=$?
# The findings, once each (a header's appear once per file that includes it).
grep -E '^[^ :]+:[0-9]+:[0-9]+: (warning|error): .* \[[^]]+\]$' "$work/tidy.log" |
  sort -u -t: -k1,1 -k2,2n -k3,3n -k4 >"$work/tidy-findings" || true
if [ "$tidy_rc" -ne 0 ] || [ -s "$work/tidy-findings" ]; then
  if [ ! -s "$work/tidy-findings" ] || [ "$tidy_rc" -ge 2 ]; then
    echo "lint: clang-tidy: what it said:"
    sed "s|$root/||g" "$work/tidy.log"
  fi
  echo "lint: clang-tidy: $(wc -l <"$work/tidy-findings") findings in ${#tidy_files[@]} files:"
  sed 's/^/lint:   /' "$work/tidy-findings"
  echo "lint: clang-tidy: per check:"
  sed -E 's/.*\[([^]]+)\]$/\1/' "$work/tidy-findings" | sort | uniq -c | sort -rn |
    sed 's/^/lint:   /'
  failed+=(clang-tidy)
fi
echo "lint: clang-tidy: ${#tidy_files[@]} files, $jobs at a time, in $(took "$t0")"

if [ ${#failed[@]} -gt 0 ]; then
  echo "lint: FAILED: ${failed[*]}" >&2
  exit 1
fi
echo "lint: clean (clang-format, clang-tidy)"
