/* bench_leakage.c: what the mean-acceleration model (Kok et al. 2014,
 * section 4.2) prevents. On a simulated walk it solves the estimator with and
 * without the term, once with the default start (a still phase that gives the
 * bias and the inclination) and once without that help (no still window, a
 * 10 deg inclination prior on the first orientations, the paper's zero-mean
 * bias prior), and prints the segments' inclination error: the angle between
 * the true and estimated "up" seen in the segment frame (insensitive to the
 * unobservable heading). docs/accuracy.md has the table.
 *
 *   bench_leakage [--duration S] [--seed N] */
#include <math.h>
#include <mocap/mocap.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define IMU_RATE_HZ 120.0
#define OPT_RATE_HZ 30.0
#define WEAK_INCLINATION_DEG 10.0

/* RMSE and max of the inclination error over all segments and steps, deg. */
static double inclination_error(mocap_estimator *e, const mocap_sim_result *r, size_t k, size_t nseg, double *mx) {
  size_t N = mocap_estimator_num_steps(e), n = 0;
  double s = 0.0;
  *mx = 0.0;
  for (size_t t = 0; t < N; ++t)
    for (size_t j = 0; j < nseg; ++j) {
      const double z[3] = {0, 0, 1}, *qt = r->seg_quat + (t * k * nseg + j) * 4;
      double a[3], b[3];
      mocap_quat_rotate_inv(mocap_estimator_segment_quat(e, t, j), z, a);
      mocap_quat_rotate_inv(qt, z, b);
      double c = fmin(1.0, mocap_vec3_dot(a, b)), ang = acos(c) * MOCAP_RAD2DEG;
      s += ang * ang;
      ++n;
      if (ang > *mx) *mx = ang;
    }
  return sqrt(s / (double)n);
}

int main(int argc, char **argv) {
  double duration = 37.0;
  unsigned long seed = 1;
  for (int i = 1; i < argc; ++i) {
    if (!strcmp(argv[i], "--duration") && i + 1 < argc) duration = atof(argv[++i]);
    else if (!strcmp(argv[i], "--seed") && i + 1 < argc) seed = strtoul(argv[++i], NULL, 10);
    else {
      fprintf(stderr, "usage: bench_leakage [--duration S] [--seed N]\n");
      return 2;
    }
  }
  mocap_body *body = NULL;
  mocap_error err;
  mocap_sim_result *sim = NULL;
  if (mocap_body_load(MOCAP_SOURCE_DIR "/models/lower_body.json", &body, &err)) {
    fprintf(stderr, "bench_leakage: %s\n", err.msg);
    return 1;
  }
  mocap_sim_options so = mocap_sim_options_default();
  so.duration_s = duration;
  so.imu_rate_hz = IMU_RATE_HZ;
  so.noise = MOCAP_SIM_NOISE_MTW;
  so.seed = seed;
  if (mocap_sim_run(body, &so, &sim, &err)) {
    fprintf(stderr, "bench_leakage: %s\n", err.msg);
    return 1;
  }
  printf("libmocap bench_leakage: lower body, %.0f s walk, IMU %.0f Hz, optimisation %.0f Hz, MTw noise, seed %lu\n\n",
         duration, IMU_RATE_HZ, OPT_RATE_HZ, seed);
  printf("| start | mean-acceleration term | status | iterations | inclination RMSE deg | inclination max deg |\n");
  printf("|---|---|---|---|---|---|\n");
  int bad = 0;
  for (int v = 0; v < 4; ++v) {
    int weak = v >= 2, use_ma = !(v & 1);
    mocap_estimator_options eo = mocap_estimator_options_default();
    eo.rate_hz = OPT_RATE_HZ;
    eo.use_mean_acc = use_ma;
    if (weak) {
      eo.use_still = 0;
      eo.noise.init_inclination = WEAK_INCLINATION_DEG * MOCAP_DEG2RAD;
    }
    mocap_estimator *e = NULL;
    if (mocap_estimator_create(body, sim->rec, &eo, &e, &err)) {
      fprintf(stderr, "bench_leakage: %s\n", err.msg);
      return 1;
    }
    mocap_gn_summary sum;
    int st = mocap_gn_solve(mocap_estimator_problem(e), NULL, &sum, &err);
    if (st != MOCAP_OK && st != MOCAP_NOT_CONVERGED) {
      fprintf(stderr, "bench_leakage: %s\n", err.msg);
      bad = 1;
    }
    double mx, rmse = inclination_error(e, sim, (size_t)lround(IMU_RATE_HZ / OPT_RATE_HZ), body->n_segments, &mx);
    printf("| %s | %s | %s | %d | %.2f | %.2f |\n",
           weak ? "no still window, 10 deg inclination prior, zero-mean bias prior" : "default (still window)",
           use_ma ? "on" : "off", mocap_status_string(st), sum.iterations, rmse, mx);
    mocap_estimator_destroy(&e);
  }
  mocap_sim_destroy(&sim);
  mocap_body_destroy(&body);
  return bad;
}
