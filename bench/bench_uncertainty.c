/* bench_uncertainty.c: the joint angles' posterior standard deviations
 * (mocap_gn_marginals + mocap_estimator_joint_angle_std; docs/solver.md,
 * "Posterior uncertainty") on simulated walks: their calibration and cost.
 *
 *   bench_uncertainty [--seeds N] [--duration S] [--placement-ori DEG] [--placement-pos M]
 *
 * Seeds 1..N (default 5) of the lower body's walk (default 37 s, IMU 120 Hz,
 * optimisation 30 Hz, MTw noise, as bench_accuracy's walk37), each solved
 * with the defaults but one thread, then its uncertainty pass. Prints
 *  - per seed: iterations, CPU s of the solve and of the uncertainty pass
 *    (interleaved in this one process), their ratio; the median ratio;
 *  - per joint angle, pooled over the seeds: the fraction of steps whose
 *    truth lies within +-2 sigma of the estimate (the target 90-98 %), the
 *    median sigma, the RMSE, and RMSE / RMS sigma (1 when calibrated).
 * Everything is the CPU time of this process (one thread each).
 * --placement-ori / --placement-pos replace the model's soft-tissue
 * standard deviations (noise.placement_ori, _pos; defaults 2 deg, 0.01 m),
 * to show what the coverage is when the model's noise matches the
 * simulator's wobble (docs/accuracy.md); the defaults are the headline. */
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
  double duration = 37.0, pl_ori = NAN, pl_pos = NAN;
  for (int i = 1; i < argc; ++i) {
    if (!strcmp(argv[i], "--seeds") && i + 1 < argc) n_seeds = atoi(argv[++i]);
    else if (!strcmp(argv[i], "--duration") && i + 1 < argc) duration = atof(argv[++i]);
    else if (!strcmp(argv[i], "--placement-ori") && i + 1 < argc) pl_ori = atof(argv[++i]) * MOCAP_DEG2RAD;
    else if (!strcmp(argv[i], "--placement-pos") && i + 1 < argc) pl_pos = atof(argv[++i]);
    else {
      fprintf(stderr, "usage: bench_uncertainty [--seeds N] [--duration S] [--placement-ori DEG] [--placement-pos M]\n");
      return 2;
    }
  }
  if (n_seeds < 1 || n_seeds > MAX_SEEDS || !(duration >= 5.0) || !(isnan(pl_ori) || pl_ori > 0) ||
      !(isnan(pl_pos) || pl_pos > 0)) {
    fprintf(stderr, "bench_uncertainty: --seeds 1..%d, --duration >= 5, --placement-* > 0\n", MAX_SEEDS);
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
         "1-%d\n\n",
         duration, IMU_RATE_HZ, OPT_RATE_HZ, n_seeds);
  if (!isnan(pl_ori) || !isnan(pl_pos))
    printf("The model's soft-tissue noise replaced (not the default): placement_ori %s deg, placement_pos %s m\n\n",
           isnan(pl_ori) ? "default" : (snprintf(names[0], sizeof names[0], "%.3g", pl_ori * MOCAP_RAD2DEG), names[0]),
           isnan(pl_pos) ? "default" : (snprintf(names[1], sizeof names[1], "%.3g", pl_pos), names[1]));
  printf("| seed | steps | converged | iterations | solve CPU s | uncertainty CPU s | ratio |\n|---|---|---|---|---|---|---|\n");
  for (int si = 0; si < n_seeds; ++si) {
    mocap_sim_options so = mocap_sim_options_default();
    so.motion = MOCAP_SIM_WALK;
    so.duration_s = duration;
    so.imu_rate_hz = IMU_RATE_HZ;
    so.noise = MOCAP_SIM_NOISE_MTW;
    so.seed = (unsigned)(si + 1);
    mocap_sim_result *sim = NULL;
    mocap_estimator *e = NULL;
    mocap_table *est = NULL, *sd = NULL, *truth = NULL;
    mocap_error err;
    mocap_estimator_options eo = mocap_estimator_options_default();
    eo.rate_hz = OPT_RATE_HZ;
    if (!isnan(pl_ori)) eo.noise.placement_ori = pl_ori;
    if (!isnan(pl_pos)) eo.noise.placement_pos = pl_pos;
    mocap_gn_options go = mocap_gn_options_default();
    go.threads = 1;
    mocap_gn_summary sum;
    double t0 = 0, t1 = 0, t2 = 0;
    int st = mocap_sim_run(body, &so, &sim, &err);
    if (!st) st = mocap_estimator_create(body, sim->rec, &eo, &e, &err);
    if (!st) {
      t0 = bench_cpu_s();
      st = mocap_gn_solve(mocap_estimator_problem(e), &go, &sum, &err);
      if (st == MOCAP_NOT_CONVERGED) st = MOCAP_OK;
      t1 = bench_cpu_s();
    }
    if (!st) st = app_joint_angle_std(e, &go, &sd, &err);
    t2 = bench_cpu_s();
    if (!st) st = mocap_estimator_joint_angles(e, &est);
    const size_t N = e ? mocap_estimator_num_steps(e) : 0, k = (size_t)lround(IMU_RATE_HZ / OPT_RATE_HZ);
    if (!st && !(truth = bench_truth_angles(body, sim, N, k))) st = MOCAP_E_NOMEM;
    if (st) {
      printf("| %d | | **failed**: %s | | | | |\n", si + 1, err.msg);
      rc = 1;
    } else {
      ratio[n_ok++] = (t2 - t1) / (t1 - t0);
      printf("| %d | %zu | %s | %d | %.3f | %.3f | %.3f |\n", si + 1, N, sum.converged ? "yes" : "no", sum.iterations,
             t1 - t0, t2 - t1, (t2 - t1) / (t1 - t0));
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
