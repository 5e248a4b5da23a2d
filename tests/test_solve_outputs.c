/* test_solve_outputs.c: what `mocap solve` writes about the frame, the
 * velocities and the biases (apps/solve_outputs.c, docs/outputs.md), on one
 * simulated walk solved in each frame:
 *  - the joint angles do not depend on the frame (byte for byte);
 *  - first-pose puts the root segment at the origin facing +x at step 0;
 *  - reference-aligned brings the positions to the truth's frame;
 *  - the velocities (sensors.tsv .vx .vy .vz) and the biases (biases.tsv)
 *    match the simulator's truth;
 *  - the usage and input errors of the options. */
#define _POSIX_C_SOURCE 200809L
#include <check.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "mocap/mocap.h"
#include "test_util.h"

/* Segment positions against the truth after reference-aligned, RMS (m):
 * measured 0.010 on this walk (0.57 in the root frame). */
#define TOL_ALIGNED_POS_M 0.03
/* Sensor velocities against the truth, RMS (m/s): measured 0.006. */
#define TOL_VEL_MPS 0.02
/* Gyroscope biases against the truth, worst component (rad/s): measured 1.9e-4. */
#define TOL_BIAS_RADPS 2e-3

static char *g_dir;
static const char *const FRAMES[3] = {"root", "first-pose", "reference-aligned"};

static void setup(void) {
  g_dir = tu_mkdtemp();
  ck_assert_ptr_nonnull(g_dir);
  ck_assert_int_eq(tu_run_app(NULL, "simulate --body lower_body --duration 8 --seed 4 --out %s/sim -q", g_dir), 0);
  for (int f = 0; f < 3; ++f) {
    char *err = NULL;
    int rc = tu_run_app(&err,
                        "solve --body lower_body --rate 25 --recording %s/sim/sub-sim_task-walk_tracksys-imu_motion.tsv "
                        "--out %s/%s --frame %s%s%s%s -q",
                        g_dir, g_dir, FRAMES[f], FRAMES[f], f == 2 ? " --reference " : "", f == 2 ? g_dir : "",
                        f == 2 ? "/sim/truth_segments.tsv" : "");
    ck_assert_msg(rc == 0, "solve --frame %s: %s", FRAMES[f], err ? err : "");
    free(err);
  }
}

static void teardown(void) {
  char cmd[4200];
  snprintf(cmd, sizeof cmd, "rm -rf '%s'", g_dir);
  tu_run(cmd, NULL);
  free(g_dir);
}

static mocap_table *read_out(const char *sub, const char *name) {
  char p[4400];
  snprintf(p, sizeof p, "%s/%s/%s", g_dir, sub, name);
  mocap_table *t = NULL;
  mocap_error err;
  ck_assert_msg(mocap_table_read(p, &t, &err) == MOCAP_OK, "%s", err.msg);
  return t;
}

static double at(const mocap_table *t, size_t r, const char *col) {
  int c = mocap_table_find(t, col);
  ck_assert_msg(c >= 0, "no column %s", col);
  return t->data[r * t->n_cols + (size_t)c];
}

/* The truth's row at time t (100 Hz). */
static size_t truth_row(const mocap_table *truth, double t) {
  size_t k = (size_t)llround(t * 100.0);
  ck_assert_uint_lt(k, truth->n_rows);
  ck_assert_double_eq_tol(at(truth, k, "time"), t, 1e-9);
  return k;
}

/* RMS over rows and items of est's columns <item><sfx x/y/z> against truth's. */
static double rms_vs_truth(const mocap_table *est, const mocap_table *truth, const char *sfx) {
  double s2 = 0;
  size_t n = 0;
  for (size_t c = 0; c < est->n_cols; ++c) {
    const char *nm = est->names[c];
    size_t len = strlen(nm), ls = strlen(sfx);
    if (len <= ls || strncmp(nm + len - ls, sfx, ls - 1) || !strchr("xyz", nm[len - 1])) continue;
    for (size_t r = 0; r < est->n_rows; ++r) {
      double d = est->data[r * est->n_cols + c] - at(truth, truth_row(truth, at(est, r, "time")), nm);
      s2 += d * d, ++n;
    }
  }
  ck_assert_uint_gt(n, 0);
  return sqrt(s2 / (double)n);
}

START_TEST(test_angles_do_not_depend_on_the_frame) {
  char p[4400];
  snprintf(p, sizeof p, "%s/root/joint_angles.tsv", g_dir);
  char *a = tu_read_file(p);
  for (int f = 1; f < 3; ++f) {
    snprintf(p, sizeof p, "%s/%s/joint_angles.tsv", g_dir, FRAMES[f]);
    char *b = tu_read_file(p);
    ck_assert_ptr_nonnull(a);
    ck_assert_ptr_nonnull(b);
    ck_assert_msg(!strcmp(a, b), "joint angles differ in frame %s", FRAMES[f]);
    free(b);
  }
  free(a);
  /* The distance between two segments is the same in every frame. */
  mocap_table *r = read_out("root", "segments.tsv"), *g = read_out("reference-aligned", "segments.tsv");
  double worst = 0;
  for (size_t k = 0; k < r->n_rows; ++k) {
    double d1 = 0, d2 = 0;
    for (int a2 = 0; a2 < 3; ++a2) {
      char x[64], y[64];
      snprintf(x, sizeof x, "pelvis.p%c", "xyz"[a2]);
      snprintf(y, sizeof y, "r_foot.p%c", "xyz"[a2]);
      d1 += pow(at(r, k, x) - at(r, k, y), 2);
      d2 += pow(at(g, k, x) - at(g, k, y), 2);
    }
    worst = fmax(worst, fabs(sqrt(d1) - sqrt(d2)));
  }
  ck_assert_double_le(worst, 1e-12);
  mocap_table_destroy(&r), mocap_table_destroy(&g);
}
END_TEST

START_TEST(test_first_pose) {
  mocap_table *s = read_out("first-pose", "segments.tsv");
  ck_assert_double_eq_tol(at(s, 0, "pelvis.px"), 0, 1e-12);
  ck_assert_double_eq_tol(at(s, 0, "pelvis.py"), 0, 1e-12);
  ck_assert_double_eq_tol(at(s, 0, "pelvis.pz"), 0, 1e-12);
  const double q[4] = {at(s, 0, "pelvis.qw"), at(s, 0, "pelvis.qx"), at(s, 0, "pelvis.qy"), at(s, 0, "pelvis.qz")};
  double R[9];
  mocap_quat_to_rotmat(q, R);
  ck_assert_double_eq_tol(R[3], 0, 1e-12); /* the anterior axis has no y component: heading 0 */
  ck_assert_double_gt(R[0], 0);
  mocap_table_destroy(&s);
}
END_TEST

START_TEST(test_reference_aligned) {
  mocap_table *truth = read_out("sim", "truth_segments.tsv");
  mocap_table *r = read_out("root", "segments.tsv"), *g = read_out("reference-aligned", "segments.tsv");
  double e_root = rms_vs_truth(r, truth, ".px"), e_al = rms_vs_truth(g, truth, ".px");
  fprintf(stderr, "segment positions vs truth, RMS: root frame %.4f m, reference-aligned %.4f m\n", e_root, e_al);
  ck_assert_double_le(e_al, TOL_ALIGNED_POS_M);
  ck_assert_double_lt(e_al, e_root / 10);
  mocap_table_destroy(&truth), mocap_table_destroy(&r), mocap_table_destroy(&g);
}
END_TEST

START_TEST(test_velocities_and_biases) {
  mocap_table *truth = read_out("sim", "truth_sensors.tsv"), *s = read_out("reference-aligned", "sensors.tsv");
  /* Each sensor's .vx .vy .vz after its .qz, as in truth_sensors.tsv. */
  ck_assert_uint_eq(s->n_cols, truth->n_cols);
  for (size_t c = 0; c < s->n_cols; ++c) ck_assert_str_eq(s->names[c], truth->names[c]);
  double ev = rms_vs_truth(s, truth, ".vx");
  fprintf(stderr, "sensor velocities vs truth, RMS %.4f m/s\n", ev);
  ck_assert_double_le(ev, TOL_VEL_MPS);
  mocap_table *b = read_out("root", "biases.tsv"), *tb = read_out("sim", "truth_bias.tsv");
  ck_assert_uint_eq(b->n_rows, 1);
  ck_assert_uint_eq(b->n_cols, 1 + 3 * 7);
  ck_assert_double_eq(at(b, 0, "time"), 0);
  double worst = 0;
  for (size_t c = 1; c < b->n_cols; ++c) worst = fmax(worst, fabs(b->data[c] - at(tb, 0, b->names[c])));
  fprintf(stderr, "gyroscope biases vs truth, worst %.3g rad/s\n", worst);
  ck_assert_double_le(worst, TOL_BIAS_RADPS);
  /* The biases are in the sensor frame: no frame changes them. */
  mocap_table *b2 = read_out("reference-aligned", "biases.tsv");
  for (size_t c = 0; c < b->n_cols; ++c) ck_assert_double_eq(b->data[c], b2->data[c]);
  mocap_table_destroy(&truth), mocap_table_destroy(&s), mocap_table_destroy(&b), mocap_table_destroy(&tb),
      mocap_table_destroy(&b2);
}
END_TEST


START_TEST(test_frame_errors) {
  char rec[4400], bad[4400];
  snprintf(rec, sizeof rec, "%s/sim/sub-sim_task-walk_tracksys-imu_motion.tsv", g_dir);
  snprintf(bad, sizeof bad, "%s/ref.tsv", g_dir);
  tu_app_expect(2, "--frame reference-aligned needs --reference", "solve --body lower_body --recording %s --out %s/x "
             "--frame reference-aligned -q", rec, g_dir);
  tu_app_expect(2, "--reference applies to --frame reference-aligned only", "solve --body lower_body --recording %s "
             "--out %s/x --reference %s -q", rec, g_dir, rec);
  tu_app_expect(2, "--frame: expected root, first-pose or reference-aligned, got 'world'", "solve --body lower_body "
             "--recording %s --out %s/x --frame world -q", rec, g_dir);
  ck_assert_int_eq(tu_write_file(bad, "time\tpelvis.qw\n0\t1\n"), 0);
  tu_app_expect(1, "ref.tsv:1: no segment positions in common with the estimate", "solve --body lower_body --rate 25 "
             "--recording %s --out %s/x --frame reference-aligned --reference %s -q", rec, g_dir, bad);
  ck_assert_int_eq(tu_write_file(bad, "time\tpelvis.px\tpelvis.py\tpelvis.pz\n100\t0\t0\t0\n101\t1\t0\t0\n"), 0);
  tu_app_expect(1, "ref.tsv: 0 positions at the estimate's times (time ranges do not overlap)",
             "solve --body lower_body --rate 25 --recording %s --out %s/x --frame reference-aligned --reference %s -q", rec,
             g_dir, bad);
  ck_assert_int_eq(tu_write_file(bad, "time\tpelvis.px\tpelvis.py\tpelvis.pz\n0\t0\t0\t1\n9\t0\t0\t1\n"), 0);
  tu_app_expect(1, "ref.tsv: the positions do not move horizontally", "solve --body lower_body --rate 25 --recording %s "
             "--out %s/x --frame reference-aligned --reference %s -q", rec, g_dir, bad);
  char x[4400];
  snprintf(x, sizeof x, "%s/x", g_dir);
  ck_assert(!tu_exists(x));
}
END_TEST

static Suite *outputs_suite(void) {
  Suite *s = suite_create("solve_outputs");
  TCase *tc = tcase_create("frames");
  tcase_add_unchecked_fixture(tc, setup, teardown);
  tcase_set_timeout(tc, 120);
  tcase_add_test(tc, test_angles_do_not_depend_on_the_frame);
  tcase_add_test(tc, test_first_pose);
  tcase_add_test(tc, test_reference_aligned);
  tcase_add_test(tc, test_velocities_and_biases);
  tcase_add_test(tc, test_frame_errors);
  suite_add_tcase(s, tc);
  return s;
}

int main(void) { return tu_run_suite(outputs_suite()); }
