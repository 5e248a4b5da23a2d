/* test_sim.c: Check suite of the ground-truth simulator (mocap/sim.h): the
 * random stream, the motion model's smoothness, strapdown integration of the
 * noiseless output reproducing the truth (and its order), reproducibility,
 * the standing phase, MTW noise statistics, joint-angle truth, the full body,
 * writing/reading the files back, and the planted-foot motions: stance feet
 * that do not slide, no still start, the still phases of mixed, the joint
 * ranges of docs/simulator.md and the options' messages. Device-style output,
 * mountings, faults and the bias random walk: test_sim_device.c. */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "mocap/angles.h"
#include "mocap/body.h"
#include "mocap/preint.h"
#include "mocap/quat.h"
#include "mocap/recording.h"
#include "mocap/sim.h"
#include "mocap/table.h"
#include "sim/gait.h"
#include "sim/pose.h"
#include "sim/rng.h"
#include "test_util.h"

#define PI 3.14159265358979323846
#define G_Z (-9.81)
/* Strapdown chaining of pre-integrated noiseless data over 10 s at 30 Hz,
 * at the highest IMU rate (480 Hz): the planted-foot walk has fast heel
 * strikes and toe offs, so 120 Hz samples leave centimetres over 10 s. */
#define TOL_CHAIN_DEG 1e-3
#define TOL_CHAIN_M 1e-2
/* Error ratio when f_imu doubles; 16 for 4th order. Positions converge more
 * slowly from 120 Hz: the smoothstep junctions of the motion (C^3) and the
 * start of a walk have large higher derivatives. */
#define MIN_ORDER_RATIO 8.0
#define MIN_ORDER_RATIO_POS 6.0
/* Standing phase, noiseless: exact up to difference round-off. */
#define TOL_STAND 1e-7
/* Difference step h against h/4: the derivatives agree to this. The motion
 * is C^3 (septic smoothsteps), so near a junction the 6th-order stencils
 * are only 2nd-order accurate; far below the MTw noise per sample. */
#define TOL_FD_GYRO 1e-4 /* rad/s */
#define TOL_FD_ACC 1e-3  /* m/s^2 */
/* Noise statistics: sample std within 10 %, bias estimates within 5 sigma of
 * their sampling error. */
#define TOL_STD_REL 0.10
#define BIAS_SIGMAS 5.0
/* Hinge joints: no abduction or rotation at all. */
#define TOL_HINGE_DEG 1e-9
/* A standing foot's contact point moves slower than this (round-off). */
#define TOL_PLANTED_MPS 1e-6
/* A sensor turning faster than this is not still (the estimator's still
 * detection works at a few deg/s). */
#define STILL_RATE 0.1
/* Noiseless still phases: rates and changes of the specific force below. */
#define TOL_STILL 1e-9
/* The joint ranges table of docs/simulator.md is checked with this margin,
 * deg (the table is rounded outwards to whole degrees). */
#define RANGE_MARGIN_DEG 0.5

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

static mocap_sim_result *run(const mocap_body *b, mocap_sim_motion m, double dur, double rate,
                             mocap_sim_noise noise, uint64_t seed) {
  return tu_sim_run(b, m, dur, rate, noise, seed);
}

/* ---- random stream and motion model ------------------------------------ */

START_TEST(test_rng) {
  mocap__rng a, b, c;
  mocap__rng_seed(&a, 123);
  mocap__rng_seed(&b, 123);
  mocap__rng_seed(&c, 124);
  int same = 1, diff = 0;
  for (int i = 0; i < 100; ++i) {
    uint64_t x = mocap__rng_next(&a), y = mocap__rng_next(&b), z = mocap__rng_next(&c);
    same &= x == y;
    diff += x != z;
  }
  ck_assert(same);
  ck_assert_int_gt(diff, 95);
  /* Moments of the uniform and normal draws, N = 200000: 5 sigma bounds. */
  const int n = 200000;
  double su = 0, sn = 0, sn2 = 0, umin = 1, umax = 0;
  for (int i = 0; i < n; ++i) {
    double u = mocap__rng_uniform(&a), g = mocap__rng_normal(&a);
    su += u;
    sn += g;
    sn2 += g * g;
    if (u < umin) umin = u;
    if (u > umax) umax = u;
  }
  ck_assert_double_ge(umin, 0.0);
  ck_assert_double_lt(umax, 1.0);
  ck_assert_double_le(fabs(su / n - 0.5), 5 * sqrt(1.0 / 12 / n));
  ck_assert_double_le(fabs(sn / n), 5 / sqrt((double)n));
  ck_assert_double_le(fabs(sn2 / n - 1.0), 5 * sqrt(2.0 / n));
}
END_TEST

START_TEST(test_smoothstep) {
  /* Values, and derivatives 1..3 vanishing at both ends (C^3), numerically. */
  ck_assert_double_eq(mocap__gait_smoothstep(0.0), 0.0);
  ck_assert_double_eq(mocap__gait_smoothstep(1.0), 1.0);
  ck_assert_double_eq_tol(mocap__gait_smoothstep(0.5), 0.5, 1e-15);
  const double h = 1e-4;
  for (int end = 0; end < 2; ++end) {
    double x = end;
    double f[5];
    for (int i = -2; i <= 2; ++i) f[i + 2] = mocap__gait_smoothstep(x + i * h);
    double d1 = (f[3] - f[1]) / (2 * h);
    double d2 = (f[3] - 2 * f[2] + f[1]) / (h * h);
    double d3 = (f[4] - 2 * f[3] + 2 * f[1] - f[0]) / (2 * h * h * h);
    /* One-sided 35 x^4 growth gives d1 ~ 17.5 h^3, d2 ~ 35 h^2, d3 ~ 245 h. */
    ck_assert_double_le(fabs(d1), 1e-9);
    ck_assert_double_le(fabs(d2), 1e-5);
    ck_assert_double_le(fabs(d3), 0.05);
  }
  /* For contrast, the third derivative inside is large: -52.5 at 1/2. */
  double d3m = (mocap__gait_smoothstep(0.5 + 2 * h) - 2 * mocap__gait_smoothstep(0.5 + h) +
                2 * mocap__gait_smoothstep(0.5 - h) - mocap__gait_smoothstep(0.5 - 2 * h)) /
               (2 * h * h * h);
  ck_assert_double_eq_tol(d3m, -52.5, 0.1);
  /* The integral against a midpoint sum. */
  const int n = 20000;
  double s = 0;
  for (int i = 0; i < n; ++i) s += mocap__gait_smoothstep((i + 0.5) / n * 1.5) * 1.5 / n;
  ck_assert_double_eq_tol(mocap__gait_smoothstep_integral(1.5), s, 1e-8);
  ck_assert_double_eq_tol(mocap__gait_smoothstep_integral(1.0), 0.5, 1e-15);
}
END_TEST

START_TEST(test_gait_model) {
  mocap__gait g;
  mocap__gait_init(&g, MOCAP_SIM_WALK, 2.5);
  /* Standing: no activity, no phase, no heading. */
  ck_assert_double_eq(mocap__gait_activity(&g, 2.4), 0.0);
  ck_assert_double_eq(mocap__gait_phase(&g, 2.4), 0.0);
  ck_assert_double_eq(mocap__gait_activity(&g, 4.1), 1.0);
  /* The heading turns by about 180 deg and back within a minute. */
  double hmax = 0, hend;
  for (double t = 0; t <= 60.0; t += 0.05) {
    double h = mocap__gait_heading(&g, t);
    if (h > hmax) hmax = h;
  }
  hend = mocap__gait_heading(&g, 45.0);
  ck_assert_double_eq_tol(hmax, PI, 1e-3);
  ck_assert_double_lt(hend, 0.5);
  /* Names: side and kind; unknown joints stay unknown. */
  int side;
  ck_assert_int_eq(mocap__gait_joint_kind("r_knee", &side), MOCAP__GJ_KNEE);
  ck_assert_int_eq(side, MOCAP__SIDE_RIGHT);
  ck_assert_int_eq(mocap__gait_joint_kind("l_c7shoulder", &side), MOCAP__GJ_C7SHOULDER);
  ck_assert_int_eq(side, MOCAP__SIDE_LEFT);
  ck_assert_int_eq(mocap__gait_joint_kind("t9t8", &side), MOCAP__GJ_T9T8);
  ck_assert_int_eq(side, MOCAP__SIDE_NONE);
  ck_assert_int_eq(mocap__gait_joint_kind("tail", &side), MOCAP__GJ_UNKNOWN);
  ck_assert_int_eq(mocap__gait_joint_kind("knee", &side), MOCAP__GJ_UNKNOWN);
  /* Mirror: the left hip half a stride later has the right's flexion and the
   * opposite abduction and rotation. */
  double t = 10.0, dt = 0.5 / g.cycle_hz; /* half a stride at full activity */
  double r[3], l[3];
  mocap__gait_joint_angles(&g, MOCAP__GJ_HIP, MOCAP__SIDE_RIGHT, t, r);
  mocap__gait_joint_angles(&g, MOCAP__GJ_HIP, MOCAP__SIDE_LEFT, t - dt, l);
  ck_assert_double_eq_tol(l[0], r[0], 1e-9);
  ck_assert_double_eq_tol(l[1], -r[1], 1e-9);
  ck_assert_double_eq_tol(l[2], -r[2], 1e-9);
  /* Static: everything zero. */
  mocap__gait_init(&g, MOCAP_SIM_STATIC, 2.5);
  mocap__gait_joint_angles(&g, MOCAP__GJ_KNEE, MOCAP__SIDE_RIGHT, 8.0, r);
  ck_assert_double_eq(r[0], 0.0);
  ck_assert_double_eq(mocap__gait_activity(&g, 8.0), 0.0);
}
END_TEST

START_TEST(test_options) {
  mocap_sim_options o = mocap_sim_options_default();
  mocap_error err;
  ck_assert_int_eq(mocap_sim_options_validate(&o, &err), MOCAP_OK);
  ck_assert_double_eq(o.standing_s, MOCAP_SIM_DEFAULT_STANDING_S);
  ck_assert_double_eq(o.gyro_density, MOCAP_SIM_MTW_GYRO_DENSITY);
  o.standing_s = 1.5;
  ck_assert_int_eq(mocap_sim_options_validate(&o, &err), MOCAP_E_INVALID);
  ck_assert_ptr_nonnull(strstr(err.msg, "standing_s"));
  o = mocap_sim_options_default();
  o.duration_s = 2.0;
  ck_assert_int_eq(mocap_sim_options_validate(&o, &err), MOCAP_E_INVALID);
  ck_assert_ptr_nonnull(strstr(err.msg, "duration_s"));
  o = mocap_sim_options_default();
  o.imu_rate_hz = NAN;
  ck_assert_int_eq(mocap_sim_options_validate(&o, &err), MOCAP_E_INVALID);
  ck_assert_ptr_nonnull(strstr(err.msg, "imu_rate_hz"));
  o = mocap_sim_options_default();
  o.acc_bias = -1;
  ck_assert_int_eq(mocap_sim_options_validate(&o, &err), MOCAP_E_INVALID);
  ck_assert_ptr_nonnull(strstr(err.msg, "acc_bias"));
  ck_assert_int_eq(mocap_sim_motion_parse("squat"), MOCAP_SIM_SQUAT);
  ck_assert_int_eq(mocap_sim_motion_parse("fly"), -1);
  ck_assert_str_eq(mocap_sim_motion_name(MOCAP_SIM_JOG), "jog");
  for (int m = 0; m < 4; ++m)
    ck_assert_int_eq(mocap_sim_motion_parse(mocap_sim_motion_name((mocap_sim_motion)m)), m);
  /* Run refuses bad options and leaves the output NULL. */
  mocap_body *b = load_body("lower_body");
  mocap_sim_result *r = (mocap_sim_result *)&o; /* must be reset */
  o.imu_rate_hz = 0;
  ck_assert_int_eq(mocap_sim_run(b, &o, &r, &err), MOCAP_E_INVALID);
  ck_assert_ptr_null(r);
  mocap_sim_destroy(&r);
  mocap_body_destroy(&b);
}
END_TEST

/* ---- (a) strapdown integration reproduces the truth --------------------- */

/* Chains the pre-integrated increments of every sensor from the true initial
 * state; returns the worst orientation (deg) and position (m) errors. */
static void chain_errors(const mocap_sim_result *r, double opt_rate, double *ori_deg,
                         double *pos_m) {
  mocap_preint_options po = mocap_preint_options_default();
  po.imu_rate_hz = r->rec->rate_hz;
  po.opt_rate_hz = opt_rate;
  size_t ns = r->n_sensors, n = r->n_samples;
  *ori_deg = *pos_m = 0;
  for (size_t i = 0; i < ns; ++i) {
    mocap_preint *p = NULL;
    mocap_error err;
    int st = mocap_preint_compute(&po, MOCAP_REC_GYR(r->rec, i, 0), MOCAP_REC_ACC(r->rec, i, 0),
                                  n, &p, &err);
    ck_assert_msg(st == MOCAP_OK, "preint: %s", err.msg);
    /* The dynamics of preint.h, chained by the library's dead reckoning. */
    double *pc = malloc((p->n_intervals + 1) * 3 * sizeof *pc), *qc = malloc((p->n_intervals + 1) * 4 * sizeof *qc);
    mocap_preint_chain(p, r->sensor_pos + i * 3, r->sensor_vel + i * 3, r->sensor_quat + i * 4, pc, NULL, qc);
    for (size_t k = 0; k < p->n_intervals; ++k) {
      const double *pp = pc + 3 * (k + 1), *q = qc + 4 * (k + 1);
      size_t s = (k + 1) * p->k;
      const double *qt = r->sensor_quat + (s * ns + i) * 4, *pt = r->sensor_pos + (s * ns + i) * 3;
      double a = mocap_quat_angle_between(q, qt) * 180.0 / PI;
      double d = sqrt((pp[0] - pt[0]) * (pp[0] - pt[0]) + (pp[1] - pt[1]) * (pp[1] - pt[1]) +
                      (pp[2] - pt[2]) * (pp[2] - pt[2]));
      if (a > *ori_deg) *ori_deg = a;
      if (d > *pos_m) *pos_m = d;
    }
    free(pc);
    free(qc);
    mocap_preint_destroy(&p);
  }
}

START_TEST(test_strapdown_reproduces_truth) {
  mocap_body *b = load_body("lower_body");
  const double rates[3] = {120.0, 240.0, 480.0};
  double eo[3], ep[3];
  for (int i = 0; i < 3; ++i) {
    mocap_sim_result *r = run(b, MOCAP_SIM_WALK, 10.0, rates[i], MOCAP_SIM_NOISE_NONE, 1);
    chain_errors(r, 30.0, &eo[i], &ep[i]);
    printf("sim strapdown walk 10 s, %g Hz IMU, 30 Hz: max error %.3e deg, %.3e m\n", rates[i],
           eo[i], ep[i]);
    fflush(stdout);
    mocap_sim_destroy(&r);
  }
  printf("sim strapdown order: 120->240 Hz ratio %.1f (ori) %.1f (pos); 240->480 %.1f %.1f\n",
         eo[0] / eo[1], ep[0] / ep[1], eo[1] / eo[2], ep[1] / ep[2]);
  ck_assert_double_le(eo[2], TOL_CHAIN_DEG);
  ck_assert_double_le(ep[2], TOL_CHAIN_M);
  ck_assert_double_ge(eo[0] / eo[1], MIN_ORDER_RATIO);
  ck_assert_double_ge(ep[0] / ep[1], MIN_ORDER_RATIO_POS);
  mocap_body_destroy(&b);
}
END_TEST

START_TEST(test_fd_step) {
  /* The IMU derivatives with the default step against a step 4x smaller. */
  mocap_body *b = load_body("lower_body");
  mocap_sim_options o = mocap_sim_options_default();
  o.duration_s = 6.0;
  o.imu_rate_hz = 60.0;
  o.noise = MOCAP_SIM_NOISE_MTW; /* with the wobble, the fastest motion */
  mocap_sim_result *r1 = NULL, *r2 = NULL;
  mocap_error err;
  ck_assert_int_eq(mocap__sim_run_fd(b, &o, 1e-3, &r1, &err), MOCAP_OK);
  ck_assert_int_eq(mocap__sim_run_fd(b, &o, 2.5e-4, &r2, &err), MOCAP_OK);
  double dg = 0, da = 0;
  size_t m = r1->n_samples * r1->n_sensors * 3;
  for (size_t i = 0; i < m; ++i) {
    dg = fmax(dg, fabs(r1->rec->gyr[i] - r2->rec->gyr[i]));
    da = fmax(da, fabs(r1->rec->acc[i] - r2->rec->acc[i]));
  }
  printf("sim difference step 1e-3 vs 2.5e-4 s: gyro %.2e rad/s, acc %.2e m/s^2\n", dg, da);
  ck_assert_double_le(dg, TOL_FD_GYRO);
  ck_assert_double_le(da, TOL_FD_ACC);
  mocap_sim_destroy(&r1);
  mocap_sim_destroy(&r2);
  mocap_body_destroy(&b);
}
END_TEST

/* ---- (b) reproducibility ------------------------------------------------ */

START_TEST(test_reproducible) {
  mocap_body *b = load_body("lower_body");
  mocap_sim_result *r1 = run(b, MOCAP_SIM_WALK, 4.0, 100.0, MOCAP_SIM_NOISE_MTW, 7);
  mocap_sim_result *r2 = run(b, MOCAP_SIM_WALK, 4.0, 100.0, MOCAP_SIM_NOISE_MTW, 7);
  mocap_sim_result *r3 = run(b, MOCAP_SIM_WALK, 4.0, 100.0, MOCAP_SIM_NOISE_MTW, 8);
  size_t m = r1->n_samples * r1->n_sensors * 3 * sizeof(double);
  ck_assert_int_eq(memcmp(r1->rec->acc, r2->rec->acc, m), 0);
  ck_assert_int_eq(memcmp(r1->rec->gyr, r2->rec->gyr, m), 0);
  ck_assert_int_eq(memcmp(r1->rec->mag, r2->rec->mag, m), 0);
  ck_assert_int_eq(memcmp(r1->sensor_pos, r2->sensor_pos, m), 0);
  ck_assert_int_eq(memcmp(r1->gyro_bias, r2->gyro_bias, r1->n_sensors * 3 * sizeof(double)), 0);
  ck_assert_int_ne(memcmp(r1->rec->acc, r3->rec->acc, m), 0);
  ck_assert_int_ne(memcmp(r1->rec->gyr, r3->rec->gyr, m), 0);
  ck_assert_int_ne(memcmp(r1->gyro_bias, r3->gyro_bias, r1->n_sensors * 3 * sizeof(double)), 0);
  /* The motion itself does not depend on the seed, only wobble and noise. */
  ck_assert_int_eq(memcmp(r1->seg_quat, r3->seg_quat,
                          r1->n_samples * r1->n_segments * 4 * sizeof(double)), 0);
  mocap_sim_destroy(&r1);
  mocap_sim_destroy(&r2);
  mocap_sim_destroy(&r3);
  mocap_body_destroy(&b);
}
END_TEST

/* ---- (c) standing phase ------------------------------------------------- */

START_TEST(test_standing) {
  mocap_body *b = load_body("lower_body");
  mocap_sim_result *r = run(b, MOCAP_SIM_WALK, 5.0, 100.0, MOCAP_SIM_NOISE_NONE, 1);
  const double up[3] = {0, 0, -G_Z};
  double worst_a = 0, worst_g = 0, min_ankle = 1e9, max_ankle = -1e9;
  int rf = mocap_body_find_segment(b, "r_foot");
  for (size_t k = 0; k < r->n_samples && r->time[k] < 2.0; ++k) {
    for (size_t i = 0; i < r->n_sensors; ++i) {
      double f[3];
      mocap_quat_rotate_inv(r->sensor_quat + (k * r->n_sensors + i) * 4, up, f);
      const double *A = MOCAP_REC_ACC(r->rec, i, k), *G = MOCAP_REC_GYR(r->rec, i, k);
      for (int m = 0; m < 3; ++m) {
        worst_a = fmax(worst_a, fabs(A[m] - f[m]));
        worst_g = fmax(worst_g, fabs(G[m]));
      }
    }
    double z = r->seg_pos[(k * r->n_segments + (size_t)rf) * 3 + 2];
    min_ankle = fmin(min_ankle, z);
    max_ankle = fmax(max_ankle, z);
  }
  ck_assert_double_le(worst_a, TOL_STAND);
  ck_assert_double_le(worst_g, TOL_STAND);
  /* Standing still on the ground: the ankle (the foot's origin) stays at the
   * ankle height above z = 0. */
  ck_assert_double_eq_tol(max_ankle, min_ankle, 1e-12);
  ck_assert_double_gt(min_ankle, 0.03);
  ck_assert_double_lt(min_ankle, 0.15);
  /* After standing the body moves: the gyro is no longer zero. */
  double gmax = 0;
  for (size_t k = 0; k < r->n_samples; ++k)
    if (r->time[k] > 4.0) {
      const double *G = MOCAP_REC_GYR(r->rec, 2, k);
      gmax = fmax(gmax, sqrt(G[0] * G[0] + G[1] * G[1] + G[2] * G[2]));
    }
  ck_assert_double_gt(gmax, 1.0);
  mocap_sim_destroy(&r);
  mocap_body_destroy(&b);
}
END_TEST

/* ---- (d) MTW noise statistics ------------------------------------------- */

START_TEST(test_noise_statistics) {
  mocap_body *b = load_body("lower_body");
  const double rate = 100.0;
  mocap_sim_result *r = run(b, MOCAP_SIM_STATIC, 60.0, rate, MOCAP_SIM_NOISE_MTW, 3);
  size_t n = r->n_samples, ns = r->n_sensors;
  double sg = MOCAP_SIM_MTW_GYRO_DENSITY * sqrt(rate), sa = MOCAP_SIM_MTW_ACC_DENSITY * sqrt(rate);
  const double up[3] = {0, 0, -G_Z};
  double bsum2 = 0;
  for (size_t i = 0; i < ns; ++i) {
    double f[3];
    mocap_quat_rotate_inv(r->sensor_quat + i * 4, up, f);
    for (int m = 0; m < 3; ++m) {
      double mg = 0, mg2 = 0, ma = 0, ma2 = 0;
      for (size_t k = 0; k < n; ++k) {
        double g = MOCAP_REC_GYR(r->rec, i, k)[m], a = MOCAP_REC_ACC(r->rec, i, k)[m] - f[m];
        mg += g;
        mg2 += g * g;
        ma += a;
        ma2 += a * a;
      }
      mg /= (double)n;
      ma /= (double)n;
      double stdg = sqrt(mg2 / (double)n - mg * mg), stda = sqrt(ma2 / (double)n - ma * ma);
      ck_assert_double_le(fabs(stdg / sg - 1.0), TOL_STD_REL);
      ck_assert_double_le(fabs(stda / sa - 1.0), TOL_STD_REL);
      ck_assert_double_le(fabs(mg - r->gyro_bias[3 * i + (size_t)m]),
                          BIAS_SIGMAS * sg / sqrt((double)n));
      ck_assert_double_le(fabs(ma - r->acc_bias[3 * i + (size_t)m]),
                          BIAS_SIGMAS * sa / sqrt((double)n));
      bsum2 += r->gyro_bias[3 * i + (size_t)m] * r->gyro_bias[3 * i + (size_t)m];
    }
    /* Static: no wobble, so the truth pose never changes. */
    ck_assert_double_eq(r->sensor_pos[((n - 1) * ns + i) * 3], r->sensor_pos[i * 3]);
  }
  /* The biases are drawn with the documented scale (21 draws: loose bounds). */
  double brms = sqrt(bsum2 / (double)(3 * ns));
  ck_assert_double_gt(brms, 0.4 * MOCAP_SIM_MTW_GYRO_BIAS);
  ck_assert_double_lt(brms, 2.0 * MOCAP_SIM_MTW_GYRO_BIAS);
  /* Magnetometer: unit vectors, about 67 deg below the horizontal in L. */
  for (size_t i = 0; i < ns; ++i) {
    const double *M = MOCAP_REC_MAG(r->rec, i, n / 2);
    double mL[3];
    mocap_quat_rotate(r->sensor_quat + i * 4, M, mL);
    ck_assert_double_eq_tol(M[0] * M[0] + M[1] * M[1] + M[2] * M[2], 1.0, 1e-12);
    double incl = asin(-mL[2]) * 180.0 / PI;
    ck_assert_double_eq_tol(incl, 67.0, 10.0);
  }
  mocap_sim_destroy(&r);
  mocap_body_destroy(&b);
}
END_TEST

/* ---- (e) joint-angle truth ---------------------------------------------- */

static void joint_range(const mocap_body *b, const mocap_sim_result *r, const char *joint,
                        int comp, double t0, double *lo, double *hi) {
  int j = mocap_body_find_joint(b, joint);
  ck_assert_int_ge(j, 0);
  *lo = 1e9;
  *hi = -1e9;
  size_t ns = r->n_segments;
  for (size_t k = 0; k < r->n_samples; ++k) {
    if (r->time[k] < t0) continue;
    double d[3];
    mocap_angles_joint(r->seg_quat + (k * ns + (size_t)b->joints[j].parent) * 4,
                       r->seg_quat + (k * ns + (size_t)b->joints[j].child) * 4, d);
    *lo = fmin(*lo, d[comp]);
    *hi = fmax(*hi, d[comp]);
  }
}

START_TEST(test_joint_truth) {
  mocap_body *b = load_body("lower_body");
  mocap_sim_result *r = run(b, MOCAP_SIM_WALK, 10.0, 100.0, MOCAP_SIM_NOISE_NONE, 1);
  double lo, hi;
  for (int side = 0; side < 2; ++side) {
    const char *knee = side ? "l_knee" : "r_knee";
    for (int c = 1; c < 3; ++c) {
      joint_range(b, r, knee, c, 0.0, &lo, &hi);
      ck_assert_double_le(fmax(fabs(lo), fabs(hi)), TOL_HINGE_DEG);
    }
    joint_range(b, r, knee, 0, 4.0, &lo, &hi);
    printf("sim walk %s flexion %.1f .. %.1f deg\n", knee, lo, hi);
    ck_assert_double_gt(hi, 55.0);
    ck_assert_double_lt(hi, 65.0);
    ck_assert_double_ge(lo, 0.0);
    joint_range(b, r, side ? "l_hip" : "r_hip", 0, 4.0, &lo, &hi);
    printf("sim walk hip flexion %.1f .. %.1f deg (negative = thigh forward)\n", lo, hi);
    ck_assert_double_lt(lo, -25.0); /* anatomical +30 */
    ck_assert_double_gt(hi, 5.0);   /* anatomical -10 */
  }
  /* Standing: the neutral pose, all angles zero. */
  joint_range(b, r, "r_hip", 0, 0.0, &lo, &hi);
  ck_assert_double_le(lo, 0.0);
  mocap_sim_destroy(&r);

  /* Squat: the feet stay where they are, knees to ~100 deg. */
  r = run(b, MOCAP_SIM_SQUAT, 10.0, 60.0, MOCAP_SIM_NOISE_NONE, 1);
  int rf = mocap_body_find_segment(b, "r_foot"), lf = mocap_body_find_segment(b, "l_foot");
  double drift = 0;
  for (size_t k = 0; k < r->n_samples; ++k)
    for (int m = 0; m < 3; ++m) {
      double a = 0.5 * (r->seg_pos[(k * r->n_segments + (size_t)rf) * 3 + m] +
                        r->seg_pos[(k * r->n_segments + (size_t)lf) * 3 + m]);
      drift = fmax(drift, fabs(a - 0.5 * (r->seg_pos[(size_t)rf * 3 + m] +
                                          r->seg_pos[(size_t)lf * 3 + m])));
    }
  ck_assert_double_le(drift, 1e-12);
  joint_range(b, r, "r_knee", 0, 0.0, &lo, &hi);
  ck_assert_double_gt(hi, 90.0);
  joint_range(b, r, "r_hip", 0, 0.0, &lo, &hi);
  ck_assert_double_lt(lo, -80.0);
  mocap_sim_destroy(&r);

  /* Jog: faster and deeper knee swing. */
  r = run(b, MOCAP_SIM_JOG, 8.0, 60.0, MOCAP_SIM_NOISE_NONE, 1);
  joint_range(b, r, "r_knee", 0, 4.5, &lo, &hi);
  ck_assert_double_gt(hi, 80.0);
  int pel = mocap_body_find_segment(b, "pelvis");
  size_t last = r->n_samples - 1;
  double dx = r->seg_pos[(last * r->n_segments + (size_t)pel) * 3] -
              r->seg_pos[((last - 60) * r->n_segments + (size_t)pel) * 3];
  ck_assert_double_gt(dx, 2.0); /* ~3 m/s over the last second */
  mocap_sim_destroy(&r);
  mocap_body_destroy(&b);
}
END_TEST

/* ---- (f) full body ------------------------------------------------------ */

START_TEST(test_full_body) {
  mocap_body *b = load_body("full_body");
  ck_assert_uint_eq(b->n_sensors, 17);
  ck_assert_uint_eq(b->n_segments, 23);
  mocap_sim_result *r = run(b, MOCAP_SIM_WALK, 6.0, 60.0, MOCAP_SIM_NOISE_MTW, 5);
  ck_assert_uint_eq(r->n_sensors, 17);
  ck_assert_uint_eq(r->rec->n_sensors, 17);
  ck_assert_uint_eq(r->n_samples, 361);
  size_t m = r->n_samples * r->n_sensors * 3;
  for (size_t i = 0; i < m; ++i) {
    ck_assert(isfinite(r->rec->acc[i]) && isfinite(r->rec->gyr[i]) && isfinite(r->rec->mag[i]));
    ck_assert(isfinite(r->sensor_pos[i]) && isfinite(r->sensor_vel[i]));
  }
  for (size_t i = 0; i < r->n_samples * r->n_segments * 4; ++i)
    ck_assert(isfinite(r->seg_quat[i]));
  double lo, hi;
  joint_range(b, r, "r_elbow", 1, 0.0, &lo, &hi);
  ck_assert_double_le(fmax(fabs(lo), fabs(hi)), TOL_HINGE_DEG);
  joint_range(b, r, "r_elbow", 0, 4.5, &lo, &hi);
  ck_assert_double_lt(hi, -10.0); /* flexed (negative, like the hip) */
  /* Arms swing against the legs of the same side. */
  joint_range(b, r, "r_shoulder", 0, 4.5, &lo, &hi);
  ck_assert_double_gt(hi - lo, 20.0);
  mocap_sim_destroy(&r);
  mocap_body_destroy(&b);
}
END_TEST

/* ---- (g) writing and reading back --------------------------------------- */

START_TEST(test_write_load) {
  mocap_body *b = load_body("lower_body");
  mocap_sim_result *r = run(b, MOCAP_SIM_WALK, 3.0, 60.0, MOCAP_SIM_NOISE_MTW, 11);
  char *dir = tu_mkdtemp();
  ck_assert_ptr_nonnull(dir);
  mocap_error err;
  int st = mocap_sim_write(r, b, dir, "sub-01_task-walk", &err);
  ck_assert_msg(st == MOCAP_OK, "%s", err.msg);
  const char *files[] = {"sub-01_task-walk_motion.tsv", "sub-01_task-walk_channels.tsv",
                         "sub-01_task-walk_motion.json", "truth_segments.tsv",
                         "truth_joint_angles.tsv", "truth_sensors.tsv", "truth_bias.tsv"};
  for (size_t i = 0; i < sizeof files / sizeof files[0]; ++i) {
    char *p = tu_path(dir, files[i]);
    ck_assert_msg(tu_exists(p), "missing %s", files[i]);
    free(p);
  }
  char *mp = tu_path(dir, files[0]);
  mocap_recording *rec = NULL;
  st = mocap_recording_load(mp, b, &rec, &err);
  ck_assert_msg(st == MOCAP_OK, "%s", err.msg);
  ck_assert_uint_eq(rec->n_samples, r->n_samples);
  ck_assert_uint_eq(rec->n_sensors, r->n_sensors);
  ck_assert_double_eq_tol(rec->rate_hz, 60.0, 1e-12);
  double d = 0;
  for (size_t i = 0; i < r->n_samples * r->n_sensors * 3; ++i) {
    d = fmax(d, fabs(rec->acc[i] - r->rec->acc[i]));
    d = fmax(d, fabs(rec->gyr[i] - r->rec->gyr[i]));
  }
  ck_assert_double_le(d, 1e-9);
  mocap_recording_destroy(&rec);
  free(mp);

  mocap_table *t = NULL;
  char *p = tu_path(dir, "truth_sensors.tsv");
  ck_assert_int_eq(mocap_table_read(p, &t, &err), MOCAP_OK);
  ck_assert_uint_eq(t->n_rows, r->n_samples);
  ck_assert_uint_eq(t->n_cols, 1 + 10 * r->n_sensors);
  int c = mocap_table_find(t, "r_foot_imu.vx");
  ck_assert_int_ge(c, 0);
  int si = mocap_body_find_sensor(b, "r_foot_imu");
  ck_assert_double_eq(*mocap_table_at(t, 100, (size_t)c), r->sensor_vel[(100 * r->n_sensors + (size_t)si) * 3]);
  mocap_table_destroy(&t);
  free(p);

  p = tu_path(dir, "truth_bias.tsv");
  ck_assert_int_eq(mocap_table_read(p, &t, &err), MOCAP_OK);
  ck_assert_uint_eq(t->n_rows, 1);
  c = mocap_table_find(t, "r_foot_imu.gyro_bias_y");
  ck_assert_int_ge(c, 0);
  ck_assert_double_eq(*mocap_table_at(t, 0, (size_t)c), r->gyro_bias[3 * (size_t)si + 1]);
  ck_assert_int_ge(mocap_table_find(t, "mag_field.z"), 0);
  mocap_table_destroy(&t);
  free(p);

  p = tu_path(dir, "truth_joint_angles.tsv");
  ck_assert_int_eq(mocap_table_read(p, &t, &err), MOCAP_OK);
  ck_assert_uint_eq(t->n_cols, 1 + 3 * b->n_joints);
  ck_assert_int_ge(mocap_table_find(t, "l_knee.rotation"), 0);
  mocap_table_destroy(&t);
  free(p);

  p = tu_path(dir, "truth_segments.tsv");
  ck_assert_int_eq(mocap_table_read(p, &t, &err), MOCAP_OK);
  ck_assert_uint_eq(t->n_cols, 1 + 7 * b->n_segments);
  c = mocap_table_find(t, "pelvis.pz");
  ck_assert_int_ge(c, 0);
  ck_assert_double_eq(*mocap_table_at(t, 0, (size_t)c), r->seg_pos[2]);
  mocap_table_destroy(&t);
  free(p);

  /* A body that does not match the result is refused. */
  mocap_body *fb = load_body("full_body");
  ck_assert_int_eq(mocap_sim_write(r, fb, dir, "x", &err), MOCAP_E_INVALID);
  mocap_body_destroy(&fb);

  char cmd[512];
  snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
  ck_assert_int_eq(tu_run(cmd, NULL), 0);
  free(dir);
  mocap_sim_destroy(&r);
  mocap_body_destroy(&b);
}
END_TEST

/* ---- (h) planted feet ---------------------------------------------------- */

static mocap_sim_result *run_opt(const mocap_body *b, const mocap_sim_options *o) {
  mocap_sim_result *r = NULL;
  mocap_error err;
  ck_assert_msg(mocap_sim_run(b, o, &r, &err) == MOCAP_OK, "sim: %s", err.msg);
  return r;
}

static mocap_sim_options opts(mocap_sim_motion m, double dur, double rate) {
  mocap_sim_options o = mocap_sim_options_default();
  o.motion = m;
  o.duration_s = dur;
  o.imu_rate_hz = rate;
  o.noise = MOCAP_SIM_NOISE_NONE;
  return o;
}

/* The fastest motion of a standing foot's contact point (the same foot-frame
 * point at two consecutive samples, both in contact) and the fraction of
 * samples after t0 each foot stands. */
static double contact_speed(const mocap_sim_result *r, double t0, double frac[2]) {
  size_t nf = r->n_feet, ns = r->n_segments;
  double vmax = 0.0;
  size_t n_in[2] = {0, 0}, n_all = 0;
  ck_assert_uint_eq(nf, 2);
  for (size_t k = 1; k < r->n_samples; ++k) {
    if (r->time[k] >= t0) ++n_all;
    for (size_t f = 0; f < nf; ++f) {
      if (r->time[k] >= t0 && r->contact[k * nf + f]) ++n_in[f];
      if (!r->contact[k * nf + f] || !r->contact[(k - 1) * nf + f]) continue;
      const double *c0 = r->contact_point + ((k - 1) * nf + f) * 3, *c1 = r->contact_point + (k * nf + f) * 3;
      if (memcmp(c0, c1, 3 * sizeof(double)) != 0) continue; /* the pivot moved from heel to toe */
      size_t s = (size_t)r->foot_segment[f];
      double w0[3], w1[3], d = 0.0;
      mocap_quat_rotate(r->seg_quat + ((k - 1) * ns + s) * 4, c0, w0);
      mocap_quat_rotate(r->seg_quat + (k * ns + s) * 4, c1, w1);
      for (int m = 0; m < 3; ++m) {
        double x = r->seg_pos[(k * ns + s) * 3 + m] + w1[m] - r->seg_pos[((k - 1) * ns + s) * 3 + m] - w0[m];
        d += x * x;
      }
      vmax = fmax(vmax, sqrt(d) / (r->time[k] - r->time[k - 1]));
    }
  }
  for (int f = 0; f < 2; ++f) frac[f] = n_all ? (double)n_in[f] / (double)n_all : 0.0;
  return vmax;
}

START_TEST(test_planted_foot) {
  mocap_body *lb = load_body("lower_body"), *fb = load_body("full_body");
  struct {
    mocap_body *b;
    mocap_sim_motion m;
    double dur, rate, stance_lo, stance_hi;
  } cases[] = {
      /* Walking: each foot stands ~60 % of the time. */
      {lb, MOCAP_SIM_WALK, 12.0, 100.0, 0.5, 0.75},
      {fb, MOCAP_SIM_WALK, 8.0, 100.0, 0.5, 0.75},
      /* Walks with curves, a U-turn, standing, a turn on the spot. */
      {lb, MOCAP_SIM_MIXED, 45.0, 50.0, 0.6, 1.0},
      /* Both feet stand throughout. */
      {lb, MOCAP_SIM_SQUAT, 12.0, 50.0, 1.0, 1.0},
      {fb, MOCAP_SIM_SIT_TO_STAND, 12.0, 50.0, 1.0, 1.0},
  };
  for (size_t i = 0; i < sizeof cases / sizeof cases[0]; ++i) {
    mocap_sim_options o = opts(cases[i].m, cases[i].dur, cases[i].rate);
    mocap_sim_result *r = run_opt(cases[i].b, &o);
    double frac[2], v = contact_speed(r, 6.0, frac);
    printf("sim %s %s: contact-point speed %.2e m/s, stance %.2f / %.2f\n", cases[i].b->name,
           mocap_sim_motion_name(cases[i].m), v, frac[0], frac[1]);
    ck_assert_double_le(v, TOL_PLANTED_MPS);
    for (int f = 0; f < 2; ++f) {
      ck_assert_double_ge(frac[f], cases[i].stance_lo);
      ck_assert_double_le(frac[f], cases[i].stance_hi);
    }
    mocap_sim_destroy(&r);
  }
  /* The jog keeps the former model: no planted feet reported. */
  mocap_sim_options o = opts(MOCAP_SIM_JOG, 4.0, 50.0);
  mocap_sim_result *r = run_opt(lb, &o);
  ck_assert_uint_eq(r->n_feet, 0);
  mocap_sim_destroy(&r);
  mocap_body_destroy(&lb);
  mocap_body_destroy(&fb);
}
END_TEST

/* ---- (i) no still start, still phases in mixed ----------------------------- */

static double gyro_norm(const mocap_sim_result *r, size_t i, size_t k) {
  const double *G = MOCAP_REC_GYR(r->rec, i, k);
  return sqrt(G[0] * G[0] + G[1] * G[1] + G[2] * G[2]);
}

START_TEST(test_no_still_start) {
  mocap_body *b = load_body("lower_body");
  const mocap_sim_motion ms[4] = {MOCAP_SIM_WALK, MOCAP_SIM_MIXED, MOCAP_SIM_SIT_TO_STAND, MOCAP_SIM_SQUAT};
  for (int j = 0; j < 4; ++j) {
    mocap_sim_options o = opts(ms[j], 3.0, 100.0);
    o.no_still_start = 1;
    mocap_sim_result *r = run_opt(b, &o);
    double g0 = 0.0;
    for (size_t i = 0; i < r->n_sensors; ++i) g0 = fmax(g0, gyro_norm(r, i, 0));
    printf("sim no still start, %s: largest rate at t = 0 %.2f rad/s\n", mocap_sim_motion_name(ms[j]), g0);
    ck_assert_double_gt(g0, STILL_RATE);
    /* Walking: every sensor turns within the first second. */
    if (ms[j] == MOCAP_SIM_WALK || ms[j] == MOCAP_SIM_MIXED)
      for (size_t i = 0; i < r->n_sensors; ++i) {
        double gm = 0.0;
        for (size_t k = 0; k < r->n_samples && r->time[k] <= 1.0; ++k) gm = fmax(gm, gyro_norm(r, i, k));
        ck_assert_double_gt(gm, STILL_RATE);
      }
    mocap_sim_destroy(&r);
  }
  /* The static motion cannot start moving. */
  mocap_sim_options o = opts(MOCAP_SIM_STATIC, 3.0, 100.0);
  o.no_still_start = 1;
  mocap_error err;
  ck_assert_int_eq(mocap_sim_options_validate(&o, &err), MOCAP_E_INVALID);
  ck_assert_ptr_nonnull(strstr(err.msg, "no_still_start"));
  mocap_body_destroy(&b);
}
END_TEST

/* Maximal stretches in which every sensor is exactly still: [start, end] s. */
static size_t still_phases(const mocap_sim_result *r, double min_s, double *t0, double *t1, size_t cap) {
  size_t n = 0, k0 = 0;
  int in = 0;
  for (size_t k = 1; k <= r->n_samples; ++k) {
    int still = k < r->n_samples;
    for (size_t i = 0; still && i < r->n_sensors; ++i) {
      const double *A = MOCAP_REC_ACC(r->rec, i, k), *A0 = MOCAP_REC_ACC(r->rec, i, k - 1);
      still = gyro_norm(r, i, k) < TOL_STILL && fabs(A[0] - A0[0]) + fabs(A[1] - A0[1]) + fabs(A[2] - A0[2]) < TOL_STILL;
    }
    if (still && !in) {
      in = 1;
      k0 = k - 1;
    } else if (!still && in) {
      in = 0;
      if (r->time[k - 1] - r->time[k0] >= min_s && n < cap) {
        t0[n] = r->time[k0];
        t1[n++] = r->time[k - 1];
      }
    }
  }
  return n;
}

START_TEST(test_mixed_still_phases) {
  mocap_body *b = load_body("lower_body");
  mocap_sim_options o = opts(MOCAP_SIM_MIXED, 200.0, 20.0);
  mocap_sim_result *r = run_opt(b, &o);
  double t0[32], t1[32], longest = 0.0;
  size_t n = still_phases(r, 1.0, t0, t1, 32), mid = 0;
  for (size_t i = 0; i < n; ++i) {
    printf("sim mixed still phase %.2f .. %.2f s\n", t0[i], t1[i]);
    if (t0[i] > 10.0) {
      ++mid;
      longest = fmax(longest, t1[i] - t0[i]);
    }
  }
  /* The standing start, and still phases of a few seconds up to ~30 s later. */
  ck_assert_uint_ge(n, 4);
  ck_assert_double_eq(t0[0], 0.0);
  ck_assert_double_ge(t1[0], o.standing_s - 0.05);
  ck_assert_uint_ge(mid, 3);
  ck_assert_double_ge(longest, 25.0);
  /* The other activities: knees past 90 deg (sit-to-stand, squats), and a
   * change of heading with the pelvis in place (a turn on the spot). */
  double knee_max = 0.0, lo, hi;
  joint_range(b, r, "r_knee", 0, 0.0, &lo, &hi);
  knee_max = hi;
  ck_assert_double_gt(knee_max, 90.0);
  int pel = b->root, turned = 0;
  for (size_t k = 0; k + 60 < r->n_samples && !turned; k += 10) {
    const double *p0 = r->seg_pos + (k * r->n_segments + (size_t)pel) * 3;
    const double *p1 = r->seg_pos + ((k + 60) * r->n_segments + (size_t)pel) * 3;
    double d = hypot(p1[0] - p0[0], p1[1] - p0[1]);
    double a = mocap_quat_angle_between(r->seg_quat + (k * r->n_segments + (size_t)pel) * 4,
                                        r->seg_quat + ((k + 60) * r->n_segments + (size_t)pel) * 4);
    turned = d < 0.05 && a > 80.0 * PI / 180.0;
  }
  ck_assert(turned);
  mocap_sim_destroy(&r);
  /* With noise the still phases have no wobble: the sensors do not move. */
  o.noise = MOCAP_SIM_NOISE_MTW;
  o.duration_s = 40.0;
  r = run_opt(b, &o);
  double moved = 0.0;
  for (size_t k = 0; k < r->n_samples; ++k)
    if (r->time[k] >= 26.0 && r->time[k] <= 27.5) /* round 0's first still phase */
      for (size_t i = 0; i < r->n_sensors * 3; ++i)
        moved = fmax(moved, fabs(r->sensor_pos[k * r->n_sensors * 3 + i] - r->sensor_pos[(size_t)(26.0 * 20) * r->n_sensors * 3 + i]));
  ck_assert_double_eq(moved, 0.0);
  mocap_sim_destroy(&r);
  mocap_body_destroy(&b);
}
END_TEST

/* ---- (j) joint ranges ------------------------------------------------------- */

/* docs/simulator.md, "Joint ranges": per joint kind the flexion, abduction
 * and rotation bounds (deg) of the right side; the left side mirrors the
 * abduction. */
static const struct {
  const char *name;
  double lo[3], hi[3];
} RANGES[] = {
    {"r_hip", {-116, -16, -25}, {27, 10, 25}},  {"l_hip", {-116, -10, -25}, {27, 16, 25}},
    {"r_knee", {0, 0, 0}, {101, 0, 0}},         {"l_knee", {0, 0, 0}, {101, 0, 0}},
    {"r_ankle", {-38, -12, -8}, {16, 12, 6}},   {"l_ankle", {-38, -12, -8}, {16, 12, 6}},
    {"r_ballfoot", {0, 0, 0}, {0, 0, 0}},       {"l_ballfoot", {0, 0, 0}, {0, 0, 0}},
    {"l5s1", {0, 0, -2}, {4, 0, 2}},            {"l4l3", {0, 0, -2}, {4, 0, 2}},
    {"l1t12", {0, 0, -2}, {4, 0, 2}},           {"t9t8", {0, 0, -2}, {4, 0, 2}},
    {"t1c7", {-19, 0, 0}, {0, 0, 0}},           {"c1head", {0, 0, 0}, {0, 0, 0}},
    {"r_c7shoulder", {0, 0, 0}, {0, 0, 0}},     {"l_c7shoulder", {0, 0, 0}, {0, 0, 0}},
    {"r_shoulder", {-70, -5, 0}, {15, 0, 0}},   {"l_shoulder", {-70, 0, 0}, {15, 5, 0}},
    {"r_elbow", {-28, 0, 0}, {0, 0, 0}},        {"l_elbow", {-28, 0, 0}, {0, 0, 0}},
    {"r_wrist", {0, 0, 0}, {0, 0, 0}},          {"l_wrist", {0, 0, 0}, {0, 0, 0}},
};

START_TEST(test_joint_ranges) {
  mocap_body *b = load_body("full_body");
  const mocap_sim_motion ms[3] = {MOCAP_SIM_MIXED, MOCAP_SIM_WALK, MOCAP_SIM_SIT_TO_STAND};
  const double dur[3] = {200.0, 30.0, 20.0};
  for (int j = 0; j < 3; ++j) {
    mocap_sim_options o = opts(ms[j], dur[j], 25.0);
    mocap_sim_result *r = run_opt(b, &o);
    for (size_t i = 0; i < sizeof RANGES / sizeof RANGES[0]; ++i)
      for (int c = 0; c < 3; ++c) {
        double lo, hi;
        joint_range(b, r, RANGES[i].name, c, 0.0, &lo, &hi);
        ck_assert_msg(lo >= RANGES[i].lo[c] - RANGE_MARGIN_DEG && hi <= RANGES[i].hi[c] + RANGE_MARGIN_DEG,
                      "%s %s angle %d: %.1f .. %.1f deg outside %.0f .. %.0f", mocap_sim_motion_name(ms[j]),
                      RANGES[i].name, c, lo, hi, RANGES[i].lo[c], RANGES[i].hi[c]);
      }
    mocap_sim_destroy(&r);
  }
  mocap_body_destroy(&b);
}
END_TEST

/* ---- (k) options ------------------------------------------------------------- */

static void expect_invalid(const mocap_sim_options *o, const char *needle) {
  mocap_error err;
  ck_assert_int_eq(mocap_sim_options_validate(o, &err), MOCAP_E_INVALID);
  ck_assert_msg(strstr(err.msg, needle) != NULL, "'%s' lacks '%s'", err.msg, needle);
  ck_assert_ptr_null(strchr(err.msg, '\n'));
}

START_TEST(test_options_new) {
  mocap_sim_options o = mocap_sim_options_default();
  ck_assert_int_eq(o.mounting, MOCAP_SIM_MOUNT_TEMPLATE);
  ck_assert_double_eq(o.device_rate_hz, 0.0);
  ck_assert_double_eq(o.gyro_bias_rw, 0.0);
  ck_assert_int_eq(o.no_still_start, 0);
  ck_assert_double_eq(o.mount_tilt, MOCAP_SIM_DEFAULT_MOUNT_TILT);
  o.imu_rate_hz = 40.0;
  o.device_rate_hz = 600.0;
  mocap_error err;
  ck_assert_int_eq(mocap_sim_options_validate(&o, &err), MOCAP_OK);
  o.device_rate_hz = 1000.0 / 3.0; /* 8.33 x */
  expect_invalid(&o, "device_rate_hz");
  o.device_rate_hz = 60.0; /* 1.5 x */
  expect_invalid(&o, "not an integer multiple");
  o.device_rate_hz = -1.0;
  expect_invalid(&o, "device_rate_hz");
  o = mocap_sim_options_default();
  o.mounting = (mocap_sim_mounting)7;
  expect_invalid(&o, "mounting");
  o = mocap_sim_options_default();
  o.mount_tilt = 2.0;
  expect_invalid(&o, "mount_tilt");
  o = mocap_sim_options_default();
  o.gyro_bias_rw = -1e-3;
  expect_invalid(&o, "gyro_bias_rw");
  o = mocap_sim_options_default();
  o.acc_range = 0.0;
  expect_invalid(&o, "acc_range");
  o = mocap_sim_options_default();
  o.n_faults = 1;
  expect_invalid(&o, "faults[0]: no sensor name");
  strcpy(o.faults[0].sensor, "r_foot_imu");
  o.faults[0].t0 = 2.0;
  o.faults[0].t1 = 1.0;
  expect_invalid(&o, "t0 < t1");
  o.faults[0].t1 = 3.0;
  o.faults[0].kind = (mocap_sim_fault_kind)5;
  expect_invalid(&o, "unknown kind");
  o.faults[0].kind = MOCAP_SIM_FAULT_CONSTANT;
  ck_assert_int_eq(mocap_sim_options_validate(&o, &err), MOCAP_OK);
  o.n_faults = MOCAP_SIM_MAX_FAULTS + 1;
  expect_invalid(&o, "at most");
  /* A fault on a sensor the body does not have: the run says which. */
  mocap_body *b = load_body("lower_body");
  o = opts(MOCAP_SIM_WALK, 3.0, 50.0);
  o.n_faults = 1;
  strcpy(o.faults[0].sensor, "tail_imu");
  o.faults[0].t0 = 1.0;
  o.faults[0].t1 = 2.0;
  mocap_sim_result *r = NULL;
  ck_assert_int_eq(mocap_sim_run(b, &o, &r, &err), MOCAP_E_INVALID);
  ck_assert_ptr_null(r);
  ck_assert_ptr_nonnull(strstr(err.msg, "tail_imu"));
  /* Names. */
  for (int m = 0; m < MOCAP_SIM_N_MOTIONS; ++m)
    ck_assert_int_eq(mocap_sim_motion_parse(mocap_sim_motion_name((mocap_sim_motion)m)), m);
  ck_assert_int_eq(mocap_sim_motion_parse("sit-to-stand"), MOCAP_SIM_SIT_TO_STAND);
  ck_assert_int_eq(mocap_sim_motion_parse("mixed"), MOCAP_SIM_MIXED);
  ck_assert_int_eq(mocap_sim_mounting_parse("random"), MOCAP_SIM_MOUNT_RANDOM);
  ck_assert_int_eq(mocap_sim_mounting_parse("any"), -1);
  ck_assert_str_eq(mocap_sim_mounting_name(MOCAP_SIM_MOUNT_TEMPLATE), "template");
  /* Fault texts. */
  mocap_sim_fault f;
  ck_assert_int_eq(mocap_sim_fault_parse("r_foot_imu:1.5:2:saturate", &f, &err), MOCAP_OK);
  ck_assert_str_eq(f.sensor, "r_foot_imu");
  ck_assert_double_eq(f.t0, 1.5);
  ck_assert_double_eq(f.t1, 2.0);
  ck_assert_int_eq(f.kind, MOCAP_SIM_FAULT_SATURATE);
  const char *bad[][2] = {{"r_foot_imu:1:2", "expected SENSOR:T0:T1"}, {":1:2:constant", "expected"},
                          {"s:x:2:constant", "T0"},                     {"s:1::constant", "T1"},
                          {"s:1:2:stuck", "unknown kind 'stuck'"},      {"s:3:2:constant", "T0 < T1"},
                          {"s:-1:2:constant", "T0 < T1"}};
  for (size_t i = 0; i < sizeof bad / sizeof bad[0]; ++i) {
    ck_assert_int_eq(mocap_sim_fault_parse(bad[i][0], &f, &err), MOCAP_E_INVALID);
    ck_assert_msg(strstr(err.msg, bad[i][1]) != NULL, "'%s' lacks '%s'", err.msg, bad[i][1]);
  }
  /* Bodies: legs the planted-foot model cannot move, and new motions on a
   * body without legs. */
  mocap_body *bad_knee = NULL;
  ck_assert_int_eq(mocap_body_copy(b, &bad_knee), MOCAP_OK);
  int kj = mocap_body_find_joint(bad_knee, "r_knee");
  bad_knee->joints[kj].axis[0] = 1.0;
  bad_knee->joints[kj].axis[1] = 0.0;
  o = opts(MOCAP_SIM_WALK, 3.0, 50.0);
  ck_assert_int_eq(mocap_sim_run(bad_knee, &o, &r, &err), MOCAP_E_MODEL);
  ck_assert_ptr_nonnull(strstr(err.msg, "r_knee"));
  mocap_body_destroy(&bad_knee);
  mocap_body *one = NULL;
  ck_assert_int_eq(mocap_body_parse("{\"name\":\"one\",\"segments\":[{\"name\":\"s\"}],\"joints\":[],"
                                    "\"sensors\":[{\"name\":\"imu\",\"segment\":\"s\",\"offset\":[0,0,0],"
                                    "\"orientation\":[1,0,0,0]}]}", "one.json", &one, &err), MOCAP_OK);
  o = opts(MOCAP_SIM_MIXED, 3.0, 50.0);
  ck_assert_int_eq(mocap_sim_run(one, &o, &r, &err), MOCAP_E_MODEL);
  ck_assert_ptr_nonnull(strstr(err.msg, "two legs"));
  o = opts(MOCAP_SIM_WALK, 3.0, 50.0); /* the former model still moves it */
  r = run_opt(one, &o);
  ck_assert_uint_eq(r->n_feet, 0);
  mocap_sim_destroy(&r);
  mocap_body_destroy(&one);
  mocap_body_destroy(&b);
}
END_TEST

START_TEST(test_legs_in_reach) {
  /* White box: over the motions, no stance leg is asked to reach further
   * than its target knee allows, and the swing legs' length caps are idle at
   * toe off and heel strike (where the swing joins the stance exactly). */
  const char *bodies[2] = {"lower_body", "full_body"};
  const mocap_sim_motion ms[4] = {MOCAP_SIM_MIXED, MOCAP_SIM_WALK, MOCAP_SIM_SIT_TO_STAND, MOCAP_SIM_SQUAT};
  for (int bi = 0; bi < 2; ++bi) {
    mocap_body *b = load_body(bodies[bi]);
    double *sp = malloc(b->n_segments * 3 * sizeof *sp), *sq = malloc(b->n_segments * 4 * sizeof *sq);
    for (int j = 0; j < 4; ++j) {
      mocap_sim_options o = opts(ms[j], 200.0, 100.0);
      mocap__pose_model pm;
      mocap_error err;
      ck_assert_msg(mocap__pose_init(&pm, b, &o, &err) == MOCAP_OK, "%s", err.msg);
      mocap__pose_diag d = {0, INFINITY, 0};
      for (double t = 0.0; t <= o.duration_s; t += 0.005) mocap__pose_eval(&pm, t, sp, sq, &d);
      printf("sim %s %s: smallest reach margin %.3f m, clamped %zu, swing caps at the ends %zu\n", bodies[bi],
             mocap_sim_motion_name(ms[j]), d.min_margin, d.n_clamped, d.n_swing_capped);
      ck_assert_uint_eq(d.n_clamped, 0);
      ck_assert_uint_eq(d.n_swing_capped, 0);
      ck_assert_double_gt(d.min_margin, 0.05);
      mocap__pose_free(&pm);
    }
    free(sp);
    free(sq);
    mocap_body_destroy(&b);
  }
}
END_TEST

START_TEST(test_reproducible_options) {
  /* Device-style output, random mountings, faults and the bias random walk:
   * the same seed gives the same bits. */
  mocap_body *b = load_body("lower_body");
  mocap_sim_options o = opts(MOCAP_SIM_MIXED, 6.0, 40.0);
  o.noise = MOCAP_SIM_NOISE_MTW;
  o.device_rate_hz = 600.0;
  o.mounting = MOCAP_SIM_MOUNT_RANDOM;
  o.no_still_start = 1;
  o.gyro_bias_rw = 1e-4;
  o.seed = 9;
  mocap_sim_result *r1 = run_opt(b, &o), *r2 = run_opt(b, &o);
  size_t m = r1->n_samples * r1->n_sensors;
  ck_assert_int_eq(memcmp(r1->rec->acc, r2->rec->acc, m * 3 * sizeof(double)), 0);
  ck_assert_int_eq(memcmp(r1->rec->gyr, r2->rec->gyr, m * 3 * sizeof(double)), 0);
  ck_assert_int_eq(memcmp(r1->rec->dq, r2->rec->dq, m * 4 * sizeof(double)), 0);
  ck_assert_int_eq(memcmp(r1->rec->dv, r2->rec->dv, m * 3 * sizeof(double)), 0);
  ck_assert_int_eq(memcmp(r1->gyro_bias_t, r2->gyro_bias_t, m * 3 * sizeof(double)), 0);
  mocap_sim_destroy(&r2);
  o.seed = 10;
  r2 = run_opt(b, &o);
  ck_assert_int_ne(memcmp(r1->rec->gyr, r2->rec->gyr, m * 3 * sizeof(double)), 0);
  /* The motion does not depend on the seed. */
  ck_assert_int_eq(memcmp(r1->seg_quat, r2->seg_quat, r1->n_samples * r1->n_segments * 4 * sizeof(double)), 0);
  mocap_sim_destroy(&r1);
  mocap_sim_destroy(&r2);
  mocap_body_destroy(&b);
}
END_TEST

int main(void) {
  Suite *s = suite_create("sim");
  TCase *tc = tcase_create("sim");
  tcase_set_timeout(tc, 120);
  tcase_add_test(tc, test_rng);
  tcase_add_test(tc, test_smoothstep);
  tcase_add_test(tc, test_gait_model);
  tcase_add_test(tc, test_options);
  tcase_add_test(tc, test_strapdown_reproduces_truth);
  tcase_add_test(tc, test_fd_step);
  tcase_add_test(tc, test_reproducible);
  tcase_add_test(tc, test_standing);
  tcase_add_test(tc, test_noise_statistics);
  tcase_add_test(tc, test_joint_truth);
  tcase_add_test(tc, test_full_body);
  tcase_add_test(tc, test_write_load);
  tcase_add_test(tc, test_planted_foot);
  tcase_add_test(tc, test_no_still_start);
  tcase_add_test(tc, test_mixed_still_phases);
  tcase_add_test(tc, test_joint_ranges);
  tcase_add_test(tc, test_options_new);
  tcase_add_test(tc, test_legs_in_reach);
  tcase_add_test(tc, test_reproducible_options);
  suite_add_tcase(s, tc);
  return tu_run_suite(s);
}
