#!/bin/sh
# SPDX-License-Identifier: Apache-2.0
# Download (not build) the Debian source package PKG into DEST, without
# touching the system's apt configuration: a private deb-src sources file,
# private lists and cache under DEST/apt. Idempotent: does nothing if
# DEST/PKG.done exists. Prints the path of the unpacked orig tarball's
# top directory on stdout.
#
#   cross/fetch-debian-source.sh PKG DEST [MEMBER]
# MEMBER (optional): unpack only this path of the tarball (below its top
# directory), e.g. include/qemu/qemu-plugin.h.
set -eu
pkg=$1
dest=$2
member=${3:-}
mkdir -p "$dest"
dest=$(cd "$dest" && pwd)
stamp="$dest/$pkg.done"
if [ -f "$stamp" ]; then
    cat "$stamp"
    exit 0
fi
apt_dir="$dest/apt"
mkdir -p "$apt_dir/lists/partial" "$apt_dir/cache/archives/partial" "$dest/src-$pkg"
sources="$apt_dir/deb-src.sources"
if [ -f /etc/apt/sources.list.d/debian.sources ]; then
    sed 's/^Types:.*/Types: deb-src/' /etc/apt/sources.list.d/debian.sources > "$sources.tmp"
else
    # One-line format fallback: turn every "deb " line into "deb-src ".
    grep -h '^deb ' /etc/apt/sources.list | sed 's/^deb /deb-src /' > "$apt_dir/deb-src.list"
    : > "$sources.tmp"
fi
mv "$sources.tmp" "$sources"
if [ -s "$sources" ]; then
    srcopt="-o Dir::Etc::SourceList=/dev/null -o Dir::Etc::SourceParts=$apt_dir/parts"
    mkdir -p "$apt_dir/parts"
    cp "$sources" "$apt_dir/parts/debian.sources"
else
    srcopt="-o Dir::Etc::SourceList=$apt_dir/deb-src.list -o Dir::Etc::SourceParts=/dev/null"
fi
# shellcheck disable=SC2086
opts="$srcopt -o Dir::State::Lists=$apt_dir/lists -o Dir::Cache=$apt_dir/cache -o Debug::NoLocking=1 -o APT::Sandbox::User=root"
# shellcheck disable=SC2086
apt-get -q $opts update >&2
# shellcheck disable=SC2086
(cd "$dest/src-$pkg" && apt-get -q $opts source --download-only "$pkg" >&2)
orig=$(ls "$dest/src-$pkg"/*.orig.tar.* | head -n 1)
top=$(tar -tf "$orig" | head -n 1 | cut -d/ -f1)
if [ -n "$member" ]; then
    tar -C "$dest/src-$pkg" -xf "$orig" "$top/$member"
else
    tar -C "$dest/src-$pkg" -xf "$orig"
fi
echo "$dest/src-$pkg/$top" > "$stamp"
cat "$stamp"
