/* body_save.c: mocap_body_save (mocap/body.h), the writer of the body file
 * that body.c reads: every field the reader knows, numbers in the shortest
 * form that reads back to the same double, written atomically (io/atomic.h),
 * so that save -> load gives the body back bit for bit. */
#include <stdio.h>
#include <stdlib.h>

#include "io/atomic.h"
#include "mocap/body.h"

static void put_string(FILE *fp, const char *s) {
  fputc('"', fp);
  for (const unsigned char *p = (const unsigned char *)s; *p; ++p) {
    if (*p == '"' || *p == '\\')
      fprintf(fp, "\\%c", *p);
    else if (*p < 0x20)
      fprintf(fp, "\\u%04x", *p);
    else
      fputc(*p, fp);
  }
  fputc('"', fp);
}

/* The shortest of %.15g, %.16g, %.17g that reads back to the same double, so
 * a round trip is exact and common values stay readable. */
static void put_number(FILE *fp, double v) {
  char buf[40];
  for (int prec = 15; prec <= 17; ++prec) {
    snprintf(buf, sizeof buf, "%.*g", prec, v);
    if (strtod(buf, NULL) == v) break;
  }
  fputs(buf, fp);
}

static void put_numbers(FILE *fp, const double *v, int n) {
  fputc('[', fp);
  for (int i = 0; i < n; ++i) {
    if (i) fputs(", ", fp);
    put_number(fp, v[i]);
  }
  fputc(']', fp);
}

int mocap_body_save(const mocap_body *body, const char *path, mocap_error *err) {
  if (!body) return mocap_error_set(err, MOCAP_E_INVALID, path, 0, "no body to save");
  mocap__atomic_file f;
  int rc = mocap__atomic_open(&f, path, err);
  if (rc) return rc;
  FILE *fp = f.fp;
  fputs("{\n  \"name\": ", fp);
  put_string(fp, body->name ? body->name : "");
  fputs(",\n  \"segments\": [", fp);
  for (size_t i = 0; i < body->n_segments; ++i) {
    fputs(i ? ",\n    {\"name\": " : "\n    {\"name\": ", fp);
    put_string(fp, body->segments[i].name);
    if (body->segments[i].radius > 0) {
      fputs(", \"radius\": ", fp);
      put_number(fp, body->segments[i].radius);
    }
    fputc('}', fp);
  }
  fputs(body->n_segments ? "\n  ],\n  \"joints\": [" : "],\n  \"joints\": [", fp);
  for (size_t i = 0; i < body->n_joints; ++i) {
    const mocap_joint *j = &body->joints[i];
    fputs(i ? ",\n    {\"name\": " : "\n    {\"name\": ", fp);
    put_string(fp, j->name);
    fputs(", \"parent\": ", fp);
    put_string(fp, body->segments[j->parent].name);
    fputs(", \"child\": ", fp);
    put_string(fp, body->segments[j->child].name);
    fputs(",\n     \"parent_offset\": ", fp);
    put_numbers(fp, j->parent_offset, 3);
    fputs(", \"child_offset\": ", fp);
    put_numbers(fp, j->child_offset, 3);
    fputs(",\n     \"type\": ", fp);
    put_string(fp, j->type == MOCAP_JOINT_HINGE ? "hinge" : "ball");
    if (j->type == MOCAP_JOINT_HINGE) {
      fputs(", \"axis\": ", fp);
      put_numbers(fp, j->axis, 3);
    }
    fputc('}', fp);
  }
  fputs(body->n_joints ? "\n  ],\n  \"sensors\": [" : "],\n  \"sensors\": [", fp);
  for (size_t i = 0; i < body->n_sensors; ++i) {
    const mocap_sensor *s = &body->sensors[i];
    fputs(i ? ",\n    {\"name\": " : "\n    {\"name\": ", fp);
    put_string(fp, s->name);
    fputs(", \"segment\": ", fp);
    put_string(fp, body->segments[s->segment].name);
    fputs(",\n     \"offset\": ", fp);
    put_numbers(fp, s->offset, 3);
    fputs(", \"orientation\": ", fp);
    put_numbers(fp, s->q_bs, 4);
    if (s->ori_sigma > 0) {
      fputs(", \"orientation_sigma\": ", fp);
      put_number(fp, s->ori_sigma);
    }
    if (s->offset_sigma > 0) {
      fputs(", \"offset_sigma\": ", fp);
      put_number(fp, s->offset_sigma);
    }
    fputc('}', fp);
  }
  fputs(body->n_sensors ? "\n  ]\n}\n" : "]\n}\n", fp);
  return mocap__atomic_commit(&f, err);
}
