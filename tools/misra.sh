#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# MISRA C:2012 check of the flight sources (src/*.c and the headers they
# include) with the cppcheck 2.10 MISRA addon, for both scalar flavours.
# Every suppression below is a deviation documented, with its reason, in
# docs/misra-deviations.md (the Dn number); anything else is a failure.
#   tools/misra.sh [lint-build-dir]    (default build/lint)
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD=${1:-build/lint}
cmake -S . -B "$BUILD" -DMAGCAL_BUILD_TESTS=OFF -DMAGCAL_BUILD_HOST_SIM=OFF >/dev/null
mapfile -t SOURCES < <(ls src/*.c)

# rule[:file]                       deviation (docs/misra-deviations.md)
SUPPRESS=(
  "misra-c2012-15.5"                # D1  early return on a failed check
  "misra-c2012-12.1"                # D2  precedence of * over + in formulas
  "misra-c2012-17.7"                # D3  memcpy/memset result not used
  "misra-c2012-8.7"                 # D4  public API functions
  "misra-c2012-2.5"                 # D5  public API macros, per-epoch table macros
  "misra-c2012-20.5:src/magcal_igrf_coeffs.c"   # D6  #undef of the table macros
  "misra-c2012-12.3"                # D7  several declarators in one declaration
  "misra-c2012-2.2"                 # D8  "+ 0" of the zero offset of a named state index
  "misra-c2012-14.4"                # D9  0/1 integers as Booleans
  "misra-c2012-10.3"                # D9
  "misra-c2012-10.4"                # D10 enum constants compared after a cast to int
  "misra-c2012-10.8"                # D11 small-integer composite expressions converted
  "misra-c2012-15.7"                # D12 if / else if on the model, no final else
  "misra-c2012-9.3"                 # D13 {0} initialiser with a floating zero
  "misra-c2012-5.9"                 # D14 same static helper name in two files
  "misra-c2012-20.10:src/magcal_real.h"         # D15 ## for the float literal suffix
  "misra-c2012-18.4:src/magcal_save.c"          # D16 byte pointer arithmetic in save/restore
  "misra-c2012-18.4:src/magcal_persist.c"       # D16
  "misra-c2012-18.4:src/magcal_q31.c"           # D16
  "misra-c2012-11.5:src/magcal_integrity.c"     # D16 checksum over the bytes of an object
  "misra-c2012-18.4:src/magcal_integrity.c"     # D16
  "misra-c2012-21.15:src/magcal_integrity.c"    # D16
  "misra-c2012-11.5:src/magcal_persist.c"       # D16 bytes of the saved matrix
  "misra-c2012-21.14:src/magcal_persist.c"      # D16 memcmp of the 4-byte binary magic
  "misra-c2012-21.16:src/magcal_persist.c"      # D16
  "misra-c2012-21.15:src/magcal_save.c"         # D16 memcpy between bytes and scalars (serialisation)
  "misra-c2012-21.15:src/magcal_persist.c"      # D16
  "misra-c2012-21.15:src/magcal_q31.c"          # D16
  "misra-c2012-21.15:src/magcal_float.h"        # D16 the words of a covariance entry, summed as the step writes it
  "misra-c2012-13.4:src/magcal_batch.c"         # D17 chained assignment of symmetric entries
  "misra-c2012-13.4:src/magcal_linalg.c"        # D17
  "misra-c2012-20.7:include/magcal/magcal_status.h"  # D23 X-macro lists (one list generates the enum and the names)
  "misra-c2012-20.10:src/magcal_status.c"       # D23 # of the X-macro names
  "misra-c2012-20.7:src/magcal_status.c"        # D23
  "misra-c2012-20.5:src/magcal_status.c"        # D23 #undef of the X-macro helpers
  "misra-c2012-20.5:include/magcal/magcal_status.h"  # D23
  "misra-c2012-20.10:test/*"                    # (tests are not flight code)
  "misra-c2012-10.1:src/magcal_q31*"            # D18 shifts of signed fixed-point values
  "misra-c2012-10.7:src/magcal_q31*"            # D18 int64 power-of-two scale factors
  "misra-c2012-12.2:src/magcal_q31*"            # D19 1u << k in unsigned int
  "misra-c2012-13.5:src/magcal_q31*"            # D20 counted rejection run in &&
  "misra-c2012-8.9:src/magcal_q31*"             # D21 constant tables at file scope
  "misra-c2012-17.8:src/magcal_q31*"            # D22 parameter used as the loop variable
  "misra-c2012-17.8:src/magcal_batch.c"         # D22
)
ARGS=()
for s in "${SUPPRESS[@]}"; do ARGS+=("--suppress=$s"); done

status=0
for flavour in f32 f64; do
  echo "misra ($flavour): ${SOURCES[*]}"
  out=$(cppcheck --addon=misra --std=c99 -q --suppress=missingIncludeSystem "${ARGS[@]}" \
        -I include -I "$BUILD/generated/$flavour" "${SOURCES[@]}" 2>&1 || true)
  # MISRA findings only: cppcheck's own checks are tools/lint.sh's job.
  if printf '%s\n' "$out" | grep -E 'misra-c2012|[Ff]ailed to (execute|load) addon|[Bb]ailing out' ; then
    status=1
  fi
done
if [ "$status" -ne 0 ]; then
  echo "misra: findings above are neither fixed nor documented deviations (docs/misra-deviations.md)" >&2
  exit 1
fi
echo "misra: clean (deviations: docs/misra-deviations.md)"
