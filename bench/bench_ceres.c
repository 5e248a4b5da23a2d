/* bench_ceres.c: wall time of gn, ceres-al and ceres-penalty on simulated
 * walks, the ratio to gn, and where Ceres spends its time: its linear solver
 * versus evaluating our cost callbacks (residuals, and residuals with
 * Jacobians), from Ceres's Summary (docs/ceres.md).
 *
 *   bench_ceres [--case paper|walk37|all] [--threads N] [--imu-rate HZ]
 *
 * "paper": lower body (7 sensors), 10 s, optimisation at 10 Hz (Kok et al.
 * 2014, sec. 6); "walk37": 37 s walk at 30 Hz. MTw-class noise, seed 1, IMU
 * at 60 Hz. Each solver gets a fresh estimator (the same initial point); the
 * estimator's construction is not timed. One run per cell: the Ceres solves
 * take long enough that the spread is small next to the ratios. */
#define _POSIX_C_SOURCE 200809L
#include <mocap/mocap.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static double now_s(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static double g_imu_rate = 60.0;
static int g_threads = 1;

static int run_case(const char *name, double duration, double rate) {
  char path[4096];
  snprintf(path, sizeof path, "%s/models/lower_body.json", MOCAP_SOURCE_DIR);
  mocap_body *body = NULL;
  mocap_error err;
  mocap_error_clear(&err);
  if (mocap_body_load(path, &body, &err)) {
    fprintf(stderr, "bench_ceres: %s\n", err.msg);
    return 1;
  }
  mocap_sim_options so = mocap_sim_options_default();
  so.motion = MOCAP_SIM_WALK;
  so.duration_s = duration;
  so.imu_rate_hz = g_imu_rate;
  so.noise = MOCAP_SIM_NOISE_MTW;
  so.seed = 1;
  mocap_sim_result *sim = NULL;
  if (mocap_sim_run(body, &so, &sim, &err)) {
    fprintf(stderr, "bench_ceres: %s\n", err.msg);
    mocap_body_destroy(&body);
    return 1;
  }
  double gn_wall = 0;
  const char *names[3] = {"gn", "ceres-al", "ceres-penalty"};
  for (int which = 0; which < 3; ++which) {
    mocap_estimator_options eo = mocap_estimator_options_default();
    eo.rate_hz = rate;
    mocap_estimator *e = NULL;
    if (mocap_estimator_create(body, sim->rec, &eo, &e, &err)) {
      fprintf(stderr, "bench_ceres: %s\n", err.msg);
      break;
    }
    double wall, cost, viol, lin = NAN, cb = NAN;
    int it, outer, conv;
    const double t0 = now_s();
    if (which == 0) {
      mocap_gn_options go = mocap_gn_options_default();
      mocap_gn_summary s;
      mocap_gn_solve(mocap_estimator_problem(e), &go, &s, &err);
      wall = now_s() - t0;
      it = s.iterations;
      outer = 1;
      conv = s.converged;
      cost = s.final_cost;
      viol = s.max_violation;
      lin = s.time_linear_s;
      cb = s.time_evaluate_s; /* gn: evaluation and assembly together */
      gn_wall = wall;
    } else {
      mocap_ceres_options co = mocap_ceres_options_default();
      co.constraints = which == 1 ? MOCAP_CERES_AL : MOCAP_CERES_PENALTY;
      co.threads = g_threads;
      mocap_ceres_summary s;
      mocap_ceres_solve(mocap_estimator_problem(e), &co, &s, &err);
      wall = now_s() - t0;
      it = s.iterations;
      outer = s.outer_iterations;
      conv = s.converged;
      cost = s.final_cost;
      viol = s.max_violation;
      lin = s.time_linear_s;
      cb = s.time_residual_s + s.time_jacobian_s;
    }
    printf("%-7s %6zu %-14s %4s %9.3f %8.1f %6d %5d %10.3f %10.3f %13.6g %10.2e\n", name,
           mocap_problem_num_variables(mocap_estimator_problem(e)), names[which], conv ? "yes" : "no", wall,
           wall / gn_wall, it, outer, lin, cb, cost, viol);
    fflush(stdout);
    mocap_estimator_destroy(&e);
  }
  mocap_sim_destroy(&sim);
  mocap_body_destroy(&body);
  return 0;
}

int main(int argc, char **argv) {
  const char *which = "all";
  for (int i = 1; i < argc; ++i) {
    if (!strcmp(argv[i], "--case") && i + 1 < argc) which = argv[++i];
    else if (!strcmp(argv[i], "--threads") && i + 1 < argc) g_threads = atoi(argv[++i]);
    else if (!strcmp(argv[i], "--imu-rate") && i + 1 < argc) g_imu_rate = atof(argv[++i]);
    else {
      fprintf(stderr, "usage: bench_ceres [--case paper|walk37|all] [--threads N] [--imu-rate HZ]\n");
      return 2;
    }
  }
  if (g_threads < 1 || !(g_imu_rate > 0)) {
    fprintf(stderr, "bench_ceres: --threads must be >= 1 and --imu-rate > 0\n");
    return 2;
  }
  printf("Ceres %s, %d thread(s), IMU %g Hz; times in s; 'linear' is the linear solver, 'callbacks' the\n"
         "evaluation of our terms (gn: evaluation + assembly of its KKT system)\n",
         mocap_ceres_version(), g_threads, g_imu_rate);
  printf("%-7s %6s %-14s %4s %9s %8s %6s %5s %10s %10s %13s %10s\n", "case", "vars", "solver", "conv", "wall_s",
         "x_gn", "iters", "outer", "linear_s", "callbacks_s", "final_cost", "max|c|_m");
  int rc = 0;
  if (!strcmp(which, "paper") || !strcmp(which, "all")) rc |= run_case("paper", 10.0, 10.0);
  if (!strcmp(which, "walk37") || !strcmp(which, "all")) rc |= run_case("walk37", 37.0, 30.0);
  return rc;
}
