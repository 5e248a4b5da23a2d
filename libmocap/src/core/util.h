/* util.h (internal): the library's allocation calls and small helpers shared
 * by its modules. Every allocation of libmocap goes through these, so that
 * mocap_set_allocator (mocap/alloc.h) sees it; none asks the allocator for 0
 * bytes (a request of 0 becomes 1). Memory from them is freed with
 * mocap__free. Implemented in alloc.c and util.c. */
#ifndef MOCAP__UTIL_H
#define MOCAP__UTIL_H

#include <stddef.h>

void *mocap__malloc(size_t n);
/* calloc that returns NULL for n*size overflow. */
void *mocap__calloc(size_t n, size_t size);
/* realloc (of NULL: malloc); on failure the block is left as it was. */
void *mocap__realloc(void *p, size_t n);
/* realloc to n elements of size bytes, NULL when n*size overflows. */
void *mocap__realloc_array(void *p, size_t n, size_t size);
void mocap__free(void *p);
/* strdup that accepts NULL (returns NULL). */
char *mocap__strdup(const char *s);
/* The first n bytes of s (fewer if it ends before), NUL-terminated. */
char *mocap__strndup(const char *s, size_t n);
/* Allocations of the calling thread that have failed so far: a call that
 * failed while this grew ran out of memory. */
unsigned long mocap__alloc_failures(void);
/* Points cJSON's allocation hooks at the library's allocator (once per
 * process); every function that calls cJSON calls this first. */
void mocap__json_hooks(void);

/* Frees an array of n strings and the array. */
void mocap__free_strings(char **s, size_t n);
/* Copies n strings; NULL on allocation failure. */
char **mocap__copy_strings(const char *const *s, size_t n);

/* Large workspace (solver pools): 2 MiB aligned and, where the kernel
 * offers transparent huge pages on request, backed by them, which removes
 * most page faults and TLB misses of a first touch. Free with mocap__free.
 * With an allocator of the caller's (mocap_set_allocator) it is a plain
 * allocation of that allocator. */
void *mocap__alloc_large(size_t bytes);

#endif
