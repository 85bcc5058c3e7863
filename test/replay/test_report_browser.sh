#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# report.html in a real browser (issue 19): headless Chromium (Debian's
# package, tools/deps.sh browser) opens the report of a short generated run
#   1. the page's own count of decoded figures (img.naturalWidth > 0, written
#      into the title on load) must equal the PNGs of the run (at least 8);
#   2. a screenshot of the page (1400 x 2600) must show the figures: its
#      lower half, below the tables, holds the figures' coloured pixels (the
#      page's text is black or grey; the verdict colours are in the tables).
# Usage: test_report_browser.sh HOST_SIM SOURCE_DIR [OUT_DIR]
# Exit 77 (skipped) when no chromium is installed.
set -euo pipefail
host_sim=$1
src=$2
work=${3:-$(mktemp -d)}
browser=$(command -v chromium || command -v chromium-browser || true)
if [ -z "$browser" ]; then
  echo "test_report_browser: chromium not installed (tools/deps.sh browser): skipped"
  exit 77
fi
mkdir -p "$work"
profile=$(mktemp -d)
trap 'rm -rf "$profile"' EXIT
"$host_sim" generate "$src/host_sim/scenarios/coils_idle.scn" --set duration=900 --set duty_mask="1 1 1" \
  --log "$work/log.csv" --truth "$work/truth.json" >/dev/null
"$host_sim" replay "$work/log.csv" --truth "$work/truth.json" --out "$work/out" --quiet
n_png=$(ls "$work/out"/*.png | wc -l)
[ "$n_png" -ge 8 ] || { echo "FAIL: only $n_png figures written"; exit 1; }

chrome() {
  # a fresh profile, no network services, no GPU; a virtual time budget so
  # that the load event (and the page's count) has happened
  timeout 120 "$browser" --headless --no-sandbox --disable-gpu --disable-background-networking \
    --disable-component-update --disable-sync --no-first-run --user-data-dir="$profile" \
    --virtual-time-budget=5000 "$@" 2>/dev/null
}
title=$(chrome --dump-dom "file://$work/out/report.html" | grep -o '<title>[^<]*</title>')
echo "title: $title"
case "$title" in
  *"($n_png/$n_png figures)"*) ;;
  *) echo "FAIL: the browser decoded not all of the $n_png figures"; exit 1 ;;
esac

chrome --screenshot="$work/shot.png" --window-size=1400,2600 "file://$work/out/report.html" >/dev/null
# coloured pixels (the figures' blue, green, red; the text is grey or black)
python3 - "$work/shot.png" <<'PY'
import struct, sys, zlib

def coloured(path):
    data = open(path, "rb").read()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", path
    pos, idat, w = 8, b"", 0
    while pos < len(data):
        n, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + n]
        if kind == b"IHDR":
            w, h, depth, ctype = struct.unpack(">IIBB", body[:10])
            assert depth == 8 and ctype in (2, 6), (depth, ctype)
            bpp = 3 if ctype == 2 else 4
        elif kind == b"IDAT":
            idat += body
        pos += 12 + n
    raw = zlib.decompress(idat)
    stride = w * bpp
    prev = bytearray(stride)
    count = 0
    # every 4th row is counted (the rows must all be unfiltered)
    for y in range(h):
        f = raw[y * (stride + 1)]
        line = bytearray(raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)])
        if f == 1:
            for i in range(bpp, stride):
                line[i] = (line[i] + line[i - bpp]) & 255
        elif f == 2:
            line = bytearray((a + b) & 255 for a, b in zip(line, prev))
        elif f == 3:
            for i in range(stride):
                left = line[i - bpp] if i >= bpp else 0
                line[i] = (line[i] + ((left + prev[i]) >> 1)) & 255
        elif f == 4:
            for i in range(stride):
                a = line[i - bpp] if i >= bpp else 0
                b, c = prev[i], prev[i - bpp] if i >= bpp else 0
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                line[i] = (line[i] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
        if y % 4 == 0 and y >= h // 2:
            for x in range(0, stride, bpp * 2):
                r, g, b = line[x], line[x + 1], line[x + 2]
                count += max(r, g, b) - min(r, g, b) > 60
        prev = line
    return count

n = coloured(sys.argv[1])
print("coloured pixels in the lower half (every 8th): %d (at least 1000 wanted)" % n)
sys.exit(0 if n >= 1000 else 1)
PY
echo "screenshot: $work/shot.png"
echo "test_report_browser: OK"
