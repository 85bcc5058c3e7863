# SPDX-License-Identifier: Apache-2.0
# magcal for a plain Makefile build, no CMake. Include this file from the
# firmware's Makefile after setting MAGCAL_DIR (the magcal source tree):
#
#     MAGCAL_DIR := third_party/magcal
#     include $(MAGCAL_DIR)/make/magcal.mk
#     CFLAGS += $(MAGCAL_CPPFLAGS)
#     firmware.elf: $(MAGCAL_OBJS)      # or link make/Makefile's libmagcal.a
#     LDLIBS += -lm                     # sqrtf, fabsf ... on soft-float targets
#
# It defines:
#   MAGCAL_SRCS      every flight source: filter (float32 or float64, from
#                    the configuration header), batch initialiser, IGRF,
#                    fixed-point filter. One static library may hold them
#                    all: a program links only what it calls.
#   MAGCAL_CPPFLAGS  include paths: include/ and config/ (the default
#                    magcal/magcal_config.h; -DMAGCAL_CONFIG_HEADER=... to
#                    override, see config/magcal/magcal_config.h).
#   MAGCAL_CFLAGS    the flags the library needs: ISO C99 (-std=c99, so gcc
#                    does not fuse a*b+c into one instruction and results
#                    match the host's; -ffp-contract=off says it again for
#                    builds that pass -std=gnu*), -fno-math-errno (sqrtf is
#                    then one instruction on FPU targets).
MAGCAL_DIR ?= $(abspath $(dir $(lastword $(MAKEFILE_LIST)))..)
MAGCAL_SRCS := $(sort $(wildcard $(MAGCAL_DIR)/src/*.c))
MAGCAL_CPPFLAGS := -I$(MAGCAL_DIR)/include -I$(MAGCAL_DIR)/config
MAGCAL_CFLAGS := -std=c99 -ffp-contract=off -fno-math-errno
