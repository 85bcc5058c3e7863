/* SPDX-License-Identifier: Apache-2.0 */
/* hs_store: an array of fixed-size records that the replay passes read
 * forwards and backwards (the log rows, the per-sample points).
 *
 * Two kinds behind one interface:
 *  - memory: the records are an array the caller owns (hs_replay_run on an
 *    hs_log_t read into memory);
 *  - file: the records go to an anonymous temporary file (in $TMPDIR, else
 *    /tmp; deleted at once, so nothing is left behind) and only a window
 *    of HS_STORE_WINDOW records is in memory, so the memory of a replay does
 *    not grow with the length of the log (docs/replay.md, "Memory").
 * A pointer returned by hs_store_get or hs_store_at stays valid until the
 * next call on the same store; changes through hs_store_at are kept
 * (written back in file mode).
 *
 * A view (hs_store_view) reads the records of a store through a window of
 * its own, so that passes on other threads can read the same rows at once
 * (file stores read with pread; nothing is shared but the file). */
#ifndef HS_STORE_H
#define HS_STORE_H

#include <stddef.h>
#include <stdio.h>

/* Records held in memory by a file store. */
#define HS_STORE_WINDOW 4096

typedef struct {
    size_t rec;            /* bytes per record */
    size_t n;              /* records */
    unsigned char *base;   /* memory: the records; file: the window */
    int file;              /* 0: a memory store (also a store set to zeros), 1: a file store */
    int fd;                /* file: the temporary file */
    int view;              /* file: a view (hs_store_view): the file is not its own */
    size_t win_first;      /* file: index of the first record in the window */
    size_t win_n;          /* file: records in the window */
    int win_dirty;         /* file: the window was changed since it was read */
    int failed;            /* file: a read or write failed */
} hs_store_t;

/* A memory store over n records of rec bytes at base (not copied). */
void hs_store_memory(hs_store_t *s, void *base, size_t n, size_t rec);
/* An empty file store. 0, or -1 (no temporary file, no memory). */
int hs_store_file(hs_store_t *s, size_t rec);
/* Append a record (file stores; a memory store is full from the start). 0 or -1. */
int hs_store_append(hs_store_t *s, const void *record);
/* Record k (k < n) to read, or NULL (k out of range, a read error). */
const void *hs_store_get(hs_store_t *s, size_t k);
/* Record k to read and change, or NULL. */
void *hs_store_at(hs_store_t *s, size_t k);
/* Write back what is pending. 0, or -1 if any read or write failed. */
int hs_store_flush(hs_store_t *s);
/* A view of src for reading (src flushed first; src must not change while
 * the view is in use). 0, or -1 (no memory, or the flush failed). Release
 * it with hs_store_close (the file stays src's). */
int hs_store_view(hs_store_t *src, hs_store_t *view);
/* Release a file store or a view (a memory store: nothing to do). */
void hs_store_close(hs_store_t *s);

#endif /* HS_STORE_H */
