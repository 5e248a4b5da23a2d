/* compare.h: joint-angle errors of an estimate against a reference (the
 * simulator's truth, or an optical system after alignment).
 *
 * Both inputs are joint-angle tables (angles.h): a `time` column in seconds
 * and columns `<joint>.<angle>` in degrees. The estimate is usually at the
 * optimisation rate and the reference at the IMU rate, so rows are matched by
 * time: an estimate row at time t uses the reference row whose time is within
 * MOCAP_COMPARE_TIME_TOL of t; when there is none, the reference is linearly
 * interpolated between the two rows around t (along the shorter way round
 * the circle, so a reference crossing +-180 deg interpolates correctly).
 * Estimate rows outside the reference's time span are not used. Errors are
 * estimate - reference, wrapped to [-180, 180) degrees.
 *
 * Ownership: the result is allocated by mocap_compare_angles and freed by
 * mocap_compare_result_destroy (NULL is a no-op); it keeps no pointer into
 * the tables. */
#ifndef MOCAP_COMPARE_H
#define MOCAP_COMPARE_H

#include <stddef.h>
#include "mocap/export.h"
#include "mocap/status.h"
#include "mocap/table.h"

MOCAP_BEGIN_DECLS

/* Two times closer than this (s) are the same sample. */
#define MOCAP_COMPARE_TIME_TOL 1e-6

typedef struct mocap_compare_result {
  size_t n_columns;         /* angle columns present in both tables, estimate order */
  char **joint;             /* [n_columns] joint name ("r_knee") */
  char **angle;             /* [n_columns] angle name ("flexion") */
  double *rmse_deg;         /* [n_columns] root mean square error, deg */
  double *max_deg;          /* [n_columns] largest |error|, deg */
  double *mean_deg;         /* [n_columns] mean error (bias), deg */
  size_t *n;                /* [n_columns] samples compared */
  size_t n_rows;            /* estimate rows used (in the window and the reference span) */
  size_t n_exact;           /* of those, matched to a reference row within MOCAP_COMPARE_TIME_TOL */
  double t_from, t_to;      /* the window asked for, s */
  /* The overall worst: the column with the largest RMSE, and the one with
   * the largest single error. */
  int worst_rmse_column;
  double worst_rmse_deg;
  int worst_max_column;
  double worst_max_deg;
} mocap_compare_result;

/* Compares every `<joint>.<angle>` column present in both tables over the
 * estimate rows with t_from <= time <= t_to (-INFINITY and INFINITY for the
 * whole recording; t_to < t_from is an error). Errors (*out stays NULL): a
 * missing `time` column, reference times not increasing, no common angle
 * column, no estimate row in the window and the reference span, a
 * non-finite value (naming the column and the time). */
MOCAP_API int mocap_compare_angles(const mocap_table *est, const mocap_table *ref, double t_from, double t_to,
                                   mocap_compare_result **out, mocap_error *err);

/* Writes a TSV with header `joint angle rmse_deg max_deg mean_deg n`, one
 * row per column, atomically (temporary file, then rename). */
MOCAP_API int mocap_compare_write(const mocap_compare_result *res, const char *path, mocap_error *err);

MOCAP_API void mocap_compare_result_destroy(mocap_compare_result **res);

MOCAP_END_DECLS

#endif
