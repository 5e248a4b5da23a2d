/* util.c: string-array helpers and the large-workspace allocation. */
#define _DEFAULT_SOURCE
#include "core/util.h"

#include <sys/mman.h>

#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* Defined in alloc.c: 1 while the C library's allocator is in use. */
int mocap__alloc_is_default(void);

void mocap__free_strings(char **s, size_t n) {
  if (!s) return;
  for (size_t i = 0; i < n; ++i) mocap__free(s[i]);
  mocap__free(s);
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
  /* posix_memalign memory is freed by the C library's free, which is
   * mocap__free only with the default allocator. */
  if (bytes < 2 * huge || !mocap__alloc_is_default()) return mocap__malloc(bytes);
  void *p = NULL;
  if (bytes > SIZE_MAX - huge) return NULL;
  size_t rounded = (bytes + huge - 1) / huge * huge;
  if (posix_memalign(&p, huge, rounded) != 0) return NULL;
#ifdef MADV_HUGEPAGE
  madvise(p, rounded, MADV_HUGEPAGE); /* a hint; failure is harmless */
#endif
  return p;
}
