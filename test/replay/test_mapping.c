/* SPDX-License-Identifier: Apache-2.0 */
#define _POSIX_C_SOURCE 200809L
/* Column mapping, count scales and axis permutation: a log rewritten in a
 * foreign layout (other names and order, raw magnetometer and PWM counts,
 * permuted and negated axes, extra columns) must give the same calibration
 * as the original, within the small effect of the count quantisation. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "rt_util.h"

#define NT_PER_COUNT 50.0
#define COUNTS_PER_DUTY 2000.0
#define SAME_SIGMAS 1.5     /* foreign vs original estimates, in sigmas */
#define SAME_RESIDUAL 0.05  /* relative difference of the final RMS */

/* Rewrite the generator's log (t,bx,by,bz,ux,uy,uz,href,...) as a foreign one:
 * file x = sensor y, file y = -sensor x, file z = sensor z (so that
 * --axes -y,x,z restores the sensor frame), counts of 50 nT, duty counts. */
static void write_foreign(const char *in, const char *out)
{
    char *text = rt_read_file(in);
    assert_non_null(text);
    FILE *f = fopen(out, "w");
    assert_non_null(f);
    fprintf(f, "# foreign layout\nframe,BrefTotal,MAGZ,MAGY,MAGX,pwm_c,pwm_b,pwm_a,time_s,note\n");
    char *save = NULL;
    long k = 0;
    for (char *line = strtok_r(text, "\n", &save); line != NULL; line = strtok_r(NULL, "\n", &save)) {
        if (line[0] == '#' || line[0] == 't') {
            continue;
        }
        double v[8];
        char *p = line;
        for (int i = 0; i < 8; ++i) {
            v[i] = strtod(p, &p);
            ++p;
        }
        double sx = v[1], sy = v[2], sz = v[3];
        fprintf(f, "%ld,%.3f,%.0f,%.0f,%.0f,%.0f,%.0f,%.0f,%.3f,ok\n", k++, v[7],
                round(sz / NT_PER_COUNT), round(-sx / NT_PER_COUNT), round(sy / NT_PER_COUNT),
                round(v[6] * COUNTS_PER_DUTY), round(v[5] * COUNTS_PER_DUTY),
                round(v[4] * COUNTS_PER_DUTY), v[0]);
    }
    fclose(f);
    free(text);
}

static char *replay(const char *const *argv, const char *out)
{
    assert_int_equal(rt_run_replay(NULL, argv), 0);
    char *js = rt_read_file(rt_path(out, "summary.json"));
    assert_non_null(js);
    return js;
}

static void test_foreign_layout_same_calibration(void **state)
{
    (void)state;
    const char *dir = rt_tmpdir();
    char scn[1024];
    snprintf(scn, sizeof scn, "%s/host_sim/scenarios/bdot.scn", rt_source_dir());
    const char *log = rt_path(dir, "bdot.csv");
    const char *foreign = rt_path(dir, "foreign.csv");
    const char *gen[] = {"generate", scn, "--log", log, NULL};
    assert_int_equal(rt_run_generate(gen), 0);
    write_foreign(log, foreign);

    const char *out_a = rt_path(dir, "out_plain");
    const char *a[] = {"replay", log, "--out", out_a, "--no-plots", "--quiet", NULL};
    char *ja = replay(a, out_a);
    char scale[32], dscale[32];
    snprintf(scale, sizeof scale, "%g", NT_PER_COUNT);
    snprintf(dscale, sizeof dscale, "%g", 1.0 / COUNTS_PER_DUTY);
    const char *out_b = rt_path(dir, "out_foreign");
    const char *b[] = {"replay", foreign, "--map",
                       "t=time_s,bx=MAGX,by=MAGY,bz=MAGZ,ux=pwm_a,uy=pwm_b,uz=pwm_c,href=BrefTotal",
                       "--scale", scale, "--duty-scale", dscale, "--axes", "-y,x,z",
                       "--out", out_b, "--no-plots", "--quiet", NULL};
    char *jb = replay(b, out_b);

    double va[32], vb[32], sa[32];
    const char *keys[][2] = {{"bias_nT", "bias_sigma_nT"}, {"D", "D_sigma"}, {"K_nT", "K_sigma_nT"}};
    for (int g = 0; g < 3; ++g) {
        int n = rt_json_numbers(ja, keys[g][0], va, 32);
        assert_int_equal(rt_json_numbers(jb, keys[g][0], vb, 32), n);
        assert_int_equal(rt_json_numbers(ja, keys[g][1], sa, 32), n);
        for (int i = 0; i < n; ++i) {
            double z = (vb[i] - va[i]) / sa[i];
            printf("  %s[%d]: original %.6g, foreign %.6g (%.2f sigma)\n", keys[g][0], i, va[i],
                   vb[i], z);
            assert_true(fabs(z) < SAME_SIGMAS);
        }
    }
    double fa = rt_json_sub(ja, "residual_rms_nT", "final");
    double fb = rt_json_sub(jb, "residual_rms_nT", "final");
    printf("  final RMS: original %.2f nT, foreign %.2f nT\n", fa, fb);
    assert_true(fabs(fb / fa - 1.0) < SAME_RESIDUAL);
    double m;
    rt_json_numbers(jb, "model", &m, 1);
    assert_true(m == 18); /* the mapped duty columns were found and vary */
    free(ja);
    free(jb);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_foreign_layout_same_calibration),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
