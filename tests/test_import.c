/* test_import.c: vendor import (import.h, `mocap import`): MT Manager files
 * comma and tab separated, DOT files in deg/s, packet-counter wrap-around,
 * duplicates, filled and too-long gaps, files of different spans, the TSV and
 * IMUMappings.xml mappings and the OpenSim name translation, one test per
 * error (one line naming the file and line or field, exit 1), and the real
 * S02 trial (skipped when ../shared is absent). */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "mocap/body.h"
#include "mocap/import.h"
#include "mocap/recording.h"
#include "mocap/table.h"
#include "test_util.h"

/* Values written with 6 decimals and read back: exact to this. */
#define IO_TOL 1e-12
/* Linear interpolation of values written exactly. */
#define INTERP_TOL 1e-12
#define PI 3.14159265358979323846

/* AAAA is the pelvis, BBBB the right thigh (OpenSim name, translated). */
static const char *TWO_MAP = "# test mapping\ndevice_id\tsensor\nAAAA\tpelvis_imu\nBBBB=femur_r\n";

static const char *MTM_HEADER_LINES =
    "// Start Time: Unknown\n// Update Rate: 100.0Hz\n// Filter Profile: human (46.1)\n";
static const char *MTM_COLS[] = {"PacketCounter", "SampleTimeFine", "Acc_X", "Acc_Y", "Acc_Z",
                                 "Gyr_X", "Gyr_Y", "Gyr_Z", "Mag_X", "Mag_Y", "Mag_Z",
                                 "Quat_q0", "Quat_q1", "Quat_q2", "Quat_q3"};
#define N_MTM_COLS 15

/* The synthetic signal at logical sample u: linear in u, so a filled gap
 * has a known value. */
static double acc_x(double u) { return 0.5 * u; }
static double gyr_z(double u) { return 0.01 * u - 0.2; }

/* Column col is left out: drop is a prefix of its name. */
static int dropped(const char *drop, const char *col) { return drop && !strncmp(col, drop, strlen(drop)); }

/* Writes an MT Manager file with the given raw counters and logical sample
 * indices, separator sep, leaving out the columns whose names start with
 * drop (NULL: none). */
static void write_mtm(const char *path, char sep, const long *counter, const double *u, size_t n,
                      const char *drop) {
  size_t cap = 4096 + n * 256;
  char *buf = malloc(cap);
  ck_assert_ptr_nonnull(buf);
  size_t len = (size_t)snprintf(buf, cap, "%s", MTM_HEADER_LINES);
  int first = 1;
  for (int c = 0; c < N_MTM_COLS; ++c) {
    if (dropped(drop, MTM_COLS[c])) continue;
    len += (size_t)snprintf(buf + len, cap - len, "%s%s", first ? "" : (sep == '\t' ? "\t" : ","), MTM_COLS[c]);
    first = 0;
  }
  len += (size_t)snprintf(buf + len, cap - len, "\n");
  for (size_t k = 0; k < n; ++k) {
    double v[N_MTM_COLS] = {(double)counter[k], 0, acc_x(u[k]), -1.0, 9.81, 0.02, -0.03,
                            gyr_z(u[k]), 0.3, 0.0, 0.4, 1, 0, 0, 0};
    first = 1;
    for (int c = 0; c < N_MTM_COLS; ++c) {
      if (dropped(drop, MTM_COLS[c])) continue;
      const char *s = first ? "" : (sep == '\t' ? "\t" : ",");
      if (c == 0) len += (size_t)snprintf(buf + len, cap - len, "%s%ld", s, counter[k]);
      else if (c == 1) len += (size_t)snprintf(buf + len, cap - len, "%s", s); /* empty SampleTimeFine */
      else len += (size_t)snprintf(buf + len, cap - len, "%s%.6f", s, v[c]);
      first = 0;
    }
    len += (size_t)snprintf(buf + len, cap - len, "\n");
  }
  ck_assert_int_eq(tu_write_file(path, buf), 0);
  free(buf);
}

/* Consecutive counters from c0 (wrapping at 65536), logical samples from 0. */
static void write_mtm_run(const char *path, long c0, size_t n) {
  long *c = malloc(n * sizeof *c);
  double *u = malloc(n * sizeof *u);
  for (size_t k = 0; k < n; ++k) {
    c[k] = (c0 + (long)k) % 65536;
    u[k] = (double)k;
  }
  write_mtm(path, ',', c, u, n, NULL);
  free(c);
  free(u);
}

typedef struct fixture {
  char *dir, *body, *map;
} fixture;

static fixture fx_make(void) {
  fixture f;
  f.dir = tu_mkdtemp();
  f.body = tu_path(f.dir, "two.json");
  f.map = tu_path(f.dir, "map.tsv");
  ck_assert_int_eq(tu_write_file(f.body, tu_two_body_json), 0);
  ck_assert_int_eq(tu_write_file(f.map, TWO_MAP), 0);
  return f;
}

static void fx_free(fixture *f) {
  char cmd[4200];
  snprintf(cmd, sizeof cmd, "rm -rf -- '%s'", f->dir);
  ck_assert_int_eq(tu_run(cmd, NULL), 0);
  free(f->dir);
  free(f->body);
  free(f->map);
}

static mocap_import_file *read_ok(const char *path, const mocap_import_options *opt) {
  mocap_import_file *f = NULL;
  mocap_error err;
  mocap_error_clear(&err);
  int st = mocap_import_file_read(path, opt, &f, &err);
  ck_assert_msg(st == MOCAP_OK, "read %s: %s", path, err.msg);
  return f;
}

static void read_fails(const char *path, const mocap_import_options *opt, const char *needle) {
  mocap_import_file *f = NULL;
  mocap_error err;
  mocap_error_clear(&err);
  int st = mocap_import_file_read(path, opt, &f, &err);
  ck_assert_int_ne(st, MOCAP_OK);
  ck_assert_ptr_null(f);
  ck_assert_msg(strstr(err.msg, needle) != NULL, "message '%s' lacks '%s'", err.msg, needle);
  ck_assert_msg(strncmp(err.msg, path, strlen(path)) == 0, "message '%s' does not start with the file", err.msg);
}

/* ------------------------------------------------------------ options */

START_TEST(options_validate) {
  mocap_import_options o = mocap_import_options_default();
  mocap_error err;
  mocap_error_clear(&err);
  ck_assert_int_eq(o.format, MOCAP_IMPORT_AUTO);
  ck_assert_uint_eq(o.max_gap, MOCAP_IMPORT_DEFAULT_MAX_GAP);
  ck_assert_int_eq(mocap_import_options_validate(&o, &err), MOCAP_OK);
  o.rate_hz = -1;
  ck_assert_int_eq(mocap_import_options_validate(&o, &err), MOCAP_E_INVALID);
  ck_assert_ptr_nonnull(strstr(err.msg, "rate_hz"));
  o = mocap_import_options_default();
  o.rate_hz = NAN;
  ck_assert_int_eq(mocap_import_options_validate(&o, &err), MOCAP_E_INVALID);
  o = mocap_import_options_default();
  o.max_gap = MOCAP_IMPORT_COUNTER_MODULUS / 2;
  ck_assert_int_eq(mocap_import_options_validate(&o, &err), MOCAP_E_INVALID);
  ck_assert_ptr_nonnull(strstr(err.msg, "max_gap"));
  o = mocap_import_options_default();
  o.format = (mocap_import_format)7;
  ck_assert_int_eq(mocap_import_options_validate(&o, &err), MOCAP_E_INVALID);
  ck_assert_ptr_nonnull(strstr(err.msg, "format"));
  ck_assert_int_eq(mocap_import_format_parse("dot"), MOCAP_IMPORT_DOT);
  ck_assert_int_eq(mocap_import_format_parse("mtmanager"), MOCAP_IMPORT_MTMANAGER);
  ck_assert_int_eq(mocap_import_format_parse("auto"), MOCAP_IMPORT_AUTO);
  ck_assert_int_eq(mocap_import_format_parse("xsens"), -1);
  ck_assert_str_eq(mocap_import_format_name(MOCAP_IMPORT_DOT), "dot");
  /* NULL arguments are misuse, not crashes. */
  ck_assert_int_eq(mocap_import_file_read(NULL, NULL, NULL, &err), MOCAP_E_INVALID);
  ck_assert_int_eq(mocap_import_mapping_load(NULL, NULL, &err), MOCAP_E_INVALID);
  ck_assert_int_eq(mocap_import_run(NULL, NULL, 0, NULL, NULL, NULL, NULL, &err), MOCAP_E_INVALID);
  mocap_import_result_destroy(NULL);
  mocap_import_mapping_destroy(NULL);
  mocap_import_file_destroy(NULL);
}
END_TEST

/* ------------------------------------------------------------ reading */

START_TEST(comma_and_tab) {
  fixture fx = fx_make();
  char *pc = tu_path(fx.dir, "t_AAAA.txt"), *pt = tu_path(fx.dir, "tab_AAAA.txt");
  long c[5] = {100, 101, 102, 103, 104};
  double u[5] = {0, 1, 2, 3, 4};
  write_mtm(pc, ',', c, u, 5, NULL);
  write_mtm(pt, '\t', c, u, 5, NULL);
  mocap_import_file *a = read_ok(pc, NULL), *b = read_ok(pt, NULL);
  ck_assert_str_eq(a->device_id, "AAAA");
  ck_assert_int_eq(a->format, MOCAP_IMPORT_MTMANAGER);
  ck_assert_uint_eq(a->n_samples, 5);
  ck_assert_uint_eq(b->n_samples, 5);
  ck_assert(fabs(a->rate_hz - 100.0) < 1e-12);
  ck_assert_int_eq(a->first_counter, 100);
  for (size_t k = 0; k < 5; ++k) {
    ck_assert(fabs(a->acc[3 * k] - acc_x((double)k)) < IO_TOL);
    ck_assert(fabs(a->gyr[3 * k + 2] - gyr_z((double)k)) < IO_TOL);
    /* Mag (0.3, 0, 0.4) becomes the unit direction (0.6, 0, 0.8). */
    ck_assert(fabs(a->mag[3 * k] - 0.6) < IO_TOL && fabs(a->mag[3 * k + 2] - 0.8) < IO_TOL);
    ck_assert(fabs(a->quat[4 * k] - 1.0) < IO_TOL);
    for (int i = 0; i < 3; ++i) {
      ck_assert(a->acc[3 * k + i] == b->acc[3 * k + i]);
      ck_assert(a->gyr[3 * k + i] == b->gyr[3 * k + i]);
    }
  }
  ck_assert_ptr_null(a->dq);
  mocap_import_file_destroy(&a);
  mocap_import_file_destroy(&b);
  mocap_import_file_destroy(&a); /* NULL is a no-op */
  free(pc);
  free(pt);
  fx_free(&fx);
}
END_TEST

START_TEST(wrap_around) {
  fixture fx = fx_make();
  char *p = tu_path(fx.dir, "w_AAAA.txt");
  long c[6] = {65533, 65534, 65535, 0, 1, 2};
  double u[6] = {0, 1, 2, 3, 4, 5};
  write_mtm(p, ',', c, u, 6, NULL);
  mocap_import_file *f = read_ok(p, NULL);
  ck_assert_uint_eq(f->n_samples, 6);
  ck_assert_uint_eq(f->n_gaps, 0);
  ck_assert_uint_eq(f->n_duplicates, 0);
  ck_assert(fabs(f->acc[3 * 5] - acc_x(5)) < IO_TOL);
  mocap_import_file_destroy(&f);
  free(p);
  fx_free(&fx);
}
END_TEST

START_TEST(duplicates_dropped) {
  fixture fx = fx_make();
  char *p = tu_path(fx.dir, "d_AAAA.txt");
  /* 11 repeated (same values: a re-sent packet), 12 repeated once more. */
  long c[6] = {10, 11, 11, 12, 13, 12};
  double u[6] = {0, 1, 1, 2, 3, 2};
  write_mtm(p, ',', c, u, 6, NULL);
  mocap_import_file *f = read_ok(p, NULL);
  ck_assert_uint_eq(f->n_rows, 6);
  ck_assert_uint_eq(f->n_samples, 4);
  ck_assert_uint_eq(f->n_duplicates, 2);
  for (size_t k = 0; k < 4; ++k) ck_assert(fabs(f->acc[3 * k] - acc_x((double)k)) < IO_TOL);
  mocap_import_file_destroy(&f);
  free(p);
  fx_free(&fx);
}
END_TEST

START_TEST(short_gap_filled) {
  fixture fx = fx_make();
  char *p = tu_path(fx.dir, "g_AAAA.txt");
  /* 3 and 4 missing, and 65535 -> 1 across the wrap (0 missing). */
  long c[6] = {1, 2, 5, 65534, 65535, 1};
  double u[6] = {0, 1, 4, 65533, 65534, 65536};
  /* The second gap is too long for the default; write a file with just the first. */
  write_mtm(p, ',', c, u, 3, NULL);
  mocap_import_file *f = read_ok(p, NULL);
  ck_assert_uint_eq(f->n_samples, 5);
  ck_assert_uint_eq(f->n_gaps, 1);
  ck_assert_uint_eq(f->n_filled, 2);
  ck_assert_uint_eq(f->longest_gap, 2);
  for (size_t k = 0; k < 5; ++k) {
    ck_assert_msg(fabs(f->acc[3 * k] - acc_x((double)k)) < INTERP_TOL, "acc[%zu] = %g", k, f->acc[3 * k]);
    ck_assert(fabs(f->gyr[3 * k + 2] - gyr_z((double)k)) < INTERP_TOL);
    ck_assert(fabs(f->quat[4 * k] - 1.0) < INTERP_TOL);
  }
  mocap_import_file_destroy(&f);
  /* A gap across the wrap: 65534, 65535, 1 misses packet 0. */
  write_mtm(p, ',', c + 3, u + 3, 3, NULL);
  f = read_ok(p, NULL);
  ck_assert_uint_eq(f->n_samples, 4);
  ck_assert_uint_eq(f->n_filled, 1);
  ck_assert(fabs(f->acc[3 * 2] - acc_x(65535)) < 1e-9);
  mocap_import_file_destroy(&f);
  free(p);
  fx_free(&fx);
}
END_TEST

START_TEST(long_gap_is_error) {
  fixture fx = fx_make();
  char *p = tu_path(fx.dir, "L_AAAA.txt");
  long c[3] = {1, 2, 14};
  double u[3] = {0, 1, 13};
  write_mtm(p, ',', c, u, 3, NULL);
  /* Header lines 1-3, column header 4, data 5..7: the jump is on line 7. */
  read_fails(p, NULL, ":7: packet counter jumps from 2 to 14: 11 samples missing, at most 10");
  mocap_import_options opt = mocap_import_options_default();
  opt.max_gap = 11;
  mocap_import_file *f = read_ok(p, &opt);
  ck_assert_uint_eq(f->n_filled, 11);
  mocap_import_file_destroy(&f);
  /* A counter that goes back further than a re-sent packet. */
  long cb[3] = {100, 101, 50};
  write_mtm(p, ',', cb, u, 3, NULL);
  read_fails(p, NULL, ":7: packet counter goes back from 101 to 50");
  free(p);
  fx_free(&fx);
}
END_TEST

START_TEST(file_errors) {
  fixture fx = fx_make();
  char *p = tu_path(fx.dir, "e_AAAA.txt");
  long c[2] = {1, 2};
  double u[2] = {0, 1};
  write_mtm(p, ',', c, u, 2, "Gyr_Z");
  read_fails(p, NULL, ":4: column 'Gyr_Z' is missing");
  write_mtm(p, ',', c, u, 2, "Acc_X");
  read_fails(p, NULL, ":4: column 'Acc_X' is missing");
  write_mtm(p, ',', c, u, 0, NULL);
  read_fails(p, NULL, ":4: header row without data rows");
  ck_assert_int_eq(tu_write_file(p, "// Update Rate: 100Hz\n"
                                    "PacketCounter,Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z\n"
                                    "1,1,2,3,4,5,6\n2,1,abc,3,4,5,6\n"), 0);
  read_fails(p, NULL, ":4: column 'Acc_Y': not a finite number");
  ck_assert_int_eq(tu_write_file(p, "PacketCounter,Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z\n"
                                    "1,1,2,3,4,5,6\n2,1,2,3,4,5\n"), 0);
  read_fails(p, NULL, ":3: 6 fields, the header (line 1) has 7");
  ck_assert_int_eq(tu_write_file(p, "PacketCounter,Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z\n"
                                    "1,1,2,3,4,5,6\n2,1,,3,4,5,6\n"), 0);
  read_fails(p, NULL, ":3: column 'Acc_Y': empty");
  ck_assert_int_eq(tu_write_file(p, "PacketCounter,Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z\n"
                                    "x1,1,2,3,4,5,6\n"), 0);
  read_fails(p, NULL, ":2: column 'PacketCounter': expected a whole number");
  ck_assert_int_eq(tu_write_file(p, "// Update Rate: 100Hz\nno table here\n"), 0);
  read_fails(p, NULL, ":2: expected a header line or the column header");
  ck_assert_int_eq(tu_write_file(p, "// Update Rate: 100Hz\n"), 0);
  read_fails(p, NULL, "no column header row starting with 'PacketCounter'");
  char *noid = tu_path(fx.dir, "noid.txt");
  write_mtm(noid, ',', c, u, 2, NULL);
  read_fails(noid, NULL, "no device ID");
  /* A // DeviceId: line names the device whatever the file name. */
  ck_assert_int_eq(tu_write_file(noid, "// DeviceId: 00B4ABCD\n// Update Rate: 50Hz\n"
                                       "PacketCounter\tAcc_X\tAcc_Y\tAcc_Z\tGyr_X\tGyr_Y\tGyr_Z\t\n"
                                       "7\t1\t2\t3\t4\t5\t6\t\n"), 0);
  mocap_import_file *f = read_ok(noid, NULL);
  ck_assert_str_eq(f->device_id, "00B4ABCD");
  ck_assert(fabs(f->rate_hz - 50) < 1e-12);
  ck_assert_ptr_null(f->mag);
  mocap_import_file_destroy(&f);
  free(noid);
  free(p);
  fx_free(&fx);
}
END_TEST

START_TEST(dot_deg_per_s) {
  fixture fx = fx_make();
  char *p = tu_path(fx.dir, "D422CD00_20240101_120000.csv");
  ck_assert_int_eq(
      tu_write_file(p,
                    "sep=,\n"
                    "DeviceTag:,BBBB,,,,,,,,,,,,,,,,\n"
                    "FirmwareVersion:,2.0.0,,,,,,,,,,,,,,,,\n"
                    "SyncStatus:,Synced,,,,,,,,,,,,,,,,\n"
                    "OutputRate:,60Hz,,,,,,,,,,,,,,,,\n"
                    "FilterProfile:,General,,,,,,,,,,,,,,,,\n"
                    "StartTime:,2024-01-01 12:00:00.000 +0000,,,,,,,,,,,,,,,,\n"
                    "Movella Technologies B. V. 2005-2024,,,,,,,,,,,,,,,,,\n"
                    "\n"
                    "PacketCounter,SampleTimeFine,Quat_W,Quat_X,Quat_Y,Quat_Z,Euler_X,Euler_Y,Euler_Z,"
                    "Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z,Mag_X,Mag_Y,Mag_Z\n"
                    "1,1000000,0.7071068,0.7071068,0,0,90,0,0,0.1,0.2,9.8,90,-180,0,2,0,0\n"
                    "2,1016667,0.7071068,0.7071068,0,0,90,0,0,0.1,0.2,9.8,45,0,360,0,0,-3\n"
                    "3,1033333,0.7071068,0.7071068,0,0,90,0,0,0.1,0.2,9.8,0,0,0,0,1,0\n"),
      0);
  mocap_import_file *f = read_ok(p, NULL);
  ck_assert_int_eq(f->format, MOCAP_IMPORT_DOT);
  ck_assert_str_eq(f->device_id, "BBBB");
  ck_assert(fabs(f->rate_hz - 60) < 1e-12);
  ck_assert_uint_eq(f->n_samples, 3);
  ck_assert(fabs(f->gyr[0] - PI / 2) < 1e-12);
  ck_assert(fabs(f->gyr[1] + PI) < 1e-12);
  ck_assert(fabs(f->gyr[3] - PI / 4) < 1e-12);
  ck_assert(fabs(f->gyr[5] - 2 * PI) < 1e-12);
  ck_assert(fabs(f->acc[2] - 9.8) < IO_TOL);
  ck_assert(fabs(f->mag[5] + 1.0) < IO_TOL); /* (0, 0, -3) -> (0, 0, -1) */
  ck_assert(fabs(f->quat[0] - sqrt(0.5)) < 1e-6 && fabs(f->quat[1] - sqrt(0.5)) < 1e-6);
  mocap_import_file_destroy(&f);
  /* The same file forced to MT Manager keeps rad/s. */
  mocap_import_options opt = mocap_import_options_default();
  opt.format = MOCAP_IMPORT_MTMANAGER;
  f = read_ok(p, &opt);
  ck_assert(fabs(f->gyr[0] - 90) < 1e-12);
  mocap_import_file_destroy(&f);
  /* Without OutputRate the rate comes from SampleTimeFine (microseconds). */
  ck_assert_int_eq(tu_write_file(p, "DeviceTag:,BBBB\n\n"
                                    "PacketCounter,SampleTimeFine,Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z\n"
                                    "1,1000000,0,0,9.8,0,0,0\n2,1008333,0,0,9.8,0,0,0\n"
                                    "4,1025000,0,0,9.8,0,0,0\n5,1033333,0,0,9.8,0,0,0\n"), 0);
  f = read_ok(p, NULL);
  ck_assert_msg(fabs(f->rate_hz - 120) < 0.01, "rate %g", f->rate_hz);
  ck_assert_uint_eq(f->n_filled, 1);
  mocap_import_file_destroy(&f);
  free(p);
  fx_free(&fx);
}
END_TEST

START_TEST(dq_dv_only) {
  fixture fx = fx_make();
  char *p = tu_path(fx.dir, "hf_AAAA.csv");
  /* dq: 0.01 rad about z per sample at 100 Hz = 1 rad/s; dv 0.0981 m/s = 9.81 m/s^2. */
  char text[2048];
  double h = 0.005;
  snprintf(text, sizeof text,
           "DeviceTag:,AAAA\nOutputRate:,100Hz\n\nPacketCounter,SampleTimeFine,dq_W,dq_X,dq_Y,dq_Z,"
           "dv[1],dv[2],dv[3]\n1,0,%.17g,0,0,%.17g,0,0,0.0981\n2,10000,%.17g,0,0,%.17g,0,0,0.0981\n",
           cos(h), sin(h), cos(h), sin(h));
  ck_assert_int_eq(tu_write_file(p, text), 0);
  mocap_import_file *f = read_ok(p, NULL);
  ck_assert_ptr_null(f->acc);
  ck_assert_ptr_nonnull(f->dq);
  mocap_import_file_destroy(&f);
  /* Through the whole import: acc and gyr derived. */
  mocap_body *body = NULL;
  mocap_error err;
  mocap_error_clear(&err);
  ck_assert_int_eq(mocap_body_load(fx.body, &body, &err), MOCAP_OK);
  mocap_import_mapping *map = NULL;
  ck_assert_int_eq(mocap_import_mapping_load(fx.map, &map, &err), MOCAP_OK);
  mocap_import_options opt = mocap_import_options_default();
  opt.allow_missing = 1;
  mocap_import_result *res = NULL;
  const char *paths[1] = {p};
  ck_assert_msg(mocap_import_run(paths, NULL, 1, map, body, &opt, &res, &err) == MOCAP_OK, "%s", err.msg);
  ck_assert(res->gyr_from_dq);
  ck_assert(res->has_deltas);
  ck_assert_uint_eq(res->n_missing, 1);
  ck_assert_str_eq(res->missing[0], "r_upper_leg_imu");
  ck_assert(fabs(MOCAP_REC_GYR(res->rec, 0, 1)[2] - 1.0) < 1e-12);
  ck_assert(fabs(MOCAP_REC_ACC(res->rec, 0, 1)[2] - 9.81) < 1e-12);
  mocap_import_result_destroy(&res);
  /* A dq that is not a unit quaternion. */
  ck_assert_int_eq(tu_write_file(p, "DeviceTag:,AAAA\nOutputRate:,100Hz\n\nPacketCounter,dq_W,dq_X,dq_Y,"
                                    "dq_Z,dv[1],dv[2],dv[3]\n1,1,0,0,0,0,0,0\n2,0.5,0,0,0,0,0,0\n"), 0);
  read_fails(p, NULL, ":6: columns dq_W..dq_Z: not a unit quaternion");
  mocap_import_mapping_destroy(&map);
  mocap_body_destroy(&body);
  free(p);
  fx_free(&fx);
}
END_TEST

/* ------------------------------------------------------------ mapping */

START_TEST(mapping_tsv_and_xml) {
  fixture fx = fx_make();
  mocap_body *body = NULL;
  mocap_error err;
  mocap_error_clear(&err);
  char *lb = tu_src("models/lower_body.json");
  ck_assert_int_eq(mocap_body_load(lb, &body, &err), MOCAP_OK);
  mocap_import_mapping *m = NULL;
  ck_assert_int_eq(mocap_import_mapping_load(fx.map, &m, &err), MOCAP_OK);
  ck_assert_uint_eq(m->n, 2);
  ck_assert_str_eq(m->device_id[1], "BBBB");
  ck_assert_str_eq(m->sensor[1], "femur_r");
  ck_assert_int_eq(m->line[1], 4);
  mocap_import_mapping_destroy(&m);

  /* The OpenSim names and their translation. */
  static const char *const os[][2] = {{"pelvis", "pelvis_imu"},       {"pelvis_imu", "pelvis_imu"},
                                      {"femur_r_imu", "r_upper_leg_imu"}, {"tibia_r", "r_lower_leg_imu"},
                                      {"calcn_r_imu", "r_foot_imu"},      {"femur_l", "l_upper_leg_imu"},
                                      {"tibia_l_imu", "l_lower_leg_imu"}, {"calcn_l", "l_foot_imu"}};
  for (size_t i = 0; i < sizeof os / sizeof os[0]; ++i) {
    int s = mocap_import_body_sensor(body, os[i][0]);
    ck_assert_int_ge(s, 0);
    ck_assert_str_eq(body->sensors[s].name, os[i][1]);
  }
  ck_assert_ptr_null(mocap_import_opensim_sensor("torso_imu"));
  ck_assert_int_eq(mocap_import_body_sensor(body, "r_upper_leg_imu"), mocap_body_find_sensor(body, "r_upper_leg_imu"));
  ck_assert_int_lt(mocap_import_body_sensor(body, "humerus_r_imu"), 0);

  /* Both XML layouts, comments skipped. */
  char *x = tu_path(fx.dir, "IMUMappings.xml");
  ck_assert_int_eq(
      tu_write_file(x, "<?xml version=\"1.0\" encoding=\"UTF-8\" ?>\n"
                       "<OpenSimDocument Version=\"40000\"><XsensDataReaderSettings>\n"
                       "<trial_prefix>T-000</trial_prefix>\n<ExperimentalSensors>\n"
                       "<ExperimentalSensor name=\"_00B421AF\">\n"
                       "  <name_in_model>pelvis_imu</name_in_model>\n</ExperimentalSensor>\n"
                       "<!--<ExperimentalSensor name=\"_00B421F3\"><name_in_model>torso_imu</name_in_model></ExperimentalSensor>-->\n"
                       "<ExperimentalSensor name='_00b421ee'><name_in_model> calcn_r_imu </name_in_model></ExperimentalSensor>\n"
                       "</ExperimentalSensors>\n"
                       "<XsensNameMapping><name>00B42200</name><name_in_model>tibia_l</name_in_model></XsensNameMapping>\n"
                       "</XsensDataReaderSettings></OpenSimDocument>\n"),
      0);
  ck_assert_msg(mocap_import_mapping_load(x, &m, &err) == MOCAP_OK, "%s", err.msg);
  ck_assert_uint_eq(m->n, 3);
  ck_assert_str_eq(m->device_id[0], "00B421AF");
  ck_assert_str_eq(m->sensor[0], "pelvis_imu");
  ck_assert_int_eq(m->line[0], 5);
  ck_assert_str_eq(m->device_id[1], "00b421ee");
  ck_assert_str_eq(m->sensor[1], "calcn_r_imu");
  ck_assert_str_eq(m->device_id[2], "00B42200");
  ck_assert_str_eq(body->sensors[mocap_import_body_sensor(body, m->sensor[2])].name, "l_lower_leg_imu");
  mocap_import_mapping_destroy(&m);

  /* Mapping errors name the file and line. */
  static const char *const bad[][2] = {
      {"AAAA\tpelvis_imu\naaaa\tfemur_r\n", ":2: sensor ID 'aaaa' appears again (first on line 1)"},
      {"AAAA\n", ":1: expected 'ID<TAB>sensor' or 'ID=sensor'"},
      {"AAAA=\n", ":1: sensor ID 'AAAA': empty sensor name"},
      {"# nothing\n", "no mapping entries"},
      {"<OpenSimDocument>\n<ExperimentalSensor name=\"_X\">\n</ExperimentalSensor></OpenSimDocument>\n",
       ":2: <ExperimentalSensor name=\"_X\">: no <name_in_model>"},
      {"<OpenSimDocument></OpenSimDocument>\n", "no <ExperimentalSensor> or <XsensNameMapping> elements"}};
  char *bp = tu_path(fx.dir, "bad.map");
  for (size_t i = 0; i < sizeof bad / sizeof bad[0]; ++i) {
    ck_assert_int_eq(tu_write_file(bp, bad[i][0]), 0);
    ck_assert_int_ne(mocap_import_mapping_load(bp, &m, &err), MOCAP_OK);
    ck_assert_ptr_null(m);
    ck_assert_msg(strstr(err.msg, bad[i][1]) && !strncmp(err.msg, bp, strlen(bp)), "case %zu: '%s'", i, err.msg);
  }
  free(bp);
  free(x);
  free(lb);
  mocap_body_destroy(&body);
  fx_free(&fx);
}
END_TEST

/* ------------------------------------------------------------ alignment, app */

START_TEST(different_spans_cut) {
  fixture fx = fx_make();
  char *pa = tu_path(fx.dir, "x_AAAA.txt"), *pb = tu_path(fx.dir, "x_BBBB.txt");
  /* A covers 65530..65545 (16 packets, wrapping), B 65535..65549 as written 65535, 0, 1, ... */
  write_mtm_run(pa, 65530, 16);
  write_mtm_run(pb, 65535, 15);
  mocap_body *body = NULL;
  mocap_error err;
  mocap_error_clear(&err);
  ck_assert_int_eq(mocap_body_load(fx.body, &body, &err), MOCAP_OK);
  mocap_import_mapping *map = NULL;
  ck_assert_int_eq(mocap_import_mapping_load(fx.map, &map, &err), MOCAP_OK);
  const char *paths[2] = {pb, pa};
  mocap_import_result *res = NULL;
  ck_assert_msg(mocap_import_run(paths, NULL, 2, map, body, NULL, &res, &err) == MOCAP_OK, "%s", err.msg);
  /* Common span 65535 .. 65545: 11 samples. */
  ck_assert_uint_eq(res->rec->n_samples, 11);
  ck_assert_uint_eq(res->rec->n_sensors, 2);
  ck_assert_str_eq(res->rec->sensor_names[0], "pelvis_imu");
  ck_assert_str_eq(res->rec->sensor_names[1], "r_upper_leg_imu");
  ck_assert_str_eq(res->reports[1].device_id, "BBBB");
  ck_assert_uint_eq(res->reports[0].cut_start, 5);
  ck_assert_uint_eq(res->reports[0].cut_end, 0);
  ck_assert_uint_eq(res->reports[1].cut_start, 0);
  ck_assert_uint_eq(res->reports[1].cut_end, 4);
  ck_assert_int_eq(res->first_counter % 65536, 65535);
  /* Sample 0 is A's 6th packet and B's first. */
  ck_assert(fabs(MOCAP_REC_ACC(res->rec, 0, 0)[0] - acc_x(5)) < IO_TOL);
  ck_assert(fabs(MOCAP_REC_ACC(res->rec, 1, 0)[0] - acc_x(0)) < IO_TOL);
  ck_assert(fabs(res->rec->rate_hz - 100) < 1e-12);
  ck_assert_ptr_nonnull(res->rec->mag);
  ck_assert_ptr_nonnull(res->device_quat);
  mocap_import_result_destroy(&res);

  /* B starting after the wrap (counter 2, i.e. 65538) still lines up with A. */
  write_mtm_run(pb, 2, 10);
  ck_assert_msg(mocap_import_run(paths, NULL, 2, map, body, NULL, &res, &err) == MOCAP_OK, "%s", err.msg);
  ck_assert_uint_eq(res->rec->n_samples, 8); /* 65538 .. 65545 */
  ck_assert_uint_eq(res->reports[0].cut_start, 8);
  ck_assert_uint_eq(res->reports[1].cut_end, 2);
  ck_assert(fabs(MOCAP_REC_ACC(res->rec, 0, 0)[0] - acc_x(8)) < IO_TOL);
  mocap_import_result_destroy(&res);

  /* Files that do not overlap. */
  write_mtm_run(pb, 100, 5);
  ck_assert_int_ne(mocap_import_run(paths, NULL, 2, map, body, NULL, &res, &err), MOCAP_OK);
  ck_assert_msg(strstr(err.msg, "does not overlap"), "%s", err.msg);
  mocap_import_mapping_destroy(&map);
  mocap_body_destroy(&body);
  free(pa);
  free(pb);
  fx_free(&fx);
}
END_TEST

START_TEST(app_import_and_errors) {
  fixture fx = fx_make();
  char *in = tu_path(fx.dir, "in"), *out = tu_path(fx.dir, "out");
  char cmd[4200];
  snprintf(cmd, sizeof cmd, "mkdir -p '%s'", in);
  ck_assert_int_eq(tu_run(cmd, NULL), 0);
  char *pa = tu_path(in, "T-000_AAAA.txt"), *pb = tu_path(in, "T-000_BBBB.txt");
  char *pc = tu_path(in, "T-000_CCCC.txt"), *ori = tu_path(fx.dir, "devori.tsv");
  write_mtm_run(pa, 10, 20);
  write_mtm_run(pb, 12, 20);
  write_mtm_run(pc, 10, 20);
  char *err = NULL;
  /* A folder: CCCC is not in the mapping and is skipped. */
  int rc = tu_run_app(&err, "import -q --body '%s' --mapping '%s' --out '%s' --stem s1 "
                            "--device-orientation '%s' '%s'", fx.body, fx.map, out, ori, in);
  ck_assert_msg(rc == 0, "rc %d: %s", rc, err ? err : "");
  free(err);
  char *motion = tu_path(out, "s1_motion.tsv");
  mocap_recording *rec = NULL;
  mocap_body *body = NULL;
  mocap_error e;
  mocap_error_clear(&e);
  ck_assert_int_eq(mocap_body_load(fx.body, &body, &e), MOCAP_OK);
  ck_assert_msg(mocap_recording_load(motion, body, &rec, &e) == MOCAP_OK, "%s", e.msg);
  ck_assert_uint_eq(rec->n_samples, 18);
  ck_assert(fabs(MOCAP_REC_ACC(rec, 0, 0)[0] - acc_x(2)) < IO_TOL);
  mocap_recording_destroy(&rec);
  mocap_table *t = NULL;
  ck_assert_int_eq(mocap_table_read(ori, &t, &e), MOCAP_OK);
  ck_assert_uint_eq(t->n_rows, 18);
  ck_assert_uint_eq(t->n_cols, 9);
  ck_assert_int_eq(mocap_table_find(t, "r_upper_leg.qz"), 8);
  ck_assert(fabs(*mocap_table_at(t, 17, 0) - 0.17) < 1e-12);
  ck_assert(fabs(*mocap_table_at(t, 3, mocap_table_find(t, "pelvis.qw")) - 1.0) < IO_TOL);
  mocap_table_destroy(&t);

  /* In a folder, a mapped file whose header is broken is an error, an
   * unmapped one is skipped. */
  char *junk = tu_path(in, "notes.txt");
  ck_assert_int_eq(tu_write_file(junk, "not an export\n"), 0);
  rc = tu_run_app(&err, "import -q --body '%s' --mapping '%s' --out '%s' --stem s4 '%s'", fx.body,
                  fx.map, out, in);
  ck_assert_msg(rc == 0, "rc %d: %s", rc, err ? err : "");
  free(err);
  ck_assert_int_eq(tu_write_file(pb, "garbage line\n"), 0);
  rc = tu_run_app(&err, "import -q --body '%s' --mapping '%s' --out '%s' --stem s4 '%s'", fx.body,
                  fx.map, out, in);
  ck_assert_int_eq(rc, 1);
  tu_assert_one_line_error(err, "T-000_BBBB.txt:1: expected a header line");
  free(err);
  write_mtm_run(pb, 12, 20);
  ck_assert_int_eq(remove(junk), 0);
  free(junk);

  /* Named on the command line, CCCC is an error. */
  rc = tu_run_app(&err, "import -q --body '%s' --mapping '%s' --out '%s' '%s' '%s' '%s'", fx.body,
                  fx.map, out, pa, pb, pc);
  ck_assert_int_eq(rc, 1);
  tu_assert_one_line_error(err, "T-000_CCCC.txt: sensor ID 'CCCC' is not in the mapping");
  free(err);

  /* Two files for one ID. */
  char *dup = tu_path(fx.dir, "other_AAAA.txt");
  write_mtm_run(dup, 10, 20);
  rc = tu_run_app(&err, "import -q --body '%s' --mapping '%s' --out '%s' '%s' '%s' '%s'", fx.body,
                  fx.map, out, pa, pb, dup);
  ck_assert_int_eq(rc, 1);
  tu_assert_one_line_error(err, "other_AAAA.txt: two files for sensor ID 'AAAA'");
  free(err);

  /* A body sensor without a file; with --allow-missing a warning. */
  rc = tu_run_app(&err, "import -q --body '%s' --mapping '%s' --out '%s' '%s'", fx.body, fx.map, out, pa);
  ck_assert_int_eq(rc, 1);
  tu_assert_one_line_error(err, "map.tsv:4: body sensor 'r_upper_leg_imu' (ID 'BBBB') has no input file");
  free(err);
  rc = tu_run_app(&err, "import -q --allow-missing --body '%s' --mapping '%s' --out '%s' --stem s2 '%s'",
                  fx.body, fx.map, out, pa);
  ck_assert_int_eq(rc, 0);
  free(err);

  /* A missing column, through the app. */
  long c[2] = {1, 2};
  double u[2] = {0, 1};
  write_mtm(pb, ',', c, u, 2, "Acc_Z");
  rc = tu_run_app(&err, "import -q --body '%s' --mapping '%s' --out '%s' '%s' '%s'", fx.body, fx.map, out, pa, pb);
  ck_assert_int_eq(rc, 1);
  tu_assert_one_line_error(err, "T-000_BBBB.txt:4: column 'Acc_Z' is missing");
  free(err);

  /* A header without data. */
  write_mtm(pb, ',', c, u, 0, NULL);
  rc = tu_run_app(&err, "import -q --body '%s' --mapping '%s' --out '%s' '%s' '%s'", fx.body, fx.map, out, pa, pb);
  ck_assert_int_eq(rc, 1);
  tu_assert_one_line_error(err, "T-000_BBBB.txt:4: header row without data rows");
  free(err);

  /* A long gap. */
  long cg[3] = {10, 11, 40};
  double ug[3] = {0, 1, 30};
  write_mtm(pb, ',', cg, ug, 3, NULL);
  rc = tu_run_app(&err, "import -q --body '%s' --mapping '%s' --out '%s' '%s' '%s'", fx.body, fx.map, out, pa, pb);
  ck_assert_int_eq(rc, 1);
  tu_assert_one_line_error(err, "T-000_BBBB.txt:7: packet counter jumps from 11 to 40");
  free(err);

  /* Different rates. */
  write_mtm_run(pb, 12, 20);
  char *text = tu_read_file(pb);
  char *r = strstr(text, "100.0Hz");
  ck_assert_ptr_nonnull(r);
  memcpy(r, "120.0Hz", 7);
  ck_assert_int_eq(tu_write_file(pb, text), 0);
  free(text);
  rc = tu_run_app(&err, "import -q --body '%s' --mapping '%s' --out '%s' '%s' '%s'", fx.body, fx.map, out, pa, pb);
  ck_assert_int_eq(rc, 1);
  tu_assert_one_line_error(err, "T-000_BBBB.txt: sampling rate 120 Hz differs from 100 Hz");
  free(err);

  /* Device orientation asked of files without Quat_*. */
  write_mtm_run(pb, 12, 20);
  long cc[20];
  double uc[20];
  for (int k = 0; k < 20; ++k) cc[k] = 10 + k, uc[k] = k;
  write_mtm(pa, ',', cc, uc, 20, "Quat_q0");
  rc = tu_run_app(&err, "import -q --body '%s' --mapping '%s' --out '%s' '%s' '%s'", fx.body, fx.map, out, pa, pb);
  ck_assert_int_eq(rc, 1);
  tu_assert_one_line_error(err, "T-000_AAAA.txt:4: column 'Quat_q0' is missing");
  free(err);
  write_mtm(pa, ',', cc, uc, 20, "Quat_");
  rc = tu_run_app(&err, "import -q --body '%s' --mapping '%s' --out '%s' --stem s3 --device-orientation '%s' '%s' '%s'",
                  fx.body, fx.map, out, ori, pa, pb);
  ck_assert_int_eq(rc, 1);
  tu_assert_one_line_error(err, "T-000_AAAA.txt: no orientation columns");
  free(err);
  char *s3 = tu_path(out, "s3_motion.tsv");
  ck_assert(!tu_exists(s3)); /* nothing written */
  free(s3);
  rc = tu_run_app(&err, "import -q --body '%s' --mapping '%s' --out '%s' --stem s3 '%s' '%s'", fx.body,
                  fx.map, out, pa, pb);
  ck_assert_int_eq(rc, 0);
  free(err);

  /* Usage errors exit 2. */
  rc = tu_run_app(&err, "import -q --body '%s' --mapping '%s' --out '%s' --format xsens '%s'", fx.body, fx.map, out, pa);
  ck_assert_int_eq(rc, 2);
  free(err);
  rc = tu_run_app(&err, "import -q --body '%s' --out '%s' '%s'", fx.body, out, pa);
  ck_assert_int_eq(rc, 2);
  free(err);
  rc = tu_run_app(&err, "import -q --body '%s' --mapping '%s' --out '%s' '%s/nothere'", fx.body, fx.map, out, in);
  ck_assert_int_eq(rc, 1);
  tu_assert_one_line_error(err, "nothere: no such file or folder");
  free(err);

  mocap_body_destroy(&body);
  free(motion);
  free(dup);
  free(pa);
  free(pb);
  free(pc);
  free(ori);
  free(in);
  free(out);
  fx_free(&fx);
}
END_TEST

/* ------------------------------------------------------------ real data */

START_TEST(real_s02_trial) {
  const char *shared = tu_shared_dir();
  if (!shared) {
    tu_skip("real_s02_trial: no shared data folder");
    return;
  }
  char raw[4096];
  snprintf(raw, sizeof raw, "%s/data/neura-sparse-s02-walk1/rawimu", shared);
  if (!tu_exists(raw)) {
    tu_skip("real_s02_trial: %s is absent", raw);
    return;
  }
  char *dir = tu_mkdtemp(), *out = tu_path(dir, "tsv"), *out_x = tu_path(dir, "xml");
  char *ori = tu_path(dir, "device_orientation.tsv");
  char *map = tu_src("models/mappings/neura_s02.tsv");
  char *map_x = tu_src("models/mappings/neura_s02_IMUMappings.xml");
  char *lb = tu_src("models/lower_body.json");
  char *err = NULL;
  int rc = tu_run_app(&err, "import -q --body '%s' --mapping '%s' --format mtmanager --out '%s' "
                            "--stem sub-S02_task-walk_run-1_tracksys-imu --device-orientation '%s' '%s'",
                      lb, map, out, ori, raw);
  ck_assert_msg(rc == 0, "rc %d: %s", rc, err ? err : "");
  free(err);
  rc = tu_run_app(&err, "import -q --body '%s' --mapping '%s' --out '%s' "
                        "--stem sub-S02_task-walk_run-1_tracksys-imu '%s'",
                  lb, map_x, out_x, raw);
  ck_assert_msg(rc == 0, "rc %d: %s", rc, err ? err : "");
  free(err);

  /* What `mocap solve` does with it: load against the bundled body. */
  char *motion = tu_path(out, "sub-S02_task-walk_run-1_tracksys-imu_motion.tsv");
  char *motion_x = tu_path(out_x, "sub-S02_task-walk_run-1_tracksys-imu_motion.tsv");
  mocap_body *body = NULL;
  mocap_recording *rec = NULL;
  mocap_error e;
  mocap_error_clear(&e);
  ck_assert_int_eq(mocap_body_load(lb, &body, &e), MOCAP_OK);
  ck_assert_msg(mocap_recording_load(motion, body, &rec, &e) == MOCAP_OK, "%s", e.msg);
  ck_assert_uint_eq(rec->n_samples, 2503);
  ck_assert_uint_eq(rec->n_sensors, 7);
  ck_assert(fabs(rec->rate_hz - 100) < 1e-12);
  ck_assert_ptr_nonnull(rec->mag);
  /* The pelvis (00B40B91) first row: 27626,,8.696773,0.341363,4.715198,0.015417,... */
  int s = mocap_body_find_sensor(body, "pelvis_imu");
  ck_assert(fabs(MOCAP_REC_ACC(rec, s, 0)[0] - 8.696773) < IO_TOL);
  ck_assert(fabs(MOCAP_REC_GYR(rec, s, 0)[0] - 0.015417) < IO_TOL);
  /* Standing still at the start: |acc| near g for every sensor. */
  for (size_t j = 0; j < rec->n_sensors; ++j) {
    const double *a = MOCAP_REC_ACC(rec, j, 10);
    double na = sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
    ck_assert_msg(fabs(na - 9.81) < 0.3, "sensor %zu |acc| %g", j, na);
  }
  mocap_recording_destroy(&rec);

  /* The XML mapping gives the same recording, byte for byte. */
  char *a = tu_read_file(motion), *b = tu_read_file(motion_x);
  ck_assert_ptr_nonnull(a);
  ck_assert_ptr_nonnull(b);
  ck_assert(strcmp(a, b) == 0);
  free(a);
  free(b);

  mocap_table *t = NULL;
  ck_assert_int_eq(mocap_table_read(ori, &t, &e), MOCAP_OK);
  ck_assert_uint_eq(t->n_rows, 2503);
  ck_assert_uint_eq(t->n_cols, 1 + 4 * 7);
  int qw = mocap_table_find(t, "pelvis.qw");
  ck_assert_int_ge(qw, 0);
  ck_assert(fabs(*mocap_table_at(t, 0, (size_t)qw) - 0.651925) < 1e-5);
  ck_assert(fabs(*mocap_table_at(t, 2502, 0) - 25.02) < 1e-9);
  mocap_table_destroy(&t);

  mocap_body_destroy(&body);
  char cmd[4200];
  snprintf(cmd, sizeof cmd, "rm -rf -- '%s'", dir);
  ck_assert_int_eq(tu_run(cmd, NULL), 0);
  free(motion);
  free(motion_x);
  free(map);
  free(map_x);
  free(lb);
  free(ori);
  free(out);
  free(out_x);
  free(dir);
}
END_TEST

static Suite *import_suite(void) {
  Suite *s = suite_create("import");
  TCase *tc = tcase_create("import");
  tcase_set_timeout(tc, 120);
  tcase_add_test(tc, options_validate);
  tcase_add_test(tc, comma_and_tab);
  tcase_add_test(tc, wrap_around);
  tcase_add_test(tc, duplicates_dropped);
  tcase_add_test(tc, short_gap_filled);
  tcase_add_test(tc, long_gap_is_error);
  tcase_add_test(tc, file_errors);
  tcase_add_test(tc, dot_deg_per_s);
  tcase_add_test(tc, dq_dv_only);
  tcase_add_test(tc, mapping_tsv_and_xml);
  tcase_add_test(tc, different_spans_cut);
  tcase_add_test(tc, app_import_and_errors);
  suite_add_tcase(s, tc);
  TCase *tr = tcase_create("real");
  tcase_set_tags(tr, TU_SHARED_TAG);
  tcase_set_timeout(tr, 120);
  tcase_add_test(tr, real_s02_trial);
  suite_add_tcase(s, tr);
  return s;
}

int main(void) { return tu_run_suite(import_suite()); }
