/* SPDX-License-Identifier: Apache-2.0 */
/* magcal._magcal: the C side of the Python package (CPython C API).
 *
 * It adds no calibration logic of its own. The replay goes through host_sim's
 * option parser (hs_replay_parse_args), its log reader (hs_log_read; a
 * DataFrame comes as a temporary CSV file written by the Python layer), then
 * hs_replay_run(), hs_replay_compare_truth(), hs_replay_bound() and the
 * writers of summary.json, estimates.csv and the human summary, in the order
 * `host_sim replay` calls them. The Filter and Q31Filter types wrap the
 * flight functions one to one. Arrays come in and go out through the buffer
 * protocol; the Python layer (the magcal package) checks dtypes, shapes and names. */
#define _POSIX_C_SOURCE 200809L
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "hs_log.h"
#include "hs_replay.h"
#include "hs_store.h"
#include "magcal/magcal.h"
#include "magcal/magcal_igrf.h"
#include "magcal/magcal_q31.h"
#include "magcal/magcal_version.h"

#define US_PER_S 1.0e6
/* Every status code by name and value, from the library's one list. */
typedef struct {
    const char *name;
    int value;
} status_row_t;
#define STATUS_ROW_(name, value) {#name, (int)(name)},
static const status_row_t status_rows[] = {MAGCAL_STATUS_LIST(STATUS_ROW_)};
#undef STATUS_ROW_
#define N_STATUS (sizeof status_rows / sizeof status_rows[0])

/* ---- in-memory streams -------------------------------------------------- */

typedef struct {
    char *buf;
    size_t len;
    FILE *f;
} mem_t;

static int mem_open(mem_t *m)
{
    m->buf = NULL;
    m->len = 0;
    m->f = open_memstream(&m->buf, &m->len);
    if (m->f == NULL) {
        PyErr_NoMemory();
        return -1;
    }
    return 0;
}

/* Close and return the text as a Python str (or NULL with an exception). */
static PyObject *mem_close_str(mem_t *m)
{
    if (m->f != NULL) {
        fclose(m->f);
        m->f = NULL;
    }
    PyObject *s = PyUnicode_DecodeUTF8(m->buf ? m->buf : "", (Py_ssize_t)m->len, "replace");
    free(m->buf);
    m->buf = NULL;
    return s;
}

static PyObject *mem_close_bytes(mem_t *m)
{
    if (m->f != NULL) {
        fclose(m->f);
        m->f = NULL;
    }
    PyObject *s = PyBytes_FromStringAndSize(m->buf ? m->buf : "", (Py_ssize_t)m->len);
    free(m->buf);
    m->buf = NULL;
    return s;
}

static void mem_discard(mem_t *m)
{
    if (m->f != NULL) {
        fclose(m->f);
        m->f = NULL;
    }
    free(m->buf);
    m->buf = NULL;
}

/* Raise exc with the text collected in m (stripped of the trailing newline). */
static void raise_mem(PyObject *exc, mem_t *m, const char *fallback)
{
    PyObject *s = mem_close_str(m);
    if (s == NULL) {
        return;
    }
    const char *t = PyUnicode_AsUTF8(s);
    if (t == NULL || t[0] == '\0') {
        PyErr_SetString(exc, fallback);
    } else {
        size_t n = strlen(t);
        while (n > 0 && t[n - 1] == '\n') {
            --n;
        }
        PyObject *msg = PyUnicode_FromStringAndSize(t, (Py_ssize_t)n);
        if (msg != NULL) {
            PyErr_SetObject(exc, msg);
            Py_DECREF(msg);
        }
    }
    Py_DECREF(s);
}

/* ---- buffers -------------------------------------------------------------- */

/* A C-contiguous buffer of n items of the given struct format ('d', 'q', 'i', 'I'). */
static int get_buf(PyObject *obj, Py_buffer *view, char fmt, Py_ssize_t n, int writable,
                   const char *what)
{
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, view, flags) != 0) {
        return -1;
    }
    const char *f = view->format ? view->format : "B";
    if (f[0] == '=' || f[0] == '<' || f[0] == '@') {
        ++f;
    }
    size_t want = (fmt == 'd' || fmt == 'q') ? 8u : 4u;
    if ((f[0] != fmt && !(fmt == 'q' && f[0] == 'l' && sizeof(long) == 8)) || f[1] != '\0' ||
        (size_t)view->itemsize != want) {
        PyErr_Format(PyExc_TypeError, "%s: internal error: expected a buffer of format '%c', got '%s'",
                     what, fmt, view->format ? view->format : "B");
        PyBuffer_Release(view);
        return -1;
    }
    if (n >= 0 && view->len != n * view->itemsize) {
        PyErr_Format(PyExc_ValueError, "%s: internal error: expected %zd values, got %zd", what, n,
                     view->len / view->itemsize);
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

static PyObject *bytes_of(const void *p, size_t n)
{
    return PyBytes_FromStringAndSize((const char *)p, (Py_ssize_t)n);
}

static int dict_set(PyObject *d, const char *key, PyObject *v)
{
    if (v == NULL) {
        return -1;
    }
    int rc = PyDict_SetItemString(d, key, v);
    Py_DECREF(v);
    return rc;
}

/* ---- options -------------------------------------------------------------- */

/* argv for hs_replay_parse_args: "replay", LOG, the option strings. */
typedef struct {
    char **argv;
    int argc;
    PyObject **keep; /* the encoded bytes the pointers point into */
    int nkeep;
} argv_t;

static void argv_free(argv_t *a)
{
    for (int i = 0; i < a->nkeep; ++i) {
        Py_XDECREF(a->keep[i]);
    }
    PyMem_Free(a->keep);
    PyMem_Free(a->argv);
    memset(a, 0, sizeof(*a));
}

static int argv_build(argv_t *a, const char *log, PyObject *args)
{
    memset(a, 0, sizeof(*a));
    PyObject *seq = PySequence_Fast(args, "options must be a list of strings");
    if (seq == NULL) {
        return -1;
    }
    Py_ssize_t n = PySequence_Fast_GET_SIZE(seq);
    a->argv = PyMem_Calloc((size_t)n + 3, sizeof(char *));
    a->keep = PyMem_Calloc((size_t)n + 1, sizeof(PyObject *));
    if (a->argv == NULL || a->keep == NULL) {
        Py_DECREF(seq);
        PyErr_NoMemory();
        return -1;
    }
    a->argv[a->argc++] = "replay";
    a->argv[a->argc++] = (char *)log;
    for (Py_ssize_t i = 0; i < n; ++i) {
        PyObject *item = PySequence_Fast_GET_ITEM(seq, i);
        if (!PyUnicode_Check(item)) {
            Py_DECREF(seq);
            PyErr_SetString(PyExc_TypeError, "options must be strings");
            return -1;
        }
        PyObject *b = PyUnicode_AsUTF8String(item);
        if (b == NULL) {
            Py_DECREF(seq);
            return -1;
        }
        a->keep[a->nkeep++] = b;
        a->argv[a->argc++] = PyBytes_AS_STRING(b);
    }
    Py_DECREF(seq);
    return 0;
}

/* Parse the options as `host_sim replay LOG OPTIONS...` does. 0, or -1 with
 * ValueError carrying the parser's own message. */
static int parse_opts(hs_replay_opts_t *o, argv_t *a)
{
    mem_t err;
    if (mem_open(&err) != 0) {
        return -1;
    }
    hs_replay_opts_default(o);
    int rc = hs_replay_parse_args(a->argc, a->argv, o, err.f);
    if (rc == 1) {
        mem_discard(&err);
        PyErr_SetString(PyExc_ValueError, "--help is not an option of calibrate(); see magcal.replay_help()");
        return -1;
    }
    if (rc != 0) {
        raise_mem(PyExc_ValueError, &err, "replay: bad option");
        return -1;
    }
    mem_discard(&err);
    return 0;
}

static PyObject *py_replay_help(PyObject *self, PyObject *noargs)
{
    (void)self;
    (void)noargs;
    mem_t m;
    if (mem_open(&m) != 0) {
        return NULL;
    }
    hs_replay_print_help(m.f);
    return mem_close_str(&m);
}

static const char *ref_name(hs_ref_mode_t r)
{
    return r == HS_REF_HREF ? "href" : (r == HS_REF_IGRF ? "igrf" : "auto");
}

/* parse_options(args) -> dict: what the Python layer needs to find columns. */
static PyObject *py_parse_options(PyObject *self, PyObject *args_obj)
{
    (void)self;
    argv_t a;
    if (argv_build(&a, "<data>", args_obj) != 0) {
        argv_free(&a);
        return NULL;
    }
    hs_replay_opts_t o;
    if (parse_opts(&o, &a) != 0) {
        hs_replay_opts_free(&o);
        argv_free(&a);
        return NULL;
    }
    PyObject *d = PyDict_New();
    PyObject *names = PyDict_New();
    int bad = (d == NULL || names == NULL);
    for (int c = 0; !bad && c < HS_COL_COUNT; ++c) {
        bad = dict_set(names, hs_log_column_name((hs_col_t)c),
                       PyUnicode_FromString(o.log.names[c] ? o.log.names[c]
                                                           : hs_log_column_name((hs_col_t)c))) != 0;
    }
    if (!bad) {
        Py_INCREF(names);
        bad = dict_set(d, "names", names) != 0 ||
              dict_set(d, "ref", PyUnicode_FromString(ref_name(o.log.ref))) != 0 ||
              dict_set(d, "model", PyLong_FromLong(o.model)) != 0 ||
              dict_set(d, "lag", PyLong_FromLong(o.lag)) != 0 ||
              dict_set(d, "truth", o.truth_path ? PyUnicode_FromString(o.truth_path)
                                                : (Py_INCREF(Py_None), Py_None)) != 0;
    }
    Py_XDECREF(names);
    hs_replay_opts_free(&o);
    argv_free(&a);
    if (bad) {
        Py_XDECREF(d);
        return NULL;
    }
    return d;
}

/* ---- the replay ------------------------------------------------------------ */

/* summary.json through its writer (it writes to a path). */
static PyObject *summary_json(const hs_replay_opts_t *o, const hs_log_t *log, const hs_replay_result_t *res)
{
    const char *dir = getenv("TMPDIR");
    char path[4096];
    snprintf(path, sizeof path, "%s/pymagcal-summary-XXXXXX", (dir && dir[0]) ? dir : "/tmp");
    int fd = mkstemp(path);
    if (fd < 0) {
        return PyErr_SetFromErrnoWithFilename(PyExc_OSError, path);
    }
    close(fd);
    PyObject *out = NULL;
    if (hs_replay_write_summary_json(path, o, log, res) != 0) {
        PyErr_SetFromErrnoWithFilename(PyExc_OSError, path);
    } else {
        FILE *f = fopen(path, "rb");
        mem_t m;
        if (f != NULL && mem_open(&m) == 0) {
            char chunk[8192];
            size_t got;
            while ((got = fread(chunk, 1, sizeof chunk, f)) > 0) {
                fwrite(chunk, 1, got, m.f);
            }
            out = mem_close_str(&m);
        } else if (f == NULL) {
            PyErr_SetFromErrnoWithFilename(PyExc_OSError, path);
        }
        if (f != NULL) {
            fclose(f);
        }
    }
    unlink(path);
    return out;
}

static PyObject *points_dict(const hs_replay_result_t *res, const hs_log_t *log)
{
    size_t n = res->n_pts;
    double *d = malloc((n > 0 ? n : 1) * 3 * sizeof(double));
    int32_t *iv = malloc((n > 0 ? n : 1) * sizeof(int32_t));
    PyObject *out = PyDict_New();
    if (d == NULL || iv == NULL || out == NULL) {
        free(d);
        free(iv);
        Py_XDECREF(out);
        return PyErr_NoMemory();
    }
    int bad = 0;
#define DCOL(key, expr)                                 \
    for (size_t k = 0; k < n; ++k) {                    \
        const hs_replay_point_t *p = &res->pts[k];      \
        (void)p;                                        \
        d[k] = (expr);                                  \
    }                                                   \
    bad |= dict_set(out, key, bytes_of(d, n * sizeof(double)))
#define ICOL(key, expr)                                 \
    for (size_t k = 0; k < n; ++k) {                    \
        const hs_replay_point_t *p = &res->pts[k];      \
        (void)p;                                        \
        iv[k] = (int32_t)(expr);                        \
    }                                                   \
    bad |= dict_set(out, key, bytes_of(iv, n * sizeof(int32_t)))
    DCOL("t_s", p->t_s);
    ICOL("status", p->status);
    ICOL("measured", p->measured);
    ICOL("valid", p->valid);
    ICOL("flagged", p->flagged);
    DCOL("href_nT", p->href_nT);
    DCOL("raw_nT", p->raw_nT);
    DCOL("online_nT", p->online_nT);
    DCOL("final_nT", p->final_nT);
    DCOL("norm_innovation", p->norm_innov);
    DCOL("bcal_norm_nT", p->bcal_norm_nT);
    DCOL("href_sigma_nT", log->rows[k].href_sigma_nT);
    DCOL("temp_C", log->rows[k].temp_C);
    DCOL("aux1", log->rows[k].aux[0]);
    DCOL("aux2", log->rows[k].aux[1]);
    DCOL("base_nT", p->base_nT);
    ICOL("line", log->rows[k].line);
#undef DCOL
#undef ICOL
    for (size_t k = 0; k < n; ++k) {
        memcpy(&d[3 * k], log->rows[k].b_nT, 3 * sizeof(double));
    }
    bad |= dict_set(out, "b_nT", bytes_of(d, 3 * n * sizeof(double)));
    for (size_t k = 0; k < n; ++k) {
        memcpy(&d[3 * k], log->rows[k].duty, 3 * sizeof(double));
    }
    bad |= dict_set(out, "duty", bytes_of(d, 3 * n * sizeof(double)));
    free(d);
    free(iv);
    if (bad) {
        Py_DECREF(out);
        return NULL;
    }
    return out;
}

static PyObject *config_dict(const magcal_config_t *c);

/* replay(args, log_path, name, estimates) -> dict. With a name (a DataFrame
 * written to a temporary file by the Python layer) the outputs carry the
 * name, and a line the reader would skip raises ValueError instead. */
static PyObject *py_replay(PyObject *self, PyObject *pargs)
{
    (void)self;
    PyObject *args_obj;
    const char *log_path;
    const char *name = NULL;
    int want_est;
    if (!PyArg_ParseTuple(pargs, "Osz|p", &args_obj, &log_path, &name, &want_est)) {
        return NULL;
    }
    argv_t a;
    hs_replay_opts_t o;
    hs_log_t log;
    hs_replay_result_t res;
    mem_t diag, err, est;
    memset(&log, 0, sizeof log);
    memset(&res, 0, sizeof res);
    memset(&diag, 0, sizeof diag);
    memset(&err, 0, sizeof err);
    memset(&est, 0, sizeof est);
    PyObject *out = NULL;
    hs_replay_opts_default(&o);
    if (argv_build(&a, log_path, args_obj) != 0 || parse_opts(&o, &a) != 0) {
        goto done;
    }
    if (o.truth_path != NULL) {
        FILE *tf = fopen(o.truth_path, "rb");
        if (tf == NULL) {
            PyErr_SetFromErrnoWithFilename(PyExc_FileNotFoundError, o.truth_path);
            goto done;
        }
        fclose(tf);
    }
    if (mem_open(&diag) != 0) {
        goto done;
    }
    hs_log_status_t ls = hs_log_read(o.log_path, &o.log, &log, diag.f);
    if (ls == HS_LOG_ERR_OPEN) {
        PyErr_SetFromErrnoWithFilename(PyExc_FileNotFoundError, o.log_path);
        goto done;
    }
    if (ls != HS_LOG_OK || (name != NULL && log.bad_total > 0)) {
        raise_mem(PyExc_ValueError, &diag, "the log cannot be used");
        goto done;
    }
    if (name != NULL) {
        o.log_path = name;
        log.lines = log.lines > 0 ? log.lines - 1 : 0; /* rows, without the header line */
    }
    if (log.n == 0) {
        PyErr_Format(PyExc_ValueError, "%s: no usable sample in the log", o.log_path);
        goto done;
    }
    if (!log.have_duty && (o.model == MAGCAL_MODEL_12 || o.model == MAGCAL_MODEL_18)) {
        fprintf(diag.f, "replay: warning: --model %d but the log has no duty columns (ux,uy,uz): "
                        "the duty is taken as 0 and K stays at its prior\n",
                o.model);
    }
    if (mem_open(&err) != 0 || (want_est && mem_open(&est) != 0)) {
        goto done;
    }
    o.progress = 0;
    o.plots = 0; /* nothing is drawn or printed: the options in effect say so */
    o.quiet = 1;
    if (est.f != NULL) {
        hs_replay_write_estimates_header(est.f, hs_replay_resolve_all_terms(&o, &log));
    }
    if (hs_replay_run(&o, &log, est.f, &res, err.f) != 0) {
        raise_mem(PyExc_ValueError, &err, "replay: the filter refused the configuration");
        goto done;
    }
    if (o.truth_path != NULL && hs_replay_compare_truth(o.truth_path, &res, err.f) != 0) {
        raise_mem(PyExc_ValueError, &err, "replay: --truth: not a truth file");
        goto done;
    }
    if (o.truth_path != NULL) {
        hs_store_t rows; /* a view of the rows, as host_sim replay gives the bound */
        hs_store_memory(&rows, log.rows, log.n, sizeof(hs_log_row_t));
        hs_replay_bound(&o, &rows, &res);
        hs_store_close(&rows);
    }
    out = PyDict_New();
    if (out == NULL) {
        goto done;
    }
    mem_t human;
    if (mem_open(&human) != 0) {
        Py_CLEAR(out);
        goto done;
    }
    hs_replay_print_summary(human.f, &o, &log, &res);
    PyObject *cov = PyList_New(0), *bcov = PyList_New(0), *crb = PyList_New(0);
    const int n_st = res.n_states;
    for (int i = 0; cov && bcov && crb && i < n_st * n_st; ++i) {
        PyObject *x = PyFloat_FromDouble(res.cov[i]);
        PyObject *y = PyFloat_FromDouble(res.bwd_cov[i]);
        if (x == NULL || y == NULL || PyList_Append(cov, x) != 0 || PyList_Append(bcov, y) != 0) {
            Py_XDECREF(x);
            Py_XDECREF(y);
            Py_CLEAR(cov);
            break;
        }
        Py_DECREF(x);
        Py_DECREF(y);
    }
    for (int i = 0; crb && res.have_crb && i < n_st; ++i) {
        PyObject *x = PyFloat_FromDouble(res.crb_sigma[i]);
        if (x == NULL || PyList_Append(crb, x) != 0) {
            Py_XDECREF(x);
            Py_CLEAR(crb);
            break;
        }
        Py_DECREF(x);
    }
    PyObject *names = PyList_New(0);
    for (int i = 0; names && i < n_st; ++i) {
        PyObject *s = PyUnicode_FromString(hs_replay_param_name(&res, i));
        if (s == NULL || PyList_Append(names, s) != 0) {
            Py_XDECREF(s);
            Py_CLEAR(names);
            break;
        }
        Py_DECREF(s);
    }
    int bad = dict_set(out, "json", summary_json(&o, &log, &res)) != 0 ||
              dict_set(out, "text", mem_close_str(&human)) != 0 ||
              dict_set(out, "messages", mem_close_str(&diag)) != 0 ||
              dict_set(out, "points", points_dict(&res, &log)) != 0 ||
              dict_set(out, "cov", cov) != 0 || dict_set(out, "bwd_cov", bcov) != 0 ||
              dict_set(out, "crb_sigma", crb) != 0 || dict_set(out, "state_names", names) != 0 ||
              dict_set(out, "config", config_dict(&res.cfg)) != 0 ||
              dict_set(out, "have_duty", PyBool_FromLong(log.have_duty)) != 0 ||
              dict_set(out, "estimates_csv", want_est ? mem_close_bytes(&est) : (Py_INCREF(Py_None), Py_None)) != 0;
    if (bad) {
        Py_CLEAR(out);
    }
done:
    mem_discard(&diag);
    mem_discard(&err);
    mem_discard(&est);
    hs_replay_result_free(&res);
    hs_log_free(&log);
    hs_replay_opts_free(&o);
    argv_free(&a);
    return out;
}

/* ---- status table ---------------------------------------------------------- */

static PyObject *py_status_table(PyObject *self, PyObject *noargs)
{
    (void)self;
    (void)noargs;
    PyObject *list = PyList_New(0);
    for (size_t k = 0; list != NULL && k < N_STATUS; ++k) {
        PyObject *t = Py_BuildValue("(is)", status_rows[k].value, status_rows[k].name);
        if (t == NULL || PyList_Append(list, t) != 0) {
            Py_XDECREF(t);
            Py_CLEAR(list);
            break;
        }
        Py_DECREF(t);
    }
    return list;
}

static PyObject *py_reject_index(PyObject *self, PyObject *arg)
{
    (void)self;
    long v = PyLong_AsLong(arg);
    if (v == -1 && PyErr_Occurred()) {
        return NULL;
    }
    return PyLong_FromLong(magcal_reject_index((magcal_status_t)v));
}

/* ---- configuration fields -------------------------------------------------- */

typedef enum { F_REAL, F_U8, F_U32, F_I32, F_MODEL } ftype_t;

typedef struct {
    const char *name;
    size_t offset;
    ftype_t type;
    int count; /* array length (1 for scalars) */
} field_t;

#define FLD(s, m, t, n) {#m, offsetof(s, m), t, n}
static const field_t cfg_fields[] = {
    FLD(magcal_config_t, model, F_MODEL, 1),
    FLD(magcal_config_t, duty_lag, F_U8, 1),
    FLD(magcal_config_t, field_norm_nT, F_REAL, 1),
    FLD(magcal_config_t, sensor_noise_nT, F_REAL, 3),
    FLD(magcal_config_t, ref_sigma_nT, F_REAL, 1),
    FLD(magcal_config_t, ref_sigma_rel, F_REAL, 1),
    FLD(magcal_config_t, bias_rw_nT_sqrt_s, F_REAL, 1),
    FLD(magcal_config_t, d_rw_sqrt_s, F_REAL, 1),
    FLD(magcal_config_t, k_rw_nT_sqrt_s, F_REAL, 1),
    FLD(magcal_config_t, gate_nis, F_REAL, 1),
    FLD(magcal_config_t, ukf_alpha, F_REAL, 1),
    FLD(magcal_config_t, ukf_beta, F_REAL, 1),
    FLD(magcal_config_t, ukf_kappa, F_REAL, 1),
    FLD(magcal_config_t, init_bias_nT, F_REAL, 3),
    FLD(magcal_config_t, init_D, F_REAL, 6),
    FLD(magcal_config_t, init_K_nT, F_REAL, 9),
    FLD(magcal_config_t, init_bias_sigma_nT, F_REAL, 1),
    FLD(magcal_config_t, init_d_sigma, F_REAL, 1),
    FLD(magcal_config_t, init_k_sigma_nT, F_REAL, 1),
    FLD(magcal_config_t, max_bias_nT, F_REAL, 1),
    FLD(magcal_config_t, eig_min, F_REAL, 1),
    FLD(magcal_config_t, eig_max, F_REAL, 1),
    FLD(magcal_config_t, max_k_nT, F_REAL, 1),
    FLD(magcal_config_t, sensor_range_nT, F_REAL, 1),
    FLD(magcal_config_t, href_min_nT, F_REAL, 1),
    FLD(magcal_config_t, href_max_nT, F_REAL, 1),
    FLD(magcal_config_t, max_gap_s, F_REAL, 1),
    FLD(magcal_config_t, conv_bias_sigma_nT, F_REAL, 1),
    FLD(magcal_config_t, conv_d_sigma, F_REAL, 1),
    FLD(magcal_config_t, conv_k_sigma_nT, F_REAL, 1),
    FLD(magcal_config_t, conv_min_used, F_U32, 1),
    FLD(magcal_config_t, divergence_rejects, F_U32, 1),
    FLD(magcal_config_t, divergence_inflation, F_REAL, 1),
    FLD(magcal_config_t, jump_window, F_U32, 1),
    FLD(magcal_config_t, jump_threshold, F_REAL, 1),
    FLD(magcal_config_t, spike_threshold, F_REAL, 1),
    FLD(magcal_config_t, stuck_run, F_U32, 1),
    FLD(magcal_config_t, noise_window, F_U32, 1),
    FLD(magcal_config_t, noise_scale_min, F_REAL, 1),
    FLD(magcal_config_t, noise_scale_max, F_REAL, 1),
    FLD(magcal_config_t, drift_window, F_U32, 1),
    FLD(magcal_config_t, drift_rw_max, F_REAL, 1),
    FLD(magcal_config_t, fit_window, F_U32, 1),
    FLD(magcal_config_t, fit_lag_llr, F_REAL, 1),
    FLD(magcal_config_t, fit_autocorr, F_REAL, 1),
    FLD(magcal_config_t, integrity_check, F_U8, 1),
    FLD(magcal_config_t, ukf_transform, F_U8, 1),
    /* the temperature and auxiliary terms (issue 14): cfg.aux.* as "aux.*" */
    FLD(magcal_config_t, aux.terms, F_U8, 1),
    FLD(magcal_config_t, aux.temp_ref_C, F_REAL, 1),
    FLD(magcal_config_t, aux.temp_scale_C, F_REAL, 1),
    FLD(magcal_config_t, aux.temp_min_C, F_REAL, 1),
    FLD(magcal_config_t, aux.temp_max_C, F_REAL, 1),
    FLD(magcal_config_t, aux.aux_scale, F_REAL, 2),
    FLD(magcal_config_t, aux.aux_max, F_REAL, 2),
    FLD(magcal_config_t, aux.hold_s, F_REAL, 1),
    FLD(magcal_config_t, aux.temp_deadband_C, F_REAL, 1),
    FLD(magcal_config_t, aux.init_temp_bias_nT_C, F_REAL, 3),
    FLD(magcal_config_t, aux.init_temp_D_C, F_REAL, 3),
    FLD(magcal_config_t, aux.init_aux_G_nT, F_REAL, 6),
    FLD(magcal_config_t, aux.init_temp_bias_sigma_nT_C, F_REAL, 1),
    FLD(magcal_config_t, aux.init_temp_D_sigma_C, F_REAL, 1),
    FLD(magcal_config_t, aux.init_aux_G_sigma_nT, F_REAL, 1),
    FLD(magcal_config_t, aux.temp_bias_rw, F_REAL, 1),
    FLD(magcal_config_t, aux.temp_D_rw, F_REAL, 1),
    FLD(magcal_config_t, aux.aux_G_rw, F_REAL, 1),
    FLD(magcal_config_t, aux.max_temp_bias_nT_C, F_REAL, 1),
    FLD(magcal_config_t, aux.max_temp_D_C, F_REAL, 1),
    FLD(magcal_config_t, aux.max_aux_G_nT, F_REAL, 1),
    {NULL, 0, F_REAL, 0}};

static const field_t q31_fields[] = {
    FLD(magcal_q31_config_t, model, F_MODEL, 1),
    FLD(magcal_q31_config_t, duty_lag, F_U8, 1),
    FLD(magcal_q31_config_t, lsb_nT_q16, F_U32, 1),
    FLD(magcal_q31_config_t, field_norm_nT, F_U32, 1),
    FLD(magcal_q31_config_t, sensor_noise_nT, F_U32, 3),
    FLD(magcal_q31_config_t, ref_sigma_nT, F_U32, 1),
    FLD(magcal_q31_config_t, ref_sigma_rel_q31, F_U32, 1),
    FLD(magcal_q31_config_t, bias_rw_unT_sqrt_s, F_U32, 1),
    FLD(magcal_q31_config_t, d_rw_p_sqrt_s, F_U32, 1),
    FLD(magcal_q31_config_t, k_rw_unT_sqrt_s, F_U32, 1),
    FLD(magcal_q31_config_t, gate_nis_q16, F_U32, 1),
    FLD(magcal_q31_config_t, ukf_alpha_q16, F_I32, 1),
    FLD(magcal_q31_config_t, ukf_beta_q16, F_I32, 1),
    FLD(magcal_q31_config_t, ukf_kappa_q16, F_I32, 1),
    FLD(magcal_q31_config_t, init_bias_nT, F_I32, 3),
    FLD(magcal_q31_config_t, init_D_q30, F_I32, 6),
    FLD(magcal_q31_config_t, init_K_nT, F_I32, 9),
    FLD(magcal_q31_config_t, init_bias_sigma_nT, F_U32, 1),
    FLD(magcal_q31_config_t, init_d_sigma_q30, F_U32, 1),
    FLD(magcal_q31_config_t, init_k_sigma_nT, F_U32, 1),
    FLD(magcal_q31_config_t, max_bias_nT, F_U32, 1),
    FLD(magcal_q31_config_t, eig_min_q30, F_U32, 1),
    FLD(magcal_q31_config_t, eig_max_q30, F_U32, 1),
    FLD(magcal_q31_config_t, max_k_nT, F_U32, 1),
    FLD(magcal_q31_config_t, sensor_range_counts, F_U32, 1),
    FLD(magcal_q31_config_t, href_min_nT, F_U32, 1),
    FLD(magcal_q31_config_t, href_max_nT, F_U32, 1),
    FLD(magcal_q31_config_t, max_gap_s, F_U32, 1),
    FLD(magcal_q31_config_t, conv_bias_sigma_nT, F_U32, 1),
    FLD(magcal_q31_config_t, conv_d_sigma_q30, F_U32, 1),
    FLD(magcal_q31_config_t, conv_k_sigma_nT, F_U32, 1),
    FLD(magcal_q31_config_t, conv_min_used, F_U32, 1),
    FLD(magcal_q31_config_t, divergence_rejects, F_U32, 1),
    FLD(magcal_q31_config_t, divergence_inflation, F_U32, 1),
    FLD(magcal_q31_config_t, spike_threshold_q16, F_U32, 1),
    FLD(magcal_q31_config_t, stuck_run, F_U32, 1),
    FLD(magcal_q31_config_t, jump_window, F_U32, 1),
    FLD(magcal_q31_config_t, jump_threshold_q16, F_U32, 1),
    FLD(magcal_q31_config_t, fit_window, F_U32, 1),
    FLD(magcal_q31_config_t, fit_autocorr_q16, F_U32, 1),
    FLD(magcal_q31_config_t, fit_nis_q16, F_U32, 1),
    FLD(magcal_q31_config_t, fit_lag_llr_q16, F_U32, 1),
    FLD(magcal_q31_config_t, noise_window, F_U32, 1),
    FLD(magcal_q31_config_t, noise_scale_min_q16, F_U32, 1),
    FLD(magcal_q31_config_t, noise_scale_max_q16, F_U32, 1),
    FLD(magcal_q31_config_t, drift_window, F_U32, 1),
    FLD(magcal_q31_config_t, drift_rw_max, F_U32, 1),
    FLD(magcal_q31_config_t, integrity_check, F_U8, 1),
    {NULL, 0, F_REAL, 0}};
#undef FLD

static PyObject *field_value(const void *base, const field_t *f, int i)
{
    const char *p = (const char *)base + f->offset;
    switch (f->type) {
    case F_REAL: return PyFloat_FromDouble((double)((const magcal_real_t *)p)[i]);
    case F_U8: return PyLong_FromLong(((const uint8_t *)p)[i]);
    case F_U32: return PyLong_FromUnsignedLong(((const uint32_t *)p)[i]);
    case F_I32: return PyLong_FromLong(((const int32_t *)p)[i]);
    case F_MODEL: return PyLong_FromLong((long)((const magcal_model_t *)p)[i]);
    }
    return NULL;
}

static PyObject *fields_dict(const void *base, const field_t *tab)
{
    PyObject *d = PyDict_New();
    for (const field_t *f = tab; d != NULL && f->name != NULL; ++f) {
        PyObject *v;
        if (f->count == 1) {
            v = field_value(base, f, 0);
        } else {
            v = PyList_New(f->count);
            for (int i = 0; v != NULL && i < f->count; ++i) {
                PyObject *x = field_value(base, f, i);
                if (x == NULL) {
                    Py_CLEAR(v);
                    break;
                }
                PyList_SET_ITEM(v, i, x);
            }
        }
        if (dict_set(d, f->name, v) != 0) {
            Py_CLEAR(d);
        }
    }
    return d;
}

static PyObject *config_dict(const magcal_config_t *c)
{
    return fields_dict(c, cfg_fields);
}

static int set_one(void *base, const field_t *f, int i, PyObject *v)
{
    char *p = (char *)base + f->offset;
    if (f->type == F_REAL) {
        double x = PyFloat_AsDouble(v);
        if (x == -1.0 && PyErr_Occurred()) {
            return -1;
        }
        ((magcal_real_t *)p)[i] = (magcal_real_t)x;
        return 0;
    }
    if (!PyLong_Check(v) && !PyIndex_Check(v)) {
        PyErr_Format(PyExc_TypeError, "%s must be an integer", f->name);
        return -1;
    }
    long long x = PyLong_AsLongLong(v);
    if (x == -1 && PyErr_Occurred()) {
        return -1;
    }
    long long lo = 0, hi = 0;
    switch (f->type) {
    case F_U8: lo = 0; hi = UINT8_MAX; break;
    case F_U32: lo = 0; hi = UINT32_MAX; break;
    case F_I32: lo = INT32_MIN; hi = INT32_MAX; break;
    case F_MODEL: lo = INT32_MIN; hi = INT32_MAX; break;
    case F_REAL: break;
    }
    if (x < lo || x > hi) {
        PyErr_Format(PyExc_ValueError, "%s: %lld is out of the field's range [%lld, %lld]", f->name, x, lo, hi);
        return -1;
    }
    switch (f->type) {
    case F_U8: ((uint8_t *)p)[i] = (uint8_t)x; break;
    case F_U32: ((uint32_t *)p)[i] = (uint32_t)x; break;
    case F_I32: ((int32_t *)p)[i] = (int32_t)x; break;
    case F_MODEL: ((magcal_model_t *)p)[i] = (magcal_model_t)x; break;
    case F_REAL: break;
    }
    return 0;
}

/* Set the fields named in dict d (unknown names: TypeError). */
static int fields_set(void *base, const field_t *tab, PyObject *d, const char *what)
{
    PyObject *key, *value;
    Py_ssize_t pos = 0;
    while (d != NULL && PyDict_Next(d, &pos, &key, &value)) {
        const char *name = PyUnicode_AsUTF8(key);
        if (name == NULL) {
            return -1;
        }
        const field_t *f = tab;
        while (f->name != NULL && strcmp(f->name, name) != 0) {
            ++f;
        }
        if (f->name == NULL) {
            PyErr_Format(PyExc_TypeError, "%s has no field '%s'", what, name);
            return -1;
        }
        if (f->count == 1) {
            if (set_one(base, f, 0, value) != 0) {
                return -1;
            }
            continue;
        }
        PyObject *seq = PySequence_Fast(value, "a sequence is needed");
        if (seq == NULL) {
            PyErr_Format(PyExc_TypeError, "%s: a sequence of %d numbers is needed", name, f->count);
            return -1;
        }
        if (PySequence_Fast_GET_SIZE(seq) != f->count) {
            Py_DECREF(seq);
            PyErr_Format(PyExc_ValueError, "%s: %d numbers are needed", name, f->count);
            return -1;
        }
        for (int i = 0; i < f->count; ++i) {
            if (set_one(base, f, i, PySequence_Fast_GET_ITEM(seq, i)) != 0) {
                Py_DECREF(seq);
                return -1;
            }
        }
        Py_DECREF(seq);
    }
    return 0;
}

static PyObject *status_error(magcal_status_t st, const char *what)
{
    return PyErr_Format(PyExc_ValueError, "%s: %s", what, magcal_status_str(st));
}

static PyObject *py_config_default(PyObject *self, PyObject *arg)
{
    (void)self;
    long model = PyLong_AsLong(arg);
    if (model == -1 && PyErr_Occurred()) {
        return NULL;
    }
    magcal_config_t c;
    magcal_status_t st = magcal_config_default(&c, (magcal_model_t)model);
    if (st != MAGCAL_OK) {
        return status_error(st, "magcal_config_default");
    }
    return config_dict(&c);
}

static PyObject *py_q31_config_default(PyObject *self, PyObject *arg)
{
    (void)self;
    long model = PyLong_AsLong(arg);
    if (model == -1 && PyErr_Occurred()) {
        return NULL;
    }
    magcal_q31_config_t c;
    magcal_status_t st = magcal_q31_config_default(&c, (magcal_model_t)model);
    if (st != MAGCAL_OK) {
        return status_error(st, "magcal_q31_config_default");
    }
    return fields_dict(&c, q31_fields);
}

/* ---- Filter ------------------------------------------------------------------ */

typedef struct {
    PyObject_HEAD
    magcal_filter_t *f;
} FilterObject;

static void Filter_dealloc(FilterObject *self)
{
    PyMem_Free(self->f);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static int Filter_init(FilterObject *self, PyObject *args, PyObject *kw)
{
    (void)kw;
    int model;
    PyObject *fields = NULL;
    if (!PyArg_ParseTuple(args, "i|O", &model, &fields)) {
        return -1;
    }
    if (self->f == NULL) {
        self->f = PyMem_Calloc(1, sizeof(magcal_filter_t));
        if (self->f == NULL) {
            PyErr_NoMemory();
            return -1;
        }
    }
    magcal_config_t c;
    magcal_status_t st = magcal_config_default(&c, (magcal_model_t)model);
    if (st != MAGCAL_OK) {
        status_error(st, "model");
        return -1;
    }
    if (fields != NULL && fields != Py_None && fields_set(&c, cfg_fields, fields, "magcal_config_t") != 0) {
        return -1;
    }
    st = magcal_init(self->f, &c);
    if (st != MAGCAL_OK) {
        status_error(st, "magcal_init refused the configuration");
        return -1;
    }
    return 0;
}

/* The attitude of sample k for magcal_step_att (issue 15), or NULL: no
 * attitude arrays, or a NaN in the sample's q, sigma or H (a magnitude
 * sample, as a row of the replay with an empty cell). */
static const magcal_attitude_t *step_attitude(const double *q, const double *sg, const double *hv, Py_ssize_t k,
                                              magcal_attitude_t *att)
{
    if (q == NULL) {
        return NULL;
    }
    for (int i = 0; i < 4; ++i) {
        if (isnan(q[4 * k + i])) {
            return NULL;
        }
        att->q[i] = (magcal_real_t)q[4 * k + i];
    }
    for (int i = 0; i < 3; ++i) {
        if (isnan(sg[3 * k + i]) || isnan(hv[3 * k + i])) {
            return NULL;
        }
        att->att_sigma_rad[i] = (magcal_real_t)sg[3 * k + i];
        att->href_vec_nT[i] = (magcal_real_t)hv[3 * k + i];
    }
    return att;
}

/* step_many(t_us, b, duty, href, href_sigma, status, flags, b_cal, residual, innovation, nis,
 *           temp_C, aux[, q, att_sigma_rad, href_vec_nT]): the last three (n x 4, n x 3, n x 3)
 * or None: each sample with them goes through magcal_step_att */
#define STEP_BUFS 16
#define STEP_BUFS_PLAIN 13
static PyObject *Filter_step_many(FilterObject *self, PyObject *args)
{
    PyObject *o[STEP_BUFS] = {NULL};
    if (!PyArg_ParseTuple(args, "OOOOOOOOOOOOO|OOO", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5], &o[6], &o[7],
                          &o[8], &o[9], &o[10], &o[11], &o[12], &o[13], &o[14], &o[15])) {
        return NULL;
    }
    const int with_att = o[13] != NULL && o[13] != Py_None;
    if (with_att && (o[14] == NULL || o[14] == Py_None || o[15] == NULL || o[15] == Py_None)) {
        PyErr_SetString(PyExc_TypeError, "Filter.step: an attitude needs q, att_sigma_rad and href_vec_nT");
        return NULL;
    }
    const int nbufs = with_att ? STEP_BUFS : STEP_BUFS_PLAIN;
    Py_buffer v[STEP_BUFS];
    /* the outputs (status .. nis) are the writable ones, 5..10 */
    const char fmt[STEP_BUFS] = {'q', 'd', 'd', 'd', 'd', 'i', 'I', 'd', 'd', 'd', 'd', 'd', 'd', 'd', 'd', 'd'};
    const int mult[STEP_BUFS] = {1, 3, 3, 1, 1, 1, 1, 3, 1, 1, 1, 1, 2, 4, 3, 3};
    Py_buffer tb;
    if (get_buf(o[0], &tb, 'q', -1, 0, "t_us") != 0) {
        return NULL;
    }
    Py_ssize_t n = tb.len / 8;
    PyBuffer_Release(&tb);
    int got = 0;
    for (; got < nbufs; ++got) {
        if (get_buf(o[got], &v[got], fmt[got], mult[got] * n, got >= 5 && got <= 10, "Filter.step") != 0) {
            break;
        }
    }
    if (got == nbufs) {
        const double *aq = with_att ? v[13].buf : NULL, *asg = with_att ? v[14].buf : NULL;
        const double *ah = with_att ? v[15].buf : NULL;
        const int64_t *t = v[0].buf;
        const double *b = v[1].buf, *u = v[2].buf, *h = v[3].buf, *hs = v[4].buf;
        const double *tc = v[11].buf, *ax = v[12].buf;
        int32_t *st = v[5].buf;
        uint32_t *fl = v[6].buf;
        double *bc = v[7].buf, *res = v[8].buf, *inn = v[9].buf, *nis = v[10].buf;
        for (Py_ssize_t k = 0; k < n; ++k) {
            magcal_sample_t s;
            magcal_result_t r;
            memset(&s, 0, sizeof s);
            memset(&r, 0, sizeof r);
            s.t_us = t[k];
            for (int i = 0; i < 3; ++i) {
                s.b_nT[i] = (magcal_real_t)b[3 * k + i];
                s.duty[i] = (magcal_real_t)u[3 * k + i];
            }
            s.href_nT = (magcal_real_t)h[k];
            s.href_sigma_nT = (magcal_real_t)hs[k];
            s.temp_C = (magcal_real_t)tc[k];
            s.aux[0] = (magcal_real_t)ax[2 * k];
            s.aux[1] = (magcal_real_t)ax[2 * k + 1];
            magcal_attitude_t att;
            st[k] = (int32_t)magcal_step_att(self->f, &s, step_attitude(aq, asg, ah, k, &att), &r);
            fl[k] = r.flags;
            const int cal_ok = (r.flags & MAGCAL_FLAG_CAL_VALID) != 0;
            for (int i = 0; i < 3; ++i) {
                bc[3 * k + i] = cal_ok ? (double)r.b_cal_nT[i] : (double)NAN;
            }
            res[k] = cal_ok ? (double)r.residual_nT : (double)NAN;
            inn[k] = (double)r.innovation_nT;
            nis[k] = (double)r.nis;
        }
    }
    for (int i = 0; i < got; ++i) {
        PyBuffer_Release(&v[i]);
    }
    if (got != nbufs) {
        return NULL;
    }
    Py_RETURN_NONE;
}
#undef STEP_BUFS
#undef STEP_BUFS_PLAIN

static PyObject *real_list(const magcal_real_t *p, int n)
{
    PyObject *l = PyList_New(n);
    for (int i = 0; l != NULL && i < n; ++i) {
        PyObject *x = PyFloat_FromDouble((double)p[i]);
        if (x == NULL) {
            Py_CLEAR(l);
            break;
        }
        PyList_SET_ITEM(l, i, x);
    }
    return l;
}

static PyObject *Filter_estimate(FilterObject *self, PyObject *noargs)
{
    (void)noargs;
    magcal_estimate_t e;
    magcal_status_t st = magcal_get_estimate(self->f, &e);
    if (st != MAGCAL_OK) {
        return status_error(st, "magcal_get_estimate");
    }
    return Py_BuildValue("{s:i,s:N,s:N,s:N,s:N,s:N,s:N,s:O,s:i,s:i,s:N,s:N,s:N,s:N,s:N,s:N,s:N,s:N}", "model",
                         (int)e.model, "bias_nT", real_list(e.bias_nT, 3), "bias_sigma_nT",
                         real_list(e.bias_sigma_nT, 3), "D", real_list(e.D, 6), "D_sigma", real_list(e.D_sigma, 6),
                         "K_nT", real_list(&e.K_nT[0][0], 9), "K_sigma_nT", real_list(&e.K_sigma_nT[0][0], 9),
                         "converged", e.converged ? Py_True : Py_False, "terms", (int)e.terms, "determined",
                         (int)e.determined, "temp_bias_nT_C", real_list(e.temp_bias_nT_C, 3),
                         "temp_bias_sigma_nT_C", real_list(e.temp_bias_sigma_nT_C, 3), "temp_D_C",
                         real_list(e.temp_D_C, 3), "temp_D_sigma_C", real_list(e.temp_D_sigma_C, 3), "aux_G_nT",
                         real_list(&e.aux_G_nT[0][0], 6), "aux_G_sigma_nT", real_list(&e.aux_G_sigma_nT[0][0], 6),
                         "misalign_rad", real_list(e.misalign_rad, 3), "misalign_sigma_rad",
                         real_list(e.misalign_sigma_rad, 3));
}

static PyObject *Filter_covariance(FilterObject *self, PyObject *noargs)
{
    (void)noargs;
    magcal_real_t cov[MAGCAL_MAX_STATES * MAGCAL_MAX_STATES];
    magcal_estimate_t e;
    magcal_get_estimate(self->f, &e);
    magcal_status_t st = magcal_get_covariance(self->f, cov, (uint32_t)(MAGCAL_MAX_STATES * MAGCAL_MAX_STATES));
    if (st != MAGCAL_OK) {
        return status_error(st, "magcal_get_covariance");
    }
    const int n = hs_replay_n_states((int)e.model, e.terms); /* the terms' states too */
    return real_list(cov, n * n);
}

static PyObject *counters_dict(const magcal_counters_t *c)
{
    PyObject *rej = PyDict_New();
    for (size_t k = 0; rej != NULL && k < N_STATUS; ++k) {
        int idx = magcal_reject_index((magcal_status_t)status_rows[k].value);
        if (idx < 0 || idx >= MAGCAL_REJECT_COUNT) {
            continue;
        }
        if (dict_set(rej, status_rows[k].name, PyLong_FromUnsignedLong(c->rejected[idx])) != 0) {
            Py_CLEAR(rej);
        }
    }
    if (rej == NULL) {
        return NULL;
    }
    return Py_BuildValue("{s:k,s:k,s:N,s:k,s:k}", "samples", (unsigned long)c->samples, "used",
                         (unsigned long)c->used, "rejected", rej, "recoveries", (unsigned long)c->recoveries,
                         "inflations", (unsigned long)c->inflations);
}

static PyObject *Filter_counters(FilterObject *self, PyObject *noargs)
{
    (void)noargs;
    magcal_counters_t c;
    magcal_status_t st = magcal_get_counters(self->f, &c);
    if (st != MAGCAL_OK) {
        return status_error(st, "magcal_get_counters");
    }
    return counters_dict(&c);
}

/* apply_many(b, duty_or_None, out, status) */
static PyObject *Filter_apply_many(FilterObject *self, PyObject *args)
{
    PyObject *ob, *ou, *oo, *os;
    if (!PyArg_ParseTuple(args, "OOOO", &ob, &ou, &oo, &os)) {
        return NULL;
    }
    Py_buffer vb, vu, vo, vs;
    if (get_buf(ob, &vb, 'd', -1, 0, "b") != 0) {
        return NULL;
    }
    Py_ssize_t n = vb.len / 24;
    int have_u = ou != Py_None;
    if (have_u && get_buf(ou, &vu, 'd', 3 * n, 0, "duty") != 0) {
        PyBuffer_Release(&vb);
        return NULL;
    }
    if (get_buf(oo, &vo, 'd', 3 * n, 1, "out") != 0) {
        PyBuffer_Release(&vb);
        if (have_u) {
            PyBuffer_Release(&vu);
        }
        return NULL;
    }
    if (get_buf(os, &vs, 'i', n, 1, "status") != 0) {
        PyBuffer_Release(&vb);
        PyBuffer_Release(&vo);
        if (have_u) {
            PyBuffer_Release(&vu);
        }
        return NULL;
    }
    const double *b = vb.buf;
    const double *u = have_u ? vu.buf : NULL;
    double *out = vo.buf;
    int32_t *st = vs.buf;
    for (Py_ssize_t k = 0; k < n; ++k) {
        magcal_real_t br[3], ur[3], o3[3];
        for (int i = 0; i < 3; ++i) {
            br[i] = (magcal_real_t)b[3 * k + i];
            ur[i] = u ? (magcal_real_t)u[3 * k + i] : (magcal_real_t)0;
        }
        st[k] = (int32_t)magcal_apply(self->f, br, u ? ur : NULL, o3);
        for (int i = 0; i < 3; ++i) {
            out[3 * k + i] = st[k] == (int32_t)MAGCAL_OK ? (double)o3[i] : (double)NAN;
        }
    }
    PyBuffer_Release(&vb);
    PyBuffer_Release(&vo);
    PyBuffer_Release(&vs);
    if (have_u) {
        PyBuffer_Release(&vu);
    }
    Py_RETURN_NONE;
}

static PyObject *Filter_reset(FilterObject *self, PyObject *noargs)
{
    (void)noargs;
    magcal_status_t st = magcal_reset(self->f);
    if (st != MAGCAL_OK) {
        return status_error(st, "magcal_reset");
    }
    Py_RETURN_NONE;
}

/* load(bias[3], D[6], K[9], cov or None, bias_sigma, d_sigma, k_sigma) */
static PyObject *Filter_load(FilterObject *self, PyObject *args)
{
    PyObject *ob, *od, *ok, *oc;
    double sb, sd, sk;
    if (!PyArg_ParseTuple(args, "OOOOddd", &ob, &od, &ok, &oc, &sb, &sd, &sk)) {
        return NULL;
    }
    magcal_calibration_t cal;
    Py_buffer vb, vd, vk, vc;
    if (get_buf(ob, &vb, 'd', 3, 0, "bias_nT") != 0) {
        return NULL;
    }
    if (get_buf(od, &vd, 'd', 6, 0, "D") != 0) {
        PyBuffer_Release(&vb);
        return NULL;
    }
    if (get_buf(ok, &vk, 'd', 9, 0, "K_nT") != 0) {
        PyBuffer_Release(&vb);
        PyBuffer_Release(&vd);
        return NULL;
    }
    for (int i = 0; i < 3; ++i) {
        cal.bias_nT[i] = (magcal_real_t)((double *)vb.buf)[i];
    }
    for (int i = 0; i < 6; ++i) {
        cal.D[i] = (magcal_real_t)((double *)vd.buf)[i];
    }
    for (int i = 0; i < 9; ++i) {
        cal.K_nT[i / 3][i % 3] = (magcal_real_t)((double *)vk.buf)[i];
    }
    PyBuffer_Release(&vb);
    PyBuffer_Release(&vd);
    PyBuffer_Release(&vk);
    magcal_status_t st;
    if (oc == Py_None) {
        st = magcal_load(self->f, &cal, (magcal_real_t)sb, (magcal_real_t)sd, (magcal_real_t)sk);
    } else {
        if (get_buf(oc, &vc, 'd', -1, 0, "covariance") != 0) {
            return NULL;
        }
        Py_ssize_t m = vc.len / 8;
        magcal_real_t cov[MAGCAL_MAX_STATES * MAGCAL_MAX_STATES];
        if (m > MAGCAL_MAX_STATES * MAGCAL_MAX_STATES) {
            PyBuffer_Release(&vc);
            return PyErr_Format(PyExc_ValueError, "covariance: too many values (%zd)", m);
        }
        for (Py_ssize_t i = 0; i < m; ++i) {
            cov[i] = (magcal_real_t)((double *)vc.buf)[i];
        }
        PyBuffer_Release(&vc);
        st = magcal_load_covariance(self->f, &cal, cov, (uint32_t)m);
    }
    return PyLong_FromLong((long)st);
}

static PyObject *Filter_save(FilterObject *self, PyObject *noargs)
{
    (void)noargs;
    uint32_t n = magcal_save_size(self->f);
    PyObject *b = PyBytes_FromStringAndSize(NULL, (Py_ssize_t)n);
    if (b == NULL) {
        return NULL;
    }
    uint32_t written = 0;
    magcal_status_t st = magcal_save(self->f, (uint8_t *)PyBytes_AS_STRING(b), n, &written);
    if (st != MAGCAL_OK) {
        Py_DECREF(b);
        return status_error(st, "magcal_save");
    }
    return b;
}

static PyObject *Filter_restore(FilterObject *self, PyObject *arg)
{
    Py_buffer v;
    if (PyObject_GetBuffer(arg, &v, PyBUF_SIMPLE) != 0) {
        return NULL;
    }
    magcal_status_t st = magcal_restore(self->f, (const uint8_t *)v.buf, (uint32_t)v.len);
    PyBuffer_Release(&v);
    return PyLong_FromLong((long)st);
}

static PyObject *Filter_config(FilterObject *self, PyObject *noargs)
{
    (void)noargs;
    return config_dict(&self->f->cfg);
}

static PyMethodDef Filter_methods[] = {
    {"step_many", (PyCFunction)Filter_step_many, METH_VARARGS, "magcal_step over arrays (internal)."},
    {"estimate", (PyCFunction)Filter_estimate, METH_NOARGS, "magcal_get_estimate as a dict."},
    {"covariance", (PyCFunction)Filter_covariance, METH_NOARGS, "magcal_get_covariance, row-major list."},
    {"counters", (PyCFunction)Filter_counters, METH_NOARGS, "magcal_get_counters as a dict."},
    {"apply_many", (PyCFunction)Filter_apply_many, METH_VARARGS, "magcal_apply over arrays (internal)."},
    {"reset", (PyCFunction)Filter_reset, METH_NOARGS, "magcal_reset."},
    {"load", (PyCFunction)Filter_load, METH_VARARGS, "magcal_load / magcal_load_covariance; returns the status code."},
    {"save", (PyCFunction)Filter_save, METH_NOARGS, "magcal_save: the persistence buffer as bytes."},
    {"restore", (PyCFunction)Filter_restore, METH_O, "magcal_restore; returns the status code."},
    {"config", (PyCFunction)Filter_config, METH_NOARGS, "The validated configuration copy as a dict."},
    {NULL, NULL, 0, NULL}};

static PyTypeObject FilterType = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = "magcal._magcal.Filter",
    .tp_basicsize = sizeof(FilterObject),
    .tp_dealloc = (destructor)Filter_dealloc,
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_BASETYPE,
    .tp_doc = "The float64 flight filter (magcal_filter_t); use magcal.Filter.",
    .tp_methods = Filter_methods,
    .tp_init = (initproc)Filter_init,
    .tp_new = PyType_GenericNew,
};

/* ---- Q31Filter ---------------------------------------------------------------- */

typedef struct {
    PyObject_HEAD
    magcal_q31_filter_t *f;
} Q31Object;

static void Q31_dealloc(Q31Object *self)
{
    PyMem_Free(self->f);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static int Q31_init(Q31Object *self, PyObject *args, PyObject *kw)
{
    (void)kw;
    int model;
    PyObject *fields = NULL;
    if (!PyArg_ParseTuple(args, "i|O", &model, &fields)) {
        return -1;
    }
    if (self->f == NULL) {
        self->f = PyMem_Calloc(1, sizeof(magcal_q31_filter_t));
        if (self->f == NULL) {
            PyErr_NoMemory();
            return -1;
        }
    }
    magcal_q31_config_t c;
    magcal_status_t st = magcal_q31_config_default(&c, (magcal_model_t)model);
    if (st != MAGCAL_OK) {
        status_error(st, "model");
        return -1;
    }
    if (fields != NULL && fields != Py_None && fields_set(&c, q31_fields, fields, "magcal_q31_config_t") != 0) {
        return -1;
    }
    st = magcal_q31_init(self->f, &c);
    if (st != MAGCAL_OK) {
        status_error(st, "magcal_q31_init refused the configuration");
        return -1;
    }
    return 0;
}

/* step_many(t_us q, b_counts i, duty_q15 i, href_q8 I, status i, flags I, b_cal_q8 i, residual_q8 i,
 *           innovation_q8 i, nis_q16 I) */
static PyObject *Q31_step_many(Q31Object *self, PyObject *args)
{
    PyObject *o[10];
    if (!PyArg_ParseTuple(args, "OOOOOOOOOO", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5], &o[6], &o[7], &o[8],
                          &o[9])) {
        return NULL;
    }
    Py_buffer v[10];
    const char fmt[10] = {'q', 'i', 'i', 'I', 'i', 'I', 'i', 'i', 'i', 'I'};
    const int mult[10] = {1, 3, 3, 1, 1, 1, 3, 1, 1, 1};
    Py_buffer tb;
    if (get_buf(o[0], &tb, 'q', -1, 0, "t_us") != 0) {
        return NULL;
    }
    Py_ssize_t n = tb.len / 8;
    PyBuffer_Release(&tb);
    int got = 0;
    for (; got < 10; ++got) {
        if (get_buf(o[got], &v[got], fmt[got], mult[got] * n, got >= 4, "Q31Filter.step") != 0) {
            break;
        }
    }
    if (got == 10) {
        const int64_t *t = v[0].buf;
        const int32_t *b = v[1].buf, *u = v[2].buf;
        const uint32_t *h = v[3].buf;
        int32_t *st = v[4].buf, *bc = v[6].buf, *res = v[7].buf, *inn = v[8].buf;
        uint32_t *fl = v[5].buf, *nis = v[9].buf;
        for (Py_ssize_t k = 0; k < n; ++k) {
            magcal_q31_sample_t s;
            magcal_q31_result_t r;
            memset(&s, 0, sizeof s);
            memset(&r, 0, sizeof r);
            s.t_us = t[k];
            for (int i = 0; i < 3; ++i) {
                s.b_counts[i] = b[3 * k + i];
                s.duty_q15[i] = u[3 * k + i];
            }
            s.href_nT_q8 = h[k];
            st[k] = (int32_t)magcal_q31_step(self->f, &s, &r);
            fl[k] = r.flags;
            for (int i = 0; i < 3; ++i) {
                bc[3 * k + i] = r.b_cal_nT_q8[i];
            }
            res[k] = r.residual_nT_q8;
            inn[k] = r.innovation_nT_q8;
            nis[k] = r.nis_q16;
        }
    }
    for (int i = 0; i < got; ++i) {
        PyBuffer_Release(&v[i]);
    }
    if (got != 10) {
        return NULL;
    }
    Py_RETURN_NONE;
}

static PyObject *i32_list(const int32_t *p, int n)
{
    PyObject *l = PyList_New(n);
    for (int i = 0; l != NULL && i < n; ++i) {
        PyObject *x = PyLong_FromLong(p[i]);
        if (x == NULL) {
            Py_CLEAR(l);
            break;
        }
        PyList_SET_ITEM(l, i, x);
    }
    return l;
}

static PyObject *Q31_estimate(Q31Object *self, PyObject *noargs)
{
    (void)noargs;
    magcal_q31_estimate_t e;
    magcal_status_t st = magcal_q31_get_estimate(self->f, &e);
    if (st != MAGCAL_OK) {
        return status_error(st, "magcal_q31_get_estimate");
    }
    return Py_BuildValue("{s:i,s:N,s:N,s:N,s:N,s:N,s:N,s:O}", "model", (int)e.model, "bias_nT_q8",
                         i32_list(e.bias_nT_q8, 3), "bias_sigma_nT_q8", i32_list(e.bias_sigma_nT_q8, 3),
                         "D_q30", i32_list(e.D_q30, 6), "D_sigma_q30", i32_list(e.D_sigma_q30, 6), "K_nT_q8",
                         i32_list(&e.K_nT_q8[0][0], 9), "K_sigma_nT_q8", i32_list(&e.K_sigma_nT_q8[0][0], 9),
                         "converged", e.converged ? Py_True : Py_False);
}

static PyObject *Q31_counters(Q31Object *self, PyObject *noargs)
{
    (void)noargs;
    magcal_counters_t c;
    magcal_status_t st = magcal_q31_get_counters(self->f, &c);
    if (st != MAGCAL_OK) {
        return status_error(st, "magcal_q31_get_counters");
    }
    return counters_dict(&c);
}

static PyObject *Q31_reset(Q31Object *self, PyObject *noargs)
{
    (void)noargs;
    magcal_status_t st = magcal_q31_reset(self->f);
    if (st != MAGCAL_OK) {
        return status_error(st, "magcal_q31_reset");
    }
    Py_RETURN_NONE;
}

static PyObject *Q31_config(Q31Object *self, PyObject *noargs)
{
    (void)noargs;
    return fields_dict(&self->f->cfg, q31_fields);
}

static PyMethodDef Q31_methods[] = {
    {"step_many", (PyCFunction)Q31_step_many, METH_VARARGS, "magcal_q31_step over arrays (internal)."},
    {"estimate", (PyCFunction)Q31_estimate, METH_NOARGS, "magcal_q31_get_estimate as a dict (Q formats)."},
    {"counters", (PyCFunction)Q31_counters, METH_NOARGS, "magcal_q31_get_counters as a dict."},
    {"reset", (PyCFunction)Q31_reset, METH_NOARGS, "magcal_q31_reset."},
    {"config", (PyCFunction)Q31_config, METH_NOARGS, "The validated configuration copy as a dict."},
    {NULL, NULL, 0, NULL}};

static PyTypeObject Q31Type = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = "magcal._magcal.Q31Filter",
    .tp_basicsize = sizeof(Q31Object),
    .tp_dealloc = (destructor)Q31_dealloc,
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_BASETYPE,
    .tp_doc = "The fixed-point flight filter (magcal_q31_filter_t); use magcal.Q31Filter.",
    .tp_methods = Q31_methods,
    .tp_init = (initproc)Q31_init,
    .tp_new = PyType_GenericNew,
};

/* ---- IGRF and time ----------------------------------------------------------- */

/* igrf(year, lat, lon, alt, degree, out[n*4], status[n]): geodetic NED and F. */
static PyObject *py_igrf(PyObject *self, PyObject *args)
{
    (void)self;
    PyObject *o[4], *oo, *os;
    int degree;
    if (!PyArg_ParseTuple(args, "OOOOiOO", &o[0], &o[1], &o[2], &o[3], &degree, &oo, &os)) {
        return NULL;
    }
    Py_buffer v[6];
    Py_buffer yb;
    if (get_buf(o[0], &yb, 'd', -1, 0, "year") != 0) {
        return NULL;
    }
    Py_ssize_t n = yb.len / 8;
    PyBuffer_Release(&yb);
    int got = 0;
    PyObject *all[6] = {o[0], o[1], o[2], o[3], oo, os};
    const char fmt[6] = {'d', 'd', 'd', 'd', 'd', 'i'};
    const int mult[6] = {1, 1, 1, 1, 4, 1};
    for (; got < 6; ++got) {
        if (get_buf(all[got], &v[got], fmt[got], mult[got] * n, got >= 4, "igrf") != 0) {
            break;
        }
    }
    if (got == 6) {
        const double *y = v[0].buf, *la = v[1].buf, *lo = v[2].buf, *al = v[3].buf;
        double *out = v[4].buf;
        int32_t *st = v[5].buf;
        for (Py_ssize_t k = 0; k < n; ++k) {
            magcal_igrf_field_t fld;
            magcal_igrf_status_t s = magcal_igrf_geodetic(y[k], la[k], lo[k], al[k], degree, &fld);
            st[k] = (int32_t)s;
            for (int i = 0; i < 3; ++i) {
                out[4 * k + i] = s == MAGCAL_IGRF_OK ? (double)fld.ned_nT[i] : (double)NAN;
            }
            out[4 * k + 3] = s == MAGCAL_IGRF_OK ? (double)fld.f_nT : (double)NAN;
        }
    }
    for (int i = 0; i < got; ++i) {
        PyBuffer_Release(&v[i]);
    }
    if (got != 6) {
        return NULL;
    }
    Py_RETURN_NONE;
}

static PyObject *py_igrf_status_str(PyObject *self, PyObject *arg)
{
    (void)self;
    long v = PyLong_AsLong(arg);
    if (v == -1 && PyErr_Occurred()) {
        return NULL;
    }
    return PyUnicode_FromString(magcal_status_str((magcal_status_t)v));
}

/* parse_utc(list of str) -> (unix_s bytes, decimal_year bytes, first bad index or -1) */
static PyObject *py_parse_utc(PyObject *self, PyObject *arg)
{
    (void)self;
    if (!PyList_Check(arg)) {
        PyErr_SetString(PyExc_TypeError, "parse_utc needs a list of strings");
        return NULL;
    }
    Py_ssize_t n = PyList_GET_SIZE(arg);
    double *u = malloc((size_t)(n > 0 ? n : 1) * 2 * sizeof(double));
    if (u == NULL) {
        return PyErr_NoMemory();
    }
    Py_ssize_t bad = -1;
    for (Py_ssize_t k = 0; k < n; ++k) {
        PyObject *it = PyList_GET_ITEM(arg, k);
        const char *s = PyUnicode_Check(it) ? PyUnicode_AsUTF8(it) : NULL;
        if (s == NULL || hs_log_parse_utc(s, &u[k], &u[n + k]) != 0) {
            PyErr_Clear();
            bad = k;
            break;
        }
    }
    PyObject *r = Py_BuildValue("(NNn)", bytes_of(u, (size_t)n * sizeof(double)),
                                bytes_of(u + n, (size_t)n * sizeof(double)), bad);
    free(u);
    return r;
}

static PyObject *py_constants(PyObject *self, PyObject *noargs)
{
    (void)self;
    (void)noargs;
    return Py_BuildValue("{s:i,s:i,s:d,s:d,s:d,s:d,s:d,s:i,s:i,s:d,s:i,s:i,s:i,s:i,s:i,s:i,s:i,s:i}", "MAX_STATES",
                         MAGCAL_MAX_STATES, "IGRF_MAX_DEGREE", MAGCAL_IGRF_MAX_DEGREE, "DET_NONE_RATIO",
                         HS_DET_NONE_RATIO, "DET_WEAK_RATIO", HS_DET_WEAK_RATIO, "DET_FWD_BWD_Z", HS_DET_FWD_BWD_Z,
                         "DET_PRIOR_Z", HS_DET_PRIOR_Z, "TRUTH_Z", HS_TRUTH_Z, "DEFAULT_WARM_START",
                         HS_DEFAULT_WARM_START, "Q31_DUTY_ONE", MAGCAL_Q31_DUTY_ONE, "DET_TEMP_SD_C",
                         HS_DET_TEMP_SD_C, "TERM_TEMP_BIAS", (int)MAGCAL_TERM_TEMP_BIAS, "TERM_TEMP_SCALE",
                         (int)MAGCAL_TERM_TEMP_SCALE, "TERM_AUX1", (int)MAGCAL_TERM_AUX1, "TERM_AUX2",
                         (int)MAGCAL_TERM_AUX2, "TERM_MISALIGN", (int)MAGCAL_TERM_MISALIGN, "FLAG_VECTOR",
                         (int)MAGCAL_FLAG_VECTOR, "FLAG_BIAS_JUMP", (int)MAGCAL_FLAG_BIAS_JUMP, "FLAG_BIAS_MOVED",
                         (int)MAGCAL_FLAG_BIAS_MOVED);
}

static PyObject *py_version(PyObject *self, PyObject *noargs)
{
    (void)self;
    (void)noargs;
    return PyUnicode_FromString(magcal_version());
}

static PyMethodDef module_methods[] = {
    {"version", py_version, METH_NOARGS, "magcal_version(): the version of the C library built in."},
    {"replay_help", py_replay_help, METH_NOARGS, "The help text of host_sim replay (its option table)."},
    {"parse_options", py_parse_options, METH_O, "Parse replay options with host_sim's parser."},
    {"replay", py_replay, METH_VARARGS, "Run host_sim's replay engine (internal; use magcal.calibrate)."},
    {"status_table", py_status_table, METH_NOARGS, "[(code, name)] of magcal_status_t."},
    {"reject_index", py_reject_index, METH_O, "magcal_reject_index."},
    {"config_default", py_config_default, METH_O, "magcal_config_default(model) as a dict."},
    {"q31_config_default", py_q31_config_default, METH_O, "magcal_q31_config_default(model) as a dict."},
    {"igrf", py_igrf, METH_VARARGS, "magcal_igrf_geodetic over arrays (internal; use magcal.igrf)."},
    {"igrf_status_str", py_igrf_status_str, METH_O, "magcal_status_str of an IGRF status."},
    {"parse_utc", py_parse_utc, METH_O, "host_sim's UTC parser over a list of strings."},
    {"constants", py_constants, METH_NOARGS, "Compile-time constants of the C code."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module_def = {PyModuleDef_HEAD_INIT, "_magcal",
                                        "C side of the magcal package (see magcal/__init__.py).", -1,
                                        module_methods, NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__magcal(void)
{
    if (PyType_Ready(&FilterType) < 0 || PyType_Ready(&Q31Type) < 0) {
        return NULL;
    }
    PyObject *m = PyModule_Create(&module_def);
    if (m == NULL) {
        return NULL;
    }
    Py_INCREF(&FilterType);
    Py_INCREF(&Q31Type);
    if (PyModule_AddObject(m, "Filter", (PyObject *)&FilterType) < 0 ||
        PyModule_AddObject(m, "Q31Filter", (PyObject *)&Q31Type) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
