/* test_sim_device.c: Check suite of the simulator's device-side options
 * (mocap/sim.h, docs/simulator.md): device-style output (DELTAQ/DELTAV
 * consistent with the true poses, ACC/GYR from them, noise densities, the
 * bias through the integration, pre-integration of the increments), random
 * sensor mountings (angle and radius bounds, the simulation uses them,
 * truth_body.json round trip), faults (stuck and saturated stretches, their
 * truth file) and the gyroscope bias random walk. */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "mocap/body.h"
#include "mocap/preint.h"
#include "mocap/quat.h"
#include "mocap/recording.h"
#include "mocap/sim.h"
#include "mocap/table.h"
#include "mocap/vec3.h"
#include "test_util.h"

#define PI 3.14159265358979323846
#define GRAVITY 9.81
/* Noiseless increments against the true poses: round-off only. */
#define TOL_DQ_RAD 1e-10
#define TOL_DV_MPS 1e-9
/* Chaining the increments over a whole recording. */
#define TOL_CHAIN_RAD 1e-8
/* Noise statistics: sample std within 10 %, means within 5 sigma. */
#define TOL_STD_REL 0.10
#define MEAN_SIGMAS 5.0
/* The bias through the integration: the increment's error over T is b T to
 * within this fraction (the coning coupling with the motion). */
#define TOL_BIAS_REL 0.02
/* ... and its direction is turned by at most the period's net rotation plus
 * this (rotations that go and come back within the period, coning). */
#define TOL_BIAS_TURN_RAD 1e-2
/* Random mountings: offsets on the skin to round-off. */
#define TOL_RADIUS_M 1e-12
/* Bias random walk: std of one-second increments within 15 % (6000 draws). */
#define TOL_RW_REL 0.15

static mocap_body *load_body(const char *name) {
  char rel[128];
  snprintf(rel, sizeof rel, "models/%s.json", name);
  char *path = tu_src(rel);
  mocap_body *b = NULL;
  mocap_error err;
  int st = mocap_body_load(path, &b, &err);
  free(path);
  ck_assert_msg(st == MOCAP_OK, "body %s: %s", name, err.msg);
  return b;
}

static mocap_sim_result *run_opt(const mocap_body *b, const mocap_sim_options *o) {
  mocap_sim_result *r = NULL;
  mocap_error err;
  ck_assert_msg(mocap_sim_run(b, o, &r, &err) == MOCAP_OK, "sim: %s", err.msg);
  return r;
}

static mocap_sim_options device_opts(mocap_sim_motion m, double dur, double rate, double dev,
                                     mocap_sim_noise noise) {
  mocap_sim_options o = mocap_sim_options_default();
  o.motion = m;
  o.duration_s = dur;
  o.imu_rate_hz = rate;
  o.device_rate_hz = dev;
  o.noise = noise;
  return o;
}

/* The true increment over the period ending at sample k: dq = q_{k-1}^* q_k,
 * dv = R_{k-1}^T (v_k - v_{k-1} - g T). */
static void true_increment(const mocap_sim_result *r, size_t i, size_t k, double T, double dq[4],
                           double dv[3]) {
  size_t ns = r->n_sensors;
  const double *q0 = r->sensor_quat + ((k - 1) * ns + i) * 4, *q1 = r->sensor_quat + (k * ns + i) * 4;
  const double *v0 = r->sensor_vel + ((k - 1) * ns + i) * 3, *v1 = r->sensor_vel + (k * ns + i) * 3;
  double qc[4], d[3] = {v1[0] - v0[0], v1[1] - v0[1], v1[2] - v0[2] + GRAVITY * T};
  mocap_quat_conj(q0, qc);
  mocap_quat_mul(qc, q1, dq);
  mocap_quat_rotate_inv(q0, d, dv);
}

/* ---- increments ------------------------------------------------------------- */

START_TEST(test_increments_exact) {
  mocap_body *b = load_body("lower_body");
  mocap_sim_options o = device_opts(MOCAP_SIM_WALK, 8.0, 60.0, 600.0, MOCAP_SIM_NOISE_NONE);
  mocap_sim_result *r = run_opt(b, &o);
  ck_assert_ptr_nonnull(r->rec->dq);
  ck_assert_ptr_nonnull(r->rec->dv);
  ck_assert_double_eq(r->device_rate_hz, 600.0);
  double T = 1.0 / 60.0, eq = 0.0, ev = 0.0, ea = 0.0, ec = 0.0;
  for (size_t i = 0; i < r->n_sensors; ++i) {
    double q[4];
    memcpy(q, r->sensor_quat + i * 4, sizeof q);
    for (size_t k = 1; k < r->n_samples; ++k) {
      double dq[4], dv[3], phi[3], qn[4];
      true_increment(r, i, k, T, dq, dv);
      const double *DQ = MOCAP_REC_DQ(r->rec, i, k), *DV = MOCAP_REC_DV(r->rec, i, k);
      eq = fmax(eq, mocap_quat_angle_between(dq, DQ));
      for (int m = 0; m < 3; ++m) ev = fmax(ev, fabs(dv[m] - DV[m]));
      /* ACC and GYR are the increments over T. */
      mocap_quat_log(DQ, phi);
      for (int m = 0; m < 3; ++m) {
        ea = fmax(ea, fabs(MOCAP_REC_GYR(r->rec, i, k)[m] - phi[m] / T));
        ea = fmax(ea, fabs(MOCAP_REC_ACC(r->rec, i, k)[m] - DV[m] / T));
      }
      /* Chained, they follow the true orientation. */
      mocap_quat_mul(q, DQ, qn);
      memcpy(q, qn, sizeof q);
      ec = fmax(ec, mocap_quat_angle_between(q, r->sensor_quat + (k * r->n_sensors + i) * 4));
    }
  }
  printf("sim device increments vs truth: dq %.2e rad, dv %.2e m/s, chained %.2e rad\n", eq, ev, ec);
  ck_assert_double_le(eq, TOL_DQ_RAD);
  ck_assert_double_le(ev, TOL_DV_MPS);
  ck_assert_double_le(ea, 1e-12);
  ck_assert_double_le(ec, TOL_CHAIN_RAD);
  /* The library's pre-integration of the increments reproduces the truth
   * too (the convention of docs/formats.md end to end). */
  mocap_preint_options po = mocap_preint_options_default();
  po.imu_rate_hz = 60.0;
  po.opt_rate_hz = 20.0;
  mocap_preint *p = NULL;
  mocap_error err;
  ck_assert_int_eq(mocap_preint_compute_deltas(&po, MOCAP_REC_DQ(r->rec, 3, 0), MOCAP_REC_DV(r->rec, 3, 0),
                                               r->n_samples, &p, &err), MOCAP_OK);
  double eqi = 0.0;
  for (size_t k = 0; k < p->n_intervals; ++k) {
    const double *q0 = r->sensor_quat + (k * p->k * r->n_sensors + 3) * 4;
    const double *q1 = r->sensor_quat + ((k + 1) * p->k * r->n_sensors + 3) * 4;
    double qc[4], dq[4];
    mocap_quat_conj(q0, qc);
    mocap_quat_mul(qc, q1, dq);
    eqi = fmax(eqi, mocap_quat_angle_between(dq, p->iv[k].dq));
  }
  ck_assert_double_le(eqi, TOL_CHAIN_RAD);
  mocap_preint_destroy(&p);
  /* Direct sampling has no increments. */
  mocap_sim_destroy(&r);
  o.device_rate_hz = 0.0;
  r = run_opt(b, &o);
  ck_assert_ptr_null(r->rec->dq);
  mocap_sim_destroy(&r);
  mocap_body_destroy(&b);
}
END_TEST

START_TEST(test_device_noise) {
  /* Standing still at 40 Hz from 600 Hz: the increments carry white noise of
   * the MTw densities at the output rate, around the biases. */
  mocap_body *b = load_body("lower_body");
  mocap_sim_options o = device_opts(MOCAP_SIM_STATIC, 120.0, 40.0, 600.0, MOCAP_SIM_NOISE_MTW);
  mocap_sim_result *r = run_opt(b, &o);
  double T = 1.0 / 40.0, sg = MOCAP_SIM_MTW_GYRO_DENSITY * sqrt(40.0), sa = MOCAP_SIM_MTW_ACC_DENSITY * sqrt(40.0);
  size_t n = r->n_samples - 1;
  const double up[3] = {0.0, 0.0, GRAVITY};
  for (size_t i = 0; i < r->n_sensors; ++i) {
    double f[3];
    mocap_quat_rotate_inv(r->sensor_quat + i * 4, up, f);
    for (int m = 0; m < 3; ++m) {
      double mg = 0, mg2 = 0, ma = 0, ma2 = 0;
      for (size_t k = 1; k < r->n_samples; ++k) {
        double phi[3];
        mocap_quat_log(MOCAP_REC_DQ(r->rec, i, k), phi);
        double g = phi[m] / T - r->gyro_bias[3 * i + (size_t)m];
        double a = MOCAP_REC_DV(r->rec, i, k)[m] / T - f[m] - r->acc_bias[3 * i + (size_t)m];
        mg += g, mg2 += g * g, ma += a, ma2 += a * a;
      }
      mg /= (double)n;
      ma /= (double)n;
      ck_assert_double_le(fabs(sqrt(mg2 / (double)n - mg * mg) / sg - 1.0), TOL_STD_REL);
      ck_assert_double_le(fabs(sqrt(ma2 / (double)n - ma * ma) / sa - 1.0), TOL_STD_REL);
      ck_assert_double_le(fabs(mg), MEAN_SIGMAS * sg / sqrt((double)n));
      /* The bias turns gravity within a period: b x g T / 2 at most. */
      ck_assert_double_le(fabs(ma), MEAN_SIGMAS * sa / sqrt((double)n) + MOCAP_SIM_MTW_GYRO_BIAS * 3 * GRAVITY * T);
    }
  }
  mocap_sim_destroy(&r);
  mocap_body_destroy(&b);
}
END_TEST

START_TEST(test_device_bias) {
  /* Walking with a gyroscope bias only: each increment differs from the true
   * one by the bias integrated over the period, Exp(int R^{S_k S} b dt): b T
   * in size, turned by at most the rotation within the period. */
  mocap_body *b = load_body("lower_body");
  mocap_sim_options o = device_opts(MOCAP_SIM_WALK, 6.0, 60.0, 600.0, MOCAP_SIM_NOISE_MTW);
  o.gyro_density = o.acc_density = o.acc_bias = o.mag_error = o.mag_density = 0.0;
  o.wobble_angle = o.wobble_pos = 0.0;
  mocap_sim_result *r = run_opt(b, &o);
  double T = 1.0 / 60.0, worst_size = 0.0, worst_turn = 0.0;
  for (size_t i = 0; i < r->n_sensors; ++i)
    for (size_t k = 1; k < r->n_samples; ++k) {
      double dq[4], dv[3], qc[4], x[4], phi[3], bt[3], ph[3];
      true_increment(r, i, k, T, dq, dv);
      mocap_quat_conj(dq, qc);
      mocap_quat_mul(qc, MOCAP_REC_DQ(r->rec, i, k), x);
      mocap_quat_log(x, phi);
      mocap_quat_log(dq, ph);
      for (int m = 0; m < 3; ++m) bt[m] = r->gyro_bias[3 * i + (size_t)m] * T;
      double nb = mocap_vec3_norm(bt), np = mocap_vec3_norm(phi);
      worst_size = fmax(worst_size, fabs(np / nb - 1.0));
      /* The turn of the bias direction is bounded by the period's rotation. */
      double c = mocap_vec3_dot(phi, bt) / (np * nb);
      double turn = acos(fmin(1.0, c)) - mocap_vec3_norm(ph);
      worst_turn = fmax(worst_turn, turn);
    }
  printf("sim device bias: increment error vs b T: size %.2e relative, turn beyond the rotation %.2e rad\n",
         worst_size, worst_turn);
  ck_assert_double_le(worst_size, TOL_BIAS_REL);
  ck_assert_double_le(worst_turn, TOL_BIAS_TURN_RAD);
  mocap_sim_destroy(&r);
  mocap_body_destroy(&b);
}
END_TEST

/* ---- mountings ----------------------------------------------------------------- */

static int long_axis(const char *seg) {
  if (strstr(seg, "foot") || strstr(seg, "toe")) return 0;
  if (strstr(seg, "shoulder")) return 1;
  return 2;
}

START_TEST(test_random_mounting) {
  mocap_body *b = load_body("full_body");
  mocap_sim_options o = device_opts(MOCAP_SIM_STATIC, 2.5, 50.0, 0.0, MOCAP_SIM_NOISE_NONE);
  o.mounting = MOCAP_SIM_MOUNT_RANDOM;
  o.seed = 5;
  mocap_sim_result *r = run_opt(b, &o);
  const mocap_body *t = r->truth_body;
  ck_assert_ptr_nonnull(t);
  ck_assert_uint_eq(t->n_sensors, b->n_sensors);
  double max_tilt = 0.0, max_turn = 0.0;
  for (size_t i = 0; i < t->n_sensors; ++i) {
    const mocap_sensor *s = &t->sensors[i], *s0 = &b->sensors[i];
    const mocap_segment *seg = &t->segments[s->segment];
    int ax = long_axis(seg->name);
    /* The rotation in the segment frame: R = q_bs q_bs_template^*. Its tilt of
     * the long axis is at most that of two 30 deg tilts. */
    double qc[4], rot[4], e[3] = {0, 0, 0}, re[3];
    mocap_quat_conj(s0->q_bs, qc);
    mocap_quat_mul(s->q_bs, qc, rot);
    e[ax] = 1.0;
    mocap_quat_rotate(rot, e, re);
    double tilt = acos(fmin(1.0, re[ax]));
    max_tilt = fmax(max_tilt, tilt);
    max_turn = fmax(max_turn, mocap_quat_angle_between(s->q_bs, s0->q_bs));
    ck_assert_double_le(tilt, acos(cos(o.mount_tilt) * cos(o.mount_tilt)) + 1e-9);
    ck_assert_double_eq_tol(s->q_bs[0] * s->q_bs[0] + s->q_bs[1] * s->q_bs[1] + s->q_bs[2] * s->q_bs[2] +
                                s->q_bs[3] * s->q_bs[3], 1.0, 1e-12);
    /* On the skin: the radius from the long axis, on the side the case faces. */
    double radial[3] = {s->offset[0], s->offset[1], s->offset[2]}, n[3];
    static const double ez[3] = {0, 0, 1};
    radial[ax] = 0.0;
    ck_assert_double_eq_tol(mocap_vec3_norm(radial), seg->radius, TOL_RADIUS_M);
    mocap_quat_rotate(s->q_bs, ez, n);
    n[ax] = 0.0;
    ck_assert_double_gt(mocap_vec3_dot(n, radial), 0.0);
    ck_assert_double_le(fabs(mocap_vec3_dot(n, radial) / (mocap_vec3_norm(n) * mocap_vec3_norm(radial)) - 1.0), 1e-9);
    /* Along the middle of the segment (or near the template position). */
    double len = 0.0;
    for (size_t j = 0; j < t->n_joints; ++j)
      if (t->joints[j].parent == s->segment && fabs(t->joints[j].parent_offset[ax]) > fabs(len))
        len = t->joints[j].parent_offset[ax];
    if (len != 0.0) {
      double x = s->offset[ax] / len;
      ck_assert_double_ge(x, 0.2 - 1e-12);
      ck_assert_double_le(x, 0.8 + 1e-12);
    } else {
      ck_assert_double_le(fabs(s->offset[ax] - s0->offset[ax]), 0.5 * seg->radius + 1e-12);
    }
  }
  printf("sim random mounting: largest long-axis tilt %.1f deg, largest rotation %.1f deg\n",
         max_tilt * 180 / PI, max_turn * 180 / PI);
  ck_assert_double_gt(max_turn, 90.0 * PI / 180.0); /* any rotation about the long axis */
  /* The simulation uses the true mounting: standing still, the accelerometer
   * reads gravity in the true sensor frame. */
  for (size_t i = 0; i < t->n_sensors; ++i) {
    double q[4], f[3];
    const double up[3] = {0, 0, GRAVITY};
    mocap_quat_mul(r->seg_quat + (size_t)t->sensors[i].segment * 4, t->sensors[i].q_bs, q);
    mocap_quat_rotate_inv(q, up, f);
    for (int m = 0; m < 3; ++m) ck_assert_double_eq_tol(MOCAP_REC_ACC(r->rec, i, 0)[m], f[m], 1e-9);
  }
  /* truth_body.json: written beside the truth tables, reads back exactly. */
  char *dir = tu_mkdtemp();
  mocap_error err;
  ck_assert_int_eq(mocap_sim_write(r, b, dir, "sub-01_task-static", &err), MOCAP_OK);
  char *p = tu_path(dir, "truth_body.json");
  mocap_body *back = NULL;
  ck_assert_msg(mocap_body_load(p, &back, &err) == MOCAP_OK, "%s", err.msg);
  for (size_t i = 0; i < t->n_sensors; ++i) {
    ck_assert_str_eq(back->sensors[i].name, t->sensors[i].name);
    /* The loader renormalises quaternions: equal to the last bits. */
    for (int m = 0; m < 4; ++m) ck_assert_double_eq_tol(back->sensors[i].q_bs[m], t->sensors[i].q_bs[m], 1e-15);
    ck_assert_int_eq(memcmp(back->sensors[i].offset, t->sensors[i].offset, sizeof t->sensors[i].offset), 0);
  }
  mocap_body_destroy(&back);
  free(p);
  free(dir);
  /* The same seed gives the same mountings, another seed others, and the
   * template mounting is the body file's. */
  mocap_sim_result *r2 = run_opt(b, &o);
  for (size_t i = 0; i < t->n_sensors; ++i)
    ck_assert_int_eq(memcmp(r2->truth_body->sensors[i].q_bs, t->sensors[i].q_bs, 4 * sizeof(double)), 0);
  mocap_sim_destroy(&r2);
  o.seed = 6;
  r2 = run_opt(b, &o);
  ck_assert_int_ne(memcmp(r2->truth_body->sensors[0].q_bs, t->sensors[0].q_bs, 4 * sizeof(double)), 0);
  mocap_sim_destroy(&r2);
  o.mounting = MOCAP_SIM_MOUNT_TEMPLATE;
  r2 = run_opt(b, &o);
  for (size_t i = 0; i < t->n_sensors; ++i) {
    ck_assert_int_eq(memcmp(r2->truth_body->sensors[i].q_bs, b->sensors[i].q_bs, 4 * sizeof(double)), 0);
    ck_assert_int_eq(memcmp(r2->truth_body->sensors[i].offset, b->sensors[i].offset, 3 * sizeof(double)), 0);
  }
  mocap_sim_destroy(&r2);
  /* A segment without a radius keeps the template offset. */
  mocap_body *nr = NULL;
  ck_assert_int_eq(mocap_body_copy(b, &nr), MOCAP_OK);
  int th = nr->sensors[0].segment;
  nr->segments[th].radius = 0.0;
  o.mounting = MOCAP_SIM_MOUNT_RANDOM;
  r2 = run_opt(nr, &o);
  ck_assert_int_eq(memcmp(r2->truth_body->sensors[0].offset, nr->sensors[0].offset, 3 * sizeof(double)), 0);
  ck_assert_int_ne(memcmp(r2->truth_body->sensors[0].q_bs, nr->sensors[0].q_bs, 4 * sizeof(double)), 0);
  mocap_sim_destroy(&r2);
  mocap_body_destroy(&nr);
  mocap_sim_destroy(&r);
  mocap_body_destroy(&b);
}
END_TEST

/* ---- faults ------------------------------------------------------------------ */

static void add_fault(mocap_sim_options *o, const char *text) {
  mocap_error err;
  ck_assert_int_eq(mocap_sim_fault_parse(text, &o->faults[o->n_faults], &err), MOCAP_OK);
  o->n_faults++;
}

static int held(const double *a, const double *b, int n) { return memcmp(a, b, (size_t)n * sizeof(double)) == 0; }

START_TEST(test_faults) {
  mocap_body *b = load_body("lower_body");
  for (int dev = 0; dev < 2; ++dev) {
    mocap_sim_options o = device_opts(MOCAP_SIM_WALK, 6.0, dev ? 60.0 : 100.0, dev ? 600.0 : 0.0, MOCAP_SIM_NOISE_MTW);
    add_fault(&o, "r_foot_imu:4:5:constant");
    add_fault(&o, "l_lower_leg_imu:4.5:5.2:saturate");
    mocap_sim_result *r = run_opt(b, &o);
    const mocap_recording *rec = r->rec;
    size_t fi = (size_t)mocap_body_find_sensor(b, "r_foot_imu"), si = (size_t)mocap_body_find_sensor(b, "l_lower_leg_imu");
    ck_assert_uint_eq(r->n_faults, 2);
    ck_assert_int_eq(r->fault_sensor[0], (int)fi);
    size_t k0 = 0, n_const = 0, n_sat = 0;
    while (r->time[k0] < 4.0) ++k0;
    for (size_t k = 0; k < r->n_samples; ++k) {
      double t = r->time[k];
      int in_c = t >= 4.0 && t <= 5.0, in_s = t >= 4.5 && t <= 5.2;
      int same = held(MOCAP_REC_ACC(rec, fi, k), MOCAP_REC_ACC(rec, fi, k0 - 1), 3) &&
                 held(MOCAP_REC_GYR(rec, fi, k), MOCAP_REC_GYR(rec, fi, k0 - 1), 3) &&
                 held(MOCAP_REC_MAG(rec, fi, k), MOCAP_REC_MAG(rec, fi, k0 - 1), 3) &&
                 (!rec->dq || (held(MOCAP_REC_DQ(rec, fi, k), MOCAP_REC_DQ(rec, fi, k0 - 1), 4) &&
                               held(MOCAP_REC_DV(rec, fi, k), MOCAP_REC_DV(rec, fi, k0 - 1), 3)));
      ck_assert_msg(same == (in_c || k == k0 - 1), "constant fault at %.3f s", t);
      n_const += in_c;
      const double *A = MOCAP_REC_ACC(rec, si, k), *G = MOCAP_REC_GYR(rec, si, k);
      int rails = 1;
      for (int m = 0; m < 3; ++m) rails &= fabs(A[m]) == o.acc_range && fabs(G[m]) == o.gyro_range;
      ck_assert_msg(rails == in_s, "saturate fault at %.3f s", t);
      n_sat += in_s;
    }
    ck_assert_uint_gt(n_const, 10);
    ck_assert_uint_gt(n_sat, 10);
    /* Recorded in the truth files. */
    char *dir = tu_mkdtemp();
    mocap_error err;
    ck_assert_int_eq(mocap_sim_write(r, b, dir, "x", &err), MOCAP_OK);
    char *p = tu_path(dir, "truth_faults.tsv"), *txt = tu_read_file(p);
    ck_assert_ptr_nonnull(txt);
    ck_assert_str_eq(txt, "sensor\tt0\tt1\tkind\nr_foot_imu\t4\t5\tconstant\nl_lower_leg_imu\t4.5\t5.2\tsaturate\n");
    free(txt);
    free(p);
    free(dir);
    mocap_sim_destroy(&r);
  }
  mocap_body_destroy(&b);
}
END_TEST

/* ---- bias random walk ---------------------------------------------------------- */

START_TEST(test_bias_random_walk) {
  mocap_body *b = load_body("lower_body");
  mocap_sim_options o = device_opts(MOCAP_SIM_STATIC, 300.0, 20.0, 0.0, MOCAP_SIM_NOISE_MTW);
  o.gyro_bias_rw = 1e-3; /* rad/s/sqrt(s) */
  mocap_sim_result *r = run_opt(b, &o);
  size_t ns = r->n_sensors, step = 20; /* one second */
  ck_assert_int_eq(memcmp(r->gyro_bias_t, r->gyro_bias, ns * 3 * sizeof(double)), 0);
  double s2 = 0.0;
  size_t n = 0;
  for (size_t k = step; k < r->n_samples; k += step)
    for (size_t m = 0; m < ns * 3; ++m) {
      double d = r->gyro_bias_t[k * ns * 3 + m] - r->gyro_bias_t[(k - step) * ns * 3 + m];
      s2 += d * d;
      ++n;
    }
  double sd = sqrt(s2 / (double)n);
  printf("sim bias random walk: std of 1 s increments %.3e (expect %.3e)\n", sd, o.gyro_bias_rw);
  ck_assert_double_le(fabs(sd / o.gyro_bias_rw - 1.0), TOL_RW_REL);
  /* The gyroscope measures the walking bias: the mean over the last minute
   * against the truth there. */
  size_t i = 2;
  for (int m = 0; m < 3; ++m) {
    double mg = 0.0, mb = 0.0;
    size_t c = 0;
    for (size_t k = r->n_samples - 1200; k < r->n_samples; ++k, ++c) {
      mg += MOCAP_REC_GYR(r->rec, i, k)[m];
      mb += r->gyro_bias_t[(k * ns + i) * 3 + (size_t)m];
    }
    ck_assert_double_le(fabs(mg - mb) / (double)c, MEAN_SIGMAS * MOCAP_SIM_MTW_GYRO_DENSITY * sqrt(20.0) / sqrt((double)c));
  }
  char *dir = tu_mkdtemp();
  mocap_error err;
  ck_assert_int_eq(mocap_sim_write(r, b, dir, "x", &err), MOCAP_OK);
  char *p = tu_path(dir, "truth_gyro_bias.tsv");
  mocap_table *t = NULL;
  ck_assert_int_eq(mocap_table_read(p, &t, &err), MOCAP_OK);
  ck_assert_uint_eq(t->n_rows, r->n_samples);
  ck_assert_double_eq(*mocap_table_at(t, t->n_rows - 1, 1), r->gyro_bias_t[(r->n_samples - 1) * ns * 3]);
  mocap_table_destroy(&t);
  free(p);
  free(dir);
  mocap_sim_destroy(&r);
  /* Without a random walk the bias is constant and there is no such file. */
  o.gyro_bias_rw = 0.0;
  o.duration_s = 3.0;
  r = run_opt(b, &o);
  ck_assert_int_eq(memcmp(r->gyro_bias_t + (r->n_samples - 1) * ns * 3, r->gyro_bias, ns * 3 * sizeof(double)), 0);
  dir = tu_mkdtemp();
  ck_assert_int_eq(mocap_sim_write(r, b, dir, "x", &err), MOCAP_OK);
  p = tu_path(dir, "truth_gyro_bias.tsv");
  ck_assert(!tu_exists(p));
  free(p);
  free(dir);
  mocap_sim_destroy(&r);
  mocap_body_destroy(&b);
}
END_TEST

int main(void) {
  Suite *s = suite_create("sim_device");
  TCase *tc = tcase_create("sim_device");
  tcase_set_timeout(tc, 120);
  tcase_add_test(tc, test_increments_exact);
  tcase_add_test(tc, test_device_noise);
  tcase_add_test(tc, test_device_bias);
  tcase_add_test(tc, test_random_mounting);
  tcase_add_test(tc, test_faults);
  tcase_add_test(tc, test_bias_random_walk);
  suite_add_tcase(s, tc);
  return tu_run_suite(s);
}
