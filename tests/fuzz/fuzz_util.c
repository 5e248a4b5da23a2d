/* fuzz_util.c: see fuzz_util.h. */
#define _GNU_SOURCE
#include "fuzz_util.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

static char g_dir[256];

const char *fz_dir(void) {
  if (g_dir[0]) return g_dir;
  struct stat st;
  const char *base = stat("/dev/shm", &st) == 0 && S_ISDIR(st.st_mode) ? "/dev/shm" : "/tmp";
  snprintf(g_dir, sizeof g_dir, "%s/mocap-fuzz-%ld", base, (long)getpid());
  if (mkdir(g_dir, 0700) != 0 && access(g_dir, W_OK) != 0) {
    perror(g_dir);
    abort();
  }
  return g_dir;
}

const char *fz_path(int slot, const char *name) {
  static char buf[8][512];
  snprintf(buf[slot & 7], sizeof buf[0], "%s/%s", fz_dir(), name);
  return buf[slot & 7];
}

void fz_write(const char *path, const void *data, size_t n) {
  FILE *f = fopen(path, "wb");
  if (!f || fwrite(data, 1, n, f) != n || fclose(f) != 0) {
    perror(path);
    abort();
  }
}

size_t fz_split(const uint8_t *data, size_t n, char **parts, size_t max) {
  size_t k = 0, start = 0;
  while (k < max) {
    const uint8_t *z = memchr(data + start, 0, n - start);
    size_t end = z ? (size_t)(z - data) : n;
    parts[k] = malloc(end - start + 1);
    if (!parts[k]) abort();
    memcpy(parts[k], data + start, end - start);
    parts[k][end - start] = '\0';
    ++k;
    if (end >= n) break;
    start = end + 1;
  }
  return k;
}

void fz_free_parts(char **parts, size_t n) {
  for (size_t i = 0; i < n; ++i) free(parts[i]);
}

char *fz_string(const uint8_t *data, size_t n) {
  const uint8_t *z = memchr(data, 0, n);
  size_t len = z ? (size_t)(z - data) : n;
  char *s = malloc(len + 1);
  if (!s) abort();
  memcpy(s, data, len);
  s[len] = '\0';
  return s;
}

void fz_fail(const char *fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  fputs("fuzz: round trip: ", stderr);
  vfprintf(stderr, fmt, ap);
  fputc('\n', stderr);
  va_end(ap);
  abort();
}

int fz_same_doubles(const double *a, const double *b, size_t n) {
  for (size_t i = 0; i < n; ++i) {
    if (isnan(a[i]) && isnan(b[i])) continue;
    if (memcmp(&a[i], &b[i], sizeof a[i]) != 0) return 0;
  }
  return 1;
}
