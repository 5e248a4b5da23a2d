/* bench_accuracy.c: accuracy studies of the estimator on simulated walks
 * (docs/accuracy.md). Prints markdown tables on stdout and nothing else;
 * progress and errors go to stderr.
 *
 *   bench_accuracy [--case walk37|drift|ablation|all] [--seed N] [--long-s S]
 *
 * Every case simulates in memory (mocap_sim_run, models/lower_body.json, MTw
 * noise, IMU 120 Hz), builds the estimator at 30 Hz and solves it with
 * mocap_gn_solve (default options). The truth at optimisation step t is the
 * simulator's state at IMU sample t k, k = imu_rate / opt_rate.
 *
 *  walk37   37 s walk, seeds 1-3: convergence, joint gaps, RMSE / max error
 *           per joint angle, and the targets as PASS/FAIL lines.
 *  drift    300 s walk: RMSE over the first and last minute and per minute,
 *           estimate vs the gyroscope-only baseline.
 *  ablation full model vs no hinge vs no mean acceleration vs neither, on the
 *           37 s walk (seeds 1-3) and the 300 s walk: knee abduction/rotation,
 *           overall RMSE, and the segment inclination error: the angle between
 *           R_true^T z and R_est^T z, z = [0,0,1] in L (the "up" direction seen
 *           in the segment frame, insensitive to the unobservable heading).
 *
 * --seed N replaces the seed list (1, 2, 3 for walk37 and ablation; 1 for
 * drift and the long ablation) by N alone. --long-s S sets the length of the
 * long walk (default 300 s; whole minutes are used, the last minute is the
 * last whole one). A run that fails is a table row saying why, and the exit
 * status is then 1. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <mocap/mocap.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "bench_util.h"

#define IMU_RATE_HZ 120.0
#define OPT_RATE_HZ 30.0
#define WALK_S 37.0
#define LONG_S 300.0

/* --max-iterations: the cap of every solve. Long walks used to crawl along
 * the weakly determined heading-rate and position drift; with the
 * second-order correction and the function tolerance they converge within
 * the default (docs/accuracy.md). */
static int g_max_iter = MOCAP_GN_DEFAULT_MAX_ITERATIONS;
#define MINUTE_S 60.0
/* The targets. */
#define TARGET_GAP_M 1e-6
#define TARGET_KNEE_FLEX_RMSE_DEG 2.0
#define TARGET_MAX_ERR_DEG 4.0
#define TARGET_DRIFT_RATIO 1.3
#define MAX_SEEDS 3

static double now_s(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static mocap_body *g_body;

/* One simulated walk, solved once. */
typedef struct run {
  mocap_sim_result *sim;     /* shared with other runs of the same walk: not owned */
  mocap_estimator *e;
  mocap_gn_summary sum;
  mocap_table *est, *truth;  /* joint-angle tables at the optimisation steps */
  double t_setup, t_solve;
  size_t k;                  /* IMU samples per optimisation step */
  char msg[MOCAP_ERROR_MAX + 64]; /* why the run failed, for the tables */
} run;

static void run_free(run *r) {
  mocap_estimator_destroy(&r->e);
  mocap_table_destroy(&r->est);
  mocap_table_destroy(&r->truth);
}

static int simulate(double duration, unsigned seed, mocap_sim_result **sim, double *t_sim) {
  mocap_sim_options so = bench_walk_options(duration, IMU_RATE_HZ, seed);
  mocap_error err;
  double t0 = now_s();
  if (mocap_sim_run(g_body, &so, sim, &err)) {
    fprintf(stderr, "bench_accuracy: simulate: %s\n", err.msg);
    return 1;
  }
  *t_sim = now_s() - t0;
  return 0;
}

/* Builds and solves the estimator, and the estimate and truth angle tables. */
static int solve(mocap_sim_result *sim, int use_hinge, int use_mean_acc, run *r) {
  memset(r, 0, sizeof *r);
  r->sim = sim;
  mocap_error err;
  mocap_estimator_options eo = mocap_estimator_options_default();
  eo.rate_hz = OPT_RATE_HZ;
  eo.use_hinge = use_hinge;
  eo.use_mean_acc = use_mean_acc;
  double t0 = now_s();
  if (mocap_estimator_create(g_body, sim->rec, &eo, &r->e, &err)) {
    snprintf(r->msg, sizeof r->msg, "estimator: %s", err.msg);
    fprintf(stderr, "bench_accuracy: %s\n", r->msg);
    return 1;
  }
  double t1 = now_s();
  mocap_gn_options go = mocap_gn_options_default();
  go.max_iterations = g_max_iter;
  int st = mocap_gn_solve(mocap_estimator_problem(r->e), &go, &r->sum, &err);
  double t2 = now_s();
  r->t_setup = t1 - t0;
  r->t_solve = t2 - t1;
  /* A solve that did not converge still leaves an estimate worth measuring. */
  if (st != MOCAP_OK && st != MOCAP_NOT_CONVERGED) {
    snprintf(r->msg, sizeof r->msg, "%s (%s, after %.1f s)", err.msg, mocap_status_string(st), r->t_solve);
    fprintf(stderr, "bench_accuracy: %s\n", r->msg);
    return 1;
  }
  if (mocap_estimator_joint_angles(r->e, &r->est)) {
    fprintf(stderr, "bench_accuracy: estimate angles failed\n");
    return 1;
  }
  size_t N = mocap_estimator_num_steps(r->e);
  double T = mocap_estimator_step(r->e);
  r->k = (size_t)lround(IMU_RATE_HZ * T);
  if ((N - 1) * r->k >= sim->n_samples) {
    fprintf(stderr, "bench_accuracy: %zu steps of %zu samples exceed the %zu samples\n", N, r->k, sim->n_samples);
    return 1;
  }
  double *times = malloc(N * sizeof *times);
  double *quat = malloc(N * sim->n_segments * 4 * sizeof *quat);
  if (!times || !quat) {
    free(times), free(quat);
    return 1;
  }
  for (size_t t = 0; t < N; ++t) {
    times[t] = sim->time[t * r->k];
    memcpy(quat + t * sim->n_segments * 4, sim->seg_quat + t * r->k * sim->n_segments * 4,
           sim->n_segments * 4 * sizeof *quat);
  }
  st = mocap_angles_table(g_body, N, times, quat, &r->truth);
  free(times), free(quat);
  if (st) {
    fprintf(stderr, "bench_accuracy: truth angles failed\n");
    return 1;
  }
  return 0;
}

static mocap_compare_result *compare(const mocap_table *est, const mocap_table *ref, double from, double to) {
  mocap_compare_result *c = NULL;
  mocap_error err;
  if (mocap_compare_angles(est, ref, from, to, &c, &err)) {
    fprintf(stderr, "bench_accuracy: compare: %s\n", err.msg);
    return NULL;
  }
  /* Every estimate step has its truth sample; anything else is a time-base bug. */
  if (c->n_exact != c->n_rows)
    fprintf(stderr, "bench_accuracy: warning: %zu of %zu rows matched by interpolation\n", c->n_rows - c->n_exact,
            c->n_rows);
  return c;
}

/* RMSE pooled over the columns whose joint contains `joint` (NULL: all) and
 * whose angle is `angle` (NULL: all). */
static double pooled_rmse(const mocap_compare_result *c, const char *joint, const char *angle) {
  double s = 0;
  size_t n = 0;
  for (size_t i = 0; i < c->n_columns; ++i) {
    if (joint && !strstr(c->joint[i], joint)) continue;
    if (angle && strcmp(c->angle[i], angle)) continue;
    s += c->rmse_deg[i] * c->rmse_deg[i] * (double)c->n[i];
    n += c->n[i];
  }
  return n ? sqrt(s / (double)n) : NAN;
}

/* Half-open window [from, to) of step times: compare.h takes a closed one. */
static double window_end(double to) { return to - 0.5 / OPT_RATE_HZ; }

/* Inclination error per segment: sum of squared angles (deg^2), max, count. */
typedef struct incl {
  double ss[16], mx[16];
  size_t n[16];
} incl;

static void inclination(const run *r, incl *acc) {
  const double z[3] = {0, 0, 1};
  size_t N = mocap_estimator_num_steps(r->e), nseg = r->sim->n_segments;
  for (size_t t = 0; t < N; ++t)
    for (size_t j = 0; j < nseg && j < 16; ++j) {
      double ut[3], ue[3];
      mocap_quat_rotate_inv(r->sim->seg_quat + (t * r->k * nseg + j) * 4, z, ut);
      mocap_quat_rotate_inv(mocap_estimator_segment_quat(r->e, t, j), z, ue);
      double cx = ut[1] * ue[2] - ut[2] * ue[1], cy = ut[2] * ue[0] - ut[0] * ue[2], cz = ut[0] * ue[1] - ut[1] * ue[0];
      /* atan2 keeps precision at small angles where acos does not. */
      double a = MOCAP_RAD2DEG * atan2(sqrt(cx * cx + cy * cy + cz * cz), ut[0] * ue[0] + ut[1] * ue[1] + ut[2] * ue[2]);
      acc->ss[j] += a * a;
      if (a > acc->mx[j]) acc->mx[j] = a;
      acc->n[j]++;
    }
}

static void incl_total(const incl *a, size_t nseg, double *rmse, double *mx) {
  double s = 0, m = 0;
  size_t n = 0;
  for (size_t j = 0; j < nseg; ++j) {
    s += a->ss[j];
    n += a->n[j];
    if (a->mx[j] > m) m = a->mx[j];
  }
  *rmse = n ? sqrt(s / (double)n) : NAN;
  *mx = m;
}

static const char *yes(int b) { return b ? "yes" : "**no**"; }
static const char *pf(int b) { return b ? "PASS" : "FAIL"; }

/* ---- walk37 ---------------------------------------------------------- */

static int case_walk37(const unsigned *seeds, int ns) {
  run r[MAX_SEEDS];
  mocap_sim_result *sim[MAX_SEEDS] = {0};
  mocap_compare_result *c[MAX_SEEDS] = {0};
  double tsim[MAX_SEEDS] = {0};
  int ok[MAX_SEEDS] = {0}, n_ok = 0, first = -1;
  memset(r, 0, sizeof r);
  for (int i = 0; i < ns; ++i) {
    fprintf(stderr, "walk37: seed %u\n", seeds[i]);
    if (simulate(WALK_S, seeds[i], &sim[i], &tsim[i])) {
      snprintf(r[i].msg, sizeof r[i].msg, "simulation failed");
      continue;
    }
    ok[i] = !solve(sim[i], 1, 1, &r[i]) && (c[i] = compare(r[i].est, r[i].truth, -INFINITY, INFINITY));
    if (ok[i] && first < 0) first = i;
    n_ok += ok[i];
  }
  printf("### walk37: %.0f s walk, IMU %.0f Hz, optimisation %.0f Hz, MTw noise\n\n", WALK_S, IMU_RATE_HZ, OPT_RATE_HZ);
  printf("| seed | steps | converged | iterations | max joint gap m | final cost | sim s | setup s | solve s |\n");
  printf("|---|---|---|---|---|---|---|---|---|\n");
  for (int i = 0; i < ns; ++i) {
    if (ok[i])
      printf("| %u | %zu | %s | %d | %.2e | %.6g | %.2f | %.2f | %.2f |\n", seeds[i], mocap_estimator_num_steps(r[i].e),
             yes(r[i].sum.converged), r[i].sum.iterations, r[i].sum.max_violation, r[i].sum.final_cost, tsim[i],
             r[i].t_setup, r[i].t_solve);
    else
      printf("| %u | | **failed**: %s | | | | %.2f | %.2f | %.2f |\n", seeds[i], r[i].msg, tsim[i], r[i].t_setup,
             r[i].t_solve);
  }
  if (n_ok) {
    printf("\nJoint-angle error vs truth (deg), every optimisation step:\n\n| joint | angle |");
    for (int i = 0; i < ns; ++i)
      if (ok[i]) printf(" RMSE s%u | max s%u |", seeds[i], seeds[i]);
    printf("\n|---|---|");
    for (int i = 0; i < ns; ++i)
      if (ok[i]) printf("---|---|");
    printf("\n");
    for (size_t j = 0; j < c[first]->n_columns; ++j) {
      printf("| %s | %s |", c[first]->joint[j], c[first]->angle[j]);
      for (int i = 0; i < ns; ++i)
        if (ok[i]) printf(" %.2f | %.2f |", c[i]->rmse_deg[j], c[i]->max_deg[j]);
      printf("\n");
    }
    printf("| all | all |");
    for (int i = 0; i < ns; ++i)
      if (ok[i]) printf(" %.2f | %.2f |", pooled_rmse(c[i], NULL, NULL), c[i]->worst_max_deg);
    printf("\n");
  }
  printf("\nTargets:\n\n");
  for (int i = 0; i < ns; ++i) {
    if (!ok[i]) {
      printf("- seed %u: FAIL no estimate (%s)\n", seeds[i], r[i].msg);
      continue;
    }
    const mocap_compare_result *ci = c[i];
    int conv = r[i].sum.converged, gap = r[i].sum.max_violation <= TARGET_GAP_M;
    double kf = 0;
    for (size_t j = 0; j < ci->n_columns; ++j)
      if (strstr(ci->joint[j], "knee") && !strcmp(ci->angle[j], "flexion") && ci->rmse_deg[j] > kf) kf = ci->rmse_deg[j];
    int wm = ci->worst_max_column;
    printf("- seed %u: %s converged (%d iterations)\n", seeds[i], pf(conv), r[i].sum.iterations);
    printf("- seed %u: %s joint gaps %.2e m <= %g m\n", seeds[i], pf(gap), r[i].sum.max_violation, TARGET_GAP_M);
    printf("- seed %u: %s knee flexion RMSE (worse knee) %.2f deg <= %g deg\n", seeds[i],
           pf(kf <= TARGET_KNEE_FLEX_RMSE_DEG), kf, TARGET_KNEE_FLEX_RMSE_DEG);
    printf("- seed %u: %s every angle's max error: worst %.2f deg (%s.%s) <= %g deg\n", seeds[i],
           pf(ci->worst_max_deg <= TARGET_MAX_ERR_DEG), ci->worst_max_deg, ci->joint[wm], ci->angle[wm],
           TARGET_MAX_ERR_DEG);
  }
  printf("\n");
  fflush(stdout);
  for (int i = 0; i < ns; ++i) {
    run_free(&r[i]);
    mocap_compare_result_destroy(&c[i]);
    mocap_sim_destroy(&sim[i]);
  }
  return n_ok != ns;
}

/* ---- drift ----------------------------------------------------------- */

#define MAX_MINUTES 60

static int case_drift(double duration, unsigned seed) {
  mocap_sim_result *sim = NULL;
  run r;
  memset(&r, 0, sizeof r);
  mocap_table *base = NULL;
  double tsim = 0;
  int n_min = (int)floor(duration / MINUTE_S + 1e-9);
  if (n_min > MAX_MINUTES) n_min = MAX_MINUTES;
  printf("### drift: %.0f s walk, seed %u\n\n", duration, seed);
  fprintf(stderr, "drift: seed %u, %.0f s\n", seed, duration);
  if (n_min < 2) {
    printf("**not run**: the drift study needs at least two minutes (got %.0f s)\n\n", duration);
    return 1;
  }
  int bad = simulate(duration, seed, &sim, &tsim);
  if (bad) snprintf(r.msg, sizeof r.msg, "simulation failed");
  else bad = solve(sim, 1, 1, &r);
  printf("| seed | steps | converged | iterations | max joint gap m | sim s | setup s | solve s |\n");
  printf("|---|---|---|---|---|---|---|---|\n");
  if (bad) {
    printf("| %u | | **failed**: %s | | | %.2f | %.2f | %.2f |\n\n", seed, r.msg, tsim, r.t_setup, r.t_solve);
    printf("Targets:\n\n- FAIL no estimate of the %.0f s walk (%s)\n\n", duration, r.msg);
  } else {
    printf("| %u | %zu | %s | %d | %.2e | %.2f | %.2f | %.2f |\n\n", seed, mocap_estimator_num_steps(r.e),
           yes(r.sum.converged), r.sum.iterations, r.sum.max_violation, tsim, r.t_setup, r.t_solve);
    if (mocap_estimator_gyro_baseline(r.e, &base)) bad = 1;
  }
  double est_all[MAX_MINUTES], est_kf[MAX_MINUTES], base_all[MAX_MINUTES], base_kf[MAX_MINUTES];
  for (int m = 0; m < n_min && !bad; ++m) {
    mocap_compare_result *ce = compare(r.est, r.truth, m * MINUTE_S, window_end((m + 1) * MINUTE_S));
    mocap_compare_result *cb = compare(base, r.truth, m * MINUTE_S, window_end((m + 1) * MINUTE_S));
    if (!ce || !cb) bad = 1;
    else {
      est_all[m] = pooled_rmse(ce, NULL, NULL);
      est_kf[m] = pooled_rmse(ce, "knee", "flexion");
      base_all[m] = pooled_rmse(cb, NULL, NULL);
      base_kf[m] = pooled_rmse(cb, "knee", "flexion");
    }
    mocap_compare_result_destroy(&ce);
    mocap_compare_result_destroy(&cb);
  }
  if (!bad) {
    int L = n_min - 1;
    printf("Joint-angle RMSE (deg) pooled over all joints and angles, and over both knee flexions:\n\n");
    printf("| method | angles | first minute [0, 60) s | last minute [%.0f, %.0f) s | ratio last/first |\n",
           L * MINUTE_S, n_min * MINUTE_S);
    printf("|---|---|---|---|---|\n");
    printf("| estimate | all | %.2f | %.2f | %.2f |\n", est_all[0], est_all[L], est_all[L] / est_all[0]);
    printf("| estimate | knee flexion | %.2f | %.2f | %.2f |\n", est_kf[0], est_kf[L], est_kf[L] / est_kf[0]);
    printf("| gyro-only baseline | all | %.2f | %.2f | %.2f |\n", base_all[0], base_all[L], base_all[L] / base_all[0]);
    printf("| gyro-only baseline | knee flexion | %.2f | %.2f | %.2f |\n", base_kf[0], base_kf[L],
           base_kf[L] / base_kf[0]);
    printf("\nRMSE per minute (deg):\n\n");
    printf("| minute | window s | estimate all | estimate knee flexion | baseline all | baseline knee flexion |\n");
    printf("|---|---|---|---|---|---|\n");
    for (int m = 0; m < n_min; ++m)
      printf("| %d | [%.0f, %.0f) | %.2f | %.2f | %.2f | %.2f |\n", m + 1, m * MINUTE_S, (m + 1) * MINUTE_S, est_all[m],
             est_kf[m], base_all[m], base_kf[m]);
    printf("\nTargets:\n\n");
    printf("- %s estimate ratio last/first minute (all angles) %.2f <= %g\n",
           pf(est_all[L] / est_all[0] <= TARGET_DRIFT_RATIO), est_all[L] / est_all[0], TARGET_DRIFT_RATIO);
    printf("- %s estimate ratio last/first minute (knee flexion) %.2f <= %g\n",
           pf(est_kf[L] / est_kf[0] <= TARGET_DRIFT_RATIO), est_kf[L] / est_kf[0], TARGET_DRIFT_RATIO);
    printf("- %s converged\n\n", pf(r.sum.converged));
  }
  fflush(stdout);
  mocap_table_destroy(&base);
  run_free(&r);
  mocap_sim_destroy(&sim);
  return bad || !r.sum.converged;
}

/* ---- ablation -------------------------------------------------------- */

#define N_CFG 4
static const struct {
  const char *name;
  int hinge, mean_acc;
} g_cfg[N_CFG] = {{"full", 1, 1}, {"no hinge", 0, 1}, {"no mean acc", 1, 0}, {"neither", 0, 0}};

static int ablation(double duration, const unsigned *seeds, int ns) {
  incl inc[N_CFG];
  int n_ok[N_CFG] = {0};
  memset(inc, 0, sizeof inc);
  int bad = 0;
  size_t nseg = g_body->n_segments;
  printf("### ablation: %.0f s walk, seed%s", duration, ns > 1 ? "s" : "");
  for (int i = 0; i < ns; ++i) printf(" %u", seeds[i]);
  printf("\n\nRMSE and max in deg over every optimisation step.\n\n"
         "| seed | model | converged | iterations | max joint gap m | knee abduction RMSE | knee rotation RMSE "
         "| knee flexion RMSE | all angles RMSE | inclination RMSE | inclination max | setup s | solve s |\n");
  printf("|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
  fflush(stdout);
  for (int i = 0; i < ns; ++i) {
    mocap_sim_result *sim = NULL;
    double tsim;
    if (simulate(duration, seeds[i], &sim, &tsim)) {
      printf("| %u | all | **simulation failed** | | | | | | | | | | |\n", seeds[i]);
      bad = 1;
      continue;
    }
    for (int c = 0; c < N_CFG; ++c) {
      fprintf(stderr, "ablation: %.0f s, seed %u, %s\n", duration, seeds[i], g_cfg[c].name);
      run r;
      mocap_compare_result *cr = NULL;
      if (solve(sim, g_cfg[c].hinge, g_cfg[c].mean_acc, &r) || !(cr = compare(r.est, r.truth, -INFINITY, INFINITY))) {
        printf("| %u | %s | **failed**: %s | | | | | | | | | %.2f | %.2f |\n", seeds[i], g_cfg[c].name, r.msg,
               r.t_setup, r.t_solve);
        bad = 1;
      } else {
        incl one;
        memset(&one, 0, sizeof one);
        inclination(&r, &one);
        for (size_t j = 0; j < nseg && j < 16; ++j) {
          inc[c].ss[j] += one.ss[j];
          inc[c].n[j] += one.n[j];
          if (one.mx[j] > inc[c].mx[j]) inc[c].mx[j] = one.mx[j];
        }
        n_ok[c]++;
        double ir, im;
        incl_total(&one, nseg, &ir, &im);
        printf("| %u | %s | %s | %d | %.2e | %.2f | %.2f | %.2f | %.2f | %.2f | %.2f | %.2f | %.2f |\n", seeds[i],
               g_cfg[c].name, yes(r.sum.converged), r.sum.iterations, r.sum.max_violation,
               pooled_rmse(cr, "knee", "abduction"), pooled_rmse(cr, "knee", "rotation"),
               pooled_rmse(cr, "knee", "flexion"), pooled_rmse(cr, NULL, NULL), ir, im, r.t_setup, r.t_solve);
      }
      fflush(stdout);
      mocap_compare_result_destroy(&cr);
      run_free(&r);
    }
    mocap_sim_destroy(&sim);
  }
  printf("\nSegment inclination error (deg): angle between R_true^T z and R_est^T z, RMSE / max over all steps%s:\n\n",
         ns > 1 ? " and seeds" : "");
  printf("| segment |");
  for (int c = 0; c < N_CFG; ++c) printf(" %s RMSE | %s max |", g_cfg[c].name, g_cfg[c].name);
  printf("\n|---|");
  for (int c = 0; c < N_CFG; ++c) printf("---|---|");
  printf("\n");
  for (size_t j = 0; j < nseg && j < 16; ++j) {
    printf("| %s |", g_body->segments[j].name);
    for (int c = 0; c < N_CFG; ++c) {
      if (n_ok[c]) printf(" %.2f | %.2f |", sqrt(inc[c].ss[j] / (double)inc[c].n[j]), inc[c].mx[j]);
      else printf(" - | - |");
    }
    printf("\n");
  }
  printf("| all |");
  for (int c = 0; c < N_CFG; ++c) {
    double ir, im;
    incl_total(&inc[c], nseg, &ir, &im);
    if (n_ok[c]) printf(" %.2f | %.2f |", ir, im);
    else printf(" - | - |");
  }
  printf("\n\n");
  fflush(stdout);
  return bad;
}

int main(int argc, char **argv) {
  const char *which = "all";
  unsigned seeds[MAX_SEEDS] = {1, 2, 3}, long_seed = 1;
  int ns = MAX_SEEDS;
  double long_s = LONG_S;
  for (int i = 1; i < argc; ++i) {
    if (!strcmp(argv[i], "--case") && i + 1 < argc) which = argv[++i];
    else if (!strcmp(argv[i], "--seed") && i + 1 < argc) {
      long v = strtol(argv[++i], NULL, 10);
      if (v < 0) v = 0;
      seeds[0] = long_seed = (unsigned)v;
      ns = 1;
    } else if (!strcmp(argv[i], "--long-s") && i + 1 < argc) {
      long_s = atof(argv[++i]);
    } else if (!strcmp(argv[i], "--max-iterations") && i + 1 < argc) {
      g_max_iter = atoi(argv[++i]);
      if (g_max_iter < 1) g_max_iter = 1;
    } else {
      fprintf(stderr, "usage: bench_accuracy [--case walk37|drift|ablation|all] [--seed N] [--long-s S]\n");
      return 2;
    }
  }
  int all = !strcmp(which, "all");
  if (!all && strcmp(which, "walk37") && strcmp(which, "drift") && strcmp(which, "ablation")) {
    fprintf(stderr, "bench_accuracy: unknown case '%s' (walk37, drift, ablation, all)\n", which);
    return 2;
  }
  if (!(long_s >= 2 * MINUTE_S) || long_s > MAX_MINUTES * MINUTE_S) {
    fprintf(stderr, "bench_accuracy: --long-s must be in [%g, %g] s\n", 2 * MINUTE_S, MAX_MINUTES * MINUTE_S);
    return 2;
  }
  char path[4096];
  snprintf(path, sizeof path, "%s/models/lower_body.json", MOCAP_SOURCE_DIR);
  mocap_error err;
  if (mocap_body_load(path, &g_body, &err)) {
    fprintf(stderr, "bench_accuracy: %s\n", err.msg);
    return 1;
  }
  printf("## libmocap bench_accuracy: body lower_body, walk, IMU %.0f Hz, optimisation %.0f Hz, MTw noise, "
         "Gauss-Newton default options\n\n",
         IMU_RATE_HZ, OPT_RATE_HZ);
  fflush(stdout);
  double t0 = now_s();
  int bad = 0;
  if (all || !strcmp(which, "walk37")) bad |= case_walk37(seeds, ns);
  if (all || !strcmp(which, "drift")) bad |= case_drift(long_s, long_seed);
  if (all || !strcmp(which, "ablation")) {
    bad |= ablation(WALK_S, seeds, ns);
    bad |= ablation(long_s, &long_seed, 1);
  }
  printf("Total wall time: %.1f s\n", now_s() - t0);
  mocap_body_destroy(&g_body);
  return bad;
}
