/* util.c: allocation helpers. */
#define _DEFAULT_SOURCE
#include "core/util.h"

#include <sys/mman.h>

#include <stdint.h>
#include <stdlib.h>
#include <string.h>

char *mocap__strdup(const char *s) {
  if (!s) return NULL;
  size_t n = strlen(s) + 1;
  char *d = malloc(n);
  if (d) memcpy(d, s, n);
  return d;
}

void *mocap__calloc(size_t n, size_t size) {
  if (n == 0 || size == 0) return calloc(1, 1);
  if (n > SIZE_MAX / size) return NULL;
  return calloc(n, size);
}

void mocap__free_strings(char **s, size_t n) {
  if (!s) return;
  for (size_t i = 0; i < n; ++i) free(s[i]);
  free(s);
}

char **mocap__copy_strings(const char *const *s, size_t n) {
  char **d = mocap__calloc(n, sizeof *d);
  if (!d) return NULL;
  for (size_t i = 0; i < n; ++i) {
    d[i] = mocap__strdup(s[i] ? s[i] : "");
    if (!d[i]) {
      mocap__free_strings(d, i);
      return NULL;
    }
  }
  return d;
}

void *mocap__alloc_large(size_t bytes) {
  const size_t huge = (size_t)2 << 20;
  if (bytes < 2 * huge) return malloc(bytes ? bytes : 1);
  void *p = NULL;
  size_t rounded = (bytes + huge - 1) / huge * huge;
  if (posix_memalign(&p, huge, rounded) != 0) return NULL;
#ifdef MADV_HUGEPAGE
  madvise(p, rounded, MADV_HUGEPAGE); /* a hint; failure is harmless */
#endif
  return p;
}
