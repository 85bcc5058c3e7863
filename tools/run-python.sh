#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# The Python package (python/, docs/python.md) in a venv of Debian's python3:
# pip builds it from this tree with scikit-build-core and CMake, every Python
# package pinned by python/constraints.txt.
#   tools/run-python.sh test      pytest: numbers identical to host_sim replay, bad inputs, filter, plots
#   tools/run-python.sh example   examples/python/replay_skcube.py: figures in build/python_example/
# The venv is build/python-venv (kept between runs; the package is rebuilt each time).
set -euo pipefail
cd "$(dirname "$0")/.."
what=${1:-test}
root=$PWD
tools/deps.sh host python
venv=$root/build/python-venv
py=/usr/bin/python3
[ -x "$py" ] || py=$(command -v python3)
if [ ! -x "$venv/bin/python" ]; then
  "$py" -m venv "$venv"
fi
export PIP_CONSTRAINT=$root/python/constraints.txt   # also pins the isolated build environment
export PIP_DISABLE_PIP_VERSION_CHECK=1
"$venv/bin/pip" install -q "$root/python[test]"

case "$what" in
  test)
    # the command-line tool the tests compare with
    cmake --preset host-release >/dev/null
    cmake --build --preset host-release -j "$(nproc 2>/dev/null || echo 2)" --target host_sim
    export MAGCAL_HOST_SIM=$root/build/host-release/host_sim/host_sim MAGCAL_REQUIRE_CLI=1 MPLBACKEND=Agg
    # from outside the tree, so that the installed package is the one imported
    cd "$root/build"
    set +e
    "$venv/bin/python" -m pytest -q -p no:cacheprovider "$root/python/tests"
    rc=$?
    set -e
    if [ "$rc" -eq 5 ]; then
      echo "python: pytest collected no test (exit 5): the test files are missing" >&2
      exit 1
    fi
    exit "$rc"
    ;;
  example)
    export MPLBACKEND=${MPLBACKEND:-Agg}
    shift || true
    "$venv/bin/python" examples/python/replay_skcube.py "$@"
    ;;
  *)
    echo "usage: tools/run-python.sh [test|example [OUT_DIR]]" >&2
    exit 2
    ;;
esac
