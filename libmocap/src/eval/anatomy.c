/* anatomy.c: the anatomical ranges of motion and the check of a joint-angle
 * table against them (anatomy.h, docs/anatomy.md). */
#include "mocap/anatomy.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* Degrees, right side, in libmocap's convention (docs/conventions.md: hip and
 * shoulder flexion negative forwards, knee flexion positive, ankle
 * plantarflexion positive, right abduction negative outwards, right internal
 * rotation positive). Clinical ranges of motion (e.g. AAOS, Norkin & White)
 * widened by about 10 degrees: the check finds estimates that no body makes,
 * not athletes. */
typedef struct {
  const char *kind;
  double lo[3], hi[3];
} range_row;

static const range_row RANGES[] = {
    /*            flexion      abduction    rotation */
    {"hip",      {-140, -60, -55}, {40, 40, 55}},
    {"knee",     {-15, -20, -50}, {160, 20, 50}},
    {"ankle",    {-45, -40, -45}, {65, 40, 45}},
    {"ballfoot", {-80, -30, -30}, {50, 30, 30}},
    {"spine",    {-35, -40, -40}, {60, 40, 40}},  /* l5s1, l4l3, l1t12, t9t8, each */
    {"neck",     {-80, -55, -90}, {90, 55, 90}},  /* t1c7, c1head */
    {"clavicle", {-40, -40, -40}, {40, 40, 40}},  /* c7shoulder */
    {"shoulder", {-190, -190, -100}, {70, 55, 100}},
    {"elbow",    {-160, -25, -100}, {15, 25, 100}},
    {"wrist",    {-90, -45, -35}, {90, 45, 35}},
};

static const range_row *kind_of(const char *joint) {
  if (!joint) return NULL;
  const char *n = (!strncmp(joint, "r_", 2) || !strncmp(joint, "l_", 2)) ? joint + 2 : joint;
  const char *kind = n;
  if (!strcmp(n, "l5s1") || !strcmp(n, "l4l3") || !strcmp(n, "l1t12") || !strcmp(n, "t9t8")) kind = "spine";
  else if (!strcmp(n, "t1c7") || !strcmp(n, "c1head")) kind = "neck";
  else if (!strcmp(n, "c7shoulder")) kind = "clavicle";
  for (size_t i = 0; i < sizeof RANGES / sizeof RANGES[0]; ++i)
    if (!strcmp(RANGES[i].kind, kind)) return &RANGES[i];
  return NULL;
}

int mocap_anatomy_range(const char *joint, int dof, double *lo, double *hi) {
  const range_row *r = kind_of(joint);
  if (!r || dof < 0 || dof > 2) return 0;
  double a = r->lo[dof], b = r->hi[dof];
  /* The left side mirrors the right through the sagittal plane. */
  if (joint[0] == 'l' && joint[1] == '_' && dof > 0) {
    const double t = a;
    a = -b;
    b = -t;
  }
  if (lo) *lo = a;
  if (hi) *hi = b;
  return 1;
}

static int cmp_double(const void *a, const void *b) {
  const double x = *(const double *)a, y = *(const double *)b;
  return x < y ? -1 : x > y;
}

int mocap_anatomy_check(const mocap_body *body, const mocap_table *t, mocap_anatomy_angle **out, size_t *n_outside,
                        mocap_error *err) {
  if (!body || !t || !out || !n_outside) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "anatomy: NULL argument");
  *out = NULL;
  *n_outside = 0;
  static const char *DOF[3] = {"flexion", "abduction", "rotation"};
  const int tc = mocap_table_find(t, "time");
  mocap_anatomy_angle *a = calloc(3 * body->n_joints + 1, sizeof *a);
  double *v = malloc((t->n_rows + 1) * sizeof *v);
  if (!a || !v) {
    free(a);
    free(v);
    return mocap_error_set(err, MOCAP_E_NOMEM, NULL, 0, "anatomy: out of memory");
  }
  for (size_t j = 0; j < body->n_joints; ++j)
    for (int d = 0; d < 3; ++d) {
      mocap_anatomy_angle *x = &a[3 * j + (size_t)d];
      x->joint = (int)j;
      x->dof = d;
      x->known = mocap_anatomy_range(body->joints[j].name, d, &x->lo, &x->hi);
      x->min = x->max = x->p01 = x->p99 = x->first_s = x->last_s = NAN;
      char name[256];
      snprintf(name, sizeof name, "%s.%s", body->joints[j].name, DOF[d]);
      const int c = mocap_table_find(t, name);
      if (c < 0) {
        free(a);
        free(v);
        return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "anatomy: the joint-angle table has no column '%s'", name);
      }
      size_t n = 0;
      for (size_t r = 0; r < t->n_rows; ++r) {
        const double y = t->data[r * t->n_cols + (size_t)c];
        if (!isfinite(y)) continue;
        v[n++] = y;
        if (x->known && (y < x->lo || y > x->hi)) {
          const double ts = tc >= 0 ? t->data[r * t->n_cols + (size_t)tc] : (double)r;
          if (x->outside == 0) x->first_s = ts;
          x->last_s = ts;
          x->outside++;
        }
      }
      if (n == 0) continue;
      qsort(v, n, sizeof *v, cmp_double);
      x->min = v[0];
      x->max = v[n - 1];
      x->p01 = v[(size_t)floor(0.01 * (double)(n - 1))];
      x->p99 = v[(size_t)ceil(0.99 * (double)(n - 1))];
      *n_outside += x->outside > 0;
    }
  free(v);
  *out = a;
  return MOCAP_OK;
}
