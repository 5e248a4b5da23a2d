/* mocap.c: the `mocap` command, a dispatcher to one small app per subcommand
 * (commands.h). `mocap help`, `mocap <cmd> --help`, `mocap --version`. */
#include <stdio.h>
#include <string.h>

#include "app.h"
#include "commands.h"

typedef struct {
  const char *name;
  app_main_fn fn;
  const char *summary;
} command;

static const command commands[] = {
#define APP__ENTRY(name, fn, summary) {name, fn, summary},
    APP_COMMAND_TABLE(APP__ENTRY)
#undef APP__ENTRY
};
static const size_t n_commands = sizeof commands / sizeof commands[0];

static void usage(FILE *f) {
  fprintf(f,
          "usage: mocap <command> [options]\n"
          "       mocap help [<command>]\n\n"
          "libmocap %s: magnetometer-free inertial motion capture as one sparse MAP problem.\n\n"
          "Commands:\n",
          MOCAP_VERSION_STRING);
  for (size_t i = 0; i < n_commands; ++i)
    fprintf(f, "  %-16s %s\n", commands[i].name, commands[i].summary);
  fprintf(f,
          "\nEvery command takes --help, -q (quiet) and -v (verbose).\n"
          "Exit status: 0 ok, 1 bad input, 2 bad usage, 3 did not converge.\n");
}

static const command *find(const char *name) {
  for (size_t i = 0; i < n_commands; ++i)
    if (strcmp(commands[i].name, name) == 0) return &commands[i];
  return NULL;
}

int main(int argc, char **argv) {
  if (argc < 2) {
    usage(stderr);
    return APP_EXIT_USAGE;
  }
  const char *name = argv[1];
  if (!strcmp(name, "--version") || !strcmp(name, "version")) {
    printf("mocap %s\n", MOCAP_VERSION_STRING);
    return APP_EXIT_OK;
  }
  if (!strcmp(name, "help") || !strcmp(name, "--help") || !strcmp(name, "-h")) {
    if (argc >= 3 && strcmp(name, "help") == 0) {
      const command *c = find(argv[2]);
      if (!c) {
        fprintf(stderr, "mocap: unknown command '%s' (try 'mocap help')\n", argv[2]);
        return APP_EXIT_USAGE;
      }
      char *args[] = {argv[2], "--help", NULL};
      return c->fn(2, args);
    }
    usage(stdout);
    return APP_EXIT_OK;
  }
  const command *c = find(name);
  if (!c) {
    fprintf(stderr, "mocap: unknown command '%s' (try 'mocap help')\n", name);
    return APP_EXIT_USAGE;
  }
  return c->fn(argc - 1, argv + 1);
}
