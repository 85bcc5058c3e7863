/* SPDX-License-Identifier: Apache-2.0 */
/* QEMU TCG plugin: exact count of guest instructions executed between two
 * marker addresses. Every time the instruction at `start` executes, the
 * counter is sampled; every time the one at `stop` executes, the
 * instructions since the last start form one interval. At exit it prints
 *   insn_between: intervals=N total=T min=A max=B
 * and, with out=FILE, writes one interval per line to FILE.
 *
 *   qemu-system-arm ... -plugin ./libinsn_between.so,start=0x1a2,stop=0x1b0[,out=f]
 *
 * The count includes everything executed from the first instruction of the
 * start marker up to (not including) the first instruction of the stop
 * marker: the marker's own return and the call sequence add a small
 * constant, which an empty interval measures (cross/fw_step.c does one).
 * Single vCPU guests only (the counter is shared). No glib needed. */
#include <inttypes.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <qemu-plugin.h>

QEMU_PLUGIN_EXPORT int qemu_plugin_version = QEMU_PLUGIN_VERSION;

static uint64_t insn_total;
static uint64_t interval_start;
static int in_interval;
static uint64_t start_addr = UINT64_MAX;
static uint64_t stop_addr = UINT64_MAX;
static uint64_t n_intervals, sum, min_len = UINT64_MAX, max_len;
static FILE *out_file;

static void on_start(unsigned int vcpu, void *udata)
{
    (void)vcpu;
    (void)udata;
    interval_start = insn_total;
    in_interval = 1;
}

static void on_stop(unsigned int vcpu, void *udata)
{
    uint64_t len;
    (void)vcpu;
    (void)udata;
    if (!in_interval) {
        return;
    }
    in_interval = 0;
    len = insn_total - interval_start;
    ++n_intervals;
    sum += len;
    if (len < min_len) {
        min_len = len;
    }
    if (len > max_len) {
        max_len = len;
    }
    if (out_file != NULL) {
        fprintf(out_file, "%" PRIu64 "\n", len);
    }
}

static void on_tb_translate(qemu_plugin_id_t id, struct qemu_plugin_tb *tb)
{
    size_t i, n = qemu_plugin_tb_n_insns(tb);
    (void)id;
    for (i = 0; i < n; ++i) {
        struct qemu_plugin_insn *insn = qemu_plugin_tb_get_insn(tb, i);
        uint64_t va = qemu_plugin_insn_vaddr(insn);
        /* The marker callbacks run before the instruction's inline count. */
        if (va == start_addr) {
            qemu_plugin_register_vcpu_insn_exec_cb(insn, on_start, QEMU_PLUGIN_CB_NO_REGS, NULL);
        } else if (va == stop_addr) {
            qemu_plugin_register_vcpu_insn_exec_cb(insn, on_stop, QEMU_PLUGIN_CB_NO_REGS, NULL);
        }
        qemu_plugin_register_vcpu_insn_exec_inline(insn, QEMU_PLUGIN_INLINE_ADD_U64, &insn_total, 1);
    }
}

static void on_plugin_exit(qemu_plugin_id_t id, void *udata)
{
    char line[256];
    (void)id;
    (void)udata;
    snprintf(line, sizeof line,
             "insn_between: intervals=%" PRIu64 " total=%" PRIu64 " min=%" PRIu64 " max=%" PRIu64
             " all=%" PRIu64 "\n",
             n_intervals, sum, n_intervals ? min_len : 0, max_len, insn_total);
    qemu_plugin_outs(line);
    if (out_file != NULL) {
        fclose(out_file);
        out_file = NULL;
    }
}

QEMU_PLUGIN_EXPORT int qemu_plugin_install(qemu_plugin_id_t id, const qemu_info_t *info, int argc,
                                           char **argv)
{
    int i;
    (void)info;
    for (i = 0; i < argc; ++i) {
        const char *a = argv[i];
        if (strncmp(a, "arg=", 4) == 0) { /* old -plugin file,arg=k=v syntax */
            a += 4;
        }
        if (strncmp(a, "start=", 6) == 0) {
            start_addr = strtoull(a + 6, NULL, 0);
        } else if (strncmp(a, "stop=", 5) == 0) {
            stop_addr = strtoull(a + 5, NULL, 0);
        } else if (strncmp(a, "out=", 4) == 0) {
            out_file = fopen(a + 4, "w");
            if (out_file == NULL) {
                fprintf(stderr, "insn_between: cannot write %s\n", a + 4);
                return -1;
            }
        } else {
            fprintf(stderr, "insn_between: unknown argument %s\n", a);
            return -1;
        }
    }
    if (start_addr == UINT64_MAX || stop_addr == UINT64_MAX) {
        fprintf(stderr, "insn_between: need start=ADDR and stop=ADDR\n");
        return -1;
    }
    qemu_plugin_register_vcpu_tb_trans_cb(id, on_tb_translate);
    qemu_plugin_register_atexit_cb(id, on_plugin_exit, NULL);
    return 0;
}
