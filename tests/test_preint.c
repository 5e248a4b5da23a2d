/* test_preint.c: Check suite of the strapdown pre-integration (mocap/preint.h)
 * against an analytic trajectory: accuracy and order, bias Jacobians against
 * finite differences, the static case and input errors.
 *
 * The trajectory: q^{LS}(t) = Exp(phi(t)) with phi a vector of sinusoids (rates
 * up to ~5 rad/s per axis, like a swinging leg), p^L(t) sinusoids plus a
 * constant velocity. The IMU signals follow exactly:
 *   omega^S = Jr(phi) phi'      (= 2 vec(q^c (x) q'))
 *   f^S     = R(q)^T (p'' - g), g = [0, 0, -9.81] m/s^2. */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "mocap/preint.h"
#include "mocap/quat.h"
#include "mocap/vec3.h"
#include "test_util.h"

#define PI 3.14159265358979323846
#define G_Z TU_TRAJ_G_Z
/* Accuracy required of chained increments at 120 Hz IMU, 30 Hz optimisation
 * over 10 s. */
#define TOL_ORI_DEG 0.01
#define TOL_POS_M 1e-3
/* Error ratio when f_imu doubles: 16 for 4th order; 8 still means ~3rd. */
#define MIN_ORDER_RATIO 8.0
/* First-order bias Jacobians against central differences. */
#define TOL_JAC_REL 1e-3
#define JAC_FD_STEP 1e-5
/* Static case. */
#define TOL_STATIC_ABS 1e-12
#define TOL_COV_REL 1e-9
/* Propagated covariance against Monte Carlo: sampling error (~sqrt(2/N), 3%)
 * plus the approximation of sampled white noise by a density. */
#define TOL_MC_VAR_REL 0.1
#define TOL_MC_CORR_ABS 0.1

/* The analytic trajectory: tu_traj_* (test_util.h). */

/* The trajectory's own omega^S agrees with 2 vec(q^c (x) q'), q' by an 8th
 * order central difference: guards the test signals themselves. */
START_TEST(test_trajectory_signals) {
  const double hd = 1e-3;
  const double c[4] = {4.0 / 5.0, -1.0 / 5.0, 4.0 / 105.0, -1.0 / 280.0};
  double max_err = 0.0;
  for (int it = 0; it < 50; ++it) {
    double t = 0.1 * it + 0.0123, q[4], qc[4], dq[4] = {0, 0, 0, 0}, r[4], g[3], a[3];
    tu_traj_q(t, q);
    for (int j = 0; j < 4; ++j) {
      double qp[4], qm[4];
      tu_traj_q(t + (j + 1) * hd, qp);
      tu_traj_q(t - (j + 1) * hd, qm);
      /* Exp keeps w >= 0 only for |phi| <= pi; here |phi| < 1.2, no sign flips. */
      for (int i = 0; i < 4; ++i) dq[i] += c[j] * (qp[i] - qm[i]) / hd;
    }
    mocap_quat_conj(q, qc);
    mocap_quat_mul(qc, dq, r);
    tu_traj_imu(t, g, a);
    for (int i = 0; i < 3; ++i) max_err = fmax(max_err, fabs(2.0 * r[i + 1] - g[i]));
  }
  printf("preint: trajectory omega^S vs 2 vec(q^c q') by differences: max %.3g rad/s\n",
         max_err);
  ck_assert_double_le(max_err, 1e-9);
}
END_TEST

/* Chains the increments from the true initial state with the dynamics of the
 * header and returns the max orientation (deg) and position (m) errors. */
static void chain_errors(double f_imu, double f_opt, double duration, double *e_ori,
                         double *e_pos) {
  size_t n = (size_t)llround(duration * f_imu) + 1;
  double *gyr, *acc;
  tu_traj_samples(f_imu, n, &gyr, &acc);
  mocap_preint_options o = tu_preint_options(f_imu, f_opt);
  mocap_preint *pre = NULL;
  mocap_error err;
  mocap_error_clear(&err);
  ck_assert_int_eq(mocap_preint_compute(&o, gyr, acc, n, &pre, &err), MOCAP_OK);
  ck_assert_uint_eq(pre->n_intervals, (n - 1) / pre->k);

  double q0[4], p0[3], v0[3], a0[3];
  tu_traj_q(0.0, q0);
  tu_traj_p(0.0, p0, v0, a0);
  /* The dynamics of preint.h, chained by the library's dead reckoning. */
  double *pc = malloc((pre->n_intervals + 1) * 3 * sizeof *pc), *qc = malloc((pre->n_intervals + 1) * 4 * sizeof *qc);
  mocap_preint_chain(pre, p0, v0, q0, pc, NULL, qc);
  *e_ori = *e_pos = 0.0;
  for (size_t i = 0; i < pre->n_intervals; ++i) {
    const double *p = pc + 3 * (i + 1), *q = qc + 4 * (i + 1);
    double t = (double)((i + 1) * pre->k) / f_imu, qt[4], pt[3], vt[3], at[3], d[3];
    tu_traj_q(t, qt);
    tu_traj_p(t, pt, vt, at);
    mocap_vec3_sub(p, pt, d);
    *e_ori = fmax(*e_ori, mocap_quat_angle_between(q, qt) * 180.0 / PI);
    *e_pos = fmax(*e_pos, mocap_vec3_norm(d));
  }
  free(pc);
  free(qc);
  mocap_preint_destroy(&pre);
  ck_assert_ptr_null(pre);
  free(gyr);
  free(acc);
}

START_TEST(test_accuracy_order) {
  const double f_opt = 30.0, dur = 10.0;
  const double rates[4] = {60.0, 120.0, 240.0, 480.0};
  double eo[4], ep[4];
  printf("preint: chained increments over %.0f s at T = 1/%.0f s\n", dur, f_opt);
  printf("preint:   f_imu [Hz]  max ori err [deg]  max pos err [mm]  order(ori)  order(pos)\n");
  for (int r = 0; r < 4; ++r) {
    chain_errors(rates[r], f_opt, dur, &eo[r], &ep[r]);
    if (r == 0)
      printf("preint:   %10.0f  %17.3e  %16.3e\n", rates[r], eo[r], 1e3 * ep[r]);
    else
      printf("preint:   %10.0f  %17.3e  %16.3e  %10.2f  %10.2f\n", rates[r], eo[r],
             1e3 * ep[r], log2(eo[r - 1] / eo[r]), log2(ep[r - 1] / ep[r]));
  }
  ck_assert_double_le(eo[1], TOL_ORI_DEG);
  ck_assert_double_le(ep[1], TOL_POS_M);
  for (int r = 1; r < 3; ++r) {
    ck_assert_double_ge(eo[r] / eo[r + 1], MIN_ORDER_RATIO);
    ck_assert_double_ge(ep[r] / ep[r + 1], MIN_ORDER_RATIO);
  }
}
END_TEST

/* Max over intervals of the relative Frobenius error of J_q, J_v, J_p against
 * central differences in each bias component. */
static void jacobian_check(double f_imu, double f_opt, double *rel) {
  const double dur = 2.0, b0[3] = {0.02, -0.01, 0.03};
  size_t n = (size_t)llround(dur * f_imu) + 1;
  double *gyr, *acc;
  tu_traj_samples(f_imu, n, &gyr, &acc);
  mocap_preint_options o = tu_preint_options(f_imu, f_opt);
  memcpy(o.gyro_bias, b0, sizeof b0);
  mocap_preint *p0 = NULL, *pp[3], *pm[3];
  ck_assert_int_eq(mocap_preint_compute(&o, gyr, acc, n, &p0, NULL), MOCAP_OK);
  ck_assert_double_eq(p0->bias_lin[2], b0[2]);
  for (int j = 0; j < 3; ++j) {
    mocap_preint_options oj = o;
    oj.gyro_bias[j] = b0[j] + JAC_FD_STEP;
    ck_assert_int_eq(mocap_preint_compute(&oj, gyr, acc, n, &pp[j], NULL), MOCAP_OK);
    oj.gyro_bias[j] = b0[j] - JAC_FD_STEP;
    ck_assert_int_eq(mocap_preint_compute(&oj, gyr, acc, n, &pm[j], NULL), MOCAP_OK);
  }
  rel[0] = rel[1] = rel[2] = 0.0;
  for (size_t i = 0; i < p0->n_intervals; ++i) {
    const mocap_preint_interval *iv = &p0->iv[i];
    double Fq[9], Fv[9], Fp[9], c0[4];
    mocap_quat_conj(iv->dq, c0);
    for (int j = 0; j < 3; ++j) {
      const mocap_preint_interval *a = &pp[j]->iv[i], *b = &pm[j]->iv[i];
      double ra[4], rb[4], la[3], lb[3];
      mocap_quat_mul(c0, a->dq, ra);
      mocap_quat_mul(c0, b->dq, rb);
      mocap_quat_log(ra, la);
      mocap_quat_log(rb, lb);
      for (int r = 0; r < 3; ++r) {
        Fq[3 * r + j] = (la[r] - lb[r]) / (2.0 * JAC_FD_STEP);
        Fv[3 * r + j] = (a->dv[r] - b->dv[r]) / (2.0 * JAC_FD_STEP);
        Fp[3 * r + j] = (a->dp[r] - b->dp[r]) / (2.0 * JAC_FD_STEP);
      }
    }
    const double *J[3] = {iv->J_q, iv->J_v, iv->J_p}, *F[3] = {Fq, Fv, Fp};
    for (int m = 0; m < 3; ++m) {
      double num = 0.0, den = 0.0;
      for (int e = 0; e < 9; ++e) {
        num += (J[m][e] - F[m][e]) * (J[m][e] - F[m][e]);
        den += F[m][e] * F[m][e];
      }
      ck_assert_double_gt(den, 0.0);
      rel[m] = fmax(rel[m], sqrt(num / den));
    }
  }
  mocap_preint_destroy(&p0);
  for (int j = 0; j < 3; ++j) {
    mocap_preint_destroy(&pp[j]);
    mocap_preint_destroy(&pm[j]);
  }
  free(gyr);
  free(acc);
}

START_TEST(test_bias_jacobians) {
  const double cases[3][2] = {{120.0, 30.0}, {120.0, 10.0}, {240.0, 10.0}};
  for (int c = 0; c < 3; ++c) {
    double rel[3];
    jacobian_check(cases[c][0], cases[c][1], rel);
    printf("preint: bias Jacobians vs central differences, f_imu %.0f Hz, T = 1/%.0f s: "
           "max rel err J_q %.2e, J_v %.2e, J_p %.2e\n",
           cases[c][0], cases[c][1], rel[0], rel[1], rel[2]);
    for (int m = 0; m < 3; ++m) ck_assert_double_le(rel[m], TOL_JAC_REL);
  }
}
END_TEST

/* Max over intervals of the error of the first-order correction against
 * recomputation at b_lin + db: orientation (rad), dv (m/s), dp (m). */
static void correction_error(const double *gyr, const double *acc, size_t n,
                             const mocap_preint_options *o, const mocap_preint *p0,
                             const double db[3], double e[3], double change[3]) {
  mocap_preint_options ob = *o;
  mocap_preint *pb = NULL;
  for (int c = 0; c < 3; ++c) ob.gyro_bias[c] += db[c];
  ck_assert_int_eq(mocap_preint_compute(&ob, gyr, acc, n, &pb, NULL), MOCAP_OK);
  e[0] = e[1] = e[2] = change[0] = change[1] = change[2] = 0.0;
  for (size_t i = 0; i < p0->n_intervals; ++i) {
    double dq[4], dv[3], dp[3], d[3];
    mocap_preint_correct(&p0->iv[i], db, dq, dv, dp);
    e[0] = fmax(e[0], mocap_quat_angle_between(dq, pb->iv[i].dq));
    mocap_vec3_sub(dv, pb->iv[i].dv, d);
    e[1] = fmax(e[1], mocap_vec3_norm(d));
    mocap_vec3_sub(dp, pb->iv[i].dp, d);
    e[2] = fmax(e[2], mocap_vec3_norm(d));
    change[0] = fmax(change[0], mocap_quat_angle_between(p0->iv[i].dq, pb->iv[i].dq));
    mocap_vec3_sub(p0->iv[i].dv, pb->iv[i].dv, d);
    change[1] = fmax(change[1], mocap_vec3_norm(d));
    mocap_vec3_sub(p0->iv[i].dp, pb->iv[i].dp, d);
    change[2] = fmax(change[2], mocap_vec3_norm(d));
  }
  mocap_preint_destroy(&pb);
}

START_TEST(test_correct_second_order) {
  const double f_imu = 120.0, f_opt = 10.0, dir[3] = {1.0, -1.5, 0.8};
  size_t n = 2 * 120 + 1;
  double *gyr, *acc;
  tu_traj_samples(f_imu, n, &gyr, &acc);
  mocap_preint_options o = tu_preint_options(f_imu, f_opt);
  o.gyro_bias[0] = 0.01;
  mocap_preint *p0 = NULL;
  ck_assert_int_eq(mocap_preint_compute(&o, gyr, acc, n, &p0, NULL), MOCAP_OK);
  const double s[2] = {0.1, 0.05};
  double e[2][3], ch[2][3];
  for (int r = 0; r < 2; ++r) {
    double db[3];
    mocap_vec3_scale(dir, s[r], db);
    correction_error(gyr, acc, n, &o, p0, db, e[r], ch[r]);
    printf("preint: correct(), |db| = %.3g rad/s: residual ori %.3e rad, dv %.3e m/s, "
           "dp %.3e m (change itself %.3e rad, %.3e m/s, %.3e m)\n",
           s[r] * mocap_vec3_norm(dir), e[r][0], e[r][1], e[r][2], ch[r][0], ch[r][1],
           ch[r][2]);
  }
  printf("preint: correct() residual ratio when db halves: ori %.2f, dv %.2f, dp %.2f "
         "(4 = second order)\n",
         e[0][0] / e[1][0], e[0][1] / e[1][1], e[0][2] / e[1][2]);
  for (int m = 0; m < 3; ++m) {
    /* Second order: residual shrinks ~4x when db halves, and is small against
     * the change that the correction accounts for. */
    ck_assert_double_ge(e[0][m] / e[1][m], 3.0);
    ck_assert_double_le(e[0][m], 0.05 * ch[0][m]);
  }
  mocap_preint_destroy(&p0);
  free(gyr);
  free(acc);
}
END_TEST

START_TEST(test_static) {
  const double f_imu = 100.0, f_opt = 10.0, sg = 0.01, sa = 0.05;
  const size_t n = 51;
  double q[4], phi[3] = {0.3, -0.2, 0.5}, mg[3] = {0.0, 0.0, -G_Z}, f[3];
  mocap_quat_exp(phi, q);
  mocap_quat_rotate_inv(q, mg, f); /* f^S = R^T (0 - g) */
  double *gyr = calloc(3 * n, sizeof *gyr), *acc = malloc(3 * n * sizeof *acc);
  ck_assert_ptr_nonnull(gyr);
  ck_assert_ptr_nonnull(acc);
  for (size_t k = 0; k < n; ++k) memcpy(acc + 3 * k, f, sizeof f);
  mocap_preint_options o = tu_preint_options(f_imu, f_opt);
  o.gyro_noise_density = sg;
  o.acc_noise_density = sa;
  mocap_preint *pre = NULL;
  ck_assert_int_eq(mocap_preint_compute(&o, gyr, acc, n, &pre, NULL), MOCAP_OK);
  ck_assert_uint_eq(pre->k, 10);
  ck_assert_uint_eq(pre->n_intervals, 5);
  double worst = 0.0, worst_cov = 0.0;
  for (size_t i = 0; i < pre->n_intervals; ++i) {
    const mocap_preint_interval *iv = &pre->iv[i];
    const double *cov = pre->cov + 81 * i;
    double T = iv->dt;
    ck_assert_double_eq_tol(T, 0.1, 1e-15);
    worst = fmax(worst, fabs(iv->dq[0] - 1.0));
    for (int c = 0; c < 3; ++c) {
      worst = fmax(worst, fabs(iv->dq[c + 1]));
      worst = fmax(worst, fabs(iv->dv[c] - f[c] * T));
      worst = fmax(worst, fabs(iv->dp[c] - 0.5 * f[c] * T * T));
    }
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) {
        double want = r == c ? sg * sg * T : 0.0;
        worst_cov = fmax(worst_cov, fabs(cov[9 * r + c] - want) / (sg * sg * T));
      }
    for (int r = 0; r < 9; ++r) {
      ck_assert_double_gt(cov[9 * r + r], 0.0);
      for (int c = 0; c < 9; ++c) ck_assert_double_eq(cov[9 * r + c], cov[9 * c + r]);
    }
    /* Static: J_q = -T I, J_v = [f]x T^2/2, J_p = [f]x T^3/6 (the bias
     * error rotates the constant f linearly in time). */
    double fx[9];
    mocap_mat3_skew(f, fx);
    for (int e = 0; e < 9; ++e) {
      ck_assert_double_eq_tol(iv->J_q[e], e % 4 == 0 ? -T : 0.0, TOL_STATIC_ABS);
      ck_assert_double_eq_tol(iv->J_v[e], fx[e] * T * T / 2.0, TOL_STATIC_ABS);
      ck_assert_double_eq_tol(iv->J_p[e], fx[e] * T * T * T / 6.0, TOL_STATIC_ABS);
    }
  }
  printf("preint: static case: max |increment - exact| %.2e, max rel err of cov(dtheta) %.2e\n",
         worst, worst_cov);
  ck_assert_double_le(worst, TOL_STATIC_ABS);
  ck_assert_double_le(worst_cov, TOL_COV_REL);
  mocap_preint_destroy(&pre);

  /* Without noise densities the covariance is all zeros. */
  o.gyro_noise_density = 0.0;
  ck_assert_int_eq(mocap_preint_compute(&o, gyr, acc, n, &pre, NULL), MOCAP_OK);
  for (int e = 0; e < 81; ++e) ck_assert_double_eq(pre->cov[e], 0.0);
  /* Dropped: the intervals stay, the covariances go. */
  mocap_preint_drop_covariances(pre);
  ck_assert_ptr_null(pre->cov);
  ck_assert_ptr_nonnull(pre->iv);
  mocap_preint_drop_covariances(pre); /* twice is a no-op */
  mocap_preint_drop_covariances(NULL);
  mocap_preint_destroy(&pre);
  mocap_preint_destroy(&pre); /* NULL is a no-op */
  mocap_preint_destroy(NULL);
  free(gyr);
  free(acc);
}
END_TEST

/* A constant rate about a fixed axis gives dq = Exp((w - b) T) to rounding,
 * since the quaternion ODE is then linear with constant coefficients and RK4
 * is accurate to (wh)^5/120 per step; covered to 1e-10 here. */
START_TEST(test_constant_rate) {
  const double f_imu = 200.0, f_opt = 20.0, w[3] = {0.4, -1.0, 2.0}, b[3] = {0.1, 0.2, -0.1};
  const size_t n = 41;
  double *gyr = malloc(3 * n * sizeof *gyr), *acc = calloc(3 * n, sizeof *acc);
  ck_assert_ptr_nonnull(gyr);
  ck_assert_ptr_nonnull(acc);
  for (size_t k = 0; k < n; ++k) memcpy(gyr + 3 * k, w, sizeof w);
  mocap_preint_options o = tu_preint_options(f_imu, f_opt);
  memcpy(o.gyro_bias, b, sizeof b);
  mocap_preint *pre = NULL;
  ck_assert_int_eq(mocap_preint_compute(&o, gyr, acc, n, &pre, NULL), MOCAP_OK);
  ck_assert_uint_eq(pre->n_intervals, 4);
  for (size_t i = 0; i < pre->n_intervals; ++i) {
    double phi[3], want[4];
    for (int c = 0; c < 3; ++c) phi[c] = (w[c] - b[c]) * pre->iv[i].dt;
    mocap_quat_exp(phi, want);
    ck_assert_double_le(mocap_quat_angle_between(pre->iv[i].dq, want), 1e-10);
    /* J_q = -Jr(phi) T for a constant rate. */
    double Jr[9];
    mocap_so3_right_jacobian(phi, Jr);
    for (int e = 0; e < 9; ++e)
      ck_assert_double_eq_tol(pre->iv[i].J_q[e], -Jr[e] * pre->iv[i].dt, 1e-12);
  }
  mocap_preint_destroy(&pre);
  free(gyr);
  free(acc);
}
END_TEST

/* Gaussian numbers for the Monte Carlo test: xorshift64* and Box-Muller. */
static double mc_uniform(unsigned long long *st) {
  *st ^= *st >> 12;
  *st ^= *st << 25;
  *st ^= *st >> 27;
  return ((double)((*st * 2685821657736338717ULL) >> 11) + 0.5) / 9007199254740992.0;
}

static double mc_gauss(unsigned long long *st) {
  double u = mc_uniform(st), v = mc_uniform(st);
  return sqrt(-2.0 * log(u)) * cos(2.0 * PI * v);
}

/* The propagated covariance against the scatter of the increments when
 * white noise of the given densities (per-sample variance sigma^2 f_imu) is
 * added to the moving trajectory's samples. Case 0 makes the gyroscope noise
 * dominate, so that its effect on dv and dp through the rotated specific force
 * shows; case 1 the accelerometer noise. */
static const double MC_NOISE[2][2] = {{0.1, 0.002}, {0.001, 0.05}};

START_TEST(test_covariance_monte_carlo) {
  const double f_imu = 100.0, f_opt = 10.0, sg = MC_NOISE[_i][0], sa = MC_NOISE[_i][1];
  const size_t n = 11;
  const int runs = 3000;
  double *gyr, *acc, g[33], a[33];
  tu_traj_samples(f_imu, n, &gyr, &acc);
  mocap_preint_options o = tu_preint_options(f_imu, f_opt);
  o.gyro_noise_density = sg;
  o.acc_noise_density = sa;
  mocap_preint *p0 = NULL, *pn = NULL;
  ck_assert_int_eq(mocap_preint_compute(&o, gyr, acc, n, &p0, NULL), MOCAP_OK);
  const mocap_preint_interval *iv = &p0->iv[0];
  const double *cov0 = p0->cov;
  double S[81] = {0}, c0[4];
  mocap_quat_conj(iv->dq, c0);
  unsigned long long st = 0x9E3779B97F4A7C15ULL;
  for (int r = 0; r < runs; ++r) {
    for (size_t i = 0; i < 3 * n; ++i) {
      g[i] = gyr[i] + sg * sqrt(f_imu) * mc_gauss(&st);
      a[i] = acc[i] + sa * sqrt(f_imu) * mc_gauss(&st);
    }
    ck_assert_int_eq(mocap_preint_compute(&o, g, a, n, &pn, NULL), MOCAP_OK);
    double e[9], d[4];
    mocap_quat_mul(c0, pn->iv[0].dq, d);
    mocap_quat_log(d, e);
    for (int c = 0; c < 3; ++c) {
      e[3 + c] = pn->iv[0].dv[c] - iv->dv[c];
      e[6 + c] = pn->iv[0].dp[c] - iv->dp[c];
    }
    for (int i = 0; i < 81; ++i) S[i] += e[i / 9] * e[i % 9] / runs;
    mocap_preint_destroy(&pn);
  }
  double worst_var = 0.0, worst_corr = 0.0;
  for (int i = 0; i < 9; ++i) {
    ck_assert_double_gt(cov0[10 * i], 0.0);
    worst_var = fmax(worst_var, fabs(S[10 * i] / cov0[10 * i] - 1.0));
    for (int j = 0; j < i; ++j) {
      double ce = S[9 * i + j] / sqrt(S[10 * i] * S[10 * j]);
      double cp = cov0[9 * i + j] / sqrt(cov0[10 * i] * cov0[10 * j]);
      worst_corr = fmax(worst_corr, fabs(ce - cp));
    }
  }
  printf("preint: covariance vs Monte Carlo (%d runs, T = 0.1 s, 100 Hz, sigma_g %g, "
         "sigma_a %g): max rel err of variances %.3f, max abs err of correlations %.3f\n",
         runs, sg, sa, worst_var, worst_corr);
  ck_assert_double_le(worst_var, TOL_MC_VAR_REL);
  ck_assert_double_le(worst_corr, TOL_MC_CORR_ABS);
  mocap_preint_destroy(&p0);
  free(gyr);
  free(acc);
}
END_TEST

START_TEST(test_errors) {
  mocap_error err;
  mocap_preint *pre = (mocap_preint *)&err; /* must be reset to NULL on failure */
  size_t n = 101;
  double *gyr = calloc(3 * n, sizeof *gyr), *acc = calloc(3 * n, sizeof *acc);
  ck_assert_ptr_nonnull(gyr);
  ck_assert_ptr_nonnull(acc);

  /* Rates that do not divide. */
  mocap_error_clear(&err);
  ck_assert_uint_eq(mocap_preint_ratio(100.0, 7.0, &err), 0);
  ck_assert_int_eq(err.status, MOCAP_E_INVALID);
  ck_assert_str_eq(err.msg, "optimisation rate 7 Hz does not divide the IMU rate 100 Hz: "
                            "T = k/f_imu needs a whole k (got 14.2857)");
  ck_assert_uint_eq(mocap_preint_ratio(600.0, 10.0, &err), 60);
  ck_assert_uint_eq(mocap_preint_ratio(100.0, 100.0, NULL), 1);
  ck_assert_uint_eq(mocap_preint_ratio(100.0, 200.0, NULL), 0);
  ck_assert_uint_eq(mocap_preint_ratio(-1.0, 10.0, NULL), 0);
  ck_assert_uint_eq(mocap_preint_ratio(100.0, NAN, NULL), 0);
  /* 1/3 Hz does not survive as a double exactly, yet 100/(1/3) is whole
   * within MOCAP_PREINT_RATIO_TOL. */
  ck_assert_uint_eq(mocap_preint_ratio(100.0, 1.0 / 3.0, NULL), 300);

  mocap_preint_options o = tu_preint_options(100.0, 30.0);
  mocap_error_clear(&err);
  ck_assert_int_eq(mocap_preint_compute(&o, gyr, acc, n, &pre, &err), MOCAP_E_INVALID);
  ck_assert_ptr_null(pre);
  ck_assert_ptr_nonnull(strstr(err.msg, "optimisation rate 30 Hz does not divide the IMU rate 100 Hz"));
  printf("preint: error message: %s\n", err.msg);

  /* Too short. */
  o = tu_preint_options(100.0, 10.0);
  mocap_error_clear(&err);
  ck_assert_int_eq(mocap_preint_compute(&o, gyr, acc, 5, &pre, &err), MOCAP_E_INVALID);
  ck_assert_str_eq(err.msg, "recording too short: 5 samples, one interval needs 11");
  ck_assert_int_eq(mocap_preint_compute(&o, gyr, acc, 11, &pre, &err), MOCAP_OK);
  ck_assert_uint_eq(pre->n_intervals, 1);
  mocap_preint_destroy(&pre);
  /* Trailing samples that do not fill an interval are dropped. */
  ck_assert_int_eq(mocap_preint_compute(&o, gyr, acc, 30, &pre, &err), MOCAP_OK);
  ck_assert_uint_eq(pre->n_intervals, 2);
  mocap_preint_destroy(&pre);

  /* Non-finite data. */
  gyr[3 * 73 + 2] = NAN;
  mocap_error_clear(&err);
  ck_assert_int_eq(mocap_preint_compute(&o, gyr, acc, n, &pre, &err), MOCAP_E_INVALID);
  ck_assert_str_eq(err.msg, "sample 73: gyroscope z is NaN");
  gyr[3 * 73 + 2] = 0.0;
  acc[3 * 12 + 0] = -INFINITY;
  ck_assert_int_eq(mocap_preint_compute(&o, gyr, acc, n, &pre, &err), MOCAP_E_INVALID);
  ck_assert_str_eq(err.msg, "sample 12: accelerometer x is infinite");
  acc[3 * 12 + 0] = 0.0;

  /* Bad options. */
  struct {
    mocap_preint_options o;
    const char *field;
  } bad[6];
  for (int i = 0; i < 6; ++i) bad[i].o = tu_preint_options(100.0, 10.0);
  bad[0].o.imu_rate_hz = 0.0, bad[0].field = "imu_rate_hz";
  bad[1].o.imu_rate_hz = INFINITY, bad[1].field = "imu_rate_hz";
  bad[2].o.opt_rate_hz = -10.0, bad[2].field = "opt_rate_hz";
  bad[3].o.gyro_noise_density = -1.0, bad[3].field = "gyro_noise_density";
  bad[4].o.acc_noise_density = NAN, bad[4].field = "acc_noise_density";
  bad[5].o.gyro_bias[1] = NAN, bad[5].field = "gyro_bias[1]";
  for (int i = 0; i < 6; ++i) {
    mocap_error_clear(&err);
    ck_assert_int_eq(mocap_preint_options_validate(&bad[i].o, &err), MOCAP_E_INVALID);
    ck_assert_msg(strstr(err.msg, bad[i].field) != NULL, "message '%s' lacks '%s'", err.msg,
                  bad[i].field);
    ck_assert_int_eq(mocap_preint_compute(&bad[i].o, gyr, acc, n, &pre, NULL), MOCAP_E_INVALID);
    ck_assert_ptr_null(pre);
  }
  mocap_preint_options d = mocap_preint_options_default();
  ck_assert_int_eq(mocap_preint_options_validate(&d, &err), MOCAP_OK);
  ck_assert_int_eq(mocap_preint_options_validate(NULL, NULL), MOCAP_E_INVALID);
  ck_assert_int_eq(mocap_preint_compute(&d, NULL, acc, n, &pre, NULL), MOCAP_E_INVALID);
  ck_assert_int_eq(mocap_preint_compute(&d, gyr, acc, n, NULL, NULL), MOCAP_E_INVALID);
  free(gyr);
  free(acc);
}
END_TEST

static Suite *preint_suite(void) {
  Suite *s = suite_create("preint");
  TCase *tc = tcase_create("preint");
  tcase_set_timeout(tc, 60);
  tcase_add_test(tc, test_trajectory_signals);
  tcase_add_test(tc, test_accuracy_order);
  tcase_add_test(tc, test_bias_jacobians);
  tcase_add_test(tc, test_correct_second_order);
  tcase_add_test(tc, test_static);
  tcase_add_test(tc, test_constant_rate);
  tcase_add_loop_test(tc, test_covariance_monte_carlo, 0, 2);
  tcase_add_test(tc, test_errors);
  suite_add_tcase(s, tc);
  return s;
}

int main(void) {
  /* Line-buffered so the measured numbers survive a failing (forked) test. */
  setvbuf(stdout, NULL, _IOLBF, 0);
  return tu_run_suite(preint_suite());
}
