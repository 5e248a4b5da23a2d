/* bvh.c: the BVH reader and writer (bvh.h has the conventions).
 *
 * The reader is a tokenizer over the whole file in memory that keeps line
 * numbers for messages, and a recursive-descent parser of the HIERARCHY
 * grammar
 *   file   := HIERARCHY ROOT joint MOTION Frames: N Frame Time: dt numbers
 *   joint  := NAME { OFFSET x y z [CHANNELS n ch...] (JOINT NAME joint | End Site { OFFSET x y z })* }
 * with a depth limit so a malicious file cannot exhaust the stack.
 * The writer walks the body tree (parents before children) and writes each
 * frame's Euler angles of q^{PC} in BVH axes. It touches core and io only. */
#define _POSIX_C_SOURCE 200809L
#include "mocap/bvh.h"

#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/names.h"
#include "core/util.h"
#include "io/atomic.h"
#include "io/reader.h"
#include "mocap/quat.h"

/* Deepest nesting of joints accepted (MVN full body is 10 deep). */
#define BVH_MAX_DEPTH 256
/* Largest file read into memory, bytes. */
#define BVH_MAX_BYTES ((size_t)1 << 31)
/* Angles (deg) printed as 0 rather than -0.000000000 (half the last decimal). */
#define BVH_PRINT_ZERO 5e-10
/* A pose table's quaternions may be off unit norm by this (they are
 * normalised); more means a wrong column, not rounding. */
#define BVH_UNIT_TOL 1e-3
/* Longest token quoted in a message. */
#define BVH_QUOTE_MAX 40

typedef struct {
  const char *name; /* for messages */
  const char *s;    /* the text */
  size_t pos, len;
  long line;      /* line of the last token returned */
  char tok[256];  /* the last token (truncated copy) */
  size_t tok_len; /* its full length */
  mocap_error *err;
  mocap_bvh *b;
  size_t cap_joints;
  mocap__names joint_index; /* joint name -> index, for unique names */
} bvh_parser;

/* Next whitespace-separated token into p->tok; 0 at the end of the text. */
static int next_token(bvh_parser *p) {
  while (p->pos < p->len && isspace((unsigned char)p->s[p->pos])) {
    if (p->s[p->pos] == '\n') ++p->line;
    ++p->pos;
  }
  if (p->pos >= p->len) {
    p->tok[0] = '\0';
    p->tok_len = 0;
    return 0;
  }
  size_t start = p->pos;
  while (p->pos < p->len && !isspace((unsigned char)p->s[p->pos])) ++p->pos;
  size_t n = p->pos - start;
  p->tok_len = n;
  if (n >= sizeof p->tok) n = sizeof p->tok - 1;
  memcpy(p->tok, p->s + start, n);
  p->tok[n] = '\0';
  return 1;
}

static int fail(bvh_parser *p, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static int fail(bvh_parser *p, const char *fmt, ...) {
  char msg[MOCAP_ERROR_MAX];
  va_list ap;
  va_start(ap, fmt);
  vsnprintf(msg, sizeof msg, fmt, ap);
  va_end(ap);
  return mocap_error_set(p->err, MOCAP_E_PARSE, p->name, p->line, "%s", msg);
}

/* The last token, quoted for a message (or "end of file"). */
static const char *quoted(bvh_parser *p, char *buf, size_t cap) {
  if (p->tok_len == 0) return "end of file";
  snprintf(buf, cap, "'%.*s%s'", BVH_QUOTE_MAX, p->tok, p->tok_len > BVH_QUOTE_MAX ? "..." : "");
  return buf;
}

static int expect(bvh_parser *p, const char *word, const char *where) {
  char q[64];
  if (!next_token(p) || strcmp(p->tok, word) != 0) {
    char w[128];
    snprintf(w, sizeof w, "%s: expected '%s', got", where, word);
    return fail(p, "%s %s", w, quoted(p, q, sizeof q));
  }
  return MOCAP_OK;
}

static int parse_number(bvh_parser *p, double *out, const char *where) {
  char q[64];
  if (!next_token(p)) return fail(p, "%s: expected a number, got end of file", where);
  char *end = NULL;
  errno = 0;
  double v = strtod(p->tok, &end);
  if (end == p->tok || *end != '\0' || p->tok_len >= sizeof p->tok || !isfinite(v)) {
    char w[200];
    snprintf(w, sizeof w, "%s: expected a finite number, got", where);
    return fail(p, "%s %s", w, quoted(p, q, sizeof q));
  }
  *out = v;
  return MOCAP_OK;
}

static int channel_of(const char *s) {
  static const char *const names[6] = {"Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation"};
  for (int i = 0; i < 6; ++i)
    if (strcmp(s, names[i]) == 0) return i;
  return -1;
}

static int add_joint(bvh_parser *p, const char *name, int parent) {
  mocap_bvh *b = p->b;
  if (b->n_joints == p->cap_joints) {
    size_t cap = p->cap_joints ? 2 * p->cap_joints : 32;
    mocap_bvh_joint *nj = mocap__realloc_array(b->joints, cap, sizeof *nj);
    if (!nj) return -1;
    b->joints = nj;
    p->cap_joints = cap;
  }
  mocap_bvh_joint *j = &b->joints[b->n_joints];
  memset(j, 0, sizeof *j);
  j->parent = parent;
  j->name = mocap__strdup(name);
  if (!j->name) return -1;
  b->n_joints++;
  if (mocap__names_add(&p->joint_index, j->name, b->n_joints - 1) == -2) return -1;
  return (int)b->n_joints - 1;
}

static int parse_joint(bvh_parser *p, int parent, int depth) {
  char q[64], where[320];
  if (depth > BVH_MAX_DEPTH) return fail(p, "joints nested deeper than the limit of 256");
  if (!next_token(p)) return fail(p, "expected a joint name, got end of file");
  if (strcmp(p->tok, "{") == 0) return fail(p, "a joint needs a name before '{'");
  if (mocap__names_find(&p->joint_index, p->tok) >= 0) return fail(p, "joint '%s': the name is used twice", p->tok);
  int idx = add_joint(p, p->tok, parent);
  if (idx < 0) return mocap_error_set(p->err, MOCAP_E_NOMEM, p->name, p->line, "out of memory");
  snprintf(where, sizeof where, "JOINT '%.200s'", p->b->joints[idx].name);
  int st = expect(p, "{", where);
  if (st) return st;
  st = expect(p, "OFFSET", where);
  if (st) return st;
  for (int a = 0; a < 3; ++a) {
    double v;
    if ((st = parse_number(p, &v, where))) return st;
    p->b->joints[idx].offset[a] = v;
  }
  int seen_channels = 0;
  for (;;) {
    if (!next_token(p)) return fail(p, "%s: expected '}', got end of file", where);
    if (strcmp(p->tok, "}") == 0) break;
    if (strcmp(p->tok, "CHANNELS") == 0) {
      if (seen_channels) return fail(p, "%s: CHANNELS given twice", where);
      seen_channels = 1;
      double n;
      if ((st = parse_number(p, &n, where))) return st;
      if (n != floor(n) || n < 0 || n > 6) return fail(p, "%s: CHANNELS count must be 0 to 6", where);
      mocap_bvh_joint *j = &p->b->joints[idx];
      j->n_channels = (int)n;
      j->first_channel = p->b->n_channels;
      unsigned seen = 0;
      for (int c = 0; c < j->n_channels; ++c) {
        if (!next_token(p)) return fail(p, "%s: expected a channel name, got end of file", where);
        int ch = channel_of(p->tok);
        if (ch < 0)
          return fail(p, "%s: unknown channel %s (expected X/Y/Z position or rotation)", where, quoted(p, q, sizeof q));
        if (seen & (1u << ch)) return fail(p, "%s: channel '%s' listed twice", where, p->tok);
        seen |= 1u << ch;
        j->channel[c] = ch;
      }
      p->b->n_channels += (size_t)j->n_channels;
    } else if (strcmp(p->tok, "JOINT") == 0) {
      if ((st = parse_joint(p, idx, depth + 1))) return st;
    } else if (strcmp(p->tok, "End") == 0) {
      if ((st = expect(p, "Site", where))) return st;
      if (p->b->joints[idx].has_end_site) return fail(p, "%s: more than one End Site", where);
      char ew[360];
      snprintf(ew, sizeof ew, "%s: End Site", where);
      if ((st = expect(p, "{", ew)) || (st = expect(p, "OFFSET", ew))) return st;
      for (int a = 0; a < 3; ++a)
        if ((st = parse_number(p, &p->b->joints[idx].end_offset[a], ew))) return st;
      if ((st = expect(p, "}", ew))) return st;
      p->b->joints[idx].has_end_site = 1;
    } else {
      return fail(p, "%s: expected CHANNELS, JOINT, End Site or '}', got %s", where, quoted(p, q, sizeof q));
    }
  }
  return MOCAP_OK;
}

static int parse_all(bvh_parser *p) {
  char q[64];
  int st;
  if ((st = expect(p, "HIERARCHY", "file start"))) return st;
  if ((st = expect(p, "ROOT", "HIERARCHY"))) return st;
  if ((st = parse_joint(p, -1, 0))) return st;
  if (!next_token(p)) return fail(p, "expected MOTION, got end of file");
  if (strcmp(p->tok, "ROOT") == 0) return fail(p, "a second ROOT is not supported");
  if (strcmp(p->tok, "MOTION") != 0) return fail(p, "expected MOTION, got %s", quoted(p, q, sizeof q));
  if ((st = expect(p, "Frames:", "MOTION"))) return st;
  double nf;
  if ((st = parse_number(p, &nf, "Frames"))) return st;
  if (nf < 0 || nf != floor(nf) || nf > 1e9) return fail(p, "Frames: must be a whole number >= 0");
  if ((st = expect(p, "Frame", "MOTION")) || (st = expect(p, "Time:", "MOTION"))) return st;
  double ft;
  if ((st = parse_number(p, &ft, "Frame Time"))) return st;
  if (!(ft > 0)) return fail(p, "Frame Time: must be > 0 s");
  mocap_bvh *b = p->b;
  b->n_frames = (size_t)nf;
  b->frame_time = ft;
  /* The claim is checked against the text that is left before anything is
   * allocated: each value takes at least two bytes (a digit and a space). */
  size_t room = (p->len - p->pos) / 2 + 1;
  if (b->n_channels > 0 && b->n_frames > room / b->n_channels)
    return mocap_error_set(p->err, MOCAP_E_PARSE, p->name, p->line,
                           "Frames: %zu frames of %zu channels claimed, but the rest of the file holds at most %zu values",
                           b->n_frames, b->n_channels, room);
  b->motion = mocap__calloc(b->n_frames * b->n_channels + 1, sizeof *b->motion);
  if (!b->motion) return mocap_error_set(p->err, MOCAP_E_NOMEM, p->name, p->line, "out of memory");
  /* Frames are one per line: a short or long line would shift every later
   * frame, so each line's count is checked. */
  long last_line = p->line;
  for (size_t k = 0; k < b->n_frames && b->n_channels > 0; ++k) { /* no channels: nothing to read */
    for (size_t c = 0; c < b->n_channels; ++c) {
      char where[96];
      snprintf(where, sizeof where, "frame %zu, channel %zu", k + 1, c + 1);
      if ((st = parse_number(p, &b->motion[k * b->n_channels + c], where))) {
        if (p->tok_len == 0)
          return mocap_error_set(p->err, MOCAP_E_PARSE, p->name, p->line,
                                 "MOTION: 'Frames: %zu', but the file ends in frame %zu", b->n_frames, k + 1);
        return st;
      }
      if (c == 0 && p->line == last_line)
        return mocap_error_set(p->err, MOCAP_E_PARSE, p->name, p->line,
                               "frame %zu: more than the %zu channel values on the line before", k, b->n_channels);
      if (c > 0 && p->line != last_line)
        return mocap_error_set(p->err, MOCAP_E_PARSE, p->name, last_line,
                               "frame %zu: %zu values, the hierarchy has %zu channels", k + 1, c, b->n_channels);
      last_line = p->line;
    }
  }
  if (next_token(p))
    return mocap_error_set(p->err, MOCAP_E_PARSE, p->name, p->line,
                           p->line == last_line ? "frame %zu: more than the %zu channel values of the hierarchy"
                                                : "more data after the %zu frames of 'Frames:' (%zu channels each)",
                           b->n_frames, b->n_channels);
  return MOCAP_OK;
}

int mocap_bvh_parse(const char *text, const char *name, mocap_bvh **out, mocap_error *err) {
  if (!out) return mocap_error_set(err, MOCAP_E_INVALID, name, 0, "no output pointer");
  *out = NULL;
  if (!text) return mocap_error_set(err, MOCAP_E_INVALID, name, 0, "no text");
  bvh_parser p = {.name = name, .s = text, .len = strlen(text), .line = 1, .err = err};
  p.b = mocap__calloc(1, sizeof *p.b);
  if (!p.b || mocap__names_init(&p.joint_index, 64, 0)) {
    mocap__free(p.b);
    return mocap_error_set(err, MOCAP_E_NOMEM, name, 0, "out of memory");
  }
  int st = parse_all(&p);
  mocap__names_free(&p.joint_index);
  if (st == MOCAP_OK && name) {
    p.b->path = mocap__strdup(name);
    if (!p.b->path) st = mocap_error_set(err, MOCAP_E_NOMEM, name, 0, "out of memory");
  }
  if (st != MOCAP_OK) {
    mocap_bvh_destroy(&p.b);
    return st;
  }
  *out = p.b;
  return MOCAP_OK;
}

int mocap_bvh_load(const char *path, mocap_bvh **out, mocap_error *err) {
  if (!out) return mocap_error_set(err, MOCAP_E_INVALID, path, 0, "no output pointer");
  *out = NULL;
  if (!path) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "no BVH path");
  char *buf = NULL;
  int st = mocap__read_file(path, "cannot open", BVH_MAX_BYTES, 1, &buf, NULL, err);
  if (st == MOCAP_OK) st = mocap_bvh_parse(buf, path, out, err);
  mocap__free(buf);
  return st;
}

void mocap_bvh_destroy(mocap_bvh **bvh) {
  if (!bvh || !*bvh) return;
  mocap_bvh *b = *bvh;
  for (size_t i = 0; i < b->n_joints; ++i) mocap__free(b->joints[i].name);
  mocap__free(b->joints);
  mocap__free(b->motion);
  mocap__free(b->path);
  mocap__free(b);
  *bvh = NULL;
}

int mocap_bvh_find_joint(const mocap_bvh *bvh, const char *name) {
  if (!bvh || !name) return -1;
  for (size_t i = 0; i < bvh->n_joints; ++i)
    if (strcmp(bvh->joints[i].name, name) == 0) return (int)i;
  return -1;
}

static void axis_quat(int axis, double deg, double q[4]) {
  double h = 0.5 * deg * MOCAP_DEG2RAD;
  q[0] = cos(h);
  q[1] = q[2] = q[3] = 0.0;
  q[1 + axis] = sin(h);
}

int mocap_bvh_frame_pose(const mocap_bvh *bvh, size_t k, double *quat, double *pos) {
  if (!bvh || !quat || k >= bvh->n_frames) return MOCAP_E_INVALID;
  const double *row = bvh->motion + k * bvh->n_channels;
  for (size_t j = 0; j < bvh->n_joints; ++j) {
    const mocap_bvh_joint *J = &bvh->joints[j];
    double ql[4] = {1, 0, 0, 0}, t[3] = {J->offset[0], J->offset[1], J->offset[2]};
    for (int c = 0; c < J->n_channels; ++c) {
      double v = row[J->first_channel + (size_t)c];
      int ch = J->channel[c];
      if (ch <= MOCAP_BVH_ZPOS) {
        t[ch] += v;
      } else {
        double qa[4];
        axis_quat(ch - MOCAP_BVH_XROT, v, qa);
        mocap_quat_mul(ql, qa, ql); /* intrinsic: later channels on the right */
      }
    }
    double *qj = quat + 4 * j;
    if (J->parent < 0) {
      memcpy(qj, ql, sizeof ql);
      if (pos) memcpy(pos + 3 * j, t, sizeof t);
    } else {
      const double *qp = quat + 4 * (size_t)J->parent;
      mocap_quat_mul(qp, ql, qj);
      mocap_quat_normalize(qj);
      if (pos) {
        double r[3];
        mocap_quat_rotate(qp, t, r);
        for (int a = 0; a < 3; ++a) pos[3 * j + (size_t)a] = pos[3 * (size_t)J->parent + (size_t)a] + r[a];
      }
    }
  }
  return MOCAP_OK;
}

void mocap_bvh_to_local(const double q_bvh[4], double q_local[4]) {
  static const double q_wl[4] = MOCAP_BVH_Q_WL;
  double q_lw[4], t[4];
  mocap_quat_conj(q_wl, q_lw);
  mocap_quat_mul(q_lw, q_bvh, t);
  mocap_quat_mul(t, q_wl, q_local);
}

/* ---- writer ---- */

/* Z X Y Euler angles (deg) of R = Rz(z) Rx(x) Ry(y): with R = Rz [Rx Ry],
 * row 2 of R is that of Rx Ry = [-cx sy, sx, cx cy] and column 1 is
 * [-sz cx, cz cx, sx]. out = [z, x, y]. */
static void euler_zxy(const double q[4], double out[3]) {
  double R[9];
  mocap_quat_to_rotmat(q, R);
  double s = R[7];
  if (s > 1.0) s = 1.0;
  if (s < -1.0) s = -1.0;
  out[1] = asin(s) * MOCAP_RAD2DEG;
  out[0] = atan2(-R[1], R[4]) * MOCAP_RAD2DEG;
  out[2] = atan2(-R[6], R[8]) * MOCAP_RAD2DEG;
}

/* v in libmocap axes to BVH axes (BVH X = y, Y = z, Z = x), scaled. */
static void to_bvh_axes(const double v[3], double s, double out[3]) {
  out[0] = s * v[1];
  out[1] = s * v[2];
  out[2] = s * v[0];
}

static void to_bvh_quat(const double q[4], double out[4]) {
  static const double q_wl[4] = MOCAP_BVH_Q_WL;
  double q_lw[4], t[4];
  mocap_quat_conj(q_wl, q_lw);
  mocap_quat_mul(q_wl, q, t);
  mocap_quat_mul(t, q_lw, out);
}

static void indent(FILE *f, int depth) {
  for (int i = 0; i < depth; ++i) fputc('\t', f);
}

/* Offset of segment seg's BVH joint from its parent's (libmocap axes, m). */
static void joint_offset(const mocap_body *body, int seg, double off[3]) {
  int j = body->segments[seg].parent_joint;
  off[0] = off[1] = off[2] = 0.0;
  if (j < 0) return;
  const mocap_joint *J = &body->joints[j];
  int pj = body->segments[J->parent].parent_joint;
  for (int a = 0; a < 3; ++a) off[a] = J->parent_offset[a] - (pj >= 0 ? body->joints[pj].child_offset[a] : 0.0);
}

static void write_segment(FILE *f, const mocap_body *body, int seg, int depth, double scale) {
  double off[3], ob[3];
  joint_offset(body, seg, off);
  to_bvh_axes(off, scale, ob);
  indent(f, depth);
  fprintf(f, "%s %s\n", depth == 0 ? "ROOT" : "JOINT", body->segments[seg].name);
  indent(f, depth);
  fprintf(f, "{\n");
  indent(f, depth + 1);
  fprintf(f, "OFFSET %.6f %.6f %.6f\n", ob[0], ob[1], ob[2]);
  indent(f, depth + 1);
  if (depth == 0)
    fprintf(f, "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n");
  else
    fprintf(f, "CHANNELS 3 Zrotation Xrotation Yrotation\n");
  int n_children = 0;
  for (size_t k = 0; k < body->n_joints; ++k) {
    int j = body->joint_order[k];
    if (body->joints[j].parent != seg) continue;
    ++n_children;
    write_segment(f, body, body->joints[j].child, depth + 1, scale);
  }
  if (n_children == 0) {
    /* The End Site gives the last bone a length and direction: the incoming
     * bone continued, or 10 cm down for a root without children. */
    double e[3] = {0, 0, -0.1}, eb[3];
    double len = sqrt(off[0] * off[0] + off[1] * off[1] + off[2] * off[2]);
    if (len > 0)
      for (int a = 0; a < 3; ++a) e[a] = MOCAP_BVH_END_SITE_FRACTION * off[a];
    to_bvh_axes(e, scale, eb);
    indent(f, depth + 1);
    fprintf(f, "End Site\n");
    indent(f, depth + 1);
    fprintf(f, "{\n");
    indent(f, depth + 2);
    fprintf(f, "OFFSET %.6f %.6f %.6f\n", eb[0], eb[1], eb[2]);
    indent(f, depth + 1);
    fprintf(f, "}\n");
  }
  indent(f, depth);
  fprintf(f, "}\n");
}

/* The BVH joints in the order write_segment writes them (depth first). */
static void segment_order(const mocap_body *body, int seg, int *order, size_t *n) {
  order[(*n)++] = seg;
  for (size_t k = 0; k < body->n_joints; ++k) {
    int j = body->joint_order[k];
    if (body->joints[j].parent == seg) segment_order(body, body->joints[j].child, order, n);
  }
}

static double unwrap(double v, double prev) {
  while (v - prev > 180.0) v -= 360.0;
  while (v - prev < -180.0) v += 360.0;
  return v;
}

int mocap_bvh_write(const mocap_body *body, const mocap_table *segments, const char *segments_name, double units_per_m,
                    const char *path, mocap_error *err) {
  const char *tn = segments_name ? segments_name : "segments";
  if (!body || !segments || !path) return mocap_error_set(err, MOCAP_E_INVALID, NULL, 0, "bvh write: NULL argument");
  if (!(units_per_m > 0)) units_per_m = MOCAP_BVH_DEFAULT_UNITS_PER_M;
  size_t ns = body->n_segments, nr = segments->n_rows;
  int tcol = mocap_table_find(segments, "time");
  if (tcol < 0) return mocap_error_set(err, MOCAP_E_PARSE, tn, 0, "no 'time' column");
  if (nr < 1) return mocap_error_set(err, MOCAP_E_PARSE, tn, 0, "no rows");
  int *qcol = mocap__calloc(ns * 4, sizeof *qcol), *order = mocap__calloc(ns, sizeof *order);
  double *eul = mocap__calloc(ns * 3, sizeof *eul);
  int st = (qcol && order && eul) ? MOCAP_OK : mocap_error_set(err, MOCAP_E_NOMEM, tn, 0, "out of memory");
  static const char *const qc[4] = {"qw", "qx", "qy", "qz"};
  static const char *const pc[3] = {"px", "py", "pz"};
  int pcol[3] = {-1, -1, -1};
  for (size_t s = 0; s < ns && st == MOCAP_OK; ++s)
    for (int c = 0; c < 4; ++c) {
      char nm[300];
      snprintf(nm, sizeof nm, "%s.%s", body->segments[s].name, qc[c]);
      qcol[4 * s + (size_t)c] = mocap_table_find(segments, nm);
      if (qcol[4 * s + (size_t)c] < 0) {
        st = mocap_error_set(err, MOCAP_E_PARSE, tn, 1, "no column '%s' (segment '%s' of body '%s')", nm,
                             body->segments[s].name, body->name ? body->name : "");
        break;
      }
    }
  int have_pos = 0;
  if (st == MOCAP_OK) {
    for (int a = 0; a < 3; ++a) {
      char nm[300];
      snprintf(nm, sizeof nm, "%s.%s", body->segments[body->root].name, pc[a]);
      pcol[a] = mocap_table_find(segments, nm);
      have_pos += pcol[a] >= 0;
    }
    if (have_pos != 0 && have_pos != 3)
      st = mocap_error_set(err, MOCAP_E_PARSE, tn, 1, "root segment '%s': .px .py .pz must all be present or none",
                           body->segments[body->root].name);
  }
  /* One frame time: the mean spacing, which every spacing must match. */
  double dt = 1.0;
  const double *D = segments->data;
  size_t nc = segments->n_cols;
  if (st == MOCAP_OK && nr > 1) {
    dt = (D[(nr - 1) * nc + (size_t)tcol] - D[(size_t)tcol]) / (double)(nr - 1);
    if (!(dt > 0)) st = mocap_error_set(err, MOCAP_E_PARSE, tn, 0, "time: not increasing");
    for (size_t r = 1; r < nr && st == MOCAP_OK; ++r) {
      double d = D[r * nc + (size_t)tcol] - D[(r - 1) * nc + (size_t)tcol];
      if (!(fabs(d - dt) <= MOCAP_BVH_FRAME_TIME_RTOL * dt))
        st = mocap_error_set(err, MOCAP_E_PARSE, tn, (long)r + 2,
                             "time: %.9g s after the row before, the mean step is %.9g s (BVH needs one frame time)", d,
                             dt);
    }
  }
  size_t n_order = 0;
  if (st == MOCAP_OK) segment_order(body, body->root, order, &n_order);
  mocap__atomic_file af;
  int opened = 0;
  if (st == MOCAP_OK) {
    st = mocap__atomic_open(&af, path, err);
    opened = st == MOCAP_OK;
  }
  if (st == MOCAP_OK) {
    FILE *f = af.fp;
    fprintf(f, "HIERARCHY\n");
    write_segment(f, body, body->root, 0, units_per_m);
    fprintf(f, "MOTION\nFrames: %zu\nFrame Time: %.9g\n", nr, dt);
    double *q = mocap__calloc(ns * 4, sizeof *q);
    if (!q) st = mocap_error_set(err, MOCAP_E_NOMEM, tn, 0, "out of memory");
    for (size_t r = 0; r < nr && st == MOCAP_OK; ++r) {
      const double *row = D + r * nc;
      for (size_t s = 0; s < ns && st == MOCAP_OK; ++s) {
        for (int c = 0; c < 4; ++c) q[4 * s + (size_t)c] = row[qcol[4 * s + (size_t)c]];
        double nq = mocap_quat_normalize(q + 4 * s);
        if (!isfinite(nq) || fabs(nq - 1.0) > BVH_UNIT_TOL)
          st = mocap_error_set(err, MOCAP_E_PARSE, tn, (long)r + 2, "segment '%s': not a unit quaternion (norm %g)",
                               body->segments[s].name, nq);
      }
      if (st != MOCAP_OK) break;
      double p[3] = {0, 0, 0}, pb[3];
      if (have_pos)
        for (int a = 0; a < 3; ++a) p[a] = row[pcol[a]];
      to_bvh_axes(p, units_per_m, pb);
      if (!isfinite(pb[0] + pb[1] + pb[2])) {
        st = mocap_error_set(err, MOCAP_E_PARSE, tn, (long)r + 2, "root position: not finite");
        break;
      }
      fprintf(f, "%.6f %.6f %.6f", pb[0], pb[1], pb[2]);
      for (size_t k = 0; k < n_order; ++k) {
        int s = order[k], j = body->segments[s].parent_joint;
        double rel[4], qb[4], e[3];
        if (j < 0) {
          memcpy(rel, q + 4 * (size_t)s, sizeof rel);
        } else {
          double qpc[4];
          mocap_quat_conj(q + 4 * (size_t)body->joints[j].parent, qpc);
          mocap_quat_mul(qpc, q + 4 * (size_t)s, rel); /* q^{PC} */
        }
        to_bvh_quat(rel, qb);
        euler_zxy(qb, e);
        for (int a = 0; a < 3; ++a) {
          if (r > 0) e[a] = unwrap(e[a], eul[3 * (size_t)s + (size_t)a]);
          eul[3 * (size_t)s + (size_t)a] = e[a];
          if (fabs(e[a]) < BVH_PRINT_ZERO) e[a] = 0.0; /* no "-0.000000000" */
        }
        fprintf(f, " %.9f %.9f %.9f", e[0], e[1], e[2]);
      }
      fputc('\n', f);
    }
    mocap__free(q);
  }
  if (opened) {
    if (st == MOCAP_OK)
      st = mocap__atomic_commit(&af, err);
    else
      mocap__atomic_abort(&af);
  }
  mocap__free(qcol);
  mocap__free(order);
  mocap__free(eul);
  return st;
}
