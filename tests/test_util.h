/* test_util.h: helpers shared by the Check suites. */
#ifndef MOCAP_TEST_UTIL_H
#define MOCAP_TEST_UTIL_H

#include <check.h>
#include <stddef.h>
#include <mocap/estimator.h>

/* A fresh empty temporary directory (under $TMPDIR or /tmp); path static per call
 * slot is not kept: the returned string is malloc'd. */
char *tu_mkdtemp(void);
/* dir + "/" + name, malloc'd. */
char *tu_path(const char *dir, const char *name);
/* Writes text to a file; returns 0 on success. */
int tu_write_file(const char *path, const char *text);
/* Reads a whole file (malloc'd, NUL-terminated) or NULL. */
char *tu_read_file(const char *path);
/* 1 if the path exists. */
int tu_exists(const char *path);
/* Runs a shell command; returns its exit status (or -1), and its stderr
 * (malloc'd, may be NULL) in *err_out if non-NULL. */
int tu_run(const char *cmd, char **err_out);
/* Path of a file in the source tree (malloc'd). */
char *tu_src(const char *rel);
/* The shared data folder if it exists, else NULL (the caller skips). */
const char *tu_shared_dir(void);
/* Runs the mocap command with printf-style arguments (after "mocap ");
 * returns its exit status and its stderr in *err_out (if non-NULL). */
int tu_run_app(char **err_out, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
/* The error contract of the apps: exactly one line on stderr, starting
 * "mocap", containing needle (if non-NULL). */
void tu_assert_one_line_error(const char *err, const char *needle);
/* An estimator on a simulated walk of the source tree's model (e.g.
 * "models/lower_body.json"): duration s, IMU rate and optimisation rate in Hz,
 * MTw noise with the given seed. Fails the test on any error. */
mocap_estimator *tu_sim_estimator(const char *model, double duration, double imu_rate, double opt_rate, unsigned seed);
/* Runs a suite with CK_NORMAL output and returns the process exit status. */
int tu_run_suite(Suite *s);

#endif
