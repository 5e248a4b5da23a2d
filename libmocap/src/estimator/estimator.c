/* estimator.c: the MAP problem of Kok et al. (2014) from body + recording +
 * noise (estimator.h), its initial point, and the estimate read back. This
 * file decides which terms exist and where the variables live; the terms
 * themselves are in src/terms/, the solvers never see this file. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <stdlib.h>
#include <string.h>

#include "core/util.h"
#include "mocap/angles.h"
#include "mocap/estimator.h"
#include "mocap/preint.h"
#include "mocap/quat.h"
#include "mocap/terms.h"
#include "mocap/vec3.h"

/* Per step: sensors p v q (10 each), the mean-acceleration state (3),
 * segments p q (7 each). Biases after all steps. */
#define SENSOR_DOF 10
#define SEGMENT_DOF 7

struct mocap_estimator {
  mocap_body *body;
  mocap_estimator_options opt;
  size_t N;                  /* steps */
  double T;                  /* s */
  size_t ns, nseg, nj;
  int ma_sensor;             /* sensor carrying the mean-acceleration state, -1 if none */
  size_t step_len;           /* doubles per step */
  double *x;                 /* all variables */
  mocap_preint **pi;         /* per sensor */
  double *q0;                /* per sensor first orientation [4] */
  double *bias0;             /* per sensor initial bias [3] */
  char *still;               /* per sensor: the start was still */
  mocap_problem *problem;
  /* term user data */
  mocap_term_dynamics *dyn;  /* [N-1][ns] */
  mocap_term_placement_pos *ppos; /* [ns] */
  mocap_term_placement_ori *pori; /* [ns] */
  mocap_term_hinge *hinge;   /* [nj] */
  mocap_term_joint *joint;   /* [nj] */
  mocap_term_ori_prior *oprior;   /* [ns] */
  mocap_term_vec_prior pprior, vprior, ma_prior;
  mocap_term_vec_prior *bprior;   /* [ns] */
  mocap_term_mean_acc ma_dyn;
  mocap_term_rel_ori *rel;   /* [nseg] */
  mocap_term_acc_prior acc_prior;
};

static double *sensor_p(const mocap_estimator *e, size_t t, size_t s) { return e->x + t * e->step_len + s * SENSOR_DOF; }
static double *sensor_v(const mocap_estimator *e, size_t t, size_t s) { return sensor_p(e, t, s) + 3; }
static double *sensor_q(const mocap_estimator *e, size_t t, size_t s) { return sensor_p(e, t, s) + 6; }
static double *mean_acc(const mocap_estimator *e, size_t t) { return e->x + t * e->step_len + e->ns * SENSOR_DOF; }
static double *seg_p(const mocap_estimator *e, size_t t, size_t j) {
  return e->x + t * e->step_len + e->ns * SENSOR_DOF + 3 + j * SEGMENT_DOF;
}
static double *seg_q(const mocap_estimator *e, size_t t, size_t j) { return seg_p(e, t, j) + 3; }
static double *bias(const mocap_estimator *e, size_t s) { return e->x + e->N * e->step_len + 3 * s; }

mocap_estimator_options mocap_estimator_options_default(void) {
  mocap_estimator_options o;
  memset(&o, 0, sizeof o);
  o.rate_hz = MOCAP_ESTIMATOR_DEFAULT_RATE_HZ;
  o.use_hinge = 1;
  o.use_mean_acc = 1;
  o.use_still_velocity = 1;
  o.init = MOCAP_INIT_KINEMATIC;
  o.still_s = MOCAP_ESTIMATOR_DEFAULT_STILL_S;
  o.noise = mocap_noise_default();
  o.free_sensor.mode = MOCAP_FREE_SENSOR_AUTO;
  o.free_sensor.gyro_rw = MOCAP_ESTIMATOR_FREE_GYRO_RW;
  o.free_sensor.mean_acc_tau = MOCAP_ESTIMATOR_FREE_MEAN_ACC_TAU;
  o.free_sensor.mean_acc = MOCAP_ESTIMATOR_FREE_MEAN_ACC;
  o.free_sensor.mean_acc_dyn = MOCAP_ESTIMATOR_FREE_MEAN_ACC_DYN;
  return o;
}

int mocap_estimator_options_validate(const mocap_estimator_options *o, mocap_error *err) {
  if (!o) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "estimator options: NULL");
  if (!(o->rate_hz > 0) || !isfinite(o->rate_hz))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "rate must be a positive number of Hz (got %g)", o->rate_hz);
  if (!(o->still_s >= 0) || !isfinite(o->still_s))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "still window must be >= 0 s (got %g)", o->still_s);
  if (o->init != MOCAP_INIT_KINEMATIC && o->init != MOCAP_INIT_ZERO)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "unknown initialisation %d", (int)o->init);
  if (o->imu_input != MOCAP_IMU_INPUT_AUTO && o->imu_input != MOCAP_IMU_INPUT_INCREMENTS &&
      o->imu_input != MOCAP_IMU_INPUT_RAW)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "unknown imu_input %d", (int)o->imu_input);
  const mocap_free_sensor_model *f = &o->free_sensor;
  if (f->mode != MOCAP_FREE_SENSOR_AUTO && f->mode != MOCAP_FREE_SENSOR_OFF && f->mode != MOCAP_FREE_SENSOR_ON)
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "unknown free_sensor.mode %d", (int)f->mode);
  if (!(f->gyro_rw > 0) || !(f->mean_acc_tau > 0) || !(f->mean_acc > 0) || !(f->mean_acc_dyn > 0) ||
      !isfinite(f->gyro_rw + f->mean_acc_tau + f->mean_acc + f->mean_acc_dyn))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "free_sensor: gyro_rw, mean_acc_tau, mean_acc and mean_acc_dyn must be positive");
  if (!(o->acc_prior_sigma >= 0) || !isfinite(o->acc_prior_sigma))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "acc_prior_sigma must be >= 0 m/s^2 (got %g)", o->acc_prior_sigma);
  return mocap_noise_validate(&o->noise, err);
}

void mocap_estimator_destroy(mocap_estimator **ep) {
  if (!ep || !*ep) return;
  mocap_estimator *e = *ep;
  mocap_problem_destroy(&e->problem);
  if (e->pi)
    for (size_t s = 0; s < e->ns; ++s) mocap_preint_destroy(&e->pi[s]);
  free(e->pi);
  mocap_body_destroy(&e->body);
  free(e->x);
  free(e->q0);
  free(e->bias0);
  free(e->still);
  free(e->dyn);
  free(e->ppos);
  free(e->pori);
  free(e->hinge);
  free(e->joint);
  free(e->oprior);
  free(e->bprior);
  free(e->rel);
  free(e);
  *ep = NULL;
}

/* q^{LS} from a specific force f (up, when still) and a magnetic direction m,
 * both in S (TRIAD): L's z is up, x is magnetic north (horizontal). Without a
 * magnetometer the heading is taken as zero. */
static void triad(const double f[3], const double *m, double q[4]) {
  double z[3], x[3], y[3], n = mocap_vec3_norm(f);
  mocap_vec3_scale(f, 1.0 / n, z);
  double ref[3] = {1, 0, 0};
  if (m) memcpy(ref, m, sizeof ref);
  double d = mocap_vec3_dot(ref, z);
  mocap_vec3_axpy(ref, -d, z, x);
  if (mocap_vec3_norm(x) < 1e-6) { /* field (or x) along gravity: pick any horizontal */
    double alt[3] = {0, 1, 0};
    d = mocap_vec3_dot(alt, z);
    mocap_vec3_axpy(alt, -d, z, x);
  }
  mocap_vec3_scale(x, 1.0 / mocap_vec3_norm(x), x);
  mocap_vec3_cross(z, x, y);
  /* Rows of R^{LS} are L's axes expressed in S. */
  double R[9] = {x[0], x[1], x[2], y[0], y[1], y[2], z[0], z[1], z[2]};
  mocap_quat_from_rotmat(R, q);
}

/* S with S^T S = Sigma^{-1}: S = L^{-1}, Sigma = L L^T (9x9, row-major). */
static int sqrt_info(const double *Sigma, int n, double *S) {
  double L[81];
  memcpy(L, Sigma, (size_t)(n * n) * sizeof *L);
  for (int j = 0; j < n; ++j) {
    double d = L[j * n + j];
    for (int k = 0; k < j; ++k) d -= L[j * n + k] * L[j * n + k];
    if (!(d > 0)) return 0;
    d = sqrt(d);
    L[j * n + j] = d;
    for (int i = j + 1; i < n; ++i) {
      double v = L[i * n + j];
      for (int k = 0; k < j; ++k) v -= L[i * n + k] * L[j * n + k];
      L[i * n + j] = v / d;
    }
    for (int k = j + 1; k < n; ++k) L[j * n + k] = 0.0;
  }
  /* Invert the lower triangle. */
  memset(S, 0, (size_t)(n * n) * sizeof *S);
  for (int c = 0; c < n; ++c) {
    for (int i = 0; i < n; ++i) {
      double v = (i == c) ? 1.0 : 0.0;
      for (int k = 0; k < i; ++k) v -= L[i * n + k] * S[k * n + c];
      S[i * n + c] = v / L[i * n + i];
    }
  }
  return 1;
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

/* The still window: initial bias = mean rate, and the mean specific force
 * and field direction for the first orientation. Without a still start, the
 * bias starts at zero and the first sample is used (the paper). */
static int still_start(const mocap_recording *rec, size_t s, double still_s, double b[3], double f[3], double m[3]) {
  size_t n = (size_t)floor(still_s * rec->rate_hz);
  if (n > rec->n_samples) n = rec->n_samples;
  double mg[3] = {0, 0, 0}, mf[3] = {0, 0, 0}, mm[3] = {0, 0, 0};
  int still = n >= 2;
  for (size_t k = 0; k < n; ++k)
    for (int a = 0; a < 3; ++a) {
      mg[a] += MOCAP_REC_GYR(rec, s, k)[a] / (double)n;
      mf[a] += MOCAP_REC_ACC(rec, s, k)[a] / (double)n;
      if (rec->mag) mm[a] += MOCAP_REC_MAG(rec, s, k)[a] / (double)n;
    }
  for (size_t k = 0; still && k < n; ++k)
    for (int a = 0; a < 3; ++a)
      if (fabs(MOCAP_REC_GYR(rec, s, k)[a] - mg[a]) > MOCAP_ESTIMATOR_STILL_GYRO_TOL) still = 0;
  if (still) {
    memcpy(b, mg, sizeof mg);
    memcpy(f, mf, sizeof mf);
    memcpy(m, mm, sizeof mm);
  } else {
    memset(b, 0, 3 * sizeof *b);
    memcpy(f, MOCAP_REC_ACC(rec, s, 0), 3 * sizeof *f);
    if (rec->mag) memcpy(m, MOCAP_REC_MAG(rec, s, 0), 3 * sizeof *m);
  }
  return still;
}

/* The initial point (docs/model.md). */
static void initialise(mocap_estimator *e) {
  const mocap_body *B = e->body;
  size_t N = e->N;
  double *segq = malloc(e->nseg * 4 * sizeof *segq), *segp = malloc(e->nseg * 3 * sizeof *segp);
  double *chainq = malloc(N * 4 * sizeof *chainq);
  memset(e->x, 0, (N * e->step_len + 3 * e->ns) * sizeof *e->x);
  for (size_t s = 0; s < e->ns; ++s) memcpy(bias(e, s), e->bias0 + 3 * s, 3 * sizeof(double));
  for (size_t t = 0; t < N; ++t) {
    for (size_t s = 0; s < e->ns; ++s) mocap_quat_identity(sensor_q(e, t, s));
    for (size_t j = 0; j < e->nseg; ++j) mocap_quat_identity(seg_q(e, t, j));
  }
  if (e->opt.init == MOCAP_INIT_ZERO) {
    for (size_t s = 0; s < e->ns; ++s) memcpy(sensor_q(e, 0, s), e->q0 + 4 * s, 4 * sizeof(double));
    goto done;
  }
  /* Orientations: each sensor's gyroscope (less the initial bias) integrated
   * from its first orientation. */
  double zero[3] = {0, 0, 0};
  for (size_t s = 0; s < e->ns; ++s) {
    mocap_preint_chain(e->pi[s], zero, zero, e->q0 + 4 * s, NULL, NULL, chainq);
    for (size_t t = 0; t < N; ++t) memcpy(sensor_q(e, t, s), chainq + 4 * t, 4 * sizeof(double));
  }
  /* The root sensor's position by dead reckoning from rest at the origin
   * (the recording starts still), for the first MOCAP_ESTIMATOR_DR_S seconds
   * and then held: over a few seconds it starts the solver metres closer to
   * a walk than the origin would; over minutes its quadratic drift (gravity
   * leaking through a fraction of a degree of tilt) would start it further
   * away. */
  double *rootp = NULL;
  if (e->ma_sensor >= 0) {
    rootp = malloc(N * 3 * sizeof *rootp);
    if (rootp) mocap_preint_chain(e->pi[e->ma_sensor], zero, zero, e->q0 + 4 * (size_t)e->ma_sensor, rootp, NULL, NULL);
  }
  /* Segments from their first sensor; segments without one follow their
   * parent. Positions by forward kinematics from the root. */
  for (size_t t = 0; t < N; ++t) {
    for (size_t j = 0; j < e->nseg; ++j) mocap_quat_identity(segq + 4 * j);
    char *done = calloc(e->nseg, 1);
    for (size_t s = 0; s < e->ns; ++s) {
      int j = B->sensors[s].segment;
      if (done[j]) continue;
      double qsb[4];
      mocap_quat_conj(B->sensors[s].q_bs, qsb);
      mocap_quat_mul(sensor_q(e, t, s), qsb, segq + 4 * j);
      done[j] = 1;
    }
    for (size_t k = 0; k < e->nj; ++k) {
      const mocap_joint *J = &B->joints[B->joint_order[k]];
      if (!done[J->child]) {
        memcpy(segq + 4 * J->child, segq + 4 * J->parent, 4 * sizeof(double));
        done[J->child] = 1;
      }
    }
    free(done);
    double root[3] = {0, 0, 0};
    if (rootp) {
      /* root origin = sensor position - R^{LB} r_S^B */
      const mocap_sensor *S = &B->sensors[e->ma_sensor];
      double r[3];
      mocap_quat_rotate(segq + 4 * S->segment, S->offset, r);
      size_t tdr = (size_t)(MOCAP_ESTIMATOR_DR_S / e->T);
      mocap_vec3_sub(rootp + 3 * (t < tdr ? t : tdr < N ? tdr : N - 1), r, root);
      if (S->segment != B->root) memset(root, 0, sizeof root);
    }
    mocap_body_forward_kinematics(B, segq, root, segp);
    for (size_t j = 0; j < e->nseg; ++j) {
      memcpy(seg_q(e, t, j), segq + 4 * j, 4 * sizeof(double));
      memcpy(seg_p(e, t, j), segp + 3 * j, 3 * sizeof(double));
    }
    for (size_t s = 0; s < e->ns; ++s) {
      int j = B->sensors[s].segment;
      double r[3];
      mocap_quat_rotate(segq + 4 * j, B->sensors[s].offset, r);
      mocap_vec3_add(segp + 3 * j, r, sensor_p(e, t, s));
    }
  }
  /* Velocities by central differences of those positions. */
  for (size_t s = 0; s < e->ns; ++s)
    for (size_t t = 0; t < N && N > 1; ++t) {
      size_t a = t > 0 ? t - 1 : 0, b = t + 1 < N ? t + 1 : N - 1;
      double d[3];
      mocap_vec3_sub(sensor_p(e, b, s), sensor_p(e, a, s), d);
      mocap_vec3_scale(d, 1.0 / ((double)(b - a) * e->T), sensor_v(e, t, s));
    }
  free(rootp);
done:
  free(segq);
  free(segp);
  free(chainq);
}

#define TRY(expr)                  \
  do {                             \
    int r_ = (expr);               \
    if (r_ < 0) {                  \
      st = r_;                     \
      goto fail_problem;           \
    }                              \
  } while (0)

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
  mocap_estimator *e = calloc(1, sizeof *e);
  if (!e) return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "out of memory");
  e->opt = opt;
  e->ns = body->n_sensors;
  e->nseg = body->n_segments;
  e->nj = body->n_joints;
  e->T = 1.0 / opt.rate_hz;
  e->ma_sensor = -1;
  for (size_t s = 0; s < e->ns && e->ma_sensor < 0; ++s)
    if (body->sensors[s].segment == body->root) e->ma_sensor = (int)s;
  if (e->ma_sensor < 0 && e->ns > 0) e->ma_sensor = 0;
  if (mocap_body_copy(body, &e->body) != MOCAP_OK) goto nomem;
  e->pi = calloc(e->ns, sizeof *e->pi);
  e->q0 = calloc(e->ns * 4 + 1, sizeof *e->q0);
  e->bias0 = calloc(e->ns * 3 + 1, sizeof *e->bias0);
  e->still = calloc(e->ns + 1, 1);
  if (!e->pi || !e->q0 || !e->bias0 || !e->still) goto nomem;
  /* Initial biases, first orientations, pre-integration at those biases. */
  for (size_t s = 0; s < e->ns; ++s) {
    double f[3], m[3] = {1, 0, 0};
    e->still[s] = (char)still_start(rec, s, opt.still_s, e->bias0 + 3 * s, f, m);
    if (mocap_vec3_norm(f) < 1e-3) {
      st = mocap_error_set(err, MOCAP_E_MODEL, path, 0, "sensor '%s': no gravity in its first accelerometer sample",
                           rec->sensor_names[s]);
      goto fail;
    }
    triad(f, rec->mag ? m : NULL, e->q0 + 4 * s);
    mocap_preint_options po = mocap_preint_options_default();
    po.imu_rate_hz = rec->rate_hz;
    po.opt_rate_hz = opt.rate_hz;
    memcpy(po.gyro_bias, e->bias0 + 3 * s, sizeof po.gyro_bias);
    po.gyro_noise_density = opt.noise.gyro_density;
    po.acc_noise_density = opt.noise.acc_density;
    /* The device's own increments (imu_input, docs/preintegration.md) or acc/gyr. */
    int use_inc = opt.imu_input == MOCAP_IMU_INPUT_INCREMENTS ||
                  (opt.imu_input == MOCAP_IMU_INPUT_AUTO && rec->dq && rec->dv);
    if (use_inc && !(rec->dq && rec->dv)) {
      st = mocap_error_set(err, MOCAP_E_INVALID, path, 0,
                           "imu_input is 'increments' but the recording has no DELTAQ/DELTAV channels");
      goto fail;
    }
    if ((st = use_inc ? mocap_preint_compute_deltas(&po, MOCAP_REC_DQ(rec, s, 0), MOCAP_REC_DV(rec, s, 0),
                                                    rec->n_samples, &e->pi[s], err)
                      : mocap_preint_compute(&po, MOCAP_REC_GYR(rec, s, 0), MOCAP_REC_ACC(rec, s, 0), rec->n_samples,
                                             &e->pi[s], err))) {
      char msg[MOCAP_ERROR_MAX];
      snprintf(msg, sizeof msg, "%s", err ? err->msg : "");
      mocap_error_set(err, st, path, 0, "sensor '%s': %s", rec->sensor_names[s], msg);
      goto fail;
    }
  }
  e->N = e->pi[0]->n_intervals + 1;
  e->step_len = e->ns * SENSOR_DOF + 3 + e->nseg * SEGMENT_DOF;
  e->x = calloc(e->N * e->step_len + 3 * e->ns + 1, sizeof *e->x);
  e->dyn = calloc((e->N - 1) * e->ns + 1, sizeof *e->dyn);
  e->ppos = calloc(e->ns + 1, sizeof *e->ppos);
  e->pori = calloc(e->ns + 1, sizeof *e->pori);
  e->hinge = calloc(e->nj + 1, sizeof *e->hinge);
  e->joint = calloc(e->nj + 1, sizeof *e->joint);
  e->oprior = calloc(e->ns + 1, sizeof *e->oprior);
  e->bprior = calloc(e->ns + 1, sizeof *e->bprior);
  e->rel = calloc(e->nseg + 1, sizeof *e->rel);
  if (!e->x || !e->dyn || !e->ppos || !e->pori || !e->hinge || !e->joint || !e->oprior || !e->bprior || !e->rel)
    goto nomem;
  initialise(e);

  /* ---- term user data ---- */
  const mocap_noise *nz = &opt.noise;
  const mocap_body *B = e->body;
  /* A free sensor (estimator.h, docs/model.md "Single sensor"; our choice):
   * the orientation random walk of its gyroscope's motion-induced errors. */
  const int free_sensor = opt.free_sensor.mode == MOCAP_FREE_SENSOR_ON ||
                          (opt.free_sensor.mode == MOCAP_FREE_SENSOR_AUTO && e->nj == 0);
  const double free_q2 = free_sensor ? opt.free_sensor.gyro_rw * opt.free_sensor.gyro_rw * e->T : 0.0;
  for (size_t s = 0; s < e->ns; ++s) {
    memcpy(e->ppos[s].offset, B->sensors[s].offset, sizeof e->ppos[s].offset);
    e->ppos[s].sigma = nz->placement_pos;
    memcpy(e->pori[s].q_bs, B->sensors[s].q_bs, sizeof e->pori[s].q_bs);
    e->pori[s].sigma = nz->placement_ori;
    /* First orientation: information diagonal in L (inclination, heading),
     * expressed in the sensor frame of the right perturbation. */
    mocap_term_ori_prior *op = &e->oprior[s];
    memcpy(op->q0, e->q0 + 4 * s, sizeof op->q0);
    /* The root sensor's heading defines L's x axis (the gauge of the global
     * heading, otherwise determined only by these priors), so its prior is
     * as tight as the inclination's; the others' headings come from the
     * magnetometer only to several degrees, and the motion does better. */
    double R[9], sh = s == (size_t)e->ma_sensor ? nz->init_inclination : (rec->mag ? nz->init_heading : 1.0);
    mocap_quat_to_rotmat(op->q0, R);
    double d[3] = {1.0 / nz->init_inclination, 1.0 / nz->init_inclination, 1.0 / sh};
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) op->sqrt_info[3 * i + j] = d[i] * R[3 * i + j];
    /* The paper's bias prior is N(0, sigma^2). A still start measures the
     * bias directly (to ~0.01 deg/s in 1 s for MTw noise), so then the prior
     * is centred there with the tighter gyro_bias_still (our choice). */
    e->bprior[s].n = 3;
    for (int a = 0; a < 3; ++a) {
      e->bprior[s].mean[a] = e->still[s] ? e->bias0[3 * s + a] : 0.0;
      e->bprior[s].sigma[a] = e->still[s] ? nz->gyro_bias_still : nz->gyro_bias;
    }
    for (size_t t = 0; t + 1 < e->N; ++t) {
      mocap_term_dynamics *dt = &e->dyn[t * e->ns + s];
      dt->iv = &e->pi[s]->iv[t];
      memcpy(dt->bias_lin, e->pi[s]->bias_lin, sizeof dt->bias_lin);
      double Sig[81];
      memcpy(Sig, dt->iv->cov, sizeof Sig);
      for (int a = 0; a < 3; ++a) {
        Sig[10 * a] += nz->dyn_q * nz->dyn_q + free_q2;
        Sig[10 * (a + 3)] += nz->dyn_v * nz->dyn_v;
        Sig[10 * (a + 6)] += nz->dyn_p * nz->dyn_p;
      }
      if (!sqrt_info(Sig, 9, dt->sqrt_info)) {
        st = mocap_error_set(err, MOCAP_E_MODEL, path, 0, "sensor '%s': dynamics covariance of interval %zu is not positive definite",
                             rec->sensor_names[s], t);
        goto fail;
      }
    }
  }
  for (size_t j = 0; j < e->nj; ++j) {
    const mocap_joint *J = &B->joints[j];
    memcpy(e->joint[j].r_m, J->parent_offset, sizeof e->joint[j].r_m);
    memcpy(e->joint[j].r_n, J->child_offset, sizeof e->joint[j].r_n);
    if (J->type == MOCAP_JOINT_HINGE) mocap_term_hinge_init(&e->hinge[j], J->axis, nz->hinge);
  }
  e->pprior.n = 3;
  for (int a = 0; a < 3; ++a) e->pprior.sigma[a] = nz->init_pos;
  e->vprior.n = 3;
  for (int a = 0; a < 3; ++a) e->vprior.sigma[a] = nz->init_vel;
  e->ma_prior.n = 3;
  for (int a = 0; a < 3; ++a) e->ma_prior.sigma[a] = nz->mean_acc;
  e->ma_dyn.T = e->T;
  e->ma_dyn.alpha = e->T / nz->mean_acc_tau;
  e->ma_dyn.sigma = nz->mean_acc_dyn;
  if (free_sensor) { /* its mean acceleration: the same at every rate (estimator.h) */
    e->ma_dyn.alpha = e->T / opt.free_sensor.mean_acc_tau;
    e->ma_dyn.sigma = opt.free_sensor.mean_acc_dyn * sqrt(e->T);
    for (int a = 0; a < 3; ++a) e->ma_prior.sigma[a] = opt.free_sensor.mean_acc / sqrt(e->T);
  }
  char *has_sensor = calloc(e->nseg + 1, 1);
  if (!has_sensor) goto nomem;
  for (size_t s = 0; s < e->ns; ++s) has_sensor[B->sensors[s].segment] = 1;
  for (size_t j = 0; j < e->nseg; ++j) {
    mocap_quat_identity(e->rel[j].q_rel);
    e->rel[j].sigma = nz->rel_ori;
  }

  /* ---- the problem ---- */
  if (mocap_problem_create(&e->problem) != MOCAP_OK) {
    free(has_sensor);
    goto nomem;
  }
  mocap_problem *P = e->problem;
  size_t N = e->N, ns = e->ns, nseg = e->nseg;
  int *bp = malloc(N * ns * sizeof *bp), *bv = malloc(N * ns * sizeof *bv), *bq = malloc(N * ns * sizeof *bq);
  int *bm = malloc(N * sizeof *bm), *gp = malloc(N * nseg * sizeof *gp), *gq = malloc(N * nseg * sizeof *gq);
  int *bb = malloc((ns + 1) * sizeof *bb);
  if (!bp || !bv || !bq || !bm || !gp || !gq || !bb) {
    st = MOCAP_E_NOMEM;
    goto fail_problem;
  }
  for (size_t t = 0; t < N; ++t) {
    for (size_t s = 0; s < ns; ++s) {
      TRY(bp[t * ns + s] = mocap_problem_add_block(P, sensor_p(e, t, s), 3, MOCAP_BLOCK_EUCLIDEAN, (int)t));
      TRY(bv[t * ns + s] = mocap_problem_add_block(P, sensor_v(e, t, s), 3, MOCAP_BLOCK_EUCLIDEAN, (int)t));
      TRY(bq[t * ns + s] = mocap_problem_add_block(P, sensor_q(e, t, s), 4, MOCAP_BLOCK_QUATERNION, (int)t));
    }
    TRY(bm[t] = mocap_problem_add_block(P, mean_acc(e, t), 3, MOCAP_BLOCK_EUCLIDEAN, (int)t));
    if (!opt.use_mean_acc) mocap_problem_set_constant(P, bm[t], 1);
    for (size_t j = 0; j < nseg; ++j) {
      TRY(gp[t * nseg + j] = mocap_problem_add_block(P, seg_p(e, t, j), 3, MOCAP_BLOCK_EUCLIDEAN, (int)t));
      TRY(gq[t * nseg + j] = mocap_problem_add_block(P, seg_q(e, t, j), 4, MOCAP_BLOCK_QUATERNION, (int)t));
    }
  }
  for (size_t s = 0; s < ns; ++s)
    TRY(bb[s] = mocap_problem_add_block(P, bias(e, s), 3, MOCAP_BLOCK_EUCLIDEAN, MOCAP_STAGE_NONE));
  for (size_t s = 0; s < ns; ++s) {
    int b1[1] = {bq[s]};
    TRY(mocap_problem_add_residual(P, mocap_term_ori_prior_eval, &e->oprior[s], 3, 1, b1, NULL));
    int b2[1] = {bb[s]};
    TRY(mocap_problem_add_residual(P, mocap_term_vec_prior_eval, &e->bprior[s], 3, 1, b2, NULL));
  }
  if (e->ma_sensor >= 0) {
    int b1[1] = {bp[e->ma_sensor]};
    memcpy(e->pprior.mean, sensor_p(e, 0, (size_t)e->ma_sensor), 3 * sizeof(double));
    TRY(mocap_problem_add_residual(P, mocap_term_vec_prior_eval, &e->pprior, 3, 1, b1, NULL));
    int b2[1] = {bv[e->ma_sensor]};
    TRY(mocap_problem_add_residual(P, mocap_term_vec_prior_eval, &e->vprior, 3, 1, b2, NULL));
  }
  /* Zero velocity in the still start (choice, docs/model.md): the detector of
   * still_start found the sensor still for the window, so its velocity is
   * about zero at every step in it. Besides being true, this fixes the
   * constant velocity of the whole body (a Galilean boost changes no inertial
   * measurement) over the window rather than at one instant; with the prior at
   * step 0 only, that direction is so flat over minutes (~3e-8 per unit step
   * at 10 minutes) that the Gauss-Newton crawls along it. */
  if (opt.use_still_velocity) {
    size_t n_still = (size_t)ceil(opt.still_s / e->T - 1e-9); /* steps inside [0, still_s) */
    if (n_still > N) n_still = N;
    for (size_t s = 0; s < ns; ++s) {
      if (!e->still[s]) continue;
      for (size_t t = (s == (size_t)e->ma_sensor) ? 1 : 0; t < n_still; ++t) {
        int b1[1] = {bv[t * ns + s]};
        TRY(mocap_problem_add_residual(P, mocap_term_vec_prior_eval, &e->vprior, 3, 1, b1, NULL));
      }
    }
  }
  for (size_t t = 0; t < N; ++t) {
    for (size_t s = 0; s < ns; ++s) {
      int j = B->sensors[s].segment;
      int b3[3] = {bp[t * ns + s], gp[t * nseg + (size_t)j], gq[t * nseg + (size_t)j]};
      TRY(mocap_problem_add_residual(P, mocap_term_placement_pos_eval, &e->ppos[s], 3, 3, b3, NULL));
      int b2[2] = {bq[t * ns + s], gq[t * nseg + (size_t)j]};
      TRY(mocap_problem_add_residual(P, mocap_term_placement_ori_eval, &e->pori[s], 3, 2, b2, NULL));
      if (t + 1 < N) {
        int b7[7] = {bp[t * ns + s], bv[t * ns + s], bq[t * ns + s], bp[(t + 1) * ns + s],
                     bv[(t + 1) * ns + s], bq[(t + 1) * ns + s], bb[s]};
        TRY(mocap_problem_add_residual(P, mocap_term_dynamics_eval, &e->dyn[t * ns + s], 9, 7, b7, NULL));
      }
    }
    if (opt.use_mean_acc && e->ma_sensor >= 0) {
      int b1[1] = {bm[t]};
      TRY(mocap_problem_add_residual(P, mocap_term_vec_prior_eval, &e->ma_prior, 3, 1, b1, NULL));
      if (t + 1 < N) {
        size_t s = (size_t)e->ma_sensor;
        int b4[4] = {bv[t * ns + s], bv[(t + 1) * ns + s], bm[t], bm[t + 1]};
        TRY(mocap_problem_add_residual(P, mocap_term_mean_acc_eval, &e->ma_dyn, 3, 4, b4, NULL));
      }
    }
    for (size_t jj = 0; jj < e->nj; ++jj) {
      const mocap_joint *J = &B->joints[jj];
      int m = J->parent, n = J->child;
      if (J->type == MOCAP_JOINT_HINGE && opt.use_hinge) {
        int b2[2] = {gq[t * nseg + (size_t)m], gq[t * nseg + (size_t)n]};
        TRY(mocap_problem_add_residual(P, mocap_term_hinge_eval, &e->hinge[jj], 2, 2, b2, NULL));
      }
      if (!has_sensor[n]) {
        int b2[2] = {gq[t * nseg + (size_t)m], gq[t * nseg + (size_t)n]};
        TRY(mocap_problem_add_residual(P, mocap_term_rel_ori_eval, &e->rel[n], 3, 2, b2, NULL));
      }
      int b4[4] = {gp[t * nseg + (size_t)m], gq[t * nseg + (size_t)m], gp[t * nseg + (size_t)n],
                   gq[t * nseg + (size_t)n]};
      TRY(mocap_problem_add_constraint(P, mocap_term_joint_eval, &e->joint[jj], 3, 4, b4));
    }
  }
  /* The per-step acceleration prior (docs/model.md, "Single sensor"; off by
   * default: measured, it did not beat the mean acceleration). */
  e->acc_prior.T = e->T;
  e->acc_prior.sigma = opt.acc_prior_sigma;
  for (size_t s = 0; opt.acc_prior_sigma > 0 && s < ns; ++s)
    for (size_t t = 0; t + 1 < N; ++t) {
      int b2[2] = {bv[t * ns + s], bv[(t + 1) * ns + s]};
      TRY(mocap_problem_add_residual(P, mocap_term_acc_prior_eval, &e->acc_prior, 3, 2, b2,
                                     opt.acc_prior_loss.type == MOCAP_LOSS_NONE ? NULL : &opt.acc_prior_loss));
    }
  free(bp), free(bv), free(bq), free(bm), free(gp), free(gq), free(bb), free(has_sensor);
  *out = e;
  return MOCAP_OK;
fail_problem:
  free(bp), free(bv), free(bq), free(bm), free(gp), free(gq), free(bb), free(has_sensor);
  mocap_error_set(err, st, NULL, 0, "estimator: building the problem failed: %s", mocap_status_string(st));
  goto fail;
nomem:
  st = mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "out of memory");
fail:
  mocap_estimator_destroy(&e);
  return st;
}

mocap_problem *mocap_estimator_problem(mocap_estimator *e) { return e ? e->problem : NULL; }
size_t mocap_estimator_num_steps(const mocap_estimator *e) { return e ? e->N : 0; }
double mocap_estimator_step(const mocap_estimator *e) { return e ? e->T : 0.0; }
const double *mocap_estimator_segment_quat(const mocap_estimator *e, size_t t, size_t j) { return seg_q(e, t, j); }
const double *mocap_estimator_segment_pos(const mocap_estimator *e, size_t t, size_t j) { return seg_p(e, t, j); }
const double *mocap_estimator_sensor_quat(const mocap_estimator *e, size_t t, size_t s) { return sensor_q(e, t, s); }
const double *mocap_estimator_sensor_pos(const mocap_estimator *e, size_t t, size_t s) { return sensor_p(e, t, s); }
const double *mocap_estimator_gyro_bias(const mocap_estimator *e, size_t s) { return bias(e, s); }

/* Gathers [t][item][n] arrays of one kind of variable. */
static int gather(const mocap_estimator *e, int sensors, double **pos, double **quat, double **times) {
  size_t n_items = sensors ? e->ns : e->nseg;
  *pos = malloc(e->N * n_items * 3 * sizeof **pos);
  *quat = malloc(e->N * n_items * 4 * sizeof **quat);
  *times = malloc(e->N * sizeof **times);
  if (!*pos || !*quat || !*times) return MOCAP_E_NOMEM;
  for (size_t t = 0; t < e->N; ++t) {
    (*times)[t] = (double)t * e->T;
    for (size_t i = 0; i < n_items; ++i) {
      memcpy(*pos + (t * n_items + i) * 3, sensors ? sensor_p(e, t, i) : seg_p(e, t, i), 3 * sizeof(double));
      memcpy(*quat + (t * n_items + i) * 4, sensors ? sensor_q(e, t, i) : seg_q(e, t, i), 4 * sizeof(double));
    }
  }
  return MOCAP_OK;
}

static int pose_table(const mocap_estimator *e, int sensors, mocap_table **out) {
  double *pos = NULL, *quat = NULL, *times = NULL;
  int st = gather(e, sensors, &pos, &quat, &times);
  if (st == MOCAP_OK) {
    size_t n = sensors ? e->ns : e->nseg;
    const char **names = malloc((n + 1) * sizeof *names);
    if (!names) st = MOCAP_E_NOMEM;
    for (size_t i = 0; names && i < n; ++i) names[i] = sensors ? e->body->sensors[i].name : e->body->segments[i].name;
    if (names) st = mocap_table_from_poses(e->N, n, names, times, pos, quat, out);
    free(names);
  }
  free(pos), free(quat), free(times);
  return st;
}

int mocap_estimator_segments(const mocap_estimator *e, mocap_table **out) { return pose_table(e, 0, out); }
int mocap_estimator_sensors(const mocap_estimator *e, mocap_table **out) { return pose_table(e, 1, out); }

int mocap_estimator_joint_angles(const mocap_estimator *e, mocap_table **out) {
  double *pos = NULL, *quat = NULL, *times = NULL;
  int st = gather(e, 0, &pos, &quat, &times);
  if (st == MOCAP_OK) st = mocap_angles_table(e->body, e->N, times, quat, out);
  free(pos), free(quat), free(times);
  return st;
}

int mocap_estimator_gyro_baseline(const mocap_estimator *e, mocap_table **out) {
  size_t N = e->N, nseg = e->nseg;
  double *quat = malloc(N * nseg * 4 * sizeof *quat), *times = malloc(N * sizeof *times);
  double *chain = malloc(N * 4 * sizeof *chain);
  char *done = calloc(nseg + 1, 1);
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
  free(quat), free(times), free(chain), free(done);
  return st;
}
