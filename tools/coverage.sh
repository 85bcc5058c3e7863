#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Line and branch coverage of the flight sources (src/*.c) by the host test
# suite: builds the tests with gcov instrumentation, runs ctest, prints the
# per-file and total figures and the lines of src/magcal_filter.c with a branch
# never taken. Uses gcovr if installed, else lcov, else plain gcov.
#   tools/coverage.sh [build-dir]      (default build/coverage)
#   COVERAGE_TOOL=gcovr|lcov|gcov      force one report tool (default: the first found)
# Exits non-zero if the build or a test fails, or (gcovr) if the branch
# coverage of a group of flight sources falls below its floor in
# BRANCH_FLOORS (the figures reached, a little under them so that small
# changes of the sources do not fail it; docs/reliability.md).
#   COVERAGE_FLOORS=0                  report only, no floor checked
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
cmake -S . -B "$BUILD" -DCMAKE_BUILD_TYPE=Debug \
  -DCMAKE_C_FLAGS="--coverage -O0" -DCMAKE_CXX_FLAGS="-O2" \
  -DCMAKE_EXE_LINKER_FLAGS="--coverage" >/dev/null
cmake --build "$BUILD" -j "$JOBS"
# Left out: the soak test (label soak, up to 30 min; it runs the scenario
# code paths for hours of simulated time) and the consumer test (it builds
# an outside project against the installed library, which links no gcov
# runtime). The figures are printed even if a test fails; the exit status
# is then the test failure.
test_rc=0
(cd "$BUILD" && ctest -j "$JOBS" --output-on-failure -LE 'soak|integration' -E '^consumer_') || test_rc=$?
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
  GCOVR=(gcovr -r "$ROOT" --object-directory "$BUILD" --filter "$ROOT/src/.*\.c$"
         --exclude-directories '.*/CMakeFiles/[0-9.]+/.*'
         --exclude-unreachable-branches --exclude-throw-branches)
  "${GCOVR[@]}" --txt
  "${GCOVR[@]}" --txt --branches
  "${GCOVR[@]}" --json -o "$BUILD/coverage.json"
  python3 - "$BUILD/coverage.json" "$ROOT/src/magcal_filter.c" <<'PY' || true
import json, sys
data = json.load(open(sys.argv[1]))
src = open(sys.argv[2]).read().split("\n")
for f in data["files"]:
    if not f["file"].endswith("src/magcal_filter.c"):
        continue
    print("\nUncovered branches of src/magcal_filter.c (line: taken/total | source):")
    count = 0
    for ln in f["lines"]:
        br = ln.get("branches", [])
        if not br or ln.get("gcovr/noncode"):
            continue
        taken = sum(1 for b in br if b["count"] > 0)
        if taken < len(br):
            count += len(br) - taken
            n = ln["line_number"]
            print(f"  {n:4d}: {taken}/{len(br)} | {src[n - 1].strip()}")
    print(f"  ({count} branch outcomes never taken)")
PY
  # Branch coverage per group of flight sources against its floor (percent).
  # Measured 17 December 2026; each floor about 1 point under the figure
  # reached (the sources were still changing that day).
  BRANCH_FLOORS="float:95.0 batch:84.5 q31:84.0 q31_math:69.5 igrf:97.5 total:89.0"
  floor_rc=0
  python3 - "$BUILD/coverage.json" "${COVERAGE_FLOORS:-1}" $BRANCH_FLOORS <<'PY' || floor_rc=$?
import json, os, sys
data = json.load(open(sys.argv[1]))
check = sys.argv[2] != "0"
floors = dict(a.split(":") for a in sys.argv[3:])
def group(name):
    base = os.path.basename(name)
    if base == "magcal_batch.c":
        return "batch"
    if base == "magcal_q31.c":
        return "q31"
    if base == "magcal_q31_math.c":
        return "q31_math"
    if base.startswith("magcal_igrf"):
        return "igrf"
    return "float"  # the float filter and the integer core it shares
tot = {}
for f in data["files"]:
    g = group(f["file"])
    for ln in f["lines"]:
        if ln.get("gcovr/noncode"):
            continue
        for b in ln.get("branches", []):
            for k in (g, "total"):
                c = tot.setdefault(k, [0, 0])
                c[1] += 1
                c[0] += b["count"] > 0
print("\nBranch coverage per group (floor: tools/coverage.sh BRANCH_FLOORS):")
bad = 0
for g in ("float", "batch", "q31", "q31_math", "igrf", "total"):
    if g not in tot:
        continue
    cov, n = tot[g]
    pct = 100.0 * cov / n if n else 100.0
    fl = float(floors.get(g, 0))
    low = check and pct < fl
    bad |= low
    print(f"  {g:9s} {cov:5d} / {n:5d}  {pct:5.1f} %  floor {fl:4.1f} %{'  BELOW THE FLOOR' if low else ''}")
sys.exit(3 if bad else 0)
PY
  if [ "$floor_rc" -ne 0 ]; then
    echo "coverage: branch coverage below its floor (tools/coverage.sh BRANCH_FLOORS)" >&2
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
if [ "$test_rc" -ne 0 ]; then
  echo "coverage: some tests failed (ctest exit $test_rc); the figures above are of the run" >&2
fi
exit "$test_rc"
