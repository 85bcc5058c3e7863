#!/bin/sh
# SPDX-License-Identifier: Apache-2.0
# Build the instruction-count plugin for the installed QEMU.
#   cross/plugin/build.sh OUTDIR [DEPS_DIR]
# OUTDIR receives libinsn_between.so. The plugin header comes from Debian's
# qemu source package (cross/fetch-qemu-plugin-header.sh), cached in
# DEPS_DIR (default OUTDIR/deps). Idempotent.
set -eu
here=$(cd "$(dirname "$0")" && pwd)
out=${1:?usage: build.sh OUTDIR [DEPS_DIR]}
deps=${2:-$out/deps}
mkdir -p "$out"
inc=$("$here/../fetch-qemu-plugin-header.sh" "$deps")
so="$out/libinsn_between.so"
if [ ! -f "$so" ] || [ "$here/insn_between.c" -nt "$so" ]; then
    cc -std=c99 -O2 -Wall -Wextra -Werror -fPIC -shared -I"$inc/qemu" \
        -o "$so" "$here/insn_between.c"
fi
echo "$so"
