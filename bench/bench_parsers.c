/* bench_parsers.c: the parsers' time on large inputs (issue 14's D7 table):
 * a body of 10^4 and 10^5 segments (a chain, every segment with a sensor up
 * to the sensor limit), a recording of 10^5 channels (channels.tsv and three
 * rows of motion.tsv), a table of 10^5 columns, a mapping of 10^5 lines, an
 * IMUMappings.xml of 10^5 entries, and a BVH of 10^4 joints. Each input is
 * written once to a scratch folder and read REPEAT times; the table has the
 * median wall time and the CPU time of that run. Every row must stay under
 * 1 s (docs/hardening.md); before the name look-ups were hashed, several
 * took a minute or more.
 *
 *   bench_parsers [--repeat N] [--scale K]   (K multiplies every size; 1) */
#define _POSIX_C_SOURCE 200809L
#include <mocap/mocap.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#define REPEAT 3
#define LIMIT_S 1.0

static double wall(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

static double cpu(void) {
  struct timespec t;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

static FILE *open_w(const char *path) {
  FILE *f = fopen(path, "w");
  if (!f) {
    perror(path);
    exit(1);
  }
  return f;
}

static void write_body(const char *path, size_t n) {
  FILE *f = open_w(path);
  size_t ns = n < MOCAP_BODY_MAX_SENSORS ? n : MOCAP_BODY_MAX_SENSORS;
  fprintf(f, "{\"name\": \"chain\", \"segments\": [");
  for (size_t i = 0; i < n; ++i) fprintf(f, "%s{\"name\": \"seg%zu\", \"radius\": 0.05}", i ? ", " : "", i);
  fprintf(f, "],\n\"joints\": [");
  for (size_t i = 1; i < n; ++i)
    fprintf(f, "%s{\"name\": \"j%zu\", \"parent\": \"seg%zu\", \"child\": \"seg%zu\", \"parent_offset\": [0, 0, -0.01], "
               "\"child_offset\": [0, 0, 0], \"type\": \"%s\", \"axis\": [0, 1, 0]}",
            i > 1 ? ", " : "", i, i - 1, i, i % 2 ? "hinge" : "ball");
  fprintf(f, "],\n\"sensors\": [");
  for (size_t i = 0; i < ns; ++i)
    fprintf(f, "%s{\"name\": \"imu%zu\", \"segment\": \"seg%zu\", \"offset\": [0, 0.05, 0], \"orientation\": [1, 0, 0, 0], "
               "\"orientation_sigma\": 0.05, \"offset_sigma\": 0.01}",
            i ? ", " : "", i, i * (n / ns));
  fprintf(f, "]}\n");
  fclose(f);
}

/* n channels: ORNT quaternions of n/4 tracked points (a reference system),
 * read by mocap_channels_load. */
static void write_recording(const char *dir, size_t n) {
  char p[4096];
  snprintf(p, sizeof p, "%s/big_channels.tsv", dir);
  FILE *f = open_w(p);
  static const char *const comp[4] = {"quat_w", "quat_x", "quat_y", "quat_z"};
  fprintf(f, "name\tcomponent\ttype\ttracked_point\tunits\n");
  for (size_t c = 0; c < n; ++c) fprintf(f, "p%zu_%s\t%s\tORNT\tp%zu\tn/a\n", c / 4, comp[c % 4], comp[c % 4], c / 4);
  fclose(f);
  snprintf(p, sizeof p, "%s/big_motion.json", dir);
  f = open_w(p);
  fprintf(f, "{\"SamplingFrequency\": 100}\n");
  fclose(f);
  snprintf(p, sizeof p, "%s/big_motion.tsv", dir);
  f = open_w(p);
  for (int r = 0; r < 3; ++r)
    for (size_t c = 0; c < n; ++c) fprintf(f, c + 1 < n ? "%.6f\t" : "%.6f\n", c % 4 ? 0.0 : 1.0);
  fclose(f);
}

static void write_table(const char *path, size_t n) {
  FILE *f = open_w(path);
  for (size_t c = 0; c < n; ++c) fprintf(f, c + 1 < n ? "col%zu\t" : "col%zu\n", c);
  for (int r = 0; r < 3; ++r)
    for (size_t c = 0; c < n; ++c) fprintf(f, c + 1 < n ? "%.17g\t" : "%.17g\n", 0.1 * (double)c + r);
  fclose(f);
}

static void write_mapping(const char *path, size_t n, int xml) {
  FILE *f = open_w(path);
  if (xml) fprintf(f, "<?xml version=\"1.0\"?>\n<OpenSimDocument>\n<IMUPlacer>\n<ExperimentalSensors>\n");
  for (size_t i = 0; i < n; ++i) {
    if (xml)
      fprintf(f, "<ExperimentalSensor name=\"_%08zX\">\n\t<name_in_model>s%zu_imu</name_in_model>\n</ExperimentalSensor>\n",
              i, i);
    else
      fprintf(f, "%08zX\ts%zu_imu\n", i, i);
  }
  if (xml) fprintf(f, "</ExperimentalSensors>\n</IMUPlacer>\n</OpenSimDocument>\n");
  fclose(f);
}

/* A chain of n joints (deeper than the reader's limit of 256 is refused, so
 * a root with n/200 chains of 200). */
static void write_bvh(const char *path, size_t n) {
  FILE *f = open_w(path);
  const size_t depth = 200, chains = n / depth;
  fprintf(f, "HIERARCHY\nROOT root\n{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n");
  for (size_t c = 0; c < chains; ++c) {
    for (size_t d = 0; d < depth; ++d) fprintf(f, "JOINT c%zu_%zu\n{\nOFFSET 0 1 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n", c, d);
    fprintf(f, "End Site\n{\nOFFSET 0 1 0\n}\n");
    for (size_t d = 0; d < depth; ++d) fprintf(f, "}\n");
  }
  fprintf(f, "}\nMOTION\nFrames: 2\nFrame Time: 0.01\n");
  for (int r = 0; r < 2; ++r) {
    fprintf(f, "0 0 0 0 0 0");
    for (size_t j = 0; j < chains * depth; ++j) fprintf(f, " 1 2 3");
    fprintf(f, "\n");
  }
  fclose(f);
}

typedef int (*load_fn)(const char *path);

static int load_body(const char *p) {
  mocap_body *b = NULL;
  mocap_error e;
  int st = mocap_body_load(p, &b, &e);
  if (st) fprintf(stderr, "bench_parsers: %s\n", e.msg);
  mocap_body_destroy(&b);
  return st;
}
static int load_channels(const char *p) {
  mocap_channels *c = NULL;
  mocap_error e;
  int st = mocap_channels_load(p, &c, &e);
  if (st) fprintf(stderr, "bench_parsers: %s\n", e.msg);
  mocap_channels_destroy(&c);
  return st;
}
static int load_table(const char *p) {
  mocap_table *t = NULL;
  mocap_error e;
  int st = mocap_table_read(p, &t, &e);
  if (st) fprintf(stderr, "bench_parsers: %s\n", e.msg);
  mocap_table_destroy(&t);
  return st;
}
static int load_mapping(const char *p) {
  mocap_import_mapping *m = NULL;
  mocap_error e;
  int st = mocap_import_mapping_load(p, &m, &e);
  if (st) fprintf(stderr, "bench_parsers: %s\n", e.msg);
  mocap_import_mapping_destroy(&m);
  return st;
}
static int load_bvh(const char *p) {
  mocap_bvh *b = NULL;
  mocap_error e;
  int st = mocap_bvh_load(p, &b, &e);
  if (st) fprintf(stderr, "bench_parsers: %s\n", e.msg);
  mocap_bvh_destroy(&b);
  return st;
}

static int cmp(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return (x > y) - (x < y);
}

static int row(const char *what, const char *before, const char *path, load_fn fn, int repeat) {
  double w[16] = {0}, c[16] = {0};
  struct stat st;
  stat(path, &st);
  for (int i = 0; i < repeat; ++i) {
    double w0 = wall(), c0 = cpu();
    if (fn(path)) return 1;
    w[i] = wall() - w0;
    c[i] = cpu() - c0;
  }
  double ws[16];
  memcpy(ws, w, sizeof w);
  qsort(ws, (size_t)repeat, sizeof *ws, cmp);
  double med = ws[repeat / 2], cm = 0;
  for (int i = 0; i < repeat; ++i)
    if (w[i] == med) cm = c[i];
  printf("| %-34s | %8.1f | %8.3f | %8.3f | %-4s | %-28s |\n", what, (double)st.st_size / 1e6, med, cm,
         med < LIMIT_S ? "yes" : "NO", before);
  return med < LIMIT_S ? 0 : 2;
}

int main(int argc, char **argv) {
  int repeat = REPEAT;
  double scale = 1;
  for (int i = 1; i < argc; ++i) {
    if (!strcmp(argv[i], "--repeat") && i + 1 < argc) repeat = atoi(argv[++i]);
    else if (!strcmp(argv[i], "--scale") && i + 1 < argc) scale = atof(argv[++i]);
    else {
      fprintf(stderr, "usage: bench_parsers [--repeat N] [--scale K]\n");
      return 2;
    }
  }
  if (repeat < 1 || repeat > 15 || !(scale > 0)) return 2;
  char dir[] = "/tmp/mocap-bench-parsers-XXXXXX";
  if (!mkdtemp(dir)) return 1;
  const size_t k4 = (size_t)(1e4 * scale), k5 = (size_t)(1e5 * scale);
  char p[6][4200];
  snprintf(p[0], sizeof p[0], "%s/body4.json", dir);
  snprintf(p[1], sizeof p[1], "%s/body5.json", dir);
  snprintf(p[2], sizeof p[2], "%s/big_motion.tsv", dir);
  snprintf(p[3], sizeof p[3], "%s/table.tsv", dir);
  snprintf(p[4], sizeof p[4], "%s/map.tsv", dir);
  snprintf(p[5], sizeof p[5], "%s/IMUMappings.xml", dir);
  char bvh[4200];
  snprintf(bvh, sizeof bvh, "%s/big.bvh", dir);
  write_body(p[0], k4);
  write_body(p[1], k5);
  write_recording(dir, k5);
  write_table(p[3], k5);
  write_mapping(p[4], k5, 0);
  write_mapping(p[5], k5, 1);
  write_bvh(bvh, k4);
  char l[6][96];
  snprintf(l[0], sizeof l[0], "body, %zu segments", k4);
  snprintf(l[1], sizeof l[1], "body, %zu segments", k5);
  snprintf(l[2], sizeof l[2], "channels.tsv, %zu channels", k5);
  snprintf(l[3], sizeof l[3], "table, %zu columns", k5);
  snprintf(l[4], sizeof l[4], "mapping, %zu lines", k5);
  snprintf(l[5], sizeof l[5], "IMUMappings.xml, %zu entries", k5);
  char lb[96];
  snprintf(lb, sizeof lb, "BVH, %zu joints", (k4 / 200) * 200 + 1);
  printf("median of %d reads (wall s) and the CPU s of that read; limit %.0f s\n\n", repeat, LIMIT_S);
  printf("| %-34s | %8s | %8s | %8s | %-4s | %-28s |\n", "input", "MB", "wall s", "CPU s", "< 1s", "issue 14 (before)");
  printf("|%s|%s|%s|%s|%s|%s|\n", "------------------------------------", "----------", "----------", "----------",
         "------", "------------------------------");
  int bad = 0;
  bad |= row(l[0], "2 s", p[0], load_body, repeat);
  bad |= row(l[1], "> 60 s", p[1], load_body, repeat);
  bad |= row(l[2], "> 60 s", p[2], load_channels, repeat);
  bad |= row(l[3], "23 s", p[3], load_table, repeat);
  bad |= row(l[4], "53 s", p[4], load_mapping, repeat);
  bad |= row(l[5], "> 60 s", p[5], load_mapping, repeat);
  bad |= row(lb, "(not measured)", bvh, load_bvh, repeat);
  char cmd[4200];
  snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
  if (system(cmd) != 0) fprintf(stderr, "bench_parsers: could not remove %s\n", dir);
  return bad;
}
