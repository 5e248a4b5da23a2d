/* solve_both.c: the complete example of docs/custom_terms.md. A simulated
 * walk of the body given on the command line, the estimator with the two
 * example terms (the built-in stance prior off: ours replaces it), every
 * Jacobian checked, then solved by Gauss-Newton and, from the same initial
 * point (mocap_estimator_reset), by Ceres; the two estimates must agree.
 * Usage: solve_both BODY.json. Exit 0 when they do. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "example_terms.h"

#define WALK_S 4.0
#define IMU_RATE_HZ 60.0
#define AGREE_DEG 1e-3 /* the back ends' largest segment-orientation difference */

static int fail(const char *what, const mocap_error *err) {
  fprintf(stderr, "solve_both: %s: %s\n", what, err->msg);
  return 1;
}

/* The largest angle (deg) between the segment orientations and saved ones. */
static double max_angle_deg(const mocap_estimator *e, size_t nseg, const double *saved) {
  double worst = 0.0;
  for (size_t t = 0; t < mocap_estimator_num_steps(e); ++t)
    for (size_t j = 0; j < nseg; ++j) {
      const double *q = mocap_estimator_segment_quat(e, t, j), *s = saved + 4 * (t * nseg + j);
      double dot = fabs(q[0] * s[0] + q[1] * s[1] + q[2] * s[2] + q[3] * s[3]);
      double a = 2.0 * acos(fmin(1.0, dot)) * 180.0 / MOCAP_PI;
      if (a > worst) worst = a;
    }
  return worst;
}

int main(int argc, char **argv) {
  if (argc != 2) {
    fprintf(stderr, "usage: solve_both BODY.json\n");
    return 2;
  }
  mocap_error err;
  mocap_error_clear(&err);
  mocap_body *body = NULL;
  if (mocap_body_load(argv[1], &body, &err) != MOCAP_OK) return fail("body", &err);
  mocap_sim_options so = mocap_sim_options_default();
  so.motion = MOCAP_SIM_WALK;
  so.duration_s = WALK_S;
  so.imu_rate_hz = IMU_RATE_HZ;
  so.noise = MOCAP_SIM_NOISE_MTW;
  so.seed = 1;
  mocap_sim_result *sim = NULL;
  if (mocap_sim_run(body, &so, &sim, &err) != MOCAP_OK) return fail("simulate", &err);

  mocap_estimator_options eo = mocap_estimator_options_default();
  eo.use_stance = 0; /* example_foot_stance_add adds it instead */
  mocap_estimator *e = NULL;
  if (mocap_estimator_create(body, sim->rec, &eo, &e, &err) != MOCAP_OK) return fail("estimator", &err);
  example_height_term height = {NAN, 0.05};
  example_stance_term stance = {0.05};
  if (example_pelvis_height_add(e, "pelvis", &height, &err) != MOCAP_OK) return fail("pelvis height", &err);
  int n_stance = example_foot_stance_add(e, &stance, &err);
  if (n_stance < 0) return fail("foot stance", &err);
  mocap_problem *p = mocap_estimator_problem(e);

  /* Every Jacobian, ours and the library's, with the checker's own step rule. */
  mocap_check_result cr;
  int worst = -1;
  if (mocap_problem_check_jacobians(p, MOCAP_CHECK_STEP_AUTO, &cr, &worst) != MOCAP_OK || cr.max_rel_error > MOCAP_CHECK_TOL) {
    fprintf(stderr, "solve_both: term %d: Jacobian relative error %.3e\n", worst, cr.max_rel_error);
    return 1;
  }

  mocap_gn_options go = mocap_gn_options_default();
  mocap_gn_summary gs;
  if (mocap_gn_solve(p, &go, &gs, &err) != MOCAP_OK) return fail("gn", &err);
  size_t N = mocap_estimator_num_steps(e), nseg = body->n_segments;
  double *gn_q = malloc(N * nseg * 4 * sizeof *gn_q);
  if (!gn_q) return 1;
  for (size_t t = 0; t < N; ++t)
    for (size_t j = 0; j < nseg; ++j)
      for (int i = 0; i < 4; ++i) gn_q[4 * (t * nseg + j) + (size_t)i] = mocap_estimator_segment_quat(e, t, j)[i];

  if (mocap_estimator_reset(e) != MOCAP_OK) return 1;
  mocap_ceres_options co = mocap_ceres_options_default();
  mocap_ceres_summary cs;
  if (mocap_ceres_solve(p, &co, &cs, &err) != MOCAP_OK) return fail("ceres", &err);
  double diff = max_angle_deg(e, nseg, gn_q);
  printf("libmocap %s: %zu steps, %d stance terms; gn %d iterations (cost %.6g), ceres %d (cost %.6g); "
         "largest segment-orientation difference %.2e deg (<= %g)\n",
         MOCAP_VERSION_STRING, N, n_stance, gs.iterations, gs.final_cost, cs.iterations, cs.final_cost, diff, AGREE_DEG);
  free(gn_q);
  mocap_estimator_destroy(&e);
  mocap_sim_destroy(&sim);
  mocap_body_destroy(&body);
  return diff <= AGREE_DEG && n_stance > 0 ? 0 : 1;
}
