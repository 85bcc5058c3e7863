/* SPDX-License-Identifier: Apache-2.0 */
#define _POSIX_C_SOURCE 200809L
/* Bounded memory (issue 13, item 17): the record store on disk
 * (hs_store.h) read forwards, backwards and changed across its windows, and
 * the command, which keeps the rows on disk, giving exactly what the
 * in-memory run (hs_replay_run, the entry point of the Python package)
 * gives on the same log. */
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
#include "hs_store.h"
#include "rt_util.h"
#include "synth.h"

/* More than two windows, and not a multiple of one. */
#define N_RECORDS (2 * HS_STORE_WINDOW + 123)
#define N_SAMPLES (2 * HS_STORE_WINDOW + 808)
#define SEED 777

typedef struct {
    int64_t k;
    double v[5];
} rec_t;

static void fill(rec_t *r, size_t k, double scale)
{
    r->k = (int64_t)k;
    for (int i = 0; i < 5; ++i) {
        r->v[i] = scale * (double)k + (double)i;
    }
}

static void check(const rec_t *r, size_t k, double scale)
{
    assert_non_null(r);
    assert_true(r->k == (int64_t)k);
    for (int i = 0; i < 5; ++i) {
        assert_true(r->v[i] == scale * (double)k + (double)i);
    }
}

static void test_file_store(void **state)
{
    (void)state;
    hs_store_t s;
    assert_int_equal(hs_store_file(&s, sizeof(rec_t)), 0);
    for (size_t k = 0; k < N_RECORDS; ++k) {
        rec_t r;
        fill(&r, k, 1.0);
        assert_int_equal(hs_store_append(&s, &r), 0);
    }
    assert_int_equal(s.n, N_RECORDS);
    assert_true(s.win_n <= HS_STORE_WINDOW);
    for (size_t k = N_RECORDS; k-- > 0;) {
        check(hs_store_get(&s, k), k, 1.0);
    }
    assert_null(hs_store_get(&s, N_RECORDS));
    /* change every third record, forwards; read them back in another order */
    for (size_t k = 0; k < N_RECORDS; k += 3) {
        rec_t *r = hs_store_at(&s, k);
        assert_non_null(r);
        fill(r, k, -2.0);
    }
    assert_int_equal(hs_store_flush(&s), 0);
    for (size_t i = 0; i < N_RECORDS; ++i) {
        const size_t k = (i * 7919u) % N_RECORDS; /* jumps between windows */
        check(hs_store_get(&s, k), k, k % 3 == 0 ? -2.0 : 1.0);
    }
    /* appending after reads elsewhere continues the array */
    rec_t r;
    fill(&r, N_RECORDS, 1.0);
    assert_int_equal(hs_store_append(&s, &r), 0);
    check(hs_store_get(&s, N_RECORDS), N_RECORDS, 1.0);
    check(hs_store_get(&s, 0), 0, -2.0);
    hs_store_close(&s);
}

/* A view reads what the store holds (the last window written back first),
 * backwards while the store reads forwards; closing it leaves the store. */
static void test_view(void **state)
{
    (void)state;
    hs_store_t s, v;
    assert_int_equal(hs_store_file(&s, sizeof(rec_t)), 0);
    for (size_t k = 0; k < N_RECORDS; ++k) {
        rec_t r;
        fill(&r, k, 3.0);
        assert_int_equal(hs_store_append(&s, &r), 0);
    }
    assert_int_equal(hs_store_view(&s, &v), 0);
    assert_int_equal(v.n, N_RECORDS);
    assert_true(v.base != s.base);
    for (size_t k = 0; k < N_RECORDS; ++k) {
        check(hs_store_get(&s, k), k, 3.0);
        check(hs_store_get(&v, N_RECORDS - 1 - k), N_RECORDS - 1 - k, 3.0);
    }
    assert_int_equal(hs_store_append(&v, &(rec_t){0}), -1); /* a view only reads */
    hs_store_close(&v);
    check(hs_store_get(&s, 0), 0, 3.0);
    check(hs_store_get(&s, N_RECORDS - 1), N_RECORDS - 1, 3.0);
    hs_store_close(&s);
    /* a view of a memory store reads the same array */
    rec_t mem[3];
    for (size_t k = 0; k < 3; ++k) {
        fill(&mem[k], k, 5.0);
    }
    hs_store_memory(&s, mem, 3, sizeof(rec_t));
    assert_int_equal(hs_store_view(&s, &v), 0);
    check(hs_store_get(&v, 2), 2, 5.0);
    hs_store_close(&v);
    hs_store_close(&s);
}

/* A log with varying duties, so the 18-state model, the lag and the warm
 * start all take part. */
static void write_log(const char *path)
{
    synth_config_t cfg;
    synth_default_config(&cfg, SEED, 1);
    cfg.lag = 1;
    synth_t s;
    synth_init(&s, &cfg);
    FILE *f = fopen(path, "w");
    assert_non_null(f);
    fprintf(f, "t,bx,by,bz,ux,uy,uz,href\n");
    for (int k = 0; k < N_SAMPLES; ++k) {
        synth_sample_t o;
        synth_next(&s, &o);
        fprintf(f, "%.6f,%.3f,%.3f,%.3f,%.6f,%.6f,%.6f,%.3f\n", (double)o.t_us * 1e-6, o.b_nT[0], o.b_nT[1],
                o.b_nT[2], o.duty[0], o.duty[1], o.duty[2], o.href_nT);
    }
    fclose(f);
}

/* The file without its run_time_s line. */
static char *read_without_time(const char *path)
{
    char *t = rt_read_file(path);
    assert_non_null(t);
    char *line = strstr(t, "\"run_time_s\"");
    if (line != NULL) {
        *line = '\0';
    }
    return t;
}

static void test_disk_run_equals_memory_run(void **state)
{
    (void)state;
    const char *dir = rt_tmpdir();
    char log_path[512], out[512], mem_sum[512], mem_res[512], mem_est[512];
    snprintf(log_path, sizeof log_path, "%s/store.csv", dir);
    snprintf(out, sizeof out, "%s/out_store", dir);
    snprintf(mem_sum, sizeof mem_sum, "%s/mem_summary.json", dir);
    snprintf(mem_res, sizeof mem_res, "%s/mem_residuals.csv", dir);
    snprintf(mem_est, sizeof mem_est, "%s/mem_estimates.csv", dir);
    write_log(log_path);
    const char *argv[] = {"replay", log_path, "--lag", "1", "--warm-start", "1500", "--out", out, "--no-plots",
                          "--quiet", NULL};
    assert_int_equal(rt_run_replay(NULL, argv), 0);

    hs_replay_opts_t o;
    hs_replay_opts_default(&o);
    assert_int_equal(hs_replay_parse_args(10, (char **)argv, &o, stderr), 0);
    hs_log_t log;
    assert_int_equal(hs_log_read(log_path, &o.log, &log, NULL), HS_LOG_OK);
    static hs_replay_result_t res;
    FILE *est = fopen(mem_est, "w");
    assert_non_null(est);
    hs_replay_write_estimates_header(est, hs_replay_resolve_terms(&o, &log));
    assert_int_equal(hs_replay_run(&o, &log, est, &res, stderr), 0);
    fclose(est);
    assert_int_equal(res.model, 18);
    assert_true(res.warm_loaded);
    assert_int_equal(res.n_pts, N_SAMPLES);
    assert_int_equal(hs_replay_write_summary_json(mem_sum, &o, &log, &res), 0);
    assert_int_equal(hs_replay_write_residuals_csv(mem_res, &res), 0);

    const char *pairs[3][2] = {{mem_sum, "summary.json"}, {mem_res, "residuals.csv"}, {mem_est, "estimates.csv"}};
    for (int i = 0; i < 3; ++i) {
        char *a = read_without_time(pairs[i][0]);
        char *b = read_without_time(rt_path(out, pairs[i][1]));
        assert_string_equal(a, b);
        free(a);
        free(b);
    }
    hs_replay_result_free(&res);
    hs_log_free(&log);
    hs_replay_opts_free(&o);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_file_store),
        cmocka_unit_test(test_view),
        cmocka_unit_test(test_disk_run_equals_memory_run),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
