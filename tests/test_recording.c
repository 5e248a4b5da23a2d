/* test_recording.c: Motion-BIDS recordings: write/load round trip, unit
 * conversion, magnetometer normalisation, sidecar names, one test per kind of
 * bad input (with its message), body order and ignored points, and the real
 * Vicon reference through mocap_channels_load. */
#define _POSIX_C_SOURCE 200809L
#include <dirent.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "mocap/body.h"
#include "mocap/recording.h"
#include "test_util.h"

/* Relative tolerance of a unit conversion (one or two roundings). */
#define CONV_TOL 1e-15

static const char *CH_HDR = "name\tcomponent\ttype\ttracked_point\tunits\n";
static const char *JSON_100 = "{\"SamplingFrequency\": 100, \"TaskName\": \"walk\"}\n";

/* Channel rows "<tp>_<TAG>_<axis> axis TYPE tp units" for one triple. */
static void add_triple(char *buf, size_t cap, const char *tp, const char *type, const char *units) {
  static const char *ax[3] = {"x", "y", "z"};
  for (int a = 0; a < 3; ++a) {
    size_t n = strlen(buf);
    snprintf(buf + n, cap - n, "%s_%s_%s\t%s\t%s\t%s\t%s\n", tp, type, ax[a], ax[a], type, tp, units);
  }
}

/* Writes <dir>/<stem>_{channels.tsv,motion.json,motion.tsv}; a NULL text
 * leaves that file out. Returns the malloc'd motion.tsv path. */
static char *make_rec(const char *dir, const char *stem, const char *channels, const char *json,
                      const char *motion) {
  char name[512];
  snprintf(name, sizeof name, "%s_channels.tsv", stem);
  char *p = tu_path(dir, name);
  if (channels) ck_assert_int_eq(tu_write_file(p, channels), 0);
  free(p);
  snprintf(name, sizeof name, "%s_motion.json", stem);
  p = tu_path(dir, name);
  if (json) ck_assert_int_eq(tu_write_file(p, json), 0);
  free(p);
  snprintf(name, sizeof name, "%s_motion.tsv", stem);
  p = tu_path(dir, name);
  if (motion) ck_assert_int_eq(tu_write_file(p, motion), 0);
  return p;
}

static void rm_dir(char *dir) {
  char cmd[4200];
  snprintf(cmd, sizeof cmd, "rm -rf -- '%s'", dir);
  ck_assert_int_eq(tu_run(cmd, NULL), 0);
  free(dir);
}

/* A one-sensor channels.tsv (ACCEL, GYRO in SI) and its header. */
static void one_sensor_channels(char *buf, size_t cap) {
  snprintf(buf, cap, "%s", CH_HDR);
  add_triple(buf, cap, "imu", "ACCEL", "m/s^2");
  add_triple(buf, cap, "imu", "GYRO", "rad/s");
}

/* Loads and expects failure whose message contains every want[] string. */
static void expect_load_error(const char *motion, const mocap_body *body, const char *want1,
                              const char *want2) {
  mocap_recording *rec = NULL;
  mocap_error err = {0};
  int st = mocap_recording_load(motion, body, &rec, &err);
  ck_assert_int_lt(st, 0);
  ck_assert_ptr_null(rec);
  ck_assert_int_eq(err.status, st);
  ck_assert_msg(strstr(err.msg, want1) != NULL, "message '%s' lacks '%s'", err.msg, want1);
  if (want2) ck_assert_msg(strstr(err.msg, want2) != NULL, "message '%s' lacks '%s'", err.msg, want2);
  ck_assert_ptr_null(strchr(err.msg, '\n'));
}

static double urand(uint64_t *x) {
  *x ^= *x << 13, *x ^= *x >> 7, *x ^= *x << 17;
  return (double)(*x >> 11) / 9007199254740992.0;
}

START_TEST(test_round_trip_bit_exact) {
  const char *names[3] = {"pelvis_imu", "r_foot_imu", "l_foot_imu"};
  mocap_recording *rec = NULL;
  ck_assert_int_eq(mocap_recording_create(3, 57, 100.0, names, 1, &rec), MOCAP_OK);
  uint64_t x = 12345;
  for (size_t s = 0; s < 3; ++s)
    for (size_t k = 0; k < 57; ++k) {
      double *a = MOCAP_REC_ACC(rec, s, k), *g = MOCAP_REC_GYR(rec, s, k), *m = MOCAP_REC_MAG(rec, s, k);
      for (int i = 0; i < 3; ++i) {
        a[i] = 40.0 * (urand(&x) - 0.5);
        g[i] = 1e-3 * (urand(&x) - 0.5) / 3.0;
        m[i] = urand(&x) - 0.5;
      }
      double n = sqrt(m[0] * m[0] + m[1] * m[1] + m[2] * m[2]);
      for (int i = 0; i < 3; ++i) m[i] /= n;
    }
  char *dir = tu_mkdtemp();
  mocap_error err = {0};
  ck_assert_int_eq(mocap_recording_write(rec, dir, "sub-01_task-walk_run-1", &err), MOCAP_OK);
  char *motion = tu_path(dir, "sub-01_task-walk_run-1_motion.tsv");
  mocap_recording *back = NULL;
  ck_assert_msg(mocap_recording_load(motion, NULL, &back, &err) == MOCAP_OK, "%s", err.msg);
  ck_assert_double_eq(back->rate_hz, 100.0);
  ck_assert_int_eq(back->n_samples, 57);
  ck_assert_int_eq(back->n_sensors, 3);
  ck_assert_int_eq(back->n_ignored, 0);
  ck_assert_str_eq(back->path, motion);
  for (int s = 0; s < 3; ++s) ck_assert_str_eq(back->sensor_names[s], names[s]);
  size_t n = 3 * 57 * 3 * sizeof(double);
  ck_assert(memcmp(back->acc, rec->acc, n) == 0);
  ck_assert(memcmp(back->gyr, rec->gyr, n) == 0);
  ck_assert_ptr_nonnull(back->mag);
  ck_assert(memcmp(back->mag, rec->mag, n) == 0);

  /* The sidecars: channel names, units and the BIDS JSON fields. */
  char *chp = tu_path(dir, "sub-01_task-walk_run-1_channels.tsv");
  char *ch = tu_read_file(chp);
  ck_assert_ptr_nonnull(ch);
  ck_assert(strncmp(ch, "name\tcomponent\ttype\ttracked_point\tunits\tsampling_frequency\n", 58) == 0);
  ck_assert_ptr_nonnull(strstr(ch, "\nr_foot_imu_ACC_y\ty\tACCEL\tr_foot_imu\tm/s^2\t100\n"));
  ck_assert_ptr_nonnull(strstr(ch, "\nr_foot_imu_GYR_z\tz\tGYRO\tr_foot_imu\trad/s\t100\n"));
  ck_assert_ptr_nonnull(strstr(ch, "\nl_foot_imu_MAG_x\tx\tMAGN\tl_foot_imu\tarbitrary\t100\n"));
  char *jp = tu_path(dir, "sub-01_task-walk_run-1_motion.json");
  char *js = tu_read_file(jp);
  ck_assert_ptr_nonnull(js);
  ck_assert_ptr_nonnull(strstr(js, "\"TaskName\":\t\"walk\""));
  ck_assert_ptr_nonnull(strstr(js, "\"TrackingSystemName\":\t\"libmocap\""));
  ck_assert_ptr_nonnull(strstr(js, "\"MotionChannelCount\":\t27"));
  ck_assert_ptr_nonnull(strstr(js, "\"ACCELChannelCount\":\t9"));
  ck_assert_ptr_nonnull(strstr(js, "\"MAGNChannelCount\":\t9"));
  ck_assert_ptr_nonnull(strstr(js, "\"RecordingDuration\":\t0.57"));

  /* Only the three files, no temporaries. */
  DIR *d = opendir(dir);
  int entries = 0;
  struct dirent *e;
  while ((e = readdir(d)) != NULL)
    if (e->d_name[0] != '.') {
      ++entries;
      ck_assert_ptr_null(strstr(e->d_name, ".tmp"));
    }
  closedir(d);
  ck_assert_int_eq(entries, 3);

  /* A stem without task-<x>; also given with its _motion suffix; no mag. */
  free(rec->mag);
  rec->mag = NULL;
  ck_assert_int_eq(mocap_recording_write(rec, dir, "plain_motion", &err), MOCAP_OK);
  char *jp2 = tu_path(dir, "plain_motion.json");
  char *js2 = tu_read_file(jp2);
  ck_assert_ptr_nonnull(js2);
  ck_assert_ptr_nonnull(strstr(js2, "\"TaskName\":\t\"unknown\""));
  ck_assert_ptr_nonnull(strstr(js2, "\"MAGNChannelCount\":\t0"));
  char *m2 = tu_path(dir, "plain_motion.tsv");
  mocap_recording *b2 = NULL;
  ck_assert_int_eq(mocap_recording_load(m2, NULL, &b2, &err), MOCAP_OK);
  ck_assert_ptr_null(b2->mag);
  ck_assert(memcmp(b2->gyr, rec->gyr, n) == 0);
  mocap_recording_destroy(&b2);

  /* Non-finite data is refused before any file is written. */
  MOCAP_REC_GYR(rec, 1, 5)[2] = NAN;
  ck_assert_int_eq(mocap_recording_write(rec, dir, "bad", &err), MOCAP_E_INVALID);
  ck_assert_ptr_nonnull(strstr(err.msg, "sensor 'r_foot_imu' sample 5: GYRO is not finite"));
  char *m3 = tu_path(dir, "bad_motion.tsv");
  ck_assert(!tu_exists(m3));

  free(m3);
  free(m2);
  free(js2);
  free(jp2);
  free(js);
  free(jp);
  free(ch);
  free(chp);
  mocap_recording_destroy(&back);
  mocap_recording_destroy(&rec);
  ck_assert_ptr_null(rec);
  mocap_recording_destroy(&rec);
  free(motion);
  rm_dir(dir);
}
END_TEST

START_TEST(test_units_converted) {
  char ch[4096];
  snprintf(ch, sizeof ch, "%s", CH_HDR);
  add_triple(ch, sizeof ch, "a", "ACCEL", "g");
  add_triple(ch, sizeof ch, "a", "GYRO", "deg/s");
  add_triple(ch, sizeof ch, "b", "ACCEL", "m/s2");
  add_triple(ch, sizeof ch, "b", "GYRO", "\xC2\xB0/s");
  add_triple(ch, sizeof ch, "c", "ACCEL", "m/s/s");
  add_triple(ch, sizeof ch, "c", "GYRO", "dps");
  char row[1024] = "";
  for (int c = 0; c < 18; ++c) {
    size_t n = strlen(row);
    snprintf(row + n, sizeof row - n, "%d%c", c + 1, c < 17 ? '\t' : '\n');
  }
  char *dir = tu_mkdtemp();
  char *motion = make_rec(dir, "u", ch, JSON_100, row);
  mocap_recording *rec = NULL;
  mocap_error err = {0};
  ck_assert_msg(mocap_recording_load(motion, NULL, &rec, &err) == MOCAP_OK, "%s", err.msg);
  ck_assert_int_eq(rec->n_sensors, 3);
  ck_assert_int_eq(rec->n_samples, 1);
  ck_assert_ptr_null(rec->mag);
  const double d2r = acos(-1.0) / 180.0;
  for (int s = 0; s < 3; ++s)
    for (int a = 0; a < 3; ++a) {
      double acc_file = 6 * s + a + 1, gyr_file = 6 * s + a + 4;
      double acc_want = s == 0 ? acc_file * MOCAP_G0 : acc_file;
      ck_assert_double_eq_tol(MOCAP_REC_ACC(rec, s, 0)[a], acc_want, CONV_TOL * acc_want);
      ck_assert_double_eq_tol(MOCAP_REC_GYR(rec, s, 0)[a], gyr_file * d2r, CONV_TOL * gyr_file);
    }
  mocap_recording_destroy(&rec);
  free(motion);
  rm_dir(dir);
}
END_TEST

START_TEST(test_mag_normalised) {
  char ch[4096];
  one_sensor_channels(ch, sizeof ch);
  add_triple(ch, sizeof ch, "imu", "MAGN", "uT");
  char *dir = tu_mkdtemp();
  char *motion = make_rec(dir, "m", ch, JSON_100,
                          "0\t0\t9.81\t0\t0\t0\t30\t0\t40\n0\t0\t9.81\t0\t0\t0\t0\t-2\t0\r\n");
  mocap_recording *rec = NULL;
  mocap_error err = {0};
  ck_assert_msg(mocap_recording_load(motion, NULL, &rec, &err) == MOCAP_OK, "%s", err.msg);
  ck_assert_ptr_nonnull(rec->mag);
  const double *m0 = MOCAP_REC_MAG(rec, 0, 0), *m1 = MOCAP_REC_MAG(rec, 0, 1);
  ck_assert_double_eq_tol(m0[0], 0.6, 1e-15);
  ck_assert_double_eq_tol(m0[1], 0.0, 1e-15);
  ck_assert_double_eq_tol(m0[2], 0.8, 1e-15);
  ck_assert_double_eq_tol(m1[1], -1.0, 1e-15);
  ck_assert_double_eq(MOCAP_REC_ACC(rec, 0, 1)[2], 9.81);
  mocap_recording_destroy(&rec);
  free(motion);
  /* A zero magnetometer vector is an error at its line. */
  motion = make_rec(dir, "z", ch, JSON_100,
                    "0\t0\t9.81\t0\t0\t0\t30\t0\t40\n0\t0\t9.81\t0\t0\t0\t30\t0\t40\n"
                    "0\t0\t9.81\t0\t0\t0\t0\t0\t0\n");
  expect_load_error(motion, NULL, "z_motion.tsv:3: sensor 'imu': MAGN is a zero vector", NULL);
  free(motion);
  rm_dir(dir);
}
END_TEST

START_TEST(test_sidecars) {
  char ch[256], js[256];
  mocap_error err = {0};
  ck_assert_int_eq(mocap_recording_sidecars("d/sub-1_task-x_motion.tsv", ch, js, sizeof ch, &err),
                   MOCAP_OK);
  ck_assert_str_eq(ch, "d/sub-1_task-x_channels.tsv");
  ck_assert_str_eq(js, "d/sub-1_task-x_motion.json");
  ck_assert_int_eq(mocap_recording_sidecars("d/run.tsv", ch, js, sizeof ch, &err), MOCAP_E_INVALID);
  ck_assert_str_eq(err.msg, "d/run.tsv: name must end in _motion.tsv (Motion-BIDS)");
  ck_assert_int_eq(mocap_recording_sidecars("x_motion.tsv.bak", ch, js, sizeof ch, &err),
                   MOCAP_E_INVALID);
  ck_assert_int_eq(mocap_recording_sidecars("long_motion.tsv", ch, js, 8, &err), MOCAP_E_INVALID);
  ck_assert_ptr_nonnull(strstr(err.msg, "too long"));
}
END_TEST

START_TEST(test_bad_name) {
  mocap_recording *rec = NULL;
  mocap_error err = {0};
  ck_assert_int_eq(mocap_recording_load("/tmp/walk.tsv", NULL, &rec, &err), MOCAP_E_INVALID);
  ck_assert_ptr_null(rec);
  ck_assert_str_eq(err.msg, "/tmp/walk.tsv: name must end in _motion.tsv (Motion-BIDS)");
}
END_TEST

/* Bad rows of a one-sensor recording (6 columns, 100 Hz): each case is a
 * motion.tsv body and the error it must give, naming file, line and field. */
static const struct {
  const char *stem, *rows, *want1, *want2;
} BAD_ROWS[] = {
    /* The writer was cut off mid-row: no newline at the end, fewer columns. */
    {"t", "1\t2\t3\t4\t5\t6\n1\t2\t3\t4\t5\t6\n1\t2\t3\t4.",
     "t_motion.tsv:3: 4 columns, expected 6 (channels.tsv lists 6)", "last line truncated"},
    {"r", "1\t2\t3\t4\t5\t6\n1\t2\t3\t4\t5\t6\n1\t2\t3\t4\t5\t6\t7\n1\t2\t3\t4\t5\t6\n",
     "r_motion.tsv:3: 7 columns, expected 6 (channels.tsv lists 6)", NULL},
    {"n", "1\t2\t3\t4\t5\t6\n1\t2\t3\t4\tabc\t6\n", "n_motion.tsv:2: column 5 (imu_GYRO_y): not a number 'abc'",
     NULL},
    {"e", "1\t2\t3\t4\t5\t6\n1\t\t3\t4\t5\t6\n", "e_motion.tsv:2: column 2 (imu_ACCEL_y): empty cell", NULL},
    {"nan", "1\t2\t3\t4\t5\t6\n1\t2\t3\t4\t5\tNaN\n", "nan_motion.tsv:2: column 6 (imu_GYRO_z): NaN", NULL},
    {"i", "1\t2\t-inf\t4\t5\t6\n", "i_motion.tsv:1: column 3 (imu_ACCEL_z): infinite", NULL},
    {"a", "1\tn/a\t3\t4\t5\t6\n", "a_motion.tsv:1: column 2 (imu_ACCEL_y): missing value 'n/a'", NULL},
    {"empty", "", "empty_motion.tsv: empty file, no samples", NULL},
};

START_TEST(test_bad_rows) {
  char ch[4096];
  one_sensor_channels(ch, sizeof ch);
  char *dir = tu_mkdtemp();
  char *motion = make_rec(dir, BAD_ROWS[_i].stem, ch, JSON_100, BAD_ROWS[_i].rows);
  expect_load_error(motion, NULL, BAD_ROWS[_i].want1, BAD_ROWS[_i].want2);
  free(motion);
  rm_dir(dir);
}
END_TEST

START_TEST(test_channel_count_mismatch) {
  char ch[4096];
  one_sensor_channels(ch, sizeof ch);
  add_triple(ch, sizeof ch, "imu", "MAGN", "n/a");
  char *dir = tu_mkdtemp();
  char *motion = make_rec(dir, "c", ch, JSON_100, "1\t2\t3\t4\t5\t6\n");
  expect_load_error(motion, NULL, "c_channels.tsv: 9 channels but ", "c_motion.tsv has 6 columns");
  free(motion);
  rm_dir(dir);
}
END_TEST

START_TEST(test_unknown_unit) {
  char ch[4096];
  snprintf(ch, sizeof ch, "%s", CH_HDR);
  add_triple(ch, sizeof ch, "imu", "GYRO", "rad/s");
  strcat(ch, "imu_a_x\tx\tACCEL\timu\tfurlong\n");
  char *dir = tu_mkdtemp();
  char *motion = make_rec(dir, "u", ch, JSON_100, "1\t2\t3\t4\n");
  expect_load_error(motion, NULL,
                    "u_channels.tsv:5: unknown unit 'furlong' for ACCEL (expected m/s^2 or g)", NULL);
  free(motion);
  snprintf(ch, sizeof ch, "%s", CH_HDR);
  add_triple(ch, sizeof ch, "imu", "ACCEL", "g");
  strcat(ch, "imu_g_x\tx\tGYRO\timu\trpm\n");
  motion = make_rec(dir, "v", ch, JSON_100, "1\t2\t3\t4\n");
  expect_load_error(motion, NULL, "v_channels.tsv:5: unknown unit 'rpm' for GYRO", NULL);
  free(motion);
  rm_dir(dir);
}
END_TEST

START_TEST(test_bad_channels_tsv) {
  char *dir = tu_mkdtemp();
  /* Missing file. */
  char *motion = make_rec(dir, "m", NULL, JSON_100, "1\t2\t3\t4\t5\t6\n");
  expect_load_error(motion, NULL, "m_channels.tsv: missing", NULL);
  free(motion);
  /* Missing required column. */
  motion = make_rec(dir, "c", "name\tcomponent\ttype\tunits\na\tx\tACCEL\tg\n", JSON_100, "1\n");
  expect_load_error(motion, NULL, "c_channels.tsv: missing column 'tracked_point'", NULL);
  free(motion);
  /* A row with the wrong number of fields. */
  motion = make_rec(dir, "f",
                    "name\tcomponent\ttype\ttracked_point\tunits\tsampling_frequency\n"
                    "a\tx\tACCEL\timu\tg\t100\nb\ty\tACCEL\timu\n",
                    JSON_100, "1\t2\n");
  expect_load_error(motion, NULL, "f_channels.tsv:3: 4 fields, expected 6", NULL);
  free(motion);
  /* A duplicate channel (same tracked point, type and component). */
  char ch[4096];
  one_sensor_channels(ch, sizeof ch);
  strcat(ch, "imu_extra\tY\tACCEL\timu\tm/s^2\n");
  motion = make_rec(dir, "d", ch, JSON_100, "1\t2\t3\t4\t5\t6\t7\n");
  expect_load_error(motion, NULL, "d_channels.tsv:8: duplicate channel", "ACCEL y of 'imu'");
  free(motion);
  /* An incomplete triple. */
  one_sensor_channels(ch, sizeof ch);
  strcat(ch, "imu_MAGN_x\tx\tMAGN\timu\tuT\nimu_MAGN_z\tz\tMAGN\timu\tuT\n");
  motion = make_rec(dir, "p", ch, JSON_100, "1\t2\t3\t4\t5\t6\t7\t8\n");
  expect_load_error(motion, NULL, "p_channels.tsv: sensor 'imu': MAGN has x, z but no y", NULL);
  free(motion);
  rm_dir(dir);
}
END_TEST

START_TEST(test_bad_json) {
  char ch[4096];
  one_sensor_channels(ch, sizeof ch);
  char *dir = tu_mkdtemp();
  char *motion = make_rec(dir, "m", ch, NULL, "1\t2\t3\t4\t5\t6\n");
  expect_load_error(motion, NULL, "m_motion.json: missing", NULL);
  free(motion);
  motion = make_rec(dir, "s", ch, "{\"TaskName\": \"walk\"}", "1\t2\t3\t4\t5\t6\n");
  expect_load_error(motion, NULL, "s_motion.json: SamplingFrequency: missing", NULL);
  free(motion);
  motion = make_rec(dir, "z", ch, "{\"SamplingFrequency\": 0}", "1\t2\t3\t4\t5\t6\n");
  expect_load_error(motion, NULL, "z_motion.json: SamplingFrequency: not a positive number", NULL);
  free(motion);
  motion = make_rec(dir, "t", ch, "{\"SamplingFrequency\": \"100\"}", "1\t2\t3\t4\t5\t6\n");
  expect_load_error(motion, NULL, "t_motion.json: SamplingFrequency: not a positive number", NULL);
  free(motion);
  motion = make_rec(dir, "j", ch, "{\n\"SamplingFrequency\": 100,\n,}", "1\t2\t3\t4\t5\t6\n");
  expect_load_error(motion, NULL, "j_motion.json:3: not valid JSON", NULL);
  free(motion);
  rm_dir(dir);
}
END_TEST

/* Two sensors on a two-segment leg. */
static const char *BODY_JSON =
    "{\"name\": \"lower_body\","
    " \"segments\": [{\"name\": \"r_upper_leg\"}, {\"name\": \"r_lower_leg\"}],"
    " \"joints\": [{\"name\": \"r_knee\", \"parent\": \"r_upper_leg\", \"child\": \"r_lower_leg\","
    "   \"parent_offset\": [0, 0, -0.45], \"child_offset\": [0, 0, 0], \"type\": \"hinge\","
    "   \"axis\": [0, 1, 0]}],"
    " \"sensors\": [{\"name\": \"r_lower_leg_imu\", \"segment\": \"r_lower_leg\","
    "   \"offset\": [0.03, 0, -0.2], \"orientation\": [1, 0, 0, 0]},"
    "  {\"name\": \"r_upper_leg_imu\", \"segment\": \"r_upper_leg\","
    "   \"offset\": [0.05, 0, -0.2], \"orientation\": [1, 0, 0, 0]}]}";

static mocap_body *make_body(void) {
  mocap_body *b = NULL;
  mocap_error err = {0};
  ck_assert_msg(mocap_body_parse(BODY_JSON, "test body", &b, &err) == MOCAP_OK, "%s", err.msg);
  return b;
}

START_TEST(test_body_order_and_ignored) {
  mocap_body *body = make_body();
  char ch[4096];
  snprintf(ch, sizeof ch, "%s", CH_HDR);
  /* File order differs from body order; an extra chest sensor and a
   * LATENCY channel without a tracked point. */
  strcat(ch, "time\tn/a\tLATENCY\tn/a\ts\n");
  add_triple(ch, sizeof ch, "chest_imu", "ACCEL", "m/s^2");
  add_triple(ch, sizeof ch, "chest_imu", "GYRO", "rad/s");
  add_triple(ch, sizeof ch, "r_upper_leg_imu", "ACCEL", "m/s^2");
  add_triple(ch, sizeof ch, "r_upper_leg_imu", "GYRO", "rad/s");
  add_triple(ch, sizeof ch, "r_lower_leg_imu", "ACCEL", "m/s^2");
  add_triple(ch, sizeof ch, "r_lower_leg_imu", "GYRO", "rad/s");
  char rows[4096] = "";
  for (int k = 0; k < 2; ++k)
    for (int c = 0; c < 19; ++c) {
      size_t n = strlen(rows);
      snprintf(rows + n, sizeof rows - n, "%d%c", 100 * k + c, c < 18 ? '\t' : '\n');
    }
  char *dir = tu_mkdtemp();
  char *motion = make_rec(dir, "b", ch, JSON_100, rows);
  mocap_recording *rec = NULL;
  mocap_error err = {0};
  ck_assert_msg(mocap_recording_load(motion, body, &rec, &err) == MOCAP_OK, "%s", err.msg);
  ck_assert_int_eq(rec->n_sensors, 2);
  ck_assert_str_eq(rec->sensor_names[0], "r_lower_leg_imu");
  ck_assert_str_eq(rec->sensor_names[1], "r_upper_leg_imu");
  /* r_lower_leg_imu's ACCEL is columns 14..16 (1-based), value 100k + 13.. */
  ck_assert_double_eq(MOCAP_REC_ACC(rec, 0, 1)[0], 113.0);
  ck_assert_double_eq(MOCAP_REC_GYR(rec, 0, 0)[2], 18.0);
  ck_assert_double_eq(MOCAP_REC_ACC(rec, 1, 0)[1], 8.0);
  ck_assert_int_eq(rec->n_ignored, 1);
  ck_assert_str_eq(rec->ignored[0], "chest_imu");
  mocap_recording_destroy(&rec);
  /* Without a body every point with ACCEL and GYRO, in file order. */
  ck_assert_int_eq(mocap_recording_load(motion, NULL, &rec, &err), MOCAP_OK);
  ck_assert_int_eq(rec->n_sensors, 3);
  ck_assert_str_eq(rec->sensor_names[0], "chest_imu");
  ck_assert_str_eq(rec->sensor_names[2], "r_lower_leg_imu");
  ck_assert_int_eq(rec->n_ignored, 0);
  mocap_recording_destroy(&rec);
  free(motion);
  rm_dir(dir);
  mocap_body_destroy(&body);
}
END_TEST

START_TEST(test_body_sensor_missing) {
  mocap_body *body = make_body();
  char ch[4096];
  snprintf(ch, sizeof ch, "%s", CH_HDR);
  add_triple(ch, sizeof ch, "r_lower_leg_imu", "ACCEL", "m/s^2");
  add_triple(ch, sizeof ch, "r_lower_leg_imu", "GYRO", "rad/s");
  char *dir = tu_mkdtemp();
  char *motion = make_rec(dir, "b", ch, JSON_100, "1\t2\t3\t4\t5\t6\n");
  expect_load_error(motion, body, "b_motion.tsv: sensor 'r_upper_leg_imu' of body 'lower_body' is not in the recording",
                    "tracked points: r_lower_leg_imu");
  free(motion);
  /* Present, but only its gyroscope. */
  add_triple(ch, sizeof ch, "r_upper_leg_imu", "GYRO", "rad/s");
  motion = make_rec(dir, "g", ch, JSON_100, "1\t2\t3\t4\t5\t6\t7\t8\t9\n");
  expect_load_error(motion, body,
                    "g_motion.tsv: sensor 'r_upper_leg_imu' of body 'lower_body' has no ACCEL channels",
                    NULL);
  free(motion);
  rm_dir(dir);
  mocap_body_destroy(&body);
}
END_TEST

START_TEST(test_channels_load_generic) {
  char *dir = tu_mkdtemp();
  const char *ch =
      "name\tcomponent\ttype\ttracked_point\tunits\n"
      "time\tn/a\tLATENCY\tn/a\ts\n"
      "p_w\tquat_w\tORNT\tpelvis\tn/a\n"
      "p_x\tx\tPOS\tpelvis\tmm\n";
  char *motion = make_rec(dir, "g", ch, "{\"SamplingFrequency\": 50.5}",
                          "0\t1\t10\n0.02\tn/a\tnan\n");
  mocap_channels *c = NULL;
  mocap_error err = {0};
  ck_assert_msg(mocap_channels_load(motion, &c, &err) == MOCAP_OK, "%s", err.msg);
  ck_assert_double_eq(c->rate_hz, 50.5);
  ck_assert_int_eq(c->n_samples, 2);
  ck_assert_int_eq(c->n_channels, 3);
  ck_assert_str_eq(c->units[2], "mm");
  ck_assert_double_eq(c->data[2], 10.0); /* no unit conversion */
  ck_assert(isnan(c->data[4]) && isnan(c->data[5]));
  ck_assert_int_eq(mocap_channels_find(c, "pelvis", "ORNT", "quat_w"), 1);
  ck_assert_int_eq(mocap_channels_find(c, "pelvis", "POS", "x"), 2);
  ck_assert_int_eq(mocap_channels_find(c, "pelvis", "POS", "y"), -1);
  mocap_channels_destroy(&c);
  ck_assert_ptr_null(c);
  mocap_channels_destroy(&c);
  /* mocap_recording_load of this file: no IMU. */
  expect_load_error(motion, NULL, "no tracked point has both ACCEL and GYRO channels", NULL);
  free(motion);
  rm_dir(dir);
}
END_TEST

START_TEST(test_vicon_reference) {
  const char *shared = tu_shared_dir();
  if (!shared) {
    tu_skip("test_vicon_reference: shared data not found");
    return;
  }
  char path[4096];
  snprintf(path, sizeof path,
           "%s/data/neura-sparse-s02-walk1/reference/sub-S02_task-walk_run-1_tracksys-omc_motion.tsv",
           shared);
  if (!tu_exists(path)) {
    tu_skip("test_vicon_reference: %s not found", path);
    return;
  }
  mocap_channels *c = NULL;
  mocap_error err = {0};
  ck_assert_msg(mocap_channels_load(path, &c, &err) == MOCAP_OK, "%s", err.msg);
  ck_assert_double_eq(c->rate_hz, 100.0);
  ck_assert_int_eq(c->n_channels, 56);
  ck_assert_int_eq(c->n_samples, 955);
  int t = mocap_channels_find(c, NULL, "LATENCY", NULL);
  ck_assert_int_eq(t, 0);
  ck_assert_double_eq_tol(c->data[0], 11.19, 1e-12);
  ck_assert_double_eq_tol(c->data[954 * 56], 20.73, 1e-9);
  int w = mocap_channels_find(c, "r_lower_leg", "ORNT", "quat_w");
  ck_assert_int_ge(w, 0);
  for (size_t k = 0; k < c->n_samples; k += 50) {
    const double *q = c->data + k * c->n_channels + w;
    double n = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    ck_assert_double_eq_tol(n, 1.0, 1e-6);
  }
  ck_assert_int_ge(mocap_channels_find(c, "r_knee", "POS", "z"), 0);
  mocap_channels_destroy(&c);
  /* It has no IMU channels, which the IMU reader says plainly. */
  mocap_recording *rec = NULL;
  ck_assert_int_lt(mocap_recording_load(path, NULL, &rec, &err), 0);
  ck_assert_ptr_nonnull(strstr(err.msg, "no tracked point has both ACCEL and GYRO"));
}
END_TEST

START_TEST(test_large_file_speed) {
  /* 60000 rows x 153 columns (10 min, 17 sensors x 9 channels, 100 Hz). */
  enum { NS = 17, NR = 60000, NC = NS * 9 };
  char *ch = malloc(NS * 9 * 128 + 256);
  ch[0] = '\0';
  strcat(ch, CH_HDR);
  for (int s = 0; s < NS; ++s) {
    char tp[32];
    snprintf(tp, sizeof tp, "imu%02d", s);
    add_triple(ch, NS * 9 * 128 + 256, tp, "ACCEL", "m/s^2");
    add_triple(ch, NS * 9 * 128 + 256, tp, "GYRO", "rad/s");
    add_triple(ch, NS * 9 * 128 + 256, tp, "MAGN", "arbitrary");
  }
  char *dir = tu_mkdtemp();
  char *motion = make_rec(dir, "big", ch, JSON_100, NULL);
  FILE *f = fopen(motion, "w");
  ck_assert_ptr_nonnull(f);
  char row[NC * 24];
  size_t len = 0;
  for (int c = 0; c < NC; ++c)
    len += (size_t)sprintf(row + len, "%.17g%c", 0.1 + c * 1.0000000000000002, c + 1 < NC ? '\t' : '\n');
  for (int r = 0; r < NR; ++r) fwrite(row, 1, len, f);
  ck_assert_int_eq(fclose(f), 0);
  struct timespec t0, t1;
  clock_gettime(CLOCK_MONOTONIC, &t0);
  mocap_recording *rec = NULL;
  mocap_error err = {0};
  ck_assert_msg(mocap_recording_load(motion, NULL, &rec, &err) == MOCAP_OK, "%s", err.msg);
  clock_gettime(CLOCK_MONOTONIC, &t1);
  double secs = (t1.tv_sec - t0.tv_sec) + 1e-9 * (t1.tv_nsec - t0.tv_nsec);
  printf("test_large_file_speed: %d x %d loaded in %.3f s\n", NR, NC, secs);
  ck_assert_int_eq(rec->n_samples, NR);
  ck_assert_int_eq(rec->n_sensors, NS);
  ck_assert_double_eq(MOCAP_REC_ACC(rec, NS - 1, NR - 1)[2], 0.1 + (NC - 7) * 1.0000000000000002);
  /* Generous: the budget is "well under a second" on an idle machine, and
   * sanitizer builds are several times slower. */
  ck_assert_msg(secs < 15.0, "took %.2f s", secs);
  mocap_recording_destroy(&rec);
  free(motion);
  free(ch);
  rm_dir(dir);
}
END_TEST

static Suite *recording_suite(void) {
  Suite *s = suite_create("recording");
  TCase *tc = tcase_create("recording");
  tcase_set_timeout(tc, 60);
  tcase_add_test(tc, test_round_trip_bit_exact);
  tcase_add_test(tc, test_units_converted);
  tcase_add_test(tc, test_mag_normalised);
  tcase_add_test(tc, test_sidecars);
  tcase_add_test(tc, test_bad_name);
  tcase_add_loop_test(tc, test_bad_rows, 0, (int)(sizeof BAD_ROWS / sizeof BAD_ROWS[0]));
  tcase_add_test(tc, test_channel_count_mismatch);
  tcase_add_test(tc, test_unknown_unit);
  tcase_add_test(tc, test_bad_channels_tsv);
  tcase_add_test(tc, test_bad_json);
  tcase_add_test(tc, test_body_order_and_ignored);
  tcase_add_test(tc, test_body_sensor_missing);
  tcase_add_test(tc, test_channels_load_generic);
  tcase_add_test(tc, test_large_file_speed);
  suite_add_tcase(s, tc);
  TCase *tr = tcase_create("real");
  tcase_set_tags(tr, TU_SHARED_TAG);
  tcase_set_timeout(tr, 60);
  tcase_add_test(tr, test_vicon_reference);
  suite_add_tcase(s, tr);
  return s;
}

int main(void) { return tu_run_suite(recording_suite()); }
