# SPDX-License-Identifier: Apache-2.0
# Build magcal's flight library with make alone (no CMake):
#
#     make -C make                                   # host cc, build/make/libmagcal.a
#     make -C make O=/tmp/m0 CC=arm-none-eabi-gcc AR=arm-none-eabi-ar \
#          CFLAGS="-mcpu=cortex-m0plus -mthumb -O2"
#     make -C make CPPFLAGS="-DMAGCAL_CONFIG_HEADER=my_magcal_config.h -I/path/to/it"
#
# Variables: CC, AR, CFLAGS (target and optimisation flags; default -O2),
# CPPFLAGS (e.g. MAGCAL_CONFIG_HEADER), O (output directory), WERROR=1 (the
# project's warning set as errors, as CI builds it). Output: $(O)/libmagcal.a
# holding every flight source (make/magcal.mk).
include magcal.mk

O ?= $(MAGCAL_DIR)/build/make
CC ?= cc
AR ?= ar
CFLAGS ?= -O2
WARNINGS := -Wall -Wextra -Wconversion -Wdouble-promotion -Wshadow -Wstrict-prototypes -Wvla
ifeq ($(WERROR),1)
WARNINGS += -Werror
endif

OBJS := $(patsubst $(MAGCAL_DIR)/src/%.c,$(O)/obj/%.o,$(MAGCAL_SRCS))

.PHONY: all clean
all: $(O)/libmagcal.a

$(O)/libmagcal.a: $(OBJS)
	rm -f $@
	$(AR) rcs $@ $^

$(O)/obj/%.o: $(MAGCAL_DIR)/src/%.c
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS) $(MAGCAL_CFLAGS) $(WARNINGS) $(CPPFLAGS) $(MAGCAL_CPPFLAGS) -MMD -MP -c $< -o $@

clean:
	rm -rf $(O)

-include $(OBJS:.o=.d)
