/* app.h: what the mocap subcommands share: error reporting in the one-line
 * format of the contract, strict number parsing, directories, model lookup.
 * Apps use only the public libmocap API plus this file. */
#ifndef MOCAP_APP_H
#define MOCAP_APP_H

#include <stdio.h>
#include <mocap/mocap.h>

/* Exit statuses of every subcommand. */
enum { APP_EXIT_OK = 0, APP_EXIT_INPUT = 1, APP_EXIT_USAGE = 2, APP_EXIT_NOT_CONVERGED = 3 };

/* Verbosity set by -q (0) / default (1) / -v (2). */
extern int app_verbosity;

/* A subcommand: argv[0] is the subcommand name. */
typedef int (*app_main_fn)(int argc, char **argv);

/* Prints "mocap: <err->msg>" and returns APP_EXIT_INPUT. */
int app_fail(const mocap_error *err);
/* Prints "mocap: <fmt...>" and returns APP_EXIT_INPUT. */
int app_failf(const char *fmt, ...) __attribute__((format(printf, 1, 2)));
/* Prints "mocap <cmd>: <fmt...>" and a hint to --help; returns APP_EXIT_USAGE. */
int app_usage(const char *cmd, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
/* Informational output on stdout, suppressed by -q. */
void app_info(const char *fmt, ...) __attribute__((format(printf, 1, 2)));

/* Strict parsers for option values: the whole string must be a finite number.
 * Return 0 on success. */
int app_parse_double(const char *s, double *out);
int app_parse_u64(const char *s, unsigned long long *out);
/* An option value that must be a finite number > 0: parses arg into *out and
 * returns APP_EXIT_OK, or prints "mocap <cmd>: <opt>: expected <what> > 0,
 * got '<arg>'" (the usage error) and returns APP_EXIT_USAGE. */
int app_parse_positive(const char *cmd, const char *opt, const char *what, const char *arg, double *out);

/* Monotonic wall clock, s. */
double app_now(void);
/* When the user set no OMP_NUM_THREADS: sets it and OPENBLAS_NUM_THREADS to 1
 * and starts the command again (argv as the command got it; the libraries
 * read them when they load), so that OpenBLAS and CHOLMOD run their calls
 * single-threaded (the Gauss-Newton's threads are its own, docs/solver.md
 * "Threads"). Returns only when nothing was to be done or the exec failed. */
void app_single_threaded_libraries(int argc, char **argv);

/* mkdir -p; fills err on failure. */
int app_mkdir_p(const char *path, mocap_error *err);
/* The whole file, NUL-terminated (its length in *len when not NULL); NULL if
 * it cannot be opened or read, or out of memory. */
char *app_read_all(const char *path, size_t *len);

/* Resolves a body argument: an existing path is used as is; a bare name such
 * as "lower_body" is looked up in $MOCAP_MODELS, then ../share/mocap/models
 * next to the running executable (/proc/self/exe: a relocated install), the
 * source tree's models/ and the configured prefix's share/mocap/models.
 * Returns a static buffer. */
const char *app_model_path(const char *name_or_path);

/* Loads a body, printing the error; returns NULL on failure. */
mocap_body *app_load_body(const char *name_or_path);
/* Loads a body (as app_load_body) and then a recording for it, printing the
 * error; returns APP_EXIT_OK, or APP_EXIT_INPUT with *body and *rec NULL. */
int app_load_body_recording(const char *body_arg, const char *rec_arg, mocap_body **body, mocap_recording **rec);

/* The getopt_long loop of every subcommand handles these in the same way. */
#define APP_COMMON_LONGOPTS \
  {"help", no_argument, 0, 'h'}, {"quiet", no_argument, 0, 'q'}, {"verbose", no_argument, 0, 'v'}

/* s as the body of a JSON string (quotes, backslashes and control characters
 * escaped) in buf; returns buf (truncated to cap). */
const char *app_json_escape(const char *s, char *buf, size_t cap);

/* An output file written under a temporary name and renamed into place on
 * commit, so nobody sees half of it (the library's tables do the same). */
typedef struct app_file {
  FILE *fp;
  char path[4096], tmp[4200];
} app_file;
int app_file_open(app_file *f, const char *path, mocap_error *err);
/* Checks for write errors, closes and renames; removes the temporary file on
 * any failure. */
int app_file_commit(app_file *f, mocap_error *err);

/* All-or-nothing outputs (docs/hardening.md). A command writes into
 * <final>.tmp-<pid>/ and moves the result into place at the end:
 *  - a folder (solve, evaluate): the new folder replaces the old one in one
 *    atomic exchange (renameat2 RENAME_EXCHANGE), so the folder named
 *    <final> is at every moment the old complete one or the new complete
 *    one; regular files in the old folder that the command does not write
 *    (a user's notes) are kept, by hard links made before the exchange;
 *  - files (calibrate, export): each is written as tmp/<its file name> and
 *    renamed onto its final path in the order given, the last one being the
 *    one that says the job is done (the body file of calibrate).
 * app_output_begin cleans up after killed runs (the <final>.tmp-<pid>
 * folders of processes that are gone; the old folder kept aside by a
 * fallback rename), creates the parent folders and the temporary folder, so
 * that an unwritable --out fails before any work. */
typedef struct app_output {
  int is_dir;
  char final[4096];   /* the folder, or (files) the first file's path */
  char tmp[4200];     /* <final>.tmp-<pid> */
} app_output;
/* dir: the output folder. */
int app_output_begin_dir(app_output *o, const char *dir, mocap_error *err);
/* file: one of the output files (the temporary folder is named after it). */
int app_output_begin_files(app_output *o, const char *file, mocap_error *err);
/* Where to write the output of that name (a file name, or for files mode
 * the final path, whose file name is used) inside the temporary folder. */
const char *app_output_path(const app_output *o, const char *name, char *buf, size_t cap);
/* Folder mode: moves the temporary folder into place; finals are the names
 * of every file the command may write (an old file of one of those names is
 * not kept when this run did not write it: a body.json of an older
 * self-calibrating solve does not stay beside a new result). Files mode:
 * renames tmp/<file name of finals[i]> onto finals[i] for i = 0..n-1. Then
 * removes what is left of the temporary folder. */
int app_output_commit(app_output *o, const char *const *finals, size_t n, mocap_error *err);
/* Removes the temporary folder and everything in it (after a failure); the
 * old outputs are untouched. */
void app_output_abort(app_output *o);
/* rm -rf; 0 if the path is gone afterwards. */
int app_remove_tree(const char *path);
/* Puts the folder src in place of dst in one step (dst may not exist; an
 * existing dst ends up at src, for the caller to remove). */
int app_dir_exchange(const char *src, const char *dst, mocap_error *err);

/* Loads a --noise file into eo (NULL or "mtw": the defaults) and validates
 * the estimator options; returns 0, APP_EXIT_INPUT or APP_EXIT_USAGE with the
 * error printed. */
int app_estimator_options(mocap_estimator_options *eo, const char *noise_arg, const char *cmd);

/* The switch cases every subcommand's getopt_long loop shares: --help,
 * -q, -v, a missing value, an unknown option. */
#define APP_COMMON_CASES(cmd, help_fn)                                                  \
  case 'h':                                                                           \
    help_fn();                                                                        \
    return APP_EXIT_OK;                                                               \
  case 'q':                                                                           \
    app_verbosity = 0;                                                                \
    break;                                                                            \
  case 'v':                                                                           \
    app_verbosity = 2;                                                                \
    break;                                                                            \
  case ':':                                                                           \
    return app_usage(cmd, "option '%s' needs a value", argv[optind - 1]);             \
  default:                                                                            \
    return app_usage(cmd, "unknown option '%s'", argv[optind - 1]);

#endif
