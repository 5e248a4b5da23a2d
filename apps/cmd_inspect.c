/* cmd_inspect.c: `mocap inspect`, what a body file and a recording contain:
 * segments, joints, sensors; channels, rate, duration, gaps. */
#define _GNU_SOURCE
#include <getopt.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "app.h"

static void help(void) {
  printf(
      "usage: mocap inspect [--body FILE] [--recording RECORDING_motion.tsv | RECORDING_motion.tsv]\n\n"
      "Prints the segments, joints and sensors of a body file, and the channels,\n"
      "sampling rate, duration and gaps of a Motion-BIDS recording. With both, also\n"
      "checks that the recording has every sensor of the body.\n");
}

static void print_body(const mocap_body *b) {
  printf("body %s (%s): %zu segments, %zu joints, %zu sensors; root %s\n", b->name,
         b->path ? b->path : "-", b->n_segments, b->n_joints, b->n_sensors, b->segments[b->root].name);
  printf("  joints:\n");
  for (size_t j = 0; j < b->n_joints; ++j) {
    const mocap_joint *J = &b->joints[j];
    printf("    %-14s %-12s -> %-12s %s", J->name, b->segments[J->parent].name, b->segments[J->child].name,
           J->type == MOCAP_JOINT_HINGE ? "hinge" : "ball");
    if (J->type == MOCAP_JOINT_HINGE) printf(" axis [%g %g %g]", J->axis[0], J->axis[1], J->axis[2]);
    printf("\n");
  }
  printf("  sensors:\n");
  for (size_t s = 0; s < b->n_sensors; ++s) {
    const mocap_sensor *S = &b->sensors[s];
    printf("    %-18s on %-12s offset [%6.3f %6.3f %6.3f] m  q_BS [%.4f %.4f %.4f %.4f]\n", S->name,
           b->segments[S->segment].name, S->offset[0], S->offset[1], S->offset[2], S->q_bs[0], S->q_bs[1],
           S->q_bs[2], S->q_bs[3]);
  }
}

/* Gaps: a LATENCY channel whose steps exceed 1.5 sample periods, or rows with
 * missing (n/a) values. */
static void print_channels(const mocap_channels *ch, const char *path) {
  double dur = ch->n_samples ? (double)(ch->n_samples - 1) / ch->rate_hz : 0.0;
  printf("recording %s: %zu channels, %zu samples at %g Hz (%.2f s)\n", path, ch->n_channels, ch->n_samples,
         ch->rate_hz, dur);
  /* Group channels by tracked point, in order of first appearance. */
  char *seen = calloc(ch->n_channels ? ch->n_channels : 1, 1);
  for (size_t i = 0; i < ch->n_channels; ++i) {
    if (seen[i]) continue;
    printf("  %-20s", ch->tracked_point[i]);
    for (size_t j = i; j < ch->n_channels; ++j) {
      if (seen[j] || strcmp(ch->tracked_point[i], ch->tracked_point[j])) continue;
      seen[j] = 1;
      printf(" %s.%s[%s]", ch->type[j], ch->component[j], ch->units[j]);
    }
    printf("\n");
  }
  free(seen);
  size_t missing_rows = 0, gaps = 0;
  double longest = 0.0;
  int lat = -1;
  for (size_t i = 0; i < ch->n_channels; ++i)
    if (!strcmp(ch->type[i], "LATENCY")) lat = (int)i;
  for (size_t k = 0; k < ch->n_samples; ++k) {
    const double *row = &ch->data[k * ch->n_channels];
    for (size_t i = 0; i < ch->n_channels; ++i)
      if (isnan(row[i])) {
        ++missing_rows;
        break;
      }
    if (lat >= 0 && k > 0) {
      double step = row[lat] - ch->data[(k - 1) * ch->n_channels + (size_t)lat];
      if (step > 1.5 / ch->rate_hz) {
        ++gaps;
        if (step > longest) longest = step;
      }
    }
  }
  if (lat >= 0)
    printf("  gaps: %zu (longest %.3f s) by the LATENCY channel '%s'\n", gaps, longest, ch->name[lat]);
  else
    printf("  gaps: none detectable (no LATENCY channel; samples are taken as uniform)\n");
  printf("  rows with missing values (n/a): %zu\n", missing_rows);
}

int cmd_inspect(int argc, char **argv) {
  static const struct option longopts[] = {
      {"body", required_argument, 0, 'b'}, {"recording", required_argument, 0, 'r'}, APP_COMMON_LONGOPTS, {0, 0, 0, 0}};
  const char *body_arg = NULL, *rec_opt = NULL;
  int c;
  optind = 1;
  opterr = 0;
  while ((c = getopt_long(argc, argv, ":hqv", longopts, NULL)) != -1) {
    switch (c) {
      case 'b': body_arg = optarg; break;
      case 'r': rec_opt = optarg; break;
      APP_COMMON_CASES("inspect", help)
    }
  }
  /* The recording as --recording, as every command takes it, or (as before)
   * as the one positional argument. */
  if (argc - optind + (rec_opt != NULL) > 1)
    return app_usage("inspect", "expected at most one recording, got %d", argc - optind + (rec_opt != NULL));
  const char *rec_path = rec_opt ? rec_opt : optind < argc ? argv[optind] : NULL;
  if (!body_arg && !rec_path) return app_usage("inspect", "give --body FILE, a recording, or both");

  mocap_error err;
  mocap_error_clear(&err);
  mocap_body *body = NULL;
  int rc = APP_EXIT_OK;
  if (body_arg) {
    body = app_load_body(body_arg);
    if (!body) return APP_EXIT_INPUT;
    print_body(body);
  }
  if (rec_path) {
    /* One reading of the files for both views (a FIFO works). */
    mocap_channels *ch = NULL;
    mocap_recording *rec = NULL;
    int st = mocap_recording_load_with_channels(rec_path, body, &rec, &ch, &err);
    if (!ch) {
      rc = app_fail(&err);
    } else {
      print_channels(ch, rec_path);
      mocap_channels_destroy(&ch);
      if (st != MOCAP_OK) {
        rc = app_fail(&err);
      } else {
        printf("  IMU sensors read: %zu%s\n", rec->n_sensors, body ? " (every sensor of the body is present)" : "");
        for (size_t i = 0; i < rec->n_ignored; ++i)
          printf("  note: tracked point '%s' is not a sensor of the body; ignored\n", rec->ignored[i]);
        /* A static-start summary: the researcher's first sanity check. */
        size_t n1 = rec->n_samples < (size_t)rec->rate_hz ? rec->n_samples : (size_t)rec->rate_hz;
        if (n1 == 0) n1 = 1;
        printf("  first %.2f s:     |acc| m/s^2   |mean gyro| deg/s   magnetometer\n", (double)n1 / rec->rate_hz);
        for (size_t s = 0; s < rec->n_sensors; ++s) {
          double a = 0, g[3] = {0, 0, 0};
          for (size_t k = 0; k < n1; ++k) {
            a += mocap_vec3_norm(MOCAP_REC_ACC(rec, s, k));
            for (int i = 0; i < 3; ++i) g[i] += MOCAP_REC_GYR(rec, s, k)[i];
          }
          for (int i = 0; i < 3; ++i) g[i] /= (double)n1;
          printf("    %-18s %10.3f %16.3f   %s\n", rec->sensor_names[s], a / (double)n1,
                 mocap_vec3_norm(g) * 57.29577951308232, rec->mag ? "yes" : "no");
        }
        mocap_recording_destroy(&rec);
      }
    }
  }
  mocap_body_destroy(&body);
  return rc;
}
