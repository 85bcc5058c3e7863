# SPDX-License-Identifier: Apache-2.0
# Zephyr module: add this repository to the west manifest (or to
# ZEPHYR_EXTRA_MODULES) and set CONFIG_MAGCAL=y (docs/integration.md).
name: magcal
build:
  cmake: zephyr
  kconfig: zephyr/Kconfig
