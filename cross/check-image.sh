#!/bin/sh
# SPDX-License-Identifier: Apache-2.0
# Static checks of the cross builds (run by ctest, see cross/CMakeLists.txt,
# and by tools/footprint.sh). Each prints what it found and exits non-zero
# on a violation.
#
#   check-image.sh no-heap-printf NM FILE...
#       FILE (image or library) defines or references none of malloc, free,
#       calloc, realloc, sbrk or the printf family.
#   check-image.sh no-double NM FILE...
#       no double-precision soft-float helper (__aeabi_d*, __aeabi_*2d,
#       __*df* of libgcc) and no double libm function is defined/referenced.
#   check-image.sh no-fpu OBJDUMP arm|riscv FILE...
#       the disassembly holds no floating-point instruction (VFP on ARM,
#       F/D extension on RISC-V).
#   check-image.sh no-fma OBJDUMP arm|riscv FILE...
#       no fused multiply-add instruction (VFMA/VFMS/VFNMA/VFNMS on ARM,
#       FMADD/FMSUB/FNMADD/FNMSUB on RISC-V): -std=c99 implies
#       -ffp-contract=off, so target results round like the host's. (ARM's
#       VMLA/VMLS are not fused: they round the product first.)
set -eu
what=$1
shift

heap_printf_re='^_*(malloc|free|calloc|realloc|sbrk|memalign|posix_memalign|printf|fprintf|vprintf|vfprintf|sprintf|snprintf|vsprintf|vsnprintf|iprintf|fiprintf|siprintf|puts|fputs|putchar|fputc|_malloc_r|_free_r|_calloc_r|_realloc_r|_sbrk_r|_vfprintf_r|_vfiprintf_r|_svfprintf_r|_printf_r|_puts_r|__d_vfprintf|__f_vfprintf|__i_vfprintf)$'
double_re='^(__aeabi_d[a-z0-9]*|__aeabi_[a-z0-9]*2d|__aeabi_f2d|__(add|sub|mul|div|neg|eq|ne|lt|le|gt|ge|un|cmp)df[23]|__(extendsfdf2|truncdfsf2|fixdfsi|fixunsdfsi|fixdfdi|fixunsdfdi|floatsidf|floatunsidf|floatdidf|floatundidf)|sqrt|sin|cos|tan|asin|acos|atan|atan2|exp|log|log10|pow|fabs|floor|ceil|fmod|hypot|round|trunc)$'

syms() {
    # every symbol name, defined or undefined, of each file
    nm_tool=$1
    shift
    for f in "$@"; do
        "$nm_tool" "$f" 2>/dev/null | awk 'NF >= 2 { print $NF }'
    done | sort -u
}

# A file that is missing or unreadable is a failure, never a pass.
need_files() {
    for f in "$@"; do
        if [ ! -s "$f" ]; then
            echo "FAIL: $f does not exist"
            exit 1
        fi
    done
}

case $what in
no-heap-printf)
    nm_tool=$1
    shift
    need_files "$@"
    found=$(syms "$nm_tool" "$@" | grep -E "$heap_printf_re" || true)
    if [ -n "$found" ]; then
        echo "FAIL: heap or printf symbols in $*:" $found
        exit 1
    fi
    echo "ok: no malloc/free/calloc/realloc/sbrk/printf-family symbol in $*"
    ;;
no-double)
    nm_tool=$1
    shift
    need_files "$@"
    found=$(syms "$nm_tool" "$@" | grep -E "$double_re" || true)
    if [ -n "$found" ]; then
        echo "FAIL: double-precision helpers or functions in $*:" $found
        exit 1
    fi
    echo "ok: no double-precision helper or libm double function in $*"
    ;;
no-fpu)
    objdump_tool=$1
    arch=$2
    shift 2
    need_files "$@"
    case $arch in
    arm) insn_re='^v[a-z0-9]+(\.[a-z0-9.]+)?$' ;;
    # f* mnemonics except fence/fence.i (memory ordering, not floating point)
    riscv) insn_re='^f[a-z0-9]+(\.[a-z0-9.]+)*$' ;;
    *) echo "unknown architecture $arch"; exit 2 ;;
    esac
    found=$("$objdump_tool" -d "$@" | awk -F'\t' 'NF >= 3 { split($3, m, " "); print m[1] }' \
        | grep -E "$insn_re" | grep -vE '^fence' | sort | uniq -c || true)
    if [ -n "$found" ]; then
        echo "FAIL: floating-point instructions in $*:"
        echo "$found"
        exit 1
    fi
    n=$("$objdump_tool" -d "$@" | awk -F'\t' 'NF >= 3' | wc -l)
    echo "ok: none of the $n instructions in $* is a floating-point instruction"
    ;;
no-fma)
    objdump_tool=$1
    arch=$2
    shift 2
    need_files "$@"
    case $arch in
    arm) insn_re='^vfn?m[as](\.[a-z0-9.]+)?$' ;;
    riscv) insn_re='^fn?m(add|sub)\.[sdq]$' ;;
    *) echo "unknown architecture $arch"; exit 2 ;;
    esac
    found=$("$objdump_tool" -d "$@" | awk -F'\t' 'NF >= 3 { split($3, m, " "); print m[1] }' \
        | grep -E "$insn_re" | sort | uniq -c || true)
    if [ -n "$found" ]; then
        echo "FAIL: fused multiply-add instructions in $*:"
        echo "$found"
        exit 1
    fi
    echo "ok: no fused multiply-add instruction in $*"
    ;;
*)
    echo "usage: check-image.sh no-heap-printf|no-double|no-fpu|no-fma ..." >&2
    exit 2
    ;;
esac
