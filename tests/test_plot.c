/* test_plot.c: `mocap plot angles|stick|convergence`. Each kind writes a
 * non-empty file of the type its extension names (PNG signature, SVG root
 * element, PDF header); bad inputs give the one-line error and leave no
 * output file (and no temporary file) behind. Inputs come from `mocap
 * simulate` (truth tables have the layouts of `mocap solve`'s) and from a
 * summary.json written here. */
#define _GNU_SOURCE
#include <dirent.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <mocap/mocap.h>

#include "test_util.h"

static char *dir;       /* scratch folder with a simulated walk in sim/ */

static void setup_once(void) {
  dir = tu_mkdtemp();
  char *err = NULL;
  ck_assert_int_eq(tu_run_app(&err, "simulate -q --body lower_body --motion walk --duration 5 --imu-rate 60 --seed 4 --out %s/sim", dir), 0);
  free(err);
}

static char *path(const char *name) { return tu_path(dir, name); }

/* Reads the first bytes of a file; NULL if it is missing or empty. */
static char *head(const char *p, size_t *len) {
  FILE *f = fopen(p, "rb");
  if (!f) return NULL;
  char *b = calloc(1, 4097);
  *len = fread(b, 1, 4096, f);
  fclose(f);
  if (*len == 0) {
    free(b);
    return NULL;
  }
  return b;
}

static void assert_png(const char *p) {
  size_t n;
  char *b = head(p, &n);
  ck_assert_msg(b != NULL, "%s missing or empty", p);
  ck_assert_uint_gt(n, 1000);
  ck_assert_msg(memcmp(b, "\x89PNG\r\n\x1a\n", 8) == 0, "%s is not a PNG", p);
  free(b);
}

static void assert_svg(const char *p) {
  size_t n;
  char *b = head(p, &n);
  ck_assert_msg(b != NULL, "%s missing or empty", p);
  ck_assert_msg(strstr(b, "<svg") != NULL, "%s has no <svg root element", p);
  free(b);
  char *all = tu_read_file(p);
  ck_assert_ptr_nonnull(strstr(all, "</svg>"));
  free(all);
}

static void assert_pdf(const char *p) {
  size_t n;
  char *b = head(p, &n);
  ck_assert_msg(b != NULL, "%s missing or empty", p);
  ck_assert_msg(memcmp(b, "%PDF-", 5) == 0, "%s is not a PDF", p);
  free(b);
  /* Complete: the trailer's end-of-file marker is there. */
  FILE *f = fopen(p, "rb");
  char tail[64] = {0};
  fseek(f, -(long)(sizeof tail - 1), SEEK_END);
  size_t got = fread(tail, 1, sizeof tail - 1, f);
  fclose(f);
  ck_assert_uint_gt(got, 0);
  ck_assert_msg(memmem(tail, got, "%%EOF", 5) != NULL, "%s has no %%%%EOF trailer", p);
}

/* No file of dir's top level contains ".tmp." (a figure left half-written). */
static void assert_no_temporaries(void) {
  DIR *d = opendir(dir);
  ck_assert_ptr_nonnull(d);
  struct dirent *e;
  while ((e = readdir(d)))
    ck_assert_msg(!strstr(e->d_name, ".tmp."), "temporary file left: %s", e->d_name);
  closedir(d);
}

/* Runs `mocap <cmd>`, expects exit status want, the one-line error with
 * needle in it, and no dir/out_name. */
static void assert_fails(int want, const char *needle, const char *out_name, const char *cmd) {
  char *err = NULL;
  ck_assert_int_eq(tu_run_app(&err, "%s", cmd), want);
  tu_assert_one_line_error(err, needle);
  free(err);
  char *o = path(out_name);
  ck_assert_msg(!tu_exists(o), "%s written although the input was bad", o);
  free(o);
  assert_no_temporaries();
}

START_TEST(test_angles) {
  setup_once();
  char *err = NULL;
  const char *ext[3] = {"png", "svg", "pdf"};
  for (int i = 0; i < 3; ++i) {
    ck_assert_int_eq(tu_run_app(&err, "plot angles -q --angles %s/sim/truth_joint_angles.tsv --reference %s/sim/truth_joint_angles.tsv --out %s/angles.%s",
                                dir, dir, dir, ext[i]),
                     0);
    free(err);
  }
  char *p = path("angles.png");
  assert_png(p);
  free(p);
  p = path("angles.svg");
  assert_svg(p);
  free(p);
  p = path("angles.pdf");
  assert_pdf(p);
  free(p);
  /* A subset of joints, no reference. */
  ck_assert_int_eq(tu_run_app(&err, "plot angles -q --angles %s/sim/truth_joint_angles.tsv --joints r_knee,l_knee --out %s/knees.png", dir, dir), 0);
  free(err);
  p = path("knees.png");
  assert_png(p);
  free(p);
  assert_no_temporaries();
}
END_TEST

START_TEST(test_angles_errors) {
  setup_once();
  char *t = path("sim/truth_joint_angles.tsv");
  char cmd[8192];
  /* Unknown joint. */
  snprintf(cmd, sizeof cmd, "plot angles --angles %s --joints r_knee,r_elbow --out %s/a1.png", t, dir);
  assert_fails(1, "joint 'r_elbow'", "a1.png", cmd);
  /* Missing column: a table with r_knee.flexion but no r_knee.abduction. */
  char *bad = path("bad_angles.tsv");
  ck_assert_int_eq(tu_write_file(bad, "time\tr_knee.flexion\tr_knee.rotation\n0\t1\t2\n0.1\t2\t3\n"), 0);
  snprintf(cmd, sizeof cmd, "plot angles --angles %s --out %s/a2.png", bad, dir);
  assert_fails(1, "missing column 'r_knee.abduction'", "a2.png", cmd);
  /* A reference without the joint. */
  snprintf(cmd, sizeof cmd, "plot angles --angles %s --reference %s --out %s/a3.png", t, bad, dir);
  assert_fails(1, "bad_angles.tsv", "a3.png", cmd);
  /* No time column. */
  ck_assert_int_eq(tu_write_file(bad, "t\tr_knee.flexion\tr_knee.abduction\tr_knee.rotation\n0\t1\t2\t3\n"), 0);
  snprintf(cmd, sizeof cmd, "plot angles --angles %s --out %s/a4.png", bad, dir);
  assert_fails(1, "missing column 'time'", "a4.png", cmd);
  /* Bad extension: a usage error. */
  snprintf(cmd, sizeof cmd, "plot angles --angles %s --out %s/a5.jpg", t, dir);
  assert_fails(2, "a5.jpg", "a5.jpg", cmd);
  /* A missing file. */
  snprintf(cmd, sizeof cmd, "plot angles --angles %s/none.tsv --out %s/a6.png", dir, dir);
  assert_fails(1, "none.tsv", "a6.png", cmd);
  /* Unknown kind. */
  snprintf(cmd, sizeof cmd, "plot bars --out %s/a7.png", dir);
  assert_fails(2, "unknown kind 'bars'", "a7.png", cmd);
  free(bad);
  free(t);
}
END_TEST

START_TEST(test_stick) {
  setup_once();
  char *err = NULL;
  ck_assert_int_eq(tu_run_app(&err, "plot stick -q --body lower_body --segments %s/sim/truth_segments.tsv --out %s/stick.png", dir, dir), 0);
  free(err);
  ck_assert_int_eq(tu_run_app(&err, "plot stick -q --body lower_body --segments %s/sim/truth_segments.tsv --times 3,3.5,4,4.5 --out %s/stick.svg",
                              dir, dir),
                   0);
  free(err);
  ck_assert_int_eq(tu_run_app(&err, "plot stick -q --body lower_body --segments %s/sim/truth_segments.tsv --every 0.5 --out %s/stick.pdf", dir, dir), 0);
  free(err);
  /* Poses only, evenly spaced, whatever the positions. */
  ck_assert_int_eq(tu_run_app(&err, "plot stick -q --body lower_body --segments %s/sim/truth_segments.tsv --spacing 0.7 --out %s/stick_spaced.png", dir, dir), 0);
  free(err);
  char *p = path("stick_spaced.png");
  assert_png(p);
  free(p);
  p = path("stick.png");
  assert_png(p);
  free(p);
  p = path("stick.svg");
  assert_svg(p);
  free(p);
  p = path("stick.pdf");
  assert_pdf(p);
  free(p);

  char cmd[8192];
  snprintf(cmd, sizeof cmd, "plot stick --body lower_body --segments %s/sim/truth_segments.tsv --times 1,99 --out %s/s1.png", dir, dir);
  assert_fails(1, "99 s is outside", "s1.png", cmd);
  /* A pose table without the feet. */
  char *bad = path("bad_segments.tsv");
  ck_assert_int_eq(tu_write_file(bad, "time\tpelvis.px\tpelvis.py\tpelvis.pz\tpelvis.qw\tpelvis.qx\tpelvis.qy\tpelvis.qz\n0\t0\t0\t1\t1\t0\t0\t0\n"), 0);
  snprintf(cmd, sizeof cmd, "plot stick --body lower_body --segments %s --out %s/s2.png", bad, dir);
  assert_fails(1, "missing column 'r_upper_leg.qw'", "s2.png", cmd);
  snprintf(cmd, sizeof cmd, "plot stick --body lower_body --segments %s/sim/truth_segments.tsv --every -1 --out %s/s3.png", dir, dir);
  assert_fails(2, "--every", "s3.png", cmd);
  snprintf(cmd, sizeof cmd, "plot stick --body lower_body --segments %s/sim/truth_segments.tsv --spacing 0 --out %s/s5.png", dir, dir);
  assert_fails(2, "--spacing", "s5.png", cmd);
  snprintf(cmd, sizeof cmd, "plot stick --body lower_body --segments %s/sim/truth_segments.tsv --out %s/s4.gif", dir, dir);
  assert_fails(2, "s4.gif", "s4.gif", cmd);
  free(bad);
}
END_TEST

START_TEST(test_convergence) {
  setup_once();
  char *s = path("summary.json");
  ck_assert_int_eq(tu_write_file(s, "{\"solver\": \"gn\", \"iterations\": 3, \"history\": [\n"
                                    " {\"iteration\":0,\"cost\":9.4e5,\"max_constraint_violation\":0.31,\"step_norm\":0,\"step_size\":0,\"time_s\":0.01},\n"
                                    " {\"iteration\":1,\"cost\":2.1e4,\"max_constraint_violation\":1.2e-3,\"step_norm\":3.2,\"step_size\":1,\"time_s\":0.1},\n"
                                    " {\"iteration\":2,\"cost\":260.5,\"max_constraint_violation\":4e-7,\"step_norm\":0.4,\"step_size\":1,\"time_s\":0.2},\n"
                                    " {\"iteration\":3,\"cost\":199.3,\"max_constraint_violation\":0,\"step_norm\":1e-4,\"step_size\":1,\"time_s\":0.3}]}\n"),
                   0);
  char *err = NULL;
  const char *ext[3] = {"png", "svg", "pdf"};
  for (int i = 0; i < 3; ++i) {
    ck_assert_int_eq(tu_run_app(&err, "plot convergence -q --summary %s --out %s/conv.%s", s, dir, ext[i]), 0);
    free(err);
  }
  char *p = path("conv.png");
  assert_png(p);
  free(p);
  p = path("conv.svg");
  assert_svg(p);
  free(p);
  p = path("conv.pdf");
  assert_pdf(p);
  free(p);

  char cmd[8192];
  ck_assert_int_eq(tu_write_file(s, "{\"solver\": \"gn\", \"iterations\": 3}\n"), 0);
  snprintf(cmd, sizeof cmd, "plot convergence --summary %s --out %s/c1.png", s, dir);
  assert_fails(1, "no \"history\" array", "c1.png", cmd);
  ck_assert_int_eq(tu_write_file(s, "{\"history\": [{\"iteration\":0,\"cost\":1,\"max_constraint_violation\":1},{\"iteration\":1,\"max_constraint_violation\":1}]}\n"), 0);
  snprintf(cmd, sizeof cmd, "plot convergence --summary %s --out %s/c2.png", s, dir);
  assert_fails(1, "history[1]: missing or non-numeric 'cost'", "c2.png", cmd);
  ck_assert_int_eq(tu_write_file(s, "{\"history\": []}\n"), 0);
  snprintf(cmd, sizeof cmd, "plot convergence --summary %s --out %s/c3.png", s, dir);
  assert_fails(1, "empty", "c3.png", cmd);
  ck_assert_int_eq(tu_write_file(s, "{\"history\": [\n{\"iteration\": 0,,}]}\n"), 0);
  assert_fails(1, "summary.json:2: JSON syntax error", "c3.png", cmd);
  snprintf(cmd, sizeof cmd, "plot convergence --summary %s --out %s/c4.txt", s, dir);
  assert_fails(2, "c4.txt", "c4.txt", cmd);
  free(s);
}
END_TEST

int main(void) {
  Suite *s = suite_create("plot");
  TCase *tc = tcase_create("plot");
  tcase_set_timeout(tc, 120);
  tcase_add_test(tc, test_angles);
  tcase_add_test(tc, test_angles_errors);
  tcase_add_test(tc, test_stick);
  tcase_add_test(tc, test_convergence);
  suite_add_tcase(s, tc);
  return tu_run_suite(s);
}
