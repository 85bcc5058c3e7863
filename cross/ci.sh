#!/bin/sh
# SPDX-License-Identifier: Apache-2.0
# Cross stage of CI: configure, build and test the flight library on every
# emulated target. Usage:
#   cross/ci.sh BUILD_ROOT [TARGET...]
# TARGET is toolchain:scalar (default: the whole matrix below). Each target
# builds in BUILD_ROOT/<toolchain>-<scalar>; CMocka's source is fetched once
# into BUILD_ROOT/deps. Exits non-zero if any configure, build or test fails;
# prints the wall time of each target.
# Environment: MAGCAL_CROSS_JOBS (parallel jobs, default nproc),
# MAGCAL_CROSS_CTEST_ARGS (extra ctest arguments, e.g. "-E cross_check_no_double"
# or "-LE slow").
set -eu
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/.." && pwd)
out=${1:?usage: cross/ci.sh BUILD_ROOT [toolchain:scalar ...]}
shift
if [ $# -eq 0 ]; then
    set -- cortex-m4f:float cortex-m7:float cortex-m7:double cortex-m0plus:float rv32imac:float rv32imafc:float
fi
jobs=${MAGCAL_CROSS_JOBS:-$(nproc 2>/dev/null || echo 2)}
mkdir -p "$out"
cmocka=$("$here/fetch-cmocka.sh" "$out/deps")
status=0
summary=""
for t in "$@"; do
    tc=${t%%:*}
    scalar=${t##*:}
    dir="$out/$tc-$scalar"
    start=$(date +%s)
    echo "=== cross target $tc ($scalar)"
    if cmake -S "$root" -B "$dir" -DCMAKE_TOOLCHAIN_FILE="$root/toolchains/$tc.cmake" \
            -DMAGCAL_SCALAR="$scalar" -DMAGCAL_CMOCKA_SOURCE_DIR="$cmocka" >"$dir.configure.log" 2>&1 &&
        cmake --build "$dir" -j "$jobs" >"$dir.build.log" 2>&1 &&
        # shellcheck disable=SC2086
        (cd "$dir" && ctest --output-on-failure -j "$jobs" ${MAGCAL_CROSS_CTEST_ARGS:-}); then
        result=ok
    else
        result=FAILED
        status=1
        tail -n 40 "$dir.configure.log" "$dir.build.log" 2>/dev/null | grep -E "error|Error|warning" | head -n 40 || true
    fi
    end=$(date +%s)
    summary="$summary$tc-$scalar: $result in $((end - start)) s
"
done
echo "=== cross summary"
printf '%s' "$summary"
exit $status
