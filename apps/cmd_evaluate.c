/* cmd_evaluate.c: `mocap evaluate`, joint angles of an estimate scored
 * against a reference after the field's alignment (evaluate.h,
 * docs/evaluate.md). The estimate is a segment table, a joint-angle table or
 * a BVH; the reference a Motion-BIDS recording with ORNT channels or a table.
 * With --inclination, one sensor's inclination error instead (the BROAD
 * measure): the estimate a pose table, the reference ORNT channels. */
#define _GNU_SOURCE
#include <ctype.h>
#include <getopt.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include "app.h"

/* Most pairs a --map file may hold. */
#define EVAL_MAP_MAX 256

static void help(void) {
  printf(
      "usage: mocap evaluate --body FILE --estimate E --reference R --out DIR [options]\n\n"
      "Scores estimated joint angles against a reference (docs/evaluate.md).\n\n"
      "  --body FILE        body file or bundled model name\n"
      "  --estimate E       segments table (time, <seg>.qw..qz; positions optional),\n"
      "                     joint-angle table (time, <joint>.flexion ...) or a .bvh file\n"
      "  --reference R      Motion-BIDS recording with ORNT channels (_motion.tsv),\n"
      "                     or a joint-angle / segments table\n"
      "  --out DIR          writes DIR/evaluation.tsv, estimate_joint_angles.tsv,\n"
      "                     reference_joint_angles.tsv, alignment.tsv\n"
      "  --joints J1,J2     joints to score (default: all joints of the body)\n"
      "  --max-lag S        lag search half-width in s (default %g; 0: none)\n"
      "  --align A          joint | none | offset (default joint: constant rotations\n"
      "                     on both sides of each joint; two angle tables use offset)\n"
      "  --map FILE         BVH joint to segment names, two names per line (default:\n"
      "                     the segment's own name, then the built-in MVN names)\n"
      "  --from T, --to T   reference time window, s\n"
      "  -q, -v             quiet, verbose\n\n"
      "  --inclination      score one sensor's inclination instead (no --body needed):\n"
      "                     the angle between the estimated and the reference \"up\" in\n"
      "                     the sensor frame; writes DIR/inclination.tsv and\n"
      "                     inclination_error.tsv\n"
      "  --sensor NAME      with --inclination: the estimate's <NAME>.qw.. columns and the\n"
      "                     reference's ORNT tracked point (default: the reference's only\n"
      "                     tracked point, or the estimate's only orientation)\n"
      "  --mask CHANNEL     with --inclination: score only the reference rows where\n"
      "                     CHANNEL is 1 (default '%s' when the reference has it;\n"
      "                     'none': every row)\n"
      "                     --max-lag applies to --inclination too, default 0 there\n"
      "                     (BROAD's definition: no lag)\n\n"
      "Lag > 0: the estimate is late (the reference at t is compared with the\n"
      "estimate at t + lag). BVH time is frame index x frame time.\n",
      MOCAP_EVAL_DEFAULT_MAX_LAG_S, MOCAP_EVAL_INCLINATION_MASK);
}

static int ends_with(const char *s, const char *suf) {
  size_t n = strlen(s), m = strlen(suf);
  return n >= m && strcasecmp(s + n - m, suf) == 0;
}

/* Loads a series from a file of any supported kind; fills err. */
static int load_series(const mocap_body *body, const char *path, const char *const *mb, const char *const *ms,
                       size_t n_map, int allow_channels, mocap_eval_series **out, mocap_error *err) {
  int st;
  if (ends_with(path, ".bvh")) {
    mocap_bvh *b = NULL;
    st = mocap_bvh_load(path, &b, err);
    if (!st) st = mocap_eval_series_from_bvh(body, b, mb, ms, n_map, out, err);
    mocap_bvh_destroy(&b);
    return st;
  }
  if (allow_channels && ends_with(path, "_motion.tsv")) {
    mocap_channels *ch = NULL;
    st = mocap_channels_load(path, &ch, err);
    if (!st) st = mocap_eval_series_from_channels(body, ch, path, out, err);
    mocap_channels_destroy(&ch);
    return st;
  }
  mocap_table *t = NULL;
  st = mocap_table_read(path, &t, err);
  if (st) return st;
  int has_q = 0, has_a = 0;
  for (size_t c = 0; c < t->n_cols; ++c) {
    has_q |= ends_with(t->names[c], ".qw");
    has_a |= ends_with(t->names[c], ".flexion");
  }
  if (has_q)
    st = mocap_eval_series_from_segments(body, t, path, out, err);
  else if (has_a)
    st = mocap_eval_series_from_angles(body, t, path, out, err);
  else
    st = mocap_error_set(err, MOCAP_E_PARSE, path, 1,
                         "neither segment orientations (<segment>.qw ...) nor joint angles (<joint>.flexion ...)");
  mocap_table_destroy(&t);
  return st;
}

/* Reads a --map file: two names a line (BVH joint, segment), '#' comments. */
static int read_map(const char *path, char **bvh, char **seg, size_t *n, mocap_error *err) {
  FILE *f = fopen(path, "r");
  if (!f) return mocap_error_set(err, MOCAP_E_IO, path, 0, "cannot open");
  char line[1024];
  long ln = 0;
  int st = MOCAP_OK;
  *n = 0;
  while (fgets(line, sizeof line, f)) {
    ++ln;
    char *h = strchr(line, '#');
    if (h) *h = '\0';
    char a[256], b[256], extra[2];
    int k = sscanf(line, "%255s %255s %1s", a, b, extra);
    if (k <= 0) continue;
    if (k != 2) {
      st = mocap_error_set(err, MOCAP_E_PARSE, path, ln, "expected two names: BVH joint, segment");
      break;
    }
    if (ln == 1 && strcmp(a, "bvh") == 0 && strcmp(b, "segment") == 0) continue; /* header */
    if (*n == EVAL_MAP_MAX) {
      st = mocap_error_set(err, MOCAP_E_PARSE, path, ln, "more than %d pairs", EVAL_MAP_MAX);
      break;
    }
    bvh[*n] = strdup(a);
    seg[*n] = strdup(b);
    if (!bvh[*n] || !seg[*n]) {
      free(bvh[*n]);
      free(seg[*n]);
      st = mocap_error_set(err, MOCAP_E_NOMEM, path, ln, "out of memory");
      break;
    }
    ++*n;
  }
  fclose(f);
  return st;
}

/* An inclination track from a Motion-BIDS recording (ORNT channels) or a
 * pose table. mask: the reference's mask channel (NULL: none; "" : the
 * default if present). */
static int load_track(const char *path, const char *sensor, const char *mask, mocap_eval_track **out,
                      mocap_error *err) {
  int st;
  if (ends_with(path, "_motion.tsv")) {
    mocap_channels *ch = NULL;
    st = mocap_channels_load(path, &ch, err);
    if (!st && mask && !*mask) {
      mask = NULL;
      for (size_t c = 0; c < ch->n_channels; ++c)
        if (strcmp(ch->name[c], MOCAP_EVAL_INCLINATION_MASK) == 0) mask = MOCAP_EVAL_INCLINATION_MASK;
    }
    if (!st) st = mocap_eval_track_from_channels(ch, sensor, mask, path, out, err);
    mocap_channels_destroy(&ch);
    return st;
  }
  mocap_table *t = NULL;
  st = mocap_table_read(path, &t, err);
  if (!st) st = mocap_eval_track_from_table(t, sensor, path, out, err);
  mocap_table_destroy(&t);
  return st;
}

/* mocap evaluate --inclination: writes inclination.tsv (the summary) and
 * inclination_error.tsv (per reference row) into out. */
static int run_inclination(const char *est_arg, const char *ref_arg, const char *sensor, const char *mask,
                           double max_lag_s, const char *out) {
  mocap_eval_inclination_options io = mocap_eval_inclination_options_default();
  io.max_lag_s = max_lag_s;
  mocap_error err;
  mocap_error_clear(&err);
  mocap_eval_track *est = NULL, *ref = NULL;
  mocap_eval_inclination *res = NULL;
  int rc = APP_EXIT_OK;
  char path[4096];
  /* Without --sensor: the reference's only tracked point names the
   * estimate's columns too, or the estimate's only orientation is taken. */
  int st = load_track(ref_arg, sensor, mask, &ref, &err);
  if (!st) {
    st = load_track(est_arg, sensor ? sensor : ref->name, NULL, &est, &err);
    if (st && !sensor) st = load_track(est_arg, NULL, NULL, &est, &err);
  }
  if (st || mocap_eval_inclination_run(est, ref, &io, &res, &err) || app_mkdir_p(out, &err)) {
    rc = app_fail(&err);
    goto done;
  }
  snprintf(path, sizeof path, "%s/inclination_error.tsv", out);
  if (mocap_eval_inclination_write(res, path, &err)) {
    rc = app_fail(&err);
    goto done;
  }
  snprintf(path, sizeof path, "%s/inclination.tsv", out);
  app_file f;
  if (app_file_open(&f, path, &err)) {
    rc = app_fail(&err);
    goto done;
  }
  fprintf(f.fp, "sensor\trmse_deg\tmean_deg\tmax_deg\tlag_s\trmse_lag0_deg\tn\tn_masked\tn_no_reference\tn_no_estimate\n");
  fprintf(f.fp, "%s\t%.6f\t%.6f\t%.6f\t%.6f\t%.6f\t%zu\t%zu\t%zu\t%zu\n", ref->name, res->rmse_deg, res->mean_deg,
          res->max_deg, res->lag_s, res->rmse_lag0_deg, res->n_used, res->n_masked, res->n_no_reference,
          res->n_no_estimate);
  if (app_file_commit(&f, &err)) {
    rc = app_fail(&err);
    goto done;
  }
  app_info("inclination of '%s', estimate %s vs reference %s (mask %s): RMSE %.3f deg, mean %.3f deg, max %.3f deg"
           " over %zu rows (%zu outside the mask, %zu without a reference, %zu without an estimate)\n",
           ref->name, est_arg, ref_arg, ref->mask ? (mask && *mask ? mask : MOCAP_EVAL_INCLINATION_MASK) : "none",
           res->rmse_deg, res->mean_deg, res->max_deg, res->n_used, res->n_masked, res->n_no_reference,
           res->n_no_estimate);
  if (max_lag_s > 0)
    app_info("lag %+.4f s (the estimate is late when > 0); RMSE at lag 0: %.3f deg\n", res->lag_s, res->rmse_lag0_deg);
  app_info("wrote %s/inclination.tsv, inclination_error.tsv\n", out);
done:
  mocap_eval_inclination_destroy(&res);
  mocap_eval_track_destroy(&est);
  mocap_eval_track_destroy(&ref);
  return rc;
}

int cmd_evaluate(int argc, char **argv) {
  static const struct option longopts[] = {{"body", required_argument, 0, 'b'},
                                           {"estimate", required_argument, 0, 'e'},
                                           {"reference", required_argument, 0, 'r'},
                                           {"out", required_argument, 0, 'o'},
                                           {"joints", required_argument, 0, 'j'},
                                           {"max-lag", required_argument, 0, 'l'},
                                           {"align", required_argument, 0, 'a'},
                                           {"map", required_argument, 0, 'm'},
                                           {"from", required_argument, 0, 'F'},
                                           {"to", required_argument, 0, 'T'},
                                           {"inclination", no_argument, 0, 'I'},
                                           {"sensor", required_argument, 0, 'S'},
                                           {"mask", required_argument, 0, 'K'},
                                           APP_COMMON_LONGOPTS,
                                           {0, 0, 0, 0}};
  const char *body_arg = NULL, *est_arg = NULL, *ref_arg = NULL, *out = NULL, *joints_arg = NULL, *map_arg = NULL;
  const char *sensor = NULL, *mask = "";
  int inclination = 0, lag_given = 0;
  mocap_eval_options o = mocap_eval_options_default();
  int c;
  optind = 1;
  opterr = 0;
  while ((c = getopt_long(argc, argv, ":hqv", longopts, NULL)) != -1) {
    switch (c) {
      case 'b': body_arg = optarg; break;
      case 'e': est_arg = optarg; break;
      case 'r': ref_arg = optarg; break;
      case 'o': out = optarg; break;
      case 'j': joints_arg = optarg; break;
      case 'm': map_arg = optarg; break;
      case 'I': inclination = 1; break;
      case 'S': sensor = optarg; break;
      case 'K': mask = strcmp(optarg, "none") == 0 ? NULL : optarg; break;
      case 'l':
        if (app_parse_double(optarg, &o.max_lag_s) || o.max_lag_s < 0)
          return app_usage("evaluate", "--max-lag: expected seconds >= 0, got '%s'", optarg);
        lag_given = 1;
        break;
      case 'a':
        if (strcmp(optarg, "joint") == 0)
          o.align = MOCAP_EVAL_ALIGN_JOINT;
        else if (strcmp(optarg, "none") == 0)
          o.align = MOCAP_EVAL_ALIGN_NONE;
        else if (strcmp(optarg, "offset") == 0)
          o.align = MOCAP_EVAL_ALIGN_OFFSET;
        else
          return app_usage("evaluate", "--align: expected joint, none or offset, got '%s'", optarg);
        break;
      case 'F':
        if (app_parse_double(optarg, &o.t_from))
          return app_usage("evaluate", "--from: expected seconds, got '%s'", optarg);
        break;
      case 'T':
        if (app_parse_double(optarg, &o.t_to)) return app_usage("evaluate", "--to: expected seconds, got '%s'", optarg);
        break;
        APP_COMMON_CASES("evaluate", help)
    }
  }
  if (optind < argc) return app_usage("evaluate", "unexpected argument '%s'", argv[optind]);
  if (inclination) {
    if (!est_arg) return app_usage("evaluate", "--estimate is required");
    if (!ref_arg) return app_usage("evaluate", "--reference is required");
    if (!out) return app_usage("evaluate", "--out is required");
    if (joints_arg || map_arg) return app_usage("evaluate", "--joints and --map do not apply to --inclination");
    return run_inclination(est_arg, ref_arg, sensor, mask, lag_given ? o.max_lag_s : 0.0, out);
  }
  if (sensor || !mask || *mask) return app_usage("evaluate", "--sensor and --mask need --inclination");
  if (!body_arg) return app_usage("evaluate", "--body is required");
  if (!est_arg) return app_usage("evaluate", "--estimate is required");
  if (!ref_arg) return app_usage("evaluate", "--reference is required");
  if (!out) return app_usage("evaluate", "--out is required");
  if (o.t_to < o.t_from) return app_usage("evaluate", "--to (%g) is before --from (%g)", o.t_to, o.t_from);
  mocap_error err;
  mocap_error_clear(&err);
  mocap_body *body = app_load_body(body_arg);
  if (!body) return APP_EXIT_INPUT;
  int rc = APP_EXIT_OK;
  int *sel = NULL;
  size_t n_sel = 0, n_map = 0;
  char *mb[EVAL_MAP_MAX], *ms[EVAL_MAP_MAX];
  mocap_eval_series *est = NULL, *ref = NULL;
  mocap_eval_result *res = NULL;
  if (joints_arg) {
    sel = malloc((strlen(joints_arg) + 1) * sizeof *sel);
    char *copy = strdup(joints_arg);
    if (!sel || !copy) {
      free(copy);
      rc = app_failf("out of memory");
      goto done;
    }
    for (char *tok = strtok(copy, ","); tok; tok = strtok(NULL, ",")) {
      int j = mocap_body_find_joint(body, tok);
      if (j < 0) {
        rc = app_usage("evaluate", "--joints: no joint '%s' in body '%s'", tok, body->name ? body->name : body_arg);
        break;
      }
      sel[n_sel++] = j;
    }
    free(copy);
    if (rc) goto done;
    if (n_sel == 0) {
      rc = app_usage("evaluate", "--joints: no joint named");
      goto done;
    }
  }
  if (map_arg && read_map(map_arg, mb, ms, &n_map, &err)) {
    rc = app_fail(&err);
    goto done;
  }
  if (load_series(body, est_arg, (const char *const *)mb, (const char *const *)ms, n_map, 0, &est, &err) ||
      load_series(body, ref_arg, (const char *const *)mb, (const char *const *)ms, n_map, 1, &ref, &err) ||
      mocap_eval_run(body, est, ref, sel, sel ? n_sel : 0, &o, &res, &err)) {
    rc = app_fail(&err);
    goto done;
  }
  char path[4096];
  if (app_mkdir_p(out, &err)) {
    rc = app_fail(&err);
    goto done;
  }
  static const char *const files[4] = {"evaluation.tsv", "alignment.tsv", "estimate_joint_angles.tsv",
                                       "reference_joint_angles.tsv"};
  for (int i = 0; i < 4; ++i) {
    snprintf(path, sizeof path, "%s/%s", out, files[i]);
    int st = i == 0   ? mocap_eval_write(res, path, &err)
             : i == 1 ? mocap_eval_write_alignment(res, path, &err)
             : i == 2 ? mocap_table_write(res->estimate_angles, path, 0, &err)
                      : mocap_table_write(res->reference_angles, path, 0, &err);
    if (st) {
      rc = app_fail(&err);
      goto done;
    }
  }
  static const char *const an[3] = {"flexion", "abduction", "rotation"};
  const char *al = res->align == MOCAP_EVAL_ALIGN_JOINT  ? "joint"
                   : res->align == MOCAP_EVAL_ALIGN_NONE ? "none"
                                                         : "offset";
  app_info("estimate %s vs reference %s: %zu rows, align %s, lag %+.3f s, total RMSE %.3f deg\n", est_arg, ref_arg,
           res->n_rows, al, res->lag_s, res->total_rmse_deg);
  app_info("%-12s %-10s %9s %11s %11s %8s %6s\n", "joint", "angle", "rmse_deg", "max_abs_deg", "correlation", "lag_s",
           "n");
  for (size_t j = 0; j < res->n_joints; ++j)
    for (int a = 0; a < 3; ++a) {
      size_t i = 3 * j + (size_t)a;
      app_info("%-12s %-10s %9.3f %11.3f %11.4f %8.3f %6zu\n", res->joint_name[j], an[a], res->rmse_deg[i],
               res->max_abs_deg[i], res->correlation[i], res->lag_s, res->n[i]);
    }
  app_info("wrote %s/evaluation.tsv, alignment.tsv, estimate_joint_angles.tsv, reference_joint_angles.tsv\n", out);
done:
  for (size_t i = 0; i < n_map; ++i) {
    free(mb[i]);
    free(ms[i]);
  }
  free(sel);
  mocap_eval_result_destroy(&res);
  mocap_eval_series_destroy(&est);
  mocap_eval_series_destroy(&ref);
  mocap_body_destroy(&body);
  return rc;
}
