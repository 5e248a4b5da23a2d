/* test_sim_knee.c: the simulator's knee that is not a hinge
 * (mocap_sim_options.knee_axial_rotation, sim/pose.c; docs/simulator.md
 * "The knee"). */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "mocap/mocap.h"
#include "test_util.h"

#define PI 3.14159265358979323846
/* The knee's ab-/adduction stays that of a hinge (as test_sim.c's). */
#define TOL_HINGE_DEG 1e-9

/* The knee's secondary motion (mocap_sim_options.knee_axial_rotation): the
 * shank turns about its own long axis by A (1 - exp(-flexion / 15 deg)),
 * internal on both legs (opposite signs about z), with the knee's
 * ab-/adduction still zero and the joint centres where they were (the
 * ankle and knee lie on the turning axis: the leg's positions are those of
 * the pure hinge); out-of-range amplitudes are refused. */
START_TEST(test_knee_axial_rotation) {
  char *path = tu_src("models/lower_body.json");
  mocap_body *b = NULL;
  mocap_error err;
  ck_assert_msg(mocap_body_load(path, &b, &err) == MOCAP_OK, "%s", err.msg);
  free(path);
  mocap_sim_options o = mocap_sim_options_default();
  o.motion = MOCAP_SIM_WALK;
  o.duration_s = 8.0;
  o.imu_rate_hz = 100.0;
  o.noise = MOCAP_SIM_NOISE_NONE;
  mocap_sim_result *h = NULL, *r = NULL;
  ck_assert_int_eq(mocap_sim_run(b, &o, &h, &err), MOCAP_OK);
  const double A = 8.0 * PI / 180.0;
  o.knee_axial_rotation = A;
  ck_assert_msg(mocap_sim_run(b, &o, &r, &err) == MOCAP_OK, "%s", err.msg);
  const size_t ns = r->n_segments;
  double worst = 0.0, rmax[2] = {0.0, 0.0}, pdiff = 0.0;
  for (int side = 0; side < 2; ++side) {
    const int j = mocap_body_find_joint(b, side ? "l_knee" : "r_knee");
    ck_assert_int_ge(j, 0);
    for (size_t k = 0; k < r->n_samples; ++k) {
      double d[3];
      mocap_angles_joint(r->seg_quat + (k * ns + (size_t)b->joints[j].parent) * 4,
                         r->seg_quat + (k * ns + (size_t)b->joints[j].child) * 4, d);
      const double want = (A * 180.0 / PI) * (1.0 - exp(-fabs(d[0]) / 15.0));
      worst = fmax(worst, fabs(fabs(d[2]) - want));
      ck_assert_double_le(fabs(d[1]), TOL_HINGE_DEG);
      rmax[side] = fmax(rmax[side], fabs(d[2]));
    }
  }
  for (size_t i = 0; i < r->n_samples * ns * 3; ++i) pdiff = fmax(pdiff, fabs(r->seg_pos[i] - h->seg_pos[i]));
  printf("sim knee axial rotation 8 deg: max |rotation| %.2f / %.2f deg, off the law by %.1e deg; segment "
         "positions moved by %.1e m\n", rmax[0], rmax[1], worst, pdiff);
  ck_assert_double_le(worst, 1e-6);
  for (int side = 0; side < 2; ++side) ck_assert_double_gt(rmax[side], 7.0);
  ck_assert_double_le(pdiff, 1e-12);
  mocap_sim_destroy(&r);
  mocap_sim_destroy(&h);
  o.knee_axial_rotation = -0.1;
  ck_assert_int_eq(mocap_sim_options_validate(&o, &err), MOCAP_E_INVALID);
  ck_assert_ptr_nonnull(strstr(err.msg, "knee_axial_rotation"));
  o.knee_axial_rotation = 0.6;
  ck_assert_int_eq(mocap_sim_options_validate(&o, &err), MOCAP_E_INVALID);
  mocap_body_destroy(&b);
}
END_TEST

int main(void) {
  Suite *s = suite_create("sim_knee");
  TCase *tc = tcase_create("knee");
  tcase_set_timeout(tc, 120);
  tcase_add_test(tc, test_knee_axial_rotation);
  suite_add_tcase(s, tc);
  return tu_run_suite(s);
}
