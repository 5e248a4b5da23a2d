/* solve_report.h: the report of what a solve detected and used
 * (solve_report.c), for solve_job.c. */
#ifndef MOCAP_APP_SOLVE_REPORT_H
#define MOCAP_APP_SOLVE_REPORT_H

#include <stdio.h>

#include "app.h"

/* Before the solve: fault warnings (stderr) and, with print_info, the notes
 * and (-v) every phase (stdout). Nothing when print_info is 0. */
void app_solve_report_before(const mocap_estimator *e, const mocap_recording *rec, int print_info);
/* After the solve: a warning for every sensor whose calibration the data
 * moved by more than MOCAP_ESTIMATOR_CALIB_CONTRADICTS prior standard
 * deviations; with -v each change. Nothing when print_info is 0. */
void app_solve_report_after(const mocap_estimator *e, const mocap_recording *rec, int print_info);
/* The joint angles against their anatomical ranges (anatomy.h): a warning
 * for each angle with rows outside (print_info). */
void app_solve_report_anatomy(const mocap_body *body, const mocap_table *angles, int print_info);
/* The "detection", "model" and (angles non-NULL) "anatomy" members of
 * summary.json (each preceded by a comma), at the current estimate. */
void app_solve_report_json(FILE *f, const mocap_estimator *e, const mocap_recording *rec, const mocap_body *body,
                           const mocap_table *angles);

#endif
