/* SPDX-License-Identifier: Apache-2.0 */
/* Helpers of the replay tests (see rt_util.h). */
#define _XOPEN_SOURCE 700 /* nftw */

#include "rt_util.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>
#include <fcntl.h>
#include <ftw.h>

#include "commands.h"
#include "hs_json.h"

char *rt_read_file(const char *path)
{
    FILE *f = fopen(path, "rb");
    if (f == NULL) {
        return NULL;
    }
    size_t cap = 4096, n = 0;
    char *buf = malloc(cap);
    if (buf == NULL) {
        fclose(f);
        return NULL;
    }
    for (;;) {
        if (n + 1024 >= cap) {
            char *grown = realloc(buf, cap * 2);
            if (grown == NULL) {
                free(buf);
                fclose(f);
                return NULL;
            }
            buf = grown;
            cap *= 2;
        }
        size_t got = fread(buf + n, 1, cap - n - 1, f);
        if (got == 0) {
            break;
        }
        n += got;
    }
    buf[n] = '\0';
    fclose(f);
    return buf;
}

int rt_write_file(const char *path, const char *text)
{
    FILE *f = fopen(path, "wb");
    if (f == NULL) {
        return -1;
    }
    fputs(text, f);
    return fclose(f);
}

int rt_file_exists(const char *path)
{
    struct stat st;
    return stat(path, &st) == 0;
}

int rt_json_numbers(const char *json, const char *key, double *out, int max)
{
    return hs_json_numbers(json, key, out, max);
}

double rt_json_sub(const char *json, const char *key, const char *sub)
{
    return hs_json_sub(json, key, sub);
}

int rt_json_array_has(const char *json, const char *key, const char *name)
{
    return hs_json_array_has(json, key, name);
}

static char g_tmpdir[64];
static pid_t g_tmpdir_owner;

static int remove_entry(const char *path, const struct stat *st, int type, struct FTW *ftw)
{
    (void)st;
    (void)type;
    (void)ftw;
    return remove(path) == 0 ? 0 : -1;
}

/* Removes the folder when the test process ends (not in a forked child, and
 * kept with MAGCAL_KEEP_TEST_DIR set, to look at the files of a failure). */
static void remove_tmpdir(void)
{
    if (getpid() == g_tmpdir_owner && getenv("MAGCAL_KEEP_TEST_DIR") == NULL) {
        (void)nftw(g_tmpdir, remove_entry, 16, FTW_DEPTH | FTW_PHYS);
    }
}

const char *rt_tmpdir(void)
{
    if (g_tmpdir[0] == '\0') {
        strcpy(g_tmpdir, "/tmp/magcal_replay_test_XXXXXX");
        if (mkdtemp(g_tmpdir) == NULL) {
            strcpy(g_tmpdir, "/tmp");
        } else {
            g_tmpdir_owner = getpid();
            (void)atexit(remove_tmpdir);
        }
    }
    return g_tmpdir;
}

const char *rt_source_dir(void)
{
    const char *s = getenv("MAGCAL_SOURCE_DIR");
    return s != NULL ? s : ".";
}

const char *rt_path(const char *dir, const char *name)
{
    static char ring[8][1024];
    static int k = 0;
    char *b = ring[k++ % 8];
    snprintf(b, sizeof ring[0], "%s/%s", dir, name);
    return b;
}

/* Send fd to path (O_TRUNC); returns the saved descriptor, or -1. */
static int redirect(int fd, const char *path)
{
    if (path == NULL) {
        return -1;
    }
    fflush(fd == STDOUT_FILENO ? stdout : stderr);
    const int saved = dup(fd);
    const int f = open(path, O_WRONLY | O_CREAT | O_TRUNC, 0644);
    dup2(f, fd);
    close(f);
    return saved;
}

static void restore(int fd, int saved)
{
    if (saved >= 0) {
        fflush(fd == STDOUT_FILENO ? stdout : stderr);
        dup2(saved, fd);
        close(saved);
    }
}

static int run_io(int (*cmd)(int, char **), const char *stdout_path, const char *stderr_path,
                  const char *const *argv)
{
    int argc = 0;
    while (argv[argc] != NULL) {
        ++argc;
    }
    char **copy = calloc((size_t)argc + 1, sizeof(*copy));
    for (int i = 0; i < argc; ++i) {
        copy[i] = strdup(argv[i]);
    }
    const int out = redirect(STDOUT_FILENO, stdout_path);
    const int err = redirect(STDERR_FILENO, stderr_path);
    int rc = cmd(argc, copy);
    restore(STDERR_FILENO, err);
    restore(STDOUT_FILENO, out);
    for (int i = 0; i < argc; ++i) {
        free(copy[i]);
    }
    free(copy);
    return rc;
}

int rt_run_command(int (*cmd)(int, char **), const char *stdout_path, const char *const *argv)
{
    return run_io(cmd, stdout_path, NULL, argv);
}

int rt_run_replay(const char *stdout_path, const char *const *argv)
{
    return run_io(hs_cmd_replay, stdout_path, NULL, argv);
}

int rt_run_replay_io(const char *stdout_path, const char *stderr_path, const char *const *argv)
{
    return run_io(hs_cmd_replay, stdout_path, stderr_path, argv);
}

int rt_valid_utf8(const char *text, size_t n)
{
    const unsigned char *p = (const unsigned char *)text;
    size_t i = 0;
    while (i < n) {
        const unsigned char c = p[i];
        size_t len;
        unsigned long cp, min;
        if (c < 0x80u) {
            ++i;
            continue;
        } else if ((c & 0xE0u) == 0xC0u) {
            len = 2, cp = c & 0x1Fu, min = 0x80u;
        } else if ((c & 0xF0u) == 0xE0u) {
            len = 3, cp = c & 0x0Fu, min = 0x800u;
        } else if ((c & 0xF8u) == 0xF0u) {
            len = 4, cp = c & 0x07u, min = 0x10000u;
        } else {
            return 0;
        }
        if (i + len > n) {
            return 0;
        }
        for (size_t k = 1; k < len; ++k) {
            if ((p[i + k] & 0xC0u) != 0x80u) {
                return 0;
            }
            cp = (cp << 6) | (p[i + k] & 0x3Fu);
        }
        if (cp < min || cp > 0x10FFFFu || (cp >= 0xD800u && cp <= 0xDFFFu)) {
            return 0;
        }
        i += len;
    }
    return 1;
}
