#!/bin/sh
# SPDX-License-Identifier: Apache-2.0
# Fetch the source of Debian's cmocka (1.1.5 on bookworm) into DEST, for
# building CMocka with the target C library (the libcmocka-dev package is
# x86 only). Idempotent; the download is cached in DEST. Prints the source
# directory (the one holding src/cmocka.c and include/cmocka.h).
#
#   cross/fetch-cmocka.sh DEST
# then configure with -DMAGCAL_CMOCKA_SOURCE_DIR=<printed directory>.
# Without that option, a cross configure calls this script itself with
# DEST = <build dir>/_deps.
set -eu
here=$(cd "$(dirname "$0")" && pwd)
dest=${1:?usage: fetch-cmocka.sh DEST}
dir=$("$here/fetch-debian-source.sh" cmocka "$dest")
test -f "$dir/src/cmocka.c" && test -f "$dir/include/cmocka.h"
echo "$dir"
