/* test_deltas.c: device strapdown increments (dq/dv, Xsens SDI) end to end:
 * pre-integration from increments against the analytic truth and the RK4 path
 * (mocap_preint_compute_deltas), the DELTAQ/DELTAV channels of a recording
 * (write, load, errors), the MT Manager importer carrying them, and the
 * estimator / `mocap solve --imu-input` using them.
 *
 * The analytic trajectory is tu_traj_* (test_util.h): q^{LS}(t) = Exp(phi(t))
 * with phi sinusoids (rates up to ~5 rad/s), p^L(t) sinusoids plus a constant
 * velocity; omega^S = Jr(phi) phi', f^S = R^T (p'' - g). Its exact per-sample
 * increments over [t_{j-1}, t_j] are
 *   dq_j = q_{j-1}^* (x) q_j,   dv_j = R_{j-1}^T (v_j - v_{j-1} - g h). */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "mocap/mocap.h"
#include "test_util.h"

#define PI 3.14159265358979323846
#define G_Z TU_TRAJ_G_Z
/* Exact increments: dq and dv are composed exactly, only round-off remains. */
#define TOL_EXACT 1e-10
/* dp is second order in h: the error ratio when f_imu doubles is ~4. */
#define MIN_DP_RATIO 3.5
#define MAX_DP_RATIO 4.5
/* Against the RK4 path (4th order in h) at 100 Hz, 10 Hz optimisation. */
#define TOL_RK4_ORI_RAD 5e-6
#define TOL_RK4_DV 5e-5
#define TOL_RK4_DP 2e-4
/* Bias Jacobians: J_q against central differences of the increment path;
 * J_v, J_p against the RK4 path's (which test_preint checks against its own
 * differences); covariance against the RK4 path's. */
#define TOL_JQ_FD_REL 1e-3
#define TOL_JVP_FD_REL 1e-2
#define TOL_JAC_RK4_REL 5e-3
#define TOL_COV_RK4_REL 1e-4
#define JAC_FD_STEP 1e-5
/* Joint angles solved from increments vs from acc/gyr, degrees. */
#define TOL_SOLVE_RMS_DEG 0.05
#define TOL_SOLVE_MAX_DEG 0.5

/* The analytic trajectory: tu_traj_* (test_util.h). */

/* Exact increments of n samples at rate f: rows [n][4], [n][3]; row 0 the
 * period before t = 0. */
static void exact_deltas(double f, size_t n, double **dq, double **dv) {
  double h = 1.0 / f;
  *dq = malloc(4 * n * sizeof **dq);
  *dv = malloc(3 * n * sizeof **dv);
  ck_assert_ptr_nonnull(*dq);
  ck_assert_ptr_nonnull(*dv);
  for (size_t j = 0; j < n; ++j) {
    double t1 = (double)j * h, t0 = t1 - h, q0[4], q1[4], qc[4], p[3], v0[3], v1[3], a[3], d[3];
    tu_traj_q(t0, q0);
    tu_traj_q(t1, q1);
    mocap_quat_conj(q0, qc);
    mocap_quat_mul(qc, q1, *dq + 4 * j);
    tu_traj_p(t0, p, v0, a);
    tu_traj_p(t1, p, v1, a);
    for (int i = 0; i < 3; ++i) d[i] = v1[i] - v0[i] - (i == 2 ? G_Z : 0.0) * h;
    mocap_quat_rotate_inv(q0, d, *dv + 3 * j);
  }
}

/* The true interval increments over [t, t+T] in S_t. */
static void true_interval(double t, double T, double dq[4], double dv[3], double dp[3]) {
  double q0[4], q1[4], qc[4], p0[3], p1[3], v0[3], v1[3], a[3], d[3];
  tu_traj_q(t, q0);
  tu_traj_q(t + T, q1);
  mocap_quat_conj(q0, qc);
  mocap_quat_mul(qc, q1, dq);
  tu_traj_p(t, p0, v0, a);
  tu_traj_p(t + T, p1, v1, a);
  for (int i = 0; i < 3; ++i) d[i] = v1[i] - v0[i] - (i == 2 ? G_Z : 0.0) * T;
  mocap_quat_rotate_inv(q0, d, dv);
  for (int i = 0; i < 3; ++i) d[i] = p1[i] - p0[i] - v0[i] * T - (i == 2 ? 0.5 * G_Z * T * T : 0.0);
  mocap_quat_rotate_inv(q0, d, dp);
}

static double quat_dist(const double a[4], const double b[4]) { return mocap_quat_angle_between(a, b); }

static double vdiff(const double *a, const double *b, int n) {
  double m = 0.0;
  for (int i = 0; i < n; ++i) m = fmax(m, fabs(a[i] - b[i]));
  return m;
}

/* Max errors of the increment path against the truth over `duration` s. */
static void deltas_errors(double f_imu, double f_opt, double duration, double *e_q, double *e_v, double *e_p) {
  size_t n = (size_t)llround(duration * f_imu) + 1;
  double *dq, *dv;
  exact_deltas(f_imu, n, &dq, &dv);
  mocap_preint_options o = tu_preint_options(f_imu, f_opt);
  mocap_preint *pre = NULL;
  mocap_error err;
  mocap_error_clear(&err);
  ck_assert_msg(mocap_preint_compute_deltas(&o, dq, dv, n, &pre, &err) == MOCAP_OK, "%s", err.msg);
  ck_assert_uint_eq(pre->n_intervals, (n - 1) / pre->k);
  *e_q = *e_v = *e_p = 0.0;
  for (size_t i = 0; i < pre->n_intervals; ++i) {
    double q[4], v[3], p[3];
    true_interval((double)(i * pre->k) / f_imu, pre->iv[i].dt, q, v, p);
    *e_q = fmax(*e_q, quat_dist(pre->iv[i].dq, q));
    *e_v = fmax(*e_v, vdiff(pre->iv[i].dv, v, 3));
    *e_p = fmax(*e_p, vdiff(pre->iv[i].dp, p, 3));
  }
  mocap_preint_destroy(&pre);
  free(dq);
  free(dv);
}

START_TEST(test_exact_and_order) {
  double q1, v1, p1, q2, v2, p2;
  deltas_errors(100.0, 10.0, 6.0, &q1, &v1, &p1);
  deltas_errors(200.0, 10.0, 6.0, &q2, &v2, &p2);
  printf("deltas: exact increments, 10 Hz intervals: 100 Hz dq %.3g rad dv %.3g m/s dp %.3g m; "
         "200 Hz dq %.3g dv %.3g dp %.3g; dp ratio %.3f\n",
         q1, v1, p1, q2, v2, p2, p1 / p2);
  ck_assert_double_le(q1, TOL_EXACT);
  ck_assert_double_le(v1, TOL_EXACT);
  ck_assert_double_le(q2, TOL_EXACT);
  ck_assert_double_le(v2, TOL_EXACT);
  ck_assert_double_gt(p1, 0.0);
  ck_assert_double_ge(p1 / p2, MIN_DP_RATIO);
  ck_assert_double_le(p1 / p2, MAX_DP_RATIO);
}
END_TEST

/* Max |J_a - J_b| / max |J_b| over the intervals, for one of the three Jacobians. */
static double jac_rel(const mocap_preint *a, const mocap_preint *b, int which) {
  double num = 0.0, den = 0.0;
  for (size_t i = 0; i < a->n_intervals; ++i) {
    const double *ja = which == 0 ? a->iv[i].J_q : which == 1 ? a->iv[i].J_v : a->iv[i].J_p;
    const double *jb = which == 0 ? b->iv[i].J_q : which == 1 ? b->iv[i].J_v : b->iv[i].J_p;
    for (int e = 0; e < 9; ++e) {
      num = fmax(num, fabs(ja[e] - jb[e]));
      den = fmax(den, fabs(jb[e]));
    }
  }
  return num / den;
}

/* The increment path against the RK4 path on the same motion, with the
 * increments the RK4 path itself produces per sample (k = 1), as a device
 * would, and on the truth's increments: increments, Jacobians and covariance. */
START_TEST(test_against_rk4) {
  const double f = 100.0, fo = 10.0, dur = 4.0;
  size_t n = (size_t)llround(dur * f) + 1;
  double *gyr, *acc, *dq, *dv;
  tu_traj_samples(f, n, &gyr, &acc);
  exact_deltas(f, n, &dq, &dv);
  mocap_preint_options o = tu_preint_options(f, fo);
  o.gyro_bias[0] = 0.01;
  o.gyro_bias[1] = -0.02;
  o.gyro_bias[2] = 0.015;
  o.gyro_noise_density = 1e-3;
  o.acc_noise_density = 1e-2;
  mocap_preint *rk = NULL, *dl = NULL;
  mocap_error err;
  mocap_error_clear(&err);
  ck_assert_int_eq(mocap_preint_compute(&o, gyr, acc, n, &rk, &err), MOCAP_OK);
  ck_assert_msg(mocap_preint_compute_deltas(&o, dq, dv, n, &dl, &err) == MOCAP_OK, "%s", err.msg);
  ck_assert_uint_eq(rk->n_intervals, dl->n_intervals);
  double eq = 0, ev = 0, ep = 0, cn = 0, cd = 0;
  for (size_t i = 0; i < rk->n_intervals; ++i) {
    eq = fmax(eq, quat_dist(rk->iv[i].dq, dl->iv[i].dq));
    ev = fmax(ev, vdiff(rk->iv[i].dv, dl->iv[i].dv, 3));
    ep = fmax(ep, vdiff(rk->iv[i].dp, dl->iv[i].dp, 3));
    for (int e = 0; e < 81; ++e) {
      cn = fmax(cn, fabs(rk->cov[81 * i + e] - dl->cov[81 * i + e]));
      cd = fmax(cd, fabs(rk->cov[81 * i + e]));
    }
  }
  double jq = jac_rel(dl, rk, 0), jv = jac_rel(dl, rk, 1), jp = jac_rel(dl, rk, 2);
  printf("deltas vs RK4 at 100/10 Hz with bias [0.01,-0.02,0.015] rad/s: dq %.3g rad dv %.3g m/s dp %.3g m; "
         "J_q %.3g J_v %.3g J_p %.3g cov %.3g (relative)\n",
         eq, ev, ep, jq, jv, jp, cn / cd);
  ck_assert_double_le(eq, TOL_RK4_ORI_RAD);
  ck_assert_double_le(ev, TOL_RK4_DV);
  ck_assert_double_le(ep, TOL_RK4_DP);
  ck_assert_double_le(jq, TOL_JAC_RK4_REL);
  ck_assert_double_le(jv, TOL_JAC_RK4_REL);
  ck_assert_double_le(jp, TOL_JAC_RK4_REL);
  ck_assert_double_le(cn / cd, TOL_COV_RK4_REL);

  /* Increments a device would give: the RK4 path over single samples. */
  mocap_preint_options o1 = tu_preint_options(f, f);
  mocap_preint *one = NULL, *dl1 = NULL;
  ck_assert_int_eq(mocap_preint_compute(&o1, gyr, acc, n, &one, &err), MOCAP_OK);
  ck_assert_uint_eq(one->n_intervals, n - 1);
  double *dq1 = calloc(4 * n, sizeof *dq1), *dv1 = calloc(3 * n, sizeof *dv1);
  dq1[0] = 1.0;
  for (size_t j = 1; j < n; ++j) {
    memcpy(dq1 + 4 * j, one->iv[j - 1].dq, 4 * sizeof *dq1);
    memcpy(dv1 + 3 * j, one->iv[j - 1].dv, 3 * sizeof *dv1);
  }
  mocap_preint_options o0 = tu_preint_options(f, fo);
  mocap_preint *rk0 = NULL;
  ck_assert_int_eq(mocap_preint_compute(&o0, gyr, acc, n, &rk0, &err), MOCAP_OK);
  ck_assert_int_eq(mocap_preint_compute_deltas(&o0, dq1, dv1, n, &dl1, &err), MOCAP_OK);
  double fq = 0, fv = 0, fp = 0;
  for (size_t i = 0; i < rk0->n_intervals; ++i) {
    fq = fmax(fq, quat_dist(rk0->iv[i].dq, dl1->iv[i].dq));
    fv = fmax(fv, vdiff(rk0->iv[i].dv, dl1->iv[i].dv, 3));
    fp = fmax(fp, vdiff(rk0->iv[i].dp, dl1->iv[i].dp, 3));
  }
  printf("deltas from per-sample RK4 increments vs RK4 intervals: dq %.3g rad dv %.3g m/s dp %.3g m\n", fq, fv, fp);
  /* dq, dv compose the same RK4 steps: round-off; dp differs at O(T h^2). */
  ck_assert_double_le(fq, TOL_EXACT);
  ck_assert_double_le(fv, TOL_EXACT);
  ck_assert_double_le(fp, TOL_RK4_DP);
  mocap_preint_destroy(&one);
  mocap_preint_destroy(&dl1);
  mocap_preint_destroy(&rk0);
  mocap_preint_destroy(&rk);
  mocap_preint_destroy(&dl);
  free(dq1);
  free(dv1);
  free(gyr);
  free(acc);
  free(dq);
  free(dv);
}
END_TEST

/* J_q against central differences of the increment path in b_lin, and the
 * first-order correction against recomputing at a shifted bias. */
START_TEST(test_bias_jacobian_fd) {
  const double f = 100.0, fo = 10.0;
  size_t n = 201;
  double *dq, *dv;
  exact_deltas(f, n, &dq, &dv);
  mocap_preint_options o = tu_preint_options(f, fo);
  mocap_preint *p0 = NULL;
  mocap_error err;
  ck_assert_int_eq(mocap_preint_compute_deltas(&o, dq, dv, n, &p0, &err), MOCAP_OK);
  double worst = 0.0, wv = 0.0, wp = 0.0;
  for (int c = 0; c < 3; ++c) {
    mocap_preint_options op = o, om = o;
    op.gyro_bias[c] = JAC_FD_STEP;
    om.gyro_bias[c] = -JAC_FD_STEP;
    mocap_preint *pp = NULL, *pm = NULL;
    ck_assert_int_eq(mocap_preint_compute_deltas(&op, dq, dv, n, &pp, &err), MOCAP_OK);
    ck_assert_int_eq(mocap_preint_compute_deltas(&om, dq, dv, n, &pm, &err), MOCAP_OK);
    for (size_t i = 0; i < p0->n_intervals; ++i) {
      double qc[4], r[4], phi[3], scale = 0.0;
      mocap_quat_conj(pm->iv[i].dq, qc);
      mocap_quat_mul(qc, pp->iv[i].dq, r);
      mocap_quat_log(r, phi);
      for (int e = 0; e < 9; ++e) scale = fmax(scale, fabs(p0->iv[i].J_q[e]));
      double sv = 0.0, sp = 0.0;
      for (int e = 0; e < 9; ++e) {
        sv = fmax(sv, fabs(p0->iv[i].J_v[e]));
        sp = fmax(sp, fabs(p0->iv[i].J_p[e]));
      }
      for (int a = 0; a < 3; ++a) {
        worst = fmax(worst, fabs(phi[a] / (2 * JAC_FD_STEP) - p0->iv[i].J_q[3 * a + c]) / scale);
        wv = fmax(wv, fabs((pp->iv[i].dv[a] - pm->iv[i].dv[a]) / (2 * JAC_FD_STEP) - p0->iv[i].J_v[3 * a + c]) / sv);
        wp = fmax(wp, fabs((pp->iv[i].dp[a] - pm->iv[i].dp[a]) / (2 * JAC_FD_STEP) - p0->iv[i].J_p[3 * a + c]) / sp);
      }
    }
    mocap_preint_destroy(&pp);
    mocap_preint_destroy(&pm);
  }
  printf("deltas: bias Jacobians vs central differences of the increment path: J_q %.3g J_v %.3g J_p %.3g relative\n",
         worst, wv, wp);
  ck_assert_double_le(worst, TOL_JQ_FD_REL);
  ck_assert_double_le(wv, TOL_JVP_FD_REL);
  ck_assert_double_le(wp, TOL_JVP_FD_REL);
  mocap_preint_destroy(&p0);
  free(dq);
  free(dv);
}
END_TEST

START_TEST(test_preint_errors) {
  const double f = 100.0;
  size_t n = 21;
  double *dq, *dv;
  exact_deltas(f, n, &dq, &dv);
  mocap_preint_options o = tu_preint_options(f, 10.0);
  mocap_preint *p = NULL;
  mocap_error err;
  mocap_error_clear(&err);
  ck_assert_int_eq(mocap_preint_compute_deltas(&o, NULL, dv, n, &p, &err), MOCAP_E_INVALID);
  ck_assert_ptr_nonnull(strstr(err.msg, "must not be NULL"));
  ck_assert_int_eq(mocap_preint_compute_deltas(&o, dq, dv, 10, &p, &err), MOCAP_E_INVALID);
  ck_assert_ptr_nonnull(strstr(err.msg, "too short"));
  o.opt_rate_hz = 30.0;
  ck_assert_int_eq(mocap_preint_compute_deltas(&o, dq, dv, n, &p, &err), MOCAP_E_INVALID);
  ck_assert_ptr_nonnull(strstr(err.msg, "does not divide"));
  o.opt_rate_hz = 10.0;
  dq[4 * 7] *= 1.01; /* norm off by ~1e-2 */
  ck_assert_int_eq(mocap_preint_compute_deltas(&o, dq, dv, n, &p, &err), MOCAP_E_INVALID);
  ck_assert_msg(strstr(err.msg, "sample 7: dq has norm") && strstr(err.msg, "not a unit quaternion"), "%s", err.msg);
  ck_assert_ptr_null(p);
  dq[4 * 7] /= 1.01;
  /* Within the tolerance: accepted (and renormalised). */
  dq[4 * 7] *= 1.0 + 0.5 * MOCAP_PREINT_DQ_UNIT_TOL;
  ck_assert_int_eq(mocap_preint_compute_deltas(&o, dq, dv, n, &p, &err), MOCAP_OK);
  ck_assert_double_le(fabs(mocap_quat_normalize(p->iv[0].dq) - 1.0), 1e-14);
  mocap_preint_destroy(&p);
  dv[3 * 12 + 1] = NAN;
  ck_assert_int_eq(mocap_preint_compute_deltas(&o, dq, dv, n, &p, &err), MOCAP_E_INVALID);
  ck_assert_msg(strstr(err.msg, "sample 12: dv[1] is NaN"), "%s", err.msg);
  free(dq);
  free(dv);
}
END_TEST

/* ---- recording: DELTAQ / DELTAV channels -------------------------------- */

static mocap_recording *make_rec(size_t n, int with_deltas) {
  const char *names[2] = {"a_imu", "b_imu"};
  mocap_recording *r = NULL;
  ck_assert_int_eq(mocap_recording_create(2, n, 100.0, names, 0, &r), MOCAP_OK);
  if (with_deltas) ck_assert_int_eq(mocap_recording_add_deltas(r), MOCAP_OK);
  for (size_t s = 0; s < 2; ++s)
    for (size_t k = 0; k < n; ++k) {
      double t = 0.01 * (double)k + (double)s, phi[3] = {0.01 * sin(t), 0.02 * cos(3 * t), 0.005 * t};
      for (int a = 0; a < 3; ++a) {
        MOCAP_REC_ACC(r, s, k)[a] = sin(t + a) + (a == 2 ? 9.81 : 0.0);
        MOCAP_REC_GYR(r, s, k)[a] = 100.0 * phi[a];
      }
      if (with_deltas) {
        mocap_quat_exp(phi, MOCAP_REC_DQ(r, s, k));
        for (int a = 0; a < 3; ++a) MOCAP_REC_DV(r, s, k)[a] = 0.01 * MOCAP_REC_ACC(r, s, k)[a];
      }
    }
  return r;
}

START_TEST(test_recording_round_trip) {
  char *dir = tu_mkdtemp();
  mocap_recording *r = make_rec(50, 1), *back = NULL;
  mocap_error err;
  mocap_error_clear(&err);
  ck_assert_msg(mocap_recording_write(r, dir, "sub-1_task-x_tracksys-imu", &err) == MOCAP_OK, "%s", err.msg);
  char *path = tu_path(dir, "sub-1_task-x_tracksys-imu_motion.tsv");
  ck_assert_msg(mocap_recording_load(path, NULL, &back, &err) == MOCAP_OK, "%s", err.msg);
  ck_assert_ptr_nonnull(back->dq);
  ck_assert_ptr_nonnull(back->dv);
  ck_assert_uint_eq(back->n_sensors, 2);
  ck_assert_int_eq(memcmp(back->dq, r->dq, 2 * 50 * 4 * sizeof(double)), 0); /* %.17g: bit-identical */
  ck_assert_int_eq(memcmp(back->dv, r->dv, 2 * 50 * 3 * sizeof(double)), 0);
  ck_assert_int_eq(memcmp(back->acc, r->acc, 2 * 50 * 3 * sizeof(double)), 0);
  /* The channels: 6 + 7 per sensor, typed and with units. */
  char *chp = tu_path(dir, "sub-1_task-x_tracksys-imu_channels.tsv");
  char *ch = tu_read_file(chp);
  ck_assert_ptr_nonnull(strstr(ch, "a_imu_DQ_w\tw\tDELTAQ\ta_imu\tn/a\t"));
  ck_assert_ptr_nonnull(strstr(ch, "b_imu_DV_z\tz\tDELTAV\tb_imu\tm/s\t"));
  free(ch);
  char *jsp = tu_path(dir, "sub-1_task-x_tracksys-imu_motion.json");
  char *js = tu_read_file(jsp);
  free(jsp);
  ck_assert_ptr_nonnull(strstr(js, "\"MotionChannelCount\":\t26"));
  ck_assert_ptr_nonnull(strstr(js, "\"DELTAQChannelCount\":\t8"));
  free(js);
  mocap_recording_destroy(&back);
  /* mocap_channels_load sees them as ordinary channels. */
  mocap_channels *c = NULL;
  ck_assert_int_eq(mocap_channels_load(path, &c, &err), MOCAP_OK);
  ck_assert_int_ge(mocap_channels_find(c, "b_imu", "DELTAQ", "x"), 0);
  mocap_channels_destroy(&c);
  /* Without increments: no DELTA channels, and none read back. */
  mocap_recording *plain = make_rec(20, 0);
  ck_assert_int_eq(mocap_recording_write(plain, dir, "sub-2_task-x_tracksys-imu", &err), MOCAP_OK);
  char *p2 = tu_path(dir, "sub-2_task-x_tracksys-imu_motion.tsv");
  ck_assert_int_eq(mocap_recording_load(p2, NULL, &back, &err), MOCAP_OK);
  ck_assert_ptr_null(back->dq);
  ck_assert_ptr_null(back->dv);
  char *ch2 = tu_path(dir, "sub-2_task-x_tracksys-imu_channels.tsv");
  ch = tu_read_file(ch2);
  free(ch2);
  ck_assert_ptr_null(strstr(ch, "DELTA"));
  free(ch);
  mocap_recording_destroy(&back);
  /* A non-finite increment is refused by the writer. */
  r->dv[7] = INFINITY;
  ck_assert_int_eq(mocap_recording_write(r, dir, "sub-3_task-x_tracksys-imu", &err), MOCAP_E_INVALID);
  ck_assert_ptr_nonnull(strstr(err.msg, "DELTAV is not finite"));
  mocap_recording_destroy(&r);
  mocap_recording_destroy(&plain);
  free(path);
  free(p2);
  free(chp);
  char cmd[4200];
  snprintf(cmd, sizeof cmd, "rm -rf -- '%s'", dir);
  ck_assert_int_eq(tu_run(cmd, NULL), 0);
  free(dir);
}
END_TEST

/* A hand-written one-sensor recording "s" with 3 samples; channel rows and
 * the values of one row given by the caller. */
static char *write_hand_rec(const char *dir, const char *stem, const char *channel_rows, const char *row) {
  char *p = malloc(4096);
  snprintf(p, 4096, "%s/%s_channels.tsv", dir, stem);
  char buf[4096];
  snprintf(buf, sizeof buf, "name\tcomponent\ttype\ttracked_point\tunits\n%s", channel_rows);
  ck_assert_int_eq(tu_write_file(p, buf), 0);
  snprintf(p, 4096, "%s/%s_motion.json", dir, stem);
  ck_assert_int_eq(tu_write_file(p, "{\"SamplingFrequency\": 100}\n"), 0);
  snprintf(p, 4096, "%s/%s_motion.tsv", dir, stem);
  snprintf(buf, sizeof buf, "%s\n%s\n%s\n", row, row, row);
  ck_assert_int_eq(tu_write_file(p, buf), 0);
  return p;
}

#define IMU_ROWS                                                                                               \
  "ax\tx\tACCEL\ts\tm/s^2\nay\ty\tACCEL\ts\tm/s^2\naz\tz\tACCEL\ts\tm/s^2\ngx\tx\tGYRO\ts\trad/s\n"              \
  "gy\ty\tGYRO\ts\trad/s\ngz\tz\tGYRO\ts\trad/s\n"
#define DQ_ROWS "qw\tw\tDELTAQ\ts\tn/a\nqx\tx\tDELTAQ\ts\tn/a\nqy\ty\tDELTAQ\ts\tn/a\nqz\tz\tDELTAQ\ts\tn/a\n"
#define DV_ROWS "vx\tx\tDELTAV\ts\tm/s\nvy\ty\tDELTAV\ts\tm/s\nvz\tz\tDELTAV\ts\tm/s\n"

static void load_fails(const char *path, const char *needle) {
  mocap_recording *r = NULL;
  mocap_error err;
  mocap_error_clear(&err);
  ck_assert_int_ne(mocap_recording_load(path, NULL, &r, &err), MOCAP_OK);
  ck_assert_ptr_null(r);
  ck_assert_msg(strstr(err.msg, needle), "expected '%s' in '%s'", needle, err.msg);
}

START_TEST(test_recording_errors) {
  char *dir = tu_mkdtemp(), *p;
  mocap_recording *r = NULL;
  mocap_error err;
  mocap_error_clear(&err);
  /* A good one, dq slightly off unit (within 1e-3): renormalised. */
  p = write_hand_rec(dir, "ok", IMU_ROWS DQ_ROWS DV_ROWS, "0\t0\t9.81\t0\t0\t1\t1.0005\t0\t0\t0.01\t0\t0\t0.0981");
  ck_assert_msg(mocap_recording_load(p, NULL, &r, &err) == MOCAP_OK, "%s", err.msg);
  ck_assert_ptr_nonnull(r->dq);
  ck_assert_double_le(fabs(mocap_quat_normalize(MOCAP_REC_DQ(r, 0, 1)) - 1.0), 1e-15);
  ck_assert_double_eq(MOCAP_REC_DV(r, 0, 2)[2], 0.0981);
  mocap_recording_destroy(&r);
  free(p);
  /* Non-unit dq: the motion.tsv line is named. */
  p = write_hand_rec(dir, "nonunit", IMU_ROWS DQ_ROWS DV_ROWS, "0\t0\t9.81\t0\t0\t1\t0.9\t0\t0\t0.01\t0\t0\t0.0981");
  load_fails(p, "nonunit_motion.tsv:1: sensor 's': DELTAQ has norm 0.9");
  free(p);
  /* DELTAQ without DELTAV, and the reverse. */
  p = write_hand_rec(dir, "noq", IMU_ROWS DQ_ROWS, "0\t0\t9.81\t0\t0\t1\t1\t0\t0\t0");
  load_fails(p, "sensor 's': DELTAQ channels without DELTAV");
  free(p);
  p = write_hand_rec(dir, "nov", IMU_ROWS DV_ROWS, "0\t0\t9.81\t0\t0\t1\t0\t0\t0.0981");
  load_fails(p, "sensor 's': DELTAV channels without DELTAQ");
  free(p);
  /* An incomplete set, a wrong component, a wrong unit. */
  p = write_hand_rec(dir, "part", IMU_ROWS "qx\tx\tDELTAQ\ts\tn/a\nqy\ty\tDELTAQ\ts\tn/a\nqz\tz\tDELTAQ\ts\tn/a\n" DV_ROWS,
                     "0\t0\t9.81\t0\t0\t1\t0\t0\t0\t0\t0\t0.0981");
  load_fails(p, "sensor 's': DELTAQ has no component w");
  free(p);
  p = write_hand_rec(dir, "comp", IMU_ROWS "qw\tq0\tDELTAQ\ts\tn/a\n", "0\t0\t9.81\t0\t0\t1\t1");
  load_fails(p, "component 'q0' for DELTAQ (expected w, x, y or z)");
  free(p);
  p = write_hand_rec(dir, "unit", IMU_ROWS DQ_ROWS "vx\tx\tDELTAV\ts\tm/s^2\nvy\ty\tDELTAV\ts\tm/s\nvz\tz\tDELTAV\ts\tm/s\n",
                     "0\t0\t9.81\t0\t0\t1\t1\t0\t0\t0\t0\t0\t0.0981");
  load_fails(p, "unknown unit 'm/s^2' for DELTAV (expected m/s)");
  free(p);
  p = write_hand_rec(dir, "nan", IMU_ROWS DQ_ROWS DV_ROWS, "0\t0\t9.81\t0\t0\t1\t1\t0\t0\t0\tn/a\t0\t0.0981");
  load_fails(p, "nan_motion.tsv:1");
  /* Through the app: one line, exit 1. */
  char *e = NULL;
  char *q = write_hand_rec(dir, "noq2", IMU_ROWS DQ_ROWS, "0\t0\t9.81\t0\t0\t1\t1\t0\t0\t0");
  ck_assert_int_eq(tu_run_app(&e, "inspect %s >/dev/null", q), 1);
  tu_assert_one_line_error(e, "DELTAQ channels without DELTAV");
  free(e);
  free(q);
  free(p);
  char cmd[4200];
  snprintf(cmd, sizeof cmd, "rm -rf -- '%s'", dir);
  ck_assert_int_eq(tu_run(cmd, NULL), 0);
  free(dir);
}
END_TEST

/* ---- import: MT Manager files with dq/dv -------------------------------- */

/* An MT Manager export of n packets from counter c0, with dq/dv columns
 * when with_deltas (a rotation of 0.01 rad per sample about z). */
static void write_mtm_deltas(const char *path, const char *id, long c0, size_t n, int with_deltas) {
  size_t cap = 1024 + n * 256, len = 0;
  char *buf = malloc(cap);
  len += (size_t)snprintf(buf + len, cap - len,
                          "// Update Rate: 100.0Hz\n// DeviceId: %s\nPacketCounter\tSampleTimeFine\tAcc_X\tAcc_Y\tAcc_Z\t"
                          "Gyr_X\tGyr_Y\tGyr_Z%s\n",
                          id, with_deltas ? "\tdq_W\tdq_X\tdq_Y\tdq_Z\tdv[1]\tdv[2]\tdv[3]" : "");
  for (size_t k = 0; k < n; ++k) {
    double a = 0.005 * (1.0 + 0.1 * sin(0.05 * (double)k));
    len += (size_t)snprintf(buf + len, cap - len, "%ld\t%zu\t0.1\t-0.2\t9.81\t0\t0\t1", c0 + (long)k, k * 100);
    if (with_deltas)
      len += (size_t)snprintf(buf + len, cap - len, "\t%.12f\t0\t0\t%.12f\t0.001\t-0.002\t%.6f", cos(a), sin(a),
                              0.0981 + 1e-4 * (double)k);
    len += (size_t)snprintf(buf + len, cap - len, "\n");
  }
  ck_assert_int_eq(tu_write_file(path, buf), 0);
  free(buf);
}

START_TEST(test_import_deltas) {
  char *dir = tu_mkdtemp(), *e = NULL;
  char *body = tu_path(dir, "two.json"), *map = tu_path(dir, "map.tsv");
  char *fa = tu_path(dir, "t_AAAA.txt"), *fb = tu_path(dir, "t_BBBB.txt");
  ck_assert_int_eq(tu_write_file(body, tu_two_body_json), 0);
  ck_assert_int_eq(tu_write_file(map, "AAAA\tpelvis_imu\nBBBB\tr_upper_leg_imu\n"), 0);
  write_mtm_deltas(fa, "AAAA", 100, 60, 1);
  write_mtm_deltas(fb, "BBBB", 102, 60, 1); /* starts 2 packets later: A is cut by 2 */
  ck_assert_int_eq(tu_run_app(&e, "import --body %s --mapping %s --out %s/out --stem sub-1_task-w_tracksys-imu %s %s "
                                  "2>&1 | grep -q 'dq/dv written as DELTAQ/DELTAV channels'",
                              body, map, dir, fa, fb),
                   0);
  free(e);
  char *rp = malloc(4200);
  snprintf(rp, 4200, "%s/out/sub-1_task-w_tracksys-imu_motion.tsv", dir);
  mocap_body *b = NULL;
  mocap_recording *r = NULL;
  mocap_error err;
  mocap_error_clear(&err);
  ck_assert_int_eq(mocap_body_load(body, &b, &err), MOCAP_OK);
  ck_assert_msg(mocap_recording_load(rp, b, &r, &err) == MOCAP_OK, "%s", err.msg);
  ck_assert_ptr_nonnull(r->dq);
  ck_assert_ptr_nonnull(r->dv);
  ck_assert_uint_eq(r->n_samples, 58);
  /* Sample 0 is packet 102: row 2 of A, row 0 of B. */
  double a2 = 0.005 * (1.0 + 0.1 * sin(0.05 * 2.0));
  ck_assert_double_le(fabs(MOCAP_REC_DQ(r, 0, 0)[3] - sin(a2)), 1e-11);
  ck_assert_double_le(fabs(MOCAP_REC_DV(r, 0, 0)[2] - (0.0981 + 2e-4)), 1e-12);
  ck_assert_double_le(fabs(MOCAP_REC_DV(r, 1, 0)[2] - 0.0981), 1e-12);
  ck_assert_double_eq(MOCAP_REC_DV(r, 1, 5)[1], -0.002);
  ck_assert_double_eq(MOCAP_REC_ACC(r, 1, 5)[2], 9.81); /* acc/gyr still the file's own */
  mocap_recording_destroy(&r);
  /* One file without dq/dv: the recording carries none (as for Mag_*). */
  write_mtm_deltas(fb, "BBBB", 102, 60, 0);
  ck_assert_int_eq(tu_run_app(&e, "import -q --body %s --mapping %s --out %s/out2 --stem sub-1_task-w_tracksys-imu %s %s",
                              body, map, dir, fa, fb),
                   0);
  free(e);
  snprintf(rp, 4200, "%s/out2/sub-1_task-w_tracksys-imu_motion.tsv", dir);
  ck_assert_int_eq(mocap_recording_load(rp, b, &r, &err), MOCAP_OK);
  ck_assert_ptr_null(r->dq);
  mocap_recording_destroy(&r);
  mocap_body_destroy(&b);
  free(rp);
  free(body);
  free(map);
  free(fa);
  free(fb);
  char cmd[4200];
  snprintf(cmd, sizeof cmd, "rm -rf -- '%s'", dir);
  ck_assert_int_eq(tu_run(cmd, NULL), 0);
  free(dir);
}
END_TEST

/* ---- the estimator and `mocap solve` ------------------------------------ */

/* Per-sample increments of a recording by the RK4 path over single samples
 * (the fine integration a device does on board). */
static void add_increments(mocap_recording *rec) {
  ck_assert_int_eq(mocap_recording_add_deltas(rec), MOCAP_OK);
  mocap_preint_options o = tu_preint_options(rec->rate_hz, rec->rate_hz);
  mocap_error err;
  for (size_t s = 0; s < rec->n_sensors; ++s) {
    mocap_preint *one = NULL;
    ck_assert_int_eq(mocap_preint_compute(&o, MOCAP_REC_GYR(rec, s, 0), MOCAP_REC_ACC(rec, s, 0), rec->n_samples, &one, &err),
                     MOCAP_OK);
    for (size_t j = 1; j < rec->n_samples; ++j) {
      memcpy(MOCAP_REC_DQ(rec, s, j), one->iv[j - 1].dq, 4 * sizeof(double));
      memcpy(MOCAP_REC_DV(rec, s, j), one->iv[j - 1].dv, 3 * sizeof(double));
    }
    mocap_preint_destroy(&one);
  }
}

static mocap_table *solve_angles(const mocap_body *body, const mocap_recording *rec, mocap_imu_input in) {
  mocap_estimator_options eo = mocap_estimator_options_default();
  eo.rate_hz = 30.0;
  eo.imu_input = in;
  mocap_estimator *e = NULL;
  mocap_error err;
  mocap_error_clear(&err);
  ck_assert_msg(mocap_estimator_create(body, rec, &eo, &e, &err) == MOCAP_OK, "%s", err.msg);
  mocap_gn_options go = mocap_gn_options_default();
  mocap_gn_summary sum;
  int st = mocap_gn_solve(mocap_estimator_problem(e), &go, &sum, &err);
  ck_assert_msg(st == MOCAP_OK && sum.converged, "gn: %s (%s)", mocap_status_string(st), err.msg);
  mocap_table *ja = NULL;
  ck_assert_int_eq(mocap_estimator_joint_angles(e, &ja), MOCAP_OK);
  mocap_estimator_destroy(&e);
  return ja;
}

START_TEST(test_solve_increments) {
  mocap_body *body = NULL;
  mocap_error err;
  mocap_error_clear(&err);
  char *bp = tu_src("models/lower_body.json");
  ck_assert_msg(mocap_body_load(bp, &body, &err) == MOCAP_OK, "%s", err.msg);
  free(bp);
  mocap_sim_options so = mocap_sim_options_default();
  so.motion = MOCAP_SIM_WALK;
  so.duration_s = 5.0;
  so.imu_rate_hz = 60.0;
  so.noise = MOCAP_SIM_NOISE_MTW;
  so.seed = 11;
  mocap_sim_result *sim = NULL;
  ck_assert_msg(mocap_sim_run(body, &so, &sim, &err) == MOCAP_OK, "%s", err.msg);
  mocap_recording *rec = sim->rec;
  add_increments(rec);
  {
    mocap_estimator_options bad = mocap_estimator_options_default();
    bad.imu_input = (mocap_imu_input)7;
    mocap_estimator *e = NULL;
    ck_assert_int_eq(mocap_estimator_create(body, rec, &bad, &e, &err), MOCAP_E_INVALID);
    ck_assert_ptr_nonnull(strstr(err.msg, "unknown imu_input 7"));
    ck_assert_ptr_null(e);
    /* A non-unit increment reaches the estimator only through the API: named with its sensor. */
    double keep = MOCAP_REC_DQ(rec, 2, 40)[0];
    MOCAP_REC_DQ(rec, 2, 40)[0] = 2.0;
    mocap_estimator_options eo = mocap_estimator_options_default();
    eo.rate_hz = 30.0;
    ck_assert_int_eq(mocap_estimator_create(body, rec, &eo, &e, &err), MOCAP_E_INVALID);
    ck_assert_msg(strstr(err.msg, rec->sensor_names[2]) && strstr(err.msg, "sample 40: dq has norm"), "%s", err.msg);
    MOCAP_REC_DQ(rec, 2, 40)[0] = keep;
  }
  mocap_table *raw = solve_angles(body, rec, MOCAP_IMU_INPUT_RAW);
  mocap_table *inc = solve_angles(body, rec, MOCAP_IMU_INPUT_INCREMENTS);
  mocap_table *aut = solve_angles(body, rec, MOCAP_IMU_INPUT_AUTO);
  ck_assert_uint_eq(raw->n_rows, inc->n_rows);
  ck_assert_uint_eq(raw->n_cols, inc->n_cols);
  double mx = 0.0, ss = 0.0, same = 0.0;
  size_t cnt = 0;
  for (size_t i = 0; i < raw->n_rows; ++i)
    for (size_t c = 1; c < raw->n_cols; ++c) {
      double d = fabs(raw->data[i * raw->n_cols + c] - inc->data[i * raw->n_cols + c]);
      mx = fmax(mx, d);
      ss += d * d;
      ++cnt;
      same = fmax(same, fabs(aut->data[i * raw->n_cols + c] - inc->data[i * raw->n_cols + c]));
    }
  double rms = sqrt(ss / (double)cnt);
  printf("deltas: joint angles solved from increments vs from acc/gyr (5 s walk, 60 Hz, MTw noise, 30 Hz): "
         "RMS %.4f deg, max %.4f deg; auto vs increments max %.3g deg\n",
         rms, mx, same);
  ck_assert_double_gt(mx, 0.0); /* really a different path */
  ck_assert_double_le(rms, TOL_SOLVE_RMS_DEG);
  ck_assert_double_le(mx, TOL_SOLVE_MAX_DEG);
  ck_assert_double_eq(same, 0.0); /* auto uses the increments when present */
  mocap_table_destroy(&raw);
  mocap_table_destroy(&inc);
  mocap_table_destroy(&aut);

  /* The app: --imu-input increments on a recording without them is an
   * input error; an unknown value a usage error; increments written by the
   * recording writer are used by `mocap solve`. */
  char *dir = tu_mkdtemp(), *e = NULL;
  ck_assert_int_eq(mocap_recording_write(rec, dir, "sub-s_task-walk_tracksys-imu", &err), MOCAP_OK);
  free(rec->dq);
  free(rec->dv);
  rec->dq = rec->dv = NULL;
  ck_assert_int_eq(mocap_recording_write(rec, dir, "sub-r_task-walk_tracksys-imu", &err), MOCAP_OK);
  ck_assert_int_eq(tu_run_app(&e, "solve --body lower_body --recording %s/sub-r_task-walk_tracksys-imu_motion.tsv "
                                  "--imu-input increments --out %s/o1",
                              dir, dir),
                   1);
  tu_assert_one_line_error(e, "no DELTAQ/DELTAV channels");
  free(e);
  ck_assert_int_eq(tu_run_app(&e, "solve --body lower_body --recording %s/sub-r_task-walk_tracksys-imu_motion.tsv "
                                  "--imu-input magic --out %s/o2",
                              dir, dir),
                   2);
  tu_assert_one_line_error(e, "--imu-input: unknown 'magic'");
  free(e);
  ck_assert_int_eq(tu_run_app(&e, "solve --body lower_body --recording %s/sub-s_task-walk_tracksys-imu_motion.tsv "
                                  "--rate 30 --out %s/o3 2>&1 | grep 'IMU input: device increments' >/dev/null",
                              dir, dir),
                   0);
  free(e);
  char *ja = malloc(4200);
  snprintf(ja, 4200, "%s/o3/joint_angles.tsv", dir);
  ck_assert(tu_exists(ja));
  free(ja);
  char cmd[4200];
  snprintf(cmd, sizeof cmd, "rm -rf -- '%s'", dir);
  ck_assert_int_eq(tu_run(cmd, NULL), 0);
  free(dir);
  mocap_sim_destroy(&sim);
  mocap_body_destroy(&body);
}
END_TEST

static Suite *suite(void) {
  Suite *s = suite_create("deltas");
  TCase *tc = tcase_create("preint");
  tcase_add_test(tc, test_exact_and_order);
  tcase_add_test(tc, test_against_rk4);
  tcase_add_test(tc, test_bias_jacobian_fd);
  tcase_add_test(tc, test_preint_errors);
  suite_add_tcase(s, tc);
  tc = tcase_create("recording");
  tcase_add_test(tc, test_recording_round_trip);
  tcase_add_test(tc, test_recording_errors);
  tcase_add_test(tc, test_import_deltas);
  suite_add_tcase(s, tc);
  tc = tcase_create("solve");
  tcase_set_timeout(tc, 120);
  tcase_add_test(tc, test_solve_increments);
  suite_add_tcase(s, tc);
  return s;
}

int main(void) { return tu_run_suite(suite()); }
