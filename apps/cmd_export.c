/* cmd_export.c: `mocap export`, a pose table (the segments.tsv or
 * sensors.tsv of `mocap solve`, or the simulator's truth_segments.tsv) as a
 * BVH file of the body's tree (bvh.h, docs/bvh.md), an OpenSense
 * orientations file (.sto) or an OpenSim motion of joint angles (.mot)
 * (opensim.h, docs/opensim.md). */
#define _GNU_SOURCE
#include <getopt.h>
#include <stdlib.h>
#include <string.h>

#include "app.h"

static void help(void) {
  printf(
      "usage: mocap export --format bvh --body FILE --segments segments.tsv --out FILE.bvh [--units U]\n"
      "       mocap export --format sto --segments segments.tsv --out X_orientations.sto [--axes z-up|y-up]\n"
      "       mocap export --format mot --segments segments.tsv --out X.mot\n\n"
      "Writes the motion of a pose table as a BVH file (docs/bvh.md), as OpenSense\n"
      "orientations or as OpenSim joint angles (docs/opensim.md).\n\n"
      "  --format F           bvh | sto (OpenSense _orientations.sto) | mot (OpenSim coordinates)\n"
      "  --body FILE          body file or bundled model name (bvh)\n"
      "  --segments FILE      pose table: time, <seg>.qw .qx .qy .qz (and the root's .px .py .pz);\n"
      "                       for sto also a sensors.tsv (one column per IMU)\n"
      "  --out FILE           the file to write (atomically)\n"
      "  --units U            bvh: length unit of the file: m | cm | mm (default cm)\n"
      "  --axes A             sto: world frame of the file: z-up (libmocap's, the default; OpenSense's\n"
      "                       sensor_to_opensim_rotations -1.5707963 0 0) or y-up (OpenSim ground; 0 0 0)\n"
      "  -q, -v               quiet, verbose\n\n"
      "BVH: the root segment has 6 channels, every other segment 3 (Zrotation Xrotation\n"
      "Yrotation); axes Y up (BVH X = left, Y = up, Z = anterior). mot: the Rajagopal\n"
      "(2015) model's coordinates (hip_flexion_r, knee_angle_r, ...), in degrees.\n");
}

/* --format sto / mot: the table as OpenSense orientations or OpenSim
 * coordinates. */
static int export_opensim(int sto, const char *seg_arg, const char *out, mocap_opensim_axes axes) {
  mocap_error err;
  mocap_error_clear(&err);
  mocap_table *seg = NULL;
  int rc = APP_EXIT_OK;
  if (mocap_table_read(seg_arg, &seg, &err) != MOCAP_OK ||
      (sto ? mocap_opensim_sto_write(seg, seg_arg, axes, out, &err)
           : mocap_opensim_mot_write(seg, seg_arg, NULL, out, &err)) != MOCAP_OK)
    rc = app_fail(&err);
  else
    app_info("wrote %s (%zu rows, %s)\n", out, seg->n_rows,
             sto ? (axes == MOCAP_OPENSIM_Y_UP ? "OpenSense orientations, y up: sensor_to_opensim_rotations 0 0 0"
                                               : "OpenSense orientations, z up: sensor_to_opensim_rotations -1.5707963 0 0")
                 : "OpenSim coordinates in degrees, Rajagopal 2015 names");
  mocap_table_destroy(&seg);
  return rc;
}

int cmd_export(int argc, char **argv) {
  static const struct option longopts[] = {{"format", required_argument, 0, 'f'},
                                           {"body", required_argument, 0, 'b'},
                                           {"segments", required_argument, 0, 's'},
                                           {"out", required_argument, 0, 'o'},
                                           {"units", required_argument, 0, 'u'},
                                           {"axes", required_argument, 0, 'a'},
                                           APP_COMMON_LONGOPTS,
                                           {0, 0, 0, 0}};
  const char *format = NULL, *body_arg = NULL, *seg_arg = NULL, *out = NULL;
  double units = MOCAP_BVH_DEFAULT_UNITS_PER_M;
  const char *units_arg = NULL, *axes_arg = NULL;
  int axes = MOCAP_OPENSIM_Z_UP;
  int c;
  optind = 1;
  opterr = 0;
  while ((c = getopt_long(argc, argv, ":hqv", longopts, NULL)) != -1) {
    switch (c) {
      case 'f': format = optarg; break;
      case 'b': body_arg = optarg; break;
      case 's': seg_arg = optarg; break;
      case 'o': out = optarg; break;
      case 'a':
        axes_arg = optarg;
        if ((axes = mocap_opensim_axes_parse(optarg)) < 0)
          return app_usage("export", "--axes: expected z-up or y-up, got '%s'", optarg);
        break;
      case 'u':
        units_arg = optarg;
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
  if (!format) return app_usage("export", "--format is required (bvh, sto, mot)");
  const int bvh = !strcmp(format, "bvh"), sto = !strcmp(format, "sto"), mot = !strcmp(format, "mot");
  if (!bvh && !sto && !mot) return app_usage("export", "--format: unknown format '%s' (bvh, sto, mot)", format);
  /* Options that do not apply to the format are refused, not ignored. */
  if (!bvh && units_arg) return app_usage("export", "--units applies to --format bvh only");
  if (!sto && axes_arg) return app_usage("export", "--axes applies to --format sto only");
  if (!bvh && body_arg) return app_usage("export", "--body applies to --format bvh only (%s needs only the table)", format);
  if (bvh && !body_arg) return app_usage("export", "--body is required");
  if (!seg_arg) return app_usage("export", "--segments is required");
  if (!out) return app_usage("export", "--out is required");
  mocap_error err;
  mocap_error_clear(&err);
  if (!bvh) return export_opensim(sto, seg_arg, out, (mocap_opensim_axes)axes);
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
