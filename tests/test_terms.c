/* test_terms.c: Check suite of the cost terms (mocap/terms.h): every analytic
 * Jacobian against central differences (the public mocap_check_cost) at many
 * random points, residuals at hand-built consistent points, NULL Jacobian
 * handling, non-finite input, and a small problem checked with
 * mocap_problem_check_jacobians. The hinge's values, basis and invariance
 * about its axis: test_hinge.c.
 *
 * Random points: unit quaternions uniform on SO(3), near the identity and
 * near a rotation by pi (and with w < 0), positions of a few metres,
 * velocities of a few m/s, biases of a few hundredths of rad/s; dynamics
 * intervals from mocap_preint_compute on a smooth random IMU signal or
 * hand-filled with random bias Jacobians, with a random SPD sqrt_info. */
#include <check.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "mocap/preint.h"
#include "mocap/problem.h"
#include "mocap/quat.h"
#include "mocap/terms.h"
#include "mocap/vec3.h"
#include "terms_util.h"
#include "test_util.h"

/* Random points per term for the finite-difference check (the brief asks for
 * at least 50). */
#define N_POINTS 120
/* Analytic against central-difference Jacobians: the library's named
 * tolerance (problem.h), relative error |a - n| / max(1, |a|, |n|). */
#define TOL_JAC MOCAP_CHECK_TOL

#define G_Z (-MOCAP_PREINT_GRAVITY)

/* ---- pre-integrated intervals from a smooth random signal ----------------- */

#define POOL_IMU_HZ 100.0
#define POOL_OPT_HZ 10.0
#define POOL_SAMPLES 201

static mocap_preint *pool_make(uint64_t seed) {
  rng r = {seed};
  double amp[6], fr[6], ph[6];
  for (int i = 0; i < 6; ++i) {
    amp[i] = urange(&r, 0.5, i < 3 ? 3.0 : 4.0); /* rad/s, m/s^2 */
    fr[i] = urange(&r, 0.3, 2.0);                 /* Hz */
    ph[i] = urange(&r, 0.0, 2.0 * MOCAP_PI);
  }
  double *gyr = malloc(POOL_SAMPLES * 3 * sizeof *gyr), *acc = malloc(POOL_SAMPLES * 3 * sizeof *acc);
  ck_assert_ptr_nonnull(gyr);
  ck_assert_ptr_nonnull(acc);
  for (int k = 0; k < POOL_SAMPLES; ++k) {
    double t = k / POOL_IMU_HZ;
    for (int i = 0; i < 3; ++i) {
      gyr[3 * k + i] = amp[i] * sin(2.0 * MOCAP_PI * fr[i] * t + ph[i]);
      acc[3 * k + i] = amp[3 + i] * sin(2.0 * MOCAP_PI * fr[3 + i] * t + ph[3 + i]) + (i == 2 ? -G_Z : 0.0);
    }
  }
  mocap_preint_options o = mocap_preint_options_default();
  o.imu_rate_hz = POOL_IMU_HZ;
  o.opt_rate_hz = POOL_OPT_HZ;
  o.gyro_bias[0] = 0.01;
  o.gyro_bias[1] = -0.02;
  o.gyro_bias[2] = 0.005;
  mocap_preint *p = NULL;
  mocap_error err;
  ck_assert_int_eq(mocap_preint_compute(&o, gyr, acc, POOL_SAMPLES, &p, &err), MOCAP_OK);
  ck_assert_uint_gt(p->n_intervals, 0);
  free(gyr);
  free(acc);
  return p;
}

/* ---- one term at one point ------------------------------------------------ */

#define MAX_B 8

typedef struct tcase {
  const char *name;
  mocap_cost_fn fn;
  void *user;
  int n_res, n_blocks;
  int sizes[MAX_B];
  mocap_block_type types[MAX_B];
  double vals[MAX_B][16];
  double *params[MAX_B];
  /* the term's user data lives here, so a tcase must not move once made */
  mocap_preint_interval iv;
  union {
    mocap_term_dynamics dyn;
    mocap_term_placement_pos ppos;
    mocap_term_placement_ori pori;
    mocap_term_hinge hinge;
    mocap_term_ori_prior oprior;
    mocap_term_vec_prior vprior;
    mocap_term_mean_acc macc;
    mocap_term_joint joint;
    mocap_term_rel_ori rel;
    mocap_term_magnetometer mag;
    mocap_term_acc_prior accp;
  } u;
} tcase;

static void tc_setup(tcase *c, const char *name, mocap_cost_fn fn, int n_res, int n_blocks, const int *sizes,
                     const int *is_quat) {
  memset(c->vals, 0, sizeof c->vals);
  c->name = name;
  c->fn = fn;
  c->user = &c->u;
  c->n_res = n_res;
  c->n_blocks = n_blocks;
  for (int i = 0; i < n_blocks; ++i) {
    c->sizes[i] = sizes[i];
    c->types[i] = is_quat[i] ? MOCAP_BLOCK_QUATERNION : MOCAP_BLOCK_EUCLIDEAN;
    c->params[i] = c->vals[i];
  }
}

static void gen_dynamics(rng *r, int i, const mocap_preint *pool, tcase *c) {
  static const int sz[7] = {3, 3, 4, 3, 3, 4, 3}, qt[7] = {0, 0, 1, 0, 0, 1, 0};
  tc_setup(c, "dynamics", mocap_term_dynamics_eval, 9, 7, sz, qt);
  mocap_term_dynamics *t = &c->u.dyn;
  if (i % 2 == 0) {
    c->iv = pool->iv[(size_t)(i / 2) % pool->n_intervals];
  } else {
    mocap_preint_interval *iv = &c->iv;
    memset(iv, 0, sizeof *iv);
    iv->dt = (i % 4 == 1) ? 0.1 : 1.0 / 30.0;
    double phi[3];
    rand_rotvec(r, 1, 1.0, phi);
    mocap_quat_exp(phi, iv->dq);
    nvec(r, 1.0, iv->dv, 3);
    nvec(r, 0.1, iv->dp, 3);
    nvec(r, 0.05, iv->J_q, 9);
    for (int k = 0; k < 3; ++k) iv->J_q[4 * k] -= iv->dt;
    nvec(r, 0.1, iv->J_v, 9);
    nvec(r, 0.01, iv->J_p, 9);
  }
  t->iv = &c->iv;
  nvec(r, 0.02, t->bias_lin, 3);
  rand_spd(r, 9, urange(r, 1.0, 30.0), t->sqrt_info);
  double *p0 = c->vals[0], *v0 = c->vals[1], *q0 = c->vals[2], *p1 = c->vals[3], *v1 = c->vals[4],
         *q1 = c->vals[5], *b = c->vals[6];
  nvec(r, 3.0, p0, 3);
  nvec(r, 1.5, v0, 3);
  rand_quat(r, i, q0);
  nvec(r, 0.02, b, 3);
  mocap_vec3_add(b, t->bias_lin, b);
  double db[3], dq[4], dv[3], dp[3], Rdv[3], Rdp[3], phi[3], n[3];
  mocap_vec3_sub(b, t->bias_lin, db);
  mocap_preint_correct(&c->iv, db, dq, dv, dp);
  mocap_quat_rotate(q0, dv, Rdv);
  mocap_quat_rotate(q0, dp, Rdp);
  const double T = c->iv.dt;
  double g[3] = {0.0, 0.0, G_Z};
  rand_rotvec(r, i % 5, 0.3, phi);
  mocap_quat_mul(q0, dq, q1);
  quat_perturb(q1, phi, q1);
  nvec(r, 0.1, n, 3);
  for (int k = 0; k < 3; ++k) v1[k] = v0[k] + Rdv[k] + T * g[k] + n[k];
  nvec(r, 0.05, n, 3);
  for (int k = 0; k < 3; ++k) p1[k] = p0[k] + T * v0[k] + Rdp[k] + 0.5 * T * T * g[k] + n[k];
}

static void gen_placement_pos(rng *r, int i, tcase *c) {
  static const int sz[3] = {3, 3, 4}, qt[3] = {0, 0, 1};
  tc_setup(c, "placement_pos", mocap_term_placement_pos_eval, 3, 3, sz, qt);
  mocap_term_placement_pos *t = &c->u.ppos;
  nvec(r, 0.2, t->offset, 3);
  t->sigma = urange(r, 0.005, 0.05);
  double *pS = c->vals[0], *pB = c->vals[1], *qB = c->vals[2], Rr[3], n[3];
  nvec(r, 3.0, pB, 3);
  rand_quat(r, i, qB);
  mocap_quat_rotate(qB, t->offset, Rr);
  nvec(r, 0.02, n, 3);
  for (int k = 0; k < 3; ++k) pS[k] = pB[k] + Rr[k] + n[k];
}

static void gen_placement_ori(rng *r, int i, tcase *c) {
  static const int sz[2] = {4, 4}, qt[2] = {1, 1};
  tc_setup(c, "placement_ori", mocap_term_placement_ori_eval, 3, 2, sz, qt);
  mocap_term_placement_ori *t = &c->u.pori;
  rand_quat(r, i + 2, t->q_bs);
  t->sigma = urange(r, 0.02, 0.2);
  double *qS = c->vals[0], *qB = c->vals[1], phi[3];
  rand_quat(r, i, qB);
  rand_rotvec(r, i % 5, 1.5, phi);
  mocap_quat_mul(qB, t->q_bs, qS);
  quat_perturb(qS, phi, qS);
}

static void gen_hinge(rng *r, int i, tcase *c) {
  static const int sz[2] = {4, 4}, qt[2] = {1, 1};
  tc_setup(c, "hinge", mocap_term_hinge_eval, 2, 2, sz, qt);
  double axis[3];
  if (i % 6 == 0) {
    axis[0] = axis[2] = 0.0;
    axis[1] = 1.0 + i % 3; /* a coordinate axis, not unit: init normalises */
  } else {
    nvec(r, 1.0, axis, 3);
  }
  if (i % 3 == 1) { /* the anisotropic hinge: a random long axis, its own sigma */
    double la[3];
    nvec(r, 1.0, la, 3);
    mocap_term_hinge_init_axial(&c->u.hinge, axis, la, urange(r, 0.05, 0.5), urange(r, 0.05, 1.0));
  } else {
    mocap_term_hinge_init(&c->u.hinge, axis, urange(r, 0.05, 0.5));
  }
  double *qm = c->vals[0], *qn = c->vals[1], phi[3], e[4];
  rand_quat(r, i, qm);
  if (i % 4 == 3) {
    rand_quat(r, i + 1, qn); /* far from the hinge: the residual has no Log */
  } else {
    mocap_quat_from_axis_angle(c->u.hinge.n2, urange(r, -MOCAP_PI, MOCAP_PI), e);
    mocap_quat_mul(qm, e, qn);
    rand_rotvec(r, i % 5, 0.5, phi);
    quat_perturb(qn, phi, qn);
  }
}

static void gen_ori_prior(rng *r, int i, tcase *c) {
  static const int sz[1] = {4}, qt[1] = {1};
  tc_setup(c, "ori_prior", mocap_term_ori_prior_eval, 3, 1, sz, qt);
  mocap_term_ori_prior *t = &c->u.oprior;
  rand_quat(r, i + 1, t->q0);
  rand_spd(r, 3, urange(r, 1.0, 50.0), t->sqrt_info);
  double phi[3];
  rand_rotvec(r, i % 5, 2.0, phi);
  quat_perturb(t->q0, phi, c->vals[0]);
}

static void gen_vec_prior(rng *r, int i, tcase *c) {
  int n = 1 + i % 16;
  int sz[1] = {n}, qt[1] = {0};
  tc_setup(c, "vec_prior", mocap_term_vec_prior_eval, n, 1, sz, qt);
  mocap_term_vec_prior *t = &c->u.vprior;
  t->n = n;
  for (int k = 0; k < n; ++k) {
    t->mean[k] = 2.0 * nrand(r);
    t->sigma[k] = urange(r, 0.01, 1.0);
    c->vals[0][k] = t->mean[k] + t->sigma[k] * nrand(r);
  }
}

static void gen_mean_acc(rng *r, int i, tcase *c) {
  static const int sz[4] = {3, 3, 3, 3}, qt[4] = {0, 0, 0, 0};
  tc_setup(c, "mean_acc", mocap_term_mean_acc_eval, 3, 4, sz, qt);
  mocap_term_mean_acc *t = &c->u.macc;
  t->T = i % 2 ? 0.1 : 1.0 / 30.0;
  t->alpha = urange(r, 0.01, 0.5);
  t->sigma = urange(r, 0.01, 1.0);
  nvec(r, 1.5, c->vals[0], 3);
  nvec(r, 1.5, c->vals[1], 3);
  nvec(r, 0.5, c->vals[2], 3);
  nvec(r, 0.5, c->vals[3], 3);
}

static void gen_acc_prior(rng *r, int i, tcase *c) {
  static const int sz[2] = {3, 3}, qt[2] = {0, 0};
  tc_setup(c, "acc_prior", mocap_term_acc_prior_eval, 3, 2, sz, qt);
  mocap_term_acc_prior *t = &c->u.accp;
  t->T = i % 2 ? 1.0 / 285.714 : 1.0 / 30.0;
  t->sigma = urange(r, 0.1, 5.0);
  nvec(r, 1.5, c->vals[0], 3);
  nvec(r, 1.5, c->vals[1], 3);
}

static void gen_joint(rng *r, int i, tcase *c) {
  static const int sz[4] = {3, 4, 3, 4}, qt[4] = {0, 1, 0, 1};
  tc_setup(c, "joint", mocap_term_joint_eval, 3, 4, sz, qt);
  mocap_term_joint *t = &c->u.joint;
  nvec(r, 0.3, t->r_m, 3);
  nvec(r, 0.3, t->r_n, 3);
  double *pm = c->vals[0], *qm = c->vals[1], *pn = c->vals[2], *qn = c->vals[3], a[3], b[3], n[3];
  nvec(r, 3.0, pm, 3);
  rand_quat(r, i, qm);
  rand_quat(r, i + 1, qn);
  mocap_quat_rotate(qm, t->r_m, a);
  mocap_quat_rotate(qn, t->r_n, b);
  nvec(r, 0.01, n, 3);
  for (int k = 0; k < 3; ++k) pn[k] = pm[k] + a[k] - b[k] + n[k];
}

static void gen_rel_ori(rng *r, int i, tcase *c) {
  static const int sz[2] = {4, 4}, qt[2] = {1, 1};
  tc_setup(c, "rel_ori", mocap_term_rel_ori_eval, 3, 2, sz, qt);
  mocap_term_rel_ori *t = &c->u.rel;
  rand_quat(r, i + 1, t->q_rel);
  t->sigma = urange(r, 0.05, 0.5);
  double *qm = c->vals[0], *qn = c->vals[1], phi[3];
  rand_quat(r, i, qm);
  rand_rotvec(r, i % 5, 1.5, phi);
  mocap_quat_mul(qm, t->q_rel, qn);
  quat_perturb(qn, phi, qn);
}

/* Self-calibration: the offset (r) as a block. */
static void gen_placement_pos_cal(rng *r, int i, tcase *c) {
  static const int sz[4] = {3, 3, 4, 3}, qt[4] = {0, 0, 1, 0};
  gen_placement_pos(r, i, c);
  tc_setup(c, "placement_pos_cal", mocap_term_placement_pos_cal_eval, 3, 4, sz, qt);
  nvec(r, 0.2, c->vals[3], 3);
}

/* Self-calibration: q^{BS} as a block. */
static void gen_placement_ori_cal(rng *r, int i, tcase *c) {
  static const int sz[3] = {4, 4, 4}, qt[3] = {1, 1, 1};
  tc_setup(c, "placement_ori_cal", mocap_term_placement_ori_cal_eval, 3, 3, sz, qt);
  mocap_term_placement_ori *t = &c->u.pori;
  t->sigma = urange(r, 0.02, 0.2);
  double *qS = c->vals[0], *qB = c->vals[1], *qBS = c->vals[2], phi[3];
  rand_quat(r, i, qB);
  rand_quat(r, i + 2, qBS);
  rand_rotvec(r, i % 5, 1.5, phi);
  mocap_quat_mul(qB, qBS, qS);
  quat_perturb(qS, phi, qS);
}

static void gen_magnetometer(rng *r, int i, tcase *c) {
  static const int sz[2] = {4, 3}, qt[2] = {1, 0};
  tc_setup(c, "magnetometer", mocap_term_magnetometer_eval, 3, 2, sz, qt);
  mocap_term_magnetometer *t = &c->u.mag;
  t->sigma = urange(r, 0.02, 0.3);
  rand_quat(r, i, c->vals[0]);
  nvec(r, 1.0, c->vals[1], 3);
  nvec(r, 1.0, t->m_meas, 3);
  double n = mocap_vec3_norm(t->m_meas);
  if (n > 0) mocap_vec3_scale(t->m_meas, 1.0 / n, t->m_meas);
}

enum { T_DYN, T_PPOS, T_PORI, T_HINGE, T_OPRIOR, T_VPRIOR, T_MACC, T_JOINT, T_REL, T_PPOS_CAL, T_PORI_CAL, T_MAG,
       T_ACCP, N_TERMS };

static void gen_term(int term, rng *r, int i, const mocap_preint *pool, tcase *c) {
  switch (term) {
    case T_DYN: gen_dynamics(r, i, pool, c); break;
    case T_PPOS: gen_placement_pos(r, i, c); break;
    case T_PORI: gen_placement_ori(r, i, c); break;
    case T_HINGE: gen_hinge(r, i, c); break;
    case T_OPRIOR: gen_ori_prior(r, i, c); break;
    case T_VPRIOR: gen_vec_prior(r, i, c); break;
    case T_MACC: gen_mean_acc(r, i, c); break;
    case T_JOINT: gen_joint(r, i, c); break;
    case T_PPOS_CAL: gen_placement_pos_cal(r, i, c); break;
    case T_PORI_CAL: gen_placement_ori_cal(r, i, c); break;
    case T_MAG: gen_magnetometer(r, i, c); break;
    case T_ACCP: gen_acc_prior(r, i, c); break;
    default: gen_rel_ori(r, i, c); break;
  }
}


/* ---- Jacobians against finite differences --------------------------------- */

START_TEST(test_jacobians_fd) {
  mocap_preint *pool = pool_make(0x5eed + (uint64_t)_i);
  rng r = {0x9e3779b97f4a7c15ULL ^ (uint64_t)(_i + 1)};
  tcase *c = malloc(sizeof *c);
  ck_assert_ptr_nonnull(c);
  double worst = 0.0;
  mocap_check_result wr = {0};
  int wi = -1;
  for (int i = 0; i < N_POINTS; ++i) {
    gen_term(_i, &r, i, pool, c);
    mocap_check_result res;
    ck_assert_int_eq(mocap_check_cost(c->fn, c->user, c->n_res, c->n_blocks, c->sizes, c->types, c->params, 0.0,
                                      &res),
                     MOCAP_OK);
    if (!(res.max_rel_error <= worst)) {
      worst = res.max_rel_error;
      wr = res;
      wi = i;
    }
  }
  printf("terms: %-14s worst Jacobian rel. error %.2e over %d points (point %d, block %d, row %d, col %d: "
         "analytic %.9g numeric %.9g)\n",
         c->name, worst, N_POINTS, wi, wr.worst_block, wr.worst_row, wr.worst_col, wr.analytic, wr.numeric);
  ck_assert_msg(worst <= TOL_JAC, "%s: Jacobian rel. error %g > %g", c->name, worst, TOL_JAC);
  free(c);
  mocap_preint_destroy(&pool);
}
END_TEST

/* A deliberately wrong Jacobian must be caught: the check is not vacuous. */
static int bad_pos_eval(void *user, double **params, double *res, double **jac) {
  int ok = mocap_term_placement_pos_eval(user, params, res, jac);
  if (ok && jac && jac[2]) jac[2][5] += 1e-3 * (1.0 + fabs(jac[2][5]));
  return ok;
}

START_TEST(test_checker_catches_errors) {
  rng r = {77};
  tcase *c = malloc(sizeof *c);
  ck_assert_ptr_nonnull(c);
  gen_placement_pos(&r, 2, c);
  mocap_check_result res;
  ck_assert_int_eq(mocap_check_cost(bad_pos_eval, c->user, 3, 3, c->sizes, c->types, c->params, 0.0, &res),
                   MOCAP_OK);
  ck_assert_double_gt(res.max_rel_error, 100.0 * TOL_JAC);
  ck_assert_int_eq(res.worst_block, 2);
  free(c);
}
END_TEST

/* ---- NULL jacobians and NULL jacobians[i] ---------------------------------- */

START_TEST(test_null_jacobians) {
  mocap_preint *pool = pool_make(42);
  rng r = {1234 + (uint64_t)_i};
  tcase *c = malloc(sizeof *c);
  ck_assert_ptr_nonnull(c);
  for (int i = 0; i < 10; ++i) {
    gen_term(_i, &r, i, pool, c);
    double r_full[64], r_part[64], Jf[MAX_B][64 * 16], Jp[MAX_B][64 * 16];
    double *jf[MAX_B], *jp[MAX_B], *jnull[MAX_B];
    const size_t jbytes = sizeof Jf[0];
    for (int b = 0; b < c->n_blocks; ++b) {
      jf[b] = Jf[b];
      jnull[b] = NULL;
    }
    ck_assert_int_eq(c->fn(c->user, c->params, r_full, jf), 1);
    memset(r_part, 0xff, sizeof r_part);
    ck_assert_int_eq(c->fn(c->user, c->params, r_part, NULL), 1);
    ck_assert_mem_eq(r_full, r_part, (size_t)c->n_res * sizeof(double));
    memset(r_part, 0xff, sizeof r_part);
    ck_assert_int_eq(c->fn(c->user, c->params, r_part, jnull), 1);
    ck_assert_mem_eq(r_full, r_part, (size_t)c->n_res * sizeof(double));
    for (int k = 0; k < c->n_blocks; ++k) {
      for (int b = 0; b < c->n_blocks; ++b) {
        memset(Jp[b], 0xff, jbytes);
        jp[b] = b == k ? NULL : Jp[b];
      }
      memset(r_part, 0xff, sizeof r_part);
      ck_assert_int_eq(c->fn(c->user, c->params, r_part, jp), 1);
      ck_assert_mem_eq(r_full, r_part, (size_t)c->n_res * sizeof(double));
      for (int b = 0; b < c->n_blocks; ++b)
        if (b != k) ck_assert_mem_eq(Jf[b], Jp[b], (size_t)(c->n_res * c->sizes[b]) * sizeof(double));
    }
    /* Every Jacobian entry is written (a solver reuses buffers). */
    for (int b = 0; b < c->n_blocks; ++b)
      for (int e = 0; e < c->n_res * c->sizes[b]; ++e) ck_assert(isfinite(Jf[b][e]));
  }
  free(c);
  mocap_preint_destroy(&pool);
}
END_TEST

/* ---- non-finite input is refused, never a crash --------------------------- */

START_TEST(test_nonfinite) {
  mocap_preint *pool = pool_make(43);
  rng r = {999 + (uint64_t)_i};
  tcase *c = malloc(sizeof *c);
  ck_assert_ptr_nonnull(c);
  double res[64], J[MAX_B][64 * 16], *jac[MAX_B];
  for (int b = 0; b < MAX_B; ++b) jac[b] = J[b];
  gen_term(_i, &r, 3, pool, c);
  ck_assert_int_eq(c->fn(c->user, c->params, res, jac), 1);
  for (int b = 0; b < c->n_blocks; ++b) {
    double save = c->vals[b][0];
    c->vals[b][0] = NAN;
    ck_assert_int_eq(c->fn(c->user, c->params, res, jac), 0);
    c->vals[b][0] = INFINITY;
    ck_assert_int_eq(c->fn(c->user, c->params, res, NULL), 0);
    c->vals[b][0] = save;
  }
  ck_assert_int_eq(c->fn(NULL, c->params, res, jac), 0);
  ck_assert_int_eq(c->fn(c->user, NULL, res, jac), 0);
  free(c);
  mocap_preint_destroy(&pool);
}
END_TEST

/* ---- residuals at consistent points ---------------------------------------- */

START_TEST(test_dynamics_consistent) {
  mocap_preint *pool = pool_make(7);
  rng r = {2024};
  double worst = 0.0;
  for (int i = 0; i < 40; ++i) {
    mocap_term_dynamics t;
    memset(&t, 0, sizeof t);
    t.iv = &pool->iv[(size_t)i % pool->n_intervals];
    memcpy(t.bias_lin, pool->bias_lin, sizeof t.bias_lin);
    rand_spd(&r, 9, 10.0, t.sqrt_info);
    const double T = t.iv->dt, g[3] = {0.0, 0.0, G_Z};
    double p0[3], v0[3], q0[4], p1[3], v1[3], q1[4], b[3], dq[4], dv[3], dp[3], Rdv[3], Rdp[3], db[3];
    nvec(&r, 3.0, p0, 3);
    nvec(&r, 1.5, v0, 3);
    rand_quat(&r, i, q0);
    /* Half at b = b_lin (the raw increments), half at another bias (the
     * corrected ones). */
    memcpy(b, t.bias_lin, sizeof b);
    if (i % 2) {
      nvec(&r, 0.02, db, 3);
      mocap_vec3_add(b, db, b);
    }
    mocap_vec3_sub(b, t.bias_lin, db);
    mocap_preint_correct(t.iv, db, dq, dv, dp);
    mocap_quat_mul(q0, dq, q1);
    mocap_quat_rotate(q0, dv, Rdv);
    mocap_quat_rotate(q0, dp, Rdp);
    for (int k = 0; k < 3; ++k) {
      v1[k] = v0[k] + Rdv[k] + T * g[k];
      p1[k] = p0[k] + T * v0[k] + Rdp[k] + 0.5 * T * T * g[k];
    }
    double *params[7] = {p0, v0, q0, p1, v1, q1, b}, res[9];
    ck_assert_int_eq(mocap_term_dynamics_eval(&t, params, res, NULL), 1);
    worst = fmax(worst, max_abs(res, 9));
    /* A 1 cm error in p_{t+T} must show: e_p = R_t^T [0.01, 0, 0]. */
    p1[0] += 0.01;
    double res2[9], diff[9];
    ck_assert_int_eq(mocap_term_dynamics_eval(&t, params, res2, NULL), 1);
    double dL[3] = {0.01, 0.0, 0.0}, ep[3];
    mocap_quat_rotate_inv(q0, dL, ep);
    for (int row = 0; row < 9; ++row) {
      double expect = 0.0;
      for (int k = 0; k < 3; ++k) expect += t.sqrt_info[9 * row + 6 + k] * ep[k];
      diff[row] = res2[row] - res[row] - expect;
    }
    ck_assert_double_le(max_abs(diff, 9), TOL_ZERO);
  }
  printf("terms: dynamics at consistent points: max |r| %.2e\n", worst);
  ck_assert_double_le(worst, TOL_ZERO);
  mocap_preint_destroy(&pool);
}
END_TEST

START_TEST(test_placement_values) {
  rng r = {55};
  for (int i = 0; i < 30; ++i) {
    mocap_term_placement_pos tp;
    mocap_term_placement_ori to;
    nvec(&r, 0.2, tp.offset, 3);
    tp.sigma = 0.02;
    rand_quat(&r, i + 2, to.q_bs);
    to.sigma = 0.1;
    double pS[3], pB[3], qB[4], qS[4], Rr[3], res[3], phi[3];
    nvec(&r, 3.0, pB, 3);
    rand_quat(&r, i, qB);
    mocap_quat_rotate(qB, tp.offset, Rr);
    mocap_vec3_add(pB, Rr, pS);
    double *pp[3] = {pS, pB, qB};
    ck_assert_int_eq(mocap_term_placement_pos_eval(&tp, pp, res, NULL), 1);
    ck_assert_double_le(max_abs(res, 3), TOL_ZERO);
    pS[1] += 0.01; /* 1 cm off: e = 0.01 / sigma along y */
    ck_assert_int_eq(mocap_term_placement_pos_eval(&tp, pp, res, NULL), 1);
    ck_assert_double_eq_tol(res[1], 0.01 / tp.sigma, TOL_VALUE);
    ck_assert_double_le(fabs(res[0]) + fabs(res[2]), TOL_VALUE);

    mocap_quat_mul(qB, to.q_bs, qS);
    double *po[2] = {qS, qB};
    ck_assert_int_eq(mocap_term_placement_ori_eval(&to, po, res, NULL), 1);
    ck_assert_double_le(max_abs(res, 3), TOL_ZERO);
    rand_rotvec(&r, 1, 1.0, phi);
    quat_perturb(qS, phi, qS); /* e = phi / sigma exactly */
    ck_assert_int_eq(mocap_term_placement_ori_eval(&to, po, res, NULL), 1);
    for (int k = 0; k < 3; ++k) ck_assert_double_eq_tol(res[k], phi[k] / to.sigma, TOL_VALUE);
  }
  mocap_term_placement_pos bad = {{0, 0, 0}, 0.0};
  double x[3] = {0, 0, 0}, q[4] = {1, 0, 0, 0}, res[3];
  double *pp[3] = {x, x, q};
  ck_assert_int_eq(mocap_term_placement_pos_eval(&bad, pp, res, NULL), 0); /* sigma 0 */
}
END_TEST


START_TEST(test_joint_fk) {
  rng r = {4711};
  for (int i = 0; i < 50; ++i) {
    mocap_term_joint t;
    nvec(&r, 0.3, t.r_m, 3);
    nvec(&r, 0.3, t.r_n, 3);
    double pm[3], qm[4], pn[3], qn[4], a[3], b[3], res[3];
    nvec(&r, 3.0, pm, 3);
    rand_quat(&r, i, qm);
    rand_quat(&r, i + 1, qn);
    /* Forward kinematics: the joint centre from the parent, then the child
     * origin from the joint centre. */
    mocap_quat_rotate(qm, t.r_m, a);
    mocap_quat_rotate(qn, t.r_n, b);
    for (int k = 0; k < 3; ++k) pn[k] = pm[k] + a[k] - b[k];
    double *pp[4] = {pm, qm, pn, qn};
    ck_assert_int_eq(mocap_term_joint_eval(&t, pp, res, NULL), 1);
    ck_assert_double_le(max_abs(res, 3), TOL_ZERO);
    pn[2] -= 0.05; /* the child 5 cm lower: c = +5 cm in z */
    ck_assert_int_eq(mocap_term_joint_eval(&t, pp, res, NULL), 1);
    ck_assert_double_eq_tol(res[2], 0.05, TOL_VALUE);
    ck_assert_double_le(fabs(res[0]) + fabs(res[1]), TOL_VALUE);
  }
}
END_TEST

START_TEST(test_prior_values) {
  rng r = {1001};
  for (int i = 0; i < 30; ++i) {
    /* ori_prior: q = q0 (x) Exp(phi) gives e = S phi. */
    mocap_term_ori_prior op;
    rand_quat(&r, i, op.q0);
    rand_spd(&r, 3, 5.0, op.sqrt_info);
    double q[4], phi[3], res[16], Sphi[3];
    rand_rotvec(&r, i % 3, 2.0, phi);
    quat_perturb(op.q0, phi, q);
    double *pq[1] = {q};
    ck_assert_int_eq(mocap_term_ori_prior_eval(&op, pq, res, NULL), 1);
    mocap_mat3_mulv(op.sqrt_info, phi, Sphi);
    for (int k = 0; k < 3; ++k) ck_assert_double_eq_tol(res[k], Sphi[k], TOL_VALUE);

    /* rel_ori: q_n = q_m (x) q_rel gives 0; (x) Exp(phi) gives phi / sigma. */
    mocap_term_rel_ori ro;
    rand_quat(&r, i + 1, ro.q_rel);
    ro.sigma = 0.3;
    double qm[4], qn[4];
    rand_quat(&r, i, qm);
    mocap_quat_mul(qm, ro.q_rel, qn);
    double *pr[2] = {qm, qn};
    ck_assert_int_eq(mocap_term_rel_ori_eval(&ro, pr, res, NULL), 1);
    ck_assert_double_le(max_abs(res, 3), TOL_ZERO);
    quat_perturb(qn, phi, qn);
    ck_assert_int_eq(mocap_term_rel_ori_eval(&ro, pr, res, NULL), 1);
    for (int k = 0; k < 3; ++k) ck_assert_double_eq_tol(res[k], phi[k] / ro.sigma, TOL_VALUE);

    /* vec_prior: (x - mean) / sigma, entry by entry. */
    mocap_term_vec_prior vp;
    vp.n = 1 + i % 16;
    double x[16];
    for (int k = 0; k < vp.n; ++k) {
      vp.mean[k] = nrand(&r);
      vp.sigma[k] = urange(&r, 0.1, 2.0);
      x[k] = vp.mean[k] + (k + 1) * vp.sigma[k];
    }
    double *pv[1] = {x};
    ck_assert_int_eq(mocap_term_vec_prior_eval(&vp, pv, res, NULL), 1);
    for (int k = 0; k < vp.n; ++k) ck_assert_double_eq_tol(res[k], k + 1.0, TOL_VALUE);

    /* mean_acc: m_{t+T} = (1 - alpha) m_t + alpha a_t gives 0. */
    mocap_term_mean_acc ma = {0.1, 0.2, 0.5};
    double v0[3], v1[3], m0[3], m1[3];
    nvec(&r, 1.5, v0, 3);
    nvec(&r, 1.5, v1, 3);
    nvec(&r, 0.5, m0, 3);
    for (int k = 0; k < 3; ++k) m1[k] = (1.0 - ma.alpha) * m0[k] + ma.alpha * (v1[k] - v0[k]) / ma.T;
    double *pm[4] = {v0, v1, m0, m1};
    ck_assert_int_eq(mocap_term_mean_acc_eval(&ma, pm, res, NULL), 1);
    ck_assert_double_le(max_abs(res, 3), TOL_ZERO);
    m1[0] += 0.1;
    ck_assert_int_eq(mocap_term_mean_acc_eval(&ma, pm, res, NULL), 1);
    ck_assert_double_eq_tol(res[0], 0.1 / ma.sigma, TOL_VALUE);

    /* acc_prior: equal velocities give 0; a change dv over T gives dv / (T sigma). */
    mocap_term_acc_prior ap = {0.02, 2.0};
    double *pa[2] = {v0, v0};
    ck_assert_int_eq(mocap_term_acc_prior_eval(&ap, pa, res, NULL), 1);
    ck_assert_double_le(max_abs(res, 3), TOL_ZERO);
    pa[1] = v1;
    ck_assert_int_eq(mocap_term_acc_prior_eval(&ap, pa, res, NULL), 1);
    for (int k = 0; k < 3; ++k) ck_assert_double_eq_tol(res[k], (v1[k] - v0[k]) / (ap.T * ap.sigma), TOL_VALUE);
  }
  /* Bad settings are refused. */
  mocap_term_vec_prior vp = {0};
  double x[16] = {0}, res[16];
  double *pv[1] = {x};
  ck_assert_int_eq(mocap_term_vec_prior_eval(&vp, pv, res, NULL), 0); /* n = 0 */
  vp.n = 17;
  ck_assert_int_eq(mocap_term_vec_prior_eval(&vp, pv, res, NULL), 0);
  vp.n = 2;
  vp.sigma[0] = 1.0; /* sigma[1] = 0 */
  ck_assert_int_eq(mocap_term_vec_prior_eval(&vp, pv, res, NULL), 0);
  mocap_term_mean_acc ma = {0.0, 0.2, 0.5};
  double *pm[4] = {x, x, x, x};
  ck_assert_int_eq(mocap_term_mean_acc_eval(&ma, pm, res, NULL), 0); /* T = 0 */
  mocap_term_acc_prior ap = {0.02, 0.0};
  ck_assert_int_eq(mocap_term_acc_prior_eval(&ap, pm, res, NULL), 0); /* sigma = 0 */
  ap.sigma = 1.0, ap.T = -1.0;
  ck_assert_int_eq(mocap_term_acc_prior_eval(&ap, pm, res, NULL), 0); /* T < 0 */
}
END_TEST

/* ---- a tiny problem of every term ------------------------------------------ */

START_TEST(test_problem_check) {
  mocap_preint *pool = pool_make(99);
  rng r = {2718};
  /* One sensor over two steps on segment B (thigh), a child segment C
   * (shank) joined to B by a knee hinge, and the mean-acceleration states. */
  double p[2][3], v[2][3], q[2][4], b[3], pB[2][3], qB[2][4], pC[3], qC[4], m[2][3];
  mocap_term_dynamics dyn;
  memset(&dyn, 0, sizeof dyn);
  dyn.iv = &pool->iv[0];
  memcpy(dyn.bias_lin, pool->bias_lin, sizeof dyn.bias_lin);
  rand_spd(&r, 9, 10.0, dyn.sqrt_info);
  mocap_term_placement_pos ppos = {{0.02, -0.05, 0.2}, 0.01};
  mocap_term_placement_ori pori = {{0.0, 0.0, 0.0, 0.0}, 0.05};
  rand_quat(&r, 2, pori.q_bs);
  mocap_term_hinge hinge;
  double knee_axis[3] = {0.0, 1.0, 0.0};
  mocap_term_hinge_init(&hinge, knee_axis, 0.1);
  mocap_term_ori_prior oprior;
  mocap_term_vec_prior pprior = {3, {0, 0, 0}, {0.01, 0.01, 0.01}};
  mocap_term_vec_prior bprior = {3, {0, 0, 0}, {0.05, 0.05, 0.05}};
  mocap_term_vec_prior mprior = {3, {0, 0, 0}, {0.5, 0.5, 0.5}};
  mocap_term_mean_acc macc = {dyn.iv->dt, 0.1, 0.3};
  mocap_term_joint joint = {{0.0, 0.0, -0.45}, {0.0, 0.0, 0.0}};
  mocap_term_rel_ori rel = {{1, 0, 0, 0}, 0.5};
  for (int k = 0; k < 2; ++k) {
    nvec(&r, 1.0, p[k], 3);
    nvec(&r, 1.0, v[k], 3);
    rand_quat(&r, 2 + k, q[k]);
    nvec(&r, 1.0, pB[k], 3);
    rand_quat(&r, 3 + k, qB[k]);
    nvec(&r, 0.3, m[k], 3);
  }
  nvec(&r, 0.02, b, 3);
  nvec(&r, 1.0, pC, 3);
  rand_quat(&r, 4, qC);
  memcpy(oprior.q0, q[0], sizeof oprior.q0);
  double phi[3] = {0.1, -0.2, 0.05};
  quat_perturb(oprior.q0, phi, oprior.q0);
  rand_spd(&r, 3, 3.0, oprior.sqrt_info);

  mocap_problem *pr = NULL;
  ck_assert_int_eq(mocap_problem_create(&pr), MOCAP_OK);
  int ip[2], iv[2], iq[2], ipB[2], iqB[2], im[2];
  for (int k = 0; k < 2; ++k) {
    ip[k] = mocap_problem_add_block(pr, p[k], 3, MOCAP_BLOCK_EUCLIDEAN, k);
    iv[k] = mocap_problem_add_block(pr, v[k], 3, MOCAP_BLOCK_EUCLIDEAN, k);
    iq[k] = mocap_problem_add_block(pr, q[k], 4, MOCAP_BLOCK_QUATERNION, k);
    ipB[k] = mocap_problem_add_block(pr, pB[k], 3, MOCAP_BLOCK_EUCLIDEAN, k);
    iqB[k] = mocap_problem_add_block(pr, qB[k], 4, MOCAP_BLOCK_QUATERNION, k);
    im[k] = mocap_problem_add_block(pr, m[k], 3, MOCAP_BLOCK_EUCLIDEAN, k);
  }
  int ib = mocap_problem_add_block(pr, b, 3, MOCAP_BLOCK_EUCLIDEAN, MOCAP_STAGE_NONE);
  int ipC = mocap_problem_add_block(pr, pC, 3, MOCAP_BLOCK_EUCLIDEAN, 0);
  int iqC = mocap_problem_add_block(pr, qC, 4, MOCAP_BLOCK_QUATERNION, 0);
  ck_assert_int_eq(mocap_problem_num_blocks(pr), 15);

  const int bd[7] = {ip[0], iv[0], iq[0], ip[1], iv[1], iq[1], ib};
  ck_assert_int_ge(mocap_problem_add_residual(pr, mocap_term_dynamics_eval, &dyn, 9, 7, bd, NULL), 0);
  for (int k = 0; k < 2; ++k) {
    const int bp[3] = {ip[k], ipB[k], iqB[k]}, bo[2] = {iq[k], iqB[k]};
    ck_assert_int_ge(mocap_problem_add_residual(pr, mocap_term_placement_pos_eval, &ppos, 3, 3, bp, NULL), 0);
    ck_assert_int_ge(mocap_problem_add_residual(pr, mocap_term_placement_ori_eval, &pori, 3, 2, bo, NULL), 0);
    ck_assert_int_ge(mocap_problem_add_residual(pr, mocap_term_vec_prior_eval, &mprior, 3, 1, &im[k], NULL), 0);
  }
  const int bh[2] = {iqB[0], iqC}, bm[4] = {iv[0], iv[1], im[0], im[1]};
  const int bj[4] = {ipB[0], iqB[0], ipC, iqC};
  mocap_loss huber = {MOCAP_LOSS_HUBER, 1.0};
  ck_assert_int_ge(mocap_problem_add_residual(pr, mocap_term_hinge_eval, &hinge, 2, 2, bh, &huber), 0);
  ck_assert_int_ge(mocap_problem_add_residual(pr, mocap_term_rel_ori_eval, &rel, 3, 2, bh, NULL), 0);
  ck_assert_int_ge(mocap_problem_add_residual(pr, mocap_term_ori_prior_eval, &oprior, 3, 1, &iq[0], NULL), 0);
  ck_assert_int_ge(mocap_problem_add_residual(pr, mocap_term_vec_prior_eval, &pprior, 3, 1, &ip[0], NULL), 0);
  ck_assert_int_ge(mocap_problem_add_residual(pr, mocap_term_vec_prior_eval, &bprior, 3, 1, &ib, NULL), 0);
  ck_assert_int_ge(mocap_problem_add_residual(pr, mocap_term_mean_acc_eval, &macc, 3, 4, bm, NULL), 0);
  /* The acceleration prior with the Cauchy loss the single-sensor study used. */
  mocap_term_acc_prior accp = {dyn.iv->dt, 2.0};
  mocap_loss cauchy = {MOCAP_LOSS_CAUCHY, 1.0};
  ck_assert_int_ge(mocap_problem_add_residual(pr, mocap_term_acc_prior_eval, &accp, 3, 2, iv, &cauchy), 0);
  ck_assert_int_ge(mocap_problem_add_constraint(pr, mocap_term_joint_eval, &joint, 3, 4, bj), 0);
  ck_assert_int_eq(mocap_problem_num_residual_blocks(pr), 14);
  ck_assert_uint_eq(mocap_problem_num_residuals(pr), 9 + 2 * (3 + 3 + 3) + 2 + 3 + 3 + 3 + 3 + 3 + 3);
  ck_assert_uint_eq(mocap_problem_num_constraints(pr), 3);

  double cost = -1.0, viol = -1.0;
  ck_assert_int_eq(mocap_problem_evaluate(pr, &cost, &viol), MOCAP_OK);
  ck_assert(isfinite(cost) && cost > 0.0);
  ck_assert(isfinite(viol) && viol > 0.0);

  mocap_check_result res;
  int worst = -2;
  ck_assert_int_eq(mocap_problem_check_jacobians(pr, 0.0, &res, &worst), MOCAP_OK);
  printf("terms: problem of all terms: worst Jacobian rel. error %.2e (term %d)\n", res.max_rel_error, worst);
  ck_assert_double_le(res.max_rel_error, TOL_JAC);
  ck_assert_int_ge(worst, 0);
  mocap_problem_destroy(&pr);
  ck_assert_ptr_null(pr);
  mocap_preint_destroy(&pool);
}
END_TEST

static Suite *terms_suite(void) {
  Suite *s = suite_create("terms");
  TCase *tc = tcase_create("terms");
  tcase_set_timeout(tc, 60);
  tcase_add_loop_test(tc, test_jacobians_fd, 0, N_TERMS);
  tcase_add_test(tc, test_checker_catches_errors);
  tcase_add_loop_test(tc, test_null_jacobians, 0, N_TERMS);
  tcase_add_loop_test(tc, test_nonfinite, 0, N_TERMS);
  tcase_add_test(tc, test_dynamics_consistent);
  tcase_add_test(tc, test_placement_values);
  tcase_add_test(tc, test_joint_fk);
  tcase_add_test(tc, test_prior_values);
  tcase_add_test(tc, test_problem_check);
  suite_add_tcase(s, tc);
  return s;
}

int main(void) {
  /* Line-buffered so the measured numbers survive a failing (forked) test. */
  setvbuf(stdout, NULL, _IOLBF, 0);
  return tu_run_suite(terms_suite());
}
