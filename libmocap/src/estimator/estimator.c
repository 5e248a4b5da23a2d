/* estimator.c: the MAP problem of Kok et al. (2014) from body + recording +
 * noise (estimator.h): options, the order in which create builds it from the
 * pieces of estimator_internal.h, and the estimate read back. This file
 * decides nothing about the model itself; the solvers never see it. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/util.h"
#include "estimator/estimator_internal.h"
#include "mocap/angles.h"
#include "mocap/quat.h"
#include "mocap/vec3.h"

mocap_estimator_options mocap_estimator_options_default(void) {
  mocap_estimator_options o;
  memset(&o, 0, sizeof o);
  o.rate_hz = MOCAP_ESTIMATOR_DEFAULT_RATE_HZ;
  o.use_hinge = 1;
  o.use_mean_acc = 1;
  o.use_still = 1;
  o.use_stance = 1;
  o.use_magnetometer = 0;
  o.self_calibration = MOCAP_SELFCAL_AUTO;
  o.init = MOCAP_INIT_KINEMATIC;
  o.detect = mocap_detect_options_default();
  o.noise = mocap_noise_default();
  o.free_sensor.mode = MOCAP_FREE_SENSOR_AUTO;
  o.free_sensor.gyro_rw = MOCAP_ESTIMATOR_FREE_GYRO_RW;
  o.free_sensor.mean_acc_tau = MOCAP_ESTIMATOR_FREE_MEAN_ACC_TAU;
  o.free_sensor.mean_acc = MOCAP_ESTIMATOR_FREE_MEAN_ACC;
  o.free_sensor.mean_acc_dyn = MOCAP_ESTIMATOR_FREE_MEAN_ACC_DYN;
  o.keep_initial_point = 1;
  return o;
}

int mocap_estimator_options_validate(const mocap_estimator_options *o, mocap_error *err) {
  if (!o) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "estimator options: NULL");
  if (!(o->rate_hz > 0) || !isfinite(o->rate_hz))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "rate must be a positive number of Hz (got %g)", o->rate_hz);
  if (o->init != MOCAP_INIT_KINEMATIC && o->init != MOCAP_INIT_ZERO)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "unknown initialisation %d", (int)o->init);
  if (o->imu_input != MOCAP_IMU_INPUT_AUTO && o->imu_input != MOCAP_IMU_INPUT_INCREMENTS &&
      o->imu_input != MOCAP_IMU_INPUT_RAW)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "unknown imu_input %d", (int)o->imu_input);
  if (o->self_calibration < MOCAP_SELFCAL_AUTO || o->self_calibration > MOCAP_SELFCAL_ROTATION_OFFSET)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "unknown self_calibration %d", (int)o->self_calibration);
  const mocap_free_sensor_model *f = &o->free_sensor;
  if (f->mode != MOCAP_FREE_SENSOR_AUTO && f->mode != MOCAP_FREE_SENSOR_OFF && f->mode != MOCAP_FREE_SENSOR_ON)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "unknown free_sensor.mode %d", (int)f->mode);
  if (!(f->gyro_rw > 0) || !(f->mean_acc_tau > 0) || !(f->mean_acc > 0) || !(f->mean_acc_dyn > 0) ||
      !isfinite(f->gyro_rw + f->mean_acc_tau + f->mean_acc + f->mean_acc_dyn))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0,
                           "free_sensor: gyro_rw, mean_acc_tau, mean_acc and mean_acc_dyn must be positive");
  if (!(o->acc_prior_sigma >= 0) || !isfinite(o->acc_prior_sigma))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "acc_prior_sigma must be >= 0 m/s^2 (got %g)",
                           o->acc_prior_sigma);
  if (o->keep_initial_point != 0 && o->keep_initial_point != 1)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "keep_initial_point must be 0 or 1 (got %d)",
                           o->keep_initial_point);
  int st = mocap_detect_options_validate(&o->detect, err);
  if (st) return st;
  return mocap_noise_validate(&o->noise, err);
}

void mocap_estimator_destroy(mocap_estimator **ep) {
  if (!ep || !*ep) return;
  mocap_estimator *e = *ep;
  mocap_problem_destroy(&e->problem);
  mocap__est_blocks_free(&e->blocks);
  mocap__free(e->x0);
  if (e->pi)
    for (size_t s = 0; s < e->ns; ++s) mocap_preint_destroy(&e->pi[s]);
  mocap__free(e->pi);
  mocap_body_destroy(&e->body);
  mocap_detect_destroy(&e->det);
  mocap__free(e->x);
  mocap__free(e->q0);
  mocap__free(e->bias0);
  mocap__free(e->start_still);
  if (e->filter_q)
    for (size_t s = 0; s < e->ns; ++s) mocap__free(e->filter_q[s]);
  mocap__free(e->filter_q);
  mocap__free(e->dyn);
  mocap__free(e->ppos);
  mocap__free(e->pori);
  mocap__free(e->hinge);
  mocap__free(e->joint);
  mocap__free(e->oprior);
  mocap__free(e->bprior);
  mocap__free(e->rel);
  mocap__free(e->cal_qprior);
  mocap__free(e->cal_rprior);
  mocap__free(e->mag);
  mocap__free(e);
  *ep = NULL;
}

static int check_sensor_data(const mocap_recording *rec, size_t s, mocap_error *err) {
  int acc_zero = 1, gyr_const = 1;
  const double *g0 = MOCAP_REC_GYR(rec, s, 0);
  for (size_t k = 0; k < rec->n_samples; ++k) {
    const double *a = MOCAP_REC_ACC(rec, s, k), *g = MOCAP_REC_GYR(rec, s, k);
    if (a[0] != 0.0 || a[1] != 0.0 || a[2] != 0.0) acc_zero = 0;
    if (g[0] != g0[0] || g[1] != g0[1] || g[2] != g0[2]) gyr_const = 0;
  }
  const char *path = rec->path ? rec->path : "recording";
  if (acc_zero)
    return mocap_error_set(err, MOCAP_E_MODEL, path, 0, "sensor '%s': accelerometer data are constant zero (a dead or unplugged sensor?)",
                           rec->sensor_names[s]);
  if (gyr_const && g0[0] == 0.0 && g0[1] == 0.0 && g0[2] == 0.0)
    return mocap_error_set(err, MOCAP_E_MODEL, path, 0, "sensor '%s': gyroscope data are constant zero (a dead or unplugged sensor?)",
                           rec->sensor_names[s]);
  return MOCAP_OK;
}

void mocap__est_blocks_free(mocap__est_blocks *b) {
  mocap__free(b->bp), mocap__free(b->bv), mocap__free(b->bq), mocap__free(b->bm), mocap__free(b->gp), mocap__free(b->gq), mocap__free(b->bb), mocap__free(b->cq), mocap__free(b->cr);
  mocap__free(b->mf);
}

static int blocks_alloc(const mocap_estimator *e, mocap__est_blocks *b) {
  const size_t N = e->N, ns = e->ns, nseg = e->nseg;
  memset(b, 0, sizeof *b);
  b->mf = NULL;
  b->bp = mocap__malloc((N * ns + 1) * sizeof *b->bp);
  b->bv = mocap__malloc((N * ns + 1) * sizeof *b->bv);
  b->bq = mocap__malloc((N * ns + 1) * sizeof *b->bq);
  b->bm = mocap__malloc((N + 1) * sizeof *b->bm);
  b->gp = mocap__malloc((N * nseg + 1) * sizeof *b->gp);
  b->gq = mocap__malloc((N * nseg + 1) * sizeof *b->gq);
  b->bb = mocap__malloc((ns + 1) * sizeof *b->bb);
  b->cq = mocap__malloc((ns + 1) * sizeof *b->cq);
  b->cr = mocap__malloc((ns + 1) * sizeof *b->cr);
  return b->bp && b->bv && b->bq && b->bm && b->gp && b->gq && b->bb && b->cq && b->cr ? MOCAP_OK : MOCAP_E_NOMEM;
}

/* The problem from the term data: blocks, then the paper's terms, the
 * priors and the calibration's priors. */
static int build_problem(mocap_estimator *e) {
  mocap__est_blocks b;
  int st = blocks_alloc(e, &b);
  if (!st) st = mocap_problem_create(&e->problem);
  if (!st) st = mocap__est_add_blocks(e, &b);
  if (!st) st = mocap__est_add_calibration(e, &b);
  if (!st && e->mag) {
    /* One field per sensor: a sensor's constant misalignment or its own
     * constant disturbance then turns its field, not its heading; the term
     * measures how each sensor's heading changes (the drift). */
    b.mf = mocap__malloc((e->ns + 1) * sizeof *b.mf);
    if (!b.mf) st = MOCAP_E_NOMEM;
    for (size_t s = 0; !st && s < e->ns; ++s) {
      b.mf[s] = mocap_problem_add_block(e->problem, mocap__est_mag_field(e, s), 3, MOCAP_BLOCK_EUCLIDEAN, MOCAP_STAGE_NONE);
      st = b.mf[s] < 0 ? b.mf[s] : MOCAP_OK;
    }
  }
  if (!st) st = mocap__est_add_priors(e, &b);
  if (!st) st = mocap__est_add_model_terms(e, &b);
  e->blocks = b; /* kept for mocap_estimator_block; freed with the estimator */
  return st;
}

int mocap_estimator_create(const mocap_body *body, const mocap_recording *rec, const mocap_estimator_options *opt_in,
                           mocap_estimator **out, mocap_error *err) {
  if (!out || !body || !rec) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "estimator: NULL argument");
  *out = NULL;
  mocap_estimator_options opt = opt_in ? *opt_in : mocap_estimator_options_default();
  int st = mocap_estimator_options_validate(&opt, err);
  if (st) return st;
  const char *path = rec->path ? rec->path : "recording";
  if (rec->n_sensors != body->n_sensors)
    return mocap_error_set(err, MOCAP_E_INVALID, path, 0, "the recording has %zu sensors, body '%s' has %zu (load it with the body)",
                           rec->n_sensors, body->name, body->n_sensors);
  for (size_t s = 0; s < rec->n_sensors; ++s) {
    if (strcmp(rec->sensor_names[s], body->sensors[s].name))
      return mocap_error_set(err, MOCAP_E_INVALID, path, 0, "sensor %zu is '%s' in the recording but '%s' in the body", s,
                             rec->sensor_names[s], body->sensors[s].name);
    if ((st = check_sensor_data(rec, s, err))) return st;
  }
  size_t k = mocap_preint_ratio(rec->rate_hz, opt.rate_hz, err);
  if (k == 0) {
    char msg[MOCAP_ERROR_MAX];
    snprintf(msg, sizeof msg, "%s", err ? err->msg : "");
    return mocap_error_set(err, MOCAP_E_INVALID, path, 0, "%s", msg);
  }
  if (rec->n_samples < k + 1)
    return mocap_error_set(err, MOCAP_E_INVALID, path, 0,
                           "recording too short: %zu samples, one interval of T = 1/%g s needs %zu", rec->n_samples,
                           opt.rate_hz, k + 1);
  mocap_estimator *e = mocap__calloc(1, sizeof *e);
  if (!e) return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "out of memory");
  e->opt = opt;
  e->ns = body->n_sensors;
  e->nseg = body->n_segments;
  e->nj = body->n_joints;
  e->T = 1.0 / opt.rate_hz;
  e->k = k;
  e->ma_sensor = -1;
  for (size_t s = 0; s < e->ns && e->ma_sensor < 0; ++s)
    if (body->sensors[s].segment == body->root) e->ma_sensor = (int)s;
  if (e->ma_sensor < 0 && e->ns > 0) e->ma_sensor = 0;
  if (mocap_body_copy(body, &e->body) != MOCAP_OK) goto nomem;
  e->usage.self_calibration = mocap__est_selfcal_mode(body, opt.self_calibration);
  /* A free sensor (estimator.h, docs/model.md "Single sensor"). */
  e->free_sensor = opt.free_sensor.mode == MOCAP_FREE_SENSOR_ON ||
                   (opt.free_sensor.mode == MOCAP_FREE_SENSOR_AUTO && e->nj == 0);
  /* 1. What the recording shows: still and stance phases, faults. */
  if ((st = mocap_detect_run(rec, body, &opt.detect, &e->det, err))) goto fail;
  /* 2. Initial biases, the pre-integration at them, first orientations. */
  e->pi = mocap__calloc(e->ns + 1, sizeof *e->pi);
  e->q0 = mocap__calloc(e->ns * 4 + 1, sizeof *e->q0);
  e->bias0 = mocap__calloc(e->ns * 3 + 1, sizeof *e->bias0);
  e->start_still = mocap__calloc(e->ns + 1, 1);
  e->filter_q = mocap__calloc(e->ns + 1, sizeof *e->filter_q);
  if (!e->pi || !e->q0 || !e->bias0 || !e->start_still || !e->filter_q) goto nomem;
  if (mocap__est_initial_biases(e, rec)) goto nomem;
  if ((st = mocap__est_preintegrate(e, rec, err))) goto fail;
  if ((st = mocap__est_first_orientations(e, rec, err))) goto fail;
  /* 3. The variables and the terms' data. */
  e->step_len = e->ns * MOCAP__EST_SENSOR_DOF + 3 + e->nseg * MOCAP__EST_SEGMENT_DOF;
  e->x = mocap__calloc(mocap__est_x_len(e) + 1, sizeof *e->x);
  e->dyn = mocap__calloc((e->N - 1) * e->ns + 1, sizeof *e->dyn);
  e->ppos = mocap__calloc(e->ns + 1, sizeof *e->ppos);
  e->pori = mocap__calloc(e->ns + 1, sizeof *e->pori);
  e->hinge = mocap__calloc(e->nj + 1, sizeof *e->hinge);
  e->joint = mocap__calloc(e->nj + 1, sizeof *e->joint);
  e->oprior = mocap__calloc(e->ns + 1, sizeof *e->oprior);
  e->bprior = mocap__calloc(e->ns + 1, sizeof *e->bprior);
  e->rel = mocap__calloc(e->nseg + 1, sizeof *e->rel);
  if (!e->x || !e->dyn || !e->ppos || !e->pori || !e->hinge || !e->joint || !e->oprior || !e->bprior || !e->rel)
    goto nomem;
  if (mocap__est_initialise(e) || mocap__est_calibration_data(e)) goto nomem;
  /* The filter's orientations only start the solver: the initial point
   * holds them now, at the steps. */
  for (size_t s = 0; s < e->ns; ++s) mocap__free(e->filter_q[s]), e->filter_q[s] = NULL;
  if ((st = mocap__est_model_data(e, rec, err)) || (st = mocap__est_prior_data(e, rec, err))) goto fail;
  /* 4. The problem. */
  if ((st = build_problem(e))) {
    mocap_error_set(err, st, NULL, 0, "estimator: building the problem failed: %s", mocap_status_string(st));
    goto fail;
  }
  /* 5. The initial point, kept for mocap_estimator_reset (blocks.c). */
  if (opt.keep_initial_point && mocap__est_keep_initial_point(e)) goto nomem;
  *out = e;
  return MOCAP_OK;
nomem:
  st = mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "out of memory");
fail:
  mocap_estimator_destroy(&e);
  return st;
}

void mocap_estimator_usage_get(const mocap_estimator *e, mocap_estimator_usage *u) {
  if (!u) return;
  if (e)
    *u = e->usage;
  else
    memset(u, 0, sizeof *u);
}

const mocap_detection *mocap_estimator_detection(const mocap_estimator *e) { return e ? e->det : NULL; }

mocap_problem *mocap_estimator_problem(mocap_estimator *e) { return e ? e->problem : NULL; }
size_t mocap_estimator_num_steps(const mocap_estimator *e) { return e ? e->N : 0; }
double mocap_estimator_step(const mocap_estimator *e) { return e ? e->T : 0.0; }
const double *mocap_estimator_segment_quat(const mocap_estimator *e, size_t t, size_t j) { return mocap__est_seg_q(e, t, j); }
const double *mocap_estimator_segment_pos(const mocap_estimator *e, size_t t, size_t j) { return mocap__est_seg_p(e, t, j); }
const double *mocap_estimator_sensor_quat(const mocap_estimator *e, size_t t, size_t s) { return mocap__est_sensor_q(e, t, s); }
const double *mocap_estimator_sensor_pos(const mocap_estimator *e, size_t t, size_t s) { return mocap__est_sensor_p(e, t, s); }
const double *mocap_estimator_sensor_vel(const mocap_estimator *e, size_t t, size_t s) { return mocap__est_sensor_v(e, t, s); }
const double *mocap_estimator_gyro_bias(const mocap_estimator *e, size_t s) { return mocap__est_bias(e, s); }

/* Gathers [t][item][n] arrays of one kind of variable. */
static int gather(const mocap_estimator *e, int sensors, double **pos, double **quat, double **times) {
  size_t n_items = sensors ? e->ns : e->nseg;
  *pos = mocap__malloc(e->N * n_items * 3 * sizeof **pos);
  *quat = mocap__malloc(e->N * n_items * 4 * sizeof **quat);
  *times = mocap__malloc(e->N * sizeof **times);
  if (!*pos || !*quat || !*times) return MOCAP_E_NOMEM;
  for (size_t t = 0; t < e->N; ++t) {
    (*times)[t] = (double)t * e->T;
    for (size_t i = 0; i < n_items; ++i) {
      memcpy(*pos + (t * n_items + i) * 3, sensors ? mocap__est_sensor_p(e, t, i) : mocap__est_seg_p(e, t, i), 3 * sizeof(double));
      memcpy(*quat + (t * n_items + i) * 4, sensors ? mocap__est_sensor_q(e, t, i) : mocap__est_seg_q(e, t, i), 4 * sizeof(double));
    }
  }
  return MOCAP_OK;
}

static int pose_table(const mocap_estimator *e, int sensors, mocap_table **out) {
  double *pos = NULL, *quat = NULL, *times = NULL;
  int st = gather(e, sensors, &pos, &quat, &times);
  if (st == MOCAP_OK) {
    size_t n = sensors ? e->ns : e->nseg;
    const char **names = mocap__malloc((n + 1) * sizeof *names);
    if (!names) st = MOCAP_E_NOMEM;
    for (size_t i = 0; names && i < n; ++i) names[i] = sensors ? e->body->sensors[i].name : e->body->segments[i].name;
    if (names) st = mocap_table_from_poses(e->N, n, names, times, pos, quat, out);
    mocap__free(names);
  }
  mocap__free(pos), mocap__free(quat), mocap__free(times);
  return st;
}

int mocap_estimator_segments(const mocap_estimator *e, mocap_table **out) { return pose_table(e, 0, out); }
int mocap_estimator_sensors(const mocap_estimator *e, mocap_table **out) { return pose_table(e, 1, out); }

int mocap_estimator_joint_angles(const mocap_estimator *e, mocap_table **out) {
  double *pos = NULL, *quat = NULL, *times = NULL;
  int st = gather(e, 0, &pos, &quat, &times);
  if (st == MOCAP_OK) st = mocap_angles_table(e->body, e->N, times, quat, out);
  mocap__free(pos), mocap__free(quat), mocap__free(times);
  return st;
}

int mocap_estimator_gyro_baseline(const mocap_estimator *e, mocap_table **out) {
  size_t N = e->N, nseg = e->nseg;
  double *quat = mocap__malloc(N * nseg * 4 * sizeof *quat), *times = mocap__malloc(N * sizeof *times);
  double *chain = mocap__malloc(N * 4 * sizeof *chain);
  char *done = mocap__calloc(nseg + 1, 1);
  int st = MOCAP_E_NOMEM;
  if (quat && times && chain && done) {
    for (size_t i = 0; i < N * nseg; ++i) mocap_quat_identity(quat + 4 * i);
    double zero[3] = {0, 0, 0};
    for (size_t s = 0; s < e->ns; ++s) {
      int j = e->body->sensors[s].segment;
      if (done[j]) continue;
      done[j] = 1;
      mocap_preint_chain(e->pi[s], zero, zero, e->q0 + 4 * s, NULL, NULL, chain);
      double qsb[4];
      mocap_quat_conj(e->body->sensors[s].q_bs, qsb);
      for (size_t t = 0; t < N; ++t) mocap_quat_mul(chain + 4 * t, qsb, quat + (t * nseg + (size_t)j) * 4);
    }
    for (size_t t = 0; t < N; ++t) times[t] = (double)t * e->T;
    st = mocap_angles_table(e->body, N, times, quat, out);
  }
  mocap__free(quat), mocap__free(times), mocap__free(chain), mocap__free(done);
  return st;
}
