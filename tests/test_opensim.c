/* test_opensim.c: the OpenSim / OpenSense files (opensim.h): the
 * orientations .sto written and read back, its layout against the
 * specification (docs/opensim.md), a file laid out as OpenSim writes one,
 * every error of the reader through the CLI, and the .mot's coordinates
 * checked by a reader of its own against the simulator's truth. */
#define _POSIX_C_SOURCE 200809L
#include <check.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "mocap/mocap.h"
#include "test_util.h"

/* Orientations after export and import, per quaternion component. */
#define TOL_ROUNDTRIP 1e-9
/* A .mot coordinate against the same joint's truth angle, deg. */
#define TOL_MOT_DEG 1e-9

static char *g_dir;

/* A full-body walk: every coordinate of the .mot has its segments. */
static void sim_setup(void) { g_dir = tu_sim_dir("--body full_body --duration 3 --seed 2"); }
static void sim_teardown(void) { tu_rm_tree(g_dir); }

static char *dir_file(const char *name) {
  char buf[4200];
  snprintf(buf, sizeof buf, "%s/%s", g_dir, name);
  return strdup(buf);
}

static mocap_table *read_table(const char *path) {
  mocap_table *t = NULL;
  mocap_error err;
  ck_assert_msg(mocap_table_read(path, &t, &err) == MOCAP_OK, "%s", err.msg);
  return t;
}

static double at(const mocap_table *t, size_t r, const char *col) {
  int c = mocap_table_find(t, col);
  ck_assert_msg(c >= 0, "no column %s", col);
  return t->data[r * t->n_cols + (size_t)c];
}

/* Largest difference of the quaternion columns of b from a's. */
static double quat_diff(const mocap_table *a, const mocap_table *b) {
  ck_assert_uint_eq(a->n_rows, b->n_rows);
  double worst = 0;
  size_t cols = 0;
  for (size_t c = 0; c < b->n_cols; ++c) {
    const char *nm = b->names[c];
    if (!strcmp(nm, "time")) continue;
    ++cols;
    for (size_t r = 0; r < b->n_rows; ++r) worst = fmax(worst, fabs(at(a, r, nm) - b->data[r * b->n_cols + c]));
  }
  ck_assert_uint_gt(cols, 0);
  for (size_t r = 0; r < b->n_rows; ++r) worst = fmax(worst, fabs(at(a, r, "time") - at(b, r, "time")));
  return worst;
}


START_TEST(test_sto_roundtrip) {
  char *seg = dir_file("sim/truth_segments.tsv"), *sto = dir_file("a_orientations.sto"), *back = dir_file("a.tsv");
  static const char *const axes[2] = {"z-up", "y-up"};
  mocap_table *ref = read_table(seg);
  for (int a = 0; a < 2; ++a) {
    tu_app_expect(0, NULL, "export --format sto --axes %s --segments %s --out %s -q", axes[a], seg, sto);
    tu_app_expect(0, NULL, "import --format sto --axes %s --out %s %s -q", axes[a], back, sto);
    mocap_table *t = read_table(back);
    ck_assert_uint_eq(t->n_cols, 1 + 4 * 23); /* every full_body segment, under its own name */
    double d = quat_diff(ref, t);
    fprintf(stderr, "sto round trip (%s): worst difference %.3g over %zu rows\n", axes[a], d, t->n_rows);
    ck_assert_msg(d <= TOL_ROUNDTRIP, "round trip %s: %.3g", axes[a], d);
    mocap_table_destroy(&t);
  }
  /* Read with the other frame than written: a different, still valid table. */
  tu_app_expect(0, NULL, "import --format sto --axes z-up --out %s %s -q", back, sto);
  mocap_table *t = read_table(back);
  ck_assert(quat_diff(ref, t) > 0.1);
  mocap_table_destroy(&t);
  /* Estimate vs the imported reference: mocap evaluate reads it. */
  char *ev = dir_file("ev");
  tu_app_expect(0, NULL, "import --format sto --axes y-up --out %s %s -q", back, sto);
  tu_app_expect(0, NULL, "evaluate --body full_body --estimate %s --reference %s --out %s -q", seg, back, ev);
  mocap_table_destroy(&ref);
  free(seg), free(sto), free(back), free(ev);
}
END_TEST

/* The header and cells as opensim-core's DelimFileAdapter writes them. */
START_TEST(test_sto_layout) {
  char *seg = dir_file("sim/truth_sensors.tsv"), *sto = dir_file("s_orientations.sto");
  tu_app_expect(0, NULL, "export --format sto --segments %s --out %s -q", seg, sto);
  char *text = tu_read_file(sto);
  ck_assert_ptr_nonnull(text);
  ck_assert_msg(!strncmp(text, "DataRate=100\nDataType=Quaternion\nversion=3\nOpenSimVersion=" MOCAP_OPENSIM_VERSION
                               "\nendheader\ntime\t",
                         strlen("DataRate=100\nDataType=Quaternion\nversion=3\nOpenSimVersion=" MOCAP_OPENSIM_VERSION
                                "\nendheader\ntime\t")),
                "header: %.200s", text);
  const char *labels = strstr(text, "endheader\n") + strlen("endheader\n");
  const char *eol = strchr(labels, '\n');
  char line[4096];
  snprintf(line, sizeof line, "%.*s", (int)(eol - labels), labels);
  /* Sensors carry OpenSim body names: femur_r_imu for r_upper_leg_imu. */
  static const char *const want[] = {"pelvis_imu", "torso_imu", "head_imu", "femur_r_imu", "tibia_l_imu", "calcn_r_imu",
                                     "humerus_l_imu", "radius_r_imu", "hand_l_imu"};
  for (size_t i = 0; i < sizeof want / sizeof want[0]; ++i) {
    char tab[64];
    snprintf(tab, sizeof tab, "\t%s", want[i]);
    ck_assert_msg(strstr(line, tab), "label %s missing: %s", want[i], line);
  }
  /* A data cell: the time, a tab, then four comma-separated numbers. */
  const char *row = eol + 1;
  double t, q[4];
  int used = 0;
  ck_assert_int_eq(sscanf(row, "%lf\t%lf,%lf,%lf,%lf%n", &t, &q[0], &q[1], &q[2], &q[3], &used), 5);
  ck_assert_double_eq_tol(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3], 1.0, 1e-12);
  free(text);
  free(seg), free(sto);
}
END_TEST

/* A file laid out as OpenSim writes one (opensim-core's
 * Applications/IK/test/quaternions_4_ik.sto: an empty name line, 16-digit
 * numbers, a time that does not start at 0, a torso IMU), with a blank line
 * before the labels (which OpenSim's reader skips) and CRLF. */
START_TEST(test_sto_opensim_layout) {
  char *p = dir_file("os_orientations.sto");
  const char *text =
      "\nDataRate=100.000000\nDataType=Quaternion\nversion=3\nOpenSimVersion=4.2\nendheader\n\n"
      "time\ttorso_imu\tpelvis_imu\ttibia_r_imu\tcalcn_l_imu\n"
      "417\t1,0,0,0\t0.7071067811865476,0,0,0.7071067811865476\t0.5,0.5,0.5,0.5\t0,1,0,0\r\n"
      "417.01\t1,0,0,0\t0.7071067811865476,0,0,0.7071067811865476\t0.5,0.5,0.5,0.5\t0,0,1,0\n\n";
  ck_assert_int_eq(tu_write_file(p, text), 0);
  mocap_table *t = NULL;
  mocap_error err;
  ck_assert_msg(mocap_opensim_sto_read(p, MOCAP_OPENSIM_Z_UP, &t, &err) == MOCAP_OK, "%s", err.msg);
  ck_assert_uint_eq(t->n_rows, 2);
  ck_assert_uint_eq(t->n_cols, 17);
  ck_assert_double_eq(at(t, 1, "time"), 417.01);
  ck_assert_double_eq(at(t, 0, "t8.qw"), 1.0);
  ck_assert_double_eq_tol(at(t, 0, "pelvis.qz"), sqrt(0.5), 1e-15);
  ck_assert_double_eq(at(t, 0, "r_lower_leg.qy"), 0.5);
  ck_assert_double_eq(at(t, 1, "l_foot.qy"), 1.0);
  mocap_table_destroy(&t);
  /* y-up: q^{LB} = q^{LG} q^{GB}; the ground's identity is q^{LG}. */
  ck_assert_msg(mocap_opensim_sto_read(p, MOCAP_OPENSIM_Y_UP, &t, &err) == MOCAP_OK, "%s", err.msg);
  ck_assert_double_eq_tol(at(t, 0, "t8.qw"), sqrt(0.5), 1e-15);
  ck_assert_double_eq_tol(at(t, 0, "t8.qx"), sqrt(0.5), 1e-15);
  mocap_table_destroy(&t);
  free(p);
}
END_TEST

/* Each malformed file: exit 1, one line naming the file and line. */
START_TEST(test_sto_errors) {
  char *p = dir_file("bad.sto"), *out = dir_file("bad.tsv");
  static const char *const H = "DataRate=100\nDataType=Quaternion\nversion=3\nOpenSimVersion=4.5\nendheader\n";
  struct {
    const char *body, *needle;
  } cases[] = {
      {"DataRate=100\nDataType=Quaternion\ntime\ta_imu\n0\t1,0,0,0\n", "bad.sto:4: a data row before 'endheader'"},
      {"DataRate=100\nDataType=Quaternion\n", "bad.sto:2: no 'endheader' line"},
      {"DataRate=100\nDataType=Vec3\nendheader\n", "bad.sto:2: DataType=Vec3: expected Quaternion"},
      {"DataRate=100\nendheader\ntime\ta_imu\n", "bad.sto:2: no DataType=Quaternion"},
      {"DataRate=fast\nDataType=Quaternion\nendheader\n", "bad.sto:1: DataRate: not a rate in Hz"},
      {NULL, "bad.sto:6: first column 'frame': expected 'time'"},
      {NULL, "bad.sto:6: column 'a_imu' appears twice"},
      {NULL, "bad.sto:6: columns 'femur_r_imu' and 'r_upper_leg_imu' both stand for 'r_upper_leg'"},
      {NULL, "bad.sto:8: 2 fields, the header has 3 columns"},
      {NULL, "bad.sto:7: more than 3 fields, the header has 3 columns"},
      {NULL, "bad.sto:7: column 'b_imu': expected a quaternion w,x,y,z (four finite numbers), got '1,0,0'"},
      {NULL, "bad.sto:7: column 'a_imu': expected a quaternion w,x,y,z (four finite numbers), got 'nan,0,0,0'"},
      {NULL, "bad.sto:7: column 'b_imu': quaternion norm 2, not a unit quaternion"},
      {NULL, "bad.sto:8: column 'time': 0 is not after 0"},
      {NULL, "bad.sto:7: column 'time': not a number: 'x'"},
      {NULL, "bad.sto:6: no data rows"},
      {NULL, "bad.sto:6: no IMU columns after 'time'"},
  };
  static const char *const tails[] = {
      "frame\ta_imu\n0\t1,0,0,0\n",
      "time\ta_imu\ta_imu\n0\t1,0,0,0\t1,0,0,0\n",
      "time\tfemur_r_imu\tr_upper_leg_imu\n0\t1,0,0,0\t1,0,0,0\n",
      "time\ta_imu\tb_imu\n0\t1,0,0,0\t1,0,0,0\n0.01\t1,0,0,0\n",
      "time\ta_imu\tb_imu\n0\t1,0,0,0\t1,0,0,0\t1,0,0,0\n",
      "time\ta_imu\tb_imu\n0\t1,0,0,0\t1,0,0\n",
      "time\ta_imu\tb_imu\n0\tnan,0,0,0\t1,0,0,0\n",
      "time\ta_imu\tb_imu\n0\t1,0,0,0\t2,0,0,0\n",
      "time\ta_imu\tb_imu\n0\t1,0,0,0\t1,0,0,0\n0\t1,0,0,0\t1,0,0,0\n",
      "time\ta_imu\tb_imu\nx\t1,0,0,0\t1,0,0,0\n",
      "time\ta_imu\tb_imu\n",
      "time\n0\n",
  };
  size_t n_tail = 0;
  for (size_t i = 0; i < sizeof cases / sizeof cases[0]; ++i) {
    char text[1024];
    if (cases[i].body)
      snprintf(text, sizeof text, "%s", cases[i].body);
    else
      snprintf(text, sizeof text, "%s%s", H, tails[n_tail++]);
    ck_assert_int_eq(tu_write_file(p, text), 0);
    remove(out);
    tu_app_expect(1, cases[i].needle, "import --format sto --out %s %s", out, p);
    ck_assert_msg(!tu_exists(out), "case %zu left an output", i);
  }
  ck_assert_uint_eq(n_tail, sizeof tails / sizeof tails[0]);
  /* Usage errors: exit 2. */
  tu_app_expect(2, "--axes: expected z-up or y-up", "import --format sto --axes up --out %s %s", out, p);
  tu_app_expect(2, "--format sto takes", "import --format sto --body lower_body --out %s %s", out, p);
  tu_app_expect(2, "--axes applies to --format sto only", "import --axes z-up --body lower_body --mapping m --out d x");
  free(p), free(out);
}
END_TEST

START_TEST(test_export_errors) {
  char *p = dir_file("t.tsv"), *out = dir_file("t.sto"), *seg = dir_file("sim/truth_segments.tsv");
  ck_assert_int_eq(tu_write_file(p, "time\tpelvis.qw\tpelvis.qx\tpelvis.qy\n0\t1\t0\t0\n"), 0);
  tu_app_expect(1, "t.tsv:1: column 'pelvis.qw' has no 'pelvis.qz'", "export --format sto --segments %s --out %s", p, out);
  ck_assert_int_eq(tu_write_file(p, "time\tr_upper_leg.qw\tr_upper_leg.qx\tr_upper_leg.qy\tr_upper_leg.qz\tfemur_r.qw\t"
                                   "femur_r.qx\tfemur_r.qy\tfemur_r.qz\n0\t1\t0\t0\t0\t1\t0\t0\t0\n"),
                   0);
  tu_app_expect(1, "t.tsv:1: items 'r_upper_leg' and 'femur_r' would both be written as 'femur_r_imu'",
             "export --format sto --segments %s --out %s", p, out);
  ck_assert_int_eq(tu_write_file(p, "time\tx\n0\t1\n"), 0);
  tu_app_expect(1, "t.tsv:1: no orientation columns", "export --format sto --segments %s --out %s", p, out);
  tu_app_expect(1, "t.tsv:1: no OpenSim coordinate can be computed", "export --format mot --segments %s --out %s", p, out);
  ck_assert_int_eq(tu_write_file(p, "time\ta.qw\ta.qx\ta.qy\ta.qz\n0\t1\t0\t0\t0\n0.1\t1\t0\t0\t0\n0.3\t1\t0\t0\t0\n"), 0);
  tu_app_expect(1, "t.tsv:3: time: 0.1 s after the row before, the mean step is 0.15 s", "export --format sto --segments %s --out %s", p, out);
  ck_assert_int_eq(tu_write_file(p, "time\tpelvis.qw\tpelvis.qx\tpelvis.qy\tpelvis.qz\tpelvis.px\n0\t1\t0\t0\t0\t0\n"), 0);
  tu_app_expect(1, "segment 'pelvis': some of its .px .py .pz columns are missing", "export --format mot --segments %s --out %s",
             p, out);
  ck_assert(!tu_exists(out));
  tu_app_expect(2, "--units applies to --format bvh only", "export --format sto --units m --segments %s --out %s", seg, out);
  tu_app_expect(2, "--axes applies to --format sto only", "export --format mot --axes y-up --segments %s --out %s", seg, out);
  tu_app_expect(2, "--body applies to --format bvh only", "export --format mot --body full_body --segments %s --out %s", seg,
             out);
  tu_app_expect(2, "unknown format 'c3d'", "export --format c3d --segments %s --out %s", seg, out);
  free(p), free(out), free(seg);
}
END_TEST

/* ---- the .mot, read by a reader of its own ---- */

typedef struct mot {
  char **names;
  size_t n_cols, n_rows;
  double *v;
} mot;

/* Parses a .mot strictly as the specification says: name, version=1,
 * nRows, nColumns, inDegrees=yes, endheader, labels, rows. */
static mot read_mot(const char *path, size_t want_rows) {
  char *text = tu_read_file(path);
  ck_assert_ptr_nonnull(text);
  mot m = {0};
  char *save = NULL, *line = strtok_r(text, "\n", &save);
  ck_assert_str_eq(line, "Coordinates");
  ck_assert_str_eq(strtok_r(NULL, "\n", &save), "version=1");
  size_t nr = 0, nc = 0;
  ck_assert_int_eq(sscanf(strtok_r(NULL, "\n", &save), "nRows=%zu", &nr), 1);
  ck_assert_int_eq(sscanf(strtok_r(NULL, "\n", &save), "nColumns=%zu", &nc), 1);
  ck_assert_str_eq(strtok_r(NULL, "\n", &save), "inDegrees=yes");
  ck_assert_str_eq(strtok_r(NULL, "\n", &save), "endheader");
  ck_assert_uint_eq(nr, want_rows);
  char *labels = strtok_r(NULL, "\n", &save);
  m.names = calloc(nc, sizeof *m.names);
  char *s2 = NULL;
  for (char *tok = strtok_r(labels, "\t", &s2); tok; tok = strtok_r(NULL, "\t", &s2)) {
    ck_assert_uint_lt(m.n_cols, nc);
    m.names[m.n_cols++] = strdup(tok);
  }
  ck_assert_uint_eq(m.n_cols, nc);
  ck_assert_str_eq(m.names[0], "time");
  m.v = malloc(nr * nc * sizeof *m.v);
  for (line = strtok_r(NULL, "\n", &save); line; line = strtok_r(NULL, "\n", &save)) {
    ck_assert_uint_lt(m.n_rows, nr);
    char *e = line;
    for (size_t c = 0; c < nc; ++c) {
      m.v[m.n_rows * nc + c] = strtod(e, &e);
      ck_assert(*e == (c + 1 < nc ? '\t' : '\0'));
      ++e;
    }
    ++m.n_rows;
  }
  ck_assert_uint_eq(m.n_rows, nr);
  free(text);
  return m;
}

static int mot_col(const mot *m, const char *name) {
  for (size_t c = 0; c < m->n_cols; ++c)
    if (!strcmp(m->names[c], name)) return (int)c;
  return -1;
}

/* Our angles (flexion, abduction, rotation) of child relative to parent (NULL: ground) in row r. */
static void rel_angles(const mocap_table *seg, size_t r, const char *parent, const char *child, double deg[3]) {
  double qp[4] = {1, 0, 0, 0}, qc[4];
  static const char *const k[4] = {"qw", "qx", "qy", "qz"};
  char nm[128];
  for (int i = 0; i < 4; ++i) {
    snprintf(nm, sizeof nm, "%s.%s", child, k[i]);
    qc[i] = at(seg, r, nm);
    if (parent) {
      snprintf(nm, sizeof nm, "%s.%s", parent, k[i]);
      qp[i] = at(seg, r, nm);
    }
  }
  mocap_angles_joint(qp, qc, deg);
}

START_TEST(test_mot_coordinates) {
  char *seg = dir_file("sim/truth_segments.tsv"), *ang = dir_file("sim/truth_joint_angles.tsv"), *out = dir_file("a.mot");
  tu_app_expect(0, NULL, "export --format mot --segments %s --out %s -q", seg, out);
  mocap_table *ts = read_table(seg), *ta = read_table(ang);
  mot m = read_mot(out, ts->n_rows);
  ck_assert_uint_eq(m.n_cols, 1 + 29);
  /* Coordinates of one libmocap joint: sign * angle (docs/opensim.md). */
  static const struct {
    const char *coord, *angle;
    double sign;
  } one[] = {
      {"hip_flexion_r", "r_hip.flexion", -1},     {"hip_adduction_r", "r_hip.abduction", 1},
      {"hip_rotation_r", "r_hip.rotation", 1},    {"knee_angle_r", "r_knee.flexion", 1},
      {"ankle_angle_r", "r_ankle.flexion", -1},   {"mtp_angle_r", "r_ballfoot.flexion", -1},
      {"hip_flexion_l", "l_hip.flexion", -1},     {"hip_adduction_l", "l_hip.abduction", -1},
      {"hip_rotation_l", "l_hip.rotation", -1},   {"knee_angle_l", "l_knee.flexion", 1},
      {"ankle_angle_l", "l_ankle.flexion", -1},   {"mtp_angle_l", "l_ballfoot.flexion", -1},
      {"elbow_flex_r", "r_elbow.flexion", -1},    {"elbow_flex_l", "l_elbow.flexion", -1},
  };
  /* Coordinates of a chain of joints: from the two segments directly. */
  static const struct {
    const char *coord, *parent, *child;
    int k;
    double sign;
  } chain[] = {
      {"pelvis_tilt", NULL, "pelvis", 0, -1},         {"pelvis_list", NULL, "pelvis", 1, 1},
      {"pelvis_rotation", NULL, "pelvis", 2, 1},      {"lumbar_extension", "pelvis", "t8", 0, -1},
      {"lumbar_bending", "pelvis", "t8", 1, 1},       {"lumbar_rotation", "pelvis", "t8", 2, 1},
      {"arm_flex_r", "t8", "r_upper_arm", 0, -1},     {"arm_add_r", "t8", "r_upper_arm", 1, 1},
      {"arm_rot_r", "t8", "r_upper_arm", 2, 1},       {"arm_flex_l", "t8", "l_upper_arm", 0, -1},
      {"arm_add_l", "t8", "l_upper_arm", 1, -1},      {"arm_rot_l", "t8", "l_upper_arm", 2, -1},
  };
  double worst = 0, range_knee = 0;
  for (size_t r = 0; r < m.n_rows; ++r) {
    const double *row = m.v + r * m.n_cols;
    ck_assert_double_eq(row[0], at(ts, r, "time"));
    for (size_t i = 0; i < sizeof one / sizeof one[0]; ++i) {
      int c = mot_col(&m, one[i].coord);
      ck_assert_msg(c > 0, "no %s", one[i].coord);
      worst = fmax(worst, fabs(row[c] - one[i].sign * at(ta, r, one[i].angle)));
    }
    for (size_t i = 0; i < sizeof chain / sizeof chain[0]; ++i) {
      int c = mot_col(&m, chain[i].coord);
      ck_assert_msg(c > 0, "no %s", chain[i].coord);
      double deg[3];
      rel_angles(ts, r, chain[i].parent, chain[i].child, deg);
      worst = fmax(worst, fabs(row[c] - chain[i].sign * deg[chain[i].k]));
    }
    /* Translations: OpenSim X = x, Y = z, Z = -y. */
    ck_assert_double_eq(row[mot_col(&m, "pelvis_tx")], at(ts, r, "pelvis.px"));
    ck_assert_double_eq(row[mot_col(&m, "pelvis_ty")], at(ts, r, "pelvis.pz"));
    ck_assert_double_eq(row[mot_col(&m, "pelvis_tz")], -at(ts, r, "pelvis.py") + 0.0);
    range_knee = fmax(range_knee, row[mot_col(&m, "knee_angle_r")]);
  }
  fprintf(stderr, "mot: worst coordinate difference %.3g deg over %zu rows, knee_angle_r up to %.1f deg\n", worst,
          m.n_rows, range_knee);
  ck_assert_msg(worst <= TOL_MOT_DEG, "worst %.3g deg", worst);
  /* Rajagopal's knee: positive in flexion; a walk bends it. */
  ck_assert_double_gt(range_knee, 20.0);
  for (size_t c = 0; c < m.n_cols; ++c) free(m.names[c]);
  free(m.names), free(m.v);
  mocap_table_destroy(&ts), mocap_table_destroy(&ta);
  free(seg), free(ang), free(out);
}
END_TEST

/* The library's own names: every map entry back and forth. */
START_TEST(test_names) {
  static const char *const seg[] = {"pelvis", "t8", "r_upper_leg", "l_lower_leg", "r_foot", "l_toe", "r_upper_arm",
                                    "l_forearm", "r_hand"};
  for (size_t i = 0; i < sizeof seg / sizeof seg[0]; ++i) {
    const char *b = mocap_opensim_body_name(seg[i]);
    ck_assert_ptr_nonnull(b);
    ck_assert_str_eq(mocap_opensim_segment_name(b), seg[i]);
  }
  ck_assert_ptr_null(mocap_opensim_body_name("head"));
  ck_assert_ptr_null(mocap_opensim_segment_name("head"));
  ck_assert_int_eq(mocap_opensim_axes_parse("z-up"), MOCAP_OPENSIM_Z_UP);
  ck_assert_int_eq(mocap_opensim_axes_parse("y-up"), MOCAP_OPENSIM_Y_UP);
  ck_assert_int_eq(mocap_opensim_axes_parse("Y"), -1);
  /* q^{GL} is OpenSense's default sensor_to_opensim_rotations, -90 deg about x: z up -> Y up. */
  static const double gl[4] = MOCAP_OPENSIM_Q_GL;
  double ez[3] = {0, 0, 1}, ey[3] = {0, 1, 0}, v[3];
  mocap_quat_rotate(gl, ez, v);
  ck_assert_double_eq_tol(v[1], 1, 1e-15);
  mocap_quat_rotate(gl, ey, v);
  ck_assert_double_eq_tol(v[2], -1, 1e-15);
}
END_TEST

static Suite *opensim_suite(void) {
  Suite *s = suite_create("opensim");
  TCase *tc = tcase_create("files");
  tcase_add_unchecked_fixture(tc, sim_setup, sim_teardown);
  tcase_set_timeout(tc, 120);
  tcase_add_test(tc, test_sto_roundtrip);
  tcase_add_test(tc, test_sto_layout);
  tcase_add_test(tc, test_sto_opensim_layout);
  tcase_add_test(tc, test_sto_errors);
  tcase_add_test(tc, test_export_errors);
  tcase_add_test(tc, test_mot_coordinates);
  tcase_add_test(tc, test_names);
  suite_add_tcase(s, tc);
  return s;
}

int main(void) { return tu_run_suite(opensim_suite()); }
