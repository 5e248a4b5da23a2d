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
/* The "detection" and "model" members of summary.json (each preceded by a
 * comma), at the current estimate. */
void app_solve_report_json(FILE *f, const mocap_estimator *e, const mocap_recording *rec);

#endif
