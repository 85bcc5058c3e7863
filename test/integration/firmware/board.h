/* SPDX-License-Identifier: Apache-2.0 */
/* Board support of the test firmware (board.c). */
#ifndef BOARD_H
#define BOARD_H

#include <stdint.h>

void board_puts(const char *s);
void board_put_int(int32_t v);
void board_put_hex(uint32_t v);
void board_exit(int status);

#endif
