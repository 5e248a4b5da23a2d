/* solver_options.h: the solver options `mocap solve` and `mocap compare`
 * share (docs/cli.md): their getopt_long entries, one parser, the rule that
 * an option that does not apply to the chosen solver is refused, and the
 * automatic solve rate (--rate auto). */
#ifndef MOCAP_APP_SOLVER_OPTIONS_H
#define MOCAP_APP_SOLVER_OPTIONS_H

#include <getopt.h>

#include "solve_job.h"

/* The target of --rate auto, Hz: the paper's optimisation rate. */
#define APP_RATE_AUTO_TARGET_HZ 30.0

/* The solve rate for an IMU rate: imu_hz / k for the whole k >= 1 whose rate
 * is closest to APP_RATE_AUTO_TARGET_HZ; of two equally close the higher
 * rate (the smaller k) wins. Returns the rate and sets *k (may be NULL);
 * 0 when imu_hz is not a finite rate > 0. */
double app_rate_auto(double imu_hz, int *k);

/* The solvers an option applies to (a mask). */
enum { APP_FOR_GN = 1, APP_FOR_CERES_AL = 2, APP_FOR_CERES_PENALTY = 4 };
#define APP_FOR_CERES (APP_FOR_CERES_AL | APP_FOR_CERES_PENALTY)
#define APP_FOR_ALL (APP_FOR_GN | APP_FOR_CERES)

/* The getopt_long values of the shared options (above the characters). */
enum {
  APP_OPT_RATE = 0x100,
  APP_OPT_THREADS,
  APP_OPT_MAX_ITERATIONS,
  APP_OPT_CONSTRAINT_TOL,
  APP_OPT_LINEAR_SOLVER,
  APP_OPT_STEP_TOL,
  APP_OPT_COST_TOL,
  APP_OPT_FUNCTION_TOL,
  APP_OPT_DAMPING,
  APP_OPT_NO_CURVATURE,
  APP_OPT_CERES_FUNCTION_TOL,
  APP_OPT_CERES_GRADIENT_TOL,
  APP_OPT_CERES_PARAMETER_TOL,
  APP_OPT_END, /* the shared solver options end here (the bits of app_solver_flags) */
  /* solve's output options (solve_outputs.h), after them so that no code is
   * used twice */
  APP_OPT_FRAME = APP_OPT_END,
  APP_OPT_REFERENCE
};

/* The getopt_long entries of the shared options (not --solver, whose form
 * differs between solve and compare). */
#define APP_SOLVER_LONGOPTS                                                                          \
  {"rate", required_argument, 0, APP_OPT_RATE}, {"threads", required_argument, 0, APP_OPT_THREADS},  \
      {"max-iterations", required_argument, 0, APP_OPT_MAX_ITERATIONS},                              \
      {"constraint-tol", required_argument, 0, APP_OPT_CONSTRAINT_TOL},                              \
      {"linear-solver", required_argument, 0, APP_OPT_LINEAR_SOLVER},                                \
      {"step-tol", required_argument, 0, APP_OPT_STEP_TOL},                                          \
      {"cost-tol", required_argument, 0, APP_OPT_COST_TOL},                                          \
      {"function-tol", required_argument, 0, APP_OPT_FUNCTION_TOL},                                  \
      {"damping", required_argument, 0, APP_OPT_DAMPING},                                            \
      {"no-curvature", no_argument, 0, APP_OPT_NO_CURVATURE},                                        \
      {"ceres-function-tol", required_argument, 0, APP_OPT_CERES_FUNCTION_TOL},                      \
      {"ceres-gradient-tol", required_argument, 0, APP_OPT_CERES_GRADIENT_TOL},                      \
      {"ceres-parameter-tol", required_argument, 0, APP_OPT_CERES_PARAMETER_TOL}

/* Prints the help lines of the shared options. */
void app_solver_options_help(void);

/* Which shared options the command line gave. */
typedef struct app_solver_flags {
  unsigned seen; /* bit (opt - APP_OPT_RATE) */
} app_solver_flags;

/* Parses the shared option c with its argument into *s and notes it in *f.
 * Returns APP_EXIT_OK, APP_EXIT_USAGE (the message printed), or -1 when c
 * is not one of them. */
int app_solver_option(const char *cmd, int c, const char *arg, app_solve_settings *s, app_solver_flags *f);

/* The mask of a solver name, 0 if unknown. */
int app_solver_mask(const char *name);

/* Refuses (one line, APP_EXIT_USAGE) an option given that applies to none
 * of the solvers in the mask; APP_EXIT_OK otherwise. */
int app_solver_flags_check(const char *cmd, const app_solver_flags *f, int solvers);

#endif
