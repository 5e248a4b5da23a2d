/* util.h (internal): small helpers shared by the library's modules. */
#ifndef MOCAP__UTIL_H
#define MOCAP__UTIL_H

#include <stddef.h>

/* strdup that accepts NULL (returns NULL). */
char *mocap__strdup(const char *s);
/* calloc that returns NULL for n*size overflow. */
void *mocap__calloc(size_t n, size_t size);
/* Frees an array of n strings and the array. */
void mocap__free_strings(char **s, size_t n);
/* Copies n strings; NULL on allocation failure. */
char **mocap__copy_strings(const char *const *s, size_t n);

/* Large workspace (solver pools): 2 MiB aligned and, where the kernel
 * offers transparent huge pages on request, backed by them, which removes
 * most page faults and TLB misses of a first touch. Free with free(). */
void *mocap__alloc_large(size_t bytes);

#endif
