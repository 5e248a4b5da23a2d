/* solve_outputs.h: what `mocap solve` writes beyond the estimator's tables
 * (solve_outputs.c, docs/outputs.md): the frame of the positions and
 * orientations (--frame root | first-pose | reference-aligned), the sensors'
 * velocities (sensors.tsv .vx .vy .vz) and the estimated gyroscope biases
 * (biases.tsv). Used by solve_job.c; cmd_solve.c only parses the options
 * through app_solve_outputs_option. */
#ifndef MOCAP_APP_SOLVE_OUTPUTS_H
#define MOCAP_APP_SOLVE_OUTPUTS_H

#include "app.h"

typedef enum app_frame {
  APP_FRAME_ROOT = 0,      /* the solve's own L: origin at the root sensor's first position (the gauge) */
  APP_FRAME_FIRST_POSE,    /* origin at the root segment at step 0, x its heading then */
  APP_FRAME_REFERENCE      /* heading and origin fitted to a reference's positions */
} app_frame;

typedef struct app_solve_outputs {
  app_frame frame;
  const char *reference; /* pose table with <segment>.px .py .pz (z up), for APP_FRAME_REFERENCE */
} app_solve_outputs;

/* The long options of the outputs, for cmd_solve.c's table. */
#define APP_SOLVE_OUTPUTS_LONGOPTS \
  {"frame", required_argument, 0, APP_OPT_FRAME}, {"reference", required_argument, 0, APP_OPT_REFERENCE}
/* The codes are in solver_options.h's enum (one table of codes for every
 * option above the characters). Handles option c (APP_OPT_FRAME, APP_OPT_REFERENCE) of APP_SOLVE_OUTPUTS_LONGOPTS: 1 if it
 * was one, 0 if not, -1 on a usage error (printed). */
int app_solve_outputs_option(app_solve_outputs *o, int c, const char *arg);
/* After parsing: reference-aligned needs --reference, and --reference
 * needs reference-aligned. 0 or APP_EXIT_USAGE (printed). */
int app_solve_outputs_check(const app_solve_outputs *o);

/* Turns the segment and sensor pose tables into the chosen frame (o NULL:
 * the root frame, unchanged) and gives *sen (replaced) each sensor's
 * velocity, .vx .vy .vz after its .qz (the same frame; the layout of the
 * simulator's truth_sensors.tsv). The transform
 * applied, p' = R(q) p + t and q' = q (x) q_item, is returned in q, t
 * (may be NULL). Errors (a reference without common segments or times)
 * fill err. */
int app_solve_outputs_frame(const app_solve_outputs *o, const mocap_estimator *e, const mocap_body *body,
                            mocap_table *seg, mocap_table **sen, double q[4], double t[3], mocap_error *err);
/* Writes dir/biases.tsv for the sensors of the estimator's sensor table
 * (before the velocities are appended): one row (time 0: each bias is one constant of the
 * model for the whole recording), <sensor>.gyro_bias_x _y _z in rad/s in
 * the sensor frame. */
int app_solve_outputs_biases(const mocap_estimator *e, const mocap_table *sensors, const char *dir, mocap_error *err);

#endif
