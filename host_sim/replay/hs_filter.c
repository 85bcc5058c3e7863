/* SPDX-License-Identifier: Apache-2.0 */
/* hs_filter: the --where expression (hs_filter.h), compiled by the
 * shunting-yard algorithm into postfix items and run on a small stack. */
#define _POSIX_C_SOURCE 200809L

#include "hs_filter.h"

#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include "hs_text.h"

#define HS_WHERE_NAME_MAX 128

/* Operator stack entries: the item kinds plus an open parenthesis. */
#define HS_W_PAREN 100

typedef struct {
    const char *p;
    char *err;
    size_t errlen;
} lexer_t;

static void skip_blanks(lexer_t *lx)
{
    while (isspace((unsigned char)*lx->p)) {
        ++lx->p;
    }
}

/* A keyword (and/or/not) followed by a non-name character. */
static int keyword(lexer_t *lx, const char *word)
{
    const size_t n = strlen(word);
    if (strncasecmp(lx->p, word, n) == 0 && !(isalnum((unsigned char)lx->p[n]) || lx->p[n] == '_')) {
        lx->p += n;
        return 1;
    }
    return 0;
}

static int name_char(char c)
{
    return isalnum((unsigned char)c) || c == '_' || c == '.';
}

/* A column name into buf: quoted or a run of name characters. 0 or -1. */
static int read_name(lexer_t *lx, char *buf, size_t size)
{
    size_t n = 0;
    if (*lx->p == '"') {
        ++lx->p;
        while (*lx->p != '\0' && *lx->p != '"') {
            if (n + 1 < size) {
                buf[n++] = *lx->p;
            }
            ++lx->p;
        }
        if (*lx->p != '"') {
            hs_set_err(lx->err, lx->errlen, "unterminated quoted column name");
            return -1;
        }
        ++lx->p;
    } else {
        while (name_char(*lx->p)) {
            if (n + 1 < size) {
                buf[n++] = *lx->p;
            }
            ++lx->p;
        }
    }
    buf[n] = '\0';
    if (n == 0) {
        hs_set_err(lx->err, lx->errlen, "a column name expected at '%.20s'", lx->p);
        return -1;
    }
    return 0;
}

static int read_op(lexer_t *lx, hs_where_op_t *op)
{
    static const struct {
        const char *text;
        hs_where_op_t op;
    } ops[] = {{"<=", HS_OP_LE}, {">=", HS_OP_GE}, {"==", HS_OP_EQ}, {"!=", HS_OP_NE},
               {"<", HS_OP_LT},  {">", HS_OP_GT},  {"=", HS_OP_EQ}};
    for (size_t k = 0; k < sizeof ops / sizeof ops[0]; ++k) {
        const size_t n = strlen(ops[k].text);
        if (strncmp(lx->p, ops[k].text, n) == 0) {
            lx->p += n;
            *op = ops[k].op;
            return 0;
        }
    }
    hs_set_err(lx->err, lx->errlen, "a comparison (< <= > >= == !=) expected at '%.20s'", lx->p);
    return -1;
}

static int read_number(lexer_t *lx, double *v)
{
    char *end = NULL;
    errno = 0;
    const double x = strtod(lx->p, &end);
    if (end == lx->p || errno == ERANGE || !isfinite(x)) {
        hs_set_err(lx->err, lx->errlen, "a number expected at '%.20s'", lx->p);
        return -1;
    }
    lx->p = end;
    *v = x;
    return 0;
}

static int find_column(const char *name, char *const *names, size_t n)
{
    for (size_t f = 0; f < n; ++f) {
        if (strcasecmp(name, names[f]) == 0) {
            return (int)f;
        }
    }
    return -1;
}

/* The header's names, comma-separated, for a message. */
static void list_names(char *buf, size_t size, char *const *names, size_t n)
{
    size_t used = 0;
    buf[0] = '\0';
    for (size_t f = 0; f < n && used + 1 < size; ++f) {
        used += (size_t)snprintf(buf + used, size - used, "%s%s", f ? ", " : "", names[f]);
    }
}

/* Precedence of an operator item: not > and > or. */
static int prec(int kind)
{
    return kind == HS_W_NOT ? 3 : kind == HS_W_AND ? 2 : kind == HS_W_OR ? 1 : 0;
}

static int emit(hs_where_t *w, hs_where_item_t it, lexer_t *lx)
{
    if (w->n >= HS_WHERE_MAX_ITEMS) {
        hs_set_err(lx->err, lx->errlen, "expression too long (at most %d terms)", HS_WHERE_MAX_ITEMS);
        return -1;
    }
    w->item[w->n++] = it;
    return 0;
}

int hs_where_compile(hs_where_t *w, const char *expr, char *const *names, size_t n, char *err, size_t errlen)
{
    lexer_t lx = {expr, err, errlen};
    int ops[HS_WHERE_MAX_ITEMS];
    int nops = 0;
    int want_operand = 1; /* a comparison, 'not' or '(' is expected */
    int depth_values = 0; /* values the postfix form would leave on the stack */
    memset(w, 0, sizeof(*w));
    for (;;) {
        skip_blanks(&lx);
        if (*lx.p == '\0') {
            break;
        }
        if (want_operand) {
            if (keyword(&lx, "not") || (*lx.p == '!' && lx.p[1] != '=' && ++lx.p)) {
                if (nops >= HS_WHERE_MAX_ITEMS) {
                    hs_set_err(err, errlen, "expression too deep");
                    return -1;
                }
                ops[nops++] = HS_W_NOT;
                continue;
            }
            if (*lx.p == '(') {
                ++lx.p;
                if (nops >= HS_WHERE_MAX_ITEMS) {
                    hs_set_err(err, errlen, "expression too deep");
                    return -1;
                }
                ops[nops++] = HS_W_PAREN;
                continue;
            }
            char name[HS_WHERE_NAME_MAX];
            hs_where_item_t it = {HS_W_CMP, 0, HS_OP_EQ, 0.0};
            if (read_name(&lx, name, sizeof name) != 0) {
                return -1;
            }
            it.field = find_column(name, names, n);
            if (it.field < 0) {
                char list[512];
                list_names(list, sizeof list, names, n);
                hs_set_err(err, errlen, "no column '%s' in the header (it has: %s)", name, list);
                return -1;
            }
            skip_blanks(&lx);
            if (read_op(&lx, &it.op) != 0) {
                return -1;
            }
            skip_blanks(&lx);
            if (read_number(&lx, &it.value) != 0 || emit(w, it, &lx) != 0) {
                return -1;
            }
            ++depth_values;
            want_operand = 0;
            continue;
        }
        if (*lx.p == ')') {
            ++lx.p;
            while (nops > 0 && ops[nops - 1] != HS_W_PAREN) {
                hs_where_item_t it = {(hs_where_kind_t)ops[--nops], 0, HS_OP_EQ, 0.0};
                if (emit(w, it, &lx) != 0) {
                    return -1;
                }
                depth_values -= (it.kind != HS_W_NOT);
            }
            if (nops == 0) {
                hs_set_err(err, errlen, "')' without '('");
                return -1;
            }
            --nops;
            continue;
        }
        int kind;
        if (keyword(&lx, "and") || (strncmp(lx.p, "&&", 2) == 0 && (lx.p += 2))) {
            kind = HS_W_AND;
        } else if (keyword(&lx, "or") || (strncmp(lx.p, "||", 2) == 0 && (lx.p += 2))) {
            kind = HS_W_OR;
        } else {
            hs_set_err(err, errlen, "'and', 'or' or ')' expected at '%.20s'", lx.p);
            return -1;
        }
        while (nops > 0 && ops[nops - 1] != HS_W_PAREN && prec(ops[nops - 1]) >= prec(kind)) {
            hs_where_item_t it = {(hs_where_kind_t)ops[--nops], 0, HS_OP_EQ, 0.0};
            if (emit(w, it, &lx) != 0) {
                return -1;
            }
            depth_values -= (it.kind != HS_W_NOT);
        }
        ops[nops++] = kind;
        want_operand = 1;
    }
    if (want_operand) {
        hs_set_err(err, errlen, w->n == 0 ? "empty expression" : "the expression ends after an operator");
        return -1;
    }
    while (nops > 0) {
        hs_where_item_t it = {(hs_where_kind_t)ops[--nops], 0, HS_OP_EQ, 0.0};
        if (it.kind == (hs_where_kind_t)HS_W_PAREN) {
            hs_set_err(err, errlen, "'(' without ')'");
            return -1;
        }
        if (emit(w, it, &lx) != 0) {
            return -1;
        }
        depth_values -= (it.kind != HS_W_NOT);
    }
    if (depth_values != 1) {
        hs_set_err(err, errlen, "malformed expression");
        return -1;
    }
    return 0;
}

static int compare(const hs_where_item_t *it, const char *text)
{
    char *end = NULL;
    const double x = strtod(text, &end);
    if (end == text || *end != '\0' || isnan(x)) {
        return 0;
    }
    switch (it->op) {
    case HS_OP_LT: return x < it->value;
    case HS_OP_LE: return x <= it->value;
    case HS_OP_GT: return x > it->value;
    case HS_OP_GE: return x >= it->value;
    case HS_OP_EQ: return x == it->value;
    default: return x != it->value;
    }
}

int hs_where_eval(const hs_where_t *w, char *const *fields)
{
    int stack[HS_WHERE_MAX_ITEMS];
    int sp = 0;
    for (int k = 0; k < w->n; ++k) {
        const hs_where_item_t *it = &w->item[k];
        if (it->kind == HS_W_CMP) {
            stack[sp++] = compare(it, fields[it->field]);
        } else if (it->kind == HS_W_NOT) {
            stack[sp - 1] = !stack[sp - 1];
        } else {
            --sp;
            stack[sp - 1] = (it->kind == HS_W_AND) ? (stack[sp - 1] && stack[sp]) : (stack[sp - 1] || stack[sp]);
        }
    }
    return sp == 1 ? stack[0] : 0;
}
