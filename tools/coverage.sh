#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Line and branch coverage of the flight sources (src/*.c) by the host test
# suite: builds the tests with gcov instrumentation, runs ctest, prints the
# line and branch figures per file and per group, and every branch outcome
# never taken that tools/coverage_exceptions.txt does not justify. Uses
# gcovr if installed (floors and exceptions checked), else lcov, else plain
# gcov (report only).
#   tools/coverage.sh [build-dir]      (default build/coverage)
#   COVERAGE_TOOL=gcovr|lcov|gcov      force one report tool (default: the first found)
# Exits non-zero if the build or a test fails, or (gcovr) if the line or
# branch coverage of a group of flight sources falls below its floor in
# FLOORS (the figures reached, a little under them so that small changes
# of the sources do not fail it; docs/reliability.md), if a never-taken
# branch outcome is not justified in tools/coverage_exceptions.txt (more
# than MAX_UNLISTED of them), or if an entry there is stale.
#   COVERAGE_FLOORS=0                  report only, nothing checked
#   COVERAGE_MAX_UNLISTED=N            allow N unjustified outcomes
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
BUILD=${1:-build/coverage}
JOBS=${JOBS:-$(nproc 2>/dev/null || echo 2)}

# Counters of an earlier run would add up with this one's.
if [ -d "$BUILD" ]; then
  find "$BUILD" -name '*.gcda' -delete
fi
# The C++ is the Eigen reference of test_reference, not a measured source:
# optimised, it runs in seconds (at -O0 it timed out at 120 s on 2 cores).
# host_sim replay runs filter passes on two threads: atomic counter updates,
# or the racing increments give gcov inconsistent (negative) branch counts.
cmake -S . -B "$BUILD" -DCMAKE_BUILD_TYPE=Debug \
  -DCMAKE_C_FLAGS="--coverage -fprofile-update=atomic -O0" -DCMAKE_CXX_FLAGS="-O2" \
  -DCMAKE_EXE_LINKER_FLAGS="--coverage" >/dev/null
cmake --build "$BUILD" -j "$JOBS"
# Left out: the soak test (label soak, up to 30 min; it runs the scenario
# code paths for hours of simulated time) and the consumer test (it builds
# an outside project against the installed library, which links no gcov
# runtime). The figures are printed even if a test fails; the exit status
# is then the test failure.
test_rc=0
ctest_rc=0
(cd "$BUILD" && ctest -j "$JOBS" --output-on-failure -LE 'soak|integration' -E '^consumer_') || ctest_rc=$?
test_rc=$ctest_rc
echo
echo "==== coverage of src/*.c (host tests, both scalar flavours merged) ===="
TOOL=${COVERAGE_TOOL:-}
if [ -z "$TOOL" ]; then
  if command -v gcovr >/dev/null 2>&1; then TOOL=gcovr
  elif command -v lcov >/dev/null 2>&1; then TOOL=lcov
  else TOOL=gcov
  fi
fi
if [ "$TOOL" = gcovr ]; then
  # One gcovr pass (JSON); tools/coverage_branches.py prints the line and
  # branch coverage per file and per group, checks the floors below, and
  # checks every branch outcome never taken against the justified list
  # tools/coverage_exceptions.txt (keyed by file, function and the source
  # text of the line, not by line number): an unlisted one beyond
  # MAX_UNLISTED, or a listed one that no longer exists (stale), fails.
  # One gcovr pass per scalar flavour, over the object directories of the
  # flight sources only: gcovr 5.2 stops (AssertionError in merge_function)
  # on a file whose functions lie at other lines in the two flavours (one
  # definition per flavour under #if, src/magcal_vbatch.c); the script
  # merges the two reports.
  mapfile -t OBJDIRS < <(find "$BUILD" -name '*.gcno' -path '*/src/*' -printf '%h\n' | sort -u)
  F64_DIRS=() OTHER_DIRS=()
  for d in "${OBJDIRS[@]}"; do
    case "$d" in *_f64.dir/*) F64_DIRS+=("$d") ;; *) OTHER_DIRS+=("$d") ;; esac
  done
  REPORTS=""
  for part in other f64; do
    if [ "$part" = f64 ]; then dirs=("${F64_DIRS[@]}"); else dirs=("${OTHER_DIRS[@]}"); fi
    [ "${#dirs[@]}" -gt 0 ] || continue
    gcovr -r "$ROOT" --filter "$ROOT/src/.*\.c$" \
      --exclude-unreachable-branches --exclude-throw-branches \
      --json -o "$BUILD/coverage_$part.json" "${dirs[@]}"
    REPORTS="${REPORTS:+$REPORTS,}$BUILD/coverage_$part.json"
  done
  # Floors (percent) per group of flight sources: GROUP:B for branches,
  # GROUP:lines:L for lines, just under the figures measured (docs/
  # reliability.md). MAX_UNLISTED: never-taken outcomes allowed without a
  # justification: 0, every one is listed (code that lands brings its tests
  # or its entries; tools/coverage_branches.py refuses the placeholder
  # category "new").
  # q31, q31_math and total lowered by p2 (issue 18): the three-dimensional
  # transform leaves the bounds tests' step shortening and the new square
  # root's fail-safe loops untaken (listed; tests for them are the work left).
  # float and batch lowered at the end of the session: the vector update, the
  # float adaptation block and the batch's skip of gated samples (issues 12, 15)
  # left a few outcomes of the others untaken (listed as untested or numeric).
  # Raised by h13 (issue 13: the untested outcomes and the reachable
  # numeric ones tested): float 97.3, batch 93.6, q31 91.9, total 95.0 %
  # measured, each floor at least 0.3 pp under its figure. q31_math lines
  # 96.5: the square root's fail-safe increment loop (never run) has its two
  # updates as two statements (MISRA 14.2), one more line never run.
  FLOORS="float:97.0 batch:93.3 vbatch:94.0 q31:91.5 q31_math:92.0 igrf:98.0 total:94.7
          float:lines:99.0 batch:lines:97.5 vbatch:lines:98.0 q31:lines:97.0 q31_math:lines:96.5
          igrf:lines:99.0 total:lines:98.5"
  MAX_UNLISTED=${COVERAGE_MAX_UNLISTED:-0}
  floor_rc=0
  python3 "$ROOT/tools/coverage_branches.py" "$REPORTS" "$ROOT" \
    "$ROOT/tools/coverage_exceptions.txt" $FLOORS "unlisted:$MAX_UNLISTED" || floor_rc=$?
  if [ "$floor_rc" -ne 0 ]; then
    echo "coverage: below a floor, an unjustified never-taken branch, or a stale entry of tools/coverage_exceptions.txt (see above)" >&2
    [ "$test_rc" -ne 0 ] || test_rc=$floor_rc
  fi
elif [ "$TOOL" = lcov ]; then
  lcov -q --capture --directory "$BUILD" --rc lcov_branch_coverage=1 -o "$BUILD/all.info"
  lcov -q --extract "$BUILD/all.info" "$ROOT/src/*.c" --rc lcov_branch_coverage=1 -o "$BUILD/src.info"
  lcov --list "$BUILD/src.info" --rc lcov_branch_coverage=1
  lcov --summary "$BUILD/src.info" --rc lcov_branch_coverage=1
else
  # Plain gcov: one report per object file of src/ (the two flavours are
  # listed separately).
  find "$BUILD" -path '*src*' -name '*.gcda' | sort | while read -r gcda; do
    obj=${gcda%.gcda}.o
    echo "-- ${obj#"$BUILD"/}"
    (cd "$(dirname "$gcda")" && gcov -b -n "$obj" 2>/dev/null |
      grep -E "^(File '.*src/|Lines executed|Branches executed|Taken at least once)")
  done
fi
if [ "$ctest_rc" -ne 0 ]; then
  echo "coverage: some tests failed (ctest exit $ctest_rc); the figures above are of the run" >&2
fi
exit "$test_rc"
