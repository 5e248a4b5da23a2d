/* bench_uncertainty.c: the joint angles' posterior standard deviations
 * (mocap solve --uncertainty: the selected inversion of the solve's own last
 * factorisation, mocap_gn_options.marginals, then
 * mocap_estimator_joint_angle_std; docs/solver.md, "Posterior
 * uncertainty") on simulated walks: their calibration and cost.
 *
 *   bench_uncertainty [--seeds N] [--duration S] [--threads N] [--placement-ori DEG] [--placement-pos M]
 *                     [--wobble-ori DEG] [--wobble-pos M]
 *
 * Seeds 1..N (default 5) of the lower body's walk (default 37 s, IMU 120 Hz,
 * optimisation 30 Hz, MTw noise, as bench_accuracy's walk37), each solved
 * with the defaults but --threads (default 1) and asked for the segments'
 * covariances. Prints
 *  - per seed: iterations, CPU s of the solve (without the pass) and of the
 *    uncertainty pass (the selected inversion the solve ran, and the joint
 *    angles' standard deviations from it), their ratio; the median ratio;
 *    and for comparison the CPU s of a pass with a factorisation of its own
 *    (mocap_gn_marginals at the final point), and the largest difference of
 *    its standard deviations from the solve's;
 *  - per joint angle, pooled over the seeds: the fraction of steps whose
 *    truth lies within +-2 sigma of the estimate (the target 90-98 %), the
 *    median sigma, the RMSE, and RMSE / RMS sigma (1 when calibrated).
 * Everything is the CPU time of this process (all its threads).
 * --placement-ori / --placement-pos replace the model's soft-tissue
 * standard deviations (noise.placement_ori, _pos; defaults 2 deg, 0.01 m),
 * to show what the coverage is when the model's noise matches the
 * simulator's wobble (docs/accuracy.md); the defaults are the headline.
 * --wobble-ori / --wobble-pos do the converse: the simulator's soft-tissue
 * wobble amplitudes (mocap_sim_options.wobble_angle, _pos; defaults 1 deg,
 * 3 mm, an RMS of amplitude / sqrt(6) per component) set so that its RMS is
 * the model's default standard deviations (4.9 deg and 0.0245 m: 2 deg and
 * 0.01 m RMS), i.e. the default model on a world as soft as it says. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <mocap/mocap.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bench_util.h"
#include "solve_uncertainty.h"

#define IMU_RATE_HZ 120.0
#define OPT_RATE_HZ 30.0
#define MAX_SEEDS 16
#define MAX_COLS 64

int main(int argc, char **argv) {
  int n_seeds = 5;
  double duration = 37.0, pl_ori = NAN, pl_pos = NAN, wb_ori = NAN, wb_pos = NAN;
  int threads = 1;
  for (int i = 1; i < argc; ++i) {
    if (!strcmp(argv[i], "--seeds") && i + 1 < argc) n_seeds = atoi(argv[++i]);
    else if (!strcmp(argv[i], "--duration") && i + 1 < argc) duration = atof(argv[++i]);
    else if (!strcmp(argv[i], "--threads") && i + 1 < argc) threads = atoi(argv[++i]);
    else if (!strcmp(argv[i], "--placement-ori") && i + 1 < argc) pl_ori = atof(argv[++i]) * MOCAP_DEG2RAD;
    else if (!strcmp(argv[i], "--placement-pos") && i + 1 < argc) pl_pos = atof(argv[++i]);
    else if (!strcmp(argv[i], "--wobble-ori") && i + 1 < argc) wb_ori = atof(argv[++i]) * MOCAP_DEG2RAD;
    else if (!strcmp(argv[i], "--wobble-pos") && i + 1 < argc) wb_pos = atof(argv[++i]);
    else {
      fprintf(stderr, "usage: bench_uncertainty [--seeds N] [--duration S] [--threads N] [--placement-ori DEG] "
                      "[--placement-pos M] [--wobble-ori DEG] [--wobble-pos M]\n");
      return 2;
    }
  }
  if (n_seeds < 1 || n_seeds > MAX_SEEDS || !(duration >= 5.0) || threads < 0 || !(isnan(pl_ori) || pl_ori > 0) ||
      !(isnan(pl_pos) || pl_pos > 0) || !(isnan(wb_ori) || wb_ori >= 0) || !(isnan(wb_pos) || wb_pos >= 0)) {
    fprintf(stderr, "bench_uncertainty: --seeds 1..%d, --duration >= 5, --threads >= 0, --placement-* > 0, --wobble-* >= 0\n", MAX_SEEDS);
    return 2;
  }
  mocap_body *body = bench_load_model("bench_uncertainty", "lower_body");
  size_t in2[MAX_COLS] = {0}, cnt[MAX_COLS] = {0};
  double se2[MAX_COLS] = {0}, sv2[MAX_COLS] = {0};
  double *sig[MAX_COLS] = {0};
  size_t nsig = 0, cap_sig = 0, ncols = 0;
  char names[MAX_COLS][64];
  double ratio[MAX_SEEDS];
  int n_ok = 0, rc = 0;
  printf("### Posterior uncertainty: lower body, %.0f s walk, IMU %.0f Hz, optimisation %.0f Hz, MTw noise, seeds "
         "1-%d, %d thread%s\n\n",
         duration, IMU_RATE_HZ, OPT_RATE_HZ, n_seeds, threads, threads == 1 ? "" : "s");
  if (!isnan(pl_ori) || !isnan(pl_pos))
    printf("The model's soft-tissue noise replaced (not the default): placement_ori %s deg, placement_pos %s m\n\n",
           isnan(pl_ori) ? "default" : (snprintf(names[0], sizeof names[0], "%.3g", pl_ori * MOCAP_RAD2DEG), names[0]),
           isnan(pl_pos) ? "default" : (snprintf(names[1], sizeof names[1], "%.3g", pl_pos), names[1]));
  if (!isnan(wb_ori) || !isnan(wb_pos))
    printf("The simulator's soft-tissue wobble replaced (not the default): amplitude %s deg, %s m\n\n",
           isnan(wb_ori) ? "default" : (snprintf(names[2], sizeof names[2], "%.3g", wb_ori * MOCAP_RAD2DEG), names[2]),
           isnan(wb_pos) ? "default" : (snprintf(names[3], sizeof names[3], "%.3g", wb_pos), names[3]));
  printf("| seed | steps | converged | iterations | solve CPU s | uncertainty CPU s | ratio | own-factorisation pass CPU s "
         "| max sigma difference deg |\n|---|---|---|---|---|---|---|---|---|\n");
  for (int si = 0; si < n_seeds; ++si) {
    mocap_sim_options so = bench_walk_options(duration, IMU_RATE_HZ, (unsigned)(si + 1));
    if (!isnan(wb_ori)) so.wobble_angle = wb_ori;
    if (!isnan(wb_pos)) so.wobble_pos = wb_pos;
    mocap_sim_result *sim = NULL;
    mocap_estimator *e = NULL;
    mocap_table *est = NULL, *sd = NULL, *truth = NULL;
    mocap_error err;
    mocap_estimator_options eo = mocap_estimator_options_default();
    eo.rate_hz = OPT_RATE_HZ;
    if (!isnan(pl_ori)) eo.noise.placement_ori = pl_ori;
    if (!isnan(pl_pos)) eo.noise.placement_pos = pl_pos;
    mocap_gn_options go = mocap_gn_options_default();
    go.threads = threads;
    mocap_gn_summary sum;
    app_uncertainty unc;
    memset(&unc, 0, sizeof unc);
    double t0 = 0, t1 = 0, t2 = 0, own = NAN, dsig = NAN;
    int st = mocap_sim_run(body, &so, &sim, &err);
    if (!st) st = mocap_estimator_create(body, sim->rec, &eo, &e, &err);
    if (!st) st = app_uncertainty_request(e, &unc, &go, &err);
    if (!st) {
      t0 = bench_cpu_s();
      st = mocap_gn_solve(mocap_estimator_problem(e), &go, &sum, &err);
      if (st == MOCAP_NOT_CONVERGED) st = MOCAP_OK;
      const double ts = bench_cpu_s();
      if (!st) st = app_uncertainty_angles(e, &unc, &sd, &err);
      /* t1 - t0: the solve's CPU less its pass; t2 - t1: the pass's plus the angles' */
      const double te = bench_cpu_s();
      t1 = ts - unc.rq.cpu_s;
      t2 = t1 + unc.rq.cpu_s + (te - ts);
    }
    if (!st) {
      /* For comparison: a pass with its own factorisation at the final point. */
      const double c0 = bench_cpu_s();
      go.marginals = NULL;
      st = mocap_gn_marginals(mocap_estimator_problem(e), &go, unc.rq.n_groups, unc.start, unc.blocks, unc.cov, &err);
      mocap_table *sd2 = NULL;
      if (!st) st = mocap_estimator_joint_angle_std(e, unc.cov, &sd2);
      own = bench_cpu_s() - c0;
      dsig = 0.0;
      for (size_t i = 0; !st && i < sd->n_rows * sd->n_cols; ++i)
        if (i % sd->n_cols && fabs(sd->data[i] - sd2->data[i]) > dsig) dsig = fabs(sd->data[i] - sd2->data[i]);
      mocap_table_destroy(&sd2);
    }
    app_uncertainty_free(&unc);
    if (!st) st = mocap_estimator_joint_angles(e, &est);
    const size_t N = e ? mocap_estimator_num_steps(e) : 0, k = (size_t)lround(IMU_RATE_HZ / OPT_RATE_HZ);
    if (!st && !(truth = bench_truth_angles(body, sim, N, k))) st = MOCAP_E_NOMEM;
    if (st) {
      printf("| %d | | **failed**: %s | | | | | | |\n", si + 1, err.msg);
      rc = 1;
    } else {
      ratio[n_ok++] = (t2 - t1) / (t1 - t0);
      printf("| %d | %zu | %s | %d | %.3f | %.3f | %.3f | %.3f | %.2e |\n", si + 1, N, sum.converged ? "yes" : "no",
             sum.iterations, t1 - t0, t2 - t1, (t2 - t1) / (t1 - t0), own, dsig);
      ncols = est->n_cols - 1 < MAX_COLS ? est->n_cols - 1 : MAX_COLS;
      if (nsig + N > cap_sig) {
        cap_sig = 2 * (nsig + N);
        for (size_t c = 0; c < ncols; ++c) sig[c] = realloc(sig[c], cap_sig * sizeof *sig[c]);
      }
      for (size_t c = 0; c < ncols; ++c) {
        snprintf(names[c], sizeof names[c], "%s", est->names[c + 1]);
        for (size_t r = 0; r < N; ++r) {
          double d = est->data[r * est->n_cols + c + 1] - truth->data[r * truth->n_cols + c + 1];
          d -= 360.0 * floor((d + 180.0) / 360.0);
          const double s = sd->data[r * sd->n_cols + c + 1];
          in2[c] += fabs(d) <= 2.0 * s;
          cnt[c]++;
          se2[c] += d * d;
          sv2[c] += s * s;
          sig[c][nsig + r] = s;
        }
      }
      nsig += N;
    }
    fflush(stdout);
    mocap_table_destroy(&est), mocap_table_destroy(&sd), mocap_table_destroy(&truth);
    mocap_estimator_destroy(&e);
    mocap_sim_destroy(&sim);
  }
  if (n_ok) {
    qsort(ratio, (size_t)n_ok, sizeof *ratio, bench_cmp_double);
    const double med = n_ok % 2 ? ratio[n_ok / 2] : 0.5 * (ratio[n_ok / 2 - 1] + ratio[n_ok / 2]);
    printf("\nMedian ratio of the uncertainty pass to the solve (CPU): %.3f (target <= 0.30)\n\n", med);
    printf("| angle | inside +-2 sigma %% | median sigma deg | RMSE deg | RMSE / RMS sigma |\n|---|---|---|---|---|\n");
    size_t all_in = 0, all_n = 0;
    for (size_t c = 0; c < ncols; ++c) {
      qsort(sig[c], nsig, sizeof *sig[c], bench_cmp_double);
      printf("| %s | %.1f | %.3f | %.3f | %.2f |\n", names[c], 100.0 * (double)in2[c] / (double)cnt[c],
             sig[c][nsig / 2], sqrt(se2[c] / (double)cnt[c]), sqrt(se2[c] / sv2[c]));
      all_in += in2[c], all_n += cnt[c];
    }
    printf("| all | %.1f | | | |\n\n", 100.0 * (double)all_in / (double)all_n);
  }
  for (size_t c = 0; c < MAX_COLS; ++c) free(sig[c]);
  mocap_body_destroy(&body);
  return rc;
}
