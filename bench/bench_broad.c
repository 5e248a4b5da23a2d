/* bench_broad.c: single-sensor orientation, libmocap's orientation filter
 * against its MAP estimate, on the three real BROAD trials
 * (../shared/data/broad) and on simulated single sensors (docs/filter.md,
 * docs/model.md "Single sensor"). Prints markdown tables on stdout and
 * nothing else; progress and errors go to stderr.
 *
 *   bench_broad [--case broad|sim|all] [--data DIR] [--rate HZ] [--max-lag S]
 *               [--check] [--repeat N] [--dump DIR] [--verbose] [study options]
 *
 * broad: for each trial the inclination RMSE (evaluate.h: the angle between
 * the reference's and the estimate's "up" in the sensor frame, over the
 * samples with movement = 1 and a reference) and the CPU time of
 *   - libmocap's orientation filter online (causal, mocap_filter_run),
 *   - the same filter offline (mocap_filter_smooth),
 *   - libmocap's MAP solve of models/single_imu.json (mocap_estimator +
 *     mocap_gn_solve, default options) at --rate (default 285.714 / 2 Hz; it
 *     must divide the IMU rate), its estimate slerped to the IMU samples,
 * each at lag 0 (BROAD's definition) and at the lag of least error within
 * +-max_lag (default 0.02 s): the IMU of these recordings lags the optical
 * reference by about 4 ms (docs/filter.md), which dominates the fast
 * rotation trial at lag 0 for every method.
 * sim: the same three methods on one sensor of simulated recordings (the
 * single-sensor body, and the pelvis, shank and foot sensors of the lower
 * body; walk, jog, squat; 60 s, MTw noise), with the simulator's ideal
 * gyroscope and with MEMS-class scale-factor and cross-axis errors added.
 * CPU times are medians of --repeat runs (default 1) of the process's CPU
 * clock, so they do not depend much on the load of a shared machine.
 *
 * --check (broad): exit 1 unless on every trial the MAP's RMSE at the best
 * lag is at or below the better filter variant's and at most
 * TARGET_RMSE_DEG; exit 77 (CTest: skipped) when the data are absent. The
 * CTest `broad` runs this (tests/CMakeLists.txt).
 * Study options (the measurements of docs/model.md): --no-free (the MAP
 * without the free-sensor model), --no-still, --no-stance (without the
 * still-phase or stance priors), --gyro-rw DEG_PER_SQRT_S, --ma-tau S,
 * --ma M_S2_SQRT_S, --ma-dyn M_S2_PER_SQRT_S (its parameters),
 * --acc-sigma M_S2 with --acc-loss none|huber|cauchy (the per-step
 * acceleration prior), --noise FILE, --f-tau S, --f-offline-tau S,
 * --f-sigma-motion DEG_S, --f-no-motion-bias (the filter's). */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <mocap/mocap.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

#include "bench_util.h"

/* BROAD's IMU rate, 2000 / 7 Hz; the default MAP rate is half of it. */
#define BROAD_RATE_HZ (2000.0 / 7.0)
#define DEFAULT_MAP_RATE_HZ (BROAD_RATE_HZ / 2.0)
#define DEFAULT_MAX_LAG_S 0.02
/* The bar for the MAP (deg). */
#define TARGET_RMSE_DEG 1.0
#define SKIP_EXIT 77
#define MAX_REPEAT 15

/* The simulated cases. */
#define SIM_RATE_HZ 100.0
#define SIM_MAP_RATE_HZ 50.0
#define SIM_DURATION_S 60.0
/* MEMS-class gyroscope errors the simulator does not model: a scale-factor
 * error per axis and a cross-axis (misalignment) error per pair, uniform in
 * +-SIM_GYRO_SCALE and +-SIM_GYRO_CROSS, fixed per run (MEMS data sheets
 * give 0.5-3 % before calibration). */
#define SIM_GYRO_SCALE 0.005
#define SIM_GYRO_CROSS 0.003

static const char *const TRIALS[3] = {"07_undisturbed_fast_rotation_B", "16_undisturbed_fast_translation_B",
                                      "25_disturbed_tapping_B"};
static const char *const TASKS[3] = {"undisturbedfastrotationB", "undisturbedfasttranslationB", "disturbedtappingB"};

/* The settings of a run (defaults, then the command line). */
static mocap_filter_options g_fo;
static mocap_estimator_options g_eo;
static mocap_eval_inclination_options g_incl;
static const char *g_dump;
static char g_trial[96];
static int g_verbose;

static double median(double *v, int n) {
  qsort(v, (size_t)n, sizeof *v, bench_cmp_double);
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

/* --dump DIR: each estimate is also written as DIR/<trial>_<method>.tsv
 * (time, imu.qw .. imu.qz), for `mocap evaluate --inclination` and plots. */
static void dump(const mocap_eval_track *est) {
  if (!g_dump) return;
  char path[4400];
  snprintf(path, sizeof path, "%s/%s_%s.tsv", g_dump, g_trial, est->source);
  FILE *f = fopen(path, "w");
  if (!f) {
    fprintf(stderr, "bench_broad: cannot write %s\n", path);
    return;
  }
  fprintf(f, "time\timu.qw\timu.qx\timu.qy\timu.qz\n");
  for (size_t k = 0; k < est->n; ++k) {
    const double *q = est->quat + 4 * k;
    fprintf(f, "%.9f\t%.12f\t%.12f\t%.12f\t%.12f\n", est->time[k], q[0], q[1], q[2], q[3]);
  }
  fclose(f);
}

/* One method's score: RMSE at lag 0 and at the best lag (deg), the lag (s). */
typedef struct score {
  double lag0, best, lag, cpu;
} score;

static int score_track(const mocap_eval_track *est, const mocap_eval_track *ref, score *s) {
  dump(est);
  mocap_eval_inclination *r = NULL;
  mocap_error err;
  if (mocap_eval_inclination_run(est, ref, &g_incl, &r, &err)) {
    fprintf(stderr, "bench_broad: %s\n", err.msg);
    return 1;
  }
  s->lag0 = r->rmse_lag0_deg;
  s->best = r->rmse_deg;
  s->lag = r->lag_s;
  mocap_eval_inclination_destroy(&r);
  return 0;
}

typedef struct result {
  score m[3]; /* filter online, filter offline, MAP */
  int iterations, converged;
} result;

/* The filter (online or offline) on the recording, scored. */
static int run_filter(const mocap_recording *rec, const mocap_eval_track *ref, int offline, int repeat, score *s) {
  mocap_filter_options fo = g_fo;
  fo.rate_hz = rec->rate_hz;
  mocap_eval_track *est = NULL;
  mocap_error err;
  double t[MAX_REPEAT];
  if (mocap_eval_track_create(rec->n_samples, 0, "imu", offline ? "offline" : "online", &est)) return 1;
  for (size_t k = 0; k < rec->n_samples; ++k) est->time[k] = (double)k / rec->rate_hz;
  for (int r = 0; r < repeat; ++r) {
    double t0 = bench_cpu_s();
    int st = offline ? mocap_filter_smooth(&fo, rec->n_samples, rec->gyr, rec->acc, est->quat, NULL, NULL, &err)
                     : mocap_filter_run(&fo, rec->n_samples, rec->gyr, rec->acc, est->quat, NULL, NULL, &err);
    t[r] = bench_cpu_s() - t0;
    if (st) {
      fprintf(stderr, "bench_broad: filter: %s\n", err.msg);
      mocap_eval_track_destroy(&est);
      return 1;
    }
  }
  s->cpu = median(t, repeat);
  int bad = score_track(est, ref, s);
  mocap_eval_track_destroy(&est);
  return bad;
}

static int print_iteration(void *user, const mocap_gn_iteration *it) {
  (void)user;
  fprintf(stderr, "  iter %3d  cost %.9e  step %.3e  s %.3g  mu %.0e\n", it->iteration, it->cost, it->step_norm,
          it->step_size, it->damping);
  return 0;
}

/* The MAP solve of the single-sensor body, scored: its sensor orientation at
 * every step, slerped to the reference's samples by the evaluation. */
static int run_map(const mocap_body *body, const mocap_recording *rec, const mocap_eval_track *ref, double rate,
                   int repeat, result *res) {
  mocap_estimator_options eo = g_eo;
  eo.rate_hz = rate;
  mocap_gn_options go = mocap_gn_options_default();
  if (g_verbose) go.callback = print_iteration;
  mocap_error err;
  double t[MAX_REPEAT];
  mocap_estimator *e = NULL;
  for (int r = 0; r < repeat; ++r) {
    mocap_estimator_destroy(&e);
    mocap_gn_summary sum;
    double t0 = bench_cpu_s();
    int st = mocap_estimator_create(body, rec, &eo, &e, &err);
    if (!st) st = mocap_gn_solve(mocap_estimator_problem(e), &go, &sum, &err);
    t[r] = bench_cpu_s() - t0;
    if (st != MOCAP_OK && st != MOCAP_NOT_CONVERGED) {
      fprintf(stderr, "bench_broad: MAP: %s\n", err.msg);
      mocap_estimator_destroy(&e);
      return 1;
    }
    res->iterations = sum.iterations;
    res->converged = sum.converged;
  }
  res->m[2].cpu = median(t, repeat);
  size_t N = mocap_estimator_num_steps(e);
  double T = mocap_estimator_step(e);
  mocap_eval_track *est = NULL;
  if (mocap_eval_track_create(N, 0, "imu", "map", &est)) {
    mocap_estimator_destroy(&e);
    return 1;
  }
  for (size_t s = 0; s < N; ++s) {
    est->time[s] = (double)s * T;
    memcpy(est->quat + 4 * s, mocap_estimator_sensor_quat(e, s, 0), 4 * sizeof(double));
  }
  int bad = score_track(est, ref, &res->m[2]);
  mocap_eval_track_destroy(&est);
  mocap_estimator_destroy(&e);
  return bad;
}

/* All three methods on one recording. */
static int run_all(const mocap_body *single, const mocap_recording *rec, const mocap_eval_track *ref, double rate,
                   int repeat, result *r) {
  memset(r, 0, sizeof *r);
  return run_filter(rec, ref, 0, repeat, &r->m[0]) || run_filter(rec, ref, 1, repeat, &r->m[1]) ||
         run_map(single, rec, ref, rate, repeat, r);
}

/* ---- BROAD ------------------------------------------------------------------ */

static int run_trial(const char *dir, int i, const mocap_body *body, double rate, int repeat, result *res) {
  char imu[4400], omc[4400];
  snprintf(imu, sizeof imu, "%s/%s/sub-broad_task-%s_tracksys-imu_motion.tsv", dir, TRIALS[i], TASKS[i]);
  snprintf(omc, sizeof omc, "%s/%s/sub-broad_task-%s_tracksys-omc_motion.tsv", dir, TRIALS[i], TASKS[i]);
  mocap_recording *rec = NULL;
  mocap_channels *ch = NULL;
  mocap_eval_track *ref = NULL;
  mocap_error err;
  int bad = 1;
  if (mocap_recording_load(imu, body, &rec, &err) || mocap_channels_load(omc, &ch, &err) ||
      mocap_eval_track_from_channels(ch, "imu", MOCAP_EVAL_INCLINATION_MASK, omc, &ref, &err)) {
    fprintf(stderr, "bench_broad: %s\n", err.msg);
    goto done;
  }
  snprintf(g_trial, sizeof g_trial, "%.2s", TRIALS[i]);
  fprintf(stderr, "bench_broad: %s: %zu samples at %.3f Hz\n", TRIALS[i], rec->n_samples, rec->rate_hz);
  bad = run_all(body, rec, ref, rate, repeat, res);
done:
  mocap_recording_destroy(&rec);
  mocap_channels_destroy(&ch);
  mocap_eval_track_destroy(&ref);
  return bad;
}

static int case_broad(const char *dir, const mocap_body *body, double rate, int repeat, int *target_bad) {
  printf("## BROAD: inclination RMSE over the movement phase, deg (at lag 0 / at the best lag within +-%.3f s); "
         "MAP at %.4f Hz\n\n",
         g_incl.max_lag_s, rate);
  printf("| trial | filter online | CPU s | filter offline | CPU s | MAP | CPU s | MAP iterations | best lag ms (online, "
         "offline, MAP) | target (best lag) |\n");
  printf("|---|---|---|---|---|---|---|---|---|---|\n");
  int bad = 0;
  *target_bad = 0;
  for (int i = 0; i < 3; ++i) {
    result r;
    if (run_trial(dir, i, body, rate, repeat, &r)) {
      printf("| %s | failed (see stderr) | | | | | | | | FAIL |\n", TRIALS[i]);
      bad = *target_bad = 1;
      continue;
    }
    const score *on = &r.m[0], *off = &r.m[1], *map = &r.m[2];
    int ok = map->best <= fmin(on->best, off->best) && map->best <= TARGET_RMSE_DEG;
    printf("| %s | %.3f / %.3f | %.3f | %.3f / %.3f | %.3f | %.3f / %.3f | %.3f | %d%s | %.1f, %.1f, %.1f | %s |\n",
           TRIALS[i], on->lag0, on->best, on->cpu, off->lag0, off->best, off->cpu, map->lag0, map->best, map->cpu,
           r.iterations, r.converged ? "" : " (not converged)", 1e3 * on->lag, 1e3 * off->lag, 1e3 * map->lag,
           ok ? "ok" : "FAIL");
    fflush(stdout);
    *target_bad |= !ok;
  }
  printf("\nTarget: MAP RMSE <= min(filter online, filter offline) and <= %.1f deg on every trial, at the best lag. "
         "A lag > 0 means the estimate is late.\n\n",
         TARGET_RMSE_DEG);
  return bad;
}

/* ---- simulated single sensors ----------------------------------------------- */

/* A small deterministic generator for the gyroscope errors (splitmix64). */
static double uniform_pm1(uint64_t *x) {
  uint64_t z = (*x += 0x9E3779B97F4A7C15ULL);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  z ^= z >> 31;
  return 2.0 * ((double)(z >> 11) / 9007199254740992.0) - 1.0;
}

/* One sensor of a simulation as a recording of the single-sensor body (its
 * sensor named "imu") and its truth as a track; with gyro_errors the
 * gyroscope is multiplied by I + M (M as SIM_GYRO_*, seeded by seed). */
static int sim_sensor(const mocap_sim_result *sim, size_t s, int gyro_errors, uint64_t seed, mocap_recording **rec,
                      mocap_eval_track **ref) {
  const char *names[1] = {"imu"};
  size_t n = sim->n_samples, ns = sim->n_sensors;
  if (mocap_recording_create(1, n, sim->rec->rate_hz, names, 0, rec) ||
      mocap_eval_track_create(n, 0, "imu", "truth", ref))
    return 1;
  memcpy((*rec)->acc, MOCAP_REC_ACC(sim->rec, s, 0), n * 3 * sizeof(double));
  memcpy((*rec)->gyr, MOCAP_REC_GYR(sim->rec, s, 0), n * 3 * sizeof(double));
  if (gyro_errors) {
    double M[9];
    for (int i = 0; i < 9; ++i) M[i] = (i % 4 == 0 ? SIM_GYRO_SCALE : SIM_GYRO_CROSS) * uniform_pm1(&seed);
    for (size_t k = 0; k < n; ++k) {
      double *g = (*rec)->gyr + 3 * k, e[3];
      mocap_mat3_mulv(M, g, e);
      mocap_vec3_add(g, e, g);
    }
  }
  for (size_t k = 0; k < n; ++k) {
    (*ref)->time[k] = sim->time[k];
    memcpy((*ref)->quat + 4 * k, sim->sensor_quat + (k * ns + s) * 4, 4 * sizeof(double));
  }
  return 0;
}

static int case_sim(const mocap_body *single, int repeat) {
  static const mocap_sim_motion motions[3] = {MOCAP_SIM_WALK, MOCAP_SIM_JOG, MOCAP_SIM_SQUAT};
  static const char *const lower_sensors[3] = {"pelvis_imu", "r_lower_leg_imu", "r_foot_imu"};
  char path[4096];
  snprintf(path, sizeof path, "%s/models/lower_body.json", MOCAP_SOURCE_DIR);
  mocap_body *lower = NULL;
  mocap_error err;
  if (mocap_body_load(path, &lower, &err)) {
    fprintf(stderr, "bench_broad: %s\n", err.msg);
    return 1;
  }
  printf("## Simulated single sensors: %.0f s, IMU %.0f Hz, MTw noise, MAP at %.0f Hz; inclination RMSE against the "
         "truth over all samples, deg (no lag)\n\n",
         SIM_DURATION_S, SIM_RATE_HZ, SIM_MAP_RATE_HZ);
  printf("| motion | sensor | seed | gyroscope | filter online | filter offline | MAP | MAP iterations |\n");
  printf("|---|---|---|---|---|---|---|---|\n");
  int bad = 0, cnt[2] = {0, 0}, max_it = 0;
  double sum[2][3] = {{0, 0, 0}, {0, 0, 0}};
  for (int mi = 0; mi < 3; ++mi)
    for (int b = 0; b < 2; ++b)
      for (unsigned seed = 1; seed <= 2; ++seed) {
        mocap_sim_options so = mocap_sim_options_default();
        so.motion = motions[mi];
        so.duration_s = SIM_DURATION_S;
        so.imu_rate_hz = SIM_RATE_HZ;
        so.noise = MOCAP_SIM_NOISE_MTW;
        so.seed = seed;
        mocap_sim_result *sim = NULL;
        if (mocap_sim_run(b ? lower : single, &so, &sim, &err)) {
          fprintf(stderr, "bench_broad: simulate: %s\n", err.msg);
          bad = 1;
          continue;
        }
        for (int si = 0; si < (b ? 3 : 1); ++si)
          for (int ge = 0; ge < 2; ++ge) {
            const char *sname = b ? lower_sensors[si] : "single body";
            size_t s = b ? (size_t)mocap_body_find_sensor(lower, lower_sensors[si]) : 0;
            mocap_recording *rec = NULL;
            mocap_eval_track *ref = NULL;
            result r;
            snprintf(g_trial, sizeof g_trial, "sim_%s_%s_%u%s", mocap_sim_motion_name(motions[mi]),
                     b ? lower_sensors[si] : "single", seed, ge ? "_mems" : "");
            if (sim_sensor(sim, s, ge, 1000 * seed + 10 * (uint64_t)mi + (uint64_t)si, &rec, &ref) ||
                run_all(single, rec, ref, SIM_MAP_RATE_HZ, repeat, &r)) {
              printf("| %s | %s | %u | %s | failed | | | |\n", mocap_sim_motion_name(motions[mi]), sname, seed,
                     ge ? "MEMS errors" : "ideal");
              bad = 1;
            } else {
              printf("| %s | %s | %u | %s | %.3f | %.3f | %.3f | %d%s |\n", mocap_sim_motion_name(motions[mi]), sname,
                     seed, ge ? "MEMS errors" : "ideal", r.m[0].lag0, r.m[1].lag0, r.m[2].lag0, r.iterations,
                     r.converged ? "" : " (not converged)");
              for (int c = 0; c < 3; ++c) sum[ge][c] += r.m[c].lag0 * r.m[c].lag0;
              ++cnt[ge];
              if (r.iterations > max_it) max_it = r.iterations;
            }
            fflush(stdout);
            mocap_recording_destroy(&rec);
            mocap_eval_track_destroy(&ref);
          }
        mocap_sim_destroy(&sim);
      }
  for (int ge = 0; ge < 2; ++ge)
    if (cnt[ge])
      printf("| all (RMS) | | | %s | %.3f | %.3f | %.3f | at most %d |\n", ge ? "MEMS errors" : "ideal",
             sqrt(sum[ge][0] / cnt[ge]), sqrt(sum[ge][1] / cnt[ge]), sqrt(sum[ge][2] / cnt[ge]), max_it);
  printf("\n");
  mocap_body_destroy(&lower);
  return bad;
}

/* ---- command line ------------------------------------------------------------ */

static int usage(void) {
  fprintf(stderr,
          "usage: bench_broad [--case broad|sim|all] [--data DIR] [--rate HZ] [--max-lag S] [--check] [--repeat N]\n"
          "                   [--dump DIR] [--verbose] [--no-free] [--no-still] [--no-stance] [--gyro-rw D] [--ma-tau S] [--ma X] [--ma-dyn X]\n"
          "                   [--acc-sigma X] [--acc-loss none|huber|cauchy] [--noise FILE] [--f-tau S]\n"
          "                   [--f-offline-tau S] [--f-sigma-motion D] [--f-no-motion-bias]\n");
  return 2;
}

int main(int argc, char **argv) {
  char dir[4096];
  snprintf(dir, sizeof dir, "%s/../shared/data/broad", MOCAP_SOURCE_DIR);
  double rate = DEFAULT_MAP_RATE_HZ;
  int check = 0, repeat = 1;
  const char *which = "broad";
  g_fo = mocap_filter_options_default(BROAD_RATE_HZ);
  g_eo = mocap_estimator_options_default();
  g_incl = mocap_eval_inclination_options_default();
  g_incl.max_lag_s = DEFAULT_MAX_LAG_S;
  for (int i = 1; i < argc; ++i) {
    const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
    int used = 1; /* the option took the next argument */
    if (!strcmp(a, "--check") || !strcmp(a, "--verbose") || !strcmp(a, "--no-free") || !strcmp(a, "--f-no-motion-bias") ||
        !strcmp(a, "--no-still") || !strcmp(a, "--no-stance")) {
      used = 0;
      if (!strcmp(a, "--check")) check = 1;
      if (!strcmp(a, "--verbose")) g_verbose = 1;
      if (!strcmp(a, "--no-free")) g_eo.free_sensor.mode = MOCAP_FREE_SENSOR_OFF;
      if (!strcmp(a, "--f-no-motion-bias")) g_fo.motion_bias = 0;
      if (!strcmp(a, "--no-still")) g_eo.use_still = 0;
      if (!strcmp(a, "--no-stance")) g_eo.use_stance = 0;
    } else if (!v) {
      return usage();
    } else if (!strcmp(a, "--case")) {
      which = v;
    } else if (!strcmp(a, "--data")) {
      snprintf(dir, sizeof dir, "%s", v);
    } else if (!strcmp(a, "--rate")) {
      rate = atof(v);
    } else if (!strcmp(a, "--max-lag")) {
      g_incl.max_lag_s = atof(v);
    } else if (!strcmp(a, "--repeat")) {
      repeat = atoi(v);
    } else if (!strcmp(a, "--dump")) {
      g_dump = v;
    } else if (!strcmp(a, "--gyro-rw")) {
      g_eo.free_sensor.gyro_rw = atof(v) * MOCAP_FILTER_DEG;
    } else if (!strcmp(a, "--ma-tau")) {
      g_eo.free_sensor.mean_acc_tau = atof(v);
    } else if (!strcmp(a, "--ma")) {
      g_eo.free_sensor.mean_acc = atof(v);
    } else if (!strcmp(a, "--ma-dyn")) {
      g_eo.free_sensor.mean_acc_dyn = atof(v);
    } else if (!strcmp(a, "--acc-sigma")) {
      g_eo.acc_prior_sigma = atof(v);
    } else if (!strcmp(a, "--acc-loss")) {
      g_eo.acc_prior_loss.type = !strcmp(v, "huber")    ? MOCAP_LOSS_HUBER
                                 : !strcmp(v, "cauchy") ? MOCAP_LOSS_CAUCHY
                                                        : MOCAP_LOSS_NONE;
      g_eo.acc_prior_loss.scale = 1.0;
    } else if (!strcmp(a, "--noise")) {
      mocap_error err;
      if (mocap_noise_load(v, &g_eo.noise, &err)) {
        fprintf(stderr, "bench_broad: %s\n", err.msg);
        return 2;
      }
    } else if (!strcmp(a, "--f-tau")) {
      g_fo.tau_acc = atof(v);
    } else if (!strcmp(a, "--f-offline-tau")) {
      g_fo.offline_tau_acc = atof(v);
    } else if (!strcmp(a, "--f-sigma-motion")) {
      g_fo.bias_sigma_motion = atof(v) * MOCAP_FILTER_DEG;
    } else {
      return usage();
    }
    i += used;
  }
  int do_broad = !strcmp(which, "broad") || !strcmp(which, "all"), do_sim = !strcmp(which, "sim") || !strcmp(which, "all");
  if ((!do_broad && !do_sim) || repeat < 1 || repeat > MAX_REPEAT || !(rate > 0) || !(g_incl.max_lag_s >= 0)) {
    fprintf(stderr, "bench_broad: --case broad|sim|all, --repeat 1..%d, --rate > 0, --max-lag >= 0\n", MAX_REPEAT);
    return 2;
  }
  mocap_error err;
  if (mocap_estimator_options_validate(&g_eo, &err) || mocap_filter_options_validate(&g_fo, &err)) {
    fprintf(stderr, "bench_broad: %s\n", err.msg);
    return 2;
  }
  char path[4096];
  snprintf(path, sizeof path, "%s/models/single_imu.json", MOCAP_SOURCE_DIR);
  mocap_body *body = NULL;
  if (mocap_body_load(path, &body, &err)) {
    fprintf(stderr, "bench_broad: %s\n", err.msg);
    return 1;
  }
  printf("## libmocap bench_broad: single-sensor inclination, filter (online, offline) and MAP (models/single_imu.json)\n\n");
  int bad = 0, target_bad = 0;
  if (do_sim) bad |= case_sim(body, repeat);
  if (do_broad) {
    struct stat sb;
    if (stat(dir, &sb) != 0 || !S_ISDIR(sb.st_mode)) {
      fprintf(stderr, "bench_broad: SKIP: %s is absent\n", dir);
      mocap_body_destroy(&body);
      return check ? SKIP_EXIT : 1;
    }
    bad |= case_broad(dir, body, rate, repeat, &target_bad);
  }
  mocap_body_destroy(&body);
  return bad || (check && target_bad);
}
