/* solver_options.c: the solver options of `mocap solve` and `mocap compare`
 * (solver_options.h): one parser, the table of which solver each option
 * applies to, and --rate auto. */
#include "solver_options.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

double app_rate_auto(double imu_hz, int *k_out) {
  if (!(isfinite(imu_hz) && imu_hz > 0)) return 0;
  /* imu_hz / k falls with k, so the closest is at floor or ceil of
   * imu_hz / target (at least 1). */
  double q = imu_hz / APP_RATE_AUTO_TARGET_HZ;
  double k0 = fmax(1.0, floor(q)), k1 = fmax(1.0, ceil(q));
  double d0 = fabs(imu_hz / k0 - APP_RATE_AUTO_TARGET_HZ), d1 = fabs(imu_hz / k1 - APP_RATE_AUTO_TARGET_HZ);
  /* A tie (within rounding) goes to the higher rate, k0. */
  double k = d1 < d0 - 1e-9 * APP_RATE_AUTO_TARGET_HZ ? k1 : k0;
  if (k_out) *k_out = (int)k;
  return imu_hz / k;
}

/* Per option (index opt - APP_OPT_RATE): its name and the solvers it
 * applies to. */
static const struct {
  const char *name;
  int applies;
  const char *why;
} scope[APP_OPT_END - APP_OPT_RATE] = {
    {"--rate", APP_FOR_ALL, ""},
    {"--threads", APP_FOR_ALL, ""},
    {"--max-iterations", APP_FOR_ALL, ""},
    {"--constraint-tol", APP_FOR_GN | APP_FOR_CERES_AL, "ceres-penalty has no constraint tolerance (its violation is reported)"},
    {"--linear-solver", APP_FOR_GN, "it chooses the gn's back end"},
    {"--step-tol", APP_FOR_GN, "the Ceres solvers take --ceres-parameter-tol"},
    {"--cost-tol", APP_FOR_GN, "the Ceres solvers take --ceres-function-tol"},
    {"--function-tol", APP_FOR_GN, "the Ceres solvers take --ceres-function-tol"},
    {"--damping", APP_FOR_GN, "Ceres chooses its own trust region"},
    {"--no-curvature", APP_FOR_GN, "it changes the gn's Newton matrix"},
    {"--ceres-function-tol", APP_FOR_CERES, "gn takes --function-tol and --cost-tol"},
    {"--ceres-gradient-tol", APP_FOR_CERES, "gn has no gradient tolerance"},
    {"--ceres-parameter-tol", APP_FOR_CERES, "gn takes --step-tol"},
};

void app_solver_options_help(void) {
  printf(
      "  --rate HZ|auto       optimisation rate; it must divide the IMU rate. auto (default): the\n"
      "                       divisor of the IMU rate closest to %g Hz, the higher of two as close\n"
      "  --threads N          threads: gn's factorisation (default: the cores; docs/solver.md)\n"
      "                       and the Ceres solvers' (default %d)\n"
      "  --max-iterations N   (default %d; ceres-*: 4 N per Ceres solve)\n"
      "  --constraint-tol X   the joint gaps must end below X m (gn, ceres-al; default %g)\n"
      "gn only (refused with ceres-*):\n"
      "  --linear-solver L    auto | riccati | cholmod (default auto)\n"
      "  --step-tol X         stop when the last step's largest component is below X (default %g)\n"
      "  --cost-tol X         ... or the cost changed by less than X relative (default %g)\n"
      "  --function-tol X     ... or a full step's decrease and the estimated rest are below X\n"
      "                       relative (default %g; 0 switches it off)\n"
      "  --damping MU         Levenberg damping of the Gauss-Newton matrix (default %g)\n"
      "  --no-curvature       plain Gauss-Newton: leave out the joint constraints' curvature\n"
      "Ceres only (refused with gn; Ceres's Solver::Options, docs/ceres.md):\n"
      "  --ceres-function-tol X   function_tolerance: stop when |cost change| / cost < X (default %g)\n"
      "  --ceres-gradient-tol X   gradient_tolerance: ... or max |gradient| < X (default %g)\n"
      "  --ceres-parameter-tol X  parameter_tolerance: ... or |dx| < X (|x| + X) (default %g)\n",
      APP_RATE_AUTO_TARGET_HZ, MOCAP_CERES_DEFAULT_THREADS, MOCAP_GN_DEFAULT_MAX_ITERATIONS,
      MOCAP_GN_DEFAULT_CONSTRAINT_TOL, MOCAP_GN_DEFAULT_STEP_TOL, MOCAP_GN_DEFAULT_REL_COST_TOL,
      MOCAP_GN_DEFAULT_FUNCTION_TOL, MOCAP_GN_DEFAULT_DAMPING, MOCAP_CERES_DEFAULT_FUNCTION_TOL,
      MOCAP_CERES_DEFAULT_GRADIENT_TOL, MOCAP_CERES_DEFAULT_PARAMETER_TOL);
}

int app_solver_mask(const char *name) {
  if (!strcmp(name, "gn")) return APP_FOR_GN;
  if (!strcmp(name, "ceres-al")) return APP_FOR_CERES_AL;
  if (!strcmp(name, "ceres-penalty")) return APP_FOR_CERES_PENALTY;
  return 0;
}

/* A tolerance: a finite number >= 0 (0 switches the test off). */
static int parse_tol(const char *cmd, const char *opt, const char *arg, double *out) {
  double v;
  if (app_parse_double(arg, &v) || v < 0) return app_usage(cmd, "%s: expected a number >= 0, got '%s'", opt, arg);
  *out = v;
  return APP_EXIT_OK;
}

int app_solver_option(const char *cmd, int c, const char *arg, app_solve_settings *s, app_solver_flags *f) {
  if (c < APP_OPT_RATE || c >= APP_OPT_END) return -1;
  f->seen |= 1u << (c - APP_OPT_RATE);
  const char *name = scope[c - APP_OPT_RATE].name;
  unsigned long long u;
  switch (c) {
    case APP_OPT_RATE:
      if (!strcmp(arg, "auto")) {
        s->rate_auto = 1;
        return APP_EXIT_OK;
      }
      s->rate_auto = 0;
      if (app_parse_double(arg, &s->eo.rate_hz) || !(s->eo.rate_hz > 0))
        return app_usage(cmd, "%s: expected a rate in Hz > 0 or auto, got '%s'", name, arg);
      return APP_EXIT_OK;
    case APP_OPT_THREADS:
      if (app_parse_u64(arg, &u) || u < 1 || u > 1024)
        return app_usage(cmd, "%s: expected a whole number >= 1, got '%s'", name, arg);
      s->co.threads = s->go.threads = (int)u;
      return APP_EXIT_OK;
    case APP_OPT_MAX_ITERATIONS:
      if (app_parse_u64(arg, &u) || u < 1 || u > 100000)
        return app_usage(cmd, "%s: expected a whole number >= 1, got '%s'", name, arg);
      s->go.max_iterations = (int)u;
      return APP_EXIT_OK;
    case APP_OPT_CONSTRAINT_TOL: return app_parse_positive(cmd, name, "a number", arg, &s->go.constraint_tol);
    case APP_OPT_LINEAR_SOLVER:
      if (!strcmp(arg, "auto")) s->go.linear_solver = MOCAP_GN_AUTO;
      else if (!strcmp(arg, "riccati")) s->go.linear_solver = MOCAP_GN_RICCATI;
      else if (!strcmp(arg, "cholmod")) s->go.linear_solver = MOCAP_GN_CHOLMOD;
      else return app_usage(cmd, "%s: unknown '%s' (auto, riccati, cholmod)", name, arg);
      return APP_EXIT_OK;
    case APP_OPT_STEP_TOL: return app_parse_positive(cmd, name, "a number", arg, &s->go.step_tol);
    case APP_OPT_COST_TOL: return parse_tol(cmd, name, arg, &s->go.rel_cost_tol);
    case APP_OPT_FUNCTION_TOL: return parse_tol(cmd, name, arg, &s->go.function_tol);
    case APP_OPT_DAMPING: return parse_tol(cmd, name, arg, &s->go.damping);
    case APP_OPT_NO_CURVATURE: s->go.constraint_curvature = 0; return APP_EXIT_OK;
    case APP_OPT_CERES_FUNCTION_TOL: return parse_tol(cmd, name, arg, &s->co.function_tol);
    case APP_OPT_CERES_GRADIENT_TOL: return parse_tol(cmd, name, arg, &s->co.gradient_tol);
    case APP_OPT_CERES_PARAMETER_TOL: return parse_tol(cmd, name, arg, &s->co.parameter_tol);
    default: return -1;
  }
}

int app_solver_flags_check(const char *cmd, const app_solver_flags *f, int solvers) {
  for (int i = 0; i < APP_OPT_END - APP_OPT_RATE; ++i) {
    if (!(f->seen & (1u << i)) || (scope[i].applies & solvers)) continue;
    char names[64] = "";
    static const char *const solver_names[3] = {"gn", "ceres-al", "ceres-penalty"};
    for (int k = 0; k < 3; ++k)
      if (solvers & (1 << k))
        snprintf(names + strlen(names), sizeof names - strlen(names), "%s%s", names[0] ? ", " : "", solver_names[k]);
    return app_usage(cmd, "%s does not apply to %s: %s", scope[i].name, names, scope[i].why);
  }
  return APP_EXIT_OK;
}
