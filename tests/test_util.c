/* test_util.c: helpers shared by the Check suites. */
#define _POSIX_C_SOURCE 200809L
#include "test_util.h"
#include "two_body.h"

#include <mocap/mocap.h>

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

char *tu_mkdtemp(void) {
  const char *base = getenv("TMPDIR");
  if (!base || !*base) base = "/tmp";
  char *p = malloc(strlen(base) + 32);
  sprintf(p, "%s/mocap-test-XXXXXX", base);
  if (!mkdtemp(p)) {
    free(p);
    return NULL;
  }
  return p;
}

char *tu_path(const char *dir, const char *name) {
  char *p = malloc(strlen(dir) + strlen(name) + 2);
  sprintf(p, "%s/%s", dir, name);
  return p;
}

int tu_write_file(const char *path, const char *text) {
  FILE *f = fopen(path, "w");
  if (!f) return -1;
  size_t n = strlen(text);
  int ok = fwrite(text, 1, n, f) == n;
  return (fclose(f) == 0 && ok) ? 0 : -1;
}

char *tu_read_file(const char *path) {
  FILE *f = fopen(path, "rb");
  if (!f) return NULL;
  fseek(f, 0, SEEK_END);
  long n = ftell(f);
  fseek(f, 0, SEEK_SET);
  char *s = malloc((size_t)n + 1);
  size_t got = fread(s, 1, (size_t)n, f);
  s[got] = '\0';
  fclose(f);
  return s;
}

int tu_exists(const char *path) {
  struct stat st;
  return stat(path, &st) == 0;
}

int tu_run(const char *cmd, char **err_out) {
  char errpath[] = "/tmp/mocap-test-stderr-XXXXXX";
  int fd = mkstemp(errpath);
  if (fd < 0) return -1;
  close(fd);
  size_t n = strlen(cmd) + strlen(errpath) + 16;
  char *full = malloc(n);
  snprintf(full, n, "%s 2>%s", cmd, errpath);
  int st = system(full);
  free(full);
  if (err_out) *err_out = tu_read_file(errpath);
  remove(errpath);
  if (st == -1 || !WIFEXITED(st)) return -1;
  return WEXITSTATUS(st);
}

char *tu_src(const char *rel) { return tu_path(MOCAP_SOURCE_DIR, rel); }

const char *tu_shared_dir(void) {
  const char *env = getenv("MOCAP_SHARED_DIR");
  const char *d = (env && *env) ? env : MOCAP_SHARED_DIR;
  static char buf[4096];
  snprintf(buf, sizeof buf, "%s/data", d);
  if (!tu_exists(buf)) return NULL;
  snprintf(buf, sizeof buf, "%s", d);
  return buf;
}

/* The tests run in child processes (Check's fork mode): a skip is written
 * to a file the runner reads afterwards. */
static char g_skip_file[4096];

void tu_skip(const char *fmt, ...) {
  char msg[1024];
  va_list ap;
  va_start(ap, fmt);
  vsnprintf(msg, sizeof msg, fmt, ap);
  va_end(ap);
  printf("SKIP: %s\n", msg);
  fflush(stdout);
  const char *path = getenv("TU_SKIP_FILE");
  FILE *f = path ? fopen(path, "a") : NULL;
  if (f) {
    fprintf(f, "%s\n", msg);
    fclose(f);
  }
}

int tu_run_suite(Suite *s) {
  snprintf(g_skip_file, sizeof g_skip_file, "%s/mocap-skips-%ld.txt", getenv("TMPDIR") ? getenv("TMPDIR") : "/tmp",
           (long)getpid());
  remove(g_skip_file);
  setenv("TU_SKIP_FILE", g_skip_file, 1);
  SRunner *sr = srunner_create(s);
  srunner_run_all(sr, CK_NORMAL);
  int failed = srunner_ntests_failed(sr);
  srunner_free(sr);
  char *skips = tu_read_file(g_skip_file);
  remove(g_skip_file);
  int skipped = skips && skips[0];
  if (skipped && !failed) printf("skipped (not passed): %s", skips);
  free(skips);
  return failed ? EXIT_FAILURE : skipped ? TU_SKIP : EXIT_SUCCESS;
}

int tu_run_app(char **err_out, const char *fmt, ...) {
  static char cmd[8192];
  va_list ap;
  va_start(ap, fmt);
  int n = snprintf(cmd, sizeof cmd, "%s ", MOCAP_APP);
  vsnprintf(cmd + n, sizeof cmd - (size_t)n, fmt, ap);
  va_end(ap);
  return tu_run(cmd, err_out);
}

void tu_assert_one_line_error(const char *err, const char *needle) {
  ck_assert_ptr_nonnull(err);
  ck_assert_msg(strncmp(err, "mocap", 5) == 0, "stderr '%s' does not start with mocap", err);
  const char *nl = strchr(err, '\n');
  ck_assert_msg(nl && nl[1] == '\0', "stderr is not one line: '%s'", err);
  if (needle) ck_assert_msg(strstr(err, needle) != NULL, "stderr '%s' lacks '%s'", err, needle);
}

mocap_estimator *tu_sim_estimator(const char *model, double duration, double imu_rate, double opt_rate, unsigned seed) {
  mocap_estimator_options eo = mocap_estimator_options_default();
  eo.rate_hz = opt_rate;
  return tu_sim_estimator_with(model, duration, imu_rate, &eo, seed);
}

mocap_sim_result *tu_sim_run(const mocap_body *body, mocap_sim_motion motion, double duration, double imu_rate,
                             mocap_sim_noise noise, uint64_t seed) {
  mocap_sim_options so = mocap_sim_options_default();
  so.motion = motion;
  so.duration_s = duration;
  so.imu_rate_hz = imu_rate;
  so.noise = noise;
  so.seed = seed;
  mocap_sim_result *res = NULL;
  mocap_error err;
  ck_assert_msg(mocap_sim_run(body, &so, &res, &err) == MOCAP_OK, "sim: %s", err.msg);
  ck_assert_ptr_nonnull(res);
  return res;
}

mocap_estimator *tu_sim_estimator_with(const char *model, double duration, double imu_rate,
                                       const mocap_estimator_options *eo, unsigned seed) {
  char *path = tu_src(model);
  mocap_body *body = NULL;
  mocap_error err;
  ck_assert_msg(mocap_body_load(path, &body, &err) == MOCAP_OK, "%s", err.msg);
  free(path);
  mocap_sim_result *res = tu_sim_run(body, mocap_sim_options_default().motion, duration, imu_rate, MOCAP_SIM_NOISE_MTW, seed);
  mocap_estimator *e = NULL;
  ck_assert_msg(mocap_estimator_create(body, res->rec, eo, &e, &err) == MOCAP_OK, "%s", err.msg);
  mocap_sim_destroy(&res);
  mocap_body_destroy(&body);
  return e;
}

const char *const tu_two_body_json = TU_TWO_BODY_JSON;

/* ---- the analytic IMU trajectory ---------------------------------------- */

#define TU_PI 3.14159265358979323846
static const double PHI_A[3] = {0.8, 0.5, 0.6};  /* rad */
static const double PHI_F[3] = {1.0, 0.7, 1.3};  /* Hz */
static const double PHI_C[3] = {0.3, 1.1, 2.0};  /* rad */
static const double POS_V[3] = {1.2, 0.1, 0.0};  /* m/s */
static const double POS_A[3] = {0.3, 0.2, 0.05}; /* m */
static const double POS_F[3] = {0.9, 1.1, 1.8};  /* Hz */
static const double POS_C[3] = {0.0, 0.5, 1.0};  /* rad */

static void traj_phi(double t, double phi[3], double dphi[3]) {
  for (int i = 0; i < 3; ++i) {
    double w = 2.0 * TU_PI * PHI_F[i];
    phi[i] = PHI_A[i] * sin(w * t + PHI_C[i]);
    dphi[i] = PHI_A[i] * w * cos(w * t + PHI_C[i]);
  }
}

void tu_traj_q(double t, double q[4]) {
  double phi[3], dphi[3];
  traj_phi(t, phi, dphi);
  mocap_quat_exp(phi, q);
}

void tu_traj_p(double t, double p[3], double v[3], double a[3]) {
  for (int i = 0; i < 3; ++i) {
    double w = 2.0 * TU_PI * POS_F[i], s = sin(w * t + POS_C[i]), c = cos(w * t + POS_C[i]);
    p[i] = POS_V[i] * t + POS_A[i] * s;
    v[i] = POS_V[i] + POS_A[i] * w * c;
    a[i] = -POS_A[i] * w * w * s;
  }
}

void tu_traj_imu(double t, double gyr[3], double acc[3]) {
  double phi[3], dphi[3], Jr[9], q[4], p[3], v[3], a[3];
  traj_phi(t, phi, dphi);
  mocap_so3_right_jacobian(phi, Jr);
  mocap_mat3_mulv(Jr, dphi, gyr);
  mocap_quat_exp(phi, q);
  tu_traj_p(t, p, v, a);
  a[2] -= TU_TRAJ_G_Z;
  mocap_quat_rotate_inv(q, a, acc);
}

void tu_traj_samples(double f, size_t n, double **gyr, double **acc) {
  *gyr = malloc(3 * n * sizeof **gyr);
  *acc = malloc(3 * n * sizeof **acc);
  ck_assert_ptr_nonnull(*gyr);
  ck_assert_ptr_nonnull(*acc);
  for (size_t k = 0; k < n; ++k) tu_traj_imu((double)k / f, *gyr + 3 * k, *acc + 3 * k);
}

mocap_preint_options tu_preint_options(double f_imu, double f_opt) {
  mocap_preint_options o = mocap_preint_options_default();
  o.imu_rate_hz = f_imu;
  o.opt_rate_hz = f_opt;
  return o;
}

void tu_app_expect(int rc_want, const char *needle, const char *fmt, ...) {
  char args[8000];
  va_list ap;
  va_start(ap, fmt);
  vsnprintf(args, sizeof args, fmt, ap);
  va_end(ap);
  char *err_s = NULL;
  int rc = tu_run_app(&err_s, "%s", args);
  ck_assert_msg(rc == rc_want, "exit %d, expected %d: %s", rc, rc_want, err_s ? err_s : "");
  if (needle) tu_assert_one_line_error(err_s, needle);
  free(err_s);
}

char *tu_sim_dir(const char *simulate_args) {
  char *dir = tu_mkdtemp();
  ck_assert_ptr_nonnull(dir);
  ck_assert_int_eq(tu_run_app(NULL, "simulate %s --out %s/sim -q", simulate_args, dir), 0);
  return dir;
}

void tu_rm_tree(char *dir) {
  if (!dir) return;
  char cmd[4200];
  snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
  tu_run(cmd, NULL);
  free(dir);
}
