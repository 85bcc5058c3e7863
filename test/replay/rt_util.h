/* SPDX-License-Identifier: Apache-2.0 */
/* Helpers of the replay tests: files, a tiny JSON reader for summary.json
 * and truth files, and running host_sim commands in-process. */
#ifndef RT_UTIL_H
#define RT_UTIL_H

#include <stddef.h>

/* Whole file as a NUL-terminated string (free it), NULL if unreadable. */
char *rt_read_file(const char *path);
int rt_write_file(const char *path, const char *text);
int rt_file_exists(const char *path);

/* Numbers of the top-level key (a number, bool or null = NAN, or an array
 * of them, nested arrays flattened) into out[max]. Returns the count, -1 if
 * the key is absent. */
int rt_json_numbers(const char *json, const char *key, double *out, int max);
/* One number of a top-level key inside a top-level object: key.sub. NAN if absent. */
double rt_json_sub(const char *json, const char *key, const char *sub);
/* Whether the top-level string array key contains name. */
int rt_json_array_has(const char *json, const char *key, const char *name);

/* A temporary folder of this test process (created on the first call, removed
 * at exit unless MAGCAL_KEEP_TEST_DIR is set). */
const char *rt_tmpdir(void);
/* The source tree (MAGCAL_SOURCE_DIR, set by ctest). */
const char *rt_source_dir(void);
/* path join into a static ring of buffers */
const char *rt_path(const char *dir, const char *name);

/* Run a host_sim command in this process, argv NULL-terminated (argv[0]
 * the command name). stdout_path: where its stdout goes (NULL: keep). */
int rt_run_replay(const char *stdout_path, const char *const *argv);
int rt_run_command(int (*cmd)(int, char **), const char *stdout_path, const char *const *argv);
/* The same with stderr to stderr_path too (either path may be NULL). */
int rt_run_replay_io(const char *stdout_path, const char *stderr_path, const char *const *argv);
/* Whether text[0..n) is valid UTF-8 (RFC 3629). */
int rt_valid_utf8(const char *text, size_t n);
/* host_sim generate (rt_generate.c; needs hostsim_scenario) */
int rt_run_generate(const char *const *argv);

#endif
