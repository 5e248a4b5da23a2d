/* test_body.c: the body file module: the shipped models, save/load round trip,
 * copy, forward kinematics, and one test per kind of defect in a body file
 * (each checks the status and that the message names the file and field). */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "mocap/body.h"
#include "mocap/quat.h"
#include "test_util.h"

/* Exact-decimal anthropometric constants are products of ratios and H; a few
 * rounding steps in the offsets' sums stay far below this. */
#define GEOM_TOL 1e-12
/* Forward kinematics composes a handful of rotations. */
#define FK_TOL 1e-12
/* The shipped orientations are written as exact unit quaternions. */
#define SHIPPED_UNIT_TOL 1e-12
/* The body height and Winter's (2009) ratios documented in docs/models.md. */
#define H 1.75
#define HIP_HEIGHT (0.530 * H)
#define ANKLE_HEIGHT (0.039 * H)
#define SHOULDER_HEIGHT (0.818 * H)
#define CHIN_HEIGHT (0.870 * H)

#define BAD "bad.json"
#define PI 3.14159265358979323846

/* ---------------------------------------------------------------- helpers */

static mocap_body *load_model(const char *rel) {
  char *path = tu_src(rel);
  mocap_body *b = NULL;
  mocap_error err = {0, ""};
  int rc = mocap_body_load(path, &b, &err);
  ck_assert_msg(rc == MOCAP_OK, "loading %s: %s", path, err.msg);
  ck_assert_ptr_nonnull(b);
  ck_assert_str_eq(b->path, path);
  free(path);
  return b;
}

static void assert_has(const char *msg, const char *sub) {
  ck_assert_msg(strstr(msg, sub) != NULL, "message '%s' lacks '%s'", msg, sub);
}

/* Parses json as "bad.json", expects failure with status and every given
 * substring in the message, which must start with "bad.json:". */
static void expect_fail(const char *json, int status, const char *sub1, const char *sub2) {
  mocap_body *b = (mocap_body *)&b; /* must be reset to NULL */
  mocap_error err = {0, ""};
  int rc = mocap_body_parse(json, BAD, &b, &err);
  ck_assert_msg(rc == status, "status %d (%s), expected %d; message '%s'", rc,
                mocap_status_string(rc), status, err.msg);
  ck_assert_int_eq(err.status, status);
  ck_assert_ptr_null(b);
  ck_assert_msg(strncmp(err.msg, BAD ":", strlen(BAD ":")) == 0,
                "message '%s' does not start with the file name", err.msg);
  ck_assert_msg(strchr(err.msg, '\n') == NULL, "message has a newline");
  if (sub1) assert_has(err.msg, sub1);
  if (sub2) assert_has(err.msg, sub2);
}

static mocap_body *expect_ok(const char *json) {
  mocap_body *b = NULL;
  mocap_error err = {0, ""};
  int rc = mocap_body_parse(json, BAD, &b, &err);
  ck_assert_msg(rc == MOCAP_OK, "unexpected failure: %s", err.msg);
  ck_assert_ptr_nonnull(b);
  return b;
}

/* A body text from its three lists (each a comma-separated list of objects). */
static char json_buf[8192];
static const char *body_json(const char *segs, const char *joints, const char *sensors) {
  int n = snprintf(json_buf, sizeof json_buf,
                   "{\"name\": \"t\", \"segments\": [%s], \"joints\": [%s], \"sensors\": [%s]}",
                   segs, joints, sensors);
  ck_assert(n > 0 && (size_t)n < sizeof json_buf);
  return json_buf;
}

#define SEG(n) "{\"name\": \"" n "\"}"
#define JOINT_T(n, p, c, rest)                                                         \
  "{\"name\": \"" n "\", \"parent\": \"" p "\", \"child\": \"" c                         \
  "\", \"parent_offset\": [0, 0, -0.4], \"child_offset\": [0, 0, 0], " rest "}"
#define BALL(n, p, c) JOINT_T(n, p, c, "\"type\": \"ball\"")
#define HINGE(n, p, c, axis) JOINT_T(n, p, c, "\"type\": \"hinge\", \"axis\": " axis)
#define SENSOR_Q(n, s, q) \
  "{\"name\": \"" n "\", \"segment\": \"" s "\", \"offset\": [0.1, 0, 0], \"orientation\": " q "}"
#define SENSOR(n, s) SENSOR_Q(n, s, "[1, 0, 0, 0]")

/* A valid three-segment chain used as the base of most defects. */
#define SEGS3 SEG("thigh") "," SEG("shank") "," SEG("foot")
#define JOINTS3 HINGE("knee", "thigh", "shank", "[0, 1, 0]") "," BALL("ankle", "shank", "foot")
#define SENSORS3 SENSOR("thigh_imu", "thigh") "," SENSOR("shank_imu", "shank")

static int joint_by_name_is(const mocap_body *b, const char *joint, int type) {
  int j = mocap_body_find_joint(b, joint);
  return j >= 0 && (int)b->joints[j].type == type;
}

/* Structural invariants every loaded body must satisfy. */
static void check_tree(const mocap_body *b) {
  ck_assert_int_eq(b->segments[b->root].parent_joint, -1);
  int *placed = calloc(b->n_segments, sizeof *placed);
  placed[b->root] = 1;
  for (size_t k = 0; k < b->n_joints; ++k) {
    const mocap_joint *j = &b->joints[b->joint_order[k]];
    ck_assert_msg(placed[j->parent], "joint %s comes before its parent", j->name);
    ck_assert(!placed[j->child]);
    placed[j->child] = 1;
    ck_assert_int_eq(b->segments[j->child].parent_joint, b->joint_order[k]);
  }
  for (size_t i = 0; i < b->n_segments; ++i) ck_assert(placed[i]);
  free(placed);
  for (size_t i = 0; i < b->n_sensors; ++i) {
    const double *q = b->sensors[i].q_bs;
    double n = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    ck_assert_msg(fabs(n - 1.0) < SHIPPED_UNIT_TOL, "sensor %s: norm %.17g", b->sensors[i].name,
                  n);
  }
}

/* The sensor's axis k (0 x, 1 y, 2 z) in its segment frame. */
static void sensor_axis(const mocap_body *b, const char *sensor, int k, double out[3]) {
  int s = mocap_body_find_sensor(b, sensor);
  ck_assert_msg(s >= 0, "no sensor %s", sensor);
  double e[3] = {0, 0, 0};
  e[k] = 1.0;
  mocap_quat_rotate(b->sensors[s].q_bs, e, out);
}

static void assert_vec(const double *a, double x, double y, double z, double tol) {
  ck_assert_msg(fabs(a[0] - x) < tol && fabs(a[1] - y) < tol && fabs(a[2] - z) < tol,
                "[%g %g %g] != [%g %g %g]", a[0], a[1], a[2], x, y, z);
}

static void assert_bodies_equal(const mocap_body *a, const mocap_body *b) {
  ck_assert_str_eq(a->name, b->name);
  ck_assert_uint_eq(a->n_segments, b->n_segments);
  ck_assert_uint_eq(a->n_joints, b->n_joints);
  ck_assert_uint_eq(a->n_sensors, b->n_sensors);
  ck_assert_int_eq(a->root, b->root);
  for (size_t i = 0; i < a->n_segments; ++i) {
    ck_assert_str_eq(a->segments[i].name, b->segments[i].name);
    ck_assert_int_eq(a->segments[i].parent_joint, b->segments[i].parent_joint);
    ck_assert(a->segments[i].radius == b->segments[i].radius);
  }
  for (size_t i = 0; i < a->n_joints; ++i) {
    const mocap_joint *x = &a->joints[i], *y = &b->joints[i];
    ck_assert_str_eq(x->name, y->name);
    ck_assert_int_eq(x->parent, y->parent);
    ck_assert_int_eq(x->child, y->child);
    ck_assert_int_eq(x->type, y->type);
    ck_assert_int_eq(a->joint_order[i], b->joint_order[i]);
    for (int k = 0; k < 3; ++k) {
      ck_assert(x->parent_offset[k] == y->parent_offset[k]);
      ck_assert(x->child_offset[k] == y->child_offset[k]);
      ck_assert(x->axis[k] == y->axis[k]);
    }
  }
  for (size_t i = 0; i < a->n_sensors; ++i) {
    const mocap_sensor *x = &a->sensors[i], *y = &b->sensors[i];
    ck_assert_str_eq(x->name, y->name);
    ck_assert_int_eq(x->segment, y->segment);
    for (int k = 0; k < 3; ++k) ck_assert(x->offset[k] == y->offset[k]);
    for (int k = 0; k < 4; ++k) ck_assert(x->q_bs[k] == y->q_bs[k]);
    ck_assert(x->ori_sigma == y->ori_sigma);
    ck_assert(x->offset_sigma == y->offset_sigma);
  }
}

/* --------------------------------------------------------- shipped models */

START_TEST(lower_body_loads) {
  mocap_body *b = load_model("models/lower_body.json");
  ck_assert_str_eq(b->name, "lower_body");
  ck_assert_uint_eq(b->n_segments, 7);
  ck_assert_uint_eq(b->n_joints, 6);
  ck_assert_uint_eq(b->n_sensors, 7);
  ck_assert_int_eq(b->root, mocap_body_find_segment(b, "pelvis"));
  check_tree(b);
  ck_assert(joint_by_name_is(b, "r_knee", MOCAP_JOINT_HINGE));
  ck_assert(joint_by_name_is(b, "l_knee", MOCAP_JOINT_HINGE));
  const char *balls[] = {"r_hip", "r_ankle", "l_hip", "l_ankle"};
  for (int i = 0; i < 4; ++i) ck_assert(joint_by_name_is(b, balls[i], MOCAP_JOINT_BALL));
  const mocap_joint *k = &b->joints[mocap_body_find_joint(b, "r_knee")];
  assert_vec(k->axis, 0, 1, 0, 1e-15);
  ck_assert_int_eq(k->parent, mocap_body_find_segment(b, "r_upper_leg"));
  ck_assert_int_eq(k->child, mocap_body_find_segment(b, "r_lower_leg"));
  const char *sensors[] = {"pelvis_imu",      "r_upper_leg_imu", "r_lower_leg_imu", "r_foot_imu",
                           "l_upper_leg_imu", "l_lower_leg_imu", "l_foot_imu"};
  for (int i = 0; i < 7; ++i) ck_assert_int_ge(mocap_body_find_sensor(b, sensors[i]), 0);
  /* The pelvis origin is midway between the hip centres. */
  const mocap_joint *rh = &b->joints[mocap_body_find_joint(b, "r_hip")];
  const mocap_joint *lh = &b->joints[mocap_body_find_joint(b, "l_hip")];
  for (int i = 0; i < 3; ++i) ck_assert(fabs(rh->parent_offset[i] + lh->parent_offset[i]) < GEOM_TOL);
  ck_assert(rh->parent_offset[1] < 0.0);
  mocap_body_destroy(&b);
  ck_assert_ptr_null(b);
}
END_TEST

START_TEST(lower_body_sensor_frames_are_realistic) {
  mocap_body *b = load_model("models/lower_body.json");
  double v[3];
  /* Thigh and shank units strapped laterally: x along the long axis (up),
   * z out of the case, pointing away from the leg. */
  sensor_axis(b, "r_upper_leg_imu", 0, v);
  assert_vec(v, 0, 0, 1, 1e-15);
  sensor_axis(b, "r_upper_leg_imu", 2, v);
  assert_vec(v, 0, -1, 0, 1e-15);
  sensor_axis(b, "l_lower_leg_imu", 2, v);
  assert_vec(v, 0, 1, 0, 1e-15);
  /* The sacrum unit's z points backwards, its x up. */
  sensor_axis(b, "pelvis_imu", 2, v);
  assert_vec(v, -1, 0, 0, 1e-15);
  sensor_axis(b, "pelvis_imu", 0, v);
  assert_vec(v, 0, 0, 1, 1e-15);
  /* The foot unit on the instep: z tilted forward from up, x forward-down. */
  sensor_axis(b, "r_foot_imu", 2, v);
  ck_assert(v[2] > 0.9 && v[0] > 0.1);
  /* Each sensor sits on the surface on its documented side. */
  const mocap_sensor *s = &b->sensors[mocap_body_find_sensor(b, "pelvis_imu")];
  ck_assert(s->offset[0] < -0.05);
  s = &b->sensors[mocap_body_find_sensor(b, "r_upper_leg_imu")];
  ck_assert(s->offset[1] < -0.05 && s->offset[2] < 0.0);
  s = &b->sensors[mocap_body_find_sensor(b, "l_lower_leg_imu")];
  ck_assert(s->offset[1] > 0.03 && s->offset[2] < 0.0);
  for (size_t i = 0; i < b->n_sensors; ++i) {
    const double *q = b->sensors[i].q_bs;
    ck_assert_msg(fabs(q[0]) < 1.0 - 1e-3, "sensor %s has an identity orientation",
                  b->sensors[i].name);
  }
  mocap_body_destroy(&b);
}
END_TEST

START_TEST(full_body_loads) {
  mocap_body *b = load_model("models/full_body.json");
  ck_assert_str_eq(b->name, "full_body");
  ck_assert_uint_eq(b->n_segments, 23);
  ck_assert_uint_eq(b->n_joints, 22);
  ck_assert_uint_eq(b->n_sensors, 17);
  ck_assert_int_eq(b->root, mocap_body_find_segment(b, "pelvis"));
  check_tree(b);
  const char *hinges[] = {"r_knee", "l_knee", "r_elbow", "l_elbow"};
  for (int i = 0; i < 4; ++i) ck_assert(joint_by_name_is(b, hinges[i], MOCAP_JOINT_HINGE));
  size_t n_hinge = 0;
  for (size_t i = 0; i < b->n_joints; ++i) n_hinge += b->joints[i].type == MOCAP_JOINT_HINGE;
  ck_assert_uint_eq(n_hinge, 4);
  const char *joints[] = {"l5s1", "l4l3", "l1t12", "t9t8", "t1c7", "c1head", "r_c7shoulder",
                          "r_shoulder", "r_wrist", "r_hip", "r_ankle", "r_ballfoot",
                          "l_c7shoulder", "l_shoulder", "l_wrist", "l_ballfoot"};
  for (size_t i = 0; i < sizeof joints / sizeof *joints; ++i)
    ck_assert_msg(joint_by_name_is(b, joints[i], MOCAP_JOINT_BALL), "joint %s", joints[i]);
  /* The leg and pelvis are the lower-body model's, joint for joint and
   * sensor for sensor. */
  mocap_body *lb = load_model("models/lower_body.json");
  for (size_t i = 0; i < lb->n_joints; ++i) {
    const mocap_joint *x = &lb->joints[i];
    int j = mocap_body_find_joint(b, x->name);
    ck_assert_int_ge(j, 0);
    const mocap_joint *y = &b->joints[j];
    ck_assert_str_eq(lb->segments[x->parent].name, b->segments[y->parent].name);
    ck_assert_str_eq(lb->segments[x->child].name, b->segments[y->child].name);
    for (int k = 0; k < 3; ++k)
      ck_assert(x->parent_offset[k] == y->parent_offset[k] &&
                x->child_offset[k] == y->child_offset[k] && x->axis[k] == y->axis[k]);
  }
  for (size_t i = 0; i < lb->n_sensors; ++i) {
    const mocap_sensor *x = &lb->sensors[i];
    int s = mocap_body_find_sensor(b, x->name);
    ck_assert_int_ge(s, 0);
    const mocap_sensor *y = &b->sensors[s];
    ck_assert_str_eq(lb->segments[x->segment].name, b->segments[y->segment].name);
    for (int k = 0; k < 3; ++k) ck_assert(x->offset[k] == y->offset[k]);
    for (int k = 0; k < 4; ++k) ck_assert(x->q_bs[k] == y->q_bs[k]);
  }
  mocap_body_destroy(&lb);
  /* The upper-body units' axes as documented in docs/models.md. */
  double v[3];
  sensor_axis(b, "r_hand_imu", 0, v);
  assert_vec(v, 0, 0, -1, 1e-15);
  sensor_axis(b, "r_hand_imu", 2, v);
  assert_vec(v, 0, -1, 0, 1e-15);
  sensor_axis(b, "l_hand_imu", 2, v);
  assert_vec(v, 0, 1, 0, 1e-15);
  sensor_axis(b, "l_shoulder_imu", 0, v);
  assert_vec(v, 0, 1, 0, 1e-15);
  sensor_axis(b, "r_shoulder_imu", 2, v);
  assert_vec(v, -1, 0, 0, 1e-15);
  sensor_axis(b, "t8_imu", 2, v);
  assert_vec(v, -1, 0, 0, 1e-15);
  sensor_axis(b, "l_forearm_imu", 2, v);
  assert_vec(v, 0, 1, 0, 1e-15);
  sensor_axis(b, "r_upper_arm_imu", 0, v);
  assert_vec(v, 0, 0, 1, 1e-15);
  mocap_body_destroy(&b);
}
END_TEST

/* ------------------------------------------------------------ kinematics */

START_TEST(fk_identity_lower_body) {
  mocap_body *b = load_model("models/lower_body.json");
  double *q = calloc(4 * b->n_segments, sizeof *q);
  double *p = calloc(3 * b->n_segments, sizeof *p);
  for (size_t i = 0; i < b->n_segments; ++i) mocap_quat_identity(q + 4 * i);
  const double root[3] = {0.3, -0.2, HIP_HEIGHT};
  mocap_body_forward_kinematics(b, q, root, p);
  const double *rf = p + 3 * mocap_body_find_segment(b, "r_foot");
  const double *lf = p + 3 * mocap_body_find_segment(b, "l_foot");
  ck_assert_msg(fabs(rf[2] - ANKLE_HEIGHT) < GEOM_TOL, "ankle height %.17g", rf[2]);
  ck_assert_msg(fabs(lf[2] - ANKLE_HEIGHT) < GEOM_TOL, "ankle height %.17g", lf[2]);
  ck_assert(fabs(rf[0] - root[0]) < GEOM_TOL && fabs(lf[0] - root[0]) < GEOM_TOL);
  /* The feet are mirror images about the pelvis's sagittal plane. */
  ck_assert(fabs((rf[1] - root[1]) + (lf[1] - root[1])) < GEOM_TOL);
  ck_assert(rf[1] < root[1]);
  const double *pel = p + 3 * b->root;
  assert_vec(pel, root[0], root[1], root[2], 1e-15);
  free(q);
  free(p);
  mocap_body_destroy(&b);
}
END_TEST

START_TEST(fk_identity_full_body) {
  mocap_body *b = load_model("models/full_body.json");
  double *q = calloc(4 * b->n_segments, sizeof *q);
  double *p = calloc(3 * b->n_segments, sizeof *p);
  for (size_t i = 0; i < b->n_segments; ++i) mocap_quat_identity(q + 4 * i);
  const double root[3] = {0, 0, HIP_HEIGHT};
  mocap_body_forward_kinematics(b, q, root, p);
  ck_assert(fabs(p[3 * mocap_body_find_segment(b, "l_foot") + 2] - ANKLE_HEIGHT) < GEOM_TOL);
  ck_assert(fabs(p[3 * mocap_body_find_segment(b, "neck") + 2] - SHOULDER_HEIGHT) < GEOM_TOL);
  ck_assert(fabs(p[3 * mocap_body_find_segment(b, "head") + 2] - CHIN_HEIGHT) < GEOM_TOL);
  /* Arms hang down: the hand is below the elbow, below the shoulder, all in
   * one vertical line, at Winter's wrist height (0.485 H, within 1 cm). */
  const double *ua = p + 3 * mocap_body_find_segment(b, "r_upper_arm");
  const double *fa = p + 3 * mocap_body_find_segment(b, "r_forearm");
  const double *ha = p + 3 * mocap_body_find_segment(b, "r_hand");
  ck_assert(ua[2] > fa[2] && fa[2] > ha[2]);
  ck_assert(fabs(ua[0] - ha[0]) < GEOM_TOL && fabs(ua[1] - ha[1]) < GEOM_TOL);
  ck_assert(fabs(ua[2] - SHOULDER_HEIGHT) < GEOM_TOL);
  ck_assert(fabs(ha[2] - 0.485 * H) < 0.01);
  ck_assert(ua[1] < -0.2); /* right shoulder on the right (-y) */
  /* The toe segment starts ahead of the ankle, near the floor. */
  const double *toe = p + 3 * mocap_body_find_segment(b, "r_toe");
  ck_assert(toe[0] > 0.1 && toe[2] > 0.0 && toe[2] < ANKLE_HEIGHT);
  free(q);
  free(p);
  mocap_body_destroy(&b);
}
END_TEST

/* In any pose, every joint centre computed from its parent equals the one
 * computed from its child. */
START_TEST(fk_connects_joints_in_any_pose) {
  mocap_body *b = load_model("models/full_body.json");
  size_t n = b->n_segments;
  double *q = calloc(4 * n, sizeof *q);
  double *p = calloc(3 * n, sizeof *p);
  for (size_t i = 0; i < n; ++i) {
    double phi[3] = {0.3 * sin(1.0 + i), 0.7 * cos(2.0 * i), 0.5 * sin(0.3 * i * i)};
    mocap_quat_exp(phi, q + 4 * i);
  }
  const double root[3] = {1.0, 2.0, 0.9};
  mocap_body_forward_kinematics(b, q, root, p);
  for (size_t k = 0; k < b->n_joints; ++k) {
    const mocap_joint *j = &b->joints[k];
    double a[3], c[3];
    mocap_quat_rotate(q + 4 * j->parent, j->parent_offset, a);
    mocap_quat_rotate(q + 4 * j->child, j->child_offset, c);
    for (int i = 0; i < 3; ++i)
      ck_assert_msg(fabs(p[3 * j->parent + i] + a[i] - p[3 * j->child + i] - c[i]) < FK_TOL,
                    "joint %s is open", j->name);
  }
  /* A knee flexed 90 degrees about its axis puts the foot behind the knee. */
  mocap_body *lb = load_model("models/lower_body.json");
  double *q2 = calloc(4 * lb->n_segments, sizeof *q2), *p2 = calloc(3 * lb->n_segments, sizeof *p2);
  for (size_t i = 0; i < lb->n_segments; ++i) mocap_quat_identity(q2 + 4 * i);
  const mocap_joint *knee = &lb->joints[mocap_body_find_joint(lb, "r_knee")];
  int shank = mocap_body_find_segment(lb, "r_lower_leg"), foot = mocap_body_find_segment(lb, "r_foot");
  mocap_quat_from_axis_angle(knee->axis, PI / 2, q2 + 4 * shank);
  mocap_quat_from_axis_angle(knee->axis, PI / 2, q2 + 4 * foot);
  mocap_body_forward_kinematics(lb, q2, root, p2);
  const mocap_joint *ankle = &lb->joints[mocap_body_find_joint(lb, "r_ankle")];
  double dx = p2[3 * foot + 0] - p2[3 * shank + 0];
  ck_assert(dx < -0.4 && fabs(dx - ankle->parent_offset[2]) < FK_TOL);
  ck_assert(fabs(p2[3 * foot + 2] - p2[3 * shank + 2]) < FK_TOL);
  free(q2);
  free(p2);
  mocap_body_destroy(&lb);
  free(q);
  free(p);
  mocap_body_destroy(&b);
}
END_TEST

/* ------------------------------------------------ round trip, copy, misuse */

static void round_trip(const char *rel) {
  mocap_body *a = load_model(rel);
  char *dir = tu_mkdtemp();
  char *out = tu_path(dir, "saved.json");
  mocap_error err = {0, ""};
  ck_assert_msg(mocap_body_save(a, out, &err) == MOCAP_OK, "%s", err.msg);
  mocap_body *b = NULL;
  ck_assert_msg(mocap_body_load(out, &b, &err) == MOCAP_OK, "%s", err.msg);
  assert_bodies_equal(a, b);
  ck_assert_str_eq(b->path, out);
  /* Saving the reloaded body gives the same bytes: the writer is stable. */
  char *out2 = tu_path(dir, "saved2.json");
  ck_assert(mocap_body_save(b, out2, &err) == MOCAP_OK);
  char *t1 = tu_read_file(out), *t2 = tu_read_file(out2);
  ck_assert_str_eq(t1, t2);
  free(t1);
  free(t2);
  remove(out);
  remove(out2);
  rmdir(dir); /* fails if a temporary file was left behind */
  ck_assert(!tu_exists(dir));
  free(out);
  free(out2);
  free(dir);
  mocap_body_destroy(&a);
  mocap_body_destroy(&b);
}

START_TEST(round_trip_lower_body) { round_trip("models/lower_body.json"); }
END_TEST

START_TEST(round_trip_full_body) { round_trip("models/full_body.json"); }
END_TEST

START_TEST(round_trip_exact_numbers) {
  /* Numbers with 17 significant digits, names needing escapes. */
  mocap_body *a = expect_ok(body_json(
      SEG("th\\\"igh") "," SEG("shank"),
      "{\"name\": \"knee\", \"parent\": \"th\\\"igh\", \"child\": \"shank\", "
      "\"parent_offset\": [0.1, 1e-300, -0.43050000000000005], "
      "\"child_offset\": [3.141592653589793, -2.718281828459045, 1.0000000000000002], "
      "\"type\": \"hinge\", \"axis\": [0.1, 0.7, 0.2]}",
      SENSOR_Q("imu", "shank", "[0.5000001, 0.5, -0.5, 0.5]")));
  ck_assert_str_eq(a->segments[0].name, "th\"igh");
  char *dir = tu_mkdtemp();
  char *out = tu_path(dir, "x.json");
  mocap_error err = {0, ""};
  ck_assert_msg(mocap_body_save(a, out, &err) == MOCAP_OK, "%s", err.msg);
  mocap_body *b = NULL;
  ck_assert_msg(mocap_body_load(out, &b, &err) == MOCAP_OK, "%s", err.msg);
  assert_bodies_equal(a, b);
  remove(out);
  rmdir(dir);
  free(out);
  free(dir);
  mocap_body_destroy(&a);
  mocap_body_destroy(&b);
}
END_TEST

/* The optional radius and calibration standard deviations: read, kept
 * through save/reload exactly, absent as 0, refused when not positive. */
START_TEST(optional_radius_and_sigmas) {
  mocap_body *a = expect_ok(body_json(
      "{\"name\": \"thigh\", \"radius\": 0.081}," SEG("shank"),
      "{\"name\": \"knee\", \"parent\": \"thigh\", \"child\": \"shank\", \"parent_offset\": [0, 0, -0.4], "
      "\"child_offset\": [0, 0, 0], \"type\": \"ball\"}",
      "{\"name\": \"imu\", \"segment\": \"shank\", \"offset\": [0, 0, -0.2], \"orientation\": [1, 0, 0, 0], "
      "\"orientation_sigma\": 0.0872664625997165, \"offset_sigma\": 0.025}"));
  ck_assert(a->segments[0].radius == 0.081);
  ck_assert(a->segments[1].radius == 0.0);
  ck_assert(a->sensors[0].ori_sigma == 0.0872664625997165);
  ck_assert(a->sensors[0].offset_sigma == 0.025);
  char *dir = tu_mkdtemp();
  char *out = tu_path(dir, "x.json");
  mocap_error err = {0, ""};
  ck_assert_msg(mocap_body_save(a, out, &err) == MOCAP_OK, "%s", err.msg);
  mocap_body *b = NULL;
  ck_assert_msg(mocap_body_load(out, &b, &err) == MOCAP_OK, "%s", err.msg);
  assert_bodies_equal(a, b);
  remove(out);
  rmdir(dir);
  free(out);
  free(dir);
  mocap_body_destroy(&a);
  mocap_body_destroy(&b);
  expect_fail(body_json("{\"name\": \"thigh\", \"radius\": -0.1}", "", ""), MOCAP_E_MODEL,
              "segments[0] (thigh).radius", "positive");
  expect_fail(body_json("{\"name\": \"thigh\", \"radius\": \"big\"}", "", ""), MOCAP_E_PARSE,
              "segments[0] (thigh).radius", "expected a number");
  expect_fail(body_json(SEG("thigh"), "",
                        "{\"name\": \"imu\", \"segment\": \"thigh\", \"offset\": [0, 0, 0], "
                        "\"orientation\": [1, 0, 0, 0], \"offset_sigma\": 0}"),
              MOCAP_E_MODEL, "sensors[0] (imu).offset_sigma", "positive");
}
END_TEST

START_TEST(save_to_bad_path_fails_cleanly) {
  mocap_body *a = load_model("models/lower_body.json");
  mocap_error err = {0, ""};
  const char *path = "/nonexistent-dir-mocap/out.json";
  ck_assert_int_eq(mocap_body_save(a, path, &err), MOCAP_E_IO);
  assert_has(err.msg, path);
  ck_assert(!tu_exists(path));
  mocap_body_destroy(&a);
}
END_TEST

START_TEST(copy_is_deep) {
  mocap_body *a = load_model("models/full_body.json");
  mocap_body *b = NULL;
  ck_assert_int_eq(mocap_body_copy(a, &b), MOCAP_OK);
  assert_bodies_equal(a, b);
  ck_assert_str_eq(a->path, b->path);
  ck_assert_ptr_ne(a->segments, b->segments);
  ck_assert_ptr_ne(a->segments[0].name, b->segments[0].name);
  ck_assert_ptr_ne(a->joint_order, b->joint_order);
  b->sensors[0].offset[0] += 1.0;
  b->joints[0].parent_offset[2] = 9.0;
  b->segments[0].name[0] = 'X';
  ck_assert(a->sensors[0].offset[0] != b->sensors[0].offset[0]);
  ck_assert(a->joints[0].parent_offset[2] != 9.0);
  ck_assert_str_eq(a->segments[0].name, "pelvis");
  mocap_body_destroy(&a);
  ck_assert_int_eq(b->n_segments, 23); /* still valid after the original is gone */
  mocap_body_destroy(&b);
  ck_assert_ptr_null(b);
  ck_assert_int_eq(mocap_body_copy(NULL, &b), MOCAP_E_INVALID);
  ck_assert_ptr_null(b);
}
END_TEST

START_TEST(destroy_and_find_accept_null) {
  mocap_body_destroy(NULL);
  mocap_body *b = NULL;
  mocap_body_destroy(&b);
  ck_assert_ptr_null(b);
  ck_assert_int_eq(mocap_body_find_segment(NULL, "pelvis"), -1);
  b = load_model("models/lower_body.json");
  ck_assert_int_eq(mocap_body_find_segment(b, NULL), -1);
  ck_assert_int_eq(mocap_body_find_segment(b, "nope"), -1);
  ck_assert_int_eq(mocap_body_find_joint(b, "pelvis"), -1); /* a segment, not a joint */
  ck_assert_int_eq(mocap_body_find_sensor(b, "l_foot_imu"), 6);
  mocap_body_destroy(&b);
  mocap_error err = {0, ""};
  ck_assert_int_eq(mocap_body_parse(NULL, BAD, &b, &err), MOCAP_E_INVALID);
  ck_assert_int_eq(mocap_body_parse("{}", BAD, NULL, &err), MOCAP_E_INVALID);
  ck_assert_int_eq(mocap_body_load(NULL, &b, NULL), MOCAP_E_INVALID);
}
END_TEST

/* ---------------------------------------------------------- valid variants */

START_TEST(valid_variants) {
  /* Extra fields are ignored; a ball joint needs no axis; a hinge axis is
   * normalised; a one-segment body may have no joints. */
  mocap_body *b = expect_ok(
      "{\"name\": \"t\", \"colour\": \"red\", \"segments\": [{\"name\": \"a\", \"mass\": 3}, "
      "{\"name\": \"b\"}], \"joints\": [{\"name\": \"j\", \"parent\": \"a\", \"child\": \"b\", "
      "\"parent_offset\": [0, 0, -1], \"child_offset\": [0, 0, 0.5], \"type\": \"hinge\", "
      "\"axis\": [0, 3, 4], \"note\": {\"x\": [1]}}], \"sensors\": []}");
  assert_vec(b->joints[0].axis, 0, 0.6, 0.8, 1e-15);
  ck_assert_uint_eq(b->n_sensors, 0);
  ck_assert_ptr_nonnull(b->path);
  ck_assert_str_eq(b->path, BAD);
  mocap_body_destroy(&b);
  b = expect_ok(body_json(SEG("only"), "", SENSOR("imu", "only")));
  ck_assert_int_eq(b->root, 0);
  ck_assert_uint_eq(b->n_joints, 0);
  mocap_body_destroy(&b);
  /* The root need not come first in the file. */
  b = expect_ok(body_json(SEG("foot") "," SEG("shank") "," SEG("thigh"), JOINTS3, SENSORS3));
  ck_assert_int_eq(b->root, 2);
  check_tree(b);
  mocap_body_destroy(&b);
  /* No file name: the message is just the field. */
  mocap_error err = {0, ""};
  ck_assert_int_eq(mocap_body_parse("{\"segments\": []}", NULL, &b, &err), MOCAP_E_PARSE);
  ck_assert_str_eq(err.msg, "name: missing");
}
END_TEST

/* ------------------------------------------------------------------ defects */

START_TEST(defect_unknown_joint_parent) {
  expect_fail(body_json(SEGS3, HINGE("knee", "thgh", "shank", "[0, 1, 0]") "," BALL("ankle", "shank", "foot"),
                        SENSORS3),
              MOCAP_E_MODEL, "joints[0] (knee).parent: unknown segment 'thgh'", NULL);
}
END_TEST

START_TEST(defect_unknown_joint_child) {
  expect_fail(body_json(SEGS3, HINGE("knee", "thigh", "shank", "[0, 1, 0]") "," BALL("ankle", "shank", "fot"),
                        SENSORS3),
              MOCAP_E_MODEL, "joints[1] (ankle).child: unknown segment 'fot'", NULL);
}
END_TEST

START_TEST(defect_unknown_sensor_segment) {
  expect_fail(body_json(SEGS3, JOINTS3, SENSOR("thigh_imu", "thigh") "," SENSOR("x", "y")),
              MOCAP_E_MODEL, "sensors[1] (x).segment: unknown segment 'y'", NULL);
}
END_TEST

START_TEST(defect_duplicate_segment) {
  expect_fail(body_json(SEGS3 "," SEG("shank"), JOINTS3, SENSORS3), MOCAP_E_MODEL,
              "segments[3].name: duplicate name 'shank'", "segments[1]");
}
END_TEST

START_TEST(defect_duplicate_joint) {
  expect_fail(body_json(SEGS3, HINGE("knee", "thigh", "shank", "[0, 1, 0]") "," BALL("knee", "shank", "foot"),
                        SENSORS3),
              MOCAP_E_MODEL, "joints[1] (knee).name: duplicate name 'knee'", NULL);
}
END_TEST

START_TEST(defect_duplicate_sensor) {
  expect_fail(body_json(SEGS3, JOINTS3, SENSORS3 "," SENSOR("thigh_imu", "foot")), MOCAP_E_MODEL,
              "sensors[2] (thigh_imu).name: duplicate name 'thigh_imu'", NULL);
}
END_TEST

START_TEST(defect_child_of_two_joints) {
  expect_fail(body_json(SEGS3, JOINTS3 "," BALL("extra", "thigh", "foot"), SENSORS3),
              MOCAP_E_MODEL, "joints: segment 'foot' is the child of two joints", "extra");
}
END_TEST

START_TEST(defect_cycle) {
  /* root -> a, and b <-> c: b and c hang below no root. */
  expect_fail(body_json(SEG("root") "," SEG("a") "," SEG("b") "," SEG("c"),
                        BALL("j1", "root", "a") "," BALL("j2", "b", "c") "," BALL("j3", "c", "b"),
                        ""),
              MOCAP_E_MODEL, "joints: the joint graph is not a tree: cycle through 'b'", "'c'");
  /* Every segment a child: no root at all. */
  expect_fail(body_json(SEG("a") "," SEG("b"), BALL("j1", "a", "b") "," BALL("j2", "b", "a"), ""),
              MOCAP_E_MODEL, "joints: the joint graph is not a tree: cycle through", NULL);
  /* A segment joined to itself. */
  expect_fail(body_json(SEG("a") "," SEG("b"), BALL("j1", "a", "b") "," BALL("j2", "b", "b"), ""),
              MOCAP_E_MODEL, "joints: the joint graph is not a tree: cycle through 'b'", "j2");
}
END_TEST

START_TEST(defect_disconnected) {
  expect_fail(body_json(SEGS3 "," SEG("stray"), JOINTS3, SENSORS3), MOCAP_E_MODEL,
              "joints: segment 'stray' is not connected to the root 'thigh'", NULL);
  expect_fail(body_json(SEG("x") "," SEGS3 "," SEG("y"), JOINTS3, SENSORS3), MOCAP_E_MODEL,
              "joints: segments 'x' and 'y' are not connected to the root", NULL);
  expect_fail(body_json(SEGS3, "", SENSORS3), MOCAP_E_MODEL, "joints: empty", "3 segments");
}
END_TEST

START_TEST(defect_two_roots) {
  expect_fail(body_json(SEGS3 "," SEG("arm") "," SEG("hand"), JOINTS3 "," BALL("wrist", "arm", "hand"),
                        SENSORS3),
              MOCAP_E_MODEL, "joints: more than one root segment ('thigh' and 'arm')", NULL);
}
END_TEST

START_TEST(defect_hinge_without_axis) {
  expect_fail(body_json(SEGS3, JOINT_T("knee", "thigh", "shank", "\"type\": \"hinge\"") "," BALL("ankle", "shank", "foot"),
                        SENSORS3),
              MOCAP_E_MODEL, "joints[0] (knee).axis: a hinge joint needs an axis", NULL);
}
END_TEST

START_TEST(defect_zero_axis) {
  expect_fail(body_json(SEGS3, HINGE("knee", "thigh", "shank", "[0, 0, 0]") "," BALL("ankle", "shank", "foot"),
                        SENSORS3),
              MOCAP_E_MODEL, "joints[0] (knee).axis: zero vector", NULL);
}
END_TEST

START_TEST(defect_bad_joint_type) {
  expect_fail(body_json(SEGS3, JOINT_T("knee", "thigh", "shank", "\"type\": \"hnge\"") "," BALL("ankle", "shank", "foot"),
                        SENSORS3),
              MOCAP_E_MODEL, "joints[0] (knee).type: unknown joint type 'hnge'", NULL);
  expect_fail(body_json(SEGS3, JOINT_T("knee", "thigh", "shank", "\"kind\": 1") "," BALL("ankle", "shank", "foot"),
                        SENSORS3),
              MOCAP_E_PARSE, "joints[0] (knee).type: missing", NULL);
}
END_TEST

START_TEST(defect_non_unit_quaternion) {
  expect_fail(body_json(SEGS3, JOINTS3, SENSOR_Q("pelvis_imu", "thigh", "[1.01, 0, 0, 0]")),
              MOCAP_E_MODEL,
              "sensors[0] (pelvis_imu).orientation: quaternion is not unit (norm 1.0100000, "
              "tolerance 1e-06)",
              NULL);
  expect_fail(body_json(SEGS3, JOINTS3, SENSOR_Q("imu", "thigh", "[0, 0, 1.000002, 0]")),
              MOCAP_E_MODEL, "sensors[0] (imu).orientation: quaternion is not unit (norm 1.0000020",
              NULL);
  expect_fail(body_json(SEGS3, JOINTS3, SENSOR_Q("imu", "thigh", "[0, 0, 0, 0]")), MOCAP_E_MODEL,
              "sensors[0] (imu).orientation: quaternion is not unit (norm 0.0000000", NULL);
  /* Within tolerance: accepted and made exactly unit. */
  mocap_body *b = expect_ok(body_json(SEGS3, JOINTS3, SENSOR_Q("imu", "thigh", "[0, 0, 1.0000005, 0]")));
  ck_assert(fabs(b->sensors[0].q_bs[2] - 1.0) < 1e-15);
  mocap_body_destroy(&b);
  b = expect_ok(body_json(SEGS3, JOINTS3, SENSOR_Q("imu", "thigh", "[0.4999998, 0.5, -0.5, 0.5]")));
  const double *q = b->sensors[0].q_bs;
  ck_assert(fabs(sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]) - 1.0) < 1e-15);
  mocap_body_destroy(&b);
}
END_TEST

START_TEST(defect_sensor_without_segment) {
  expect_fail(body_json(SEGS3, JOINTS3,
                        SENSORS3 ",{\"name\": \"x\", \"offset\": [0, 0, 0], \"orientation\": [1, 0, 0, 0]}"),
              MOCAP_E_PARSE, "sensors[2] (x).segment: missing", NULL);
  expect_fail(body_json(SEGS3, JOINTS3, "{\"segment\": \"thigh\"}"), MOCAP_E_PARSE,
              "sensors[0].name: missing", NULL);
}
END_TEST

START_TEST(defect_missing_fields) {
  expect_fail("{\"segments\": [], \"joints\": [], \"sensors\": []}", MOCAP_E_PARSE, "name: missing",
              NULL);
  expect_fail("{\"name\": \"t\", \"joints\": [], \"sensors\": []}", MOCAP_E_PARSE,
              "segments: missing", NULL);
  expect_fail("{\"name\": \"t\", \"segments\": [{\"name\": \"a\"}], \"sensors\": []}", MOCAP_E_PARSE,
              "joints: missing", NULL);
  expect_fail("{\"name\": \"t\", \"segments\": [{\"name\": \"a\"}], \"joints\": []}", MOCAP_E_PARSE,
              "sensors: missing", NULL);
  expect_fail(body_json("", "", ""), MOCAP_E_MODEL, "segments: empty", NULL);
  expect_fail(body_json(SEGS3, JOINT_T("knee", "thigh", "shank", "\"type\": \"ball\"")
                        "," "{\"name\": \"ankle\", \"parent\": \"shank\", \"child\": \"foot\", "
                        "\"parent_offset\": [0, 0, -0.4], \"type\": \"ball\"}",
                        SENSORS3),
              MOCAP_E_PARSE, "joints[1] (ankle).child_offset: missing", NULL);
  expect_fail(body_json(SEGS3, JOINTS3, "{\"name\": \"s\", \"segment\": \"thigh\", \"offset\": [0, 0, 0]}"),
              MOCAP_E_PARSE, "sensors[0] (s).orientation: missing", NULL);
  expect_fail(body_json(SEG("a") "," "{\"name\": \"\"}", "", ""), MOCAP_E_PARSE,
              "segments[1].name: empty name", NULL);
}
END_TEST

START_TEST(defect_wrong_types) {
  expect_fail(body_json(SEGS3, JOINT_T("knee", "thigh", "shank", "\"type\": \"ball\"") ","
                        "{\"name\": \"ankle\", \"parent\": \"shank\", \"child\": \"foot\", "
                        "\"parent_offset\": \"0, 0, -0.4\", \"child_offset\": [0, 0, 0], \"type\": \"ball\"}",
                        SENSORS3),
              MOCAP_E_PARSE, "joints[1] (ankle).parent_offset: expected an array of 3 numbers",
              "found a string");
  expect_fail(body_json(SEGS3, JOINTS3,
                        "{\"name\": \"s\", \"segment\": \"thigh\", \"offset\": [0, 0], "
                        "\"orientation\": [1, 0, 0, 0]}"),
              MOCAP_E_PARSE, "sensors[0] (s).offset: expected an array of 3 numbers",
              "found 2 elements");
  expect_fail(body_json(SEGS3, JOINTS3,
                        "{\"name\": \"s\", \"segment\": \"thigh\", \"offset\": [0, \"1\", 0], "
                        "\"orientation\": [1, 0, 0, 0]}"),
              MOCAP_E_PARSE, "sensors[0] (s).offset: element 1: expected a number", NULL);
  expect_fail(body_json(SEGS3, JOINTS3,
                        "{\"name\": \"s\", \"segment\": \"thigh\", \"offset\": [0, 0, 0], "
                        "\"orientation\": [1, 0, 0]}"),
              MOCAP_E_PARSE, "sensors[0] (s).orientation: expected an array of 4 numbers", NULL);
  expect_fail(body_json(SEGS3, JOINTS3,
                        "{\"name\": \"s\", \"segment\": 3, \"offset\": [0, 0, 0], "
                        "\"orientation\": [1, 0, 0, 0]}"),
              MOCAP_E_PARSE, "sensors[0] (s).segment: expected a string, found a number", NULL);
  expect_fail(body_json(SEGS3, JOINTS3, SENSOR_Q("s", "thigh", "[1e999, 0, 0, 0]")),
              MOCAP_E_PARSE, "sensors[0] (s).orientation: element 0: not a finite number", NULL);
  expect_fail(body_json(SEGS3 ", 5", JOINTS3, SENSORS3), MOCAP_E_PARSE,
              "segments[3]: expected an object, found a number", NULL);
  expect_fail("{\"name\": \"t\", \"segments\": {}, \"joints\": [], \"sensors\": []}", MOCAP_E_PARSE,
              "segments: expected an array, found an object", NULL);
  expect_fail("{\"name\": [\"t\"], \"segments\": [], \"joints\": [], \"sensors\": []}",
              MOCAP_E_PARSE, "name: expected a string, found an array", NULL);
  expect_fail("[1, 2]", MOCAP_E_PARSE, "expected a JSON object at the top level", NULL);
}
END_TEST

START_TEST(defect_json_syntax) {
  /* A missing colon on line 5. */
  expect_fail("{\n  \"name\": \"t\",\n  \"segments\": [\n    {\"name\": \"a\"},\n"
              "    {\"name\" \"b\"}\n  ],\n  \"joints\": [],\n  \"sensors\": []\n}\n",
              MOCAP_E_PARSE, BAD ":5: JSON syntax error near '\"b\"}'", NULL);
  /* A trailing comma on line 5 makes the ']' on line 7 unexpected. */
  expect_fail("{\n  \"name\": \"t\",\n  \"segments\": [\n    {\"name\": \"a\"}\n,\n\n  ],\n"
              "  \"joints\": []\n}\n",
              MOCAP_E_PARSE, BAD ":7: JSON syntax error near ']", NULL);
  expect_fail("{\"name\": \"t\"} trailing", MOCAP_E_PARSE, BAD ":1: JSON syntax error near 'trailing'",
              NULL);
  expect_fail("", MOCAP_E_PARSE, BAD ":1: JSON syntax error", NULL);
}
END_TEST

/* A couple of defects through real files: the message starts with the path. */
START_TEST(defect_files) {
  char *dir = tu_mkdtemp();
  char *path = tu_path(dir, "x.json");
  char want[4200];
  mocap_body *b = (mocap_body *)&b;
  mocap_error err = {0, ""};

  ck_assert_int_eq(tu_write_file(path, body_json(SEGS3, HINGE("r_knee", "thigh", "r_lower_lg", "[0, 1, 0]")
                                                 "," BALL("ankle", "shank", "foot"),
                                                 SENSORS3)),
                   0);
  ck_assert_int_eq(mocap_body_load(path, &b, &err), MOCAP_E_MODEL);
  ck_assert_ptr_null(b);
  snprintf(want, sizeof want, "%s: joints[0] (r_knee).child: unknown segment 'r_lower_lg'", path);
  ck_assert_str_eq(err.msg, want);

  ck_assert_int_eq(tu_write_file(path, "{\n  \"name\": \"t\",\n  \"segments\": [\n    {\"name\": 1\n  ]\n}\n"), 0);
  ck_assert_int_eq(mocap_body_load(path, &b, &err), MOCAP_E_PARSE);
  snprintf(want, sizeof want, "%s:5: JSON syntax error near ']'", path);
  ck_assert_str_eq(err.msg, want);

  remove(path);
  ck_assert_int_eq(mocap_body_load(path, &b, &err), MOCAP_E_IO);
  ck_assert_ptr_null(b);
  snprintf(want, sizeof want, "%s: cannot read: ", path);
  ck_assert_msg(strncmp(err.msg, want, strlen(want)) == 0, "message '%s'", err.msg);
  assert_has(err.msg, "No such file");
  rmdir(dir);
  free(path);
  free(dir);
}
END_TEST

static Suite *body_suite(void) {
  Suite *s = suite_create("body");
  TCase *m = tcase_create("models");
  tcase_add_test(m, lower_body_loads);
  tcase_add_test(m, lower_body_sensor_frames_are_realistic);
  tcase_add_test(m, full_body_loads);
  tcase_add_test(m, fk_identity_lower_body);
  tcase_add_test(m, fk_identity_full_body);
  tcase_add_test(m, fk_connects_joints_in_any_pose);
  suite_add_tcase(s, m);

  TCase *io = tcase_create("io");
  tcase_add_test(io, round_trip_lower_body);
  tcase_add_test(io, round_trip_full_body);
  tcase_add_test(io, round_trip_exact_numbers);
  tcase_add_test(io, optional_radius_and_sigmas);
  tcase_add_test(io, save_to_bad_path_fails_cleanly);
  tcase_add_test(io, copy_is_deep);
  tcase_add_test(io, destroy_and_find_accept_null);
  tcase_add_test(io, valid_variants);
  suite_add_tcase(s, io);

  TCase *d = tcase_create("defects");
  tcase_add_test(d, defect_unknown_joint_parent);
  tcase_add_test(d, defect_unknown_joint_child);
  tcase_add_test(d, defect_unknown_sensor_segment);
  tcase_add_test(d, defect_duplicate_segment);
  tcase_add_test(d, defect_duplicate_joint);
  tcase_add_test(d, defect_duplicate_sensor);
  tcase_add_test(d, defect_child_of_two_joints);
  tcase_add_test(d, defect_cycle);
  tcase_add_test(d, defect_disconnected);
  tcase_add_test(d, defect_two_roots);
  tcase_add_test(d, defect_hinge_without_axis);
  tcase_add_test(d, defect_zero_axis);
  tcase_add_test(d, defect_bad_joint_type);
  tcase_add_test(d, defect_non_unit_quaternion);
  tcase_add_test(d, defect_sensor_without_segment);
  tcase_add_test(d, defect_missing_fields);
  tcase_add_test(d, defect_wrong_types);
  tcase_add_test(d, defect_json_syntax);
  tcase_add_test(d, defect_files);
  suite_add_tcase(s, d);
  return s;
}

int main(void) { return tu_run_suite(body_suite()); }
