/* SPDX-License-Identifier: Apache-2.0 */
/* hs_store: see hs_store.h. */
#define _POSIX_C_SOURCE 200809L

#include "hs_store.h"

#include <stdlib.h>
#include <string.h>
#include <sys/types.h>
#include <unistd.h>

/* An anonymous temporary file in $TMPDIR (or /tmp), gone when closed. */
static FILE *temp_file(void)
{
    const char *dir = getenv("TMPDIR");
    char path[4096];
    snprintf(path, sizeof path, "%s/host_sim_replay_XXXXXX", (dir != NULL && dir[0] != '\0') ? dir : "/tmp");
    const int fd = mkstemp(path);
    if (fd < 0) {
        return NULL;
    }
    (void)unlink(path);
    FILE *f = fdopen(fd, "w+b");
    if (f == NULL) {
        (void)close(fd);
    }
    return f;
}

void hs_store_memory(hs_store_t *s, void *base, size_t n, size_t rec)
{
    memset(s, 0, sizeof(*s));
    s->rec = rec;
    s->n = n;
    s->base = base;
}

int hs_store_file(hs_store_t *s, size_t rec)
{
    memset(s, 0, sizeof(*s));
    s->rec = rec;
    s->base = malloc(HS_STORE_WINDOW * rec);
    s->file = temp_file();
    if (s->base == NULL || s->file == NULL) {
        hs_store_close(s);
        return -1;
    }
    return 0;
}

static int seek_record(hs_store_t *s, size_t k)
{
    return fseeko(s->file, (off_t)k * (off_t)s->rec, SEEK_SET);
}

static int write_window(hs_store_t *s)
{
    if (!s->win_dirty || s->win_n == 0) {
        return 0;
    }
    if (seek_record(s, s->win_first) != 0 || fwrite(s->base, s->rec, s->win_n, s->file) != s->win_n) {
        s->failed = 1;
        return -1;
    }
    s->win_dirty = 0;
    return 0;
}

/* Make the window the aligned block holding record k. */
static int load_window(hs_store_t *s, size_t k)
{
    if (write_window(s) != 0) {
        return -1;
    }
    const size_t first = k - k % HS_STORE_WINDOW;
    const size_t left = s->n - first;
    const size_t want = left < HS_STORE_WINDOW ? left : HS_STORE_WINDOW;
    if (seek_record(s, first) != 0 || fread(s->base, s->rec, want, s->file) != want) {
        s->failed = 1;
        s->win_n = 0;
        return -1;
    }
    s->win_first = first;
    s->win_n = want;
    return 0;
}

int hs_store_append(hs_store_t *s, const void *record)
{
    if (s->file == NULL) {
        return -1;
    }
    const size_t k = s->n;
    if (s->win_n == 0 || k != s->win_first + s->win_n || s->win_n == HS_STORE_WINDOW) {
        /* start a new window at k (blocks stay aligned: k is then a multiple) */
        if (write_window(s) != 0) {
            return -1;
        }
        if (k % HS_STORE_WINDOW != 0 && load_window(s, k - 1) != 0) {
            return -1;
        }
        if (k % HS_STORE_WINDOW == 0) {
            s->win_first = k;
            s->win_n = 0;
        }
    }
    memcpy(s->base + s->win_n * s->rec, record, s->rec);
    s->win_n++;
    s->win_dirty = 1;
    s->n++;
    return 0;
}

const void *hs_store_get(hs_store_t *s, size_t k)
{
    if (k >= s->n) {
        return NULL;
    }
    if (s->file == NULL) {
        return s->base + k * s->rec;
    }
    if (s->win_n == 0 || k < s->win_first || k >= s->win_first + s->win_n) {
        if (load_window(s, k) != 0) {
            return NULL;
        }
    }
    return s->base + (k - s->win_first) * s->rec;
}

void *hs_store_at(hs_store_t *s, size_t k)
{
    const void *r = hs_store_get(s, k);
    if (r != NULL && s->file != NULL) {
        s->win_dirty = 1; /* the caller may change it */
    }
    return r == NULL ? NULL : s->base + ((const unsigned char *)r - s->base);
}

int hs_store_flush(hs_store_t *s)
{
    if (s->file != NULL && (write_window(s) != 0 || fflush(s->file) != 0)) {
        s->failed = 1;
    }
    return s->failed ? -1 : 0;
}

void hs_store_close(hs_store_t *s)
{
    if (s->file != NULL) {
        fclose(s->file);
        free(s->base);
    }
    memset(s, 0, sizeof(*s));
}
