/* SPDX-License-Identifier: Apache-2.0 */
/* hs_filter: the --where expression of host_sim replay, a small language
 * over the columns of the log (docs/replay.md, "Row filters"):
 *
 *   expr   := term { (or | "||") term }
 *   term   := factor { (and | "&&") factor }
 *   factor := (not | "!") factor | "(" expr ")" | COLUMN OP NUMBER
 *   OP     := < <= > >= == = !=
 *
 * COLUMN is a header name (letters, digits, '_', '.', or any text in double
 * quotes; case-insensitive, units in brackets dropped as in the header).
 * A comparison with an empty or non-numeric field is false. The expression
 * is compiled once into postfix form (no recursion, bounded size) and
 * evaluated on the text fields of each row. */
#ifndef HS_FILTER_H
#define HS_FILTER_H

#include <stddef.h>

#define HS_WHERE_MAX_ITEMS 64

typedef enum { HS_W_CMP = 0, HS_W_AND, HS_W_OR, HS_W_NOT } hs_where_kind_t;
typedef enum { HS_OP_LT = 0, HS_OP_LE, HS_OP_GT, HS_OP_GE, HS_OP_EQ, HS_OP_NE } hs_where_op_t;

typedef struct {
    hs_where_kind_t kind;
    int field;          /* HS_W_CMP: index of the column in the row */
    hs_where_op_t op;
    double value;
} hs_where_item_t;

typedef struct {
    hs_where_item_t item[HS_WHERE_MAX_ITEMS];
    int n;
} hs_where_t;

/* Compile expr against the header names[0..n) (already stripped of units).
 * 0, or -1 with a message in err (an unknown column lists the header). */
int hs_where_compile(hs_where_t *w, const char *expr, char *const *names, size_t n, char *err, size_t errlen);
/* 1 if the row (its text fields) passes, 0 if not. */
int hs_where_eval(const hs_where_t *w, char *const *fields);

#endif /* HS_FILTER_H */
