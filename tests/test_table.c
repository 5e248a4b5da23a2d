/* test_table.c: the numeric TSV table module (write/read round trip, pose
 * layout, parse errors with line and column, atomic writing). */
#define _POSIX_C_SOURCE 200809L
#include <dirent.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "mocap/table.h"
#include "test_util.h"

/* Number of directory entries other than . and .. */
static int count_entries(const char *dir) {
  DIR *d = opendir(dir);
  if (!d) return -1;
  int n = 0;
  struct dirent *e;
  while ((e = readdir(d)) != NULL)
    if (strcmp(e->d_name, ".") && strcmp(e->d_name, "..")) ++n;
  closedir(d);
  return n;
}

static int any_tmp(const char *dir) {
  DIR *d = opendir(dir);
  if (!d) return 0;
  int found = 0;
  struct dirent *e;
  while ((e = readdir(d)) != NULL)
    if (strstr(e->d_name, ".tmp")) found = 1;
  closedir(d);
  return found;
}

/* Reads path as a table and expects failure with msg containing want. */
static void expect_read_error(const char *dir, const char *name, const char *text,
                              const char *want) {
  char *p = tu_path(dir, name);
  ck_assert_int_eq(tu_write_file(p, text), 0);
  mocap_table *t = NULL;
  mocap_error err = {0};
  int st = mocap_table_read(p, &t, &err);
  ck_assert_int_lt(st, 0);
  ck_assert_ptr_null(t);
  ck_assert_int_eq(err.status, st);
  ck_assert_msg(strstr(err.msg, want) != NULL, "message '%s' lacks '%s'", err.msg, want);
  ck_assert_msg(strncmp(err.msg, p, strlen(p)) == 0, "message '%s' does not start with the path",
                err.msg);
  ck_assert_ptr_null(strchr(err.msg, '\n'));
  free(p);
}

START_TEST(test_round_trip_bit_exact) {
  const char *names[4] = {"time", "a", "b.flexion", "c"};
  mocap_table *t = NULL;
  ck_assert_int_eq(mocap_table_create(50, 4, names, &t), MOCAP_OK);
  ck_assert_int_eq(t->n_rows, 50);
  ck_assert_int_eq(t->n_cols, 4);
  uint64_t x = 0x9E3779B97F4A7C15ull;
  for (size_t r = 0; r < 50; ++r)
    for (size_t c = 0; c < 4; ++c) {
      x ^= x << 13, x ^= x >> 7, x ^= x << 17;
      double v = ((double)(x >> 11) / 9007199254740992.0 - 0.5) * pow(10.0, (double)(int)(x % 40) - 20);
      *mocap_table_at(t, r, c) = v;
    }
  *mocap_table_at(t, 0, 1) = 1.0 / 3.0;
  *mocap_table_at(t, 1, 1) = -0.0;
  *mocap_table_at(t, 2, 1) = 5e-324; /* subnormal */
  *mocap_table_at(t, 3, 1) = 1.7976931348623157e308;
  char *dir = tu_mkdtemp();
  char *p = tu_path(dir, "t.tsv");
  mocap_error err = {0};
  ck_assert_int_eq(mocap_table_write(t, p, 0, &err), MOCAP_OK);
  ck_assert_int_eq(count_entries(dir), 1); /* no temporary left */
  ck_assert(!any_tmp(dir));
  char *text = tu_read_file(p);
  ck_assert_ptr_nonnull(text);
  ck_assert(strncmp(text, "time\ta\tb.flexion\tc\n", 19) == 0);
  free(text);
  mocap_table *u = NULL;
  ck_assert_int_eq(mocap_table_read(p, &u, &err), MOCAP_OK);
  ck_assert_int_eq(u->n_rows, t->n_rows);
  ck_assert_int_eq(u->n_cols, t->n_cols);
  for (size_t c = 0; c < 4; ++c) ck_assert_str_eq(u->names[c], names[c]);
  ck_assert(memcmp(u->data, t->data, 50 * 4 * sizeof(double)) == 0);
  ck_assert(signbit(*mocap_table_at(u, 1, 1)));
  ck_assert_int_eq(mocap_table_find(u, "b.flexion"), 2);
  ck_assert_int_eq(mocap_table_find(u, "nope"), -1);
  ck_assert_ptr_null(mocap_table_at(u, 50, 0));
  /* Overwriting an existing file also goes through a temporary. */
  ck_assert_int_eq(mocap_table_write(u, p, 0, &err), MOCAP_OK);
  ck_assert_int_eq(count_entries(dir), 1);
  mocap_table_destroy(&u);
  ck_assert_ptr_null(u);
  mocap_table_destroy(&u); /* NULL is a no-op */
  mocap_table_destroy(&t);
  remove(p);
  rmdir(dir);
  free(p);
  free(dir);
}
END_TEST

START_TEST(test_precision) {
  const char *names[2] = {"time", "v"};
  mocap_table *t = NULL;
  ck_assert_int_eq(mocap_table_create(1, 2, names, &t), MOCAP_OK);
  *mocap_table_at(t, 0, 0) = 0.5;
  *mocap_table_at(t, 0, 1) = 3.14159265358979;
  char *dir = tu_mkdtemp();
  char *p = tu_path(dir, "p.tsv");
  mocap_error err = {0};
  ck_assert_int_eq(mocap_table_write(t, p, 4, &err), MOCAP_OK);
  char *text = tu_read_file(p);
  ck_assert_str_eq(text, "time\tv\n0.5\t3.142\n");
  free(text);
  ck_assert_int_eq(mocap_table_write(t, p, 18, &err), MOCAP_E_INVALID);
  ck_assert_ptr_nonnull(strstr(err.msg, "precision"));
  mocap_table_destroy(&t);
  remove(p);
  rmdir(dir);
  free(p);
  free(dir);
}
END_TEST

START_TEST(test_from_poses_layout) {
  const char *items[2] = {"pelvis", "r_foot"};
  double times[3] = {0.0, 0.1, 0.2};
  double pos[3 * 2 * 3], quat[3 * 2 * 4];
  for (int i = 0; i < 18; ++i) pos[i] = 100.0 + i;
  for (int i = 0; i < 24; ++i) quat[i] = 200.0 + i;
  mocap_table *t = NULL;
  ck_assert_int_eq(mocap_table_from_poses(3, 2, items, times, pos, quat, &t), MOCAP_OK);
  ck_assert_int_eq(t->n_rows, 3);
  ck_assert_int_eq(t->n_cols, 15);
  static const char *const want[15] = {"time",       "pelvis.px", "pelvis.py", "pelvis.pz",
                                       "pelvis.qw",  "pelvis.qx", "pelvis.qy", "pelvis.qz",
                                       "r_foot.px",  "r_foot.py", "r_foot.pz", "r_foot.qw",
                                       "r_foot.qx",  "r_foot.qy", "r_foot.qz"};
  for (int c = 0; c < 15; ++c) ck_assert_str_eq(t->names[c], want[c]);
  for (size_t r = 0; r < 3; ++r) {
    ck_assert_double_eq(*mocap_table_at(t, r, 0), times[r]);
    for (size_t i = 0; i < 2; ++i) {
      for (size_t a = 0; a < 3; ++a)
        ck_assert_double_eq(*mocap_table_at(t, r, 1 + 7 * i + a), pos[(r * 2 + i) * 3 + a]);
      for (size_t a = 0; a < 4; ++a)
        ck_assert_double_eq(*mocap_table_at(t, r, 4 + 7 * i + a), quat[(r * 2 + i) * 4 + a]);
    }
  }
  ck_assert_int_eq(mocap_table_find(t, "r_foot.qz"), 14);
  mocap_table_destroy(&t);
  ck_assert_int_eq(mocap_table_from_poses(3, 2, items, NULL, pos, quat, &t), MOCAP_E_INVALID);
  ck_assert_ptr_null(t);
}
END_TEST

START_TEST(test_read_errors) {
  char *dir = tu_mkdtemp();
  expect_read_error(dir, "ragged.tsv", "time\ta\tb\n0\t1\t2\n0.1\t1\n", "ragged.tsv:3: 2 columns, expected 3");
  expect_read_error(dir, "nan.tsv", "time\tr_knee.flexion\n0\t1\n0.1\t2\n0.2\t3\n0.3\tabc\n",
                    "nan.tsv:5: column 2 (r_knee.flexion): not a number 'abc'");
  expect_read_error(dir, "tail.tsv", "time\ta\n0\t1.5x\n", "tail.tsv:2: column 2 (a): not a number '1.5x'");
  expect_read_error(dir, "emptycell.tsv", "time\ta\tb\n0\t\t2\n", "emptycell.tsv:2: column 2 (a): empty cell");
  expect_read_error(dir, "empty.tsv", "", "empty.tsv: empty file, no header");
  expect_read_error(dir, "blank.tsv", "time\ta\n0\t1\n\n1\t2\n", "blank.tsv:3: empty line");
  expect_read_error(dir, "dup.tsv", "time\ta\ta\n0\t1\t2\n", "duplicate column name 'a'");
  expect_read_error(dir, "trunc.tsv", "time\ta\tb\n0\t1\t2\n1\t2", "trunc.tsv:3: 2 columns, expected 3");
  expect_read_error(dir, "trunc2.tsv", "time\ta\tb\n0\t1\t2\n1\t2", "last line truncated");
  /* A missing file. */
  char *p = tu_path(dir, "absent.tsv");
  mocap_table *t = NULL;
  mocap_error err = {0};
  ck_assert_int_eq(mocap_table_read(p, &t, &err), MOCAP_E_IO);
  ck_assert_ptr_null(t);
  ck_assert_ptr_nonnull(strstr(err.msg, "absent.tsv: missing"));
  free(p);
  char cmd[4200]; /* remove the test's own temporary directory */
  snprintf(cmd, sizeof cmd, "rm -rf -- '%s'", dir);
  ck_assert_int_eq(tu_run(cmd, NULL), 0);
  free(dir);
}
END_TEST

START_TEST(test_read_lenient_forms) {
  char *dir = tu_mkdtemp();
  char *p = tu_path(dir, "crlf.tsv");
  /* CRLF endings, trailing blank lines, a header-only table, n/a as NaN. */
  ck_assert_int_eq(tu_write_file(p, "time\ta\r\n0\t1.25\r\n1e-3\tn/a\r\n\r\n\n"), 0);
  mocap_table *t = NULL;
  mocap_error err = {0};
  ck_assert_int_eq(mocap_table_read(p, &t, &err), MOCAP_OK);
  ck_assert_int_eq(t->n_rows, 2);
  ck_assert_str_eq(t->names[1], "a");
  ck_assert_double_eq(*mocap_table_at(t, 0, 1), 1.25);
  ck_assert_double_eq(*mocap_table_at(t, 1, 0), 1e-3);
  ck_assert(isnan(*mocap_table_at(t, 1, 1)));
  mocap_table_destroy(&t);
  ck_assert_int_eq(tu_write_file(p, "time\ta\n"), 0);
  ck_assert_int_eq(mocap_table_read(p, &t, &err), MOCAP_OK);
  ck_assert_int_eq(t->n_rows, 0);
  ck_assert_int_eq(t->n_cols, 2);
  mocap_table_destroy(&t);
  remove(p);
  rmdir(dir);
  free(p);
  free(dir);
}
END_TEST

START_TEST(test_long_lines) {
  /* 20000 columns: no fixed line buffer anywhere. */
  enum { NC = 20000, NR = 3 };
  const char **names = malloc(NC * sizeof *names);
  char (*store)[16] = malloc(NC * sizeof *store);
  for (int c = 0; c < NC; ++c) {
    snprintf(store[c], sizeof store[c], "c%d", c);
    names[c] = store[c];
  }
  mocap_table *t = NULL;
  ck_assert_int_eq(mocap_table_create(NR, NC, names, &t), MOCAP_OK);
  for (size_t i = 0; i < (size_t)NC * NR; ++i) t->data[i] = (double)i / 7.0;
  char *dir = tu_mkdtemp();
  char *p = tu_path(dir, "wide.tsv");
  mocap_error err = {0};
  ck_assert_int_eq(mocap_table_write(t, p, 0, &err), MOCAP_OK);
  mocap_table *u = NULL;
  ck_assert_int_eq(mocap_table_read(p, &u, &err), MOCAP_OK);
  ck_assert_int_eq(u->n_cols, NC);
  ck_assert_int_eq(u->n_rows, NR);
  ck_assert_str_eq(u->names[NC - 1], "c19999");
  ck_assert(memcmp(u->data, t->data, (size_t)NC * NR * sizeof(double)) == 0);
  mocap_table_destroy(&u);
  mocap_table_destroy(&t);
  remove(p);
  rmdir(dir);
  free(p);
  free(dir);
  free(store);
  free(names);
}
END_TEST

START_TEST(test_write_unwritable) {
  const char *names[2] = {"time", "v"};
  mocap_table *t = NULL;
  ck_assert_int_eq(mocap_table_create(2, 2, names, &t), MOCAP_OK);
  char *dir = tu_mkdtemp();
  /* A directory that does not exist, and a "directory" that is a file. */
  char *sub = tu_path(dir, "no-such-dir");
  char *p = tu_path(sub, "t.tsv");
  mocap_error err = {0};
  ck_assert_int_eq(mocap_table_write(t, p, 0, &err), MOCAP_E_IO);
  ck_assert_ptr_nonnull(strstr(err.msg, "t.tsv"));
  ck_assert_ptr_nonnull(strstr(err.msg, "cannot write"));
  ck_assert(!tu_exists(p));
  ck_assert_int_eq(count_entries(dir), 0);
  char *file = tu_path(dir, "plain");
  ck_assert_int_eq(tu_write_file(file, "x"), 0);
  char *p2 = tu_path(file, "t.tsv");
  ck_assert_int_eq(mocap_table_write(t, p2, 0, &err), MOCAP_E_IO);
  ck_assert_int_eq(count_entries(dir), 1);
  ck_assert(!any_tmp(dir));
  /* A name that cannot round trip is refused before any file is made. */
  char *p3 = tu_path(dir, "bad.tsv");
  free(t->names[1]);
  t->names[1] = strdup("a\tb");
  ck_assert_int_eq(mocap_table_write(t, p3, 0, &err), MOCAP_E_INVALID);
  ck_assert_ptr_nonnull(strstr(err.msg, "column 2"));
  ck_assert(!tu_exists(p3));
  mocap_table_destroy(&t);
  remove(file);
  rmdir(dir);
  free(p);
  free(p2);
  free(p3);
  free(file);
  free(sub);
  free(dir);
}
END_TEST

START_TEST(test_numbers_match_strtod) {
  /* The reader's fast decimal paths must give strtod's bits exactly. */
  enum { N = 30000 };
  static const char *fmt[6] = {"%.17g", "%.16g", "%.15g", "%.6g", "%.9e", "%.4f"};
  static const char *fixed[] = {"9007199254740993", "9007199254740995", "-0", "0.000",
                                "1e-400", "2.2250738585072014e-308", "4.9406564584124654e-324",
                                "1.7976931348623157e308", "123456789012345678901234", "0x1.8p1",
                                "+1.5", ".5", "5.", "1E5", "8.589973e9", "0.1000000000000000055511151231257827"};
  size_t nf = sizeof fixed / sizeof *fixed;
  char *dir = tu_mkdtemp();
  char *p = tu_path(dir, "num.tsv");
  FILE *f = fopen(p, "w");
  ck_assert_ptr_nonnull(f);
  fputs("v\n", f);
  char (*text)[64] = malloc((N + nf) * sizeof *text);
  uint64_t x = 88172645463325252ull;
  for (size_t i = 0; i < N; ++i) {
    x ^= x << 13, x ^= x >> 7, x ^= x << 17;
    double v = ((double)(x >> 11) / 9007199254740992.0) * pow(10.0, (double)(int)(x % 60) - 30);
    if (x & 1) v = -v;
    snprintf(text[i], sizeof text[i], fmt[(x >> 3) % 6], v);
  }
  for (size_t i = 0; i < nf; ++i) snprintf(text[N + i], sizeof text[N + i], "%s", fixed[i]);
  for (size_t i = 0; i < N + nf; ++i) fprintf(f, "%s\n", text[i]);
  ck_assert_int_eq(fclose(f), 0);
  mocap_table *t = NULL;
  mocap_error err = {0};
  ck_assert_msg(mocap_table_read(p, &t, &err) == MOCAP_OK, "%s", err.msg);
  ck_assert_int_eq(t->n_rows, N + nf);
  for (size_t i = 0; i < N + nf; ++i) {
    double want = strtod(text[i], NULL);
    ck_assert_msg(memcmp(&want, &t->data[i], sizeof want) == 0, "'%s' read as %.17g, strtod %.17g",
                  text[i], t->data[i], want);
  }
  mocap_table_destroy(&t);
  free(text);
  remove(p);
  rmdir(dir);
  free(p);
  free(dir);
}
END_TEST

static Suite *table_suite(void) {
  Suite *s = suite_create("table");
  TCase *tc = tcase_create("table");
  tcase_add_test(tc, test_round_trip_bit_exact);
  tcase_add_test(tc, test_precision);
  tcase_add_test(tc, test_from_poses_layout);
  tcase_add_test(tc, test_read_errors);
  tcase_add_test(tc, test_read_lenient_forms);
  tcase_add_test(tc, test_long_lines);
  tcase_add_test(tc, test_numbers_match_strtod);
  tcase_add_test(tc, test_write_unwritable);
  suite_add_tcase(s, tc);
  return s;
}

int main(void) { return tu_run_suite(table_suite()); }
