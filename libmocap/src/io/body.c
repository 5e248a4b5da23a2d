/* body.c: the body file (biomechanical model): JSON parsing and validation,
 * copying, name look-up and forward kinematics (the writer is body_save.c).
 *
 * The file format and its frames are described in mocap/body.h and
 * docs/models.md. Errors are reported as "<file>[:<line>]: <field path>: <what
 * is wrong>", e.g. "m.json: joints[2] (r_knee).child: unknown segment 'x'".
 * Structural faults (wrong JSON type, missing field, wrong array length) return
 * MOCAP_E_PARSE; semantic faults (unknown or duplicate names, a joint graph that
 * is not a tree, a bad axis or quaternion) return MOCAP_E_MODEL. */
#define _POSIX_C_SOURCE 200809L
#include "mocap/body.h"

#include <cjson/cJSON.h>
#include <errno.h>
#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <stddef.h>
#include <string.h>

#include "core/names.h"
#include "core/util.h"
#include "io/json.h"
#include "io/reader.h"
#include "mocap/quat.h"
#include "mocap/vec3.h"

/* Below this norm a hinge axis has no direction. */
#define BODY_AXIS_MIN_NORM 1e-12
/* Largest body file read, bytes (a 10^5-segment body is about 5 MB). */
#define BODY_MAX_BYTES ((size_t)256 << 20)
/* How many characters of the text after a JSON syntax error to quote. */
#define BODY_SNIPPET_LEN 20
/* Room for a field path such as "joints[12] (r_knee)". */
#define BODY_FIELD_MAX 192

/* ---------------------------------------------------------------- destroy */

static void body_free(mocap_body *b) {
  if (!b) return;
  if (b->segments)
    for (size_t i = 0; i < b->n_segments; ++i) mocap__free(b->segments[i].name);
  if (b->joints)
    for (size_t i = 0; i < b->n_joints; ++i) mocap__free(b->joints[i].name);
  if (b->sensors)
    for (size_t i = 0; i < b->n_sensors; ++i) mocap__free(b->sensors[i].name);
  mocap__free(b->segments);
  mocap__free(b->joints);
  mocap__free(b->sensors);
  mocap__free(b->joint_order);
  mocap__free(b->name);
  mocap__free(b->path);
  mocap__free(b);
}

void mocap_body_destroy(mocap_body **body) {
  if (!body || !*body) return;
  body_free(*body);
  *body = NULL;
}

/* ------------------------------------------------------------------ parse */

typedef struct parse_ctx {
  const char *file; /* for messages; may be NULL */
  mocap_error *err;
  mocap__names seg_index, joint_index, sensor_index; /* name -> index, for unique names and references */
} parse_ctx;

/* "<file>: <field>: <what>" and returns status. */
static int fail(const parse_ctx *c, int status, const char *field, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;

static int fail(const parse_ctx *c, int status, const char *field, const char *fmt, ...) {
  char what[MOCAP_ERROR_MAX];
  va_list ap;
  va_start(ap, fmt);
  vsnprintf(what, sizeof what, fmt, ap);
  va_end(ap);
  if (field && *field) return mocap_error_set(c->err, status, c->file, 0, "%s: %s", field, what);
  return mocap_error_set(c->err, status, c->file, 0, "%s", what);
}

static const char *json_type_name(const cJSON *v) {
  if (!v) return "nothing";
  if (cJSON_IsString(v)) return "a string";
  if (cJSON_IsNumber(v)) return "a number";
  if (cJSON_IsBool(v)) return "a boolean";
  if (cJSON_IsNull(v)) return "null";
  if (cJSON_IsArray(v)) return "an array";
  if (cJSON_IsObject(v)) return "an object";
  return "an unknown value";
}

/* Builds "<prefix>.<key>" into out. */
static void field_join(char *out, size_t n, const char *prefix, const char *key) {
  if (prefix && *prefix)
    snprintf(out, n, "%s.%s", prefix, key);
  else
    snprintf(out, n, "%s", key);
}

/* A required non-empty string member, duplicated into *out. */
static int get_name(const parse_ctx *c, const cJSON *obj, const char *key, const char *prefix,
                    char **out) {
  char f[BODY_FIELD_MAX + 32];
  field_join(f, sizeof f, prefix, key);
  const cJSON *v = cJSON_GetObjectItemCaseSensitive(obj, key);
  if (!v) return fail(c, MOCAP_E_PARSE, f, "missing");
  if (!cJSON_IsString(v) || !v->valuestring)
    return fail(c, MOCAP_E_PARSE, f, "expected a string, found %s", json_type_name(v));
  if (!v->valuestring[0]) return fail(c, MOCAP_E_PARSE, f, "empty name");
  *out = mocap__strdup(v->valuestring);
  if (!*out) return fail(c, MOCAP_E_NOMEM, f, "out of memory");
  return MOCAP_OK;
}

/* A required string member, borrowed from the JSON tree. */
static int get_string_ref(const parse_ctx *c, const cJSON *obj, const char *key,
                          const char *prefix, const char **out) {
  char f[BODY_FIELD_MAX + 32];
  field_join(f, sizeof f, prefix, key);
  const cJSON *v = cJSON_GetObjectItemCaseSensitive(obj, key);
  if (!v) return fail(c, MOCAP_E_PARSE, f, "missing");
  if (!cJSON_IsString(v) || !v->valuestring)
    return fail(c, MOCAP_E_PARSE, f, "expected a string, found %s", json_type_name(v));
  *out = v->valuestring;
  return MOCAP_OK;
}

/* A required array of exactly n finite numbers. */
static int get_numbers(const parse_ctx *c, const cJSON *obj, const char *key, const char *prefix,
                       int n, double *out) {
  char f[BODY_FIELD_MAX + 32];
  field_join(f, sizeof f, prefix, key);
  const cJSON *v = cJSON_GetObjectItemCaseSensitive(obj, key);
  if (!v) return fail(c, MOCAP_E_PARSE, f, "missing");
  if (!cJSON_IsArray(v))
    return fail(c, MOCAP_E_PARSE, f, "expected an array of %d numbers, found %s", n,
                json_type_name(v));
  int len = cJSON_GetArraySize(v);
  if (len != n)
    return fail(c, MOCAP_E_PARSE, f, "expected an array of %d numbers, found %d element%s", n,
                len, len == 1 ? "" : "s");
  int i = 0;
  const cJSON *e;
  cJSON_ArrayForEach(e, v) {
    if (!cJSON_IsNumber(e))
      return fail(c, MOCAP_E_PARSE, f, "element %d: expected a number, found %s", i,
                  json_type_name(e));
    if (!isfinite(e->valuedouble))
      return fail(c, MOCAP_E_PARSE, f, "element %d: not a finite number", i);
    out[i++] = e->valuedouble;
  }
  return MOCAP_OK;
}

/* An optional positive finite number: *out untouched when absent. */
/* An optional positive finite number of at most max: *out untouched when
 * absent. */
static int get_opt_positive(const parse_ctx *c, const cJSON *obj, const char *key, const char *prefix, double max,
                            const char *unit, double *out) {
  const cJSON *v = cJSON_GetObjectItemCaseSensitive(obj, key);
  if (!v) return MOCAP_OK;
  char f[BODY_FIELD_MAX + 32];
  field_join(f, sizeof f, prefix, key);
  if (!cJSON_IsNumber(v)) return fail(c, MOCAP_E_PARSE, f, "expected a number, found %s", json_type_name(v));
  if (!isfinite(v->valuedouble) || !(v->valuedouble > 0))
    return fail(c, MOCAP_E_MODEL, f, "must be a positive number (got %g)", v->valuedouble);
  if (v->valuedouble > max)
    return fail(c, MOCAP_E_MODEL, f, "%g %s is implausible (at most %g %s)", v->valuedouble, unit, max, unit);
  *out = v->valuedouble;
  return MOCAP_OK;
}

/* The Euclidean norm of v[0..n), computed on v / max|v_i| so that it cannot
 * overflow or underflow (a plain sum of squares of 1e308 is infinite). */
static double safe_norm(const double *v, int n) {
  double m = 0;
  for (int i = 0; i < n; ++i)
    if (fabs(v[i]) > m) m = fabs(v[i]);
  if (m == 0) return 0;
  double s = 0;
  for (int i = 0; i < n; ++i) s += (v[i] / m) * (v[i] / m);
  return m * sqrt(s);
}

/* 1 if v[0..n) is a unit vector to rounding (its squared norm within 4
 * epsilon of 1): normalising it again would only move its last bits. */
static int is_unit(const double *v, int n) {
  double s = 0;
  for (int i = 0; i < n; ++i) s += v[i] * v[i];
  return fabs(s - 1.0) <= 4.0 * DBL_EPSILON;
}

/* A required offset: 3 finite numbers, at most MOCAP_BODY_MAX_OFFSET_M from
 * the segment's origin (a body is not larger than that). */
static int get_offset(const parse_ctx *c, const cJSON *obj, const char *key, const char *prefix, double out[3]) {
  int rc = get_numbers(c, obj, key, prefix, 3, out);
  if (rc) return rc;
  double n = safe_norm(out, 3);
  if (!(n <= MOCAP_BODY_MAX_OFFSET_M)) {
    char f[BODY_FIELD_MAX + 32];
    field_join(f, sizeof f, prefix, key);
    return fail(c, MOCAP_E_MODEL, f, "%g m from the segment's origin is implausible (at most %g m)", n,
                MOCAP_BODY_MAX_OFFSET_M);
  }
  return MOCAP_OK;
}

/* A required member that is an array of at most max elements; its length in
 * *n. */
static int get_array(const parse_ctx *c, const cJSON *root, const char *key, size_t max, const cJSON **arr,
                     size_t *n) {
  const cJSON *v = cJSON_GetObjectItemCaseSensitive(root, key);
  if (!v) return fail(c, MOCAP_E_PARSE, key, "missing");
  if (!cJSON_IsArray(v))
    return fail(c, MOCAP_E_PARSE, key, "expected an array, found %s", json_type_name(v));
  size_t len = 0;
  for (const cJSON *e = v->child; e; e = e->next) ++len;
  if (len > max) return fail(c, MOCAP_E_MODEL, key, "%zu elements, more than the limit of %zu", len, max);
  *arr = v;
  *n = len;
  return MOCAP_OK;
}

/* The element's field path: "joints[2] (r_knee)" or "joints[2]" before the
 * name is known. */
static void item_field(char *out, size_t n, const char *list, size_t i, const char *name) {
  if (name)
    snprintf(out, n, "%s[%zu] (%s)", list, i, name);
  else
    snprintf(out, n, "%s[%zu]", list, i);
}

/* "<item>.name: duplicate name 'x' (also <list>[k])". */
static int dup_name(const parse_ctx *c, const char *item, const char *name, const char *list,
                    size_t k) {
  char f[BODY_FIELD_MAX + 32];
  field_join(f, sizeof f, item, "name");
  return fail(c, MOCAP_E_MODEL, f, "duplicate name '%s' (also %s[%zu])", name, list, k);
}

/* The head every element of segments, joints and sensors shares: an object
 * with a "name" unique in its array (index: the array's names so far). items
 * and stride address the array (each element's struct starts with its
 * name), *count becomes i + 1 once the name is set (so a failure frees what
 * was built), and f names the element, with its name when with_name. */
_Static_assert(offsetof(mocap_segment, name) == 0 && offsetof(mocap_joint, name) == 0 &&
                   offsetof(mocap_sensor, name) == 0,
               "parse_item_head reads each element's name at its start");

static int parse_item_head(const parse_ctx *c, const cJSON *e, const char *section, size_t i, void *items,
                           size_t stride, size_t *count, mocap__names *index, int with_name, char *f,
                           size_t fcap) {
  char **name = (char **)((char *)items + i * stride);
  item_field(f, fcap, section, i, NULL);
  if (!cJSON_IsObject(e)) return fail(c, MOCAP_E_PARSE, f, "expected an object, found %s", json_type_name(e));
  int rc = get_name(c, e, "name", f, name);
  if (rc) return rc;
  *count = i + 1;
  if (with_name) item_field(f, fcap, section, i, *name);
  long k = mocap__names_add(index, *name, i);
  if (k == -2) return fail(c, MOCAP_E_NOMEM, f, "out of memory");
  if (k >= 0) return dup_name(c, f, *name, section, (size_t)k);
  return MOCAP_OK;
}

static int parse_segments(parse_ctx *c, const cJSON *arr, mocap_body *b) {
  size_t i = 0;
  const cJSON *e;
  char f[BODY_FIELD_MAX];
  cJSON_ArrayForEach(e, arr) {
    b->segments[i].parent_joint = -1;
    int rc = parse_item_head(c, e, "segments", i, b->segments, sizeof *b->segments, &b->n_segments, &c->seg_index, 0,
                             f, sizeof f);
    if (rc) return rc;
    item_field(f, sizeof f, "segments", i, b->segments[i].name);
    if ((rc = get_opt_positive(c, e, "radius", f, MOCAP_BODY_MAX_OFFSET_M, "m", &b->segments[i].radius))) return rc;
    ++i;
  }
  return MOCAP_OK;
}

/* Looks up a segment named by a string member. */
static int get_segment_ref(const parse_ctx *c, const cJSON *obj, const char *key,
                           const char *prefix, int *out) {
  const char *s = NULL;
  int rc = get_string_ref(c, obj, key, prefix, &s);
  if (rc) return rc;
  long k = mocap__names_find(&c->seg_index, s);
  if (k < 0) {
    char f[BODY_FIELD_MAX + 32];
    field_join(f, sizeof f, prefix, key);
    return fail(c, MOCAP_E_MODEL, f, "unknown segment '%s'", s);
  }
  *out = (int)k;
  return MOCAP_OK;
}

static int parse_joints(parse_ctx *c, const cJSON *arr, mocap_body *b) {
  size_t i = 0;
  const cJSON *e;
  char f[BODY_FIELD_MAX];
  cJSON_ArrayForEach(e, arr) {
    mocap_joint *j = &b->joints[i];
    int rc = parse_item_head(c, e, "joints", i, b->joints, sizeof *b->joints, &b->n_joints, &c->joint_index, 1, f,
                             sizeof f);
    if (rc) return rc;
    if ((rc = get_segment_ref(c, e, "parent", f, &j->parent))) return rc;
    if ((rc = get_segment_ref(c, e, "child", f, &j->child))) return rc;
    if ((rc = get_offset(c, e, "parent_offset", f, j->parent_offset))) return rc;
    if ((rc = get_offset(c, e, "child_offset", f, j->child_offset))) return rc;

    const char *type = NULL;
    if ((rc = get_string_ref(c, e, "type", f, &type))) return rc;
    char ff[BODY_FIELD_MAX + 32];
    if (strcmp(type, "ball") == 0) {
      j->type = MOCAP_JOINT_BALL;
      j->axis[0] = j->axis[1] = j->axis[2] = 0.0; /* a ball joint's axis is ignored */
    } else if (strcmp(type, "hinge") == 0) {
      j->type = MOCAP_JOINT_HINGE;
      field_join(ff, sizeof ff, f, "axis");
      if (!cJSON_GetObjectItemCaseSensitive(e, "axis"))
        return fail(c, MOCAP_E_MODEL, ff, "a hinge joint needs an axis");
      if ((rc = get_numbers(c, e, "axis", f, 3, j->axis))) return rc;
      if (!is_unit(j->axis, 3)) {
        /* Scaled by the largest component first: [0, 1, 1e308] is a
         * direction too, and its plain squared norm would overflow. */
        double m = fmax(fabs(j->axis[0]), fmax(fabs(j->axis[1]), fabs(j->axis[2])));
        if (m > 0) mocap_vec3_scale(j->axis, 1.0 / m, j->axis);
        double n = mocap_vec3_norm(j->axis);
        if (!(m * n >= BODY_AXIS_MIN_NORM))
          return fail(c, MOCAP_E_MODEL, ff, "zero vector: a hinge axis needs a direction");
        mocap_vec3_scale(j->axis, 1.0 / n, j->axis);
      }
    } else {
      field_join(ff, sizeof ff, f, "type");
      return fail(c, MOCAP_E_MODEL, ff, "unknown joint type '%s' (expected \"ball\" or \"hinge\")",
                  type);
    }
    ++i;
  }
  return MOCAP_OK;
}

static int parse_sensors(parse_ctx *c, const cJSON *arr, mocap_body *b) {
  size_t i = 0;
  const cJSON *e;
  char f[BODY_FIELD_MAX];
  cJSON_ArrayForEach(e, arr) {
    mocap_sensor *s = &b->sensors[i];
    int rc = parse_item_head(c, e, "sensors", i, b->sensors, sizeof *b->sensors, &b->n_sensors, &c->sensor_index, 1,
                             f, sizeof f);
    if (rc) return rc;
    if ((rc = get_segment_ref(c, e, "segment", f, &s->segment))) return rc;
    if ((rc = get_offset(c, e, "offset", f, s->offset))) return rc;
    if ((rc = get_numbers(c, e, "orientation", f, 4, s->q_bs))) return rc;
    double n = safe_norm(s->q_bs, 4);
    if (!(fabs(n - 1.0) <= MOCAP_BODY_UNIT_TOL)) {
      char ff[BODY_FIELD_MAX + 32];
      field_join(ff, sizeof ff, f, "orientation");
      return fail(c, MOCAP_E_MODEL, ff, "quaternion is not unit (norm %.7f, tolerance %g)", n,
                  MOCAP_BODY_UNIT_TOL);
    }
    /* Within tolerance: make it unit so later maths need not care (one that
     * is unit to rounding already is kept bit for bit, so a saved body
     * reads back the same). */
    if (!is_unit(s->q_bs, 4))
      for (int k = 0; k < 4; ++k) s->q_bs[k] /= n;
    if ((rc = get_opt_positive(c, e, "orientation_sigma", f, MOCAP_BODY_MAX_ORI_SIGMA, "rad", &s->ori_sigma)))
      return rc;
    if ((rc = get_opt_positive(c, e, "offset_sigma", f, MOCAP_BODY_MAX_OFFSET_M, "m", &s->offset_sigma))) return rc;
    ++i;
  }
  return MOCAP_OK;
}

/* Appends "'name'" to a list "a, b and c" being built in out (size n). */
static void list_append(char *out, size_t n, const char *name, size_t index, size_t total) {
  size_t len = strlen(out);
  if (len + 1 >= n) return;
  const char *sep = index == 0 ? "" : (index + 1 == total ? " and " : ", ");
  snprintf(out + len, n - len, "%s'%s'", sep, name);
}

/* Checks that the joints form a tree, finds the root and a parents-first joint
 * order (breadth first from the root, in file order at each level). Linear in
 * the size of the body: each segment's child joints are listed once
 * (first_child / next_sibling, in file order). */
static int build_tree(const parse_ctx *c, mocap_body *b) {
  size_t ns = b->n_segments, nj = b->n_joints;
  char list[MOCAP_ERROR_MAX];
  int rc = MOCAP_OK;
  int *has_child = mocap__calloc(ns, sizeof *has_child);
  int *reached = mocap__calloc(ns, sizeof *reached);
  int *queue = mocap__calloc(ns, sizeof *queue);
  int *first_child = mocap__calloc(ns, sizeof *first_child), *last_child = mocap__calloc(ns, sizeof *last_child);
  int *next_sibling = mocap__calloc(nj, sizeof *next_sibling);
  b->joint_order = mocap__calloc(nj, sizeof *b->joint_order);
  if (!has_child || !reached || !queue || !first_child || !last_child || !next_sibling || !b->joint_order) {
    rc = fail(c, MOCAP_E_NOMEM, NULL, "out of memory");
    goto done;
  }
  for (size_t i = 0; i < ns; ++i) first_child[i] = last_child[i] = -1;

  for (size_t k = 0; k < nj; ++k) {
    const mocap_joint *j = &b->joints[k];
    if (j->parent == j->child) {
      rc = fail(c, MOCAP_E_MODEL, "joints",
                "the joint graph is not a tree: cycle through '%s' (joints[%zu] (%s) connects it "
                "to itself)",
                b->segments[j->child].name, k, j->name);
      goto done;
    }
    mocap_segment *s = &b->segments[j->child];
    if (s->parent_joint >= 0) {
      rc = fail(c, MOCAP_E_MODEL, "joints",
                "segment '%s' is the child of two joints (joints[%d] (%s) and joints[%zu] (%s))",
                s->name, s->parent_joint, b->joints[s->parent_joint].name, k, j->name);
      goto done;
    }
    s->parent_joint = (int)k;
    has_child[j->parent] = 1;
    next_sibling[k] = -1;
    if (last_child[j->parent] < 0)
      first_child[j->parent] = (int)k;
    else
      next_sibling[last_child[j->parent]] = (int)k;
    last_child[j->parent] = (int)k;
  }

  /* Roots are segments that are no joint's child. A root in no joint at all is
   * an isolated segment; two roots with children are two separate trees. */
  size_t n_roots = 0, n_isolated = 0, n_tree_roots = 0;
  int root = -1;
  for (size_t i = 0; i < ns; ++i) {
    if (b->segments[i].parent_joint >= 0) continue;
    ++n_roots;
    if (has_child[i]) {
      ++n_tree_roots;
      if (root < 0) root = (int)i;
    } else {
      ++n_isolated;
    }
  }
  if (ns > 1 && nj == 0) {
    rc = fail(c, MOCAP_E_MODEL, "joints",
              "empty, but the body has %zu segments (only a one-segment body may have no joints)",
              ns);
    goto done;
  }
  if (ns == 1) root = 0;
  if (n_tree_roots > 1) {
    list[0] = '\0';
    size_t k = 0;
    for (size_t i = 0; i < ns && k < n_tree_roots; ++i)
      if (b->segments[i].parent_joint < 0 && has_child[i])
        list_append(list, sizeof list, b->segments[i].name, k++, n_tree_roots);
    rc = fail(c, MOCAP_E_MODEL, "joints", "more than one root segment (%s)", list);
    goto done;
  }
  if (ns > 1 && n_isolated > 0 && root >= 0) {
    list[0] = '\0';
    size_t k = 0;
    for (size_t i = 0; i < ns && k < n_isolated; ++i)
      if (b->segments[i].parent_joint < 0 && !has_child[i])
        list_append(list, sizeof list, b->segments[i].name, k++, n_isolated);
    rc = fail(c, MOCAP_E_MODEL, "joints", "segment%s %s %s not connected to the root '%s'",
              n_isolated > 1 ? "s" : "", list, n_isolated > 1 ? "are" : "is",
              b->segments[root].name);
    goto done;
  }

  /* Breadth first from the root; whatever is not reached hangs below a cycle. */
  size_t head = 0, tail = 0, n_order = 0;
  if (root >= 0) {
    queue[tail++] = root;
    reached[root] = 1;
  }
  while (head < tail) {
    int s = queue[head++];
    for (int k = first_child[s]; k >= 0; k = next_sibling[k]) {
      const mocap_joint *j = &b->joints[k];
      if (reached[j->child]) continue;
      reached[j->child] = 1;
      queue[tail++] = j->child;
      b->joint_order[n_order++] = k;
    }
  }
  if (tail < ns) {
    /* Follow parents up from an unreached segment until one repeats: that one
     * lies on a cycle (every unreached segment has exactly one parent). */
    int s = -1;
    for (size_t i = 0; i < ns && s < 0; ++i)
      if (!reached[i] && b->segments[i].parent_joint >= 0) s = (int)i;
    memset(has_child, 0, ns * sizeof *has_child); /* reused as "visited" */
    while (!has_child[s]) {
      has_child[s] = 1;
      s = b->joints[b->segments[s].parent_joint].parent;
    }
    list[0] = '\0';
    int t = s;
    size_t len = 0;
    do {
      len = strlen(list);
      snprintf(list + len, sizeof list - len, "%s'%s'", len ? " -> " : "", b->segments[t].name);
      t = b->joints[b->segments[t].parent_joint].parent;
    } while (t != s && strlen(list) + 1 < sizeof list);
    len = strlen(list);
    snprintf(list + len, sizeof list - len, " -> '%s'", b->segments[s].name);
    rc = fail(c, MOCAP_E_MODEL, "joints",
              "the joint graph is not a tree: cycle through '%s' (child to parent: %s)",
              b->segments[s].name, list);
    goto done;
  }
  b->root = root;

done:
  mocap__free(has_child);
  mocap__free(reached);
  mocap__free(queue);
  mocap__free(first_child);
  mocap__free(last_child);
  mocap__free(next_sibling);
  return rc;
}

/* Line (1-based) of position pos in text. */
static long line_of(const char *text, const char *pos) {
  long line = 1;
  for (const char *p = text; p < pos && *p; ++p)
    if (*p == '\n') ++line;
  return line;
}

static int syntax_error(const parse_ctx *c, const char *json, const char *pos) {
  if (!pos) pos = json;
  long line = line_of(json, pos);
  char snip[BODY_SNIPPET_LEN + 1];
  size_t n = 0;
  while (n < BODY_SNIPPET_LEN && pos[n] && pos[n] != '\n' && pos[n] != '\r') {
    snip[n] = pos[n];
    ++n;
  }
  snip[n] = '\0';
  if (n == 0)
    return mocap_error_set(c->err, MOCAP_E_PARSE, c->file, line,
                           "JSON syntax error near the end of the input");
  return mocap_error_set(c->err, MOCAP_E_PARSE, c->file, line, "JSON syntax error near '%s'",
                         snip);
}

static int parse_tree(parse_ctx *c, const cJSON *root, mocap_body *b) {
  int rc;
  if (!cJSON_IsObject(root))
    return fail(c, MOCAP_E_PARSE, NULL, "expected a JSON object at the top level, found %s",
                json_type_name(root));
  if ((rc = get_name(c, root, "name", NULL, &b->name))) return rc;

  const cJSON *segs = NULL, *joints = NULL, *sensors = NULL;
  size_t ns = 0, nj = 0, nn = 0;
  if ((rc = get_array(c, root, "segments", MOCAP_BODY_MAX_SEGMENTS, &segs, &ns))) return rc;
  if ((rc = get_array(c, root, "joints", MOCAP_BODY_MAX_SEGMENTS, &joints, &nj))) return rc;
  if ((rc = get_array(c, root, "sensors", MOCAP_BODY_MAX_SENSORS, &sensors, &nn))) return rc;
  if (ns == 0) return fail(c, MOCAP_E_MODEL, "segments", "empty: a body needs a segment");

  /* Counts stay 0 until elements are filled, so a failure frees only names
   * that were set. */
  b->segments = mocap__calloc(ns, sizeof *b->segments);
  b->joints = mocap__calloc(nj, sizeof *b->joints);
  b->sensors = mocap__calloc(nn, sizeof *b->sensors);
  if (!b->segments || !b->joints || !b->sensors || mocap__names_init(&c->seg_index, ns, 0) ||
      mocap__names_init(&c->joint_index, nj, 0) || mocap__names_init(&c->sensor_index, nn, 0))
    return fail(c, MOCAP_E_NOMEM, NULL, "out of memory");
  if ((rc = parse_segments(c, segs, b))) return rc;
  if ((rc = parse_joints(c, joints, b))) return rc;
  if ((rc = parse_sensors(c, sensors, b))) return rc;
  return build_tree(c, b);
}

int mocap_body_parse(const char *json, const char *name, mocap_body **out, mocap_error *err) {
  parse_ctx c;
  memset(&c, 0, sizeof c);
  c.file = name;
  c.err = err;
  if (!out) return mocap_error_set(err, MOCAP_E_INVALID, name, 0, "no output pointer");
  *out = NULL;
  if (!json) return mocap_error_set(err, MOCAP_E_INVALID, name, 0, "no JSON text");

  const char *end = NULL;
  int oom = 0;
  cJSON *root = mocap__json_parse(json, &end, 1, &oom);
  if (!root) return oom ? fail(&c, MOCAP_E_NOMEM, NULL, "out of memory") : syntax_error(&c, json, end);

  mocap_body *b = mocap__calloc(1, sizeof *b);
  int rc = b ? MOCAP_OK : fail(&c, MOCAP_E_NOMEM, NULL, "out of memory");
  if (!rc) rc = parse_tree(&c, root, b);
  if (!rc && name) {
    b->path = mocap__strdup(name);
    if (!b->path) rc = fail(&c, MOCAP_E_NOMEM, NULL, "out of memory");
  }
  cJSON_Delete(root);
  mocap__names_free(&c.seg_index);
  mocap__names_free(&c.joint_index);
  mocap__names_free(&c.sensor_index);
  if (rc) {
    body_free(b);
    return rc;
  }
  *out = b;
  return MOCAP_OK;
}

int mocap_body_load(const char *path, mocap_body **out, mocap_error *err) {
  if (!out) return mocap_error_set(err, MOCAP_E_INVALID, path, 0, "no output pointer");
  *out = NULL;
  if (!path) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "no body file path");
  char *text = NULL;
  int rc = mocap__read_file(path, "cannot read", BODY_MAX_BYTES, 1, &text, NULL, err);
  if (rc) return rc;
  rc = mocap_body_parse(text, path, out, err);
  mocap__free(text);
  return rc;
}


/* ------------------------------------------------------------------- copy */

int mocap_body_copy(const mocap_body *body, mocap_body **out) {
  if (!out) return MOCAP_E_INVALID;
  *out = NULL;
  if (!body) return MOCAP_E_INVALID;
  mocap_body *b = mocap__calloc(1, sizeof *b);
  if (!b) return MOCAP_E_NOMEM;
  b->root = body->root;
  b->name = mocap__strdup(body->name);
  b->path = mocap__strdup(body->path);
  b->segments = mocap__calloc(body->n_segments, sizeof *b->segments);
  b->joints = mocap__calloc(body->n_joints, sizeof *b->joints);
  b->sensors = mocap__calloc(body->n_sensors, sizeof *b->sensors);
  b->joint_order = mocap__calloc(body->n_joints, sizeof *b->joint_order);
  int bad = (body->name && !b->name) || (body->path && !b->path) || !b->segments || !b->joints ||
            !b->sensors || !b->joint_order;
  /* Each count grows with its copied elements, so body_free frees exactly
   * what was duplicated if a later allocation fails. */
  for (size_t i = 0; !bad && i < body->n_segments; ++i) {
    b->segments[i] = body->segments[i];
    b->segments[i].name = mocap__strdup(body->segments[i].name);
    b->n_segments = i + 1;
    bad = !b->segments[i].name;
  }
  for (size_t i = 0; !bad && i < body->n_joints; ++i) {
    b->joints[i] = body->joints[i];
    b->joints[i].name = mocap__strdup(body->joints[i].name);
    b->joint_order[i] = body->joint_order[i];
    b->n_joints = i + 1;
    bad = !b->joints[i].name;
  }
  for (size_t i = 0; !bad && i < body->n_sensors; ++i) {
    b->sensors[i] = body->sensors[i];
    b->sensors[i].name = mocap__strdup(body->sensors[i].name);
    b->n_sensors = i + 1;
    bad = !b->sensors[i].name;
  }
  if (bad) {
    body_free(b);
    return MOCAP_E_NOMEM;
  }
  *out = b;
  return MOCAP_OK;
}

/* ----------------------------------------------------------------- lookup */

int mocap_body_find_segment(const mocap_body *body, const char *name) {
  if (!body || !name) return -1;
  for (size_t i = 0; i < body->n_segments; ++i)
    if (strcmp(body->segments[i].name, name) == 0) return (int)i;
  return -1;
}

int mocap_body_find_joint(const mocap_body *body, const char *name) {
  if (!body || !name) return -1;
  for (size_t i = 0; i < body->n_joints; ++i)
    if (strcmp(body->joints[i].name, name) == 0) return (int)i;
  return -1;
}

int mocap_body_find_sensor(const mocap_body *body, const char *name) {
  if (!body || !name) return -1;
  for (size_t i = 0; i < body->n_sensors; ++i)
    if (strcmp(body->sensors[i].name, name) == 0) return (int)i;
  return -1;
}

/* ------------------------------------------------------ forward kinematics */

/* For each joint j (parent P, child C) in parents-first order, the joint
 * centre must coincide in L (constraint (3)):
 *   p^L_C = p^L_P + R(q^{LP}) r_j^P - R(q^{LC}) r_j^C. */
void mocap_body_forward_kinematics(const mocap_body *body, const double *seg_quat,
                                   const double root_pos[3], double *seg_pos) {
  if (!body || !seg_quat || !root_pos || !seg_pos || body->root < 0) return;
  double *pr = seg_pos + 3 * body->root;
  pr[0] = root_pos[0];
  pr[1] = root_pos[1];
  pr[2] = root_pos[2];
  for (size_t k = 0; k < body->n_joints; ++k) {
    const mocap_joint *j = &body->joints[body->joint_order[k]];
    double a[3], b[3];
    mocap_quat_rotate(seg_quat + 4 * j->parent, j->parent_offset, a);
    mocap_quat_rotate(seg_quat + 4 * j->child, j->child_offset, b);
    const double *pp = seg_pos + 3 * j->parent;
    double *pc = seg_pos + 3 * j->child;
    for (int i = 0; i < 3; ++i) pc[i] = pp[i] + a[i] - b[i];
  }
}
