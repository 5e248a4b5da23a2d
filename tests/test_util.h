/* test_util.h: helpers shared by the Check suites. */
#ifndef MOCAP_TEST_UTIL_H
#define MOCAP_TEST_UTIL_H

#include <check.h>
#include <stddef.h>
#include <mocap/estimator.h>
#include <mocap/sim.h>
#include <stdint.h>

#include "mocap/preint.h"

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
/* Honest skips: a test that cannot run (its data are absent) calls
 * tu_skip("why") and returns. The suite then exits with TU_SKIP (CTest's
 * SKIP_RETURN_CODE) instead of passing, unless a test failed. Tests that
 * need ../shared sit in a test case tagged TU_SHARED_TAG, which CTest runs
 * as a test of its own (<module>_shared), so that the others still count. */
#define TU_SKIP 77
#define TU_SHARED_TAG "shared"
void tu_skip(const char *fmt, ...) __attribute__((format(printf, 1, 2)));
/* Runs the mocap command with printf-style arguments (after "mocap ");
 * returns its exit status and its stderr in *err_out (if non-NULL). */
int tu_run_app(char **err_out, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
/* The error contract of the apps: exactly one line on stderr, starting
 * "mocap", containing needle (if non-NULL). */
void tu_assert_one_line_error(const char *err, const char *needle);
/* Runs the mocap app with the arguments fmt, which must exit with rc_want;
 * with a needle, stderr must be one error line containing it. */
void tu_app_expect(int rc_want, const char *needle, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
/* A new scratch folder holding `mocap simulate ARGS --out DIR/sim -q`
 * (which must succeed); tu_rm_tree removes such a folder and frees its name. */
char *tu_sim_dir(const char *simulate_args);
void tu_rm_tree(char *dir);
/* An estimator on a simulated walk of the source tree's model (e.g.
 * "models/lower_body.json"): duration s, IMU rate and optimisation rate in Hz,
 * MTw noise with the given seed. Fails the test on any error. */
/* The simulator on body: motion, duration (s), IMU rate (Hz), noise and seed,
 * the rest the defaults; must succeed. */
mocap_sim_result *tu_sim_run(const mocap_body *body, mocap_sim_motion motion, double duration, double imu_rate,
                             mocap_sim_noise noise, uint64_t seed);
mocap_estimator *tu_sim_estimator(const char *model, double duration, double imu_rate, double opt_rate, unsigned seed);
/* The same with the estimator's options given. */
mocap_estimator *tu_sim_estimator_with(const char *model, double duration, double imu_rate,
                                       const mocap_estimator_options *eo, unsigned seed);
/* Runs a suite with CK_NORMAL output and returns the process exit status:
 * EXIT_SUCCESS, EXIT_FAILURE, or TU_SKIP when a test was skipped and none
 * failed. */
int tu_run_suite(Suite *s);

/* A two-segment body JSON (pelvis and right upper leg, one ball joint
 * r_hip, sensors pelvis_imu and r_upper_leg_imu), for the import tests. */
extern const char *const tu_two_body_json;

/* ---- the analytic IMU trajectory (test_preint.c, test_deltas.c) ----------
 * q^{LS}(t) = Exp(phi(t)) with phi a vector of sinusoids (rates up to
 * ~5 rad/s per axis, like a swinging leg), p^L(t) sinusoids plus a constant
 * velocity. The IMU signals follow exactly:
 *   omega^S = Jr(phi) phi'      (= 2 vec(q^c (x) q'))
 *   f^S     = R(q)^T (p'' - g), g = [0, 0, TU_TRAJ_G_Z] m/s^2. */
#define TU_TRAJ_G_Z (-9.81)
/* Orientation q^{LS}(t), [w,x,y,z]. */
void tu_traj_q(double t, double q[4]);
/* Position p^L(t) (m) and its first two derivatives v, a. */
void tu_traj_p(double t, double p[3], double v[3], double a[3]);
/* The ideal gyroscope (rad/s) and accelerometer (m/s^2) at t, sensor frame. */
void tu_traj_imu(double t, double gyr[3], double acc[3]);
/* Samples t_k = k / f for k = 0..n-1, malloc'd [n][3] (asserted non-NULL). */
void tu_traj_samples(double f, size_t n, double **gyr, double **acc);
/* mocap_preint_options_default() with the two rates (Hz) set. */
mocap_preint_options tu_preint_options(double f_imu, double f_opt);

#endif
