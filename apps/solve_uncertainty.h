/* solve_uncertainty.h: `mocap solve --uncertainty`, the joint angles'
 * posterior standard deviations as DIR/joint_angles_std.tsv (the layout of
 * joint_angles.tsv, degrees; docs/solver.md, "Posterior uncertainty").
 *
 * The segments' orientation covariances (one group per step) come from the
 * solve's own last factorisation: app_uncertainty_request asks the Gauss-
 * Newton solve for them (go->marginals), app_uncertainty_angles turns them
 * into the joint angles' standard deviations after it
 * (mocap_estimator_joint_angle_std). */
#ifndef MOCAP_APP_SOLVE_UNCERTAINTY_H
#define MOCAP_APP_SOLVE_UNCERTAINTY_H

#include "app.h"

/* The file's name in the output folder. */
#define APP_JOINT_ANGLES_STD "joint_angles_std.tsv"

typedef struct app_uncertainty {
  mocap_gn_marginals_request rq; /* the solve fills it */
  int *blocks;
  size_t *start;
  double *cov;
} app_uncertainty;

/* The groups and their covariances' memory, and go->marginals = &u->rq. */
int app_uncertainty_request(mocap_estimator *e, app_uncertainty *u, mocap_gn_options *go, mocap_error *err);
/* After the solve: the joint angles' standard deviations (the caller
 * destroys *out), or the reason the solve gave none. */
int app_uncertainty_angles(mocap_estimator *e, const app_uncertainty *u, mocap_table **out, mocap_error *err);
/* The same, written to dir/joint_angles_std.tsv. */
int app_uncertainty_write(mocap_estimator *e, const app_uncertainty *u, const char *dir, mocap_error *err);
void app_uncertainty_free(app_uncertainty *u);

#endif
