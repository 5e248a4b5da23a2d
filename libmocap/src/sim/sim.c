/* sim.c: the ground-truth simulator (docs/simulator.md): options, and the run
 * loop that turns the poses of pose.c into IMU signals. The signals are
 * derivatives of the sensor poses by 6th-order central differences:
 *   omega^S = 2 vec(q^{SL} (x) dq^{LS}/dt)     rad/s
 *   f^S     = R^{SL} (d^2 p^L/dt^2 - g^L)      m/s^2, g^L = [0, 0, -9.81]
 * Direct sampling evaluates a 7-point stencil of step MOCAP__SIM_FD_STEP around
 * every output sample. Device-style output evaluates the poses once per
 * internal sample, differentiates on that grid, and strapdown-integrates the
 * measured samples over every output period (device.c).
 * Quaternions are Hamilton [w,x,y,z], q^{AB} maps B vectors to A. */
#include "mocap/sim.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/util.h"
#include "mocap/quat.h"
#include "mocap/vec3.h"
#include "sim/device.h"
#include "sim/gait.h"
#include "sim/mount.h"
#include "sim/pose.h"
#include "sim/rng.h"

#define MOCAP__PI 3.14159265358979323846

/* Finite-difference step for direct sampling, s. With 6th-order stencils
 * the truncation error is ~h^6 f^(7) (< 1e-9 here) and the round-off
 * ~1e-16 |p| / h^2 (< 1e-9 m/s^2); tests compare with h/4. */
#define MOCAP__SIM_FD_STEP 1e-3
/* Gravity in L. */
#define MOCAP__SIM_GRAVITY 9.81
/* Magnetic field: unit direction, north along +x of L, 67 deg below the
 * horizontal (central Europe). */
#define MOCAP__SIM_MAG_INCLINATION_DEG 67.0
/* Wobble: each of the 6 components (rotation vector, rad; translation, m) is
 * a sum of this many sinusoids of amplitude wobble / MOCAP__SIM_WOBBLE_N with
 * random frequencies in [FMIN, FMAX] Hz and random phases. */
#define MOCAP__SIM_WOBBLE_N 3
#define MOCAP__SIM_WOBBLE_FMIN 0.5
#define MOCAP__SIM_WOBBLE_FMAX 3.0
/* Default length and rate of a simulation. */
#define MOCAP__SIM_DEFAULT_DURATION_S 10.0
#define MOCAP__SIM_DEFAULT_RATE_HZ 120.0
#define MOCAP__SIM_DEFAULT_SEED 1
/* Minimum standing phase, s. */
#define MOCAP__SIM_MIN_STANDING_S 2.0
/* Offsets between the random streams: parameters (seed), white noise,
 * random mountings, the gyroscope bias random walk. */
#define MOCAP__SIM_NOISE_STREAM 0xA0761D6478BD642FULL
#define MOCAP__SIM_MOUNT_STREAM 0xE7037ED1A0B428DBULL
#define MOCAP__SIM_RW_STREAM 0x8EBC6AF09C88C6E3ULL
/* Most samples a simulation may produce (internal ones included). */
#define MOCAP__SIM_MAX_SAMPLES 1e9
/* An internal rate must be this close to an integer multiple of the output. */
#define MOCAP__SIM_RATE_RTOL 1e-9

/* Half-width of the difference stencils (offsets -3..3 steps). */
#define FD_HALF 3
#define FD_N (2 * FD_HALF + 1)
static const double FD1[FD_N] = {-1.0 / 60, 3.0 / 20, -3.0 / 4, 0.0, 3.0 / 4, -3.0 / 20, 1.0 / 60};
static const double FD2[FD_N] = {1.0 / 90, -3.0 / 20, 3.0 / 2, -49.0 / 18, 3.0 / 2, -3.0 / 20, 1.0 / 90};

mocap_sim_options mocap_sim_options_default(void) {
  mocap_sim_options o;
  memset(&o, 0, sizeof o);
  o.motion = MOCAP_SIM_WALK;
  o.duration_s = MOCAP__SIM_DEFAULT_DURATION_S;
  o.imu_rate_hz = MOCAP__SIM_DEFAULT_RATE_HZ;
  o.seed = MOCAP__SIM_DEFAULT_SEED;
  o.noise = MOCAP_SIM_NOISE_MTW;
  o.standing_s = MOCAP_SIM_DEFAULT_STANDING_S;
  o.gyro_density = MOCAP_SIM_MTW_GYRO_DENSITY;
  o.acc_density = MOCAP_SIM_MTW_ACC_DENSITY;
  o.gyro_bias = MOCAP_SIM_MTW_GYRO_BIAS;
  o.acc_bias = MOCAP_SIM_MTW_ACC_BIAS;
  o.mag_error = MOCAP_SIM_MTW_MAG_ERROR;
  o.mag_density = MOCAP_SIM_MTW_MAG_DENSITY;
  o.wobble_angle = MOCAP_SIM_MTW_WOBBLE_ANGLE;
  o.wobble_pos = MOCAP_SIM_MTW_WOBBLE_POS;
  o.mounting = MOCAP_SIM_MOUNT_TEMPLATE;
  o.mount_tilt = MOCAP_SIM_DEFAULT_MOUNT_TILT;
  o.acc_range = MOCAP_SIM_ACC_RANGE;
  o.gyro_range = MOCAP_SIM_GYRO_RANGE;
  return o;
}

#define INVALID(...) mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, __VA_ARGS__)

int mocap_sim_options_validate(const mocap_sim_options *opt, mocap_error *err) {
  if (!opt) return INVALID("sim options: NULL");
  if ((int)opt->motion < 0 || (int)opt->motion >= MOCAP_SIM_N_MOTIONS)
    return INVALID("sim option motion: unknown value %d", (int)opt->motion);
  if (opt->noise != MOCAP_SIM_NOISE_NONE && opt->noise != MOCAP_SIM_NOISE_MTW)
    return INVALID("sim option noise: unknown value %d", (int)opt->noise);
  if (!isfinite(opt->standing_s) || opt->standing_s < MOCAP__SIM_MIN_STANDING_S)
    return INVALID("sim option standing_s: must be >= %g s (got %g)", MOCAP__SIM_MIN_STANDING_S,
                   opt->standing_s);
  if (opt->no_still_start != 0 && opt->no_still_start != 1)
    return INVALID("sim option no_still_start: must be 0 or 1 (got %d)", opt->no_still_start);
  if (opt->no_still_start && opt->motion == MOCAP_SIM_STATIC)
    return INVALID("sim option no_still_start: the static motion has no motion to start in");
  double min_dur = opt->no_still_start ? 0.0 : opt->standing_s;
  if (!isfinite(opt->duration_s) || opt->duration_s < min_dur || opt->duration_s <= 0.0)
    return INVALID("sim option duration_s: must be finite and >= standing_s = %g s (got %g)",
                   min_dur, opt->duration_s);
  if (!isfinite(opt->imu_rate_hz) || opt->imu_rate_hz <= 0.0)
    return INVALID("sim option imu_rate_hz: must be > 0 and finite (got %g)", opt->imu_rate_hz);
  double fs = opt->device_rate_hz > 0.0 ? opt->device_rate_hz : opt->imu_rate_hz;
  if (opt->duration_s * fs > MOCAP__SIM_MAX_SAMPLES)
    return INVALID("sim option duration_s: %g s at %g Hz is too many samples", opt->duration_s, fs);
  if (!isfinite(opt->device_rate_hz) || opt->device_rate_hz < 0.0)
    return INVALID("sim option device_rate_hz: must be 0 (off) or a rate in Hz (got %g)",
                   opt->device_rate_hz);
  if (opt->device_rate_hz > 0.0) {
    double m = opt->device_rate_hz / opt->imu_rate_hz;
    if (m < 2.0 - MOCAP__SIM_RATE_RTOL || fabs(m - round(m)) > MOCAP__SIM_RATE_RTOL * m)
      return INVALID("sim option device_rate_hz: %g Hz is not an integer multiple >= 2 of the "
                     "output rate %g Hz",
                     opt->device_rate_hz, opt->imu_rate_hz);
  }
  const struct {
    const char *name;
    double v;
  } nz[] = {{"gyro_density", opt->gyro_density}, {"acc_density", opt->acc_density},
            {"gyro_bias", opt->gyro_bias},       {"acc_bias", opt->acc_bias},
            {"mag_error", opt->mag_error},       {"mag_density", opt->mag_density},
            {"wobble_angle", opt->wobble_angle}, {"wobble_pos", opt->wobble_pos},
            {"gyro_bias_rw", opt->gyro_bias_rw}};
  for (size_t i = 0; i < sizeof nz / sizeof nz[0]; ++i)
    if (!isfinite(nz[i].v) || nz[i].v < 0.0)
      return INVALID("sim option %s: must be >= 0 and finite (got %g)", nz[i].name, nz[i].v);
  if (opt->mounting != MOCAP_SIM_MOUNT_TEMPLATE && opt->mounting != MOCAP_SIM_MOUNT_RANDOM)
    return INVALID("sim option mounting: unknown value %d", (int)opt->mounting);
  if (!isfinite(opt->mount_tilt) || opt->mount_tilt < 0.0 || opt->mount_tilt >= 0.5 * MOCAP__PI)
    return INVALID("sim option mount_tilt: must be in [0, pi/2) rad (got %g)", opt->mount_tilt);
  if (!isfinite(opt->knee_axial_rotation) || opt->knee_axial_rotation < 0.0 || opt->knee_axial_rotation > 0.5)
    return INVALID("sim option knee_axial_rotation: must be in [0, 0.5] rad (got %g)", opt->knee_axial_rotation);
  if (!isfinite(opt->acc_range) || opt->acc_range <= 0.0 || !isfinite(opt->gyro_range) ||
      opt->gyro_range <= 0.0)
    return INVALID("sim option acc_range, gyro_range: must be > 0 and finite (got %g, %g)",
                   opt->acc_range, opt->gyro_range);
  if (opt->n_faults > MOCAP_SIM_MAX_FAULTS)
    return INVALID("sim option n_faults: at most %d faults (got %zu)", MOCAP_SIM_MAX_FAULTS,
                   opt->n_faults);
  for (size_t i = 0; i < opt->n_faults; ++i) {
    const mocap_sim_fault *f = &opt->faults[i];
    if (!memchr(f->sensor, '\0', sizeof f->sensor) || !f->sensor[0])
      return INVALID("sim option faults[%zu]: no sensor name", i);
    if (f->kind != MOCAP_SIM_FAULT_CONSTANT && f->kind != MOCAP_SIM_FAULT_SATURATE)
      return INVALID("sim option faults[%zu] (%s): unknown kind %d", i, f->sensor, (int)f->kind);
    if (!isfinite(f->t0) || !isfinite(f->t1) || f->t0 < 0.0 || !(f->t1 > f->t0))
      return INVALID("sim option faults[%zu] (%s): needs 0 <= t0 < t1 (got %g, %g)", i, f->sensor,
                     f->t0, f->t1);
  }
  return MOCAP_OK;
}

static const char *const motion_names[MOCAP_SIM_N_MOTIONS] = {"walk",   "jog",          "squat",
                                                              "static", "sit-to-stand", "mixed"};

int mocap_sim_motion_parse(const char *name) {
  if (!name) return -1;
  for (int i = 0; i < MOCAP_SIM_N_MOTIONS; ++i)
    if (strcmp(name, motion_names[i]) == 0) return i;
  return -1;
}

const char *mocap_sim_motion_name(mocap_sim_motion m) {
  if ((int)m < 0 || (int)m >= MOCAP_SIM_N_MOTIONS) return "unknown";
  return motion_names[m];
}

static const char *const mounting_names[2] = {"template", "random"};

int mocap_sim_mounting_parse(const char *name) {
  if (!name) return -1;
  for (int i = 0; i < 2; ++i)
    if (strcmp(name, mounting_names[i]) == 0) return i;
  return -1;
}

const char *mocap_sim_mounting_name(mocap_sim_mounting m) {
  return (int)m >= 0 && (int)m < 2 ? mounting_names[m] : "unknown";
}

/* ---- sensors on the segments ------------------------------------------------ */

typedef struct sensor_ctx {
  const mocap_body *tb;    /* the truth body: the true mountings */
  size_t nsen;
  double wob_scale[6];
  double *wob_f, *wob_ph;  /* [sensor][6][N] */
  double *mag_q;           /* [sensor][4], the fixed magnetic direction error, in L */
} sensor_ctx;

/* Sensor poses from segment poses; act scales the wobble. */
static void sensor_poses(const sensor_ctx *c, double t, double act, const double *seg_p,
                         const double *seg_q, double *sen_p, double *sen_q) {
  for (size_t i = 0; i < c->nsen; ++i) {
    const mocap_sensor *sn = &c->tb->sensors[i];
    const double *qb = seg_q + 4 * sn->segment, *pb = seg_p + 3 * sn->segment;
    double w[6] = {0, 0, 0, 0, 0, 0};
    if (c->wob_f && act > 0.0)
      for (int k = 0; k < 6; ++k) {
        double acc = 0.0;
        for (int n = 0; n < MOCAP__SIM_WOBBLE_N; ++n) {
          size_t idx = (i * 6 + (size_t)k) * MOCAP__SIM_WOBBLE_N + (size_t)n;
          acc += sin(2.0 * MOCAP__PI * c->wob_f[idx] * t + c->wob_ph[idx]);
        }
        w[k] = act * c->wob_scale[k] * acc;
      }
    /* Sensor = segment (x) (offset, q^{BS}) (x) wobble; the wobble is in the
     * sensor's nominal frame. */
    double qbs[4], qw[4], r[3], tw[3];
    mocap_quat_mul(qb, sn->q_bs, qbs);
    mocap_quat_exp(w, qw);
    mocap_quat_mul(qbs, qw, sen_q + 4 * i);
    mocap_quat_rotate(sn->q_bs, w + 3, tw);
    for (int k = 0; k < 3; ++k) tw[k] += sn->offset[k];
    mocap_quat_rotate(qb, tw, r);
    for (int k = 0; k < 3; ++k) sen_p[3 * i + k] = pb[k] + r[k];
  }
}

/* Velocity and acceleration in L and the angular rate in S at the centre of
 * the stencil P[0..6], Q[0..6] of step h (positions relative to the centre,
 * so the differences keep their digits). */
static void stencil(const double *const P[FD_N], const double *const Q[FD_N], double h, double v[3],
                    double acc[3], double omega[3]) {
  const double *q0 = Q[FD_HALF], *p0 = P[FD_HALF];
  double qd[4] = {0, 0, 0, 0};
  for (int m = 0; m < 3; ++m) v[m] = acc[m] = 0.0;
  for (int o = 0; o < FD_N; ++o) {
    /* q and -q are the same rotation; difference the one near q0. */
    double sgn = (Q[o][0] * q0[0] + Q[o][1] * q0[1] + Q[o][2] * q0[2] + Q[o][3] * q0[3]) < 0 ? -1 : 1;
    for (int m = 0; m < 3; ++m) {
      v[m] += FD1[o] * (P[o][m] - p0[m]);
      acc[m] += FD2[o] * (P[o][m] - p0[m]);
    }
    for (int m = 0; m < 4; ++m) qd[m] += FD1[o] * sgn * Q[o][m];
  }
  for (int m = 0; m < 3; ++m) {
    v[m] /= h;
    acc[m] /= h * h;
  }
  for (int m = 0; m < 4; ++m) qd[m] /= h;
  double qc[4], wq[4];
  mocap_quat_conj(q0, qc);
  mocap_quat_mul(qc, qd, wq);
  omega[0] = 2.0 * wq[1];
  omega[1] = 2.0 * wq[2];
  omega[2] = 2.0 * wq[3];
}

/* Specific force in S from the acceleration in L. */
static void specific_force(const double q[4], const double acc[3], double f[3]) {
  double fl[3] = {acc[0], acc[1], acc[2] + MOCAP__SIM_GRAVITY};
  mocap_quat_rotate_inv(q, fl, f);
}

/* ---- the result ---------------------------------------------------------------- */

void mocap_sim_destroy(mocap_sim_result **res) {
  if (!res || !*res) return;
  mocap_sim_result *r = *res;
  mocap__free(r->time);
  mocap__free(r->seg_pos);
  mocap__free(r->seg_quat);
  mocap__free(r->sensor_pos);
  mocap__free(r->sensor_vel);
  mocap__free(r->sensor_quat);
  mocap__free(r->gyro_bias);
  mocap__free(r->gyro_bias_t);
  mocap__free(r->acc_bias);
  mocap__free(r->contact);
  mocap__free(r->contact_point);
  mocap_recording_destroy(&r->rec);
  mocap_body_destroy(&r->truth_body);
  mocap__free(r);
  *res = NULL;
}

static int check_body(const mocap_body *b, mocap_error *err) {
  const char *p = b->path ? b->path : "body";
  if (b->n_segments == 0 || !b->segments)
    return mocap_error_set(err, MOCAP_E_MODEL, p, 0, "segments: none");
  if (b->root < 0 || (size_t)b->root >= b->n_segments)
    return mocap_error_set(err, MOCAP_E_MODEL, p, 0, "root: not a segment");
  for (size_t j = 0; j < b->n_joints; ++j)
    if (b->joints[j].parent < 0 || (size_t)b->joints[j].parent >= b->n_segments ||
        b->joints[j].child < 0 || (size_t)b->joints[j].child >= b->n_segments)
      return mocap_error_set(err, MOCAP_E_MODEL, p, 0, "joints[%zu]: bad segment index", j);
  for (size_t i = 0; i < b->n_sensors; ++i)
    if (b->sensors[i].segment < 0 || (size_t)b->sensors[i].segment >= b->n_segments)
      return mocap_error_set(err, MOCAP_E_MODEL, p, 0, "sensors[%zu]: bad segment index", i);
  return MOCAP_OK;
}

/* Allocates the result arrays and the recording. */
static int result_alloc(const mocap_body *body, const mocap_sim_options *opt, size_t n,
                        mocap_sim_result **out, mocap_error *err) {
  size_t nseg = body->n_segments, nsen = body->n_sensors;
  mocap_sim_result *r = mocap__calloc(1, sizeof *r);
  if (!r) return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "simulator: out of memory");
  r->n_samples = n;
  r->n_segments = nseg;
  r->n_sensors = nsen;
  r->device_rate_hz = opt->device_rate_hz;
  r->time = mocap__calloc(n, sizeof(double));
  r->seg_pos = mocap__calloc(n * nseg * 3, sizeof(double));
  r->seg_quat = mocap__calloc(n * nseg * 4, sizeof(double));
  r->sensor_pos = mocap__calloc(n * nsen * 3 + 1, sizeof(double));
  r->sensor_vel = mocap__calloc(n * nsen * 3 + 1, sizeof(double));
  r->sensor_quat = mocap__calloc(n * nsen * 4 + 1, sizeof(double));
  r->gyro_bias = mocap__calloc(nsen * 3 + 1, sizeof(double));
  r->gyro_bias_t = mocap__calloc(n * nsen * 3 + 1, sizeof(double));
  r->acc_bias = mocap__calloc(nsen * 3 + 1, sizeof(double));
  r->contact = mocap__calloc(n * 2 + 1, 1);
  r->contact_point = mocap__calloc(n * 2 * 3 + 1, sizeof(double));
  const char **names = mocap__calloc(nsen + 1, sizeof *names);
  int st = MOCAP_OK;
  if (!r->time || !r->seg_pos || !r->seg_quat || !r->sensor_pos || !r->sensor_vel ||
      !r->sensor_quat || !r->gyro_bias || !r->gyro_bias_t || !r->acc_bias || !r->contact ||
      !r->contact_point || !names) {
    st = MOCAP_E_NOMEM;
  } else {
    for (size_t i = 0; i < nsen; ++i) names[i] = body->sensors[i].name;
    st = mocap_recording_create(nsen, n, opt->imu_rate_hz, names, 1, &r->rec);
    if (st == MOCAP_OK && opt->device_rate_hz > 0.0) st = mocap_recording_add_deltas(r->rec);
  }
  mocap__free(names);
  if (st != MOCAP_OK) {
    mocap_sim_destroy(&r);
    return mocap_error_set(err, st, NULL, 0, "simulator: cannot allocate the result");
  }
  *out = r;
  return MOCAP_OK;
}

/* Random per-sensor parameters, in body order: gyro bias xyz, accelerometer
 * bias xyz, magnetic error axis (3 normals), then the wobble frequencies and
 * phases (6 components x N sinusoids, frequency then phase). */
static int sensor_init(sensor_ctx *c, const mocap_body *tb, const mocap_sim_options *opt,
                       mocap__rng *rng, mocap_sim_result *res, mocap_error *err) {
  memset(c, 0, sizeof *c);
  c->tb = tb;
  c->nsen = tb->n_sensors;
  c->mag_q = mocap__calloc((c->nsen ? c->nsen : 1) * 4, sizeof(double));
  if (!c->mag_q) return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "simulator: out of memory");
  for (size_t i = 0; i < c->nsen; ++i) mocap_quat_identity(c->mag_q + 4 * i);
  if (opt->noise != MOCAP_SIM_NOISE_MTW) return MOCAP_OK;
  c->wob_f = mocap__calloc(c->nsen * 6 * MOCAP__SIM_WOBBLE_N + 1, sizeof(double));
  c->wob_ph = mocap__calloc(c->nsen * 6 * MOCAP__SIM_WOBBLE_N + 1, sizeof(double));
  if (!c->wob_f || !c->wob_ph)
    return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "simulator: out of memory");
  for (int k = 0; k < 6; ++k)
    c->wob_scale[k] = (k < 3 ? opt->wobble_angle : opt->wobble_pos) / MOCAP__SIM_WOBBLE_N;
  for (size_t i = 0; i < c->nsen; ++i) {
    for (int k = 0; k < 3; ++k) res->gyro_bias[3 * i + k] = opt->gyro_bias * mocap__rng_normal(rng);
    for (int k = 0; k < 3; ++k) res->acc_bias[3 * i + k] = opt->acc_bias * mocap__rng_normal(rng);
    double ax[3];
    for (int k = 0; k < 3; ++k) ax[k] = mocap__rng_normal(rng);
    double n = mocap_vec3_norm(ax);
    for (int k = 0; k < 3; ++k) ax[k] = n > 0.0 ? ax[k] * opt->mag_error / n : 0.0;
    mocap_quat_exp(ax, c->mag_q + 4 * i);
    for (size_t m = 0; m < 6 * MOCAP__SIM_WOBBLE_N; ++m) {
      size_t idx = i * 6 * MOCAP__SIM_WOBBLE_N + m;
      c->wob_f[idx] = MOCAP__SIM_WOBBLE_FMIN +
                      (MOCAP__SIM_WOBBLE_FMAX - MOCAP__SIM_WOBBLE_FMIN) * mocap__rng_uniform(rng);
      c->wob_ph[idx] = 2.0 * MOCAP__PI * mocap__rng_uniform(rng);
    }
  }
  return MOCAP_OK;
}

static void sensor_free(sensor_ctx *c) {
  mocap__free(c->wob_f);
  mocap__free(c->wob_ph);
  mocap__free(c->mag_q);
}

/* ---- the run ------------------------------------------------------------------ */

/* Everything the sample loops share. */
typedef struct run_ctx {
  const mocap_sim_options *opt;
  mocap_sim_result *r;
  mocap__pose_model pm;
  sensor_ctx sc;
  mocap__rng nrng, wrng;
  int mtw;
  double *bias;            /* [sensor][3], the current gyroscope bias */
  double rw_step;          /* random-walk std per simulation step */
} run_ctx;

static int fault_active(const mocap_sim_result *r, size_t sensor, double t, mocap_sim_fault_kind k) {
  for (size_t i = 0; i < r->n_faults; ++i)
    if ((size_t)r->fault_sensor[i] == sensor && r->faults[i].kind == k && t >= r->faults[i].t0 &&
        t <= r->faults[i].t1)
      return 1;
  return 0;
}

static void walk_bias(run_ctx *c) {
  if (c->rw_step <= 0.0) return;
  for (size_t m = 0; m < c->r->n_sensors * 3; ++m) c->bias[m] += c->rw_step * mocap__rng_normal(&c->wrng);
}

/* Truth of output sample k from the centre pose. */
static void store_truth(run_ctx *c, size_t k, double t, const double *seg_p, const double *seg_q,
                        const double *sen_p, const double *sen_q, const double *vel) {
  mocap_sim_result *r = c->r;
  size_t nseg = r->n_segments, nsen = r->n_sensors;
  r->time[k] = t;
  memcpy(r->seg_pos + k * nseg * 3, seg_p, nseg * 3 * sizeof(double));
  memcpy(r->seg_quat + k * nseg * 4, seg_q, nseg * 4 * sizeof(double));
  memcpy(r->sensor_pos + k * nsen * 3, sen_p, nsen * 3 * sizeof(double));
  memcpy(r->sensor_quat + k * nsen * 4, sen_q, nsen * 4 * sizeof(double));
  memcpy(r->sensor_vel + k * nsen * 3, vel, nsen * 3 * sizeof(double));
  memcpy(r->gyro_bias_t + k * nsen * 3, c->bias, nsen * 3 * sizeof(double));
  for (size_t f = 0; f < r->n_feet; ++f)
    r->contact[k * r->n_feet + f] =
        (unsigned char)mocap__pose_contact(&c->pm, (int)f, t, r->contact_point + (k * r->n_feet + f) * 3);
}

static void magnetometer(run_ctx *c, size_t i, const double q[4], double *M) {
  double mL[3];
  mocap_quat_rotate(c->sc.mag_q + 4 * i, c->r->mag_field, mL);
  mocap_quat_rotate_inv(q, mL, M);
  if (c->mtw) {
    double sm = c->opt->mag_density * sqrt(c->opt->imu_rate_hz);
    for (int m = 0; m < 3; ++m) M[m] += sm * mocap__rng_normal(&c->nrng);
    double nm = mocap_vec3_norm(M);
    if (nm > 0.0)
      for (int m = 0; m < 3; ++m) M[m] /= nm;
  }
}

/* Direct sampling: a stencil of step h around every output sample. */
static int run_direct(run_ctx *c, double h, mocap_error *err) {
  mocap_sim_result *r = c->r;
  size_t nseg = r->n_segments, nsen = r->n_sensors, n = r->n_samples;
  double *sp = mocap__calloc(FD_N * nseg * 3, sizeof(double)), *sq = mocap__calloc(FD_N * nseg * 4, sizeof(double));
  double *pp = mocap__calloc(FD_N * nsen * 3 + 1, sizeof(double)), *pq = mocap__calloc(FD_N * nsen * 4 + 1, sizeof(double));
  double *vel = mocap__calloc(nsen * 3 + 1, sizeof(double));
  if (!sp || !sq || !pp || !pq || !vel) {
    mocap__free(sp), mocap__free(sq), mocap__free(pp), mocap__free(pq), mocap__free(vel);
    return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "simulator: out of memory");
  }
  double sg = c->mtw ? c->opt->gyro_density * sqrt(c->opt->imu_rate_hz) : 0.0;
  double sa = c->mtw ? c->opt->acc_density * sqrt(c->opt->imu_rate_hz) : 0.0;
  for (size_t k = 0; k < n; ++k) {
    double t = (double)k / c->opt->imu_rate_hz;
    for (int o = 0; o < FD_N; ++o) {
      double to = t + (o - FD_HALF) * h;
      double a = mocap__pose_eval(&c->pm, to, sp + o * nseg * 3, sq + o * nseg * 4, NULL);
      sensor_poses(&c->sc, to, a, sp + o * nseg * 3, sq + o * nseg * 4, pp + o * nsen * 3,
                   pq + o * nsen * 4);
    }
    if (k > 0) walk_bias(c);
    double gyr[3], f[3];
    for (size_t i = 0; i < nsen; ++i) {
      const double *P[FD_N], *Q[FD_N];
      for (int o = 0; o < FD_N; ++o) {
        P[o] = pp + (o * nsen + i) * 3;
        Q[o] = pq + (o * nsen + i) * 4;
      }
      double acc[3];
      stencil(P, Q, h, vel + 3 * i, acc, gyr);
      specific_force(Q[FD_HALF], acc, f);
      double *G = MOCAP_REC_GYR(r->rec, i, k), *A = MOCAP_REC_ACC(r->rec, i, k);
      for (int m = 0; m < 3; ++m) {
        G[m] = gyr[m] + c->bias[3 * i + m];
        A[m] = f[m] + r->acc_bias[3 * i + m];
      }
      double *M = MOCAP_REC_MAG(r->rec, i, k);
      /* Fixed draw order per sample and sensor: gyro xyz, acc xyz, mag xyz. */
      if (c->mtw) {
        for (int m = 0; m < 3; ++m) G[m] += sg * mocap__rng_normal(&c->nrng);
        for (int m = 0; m < 3; ++m) A[m] += sa * mocap__rng_normal(&c->nrng);
      }
      magnetometer(c, i, Q[FD_HALF], M);
      if (fault_active(r, i, t, MOCAP_SIM_FAULT_SATURATE)) {
        mocap__fault_rails(G, c->opt->gyro_range);
        mocap__fault_rails(A, c->opt->acc_range);
      }
    }
    store_truth(c, k, t, sp + FD_HALF * nseg * 3, sq + FD_HALF * nseg * 4, pp + FD_HALF * nsen * 3,
                pq + FD_HALF * nsen * 4, vel);
  }
  mocap__free(sp), mocap__free(sq), mocap__free(pp), mocap__free(pq), mocap__free(vel);
  return MOCAP_OK;
}

/* Device-style output: the poses on the internal grid, differentiated there,
 * measured with noise at the internal rate and strapdown-integrated over each
 * output period. The noiseless part of each increment is exact (from the true
 * orientations and velocities at the period's ends); the integrator supplies
 * only the effect of the measurement errors, as the difference between
 * integrating the measured and the true samples, so its own discretisation
 * error cancels. */
static int run_device(run_ctx *c, mocap_error *err) {
  mocap_sim_result *r = c->r;
  size_t nseg = r->n_segments, nsen = r->n_sensors, n = r->n_samples;
  const long M = lround(c->opt->device_rate_hz / c->opt->imu_rate_hz);
  const double h = 1.0 / c->opt->device_rate_hz, T = (double)M * h;
  double *sp = mocap__calloc(FD_N * nseg * 3, sizeof(double)), *sq = mocap__calloc(FD_N * nseg * 4, sizeof(double));
  double *pp = mocap__calloc(FD_N * nsen * 3 + 1, sizeof(double)), *pq = mocap__calloc(FD_N * nsen * 4 + 1, sizeof(double));
  double *vel = mocap__calloc(nsen * 3 + 1, sizeof(double)), *prev = mocap__calloc(nsen * 12 + 1, sizeof(double));
  double *qv0 = mocap__calloc(nsen * 7 + 1, sizeof(double));
  mocap__sdi *st = mocap__calloc(2 * nsen + 1, sizeof *st);
  if (!sp || !sq || !pp || !pq || !vel || !prev || !qv0 || !st) {
    mocap__free(sp), mocap__free(sq), mocap__free(pp), mocap__free(pq), mocap__free(vel), mocap__free(prev), mocap__free(qv0), mocap__free(st);
    return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "simulator: out of memory");
  }
  double sg = c->mtw ? c->opt->gyro_density * sqrt(c->opt->device_rate_hz) : 0.0;
  double sa = c->mtw ? c->opt->acc_density * sqrt(c->opt->device_rate_hz) : 0.0;
  /* The grid runs from the start of row 0's period, -T, to the last sample;
   * the ring holds the 7 poses of the stencil around the centre jc. */
  const long j0 = -M, j1 = (long)(n - 1) * M;
  for (long j = j0 - FD_HALF; j <= j1 + FD_HALF; ++j) {
    size_t slot = (size_t)((j - (j0 - FD_HALF)) % FD_N);
    double tj = (double)j * h;
    double a = mocap__pose_eval(&c->pm, tj, sp + slot * nseg * 3, sq + slot * nseg * 4, NULL);
    sensor_poses(&c->sc, tj, a, sp + slot * nseg * 3, sq + slot * nseg * 4, pp + slot * nsen * 3,
                 pq + slot * nsen * 4);
    long jc = j - FD_HALF;
    if (jc < j0) continue;
    double tc = (double)jc * h;
    size_t cs = (size_t)((jc - (j0 - FD_HALF)) % FD_N);
    if (jc > j0) walk_bias(c);
    for (size_t i = 0; i < nsen; ++i) {
      const double *P[FD_N], *Q[FD_N];
      for (int o = 0; o < FD_N; ++o) {
        size_t so = (size_t)((jc - FD_HALF + o - (j0 - FD_HALF)) % FD_N);
        P[o] = pp + (so * nsen + i) * 3;
        Q[o] = pq + (so * nsen + i) * 4;
      }
      double acc[3], w[3], f[3], wm[3], fm[3];
      stencil(P, Q, h, vel + 3 * i, acc, w);
      specific_force(Q[FD_HALF], acc, f);
      for (int m = 0; m < 3; ++m) {
        wm[m] = w[m] + c->bias[3 * i + m];
        fm[m] = f[m] + r->acc_bias[3 * i + m];
      }
      /* Fixed draw order per internal sample and sensor: gyro xyz, acc xyz. */
      if (c->mtw) {
        for (int m = 0; m < 3; ++m) wm[m] += sg * mocap__rng_normal(&c->nrng);
        for (int m = 0; m < 3; ++m) fm[m] += sa * mocap__rng_normal(&c->nrng);
      }
      if (fault_active(r, i, tc, MOCAP_SIM_FAULT_SATURATE)) {
        mocap__fault_rails(wm, c->opt->gyro_range);
        mocap__fault_rails(fm, c->opt->acc_range);
      }
      double *pv = prev + 12 * i; /* previous true w, f and measured w, f */
      if (jc > j0) {
        mocap__sdi_step(&st[2 * i], pv, pv + 3, w, f, h);
        mocap__sdi_step(&st[2 * i + 1], pv + 6, pv + 9, wm, fm, h);
      }
      memcpy(pv, w, sizeof w);
      memcpy(pv + 3, f, sizeof f);
      memcpy(pv + 6, wm, sizeof wm);
      memcpy(pv + 9, fm, sizeof fm);
    }
    if ((jc - j0) % M != 0) continue;
    const double *sen_q = pq + cs * nsen * 4;
    if (jc > j0) {
      size_t k = (size_t)((jc - j0) / M - 1);
      for (size_t i = 0; i < nsen; ++i) {
        const double *q = sen_q + 4 * i, *q0 = qv0 + 7 * i, *v0 = qv0 + 7 * i + 4;
        double qc[4], dqe[4], x[4], dq[4], dve[3], dl[3];
        mocap_quat_conj(q0, qc);
        mocap_quat_mul(qc, q, dqe);
        mocap_quat_conj(st[2 * i].q, qc);
        mocap_quat_mul(qc, st[2 * i + 1].q, x);
        mocap_quat_mul(dqe, x, dq);
        mocap_quat_normalize(dq);
        if (dq[0] < 0.0)
          for (int m = 0; m < 4; ++m) dq[m] = -dq[m];
        for (int m = 0; m < 3; ++m) dl[m] = vel[3 * i + m] - v0[m];
        dl[2] += MOCAP__SIM_GRAVITY * T;
        mocap_quat_rotate_inv(q0, dl, dve);
        double *DQ = MOCAP_REC_DQ(r->rec, i, k), *DV = MOCAP_REC_DV(r->rec, i, k);
        double *G = MOCAP_REC_GYR(r->rec, i, k), *A = MOCAP_REC_ACC(r->rec, i, k), phi[3];
        memcpy(DQ, dq, sizeof dq);
        for (int m = 0; m < 3; ++m) DV[m] = dve[m] + st[2 * i + 1].v[m] - st[2 * i].v[m];
        mocap_quat_log(dq, phi);
        for (int m = 0; m < 3; ++m) {
          G[m] = phi[m] / T;
          A[m] = DV[m] / T;
        }
        if (fault_active(r, i, (double)k * T, MOCAP_SIM_FAULT_SATURATE)) {
          mocap__fault_rails(G, c->opt->gyro_range);
          mocap__fault_rails(A, c->opt->acc_range);
        }
      }
      for (size_t i = 0; i < nsen; ++i) magnetometer(c, i, sen_q + 4 * i, MOCAP_REC_MAG(r->rec, i, k));
      store_truth(c, k, (double)k / c->opt->imu_rate_hz, sp + cs * nseg * 3, sq + cs * nseg * 4,
                  pp + cs * nsen * 3, sen_q, vel);
    }
    for (size_t i = 0; i < nsen; ++i) {
      memcpy(qv0 + 7 * i, sen_q + 4 * i, 4 * sizeof(double));
      memcpy(qv0 + 7 * i + 4, vel + 3 * i, 3 * sizeof(double));
      mocap__sdi_reset(&st[2 * i]);
      mocap__sdi_reset(&st[2 * i + 1]);
    }
  }
  mocap__free(sp), mocap__free(sq), mocap__free(pp), mocap__free(pq), mocap__free(vel), mocap__free(prev), mocap__free(qv0), mocap__free(st);
  return MOCAP_OK;
}

/* CONSTANT faults: every channel of the sensor holds the value of the last
 * sample before the stretch (the first one if it starts at 0). */
static void apply_constant_faults(mocap_sim_result *r) {
  mocap_recording *rec = r->rec;
  for (size_t f = 0; f < r->n_faults; ++f) {
    if (r->faults[f].kind != MOCAP_SIM_FAULT_CONSTANT) continue;
    size_t i = (size_t)r->fault_sensor[f], k0 = 0;
    while (k0 < r->n_samples && r->time[k0] < r->faults[f].t0) ++k0;
    size_t hold = k0 > 0 ? k0 - 1 : 0;
    for (size_t k = k0; k < r->n_samples && r->time[k] <= r->faults[f].t1; ++k) {
      memcpy(MOCAP_REC_ACC(rec, i, k), MOCAP_REC_ACC(rec, i, hold), 3 * sizeof(double));
      memcpy(MOCAP_REC_GYR(rec, i, k), MOCAP_REC_GYR(rec, i, hold), 3 * sizeof(double));
      if (rec->mag) memcpy(MOCAP_REC_MAG(rec, i, k), MOCAP_REC_MAG(rec, i, hold), 3 * sizeof(double));
      if (rec->dq) {
        memcpy(MOCAP_REC_DQ(rec, i, k), MOCAP_REC_DQ(rec, i, hold), 4 * sizeof(double));
        memcpy(MOCAP_REC_DV(rec, i, k), MOCAP_REC_DV(rec, i, hold), 3 * sizeof(double));
      }
    }
  }
}

int mocap__sim_run_fd(const mocap_body *body, const mocap_sim_options *opt, double fd_step,
                      mocap_sim_result **out, mocap_error *err) {
  if (!out) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "simulator: NULL output");
  *out = NULL;
  if (!body) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "simulator: NULL body");
  int st = mocap_sim_options_validate(opt, err);
  if (st != MOCAP_OK) return st;
  if (!(fd_step > 0.0) || !isfinite(fd_step))
    return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "simulator: bad difference step %g", fd_step);
  if ((st = check_body(body, err)) != MOCAP_OK) return st;
  int fsen[MOCAP_SIM_MAX_FAULTS];
  for (size_t i = 0; i < opt->n_faults; ++i) {
    fsen[i] = mocap_body_find_sensor(body, opt->faults[i].sensor);
    if (fsen[i] < 0)
      return mocap_error_set(err, MOCAP_E_INVALID, body->path ? body->path : body->name, 0,
                             "sim option faults[%zu]: no sensor '%s' in the body", i,
                             opt->faults[i].sensor);
  }

  size_t n = (size_t)floor(opt->duration_s * opt->imu_rate_hz + 1e-9) + 1;
  mocap_sim_result *r = NULL;
  if ((st = result_alloc(body, opt, n, &r, err)) != MOCAP_OK) return st;
  r->n_faults = opt->n_faults;
  for (size_t i = 0; i < opt->n_faults; ++i) {
    r->faults[i] = opt->faults[i];
    r->fault_sensor[i] = fsen[i];
  }
  if (mocap_body_copy(body, &r->truth_body) != MOCAP_OK) {
    mocap_sim_destroy(&r);
    return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "simulator: out of memory");
  }
  if (opt->mounting == MOCAP_SIM_MOUNT_RANDOM) {
    mocap__rng mrng;
    mocap__rng_seed(&mrng, opt->seed ^ MOCAP__SIM_MOUNT_STREAM);
    mocap__mount_random(r->truth_body, &mrng, opt->mount_tilt);
  }

  run_ctx c;
  memset(&c, 0, sizeof c);
  c.opt = opt;
  c.r = r;
  c.mtw = opt->noise == MOCAP_SIM_NOISE_MTW;
  mocap__rng prng;
  mocap__rng_seed(&prng, opt->seed);
  mocap__rng_seed(&c.nrng, opt->seed ^ MOCAP__SIM_NOISE_STREAM);
  mocap__rng_seed(&c.wrng, opt->seed ^ MOCAP__SIM_RW_STREAM);
  double inc = MOCAP__SIM_MAG_INCLINATION_DEG * MOCAP__PI / 180.0;
  r->mag_field[0] = cos(inc);
  r->mag_field[1] = 0.0;
  r->mag_field[2] = -sin(inc);
  c.bias = mocap__calloc(body->n_sensors * 3 + 1, sizeof(double));
  st = c.bias ? MOCAP_OK : mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "simulator: out of memory");
  if (st == MOCAP_OK) st = mocap__pose_init(&c.pm, r->truth_body, opt, err);
  if (st == MOCAP_OK) st = sensor_init(&c.sc, r->truth_body, opt, &prng, r, err);
  if (st == MOCAP_OK) {
    memcpy(c.bias, r->gyro_bias, body->n_sensors * 3 * sizeof(double));
    double step = 1.0 / (opt->device_rate_hz > 0.0 ? opt->device_rate_hz : opt->imu_rate_hz);
    c.rw_step = c.mtw ? opt->gyro_bias_rw * sqrt(step) : 0.0;
    if (!c.pm.legacy) {
      r->n_feet = 2;
      for (int f = 0; f < 2; ++f) r->foot_segment[f] = r->truth_body->joints[c.pm.leg[f][2]].child;
    }
    st = opt->device_rate_hz > 0.0 ? run_device(&c, err) : run_direct(&c, fd_step, err);
  }
  mocap__free(c.bias);
  sensor_free(&c.sc);
  mocap__pose_free(&c.pm);
  if (st != MOCAP_OK) {
    mocap_sim_destroy(&r);
    return st;
  }
  apply_constant_faults(r);
  *out = r;
  return MOCAP_OK;
}

int mocap_sim_run(const mocap_body *body, const mocap_sim_options *opt, mocap_sim_result **out,
                  mocap_error *err) {
  return mocap__sim_run_fd(body, opt, MOCAP__SIM_FD_STEP, out, err);
}
