/* test_evaluate.c: the BVH reader and writer (bvh.h), the evaluation with
 * its A/B alignment and lag search (evaluate.h), the inclination of one
 * sensor, and the `mocap export` and `mocap evaluate` apps, on synthetic rotations, the simulator's truth and
 * (when ../shared is present) the real MVN BVH against the Vicon reference. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <mocap/mocap.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "test_util.h"

/* Recovery of exact synthetic alignments, rad. */
#define TOL_ALIGN_RAD 1e-6
/* Angles read back from a written BVH (9 decimals of a degree written). */
#define TOL_BVH_DEG 1e-6
/* Positions read back (6 decimals of a centimetre written), cm. */
#define TOL_BVH_CM 2e-6
/* An evaluation of a motion against itself, deg. */
#define TOL_SELF_DEG 1e-7

/* The simulated walk every test shares (made once, before the forks). */
static char *g_dir;

static void sim_setup(void) { g_dir = tu_sim_dir("--body lower_body --duration 4 --seed 3"); }
static void sim_teardown(void) { tu_rm_tree(g_dir); }

static char *sim_file(const char *name) {
  char buf[4200];
  snprintf(buf, sizeof buf, "%s/sim/%s", g_dir, name);
  return strdup(buf);
}

static mocap_body *load_lower_body(void) {
  char *p = tu_src("models/lower_body.json");
  mocap_body *b = NULL;
  mocap_error err;
  ck_assert_msg(mocap_body_load(p, &b, &err) == MOCAP_OK, "%s", err.msg);
  free(p);
  return b;
}

static mocap_table *read_table(const char *path) {
  mocap_table *t = NULL;
  mocap_error err;
  ck_assert_msg(mocap_table_read(path, &t, &err) == MOCAP_OK, "%s", err.msg);
  return t;
}

static double wrap(double d) {
  d = fmod(d + 180.0, 360.0);
  if (d < 0) d += 360.0;
  return d - 180.0;
}

/* A smooth, fully three-dimensional rotation at time t. */
static void motion_quat(double t, double q[4]) {
  double phi[3] = {0.6 * sin(2.1 * t) + 0.2, 0.5 * sin(1.3 * t + 1.0) - 0.1, 0.7 * sin(0.7 * t + 2.0)};
  mocap_quat_exp(phi, q);
}

/* ------------------------------------------------------------ BVH reader */

START_TEST(test_bvh_parse_channel_orders) {
  /* Root with positions in a shuffled order and XYZ rotations; a child
   * with YZX rotations and an End Site. */
  const char *text =
      "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 6 Zposition Xposition Yposition Xrotation Yrotation "
      "Zrotation\n"
      "  JOINT Knee\n  {\n    OFFSET 0 -40 0\n    CHANNELS 3 Yrotation Zrotation Xrotation\n"
      "    End Site\n    {\n      OFFSET 0 -10 0\n    }\n  }\n}\n"
      "MOTION\nFrames: 2\nFrame Time: 0.02\n"
      "3 1 2 10 20 30 40 50 60\n"
      "0 0 0 0 0 0 90 0 0\n";
  mocap_bvh *b = NULL;
  mocap_error err;
  ck_assert_msg(mocap_bvh_parse(text, "t.bvh", &b, &err) == MOCAP_OK, "%s", err.msg);
  ck_assert_uint_eq(b->n_joints, 2);
  ck_assert_uint_eq(b->n_channels, 9);
  ck_assert_uint_eq(b->n_frames, 2);
  ck_assert_double_eq(b->frame_time, 0.02);
  ck_assert_int_eq(b->joints[1].parent, 0);
  ck_assert_int_eq(b->joints[1].has_end_site, 1);
  ck_assert_int_eq(mocap_bvh_find_joint(b, "Knee"), 1);
  double q[8], p[6];
  ck_assert_int_eq(mocap_bvh_frame_pose(b, 0, q, p), MOCAP_OK);
  /* Root: T = (1, 2, 3) from Xpos=1 Ypos=2 Zpos=3; R = Rx(10) Ry(20) Rz(30). */
  ck_assert_double_eq_tol(p[0], 1, 1e-12);
  ck_assert_double_eq_tol(p[1], 2, 1e-12);
  ck_assert_double_eq_tol(p[2], 3, 1e-12);
  double ax[3][3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}, qx[4], qy[4], qz[4], r[4], t[4];
  mocap_quat_from_axis_angle(ax[0], 10 * MOCAP_DEG2RAD, qx);
  mocap_quat_from_axis_angle(ax[1], 20 * MOCAP_DEG2RAD, qy);
  mocap_quat_from_axis_angle(ax[2], 30 * MOCAP_DEG2RAD, qz);
  mocap_quat_mul(qx, qy, t);
  mocap_quat_mul(t, qz, r);
  ck_assert_double_lt(mocap_quat_angle_between(q, r), 1e-12);
  /* Knee: R_root Ry(40) Rz(50) Rx(60); position = p_root + R_root (0,-40,0). */
  double k[4], kk[4];
  mocap_quat_from_axis_angle(ax[1], 40 * MOCAP_DEG2RAD, qy);
  mocap_quat_from_axis_angle(ax[2], 50 * MOCAP_DEG2RAD, qz);
  mocap_quat_from_axis_angle(ax[0], 60 * MOCAP_DEG2RAD, qx);
  mocap_quat_mul(qy, qz, t);
  mocap_quat_mul(t, qx, k);
  mocap_quat_mul(r, k, kk);
  ck_assert_double_lt(mocap_quat_angle_between(q + 4, kk), 1e-12);
  double off[3] = {0, -40, 0}, ro[3];
  mocap_quat_rotate(r, off, ro);
  for (int a = 0; a < 3; ++a) ck_assert_double_eq_tol(p[3 + a], p[a] + ro[a], 1e-12);
  /* Frame 2: the knee's Y rotation of 90 deg alone. */
  ck_assert_int_eq(mocap_bvh_frame_pose(b, 1, q, p), MOCAP_OK);
  mocap_quat_from_axis_angle(ax[1], 90 * MOCAP_DEG2RAD, qy);
  ck_assert_double_lt(mocap_quat_angle_between(q + 4, qy), 1e-12);
  ck_assert_int_eq(mocap_bvh_frame_pose(b, 2, q, p), MOCAP_E_INVALID);
  mocap_bvh_destroy(&b);
  ck_assert_ptr_null(b);
  mocap_bvh_destroy(&b); /* NULL is a no-op */
}
END_TEST

/* Each bad file fails with its line and a message naming what is wrong. */
START_TEST(test_bvh_errors) {
  static const struct {
    const char *text, *needle;
  } cases[] = {
      {"HIERARCHY\nROOT A\n{\n OFFSET 0 0\n}\n", "t.bvh:5: JOINT 'A': expected a finite number, got '}'"},
      {"HIERARCHY\nROOT A\n{\n OFFSET 0 0 0\n CHANNELS 1 Wrotation\n}\n",
       "t.bvh:5: JOINT 'A': unknown channel 'Wrotation'"},
      {"HIERARCHY\nROOT A\n{\n OFFSET 0 0 0\n CHANNELS 2 Xrotation Xrotation\n}\n",
       "t.bvh:5: JOINT 'A': channel 'Xrotation' listed twice"},
      {"HIERARCHY\nROOT A\n{\n OFFSET 0 0 0\n CHANNELS 1 Xrotation\n}\nMOTION\nFrames: 2\nFrame Time: 0.1\n1\n",
       "t.bvh:11: MOTION: 'Frames: 2', but the file ends in frame 2"},
      {"HIERARCHY\nROOT A\n{\n OFFSET 0 0 0\n CHANNELS 2 Xrotation Yrotation\n}\nMOTION\nFrames: 2\nFrame Time: 0.1\n1 "
       "2\n3\n4 5\n",
       "t.bvh:11: frame 2: 1 values, the hierarchy has 2 channels"},
      {"HIERARCHY\nROOT A\n{\n OFFSET 0 0 0\n CHANNELS 1 Xrotation\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n1 x\n",
       "t.bvh:10: frame 1: more than the 1 channel values of the hierarchy"},
      {"HIERARCHY\nROOT A\n{\n OFFSET 0 0 0\n CHANNELS 1 Xrotation\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\nabc\n",
       "t.bvh:10: frame 1, channel 1: expected a finite number, got 'abc'"},
      {"HIERARCHY\nROOT A\n{\n OFFSET 0 0 0\n JOINT A\n {\n", "t.bvh:5: joint 'A': the name is used twice"},
      {"HIERARCHY\nROOT A\n{\n OFFSET 0 0 0\n}\nMOTION\nFrames: 1\nFrame Time: 0\n",
       "t.bvh:8: Frame Time: must be > 0 s"},
      {"HIERARCH\n", "t.bvh:1: file start: expected 'HIERARCHY', got 'HIERARCH'"},
      {"HIERARCHY\nROOT A\n{\n OFFSET 0 0 0\n}\nROOT B\n", "t.bvh:6: a second ROOT is not supported"},
      {"HIERARCHY\nROOT A\n{\n OFFSET 0 0 0\n SITE\n}\n",
       "t.bvh:5: JOINT 'A': expected CHANNELS, JOINT, End Site or '}', got 'SITE'"},
  };
  char *dir = tu_mkdtemp();
  char *path = tu_path(dir, "t.bvh");
  for (size_t i = 0; i < sizeof cases / sizeof cases[0]; ++i) {
    ck_assert_int_eq(tu_write_file(path, cases[i].text), 0);
    mocap_bvh *b = NULL;
    mocap_error err;
    mocap_error_clear(&err);
    int st = mocap_bvh_load(path, &b, &err);
    ck_assert_int_lt(st, 0);
    ck_assert_ptr_null(b);
    const char *m = strstr(err.msg, "t.bvh");
    ck_assert_msg(m && strncmp(m, cases[i].needle, strlen(cases[i].needle)) == 0, "case %zu: got '%s', want '%s'", i,
                  err.msg, cases[i].needle);
  }
  mocap_bvh *b = NULL;
  mocap_error err;
  ck_assert_int_eq(mocap_bvh_load("/nonexistent/x.bvh", &b, &err), MOCAP_E_IO);
  ck_assert_ptr_nonnull(strstr(err.msg, "/nonexistent/x.bvh: cannot open"));
  free(path);
  char cmd[4200];
  snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
  tu_run(cmd, NULL);
  free(dir);
}
END_TEST

/* --------------------------------------------------- BVH writer, round trip */

START_TEST(test_bvh_roundtrip_angles) {
  char *seg = sim_file("truth_segments.tsv"), *ang = sim_file("truth_joint_angles.tsv"), *out = sim_file("t.bvh");
  char *err_s = NULL;
  int rc = tu_run_app(&err_s, "export --format bvh --body lower_body --segments %s --out %s -q", seg, out);
  ck_assert_msg(rc == 0, "export failed: %s", err_s ? err_s : "");
  free(err_s);
  mocap_body *body = load_lower_body();
  mocap_table *ts = read_table(seg), *ta = read_table(ang);
  mocap_bvh *b = NULL;
  mocap_error err;
  ck_assert_msg(mocap_bvh_load(out, &b, &err) == MOCAP_OK, "%s", err.msg);
  ck_assert_uint_eq(b->n_frames, ts->n_rows);
  ck_assert_uint_eq(b->n_joints, body->n_segments);
  ck_assert_double_eq_tol(b->frame_time, ts->data[ts->n_cols] - ts->data[0], 1e-12);
  ck_assert_int_eq(b->joints[0].n_channels, 6);
  for (size_t j = 1; j < b->n_joints; ++j) {
    ck_assert_int_eq(b->joints[j].n_channels, 3);
    ck_assert_int_eq(b->joints[j].channel[0], MOCAP_BVH_ZROT);
    ck_assert_int_eq(b->joints[j].channel[1], MOCAP_BVH_XROT);
    ck_assert_int_eq(b->joints[j].channel[2], MOCAP_BVH_YROT);
  }
  /* The axis map of the header is the rotation it claims: x -> Z, y -> X, z -> Y. */
  static const double qwl[4] = MOCAP_BVH_Q_WL;
  double ex[3] = {1, 0, 0}, ey[3] = {0, 1, 0}, v[3];
  mocap_quat_rotate(qwl, ex, v);
  ck_assert_double_eq_tol(v[2], 1, 1e-15);
  mocap_quat_rotate(qwl, ey, v);
  ck_assert_double_eq_tol(v[0], 1, 1e-15);
  size_t nj = b->n_joints;
  double *q = malloc(nj * 4 * sizeof *q), *p = malloc(nj * 3 * sizeof *p), *ql = malloc(nj * 4 * sizeof *ql);
  int seg_of[16];
  for (size_t s = 0; s < body->n_segments; ++s) {
    seg_of[s] = mocap_bvh_find_joint(b, body->segments[s].name);
    ck_assert_int_ge(seg_of[s], 0);
  }
  double worst_deg = 0, worst_cm = 0;
  for (size_t k = 0; k < b->n_frames; ++k) {
    ck_assert_int_eq(mocap_bvh_frame_pose(b, k, q, p), MOCAP_OK);
    for (size_t j = 0; j < nj; ++j) mocap_bvh_to_local(q + 4 * j, ql + 4 * j);
    for (size_t j = 0; j < body->n_joints; ++j) {
      const mocap_joint *J = &body->joints[j];
      double deg[3];
      mocap_angles_joint(ql + 4 * seg_of[J->parent], ql + 4 * seg_of[J->child], deg);
      for (int a = 0; a < 3; ++a) {
        char nm[64];
        snprintf(nm, sizeof nm, "%s.%s", J->name, a == 0 ? "flexion" : a == 1 ? "abduction" : "rotation");
        int col = mocap_table_find(ta, nm);
        ck_assert_int_ge(col, 0);
        double e = fabs(wrap(deg[a] - *mocap_table_at(ta, k, (size_t)col)));
        if (e > worst_deg) worst_deg = e;
      }
    }
    /* Every BVH joint sits at its segment's origin (child_offset is 0 in
     * lower_body), in centimetres and BVH axes. */
    for (size_t s = 0; s < body->n_segments; ++s) {
      char nm[64];
      double tp[3];
      for (int a = 0; a < 3; ++a) {
        snprintf(nm, sizeof nm, "%s.p%c", body->segments[s].name, "xyz"[a]);
        tp[a] = 100.0 * *mocap_table_at(ts, k, (size_t)mocap_table_find(ts, nm));
      }
      const double *bp = p + 3 * seg_of[s];
      double d[3] = {bp[0] - tp[1], bp[1] - tp[2], bp[2] - tp[0]};
      for (int a = 0; a < 3; ++a)
        if (fabs(d[a]) > worst_cm) worst_cm = fabs(d[a]);
    }
  }
  printf("bvh round trip: %zu frames, worst joint-angle error %.3g deg, worst position error %.3g cm\n", b->n_frames,
         worst_deg, worst_cm);
  ck_assert_double_lt(worst_deg, TOL_BVH_DEG);
  ck_assert_double_lt(worst_cm, TOL_BVH_CM);
  free(q);
  free(p);
  free(ql);
  mocap_bvh_destroy(&b);
  mocap_table_destroy(&ts);
  mocap_table_destroy(&ta);
  mocap_body_destroy(&body);
  free(seg);
  free(ang);
  free(out);
}
END_TEST

START_TEST(test_export_errors) {
  char *seg = sim_file("truth_segments.tsv");
  char bad[4200], out[4200];
  snprintf(bad, sizeof bad, "%s/sim/bad_segments.tsv", g_dir);
  snprintf(out, sizeof out, "%s/sim/bad.bvh", g_dir);
  /* A table without the r_foot orientation. */
  char cmd[9000];
  snprintf(cmd, sizeof cmd, "cut -f1-22 %s > %s", seg, bad);
  ck_assert_int_eq(tu_run(cmd, NULL), 0);
  tu_app_expect(1, "bad_segments.tsv:1: no column 'r_foot.qw'",
             "export --format bvh --body lower_body --segments %s --out %s", bad, out);
  ck_assert(!tu_exists(out));
  /* Uneven times: row 5 moved. */
  snprintf(cmd, sizeof cmd, "awk 'NR==6{$1=$1+0.003}1' OFS='\\t' %s > %s", seg, bad);
  ck_assert_int_eq(tu_run(cmd, NULL), 0);
  tu_app_expect(1, "bad_segments.tsv:6: time:", "export --format bvh --body lower_body --segments %s --out %s", bad, out);
  ck_assert(!tu_exists(out));
  tu_app_expect(2, NULL, "export --format fbx --body lower_body --segments %s --out %s", seg, out);
  free(seg);
}
END_TEST

/* ------------------------------------------------------------ alignment */

START_TEST(test_fit_recovers_A_B) {
  const size_t n = 400;
  double *qe = malloc(n * 4 * sizeof *qe), *qr = malloc(n * 4 * sizeof *qr);
  double pa[3] = {0.9, -1.2, 0.4}, pb[3] = {-0.3, 0.8, 1.5}, A[4], B[4];
  mocap_quat_exp(pa, A);
  mocap_quat_exp(pb, B);
  for (size_t k = 0; k < n; ++k) {
    double t[4];
    motion_quat(0.01 * (double)k, qe + 4 * k);
    mocap_quat_mul(A, qe + 4 * k, t);
    mocap_quat_mul(t, B, qr + 4 * k);
  }
  double Af[4], Bf[4];
  int it =
      mocap_eval_fit_alignment(n, qe, qr, MOCAP_EVAL_DEFAULT_ALIGN_ITERATIONS, MOCAP_EVAL_DEFAULT_ALIGN_TOL, Af, Bf);
  ck_assert_int_ge(it, 1);
  double ea = mocap_quat_angle_between(A, Af), eb = mocap_quat_angle_between(B, Bf);
  printf("alignment fit: %d iterations, |A error| %.3g rad, |B error| %.3g rad\n", it, ea, eb);
  ck_assert_double_lt(ea, TOL_ALIGN_RAD);
  ck_assert_double_lt(eb, TOL_ALIGN_RAD);
  ck_assert_int_eq(mocap_eval_fit_alignment(n, qe, qr, 0, 1e-12, Af, Bf), MOCAP_E_INVALID);
  free(qe);
  free(qr);
}
END_TEST

/* A one-joint body; a segment table of parent and child orientations. */
static const char *TWO_SEG =
    "{\"name\":\"two\",\"segments\":[{\"name\":\"p\"},{\"name\":\"c\"}],"
    "\"joints\":[{\"name\":\"j\",\"parent\":\"p\",\"child\":\"c\",\"parent_offset\":[0,0,-0.4],"
    "\"child_offset\":[0,0,0],\"type\":\"ball\"}],\"sensors\":[]}";

static mocap_table *two_seg_table(size_t n, double t0, const double A[4], const double B[4], double lag) {
  static const char *const names[9] = {"time", "p.qw", "p.qx", "p.qy", "p.qz", "c.qw", "c.qx", "c.qy", "c.qz"};
  mocap_table *t = NULL;
  ck_assert_int_eq(mocap_table_create(n, 9, names, &t), MOCAP_OK);
  for (size_t k = 0; k < n; ++k) {
    double time = t0 + 0.01 * (double)k, q[4], tmp[4], qp[4], qc[4];
    /* A moving parent: only the relative rotation matters. */
    double pp[3] = {0.3 * sin(time), 0.2 * cos(0.5 * time), 0.1 * time};
    mocap_quat_exp(pp, qp);
    motion_quat(time + lag, q);
    mocap_quat_mul(A, q, tmp);
    mocap_quat_mul(tmp, B, q); /* q^{PC} = A R(t + lag) B */
    mocap_quat_mul(qp, q, qc);
    double *row = t->data + k * 9;
    row[0] = time;
    memcpy(row + 1, qp, sizeof qp);
    memcpy(row + 5, qc, sizeof qc);
  }
  return t;
}

static void check_lag(double lag) {
  mocap_body *body = NULL;
  mocap_error err;
  ck_assert_int_eq(mocap_body_parse(TWO_SEG, "two", &body, &err), MOCAP_OK);
  double I[4] = {1, 0, 0, 0}, pa[3] = {0.4, 0.2, -0.9}, pb[3] = {1.1, -0.5, 0.2}, A[4], B[4];
  mocap_quat_exp(pa, A);
  mocap_quat_exp(pb, B);
  mocap_table *te = two_seg_table(500, 0.0, I, I, 0.0); /* 0 .. 4.99 s */
  mocap_table *tr = two_seg_table(300, 1.0, A, B, lag); /* 1 .. 3.99 s */
  mocap_eval_series *se = NULL, *sr = NULL;
  ck_assert_msg(mocap_eval_series_from_segments(body, te, "est", &se, &err) == MOCAP_OK, "%s", err.msg);
  ck_assert_msg(mocap_eval_series_from_segments(body, tr, "ref", &sr, &err) == MOCAP_OK, "%s", err.msg);
  mocap_eval_options o = mocap_eval_options_default();
  mocap_eval_result *res = NULL;
  ck_assert_msg(mocap_eval_run(body, se, sr, NULL, 0, &o, &res, &err) == MOCAP_OK, "%s", err.msg);
  printf("lag %+.2f s: found %+.17g s, |A error| %.3g rad, |B error| %.3g rad, RMSE %.3g deg\n", lag, res->lag_s,
         mocap_quat_angle_between(res->A, A), mocap_quat_angle_between(res->B, B), res->total_rmse_deg);
  ck_assert_double_eq_tol(res->lag_s, lag, 1e-12);
  ck_assert_uint_eq(res->n_lags, 11);
  ck_assert_uint_eq(res->n_rows, 300);
  ck_assert_double_lt(mocap_quat_angle_between(res->A, A), TOL_ALIGN_RAD);
  ck_assert_double_lt(mocap_quat_angle_between(res->B, B), TOL_ALIGN_RAD);
  for (int a = 0; a < 3; ++a) {
    ck_assert_double_lt(res->rmse_deg[a], 1e-6);
    ck_assert_double_gt(res->correlation[a], 0.999999);
  }
  /* Every other lag scores worse. */
  for (size_t k = 0; k < res->n_lags; ++k)
    if (fabs(res->lags[k] - lag) > 1e-9) ck_assert_double_gt(res->lag_rmse_deg[k], 100 * res->total_rmse_deg);
  mocap_eval_result_destroy(&res);
  ck_assert_ptr_null(res);
  /* Without alignment the constant rotations are an error of tens of degrees. */
  o.align = MOCAP_EVAL_ALIGN_NONE;
  ck_assert_int_eq(mocap_eval_run(body, se, sr, NULL, 0, &o, &res, &err), MOCAP_OK);
  ck_assert_double_gt(res->total_rmse_deg, 10);
  mocap_eval_result_destroy(&res);
  mocap_eval_series_destroy(&se);
  mocap_eval_series_destroy(&sr);
  mocap_table_destroy(&te);
  mocap_table_destroy(&tr);
  mocap_body_destroy(&body);
}

START_TEST(test_lag_and_alignment_recovered) {
  check_lag(0.03);
  check_lag(-0.02);
  check_lag(0.0);
}
END_TEST

/* ------------------------------------------------ simulated truth, noise */

START_TEST(test_truth_vs_itself) {
  mocap_body *body = load_lower_body();
  char *seg = sim_file("truth_segments.tsv"), *ang = sim_file("truth_joint_angles.tsv");
  mocap_table *ts = read_table(seg), *ta = read_table(ang);
  mocap_eval_series *ss = NULL, *sa = NULL;
  mocap_error err;
  ck_assert_int_eq(mocap_eval_series_from_segments(body, ts, seg, &ss, &err), MOCAP_OK);
  ck_assert_int_eq(mocap_eval_series_from_angles(body, ta, ang, &sa, &err), MOCAP_OK);
  static const mocap_eval_align aligns[3] = {MOCAP_EVAL_ALIGN_JOINT, MOCAP_EVAL_ALIGN_NONE, MOCAP_EVAL_ALIGN_OFFSET};
  const mocap_eval_series *pairs[3][2] = {{ss, sa}, {sa, sa}, {ss, ss}};
  for (int pi = 0; pi < 3; ++pi)
    for (int ai = 0; ai < 3; ++ai) {
      mocap_eval_options o = mocap_eval_options_default();
      o.align = aligns[ai];
      mocap_eval_result *res = NULL;
      ck_assert_msg(mocap_eval_run(body, pairs[pi][0], pairs[pi][1], NULL, 0, &o, &res, &err) == MOCAP_OK, "%s",
                    err.msg);
      ck_assert_double_eq(res->lag_s, 0.0);
      ck_assert_uint_eq(res->n_joints, body->n_joints);
      ck_assert_uint_eq(res->n_rows, ta->n_rows - 10); /* +-0.05 s of lag margin at 100 Hz */
      for (size_t i = 0; i < 3 * res->n_joints; ++i) {
        ck_assert_double_lt(res->rmse_deg[i], TOL_SELF_DEG);
        ck_assert_double_lt(res->max_abs_deg[i], TOL_SELF_DEG);
      }
      /* Two angle tables: the joint alignment falls back to offsets. */
      if (pi == 1 && ai == 0) ck_assert_int_eq(res->align, MOCAP_EVAL_ALIGN_OFFSET);
      if (pi != 1 && ai == 0) ck_assert_int_eq(res->align, MOCAP_EVAL_ALIGN_JOINT);
      int kf = mocap_body_find_joint(body, "r_knee");
      ck_assert_double_gt(res->correlation[3 * kf], 0.999999);
      mocap_eval_result_destroy(&res);
    }
  mocap_eval_series_destroy(&ss);
  mocap_eval_series_destroy(&sa);
  mocap_table_destroy(&ts);
  mocap_table_destroy(&ta);
  mocap_body_destroy(&body);
  free(seg);
  free(ang);
}
END_TEST

/* A copy with +-d on alternate rows: RMSE d without alignment; with offsets,
 * sqrt(d^2 - m^2) where m is the mean of the noise. */
START_TEST(test_noisy_copy) {
  const double d = 0.5;
  mocap_body *body = load_lower_body();
  char *ang = sim_file("truth_joint_angles.tsv");
  mocap_table *ta = read_table(ang), *tn = read_table(ang);
  for (size_t r = 0; r < tn->n_rows; ++r)
    for (size_t c = 1; c < tn->n_cols; ++c) *mocap_table_at(tn, r, c) += (r % 2 ? -d : d);
  mocap_eval_series *sa = NULL, *sn = NULL;
  mocap_error err;
  ck_assert_int_eq(mocap_eval_series_from_angles(body, ta, "truth", &sa, &err), MOCAP_OK);
  ck_assert_int_eq(mocap_eval_series_from_angles(body, tn, "noisy", &sn, &err), MOCAP_OK);
  mocap_eval_options o = mocap_eval_options_default();
  o.align = MOCAP_EVAL_ALIGN_NONE;
  o.max_lag_s = 0;
  mocap_eval_result *res = NULL;
  ck_assert_int_eq(mocap_eval_run(body, sn, sa, NULL, 0, &o, &res, &err), MOCAP_OK);
  ck_assert_uint_eq(res->n_rows, ta->n_rows);
  for (size_t i = 0; i < 3 * res->n_joints; ++i) {
    ck_assert_double_eq_tol(res->rmse_deg[i], d, 1e-9);
    ck_assert_double_eq_tol(res->max_abs_deg[i], d, 1e-9);
  }
  mocap_eval_result_destroy(&res);
  /* A time window keeps the reference rows inside it (both ends). */
  o.t_from = 1.0;
  o.t_to = 2.0;
  ck_assert_int_eq(mocap_eval_run(body, sn, sa, NULL, 0, &o, &res, &err), MOCAP_OK);
  ck_assert_uint_eq(res->n_rows, 101);
  ck_assert_double_eq_tol(*mocap_table_at(res->reference_angles, 0, 0), 1.0, 1e-9);
  ck_assert_double_eq_tol(*mocap_table_at(res->reference_angles, 100, 0), 2.0, 1e-9);
  mocap_eval_result_destroy(&res);
  o.t_from = -INFINITY;
  o.t_to = INFINITY;
  o.align = MOCAP_EVAL_ALIGN_OFFSET;
  ck_assert_int_eq(mocap_eval_run(body, sn, sa, NULL, 0, &o, &res, &err), MOCAP_OK);
  size_t n = res->n_rows, n_plus = (n + 1) / 2;
  double m = d * ((double)n_plus - (double)(n - n_plus)) / (double)n;
  for (size_t i = 0; i < 3 * res->n_joints; ++i) {
    ck_assert_double_eq_tol(res->rmse_deg[i], sqrt(d * d - m * m), 1e-9);
    ck_assert_double_eq_tol(res->offset_deg[i], m, 1e-9);
  }
  mocap_eval_result_destroy(&res);
  mocap_eval_series_destroy(&sa);
  mocap_eval_series_destroy(&sn);
  mocap_table_destroy(&ta);
  mocap_table_destroy(&tn);
  mocap_body_destroy(&body);
  free(ang);
}
END_TEST

/* ------------------------------------------------------------ errors */

START_TEST(test_eval_errors) {
  mocap_body *body = load_lower_body();
  char *seg = sim_file("truth_segments.tsv");
  mocap_table *ts = read_table(seg);
  mocap_eval_series *se = NULL, *sr = NULL;
  mocap_error err;
  ck_assert_int_eq(mocap_eval_series_from_segments(body, ts, seg, &se, &err), MOCAP_OK);
  /* A reference without r_foot: its joint is named in the error. */
  mocap_table *tr = read_table(seg);
  int c = mocap_table_find(tr, "r_foot.qw");
  ck_assert_int_ge(c, 0);
  free(tr->names[c]);
  tr->names[c] = strdup("r_toe.qw");
  free(tr->names[c + 1]);
  tr->names[c + 1] = strdup("r_toe.qx");
  free(tr->names[c + 2]);
  tr->names[c + 2] = strdup("r_toe.qy");
  free(tr->names[c + 3]);
  tr->names[c + 3] = strdup("r_toe.qz");
  ck_assert_int_eq(mocap_eval_series_from_segments(body, tr, "ref.tsv", &sr, &err), MOCAP_OK);
  mocap_eval_result *res = NULL;
  ck_assert_int_eq(mocap_eval_run(body, se, sr, NULL, 0, NULL, &res, &err), MOCAP_E_PARSE);
  ck_assert_ptr_null(res);
  ck_assert_str_eq(err.msg, "ref.tsv: no orientation of segment 'r_foot' (joint r_ankle)");
  /* The other joints can still be evaluated. */
  int knee = mocap_body_find_joint(body, "r_knee");
  ck_assert_int_eq(mocap_eval_run(body, se, sr, &knee, 1, NULL, &res, &err), MOCAP_OK);
  ck_assert_uint_eq(res->n_joints, 1);
  mocap_eval_result_destroy(&res);
  mocap_eval_series_destroy(&sr);
  /* Time ranges that do not overlap. */
  for (size_t r = 0; r < tr->n_rows; ++r) *mocap_table_at(tr, r, 0) += 100.0;
  ck_assert_int_eq(mocap_eval_series_from_segments(body, ts, "ref.tsv", &sr, &err), MOCAP_OK);
  for (size_t r = 0; r < sr->n_rows; ++r) sr->time[r] += 100.0;
  ck_assert_int_eq(mocap_eval_run(body, se, sr, NULL, 0, NULL, &res, &err), MOCAP_E_PARSE);
  ck_assert_ptr_nonnull(strstr(err.msg, "ref.tsv: time ranges do not overlap"));
  mocap_eval_series_destroy(&sr);
  /* Overlapping by less than the lag margin. */
  ck_assert_int_eq(mocap_eval_series_from_segments(body, ts, "ref.tsv", &sr, &err), MOCAP_OK);
  double span = sr->time[sr->n_rows - 1] - sr->time[0];
  for (size_t r = 0; r < sr->n_rows; ++r) sr->time[r] += span - 0.02;
  ck_assert_int_eq(mocap_eval_run(body, se, sr, NULL, 0, NULL, &res, &err), MOCAP_E_PARSE);
  ck_assert_ptr_nonnull(strstr(err.msg, "do not overlap enough"));
  /* Options say what is wrong. */
  mocap_eval_options o = mocap_eval_options_default();
  o.max_lag_s = -1;
  ck_assert_int_eq(mocap_eval_run(body, se, sr, NULL, 0, &o, &res, &err), MOCAP_E_INVALID);
  ck_assert_ptr_nonnull(strstr(err.msg, "max_lag_s"));
  o = mocap_eval_options_default();
  o.t_from = 3;
  o.t_to = 2;
  ck_assert_int_eq(mocap_eval_options_validate(&o, &err), MOCAP_E_INVALID);
  mocap_eval_series_destroy(&sr);
  /* A table that is not increasing in time. */
  *mocap_table_at(tr, 5, 0) = *mocap_table_at(tr, 3, 0);
  ck_assert_int_eq(mocap_eval_series_from_segments(body, tr, "ref.tsv", &sr, &err), MOCAP_E_PARSE);
  ck_assert_ptr_null(sr);
  ck_assert_ptr_nonnull(strstr(err.msg, "ref.tsv: time: not increasing at row 6"));
  mocap_eval_series_destroy(&se);
  mocap_table_destroy(&ts);
  mocap_table_destroy(&tr);
  mocap_body_destroy(&body);
  free(seg);
}
END_TEST

/* ------------------------------------------------------------ the app */

START_TEST(test_app_evaluate) {
  char *seg = sim_file("truth_segments.tsv"), *ang = sim_file("truth_joint_angles.tsv"), *bvh = sim_file("a.bvh");
  char out[4200];
  snprintf(out, sizeof out, "%s/sim/ev", g_dir);
  ck_assert_int_eq(tu_run_app(NULL, "export --format bvh --body lower_body --segments %s --out %s -q", seg, bvh), 0);
  tu_app_expect(0, NULL, "evaluate --body lower_body --estimate %s --reference %s --out %s -q", bvh, ang, out);
  static const char *const files[4] = {"evaluation.tsv", "alignment.tsv", "estimate_joint_angles.tsv",
                                       "reference_joint_angles.tsv"};
  for (int i = 0; i < 4; ++i) {
    char p[4300];
    snprintf(p, sizeof p, "%s/%s", out, files[i]);
    ck_assert_msg(tu_exists(p), "%s missing", p);
  }
  char p[4300];
  snprintf(p, sizeof p, "%s/evaluation.tsv", out);
  char *text = tu_read_file(p);
  ck_assert_ptr_nonnull(text);
  ck_assert(strncmp(text, "joint\tangle\trmse_deg\tmax_abs_deg\tcorrelation\tlag_s\tn\t", 52) == 0);
  /* 6 joints x 3 angles, each RMSE 0 for the BVH of the truth. */
  int rows = 0;
  for (char *line = strchr(text, '\n'); line && line[1]; line = strchr(line + 1, '\n')) {
    char j[64], a[64];
    double rmse, mx;
    ck_assert_int_eq(sscanf(line + 1, "%63s %63s %lf %lf", j, a, &rmse, &mx), 4);
    ck_assert_double_lt(rmse, TOL_BVH_DEG);
    ++rows;
  }
  ck_assert_int_eq(rows, 18);
  free(text);
  /* The angle tables have the joint_angles.tsv layout. */
  snprintf(p, sizeof p, "%s/estimate_joint_angles.tsv", out);
  mocap_table *t = read_table(p);
  ck_assert_int_eq(mocap_table_find(t, "time"), 0);
  ck_assert_int_eq(mocap_table_find(t, "r_hip.flexion"), 1);
  ck_assert_int_eq(mocap_table_find(t, "l_ankle.rotation"), 18);
  mocap_table_destroy(&t);
  /* --joints and a --map file. */
  char map[4300];
  snprintf(map, sizeof map, "%s/sim/map.tsv", g_dir);
  ck_assert_int_eq(tu_write_file(map, "# bvh segment\nr_upper_leg r_upper_leg\nr_lower_leg r_lower_leg\n"), 0);
  tu_app_expect(0, NULL, "evaluate --body lower_body --estimate %s --reference %s --out %s --joints r_knee --map %s -q",
             bvh, seg, out, map);
  /* Errors: one line, exit 1 (input) or 2 (usage). */
  ck_assert_int_eq(tu_write_file(map, "RightKnee\n"), 0);
  tu_app_expect(1, "map.tsv:1: expected two names",
             "evaluate --body lower_body --estimate %s --reference %s --out %s --map %s", bvh, ang, out, map);
  ck_assert_int_eq(tu_write_file(map, "NoSuchJoint r_foot\n"), 0);
  tu_app_expect(1, "map: no BVH joint 'NoSuchJoint'",
             "evaluate --body lower_body --estimate %s --reference %s --out %s --map %s", bvh, ang, out, map);
  char badbvh[4300];
  snprintf(badbvh, sizeof badbvh, "%s/sim/bad.bvh", g_dir);
  ck_assert_int_eq(tu_write_file(badbvh, "HIERARCHY\nROOT pelvis\n{\n OFFSET 0 0 zero\n}\n"), 0);
  tu_app_expect(1, "bad.bvh:4: JOINT 'pelvis': expected a finite number, got 'zero'",
             "evaluate --body lower_body --estimate %s --reference %s --out %s", badbvh, ang, out);
  tu_app_expect(2, "no joint 'r_elbow'",
             "evaluate --body lower_body --estimate %s --reference %s --out %s --joints r_elbow", bvh, ang, out);
  tu_app_expect(2, NULL, "evaluate --body lower_body --estimate %s --reference %s --out %s --align best", bvh, ang, out);
  tu_app_expect(1, "do not overlap enough",
             "evaluate --body lower_body --estimate %s --reference %s --out %s --from 100 --to 200", bvh, ang, out);
  tu_app_expect(1, "neither segment orientations",
             "evaluate --body lower_body --estimate %s/sim/truth_bias.tsv --reference %s --out %s", g_dir, ang, out);
  free(seg);
  free(ang);
  free(bvh);
}
END_TEST

/* A Motion-BIDS reference (ORNT channels, a `time` LATENCY channel) made from
 * the truth's pelvis and right thigh: r_hip scores 0, r_knee is an error
 * naming the missing segment. */
START_TEST(test_app_motion_bids_reference) {
  char *seg = sim_file("truth_segments.tsv");
  char dir[4200], cmd[20000];
  snprintf(dir, sizeof dir, "%s/sim/ref", g_dir);
  snprintf(cmd, sizeof cmd,
           "mkdir -p %s && awk 'NR>1' %s | cut -f1,5-8,12-15 > %s/sub-x_tracksys-omc_motion.tsv && "
           "printf '{\"SamplingFrequency\": 100}\\n' > %s/sub-x_tracksys-omc_motion.json",
           dir, seg, dir, dir);
  ck_assert_int_eq(tu_run(cmd, NULL), 0);
  char chan[4300];
  snprintf(chan, sizeof chan, "%s/sub-x_tracksys-omc_channels.tsv", dir);
  ck_assert_int_eq(tu_write_file(chan,
                                 "name\tcomponent\ttype\ttracked_point\tunits\n"
                                 "time\tn/a\tLATENCY\tn/a\ts\n"
                                 "pelvis_quat_w\tquat_w\tORNT\tpelvis\tn/a\n"
                                 "pelvis_quat_x\tquat_x\tORNT\tpelvis\tn/a\n"
                                 "pelvis_quat_y\tquat_y\tORNT\tpelvis\tn/a\n"
                                 "pelvis_quat_z\tquat_z\tORNT\tpelvis\tn/a\n"
                                 "r_upper_leg_quat_w\tquat_w\tORNT\tr_upper_leg\tn/a\n"
                                 "r_upper_leg_quat_x\tquat_x\tORNT\tr_upper_leg\tn/a\n"
                                 "r_upper_leg_quat_y\tquat_y\tORNT\tr_upper_leg\tn/a\n"
                                 "r_upper_leg_quat_z\tquat_z\tORNT\tr_upper_leg\tn/a\n"),
                   0);
  char out[4300];
  snprintf(out, sizeof out, "%s/ev", dir);
  tu_app_expect(0, NULL,
             "evaluate --body lower_body --estimate %s --reference %s/sub-x_tracksys-omc_motion.tsv "
             "--out %s --joints r_hip -q",
             seg, dir, out);
  char p[4400];
  snprintf(p, sizeof p, "%s/evaluation.tsv", out);
  char *text = tu_read_file(p);
  ck_assert_ptr_nonnull(text);
  double rmse[3];
  char *line = strchr(text, '\n');
  for (int a = 0; a < 3; ++a) {
    ck_assert_ptr_nonnull(line);
    ck_assert_int_eq(sscanf(line + 1, "r_hip %*s %lf", &rmse[a]), 1);
    ck_assert_double_lt(rmse[a], TOL_SELF_DEG);
    line = strchr(line + 1, '\n');
  }
  free(text);
  tu_app_expect(1, "sub-x_tracksys-omc_motion.tsv: no ORNT channels of segment 'r_lower_leg' (joint r_knee)",
             "evaluate --body lower_body --estimate %s --reference %s/sub-x_tracksys-omc_motion.tsv "
             "--out %s --joints r_hip,r_knee",
             seg, dir, out);
  free(seg);
}
END_TEST

/* The shipped map file is the built-in MVN map. */
START_TEST(test_shipped_mvn_map) {
  const char *const *bn, *const *sn;
  size_t n = mocap_eval_mvn_map(&bn, &sn);
  ck_assert_uint_eq(n, 7);
  char *p = tu_src("models/mvn_lower_body_map.tsv");
  char *text = tu_read_file(p);
  ck_assert_ptr_nonnull(text);
  size_t found = 0;
  for (char *line = strtok(text, "\n"); line; line = strtok(NULL, "\n")) {
    char a[64], b[64];
    if (line[0] == '#' || sscanf(line, "%63s %63s", a, b) != 2) continue;
    ck_assert_uint_lt(found, n);
    ck_assert_str_eq(a, bn[found]);
    ck_assert_str_eq(b, sn[found]);
    ++found;
  }
  ck_assert_uint_eq(found, n);
  free(text);
  free(p);
}
END_TEST

/* A body whose joints have child offsets: each BVH joint sits at the joint
 * centre, p_C + R_C child_offset, and the OFFSETs are parent_offset minus
 * the parent's child_offset; a non-unit quaternion is an error. */
START_TEST(test_bvh_write_child_offsets) {
  const char *json =
      "{\"name\":\"three\",\"segments\":[{\"name\":\"a\"},{\"name\":\"b\"},{\"name\":\"c\"}],"
      "\"joints\":[{\"name\":\"ab\",\"parent\":\"a\",\"child\":\"b\",\"parent_offset\":[0.1,0.2,-0.3],"
      "\"child_offset\":[0.01,-0.02,0.05],\"type\":\"ball\"},"
      "{\"name\":\"bc\",\"parent\":\"b\",\"child\":\"c\",\"parent_offset\":[0,0.03,-0.4],"
      "\"child_offset\":[0.02,0,0.04],\"type\":\"ball\"}],\"sensors\":[]}";
  mocap_body *body = NULL;
  mocap_error err;
  ck_assert_msg(mocap_body_parse(json, "three", &body, &err) == MOCAP_OK, "%s", err.msg);
  const size_t n = 50;
  double *q = malloc(n * 3 * 4 * sizeof *q), *pos = malloc(n * 3 * 3 * sizeof *pos), *times = malloc(n * sizeof *times);
  for (size_t k = 0; k < n; ++k) {
    times[k] = 0.02 * (double)k;
    for (int s = 0; s < 3; ++s) motion_quat(times[k] * (1 + s) + s, q + (k * 3 + (size_t)s) * 4);
    double root[3] = {0.5 * times[k], 0.1, 0.9};
    mocap_body_forward_kinematics(body, q + k * 12, root, pos + k * 9);
  }
  static const char *const names[3] = {"a", "b", "c"};
  mocap_table *t = NULL;
  ck_assert_int_eq(mocap_table_from_poses(n, 3, names, times, pos, q, &t), MOCAP_OK);
  char *dir = tu_mkdtemp(), *path = tu_path(dir, "three.bvh");
  ck_assert_msg(mocap_bvh_write(body, t, "three.tsv", 1.0, path, &err) == MOCAP_OK, "%s", err.msg);
  mocap_bvh *b = NULL;
  ck_assert_msg(mocap_bvh_load(path, &b, &err) == MOCAP_OK, "%s", err.msg);
  ck_assert_double_eq_tol(b->frame_time, 0.02, 1e-12);
  /* OFFSET of c: (0, 0.03, -0.4) - (0.01, -0.02, 0.05) in BVH axes (y, z, x). */
  ck_assert_double_eq_tol(b->joints[2].offset[0], 0.05, 1e-9);
  ck_assert_double_eq_tol(b->joints[2].offset[1], -0.45, 1e-9);
  ck_assert_double_eq_tol(b->joints[2].offset[2], -0.01, 1e-9);
  double gq[12], gp[9], worst = 0, worst_deg = 0;
  for (size_t k = 0; k < n; ++k) {
    mocap_bvh_frame_pose(b, k, gq, gp);
    for (int s = 0; s < 3; ++s) {
      const double *qs = q + (k * 3 + (size_t)s) * 4, *ps = pos + (k * 3 + (size_t)s) * 3;
      double c[3] = {ps[0], ps[1], ps[2]};
      int j = body->segments[s].parent_joint;
      if (j >= 0) {
        double r[3];
        mocap_quat_rotate(qs, body->joints[j].child_offset, r);
        for (int a = 0; a < 3; ++a) c[a] += r[a];
      }
      double d[3] = {gp[3 * s] - c[1], gp[3 * s + 1] - c[2], gp[3 * s + 2] - c[0]};
      for (int a = 0; a < 3; ++a) worst = fmax(worst, fabs(d[a]));
      double ql[4];
      mocap_bvh_to_local(gq + 4 * s, ql);
      worst_deg = fmax(worst_deg, mocap_quat_angle_between(ql, qs) * MOCAP_RAD2DEG);
    }
  }
  ck_assert_double_lt(worst, 1e-6);
  ck_assert_double_lt(worst_deg, TOL_BVH_DEG);
  mocap_bvh_destroy(&b);
  /* Not a unit quaternion: the row is named, nothing is written. */
  *mocap_table_at(t, 7, (size_t)mocap_table_find(t, "b.qw")) = 3.0;
  char *path2 = tu_path(dir, "bad.bvh");
  ck_assert_int_eq(mocap_bvh_write(body, t, "three.tsv", 1.0, path2, &err), MOCAP_E_PARSE);
  ck_assert_msg(strncmp(err.msg, "three.tsv:9: segment 'b': not a unit quaternion (norm 3.0", 57) == 0, "%s", err.msg);
  ck_assert(!tu_exists(path2));
  free(path2);
  mocap_table_destroy(&t);
  free(q);
  free(pos);
  free(times);
  free(path);
  char cmd[4200];
  snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
  tu_run(cmd, NULL);
  free(dir);
  mocap_body_destroy(&body);
}
END_TEST

/* ------------------------------------------------------------ real data */

START_TEST(test_real_mvn_vs_vicon) {
  const char *sh = tu_shared_dir();
  if (!sh) {
    tu_skip("no shared data folder (../shared/data), real MVN vs Vicon not scored");
    return;
  }
  char bvh_path[4200], ref_path[4200];
  snprintf(bvh_path, sizeof bvh_path, "%s/data/neura-sparse-s02-walk1/xsens/S02-Trial-Walk-1.bvh", sh);
  snprintf(ref_path, sizeof ref_path,
           "%s/data/neura-sparse-s02-walk1/reference/sub-S02_task-walk_run-1_tracksys-omc_motion.tsv", sh);
  if (!tu_exists(bvh_path) || !tu_exists(ref_path)) {
    tu_skip("%s or the reference is absent", bvh_path);
    return;
  }
  mocap_error err;
  mocap_bvh *b = NULL;
  ck_assert_msg(mocap_bvh_load(bvh_path, &b, &err) == MOCAP_OK, "%s", err.msg);
  ck_assert_uint_eq(b->n_frames, 2503);
  ck_assert_double_eq_tol(b->frame_time, 0.01, 1e-12);
  static const char *const names[] = {"Hips",    "RightHip", "RightKnee", "RightAnkle",
                                      "LeftHip", "LeftKnee", "LeftAnkle"};
  for (size_t i = 0; i < 7; ++i) ck_assert_int_ge(mocap_bvh_find_joint(b, names[i]), 0);
  ck_assert_int_eq(b->joints[mocap_bvh_find_joint(b, "RightKnee")].parent, mocap_bvh_find_joint(b, "RightHip"));
  mocap_body *body = load_lower_body();
  mocap_channels *ch = NULL;
  ck_assert_msg(mocap_channels_load(ref_path, &ch, &err) == MOCAP_OK, "%s", err.msg);
  mocap_eval_series *se = NULL, *sr = NULL;
  ck_assert_msg(mocap_eval_series_from_bvh(body, b, NULL, NULL, 0, &se, &err) == MOCAP_OK, "%s", err.msg);
  ck_assert_msg(mocap_eval_series_from_channels(body, ch, ref_path, &sr, &err) == MOCAP_OK, "%s", err.msg);
  ck_assert_double_eq_tol(sr->time[0], 11.19, 1e-9);
  int rk = mocap_body_find_joint(body, "r_knee"), lk = mocap_body_find_joint(body, "l_knee");
  double rmse[2][2];
  for (int ai = 0; ai < 2; ++ai) {
    mocap_eval_options o = mocap_eval_options_default();
    o.align = ai == 0 ? MOCAP_EVAL_ALIGN_JOINT : MOCAP_EVAL_ALIGN_NONE;
    mocap_eval_result *res = NULL;
    ck_assert_msg(mocap_eval_run(body, se, sr, NULL, 0, &o, &res, &err) == MOCAP_OK, "%s", err.msg);
    ck_assert_uint_eq(res->n_rows, 955);
    rmse[ai][0] = res->rmse_deg[3 * rk];
    rmse[ai][1] = res->rmse_deg[3 * lk];
    printf(
        "MVN BVH vs Vicon, align %s: lag %+.2f s, knee flexion RMSE right %.2f deg, left %.2f deg "
        "(correlation %.3f, %.3f), total %.2f deg\n",
        ai == 0 ? "joint" : "none", res->lag_s, rmse[ai][0], rmse[ai][1], res->correlation[3 * rk],
        res->correlation[3 * lk], res->total_rmse_deg);
    /* Knee flexion during walking is well tracked by MVN either way. */
    ck_assert_double_gt(res->correlation[3 * rk], 0.95);
    ck_assert_double_gt(res->correlation[3 * lk], 0.95);
    ck_assert_double_lt(rmse[ai][0], 10);
    ck_assert_double_lt(rmse[ai][1], 10);
    mocap_eval_result_destroy(&res);
  }
  /* The alignment can only lower the total error it minimises; here it also
   * lowers each knee's flexion error. */
  ck_assert_double_lt(rmse[0][0], rmse[1][0]);
  ck_assert_double_lt(rmse[0][1], rmse[1][1]);
  mocap_eval_series_destroy(&se);
  mocap_eval_series_destroy(&sr);
  mocap_channels_destroy(&ch);
  mocap_bvh_destroy(&b);
  mocap_body_destroy(&body);
}
END_TEST

/* ---- inclination (one sensor, BROAD's measure) --------------------------- */

/* Tolerance of exact inclination angles, rad. */
#define TOL_INCL_RAD 1e-12
/* A lag recovered by the grid search and its parabola, s (a tenth of the
 * 10 ms grid). */
#define TOL_INCL_LAG_S 1e-3

/* Rz(psi) (x) q: the same inclination whatever psi; Exp(theta n_h) (x) q
 * with n_h horizontal: an inclination error of theta, up to pi. */
START_TEST(test_inclination_angle) {
  double q[4], qe[4], r[4], phi[3] = {0.3, -1.1, 0.7};
  mocap_quat_exp(phi, q);
  for (int i = 0; i < 8; ++i) {
    double psi = -3.0 + 0.8 * i, z[3] = {0, 0, psi};
    mocap_quat_exp(z, r);
    mocap_quat_mul(r, q, qe);
    ck_assert_double_lt(mocap_eval_inclination_angle(q, qe), TOL_INCL_RAD);
    double th = 0.44 * i, n[3] = {th * cos(psi), th * sin(psi), 0.0};
    mocap_quat_exp(n, r);
    mocap_quat_mul(r, q, qe);
    ck_assert_double_eq_tol(mocap_eval_inclination_angle(q, qe), th, 1e-9);
  }
  /* Upside down: pi; not a unit quaternion: normalised; zero: NaN. */
  double flip[3] = {3.14159265358979323846, 0, 0};
  mocap_quat_exp(flip, r);
  mocap_quat_mul(r, q, qe);
  ck_assert_double_eq_tol(mocap_eval_inclination_angle(q, qe), 3.14159265358979323846, 1e-9);
  for (int c = 0; c < 4; ++c) qe[c] = 2.0 * q[c];
  ck_assert_double_lt(mocap_eval_inclination_angle(q, qe), TOL_INCL_RAD);
  double zero[4] = {0, 0, 0, 0};
  ck_assert(isnan(mocap_eval_inclination_angle(q, zero)));
}
END_TEST

/* A reference track of n rows at 100 Hz following motion_quat, and an
 * estimate of it late by lag_s, tilted by tilt (rad about L's x) and turned
 * by a constant heading. */
static mocap_eval_track *incl_track(size_t n, double dt, double lag_s, double tilt, int with_mask) {
  mocap_eval_track *t = NULL;
  ck_assert_int_eq(mocap_eval_track_create(n, with_mask, "imu", "test", &t), MOCAP_OK);
  double rz[4], rx[4], r[4], z[3] = {0, 0, 1.2}, x[3] = {tilt, 0, 0};
  mocap_quat_exp(z, rz);
  mocap_quat_exp(x, rx);
  mocap_quat_mul(rx, rz, r);
  for (size_t k = 0; k < n; ++k) {
    double q[4];
    t->time[k] = (double)k * dt;
    motion_quat(t->time[k] - lag_s, q);
    mocap_quat_mul(r, q, t->quat + 4 * k);
  }
  return t;
}

START_TEST(test_inclination_run) {
  mocap_error err;
  mocap_eval_track *ref = incl_track(500, 0.01, 0.0, 0.0, 1), *est = incl_track(200, 0.025, 0.0, 0.0, 0);
  mocap_eval_inclination *r = NULL;
  /* Itself at another rate and heading: 0 (up to the slerp between rows). */
  ck_assert_int_eq(mocap_eval_inclination_run(est, ref, NULL, &r, &err), MOCAP_OK);
  ck_assert_double_lt(r->rmse_deg, 0.05);
  ck_assert_double_eq(r->lag_s, 0.0);
  ck_assert_uint_eq(r->n_used + r->n_no_estimate, 500);
  ck_assert_uint_eq(r->n_no_estimate, 500 - 498); /* the estimate ends at 4.975 s */
  mocap_eval_inclination_destroy(&r);
  mocap_eval_track_destroy(&est);
  /* A constant tilt of 2 deg: RMSE, mean and max all 2 deg. */
  est = incl_track(500, 0.01, 0.0, 2.0 * 3.14159265358979323846 / 180.0, 0);
  /* The mask and missing references: left out and counted. */
  for (size_t k = 0; k < 100; ++k) ref->mask[k] = 0;
  for (size_t k = 200; k < 210; ++k) ref->quat[4 * k + 1] = NAN;
  ck_assert_int_eq(mocap_eval_inclination_run(est, ref, NULL, &r, &err), MOCAP_OK);
  ck_assert_double_eq_tol(r->rmse_deg, 2.0, 1e-9);
  ck_assert_double_eq_tol(r->mean_deg, 2.0, 1e-9);
  ck_assert_double_eq_tol(r->max_deg, 2.0, 1e-9);
  ck_assert_uint_eq(r->n_masked, 100);
  ck_assert_uint_eq(r->n_no_reference, 10);
  ck_assert_uint_eq(r->n_used, 390);
  ck_assert(!r->used[5] && r->used[150] && !r->used[205]);
  ck_assert(isfinite(r->error_deg[5]) && isnan(r->error_deg[205])); /* the series covers the masked rows too */
  /* The per-row file: a header, one row per reference row, n/a where unknown. */
  char *dir = tu_mkdtemp(), *path = tu_path(dir, "inclination_error.tsv");
  ck_assert_int_eq(mocap_eval_inclination_write(r, path, &err), MOCAP_OK);
  char *text = tu_read_file(path);
  ck_assert_ptr_nonnull(text);
  double t0, e0;
  int u0;
  ck_assert(strncmp(text, "time\tused\terror_deg\n", 20) == 0);
  ck_assert_int_eq(sscanf(text + 20, "%lf %d %lf", &t0, &u0, &e0), 3);
  ck_assert(t0 == 0.0 && u0 == 0);
  ck_assert_double_eq_tol(e0, 2.0, 1e-6);
  ck_assert_ptr_nonnull(strstr(text, "\t0\tn/a\n"));
  free(text);
  mocap_eval_inclination_destroy(&r);
  mocap_eval_track_destroy(&est);
  /* A late estimate (13 ms, between grid points): lag 0 has an error, the
   * lag search finds the lag and no error. */
  est = incl_track(500, 0.01, 0.013, 0.0, 0);
  mocap_eval_inclination_options o = mocap_eval_inclination_options_default();
  ck_assert_double_eq(o.max_lag_s, 0.0);
  o.max_lag_s = 0.05;
  ck_assert_int_eq(mocap_eval_inclination_run(est, ref, &o, &r, &err), MOCAP_OK);
  ck_assert_double_eq_tol(r->lag_s, 0.013, TOL_INCL_LAG_S);
  ck_assert_double_lt(r->rmse_deg, 0.1 * r->rmse_lag0_deg);
  ck_assert_double_gt(r->rmse_lag0_deg, 0.1);
  mocap_eval_inclination_destroy(&r);
  /* Errors: options, times, no overlap. */
  o.max_lag_s = -1;
  ck_assert_int_eq(mocap_eval_inclination_run(est, ref, &o, &r, &err), MOCAP_E_INVALID);
  ck_assert_ptr_null(r);
  ck_assert_ptr_nonnull(strstr(err.msg, "max_lag_s"));
  for (size_t k = 0; k < 500; ++k) est->time[k] += 100.0;
  ck_assert_int_eq(mocap_eval_inclination_run(est, ref, NULL, &r, &err), MOCAP_E_INVALID);
  ck_assert_ptr_nonnull(strstr(err.msg, "do not overlap"));
  est->time[7] = est->time[6];
  ck_assert_int_eq(mocap_eval_inclination_run(est, ref, NULL, &r, &err), MOCAP_E_PARSE);
  ck_assert_ptr_nonnull(strstr(err.msg, "test: time: not increasing at row 8"));
  ck_assert_int_eq(mocap_eval_inclination_run(NULL, ref, NULL, &r, &err), MOCAP_E_INVALID);
  mocap_eval_inclination_destroy(&r); /* NULL: a no-op */
  mocap_eval_track_destroy(&est);
  mocap_eval_track_destroy(&ref);
  mocap_eval_track_destroy(&ref); /* NULLed: a no-op */
  free(path);
  char cmd[4200];
  snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
  tu_run(cmd, NULL);
  free(dir);
}
END_TEST

/* Tracks from a pose table and from Motion-BIDS channels, and their errors. */
START_TEST(test_inclination_tracks) {
  mocap_error err;
  mocap_eval_track *t = NULL;
  const char *names[9] = {"time", "a.qw", "a.qx", "a.qy", "a.qz", "b.qw", "b.qx", "b.qy", "b.qz"};
  mocap_table *tab = NULL;
  ck_assert_int_eq(mocap_table_create(3, 9, names, &tab), MOCAP_OK);
  for (size_t r = 0; r < 3; ++r) {
    tab->data[r * 9] = 0.1 * (double)r;
    tab->data[r * 9 + 1] = tab->data[r * 9 + 5] = 1.0;
  }
  ck_assert_int_eq(mocap_eval_track_from_table(tab, NULL, "x.tsv", &t, &err), MOCAP_E_PARSE);
  ck_assert_ptr_nonnull(strstr(err.msg, "x.tsv:1: more than one orientation ('a', 'b')"));
  ck_assert_int_eq(mocap_eval_track_from_table(tab, "c", "x.tsv", &t, &err), MOCAP_E_PARSE);
  ck_assert_ptr_nonnull(strstr(err.msg, "no column 'c.qw'"));
  ck_assert_int_eq(mocap_eval_track_from_table(tab, "b", "x.tsv", &t, &err), MOCAP_OK);
  ck_assert_uint_eq(t->n, 3);
  ck_assert_double_eq(t->time[2], 0.2);
  ck_assert_double_eq(t->quat[4], 1.0);
  ck_assert_str_eq(t->name, "b");
  ck_assert_ptr_null(t->mask);
  mocap_eval_track_destroy(&t);
  mocap_table_destroy(&tab);
  const char *one[5] = {"t", "a.qw", "a.qx", "a.qy", "a.qz"};
  ck_assert_int_eq(mocap_table_create(3, 5, one, &tab), MOCAP_OK);
  ck_assert_int_eq(mocap_eval_track_from_table(tab, NULL, "y.tsv", &t, &err), MOCAP_E_PARSE);
  ck_assert_ptr_nonnull(strstr(err.msg, "y.tsv:1: no 'time' column"));
  mocap_table_destroy(&tab);
  /* Channels: ORNT of tracked point "imu" with an n/a, a movement mask. */
  char *dir = tu_mkdtemp(), *mot = tu_path(dir, "sub-x_tracksys-omc_motion.tsv");
  char *chn = tu_path(dir, "sub-x_tracksys-omc_channels.tsv"), *js = tu_path(dir, "sub-x_tracksys-omc_motion.json");
  ck_assert_int_eq(tu_write_file(js, "{\"SamplingFrequency\": 50}\n"), 0);
  ck_assert_int_eq(tu_write_file(chn, "name\tcomponent\ttype\ttracked_point\tunits\n"
                                      "w\tquat_w\tORNT\timu\tn/a\nx\tquat_x\tORNT\timu\tn/a\n"
                                      "y\tquat_y\tORNT\timu\tn/a\nz\tquat_z\tORNT\timu\tn/a\n"
                                      "movement\tn/a\tMISC\tn/a\tn/a\n"),
                   0);
  ck_assert_int_eq(tu_write_file(mot, "n/a\tn/a\tn/a\tn/a\t0\n1\t0\t0\t0\t1\n1\t0\t0\t0\tn/a\n"), 0);
  mocap_channels *ch = NULL;
  ck_assert_int_eq(mocap_channels_load(mot, &ch, &err), MOCAP_OK);
  ck_assert_int_eq(mocap_eval_track_from_channels(ch, NULL, "movement", mot, &t, &err), MOCAP_OK);
  ck_assert_str_eq(t->name, "imu");
  ck_assert_double_eq(t->time[1], 0.02);
  ck_assert(isnan(t->quat[0]) && t->quat[4] == 1.0);
  ck_assert(t->mask[0] == 0 && t->mask[1] == 1 && t->mask[2] == 0);
  mocap_eval_track_destroy(&t);
  ck_assert_int_eq(mocap_eval_track_from_channels(ch, "imu", "moving", mot, &t, &err), MOCAP_E_PARSE);
  ck_assert_ptr_nonnull(strstr(err.msg, "no channel 'moving' (the mask)"));
  ck_assert_int_eq(mocap_eval_track_from_channels(ch, "box", NULL, mot, &t, &err), MOCAP_E_PARSE);
  ck_assert_ptr_nonnull(strstr(err.msg, "tracked point 'box': no ORNT channel of component quat_w"));
  ck_assert_ptr_null(t);
  mocap_channels_destroy(&ch);
  char cmd[4200];
  snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
  tu_run(cmd, NULL);
  free(dir), free(mot), free(chn), free(js);
}
END_TEST

/* Reads inclination.tsv: its header and one row for pelvis_imu. */
static void read_inclination(const char *path, double *rmse, double *lag, size_t *n, size_t *n_masked) {
  char *text = tu_read_file(path);
  ck_assert_ptr_nonnull(text);
  const char *head = "sensor\trmse_deg\tmean_deg\tmax_deg\tlag_s\trmse_lag0_deg\tn\tn_masked\tn_no_reference\tn_no_estimate\n";
  ck_assert(strncmp(text, head, strlen(head)) == 0);
  double mean, mx, r0;
  ck_assert_int_eq(sscanf(text + strlen(head), "pelvis_imu %lf %lf %lf %lf %lf %zu %zu", rmse, &mean, &mx, lag, &r0, n,
                          n_masked),
                   7);
  free(text);
}

/* mocap evaluate --inclination: the truth's sensor table against a
 * Motion-BIDS reference made from it gives 0; its errors. */
START_TEST(test_app_inclination) {
  char *sen = sim_file("truth_sensors.tsv");
  char dir[4200], cmd[20000], out[4300];
  snprintf(dir, sizeof dir, "%s/sim/incl", g_dir);
  /* Columns of truth_sensors.tsv: time, then per sensor px py pz qw qx qy qz vx vy vz. */
  snprintf(cmd, sizeof cmd,
           "mkdir -p %s && awk 'NR>1' %s | cut -f5-8 | awk -v OFS='\t' '{print $0, (NR > 50)}' "
           "> %s/sub-x_tracksys-omc_motion.tsv && "
           "printf '{\"SamplingFrequency\": 100}\\n' > %s/sub-x_tracksys-omc_motion.json",
           dir, sen, dir, dir);
  ck_assert_int_eq(tu_run(cmd, NULL), 0);
  char chan[4300];
  snprintf(chan, sizeof chan, "%s/sub-x_tracksys-omc_channels.tsv", dir);
  ck_assert_int_eq(tu_write_file(chan, "name\tcomponent\ttype\ttracked_point\tunits\n"
                                       "w\tquat_w\tORNT\tpelvis_imu\tn/a\nx\tquat_x\tORNT\tpelvis_imu\tn/a\n"
                                       "y\tquat_y\tORNT\tpelvis_imu\tn/a\nz\tquat_z\tORNT\tpelvis_imu\tn/a\n"
                                       "movement\tn/a\tMISC\tn/a\tn/a\n"),
                   0);
  snprintf(out, sizeof out, "%s/ev", dir);
  tu_app_expect(0, NULL, "evaluate --inclination --estimate %s --reference %s/sub-x_tracksys-omc_motion.tsv --out %s -q",
             sen, dir, out);
  char p[4400];
  snprintf(p, sizeof p, "%s/inclination.tsv", out);
  double rmse, lag;
  size_t n, n_masked;
  read_inclination(p, &rmse, &lag, &n, &n_masked);
  ck_assert_double_lt(rmse, 1e-6);
  ck_assert_uint_eq(n_masked, 50);
  snprintf(p, sizeof p, "%s/inclination_error.tsv", out);
  ck_assert(tu_exists(p));
  /* --mask none scores the first 50 rows too; --max-lag searches. */
  tu_app_expect(0, NULL,
             "evaluate --inclination --estimate %s --reference %s/sub-x_tracksys-omc_motion.tsv --out %s "
             "--mask none --max-lag 0.02 --sensor pelvis_imu -q",
             sen, dir, out);
  snprintf(p, sizeof p, "%s/inclination.tsv", out);
  read_inclination(p, &rmse, &lag, &n, &n_masked);
  ck_assert_uint_eq(n_masked, 0);
  ck_assert_double_lt(fabs(lag), 1e-3);
  /* Errors. */
  tu_app_expect(1, "tracked point 'nosuch': no ORNT channel",
             "evaluate --inclination --estimate %s --reference %s/sub-x_tracksys-omc_motion.tsv --out %s --sensor nosuch",
             sen, dir, out);
  tu_app_expect(1, "more than one orientation ('pelvis_imu', 'r_upper_leg_imu')",
             "evaluate --inclination --estimate %s --reference %s --out %s", sen, sen, out);
  tu_app_expect(1, "no channel 'moving' (the mask)",
             "evaluate --inclination --estimate %s --reference %s/sub-x_tracksys-omc_motion.tsv --out %s "
             "--sensor pelvis_imu --mask moving",
             sen, dir, out);
  tu_app_expect(2, "--joints and --map do not apply to --inclination",
             "evaluate --inclination --estimate %s --reference %s/sub-x_tracksys-omc_motion.tsv --out %s --joints r_knee",
             sen, dir, out);
  tu_app_expect(2, "--sensor and --mask need --inclination",
             "evaluate --body lower_body --estimate %s --reference %s --out %s --sensor pelvis_imu", sen, sen, out);
  tu_app_expect(2, "--reference is required", "evaluate --inclination --estimate %s --out %s", sen, out);
  /* All or nothing (docs/hardening.md): the failed runs left the last
   * result as it was and no temporary folder; an --out that cannot be made
   * fails before the work. */
  read_inclination(p, &rmse, &lag, &n, &n_masked);
  ck_assert_uint_eq(n_masked, 0);
  snprintf(cmd, sizeof cmd, "ls -a %s %s | grep -q 'tmp-'", dir, out);
  ck_assert_int_ne(tu_run(cmd, NULL), 0);
  tu_app_expect(1, "not a directory",
             "evaluate --inclination --estimate %s --reference %s/sub-x_tracksys-omc_motion.tsv --out %s/inclination.tsv/x",
             sen, dir, out);
  free(sen);
}
END_TEST

int main(void) {
  Suite *s = suite_create("evaluate");
  TCase *tb = tcase_create("bvh");
  tcase_add_test(tb, test_bvh_parse_channel_orders);
  tcase_add_test(tb, test_bvh_errors);
  tcase_add_test(tb, test_bvh_write_child_offsets);
  tcase_add_test(tb, test_shipped_mvn_map);
  suite_add_tcase(s, tb);
  TCase *ta = tcase_create("alignment");
  tcase_add_test(ta, test_fit_recovers_A_B);
  tcase_add_test(ta, test_lag_and_alignment_recovered);
  suite_add_tcase(s, ta);
  TCase *tc = tcase_create("simulated");
  tcase_add_unchecked_fixture(tc, sim_setup, sim_teardown);
  tcase_add_test(tc, test_bvh_roundtrip_angles);
  tcase_add_test(tc, test_export_errors);
  tcase_add_test(tc, test_truth_vs_itself);
  tcase_add_test(tc, test_noisy_copy);
  tcase_add_test(tc, test_eval_errors);
  tcase_add_test(tc, test_app_evaluate);
  tcase_add_test(tc, test_app_motion_bids_reference);
  tcase_add_test(tc, test_app_inclination);
  suite_add_tcase(s, tc);
  TCase *ti = tcase_create("inclination");
  tcase_add_test(ti, test_inclination_angle);
  tcase_add_test(ti, test_inclination_run);
  tcase_add_test(ti, test_inclination_tracks);
  suite_add_tcase(s, ti);
  TCase *tr = tcase_create("real");
  tcase_set_tags(tr, TU_SHARED_TAG);
  tcase_add_test(tr, test_real_mvn_vs_vicon);
  suite_add_tcase(s, tr);
  return tu_run_suite(s);
}
