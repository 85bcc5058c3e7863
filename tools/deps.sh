#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Install the Debian 12 packages a stage needs, if missing, and check that the
# upstream versions are the ones the project was built and tested with.
#   tools/deps.sh host     compilers, CMake, CMocka, Eigen, gnuplot, python3
#   tools/deps.sh cross    Arm and RISC-V bare-metal compilers, QEMU
#   tools/deps.sh lint     cppcheck (with the MISRA addon), clang-tidy, clang-format-14
#   tools/deps.sh fuzz     clang and its libFuzzer/sanitizer runtime
#   tools/deps.sh coverage gcovr
#   tools/deps.sh python   venv and headers of Debian's python3 (the Python package)
#   tools/deps.sh browser  chromium (headless: the replay report test, replay_report_browser)
# Several stages may be given at once. Needs root (or sudo) to install.
set -euo pipefail

declare -A PIN=(
  [cmake]=3.25 [gcc]=12.2 [g++]=12.2 [make]=4.3 [pkg-config]=1.8 [python3]=3.11
  [libcmocka-dev]=1.1.5 [libeigen3-dev]=3.4.0 [gnuplot-nox]=5.4
  [gcc-arm-none-eabi]=12.2 [libnewlib-arm-none-eabi]=3.3.0 [qemu-system-arm]=7.2
  [gcc-riscv64-unknown-elf]=12.2 [picolibc-riscv64-unknown-elf]=1.8 [qemu-system-misc]=7.2
  [cppcheck]=2.10 [clang-tidy]=14.0 [clang-format-14]=14.0
  [clang]=14.0 [libclang-rt-14-dev]=14.0.6 [gcovr]=5.2
  [python3-venv]=3.11 [python3-dev]=3.11 [chromium]=156
)
HOST_PKGS=(cmake gcc g++ make pkg-config python3 libcmocka-dev libeigen3-dev gnuplot-nox)
CROSS_PKGS=(gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm gcc-riscv64-unknown-elf
            picolibc-riscv64-unknown-elf qemu-system-misc)
LINT_PKGS=(cppcheck clang-tidy clang-format-14)
FUZZ_PKGS=(clang libclang-rt-14-dev)
COVERAGE_PKGS=(gcovr)
PYTHON_PKGS=(python3 python3-venv python3-dev)
BROWSER_PKGS=(chromium)

installed() { dpkg-query -W -f '${Status}' "$1" 2>/dev/null | grep -q 'install ok installed'; }

# Upstream part of a Debian version: drop the epoch and the Debian revision.
upstream() { dpkg-query -W -f '${Version}' "$1" | sed -E 's/^[0-9]+://; s/[-+~].*$//'; }

ensure() {
  local missing=()
  for p in "$@"; do installed "$p" || missing+=("$p"); done
  if [ ${#missing[@]} -gt 0 ]; then
    local SUDO=""
    [ "$(id -u)" -eq 0 ] || SUDO=sudo
    echo "deps: installing ${missing[*]}" >&2
    $SUDO apt-get update -qq
    # --no-install-recommends: the Arm toolchain pulls a 313 MB C++ library otherwise.
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >&2
  fi
  for p in "$@"; do
    local v; v=$(upstream "$p")
    case "$v" in
      "${PIN[$p]}"*) ;;
      *) echo "deps: warning: $p is $v, the project is tested with ${PIN[$p]}" >&2 ;;
    esac
  done
}

for stage in "$@"; do
  case "$stage" in
    host) ensure "${HOST_PKGS[@]}" ;;
    cross) ensure "${CROSS_PKGS[@]}" ;;
    lint) ensure "${LINT_PKGS[@]}" ;;
    fuzz) ensure "${FUZZ_PKGS[@]}" ;;
    coverage) ensure "${COVERAGE_PKGS[@]}" ;;
    python) ensure "${PYTHON_PKGS[@]}" ;;
    browser) ensure "${BROWSER_PKGS[@]}" ;;
    *) echo "deps: unknown stage '$stage' (host, cross, lint, fuzz, coverage, python, browser)" >&2; exit 2 ;;
  esac
done
