/* test_cli_flags.c: every long option of every mocap command has a case
 * here that shows it takes effect or is refused (issue 15), and the README's
 * command table names the commands of `mocap help`, in its order.
 *
 * The options are read from the getopt_long tables in the apps sources (and the
 * shared tables of MACROS: APP_SOLVER_LONGOPTS, APP_SOLVE_OUTPUTS_LONGOPTS), so an option added
 * without a case here fails test_every_flag_has_a_case. --help is checked
 * for every command; -q and -v are the one shared APP_COMMON_CASES code and
 * are checked on solve.
 *
 * A case is a command line run in a scratch folder holding a small
 * simulated walk ($R, truth in sim/), its solve (sol/), an 8 s walk ($W, for
 * calibrate's functional fit), a 12 s static recording ($Q, for allan) and
 * a manifest (m.tsv), with its expected exit status and what must (or must not) appear
 * in its output or in a file, or a file or JSON number that must differ from
 * a baseline run's. CLI_FLAGS_TIMES=1 prints each case's wall time.
 * Each case is a process or two (well under a second; the suite takes about
 * a minute, three and a half under ASan on the shared machine). */
#define _POSIX_C_SOURCE 200809L
#include <ctype.h>
#include <dirent.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "test_util.h"

typedef struct flag_case {
  const char *cmd;       /* "solve", "plot angles", ... */
  const char *flag;      /* "--rate" */
  const char *args;      /* the command line after `mocap ` (shell syntax, $R etc.) */
  int exit;              /* expected exit status */
  const char *out_has;   /* in stdout + stderr (NULL: not checked) */
  const char *file;      /* a file the run writes (NULL: none) */
  const char *file_has;  /* in that file (NULL: the file must exist) */
  const char *file_lacks;/* not in that file */
  const char *base;      /* a baseline file the run's file must differ from */
  const char *key;       /* with base: the JSON number "key" must differ (else the whole file) */
} flag_case;

#define SOLVE "solve -q --body lower_body --recording $R --rate 10 "
#define PEN SOLVE "--solver ceres-penalty "
#define CMP "compare -q --body lower_body --recording $R --rate 10 "
#define SIM "simulate -q --body lower_body --duration 3 --imu-rate 60 "
#define CAL "calibrate -q --body lower_body --recording $W "
#define CAL_NS3 "calibrate -q --body lower_body --recording o/ns3/sub-sim_task-walk_tracksys-imu_motion.tsv "
#define CAL_NS3B "calibrate -q --body lower_body --recording o/ns3b/sub-sim_task-walk_tracksys-imu_motion.tsv "
#define EVAL "evaluate -q --body lower_body --estimate sol/joint_angles.tsv --reference sim/truth_joint_angles.tsv "
#define ALLAN "allan -q --recording $Q --body lower_body "
#define EXPORT "export -q --format bvh --body lower_body --segments sol/segments.tsv "

/* In table order; later cases may use the outputs of earlier ones (the
 * baselines come first). */
static const flag_case cases[] = {
    /* Baselines (their flags are covered again below). */
    {"solve", "--out", SOLVE "--out o/base", 0, NULL, "o/base/joint_angles.tsv", "r_knee.flexion", 0, 0, 0},
    {"solve", "--solver", PEN "--out o/pen", 0, NULL, "o/pen/summary.json", "\"solver\": \"ceres-penalty\"", 0, 0, 0},
    {"simulate", "--out", SIM "--out o/s0", 0, NULL, "o/s0/sub-sim_task-walk_tracksys-imu_channels.tsv", "pelvis_imu_ACC_x", 0, 0, 0},

    /* solve */
    {"solve", "--body", "solve -q --body sim/truth_body.json --recording $R --rate 10 --out o/b", 0, NULL,
     "o/b/summary.json", "truth_body.json", 0, 0, 0},
    {"solve", "--recording", SOLVE "--out o/r", 0, NULL, "o/r/summary.json", "sub-sim_task-walk_tracksys-imu_motion.tsv", 0, 0, 0},
    {"solve", "--solver", SOLVE "--solver bogus --out o/x", 2, "unknown solver 'bogus'", 0, 0, 0, 0, 0},
    {"solve", "--noise", SOLVE "--noise nofile.json --out o/x", 1, "nofile.json", 0, 0, 0, 0, 0},
    {"solve", "--no-hinge", SOLVE "--no-hinge --out o/nh", 0, NULL, "o/nh/summary.json", 0, 0, "o/base/summary.json", "final_cost"},
    {"solve", "--no-mean-acc", SOLVE "--no-mean-acc --out o/nm", 0, NULL, "o/nm/summary.json", 0, 0, "o/base/summary.json", "final_cost"},
    {"solve", "--init", SOLVE "--init zero --out o/iz", 0, NULL, "o/iz/summary.json", 0, 0, "o/base/summary.json", "initial_cost"},
    {"solve", "--init", SOLVE "--init flat --out o/x", 2, "--init", 0, 0, 0, 0, 0},
    {"solve", "--imu-input", SOLVE "--imu-input increments --out o/x", 1, "DELTA", 0, 0, 0, 0, 0},
    {"solve", "--imu-input", SOLVE "--imu-input raw --out o/ii", 0, NULL, "o/ii/summary.json", 0, 0, 0, 0},
    {"solve", "--no-still", SOLVE "--no-still --out o/ns", 0, NULL, "o/ns/summary.json", "\"still_velocity_priors\": 0,", 0, 0, 0},
    {"solve", "--no-stance", SOLVE "--no-stance --out o/nt", 0, NULL, "o/nt/summary.json", "\"stance_velocity_priors\": 0,", 0, 0, 0},
    {"solve", "--magnetometer", SOLVE "--magnetometer --out o/mg", 0, NULL, "o/mg/summary.json", 0, "\"magnetometer_terms\": 0,", 0, 0},
    {"solve", "--self-calibration", SOLVE "--self-calibration rotation --out o/sc", 0, NULL, "o/sc/summary.json", "\"self_calibration\": \"rotation\"", 0, 0, 0},
    {"solve", "--fix-calibration", SOLVE "--self-calibration rotation --fix-calibration --out o/fc", 0, NULL, "o/fc/summary.json", "\"self_calibration\": \"fixed\"", 0, 0, 0},
    {"solve", "--rate", SOLVE "--rate 20 --out o/r20", 0, NULL, "o/r20/summary.json", "\"rate_hz\": 20,", 0, 0, 0},
    {"solve", "--rate", "solve --body lower_body --recording $R --out o/ra", 0, "rate: auto, 30 Hz (the IMU's 60 Hz / 2)", "o/ra/summary.json", "\"rate_hz\": 30,", 0, 0, 0},
    {"solve", "--rate", SOLVE "--rate 25 --out o/x", 1, "does not divide", 0, 0, 0, 0, 0},
    {"solve", "--threads", SOLVE "--threads 1 --out o/t1", 0, NULL, "o/t1/summary.json", "\"threads\": 1,", 0, 0, 0},
    {"solve", "--uncertainty", SOLVE "--uncertainty --out o/un", 0, NULL, "o/un/joint_angles_std.tsv", "r_knee.flexion", 0, 0, 0},
    {"solve", "--uncertainty", PEN "--uncertainty --out o/x", 2, "--uncertainty", 0, 0, 0, 0, 0},
    {"solve", "--frame", SOLVE "--frame first-pose --out o/fp", 0, NULL, "o/fp/segments.tsv", 0, 0, "o/base/segments.tsv", 0},
    {"solve", "--frame", SOLVE "--frame reference-aligned --out o/x", 2, "--reference", 0, 0, 0, 0, 0},
    {"solve", "--reference", SOLVE "--frame reference-aligned --reference sim/truth_segments.tsv --out o/ref", 0, NULL, "o/ref/segments.tsv", 0, 0, "o/base/segments.tsv", 0},
    {"solve", "--max-iterations", SOLVE "--max-iterations 1 --out o/mi", 3, NULL, "o/mi/summary.json", "\"iterations\": 1,", 0, 0, 0},
    {"solve", "--constraint-tol", SOLVE "--constraint-tol 1e-3 --out o/ct", 0, NULL, "o/ct/summary.json", 0, 0, "o/base/summary.json", "max_constraint_violation"},
    {"solve", "--constraint-tol", PEN "--constraint-tol 1e-3 --out o/x", 2, "--constraint-tol does not apply to ceres-penalty", 0, 0, 0, 0, 0},
    {"solve", "--linear-solver", SOLVE "--linear-solver cholmod --out o/ls", 0, NULL, "o/ls/summary.json", "\"linear_solver\": \"cholmod\"", 0, 0, 0},
    {"solve", "--linear-solver", PEN "--linear-solver cholmod --out o/x", 2, "--linear-solver does not apply to ceres-penalty", 0, 0, 0, 0, 0},
    {"solve", "--step-tol", SOLVE "--step-tol 1 --out o/st", 0, NULL, "o/st/summary.json", 0, 0, "o/base/summary.json", "iterations"},
    {"solve", "--step-tol", PEN "--step-tol 1 --out o/x", 2, "--step-tol does not apply to ceres-penalty", 0, 0, 0, 0, 0},
    {"solve", "--cost-tol", SOLVE "--cost-tol 0.5 --step-tol 1e-12 --function-tol 0 --out o/co", 0, NULL, "o/co/summary.json", "cost change", 0, 0, 0},
    {"solve", "--cost-tol", PEN "--cost-tol 0.1 --out o/x", 2, "--cost-tol does not apply", 0, 0, 0, 0, 0},
    {"solve", "--function-tol", SOLVE "--function-tol 0.5 --step-tol 1e-12 --cost-tol 0 --out o/ft", 0, NULL, "o/ft/summary.json", "still to come", 0, 0, 0},
    {"solve", "--function-tol", SOLVE "--function-tol -1 --out o/x", 2, "--function-tol", 0, 0, 0, 0, 0},
    {"solve", "--function-tol", PEN "--function-tol 0.1 --out o/x", 2, "--function-tol does not apply", 0, 0, 0, 0, 0},
    {"solve", "--damping", SOLVE "--damping 10 --out o/dm", 0, NULL, "o/dm/summary.json", "\"damping\": 10,", 0, 0, 0},
    {"solve", "--damping", PEN "--damping 1 --out o/x", 2, "--damping does not apply to ceres-penalty", 0, 0, 0, 0, 0},
    {"solve", "--no-curvature", SOLVE "--no-curvature --out o/nc", 0, NULL, "o/nc/summary.json", 0, "\"curvature\": true", 0, 0},
    {"solve", "--no-curvature", PEN "--no-curvature --out o/x", 2, "--no-curvature does not apply", 0, 0, 0, 0, 0},
    {"solve", "--ceres-function-tol", PEN "--ceres-function-tol 1e-2 --out o/cf", 0, NULL, "o/cf/summary.json", 0, 0, "o/pen/summary.json", "iterations"},
    {"solve", "--ceres-function-tol", SOLVE "--ceres-function-tol 1e-2 --out o/x", 2, "--ceres-function-tol does not apply to gn", 0, 0, 0, 0, 0},
    {"solve", "--ceres-gradient-tol", PEN "--ceres-gradient-tol 1e3 --out o/cg", 0, NULL, "o/cg/summary.json", "Gradient tolerance reached", 0, 0, 0},
    {"solve", "--ceres-gradient-tol", SOLVE "--ceres-gradient-tol 1 --out o/x", 2, "--ceres-gradient-tol does not apply to gn", 0, 0, 0, 0, 0},
    {"solve", "--ceres-parameter-tol", PEN "--ceres-parameter-tol 1e-2 --out o/cp", 0, NULL, "o/cp/summary.json", "Parameter tolerance reached", 0, 0, 0},
    {"solve", "--ceres-parameter-tol", SOLVE "--ceres-parameter-tol 1 --out o/x", 2, "--ceres-parameter-tol does not apply to gn", 0, 0, 0, 0, 0},
    {"solve", "--quiet", "solve --quiet --body lower_body --recording $R --rate 10 --out o/q", 0, NULL, "o/case.out", 0, "converged", 0, 0},
    {"solve", "--verbose", "solve --verbose --body lower_body --recording $R --rate 10 --out o/v", 0, "iter   0", 0, 0, 0, 0, 0},

    /* compare */
    {"compare", "--body", "compare -q --body full_body --recording $R --rate 10", 1, "full_body", 0, 0, 0, 0, 0},
    {"compare", "--recording", CMP "--solvers gn --recording nofile_motion.tsv", 1, "nofile_motion.tsv", 0, 0, 0, 0, 0},
    {"compare", "--solvers", CMP "--solvers ceres-penalty,gn --out o/c1", 0, NULL, "o/c1/compare.tsv", "angle_rmse_deg\nceres-penalty\t", 0, 0, 0},
    {"compare", "--solvers", CMP "--solvers gn,gn", 2, "listed twice", 0, 0, 0, 0, 0},
    {"compare", "--out", CMP "--solvers gn --out o/c2", 0, NULL, "o/c2/gn/summary.json", "\"solver\": \"gn\"", 0, 0, 0},
    {"compare", "--truth", CMP "--solvers gn --truth sim --out o/c3", 0, NULL, "o/c3/gn/angle_errors.tsv", "r_knee", 0, 0, 0},
    {"compare", "--noise", CMP "--noise nofile.json", 1, "nofile.json", 0, 0, 0, 0, 0},
    {"compare", "--rate", CMP "--solvers gn --rate 20 --out o/c4", 0, NULL, "o/c4/gn/summary.json", "\"rate_hz\": 20,", 0, 0, 0},
    {"compare", "--threads", CMP "--solvers gn --threads 1 --out o/c5", 0, NULL, "o/c5/gn/summary.json", "\"threads\": 1,", 0, 0, 0},
    {"compare", "--max-iterations", CMP "--solvers gn --max-iterations 1", 3, NULL, 0, 0, 0, 0, 0},
    {"compare", "--constraint-tol", CMP "--solvers gn --constraint-tol 1e-3 --out o/c6", 0, NULL, "o/c6/gn/summary.json", 0, 0, "o/base/summary.json", "max_constraint_violation"},
    {"compare", "--linear-solver", CMP "--solvers gn --linear-solver cholmod --out o/c7", 0, NULL, "o/c7/gn/summary.json", "\"linear_solver\": \"cholmod\"", 0, 0, 0},
    {"compare", "--step-tol", CMP "--solvers gn --step-tol 1 --out o/c8", 0, NULL, "o/c8/gn/summary.json", 0, 0, "o/base/summary.json", "iterations"},
    {"compare", "--cost-tol", CMP "--solvers ceres-al --cost-tol 0.1", 2, "--cost-tol does not apply to ceres-al", 0, 0, 0, 0, 0},
    {"compare", "--cost-tol", CMP "--solvers gn --cost-tol 0.5 --step-tol 1e-12 --function-tol 0 --out o/c9", 0, NULL, "o/c9/gn/summary.json", "cost change", 0, 0, 0},
    {"compare", "--function-tol", CMP "--solvers gn --function-tol 0.5 --step-tol 1e-12 --cost-tol 0 --out o/c10", 0, NULL, "o/c10/gn/summary.json", "still to come", 0, 0, 0},
    {"compare", "--damping", CMP "--solvers gn --damping 10 --out o/c11", 0, NULL, "o/c11/gn/summary.json", "\"damping\": 10,", 0, 0, 0},
    {"compare", "--damping", CMP "--solvers ceres-al,ceres-penalty --damping 1", 2, "--damping does not apply to ceres-al, ceres-penalty", 0, 0, 0, 0, 0},
    {"compare", "--no-curvature", CMP "--solvers gn --no-curvature --out o/c12", 0, NULL, "o/c12/gn/summary.json", 0, "\"curvature\": true", 0, 0},
    {"compare", "--ceres-function-tol", CMP "--solvers ceres-penalty --ceres-function-tol 1e-2 --out o/c13", 0, NULL, "o/c13/ceres-penalty/summary.json", 0, 0, "o/pen/summary.json", "iterations"},
    {"compare", "--ceres-function-tol", CMP "--solvers gn --ceres-function-tol 1e-2", 2, "--ceres-function-tol does not apply to gn", 0, 0, 0, 0, 0},
    {"compare", "--ceres-gradient-tol", CMP "--solvers ceres-penalty --ceres-gradient-tol 1e3 --out o/c14", 0, NULL, "o/c14/ceres-penalty/summary.json", "Gradient tolerance reached", 0, 0, 0},
    {"compare", "--ceres-parameter-tol", CMP "--solvers ceres-penalty --ceres-parameter-tol 1e-2 --out o/c15", 0, NULL, "o/c15/ceres-penalty/summary.json", "Parameter tolerance reached", 0, 0, 0},

    /* batch (m.tsv lists $R with lower_body) */
    {"batch", "--out", "batch -q m.tsv --out o/b1", 0, NULL, "o/b1/batch_summary.tsv", "\tok\tgn\t30\t", 0, 0, 0},
    {"batch", "--body", "batch -q sim --body lower_body --out o/b2", 0, NULL, "o/b2/batch_summary.tsv", "lower_body", 0, 0, 0},
    {"batch", "--jobs", "batch m.tsv --jobs 1 --out o/b3", 0, "1 jobs", 0, 0, 0, 0, 0},
    {"batch", "--shard", "batch -q m.tsv --shard 1/2 --out o/b4", 0, NULL, "o/b4/batch_summary.shard-1-of-2.tsv", "\tok\t", 0, 0, 0},
    {"batch", "--force", "batch -q m.tsv --out o/b5 && $M batch -q m.tsv --force --out o/b5", 0, NULL, "o/b5/batch_summary.tsv", "\tok\t", "skipped", 0, 0},
    {"batch", "--max-memory", "batch -q m.tsv --max-memory 0 --out o/x", 2, "--max-memory", 0, 0, 0, 0, 0},
    {"batch", "--max-memory", "batch -v m.tsv --max-memory 100 --out o/b6", 0, "MiB in use", 0, 0, 0, 0, 0},
    {"batch", "--solver", "batch -q m.tsv --solver ceres-penalty --rate 10 --out o/b7", 0, NULL, "o/b7/batch_summary.tsv", "\tok\tceres-penalty\t10\t", 0, 0, 0},
    {"batch", "--rate", "batch -q m.tsv --rate 20 --out o/b8", 0, NULL, "o/b8/batch_summary.tsv", "\tok\tgn\t20\t", 0, 0, 0},
    {"batch", "--noise", "batch -q m.tsv --noise nofile.json --out o/b9", 1, NULL, "o/b9/batch_summary.tsv", "nofile.json", 0, 0, 0},
    {"batch", "--max-iterations", "batch -q m.tsv --max-iterations 1 --out o/b10", 1, NULL, "o/b10/batch_summary.tsv", "\tnot_converged\t", 0, 0, 0},
    {"batch", "--no-fork", "batch -q m.tsv --no-fork --out o/b11", 0, NULL, "o/b11/batch_summary.tsv", "\tok\t", 0, 0, 0},
    {"batch", "--worker-fd", "batch --worker-fd 3", 2, "--worker-fd needs", 0, 0, 0, 0, 0},
    {"batch", "--recording", "batch m.tsv --recording $R --out o/x", 2, "--recording", 0, 0, 0, 0, 0},

    /* simulate */
    {"simulate", "--body", "simulate -q --body full_body --duration 3 --imu-rate 60 --out o/sb", 0, NULL, "o/sb/truth_body.json", "\"full_body\"", 0, 0, 0},
    {"simulate", "--motion", SIM "--motion squat --out o/sm", 0, NULL, "o/sm/sub-sim_task-squat_tracksys-imu_motion.json", "squat", 0, 0, 0},
    {"simulate", "--duration", SIM "--duration 4 --out o/sd", 0, NULL, "o/sd/sub-sim_task-walk_tracksys-imu_motion.json", "\"RecordingDuration\":\t4.0", 0, 0, 0},
    {"simulate", "--imu-rate", SIM "--imu-rate 50 --out o/si", 0, NULL, "o/si/sub-sim_task-walk_tracksys-imu_motion.json", "\"SamplingFrequency\":\t50,", 0, 0, 0},
    {"simulate", "--device-rate", SIM "--device-rate 600 --out o/sr", 0, NULL, "o/sr/sub-sim_task-walk_tracksys-imu_channels.tsv", "DELTAQ", 0, 0, 0},
    {"simulate", "--seed", SIM "--seed 2 --out o/ss", 0, NULL, "o/ss/sub-sim_task-walk_tracksys-imu_motion.tsv", 0, 0, "o/s0/sub-sim_task-walk_tracksys-imu_motion.tsv", 0},
    {"simulate", "--noise", SIM "--noise none --out o/sn", 0, NULL, "o/sn/sub-sim_task-walk_tracksys-imu_motion.tsv", 0, 0, "o/s0/sub-sim_task-walk_tracksys-imu_motion.tsv", 0},
    {"simulate", "--gyro-bias-rw", SIM "--gyro-bias-rw 1e-3 --out o/sg", 0, NULL, "o/sg/sub-sim_task-walk_tracksys-imu_motion.tsv", 0, 0, "o/s0/sub-sim_task-walk_tracksys-imu_motion.tsv", 0},
    {"simulate", "--standing", SIM "--standing 2.2 --out o/sst", 0, NULL, "o/sst/sub-sim_task-walk_tracksys-imu_motion.tsv", 0, 0, "o/s0/sub-sim_task-walk_tracksys-imu_motion.tsv", 0},
    {"simulate", "--no-still-start", SIM "--no-still-start --out o/sns", 0, NULL, "o/sns/sub-sim_task-walk_tracksys-imu_motion.tsv", 0, 0, "o/s0/sub-sim_task-walk_tracksys-imu_motion.tsv", 0},
    {"simulate", "--mounting", SIM "--mounting random --out o/smr", 0, NULL, "o/smr/truth_body.json", 0, 0, "o/s0/truth_body.json", 0},
    {"simulate", "--fault", SIM "--fault r_foot_imu:1:2:constant --out o/sf", 0, NULL, "o/sf/sub-sim_task-walk_tracksys-imu_motion.tsv", 0, 0, "o/s0/sub-sim_task-walk_tracksys-imu_motion.tsv", 0},
    {"simulate", "--stem", SIM "--stem foo --out o/sx", 0, NULL, "o/sx/foo_motion.tsv", 0, 0, 0, 0},

    /* demo */
    {"demo", "--out", "demo -q --duration 4 --out o/d0", 0, NULL, "o/d0/truth_joint_angles.tsv", 0, 0, 0, 0},
    {"demo", "--duration", "demo --duration 4 --rate 20 --seed 2 --body lower_body --out o/d1", 0, "4", 0, 0, 0, 0, 0},
    {"demo", "--rate", "demo -q --duration 4 --rate 25 --out o/x", 2, "--rate", 0, 0, 0, 0, 0},
    {"demo", "--seed", "demo -q --duration 4 --seed 2 --out o/d2", 0, NULL, "o/d2/sub-sim_task-walk_tracksys-imu_motion.tsv", 0, 0, "o/d0/sub-sim_task-walk_tracksys-imu_motion.tsv", 0},
    {"demo", "--body", "demo -q --duration 4 --body nobody.json --out o/x", 1, "nobody.json", 0, 0, 0, 0, 0},

    /* inspect */
    {"inspect", "--body", "inspect --body lower_body", 0, "body lower_body", 0, 0, 0, 0, 0},
    {"inspect", "--recording", "inspect --recording $R", 0, "60 Hz", 0, 0, 0, 0, 0},
    {"inspect", "--recording", "inspect --recording $R $R", 2, "at most one recording", 0, 0, 0, 0, 0},

    /* calibrate */
    {"calibrate", "--out", CAL "--out o/cal.json", 0, NULL, "o/cal.json", "\"segments\"", 0, 0, 0},
    {"calibrate", "--out", CAL "--out o/cal.json", 0, NULL, "o/calibration.json", "\"heading\": \"functional\"", 0, 0, 0},
    {"calibrate", "--body", "calibrate -q --body nobody.json --recording $R --out o/x.json", 1, "nobody.json", 0, 0, 0, 0, 0},
    {"calibrate", "--recording", "calibrate -q --body lower_body --recording nofile_motion.tsv --out o/x.json", 1, "nofile_motion.tsv", 0, 0, 0, 0, 0},
    {"calibrate", "--still", CAL "--still 0.2:1.5 --out o/cal_s.json", 0, NULL, "o/cal_s.json", 0, 0, "o/cal.json", 0},
    {"calibrate", "--height", CAL "--height 1.9 --out o/cal_h.json", 0, NULL, "o/cal_h.json", 0, 0, "o/cal.json", 0},
    {"calibrate", "--joint-centres", CAL "--joint-centres nofile_motion.tsv --out o/x.json", 1, "nofile_motion.tsv", 0, 0, 0, 0, 0},
    {"calibrate", "--pose", CAL "--pose tpose --out o/x.json", 2, "--pose", 0, 0, 0, 0, 0},
    {"calibrate", "--require-still",
     "simulate -q --body lower_body --duration 3 --imu-rate 60 --no-still-start --out o/ns3 && $M " CAL_NS3 "--require-still --out o/x.json",
     1, "no still phase found", 0, 0, 0, 0, 0},
    {"calibrate", "--require-still", "simulate -q --body lower_body --duration 3 --imu-rate 60 --no-still-start --out o/ns3b && $M " CAL_NS3B "--out o/cal_q.json",
     0, "no still phase: the quietest", "o/calibration.json", 0, 0, 0, 0},
    {"calibrate", "--no-functional", CAL "--no-functional --out o/cal_n.json", 0, NULL, "o/calibration.json", 0, "\"heading\": \"functional\"", 0, 0},

    /* evaluate */
    {"evaluate", "--out", EVAL "--out o/e0", 0, NULL, "o/e0/evaluation.tsv", "r_knee", 0, 0, 0},
    {"evaluate", "--body", "evaluate -q --body nobody.json --estimate sol/joint_angles.tsv --reference sim/truth_joint_angles.tsv --out o/x", 1, "nobody.json", 0, 0, 0, 0, 0},
    {"evaluate", "--estimate", EVAL "--estimate nofile.tsv --out o/x", 1, "nofile.tsv", 0, 0, 0, 0, 0},
    {"evaluate", "--reference", EVAL "--reference nofile.tsv --out o/x", 1, "nofile.tsv", 0, 0, 0, 0, 0},
    {"evaluate", "--joints", EVAL "--joints r_knee --out o/e1", 0, NULL, "o/e1/evaluation.tsv", "r_knee", "l_knee", 0, 0},
    {"evaluate", "--max-lag", EVAL "--max-lag 0 --out o/e2", 0, NULL, "o/e2/evaluation.tsv", 0, 0, "o/e0/evaluation.tsv", 0},
    {"evaluate", "--align", EVAL "--align none --out o/e3", 0, NULL, "o/e3/evaluation.tsv", 0, 0, "o/e0/evaluation.tsv", 0},
    {"evaluate", "--map", EVAL "--map nofile.txt --out o/x", 1, "nofile.txt", 0, 0, 0, 0, 0},
    {"evaluate", "--from", EVAL "--from 1 --out o/e4", 0, NULL, "o/e4/evaluation.tsv", 0, 0, "o/e0/evaluation.tsv", 0},
    {"evaluate", "--to", EVAL "--to 2 --out o/e5", 0, NULL, "o/e5/evaluation.tsv", 0, 0, "o/e0/evaluation.tsv", 0},
    {"evaluate", "--inclination", "evaluate -q --inclination --sensor pelvis_imu --estimate sol/sensors.tsv --reference $R --out o/x", 1, "ORNT", 0, 0, 0, 0, 0},
    {"evaluate", "--sensor", "evaluate -q --inclination --sensor nosensor --estimate sol/sensors.tsv --reference $R --out o/x", 1, NULL, 0, 0, 0, 0, 0},
    {"evaluate", "--mask", EVAL "--mask FOO --out o/x", 2, "--mask", 0, 0, 0, 0, 0},

    /* allan ($Q: a 12 s static recording) */
    {"allan", "--out", ALLAN "--out o/a0", 0, NULL, "o/a0/noise.json", 0, 0, 0, 0},
    {"allan", "--recording", "allan -q --recording nofile_motion.tsv --body lower_body --out o/x", 1, "nofile_motion.tsv", 0, 0, 0, 0, 0},
    {"allan", "--body", "allan -q --recording $Q --body nobody.json --out o/x", 1, "nobody.json", 0, 0, 0, 0, 0},
    {"allan", "--sensor", ALLAN "--sensor pelvis_imu --out o/a1", 0, NULL, "o/a1/allan_fit.tsv", "pelvis_imu", "r_foot_imu", 0, 0},
    {"allan", "--plot", ALLAN "--plot o/a.png --out o/a2", 0, NULL, "o/a.png", 0, 0, 0, 0},
    {"allan", "--fit-min-samples", ALLAN "--fit-min-samples 8 --out o/a3", 0, NULL, "o/a3/noise.json", 0, 0, "o/a0/noise.json", 0},

    /* plot */
    {"plot angles", "--out", "plot angles -q --angles sol/joint_angles.tsv --out o/pa0.svg", 0, NULL, "o/pa0.svg", "<svg", 0, 0, 0},
    {"plot angles", "--angles", "plot angles -q --angles nofile.tsv --out o/x.svg", 1, "nofile.tsv", 0, 0, 0, 0, 0},
    {"plot angles", "--reference", "plot angles -q --angles sol/joint_angles.tsv --reference sim/truth_joint_angles.tsv --out o/pa1.svg", 0, NULL, "o/pa1.svg", 0, 0, "o/pa0.svg", 0},
    {"plot angles", "--std", "plot angles -q --angles sol/joint_angles.tsv --std o/un/joint_angles_std.tsv --out o/pa3.svg", 0, NULL, "o/pa3.svg", 0, 0, "o/pa0.svg", 0},
    {"plot angles", "--joints", "plot angles -q --angles sol/joint_angles.tsv --joints r_knee --out o/pa2.svg", 0, NULL, "o/pa2.svg", 0, 0, "o/pa0.svg", 0},
    {"plot stick", "--out", "plot stick -q --body lower_body --segments sol/segments.tsv --out o/ps0.svg", 0, NULL, "o/ps0.svg", "<svg", 0, 0, 0},
    {"plot stick", "--body", "plot stick -q --body nobody.json --segments sol/segments.tsv --out o/x.svg", 1, "nobody.json", 0, 0, 0, 0, 0},
    {"plot stick", "--segments", "plot stick -q --body lower_body --segments nofile.tsv --out o/x.svg", 1, "nofile.tsv", 0, 0, 0, 0, 0},
    {"plot stick", "--times", "plot stick -q --body lower_body --segments sol/segments.tsv --times 1,2 --out o/ps1.svg", 0, NULL, "o/ps1.svg", 0, 0, "o/ps0.svg", 0},
    {"plot stick", "--every", "plot stick -q --body lower_body --segments sol/segments.tsv --every 0.5 --out o/ps2.svg", 0, NULL, "o/ps2.svg", 0, 0, "o/ps0.svg", 0},
    {"plot stick", "--spacing", "plot stick -q --body lower_body --segments sol/segments.tsv --spacing 0.5 --out o/ps3.svg", 0, NULL, "o/ps3.svg", 0, 0, "o/ps0.svg", 0},
    {"plot convergence", "--summary", "plot convergence --summary o/pen/summary.json --out o/pc.svg", 0, "the last the returned point", "o/pc.svg", "<svg", 0, 0, 0},
    {"plot convergence", "--out", "plot convergence -q --summary sol/summary.json --out o/pc.bmp", 2, "--out", 0, 0, 0, 0, 0},

    /* export */
    {"export", "--out", EXPORT "--out o/x0.bvh", 0, NULL, "o/x0.bvh", "HIERARCHY", 0, 0, 0},
    {"export", "--format", EXPORT "--format fbx --out o/x.bvh", 2, "fbx", 0, 0, 0, 0, 0},
    {"export", "--format", "export -q --format sto --segments sol/segments.tsv --out o/z.sto", 0, NULL, "o/z.sto", "DataType=Quaternion", 0, 0, 0},
    {"export", "--axes", "export -q --format sto --segments sol/segments.tsv --axes y-up --out o/y.sto", 0, NULL, "o/y.sto", 0, 0, "o/z.sto", 0},
    {"export", "--axes", "export -q --format sto --segments sol/segments.tsv --axes x-up --out o/x.sto", 2, "--axes", 0, 0, 0, 0, 0},
    {"export", "--body", "export -q --format bvh --body nobody.json --segments sol/segments.tsv --out o/x.bvh", 1, "nobody.json", 0, 0, 0, 0, 0},
    {"export", "--segments", "export -q --format bvh --body lower_body --segments nofile.tsv --out o/x.bvh", 1, "nofile.tsv", 0, 0, 0, 0, 0},
    {"export", "--units", EXPORT "--units mm --out o/x1.bvh", 0, NULL, "o/x1.bvh", 0, 0, "o/x0.bvh", 0},

    /* import (dev_DEV1.txt: an MT Manager export of DEV1 without its rate;
     * map.tsv maps it to pelvis_imu) */
#define IMP "import -q --body lower_body --mapping map.tsv "
    {"import", "--out", IMP "--rate 60 --allow-missing --out o/i0 dev_DEV1.txt", 0, NULL, "o/i0/sub-01_task-trial_tracksys-imu_channels.tsv", "pelvis_imu", 0, 0, 0},
    {"import", "--body", "import -q --body nobody.json --mapping map.tsv --out o/x dev_DEV1.txt", 1, "nobody.json", 0, 0, 0, 0, 0},
    {"import", "--mapping", "import -q --body lower_body --mapping nomap.tsv --out o/x dev_DEV1.txt", 1, "nomap.tsv", 0, 0, 0, 0, 0},
    {"import", "--format", IMP "--format bogus --out o/x dev_DEV1.txt", 2, "--format", 0, 0, 0, 0, 0},
    {"import", "--format", "import -q --format sto --out o/iz.tsv o/y.sto", 0, NULL, "o/iz.tsv", "pelvis.qw", 0, 0, 0},
    {"import", "--axes", "import -q --format sto --axes y-up --out o/iy.tsv o/y.sto", 0, NULL, "o/iy.tsv", 0, 0, "o/iz.tsv", 0},
    {"import", "--format", IMP "--format mtmanager --rate 60 --allow-missing --out o/i4 dev_DEV1.txt", 0, NULL, "o/i4/sub-01_task-trial_tracksys-imu_motion.tsv", 0, 0, 0, 0},
    {"import", "--stem", IMP "--rate 60 --allow-missing --stem foo --out o/i1 dev_DEV1.txt", 0, NULL, "o/i1/foo_motion.tsv", 0, 0, 0, 0},
    {"import", "--device-orientation", IMP "--rate 60 --allow-missing --device-orientation o/x.tsv --out o/x dev_DEV1.txt", 1, "orientation", 0, 0, 0, 0, 0},
    {"import", "--max-gap", IMP "--max-gap x --out o/x dev_DEV1.txt", 2, "--max-gap", 0, 0, 0, 0, 0},
    {"import", "--rate", IMP "--allow-missing --out o/x dev_DEV1.txt", 1, "give it with --rate", 0, 0, 0, 0, 0},
    {"import", "--rate", IMP "--rate 50 --allow-missing --out o/i2 dev_DEV1.txt", 0, NULL, "o/i2/sub-01_task-trial_tracksys-imu_motion.json", "\"SamplingFrequency\":\t50,", 0, 0, 0},
    {"import", "--allow-missing", IMP "--rate 60 --out o/x dev_DEV1.txt", 1, "is not in the mapping", 0, 0, 0, 0, 0},
    {"import", "--allow-missing", IMP "--rate 60 --allow-missing --out o/i3 dev_DEV1.txt", 0, NULL, "o/i3/sub-01_task-trial_tracksys-imu_motion.tsv", 0, 0, 0, 0},

    /* check-jacobians */
    {"check-jacobians", "--recording", "check-jacobians -q --recording $R --rate 10 --points 1", 0, NULL, 0, 0, 0, 0, 0},
    {"check-jacobians", "--body", "check-jacobians -q --body nobody.json --points 1", 1, "nobody.json", 0, 0, 0, 0, 0},
    {"check-jacobians", "--rate", "check-jacobians -q --recording $R --rate 25 --points 1", 1, "does not divide", 0, 0, 0, 0, 0},
    {"check-jacobians", "--points", "check-jacobians -q --recording $R --rate 10 --points x", 2, "--points", 0, 0, 0, 0, 0},
    {"check-jacobians", "--plugin", "check-jacobians -q --recording $R --rate 10 --points 1 --plugin ./nofile.so", 1, "nofile.so", 0, 0, 0, 0, 0},
    {"check-jacobians", "--seed", "check-jacobians -q --recording $R --rate 10 --points 1 --seed x", 2, "--seed", 0, 0, 0, 0, 0},
    {"check-jacobians", "--rel-step", "check-jacobians -q --recording $R --rate 10 --points 1 --rel-step -1", 2, "--rel-step", 0, 0, 0, 0, 0},
};
static const size_t n_cases = sizeof cases / sizeof cases[0];

/* ---------------------------------------------------------------- options */

/* Every option of every command, from the getopt_long tables. */
static struct {
  char cmd[400][40], flag[400][48];
  int n;
} g_opts;

static void add_opt(const char *cmd, const char *flag) {
  for (int i = 0; i < g_opts.n; ++i)
    if (!strcmp(g_opts.cmd[i], cmd) && !strcmp(g_opts.flag[i], flag)) return;
  ck_assert_int_lt(g_opts.n, 400);
  snprintf(g_opts.cmd[g_opts.n], sizeof g_opts.cmd[0], "%s", cmd);
  snprintf(g_opts.flag[g_opts.n], sizeof g_opts.flag[0], "--%s", flag);
  g_opts.n++;
}

/* The {"name", ...} entries between p and end, added for cmd. */
static void scan_names(const char *cmd, const char *p, const char *end) {
  while ((p = strstr(p, "{\"")) && p < end) {
    p += 2;
    const char *q = strchr(p, '"');
    if (!q || q > end) break;
    char name[40];
    snprintf(name, sizeof name, "%.*s", (int)(q - p), p);
    if (strstr(q, "_argument") && strstr(q, "_argument") < strchr(q, '}')) add_opt(cmd, name);
    p = q;
  }
}

/* The command a table belongs to: the nearest function before it named
 * cmd_<name> (underscores as hyphens) or plot_<name>_main ("plot <name>"). */
static int owner(const char *src, const char *at, char *cmd, size_t cap) {
  const char *best = NULL;
  int plot = 0;
  for (const char *p = src; (p = strstr(p, "\nint ")) && p < at; ++p) {
    const char *n = p + 5;
    if (!strncmp(n, "cmd_", 4) || (!strncmp(n, "plot_", 5) && strstr(n, "_main(") && strstr(n, "_main(") < strchr(n, '\n'))) {
      best = n;
      plot = n[0] == 'p';
    }
  }
  if (!best) return 0;
  const char *s = best + (plot ? 5 : 4), *e = strchr(s, '(');
  if (plot) e = strstr(s, "_main(");
  size_t k = 0;
  if (plot) k = (size_t)snprintf(cmd, cap, "plot ");
  for (; s < e && k + 1 < cap; ++s) cmd[k++] = *s == '_' ? '-' : *s;
  cmd[k] = '\0';
  return 1;
}

/* The shared option tables of the apps' headers: their #define (to the
 * first line that does not end in a backslash). */
static const char *const MACROS[][2] = {{"APP_SOLVER_LONGOPTS", "apps/solver_options.h"},
                                        {"APP_SOLVE_OUTPUTS_LONGOPTS", "apps/solve_outputs.h"}};
#define N_MACROS (sizeof MACROS / sizeof MACROS[0])

static void read_options(void) {
  if (g_opts.n) return;
  char *apps = tu_src("apps");
  char *hdr[N_MACROS];
  const char *macro[N_MACROS], *macro_end[N_MACROS];
  for (size_t i = 0; i < N_MACROS; ++i) {
    char *hp = tu_src(MACROS[i][1]);
    hdr[i] = tu_read_file(hp);
    free(hp);
    ck_assert_ptr_nonnull(hdr[i]);
    char def[64];
    snprintf(def, sizeof def, "#define %s", MACROS[i][0]);
    macro[i] = strstr(hdr[i], def);
    ck_assert_msg(macro[i] != NULL, "%s: no %s", MACROS[i][1], def);
    const char *q = macro[i];
    while ((q = strchr(q, '\n')) && q[-1] == '\\') ++q;
    ck_assert_ptr_nonnull(q);
    macro_end[i] = q;
  }
  DIR *d = opendir(apps);
  ck_assert_ptr_nonnull(d);
  struct dirent *e;
  while ((e = readdir(d))) {
    size_t n = strlen(e->d_name);
    if (n < 3 || strcmp(e->d_name + n - 2, ".c")) continue;
    char path[4200];
    snprintf(path, sizeof path, "%s/%s", apps, e->d_name);
    char *src = tu_read_file(path);
    ck_assert_ptr_nonnull(src);
    for (const char *p = src; (p = strstr(p, "struct option longopts[] = {")); ++p) {
      const char *end = strstr(p, "{0, 0, 0, 0}");
      ck_assert_ptr_nonnull(end);
      char cmd[40];
      ck_assert_msg(owner(src, p, cmd, sizeof cmd), "%s: an option table outside a command", e->d_name);
      scan_names(cmd, p, end);
      for (size_t i = 0; i < N_MACROS; ++i) {
        const char *m = strstr(p, MACROS[i][0]);
        if (m && m < end) scan_names(cmd, macro[i], macro_end[i]);
      }
      const char *m = strstr(p, "APP_COMMON_LONGOPTS");
      if (m && m < end) add_opt(cmd, "help"), add_opt(cmd, "quiet"), add_opt(cmd, "verbose");
    }
    free(src);
  }
  closedir(d);
  for (size_t i = 0; i < N_MACROS; ++i) free(hdr[i]);
  free(apps);
}

static int common(const char *flag) {
  return !strcmp(flag, "--help") || !strcmp(flag, "--quiet") || !strcmp(flag, "--verbose");
}

START_TEST(test_every_flag_has_a_case) {
  read_options();
  ck_assert_int_gt(g_opts.n, 100);
  int missing = 0;
  for (int i = 0; i < g_opts.n; ++i) {
    /* --help: test_help_of_every_command; -q, -v: on solve. */
    if (!strcmp(g_opts.flag[i], "--help") || (common(g_opts.flag[i]) && strcmp(g_opts.cmd[i], "solve"))) continue;
    int found = 0;
    for (size_t k = 0; k < n_cases && !found; ++k)
      found = !strcmp(cases[k].cmd, g_opts.cmd[i]) && !strcmp(cases[k].flag, g_opts.flag[i]);
    if (!found) {
      fprintf(stderr, "cli_flags: mocap %s %s has no case in tests/test_cli_flags.c\n", g_opts.cmd[i], g_opts.flag[i]);
      ++missing;
    }
  }
  /* And no case for an option that no longer exists. */
  for (size_t k = 0; k < n_cases; ++k) {
    int found = 0;
    for (int i = 0; i < g_opts.n && !found; ++i)
      found = !strcmp(cases[k].cmd, g_opts.cmd[i]) && !strcmp(cases[k].flag, g_opts.flag[i]);
    if (!found) {
      fprintf(stderr, "cli_flags: case %zu names mocap %s %s, which is not an option\n", k, cases[k].cmd, cases[k].flag);
      ++missing;
    }
  }
  ck_assert_msg(missing == 0, "%d options without a case (or cases without an option); see stderr", missing);
}
END_TEST

/* ---------------------------------------------------------------- running */

static char *g_dir;

/* Made once by main, before the tests fork. */
static int fixture(void) {
  g_dir = tu_mkdtemp();
  char cmd[8192];
  snprintf(cmd, sizeof cmd,
           "cd %s && mkdir o && M=%s && $M simulate -q --body lower_body --duration 3 --imu-rate 60 --out sim && "
           "$M solve -q --body lower_body --recording sim/sub-sim_task-walk_tracksys-imu_motion.tsv --rate 10 --out sol && "
           "$M simulate -q --body lower_body --duration 8 --imu-rate 60 --stem walk8 --out walk8 && "
           "$M simulate -q --body lower_body --motion static --duration 12 --imu-rate 60 --stem static --out static && "
           "printf 'recording\\tbody\\nsim/sub-sim_task-walk_tracksys-imu_motion.tsv\\tlower_body\\n' > m.tsv && "
           "printf 'DEV1\\tpelvis_imu\\n' > map.tsv && "
           "{ printf '// DeviceId: DEV1\\nPacketCounter\\tAcc_X\\tAcc_Y\\tAcc_Z\\tGyr_X\\tGyr_Y\\tGyr_Z\\n'; i=1; "
           "while [ $i -le 20 ]; do printf '%%d\\t0\\t0\\t9.81\\t0\\t0\\t0\\n' $i; i=$((i+1)); done; } > dev_DEV1.txt",
           g_dir, MOCAP_APP);
  char *err = NULL;
  int rc = tu_run(cmd, &err);
  if (rc != 0) fprintf(stderr, "cli_flags: the fixture failed: %s\n", err ? err : "");
  free(err);
  return rc;
}

/* The number after "key": in a JSON text, NAN when absent. */
static double json_number(const char *txt, const char *key) {
  char pat[128];
  snprintf(pat, sizeof pat, "\"%s\": ", key);
  const char *p = txt ? strstr(txt, pat) : NULL;
  return p ? strtod(p + strlen(pat), NULL) : NAN;
}

static void run_case(const flag_case *c, size_t k) {
  char cmd[8192], path[4400];
  snprintf(cmd, sizeof cmd,
           "(cd %s && M=%s && R=sim/sub-sim_task-walk_tracksys-imu_motion.tsv && Q=static/static_motion.tsv && "
           "W=walk8/walk8_motion.tsv && "
           "($M %s) > o/case.out 2>&1)",
           g_dir, MOCAP_APP, c->args);
  struct timespec t0, t1;
  clock_gettime(CLOCK_MONOTONIC, &t0);
  int rc = tu_run(cmd, NULL);
  clock_gettime(CLOCK_MONOTONIC, &t1);
  if (getenv("CLI_FLAGS_TIMES")) fprintf(stderr, "%6.2f s  case %zu mocap %s %s\n", (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec), k, c->cmd, c->flag);
  snprintf(path, sizeof path, "%s/o/case.out", g_dir);
  char *out = tu_read_file(path);
  ck_assert_msg(rc == c->exit, "case %zu (mocap %s %s): exit %d, expected %d: mocap %s\n%s", k, c->cmd, c->flag, rc,
                c->exit, c->args, out ? out : "");
  if (c->out_has)
    ck_assert_msg(out && strstr(out, c->out_has), "case %zu (mocap %s %s): output lacks '%s':\n%s", k, c->cmd, c->flag,
                  c->out_has, out ? out : "");
  free(out);
  if (!c->file) return;
  snprintf(path, sizeof path, "%s/%s", g_dir, c->file);
  char *txt = tu_read_file(path);
  ck_assert_msg(txt != NULL, "case %zu (mocap %s %s): no %s", k, c->cmd, c->flag, c->file);
  if (c->file_has)
    ck_assert_msg(strstr(txt, c->file_has), "case %zu (mocap %s %s): %s lacks '%s'", k, c->cmd, c->flag, c->file,
                  c->file_has);
  if (c->file_lacks)
    ck_assert_msg(!strstr(txt, c->file_lacks), "case %zu (mocap %s %s): %s has '%s'", k, c->cmd, c->flag, c->file,
                  c->file_lacks);
  if (c->base) {
    snprintf(path, sizeof path, "%s/%s", g_dir, c->base);
    char *base = tu_read_file(path);
    ck_assert_msg(base != NULL, "case %zu: no baseline %s", k, c->base);
    if (c->key) {
      double a = json_number(txt, c->key), b = json_number(base, c->key);
      ck_assert_msg(isfinite(a) && isfinite(b) && a != b, "case %zu (mocap %s %s): %s %.17g, the same as %s's", k,
                    c->cmd, c->flag, c->key, a, c->base);
    } else {
      ck_assert_msg(strcmp(txt, base) != 0, "case %zu (mocap %s %s): %s is the same as %s", k, c->cmd, c->flag,
                    c->file, c->base);
    }
    free(base);
  }
  free(txt);
}

/* The cases of the commands whose name starts with prefix (one test each,
 * so that a failure names its command). */
static void run_cases(const char *prefix) {
  ck_assert_msg(tu_exists(MOCAP_APP), "the mocap executable %s is not built", MOCAP_APP);
  ck_assert_ptr_nonnull(g_dir);
  size_t n = 0;
  for (size_t k = 0; k < n_cases; ++k)
    if (!strncmp(cases[k].cmd, prefix, strlen(prefix))) run_case(&cases[k], k), ++n;
  ck_assert_uint_gt(n, 0);
}

START_TEST(test_solve_flags) { run_cases("solve"); }
END_TEST
START_TEST(test_compare_flags) { run_cases("compare"); }
END_TEST
START_TEST(test_batch_flags) { run_cases("batch"); }
END_TEST
START_TEST(test_other_flags) {
  static const char *const others[] = {"simulate", "demo", "inspect", "calibrate", "evaluate", "allan", "plot",
                                       "export", "import", "check-jacobians"};
  for (size_t i = 0; i < sizeof others / sizeof others[0]; ++i) run_cases(others[i]);
}
END_TEST

/* The commands of `mocap help`, in order. */
static int help_commands(char names[][32], int cap) {
  char cmd[4096];
  char *dir = tu_mkdtemp();
  snprintf(cmd, sizeof cmd, "%s help > %s/help.txt", MOCAP_APP, dir);
  ck_assert_int_eq(tu_run(cmd, NULL), 0);
  char *p = tu_path(dir, "help.txt"), *txt = tu_read_file(p);
  ck_assert_ptr_nonnull(txt);
  const char *q = strstr(txt, "Commands:\n");
  ck_assert_ptr_nonnull(q);
  q += strlen("Commands:\n");
  int n = 0;
  while (!strncmp(q, "  ", 2) && n < cap) {
    q += 2;
    int k = 0;
    while (*q && !isspace((unsigned char)*q) && k < 31) names[n][k++] = *q++;
    names[n++][k] = '\0';
    q = strchr(q, '\n');
    if (!q) break;
    ++q;
  }
  free(txt);
  free(p);
  free(dir);
  return n;
}

START_TEST(test_help_of_every_command) {
  char names[64][32];
  int n = help_commands(names, 64);
  ck_assert_int_gt(n, 10);
  for (int i = 0; i < n; ++i) {
    char cmd[8192], *err = NULL;
    snprintf(cmd, sizeof cmd, "%s %s --help | grep -q '^usage: mocap %s'", MOCAP_APP, names[i], names[i]);
    ck_assert_msg(tu_run(cmd, &err) == 0, "mocap %s --help does not start with its usage", names[i]);
    free(err);
  }
  /* The plot kinds too. */
  static const char *const kinds[] = {"angles", "stick", "convergence"};
  for (int i = 0; i < 3; ++i) {
    char cmd[4096];
    snprintf(cmd, sizeof cmd, "%s plot %s --help | grep -q '^usage: mocap plot %s'", MOCAP_APP, kinds[i], kinds[i]);
    ck_assert_msg(tu_run(cmd, NULL) == 0, "mocap plot %s --help", kinds[i]);
  }
}
END_TEST

/* README.md's command table: its rows name `mocap <command>` in the order
 * of `mocap help`, every command at least once, and each `--flag` a row
 * shows is an option of its command. */
START_TEST(test_readme_table_matches_help) {
  read_options();
  char names[64][32];
  int n = help_commands(names, 64);
  char *rp = tu_src("README.md"), *readme = tu_read_file(rp);
  ck_assert_ptr_nonnull(readme);
  const char *t = strstr(readme, "| command | what it does |\n|---|---|\n");
  ck_assert_msg(t != NULL, "README.md has no command table");
  t = strchr(strchr(t, '\n') + 1, '\n') + 1;
  int next = 0; /* the index in names[] of the next command expected */
  while (!strncmp(t, "| `mocap ", 9)) {
    const char *eol = strchr(t, '\n');
    ck_assert_ptr_nonnull(eol);
    char row[8192];
    snprintf(row, sizeof row, "%.*s", (int)(eol - t), t);
    /* The first cell; the commands in it: each "`mocap NAME". */
    char *cell_end = strstr(row + 2, " | ");
    ck_assert_msg(cell_end != NULL, "README row without cells: %s", row);
    *cell_end = '\0';
    char cmds[4][32];
    int nc = 0;
    for (const char *p = row; (p = strstr(p, "`mocap ")) && nc < 4; ++p) {
      p += 7;
      int k = 0;
      while (p[k] && !isspace((unsigned char)p[k]) && p[k] != '`' && k < 31) ++k;
      snprintf(cmds[nc++], 32, "%.*s", k, p);
    }
    for (int c = 0; c < nc; ++c) {
      int at = -1;
      for (int i = 0; i < n; ++i)
        if (!strcmp(names[i], cmds[c])) at = i;
      ck_assert_msg(at >= 0, "README's table names 'mocap %s', which `mocap help` does not list", cmds[c]);
      ck_assert_msg(at == next || at == next - 1, "README's table has 'mocap %s' out of `mocap help`'s order (expected %s)",
                    cmds[c], next < n ? names[next] : "the end");
      if (at == next) ++next;
    }
    /* Its flags: options of a command the row names anywhere. */
    *cell_end = ' ';
    char all[8][32];
    int na = 0;
    for (const char *p = row; (p = strstr(p, "`mocap ")) && na < 8; ++p) {
      p += 7;
      int k = 0;
      while (p[k] && !isspace((unsigned char)p[k]) && p[k] != '`' && k < 31) ++k;
      snprintf(all[na++], 32, "%.*s", k, p);
    }
    for (const char *p = row; (p = strstr(p, "--")); ) {
      p += 2;
      int k = 0;
      while (p[k] && (isalnum((unsigned char)p[k]) || p[k] == '-') && k < 38) ++k;
      char flag[48];
      snprintf(flag, sizeof flag, "--%.*s", k, p);
      p += k;
      int ok = common(flag);
      for (int i = 0; i < g_opts.n && !ok; ++i)
        for (int c = 0; c < na && !ok; ++c)
          ok = !strcmp(g_opts.flag[i], flag) && !strncmp(g_opts.cmd[i], all[c], strlen(all[c]));
      ck_assert_msg(ok, "README's row for mocap %s shows %s, not an option of a command it names", cmds[0], flag);
    }
    t = eol + 1;
  }
  ck_assert_msg(next == n, "README's table lacks 'mocap %s' of `mocap help`", next < n ? names[next] : "?");
  free(readme);
  free(rp);
}
END_TEST

int main(void) {
  Suite *s = suite_create("cli_flags");
  TCase *tc = tcase_create("flags");
  tcase_set_timeout(tc, 280);
  tcase_add_test(tc, test_every_flag_has_a_case);
  tcase_add_test(tc, test_help_of_every_command);
  tcase_add_test(tc, test_readme_table_matches_help);
  tcase_add_test(tc, test_solve_flags);
  tcase_add_test(tc, test_compare_flags);
  tcase_add_test(tc, test_batch_flags);
  tcase_add_test(tc, test_other_flags);
  suite_add_tcase(s, tc);
  if (fixture() != 0) return EXIT_FAILURE;
  int rc = tu_run_suite(s);
  if (g_dir) {
    char cmd[4200];
    snprintf(cmd, sizeof cmd, "rm -rf %s", g_dir);
    if (system(cmd) != 0) rc = rc ? rc : EXIT_FAILURE;
  }
  return rc;
}
