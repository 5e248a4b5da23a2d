/* import_mapping.c: the device-ID-to-sensor mapping of `mocap import`.
 *
 * Two file formats (docs/import.md):
 *  - text: one `ID<TAB>sensor`, `ID sensor` or `ID=sensor` per line, '#'
 *    starts a comment, blank lines are skipped, an optional first line
 *    `device_id sensor` is a header;
 *  - OpenSense's IMUMappings.xml: <ExperimentalSensor name="_ID"> elements
 *    with a <name_in_model> child (the OpenSim 4 layout), or
 *    <XsensNameMapping> elements with <name> (or <name_in_experiment>) and
 *    <name_in_model> children. Comments are skipped; other elements (such as
 *    <trial_prefix>) are ignored. Only these few elements are read, so this is
 *    a scanner for the file OpenSense writes, not a general XML parser.
 * A leading '_' of an ID is dropped (OpenSense writes "_00B40B91"); IDs
 * compare case-insensitively. Sensor names are resolved against the body by
 * mocap_import_body_sensor: an exact body sensor name first, else the OpenSim
 * translation below. */
#define _POSIX_C_SOURCE 200809L
#include "mocap/import.h"

#include <ctype.h>
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include "core/names.h"
#include "core/util.h"
#include "io/reader.h"

/* OpenSim body (Rajagopal / Gait2392 naming) -> bundled lower_body sensor. */
static const char *const OPENSIM_NAMES[][2] = {
    {"pelvis", "pelvis_imu"},        {"femur_r", "r_upper_leg_imu"}, {"tibia_r", "r_lower_leg_imu"},
    {"calcn_r", "r_foot_imu"},       {"femur_l", "l_upper_leg_imu"}, {"tibia_l", "l_lower_leg_imu"},
    {"calcn_l", "l_foot_imu"}};
#define N_OPENSIM (sizeof OPENSIM_NAMES / sizeof OPENSIM_NAMES[0])
/* Longest mapping file read, bytes (a mapping is a few lines). */
#define MAPPING_MAX_BYTES (16u << 20)

const char *mocap_import_opensim_sensor(const char *name) {
  if (!name) return NULL;
  size_t n = strlen(name);
  if (n > 4 && !strcmp(name + n - 4, "_imu")) n -= 4;
  for (size_t i = 0; i < N_OPENSIM; ++i)
    if (strlen(OPENSIM_NAMES[i][0]) == n && !strncmp(name, OPENSIM_NAMES[i][0], n))
      return OPENSIM_NAMES[i][1];
  return NULL;
}

int mocap_import_body_sensor(const mocap_body *body, const char *name) {
  if (!body || !name) return -1;
  int s = mocap_body_find_sensor(body, name);
  if (s >= 0) return s;
  const char *t = mocap_import_opensim_sensor(name);
  return t ? mocap_body_find_sensor(body, t) : -1;
}

void mocap_import_mapping_destroy(mocap_import_mapping **m) {
  if (!m || !*m) return;
  mocap_import_mapping *p = *m;
  mocap__free_strings(p->device_id, p->n);
  mocap__free_strings(p->sensor, p->n);
  mocap__free(p->line);
  mocap__free(p->path);
  mocap__free(p);
  *m = NULL;
}

typedef struct builder {
  mocap_import_mapping *m;
  size_t cap;
  mocap__names ids;       /* device IDs so far (case-insensitive) -> entry */
  const char *line_at;    /* line counting for the XML scanner: position ... */
  long line_no;           /* ... and its line */
} builder;

/* Appends one entry, checking the ID is new and both fields are sane. */
static int add_entry(builder *b, const char *path, long line, const char *id, size_t id_len,
                     const char *name, size_t name_len, mocap_error *err) {
  while (id_len && isspace((unsigned char)*id)) ++id, --id_len;
  while (id_len && isspace((unsigned char)id[id_len - 1])) --id_len;
  while (name_len && isspace((unsigned char)*name)) ++name, --name_len;
  while (name_len && isspace((unsigned char)name[name_len - 1])) --name_len;
  if (id_len && *id == '_') ++id, --id_len;
  if (!id_len) return mocap_error_set(err, MOCAP_E_PARSE, path, line, "empty sensor ID");
  if (!name_len)
    return mocap_error_set(err, MOCAP_E_PARSE, path, line, "sensor ID '%.*s': empty sensor name",
                           (int)id_len, id);
  for (size_t i = 0; i < name_len; ++i)
    if (isspace((unsigned char)name[i]))
      return mocap_error_set(err, MOCAP_E_PARSE, path, line,
                             "sensor name '%.*s' contains a space (expected 'ID<TAB>sensor')",
                             (int)name_len, name);
  mocap_import_mapping *m = b->m;
  long seen = mocap__names_findn(&b->ids, id, id_len);
  if (seen >= 0)
    return mocap_error_set(err, MOCAP_E_PARSE, path, line,
                           "sensor ID '%.*s' appears again (first on line %ld)", (int)id_len, id,
                           m->line[seen]);
  if (m->n >= MOCAP_IMPORT_MAX_MAPPING)
    return mocap_error_set(err, MOCAP_E_PARSE, path, line, "more than %d entries (the limit of a mapping)",
                           MOCAP_IMPORT_MAX_MAPPING);
  if (m->n == b->cap) {
    size_t nc = b->cap ? 2 * b->cap : 16;
    char **a = mocap__realloc_array(m->device_id, nc, sizeof *a);
    if (a) m->device_id = a;
    char **c = mocap__realloc_array(m->sensor, nc, sizeof *c);
    if (c) m->sensor = c;
    long *l = mocap__realloc_array(m->line, nc, sizeof *l);
    if (l) m->line = l;
    if (!a || !c || !l) return mocap_error_set(err, MOCAP_E_NOMEM, path, 0, "out of memory");
    b->cap = nc;
  }
  char *ids = mocap__strndup(id, id_len), *ns = mocap__strndup(name, name_len);
  if (!ids || !ns || mocap__names_add(&b->ids, ids, m->n) == -2) {
    mocap__free(ids);
    mocap__free(ns);
    return mocap_error_set(err, MOCAP_E_NOMEM, path, 0, "out of memory");
  }
  m->device_id[m->n] = ids;
  m->sensor[m->n] = ns;
  m->line[m->n] = line;
  m->n++;
  return MOCAP_OK;
}

static long line_of(const char *text, const char *p) {
  long l = 1;
  for (const char *q = text; q < p; ++q) l += *q == '\n';
  return l;
}

/* The line of p, counted on from the last position asked for (the scanner
 * moves forward), so the whole file is counted once. */
static long line_at(builder *b, const char *text, const char *p) {
  if (!b->line_at || p < b->line_at) {
    b->line_at = text;
    b->line_no = 1;
  }
  for (const char *q = b->line_at; q < p; ++q) b->line_no += *q == '\n';
  b->line_at = p;
  return b->line_no;
}

/* The first occurrence of needle in [p, end), or NULL: a search that stops
 * at the element's end, so a missing child costs the element's length, not
 * the rest of the file's. */
static const char *find_in(const char *p, const char *end, const char *needle) {
  size_t n = strlen(needle);
  for (const char *q = p; q && q + n <= end; ++q) {
    q = memchr(q, needle[0], (size_t)(end - q));
    if (!q || q + n > end) return NULL;
    if (!memcmp(q, needle, n)) return q;
  }
  return NULL;
}

/* ------------------------------------------------------------ text */

static int parse_text(builder *b, const char *path, char *text, mocap_error *err) {
  long line = 0;
  int first = 1;
  for (char *s = text; s && *s;) {
    char *nl = strchr(s, '\n');
    if (nl) *nl = 0;
    ++line;
    char *hash = strchr(s, '#');
    if (hash) *hash = 0;
    size_t n = strlen(s);
    while (n && isspace((unsigned char)s[n - 1])) s[--n] = 0;
    char *t = s;
    while (*t && isspace((unsigned char)*t)) ++t;
    if (*t) {
      const char *id, *name;
      size_t il, nl2;
      char *eq = strchr(t, '=');
      if (eq) {
        id = t;
        il = (size_t)(eq - t);
        name = eq + 1;
        nl2 = strlen(name);
      } else {
        size_t a = strcspn(t, " \t");
        id = t;
        il = a;
        const char *r = t + a;
        while (*r == ' ' || *r == '\t') ++r;
        name = r;
        nl2 = strlen(r);
        if (!nl2)
          return mocap_error_set(err, MOCAP_E_PARSE, path, line,
                                 "expected 'ID<TAB>sensor' or 'ID=sensor', got '%s'", t);
      }
      int header = first && !eq &&
                   ((il == 9 && !strncasecmp(id, "device_id", 9)) || (il == 2 && !strncasecmp(id, "id", 2)));
      first = 0;
      if (!header) {
        int st = add_entry(b, path, line, id, il, name, nl2, err);
        if (st) return st;
      }
    }
    s = nl ? nl + 1 : NULL;
  }
  return MOCAP_OK;
}

/* ------------------------------------------------------------ XML */

/* The text of the first <tag>...</tag> inside [p, end), or NULL. */
static const char *child_text(const char *p, const char *end, const char *tag, size_t *len) {
  char open[64], close[64];
  snprintf(open, sizeof open, "<%s>", tag);
  snprintf(close, sizeof close, "</%s>", tag);
  const char *a = find_in(p, end, open);
  if (!a) return NULL;
  a += strlen(open);
  const char *c = find_in(a, end, close);
  if (!c) return NULL;
  *len = (size_t)(c - a);
  return a;
}

/* Parses the elements <elem ...>...</elem> of text (comments already
 * blanked). */
static int parse_xml_elements(builder *b, const char *path, const char *text, const char *elem,
                              mocap_error *err) {
  char open[64], close[64];
  snprintf(open, sizeof open, "<%s", elem);
  snprintf(close, sizeof close, "</%s>", elem);
  size_t ol = strlen(open);
  for (const char *p = strstr(text, open); p; p = strstr(p + 1, open)) {
    if (p[ol] != '>' && p[ol] != ' ' && p[ol] != '\t' && p[ol] != '\n' && p[ol] != '\r' &&
        p[ol] != '/')
      continue; /* a longer tag name, e.g. <ExperimentalSensors> */
    long line = line_at(b, text, p);
    const char *gt = strchr(p, '>');
    if (!gt) return mocap_error_set(err, MOCAP_E_PARSE, path, line, "<%s: unterminated tag", elem);
    const char *end = gt[-1] == '/' ? gt : strstr(gt, close);
    if (!end)
      return mocap_error_set(err, MOCAP_E_PARSE, path, line, "<%s> without </%s>", elem, elem);
    /* The ID: a name="..." attribute, else a <name> / <name_in_experiment> child. */
    const char *id = NULL;
    size_t il = 0;
    const char *attr = find_in(p, gt, "name=");
    if (attr) {
      char q = attr[5];
      if (q == '"' || q == '\'') {
        const char *e = strchr(attr + 6, q);
        if (e && e < gt) {
          id = attr + 6;
          il = (size_t)(e - id);
        }
      }
    }
    if (!id) id = child_text(gt, end, "name_in_experiment", &il);
    if (!id) id = child_text(gt, end, "name", &il);
    if (!id)
      return mocap_error_set(err, MOCAP_E_PARSE, path, line,
                             "<%s>: no sensor ID (a name=\"...\" attribute or a <name> child)", elem);
    size_t nl = 0;
    const char *name = child_text(gt, end, "name_in_model", &nl);
    if (!name)
      return mocap_error_set(err, MOCAP_E_PARSE, path, line, "<%s name=\"%.*s\">: no <name_in_model>",
                             elem, (int)il, id);
    int st = add_entry(b, path, line, id, il, name, nl, err);
    if (st) return st;
  }
  return MOCAP_OK;
}

static int parse_xml(builder *b, const char *path, char *text, mocap_error *err) {
  /* Blank comments (keeping newlines, so line numbers stay right). */
  for (char *c = strstr(text, "<!--"); c; c = strstr(c, "<!--")) {
    char *e = strstr(c + 4, "-->");
    if (!e)
      return mocap_error_set(err, MOCAP_E_PARSE, path, line_of(text, c), "unterminated comment");
    for (char *q = c; q < e + 3; ++q)
      if (*q != '\n') *q = ' ';
    c = e + 3;
  }
  int st = parse_xml_elements(b, path, text, "ExperimentalSensor", err);
  if (!st) st = parse_xml_elements(b, path, text, "XsensNameMapping", err);
  if (!st && b->m->n == 0)
    return mocap_error_set(err, MOCAP_E_PARSE, path, 0,
                           "no <ExperimentalSensor> or <XsensNameMapping> elements");
  return st;
}

int mocap_import_mapping_load(const char *path, mocap_import_mapping **out, mocap_error *err) {
  if (!path || !out) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "mapping: NULL argument");
  *out = NULL;
  char *text = NULL;
  size_t n = 0;
  int st = mocap__read_file(path, "cannot open", MAPPING_MAX_BYTES, 1, &text, &n, err);
  if (st) return st;
  builder b;
  memset(&b, 0, sizeof b);
  b.m = mocap__calloc(1, sizeof(mocap_import_mapping));
  if (!b.m || !(b.m->path = mocap__strdup(path)) || mocap__names_init(&b.ids, 64, 1)) {
    mocap__free(text);
    mocap_import_mapping_destroy(&b.m);
    mocap__names_free(&b.ids);
    return mocap_error_set(err, MOCAP_E_NOMEM, path, 0, "out of memory");
  }
  char *body = text;
  if (n >= 3 && (unsigned char)body[0] == 0xEF && (unsigned char)body[1] == 0xBB &&
      (unsigned char)body[2] == 0xBF)
    body += 3; /* UTF-8 byte order mark */
  const char *t = body;
  while (*t && isspace((unsigned char)*t)) ++t;
  st = *t == '<' ? parse_xml(&b, path, body, err) : parse_text(&b, path, body, err);
  if (!st && b.m->n == 0) st = mocap_error_set(err, MOCAP_E_PARSE, path, 0, "no mapping entries");
  mocap__free(text);
  mocap__names_free(&b.ids);
  if (st) {
    mocap_import_mapping_destroy(&b.m);
    return st;
  }
  *out = b.m;
  return MOCAP_OK;
}
