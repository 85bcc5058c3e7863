#!/bin/sh
# SPDX-License-Identifier: Apache-2.0
# check_no_float.sh NM FILE...: FILE (image or library) defines or references
# no floating-point helper routine (ARM EABI __aeabi_f* / __aeabi_d* and the
# conversions to or from float and double, libgcc's __*sf* / __*df* soft-float
# routines) and no libm function. The fixed-point filter must link none.
set -eu
nm_tool=$1
shift
float_re='^(__aeabi_[fd][a-z0-9]*|__aeabi_[a-z0-9]*2[fd]|__aeabi_[fd]2[a-z0-9]*|__(add|sub|mul|div|neg|eq|ne|lt|le|gt|ge|un|cmp)[sd]f[23]|__(extend|trunc|fix|fixuns|float|floatun)[a-z]*[sd]f[a-z0-9]*|sqrtf?|fabsf?|floorf?|ceilf?|roundf?|lroundf?|sinf?|cosf?|expf?|logf?|powf?)$'
for f in "$@"; do
    if [ ! -s "$f" ]; then
        echo "FAIL: $f does not exist"
        exit 1
    fi
done
found=$(for f in "$@"; do "$nm_tool" "$f" 2>/dev/null | awk 'NF >= 2 { print $NF }'; done | sort -u | grep -E "$float_re" || true)
if [ -n "$found" ]; then
    echo "FAIL: floating-point routines in $*:" $found
    exit 1
fi
echo "ok: no floating-point helper or libm symbol in $*"
