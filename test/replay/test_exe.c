/* SPDX-License-Identifier: Apache-2.0 */
#define _POSIX_C_SOURCE 200809L
/* The host_sim executable as a user runs it: --version (the version of
 * magcal/magcal_config.h), usage, and the documented exit statuses. */
#include <fcntl.h>
#include <setjmp.h>
#include <spawn.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmocka.h>

#include "magcal/magcal_config.h"

extern char **environ;

/* Run host_sim with args (NULL-terminated), stdout into out[size]. */
static int run_exe(const char *const *args, char *out, size_t size)
{
    char path[] = "/tmp/magcal_replay_exe_XXXXXX";
    const int fd = mkstemp(path);
    assert_true(fd >= 0);
    char *argv[16];
    int n = 0;
    argv[n++] = (char *)HOSTSIM_EXE;
    for (int i = 0; args[i] != NULL && n < 15; ++i) {
        argv[n++] = (char *)args[i];
    }
    argv[n] = NULL;
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_adddup2(&fa, fd, STDOUT_FILENO);
    posix_spawn_file_actions_addopen(&fa, STDERR_FILENO, "/dev/null", O_WRONLY, 0);
    pid_t pid;
    assert_int_equal(posix_spawn(&pid, HOSTSIM_EXE, &fa, NULL, argv, environ), 0);
    posix_spawn_file_actions_destroy(&fa);
    int status = 0;
    assert_int_equal(waitpid(pid, &status, 0), pid);
    const ssize_t got = pread(fd, out, size - 1, 0);
    out[got > 0 ? got : 0] = '\0';
    close(fd);
    unlink(path);
    assert_true(WIFEXITED(status));
    return WEXITSTATUS(status);
}

static void test_version(void **state)
{
    (void)state;
    char out[256];
    const char *args[] = {"--version", NULL};
    assert_int_equal(run_exe(args, out, sizeof out), 0);
    assert_non_null(strstr(out, "host_sim " MAGCAL_VERSION_STRING " (magcal library " MAGCAL_VERSION_STRING ")"));
}

static void test_usage_and_exit_statuses(void **state)
{
    (void)state;
    char out[4096];
    const char *none[] = {NULL};
    assert_int_equal(run_exe(none, out, sizeof out), 2);
    const char *help[] = {"--help", NULL};
    assert_int_equal(run_exe(help, out, sizeof out), 0);
    assert_non_null(strstr(out, "--version"));
    const char *unknown[] = {"frobnicate", NULL};
    assert_int_equal(run_exe(unknown, out, sizeof out), 2);
    const char *bad_option[] = {"replay", "x.csv", "--model", "7", NULL};
    assert_int_equal(run_exe(bad_option, out, sizeof out), 2);
    const char *no_log[] = {"replay", "/nonexistent/log.csv", "--out", "/nonexistent/out", NULL};
    assert_int_equal(run_exe(no_log, out, sizeof out), 3);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_version),
        cmocka_unit_test(test_usage_and_exit_statuses),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
