/* bench_knee.c: the hinge prior against a knee that is not a hinge
 * (docs/simulator.md "The knee", docs/model.md "The hinge prior").
 *
 *   bench_knee [--seeds N] [--rotations DEG,DEG,...] [--hinges SIGMA,...] [--axial SIGMA]
 *
 * The lower body's walk (37 s, IMU 120 Hz, optimisation 30 Hz, MTw noise,
 * template mountings, seeds 1..N, default 3) simulated with the knee's axial
 * rotation coupled to its flexion (mocap_sim_options.knee_axial_rotation:
 * each amplitude of --rotations, default 0 (a hinge) and 8 deg, the range
 * of the tibia's rotation in walking reported in the literature), each
 * solved with the hinge prior's standard deviation noise.hinge set to each
 * of --hinges (default 0.02, the default, 0.05, 0.1, and 0: no hinge term).
 * Prints per amplitude and hinge: the iterations (median, worst), the knee
 * flexion RMSE (right / left, pooled over the seeds), the knees' axial
 * rotation RMSE, and the worst of every joint angle's RMSE. --axial sets
 * the hinge's axial component apart (noise.hinge_axial; default: the same
 * as the hinge's, the isotropic eq. 5). */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <mocap/mocap.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bench_util.h"

#define IMU_RATE_HZ 120.0
#define OPT_RATE_HZ 30.0
#define DURATION_S 37.0
#define MAX_LIST 8
#define MAX_SEEDS 10

static int parse_list(const char *s, double *v, int max) {
  int n = 0;
  while (*s && n < max) {
    char *end = NULL;
    v[n++] = strtod(s, &end);
    if (end == s) return -1;
    s = *end == ',' ? end + 1 : end;
    if (*end && *end != ',') return -1;
  }
  return n;
}

/* Column c of a joint-angle table by name, -1 if absent. */
static int col(const mocap_table *t, const char *name) {
  for (size_t c = 0; c < t->n_cols; ++c)
    if (!strcmp(t->names[c], name)) return (int)c;
  return -1;
}

int main(int argc, char **argv) {
  int n_seeds = 3;
  double rot[MAX_LIST] = {0.0, 8.0}, hin[MAX_LIST] = {0.02, 0.05, 0.1, 0.0};
  int n_rot = 2, n_hin = 4;
  double axial = NAN;
  for (int i = 1; i < argc; ++i) {
    if (!strcmp(argv[i], "--seeds") && i + 1 < argc) n_seeds = atoi(argv[++i]);
    else if (!strcmp(argv[i], "--rotations") && i + 1 < argc) n_rot = parse_list(argv[++i], rot, MAX_LIST);
    else if (!strcmp(argv[i], "--hinges") && i + 1 < argc) n_hin = parse_list(argv[++i], hin, MAX_LIST);
    else if (!strcmp(argv[i], "--axial") && i + 1 < argc) axial = atof(argv[++i]);
    else n_rot = -1;
    if (n_rot < 1 || n_hin < 1 || n_seeds < 1 || n_seeds > MAX_SEEDS) {
      fprintf(stderr, "usage: bench_knee [--seeds 1..%d] [--rotations DEG,DEG,...] [--hinges SIGMA,...] [--axial SIGMA]\n", MAX_SEEDS);
      return 2;
    }
  }
  mocap_body *body = bench_load_model("bench_knee", "lower_body");
  printf("### The hinge prior against a knee with axial rotation: lower body, %.0f s walk, IMU %.0f Hz, "
         "optimisation %.0f Hz, MTw noise, seeds 1-%d\n\n",
         DURATION_S, IMU_RATE_HZ, OPT_RATE_HZ, n_seeds);
  printf("| knee axial rotation deg | hinge sigma | iterations (median, max) | converged | knee flexion RMSE R / L deg | "
         "knee rotation RMSE R / L deg | worst angle RMSE deg | truth knee rotation range deg |\n"
         "|---|---|---|---|---|---|---|---|\n");
  int rc = 0;
  for (int ir = 0; ir < n_rot; ++ir) {
    mocap_sim_result *sims[MAX_SEEDS] = {0};
    mocap_table *truth[MAX_SEEDS] = {0};
    const size_t k = (size_t)lround(IMU_RATE_HZ / OPT_RATE_HZ);
    for (int si = 0; si < n_seeds; ++si) {
      mocap_sim_options so = bench_walk_options(DURATION_S, IMU_RATE_HZ, (unsigned)(si + 1));
      so.knee_axial_rotation = rot[ir] * MOCAP_DEG2RAD;
      mocap_error err;
      if (mocap_sim_run(body, &so, &sims[si], &err)) {
        fprintf(stderr, "bench_knee: %s\n", err.msg);
        return 1;
      }
    }
    for (int ih = 0; ih < n_hin; ++ih) {
      double se[2][2] = {{0}}, worst = 0.0, lo = INFINITY, hi = -INFINITY;
      size_t cnt = 0;
      int its[MAX_SEEDS], conv = 0;
      for (int si = 0; si < n_seeds; ++si) {
        mocap_estimator_options eo = mocap_estimator_options_default();
        eo.rate_hz = OPT_RATE_HZ;
        if (hin[ih] > 0) eo.noise.hinge = hin[ih];
        else eo.use_hinge = 0;
        if (axial > 0) eo.noise.hinge_axial = axial;
        mocap_estimator *e = NULL;
        mocap_table *est = NULL;
        mocap_error err;
        mocap_gn_options go = mocap_gn_options_default();
        mocap_gn_summary sum;
        int st = mocap_estimator_create(body, sims[si]->rec, &eo, &e, &err);
        if (!st) st = mocap_gn_solve(mocap_estimator_problem(e), &go, &sum, &err);
        if (st == MOCAP_NOT_CONVERGED) st = MOCAP_OK;
        if (!st) st = mocap_estimator_joint_angles(e, &est);
        const size_t N = e ? mocap_estimator_num_steps(e) : 0;
        if (!st && !truth[si] && !(truth[si] = bench_truth_angles(body, sims[si], N, k))) st = MOCAP_E_NOMEM;
        if (st) {
          printf("| %g | %g | **failed**: %s | | | | | |\n", rot[ir], hin[ih], err.msg);
          rc = 1;
          mocap_estimator_destroy(&e);
          continue;
        }
        its[si] = sum.iterations;
        conv += sum.converged;
        double sq[64] = {0};
        const size_t nc = est->n_cols < 64 ? est->n_cols : 64;
        for (size_t r = 0; r < N; ++r)
          for (size_t c = 1; c < nc; ++c) {
            double d = est->data[r * est->n_cols + c] - truth[si]->data[r * truth[si]->n_cols + c];
            d -= 360.0 * floor((d + 180.0) / 360.0);
            sq[c] += d * d;
          }
        const char *fl[2] = {"r_knee.flexion", "l_knee.flexion"}, *ro[2] = {"r_knee.rotation", "l_knee.rotation"};
        for (int f = 0; f < 2; ++f) {
          const int cf = col(est, fl[f]), cr = col(est, ro[f]);
          if (cf > 0) se[0][f] += sq[cf];
          if (cr > 0) se[1][f] += sq[cr];
          if (cr > 0)
            for (size_t r = 0; r < N; ++r) {
              const double v = truth[si]->data[r * truth[si]->n_cols + cr];
              lo = v < lo ? v : lo, hi = v > hi ? v : hi;
            }
        }
        for (size_t c = 1; c < nc; ++c) worst = fmax(worst, sqrt(sq[c] / (double)N));
        cnt += N;
        mocap_table_destroy(&est);
        mocap_estimator_destroy(&e);
      }
      int sorted[MAX_SEEDS];
      memcpy(sorted, its, sizeof sorted);
      for (int a = 0; a < n_seeds; ++a)
        for (int b = a + 1; b < n_seeds; ++b)
          if (sorted[b] < sorted[a]) {
            int tmp = sorted[a];
            sorted[a] = sorted[b], sorted[b] = tmp;
          }
      char hs[64];
      if (hin[ih] > 0 && axial > 0) snprintf(hs, sizeof hs, "%g, axial %g", hin[ih], axial);
      else if (hin[ih] > 0) snprintf(hs, sizeof hs, "%g", hin[ih]);
      else snprintf(hs, sizeof hs, "off");
      printf("| %g | %s | %d, %d | %d / %d | %.3f / %.3f | %.3f / %.3f | %.3f | %.1f |\n", rot[ir], hs,
             sorted[n_seeds / 2], sorted[n_seeds - 1], conv, n_seeds, sqrt(se[0][0] / (double)cnt),
             sqrt(se[0][1] / (double)cnt), sqrt(se[1][0] / (double)cnt), sqrt(se[1][1] / (double)cnt), worst, hi - lo);
      fflush(stdout);
    }
    for (int si = 0; si < n_seeds; ++si) {
      mocap_sim_destroy(&sims[si]);
      mocap_table_destroy(&truth[si]);
    }
  }
  mocap_body_destroy(&body);
  return rc;
}
