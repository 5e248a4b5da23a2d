/* test_apps.c: the mocap command as a user runs it: exit statuses, the
 * one-line error format, and the outputs of each subcommand. */
#define _POSIX_C_SOURCE 200809L
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <mocap/mocap.h>

#include "test_util.h"


START_TEST(test_help_and_usage) {
  char *err = NULL;
  ck_assert_int_eq(tu_run_app(NULL, "help >/dev/null"), 0);
  ck_assert_int_eq(tu_run_app(NULL, "simulate --help >/dev/null"), 0);
  ck_assert_int_eq(tu_run_app(NULL, "help inspect >/dev/null"), 0);
  ck_assert_int_eq(tu_run_app(&err, "no-such-command"), 2);
  tu_assert_one_line_error(err, "unknown command 'no-such-command'");
  free(err);
  ck_assert_int_eq(tu_run_app(&err, "simulate --out /tmp/x"), 2);
  tu_assert_one_line_error(err, "--body is required");
  free(err);
  ck_assert_int_eq(tu_run_app(&err, "simulate --body lower_body --out /tmp/x --duration abc"), 2);
  tu_assert_one_line_error(err, "--duration");
  free(err);
  ck_assert_int_eq(tu_run_app(&err, "simulate --body lower_body --out /tmp/x --motion fly"), 2);
  tu_assert_one_line_error(err, "unknown motion 'fly'");
  free(err);
  ck_assert_int_eq(tu_run_app(&err, "simulate --bogus"), 2);
  tu_assert_one_line_error(err, "unknown option '--bogus'");
  free(err);
  ck_assert_int_eq(tu_run_app(&err, "solve --body lower_body --recording x_motion.tsv --out /tmp/x --function-tol -1"), 2);
  tu_assert_one_line_error(err, "--function-tol");
  free(err);
  ck_assert_int_eq(tu_run_app(&err, "%s", ""), 2);
  free(err);
}
END_TEST

START_TEST(test_simulate_and_inspect) {
  char *dir = tu_mkdtemp(), *err = NULL;
  ck_assert_int_eq(tu_run_app(&err, "simulate -q --body lower_body --motion walk --duration 4 --imu-rate 60 --seed 3 --out %s",
                       dir), 0);
  free(err);
  const char *files[] = {"sub-sim_task-walk_tracksys-imu_motion.tsv", "sub-sim_task-walk_tracksys-imu_channels.tsv",
                         "sub-sim_task-walk_tracksys-imu_motion.json", "truth_segments.tsv",
                         "truth_joint_angles.tsv", "truth_sensors.tsv"};
  for (size_t i = 0; i < sizeof files / sizeof files[0]; ++i) {
    char *p = tu_path(dir, files[i]);
    ck_assert_msg(tu_exists(p), "missing %s", p);
    free(p);
  }
  char *rec = tu_path(dir, "sub-sim_task-walk_tracksys-imu_motion.tsv");
  ck_assert_int_eq(tu_run_app(&err, "inspect --body lower_body %s > %s/inspect.txt", rec, dir), 0);
  free(err);
  char *ip = tu_path(dir, "inspect.txt"), *txt = tu_read_file(ip);
  ck_assert_ptr_nonnull(strstr(txt, "r_knee"));
  ck_assert_ptr_nonnull(strstr(txt, "60 Hz"));
  ck_assert_ptr_nonnull(strstr(txt, "every sensor of the body is present"));
  free(txt);
  free(ip);
  /* The joint-angle truth has the contract's header. */
  char *jp = tu_path(dir, "truth_joint_angles.tsv"), *ja = tu_read_file(jp);
  ck_assert_msg(strncmp(ja, "time\tr_hip.flexion\tr_hip.abduction\tr_hip.rotation", 48) == 0, "header: %.80s", ja);
  free(ja);
  free(jp);
  free(rec);
  free(dir);
}
END_TEST

START_TEST(test_simulate_options) {
  /* The simulator's options for real-recording conditions, end to end. */
  char *dir = tu_mkdtemp(), *err = NULL;
  ck_assert_int_eq(tu_run_app(&err, "simulate -q --body lower_body --motion mixed --duration 6 --imu-rate 40 "
                                    "--device-rate 600 --no-still-start --mounting random --seed 2 "
                                    "--fault r_foot_imu:1:2:constant --fault l_foot_imu:3:3.5:saturate "
                                    "--gyro-bias-rw 1e-4 --out %s", dir), 0);
  free(err);
  const char *files[] = {"sub-sim_task-mixed_tracksys-imu_motion.tsv", "truth_body.json", "truth_contacts.tsv",
                         "truth_faults.tsv", "truth_gyro_bias.tsv", "truth_segments.tsv"};
  for (size_t i = 0; i < sizeof files / sizeof files[0]; ++i) {
    char *p = tu_path(dir, files[i]);
    ck_assert_msg(tu_exists(p), "missing %s", p);
    free(p);
  }
  /* The recording carries the device increments; the true mountings read back. */
  mocap_error e;
  mocap_body *b = NULL, *truth = NULL;
  char *bp = tu_src("models/lower_body.json"), *rp = tu_path(dir, files[0]), *tp = tu_path(dir, "truth_body.json");
  ck_assert_int_eq(mocap_body_load(bp, &b, &e), MOCAP_OK);
  mocap_recording *rec = NULL;
  ck_assert_msg(mocap_recording_load(rp, b, &rec, &e) == MOCAP_OK, "%s", e.msg);
  ck_assert_ptr_nonnull(rec->dq);
  ck_assert_double_eq(rec->rate_hz, 40.0);
  ck_assert_msg(mocap_body_load(tp, &truth, &e) == MOCAP_OK, "%s", e.msg);
  ck_assert_uint_eq(truth->n_sensors, b->n_sensors);
  mocap_recording_destroy(&rec);
  mocap_body_destroy(&truth);
  mocap_body_destroy(&b);
  free(bp);
  free(rp);
  free(tp);
  /* BIDS labels are alphanumeric. */
  ck_assert_int_eq(tu_run_app(&err, "simulate -q --body lower_body --motion sit-to-stand --duration 3 --imu-rate 20 --out %s/s", dir), 0);
  free(err);
  char *sp = tu_path(dir, "s/sub-sim_task-sittostand_tracksys-imu_motion.tsv");
  ck_assert(tu_exists(sp));
  free(sp);
  /* Bad values: one line, exit 2. */
  const char *bad[][2] = {
      {"--mounting sideways", "unknown mounting 'sideways'"},
      {"--fault r_foot_imu:1", "--fault"},
      {"--fault nosuch:1:2:constant", "no sensor 'nosuch'"},
      {"--imu-rate 40 --device-rate 70", "device_rate_hz"},
      {"--motion static --no-still-start", "no_still_start"},
      {"--gyro-bias-rw -1", "--gyro-bias-rw"},
      {"--device-rate fast", "--device-rate"},
  };
  for (size_t i = 0; i < sizeof bad / sizeof bad[0]; ++i) {
    ck_assert_int_eq(tu_run_app(&err, "simulate --body lower_body --duration 3 %s --out %s/bad", bad[i][0], dir), 2);
    tu_assert_one_line_error(err, bad[i][1]);
    free(err);
  }
  free(dir);
}
END_TEST

START_TEST(test_bad_inputs) {
  char *dir = tu_mkdtemp(), *err = NULL;
  /* A body file with a defect: one line naming the file and the field, exit 1. */
  char *bp = tu_path(dir, "bad_body.json");
  tu_write_file(bp, "{\"name\":\"b\",\"segments\":[{\"name\":\"a\"},{\"name\":\"b\"}],"
                    "\"joints\":[{\"name\":\"j\",\"parent\":\"a\",\"child\":\"nope\",\"parent_offset\":[0,0,0],"
                    "\"child_offset\":[0,0,0],\"type\":\"ball\"}],\"sensors\":[]}");
  ck_assert_int_eq(tu_run_app(&err, "simulate --body %s --out %s/o", bp, dir), 1);
  tu_assert_one_line_error(err, "bad_body.json");
  ck_assert_ptr_nonnull(strstr(err, "nope"));
  free(err);
  /* A missing recording: exit 1, names the file. */
  ck_assert_int_eq(tu_run_app(&err, "inspect %s/none_motion.tsv", dir), 1);
  tu_assert_one_line_error(err, "none_motion.tsv");
  free(err);
  /* An optimisation rate that does not divide the IMU rate. */
  ck_assert_int_eq(tu_run_app(&err, "demo -q --out %s/d --duration 3 --rate 7", dir), 2);
  tu_assert_one_line_error(err, "7");
  free(err);
  /* An output folder that cannot be made: exit 1, nothing half-written. */
  ck_assert_int_eq(tu_run_app(&err, "simulate -q --body lower_body --duration 3 --out /proc/forbidden/x"), 1);
  tu_assert_one_line_error(err, "/proc/forbidden");
  free(err);
  free(bp);
  free(dir);
}
END_TEST

START_TEST(test_demo) {
  char *dir = tu_mkdtemp(), *err = NULL;
  ck_assert_int_eq(tu_run_app(&err, "demo --out %s/demo --duration 5 > %s/demo.txt", dir, dir), 0);
  free(err);
  char *p = tu_path(dir, "demo.txt"), *txt = tu_read_file(p);
  ck_assert_ptr_nonnull(strstr(txt, "r_knee"));
  ck_assert_ptr_nonnull(strstr(txt, "converged in"));
  ck_assert_ptr_nonnull(strstr(txt, "outputs:"));
  free(txt);
  free(p);
  free(dir);
}
END_TEST

/* The first thing a user does: simulate with the defaults (100 Hz), then
 * solve with the defaults (--rate auto: 100 / 3 Hz, printed). */
START_TEST(test_simulate_then_solve_defaults) {
  char *dir = tu_mkdtemp(), *err = NULL;
  ck_assert_int_eq(tu_run_app(&err, "simulate -q --body lower_body --out %s/sim", dir), 0);
  free(err);
  ck_assert_int_eq(tu_run_app(&err, "solve --body lower_body --recording %s/sim/sub-sim_task-walk_tracksys-imu_motion.tsv "
                                    "--out %s/est > %s/solve.txt", dir, dir, dir),
                   0);
  free(err);
  char *p = tu_path(dir, "solve.txt"), *txt = tu_read_file(p);
  ck_assert_ptr_nonnull(txt);
  ck_assert_msg(strstr(txt, "rate: auto, 33.3333 Hz (the IMU's 100 Hz / 3)"), "%s", txt);
  ck_assert_ptr_nonnull(strstr(txt, "gn: converged"));
  free(txt);
  free(p);
  p = tu_path(dir, "est/summary.json");
  txt = tu_read_file(p);
  ck_assert_ptr_nonnull(txt);
  ck_assert_ptr_nonnull(strstr(txt, "\"rate_hz\": 33.33333333333333"));
  free(txt);
  free(p);
  /* -q: not printed. */
  ck_assert_int_eq(tu_run_app(&err, "solve -q --body lower_body --recording %s/sim/sub-sim_task-walk_tracksys-imu_motion.tsv "
                                    "--out %s/est > %s/solve.txt", dir, dir, dir),
                   0);
  free(err);
  p = tu_path(dir, "solve.txt");
  txt = tu_read_file(p);
  ck_assert_str_eq(txt, "");
  free(txt);
  free(p);
  free(dir);
}
END_TEST

/* --rate auto: the divisor of the IMU rate closest to 30 Hz; of two as
 * close (40 Hz: 40 and 20), the higher. */
START_TEST(test_rate_auto_rule) {
  static const double imu[] = {40, 45, 20, 120, 50};
  static const char *const want[] = {"\"rate_hz\": 40,", "\"rate_hz\": 22.5,", "\"rate_hz\": 20,", "\"rate_hz\": 30,",
                                     "\"rate_hz\": 25,"};
  char *dir = tu_mkdtemp(), *err = NULL;
  for (size_t i = 0; i < sizeof imu / sizeof imu[0]; ++i) {
    ck_assert_int_eq(tu_run_app(&err, "simulate -q --body lower_body --duration 3 --imu-rate %g --out %s/s%zu", imu[i], dir, i), 0);
    free(err);
    ck_assert_int_eq(tu_run_app(&err, "solve -q --body lower_body --recording %s/s%zu/sub-sim_task-walk_tracksys-imu_motion.tsv "
                                      "--rate auto --out %s/e%zu", dir, i, dir, i),
                     0);
    free(err);
    char name[64];
    snprintf(name, sizeof name, "e%zu/summary.json", i);
    char *p = tu_path(dir, name), *txt = tu_read_file(p);
    ck_assert_msg(txt && strstr(txt, want[i]), "IMU %g Hz: expected %s", imu[i], want[i]);
    free(txt);
    free(p);
  }
  free(dir);
}
END_TEST

/* The number after "key": at or after p. */
static double number_after(const char *p, const char *key) {
  char pat[96];
  snprintf(pat, sizeof pat, "\"%s\": ", key);
  const char *q = p ? strstr(p, pat) : NULL;
  ck_assert_msg(q != NULL, "no %s", key);
  return strtod(q + strlen(pat), NULL);
}

/* Every solver's history: "cost" is the problem's own cost (Ceres's, with
 * the penalty terms, is "ceres_cost"), the violation is a number, and the
 * last entry is the returned point with final_cost; plot convergence draws
 * each. */
START_TEST(test_history_every_solver) {
  char *dir = tu_mkdtemp(), *err = NULL;
  ck_assert_int_eq(tu_run_app(&err, "simulate -q --body lower_body --duration 3 --imu-rate 60 --out %s/sim", dir), 0);
  free(err);
  static const char *const solvers[] = {"gn", "ceres-al", "ceres-penalty"};
  for (int i = 0; i < 3; ++i) {
    ck_assert_int_eq(tu_run_app(&err, "solve -q --solver %s --body lower_body --rate 10 --recording "
                                      "%s/sim/sub-sim_task-walk_tracksys-imu_motion.tsv --out %s/%s",
                                solvers[i], dir, dir, solvers[i]),
                     0);
    free(err);
    char name[64];
    snprintf(name, sizeof name, "%s/summary.json", solvers[i]);
    char *p = tu_path(dir, name), *js = tu_read_file(p);
    ck_assert_ptr_nonnull(js);
    ck_assert_msg(!strstr(js, "\"max_constraint_violation\": null"), "%s: a null violation", solvers[i]);
    const double final_cost = number_after(js, "final_cost");
    const char *last = strstr(js, "\"final\": true");
    ck_assert_msg(last != NULL, "%s: no final entry", solvers[i]);
    ck_assert_double_eq(number_after(last, "cost"), final_cost);
    ck_assert_double_eq(number_after(last, "max_constraint_violation"), number_after(js, "max_constraint_violation"));
    if (i > 0) {
      /* Each Ceres entry: its cost without the constraint residuals is at
       * most Ceres's own. */
      int rows = 0;
      for (const char *q = strstr(js, "\"ceres_cost\": "); q; q = strstr(q + 1, "\"ceres_cost\": ")) {
        const char *c = q;
        while (c > js && strncmp(c, "\"cost\": ", 8)) --c;
        ck_assert_double_le(strtod(c + 8, NULL), strtod(q + 14, NULL) * (1 + 1e-12));
        ++rows;
      }
      ck_assert_int_gt(rows, 1);
    }
    free(js);
    ck_assert_int_eq(tu_run_app(&err, "plot convergence -q --summary %s/%s/summary.json --out %s/%s.svg", dir,
                                solvers[i], dir, solvers[i]),
                     0);
    free(err);
    snprintf(name, sizeof name, "%s.svg", solvers[i]);
    free(p);
    p = tu_path(dir, name);
    ck_assert(tu_exists(p));
    free(p);
  }
  /* A summary written before the Ceres histories had the violation (null)
   * still plots: those entries are left out of its panel. */
  char *old = tu_path(dir, "old.json");
  ck_assert_int_eq(tu_write_file(old, "{\"solver\": \"ceres-al\", \"history\": ["
                                      "{\"iteration\": 0, \"cost\": 10, \"max_constraint_violation\": null},"
                                      "{\"iteration\": 1, \"cost\": 2, \"max_constraint_violation\": null}]}\n"),
                   0);
  ck_assert_int_eq(tu_run_app(&err, "plot convergence -q --summary %s --out %s/old.svg", old, dir), 0);
  free(err);
  free(old);
  old = tu_path(dir, "old.svg");
  ck_assert(tu_exists(old));
  free(old);
  free(dir);
}
END_TEST

int main(void) {
  Suite *s = suite_create("apps");
  TCase *tc = tcase_create("apps");
  tcase_set_timeout(tc, 120);
  tcase_add_test(tc, test_help_and_usage);
  tcase_add_test(tc, test_simulate_and_inspect);
  tcase_add_test(tc, test_simulate_options);
  tcase_add_test(tc, test_bad_inputs);
  tcase_add_test(tc, test_demo);
  tcase_add_test(tc, test_simulate_then_solve_defaults);
  tcase_add_test(tc, test_rate_auto_rule);
  tcase_add_test(tc, test_history_every_solver);
  suite_add_tcase(s, tc);
  return tu_run_suite(s);
}
