/* fuzz_body.c: the body file parser (mocap_body_parse). A body that parses
 * must survive save -> load unchanged (every name, offset, axis, quaternion,
 * radius and sigma bit for bit) and its deep copy must equal it. */
#include <stdlib.h>
#include <string.h>

#include <mocap/mocap.h>

#include "fuzz_util.h"

static void same_bodies(const mocap_body *a, const mocap_body *b) {
  if (strcmp(a->name, b->name) || a->n_segments != b->n_segments || a->n_joints != b->n_joints ||
      a->n_sensors != b->n_sensors || a->root != b->root)
    fz_fail("body header differs");
  for (size_t i = 0; i < a->n_segments; ++i)
    if (strcmp(a->segments[i].name, b->segments[i].name) || a->segments[i].parent_joint != b->segments[i].parent_joint ||
        !fz_same_doubles(&a->segments[i].radius, &b->segments[i].radius, 1))
      fz_fail("segment %zu differs", i);
  for (size_t i = 0; i < a->n_joints; ++i) {
    const mocap_joint *x = &a->joints[i], *y = &b->joints[i];
    if (strcmp(x->name, y->name) || x->parent != y->parent || x->child != y->child || x->type != y->type ||
        !fz_same_doubles(x->parent_offset, y->parent_offset, 3) || !fz_same_doubles(x->child_offset, y->child_offset, 3) ||
        !fz_same_doubles(x->axis, y->axis, 3) || a->joint_order[i] != b->joint_order[i])
      fz_fail("joint %zu differs", i);
  }
  for (size_t i = 0; i < a->n_sensors; ++i) {
    const mocap_sensor *x = &a->sensors[i], *y = &b->sensors[i];
    if (strcmp(x->name, y->name) || x->segment != y->segment || !fz_same_doubles(x->offset, y->offset, 3) ||
        !fz_same_doubles(x->q_bs, y->q_bs, 4) || !fz_same_doubles(&x->ori_sigma, &y->ori_sigma, 1) ||
        !fz_same_doubles(&x->offset_sigma, &y->offset_sigma, 1))
      fz_fail("sensor %zu differs", i);
  }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  char *text = fz_string(data, size);
  mocap_body *a = NULL, *b = NULL, *c = NULL;
  mocap_error err;
  mocap_error_clear(&err);
  if (mocap_body_parse(text, "fuzz.json", &a, &err) == MOCAP_OK) {
    const char *path = fz_path(0, "body.json");
    if (mocap_body_save(a, path, &err) != MOCAP_OK) fz_fail("save: %s", err.msg);
    if (mocap_body_load(path, &b, &err) != MOCAP_OK) fz_fail("reload: %s", err.msg);
    same_bodies(a, b);
    if (mocap_body_copy(a, &c) != MOCAP_OK) fz_fail("copy failed");
    same_bodies(a, c);
    /* Name look-ups agree with the indices. */
    for (size_t i = 0; i < a->n_sensors; ++i)
      if ((size_t)mocap_body_find_sensor(a, a->sensors[i].name) != i) fz_fail("find_sensor");
  } else if (!err.msg[0] || strchr(err.msg, '\n')) {
    fz_fail("an error without a one-line message");
  }
  mocap_body_destroy(&a);
  mocap_body_destroy(&b);
  mocap_body_destroy(&c);
  free(text);
  return 0;
}
