/* dynamics.c: the IMU dynamics cost term of Kok, Hol & Schoen (2014), eq.
 * (6a)-(6c), on pre-integrated increments (preint.h), with its analytic
 * Jacobian. Touches nothing but its arguments. */
#include <math.h>
#include <string.h>

#include "mocap/quat.h"
#include "mocap/terms.h"
#include "mocap/vec3.h"

static int all_finite(const double *x, int n) {
  for (int i = 0; i < n; ++i)
    if (!isfinite(x[i])) return 0;
  return 1;
}

/* Writes the 3x3 block M into rows r0.. of a 9 x 3 matrix J. */
static void put3(double *J, int r0, const double M[9], double scale) {
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) J[3 * (r0 + i) + j] = scale * M[3 * i + j];
}

/* out (9 x 3) = S (9x9) Ju (9 x 3); then lifted to 9 x 4 for a quaternion
 * block, or copied for a Euclidean one. */
static void weigh_store(const double S[81], const double Ju[27], const double *q, double *out) {
  double Jw[27];
  for (int i = 0; i < 9; ++i)
    for (int j = 0; j < 3; ++j) {
      double s = 0.0;
      for (int k = 0; k < 9; ++k) s += S[9 * i + k] * Ju[3 * k + j];
      Jw[3 * i + j] = s;
    }
  if (q)
    mocap_quat_lift_jacobian(q, Jw, 9, out);
  else
    memcpy(out, Jw, sizeof Jw);
}

/* Dynamics, eq. (6a)-(6c), one sensor, one interval [t, t+T].
 *
 * Blocks (params): 0 p_t (3, m, L)   1 v_t (3, m/s, L)   2 q_t = q^{LS}_t (4)
 *                  3 p_{t+T} (3)     4 v_{t+T} (3)        5 q_{t+T} (4)
 *                  6 b (3, gyroscope bias, rad/s, sensor frame)
 * Residuals: r = S [e_q; e_v; e_p] (9), S = sqrt_info (9x9 row-major), with
 * every error expressed in the sensor frame S_t at the start of the interval:
 *   e_q = Log( dq(b)^c (x) q_t^c (x) q_{t+T} )                      rad
 *   e_v = R_t^T (v_{t+T} - v_t - T g^L) - dv(b)                     m/s
 *   e_p = R_t^T (p_{t+T} - p_t - T v_t - T^2/2 g^L) - dp(b)         m
 * g^L = [0, 0, -MOCAP_PREINT_GRAVITY], dq(b) = dq (x) Exp(J_q db),
 * dv(b) = dv + J_v db, dp(b) = dp + J_p db, db = b - b_lin (preint.h).
 *
 * Jacobians (right perturbation q -> q (x) Exp(d), Exp(-d) y ~ y + [y]x d;
 * Jr^{-1} = Jr^{-1}(e_q), E = dq(b)^c q_t^c q_{t+T}):
 *   e_q: q_{t+T}: Jr^{-1};  q_t: -Jr^{-1} R_{t+T}^T R_t;
 *        b: -Jr^{-1} R(E)^T Jr(J_q db) J_q   (exact in the correction)
 *   e_v: v_t: -R_t^T;  v_{t+T}: R_t^T;  q_t: [R_t^T (v_{t+T} - v_t - T g)]x;
 *        b: -J_v
 *   e_p: p_t: -R_t^T;  v_t: -T R_t^T;  p_{t+T}: R_t^T;
 *        q_t: [R_t^T (p_{t+T} - p_t - T v_t - T^2/2 g)]x;  b: -J_p
 * then every row is multiplied by S. Returns 0 for non-finite input or
 * output. */
int mocap_term_dynamics_eval(void *user, double **params, double *residuals, double **jacobians) {
  const mocap_term_dynamics *t = (const mocap_term_dynamics *)user;
  static const int sizes[7] = {3, 3, 4, 3, 3, 4, 3};
  if (!t || !t->iv || !params || !residuals) return 0;
  for (int i = 0; i < 7; ++i)
    if (!params[i] || !all_finite(params[i], sizes[i])) return 0;
  const double *p0 = params[0], *v0 = params[1], *q0 = params[2];
  const double *p1 = params[3], *v1 = params[4], *q1 = params[5], *b = params[6];
  const mocap_preint_interval *iv = t->iv;
  const double T = iv->dt;
  const double g[3] = {0.0, 0.0, -MOCAP_PREINT_GRAVITY};

  double db[3], dqb[4], dvb[3], dpb[3];
  mocap_vec3_sub(b, t->bias_lin, db);
  mocap_preint_correct(iv, db, dqb, dvb, dpb);

  double R0[9], R1[9];
  mocap_quat_to_rotmat(q0, R0);
  mocap_quat_to_rotmat(q1, R1);

  /* E = dq(b)^c (x) q_t^c (x) q_{t+T} */
  double dqc[4], q0c[4], E[4];
  mocap_quat_conj(dqb, dqc);
  mocap_quat_conj(q0, q0c);
  mocap_quat_mul(dqc, q0c, E);
  mocap_quat_mul(E, q1, E);

  double e[9], av[3], ap[3], yv[3], yp[3];
  mocap_quat_log(E, e);
  for (int i = 0; i < 3; ++i) {
    av[i] = v1[i] - v0[i] - T * g[i];
    ap[i] = p1[i] - p0[i] - T * v0[i] - 0.5 * T * T * g[i];
  }
  mocap_mat3_tmulv(R0, av, yv);
  mocap_mat3_tmulv(R0, ap, yp);
  for (int i = 0; i < 3; ++i) {
    e[3 + i] = yv[i] - dvb[i];
    e[6 + i] = yp[i] - dpb[i];
  }
  for (int i = 0; i < 9; ++i) {
    double s = 0.0;
    for (int k = 0; k < 9; ++k) s += t->sqrt_info[9 * i + k] * e[k];
    residuals[i] = s;
  }
  if (!all_finite(residuals, 9)) return 0;
  if (!jacobians) return 1;

  double Jri[9], R0T[9], M[9], Ju[27];
  mocap_so3_right_jacobian_inv(e, Jri);
  mocap_mat3_transpose(R0, R0T);

  if (jacobians[0]) { /* p_t */
    memset(Ju, 0, sizeof Ju);
    put3(Ju, 6, R0T, -1.0);
    weigh_store(t->sqrt_info, Ju, NULL, jacobians[0]);
  }
  if (jacobians[1]) { /* v_t */
    memset(Ju, 0, sizeof Ju);
    put3(Ju, 3, R0T, -1.0);
    put3(Ju, 6, R0T, -T);
    weigh_store(t->sqrt_info, Ju, NULL, jacobians[1]);
  }
  if (jacobians[2]) { /* q_t */
    double R10[9];
    mocap_mat3_tmul(R1, R0, R10); /* R_{t+T}^T R_t */
    mocap_mat3_mul(Jri, R10, M);
    put3(Ju, 0, M, -1.0);
    mocap_mat3_skew(yv, M);
    put3(Ju, 3, M, 1.0);
    mocap_mat3_skew(yp, M);
    put3(Ju, 6, M, 1.0);
    weigh_store(t->sqrt_info, Ju, q0, jacobians[2]);
  }
  if (jacobians[3]) { /* p_{t+T} */
    memset(Ju, 0, sizeof Ju);
    put3(Ju, 6, R0T, 1.0);
    weigh_store(t->sqrt_info, Ju, NULL, jacobians[3]);
  }
  if (jacobians[4]) { /* v_{t+T} */
    memset(Ju, 0, sizeof Ju);
    put3(Ju, 3, R0T, 1.0);
    weigh_store(t->sqrt_info, Ju, NULL, jacobians[4]);
  }
  if (jacobians[5]) { /* q_{t+T} */
    memset(Ju, 0, sizeof Ju);
    put3(Ju, 0, Jri, 1.0);
    weigh_store(t->sqrt_info, Ju, q1, jacobians[5]);
  }
  if (jacobians[6]) { /* b */
    double phi[3], Jr[9], RE[9], A[9];
    mocap_mat3_mulv(iv->J_q, db, phi);
    mocap_so3_right_jacobian(phi, Jr);
    mocap_quat_to_rotmat(E, RE);
    mocap_mat3_mul(Jr, iv->J_q, A);   /* Jr(J_q db) J_q */
    mocap_mat3_tmul(RE, A, M);        /* R(E)^T ... */
    mocap_mat3_mul(Jri, M, A);        /* Jr^{-1}(e_q) ... */
    put3(Ju, 0, A, -1.0);
    put3(Ju, 3, iv->J_v, -1.0);
    put3(Ju, 6, iv->J_p, -1.0);
    weigh_store(t->sqrt_info, Ju, NULL, jacobians[6]);
  }
  return 1;
}
