/* commands.h: the table of mocap subcommands. One line here and one
 * cmd_<name>.c file add a subcommand. */
#ifndef MOCAP_COMMANDS_H
#define MOCAP_COMMANDS_H

/* X("name", function, one-line summary). The name is a string literal, not a
 * token, so a subcommand may have a hyphen in it. */
#define APP_COMMAND_TABLE(X)                                                                     \
  X("demo", cmd_demo, "the main job: simulate a walk with the bundled model and process it")         \
  X("simulate", cmd_simulate, "simulate a recording and its ground truth")                           \
  X("import", cmd_import, "vendor IMU exports (Xsens MT Manager, DOT) into a Motion-BIDS recording") \
  X("calibrate", cmd_calibrate, "calibrate sensor orientations, offsets and segment lengths")        \
  X("inspect", cmd_inspect, "print what a body file and a recording contain")                        \
  X("solve", cmd_solve, "estimate the motion from a recording (joint angles, poses)")                \
  X("compare", cmd_compare, "solve with several solvers (--solvers) and compare the estimates")       \
  X("evaluate", cmd_evaluate, "score joint angles against a reference (alignment, lag, RMSE)")       \
  X("plot", cmd_plot, "figures: joint angles, stick figures, solver convergence (PNG, SVG, PDF)")    \
  X("export", cmd_export, "write an estimated motion as BVH (--format bvh)")                         \
  X("allan", cmd_allan, "Allan deviation and noise densities of a static recording")                 \
  X("batch", cmd_batch, "solve many recordings (manifest or folder), resumable, sharded")            \
  X("batch-merge", cmd_batch_merge, "merge the shard summaries of `mocap batch --shard`")            \
  X("check-jacobians", cmd_check_jacobians, "check every analytic Jacobian against differences")

#define APP__DECLARE(name, fn, summary) int fn(int argc, char **argv);
APP_COMMAND_TABLE(APP__DECLARE)
#undef APP__DECLARE

#endif
