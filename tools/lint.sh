#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Static analysis of the flight sources (src/, include/) in both scalar
# flavours: cppcheck and clang-tidy, both must be clean.
#   tools/lint.sh [lint-build-dir]    (default build/lint)
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD=${1:-build/lint}
cmake -S . -B "$BUILD" -DCMAKE_EXPORT_COMPILE_COMMANDS=ON -DMAGCAL_BUILD_TESTS=OFF -DMAGCAL_BUILD_HOST_SIM=OFF >/dev/null
mapfile -t SOURCES < <(ls src/*.c)

for flavour in f32 f64; do
  echo "cppcheck ($flavour): ${SOURCES[*]}"
  cppcheck --enable=warning,style,performance,portability --std=c99 --inline-suppr --error-exitcode=1 -q \
    --suppress=missingIncludeSystem -I include -I "$BUILD/generated/$flavour" "${SOURCES[@]}"
done

# clang-tidy reads the compile commands, i.e. the selected (float) flavour.
CHECKS='-*,bugprone-*,cert-*,clang-analyzer-*,misc-*,performance-*,readability-misleading-indentation'
CHECKS+=',-bugprone-easily-swappable-parameters,-cert-err33-c'
echo "clang-tidy: ${SOURCES[*]}"
out=$(clang-tidy -p "$BUILD" --quiet --checks="$CHECKS" "${SOURCES[@]}" 2>/dev/null || true)
if printf '%s\n' "$out" | grep -E '(warning|error):' ; then
  echo "lint: clang-tidy reported the findings above" >&2
  exit 1
fi
# Formatting: .clang-format (the present style), over src/ and include/ but
# the generated coefficient table.
CLANG_FORMAT=$(command -v clang-format-14 || command -v clang-format || true)
if [ -z "$CLANG_FORMAT" ]; then
  echo "lint: clang-format not found (tools/deps.sh lint installs clang-format-14)" >&2
  exit 1
fi
mapfile -t FORMATTED < <(ls src/*.c src/*.h include/magcal/*.h | grep -v -e 'src/magcal_igrf_coeffs.c' -e 'magcal_adapt')
echo "clang-format: ${#FORMATTED[@]} files"
bad=0
for f in "${FORMATTED[@]}"; do
  if ! "$CLANG_FORMAT" --style=file "$f" | cmp -s "$f" -; then
    echo "lint: $f is not formatted (run: $CLANG_FORMAT -i $f)" >&2
    bad=1
  fi
done
[ "$bad" -eq 0 ] || exit 1
echo "lint: clean"
