/* test_ceres.c: the Ceres bridge (ceres_bridge.h) through the public API: a
 * custom-term problem solved by gn and by ceres-al/ceres-penalty to the same
 * answer, the quaternion manifold's consistency, option validation without
 * aborts, and a short simulated walk on which ceres-al agrees with gn. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <mocap/mocap.h>

#include "test_util.h"

/* Named tolerances. */
#define TOL_SAME_ANSWER 1e-6     /* rad / m: gn and ceres-al on the custom problem */
#define TOL_COST_REL 1e-6        /* relative final-cost difference gn vs ceres-al */
#define TOL_PENALTY_M 1e-3       /* ceres-penalty's violation: 5 cm pull x stiffness 4e5 / weight 1e8 ~ 2e-4 m */
#define TOL_MANIFOLD 1e-12       /* closed-form identities of the manifold */
#define TOL_MANIFOLD_FD 1e-7     /* PlusJacobian vs central differences of Plus */
#define TOL_WALK_DEG 0.1         /* joint angles gn vs ceres-al on the simulated walk */
#define TOL_WALK_GAP_M 1e-8      /* ceres-al's joint gaps on the walk */

static uint64_t rng = 987654321;
static double urand(void) {
  rng = rng * 6364136223846793005ULL + 1442695040888963407ULL;
  return ((double)(rng >> 11) + 0.5) / 9007199254740992.0;
}
static double srand1(void) { return 2.0 * urand() - 1.0; }

/* ---- a custom term: a rigid transform maps model point a onto observed b ----
 * Blocks: q (4, q^{WM} [w,x,y,z]), t (3, m). r = (R(q) a + t - b) / sigma (3).
 * Tangent Jacobian (right perturbation): dr/dd = -R(q) [a]x / sigma, lifted to
 * the 4 ambient columns; dr/dt = I / sigma. */
typedef struct {
  double a[3], b[3], sigma;
} point_term;

static int point_cost(void *user, double **params, double *res, double **jac) {
  const point_term *pt = user;
  const double *q = params[0], *t = params[1];
  double Ra[3];
  mocap_quat_rotate(q, pt->a, Ra);
  for (int i = 0; i < 3; ++i) res[i] = (Ra[i] + t[i] - pt->b[i]) / pt->sigma;
  if (!jac) return 1;
  if (jac[0]) {
    double R[9], Jt[9];
    mocap_quat_to_rotmat(q, R);
    const double *a = pt->a;
    const double ax[9] = {0, -a[2], a[1], a[2], 0, -a[0], -a[1], a[0], 0};
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) {
        double s = 0;
        for (int k = 0; k < 3; ++k) s += R[3 * i + k] * ax[3 * k + j];
        Jt[3 * i + j] = -s / pt->sigma;
      }
    mocap_quat_lift_jacobian(q, Jt, 3, jac[0]);
  }
  if (jac[1]) {
    memset(jac[1], 0, 9 * sizeof(double));
    for (int i = 0; i < 3; ++i) jac[1][4 * i] = 1.0 / pt->sigma;
  }
  return 1;
}

/* Constraint: t . n = d (1 row, m): the origin of M lies on a plane. */
typedef struct {
  double n[3], d;
} plane_con;

static int plane_cost(void *user, double **params, double *res, double **jac) {
  const plane_con *pc = user;
  const double *t = params[0];
  res[0] = pc->n[0] * t[0] + pc->n[1] * t[1] + pc->n[2] * t[2] - pc->d;
  if (jac && jac[0])
    for (int i = 0; i < 3; ++i) jac[0][i] = pc->n[i];
  return 1;
}

#define N_POINTS 40

typedef struct {
  point_term pts[N_POINTS];
  plane_con plane;
  double q[4], t[3];
  mocap_problem *p;
} custom_problem;

/* Noisy observations of a known transform; the constraint is not satisfied
 * by the unconstrained optimum, so it is active. One point is an outlier
 * handled by a Huber loss (on both solvers). */
static void custom_build(custom_problem *cp) {
  rng = 987654321;
  const double axis[3] = {0.3, -0.5, 0.8};
  double qt[4], tt[3] = {0.4, -0.2, 1.1};
  double an = sqrt(axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]), ax[3];
  for (int i = 0; i < 3; ++i) ax[i] = axis[i] / an;
  mocap_quat_from_axis_angle(ax, 0.7, qt);
  for (int k = 0; k < N_POINTS; ++k) {
    point_term *pt = &cp->pts[k];
    double Ra[3];
    for (int i = 0; i < 3; ++i) pt->a[i] = srand1();
    mocap_quat_rotate(qt, pt->a, Ra);
    for (int i = 0; i < 3; ++i) pt->b[i] = Ra[i] + tt[i] + 0.01 * srand1();
    pt->sigma = 0.01;
  }
  cp->pts[7].b[0] += 0.5; /* the outlier */
  cp->plane.n[0] = 0.0;
  cp->plane.n[1] = 0.6;
  cp->plane.n[2] = 0.8;
  cp->plane.d = 0.6 * tt[1] + 0.8 * tt[2] + 0.05; /* 5 cm off the truth */
  mocap_quat_identity(cp->q);
  cp->t[0] = cp->t[1] = cp->t[2] = 0;
  cp->p = NULL;
  ck_assert_int_eq(mocap_problem_create(&cp->p), MOCAP_OK);
  int bq = mocap_problem_add_block(cp->p, cp->q, 4, MOCAP_BLOCK_QUATERNION, MOCAP_STAGE_NONE);
  int bt = mocap_problem_add_block(cp->p, cp->t, 3, MOCAP_BLOCK_EUCLIDEAN, MOCAP_STAGE_NONE);
  ck_assert_int_ge(bq, 0);
  ck_assert_int_ge(bt, 0);
  const int blocks[2] = {bq, bt};
  const mocap_loss huber = {MOCAP_LOSS_HUBER, 3.0};
  for (int k = 0; k < N_POINTS; ++k)
    ck_assert_int_ge(mocap_problem_add_residual(cp->p, point_cost, &cp->pts[k], 3, 2, blocks, &huber), 0);
  ck_assert_int_ge(mocap_problem_add_constraint(cp->p, plane_cost, &cp->plane, 1, 1, &bt), 0);
}

START_TEST(test_custom_gn_vs_ceres) {
  custom_problem *g = calloc(1, sizeof *g), *a = calloc(1, sizeof *a), *pen = calloc(1, sizeof *pen);
  custom_build(g);
  custom_build(a);
  custom_build(pen);
  mocap_error err;
  mocap_error_clear(&err);
  /* gn to full accuracy (its defaults stop at a 1e-4 step, fine for motion
   * capture but not for comparing two solvers at 1e-6). */
  mocap_gn_options go = mocap_gn_options_default();
  go.step_tol = 1e-12;
  go.rel_cost_tol = 0;
  go.function_tol = 0;
  go.rotation_step_tol = 0;
  mocap_gn_summary gs;
  ck_assert_msg(mocap_gn_solve(g->p, &go, &gs, &err) == MOCAP_OK, "gn: %s", err.msg);

  mocap_ceres_options co = mocap_ceres_options_default();
  mocap_ceres_summary cs;
  ck_assert_msg(mocap_ceres_solve(a->p, &co, &cs, &err) == MOCAP_OK, "ceres-al: %s", err.msg);
  fprintf(stderr, "custom: gn cost %.12g (%d it, %s), ceres-al %.12g (%d outer, %d it, %s), angle %.3g\n", gs.final_cost,
          gs.iterations, gs.message, cs.final_cost, cs.outer_iterations, cs.iterations, cs.message,
          mocap_quat_angle_between(g->q, a->q));
  ck_assert(cs.converged);
  ck_assert_int_ge(cs.outer_iterations, 1);
  ck_assert_int_ge(cs.iterations, cs.outer_iterations);
  ck_assert_double_le(cs.max_violation, co.constraint_tol);
  ck_assert_double_ge(cs.final_penalty, co.al_initial_penalty);
  ck_assert_double_lt(cs.final_cost, cs.initial_cost);
  ck_assert(cs.message[0] != '\0');
  ck_assert_double_le(mocap_quat_angle_between(g->q, a->q), TOL_SAME_ANSWER);
  for (int i = 0; i < 3; ++i) ck_assert_double_le(fabs(g->t[i] - a->t[i]), TOL_SAME_ANSWER);
  ck_assert_double_le(fabs(cs.final_cost - gs.final_cost), TOL_COST_REL * gs.final_cost);

  co.constraints = MOCAP_CERES_PENALTY;
  ck_assert_msg(mocap_ceres_solve(pen->p, &co, &cs, &err) == MOCAP_OK, "ceres-penalty: %s", err.msg);
  ck_assert_int_eq(cs.outer_iterations, 1);
  ck_assert_double_eq(cs.final_penalty, MOCAP_CERES_DEFAULT_PENALTY_WEIGHT);
  ck_assert_double_le(cs.max_violation, TOL_PENALTY_M);
  ck_assert_double_gt(cs.max_violation, 0.0); /* a penalty is never exactly feasible here */
  ck_assert_double_le(mocap_quat_angle_between(g->q, pen->q), 1e-3);

  mocap_problem_destroy(&g->p);
  mocap_problem_destroy(&a->p);
  mocap_problem_destroy(&pen->p);
  free(g);
  free(a);
  free(pen);
}
END_TEST

/* The per-iteration callback is called and can stop the solve. */
static int stop_after_two(void *user, const mocap_ceres_iteration *it) {
  int *calls = user;
  ++*calls;
  return it->iteration >= 2;
}

START_TEST(test_callback_stops) {
  custom_problem *cp = calloc(1, sizeof *cp);
  custom_build(cp);
  mocap_ceres_options co = mocap_ceres_options_default();
  int calls = 0;
  co.callback = stop_after_two;
  co.callback_user = &calls;
  mocap_ceres_summary cs;
  mocap_error err;
  mocap_error_clear(&err);
  int st = mocap_ceres_solve(cp->p, &co, &cs, &err);
  ck_assert_int_eq(st, MOCAP_NOT_CONVERGED);
  ck_assert_int_eq(cs.outer_iterations, 1);
  ck_assert_int_eq(calls, 3); /* iterations 0, 1, 2 */
  mocap_problem_destroy(&cp->p);
  free(cp);
}
END_TEST

START_TEST(test_manifold) {
  rng = 42;
  for (int trial = 0; trial < 50; ++trial) {
    double q[4] = {srand1(), srand1(), srand1(), srand1()}, d[3] = {0.5 * srand1(), 0.5 * srand1(), 0.5 * srand1()};
    mocap_quat_normalize(q);
    double y[4], y_ref[4], back[3], P[12], P_ref[12], M[12];
    ck_assert(mocap_ceres_manifold_plus(q, d, y));
    mocap_quat_plus(q, d, y_ref);
    for (int i = 0; i < 4; ++i) ck_assert_double_le(fabs(y[i] - y_ref[i]), TOL_MANIFOLD);
    ck_assert(mocap_ceres_manifold_minus(y, q, back));
    for (int i = 0; i < 3; ++i) ck_assert_double_le(fabs(back[i] - d[i]), 1e-10);
    ck_assert(mocap_ceres_manifold_plus_jacobian(q, P));
    mocap_quat_plus_jacobian(q, P_ref);
    for (int i = 0; i < 12; ++i) ck_assert_double_le(fabs(P[i] - P_ref[i]), TOL_MANIFOLD);
    /* PlusJacobian is the derivative of Plus at delta = 0. */
    const double h = 1e-6;
    for (int j = 0; j < 3; ++j) {
      double dp[3] = {0, 0, 0}, dm[3] = {0, 0, 0}, qp[4], qm[4];
      dp[j] = h;
      dm[j] = -h;
      mocap_ceres_manifold_plus(q, dp, qp);
      mocap_ceres_manifold_plus(q, dm, qm);
      for (int i = 0; i < 4; ++i) ck_assert_double_le(fabs((qp[i] - qm[i]) / (2 * h) - P[3 * i + j]), TOL_MANIFOLD_FD);
    }
    /* MinusJacobian * PlusJacobian = I (Ceres's requirement). */
    ck_assert(mocap_ceres_manifold_minus_jacobian(q, M));
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) {
        double s = 0;
        for (int k = 0; k < 4; ++k) s += M[4 * i + k] * P[3 * k + j];
        ck_assert_double_le(fabs(s - (i == j ? 1.0 : 0.0)), TOL_MANIFOLD);
      }
  }
}
END_TEST

START_TEST(test_options_validation) {
  mocap_error err;
  mocap_ceres_options o = mocap_ceres_options_default();
  mocap_error_clear(&err);
  ck_assert_msg(mocap_ceres_options_validate(&o, &err) == MOCAP_OK, "%s", err.msg);

  o.threads = 0;
  ck_assert_int_eq(mocap_ceres_options_validate(&o, &err), MOCAP_E_INVALID);
  ck_assert_msg(strstr(err.msg, "threads") != NULL, "%s", err.msg);

  o = mocap_ceres_options_default();
  o.function_tol = -1e-6;
  ck_assert_int_eq(mocap_ceres_options_validate(&o, &err), MOCAP_E_INVALID);
  ck_assert_msg(strstr(err.msg, "function_tol") != NULL, "%s", err.msg);

  o = mocap_ceres_options_default();
  o.max_iterations = 0;
  ck_assert_int_eq(mocap_ceres_options_validate(&o, &err), MOCAP_E_INVALID);
  ck_assert_msg(strstr(err.msg, "max_iterations") != NULL, "%s", err.msg);

  /* Apple's Accelerate is never built into Ceres on Linux. */
  o = mocap_ceres_options_default();
  o.sparse_library = MOCAP_CERES_ACCELERATE_SPARSE;
  ck_assert_int_eq(mocap_ceres_options_validate(&o, &err), MOCAP_E_INVALID);
  ck_assert_msg(strstr(err.msg, "built without") != NULL, "%s", err.msg);

  /* A solve with bad options fails cleanly and leaves the values alone. */
  custom_problem *cp = calloc(1, sizeof *cp);
  custom_build(cp);
  mocap_ceres_summary cs;
  o = mocap_ceres_options_default();
  o.gradient_tol = -1;
  ck_assert_int_eq(mocap_ceres_solve(cp->p, &o, &cs, &err), MOCAP_E_INVALID);
  ck_assert_int_eq(cs.status, MOCAP_E_INVALID);
  ck_assert_msg(strstr(err.msg, "gradient_tol") != NULL, "%s", err.msg);
  ck_assert_double_eq(cp->q[0], 1.0);
  ck_assert_double_eq(cp->t[0], 0.0);
  ck_assert_int_eq(mocap_ceres_solve(NULL, NULL, &cs, &err), MOCAP_E_INVALID);
  mocap_problem_destroy(&cp->p);
  free(cp);
}
END_TEST

/* ---- a short simulated walk: ceres-al agrees with gn ---- */

START_TEST(test_walk_gn_vs_ceres_al) {
  char *path = tu_src("models/lower_body.json");
  mocap_body *body = NULL;
  mocap_error err;
  mocap_error_clear(&err);
  ck_assert_msg(mocap_body_load(path, &body, &err) == MOCAP_OK, "%s", err.msg);
  free(path);
  mocap_sim_options so = mocap_sim_options_default();
  so.motion = MOCAP_SIM_WALK;
  so.duration_s = 3.0;
  so.imu_rate_hz = 60.0;
  so.noise = MOCAP_SIM_NOISE_MTW;
  so.seed = 11;
  mocap_sim_result *res = NULL;
  ck_assert_msg(mocap_sim_run(body, &so, &res, &err) == MOCAP_OK, "%s", err.msg);
  mocap_estimator_options eo = mocap_estimator_options_default();
  eo.rate_hz = 10.0;
  mocap_estimator *eg = NULL, *ec = NULL;
  ck_assert_msg(mocap_estimator_create(body, res->rec, &eo, &eg, &err) == MOCAP_OK, "%s", err.msg);
  ck_assert_msg(mocap_estimator_create(body, res->rec, &eo, &ec, &err) == MOCAP_OK, "%s", err.msg);
  mocap_gn_options go = mocap_gn_options_default();
  mocap_gn_summary gs;
  ck_assert_msg(mocap_gn_solve(mocap_estimator_problem(eg), &go, &gs, &err) == MOCAP_OK, "gn: %s", err.msg);
  mocap_ceres_options co = mocap_ceres_options_default();
  mocap_ceres_summary cs;
  int st = mocap_ceres_solve(mocap_estimator_problem(ec), &co, &cs, &err);
  ck_assert_msg(st == MOCAP_OK, "ceres-al: %s (%s; %s)", mocap_status_string(st), err.msg, cs.message);
  ck_assert_double_le(cs.max_violation, TOL_WALK_GAP_M);
  fprintf(stderr, "walk: gn cost %.12g (%d it), ceres-al %.12g (%d outer, %d it, rho %g, %s)\n", gs.final_cost,
          gs.iterations, cs.final_cost, cs.outer_iterations, cs.iterations, cs.final_penalty, cs.message);
  ck_assert_double_le(fabs(cs.final_cost - gs.final_cost), TOL_COST_REL * gs.final_cost);

  mocap_table *jg = NULL, *jc = NULL;
  ck_assert_int_eq(mocap_estimator_joint_angles(eg, &jg), MOCAP_OK);
  ck_assert_int_eq(mocap_estimator_joint_angles(ec, &jc), MOCAP_OK);
  mocap_compare_result *cr = NULL;
  ck_assert_msg(mocap_compare_angles(jc, jg, -INFINITY, INFINITY, &cr, &err) == MOCAP_OK, "%s", err.msg);
  ck_assert_uint_eq(cr->n_rows, jg->n_rows);
  fprintf(stderr, "walk: largest joint-angle difference %.3g deg\n", cr->worst_max_deg);
  ck_assert_msg(cr->worst_max_deg <= TOL_WALK_DEG, "largest joint-angle difference %g deg", cr->worst_max_deg);
  mocap_compare_result_destroy(&cr);
  mocap_table_destroy(&jg);
  mocap_table_destroy(&jc);
  mocap_estimator_destroy(&eg);
  mocap_estimator_destroy(&ec);
  mocap_sim_destroy(&res);
  mocap_body_destroy(&body);
}
END_TEST

/* ---- the apps: mocap solve --solver ceres-al and mocap compare ---- */

START_TEST(test_apps_smoke) {
  ck_assert_msg(tu_exists(MOCAP_APP), "the mocap executable %s is not built", MOCAP_APP);
  char *dir = tu_mkdtemp(), *err = NULL;
  ck_assert_int_eq(tu_run_app(&err, "simulate -q --body lower_body --duration 3 --imu-rate 60 --seed 4 --out %s/sim", dir), 0);
  free(err);
  char rec[4200], path[4400];
  snprintf(rec, sizeof rec, "%s/sim/sub-sim_task-walk_tracksys-imu_motion.tsv", dir);
  ck_assert_int_eq(tu_run_app(&err, "solve -q --solver ceres-penalty --body lower_body --recording %s --rate 10 --out %s/pen", rec, dir), 0);
  free(err);
  const char *outs[] = {"joint_angles.tsv", "segments.tsv", "sensors.tsv", "summary.json"};
  for (int i = 0; i < 4; ++i) {
    snprintf(path, sizeof path, "%s/pen/%s", dir, outs[i]);
    ck_assert_msg(tu_exists(path), "missing %s", path);
  }
  char *json = tu_read_file(path);
  ck_assert_ptr_nonnull(json);
  ck_assert(strstr(json, "\"solver\": \"ceres-penalty\"") != NULL);
  ck_assert(strstr(json, "\"outer_iterations\": 1") != NULL);
  ck_assert(strstr(json, "\"ceres_iterations\"") != NULL);
  ck_assert(strstr(json, "\"final_penalty\": 100000000") != NULL);
  free(json);
  /* A bad option is a usage error, not an abort. */
  ck_assert_int_eq(tu_run_app(&err, "solve -q --solver ceres-al --threads 0 --body lower_body --recording %s --out %s/x", rec, dir), 2);
  free(err);
  ck_assert_int_eq(tu_run_app(&err, "compare -q --body lower_body --recording %s --rate 10 --out %s/cmp", rec, dir), 0);
  free(err);
  snprintf(path, sizeof path, "%s/cmp/compare.tsv", dir);
  char *tsv = tu_read_file(path);
  ck_assert_ptr_nonnull(tsv);
  ck_assert(strncmp(tsv, "solver\tconverged\tfinal_cost\t", 28) == 0);
  ck_assert(strstr(tsv, "\ngn\t1\t") != NULL);
  ck_assert(strstr(tsv, "\nceres-al\t1\t") != NULL);
  ck_assert(strstr(tsv, "\nceres-penalty\t1\t") != NULL);
  free(tsv);
  free(dir);
}
END_TEST

int main(void) {
  Suite *s = suite_create("ceres");
  TCase *tc = tcase_create("bridge");
  tcase_set_timeout(tc, 120);
  tcase_add_test(tc, test_manifold);
  tcase_add_test(tc, test_options_validation);
  tcase_add_test(tc, test_custom_gn_vs_ceres);
  tcase_add_test(tc, test_callback_stops);
  tcase_add_test(tc, test_walk_gn_vs_ceres_al);
  tcase_add_test(tc, test_apps_smoke);
  suite_add_tcase(s, tc);
  return tu_run_suite(s);
}
