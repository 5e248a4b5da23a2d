/* solve_job.h: one `mocap solve` as an in-process job, so that `mocap solve`
 * and `mocap batch` run exactly the same code: load the body and the
 * recording, build the estimator, solve, write joint_angles.tsv,
 * segments.tsv, sensors.tsv (with velocities), biases.tsv and summary.json (with the per-iteration
 * history) into an output folder. A job prints nothing unless asked and
 * keeps no state between calls, so several may run at once in threads. */
#ifndef MOCAP_APP_SOLVE_JOB_H
#define MOCAP_APP_SOLVE_JOB_H

#include <signal.h>
#include <stddef.h>

#include "app.h"
#include "solve_outputs.h"

/* Everything a solve depends on besides its input files. The solver is
 * "gn", "ceres-al" or "ceres-penalty"; eo.rate_hz is the solve rate, unless
 * rate_auto is set: then the job takes app_rate_auto of the recording's IMU
 * rate (solver_options.h) and eo.rate_hz is ignored. */
typedef struct app_solve_settings {
  const char *solver;
  int rate_auto;
  mocap_estimator_options eo;
  mocap_gn_options go;   /* callback fields are ignored (the job sets them) */
  mocap_ceres_options co;
} app_solve_settings;

/* The settings of `mocap solve` without options (rate auto). */
app_solve_settings app_solve_settings_default(void);
/* Sets the solver by name (co.constraints follows); -1 if unknown. */
int app_solve_settings_set_solver(app_solve_settings *s, const char *name);
/* Sets the Ceres counterparts of the gn's limits (4 Ceres iterations per
 * gn iteration, the same constraint tolerance); call after parsing. */
void app_solve_settings_derive(app_solve_settings *s);
/* The settings as one line of text (for the batch's fingerprint): every
 * option that changes a result, numbers with 17 significant digits. */
void app_solve_settings_text(const app_solve_settings *s, char *buf, size_t cap);

typedef struct app_solve_job {
  const char *body_path;     /* a body file (already resolved from a model name) */
  const char *body_display;  /* what summary.json names as the body if the body has no path (may be NULL) */
  const char *recording;     /* X_motion.tsv */
  const char *noise_path;    /* NULL: s->eo.noise as it is; "mtw": the defaults; else a noise file */
  const app_solve_settings *settings;
  const char *out;           /* output folder (created) */
  const app_solve_outputs *outputs; /* frame of the poses (NULL: the root frame), solve_outputs.h */
  int print_progress;        /* per-iteration lines on stderr */
  int print_info;            /* notes (ignored tracked points) via app_info */
  /* When non-NULL and set during the solve, the solve stops at its next
   * iteration and the job fails with "interrupted" without writing outputs. */
  volatile sig_atomic_t *cancel;
  int uncertainty;           /* also joint_angles_std.tsv (gn only; solve_uncertainty.h) */
} app_solve_job;

typedef struct app_solve_result {
  int exit_code;             /* APP_EXIT_OK, APP_EXIT_INPUT (message says why), APP_EXIT_NOT_CONVERGED */
  int converged;
  int iterations;
  int outer_iterations;      /* Ceres solves (AL outer iterations); 1 for gn */
  double final_cost, max_violation;
  double wall_time_s;        /* the solver's */
  double setup_s;            /* loading and building the problem */
  double total_s;            /* the whole job */
  size_t steps;              /* optimisation steps (samples at the solve rate) */
  double rate_hz;            /* the solve rate used (0: the recording was not read) */
  char solver_message[256];  /* why the solver stopped */
  char message[1024];        /* the error, without the "mocap: " prefix; empty when ok */
} app_solve_result;

/* Runs the job; returns res->exit_code. Outputs are written atomically file
 * by file; on an input error nothing is written. */
int app_solve_job_run(const app_solve_job *job, app_solve_result *res);

#endif
