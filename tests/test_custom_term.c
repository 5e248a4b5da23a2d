/* test_custom_term.c: a researcher's own cost terms and constraints through
 * the PUBLIC API only (<mocap/mocap.h>, no internal header): Jacobians checked
 * with mocap_check_cost, problems solved with mocap_gn_solve, with and
 * without stages, and a robust (Huber) loss rejecting an outlier. The code of
 * docs/custom_terms.md is the first of these. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <mocap/mocap.h>

#include "test_util.h"

/* Named tolerances. */
#define TOL_JACOBIAN MOCAP_CHECK_TOL /* relative, the checker's own */
#define TOL_WRONG_JACOBIAN 1e-3      /* a deliberately wrong Jacobian is at least this far off */
#define TOL_EXACT 1e-9               /* closed-form parts of a solution (m) */
#define TOL_NOISELESS 1e-7           /* rad / m: noiseless data, the truth is the optimum */
#define TOL_NOISY 5e-3               /* rad / m: 1 mm noise on 60 points */
#define TOL_BACKENDS 1e-8            /* RICCATI vs CHOLMOD on the same problem */
#define TOL_HUBER 2e-3               /* circle with one gross outlier under Huber */

/* ---- a tiny reproducible random stream (not the library's) ---- */
static uint64_t rng = 12345;
static double urand(void) { /* (0, 1) */
  rng = rng * 6364136223846793005ULL + 1442695040888963407ULL;
  return ((double)(rng >> 11) + 0.5) / 9007199254740992.0;
}
static double nrand(void) { return sqrt(-2.0 * log(urand())) * cos(2.0 * MOCAP_PI * urand()); }

/* ---- term 1: a rigid transform maps a model point onto an observed one ----
 * Blocks: q (4, quaternion [w,x,y,z], q^{WM}: model frame to world), t (3, m).
 * Residual (3): r = (R(q) a + t - b) / sigma, a in the model frame, b in W.
 * Jacobians: with the right perturbation q (x) Exp(d),
 *   dr/dd = -R(q) [a]x / sigma (tangent, lifted to 3x4 ambient),
 *   dr/dt = I / sigma. */
typedef struct {
  double a[3], b[3], sigma;
  int wrong; /* 1: return a wrong Jacobian (the checker must catch it) */
} point_term;

static int point_cost(void *user, double **params, double *res, double **jac) {
  const point_term *pt = user;
  const double *q = params[0], *t = params[1];
  double Ra[3];
  mocap_quat_rotate(q, pt->a, Ra);
  for (int i = 0; i < 3; ++i) res[i] = (Ra[i] + t[i] - pt->b[i]) / pt->sigma;
  if (!jac) return 1;
  if (jac[0]) {
    /* Tangent Jacobian -R [a]x / sigma, then lifted to the 4 ambient columns. */
    double R[9], Jt[9];
    mocap_quat_to_rotmat(q, R);
    const double *a = pt->a;
    double ax[9] = {0, -a[2], a[1], a[2], 0, -a[0], -a[1], a[0], 0};
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) {
        double s = 0;
        for (int k = 0; k < 3; ++k) s += R[3 * i + k] * ax[3 * k + j];
        Jt[3 * i + j] = -s / pt->sigma;
      }
    if (pt->wrong) Jt[0] += 0.1 / pt->sigma;
    mocap_quat_lift_jacobian(q, Jt, 3, jac[0]);
  }
  if (jac[1]) {
    memset(jac[1], 0, 9 * sizeof(double));
    for (int i = 0; i < 3; ++i) jac[1][4 * i] = 1.0 / pt->sigma;
  }
  return 1;
}

/* ---- constraint: one coordinate of a vector block is fixed ----
 * Blocks: t (3). c = t[axis] - value (1 row, m). */
typedef struct {
  int axis;
  double value;
} fix_term;

static int fix_cost(void *user, double **params, double *res, double **jac) {
  const fix_term *f = user;
  res[0] = params[0][f->axis] - f->value;
  if (jac && jac[0]) {
    memset(jac[0], 0, 3 * sizeof(double));
    jac[0][f->axis] = 1.0;
  }
  return 1;
}

/* ---- constraint: a direction block equals a rotated model axis ----
 * Blocks: q (4), s (3). c = s - R(q) e (3 rows); dc/dd = R(q) [e]x, dc/ds = I. */
typedef struct {
  double e[3];
} dir_term;

static int dir_cost(void *user, double **params, double *res, double **jac) {
  const dir_term *d = user;
  const double *q = params[0], *s = params[1];
  double Re[3];
  mocap_quat_rotate(q, d->e, Re);
  for (int i = 0; i < 3; ++i) res[i] = s[i] - Re[i];
  if (!jac) return 1;
  if (jac[0]) {
    double R[9], Jt[9];
    mocap_quat_to_rotmat(q, R);
    const double *e = d->e;
    double ex[9] = {0, -e[2], e[1], e[2], 0, -e[0], -e[1], e[0], 0};
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) {
        double v = 0;
        for (int k = 0; k < 3; ++k) v += R[3 * i + k] * ex[3 * k + j];
        Jt[3 * i + j] = v;
      }
    mocap_quat_lift_jacobian(q, Jt, 3, jac[0]);
  }
  if (jac[1]) {
    memset(jac[1], 0, 9 * sizeof(double));
    for (int i = 0; i < 3; ++i) jac[1][4 * i] = 1.0;
  }
  return 1;
}

/* ---- term: smooth translation between two stages ----
 * Blocks: p_t (3), p_{t+1} (3). r = (p_{t+1} - p_t - d) / sigma. */
typedef struct {
  double d[3], sigma;
} step_term;

static int step_cost(void *user, double **params, double *res, double **jac) {
  const step_term *st = user;
  for (int i = 0; i < 3; ++i) res[i] = (params[1][i] - params[0][i] - st->d[i]) / st->sigma;
  if (!jac) return 1;
  for (int b = 0; b < 2; ++b)
    if (jac[b]) {
      memset(jac[b], 0, 9 * sizeof(double));
      for (int i = 0; i < 3; ++i) jac[b][4 * i] = (b ? 1.0 : -1.0) / st->sigma;
    }
  return 1;
}

/* ---- term: a 2-D point on a circle ----
 * Blocks: c (2, centre, m), r (1, radius, m). Residual (1):
 * e = (|x - c| - r) / sigma; de/dc = -(x - c)^T / (|x - c| sigma), de/dr = -1/sigma. */
typedef struct {
  double x[2], sigma;
} circle_term;

static int circle_cost(void *user, double **params, double *res, double **jac) {
  const circle_term *ct = user;
  const double *c = params[0];
  double dx = ct->x[0] - c[0], dy = ct->x[1] - c[1], n = hypot(dx, dy);
  if (!(n > 0)) return 0; /* the centre on the point: undefined */
  res[0] = (n - params[1][0]) / ct->sigma;
  if (jac && jac[0]) {
    jac[0][0] = -dx / (n * ct->sigma);
    jac[0][1] = -dy / (n * ct->sigma);
  }
  if (jac && jac[1]) jac[1][0] = -1.0 / ct->sigma;
  return 1;
}

/* ---- the rotation fit ---------------------------------------------------- */
#define N_POINTS 60

typedef struct {
  point_term pts[N_POINTS];
  fix_term fix;
  double q_true[4], t_true[3];
  double bbar[3]; /* mean of the observed points */
} fit_data;

/* Model points centred on their mean (so the optimal t is the mean of b
 * minus nothing, whatever R is), observed after a known transform plus
 * noise of `noise` m. */
static void make_fit(fit_data *d, double noise) {
  double axis[3] = {0.3, -0.5, 0.81};
  double n = sqrt(axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]);
  for (int i = 0; i < 3; ++i) axis[i] /= n;
  mocap_quat_from_axis_angle(axis, 1.1, d->q_true);
  d->t_true[0] = 0.4, d->t_true[1] = -1.2, d->t_true[2] = 2.0;
  double mean[3] = {0, 0, 0};
  for (int k = 0; k < N_POINTS; ++k)
    for (int i = 0; i < 3; ++i) {
      d->pts[k].a[i] = (i == 2 ? 0.3 : 1.0) * nrand();
      mean[i] += d->pts[k].a[i] / N_POINTS;
    }
  memset(d->bbar, 0, sizeof d->bbar);
  for (int k = 0; k < N_POINTS; ++k) {
    for (int i = 0; i < 3; ++i) d->pts[k].a[i] -= mean[i];
    double Ra[3];
    mocap_quat_rotate(d->q_true, d->pts[k].a, Ra);
    for (int i = 0; i < 3; ++i) {
      d->pts[k].b[i] = Ra[i] + d->t_true[i] + noise * nrand();
      d->bbar[i] += d->pts[k].b[i] / N_POINTS;
    }
    d->pts[k].sigma = noise > 0 ? noise : 1e-3;
    d->pts[k].wrong = 0;
  }
  /* The constraint fixes t_z off the data's preference, so it matters: the
   * optimum then has t_xy = mean(b)_xy and t_z = the fixed value, R unchanged
   * (the cost separates because sum a = 0). */
  d->fix.axis = 2;
  d->fix.value = 2.05;
}

START_TEST(test_check_custom_jacobians) {
  fit_data d;
  make_fit(&d, 1e-3);
  double q[4], t[3] = {0.1, 0.2, -0.3}, phi[3] = {0.4, -0.2, 0.9};
  mocap_quat_exp(phi, q);
  double *params[2] = {q, t};
  int sizes[2] = {4, 3};
  mocap_block_type types[2] = {MOCAP_BLOCK_QUATERNION, MOCAP_BLOCK_EUCLIDEAN};
  mocap_check_result r;
  for (int k = 0; k < 5; ++k) {
    ck_assert_int_eq(mocap_check_cost(point_cost, &d.pts[k], 3, 2, sizes, types, params, 0.0, &r), MOCAP_OK);
    ck_assert_msg(r.max_rel_error <= TOL_JACOBIAN, "point term %d: rel error %g", k, r.max_rel_error);
  }
  /* The checker catches a wrong Jacobian, and says where. */
  d.pts[0].wrong = 1;
  ck_assert_int_eq(mocap_check_cost(point_cost, &d.pts[0], 3, 2, sizes, types, params, 0.0, &r), MOCAP_OK);
  ck_assert_msg(r.max_rel_error > TOL_WRONG_JACOBIAN, "wrong Jacobian not caught: %g", r.max_rel_error);
  ck_assert_int_eq(r.worst_block, 0);
  ck_assert_int_eq(r.worst_row, 0);
  ck_assert_int_eq(r.worst_col, 0);
  /* The constraints and the other terms. */
  double s[3] = {0.3, 0.1, -0.2};
  double *pq[2] = {q, s};
  dir_term dt = {{1, 0, 0}};
  ck_assert_int_eq(mocap_check_cost(dir_cost, &dt, 3, 2, sizes, types, pq, 0.0, &r), MOCAP_OK);
  ck_assert_msg(r.max_rel_error <= TOL_JACOBIAN, "direction constraint: %g", r.max_rel_error);
  int s3[1] = {3};
  mocap_block_type e1[1] = {MOCAP_BLOCK_EUCLIDEAN};
  double *pt[1] = {t};
  ck_assert_int_eq(mocap_check_cost(fix_cost, &d.fix, 1, 1, s3, e1, pt, 0.0, &r), MOCAP_OK);
  ck_assert_msg(r.max_rel_error <= TOL_JACOBIAN, "fix constraint: %g", r.max_rel_error);
  double c[2] = {0.1, -0.2}, rad[1] = {0.9};
  double *pc[2] = {c, rad};
  int sc[2] = {2, 1};
  mocap_block_type ee[2] = {MOCAP_BLOCK_EUCLIDEAN, MOCAP_BLOCK_EUCLIDEAN};
  circle_term ct = {{1.3, 0.4}, 0.01};
  ck_assert_int_eq(mocap_check_cost(circle_cost, &ct, 1, 2, sc, ee, pc, 0.0, &r), MOCAP_OK);
  ck_assert_msg(r.max_rel_error <= TOL_JACOBIAN, "circle term: %g", r.max_rel_error);
  /* A failing callback is reported, not crashed on. */
  c[0] = ct.x[0], c[1] = ct.x[1];
  ck_assert_int_eq(mocap_check_cost(circle_cost, &ct, 1, 2, sc, ee, pc, 0.0, &r), MOCAP_E_INVALID);
}
END_TEST

/* Builds and solves the rotation fit without stages: AUTO must pick CHOLMOD. */
START_TEST(test_fit_unstaged) {
  fit_data d;
  make_fit(&d, 1e-3);
  double q[4], t[3] = {0, 0, 0}, phi[3] = {0.5, 0.3, -0.4};
  /* Start 0.7 rad away from the truth. */
  mocap_quat_plus(d.q_true, phi, q);
  mocap_problem *p = NULL;
  ck_assert_int_eq(mocap_problem_create(&p), MOCAP_OK);
  int bq = mocap_problem_add_block(p, q, 4, MOCAP_BLOCK_QUATERNION, MOCAP_STAGE_NONE);
  int bt = mocap_problem_add_block(p, t, 3, MOCAP_BLOCK_EUCLIDEAN, MOCAP_STAGE_NONE);
  ck_assert_int_ge(bq, 0);
  ck_assert_int_ge(bt, 0);
  int blocks[2] = {bq, bt};
  for (int k = 0; k < N_POINTS; ++k) ck_assert_int_ge(mocap_problem_add_residual(p, point_cost, &d.pts[k], 3, 2, blocks, NULL), 0);
  ck_assert_int_ge(mocap_problem_add_constraint(p, fix_cost, &d.fix, 1, 1, &bt), 0);
  ck_assert_uint_eq(mocap_problem_num_variables(p), 6);
  ck_assert_uint_eq(mocap_problem_num_residuals(p), 3 * N_POINTS);
  ck_assert_uint_eq(mocap_problem_num_constraints(p), 1);
  /* The problem-level checker agrees with the per-term one. */
  mocap_check_result cr;
  int worst = -1;
  ck_assert_int_eq(mocap_problem_check_jacobians(p, 0.0, &cr, &worst), MOCAP_OK);
  ck_assert_msg(cr.max_rel_error <= TOL_JACOBIAN, "problem check: %g at term %d", cr.max_rel_error, worst);

  mocap_gn_options opt = mocap_gn_options_default();
  opt.linear_solver = MOCAP_GN_AUTO;
  mocap_gn_summary sum;
  mocap_error err;
  mocap_error_clear(&err);
  int st = mocap_gn_solve(p, &opt, &sum, &err);
  ck_assert_msg(st == MOCAP_OK && sum.converged, "gn: %s (%s; %s after %d iterations, violation %g)", mocap_status_string(st), err.msg, sum.message, sum.iterations, sum.max_violation);
  ck_assert_int_eq(sum.linear_solver, MOCAP_GN_CHOLMOD);
  ck_assert_double_lt(sum.final_cost, sum.initial_cost);
  ck_assert_double_le(sum.max_violation, opt.constraint_tol);
  /* The closed-form part: t_xy is the mean of b, t_z the fixed value. */
  ck_assert_double_eq_tol(t[0], d.bbar[0], TOL_EXACT);
  ck_assert_double_eq_tol(t[1], d.bbar[1], TOL_EXACT);
  ck_assert_double_eq_tol(t[2], d.fix.value, TOL_EXACT);
  /* The rotation is the truth up to the noise. */
  double ang = mocap_quat_angle_between(q, d.q_true);
  ck_assert_msg(ang < TOL_NOISY, "rotation %g rad from the truth", ang);
  ck_assert_double_eq_tol(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3], 1.0, 1e-12);
  mocap_problem_destroy(&p);
  ck_assert_ptr_null(p);
}
END_TEST

/* ---- the staged chain: per stage t a pose (q_t, p_t) observed through
 * three model points, a direction s_t = R(q_t) e_x tied by a constraint
 * (local to the stage), and a smoothness term between p_t and p_{t+1}
 * (coupling adjacent stages). Noiseless: the truth is the optimum. */
#define N_STAGES 25
#define N_STAGE_POINTS 3

typedef struct {
  double q[N_STAGES][4], p[N_STAGES][3], s[N_STAGES][3];
  double q_true[N_STAGES][4], p_true[N_STAGES][3];
  point_term pts[N_STAGES][N_STAGE_POINTS];
  dir_term dir;
  step_term step[N_STAGES];
} chain_data;

static void make_chain(chain_data *c) {
  static const double model[N_STAGE_POINTS][3] = {{0.5, 0, 0}, {0, 0.4, 0}, {0, 0, 0.3}};
  c->dir.e[0] = 1, c->dir.e[1] = 0, c->dir.e[2] = 0;
  for (int t = 0; t < N_STAGES; ++t) {
    double phi[3] = {0.2 * sin(0.3 * t), 0.1 * t, 0.3 * cos(0.2 * t)};
    mocap_quat_exp(phi, c->q_true[t]);
    c->p_true[t][0] = 0.1 * t, c->p_true[t][1] = sin(0.25 * t), c->p_true[t][2] = 0.02 * t * t;
    for (int k = 0; k < N_STAGE_POINTS; ++k) {
      point_term *pt = &c->pts[t][k];
      memcpy(pt->a, model[k], sizeof pt->a);
      double Ra[3];
      mocap_quat_rotate(c->q_true[t], pt->a, Ra);
      for (int i = 0; i < 3; ++i) pt->b[i] = Ra[i] + c->p_true[t][i];
      pt->sigma = 0.01;
      pt->wrong = 0;
    }
    /* Initial point: 0.3 rad and 0.2 m off, direction zero (infeasible). */
    double d[3] = {0.3 * nrand(), 0.3 * nrand(), 0.3 * nrand()};
    mocap_quat_plus(c->q_true[t], d, c->q[t]);
    for (int i = 0; i < 3; ++i) c->p[t][i] = c->p_true[t][i] + 0.2 * nrand();
    memset(c->s[t], 0, sizeof c->s[t]);
  }
  for (int t = 0; t + 1 < N_STAGES; ++t) {
    for (int i = 0; i < 3; ++i) c->step[t].d[i] = c->p_true[t + 1][i] - c->p_true[t][i];
    c->step[t].sigma = 0.05;
  }
}

static mocap_problem *build_chain(chain_data *c) {
  mocap_problem *p = NULL;
  ck_assert_int_eq(mocap_problem_create(&p), MOCAP_OK);
  int bq[N_STAGES], bp[N_STAGES], bs[N_STAGES];
  for (int t = 0; t < N_STAGES; ++t) {
    bq[t] = mocap_problem_add_block(p, c->q[t], 4, MOCAP_BLOCK_QUATERNION, t);
    bp[t] = mocap_problem_add_block(p, c->p[t], 3, MOCAP_BLOCK_EUCLIDEAN, t);
    bs[t] = mocap_problem_add_block(p, c->s[t], 3, MOCAP_BLOCK_EUCLIDEAN, t);
    ck_assert(bq[t] >= 0 && bp[t] >= 0 && bs[t] >= 0);
  }
  for (int t = 0; t < N_STAGES; ++t) {
    int b2[2] = {bq[t], bp[t]};
    for (int k = 0; k < N_STAGE_POINTS; ++k)
      ck_assert_int_ge(mocap_problem_add_residual(p, point_cost, &c->pts[t][k], 3, 2, b2, NULL), 0);
    int bd[2] = {bq[t], bs[t]};
    ck_assert_int_ge(mocap_problem_add_constraint(p, dir_cost, &c->dir, 3, 2, bd), 0);
    if (t + 1 < N_STAGES) {
      int bst[2] = {bp[t], bp[t + 1]};
      ck_assert_int_ge(mocap_problem_add_residual(p, step_cost, &c->step[t], 3, 2, bst, NULL), 0);
    }
  }
  return p;
}

START_TEST(test_chain_staged) {
  static chain_data a, b;
  make_chain(&a);
  memcpy(&b, &a, sizeof a);
  mocap_problem *pa = build_chain(&a), *pb = build_chain(&b);
  mocap_check_result cr;
  int worst = -1;
  ck_assert_int_eq(mocap_problem_check_jacobians(pa, 0.0, &cr, &worst), MOCAP_OK);
  ck_assert_msg(cr.max_rel_error <= TOL_JACOBIAN, "chain check: %g at term %d", cr.max_rel_error, worst);

  mocap_gn_options opt = mocap_gn_options_default();
  mocap_gn_summary sa, sb;
  mocap_error err;
  mocap_error_clear(&err);
  opt.linear_solver = MOCAP_GN_AUTO;
  int st = mocap_gn_solve(pa, &opt, &sa, &err);
  ck_assert_msg(st == MOCAP_OK && sa.converged, "gn auto: %s (%s)", mocap_status_string(st), err.msg);
  ck_assert_int_eq(sa.linear_solver, MOCAP_GN_RICCATI);
  opt.linear_solver = MOCAP_GN_CHOLMOD;
  st = mocap_gn_solve(pb, &opt, &sb, &err);
  ck_assert_msg(st == MOCAP_OK && sb.converged, "gn cholmod: %s (%s)", mocap_status_string(st), err.msg);
  ck_assert_int_eq(sb.linear_solver, MOCAP_GN_CHOLMOD);

  double max_ang = 0, max_pos = 0, max_dir = 0, max_diff = 0;
  for (int t = 0; t < N_STAGES; ++t) {
    max_ang = fmax(max_ang, mocap_quat_angle_between(a.q[t], a.q_true[t]));
    double Re[3];
    mocap_quat_rotate(a.q_true[t], a.dir.e, Re);
    for (int i = 0; i < 3; ++i) {
      max_pos = fmax(max_pos, fabs(a.p[t][i] - a.p_true[t][i]));
      max_dir = fmax(max_dir, fabs(a.s[t][i] - Re[i]));
      max_diff = fmax(max_diff, fabs(a.p[t][i] - b.p[t][i]));
      max_diff = fmax(max_diff, fabs(a.s[t][i] - b.s[t][i]));
    }
    max_diff = fmax(max_diff, mocap_quat_angle_between(a.q[t], b.q[t]));
  }
  ck_assert_msg(max_ang < TOL_NOISELESS, "orientation off by %g rad", max_ang);
  ck_assert_msg(max_pos < TOL_NOISELESS, "position off by %g m", max_pos);
  ck_assert_msg(max_dir < TOL_NOISELESS, "direction off by %g", max_dir);
  ck_assert_msg(max_diff < TOL_BACKENDS, "RICCATI and CHOLMOD differ by %g", max_diff);
  ck_assert_double_le(sa.max_violation, opt.constraint_tol);
  ck_assert_double_lt(sa.final_cost, 1e-10);
  mocap_problem_destroy(&pa);
  mocap_problem_destroy(&pb);
}
END_TEST

/* ---- robust loss: a circle through 40 exact points and one gross outlier */
#define N_CIRCLE 40

static void solve_circle(const mocap_loss *loss, double centre[2], double *radius) {
  static circle_term pts[N_CIRCLE + 1];
  for (int k = 0; k < N_CIRCLE; ++k) {
    double a = 2.0 * MOCAP_PI * k / N_CIRCLE;
    pts[k].x[0] = 1.0 + 2.0 * cos(a);
    pts[k].x[1] = -0.5 + 2.0 * sin(a);
    pts[k].sigma = 0.01;
  }
  pts[N_CIRCLE].x[0] = 7.0, pts[N_CIRCLE].x[1] = 4.0; /* far outside */
  pts[N_CIRCLE].sigma = 0.01;
  centre[0] = 0.6, centre[1] = 0.0;
  *radius = 1.5;
  mocap_problem *p = NULL;
  ck_assert_int_eq(mocap_problem_create(&p), MOCAP_OK);
  int bc = mocap_problem_add_block(p, centre, 2, MOCAP_BLOCK_EUCLIDEAN, MOCAP_STAGE_NONE);
  int br = mocap_problem_add_block(p, radius, 1, MOCAP_BLOCK_EUCLIDEAN, MOCAP_STAGE_NONE);
  int b2[2] = {bc, br};
  for (int k = 0; k <= N_CIRCLE; ++k) ck_assert_int_ge(mocap_problem_add_residual(p, circle_cost, &pts[k], 1, 2, b2, loss), 0);
  mocap_gn_options opt = mocap_gn_options_default();
  mocap_gn_summary sum;
  mocap_error err;
  mocap_error_clear(&err);
  int st = mocap_gn_solve(p, &opt, &sum, &err);
  ck_assert_msg(st == MOCAP_OK && sum.converged, "gn: %s (%s; %s after %d iterations, violation %g)", mocap_status_string(st), err.msg, sum.message, sum.iterations, sum.max_violation);
  mocap_problem_destroy(&p);
}

START_TEST(test_huber_rejects_outlier) {
  double c_ls[2], r_ls, c_h[2], r_h;
  solve_circle(NULL, c_ls, &r_ls);
  /* Huber with scale 1: residuals beyond one sigma count linearly. */
  mocap_loss huber = {MOCAP_LOSS_HUBER, 1.0};
  solve_circle(&huber, c_h, &r_h);
  double err_ls = fmax(hypot(c_ls[0] - 1.0, c_ls[1] + 0.5), fabs(r_ls - 2.0));
  double err_h = fmax(hypot(c_h[0] - 1.0, c_h[1] + 0.5), fabs(r_h - 2.0));
  ck_assert_msg(err_h < TOL_HUBER, "Huber fit off by %g", err_h);
  /* Plain least squares is dragged by the outlier: the loss matters. */
  ck_assert_msg(err_ls > 10.0 * TOL_HUBER, "least squares only %g off: the outlier has no effect?", err_ls);
}
END_TEST

int main(void) {
  Suite *s = suite_create("custom_term");
  TCase *tc = tcase_create("custom_term");
  tcase_set_timeout(tc, 60);
  tcase_add_test(tc, test_check_custom_jacobians);
  tcase_add_test(tc, test_fit_unstaged);
  tcase_add_test(tc, test_chain_staged);
  tcase_add_test(tc, test_huber_rejects_outlier);
  suite_add_tcase(s, tc);
  return tu_run_suite(s);
}
