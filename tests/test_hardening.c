/* test_hardening.c: the defects of issue 14 that a unit test can name (the
 * fuzz harnesses replay the same inputs; docs/hardening.md) and the limits
 * and plausibility checks, each with its one-line message:
 *  D3  a DOT rate that is not round survives import -> recording load;
 *  D4  packet counters far apart do not hang, above 2^62 are refused;
 *  D5  a hinge axis [0, 1, 1e308] is a direction, and save -> load is exact;
 *  D9  a noise "file" that is a folder is refused as such; a pipe whose read
 *      a signal interrupts is read on (found by fuzz_noise's pipe mode);
 *  D10 a BVH that claims more frames than its bytes hold is refused first;
 *  D11 a long numeric cell cannot overflow a counter; a line is at most
 *      64 MiB;
 *  implausible body values, the sensor limit, --rate against the files,
 *  names the writers could not write back. */
#define _GNU_SOURCE
#include <math.h>
#include <pthread.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include <mocap/mocap.h>

#include "test_util.h"

static char *g_dir;

static void setup(void) { g_dir = tu_mkdtemp(); }

static void teardown(void) {
  char cmd[4200];
  snprintf(cmd, sizeof cmd, "rm -rf '%s'", g_dir);
  ck_assert_int_eq(system(cmd), 0);
  free(g_dir);
}

static const char *path_in(const char *name) {
  static char buf[4][4200];
  static int k;
  k = (k + 1) % 4;
  snprintf(buf[k], sizeof buf[k], "%s/%s", g_dir, name);
  return buf[k];
}

static void expect_body_error(const char *json, int status, const char *needle) {
  mocap_body *b = NULL;
  mocap_error e;
  mocap_error_clear(&e);
  ck_assert_int_eq(mocap_body_parse(json, "b.json", &b, &e), status);
  ck_assert_ptr_null(b);
  ck_assert_msg(strstr(e.msg, needle), "message '%s' lacks '%s'", e.msg, needle);
  ck_assert_ptr_null(strchr(e.msg, '\n'));
}

#define TWO_SEGMENTS(joint, sensors)                                                                 \
  "{\"name\": \"t\", \"segments\": [{\"name\": \"a\"}, {\"name\": \"b\"}], \"joints\": [" joint "], " \
  "\"sensors\": [" sensors "]}"
#define JOINT(po, type, axis)                                                                            \
  "{\"name\": \"k\", \"parent\": \"a\", \"child\": \"b\", \"parent_offset\": " po ", \"child_offset\": " \
  "[0, 0, 0], \"type\": \"" type "\"" axis "}"

START_TEST(d5_axis_without_overflow) {
  mocap_body *b = NULL, *c = NULL;
  mocap_error e;
  ck_assert_msg(mocap_body_parse(TWO_SEGMENTS(JOINT("[0, 0, -0.4]", "hinge", ", \"axis\": [0, 1, 1e308]"), ""), "b.json",
                                 &b, &e) == MOCAP_OK,
                "%s", e.msg);
  const double *ax = b->joints[0].axis;
  ck_assert_double_eq(ax[0], 0.0);
  ck_assert_double_eq(ax[2], 1.0);
  ck_assert(ax[1] > 0 && ax[1] < 1e-300);
  ck_assert_int_eq(mocap_body_save(b, path_in("d5.json"), &e), MOCAP_OK);
  ck_assert_msg(mocap_body_load(path_in("d5.json"), &c, &e) == MOCAP_OK, "%s", e.msg);
  ck_assert_int_eq(memcmp(c->joints[0].axis, ax, sizeof c->joints[0].axis), 0);
  mocap_body_destroy(&b);
  mocap_body_destroy(&c);
  expect_body_error(TWO_SEGMENTS(JOINT("[0, 0, -0.4]", "hinge", ", \"axis\": [0, 1e-320, 0]"), ""), MOCAP_E_MODEL,
                    "zero vector");
}
END_TEST

START_TEST(implausible_body_values) {
  expect_body_error(TWO_SEGMENTS(JOINT("[0, 0, 1e308]", "ball", ""), ""), MOCAP_E_MODEL,
                    "joints[0] (k).parent_offset: 1e+308 m from the segment's origin is implausible (at most 10 m)");
  expect_body_error(TWO_SEGMENTS(JOINT("[0, 0, -0.4]", "ball", ""),
                                 "{\"name\": \"s\", \"segment\": \"b\", \"offset\": [0, 11, 0], \"orientation\": [1, 0, 0, 0]}"),
                    MOCAP_E_MODEL, "sensors[0] (s).offset: 11 m");
  expect_body_error("{\"name\": \"t\", \"segments\": [{\"name\": \"a\", \"radius\": 12}], \"joints\": [], \"sensors\": []}",
                    MOCAP_E_MODEL, "segments[0] (a).radius: 12 m is implausible (at most 10 m)");
  expect_body_error(TWO_SEGMENTS(JOINT("[0, 0, -0.4]", "ball", ""),
                                 "{\"name\": \"s\", \"segment\": \"b\", \"offset\": [0, 0, 0], \"orientation\": [1, 0, 0, 0], "
                                 "\"orientation_sigma\": 4}"),
                    MOCAP_E_MODEL, "orientation_sigma: 4 rad is implausible");
  expect_body_error(TWO_SEGMENTS(JOINT("[0, 0, -0.4]", "ball", ""),
                                 "{\"name\": \"s\", \"segment\": \"b\", \"offset\": [0, 0, 0], \"orientation\": [1, 0, 0, 0], "
                                 "\"offset_sigma\": -1}"),
                    MOCAP_E_MODEL, "offset_sigma: must be a positive number");
}
END_TEST

START_TEST(sensor_limit) {
  size_t n = MOCAP_BODY_MAX_SENSORS + 1, cap = 128 * n + 512, len = 0;
  char *json = malloc(cap);
  ck_assert_ptr_nonnull(json);
  len += (size_t)snprintf(json + len, cap - len, "{\"name\": \"t\", \"segments\": [{\"name\": \"a\"}], \"joints\": [], \"sensors\": [");
  for (size_t i = 0; i < n; ++i)
    len += (size_t)snprintf(json + len, cap - len,
                            "%s{\"name\": \"s%zu\", \"segment\": \"a\", \"offset\": [0, 0, 0], \"orientation\": [1, 0, 0, 0]}",
                            i ? "," : "", i);
  snprintf(json + len, cap - len, "]}");
  expect_body_error(json, MOCAP_E_MODEL, "sensors: 10001 elements, more than the limit of 10000");
  free(json);
}
END_TEST

START_TEST(d9_noise_folder) {
  mocap_noise n;
  mocap_error e;
  ck_assert_int_eq(mkdir(path_in("noise.d"), 0777), 0);
  ck_assert_int_eq(mocap_noise_load(path_in("noise.d"), &n, &e), MOCAP_E_IO);
  ck_assert_msg(strstr(e.msg, "noise.d: cannot read: Is a directory"), "%s", e.msg);
  char *err = NULL;
  ck_assert_int_eq(tu_run_app(&err, "solve --body lower_body --recording x_motion.tsv --noise %s --out %s/o",
                              path_in("noise.d"), g_dir),
                   1);
  tu_assert_one_line_error(err, "Is a directory");
  free(err);
}
END_TEST

/* A noise file through a pipe whose writer stops half-way, interrupts the
 * reader, blocked in read(), with a signal whose handler was installed
 * without SA_RESTART (as libFuzzer's timer is), then writes the rest. */
static volatile sig_atomic_t g_signalled;
static void on_signal(int sig) { (void)sig, g_signalled = 1; }

typedef struct slow_writer {
  int fd;
  pthread_t reader;
  const char *text;
} slow_writer;

static void *write_slowly(void *arg) {
  slow_writer *w = arg;
  size_t n = strlen(w->text), half = n / 2;
  ck_assert_int_eq(write(w->fd, w->text, half), (ssize_t)half);
  usleep(100000); /* the reader is blocked in read() by now */
  pthread_kill(w->reader, SIGUSR1);
  usleep(50000);
  ck_assert_int_eq(write(w->fd, w->text + half, n - half), (ssize_t)(n - half));
  close(w->fd);
  return NULL;
}

START_TEST(d9_pipe_read_interrupted) {
  struct sigaction sa;
  memset(&sa, 0, sizeof sa);
  sa.sa_handler = on_signal; /* no SA_RESTART: read() fails with EINTR */
  ck_assert_int_eq(sigaction(SIGUSR1, &sa, NULL), 0);
  int fd[2];
  ck_assert_int_eq(pipe(fd), 0);
  slow_writer w = {fd[1], pthread_self(), "{\"gyro_density\": 1e-4, \"acc_density\": 2e-3}\n"};
  pthread_t th;
  ck_assert_int_eq(pthread_create(&th, NULL, write_slowly, &w), 0);
  char path[64];
  snprintf(path, sizeof path, "/dev/fd/%d", fd[0]);
  mocap_noise n;
  mocap_error e;
  mocap_error_clear(&e);
  int st = mocap_noise_load(path, &n, &e);
  pthread_join(th, NULL);
  close(fd[0]);
  ck_assert_msg(g_signalled, "the signal did not arrive");
  ck_assert_msg(st == MOCAP_OK, "%s", e.msg);
  ck_assert(n.gyro_density == 1e-4 && n.acc_density == 2e-3);
}
END_TEST

START_TEST(d10_bvh_claimed_frames) {
  const char *bvh =
      "HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 3 Xrotation Yrotation Zrotation\nEnd Site\n{\nOFFSET 0 0 1\n}\n}\n"
      "MOTION\nFrames: 100000000\nFrame Time: 0.01\n0 0 0\n0 0 0\n";
  mocap_bvh *b = NULL;
  mocap_error e;
  ck_assert_int_eq(mocap_bvh_parse(bvh, "d10.bvh", &b, &e), MOCAP_E_PARSE);
  ck_assert_msg(strstr(e.msg, "Frames: 100000000 frames of 3 channels claimed, but the rest of the file holds at most"),
                "%s", e.msg);
}
END_TEST

START_TEST(d11_long_cells_and_lines) {
  /* A cell of a million zeros after the point, then a one: 1e-1000001 is 0. */
  size_t nz = 1000000;
  char *text = malloc(nz + 64);
  ck_assert_ptr_nonnull(text);
  strcpy(text, "a\tb\n0.");
  memset(text + 6, '0', nz);
  strcpy(text + 6 + nz, "1\t2\n");
  ck_assert_int_eq(tu_write_file(path_in("d11.tsv"), text), 0);
  free(text);
  mocap_table *t = NULL;
  mocap_error e;
  ck_assert_msg(mocap_table_read(path_in("d11.tsv"), &t, &e) == MOCAP_OK, "%s", e.msg);
  ck_assert_double_eq(t->data[0], 0.0);
  ck_assert_double_eq(t->data[1], 2.0);
  mocap_table_destroy(&t);
  /* A line over 64 MiB is refused, without reading the rest. */
  FILE *f = fopen(path_in("long.tsv"), "w");
  ck_assert_ptr_nonnull(f);
  fputs("a\n", f);
  static char chunk[1 << 20];
  memset(chunk, '1', sizeof chunk);
  for (int i = 0; i < 65; ++i) ck_assert_uint_eq(fwrite(chunk, 1, sizeof chunk, f), sizeof chunk);
  fclose(f);
  ck_assert_int_eq(mocap_table_read(path_in("long.tsv"), &t, &e), MOCAP_E_PARSE);
  ck_assert_msg(strstr(e.msg, "long.tsv:2: line longer than 64 MiB"), "%s", e.msg);
}
END_TEST

/* The two-segment body of the import tests and a mapping of AAAA, BBBB. */
static void import_setup(mocap_body **b, mocap_import_mapping **m) {
  mocap_error e;
  ck_assert_msg(mocap_body_parse(tu_two_body_json, "two.json", b, &e) == MOCAP_OK, "%s", e.msg);
  ck_assert_int_eq(tu_write_file(path_in("map.tsv"), "AAAA\tpelvis_imu\nBBBB\tfemur_r\n"), 0);
  ck_assert_msg(mocap_import_mapping_load(path_in("map.tsv"), m, &e) == MOCAP_OK, "%s", e.msg);
}

static const char MTM_HEAD[] = "// Update Rate: 100.0Hz\nPacketCounter,Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z\n";

START_TEST(d4_counters) {
  mocap_body *b = NULL;
  mocap_import_mapping *m = NULL;
  import_setup(&b, &m);
  char text[512];
  snprintf(text, sizeof text, "%s9000000000000000000,0,0,9.8,0,0,0\n9000000000000000001,0,0,9.8,0,0,0\n", MTM_HEAD);
  ck_assert_int_eq(tu_write_file(path_in("t_AAAA.txt"), text), 0);
  snprintf(text, sizeof text, "%s0,0,0,9.8,0,0,0\n1,0,0,9.8,0,0,0\n", MTM_HEAD);
  ck_assert_int_eq(tu_write_file(path_in("t_BBBB.txt"), text), 0);
  const char *paths[2] = {path_in("t_AAAA.txt"), path_in("t_BBBB.txt")};
  mocap_import_result *res = NULL;
  mocap_error e;
  time_t t0 = time(NULL);
  ck_assert_int_eq(mocap_import_run(paths, NULL, 2, m, b, NULL, &res, &e), MOCAP_E_PARSE);
  ck_assert_msg(strstr(e.msg, "t_AAAA.txt:3: column 'PacketCounter': expected a whole number from 0 to 2^62"), "%s",
                e.msg);
  /* Below the limit, far from the 16-bit file: placed by one modulo (the
   * old loop over the wraps ran for ever). */
  snprintf(text, sizeof text, "%s4000000000000000000,0,0,9.8,0,0,0\n4000000000000000001,0,0,9.8,0,0,0\n", MTM_HEAD);
  ck_assert_int_eq(tu_write_file(path_in("t_AAAA.txt"), text), 0);
  ck_assert_msg(mocap_import_run(paths, NULL, 2, m, b, NULL, &res, &e) == MOCAP_OK, "%s", e.msg);
  ck_assert_uint_eq(res->rec->n_samples, 2);
  ck_assert(time(NULL) - t0 < 10);
  mocap_import_result_destroy(&res);
  mocap_import_mapping_destroy(&m);
  mocap_body_destroy(&b);
}
END_TEST

START_TEST(d3_rate_survives_the_sidecars) {
  static const char *const steps[4] = {"10001", "10003", "10007", "10000.5"};
  mocap_body *b = NULL;
  mocap_import_mapping *m = NULL;
  import_setup(&b, &m);
  for (int i = 0; i < 4; ++i) {
    char text[512];
    snprintf(text, sizeof text,
             "DeviceTag:,BBBB\n\nPacketCounter,SampleTimeFine,Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z\n1,0,0,0,9.8,0,0,0\n2,%s,0,0,"
             "9.8,0,0,0\n",
             steps[i]);
    ck_assert_int_eq(tu_write_file(path_in("dot_BBBB.csv"), text), 0);
    const char *paths[1] = {path_in("dot_BBBB.csv")};
    mocap_import_options o = mocap_import_options_default();
    o.allow_missing = 1;
    mocap_import_result *res = NULL;
    mocap_recording *r = NULL;
    mocap_error e;
    ck_assert_msg(mocap_import_run(paths, NULL, 1, m, b, &o, &res, &e) == MOCAP_OK, "%s", e.msg);
    ck_assert_int_eq(mocap_recording_write(res->rec, g_dir, "sub-1_task-d3_tracksys-imu", &e), MOCAP_OK);
    ck_assert_msg(mocap_recording_load(path_in("sub-1_task-d3_tracksys-imu_motion.tsv"), NULL, &r, &e) == MOCAP_OK,
                  "step %s: %s", steps[i], e.msg);
    ck_assert_int_eq(memcmp(&r->rate_hz, &res->rec->rate_hz, sizeof r->rate_hz), 0);
    mocap_recording_destroy(&r);
    mocap_import_result_destroy(&res);
  }
  /* --rate must agree with the files, and be plausible. */
  const char *paths[1] = {path_in("dot_BBBB.csv")};
  mocap_import_options o = mocap_import_options_default();
  o.allow_missing = 1;
  o.rate_hz = 60;
  mocap_import_result *res = NULL;
  mocap_error e;
  ck_assert_int_eq(mocap_import_run(paths, NULL, 1, m, b, &o, &res, &e), MOCAP_E_PARSE);
  ck_assert_msg(strstr(e.msg, "differs from the 60 Hz asked for"), "%s", e.msg);
  o.rate_hz = 1e308;
  ck_assert_int_eq(mocap_import_run(paths, NULL, 1, m, b, &o, &res, &e), MOCAP_E_INVALID);
  ck_assert_msg(strstr(e.msg, "rate_hz 1e+308 is implausible (at most 100000 Hz)"), "%s", e.msg);
  mocap_import_mapping_destroy(&m);
  mocap_body_destroy(&b);
}
END_TEST

START_TEST(names_the_writers_keep) {
  mocap_table *t = NULL;
  mocap_error e;
  ck_assert_int_eq(tu_write_file(path_in("cr.tsv"), "a\rb\tc\n1\t2\n"), 0);
  ck_assert_int_eq(mocap_table_read(path_in("cr.tsv"), &t, &e), MOCAP_E_PARSE);
  ck_assert_msg(strstr(e.msg, "column 1: carriage return inside the name"), "%s", e.msg);
  ck_assert_int_eq(tu_write_file(path_in("bom.tsv"), "\xEF\xBB\xBF\xEF\xBB\xBFtime\n1\n"), 0);
  ck_assert_int_eq(mocap_table_read(path_in("bom.tsv"), &t, &e), MOCAP_E_PARSE);
  ck_assert_msg(strstr(e.msg, "byte-order mark inside the name"), "%s", e.msg);
  /* A tracked point with a control character inside. */
  ck_assert_int_eq(tu_write_file(path_in("x_channels.tsv"),
                                 "name\tcomponent\ttype\ttracked_point\tunits\nax\tx\tACCEL\ti\x01mu\tg\n"),
                   0);
  ck_assert_int_eq(tu_write_file(path_in("x_motion.json"), "{\"SamplingFrequency\": 100}"), 0);
  ck_assert_int_eq(tu_write_file(path_in("x_motion.tsv"), "1\n"), 0);
  mocap_channels *ch = NULL;
  ck_assert_int_eq(mocap_channels_load(path_in("x_motion.tsv"), &ch, &e), MOCAP_E_PARSE);
  ck_assert_msg(strstr(e.msg, "x_channels.tsv:2: tracked_point: control character 0x01"), "%s", e.msg);
}
END_TEST

int main(void) {
  Suite *s = suite_create("hardening");
  TCase *tc = tcase_create("hardening");
  tcase_add_checked_fixture(tc, setup, teardown);
  tcase_set_timeout(tc, 120);
  tcase_add_test(tc, d5_axis_without_overflow);
  tcase_add_test(tc, implausible_body_values);
  tcase_add_test(tc, sensor_limit);
  tcase_add_test(tc, d9_noise_folder);
  tcase_add_test(tc, d9_pipe_read_interrupted);
  tcase_add_test(tc, d10_bvh_claimed_frames);
  tcase_add_test(tc, d11_long_cells_and_lines);
  tcase_add_test(tc, d4_counters);
  tcase_add_test(tc, d3_rate_survives_the_sidecars);
  tcase_add_test(tc, names_the_writers_keep);
  suite_add_tcase(s, tc);
  return tu_run_suite(s);
}
