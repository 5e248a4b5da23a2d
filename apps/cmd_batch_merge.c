/* cmd_batch_merge.c: `mocap batch-merge DIR` (docs/batch.md): the shard
 * summaries of `mocap batch --shard I/N` merged into one batch_summary.tsv,
 * in manifest order. */
#define _GNU_SOURCE
#include <dirent.h>
#include <errno.h>
#include <getopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "app.h"
#include "batch.h"

typedef struct merge_row {
  char *line;     /* the row as written (without its newline) */
  char *rec;      /* its recording cell (points into a copy) */
  size_t key;     /* manifest index: row j of shard i is j N + i - 1 */
  int shard, lineno;
  int bad;        /* failed or not_converged */
} merge_row;

static int cmp_rows(const void *a, const void *b) {
  const merge_row *x = a, *y = b;
  return x->key < y->key ? -1 : x->key > y->key;
}

static int cmp_rec(const void *a, const void *b) {
  const merge_row *x = *(merge_row *const *)a, *y = *(merge_row *const *)b;
  return strcmp(x->rec, y->rec);
}

static void merge_help(void) {
  printf(
      "usage: mocap batch-merge DIR\n\n"
      "Merges DIR/batch_summary.shard-I-of-N.tsv (I = 1..N, from `mocap batch --shard`)\n"
      "into DIR/batch_summary.tsv, in manifest order. Fails if a shard is missing, the\n"
      "shards disagree on N, or a recording appears twice.\n"
      "Exit status 0 if every recording is ok or skipped, 1 otherwise.\n");
}

int cmd_batch_merge(int argc, char **argv) {
  static const struct option longopts[] = {APP_COMMON_LONGOPTS, {0, 0, 0, 0}};
  int c;
  optind = 1;
  opterr = 0;
  while ((c = getopt_long(argc, argv, ":hqv", longopts, NULL)) != -1) {
    switch (c) { APP_COMMON_CASES("batch-merge", merge_help) }
  }
  if (optind >= argc) return app_usage("batch-merge", "a directory is required");
  if (optind + 1 < argc) return app_usage("batch-merge", "unexpected argument '%s'", argv[optind + 1]);
  const char *dir = argv[optind];
  DIR *d = opendir(dir);
  if (!d) return app_failf("%s: cannot read the directory: %s", dir, strerror(errno));
  /* The shards present: file names, N and I. */
  unsigned n_shards = 0;
  char *seen = NULL;
  char first[512] = "";
  int rc = APP_EXIT_OK;
  struct dirent *e;
  while (rc == APP_EXIT_OK && (e = readdir(d))) {
    unsigned i, n;
    int used = 0;
    if (sscanf(e->d_name, "batch_summary.shard-%u-of-%u.tsv%n", &i, &n, &used) != 2 ||
        used != (int)strlen(e->d_name))
      continue;
    if (n < 1 || i < 1 || i > n || n > 1000000) {
      rc = app_failf("%s/%s: not a shard name I-of-N with 1 <= I <= N", dir, e->d_name);
    } else if (!n_shards) {
      n_shards = n;
      snprintf(first, sizeof first, "%s", e->d_name);
      seen = calloc(n + 1, 1);
      if (!seen) rc = app_failf("%s: out of memory", dir);
    } else if (n != n_shards) {
      rc = app_failf("%s/%s: shard of %u, but %s is a shard of %u", dir, e->d_name, n, first, n_shards);
    }
    if (rc == APP_EXIT_OK) seen[i] = 1;
  }
  closedir(d);
  if (rc == APP_EXIT_OK && !n_shards) rc = app_failf("%s: no batch_summary.shard-I-of-N.tsv to merge", dir);
  for (unsigned i = 1; rc == APP_EXIT_OK && i <= n_shards; ++i)
    if (!seen[i])
      rc = app_failf("%s/batch_summary.shard-%u-of-%u.tsv: missing (the shard set is incomplete)", dir, i, n_shards);
  free(seen);
  if (rc) return rc;

  merge_row *rows = NULL;
  size_t n_rows = 0, cap = 0;
  char path[4200];
  for (unsigned i = 1; rc == APP_EXIT_OK && i <= n_shards; ++i) {
    snprintf(path, sizeof path, "%s/batch_summary.shard-%u-of-%u.tsv", dir, i, n_shards);
    char *txt = app_read_all(path, NULL);
    if (!txt) {
      rc = app_failf("%s: cannot read: %s", path, strerror(errno));
      break;
    }
    char *save = NULL, *line = strtok_r(txt, "\n", &save);
    if (!line || strncmp(line, BATCH_SUMMARY_HEADER, strlen(BATCH_SUMMARY_HEADER) - 1) || line[strlen(BATCH_SUMMARY_HEADER) - 1]) {
      rc = app_failf("%s:1: not a batch summary (expected the header '%.*s')", path,
                     (int)strlen(BATCH_SUMMARY_HEADER) - 1, BATCH_SUMMARY_HEADER);
      free(txt);
      break;
    }
    int lineno = 1;
    size_t j = 0;
    while ((line = strtok_r(NULL, "\n", &save))) {
      ++lineno;
      char *tab = strchr(line, '\t');
      char *st = tab ? tab + 1 : NULL, *tab2 = st ? strchr(st, '\t') : NULL;
      int tabs = 0;
      for (const char *q = line; *q; ++q) tabs += *q == '\t';
      if (!tab || !tab2 || tabs != BATCH_SUMMARY_COLUMNS - 1) {
        rc = app_failf("%s:%d: expected %d tab-separated columns", path, lineno, BATCH_SUMMARY_COLUMNS);
        break;
      }
      if (n_rows == cap) {
        cap = cap ? 2 * cap : 64;
        merge_row *nr = realloc(rows, cap * sizeof *nr);
        if (!nr) {
          rc = app_failf("%s: out of memory", path);
          break;
        }
        rows = nr;
      }
      merge_row *r = &rows[n_rows++];
      r->line = strdup(line);
      r->rec = strndup(line, (size_t)(tab - line));
      r->key = j++ * n_shards + (i - 1);
      r->shard = (int)i;
      r->lineno = lineno;
      r->bad = strncmp(st, "ok\t", 3) && strncmp(st, "skipped\t", 8);
      if (!r->line || !r->rec) {
        rc = app_failf("%s: out of memory", path);
        break;
      }
    }
    free(txt);
  }
  /* A recording twice: sort pointers by recording and compare neighbours. */
  if (rc == APP_EXIT_OK && n_rows) {
    merge_row **by = malloc(n_rows * sizeof *by);
    if (!by) rc = app_failf("%s: out of memory", dir);
    for (size_t k = 0; by && k < n_rows; ++k) by[k] = &rows[k];
    if (by) qsort(by, n_rows, sizeof *by, cmp_rec);
    for (size_t k = 1; by && k < n_rows; ++k)
      if (!strcmp(by[k - 1]->rec, by[k]->rec)) {
        const merge_row *x = by[k - 1]->key < by[k]->key ? by[k - 1] : by[k], *y = x == by[k] ? by[k - 1] : by[k];
        rc = app_failf("%s/batch_summary.shard-%d-of-%u.tsv:%d: recording '%s' is also in shard %d (line %d)", dir,
                       y->shard, n_shards, y->lineno, y->rec, x->shard, x->lineno);
        break;
      }
    free(by);
  }
  size_t n_bad = 0;
  if (rc == APP_EXIT_OK) {
    qsort(rows, n_rows, sizeof *rows, cmp_rows);
    snprintf(path, sizeof path, "%s/batch_summary.tsv", dir);
    app_file f;
    mocap_error err;
    mocap_error_clear(&err);
    if (app_file_open(&f, path, &err)) {
      rc = app_fail(&err);
    } else {
      fputs(BATCH_SUMMARY_HEADER, f.fp);
      for (size_t k = 0; k < n_rows; ++k) {
        fprintf(f.fp, "%s\n", rows[k].line);
        n_bad += rows[k].bad != 0;
      }
      if (app_file_commit(&f, &err)) rc = app_fail(&err);
    }
    if (rc == APP_EXIT_OK) {
      app_info("merged %zu recordings from %u shards into %s: %zu failed or not converged\n", n_rows, n_shards, path,
               n_bad);
      if (n_bad) rc = APP_EXIT_INPUT;
    }
  }
  for (size_t k = 0; k < n_rows; ++k) {
    free(rows[k].line);
    free(rows[k].rec);
  }
  free(rows);
  return rc;
}
