/* bench_unseen.c: recordings like the ones we have not seen (issue 11):
 * no still start, still phases in the middle, sensors mounted any way,
 * device-style output at 40-60 Hz, many minutes; the whole pipeline a user
 * runs (calibrate from the template, then solve) on simulated data, scored
 * against the simulator's truth. Prints markdown tables on stdout; progress
 * and errors go to stderr.
 *
 *   bench_unseen [--case mixed|fullbody|existing|all] [--seeds 1,2,3]
 *                [--minutes M] [--rate HZ] [--threads N]
 *
 *  mixed     lower body, `mixed` motion, 11 minutes (--minutes), 40 Hz device
 *            output (600 Hz inside), no still start, random mountings, MTw
 *            noise, seeds 1-3; `mocap calibrate` on the template, then the
 *            solve at 20 Hz (--rate) with default options. Targets: converged
 *            within 20 iterations, knee flexion RMSE <= 1.5 deg, every joint
 *            angle <= 3 deg, the final sensor-to-segment rotations within 2
 *            deg of the truth, <= 120 CPU s per solve.
 *  fullbody  the same for the full body, 5 minutes, 60 Hz output, solved at
 *            30 Hz: within 20 iterations, every joint angle <= 4 deg; the
 *            anatomical excursions of the estimate (anatomy.h) are counted.
 *  existing  the lower-body walks of the earlier issues: walk37 (seeds 1-3),
 *            5 and 10 minutes (seed 1), IMU 120 Hz, solved at 30 Hz: their
 *            iterations (they must not grow) and convergence.
 *
 * CPU seconds are the process's (clock_gettime CLOCK_PROCESS_CPUTIME_ID) over
 * the solve alone; the machine may be shared, so wall times are given too. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <mocap/mocap.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "bench_util.h"

#define TARGET_ITER 20
#define TARGET_KNEE_DEG 1.5
#define TARGET_LOWER_ANGLE_DEG 3.0
#define TARGET_FULL_ANGLE_DEG 4.0
#define TARGET_CALIB_DEG 2.0
#define TARGET_CPU_S 120.0
#define MAX_SEEDS 8

/* Largest rotation (deg) between the two bodies' q^{BS}. */
static double calib_error_deg(const mocap_body *a, const mocap_body *b) {
  double worst = 0.0;
  for (size_t s = 0; s < a->n_sensors; ++s) worst = fmax(worst, mocap_quat_angle_between(a->sensors[s].q_bs, b->sensors[s].q_bs));
  return worst / MOCAP_DEG2RAD;
}

typedef struct result {
  int ok, iterations, converged;
  double cpu, wall, t_calib, t_sim;
  double knee_r, knee_l, worst_angle;
  char worst_name[96];
  double calib_deg, final_deg;     /* calibrate's and the final rotation error vs truth */
  size_t excursions;
  char selfcal[24];
  char msg[MOCAP_ERROR_MAX + 32];
} result;

typedef struct scenario {
  const char *model;
  mocap_sim_motion motion;
  double duration_s, imu_rate, device_rate, opt_rate;
  int no_still_start, random_mount, calibrate;
} scenario;

static double rmse_of(const mocap_compare_result *c, const char *joint, const char *angle) {
  for (size_t i = 0; i < c->n_columns; ++i)
    if (!strcmp(c->joint[i], joint) && !strcmp(c->angle[i], angle)) return c->rmse_deg[i];
  return NAN;
}

static int g_threads = 0;

static void run_one(const scenario *sc, uint64_t seed, result *r) {
  memset(r, 0, sizeof *r);
  mocap_body *tmpl = bench_load_model("bench_unseen", sc->model);
  mocap_sim_options so = mocap_sim_options_default();
  so.motion = sc->motion;
  so.duration_s = sc->duration_s;
  so.imu_rate_hz = sc->imu_rate;
  so.device_rate_hz = sc->device_rate;
  so.noise = MOCAP_SIM_NOISE_MTW;
  so.seed = seed;
  so.no_still_start = sc->no_still_start;
  so.mounting = sc->random_mount ? MOCAP_SIM_MOUNT_RANDOM : MOCAP_SIM_MOUNT_TEMPLATE;
  mocap_sim_result *sim = NULL;
  mocap_body *cal = NULL, *fin = NULL;
  mocap_calib_report *rep = NULL;
  mocap_estimator *e = NULL;
  mocap_table *est = NULL, *truth = NULL;
  mocap_compare_result *cmp = NULL;
  mocap_error err;
  double t0 = bench_wall_s();
  if (mocap_sim_run(tmpl, &so, &sim, &err)) {
    snprintf(r->msg, sizeof r->msg, "simulate: %s", err.msg);
    goto out;
  }
  r->t_sim = bench_wall_s() - t0;
  const mocap_body *solve_body = tmpl;
  if (sc->calibrate) {
    t0 = bench_wall_s();
    mocap_calib_options co = mocap_calib_options_default();
    if (mocap_calib_run(tmpl, sim->rec, NULL, &co, &cal, &rep, &err)) {
      snprintf(r->msg, sizeof r->msg, "calibrate: %s", err.msg);
      goto out;
    }
    r->t_calib = bench_wall_s() - t0;
    r->calib_deg = calib_error_deg(sim->truth_body, cal);
    solve_body = cal;
  }
  mocap_estimator_options eo = mocap_estimator_options_default();
  eo.rate_hz = sc->opt_rate;
  if (mocap_estimator_create(solve_body, sim->rec, &eo, &e, &err)) {
    snprintf(r->msg, sizeof r->msg, "estimator: %s", err.msg);
    goto out;
  }
  mocap_estimator_usage u;
  mocap_estimator_usage_get(e, &u);
  snprintf(r->selfcal, sizeof r->selfcal, "%s", mocap_selfcal_name(u.self_calibration));
  mocap_gn_options go = mocap_gn_options_default();
  (void)g_threads;
  mocap_gn_summary sum;
  const double c0 = bench_cpu_s(), w0 = bench_wall_s();
  int st = mocap_gn_solve(mocap_estimator_problem(e), &go, &sum, &err);
  r->cpu = bench_cpu_s() - c0;
  r->wall = bench_wall_s() - w0;
  if (st != MOCAP_OK && st != MOCAP_NOT_CONVERGED) {
    snprintf(r->msg, sizeof r->msg, "solve: %s", err.msg);
    goto out;
  }
  r->iterations = sum.iterations;
  r->converged = sum.converged;
  if (mocap_estimator_body(e, &fin) == MOCAP_OK) r->final_deg = calib_error_deg(sim->truth_body, fin);
  const size_t N = mocap_estimator_num_steps(e), k = (size_t)lround(sc->imu_rate / sc->opt_rate);
  if (mocap_estimator_joint_angles(e, &est) || !(truth = bench_truth_angles(tmpl, sim, N, k)) ||
      mocap_compare_angles(est, truth, -INFINITY, INFINITY, &cmp, &err)) {
    snprintf(r->msg, sizeof r->msg, "compare failed");
    goto out;
  }
  r->knee_r = rmse_of(cmp, "r_knee", "flexion");
  r->knee_l = rmse_of(cmp, "l_knee", "flexion");
  for (size_t i = 0; i < cmp->n_columns; ++i)
    if (cmp->rmse_deg[i] > r->worst_angle) {
      r->worst_angle = cmp->rmse_deg[i];
      snprintf(r->worst_name, sizeof r->worst_name, "%s.%s", cmp->joint[i], cmp->angle[i]);
    }
  mocap_anatomy_angle *an = NULL;
  if (mocap_anatomy_check(tmpl, est, &an, &r->excursions, NULL) == MOCAP_OK) free(an);
  r->ok = 1;
out:
  if (!r->ok) fprintf(stderr, "bench_unseen: %s seed %llu: %s\n", sc->model, (unsigned long long)seed, r->msg);
  mocap_compare_result_destroy(&cmp);
  mocap_table_destroy(&est);
  mocap_table_destroy(&truth);
  mocap_estimator_destroy(&e);
  mocap_body_destroy(&fin);
  mocap_body_destroy(&cal);
  mocap_calib_report_destroy(&rep);
  mocap_sim_destroy(&sim);
  mocap_body_destroy(&tmpl);
}

static int pipeline_case(const char *title, const scenario *sc, const uint64_t *seeds, size_t n_seeds, double angle_target,
                         int lower) {
  printf("## %s\n\n", title);
  printf("%s, `%s`, %.0f s, %g Hz output (%g Hz inside), %s, %s mountings, MTw noise; %s, solved at %g Hz.\n\n", sc->model,
         mocap_sim_motion_name(sc->motion), sc->duration_s, sc->imu_rate, sc->device_rate,
         sc->no_still_start ? "no still start" : "a still start", sc->random_mount ? "random" : "template",
         sc->calibrate ? "`mocap calibrate` on the template" : "the true body", sc->opt_rate);
  printf("| seed | converged | iterations | solve CPU s | solve wall s | calibrate s | self-cal | knee flexion RMSE r / l deg "
         "| worst angle RMSE deg | calib. error deg (calibrate / final) | anatomical excursions |\n");
  printf("|---|---|---|---|---|---|---|---|---|---|---|\n");
  int bad = 0;
  result r[MAX_SEEDS];
  for (size_t i = 0; i < n_seeds; ++i) {
    fprintf(stderr, "bench_unseen: %s seed %llu...\n", sc->model, (unsigned long long)seeds[i]);
    run_one(sc, seeds[i], &r[i]);
    if (!r[i].ok) {
      printf("| %llu | failed: %s |||||||||\n", (unsigned long long)seeds[i], r[i].msg);
      bad = 1;
      continue;
    }
    printf("| %llu | %s | %d | %.1f | %.1f | %.1f | %s | %.2f / %.2f | %.2f (%s) | %.2f / %.2f | %zu |\n",
           (unsigned long long)seeds[i], r[i].converged ? "yes" : "no", r[i].iterations, r[i].cpu, r[i].wall,
           r[i].t_calib, r[i].selfcal, r[i].knee_r, r[i].knee_l, r[i].worst_angle, r[i].worst_name, r[i].calib_deg,
           r[i].final_deg, r[i].excursions);
    fflush(stdout);
  }
  printf("\nTargets:\n\n");
  for (size_t i = 0; i < n_seeds; ++i) {
    if (!r[i].ok) continue;
    const unsigned long long sd = (unsigned long long)seeds[i];
    printf("- seed %llu: %s converged within %d iterations (%d)\n", sd,
           r[i].converged && r[i].iterations <= TARGET_ITER ? "PASS" : "FAIL", TARGET_ITER, r[i].iterations);
    if (lower) {
      const double kn = fmax(r[i].knee_r, r[i].knee_l);
      printf("- seed %llu: %s knee flexion RMSE %.2f <= %.1f deg\n", sd, kn <= TARGET_KNEE_DEG ? "PASS" : "FAIL", kn,
             TARGET_KNEE_DEG);
      printf("- seed %llu: %s sensor-to-segment rotations within %.1f deg (%.2f)\n", sd,
             r[i].final_deg <= TARGET_CALIB_DEG ? "PASS" : "FAIL", TARGET_CALIB_DEG, r[i].final_deg);
      printf("- seed %llu: %s %.1f CPU s per solve <= %.0f\n", sd, r[i].cpu <= TARGET_CPU_S ? "PASS" : "FAIL", r[i].cpu,
             TARGET_CPU_S);
    }
    printf("- seed %llu: %s every joint angle RMSE <= %.1f deg (worst %.2f, %s)\n", sd,
           r[i].worst_angle <= angle_target ? "PASS" : "FAIL", angle_target, r[i].worst_angle, r[i].worst_name);
  }
  printf("\n");
  return bad;
}

static int existing_case(void) {
  printf("## Existing cases\n\nlower_body, `walk`, IMU 120 Hz, a still start, the true body, solved at 30 Hz.\n\n");
  printf("| case | seed | converged | iterations | solve CPU s | worst angle RMSE deg |\n|---|---|---|---|---|---|\n");
  const struct {
    const char *name;
    double s;
    uint64_t seed;
  } cases[] = {{"walk37", 37, 1}, {"walk37", 37, 2}, {"walk37", 37, 3}, {"5 minutes", 300, 1}, {"10 minutes", 600, 1}};
  int bad = 0;
  for (size_t i = 0; i < sizeof cases / sizeof cases[0]; ++i) {
    scenario sc = {"lower_body", MOCAP_SIM_WALK, cases[i].s, 120.0, 0.0, 30.0, 0, 0, 0};
    result r;
    fprintf(stderr, "bench_unseen: %s seed %llu...\n", cases[i].name, (unsigned long long)cases[i].seed);
    run_one(&sc, cases[i].seed, &r);
    if (!r.ok) {
      printf("| %s | %llu | failed: %s ||||\n", cases[i].name, (unsigned long long)cases[i].seed, r.msg);
      bad = 1;
      continue;
    }
    printf("| %s | %llu | %s | %d | %.1f | %.2f (%s) |\n", cases[i].name, (unsigned long long)cases[i].seed,
           r.converged ? "yes" : "no", r.iterations, r.cpu, r.worst_angle, r.worst_name);
    fflush(stdout);
  }
  printf("\n");
  return bad;
}

int main(int argc, char **argv) {
  const char *which = "all";
  uint64_t seeds[MAX_SEEDS] = {1, 2, 3};
  size_t n_seeds = 3;
  double minutes = -1, rate = -1;
  for (int i = 1; i < argc; ++i) {
    if (!strcmp(argv[i], "--case") && i + 1 < argc) which = argv[++i];
    else if (!strcmp(argv[i], "--seeds") && i + 1 < argc) {
      n_seeds = 0;
      for (char *t = strtok(argv[++i], ","); t && n_seeds < MAX_SEEDS; t = strtok(NULL, ","))
        seeds[n_seeds++] = strtoull(t, NULL, 10);
    } else if (!strcmp(argv[i], "--minutes") && i + 1 < argc) minutes = atof(argv[++i]);
    else if (!strcmp(argv[i], "--rate") && i + 1 < argc) rate = atof(argv[++i]);
    else if (!strcmp(argv[i], "--threads") && i + 1 < argc) g_threads = atoi(argv[++i]);
    else {
      fprintf(stderr, "usage: bench_unseen [--case mixed|fullbody|existing|all] [--seeds 1,2,3] [--minutes M] [--rate HZ]\n");
      return 2;
    }
  }
  int all = !strcmp(which, "all"), bad = 0;
  printf("# libmocap bench_unseen\n\n");
  if (all || !strcmp(which, "mixed")) {
    scenario sc = {"lower_body", MOCAP_SIM_MIXED, minutes > 0 ? 60 * minutes : 660, 40.0, 600.0, rate > 0 ? rate : 20.0,
                   1, 1, 1};
    bad |= pipeline_case("Lower body, mixed, 11 minutes", &sc, seeds, n_seeds, TARGET_LOWER_ANGLE_DEG, 1);
  }
  if (all || !strcmp(which, "fullbody")) {
    scenario sc = {"full_body", MOCAP_SIM_MIXED, minutes > 0 ? 60 * minutes : 300, 60.0, 600.0, rate > 0 ? rate : 30.0,
                   1, 1, 1};
    bad |= pipeline_case("Full body, mixed, 5 minutes", &sc, seeds, n_seeds, TARGET_FULL_ANGLE_DEG, 0);
  }
  if (all || !strcmp(which, "existing")) bad |= existing_case();
  return bad;
}
