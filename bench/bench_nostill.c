/* bench_nostill.c: is a poor solve of a recording without a still phase the
 * MAP optimum or the solver's failure to reach it? (docs/model.md, "Without
 * a still phase".) Simulates a lower-body recording, builds the estimator,
 * and solves from the estimator's own initial point or from the simulator's
 * truth (turned about the vertical and moved so that the root sensor's
 * step-0 heading and position are the gauges' values). Prints the cost by
 * term at the start and at the end, each sensor's step-0 tilt and heading
 * error, the gyroscope-bias errors, the iterations and the joint-angle RMSE
 * against the truth. A diagnostic, not a benchmark of speed.
 *
 *   bench_nostill [--motion walk|jog|...] [--seed S] [--duration D]
 *                 [--imu-rate HZ] [--rate HZ] [--iterations N] [--still-start]
 *                 [--no-mag] [--from-truth] [--no-stance] [--no-mean-acc]
 *                 [--correction-below X] [--log]
 *
 * --no-mag drops the MAGN channels; --log prints every iteration with the
 * largest change of each kind of block (sp/sv/sq sensor p, v, q; m the mean
 * acceleration; gp/gq segment p, q; bias) and the step where it is. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <mocap/mocap.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bench_util.h"

#define MAX_KINDS 32

static const char *term_name(mocap_cost_fn f) {
  static const struct {
    mocap_cost_fn fn;
    const char *name;
  } names[] = {{mocap_term_dynamics_eval, "dynamics"},       {mocap_term_placement_pos_eval, "place_pos"},
               {mocap_term_placement_ori_eval, "place_ori"},  {mocap_term_placement_pos_cal_eval, "place_pos_cal"},
               {mocap_term_placement_ori_cal_eval, "place_ori_cal"}, {mocap_term_hinge_eval, "hinge"},
               {mocap_term_ori_prior_eval, "ori_prior"},      {mocap_term_vec_prior_eval, "vec_prior"},
               {mocap_term_mean_acc_eval, "mean_acc"},        {mocap_term_magnetometer_eval, "mag"},
               {mocap_term_rel_ori_eval, "rel_ori"},          {mocap_term_acc_prior_eval, "acc_prior"}};
  for (size_t i = 0; i < sizeof names / sizeof names[0]; ++i)
    if (names[i].fn == f) return names[i].name;
  return "?";
}

/* The cost of each kind of term (by callback), 1/2 |r|^2 without losses. */
static void cost_by_term(const char *label, mocap_problem *P) {
  mocap_cost_fn fns[MAX_KINDS];
  double cost[MAX_KINDS];
  int n_kinds = 0, nr = mocap_problem_num_residual_blocks(P);
  double r[64], *params[16];
  for (int i = 0; i < nr; ++i) {
    mocap_term_info ti;
    mocap_problem_residual_info(P, i, &ti);
    for (int b = 0; b < ti.n_blocks; ++b) {
      mocap_block_info bi;
      mocap_problem_block_info(P, ti.blocks[b], &bi);
      params[b] = bi.values;
    }
    ti.fn(ti.user, params, r, NULL);
    double c = 0.0;
    for (int k = 0; k < ti.n_residuals; ++k) c += 0.5 * r[k] * r[k];
    int j = 0;
    while (j < n_kinds && fns[j] != ti.fn) ++j;
    if (j == n_kinds && n_kinds < MAX_KINDS) fns[n_kinds] = ti.fn, cost[n_kinds++] = 0.0;
    if (j < n_kinds) cost[j] += c;
  }
  printf("%s:", label);
  for (int j = 0; j < n_kinds; ++j) printf(" %s %.4g", term_name(fns[j]), cost[j]);
  printf("\n");
}

/* Overwrites the estimator's variables with the truth at its steps, turned by
 * psi about z and moved so the root sensor's step-0 pose matches the gauges. */
static void set_truth(mocap_estimator *e, const mocap_sim_result *sim, const mocap_body *body, size_t k) {
  mocap_problem *P = mocap_estimator_problem(e);
  const size_t N = mocap_estimator_num_steps(e), ns = body->n_sensors, nseg = body->n_segments;
  const size_t per = 3 * ns + 1 + 2 * nseg;
  size_t r = 0;
  for (size_t s = 0; s < ns; ++s)
    if (body->sensors[s].segment == body->root) r = s;
  /* Heading of the estimator's root sensor at step 0 against the truth's. */
  double Re[9], Rt[9];
  mocap_quat_to_rotmat(mocap_estimator_sensor_quat(e, 0, r), Re);
  mocap_quat_to_rotmat(sim->sensor_quat + 4 * r, Rt);
  double sn = 0.0, cs = 0.0;
  for (int i = 0; i < 3; ++i) {
    sn += Rt[i] * Re[3 + i] - Rt[3 + i] * Re[i];
    cs += Rt[i] * Re[i] + Rt[3 + i] * Re[3 + i];
  }
  double qz[4], axis[3] = {0, 0, 1}, off[3], p0[3];
  mocap_quat_from_axis_angle(axis, atan2(sn, cs), qz);
  mocap_quat_rotate(qz, sim->sensor_pos + 3 * r, p0);
  const double *pe = mocap_estimator_sensor_pos(e, 0, r);
  for (int a = 0; a < 3; ++a) off[a] = pe[a] - p0[a];
  mocap_block_info bi;
  for (size_t t = 0; t < N; ++t) {
    const size_t i = t * k;
    for (size_t s = 0; s < ns; ++s) {
      mocap_problem_block_info(P, (int)(t * per + 3 * s), &bi);
      mocap_quat_rotate(qz, sim->sensor_pos + 3 * (i * ns + s), bi.values);
      for (int a = 0; a < 3; ++a) bi.values[a] += off[a];
      mocap_problem_block_info(P, (int)(t * per + 3 * s + 1), &bi);
      mocap_quat_rotate(qz, sim->sensor_vel + 3 * (i * ns + s), bi.values);
      mocap_problem_block_info(P, (int)(t * per + 3 * s + 2), &bi);
      mocap_quat_mul(qz, sim->sensor_quat + 4 * (i * ns + s), bi.values);
    }
    mocap_problem_block_info(P, (int)(t * per + 3 * ns), &bi);
    memset(bi.values, 0, 3 * sizeof(double));
    for (size_t j = 0; j < nseg; ++j) {
      mocap_problem_block_info(P, (int)(t * per + 3 * ns + 1 + 2 * j), &bi);
      mocap_quat_rotate(qz, sim->seg_pos + 3 * (i * nseg + j), bi.values);
      for (int a = 0; a < 3; ++a) bi.values[a] += off[a];
      mocap_problem_block_info(P, (int)(t * per + 3 * ns + 2 + 2 * j), &bi);
      mocap_quat_mul(qz, sim->seg_quat + 4 * (i * nseg + j), bi.values);
    }
  }
  for (size_t s = 0; s < ns; ++s) {
    mocap_problem_block_info(P, (int)(N * per + s), &bi);
    memcpy(bi.values, sim->gyro_bias + 3 * s, 3 * sizeof(double));
  }
}

/* Each sensor's orientation at step t against the truth: its tilt error and its
 * heading error, both after the global turn that aligns the root sensor. */
static void sensor_errors(mocap_estimator *e, const mocap_sim_result *sim, const mocap_body *body, size_t t, size_t k) {
  const size_t ns = body->n_sensors;
  size_t r = 0;
  for (size_t s = 0; s < ns; ++s)
    if (body->sensors[s].segment == body->root) r = s;
  double qe[4], qt[4], qc[4], d[4];
  /* global turn about z: the root's heading */
  {
    double Re[9], Rt[9], sn = 0, cs = 0, axis[3] = {0, 0, 1};
    mocap_quat_to_rotmat(mocap_estimator_sensor_quat(e, t, r), Re);
    mocap_quat_to_rotmat(sim->sensor_quat + 4 * (t * k * ns + r), Rt);
    for (int i = 0; i < 3; ++i) {
      sn += Rt[i] * Re[3 + i] - Rt[3 + i] * Re[i];
      cs += Rt[i] * Re[i] + Rt[3 + i] * Re[3 + i];
    }
    mocap_quat_from_axis_angle(axis, atan2(sn, cs), d);
  }
  printf("   step %zu sensors (tilt, heading deg):", t);
  for (size_t s = 0; s < ns; ++s) {
    mocap_quat_mul(d, sim->sensor_quat + 4 * (t * k * ns + s), qt);
    memcpy(qe, mocap_estimator_sensor_quat(e, t, s), sizeof qe);
    double z[3] = {0, 0, 1}, ze[3], zt[3], ce[3], ct[3];
    mocap_quat_conj(qe, qc);
    mocap_quat_rotate(qc, z, ze);
    mocap_quat_conj(qt, qc);
    mocap_quat_rotate(qc, z, zt);
    double tilt = acos(fmin(1.0, mocap_vec3_dot(ze, zt))) / MOCAP_DEG2RAD;
    double Re[9], Rt[9];
    mocap_quat_to_rotmat(qe, Re);
    mocap_quat_to_rotmat(qt, Rt);
    double sn = 0, cs = 0;
    for (int i = 0; i < 3; ++i) {
      sn += Rt[i] * Re[3 + i] - Rt[3 + i] * Re[i];
      cs += Rt[i] * Re[i] + Rt[3 + i] * Re[3 + i];
    }
    (void)ce, (void)ct;
    printf(" %s %.1f %.1f;", body->sensors[s].name, tilt, atan2(sn, cs) / MOCAP_DEG2RAD);
  }
  printf("\n");
  printf("   truth segment headings vs root at step %zu:", t);
  for (size_t j = 0; j < body->n_segments; ++j) {
    double Ra[9], Rb[9], sn = 0, cs = 0;
    mocap_quat_to_rotmat(sim->seg_quat + 4 * (t * k * body->n_segments + j), Ra);
    mocap_quat_to_rotmat(sim->seg_quat + 4 * (t * k * body->n_segments + (size_t)body->root), Rb);
    for (int i = 0; i < 3; ++i) {
      sn += Ra[i] * Rb[3 + i] - Ra[3 + i] * Rb[i];
      cs += Ra[i] * Rb[i] + Ra[3 + i] * Rb[3 + i];
    }
    printf(" %.1f", atan2(sn, cs) / MOCAP_DEG2RAD);
  }
  printf("\n");
}

static void report_biases(const char *label, mocap_estimator *e, const mocap_sim_result *sim, size_t ns) {
  printf("%s truth (deg/s):", label);
  for (size_t s = 0; s < ns; ++s) printf(" [%.3f %.3f %.3f]", sim->gyro_bias[3 * s] / MOCAP_DEG2RAD, sim->gyro_bias[3 * s + 1] / MOCAP_DEG2RAD, sim->gyro_bias[3 * s + 2] / MOCAP_DEG2RAD);
  printf("\n");
  printf("%s (deg/s, est-truth):", label);
  for (size_t s = 0; s < ns; ++s) {
    const double *b = mocap_estimator_gyro_bias(e, s), *bt = sim->gyro_bias + 3 * s;
    printf(" [%.3f %.3f %.3f]", (b[0] - bt[0]) / MOCAP_DEG2RAD, (b[1] - bt[1]) / MOCAP_DEG2RAD, (b[2] - bt[2]) / MOCAP_DEG2RAD);
  }
  printf("\n");
}

static void report_angles(const char *label, mocap_estimator *e, const mocap_body *body, const mocap_sim_result *sim) {
  mocap_table *est = NULL, *ref = NULL;
  mocap_compare_result *cmp = NULL;
  mocap_error err;
  if (mocap_estimator_joint_angles(e, &est) || mocap_angles_table(body, sim->n_samples, sim->time, sim->seg_quat, &ref) ||
      mocap_compare_angles(est, ref, -INFINITY, INFINITY, &cmp, &err)) {
    fprintf(stderr, "bench_nostill: comparison failed\n");
    exit(1);
  }
  printf("%s: worst %s.%s %.3f deg;", label, cmp->joint[cmp->worst_rmse_column], cmp->angle[cmp->worst_rmse_column],
         cmp->worst_rmse_deg);
  for (size_t c = 0; c < cmp->n_columns; ++c)
    if (!strncmp(cmp->joint[c], "r_", 2) && (strcmp(cmp->angle[c], "flexion") == 0 || strcmp(cmp->angle[c], "rotation") == 0))
      printf(" %s.%s %.2f", cmp->joint[c], cmp->angle[c], cmp->rmse_deg[c]);
  printf("\n");
  mocap_compare_result_destroy(&cmp);
  const double win[][2] = {{0, 0.1}, {0, 2}, {2, 10}, {10, 30}, {30, 1e9}};
  printf("   windows:");
  for (size_t w = 0; w < sizeof win / sizeof win[0]; ++w) {
    if (mocap_compare_angles(est, ref, win[w][0], win[w][1], &cmp, &err)) continue;
    printf(" [%g,%g] %s.%s %.2f;", win[w][0], win[w][1], cmp->joint[cmp->worst_rmse_column], cmp->angle[cmp->worst_rmse_column],
           cmp->worst_rmse_deg);
    mocap_compare_result_destroy(&cmp);
  }
  printf("\n");
  mocap_table_destroy(&est);
  mocap_table_destroy(&ref);
}

typedef struct snap {
  mocap_problem *P;
  size_t per, N, ns;
  double *prev;
} snap;

/* The largest change of each kind of block since the last iteration, and the
 * step where it is (kinds: sensor p, v, q per sensor slot mod 3, mean acc,
 * segment p, q, bias). */
static void snap_diff(snap *sn) {
  const int nb = mocap_problem_num_blocks(sn->P);
  double worst[8] = {0};
  int where[8] = {0};
  size_t off = 0;
  for (int b = 0; b < nb; ++b) {
    mocap_block_info bi;
    mocap_problem_block_info(sn->P, b, &bi);
    int kind;
    size_t in = (size_t)b % sn->per, t = (size_t)b / sn->per;
    if ((size_t)b >= sn->N * sn->per) kind = 7;
    else if (in < 3 * sn->ns) kind = (int)(in % 3);
    else if (in == 3 * sn->ns) kind = 3;
    else kind = 4 + (int)((in - 3 * sn->ns - 1) % 2);
    double d = 0.0;
    for (int i = 0; i < bi.size; ++i) {
      if (sn->prev[off + (size_t)i] == sn->prev[off + (size_t)i]) d = fmax(d, fabs(bi.values[i] - sn->prev[off + (size_t)i]));
      sn->prev[off + (size_t)i] = bi.values[i];
    }
    off += (size_t)bi.size;
    if (d > worst[kind]) worst[kind] = d, where[kind] = (int)t;
  }
  static const char *names[] = {"sp", "sv", "sq", "m", "gp", "gq", "b", "bias"};
  printf("     changes:");
  for (int k = 0; k < 8; ++k)
    if (k != 6) printf(" %s %.1e@%d", names[k], worst[k], where[k]);
  printf("\n");
}

static int log_iteration(void *user, const mocap_gn_iteration *it) {
  snap *sn = user;
  if (sn) snap_diff(sn);
  printf("  iter %2d cost %.9g |c| %.2e step %.2e s %g mu %.0e curvature %d\n", it->iteration, it->cost, it->max_violation,
         it->step_norm, it->step_size, it->damping, it->curvature);
  return 0;
}

int main(int argc, char **argv) {
  mocap_sim_options so = mocap_sim_options_default();
  so.motion = MOCAP_SIM_WALK;
  so.duration_s = 60.0;
  so.imu_rate_hz = 60.0;
  so.seed = 2;
  so.noise = MOCAP_SIM_NOISE_MTW;
  so.no_still_start = 1;
  double rate = 30.0;
  int from_truth = 0, iters = 50, no_mag = 0, no_stance = 0, no_mean_acc = 0, log = 0;
  double correction_below = -1.0;
  for (int i = 1; i < argc; ++i) {
    const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : "";
    if (!strcmp(a, "--motion")) so.motion = (mocap_sim_motion)mocap_sim_motion_parse(v), ++i;
    else if (!strcmp(a, "--seed")) so.seed = strtoull(v, NULL, 10), ++i;
    else if (!strcmp(a, "--duration")) so.duration_s = atof(v), ++i;
    else if (!strcmp(a, "--imu-rate")) so.imu_rate_hz = atof(v), ++i;
    else if (!strcmp(a, "--rate")) rate = atof(v), ++i;
    else if (!strcmp(a, "--iterations")) iters = atoi(v), ++i;
    else if (!strcmp(a, "--still-start")) so.no_still_start = 0;
    else if (!strcmp(a, "--from-truth")) from_truth = 1;
    else if (!strcmp(a, "--no-mag")) no_mag = 1;
    else if (!strcmp(a, "--no-stance")) no_stance = 1;
    else if (!strcmp(a, "--no-mean-acc")) no_mean_acc = 1;
    else if (!strcmp(a, "--log")) log = 1;
    else if (!strcmp(a, "--correction-below")) correction_below = atof(v), ++i;
    else {
      fprintf(stderr, "bench_nostill: unknown argument '%s'\n", a);
      return 2;
    }
  }
  mocap_body *body = bench_load_model("bench_nostill", "lower_body");
  mocap_sim_result *sim = NULL;
  mocap_error err;
  if (mocap_sim_run(body, &so, &sim, &err)) {
    fprintf(stderr, "bench_nostill: %s\n", err.msg);
    return 1;
  }
  double *mag = sim->rec->mag;
  if (no_mag) sim->rec->mag = NULL; /* a recording without MAGN channels */
  mocap_estimator_options eo = mocap_estimator_options_default();
  eo.rate_hz = rate;
  eo.use_mean_acc = !no_mean_acc;
  eo.use_stance = !no_stance;
  mocap_estimator *e = NULL;
  if (mocap_estimator_create(body, sim->rec, &eo, &e, &err)) {
    fprintf(stderr, "bench_nostill: %s\n", err.msg);
    return 1;
  }
  const size_t k = (size_t)lround(so.imu_rate_hz / rate);
  if (from_truth) set_truth(e, sim, body, k);
  mocap_problem *P = mocap_estimator_problem(e);
  double c0, v0;
  mocap_problem_evaluate(P, &c0, &v0);
  printf("start (%s): cost %.6g, max |c| %.3g\n", from_truth ? "truth" : "initial point", c0, v0);
  cost_by_term("  by term", P);
  report_angles("  angles", e, body, sim);
  sensor_errors(e, sim, body, 0, k);
  report_biases("  biases", e, sim, body->n_sensors);
  mocap_gn_options go = mocap_gn_options_default();
  go.max_iterations = iters;
  mocap_gn_summary sum;
  if (correction_below >= 0) go.correction_below = correction_below;
  snap sn = {P, 3 * body->n_sensors + 1 + 2 * body->n_segments, mocap_estimator_num_steps(e), body->n_sensors, NULL};
  {
    size_t tot = 0;
    for (int b = 0; b < mocap_problem_num_blocks(P); ++b) {
      mocap_block_info bi;
      mocap_problem_block_info(P, b, &bi);
      tot += (size_t)bi.size;
    }
    sn.prev = malloc(tot * sizeof *sn.prev);
    for (size_t i = 0; i < tot; ++i) sn.prev[i] = NAN;
  }
  if (log) go.callback = log_iteration, go.callback_user = &sn;
  mocap_gn_solve(P, &go, &sum, &err);
  printf("end: %s after %d iterations (%d factorisations, %d corrected), cost %.6g, max |c| %.3g, %.2f s (%s)\n",
         sum.converged ? "converged" : "NOT converged", sum.iterations, sum.factorisations, sum.second_order_corrections,
         sum.final_cost, sum.max_violation, sum.wall_time_s, sum.message ? sum.message : "");
  cost_by_term("  by term", P);
  report_angles("  angles", e, body, sim);
  report_biases("  biases", e, sim, body->n_sensors);
  free(sn.prev);
  mocap_estimator_destroy(&e);
  sim->rec->mag = mag;
  mocap_sim_destroy(&sim);
  mocap_body_destroy(&body);
  return 0;
}
