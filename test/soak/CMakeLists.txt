# SPDX-License-Identifier: Apache-2.0
# One simulated year at 1 Hz in float32 (about 31.5 million steps). Label
# "soak": the sanitizer stage skips it (ctest -LE soak), the host stage runs it.
magcal_add_test(NAME test_soak SOURCES test_soak.c FLAVOURS f32 HOST_ONLY LIBS magcal_test_support
                LABELS soak TIMEOUT 1800)
