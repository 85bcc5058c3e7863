/* SPDX-License-Identifier: Apache-2.0 */
#define _POSIX_C_SOURCE 200809L
/* report.html without a browser (issue 19): the page is self-contained
 * (no external reference), holds the summary table with every parameter
 * and its verdict, and embeds every figure of the run: each data URI
 * decodes to exactly the PNG file written beside it. The browser test of
 * the same page is test_report_browser.sh. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "hs_replay.h"
#include "rt_util.h"

static int b64_value(char c)
{
    if (c >= 'A' && c <= 'Z') {
        return c - 'A';
    }
    if (c >= 'a' && c <= 'z') {
        return c - 'a' + 26;
    }
    if (c >= '0' && c <= '9') {
        return c - '0' + 52;
    }
    return c == '+' ? 62 : c == '/' ? 63 : -1;
}

/* Decode base64 from s up to the closing quote (line ends skipped). */
static unsigned char *b64_decode(const char *s, size_t *n_out)
{
    const char *end = strchr(s, '"');
    assert_non_null(end);
    unsigned char *out = malloc((size_t)(end - s));
    assert_non_null(out);
    size_t n = 0;
    unsigned acc = 0;
    int bits = 0;
    for (const char *p = s; p < end; ++p) {
        if (*p == '\n' || *p == '=') {
            continue;
        }
        const int v = b64_value(*p);
        assert_true(v >= 0);
        acc = (acc << 6) | (unsigned)v;
        bits += 6;
        if (bits >= 8) {
            bits -= 8;
            out[n++] = (unsigned char)((acc >> bits) & 0xffu);
        }
    }
    *n_out = n;
    return out;
}

static unsigned char *read_bytes(const char *path, size_t *n)
{
    FILE *f = fopen(path, "rb");
    assert_non_null(f);
    fseek(f, 0, SEEK_END);
    const long len = ftell(f);
    rewind(f);
    unsigned char *b = malloc((size_t)len + 1);
    assert_non_null(b);
    *n = fread(b, 1, (size_t)len, f);
    fclose(f);
    return b;
}

static void test_report_embeds_every_figure(void **state)
{
    (void)state;
    const char *dir = rt_tmpdir();
    char scn[1024];
    snprintf(scn, sizeof scn, "%s/host_sim/scenarios/coils_idle.scn", rt_source_dir());
    const char *log = rt_path(dir, "log.csv");
    /* with a temperature column: the temperature terms and their two figures too */
    const char *gen[] = {"generate", scn, "--log", log, "--set", "duration=900", "--set", "duty_mask=1 1 1",
                         "--set", "temp_profile=orbit", "--set", "att_frame=eci", "--set", "att_error=0.02", NULL};
    assert_int_equal(rt_run_generate(gen), 0);
    char out[1024];
    snprintf(out, sizeof out, "%s", rt_path(dir, "out"));
    const char *argv[] = {"replay", log, "--out", out, "--quiet", NULL};
    assert_int_equal(rt_run_replay(NULL, argv), 0);
    char *html = rt_read_file(rt_path(out, "report.html"));
    assert_non_null(html);
    /* self-contained */
    assert_null(strstr(html, "http:"));
    assert_null(strstr(html, "https:"));
    assert_null(strstr(html, "<link"));
    for (const char *p = strstr(html, "src=\""); p != NULL; p = strstr(p + 1, "src=\"")) {
        assert_int_equal(strncmp(p, "src=\"data:image/png;base64,", 27), 0);
    }
    /* the table: every parameter of the 18-state model with a verdict */
    for (int i = 0; i < MAGCAL_MODEL_18; ++i) {
        char cell[32];
        snprintf(cell, sizeof cell, "<td>%s</td>", hs_replay_state_name(MAGCAL_MODEL_18, i));
        assert_non_null(strstr(html, cell));
    }
    assert_non_null(strstr(html, "<td>cb_x</td>"));
    assert_non_null(strstr(html, "<td>cD33</td>"));
    assert_non_null(strstr(html, "<th>temperature and auxiliary terms</th><td>temp_bias "));
    assert_non_null(strstr(html, "determined</td>"));
    assert_non_null(strstr(html, "<th>misalignment</th><td>m_x "));
    assert_non_null(strstr(html, "<td>m_z</td>"));
    /* every figure written is embedded, byte for byte */
    int embedded = 0;
    for (int k = 0; k < HS_REPLAY_N_FIGURES; ++k) {
        const char *name = hs_replay_figure_file(k);
        if (!rt_file_exists(rt_path(out, name))) {
            continue;
        }
        char id[64];
        snprintf(id, sizeof id, "alt=\"%s\" src=\"data:image/png;base64,\n", name);
        const char *uri = strstr(html, id);
        assert_non_null(uri);
        size_t n_dec = 0, n_file = 0;
        unsigned char *dec = b64_decode(uri + strlen(id), &n_dec);
        unsigned char *file = read_bytes(rt_path(out, name), &n_file);
        assert_true(n_dec == n_file && n_dec > 8);
        assert_memory_equal(dec, file, n_file);
        assert_memory_equal(dec, "\x89PNG\r\n\x1a\n", 8);
        free(dec);
        free(file);
        ++embedded;
    }
    printf("  report.html embeds %d figures\n", embedded);
    /* 18 states with duties, a temperature and an attitude: every figure */
    assert_int_equal(embedded, HS_REPLAY_N_FIGURES);
    free(html);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_report_embeds_every_figure),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
