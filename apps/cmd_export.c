/* cmd_export.c: `mocap export --format bvh`, a segment-pose table (the
 * segments.tsv of `mocap solve`, or the simulator's truth_segments.tsv) as a
 * BVH file of the body's tree (bvh.h, docs/bvh.md). */
#define _GNU_SOURCE
#include <getopt.h>
#include <stdlib.h>
#include <string.h>

#include "app.h"

static void help(void) {
  printf(
      "usage: mocap export --format bvh --body FILE --segments segments.tsv --out FILE.bvh [--units U]\n\n"
      "Writes the motion of a segment-pose table as a BVH file (docs/bvh.md).\n\n"
      "  --format bvh         output format (only bvh)\n"
      "  --body FILE          body file or bundled model name\n"
      "  --segments FILE      pose table: time, <seg>.qw .qx .qy .qz (and the root's .px .py .pz)\n"
      "  --out FILE           the BVH file to write (atomically)\n"
      "  --units U            length unit of the file: m | cm | mm (default cm)\n"
      "  -q, -v               quiet, verbose\n\n"
      "The root segment has 6 channels, every other segment 3 (Zrotation Xrotation\n"
      "Yrotation); axes Y up (BVH X = left, Y = up, Z = anterior).\n");
}

int cmd_export(int argc, char **argv) {
  static const struct option longopts[] = {{"format", required_argument, 0, 'f'},
                                           {"body", required_argument, 0, 'b'},
                                           {"segments", required_argument, 0, 's'},
                                           {"out", required_argument, 0, 'o'},
                                           {"units", required_argument, 0, 'u'},
                                           APP_COMMON_LONGOPTS,
                                           {0, 0, 0, 0}};
  const char *format = NULL, *body_arg = NULL, *seg_arg = NULL, *out = NULL;
  double units = MOCAP_BVH_DEFAULT_UNITS_PER_M;
  int c;
  optind = 1;
  opterr = 0;
  while ((c = getopt_long(argc, argv, ":hqv", longopts, NULL)) != -1) {
    switch (c) {
      case 'f': format = optarg; break;
      case 'b': body_arg = optarg; break;
      case 's': seg_arg = optarg; break;
      case 'o': out = optarg; break;
      case 'u':
        if (strcmp(optarg, "m") == 0)
          units = 1.0;
        else if (strcmp(optarg, "cm") == 0)
          units = 100.0;
        else if (strcmp(optarg, "mm") == 0)
          units = 1000.0;
        else
          return app_usage("export", "--units: expected m, cm or mm, got '%s'", optarg);
        break;
        APP_COMMON_CASES("export", help)
    }
  }
  if (optind < argc) return app_usage("export", "unexpected argument '%s'", argv[optind]);
  if (!format) return app_usage("export", "--format is required (bvh)");
  if (strcmp(format, "bvh") != 0) return app_usage("export", "--format: unknown format '%s' (bvh)", format);
  if (!body_arg) return app_usage("export", "--body is required");
  if (!seg_arg) return app_usage("export", "--segments is required");
  if (!out) return app_usage("export", "--out is required");
  mocap_error err;
  mocap_error_clear(&err);
  mocap_body *body = app_load_body(body_arg);
  if (!body) return APP_EXIT_INPUT;
  mocap_table *seg = NULL;
  int rc = APP_EXIT_OK;
  app_output o; /* written into <out>.tmp-<pid>/, renamed into place */
  char tmp[8400];
  const char *const finals[1] = {out};
  if (app_output_begin_files(&o, out, &err) != MOCAP_OK || mocap_table_read(seg_arg, &seg, &err) != MOCAP_OK ||
      mocap_bvh_write(body, seg, seg_arg, units, app_output_path(&o, out, tmp, sizeof tmp), &err) != MOCAP_OK ||
      app_output_commit(&o, finals, 1, &err) != MOCAP_OK) {
    app_output_abort(&o);
    rc = app_fail(&err);
  } else
    app_info("wrote %s (%zu frames, %zu joints)\n", out, seg->n_rows, body->n_segments);
  mocap_table_destroy(&seg);
  mocap_body_destroy(&body);
  return rc;
}
