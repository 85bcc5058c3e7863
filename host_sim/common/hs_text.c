/* SPDX-License-Identifier: Apache-2.0 */
/* hs_text: see hs_text.h. */
#include "hs_text.h"

#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#define HS_PRINTABLE_FIRST 0x20
#define HS_PRINTABLE_LAST 0x7e

void hs_set_err(char *err, size_t errlen, const char *fmt, ...)
{
    if (err == NULL || errlen == 0) {
        return;
    }
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(err, errlen, fmt, ap);
    va_end(ap);
}

const char *hs_echo(const char *s, char *buf, size_t size)
{
    static const char hex[] = "0123456789abcdef";
    if (buf == NULL || size == 0) {
        return "";
    }
    const size_t len = (s != NULL) ? strlen(s) : 0;
    size_t o = 0;
    size_t i = 0;
    for (; i < len && i < HS_ECHO_MAX; ++i) {
        const unsigned char c = (unsigned char)s[i];
        const int plain = c >= HS_PRINTABLE_FIRST && c <= HS_PRINTABLE_LAST && c != '\\';
        const size_t need = plain ? 1u : 4u;
        if (o + need + 1 > size) {
            break;
        }
        if (plain) {
            buf[o++] = (char)c;
        } else {
            buf[o++] = '\\';
            buf[o++] = 'x';
            buf[o++] = hex[c >> 4];
            buf[o++] = hex[c & 0xfu];
        }
    }
    buf[o] = '\0';
    if (i < len) {
        snprintf(buf + o, size - o, "... (%zu bytes)", len);
    }
    return buf;
}
