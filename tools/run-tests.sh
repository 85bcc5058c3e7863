#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# The whole test suite, as CI runs it: installs missing Debian packages, then
# builds and runs every stage with ctest.
#   tools/run-tests.sh            all stages
#   tools/run-tests.sh host       only the named stages (host integration sanitize cross lint misra fuzz coverage python)
set -euo pipefail
cd "$(dirname "$0")/.."
JOBS=$(nproc 2>/dev/null || echo 2)
stages=("$@")
[ ${#stages[@]} -gt 0 ] || stages=(host integration sanitize cross lint misra fuzz coverage python)

want() { local s; for s in "${stages[@]}"; do [ "$s" = "$1" ] && return 0; done; return 1; }
# Each banner closes the previous stage's clock; the summary prints every stage's minutes.
times=()
stage_name=""
stage_t0=$SECONDS
stage_done() { [ -z "$stage_name" ] || times+=("$stage_name $(( (SECONDS - stage_t0) / 60 )) min $(( (SECONDS - stage_t0) % 60 )) s"); }
banner() { stage_done; stage_name=${1%%:*}; stage_t0=$SECONDS; printf '\n==== %s ====\n' "$*"; }
stage_times() { stage_done; stage_name=""; [ ${#times[@]} -eq 0 ] || printf '  %s\n' "${times[@]}"; }
trap stage_times EXIT   # also after a failing stage

deps=(host)
want host && deps+=(browser)   # replay_report_browser: report.html in headless chromium
{ want cross || want integration; } && deps+=(cross)
{ want lint || want misra; } && deps+=(lint)
want fuzz && deps+=(fuzz)
want coverage && deps+=(coverage)
want python && deps+=(python)
tools/deps.sh "${deps[@]}"

if want host; then
  banner "host: release build, both scalar flavours, all tests"
  cmake --preset host-release >/dev/null
  cmake --build --preset host-release -j "$JOBS"
  ctest --preset host-release -j "$JOBS" -LE integration   # the integration stage runs those
fi

if want sanitize; then
  banner "sanitize: ASan + UBSan build, all host tests"
  cmake --preset sanitize >/dev/null
  cmake --build --preset sanitize -j "$JOBS"
  ctest --preset sanitize -j "$JOBS" -LE 'soak|integration'   # the year-long soak runs in the host stage
fi

if want integration; then
  banner "integration: magcal in a firmware build (docs/integration.md): FetchContent, Make, Zephyr and PlatformIO manifests, on QEMU"
  cmake --preset host-release >/dev/null
  cmake --build --preset host-release -j "$JOBS"
  # grep without -q reads the whole list: with pipefail, -q could end the pipe early (SIGPIPE)
  ctest --preset host-release -N -L integration | grep integration_fetchcontent_cortex_m0plus >/dev/null ||
    { echo "integration: the Cortex-M tests are not configured (arm-none-eabi-gcc, qemu-system-arm?)" >&2; exit 1; }
  ctest --preset host-release -j "$JOBS" -L integration --output-on-failure
fi

if want cross; then
  banner "cross: every target built with -Werror, flight tests on QEMU (docs/targets.md)"
  cross/ci.sh build/cross
fi

if want lint && [ -x tools/lint.sh ]; then
  banner "lint: cppcheck, clang-tidy"
  tools/lint.sh
fi
if want misra; then
  banner "misra: cppcheck MISRA C:2012 addon (deviations in docs/misra-deviations.md)"
  tools/misra.sh
fi

if want fuzz; then
  banner "fuzz: libFuzzer harnesses, 30 s each, ASan + UBSan"
  tools/fuzz.sh 30
fi

if want coverage; then
  banner "coverage: line and branch coverage of the flight sources"
  tools/coverage.sh
fi
if want python; then
  banner "python: pip install ./python in a venv, pytest (docs/python.md)"
  tools/run-python.sh test
fi
echo "run-tests: all requested stages passed (${stages[*]}) in $(( SECONDS / 60 )) min"
