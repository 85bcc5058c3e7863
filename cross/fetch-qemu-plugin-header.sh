#!/bin/sh
# SPDX-License-Identifier: Apache-2.0
# Copy include/qemu/qemu-plugin.h of Debian's qemu source package (the
# version of the installed qemu-system-*) into DEST/include/qemu/, without
# changing the system's apt configuration. Idempotent; cached in DEST.
# Prints DEST/include.
#
#   cross/fetch-qemu-plugin-header.sh DEST
set -eu
here=$(cd "$(dirname "$0")" && pwd)
dest=${1:?usage: fetch-qemu-plugin-header.sh DEST}
mkdir -p "$dest"
dest=$(cd "$dest" && pwd)
if [ ! -f "$dest/include/qemu/qemu-plugin.h" ]; then
    if [ ! -f "$dest/qemu.done" ]; then
        # Only the header is unpacked: the whole tree is ~300 MB.
        "$here/fetch-debian-source.sh" qemu "$dest" include/qemu/qemu-plugin.h >/dev/null
    fi
    top=$(cat "$dest/qemu.done")
    mkdir -p "$dest/include/qemu"
    cp "$top/include/qemu/qemu-plugin.h" "$dest/include/qemu/qemu-plugin.h"
fi
echo "$dest/include"
