/* test_filter.c: the orientation filter (filter.h): its low-pass, the online
 * filter on analytic cases (still and tilted, constant rotation about the
 * vertical, a known bias), rest detection, the offline smoother, the online
 * API against the batch one, bad input, and both variants on simulated data
 * (mocap_sim_run gives the truth); and the MAP of a single sensor (the
 * estimator's free-sensor model) against the filter. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <mocap/mocap.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "filter/lowpass.h"
#include "test_util.h"

#define DEG (3.14159265358979323846 / 180.0)
#define G 9.81
/* Exact relations (steady state of the low-pass, the same code run twice). */
#define TOL_EXACT 1e-12
/* Inclination of noise-free analytic cases, deg. */
#define TOL_ANALYTIC_DEG 1e-6
/* How much worse than the online variant the offline one may be on one
 * simulated sensor (it is better on most), deg. */
#define TOL_OFFLINE_WORSE_DEG 0.05
/* The single-sensor MAP's inclination RMSE on a simulated squat with a bias
 * step (measured 0.27 deg), deg. */
#define TOL_SINGLE_MAP_DEG 0.5
/* A bias measured at rest for 20 s (noise-free), rad/s. */
#define TOL_REST_BIAS 1e-5

/* The inclination angle between two orientations q^{LS} (deg). */
static double incl_deg(const double *qa, const double *qb) { return mocap_eval_inclination_angle(qa, qb) / DEG; }

static double rms_incl(size_t n, size_t from, const double *qa, const double *qb) {
  double s = 0;
  for (size_t k = from; k < n; ++k) {
    double e = incl_deg(qa + 4 * k, qb + 4 * k);
    s += e * e;
  }
  return sqrt(s / (double)(n - from));
}

START_TEST(test_options) {
  mocap_filter_options o = mocap_filter_options_default(100.0);
  mocap_error err;
  ck_assert_int_eq(mocap_filter_options_validate(&o, &err), MOCAP_OK);
  ck_assert_double_eq(o.tau_acc, MOCAP_FILTER_DEFAULT_TAU_ACC);
  ck_assert_int_eq(o.motion_bias, 1);
  ck_assert_int_eq(o.rest_bias, 1);
  static const struct {
    size_t offset;
    const char *name;
    double bad;
  } cases[] = {{offsetof(mocap_filter_options, rate_hz), "rate_hz", 0.0},
               {offsetof(mocap_filter_options, tau_acc), "tau_acc", -1.0},
               {offsetof(mocap_filter_options, offline_tau_acc), "offline_tau_acc", NAN},
               {offsetof(mocap_filter_options, bias_sigma_init), "bias_sigma_init", 0.0},
               {offsetof(mocap_filter_options, bias_forgetting_s), "bias_forgetting_s", INFINITY},
               {offsetof(mocap_filter_options, bias_clip), "bias_clip", -0.1},
               {offsetof(mocap_filter_options, bias_sigma_motion), "bias_sigma_motion", 0.0},
               {offsetof(mocap_filter_options, bias_sigma_rest), "bias_sigma_rest", 0.0},
               {offsetof(mocap_filter_options, rest_min_s), "rest_min_s", -1.0},
               {offsetof(mocap_filter_options, rest_tau), "rest_tau", 0.0},
               {offsetof(mocap_filter_options, rest_gyr), "rest_gyr", 0.0},
               {offsetof(mocap_filter_options, rest_acc), "rest_acc", 0.0}};
  for (size_t i = 0; i < sizeof cases / sizeof cases[0]; ++i) {
    mocap_filter_options b = o;
    *(double *)((char *)&b + cases[i].offset) = cases[i].bad;
    ck_assert_int_eq(mocap_filter_options_validate(&b, &err), MOCAP_E_INVALID);
    ck_assert_msg(strstr(err.msg, cases[i].name), "'%s' not named in '%s'", cases[i].name, err.msg);
  }
  o.rest_min_s = 0.0; /* zero is allowed: rest at once */
  ck_assert_int_eq(mocap_filter_options_validate(&o, &err), MOCAP_OK);
  ck_assert_int_eq(mocap_filter_options_validate(NULL, &err), MOCAP_E_INVALID);
  mocap_filter *f = NULL;
  o.tau_acc = 0;
  ck_assert_int_eq(mocap_filter_create(&o, &f, &err), MOCAP_E_INVALID);
  ck_assert_ptr_null(f);
  mocap_filter_destroy(&f); /* NULL is a no-op */
  mocap_filter_destroy(NULL);
}
END_TEST

/* The low-pass: DC gain 1, no transient on a constant input (warm-up then
 * the steady state), the running mean during the warm-up, and zero phase of
 * filtfilt on a slow sinusoid (its peak stays where it was). */
START_TEST(test_lowpass) {
  const double ts = 0.01, tau = 0.5;
  mocap__lowpass lp;
  mocap__lowpass_init(&lp, 2, tau, ts);
  ck_assert_double_eq_tol((lp.b0 + lp.b1 + lp.b2) / (1.0 + lp.a1 + lp.a2), 1.0, TOL_EXACT);
  for (int k = 0; k < 500; ++k) {
    double x[2] = {3.0, -1.5}, y[2];
    mocap__lowpass_step(&lp, x, y);
    ck_assert_double_eq_tol(y[0], 3.0, TOL_EXACT);
    ck_assert_double_eq_tol(y[1], -1.5, TOL_EXACT);
  }
  mocap__lowpass_reset(&lp);
  double x2[2] = {1.0, -1.0}, y2[2];
  mocap__lowpass_step(&lp, x2, y2);
  ck_assert_double_eq_tol(y2[0], 1.0, TOL_EXACT);
  x2[0] = 3.0;
  mocap__lowpass_step(&lp, x2, y2);
  ck_assert_double_eq_tol(y2[0], 2.0, TOL_EXACT); /* the mean of 1 and 3 */
  ck_assert_double_eq_tol(y2[1], -1.0, TOL_EXACT);
  double x, y;
  /* A step after the warm-up: monotone rise (no more than Butterworth's 4 %
   * overshoot), half-way within a time of the order of tau. */
  mocap__lowpass_init(&lp, 1, tau, ts);
  x = 0.0;
  for (size_t k = 0; k < lp.n_warm; ++k) mocap__lowpass_step(&lp, &x, &y);
  x = 1.0;
  double t_half = -1, peak = 0;
  for (int k = 1; k <= 1000; ++k) {
    mocap__lowpass_step(&lp, &x, &y);
    if (t_half < 0 && y >= 0.5) t_half = k * ts;
    if (y > peak) peak = y;
  }
  ck_assert_double_gt(t_half, 0.2 * tau);
  ck_assert_double_lt(t_half, 2.0 * tau);
  ck_assert_double_lt(peak, 1.05);
  ck_assert_double_eq_tol(y, 1.0, 1e-7);
  /* filtfilt of a sinusoid of 20 s period (far below the cut-off of tau =
   * 0.5 s): the peak stays at its sample, the amplitude within 1 %. */
  size_t n = 4000;
  double *s = malloc(n * sizeof *s);
  ck_assert_ptr_nonnull(s);
  for (size_t k = 0; k < n; ++k) s[k] = sin(2.0 * 3.14159265358979323846 * (double)k * ts / 20.0);
  mocap__lowpass_filtfilt(s, n, 1, tau, ts);
  size_t kmax = 0;
  for (size_t k = 1000; k < 3000; ++k)
    if (s[k] > s[kmax]) kmax = k;
  ck_assert_int_eq((int)kmax, 2500); /* sin peaks at t = 25 s (5/4 periods) */
  ck_assert_double_eq_tol(s[kmax], 1.0, 0.01);
  free(s);
}
END_TEST

/* A still sensor, tilted, with a known gyroscope bias: the first sample gives
 * the inclination exactly, the heading is the TRIAD convention, rest comes
 * after rest_min_s, and the rest bias estimate converges to the bias. */
START_TEST(test_still_tilted_with_bias) {
  const double rate = 100.0;
  double phi[3] = {0.4, -0.7, 1.1}, q_true[4], ez[3] = {0, 0, 1}, acc[3];
  mocap_quat_exp(phi, q_true);
  mocap_quat_rotate_inv(q_true, ez, acc); /* f^S = R^{SL} (0 - g^L) = g R^{SL} e_z */
  mocap_vec3_scale(acc, G, acc);
  const double bias[3] = {0.3 * DEG, -0.5 * DEG, 0.2 * DEG};
  mocap_filter_options o = mocap_filter_options_default(rate);
  mocap_filter *f = NULL;
  mocap_error err;
  ck_assert_int_eq(mocap_filter_create(&o, &f, &err), MOCAP_OK);
  int rest_at = -1;
  for (int k = 0; k < 20 * (int)rate; ++k) {
    ck_assert_int_eq(mocap_filter_update(f, bias, acc), MOCAP_OK);
    double q[4];
    mocap_filter_quat(f, q);
    if (k == 0) {
      ck_assert_double_lt(incl_deg(q_true, q), TOL_ANALYTIC_DEG);
      /* E's x is the horizontal part of the sensor's x axis. */
      double ex[3] = {1, 0, 0}, x[3];
      mocap_quat_rotate(q, ex, x);
      ck_assert_double_lt(fabs(x[1]), 1e-12);
      ck_assert_double_gt(x[0], 0.0);
    }
    if (rest_at < 0 && mocap_filter_rest(f)) rest_at = k;
  }
  /* Rest once rest_min_s of stillness have passed (the sample count, not
   * less). */
  ck_assert_int_ge(rest_at, (int)(o.rest_min_s * rate) - 1);
  ck_assert_int_le(rest_at, (int)(o.rest_min_s * rate) + 1);
  double b[3], P[9], q[4];
  mocap_filter_bias(f, b, P);
  for (int i = 0; i < 3; ++i) ck_assert_double_eq_tol(b[i], bias[i], TOL_REST_BIAS);
  ck_assert_double_lt(P[0], o.bias_sigma_init * o.bias_sigma_init);
  /* The bias is small and the accelerometer holds the inclination. */
  mocap_filter_quat(f, q);
  ck_assert_double_lt(incl_deg(q_true, q), 0.05);
  /* Reset: the same first output again. */
  mocap_filter_reset(f);
  ck_assert_int_eq(mocap_filter_rest(f), 0);
  ck_assert_int_eq(mocap_filter_update(f, bias, acc), MOCAP_OK);
  mocap_filter_quat(f, q);
  ck_assert_double_lt(incl_deg(q_true, q), TOL_ANALYTIC_DEG);
  mocap_filter_destroy(&f);
  ck_assert_ptr_null(f);
}
END_TEST

/* A constant rotation about the vertical (1 rad/s) of a tilted sensor: the
 * inclination stays exact (no acceleration: the centre of rotation is the
 * sensor) and the heading turns at the rate. */
START_TEST(test_rotation_about_vertical) {
  const double rate = 200.0, w = 1.0, T = 10.0;
  const size_t n = (size_t)(T * rate) + 1;
  double q0[4], axis[3] = {1, 0.5, 0};
  mocap_quat_from_axis_angle(axis, 30 * DEG, q0); /* q^{LS} at t = 0 */
  double *gyr = malloc(n * 3 * sizeof *gyr), *acc = malloc(n * 3 * sizeof *acc);
  double *qt = malloc(n * 4 * sizeof *qt), *qe = malloc(n * 4 * sizeof *qe);
  ck_assert(gyr && acc && qt && qe);
  const double ez[3] = {0, 0, 1};
  double w_s[3];
  mocap_quat_rotate_inv(q0, ez, w_s); /* the vertical rate in S (constant) */
  for (size_t k = 0; k < n; ++k) {
    double rz[4], phi[3] = {0, 0, w * (double)k / rate};
    mocap_quat_exp(phi, rz);
    mocap_quat_mul(rz, q0, qt + 4 * k);
    mocap_vec3_scale(w_s, w, gyr + 3 * k);
    mocap_vec3_scale(w_s, G, acc + 3 * k);
  }
  mocap_filter_options o = mocap_filter_options_default(rate);
  mocap_error err;
  ck_assert_int_eq(mocap_filter_run(&o, n, gyr, acc, qe, NULL, NULL, &err), MOCAP_OK);
  for (size_t k = 0; k < n; ++k) ck_assert_double_lt(incl_deg(qt + 4 * k, qe + 4 * k), TOL_ANALYTIC_DEG);
  /* Heading: q_e(t) = Rz(w t) q_e(0). */
  double d[4], c[4], phi[3];
  mocap_quat_conj(qe, c);
  mocap_quat_mul(qe + 4 * (n - 1), c, d);
  mocap_quat_log(d, phi);
  ck_assert_double_eq_tol(phi[2], remainder(w * T, 2 * 3.14159265358979323846), 1e-6);
  ck_assert_double_lt(hypot(phi[0], phi[1]), 1e-6);
  /* The smoother gives the same here (no bias, no acceleration). */
  ck_assert_int_eq(mocap_filter_smooth(&o, n, gyr, acc, qe, NULL, NULL, &err), MOCAP_OK);
  for (size_t k = 0; k < n; ++k) ck_assert_double_lt(incl_deg(qt + 4 * k, qe + 4 * k), TOL_ANALYTIC_DEG);
  free(gyr), free(acc), free(qt), free(qe);
}
END_TEST

/* The online API sample by sample is bit for bit the batch run, bias and rest
 * included. */
START_TEST(test_online_equals_run) {
  const double rate = 100.0;
  const size_t n = 1500;
  double *gyr, *acc;
  tu_traj_samples(rate, n, &gyr, &acc);
  double *q1 = malloc(n * 4 * sizeof *q1), *b1 = malloc(n * 3 * sizeof *b1);
  unsigned char *r1 = malloc(n);
  ck_assert(q1 && b1 && r1);
  mocap_filter_options o = mocap_filter_options_default(rate);
  mocap_error err;
  ck_assert_int_eq(mocap_filter_run(&o, n, gyr, acc, q1, b1, r1, &err), MOCAP_OK);
  mocap_filter *f = NULL;
  ck_assert_int_eq(mocap_filter_create(&o, &f, &err), MOCAP_OK);
  for (size_t k = 0; k < n; ++k) {
    double q[4], b[3];
    ck_assert_int_eq(mocap_filter_update(f, gyr + 3 * k, acc + 3 * k), MOCAP_OK);
    mocap_filter_quat(f, q);
    mocap_filter_bias(f, b, NULL);
    for (int i = 0; i < 4; ++i) ck_assert(q[i] == q1[4 * k + (size_t)i]);
    for (int i = 0; i < 3; ++i) ck_assert(b[i] == b1[3 * k + (size_t)i]);
    ck_assert_int_eq(mocap_filter_rest(f), r1[k]);
  }
  mocap_filter_destroy(&f);
  free(gyr), free(acc), free(q1), free(b1), free(r1);
}
END_TEST

/* Bad samples: update refuses them and leaves the state as it was; the batch
 * functions name the sample. */
START_TEST(test_bad_input) {
  const double rate = 100.0;
  mocap_filter_options o = mocap_filter_options_default(rate);
  mocap_filter *f = NULL;
  mocap_error err;
  ck_assert_int_eq(mocap_filter_create(&o, &f, &err), MOCAP_OK);
  double g[3] = {0.1, 0.2, 0.3}, a[3] = {0.5, 1.0, 9.7}, q0[4], q1[4];
  ck_assert_int_eq(mocap_filter_update(f, g, a), MOCAP_OK);
  mocap_filter_quat(f, q0);
  double gn[3] = {NAN, 0, 0}, a0[3] = {0, 0, 0}, ai[3] = {0, INFINITY, 9.8};
  ck_assert_int_eq(mocap_filter_update(f, gn, a), MOCAP_E_INVALID);
  ck_assert_int_eq(mocap_filter_update(f, g, a0), MOCAP_E_INVALID);
  ck_assert_int_eq(mocap_filter_update(f, g, ai), MOCAP_E_INVALID);
  ck_assert_int_eq(mocap_filter_update(NULL, g, a), MOCAP_E_INVALID);
  mocap_filter_quat(f, q1);
  for (int i = 0; i < 4; ++i) ck_assert(q0[i] == q1[i]);
  mocap_filter_destroy(&f);
  double gyr[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0}, acc[9] = {0, 0, 9.8, 0, 0, 9.8, 0, 0, 9.8}, q[12];
  acc[5] = NAN;
  ck_assert_int_eq(mocap_filter_run(&o, 3, gyr, acc, q, NULL, NULL, &err), MOCAP_E_INVALID);
  ck_assert_msg(strstr(err.msg, "sample 1"), "%s", err.msg);
  ck_assert_int_eq(mocap_filter_smooth(&o, 3, gyr, acc, q, NULL, NULL, &err), MOCAP_E_INVALID);
  ck_assert_msg(strstr(err.msg, "sample 1"), "%s", err.msg);
  acc[5] = 0, acc[3] = acc[4] = 0;
  acc[8] = 0;
  ck_assert_int_eq(mocap_filter_run(&o, 3, gyr, acc, q, NULL, NULL, &err), MOCAP_E_INVALID);
  ck_assert_msg(strstr(err.msg, "sample 1: zero specific force"), "%s", err.msg);
  ck_assert_int_eq(mocap_filter_run(&o, 0, gyr, acc, q, NULL, NULL, &err), MOCAP_E_INVALID);
  ck_assert_int_eq(mocap_filter_smooth(&o, 3, gyr, NULL, q, NULL, NULL, &err), MOCAP_E_INVALID);
  o.rate_hz = -1;
  acc[5] = acc[8] = 9.8;
  ck_assert_int_eq(mocap_filter_smooth(&o, 3, gyr, acc, q, NULL, NULL, &err), MOCAP_E_INVALID);
  ck_assert_msg(strstr(err.msg, "rate_hz"), "%s", err.msg);
}
END_TEST

/* A slow tumble about a fixed point: q^{LS}(t) = Exp(phi(t)), phi sinusoids
 * of 1 rad at 0.03-0.07 Hz, no linear acceleration, so every sensor axis is
 * seen at many angles to the vertical and a bias is observable in motion. */
static void tumble(double rate, size_t n, double *gyr, double *acc, double *q) {
  static const double A[3] = {1.0, 0.8, 1.2}, F[3] = {0.05, 0.03, 0.07}, C[3] = {0.3, 1.1, 2.0};
  const double ez[3] = {0, 0, 1};
  for (size_t k = 0; k < n; ++k) {
    double t = (double)k / rate, phi[3], dphi[3], Jr[9];
    for (int i = 0; i < 3; ++i) {
      double w = 2.0 * 3.14159265358979323846 * F[i];
      phi[i] = A[i] * sin(w * t + C[i]);
      dphi[i] = A[i] * w * cos(w * t + C[i]);
    }
    mocap_so3_right_jacobian(phi, Jr);
    mocap_mat3_mulv(Jr, dphi, gyr + 3 * k);
    mocap_quat_exp(phi, q + 4 * k);
    mocap_quat_rotate_inv(q + 4 * k, ez, acc + 3 * k);
    mocap_vec3_scale(acc + 3 * k, G, acc + 3 * k);
  }
}

/* The bias in motion: the tumble never rests, so only the motion estimate can
 * find a bias of 0.5 deg/s per axis; online and offline must get within a
 * tenth of it in five minutes, and the inclination then within 0.1 deg. */
START_TEST(test_motion_bias) {
  const double rate = 100.0;
  const size_t n = 300 * (size_t)rate;
  double *gyr = malloc(n * 3 * sizeof *gyr), *acc = malloc(n * 3 * sizeof *acc), *qt = malloc(n * 4 * sizeof *qt);
  double *q = malloc(n * 4 * sizeof *q), *b = malloc(n * 3 * sizeof *b);
  unsigned char *rest = malloc(n);
  ck_assert(gyr && acc && qt && q && b && rest);
  tumble(rate, n, gyr, acc, qt);
  const double bias[3] = {0.5 * DEG, -0.5 * DEG, 0.5 * DEG};
  for (size_t k = 0; k < n; ++k)
    for (int i = 0; i < 3; ++i) gyr[3 * k + (size_t)i] += bias[i];
  mocap_filter_options o = mocap_filter_options_default(rate);
  mocap_error err;
  for (int pass = 0; pass < 2; ++pass) {
    int st = pass ? mocap_filter_smooth(&o, n, gyr, acc, q, b, rest, &err)
                  : mocap_filter_run(&o, n, gyr, acc, q, b, rest, &err);
    ck_assert_int_eq(st, MOCAP_OK);
    /* Online at the end; offline in the middle, where both passes know it. */
    double e[3];
    mocap_vec3_sub(b + 3 * (pass ? n / 2 : n - 1), bias, e);
    ck_assert_msg(mocap_vec3_norm(e) < 0.1 * mocap_vec3_norm(bias), "%s: bias error %g of %g deg/s",
                  pass ? "offline" : "online", mocap_vec3_norm(e) / DEG, mocap_vec3_norm(bias) / DEG);
    size_t n_rest = 0;
    for (size_t k = 0; k < n; ++k) n_rest += rest[k];
    ck_assert_int_eq((int)n_rest, 0);
    double last = rms_incl(n, n - 60 * (size_t)rate, qt, q);
    ck_assert_msg(last < 0.1, "%s: inclination RMSE %g deg over the last minute", pass ? "offline" : "online", last);
  }
  /* Without the motion estimate the bias stays at zero (no rest either), and
   * the inclination is worse. */
  o.motion_bias = 0;
  ck_assert_int_eq(mocap_filter_run(&o, n, gyr, acc, q, b, NULL, &err), MOCAP_OK);
  ck_assert_double_eq(mocap_vec3_norm(b + 3 * (n - 1)), 0.0);
  ck_assert_double_gt(rms_incl(n, n - 60 * (size_t)rate, qt, q), 0.1);
  free(gyr), free(acc), free(qt), free(q), free(b), free(rest);
}
END_TEST

/* The simulator's truth: every sensor of a squat and of a walk of the lower
 * body (MTw noise, a standing start, then motion). Both variants within
 * bounds measured with a margin (docs/filter.md has the numbers), the offline
 * one no more than TOL_OFFLINE_WORSE_DEG worse than the online one. A walk's
 * curved path (a sustained centripetal acceleration, docs/simulator.md) is the
 * case a filter cannot tell from a tilt: bounded, not small. */
START_TEST(test_simulated) {
  char *model = tu_src("models/lower_body.json");
  mocap_body *body = NULL;
  mocap_error err;
  ck_assert_int_eq(mocap_body_load(model, &body, &err), MOCAP_OK);
  static const mocap_sim_motion motions[2] = {MOCAP_SIM_SQUAT, MOCAP_SIM_WALK};
  static const double bound_online[2] = {0.6, 2.0}, bound_offline[2] = {0.4, 1.7};
  for (int m = 0; m < 2; ++m) {
    mocap_sim_options so = mocap_sim_options_default();
    so.motion = motions[m];
    so.duration_s = 40.0;
    so.imu_rate_hz = 100.0;
    so.noise = MOCAP_SIM_NOISE_MTW;
    so.seed = 5;
    mocap_sim_result *sim = NULL;
    ck_assert_int_eq(mocap_sim_run(body, &so, &sim, &err), MOCAP_OK);
    size_t n = sim->n_samples, ns = sim->n_sensors;
    double *qt = malloc(n * 4 * sizeof *qt), *qon = malloc(n * 4 * sizeof *qon), *qoff = malloc(n * 4 * sizeof *qoff);
    ck_assert(qt && qon && qoff);
    for (size_t s = 0; s < ns; ++s) {
      for (size_t k = 0; k < n; ++k) memcpy(qt + 4 * k, sim->sensor_quat + (k * ns + s) * 4, 4 * sizeof(double));
      mocap_filter_options o = mocap_filter_options_default(sim->rec->rate_hz);
      ck_assert_int_eq(mocap_filter_run(&o, n, MOCAP_REC_GYR(sim->rec, s, 0), MOCAP_REC_ACC(sim->rec, s, 0), qon, NULL,
                                        NULL, &err),
                       MOCAP_OK);
      ck_assert_int_eq(mocap_filter_smooth(&o, n, MOCAP_REC_GYR(sim->rec, s, 0), MOCAP_REC_ACC(sim->rec, s, 0), qoff,
                                           NULL, NULL, &err),
                       MOCAP_OK);
      double on = rms_incl(n, 0, qt, qon), off = rms_incl(n, 0, qt, qoff);
      printf("filter, simulated %s, %s: inclination RMSE online %.3f deg, offline %.3f deg\n",
             mocap_sim_motion_name(motions[m]), body->sensors[s].name, on, off);
      ck_assert_double_lt(on, bound_online[m]);
      ck_assert_double_lt(off, bound_offline[m]);
      ck_assert_double_le(off, on + TOL_OFFLINE_WORSE_DEG);
      /* During the standing start both are at rest and within 0.3 deg. */
      size_t still = (size_t)(2.0 * sim->rec->rate_hz);
      ck_assert_double_lt(rms_incl(still, 0, qt, qon), 0.3);
    }
    free(qt), free(qon), free(qoff);
    mocap_sim_destroy(&sim);
  }
  mocap_body_destroy(&body);
  free(model);
}
END_TEST

/* The MAP of a body without joints (models/single_imu.json, the estimator's
 * free-sensor model, docs/model.md "Single sensor") holds the inclination by
 * gravity: a simulated squat whose gyroscope bias steps by 0.3 deg/s per
 * axis after the standing start (so the still-start bias prior is wrong by
 * six of its sigmas). The MAP stays within TOL_SINGLE_MAP_DEG and below half
 * the error of the model without the free-sensor terms, which trusts the
 * gyroscope for the whole minute. (The offline filter, whose bias prior is
 * loose, does better still here: docs/model.md.) */
START_TEST(test_single_sensor_map) {
  char *model = tu_src("models/single_imu.json");
  mocap_body *body = NULL;
  mocap_error err;
  ck_assert_int_eq(mocap_body_load(model, &body, &err), MOCAP_OK);
  ck_assert_int_eq((int)body->n_joints, 0);
  mocap_sim_options so = mocap_sim_options_default();
  so.motion = MOCAP_SIM_SQUAT;
  so.duration_s = 60.0;
  so.imu_rate_hz = 100.0;
  so.noise = MOCAP_SIM_NOISE_MTW;
  so.seed = 2;
  mocap_sim_result *sim = NULL;
  ck_assert_int_eq(mocap_sim_run(body, &so, &sim, &err), MOCAP_OK);
  size_t n = sim->n_samples;
  for (size_t k = (size_t)(3.0 * so.imu_rate_hz); k < n; ++k)
    for (int i = 0; i < 3; ++i) MOCAP_REC_GYR(sim->rec, 0, k)[i] += 0.3 * DEG;
  double *qf = malloc(n * 4 * sizeof *qf), *qt = malloc(n * 4 * sizeof *qt);
  ck_assert(qf && qt);
  memcpy(qt, sim->sensor_quat, n * 4 * sizeof *qt);
  mocap_filter_options fo = mocap_filter_options_default(so.imu_rate_hz);
  ck_assert_int_eq(mocap_filter_smooth(&fo, n, sim->rec->gyr, sim->rec->acc, qf, NULL, NULL, &err), MOCAP_OK);
  double filt = rms_incl(n, 0, qt, qf), map[2];
  for (int off = 0; off < 2; ++off) {
    mocap_estimator_options eo = mocap_estimator_options_default();
    eo.rate_hz = 50.0;
    if (off) eo.free_sensor.mode = MOCAP_FREE_SENSOR_OFF;
    mocap_estimator *e = NULL;
    ck_assert_msg(mocap_estimator_create(body, sim->rec, &eo, &e, &err) == MOCAP_OK, "%s", err.msg);
    mocap_gn_summary sum;
    ck_assert_int_eq(mocap_gn_solve(mocap_estimator_problem(e), NULL, &sum, &err), MOCAP_OK);
    ck_assert_int_le(sum.iterations, 10);
    size_t N = mocap_estimator_num_steps(e), k = (size_t)(so.imu_rate_hz / eo.rate_hz + 0.5);
    double ss = 0;
    for (size_t t = 0; t < N; ++t) {
      double d = incl_deg(qt + 4 * t * k, mocap_estimator_sensor_quat(e, t, 0));
      ss += d * d;
    }
    map[off] = sqrt(ss / (double)N);
    mocap_estimator_destroy(&e);
  }
  printf("single sensor, simulated squat with a bias step: inclination RMSE MAP %.3f deg (without the free-sensor "
         "model %.3f deg), offline filter %.3f deg\n",
         map[0], map[1], filt);
  ck_assert_double_lt(map[0], TOL_SINGLE_MAP_DEG);
  ck_assert_double_lt(map[0], 0.5 * map[1]);
  /* A wrong mode is refused by the options' validation. */
  mocap_estimator_options eo = mocap_estimator_options_default();
  eo.free_sensor.mode = (mocap_free_sensor_mode)7;
  ck_assert_int_eq(mocap_estimator_options_validate(&eo, &err), MOCAP_E_INVALID);
  eo = mocap_estimator_options_default();
  eo.free_sensor.gyro_rw = 0;
  ck_assert_int_eq(mocap_estimator_options_validate(&eo, &err), MOCAP_E_INVALID);
  ck_assert_msg(strstr(err.msg, "free_sensor"), "%s", err.msg);
  free(qf), free(qt);
  mocap_sim_destroy(&sim);
  mocap_body_destroy(&body);
  free(model);
}
END_TEST

int main(void) {
  Suite *s = suite_create("filter");
  TCase *ta = tcase_create("analytic");
  tcase_add_test(ta, test_options);
  tcase_add_test(ta, test_lowpass);
  tcase_add_test(ta, test_still_tilted_with_bias);
  tcase_add_test(ta, test_rotation_about_vertical);
  tcase_add_test(ta, test_online_equals_run);
  tcase_add_test(ta, test_bad_input);
  tcase_add_test(ta, test_motion_bias);
  suite_add_tcase(s, ta);
  TCase *tsim = tcase_create("simulated");
  tcase_set_timeout(tsim, 120);
  tcase_add_test(tsim, test_simulated);
  tcase_add_test(tsim, test_single_sensor_map);
  suite_add_tcase(s, tsim);
  return tu_run_suite(s);
}
