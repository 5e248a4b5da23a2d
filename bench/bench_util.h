/* bench_util.h: what every benchmark needs: the process's CPU clock, a
 * monotonic wall clock, a comparison for qsort (medians), and a bundled body
 * model by name (models/NAME.json of the source tree; exits with a message
 * naming the benchmark when it cannot be read). Header-only: the benches are
 * single files. */
#ifndef MOCAP_BENCH_UTIL_H
#define MOCAP_BENCH_UTIL_H

#include <mocap/mocap.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static inline double bench_cpu_s(void) {
  struct timespec ts;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static inline double bench_wall_s(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static inline int bench_cmp_double(const void *a, const void *b) {
  const double x = *(const double *)a, y = *(const double *)b;
  return (x > y) - (x < y);
}

static inline mocap_body *bench_load_model(const char *bench, const char *name) {
  char path[4096];
  snprintf(path, sizeof path, "%s/models/%s.json", MOCAP_SOURCE_DIR, name);
  mocap_body *b = NULL;
  mocap_error err;
  if (mocap_body_load(path, &b, &err)) {
    fprintf(stderr, "%s: %s\n", bench, err.msg);
    exit(1);
  }
  return b;
}

/* The simulated walk of the accuracy benchmarks (bench_accuracy's walk37
 * and those built on it): MTw-class noise, template mountings. */
static inline mocap_sim_options bench_walk_options(double duration_s, double imu_rate_hz, unsigned seed) {
  mocap_sim_options so = mocap_sim_options_default();
  so.motion = MOCAP_SIM_WALK;
  so.duration_s = duration_s;
  so.imu_rate_hz = imu_rate_hz;
  so.noise = MOCAP_SIM_NOISE_MTW;
  so.seed = seed;
  return so;
}

/* The simulation's true joint angles at the estimator's N steps (sample
 * i k of the simulation at step i), as a joint-angle table; NULL when out of
 * memory or when the simulation is shorter. */
static inline mocap_table *bench_truth_angles(const mocap_body *body, const mocap_sim_result *sim, size_t N, size_t k) {
  double *times = malloc(N * sizeof *times), *quat = malloc(N * sim->n_segments * 4 * sizeof *quat);
  mocap_table *t = NULL;
  if (times && quat && N > 0 && (N - 1) * k < sim->n_samples) {
    for (size_t i = 0; i < N; ++i) {
      times[i] = sim->time[i * k];
      memcpy(quat + i * sim->n_segments * 4, sim->seg_quat + i * k * sim->n_segments * 4,
             sim->n_segments * 4 * sizeof *quat);
    }
    if (mocap_angles_table(body, N, times, quat, &t)) t = NULL;
  }
  free(times), free(quat);
  return t;
}

#endif
