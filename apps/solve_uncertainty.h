/* solve_uncertainty.h: `mocap solve --uncertainty`, the joint angles'
 * posterior standard deviations as DIR/joint_angles_std.tsv (the layout of
 * joint_angles.tsv, degrees; docs/solver.md, "Posterior uncertainty"). */
#ifndef MOCAP_APP_SOLVE_UNCERTAINTY_H
#define MOCAP_APP_SOLVE_UNCERTAINTY_H

#include "app.h"

/* The file's name in the output folder. */
#define APP_JOINT_ANGLES_STD "joint_angles_std.tsv"

/* The segments' orientation covariances at the estimator's current values
 * (mocap_gn_marginals with go's damping and factor budget, one group per
 * step) and the joint angles' standard deviations from them
 * (mocap_estimator_joint_angle_std); the caller destroys *out. */
int app_joint_angle_std(mocap_estimator *e, const mocap_gn_options *go, mocap_table **out, mocap_error *err);
/* The same, written to dir/joint_angles_std.tsv. */
int app_write_joint_angle_std(mocap_estimator *e, const mocap_gn_options *go, const char *dir, mocap_error *err);

#endif
