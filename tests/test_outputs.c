/* test_outputs.c: outputs are all or nothing, and inputs are read once
 * (docs/hardening.md).
 *  - kill: `mocap solve` over an older result, killed (SIGKILL) at 20
 *    random moments; each time the --out folder is the old complete result
 *    or the new complete one (the four files, of one rate, in agreement),
 *    and a later run cleans up what the killed ones left;
 *  - full disk: a solve over an older result on a small tmpfs (a user and
 *    mount namespace: `unshare -r -m`) that fills up; where the machine does
 *    not allow that, a write failure injected with a file size limit
 *    (RLIMIT_FSIZE, SIGXFSZ ignored). The old result stays byte for byte;
 *  - --out is checked before the work; a folder in --out is not thrown away;
 *    other files in it are kept;
 *  - a FIFO and /dev/stdin work as the recording (solve, inspect), and batch
 *    refuses a FIFO, which it would have to read twice;
 *  - calibrate and export write through a temporary folder too. */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <mocap/mocap.h>

#include "test_util.h"

#define KILLS 20
#define STEM "sub-sim_task-walk_tracksys-imu"

static char *g_dir;
static char g_rec[1024];

/* A 4 s simulated walk of the lower body at 60 Hz (2.5 s standing, then walking). */
static void setup(void) {
  g_dir = tu_mkdtemp();
  char *err = NULL;
  int rc = tu_run_app(&err, "simulate -q --body lower_body --motion walk --duration 4 --imu-rate 60 --seed 2 --out %s/sim",
                      g_dir);
  ck_assert_msg(rc == 0, "simulate: %s", err ? err : "");
  free(err);
  snprintf(g_rec, sizeof g_rec, "%s/sim/" STEM "_motion.tsv", g_dir);
}

static void teardown(void) {
  char cmd[4200];
  snprintf(cmd, sizeof cmd, "rm -rf '%s'", g_dir);
  ck_assert_int_eq(system(cmd), 0);
  free(g_dir);
}

static double now(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* The rate of a complete solve folder, or 0 when it is not complete and
 * consistent: all four outputs, no temporary file inside, summary.json's
 * rate and step count matching joint_angles.tsv's rows and time step. */
static double complete_rate(const char *dir) {
  static const char *const outs[4] = {"joint_angles.tsv", "segments.tsv", "sensors.tsv", "summary.json"};
  char p[4400];
  for (int i = 0; i < 4; ++i) {
    snprintf(p, sizeof p, "%s/%s", dir, outs[i]);
    if (!tu_exists(p)) return 0;
  }
  char cmd[4600];
  snprintf(cmd, sizeof cmd, "ls -a '%s' | grep -q '\\.tmp'", dir);
  if (system(cmd) == 0) return 0;
  snprintf(p, sizeof p, "%s/summary.json", dir);
  char *js = tu_read_file(p);
  if (!js) return 0;
  const char *r = strstr(js, "\"rate_hz\":"), *st = strstr(js, "\"steps\":");
  double rate = r ? strtod(r + 10, NULL) : 0, steps = st ? strtod(st + 8, NULL) : 0;
  free(js);
  mocap_table *t = NULL;
  mocap_error e;
  snprintf(p, sizeof p, "%s/joint_angles.tsv", dir);
  if (mocap_table_read(p, &t, &e) != MOCAP_OK) return 0;
  int ok = rate > 0 && t->n_rows == (size_t)steps && t->n_rows > 1 &&
           fabs(*mocap_table_at(t, 1, 0) - *mocap_table_at(t, 0, 0) - 1.0 / rate) < 1e-9;
  mocap_table_destroy(&t);
  return ok ? rate : 0;
}

/* mocap solve as a child of ours (no shell between, so the kill hits it). */
static pid_t start_solve(const char *out, int rate) {
  char r[16];
  snprintf(r, sizeof r, "%d", rate);
  fflush(NULL);
  pid_t pid = fork();
  if (pid == 0) {
    int null = open("/dev/null", O_WRONLY);
    dup2(null, 1);
    dup2(null, 2);
    execl(MOCAP_APP, "mocap", "solve", "-q", "--body", "lower_body", "--recording", g_rec, "--rate", r, "--out", out,
          (char *)NULL);
    _exit(127);
  }
  return pid;
}

static int wait_for(pid_t pid) {
  int st = 0;
  while (waitpid(pid, &st, 0) < 0 && errno == EINTR) {
  }
  return st;
}

START_TEST(kill_at_random_moments) {
  char out[4200], parent_ls[4400];
  snprintf(out, sizeof out, "%s/est", g_dir);
  /* How long a solve takes at each rate (into a folder of its own). */
  double T[2];
  for (int i = 0; i < 2; ++i) {
    char scratch[4300];
    snprintf(scratch, sizeof scratch, "%s/timing%d", g_dir, i);
    double t0 = now();
    int st = wait_for(start_solve(scratch, i ? 60 : 30));
    T[i] = now() - t0;
    ck_assert_msg(WIFEXITED(st) && WEXITSTATUS(st) == 0, "a solve failed");
  }
  /* The old result. */
  int st = wait_for(start_solve(out, 30));
  ck_assert_msg(WIFEXITED(st) && WEXITSTATUS(st) == 0, "the first solve failed");
  ck_assert_double_eq(complete_rate(out), 30);
  srand(20240607u);
  int n_old = 0, n_new = 0;
  for (int k = 0; k < KILLS; ++k) {
    const double before = complete_rate(out);
    const int rate = before == 30 ? 60 : 30; /* always over an older result of the other rate */
    /* Anywhere from the start to a little after the end of a whole run. */
    const double Tk = T[rate == 60], at = 1.3 * Tk * (double)rand() / RAND_MAX;
    pid_t pid = start_solve(out, rate);
    struct timespec ts = {(time_t)at, (long)((at - floor(at)) * 1e9)};
    nanosleep(&ts, NULL);
    kill(pid, SIGKILL);
    wait_for(pid);
    const double after = complete_rate(out);
    printf("kill %2d at %.3f s of %.3f s: the folder holds the %s result (%g Hz)\n", k + 1, at, Tk,
           after == before ? "old" : after == rate ? "new" : "BROKEN", after);
    ck_assert_msg(after == before || after == rate, "kill %d at %.3f s: the folder is neither result", k + 1, at);
    if (after == before) ++n_old;
    else ++n_new;
  }
  printf("kills: %d left the old result, %d the new one\n", n_old, n_new);
  /* A run to the end cleans up what the killed ones left beside --out. */
  st = wait_for(start_solve(out, 20));
  ck_assert_msg(WIFEXITED(st) && WEXITSTATUS(st) == 0, "the last solve failed");
  ck_assert_double_eq(complete_rate(out), 20);
  snprintf(parent_ls, sizeof parent_ls, "ls -a '%s' | grep -q 'est\\.\\(tmp\\|old\\)'", g_dir);
  ck_assert_msg(system(parent_ls) != 0, "temporary folders of killed runs are left in %s", g_dir);
}
END_TEST

START_TEST(full_disk_keeps_the_old_result) {
  char d[1100], script[16384];
  snprintf(d, sizeof d, "%s/disk", g_dir);
  ck_assert_int_eq(mkdir(d, 0777), 0);
  /* A 30 Hz result (~0.5 MB) fits in 800 kB; a 60 Hz one beside it does
   * not. Inside a private mount namespace, so nothing outside sees it. */
  snprintf(script, sizeof script,
           "unshare -r -m sh -c 'mount -t tmpfs -o size=800k none %s || exit 77; "
           "%s solve -q --body lower_body --recording %s --rate 30 --out %s/est || exit 10; "
           "(cd %s/est && md5sum *) > %s/before.txt; "
           "%s solve -q --body lower_body --recording %s --rate 60 --out %s/est 2> %s/err.txt; echo $? > %s/rc.txt; "
           "(cd %s/est && md5sum *) > %s/after.txt; ls -a %s > %s/ls.txt'",
           d, MOCAP_APP, g_rec, d, d, g_dir, MOCAP_APP, g_rec, d, g_dir, g_dir, d, g_dir, d, g_dir);
  int rc = tu_run(script, NULL);
  char p[4400];
  if (rc == 77 || rc == 1) {
    /* No tmpfs here: a file size limit makes the writes fail instead. */
    printf("full disk: no tmpfs in a user namespace here; a write failure injected (RLIMIT_FSIZE)\n");
    snprintf(script, sizeof script,
             "%s solve -q --body lower_body --recording %s --rate 30 --out %s/est && "
             "(cd %s/est && md5sum *) > %s/before.txt && "
             "(trap '' XFSZ; ulimit -f 64; %s solve -q --body lower_body --recording %s --rate 60 --out %s/est 2> %s/err.txt; "
             "echo $? > %s/rc.txt); (cd %s/est && md5sum *) > %s/after.txt; ls -a %s > %s/ls.txt",
             MOCAP_APP, g_rec, d, d, g_dir, MOCAP_APP, g_rec, d, g_dir, g_dir, d, g_dir, d, g_dir);
    rc = tu_run(script, NULL);
  } else {
    printf("full disk: a 800 kB tmpfs\n");
  }
  ck_assert_int_eq(rc, 0);
  snprintf(p, sizeof p, "%s/rc.txt", g_dir);
  char *rcs = tu_read_file(p);
  ck_assert_ptr_nonnull(rcs);
  ck_assert_int_eq(atoi(rcs), 1);
  free(rcs);
  snprintf(p, sizeof p, "%s/err.txt", g_dir);
  char *err = tu_read_file(p);
  printf("full disk: %s", err ? err : "(no message)\n");
  tu_assert_one_line_error(err, NULL);
  ck_assert_msg(strstr(err, "No space left on device") || strstr(err, "File too large"), "%s", err);
  free(err);
  snprintf(p, sizeof p, "%s/before.txt", g_dir);
  char *before = tu_read_file(p);
  snprintf(p, sizeof p, "%s/after.txt", g_dir);
  char *after = tu_read_file(p);
  ck_assert_ptr_nonnull(before);
  ck_assert_ptr_nonnull(after);
  ck_assert_msg(strlen(before) > 100, "no old result: %s", before);
  ck_assert_str_eq(before, after);
  snprintf(p, sizeof p, "%s/ls.txt", g_dir);
  char *ls = tu_read_file(p);
  ck_assert_ptr_nonnull(ls);
  ck_assert_msg(!strstr(ls, ".tmp"), "a temporary folder is left: %s", ls);
  free(before);
  free(after);
  free(ls);
}
END_TEST

START_TEST(out_checked_first_and_kept_apart) {
  char *err = NULL;
  char p[4400];
  snprintf(p, sizeof p, "%s/file", g_dir);
  ck_assert_int_eq(tu_write_file(p, "x"), 0);
  /* An --out that cannot be made fails before the recording is even read
   * (this one does not exist). */
  int rc = tu_run_app(&err, "solve --body lower_body --recording %s/none_motion.tsv --out %s/file/est", g_dir, g_dir);
  ck_assert_int_eq(rc, 1);
  tu_assert_one_line_error(err, "file: not a directory");
  free(err);
  /* Not the current folder: it would be swapped away from under us. */
  char cmd[9000];
  snprintf(cmd, sizeof cmd, "cd %s && %s solve -q --body lower_body --recording %s --out .", g_dir, MOCAP_APP, g_rec);
  ck_assert_int_eq(tu_run(cmd, &err), 1);
  tu_assert_one_line_error(err, "not the current one");
  free(err);
  /* Other files in --out stay; a folder in it is not thrown away. */
  char out[4300];
  snprintf(out, sizeof out, "%s/est", g_dir);
  ck_assert_int_eq(tu_run_app(&err, "solve -q --body lower_body --recording %s --rate 20 --out %s", g_rec, out), 0);
  free(err);
  snprintf(p, sizeof p, "%s/notes.txt", out);
  ck_assert_int_eq(tu_write_file(p, "mine"), 0);
  ck_assert_int_eq(tu_run_app(&err, "solve -q --body lower_body --recording %s --rate 30 --out %s", g_rec, out), 0);
  free(err);
  ck_assert_double_eq(complete_rate(out), 30);
  char *notes = tu_read_file(p);
  ck_assert_str_eq(notes, "mine");
  free(notes);
  /* An output of an older run that this one does not write (the body.json
   * of a self-calibrating solve) is not kept beside the new result. */
  char old[4400];
  snprintf(old, sizeof old, "%s/body.json", out);
  ck_assert_int_eq(tu_write_file(old, "{}"), 0);
  ck_assert_int_eq(tu_run_app(&err, "solve -q --body lower_body --recording %s --rate 30 --fix-calibration --out %s",
                              g_rec, out), 0);
  free(err);
  ck_assert_double_eq(complete_rate(out), 30);
  ck_assert(!tu_exists(old));
  ck_assert(tu_exists(p));
  snprintf(p, sizeof p, "%s/sub", out);
  ck_assert_int_eq(mkdir(p, 0777), 0);
  rc = tu_run_app(&err, "solve -q --body lower_body --recording %s --rate 20 --out %s", g_rec, out);
  ck_assert_int_eq(rc, 1);
  tu_assert_one_line_error(err, "holds a folder 'sub'");
  free(err);
  ck_assert_double_eq(complete_rate(out), 30);
}
END_TEST

/* A recording whose motion.tsv is a FIFO fed by a writer. */
static void make_fifo_recording(const char *dir) {
  char cmd[16384];
  snprintf(cmd, sizeof cmd, "mkdir -p %s && cp %s/sim/" STEM "_channels.tsv %s/sim/" STEM "_motion.json %s/ && mkfifo %s/" STEM "_motion.tsv",
           dir, g_dir, g_dir, dir, dir);
  ck_assert_int_eq(system(cmd), 0);
}

START_TEST(fifo_and_stdin_as_the_recording) {
  char fifo[1100], cmd[16384], *err = NULL;
  snprintf(fifo, sizeof fifo, "%s/fifo", g_dir);
  make_fifo_recording(fifo);
  ck_assert_int_eq(tu_run_app(&err, "solve -q --body lower_body --recording %s --rate 20 --out %s/ref", g_rec, g_dir), 0);
  free(err);
  snprintf(cmd, sizeof cmd,
           "(cat %s > %s/" STEM "_motion.tsv &) ; timeout 120 %s solve -q --body lower_body --recording %s/" STEM
           "_motion.tsv --rate 20 --out %s/viafifo && cmp %s/ref/joint_angles.tsv %s/viafifo/joint_angles.tsv",
           g_rec, fifo, MOCAP_APP, fifo, g_dir, g_dir, g_dir);
  ck_assert_msg(tu_run(cmd, &err) == 0, "solve from a FIFO: %s", err ? err : "");
  free(err);
  /* /dev/stdin under the recording's name. */
  snprintf(cmd, sizeof cmd,
           "rm %s/" STEM "_motion.tsv && ln -s /dev/stdin %s/" STEM "_motion.tsv && timeout 120 %s inspect --body lower_body %s/" STEM
           "_motion.tsv < %s > %s/inspect.txt",
           fifo, fifo, MOCAP_APP, fifo, g_rec, g_dir);
  ck_assert_msg(tu_run(cmd, &err) == 0, "inspect from stdin: %s", err ? err : "");
  free(err);
  char p[4400];
  snprintf(p, sizeof p, "%s/inspect.txt", g_dir);
  char *txt = tu_read_file(p);
  ck_assert_ptr_nonnull(strstr(txt, "241 samples"));
  ck_assert_ptr_nonnull(strstr(txt, "IMU sensors read: 7"));
  free(txt);
  /* batch reads an input twice (fingerprint, solve): a FIFO is refused. */
  snprintf(cmd, sizeof cmd, "rm %s/" STEM "_motion.tsv && mkfifo %s/" STEM "_motion.tsv", fifo, fifo);
  ck_assert_int_eq(system(cmd), 0);
  snprintf(p, sizeof p, "%s/m.tsv", g_dir);
  snprintf(cmd, sizeof cmd, "recording\tbody\n%s/" STEM "_motion.tsv\tlower_body\n", fifo);
  ck_assert_int_eq(tu_write_file(p, cmd), 0);
  ck_assert_int_eq(tu_run_app(&err, "batch -q %s --out %s/b --jobs 1", p, g_dir), 1);
  free(err);
  snprintf(p, sizeof p, "%s/b/batch_summary.tsv", g_dir);
  txt = tu_read_file(p);
  ck_assert_ptr_nonnull(txt);
  ck_assert_msg(strstr(txt, "not a regular file"), "%s", txt);
  free(txt);
}
END_TEST

START_TEST(calibrate_and_export_through_a_temporary_folder) {
  char *err = NULL, p[4400];
  /* calibrate: the body and its report, and nothing temporary beside them. */
  ck_assert_int_eq(tu_run_app(&err, "calibrate -q --body lower_body --recording %s --out %s/cal/body.json", g_rec, g_dir), 0);
  free(err);
  snprintf(p, sizeof p, "%s/cal/calibration.json", g_dir);
  ck_assert(tu_exists(p));
  char cmd[4600];
  snprintf(cmd, sizeof cmd, "ls -a %s/cal | grep -q tmp", g_dir);
  ck_assert_msg(system(cmd) != 0, "temporary files left beside the calibration");
  /* An unwritable output fails before the calibration. */
  snprintf(p, sizeof p, "%s/cal/calibration.json/x.json", g_dir);
  ck_assert_int_eq(tu_run_app(&err, "calibrate -q --body lower_body --recording %s --out %s", g_rec, p), 1);
  tu_assert_one_line_error(err, "not a directory");
  free(err);
  /* export: one file. */
  ck_assert_int_eq(tu_run_app(&err, "solve -q --body lower_body --recording %s --rate 20 --out %s/e", g_rec, g_dir), 0);
  free(err);
  ck_assert_int_eq(tu_run_app(&err, "export -q --format bvh --body lower_body --segments %s/e/segments.tsv --out %s/x.bvh",
                              g_dir, g_dir),
                   0);
  free(err);
  snprintf(p, sizeof p, "%s/x.bvh", g_dir);
  mocap_bvh *b = NULL;
  mocap_error e;
  ck_assert_msg(mocap_bvh_load(p, &b, &e) == MOCAP_OK, "%s", e.msg);
  ck_assert_uint_eq(b->n_frames, 81);
  mocap_bvh_destroy(&b);
  snprintf(cmd, sizeof cmd, "ls -a %s | grep -q 'x.bvh.tmp'", g_dir);
  ck_assert_msg(system(cmd) != 0, "a temporary folder is left beside the BVH");
}
END_TEST

int main(void) {
  Suite *s = suite_create("outputs");
  TCase *tc = tcase_create("outputs");
  tcase_add_checked_fixture(tc, setup, teardown);
  tcase_set_timeout(tc, 300);
  tcase_add_test(tc, kill_at_random_moments);
  tcase_add_test(tc, full_disk_keeps_the_old_result);
  tcase_add_test(tc, out_checked_first_and_kept_apart);
  tcase_add_test(tc, fifo_and_stdin_as_the_recording);
  tcase_add_test(tc, calibrate_and_export_through_a_temporary_folder);
  suite_add_tcase(s, tc);
  return tu_run_suite(s);
}
