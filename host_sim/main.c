/* SPDX-License-Identifier: Apache-2.0 */
/* host_sim: drive the magcal flight code on the ground. Here: the command
 * dispatch (argv[0] of a command is its own name). Folders: common/ (time,
 * vectors, JSON, messages), batch/ (batch solver, Cramer-Rao bound), igrf/,
 * scenario/, replay/ (one command each). */
#include <stdio.h>
#include <string.h>

#include "commands.h"
#include "magcal/magcal_config.h"
#include "magcal/magcal_version.h"

typedef struct {
    const char *name;
    int (*run)(int argc, char **argv);
    const char *summary;
} hs_command_t;

static const hs_command_t commands[] = {
    {"replay", hs_cmd_replay, "run the calibration filter on a magnetometer/torquer log"},
    {"generate", hs_cmd_generate, "write a synthetic log with known truth from a scenario file"},
    {"igrf", hs_cmd_igrf, "evaluate the IGRF-14 field at a time and position"},
    {NULL, NULL, NULL}};

static void usage(FILE *out)
{
    fprintf(out, "usage: host_sim COMMAND [options]   (host_sim COMMAND --help for each)\n"
                 "       host_sim --version\n\ncommands:\n");
    for (const hs_command_t *c = commands; c->name != NULL; ++c) {
        fprintf(out, "  %-9s %s\n", c->name, c->summary);
    }
}

int main(int argc, char **argv)
{
    if (argc < 2 || strcmp(argv[1], "--help") == 0 || strcmp(argv[1], "-h") == 0) {
        usage(argc < 2 ? stderr : stdout);
        return argc < 2 ? 2 : 0;
    }
    if (strcmp(argv[1], "--version") == 0) {
        /* the version host_sim was built with, and the library's own */
        printf("host_sim %s (magcal library %s)\n", MAGCAL_VERSION_STRING, magcal_version());
        return 0;
    }
    for (const hs_command_t *c = commands; c->name != NULL; ++c) {
        if (strcmp(argv[1], c->name) == 0) {
            return c->run(argc - 1, argv + 1);
        }
    }
    fprintf(stderr, "host_sim: unknown command '%s'\n", argv[1]);
    usage(stderr);
    return 2;
}
