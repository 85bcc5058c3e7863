#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Build the libFuzzer harnesses of test/fuzz with clang (ASan + UBSan) and
# run each for a bounded time from its seed corpus (docs/reliability.md).
#   tools/fuzz.sh [seconds-per-harness] [build-dir]     (defaults 60, build/fuzz)
# CI (tools/run-tests.sh) runs 30 s per harness; docs/reliability.md gives
# the longer offline campaign.
# Exits non-zero if a harness crashes, a sanitizer fires or an invariant
# fails; the input is then in <build-dir>/artifacts/ (copy it to
# test/fuzz/crashes/<harness>/ to make it a regression test).
# FZ_TOLERATE=F1,F2,F5,F6 (see docs/reliability.md) lets a local campaign look
# past known findings; CI runs without it.
set -euo pipefail
cd "$(dirname "$0")/.."
SECONDS_PER=${1:-60}
BUILD=${2:-build/fuzz}
JOBS=$(nproc 2>/dev/null || echo 2)
case "$SECONDS_PER" in ''|*[!0-9]*) echo "fuzz: seconds must be a positive integer" >&2; exit 2 ;; esac

command -v clang >/dev/null || { echo "fuzz: clang not found (apt-get install clang libclang-rt-14-dev)" >&2; exit 2; }
mkdir -p "$BUILD"
if ! { CC=clang cmake -S test/fuzz -B "$BUILD" && cmake --build "$BUILD" -j "$JOBS"; } >"$BUILD/build.log" 2>&1; then
  tail -40 "$BUILD/build.log"
  echo "fuzz: build failed (log: $BUILD/build.log)" >&2
  exit 2
fi

# harness:corpus (test/fuzz/corpus/<corpus>)[:open findings]. The third
# field names findings still open in the library (docs/reliability.md,
# Findings) that the harness skips (FZ_TOLERATE) so that CI looks past them;
# remove it when the finding is fixed.
HARNESSES=(fuzz_step_f64:step fuzz_step_f32:step fuzz_log:log fuzz_igrf_f64:igrf fuzz_igrf_f32:igrf
  fuzz_q31:q31 fuzz_batch_f64:batch fuzz_batch_f32:batch)
mkdir -p "$BUILD/artifacts"
status=0
summary=()
for entry in "${HARNESSES[@]}"; do
  IFS=: read -r h c open <<<"$entry"
  tol=${FZ_TOLERATE:-}
  [ -n "${open:-}" ] && tol="${tol:+$tol,}$open"
  [ -x "$BUILD/$h" ] || continue
  work="$BUILD/corpus/$h"
  mkdir -p "$work"
  log="$BUILD/$h.log"
  echo "==== $h: ${SECONDS_PER} s from test/fuzz/corpus/$c${open:+ (open finding $open skipped)}"
  rc=0
  FZ_TOLERATE="$tol" "$BUILD/$h" -max_total_time="$SECONDS_PER" -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 \
    -artifact_prefix="$BUILD/artifacts/$h-" "$work" "test/fuzz/corpus/$c" >"$log" 2>&1 || rc=$?
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
  rate=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log" | tail -1)
  cov=$(grep -oE 'cov: [0-9]+' "$log" | tail -1 || true)
  if [ "$rc" -ne 0 ]; then
    status=1
    grep -E 'invariant failed|runtime error|ERROR: (AddressSanitizer|libFuzzer|UndefinedBehaviorSanitizer)|SUMMARY|Test unit written' "$log" | head -8
    summary+=("$h: FAILED (exit $rc) after ${execs:-?} executions, see $log")
  else
    summary+=("$h: ok, ${execs:-?} executions, ${rate:-?} exec/s, ${cov:-cov ?}")
  fi
done
echo
echo "==== fuzz summary (${SECONDS_PER} s per harness)"
printf '  %s\n' "${summary[@]}"
exit "$status"
