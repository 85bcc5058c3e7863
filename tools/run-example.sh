#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# The main job: build host_sim and replay the real in-orbit log of skCube
# (June 2017) with the default filter configuration and the log's column
# mapping. Installs missing Debian packages first. Output: build/skcube_replay/
# (summary.json, estimates.csv, PNG plots) and a summary on stdout.
set -euo pipefail
cd "$(dirname "$0")/.."
tools/deps.sh host
cmake --preset host-release >/dev/null
cmake --build --preset host-release -j "$(nproc 2>/dev/null || echo 2)" --target host_sim
build/host-release/host_sim/host_sim replay examples/skcube/skcube_adcs_2017.csv \
  --options examples/skcube/replay.opts --out build/skcube_replay "$@"
