/* SPDX-License-Identifier: Apache-2.0 */
/* hs_store: see hs_store.h. The file is read and written with pread and
 * pwrite at the record's offset (no shared file position), so views on
 * other threads can read it while its owner reads it too. */
#define _POSIX_C_SOURCE 200809L

#include "hs_store.h"

#include <errno.h>
#include <stdlib.h>
#include <string.h>
#include <sys/types.h>
#include <unistd.h>

/* An anonymous temporary file in $TMPDIR (or /tmp), gone when closed. */
static int temp_file(void)
{
    const char *dir = getenv("TMPDIR");
    char path[4096];
    snprintf(path, sizeof path, "%s/host_sim_replay_XXXXXX", (dir != NULL && dir[0] != '\0') ? dir : "/tmp");
    const int fd = mkstemp(path);
    if (fd >= 0) {
        (void)unlink(path);
    }
    return fd;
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
    s->fd = temp_file();
    if (s->base == NULL || s->fd < 0) {
        free(s->base);
        if (s->fd >= 0) {
            (void)close(s->fd);
        }
        memset(s, 0, sizeof(*s));
        return -1;
    }
    s->file = 1;
    return 0;
}

/* All of len bytes at off, or -1 (a short read is the end of the file). */
static int read_all(int fd, unsigned char *p, size_t len, off_t off)
{
    while (len > 0) {
        const ssize_t got = pread(fd, p, len, off);
        if (got < 0 && errno == EINTR) {
            continue;
        }
        if (got <= 0) {
            return -1;
        }
        p += got;
        len -= (size_t)got;
        off += (off_t)got;
    }
    return 0;
}

static int write_all(int fd, const unsigned char *p, size_t len, off_t off)
{
    while (len > 0) {
        const ssize_t put = pwrite(fd, p, len, off);
        if (put < 0 && errno == EINTR) {
            continue;
        }
        if (put <= 0) {
            return -1;
        }
        p += put;
        len -= (size_t)put;
        off += (off_t)put;
    }
    return 0;
}

static off_t record_offset(const hs_store_t *s, size_t k)
{
    return (off_t)k * (off_t)s->rec;
}

static int write_window(hs_store_t *s)
{
    if (!s->win_dirty || s->win_n == 0) {
        return 0;
    }
    if (write_all(s->fd, s->base, s->rec * s->win_n, record_offset(s, s->win_first)) != 0) {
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
    if (read_all(s->fd, s->base, s->rec * want, record_offset(s, first)) != 0) {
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
    if (!s->file || s->view) {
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
    if (!s->file) {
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
    if (r != NULL && s->file) {
        s->win_dirty = 1; /* the caller may change it */
    }
    return r == NULL ? NULL : s->base + ((const unsigned char *)r - s->base);
}

int hs_store_flush(hs_store_t *s)
{
    if (s->file && write_window(s) != 0) {
        s->failed = 1;
    }
    return s->failed ? -1 : 0;
}

int hs_store_view(hs_store_t *src, hs_store_t *view)
{
    if (hs_store_flush(src) != 0) {
        return -1;
    }
    *view = *src;
    if (!src->file) {
        return 0;
    }
    view->view = 1;
    view->win_first = 0;
    view->win_n = 0;
    view->win_dirty = 0;
    view->base = malloc(HS_STORE_WINDOW * src->rec);
    if (view->base == NULL) {
        memset(view, 0, sizeof(*view));
        return -1;
    }
    return 0;
}

void hs_store_close(hs_store_t *s)
{
    if (s->file) {
        if (!s->view) {
            (void)close(s->fd);
        }
        free(s->base);
    }
    memset(s, 0, sizeof(*s));
}
