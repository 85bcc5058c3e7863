/* SPDX-License-Identifier: Apache-2.0 */
/* hs_text: message helpers of host_sim (host code).
 *
 *  - hs_set_err: printf into a caller's error buffer (NULL or size 0: nothing);
 *  - hs_echo: a short, printable copy of user input for a message, so that a
 *    1 MB field or a control character never reaches the terminal whole. */
#ifndef HS_TEXT_H
#define HS_TEXT_H

#include <stddef.h>

/* Longest piece of user input a message repeats (characters before "..."). */
#define HS_ECHO_MAX 40
/* Size of a buffer that holds any hs_echo result. */
#define HS_ECHO_SIZE (4 * HS_ECHO_MAX + 48)

#if defined(__GNUC__)
__attribute__((format(printf, 3, 4)))
#endif
void hs_set_err(char *err, size_t errlen, const char *fmt, ...);

/* Copy s into buf[size] for a message: bytes outside printable ASCII become
 * \xHH, and beyond HS_ECHO_MAX characters the copy ends in
 * "... (N bytes)". Returns buf. */
const char *hs_echo(const char *s, char *buf, size_t size);

#endif /* HS_TEXT_H */
