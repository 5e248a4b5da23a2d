/* test_batch.c: `mocap batch` and `mocap batch-merge` as a user runs them:
 * a batch of simulated recordings with a corrupt and a truncated one, the
 * summary, resume (skip, --force, changed settings), a batch killed mid-way,
 * manifest errors, directories, shards and their merge, and the solve
 * history in summary.json. */
#define _POSIX_C_SOURCE 200809L
#include <dirent.h>
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "test_util.h"

#define REC_FMT "sub-%02d_task-walk_tracksys-imu"
#define REC_FMT_1 "sub-01_task-walk_tracksys-imu"
#define N_BATCH 12
#define I_CORRUPT 5   /* 1-based recording numbers of the bad ones */
#define I_TRUNCATED 9
/* Seconds the killed batch may take to finish its first recording. */
#define KILL_WAIT_S 60.0

/* Simulates recordings 1..n as dir/sub-XX/sub-XX_..._motion.tsv (4 s, 60 Hz). */
static void simulate(const char *dir, int n) {
  for (int i = 1; i <= n; ++i) {
    char *err = NULL;
    int rc = tu_run_app(&err,
                        "simulate -q --body lower_body --duration 4 --imu-rate 60 --seed %d --stem " REC_FMT
                        " --out %s/sub-%02d",
                        i, i, dir, i);
    ck_assert_msg(rc == 0, "simulate %d: %s", i, err ? err : "");
    free(err);
  }
}

static char *rec_path(const char *dir, int i) {
  char buf[4096];
  snprintf(buf, sizeof buf, "%s/sub-%02d/" REC_FMT "_motion.tsv", dir, i, i);
  return strdup(buf);
}

/* A manifest of recordings 1..n with paths relative to the manifest. */
static char *write_manifest(const char *dir, int n) {
  char *p = tu_path(dir, "manifest.tsv");
  FILE *f = fopen(p, "w");
  ck_assert_ptr_nonnull(f);
  fprintf(f, "recording\tbody\n");
  for (int i = 1; i <= n; ++i) fprintf(f, "sub-%02d/" REC_FMT "_motion.tsv\tlower_body\n", i, i);
  fclose(f);
  return p;
}

/* Puts a non-numeric cell into line 10 of recording i. */
static void corrupt(const char *dir, int i) {
  char *p = rec_path(dir, i), *txt = tu_read_file(p);
  ck_assert_ptr_nonnull(txt);
  char *q = txt;
  for (int l = 1; l < 10; ++l) q = strchr(q, '\n') + 1;
  q[0] = 'x';
  q[1] = 'y';
  ck_assert_int_eq(tu_write_file(p, txt), 0);
  free(txt);
  free(p);
}

/* Cuts recording i in the middle of a line, half way through. */
static void truncate_rec(const char *dir, int i) {
  char *p = rec_path(dir, i), *txt = tu_read_file(p);
  ck_assert_ptr_nonnull(txt);
  size_t n = strlen(txt) / 2;
  while (txt[n] == '\n' || txt[n - 1] == '\n') ++n;
  txt[n] = '\0';
  ck_assert_int_eq(tu_write_file(p, txt), 0);
  free(txt);
  free(p);
}

/* The rows of a batch summary. */
typedef struct row {
  char rec[4096], status[32], solver[32], body[4096], output[512], message[2048];
  int iterations;
  double rate, cost, violation, wall;
} row;
#define SUMMARY_COLUMNS 11

static int read_summary(const char *path, row *rows, int cap) {
  char *txt = tu_read_file(path);
  ck_assert_msg(txt != NULL, "no %s", path);
  char *save = NULL, *line = strtok_r(txt, "\n", &save);
  ck_assert_str_eq(line, "recording\tstatus\tsolver\trate_hz\tbody\titerations\tfinal_cost\tmax_constraint_violation\t"
                         "wall_time_s\toutput\tmessage");
  int n = 0;
  while ((line = strtok_r(NULL, "\n", &save))) {
    ck_assert_int_lt(n, cap);
    row *r = &rows[n++];
    memset(r, 0, sizeof *r);
    char *cells[SUMMARY_COLUMNS];
    int k = 0;
    for (char *c = line; k < SUMMARY_COLUMNS; ++k) {
      cells[k] = c;
      char *t = strchr(c, '\t');
      if (!t) {
        ++k;
        break;
      }
      *t = '\0';
      c = t + 1;
    }
    ck_assert_msg(k == SUMMARY_COLUMNS, "summary row %d has %d columns", n, k);
    snprintf(r->rec, sizeof r->rec, "%s", cells[0]);
    snprintf(r->status, sizeof r->status, "%s", cells[1]);
    snprintf(r->solver, sizeof r->solver, "%s", cells[2]);
    r->rate = strtod(cells[3], NULL);
    snprintf(r->body, sizeof r->body, "%s", cells[4]);
    r->iterations = atoi(cells[5]);
    r->cost = strtod(cells[6], NULL);
    r->violation = strtod(cells[7], NULL);
    r->wall = strtod(cells[8], NULL);
    snprintf(r->output, sizeof r->output, "%s", cells[9]);
    snprintf(r->message, sizeof r->message, "%s", cells[10]);
  }
  free(txt);
  return n;
}

static const char *const outputs[] = {"joint_angles.tsv", "segments.tsv", "sensors.tsv", "summary.json",
                                      "fingerprint"};

static int complete(const char *out, const char *name) {
  char p[8192];
  for (size_t k = 0; k < sizeof outputs / sizeof outputs[0]; ++k) {
    snprintf(p, sizeof p, "%s/%s/%s", out, name, outputs[k]);
    if (!tu_exists(p)) return 0;
  }
  return 1;
}

static int count_status(const row *rows, int n, const char *status) {
  int c = 0;
  for (int i = 0; i < n; ++i) c += !strcmp(rows[i].status, status);
  return c;
}

static int count_tmp(const char *out) {
  DIR *d = opendir(out);
  ck_assert_ptr_nonnull(d);
  int n = 0;
  struct dirent *e;
  while ((e = readdir(d))) n += strstr(e->d_name, ".tmp-") != NULL;
  closedir(d);
  return n;
}

START_TEST(test_batch_failures_resume_force) {
  char *dir = tu_mkdtemp(), *err = NULL;
  simulate(dir, N_BATCH);
  corrupt(dir, I_CORRUPT);
  truncate_rec(dir, I_TRUNCATED);
  char *man = write_manifest(dir, N_BATCH), *out = tu_path(dir, "out");
  char *sum = tu_path(out, "batch_summary.tsv");
  row rows[N_BATCH + 2], again[N_BATCH + 2];

  ck_assert_int_eq(tu_run_app(&err, "batch %s --out %s --jobs 2 >/dev/null", man, out), 1);
  /* Not a terminal: one plain line per recording. */
  int lines = 0;
  for (const char *q = err; q && *q; ++q) lines += *q == '\n';
  ck_assert_int_eq(lines, N_BATCH);
  free(err);
  ck_assert_int_eq(read_summary(sum, rows, N_BATCH + 2), N_BATCH);
  ck_assert_int_eq(count_status(rows, N_BATCH, "ok"), N_BATCH - 2);
  ck_assert_int_eq(count_status(rows, N_BATCH, "failed"), 2);
  for (int i = 1; i <= N_BATCH; ++i) {
    const row *r = &rows[i - 1];
    char name[64];
    snprintf(name, sizeof name, REC_FMT, i);
    ck_assert_msg(strstr(r->rec, name), "row %d is %s, not in manifest order", i, r->rec);
    if (i == I_CORRUPT) {
      ck_assert_str_eq(r->status, "failed");
      ck_assert_msg(strstr(r->message, "not a number") && strstr(r->message, ":10:"), "corrupt: %s", r->message);
      ck_assert_str_eq(r->output, "");
      ck_assert(!tu_exists(out) || !complete(out, name));
    } else if (i == I_TRUNCATED) {
      ck_assert_str_eq(r->status, "failed");
      ck_assert_msg(strstr(r->message, "truncated"), "truncated: %s", r->message);
      ck_assert(!complete(out, name));
    } else {
      ck_assert_str_eq(r->status, "ok");
      ck_assert_str_eq(r->output, name);
      /* The solver, body and (auto: 60 Hz / 2) rate columns. */
      ck_assert_str_eq(r->solver, "gn");
      ck_assert_double_eq_tol(r->rate, 30.0, 1e-12);
      ck_assert_ptr_nonnull(strstr(r->body, "lower_body"));
      ck_assert_int_ge(r->iterations, 1);
      ck_assert(isfinite(r->cost) && r->cost > 0);
      ck_assert(r->violation < 1e-6);
      ck_assert(r->wall > 0);
      ck_assert_msg(complete(out, name), "%s incomplete", name);
    }
  }
  ck_assert_int_eq(count_tmp(out), 0);

  /* The batch runs the same code as `mocap solve`: the same numbers, with
   * the one thread per solve the batch sets (a threaded BLAS, such as
   * OpenBLAS's OpenMP build, adds in another order with more threads). */
  char *rec1 = rec_path(dir, 1), *solo = tu_path(dir, "solo");
  setenv("OMP_NUM_THREADS", "1", 1);
  setenv("OPENBLAS_NUM_THREADS", "1", 1);
  ck_assert_int_eq(tu_run_app(NULL, "solve -q --threads 1 --body lower_body --recording %s --out %s", rec1, solo), 0);
  unsetenv("OMP_NUM_THREADS");
  unsetenv("OPENBLAS_NUM_THREADS");
  char *sp = tu_path(solo, "summary.json"), *bp = NULL, *js = tu_read_file(sp);
  char bname[256];
  snprintf(bname, sizeof bname, REC_FMT "/summary.json", 1);
  bp = tu_path(out, bname);
  char *jb = tu_read_file(bp);
  ck_assert_ptr_nonnull(js);
  ck_assert_ptr_nonnull(jb);
  const char *a = strstr(js, "\"final_cost\""), *b = strstr(jb, "\"final_cost\"");
  ck_assert_ptr_nonnull(a);
  ck_assert_ptr_nonnull(b);
  ck_assert_int_eq(strncmp(a, b, (size_t)(strchr(a, '\n') - a)), 0);
  /* The solve history: one record per gn iteration, and the returned point. */
  const char *it = strstr(jb, "\"iterations\": ");
  int iters = atoi(it + strlen("\"iterations\": ")), recs = 0;
  for (const char *q = strstr(jb, "\"history\": ["); q && (q = strstr(q + 1, "{\"iteration\": ")); ) ++recs;
  ck_assert_int_eq(recs, iters + 1);
  ck_assert_ptr_nonnull(strstr(jb, "\"final\": true"));
  ck_assert_ptr_nonnull(strstr(jb, "\"step_size\": "));
  free(js);
  free(jb);
  free(sp);
  free(bp);
  free(solo);
  free(rec1);

  /* Rerun: the 10 are skipped with their numbers read back, the 2 retried. */
  ck_assert_int_eq(tu_run_app(NULL, "batch -q %s --out %s --jobs 2", man, out), 1);
  ck_assert_int_eq(read_summary(sum, again, N_BATCH + 2), N_BATCH);
  ck_assert_int_eq(count_status(again, N_BATCH, "skipped"), N_BATCH - 2);
  ck_assert_int_eq(count_status(again, N_BATCH, "failed"), 2);
  for (int i = 0; i < N_BATCH; ++i)
    if (!strcmp(again[i].status, "skipped")) {
      ck_assert_int_eq(again[i].iterations, rows[i].iterations);
      ck_assert_double_eq_tol(again[i].cost, rows[i].cost, 1e-12 * rows[i].cost);
    }
  /* --force redoes them. */
  ck_assert_int_eq(tu_run_app(NULL, "batch -q %s --out %s --jobs 2 --force", man, out), 1);
  ck_assert_int_eq(read_summary(sum, again, N_BATCH + 2), N_BATCH);
  ck_assert_int_eq(count_status(again, N_BATCH, "ok"), N_BATCH - 2);
  /* Changed settings change the fingerprint: nothing is skipped. */
  ck_assert_int_eq(tu_run_app(NULL, "batch -q %s --out %s --jobs 2 --rate 20", man, out), 1);
  ck_assert_int_eq(read_summary(sum, again, N_BATCH + 2), N_BATCH);
  ck_assert_int_eq(count_status(again, N_BATCH, "ok"), N_BATCH - 2);
  /* Changed input bytes too: one recording repaired, the rest skipped. */
  char cmd[8192];
  snprintf(cmd, sizeof cmd, "%s simulate -q --body lower_body --duration 4 --imu-rate 60 --seed %d --stem " REC_FMT
           " --out %s/sub-%02d", MOCAP_APP, I_CORRUPT, I_CORRUPT, dir, I_CORRUPT);
  ck_assert_int_eq(tu_run(cmd, NULL), 0);
  ck_assert_int_eq(tu_run_app(NULL, "batch -q %s --out %s --rate 20", man, out), 1);
  ck_assert_int_eq(read_summary(sum, again, N_BATCH + 2), N_BATCH);
  ck_assert_int_eq(count_status(again, N_BATCH, "skipped"), N_BATCH - 2);
  ck_assert_str_eq(again[I_CORRUPT - 1].status, "ok");
  ck_assert_str_eq(again[I_TRUNCATED - 1].status, "failed");
  free(sum);
  free(man);
  free(out);
  free(dir);
}
END_TEST

static int n_fingerprints(const char *out, int n) {
  int c = 0;
  for (int i = 1; i <= n; ++i) {
    char p[8192];
    snprintf(p, sizeof p, "%s/" REC_FMT "/fingerprint", out, i);
    c += tu_exists(p);
  }
  return c;
}

/* Starts `mocap batch MAN --out OUT --jobs 1` as a child process. */
static pid_t start_batch(const char *man, const char *out) {
  pid_t pid = fork();
  ck_assert_int_ge(pid, 0);
  if (pid == 0) {
    if (!freopen("/dev/null", "w", stderr) || !freopen("/dev/null", "w", stdout)) _exit(126);
    execl(MOCAP_APP, "mocap", "batch", man, "--out", out, "--jobs", "1", (char *)NULL);
    _exit(127);
  }
  return pid;
}

/* Polls until the first recording is complete; 0 if the batch ended first. */
static int wait_first(pid_t pid, const char *out, int n) {
  struct timespec t0, t, nap = {0, 2000000};
  clock_gettime(CLOCK_MONOTONIC, &t0);
  for (;;) {
    if (n_fingerprints(out, n) > 0) return 1;
    int status;
    if (waitpid(pid, &status, WNOHANG) == pid) return 0;
    clock_gettime(CLOCK_MONOTONIC, &t);
    ck_assert_msg((double)(t.tv_sec - t0.tv_sec) < KILL_WAIT_S, "no recording finished in %g s", KILL_WAIT_S);
    nanosleep(&nap, NULL);
  }
}

START_TEST(test_batch_killed) {
  const int n = 8;
  char *dir = tu_mkdtemp();
  simulate(dir, n);
  char *man = write_manifest(dir, n), *out = tu_path(dir, "out");
  pid_t pid = start_batch(man, out);
  int status = 0;
  ck_assert_msg(wait_first(pid, out, n), "the batch ended before it could be killed");
  kill(pid, SIGKILL);
  waitpid(pid, &status, 0);
  ck_assert(WIFSIGNALED(status));
  int done = n_fingerprints(out, n);
  ck_assert_int_ge(done, 1);
  ck_assert_int_lt(done, n);
  /* Every folder in place is complete; the rest is at most a .tmp-* folder. */
  for (int i = 1; i <= n; ++i) {
    char name[64], p[8192];
    snprintf(name, sizeof name, REC_FMT, i);
    snprintf(p, sizeof p, "%s/%s", out, name);
    if (tu_exists(p)) ck_assert_msg(complete(out, name), "%s is in place but incomplete", name);
  }
  /* The summary kept during the run is whole. */
  char *sum = tu_path(out, "batch_summary.tsv");
  row rows[16];
  if (tu_exists(sum)) {
    int k = read_summary(sum, rows, 16);
    ck_assert_int_le(k, done);
    for (int i = 0; i < k; ++i) ck_assert_str_eq(rows[i].status, "ok");
  }
  /* The rerun completes the rest, skips what was done and leaves no .tmp-*. */
  ck_assert_int_eq(tu_run_app(NULL, "batch -q %s --out %s --jobs 2", man, out), 0);
  ck_assert_int_eq(read_summary(sum, rows, 16), n);
  ck_assert_int_eq(count_status(rows, n, "skipped"), done);
  ck_assert_int_eq(count_status(rows, n, "ok"), n - done);
  for (int i = 1; i <= n; ++i) {
    char name[64];
    snprintf(name, sizeof name, REC_FMT, i);
    ck_assert_msg(complete(out, name), "%s incomplete after the rerun", name);
  }
  ck_assert_int_eq(count_tmp(out), 0);

  /* SIGINT: no new solves, the running one abandoned, the summary written
   * with the rest as interrupted (a status of its own, not failed), exit 130. */
  char *out2 = tu_path(dir, "out2");
  pid = start_batch(man, out2);
  ck_assert_msg(wait_first(pid, out2, n), "the batch ended before it could be interrupted");
  kill(pid, SIGINT);
  waitpid(pid, &status, 0);
  ck_assert(WIFEXITED(status));
  ck_assert_int_eq(WEXITSTATUS(status), 130);
  char *sum2 = tu_path(out2, "batch_summary.tsv");
  ck_assert_int_eq(read_summary(sum2, rows, 16), n);
  int ok = count_status(rows, n, "ok");
  ck_assert_int_ge(ok, 1);
  ck_assert_int_lt(ok, n);
  ck_assert_int_eq(count_status(rows, n, "interrupted"), n - ok);
  ck_assert_int_eq(count_status(rows, n, "failed"), 0);
  for (int i = 0; i < n; ++i)
    if (!strcmp(rows[i].status, "interrupted")) ck_assert_ptr_nonnull(strstr(rows[i].message, "interrupted"));
  ck_assert_int_eq(n_fingerprints(out2, n), ok);
  ck_assert_int_eq(count_tmp(out2), 0);
  free(sum2);
  free(out2);
  free(sum);
  free(man);
  free(out);
  free(dir);
}
END_TEST

START_TEST(test_manifest_errors) {
  char *dir = tu_mkdtemp(), *err = NULL, *out = tu_path(dir, "out");
  char *m = tu_path(dir, "m.tsv");
  struct {
    const char *text, *needle;
  } cases[] = {
      {"recording\tbody\tcolour\nx_motion.tsv\tlower_body\tred\n", "m.tsv:1:3: unknown column 'colour'"},
      {"body\nlower_body\n", "m.tsv:1:1: the header has no 'recording' column"},
      {"recording\n# comment\nx_motion.tsv\n", "m.tsv:1:1: the header has no 'body' column"},
      {"recording\tbody\na_motion.tsv\tlower_body\nb_motion.tsv\n", "m.tsv:3:2: expected 2 columns"},
      {"recording\tbody\trate\na_motion.tsv\tlower_body\tfast\n", "m.tsv:2:3: rate: expected a rate"},
      {"recording\tbody\tsolver\na_motion.tsv\tlower_body\tnewton\n", "m.tsv:2:3: solver: unknown solver 'newton'"},
      {"recording\tbody\n\tlower_body\n", "m.tsv:2:1: recording: empty"},
      {"recording\tbody\trecording\n", "m.tsv:1:3: column 'recording' appears twice"},
      {"recording\tbody\na/x_motion.tsv\tlower_body\na/x_motion.tsv\tlower_body\n", "m.tsv:3:1: the same recording"},
      {"", "m.tsv:1:1: empty manifest"},
  };
  for (size_t k = 0; k < sizeof cases / sizeof cases[0]; ++k) {
    ck_assert_int_eq(tu_write_file(m, cases[k].text), 0);
    ck_assert_int_eq(tu_run_app(&err, "batch %s --out %s", m, out), 1);
    tu_assert_one_line_error(err, cases[k].needle);
    free(err);
  }
  ck_assert_int_eq(tu_run_app(&err, "batch %s/none.tsv --out %s", dir, out), 1);
  tu_assert_one_line_error(err, "none.tsv: cannot read: missing");
  free(err);
  /* Usage errors. */
  ck_assert_int_eq(tu_run_app(&err, "batch %s --out %s", dir, out), 2);
  tu_assert_one_line_error(err, "--body is required with a directory");
  free(err);
  ck_assert_int_eq(tu_run_app(&err, "batch %s --out %s --shard 4/3", m, out), 2);
  tu_assert_one_line_error(err, "--shard");
  free(err);
  ck_assert_int_eq(tu_run_app(&err, "batch %s --out %s --shard 0/3", m, out), 2);
  tu_assert_one_line_error(err, "--shard");
  free(err);
  ck_assert_int_eq(tu_run_app(&err, "batch %s --out %s --max-memory -1", m, out), 2);
  tu_assert_one_line_error(err, "--max-memory");
  free(err);
  ck_assert_int_eq(tu_run_app(&err, "batch %s", m), 2);
  tu_assert_one_line_error(err, "--out is required");
  free(err);
  /* A missing recording is the recording's failure, not the manifest's. */
  ck_assert_int_eq(tu_write_file(m, "recording\tbody\nnowhere_motion.tsv\tlower_body\n"), 0);
  ck_assert_int_eq(tu_run_app(NULL, "batch -q %s --out %s", m, out), 1);
  char *sum = tu_path(out, "batch_summary.tsv");
  row rows[2];
  ck_assert_int_eq(read_summary(sum, rows, 2), 1);
  ck_assert_str_eq(rows[0].status, "failed");
  ck_assert_ptr_nonnull(strstr(rows[0].message, "nowhere_motion.tsv"));
  free(sum);
  free(m);
  free(out);
  free(dir);
}
END_TEST

START_TEST(test_shards_directory_memory) {
  const int n = 7;
  char *dir = tu_mkdtemp(), *err = NULL;
  char *data = tu_path(dir, "data");
  simulate(data, n);
  char *out = tu_path(dir, "out");
  /* A directory: every recording under it, sorted; 3 shards into one --out. */
  for (int s = 1; s <= 3; ++s)
    ck_assert_int_eq(tu_run_app(NULL, "batch -q %s --body lower_body --out %s --shard %d/3 --jobs 1", data, out, s), 0);
  row rows[16];
  int per[4] = {0};
  for (int s = 1; s <= 3; ++s) {
    char name[128];
    snprintf(name, sizeof name, "batch_summary.shard-%d-of-3.tsv", s);
    char *p = tu_path(out, name);
    per[s] = read_summary(p, rows, 16);
    /* Shard s holds recordings s, s+3, ... (1-based), in order. */
    for (int j = 0; j < per[s]; ++j) {
      char rn[64];
      snprintf(rn, sizeof rn, REC_FMT, s + 3 * j);
      ck_assert_msg(strstr(rows[j].rec, rn), "shard %d row %d is %s", s, j, rows[j].rec);
      ck_assert_str_eq(rows[j].status, "ok");
    }
    free(p);
  }
  ck_assert_int_eq(per[1] + per[2] + per[3], n);
  ck_assert_int_eq(per[1], 3);
  char *sum = tu_path(out, "batch_summary.tsv");
  ck_assert(!tu_exists(sum));
  ck_assert_int_eq(tu_run_app(NULL, "batch-merge -q %s", out), 0);
  ck_assert_int_eq(read_summary(sum, rows, 16), n);
  for (int i = 1; i <= n; ++i) {
    char rn[64];
    snprintf(rn, sizeof rn, REC_FMT, i);
    ck_assert_msg(strstr(rows[i - 1].rec, rn), "merged row %d is %s", i, rows[i - 1].rec);
  }
  /* A recording in two shards. */
  char *s1 = tu_path(out, "batch_summary.shard-1-of-3.tsv"), *s2 = tu_path(out, "batch_summary.shard-2-of-3.tsv");
  char *t1 = tu_read_file(s1), *t2 = tu_read_file(s2);
  char *dup = malloc(strlen(t1) + strlen(t2) + 1);
  strcpy(dup, t2);
  strcat(dup, strchr(t1, '\n') + 1);
  ck_assert_int_eq(tu_write_file(s2, dup), 0);
  ck_assert_int_eq(tu_run_app(&err, "batch-merge %s", out), 1);
  tu_assert_one_line_error(err, "is also in shard 1");
  free(err);
  ck_assert_int_eq(tu_write_file(s2, t2), 0);
  /* A missing shard, and shards of different N. */
  char *s3 = tu_path(out, "batch_summary.shard-3-of-3.tsv"), *s3b = tu_path(out, "batch_summary.shard-3-of-4.tsv");
  ck_assert_int_eq(rename(s3, s3b), 0);
  ck_assert_int_eq(tu_run_app(&err, "batch-merge %s", out), 1);
  tu_assert_one_line_error(err, NULL);
  free(err);
  ck_assert_int_eq(rename(s3b, s3), 0);
  ck_assert_int_eq(remove(s3), 0);
  ck_assert_int_eq(tu_run_app(&err, "batch-merge %s", out), 1);
  tu_assert_one_line_error(err, "batch_summary.shard-3-of-3.tsv: missing");
  free(err);

  /* A memory cap below one solve: they run one at a time, all ok. Not
   * converged (one iteration allowed): outputs kept, no fingerprint, exit 1. */
  char *out2 = tu_path(dir, "out2");
  ck_assert_int_eq(tu_run_app(&err, "batch -v %s --body lower_body --out %s --jobs 2 --max-memory 0.001 >/dev/null",
                              data, out2), 0);
  int starts = 0;
  for (const char *q = err; q && (q = strstr(q, "batch: start ")); ++q) {
    ++starts;
    const char *e = strstr(q, "MiB, ");
    ck_assert_ptr_nonnull(e);
    ck_assert_msg(!strncmp(e, "MiB, 0.0 MiB in use by 0 running", 32), "a solve started beside another: %.120s", q);
    /* The documented estimate: 18 MiB + steps 1550 n + min(768 MiB, steps (2150 n + 100 n^2)),
     * 121 steps, n = 14: 26.2 MiB. */
    ck_assert_msg(strstr(q, "(estimate 26.2 MiB"), "estimate: %.80s", q);
  }
  ck_assert_int_eq(starts, n);
  free(err);
  char *sum2 = tu_path(out2, "batch_summary.tsv");
  ck_assert_int_eq(read_summary(sum2, rows, 16), n);
  ck_assert_int_eq(count_status(rows, n, "ok"), n);
  ck_assert_int_eq(tu_run_app(NULL, "batch -q %s --body lower_body --out %s --max-iterations 1 --shard 1/7", data, out2), 1);
  char *sum3 = tu_path(out2, "batch_summary.shard-1-of-7.tsv");
  ck_assert_int_eq(read_summary(sum3, rows, 16), 1);
  ck_assert_str_eq(rows[0].status, "not_converged");
  char fpp[8192];
  snprintf(fpp, sizeof fpp, "%s/" REC_FMT "/fingerprint", out2, 1);
  ck_assert(!tu_exists(fpp));
  snprintf(fpp, sizeof fpp, "%s/" REC_FMT "/summary.json", out2, 1);
  ck_assert(tu_exists(fpp));

  /* A directory: any *_motion.tsv with IMU channels counts, other
   * modalities do not, and equal stems in two folders get distinct names. */
  char *d2 = tu_path(dir, "d2");
  const char *sfx[3] = {"_motion.tsv", "_channels.tsv", "_motion.json"};
  const char *dst[3] = {"d2/imu/sub-99_task-walk", "d2/a/" REC_FMT_1, "d2/b/" REC_FMT_1};
  char cmd[8192];
  snprintf(cmd, sizeof cmd, "mkdir -p %s/imu %s/a %s/b %s/omc", d2, d2, d2, d2);
  ck_assert_int_eq(tu_run(cmd, NULL), 0);
  for (int k = 0; k < 3; ++k)
    for (int f = 0; f < 3; ++f) {
      char src[8192], to[8192];
      snprintf(src, sizeof src, "%s/sub-01/" REC_FMT_1 "%s", data, sfx[f]);
      snprintf(to, sizeof to, "%s/%s%s", dir, dst[k], sfx[f]);
      char *txt = tu_read_file(src);
      ck_assert_ptr_nonnull(txt);
      ck_assert_int_eq(tu_write_file(to, txt), 0);
      free(txt);
    }
  snprintf(cmd, sizeof cmd, "%s/omc/sub-01_task-walk_tracksys-omc_motion.tsv", d2);
  ck_assert_int_eq(tu_write_file(cmd, "1\t2\t3\n"), 0);
  snprintf(cmd, sizeof cmd, "%s/omc/sub-01_task-walk_tracksys-omc_channels.tsv", d2);
  ck_assert_int_eq(tu_write_file(cmd, "name\tcomponent\ttype\ttracked_point\tunits\n"
                                      "a_x\tx\tPOS\ta\tm\na_y\ty\tPOS\ta\tm\na_z\tz\tPOS\ta\tm\n"), 0);
  char *out3 = tu_path(dir, "out3");
  ck_assert_int_eq(tu_run_app(NULL, "batch -q %s --body lower_body --out %s", d2, out3), 0);
  char *sum4 = tu_path(out3, "batch_summary.tsv");
  ck_assert_int_eq(read_summary(sum4, rows, 16), 3);
  ck_assert_ptr_nonnull(strstr(rows[0].rec, "/a/" REC_FMT_1));
  ck_assert_ptr_nonnull(strstr(rows[1].rec, "/b/" REC_FMT_1));
  ck_assert_ptr_nonnull(strstr(rows[2].rec, "/imu/sub-99_task-walk_motion.tsv"));
  ck_assert_str_eq(rows[2].output, "sub-99_task-walk");
  ck_assert_int_eq(strncmp(rows[0].output, REC_FMT_1 "-", strlen(REC_FMT_1) + 1), 0);
  ck_assert_int_eq(strncmp(rows[1].output, REC_FMT_1 "-", strlen(REC_FMT_1) + 1), 0);
  ck_assert_str_ne(rows[0].output, rows[1].output);
  for (int k = 0; k < 3; ++k) ck_assert(complete(out3, rows[k].output));
  free(sum4);
  free(out3);
  free(d2);
  free(sum3);
  free(sum2);
  free(out2);
  free(t1);
  free(t2);
  free(dup);
  free(s1);
  free(s2);
  free(s3);
  free(s3b);
  free(sum);
  free(out);
  free(data);
  free(dir);
}
END_TEST

/* On a terminal (script(1) gives the batch a pseudo-terminal): a failure's
 * reason is printed on a line of its own above the progress bar, and the
 * bar is drawn again below it, so the reason is never overwritten. */
START_TEST(test_failures_above_the_bar) {
  if (tu_run("command -v script >/dev/null 2>&1", NULL) != 0) {
    tu_skip("script(1) is not installed (util-linux): no pseudo-terminal for the progress bar");
    return;
  }
  char *dir = tu_mkdtemp();
  simulate(dir, 3);
  corrupt(dir, 2);
  char *man = write_manifest(dir, 3), *out = tu_path(dir, "out"), *log = tu_path(dir, "tty.txt");
  char cmd[16384];
  snprintf(cmd, sizeof cmd, "script -qec \"%s batch %s --out %s --jobs 1\" /dev/null > %s 2>&1", MOCAP_APP, man, out, log);
  ck_assert_int_eq(tu_run(cmd, NULL), 1);
  char *txt = tu_read_file(log);
  ck_assert_ptr_nonnull(txt);
  char name[64];
  snprintf(name, sizeof name, "batch: failed " REC_FMT ": ", 2);
  const char *f = strstr(txt, name);
  ck_assert_msg(f != NULL, "no failure line '%s' in:\n%s", name, txt);
  /* Its line: cleared before, the reason in full, ended by a newline with
   * no bar drawn over it. */
  ck_assert_msg(f - txt >= 4 && !strncmp(f - 4, "\r\033[K", 4), "the failure line does not start a cleared line");
  const char *nl = strchr(f, '\n');
  ck_assert_ptr_nonnull(nl);
  char line[4096];
  snprintf(line, sizeof line, "%.*s", (int)(nl - f), f);
  ck_assert_msg(strstr(line, ":10:") && strstr(line, "not a number"), "reason: %s", line);
  ck_assert_msg(!strchr(line, '[') && !strstr(line, "\033"), "the bar is drawn over the reason: %s", line);
  /* The bar goes on below it, to the end. */
  ck_assert_msg(strstr(nl, "] 3/3 done, 1 failed"), "no bar after the failure:\n%s", nl);
  free(txt);
  free(log);
  free(out);
  free(man);
  free(dir);
}
END_TEST

static Suite *suite(void) {
  Suite *s = suite_create("batch");
  TCase *tc = tcase_create("batch");
  tcase_set_timeout(tc, 240);
  tcase_add_test(tc, test_batch_failures_resume_force);
  tcase_add_test(tc, test_batch_killed);
  tcase_add_test(tc, test_manifest_errors);
  tcase_add_test(tc, test_shards_directory_memory);
  tcase_add_test(tc, test_failures_above_the_bar);
  suite_add_tcase(s, tc);
  return s;
}

int main(void) { return tu_run_suite(suite()); }
