/* alloc.c: the replaceable allocator (mocap/alloc.h) and the library's
 * internal allocation calls (core/util.h), which all go through it.
 *
 * The four function pointers are the library's one piece of process-wide
 * state; they are written only by mocap_set_allocator, which the caller makes
 * before anything else. cJSON is pointed at this file's wrappers once (its
 * hooks are process-wide too), so every cJSON allocation of the library and
 * of the apps follows the current allocator and a failed one is counted: that
 * is how a parse that ran out of memory is told from a syntax error
 * (mocap__alloc_failures). Core uses cJSON for this hook only. */
#define _POSIX_C_SOURCE 200809L
#include "mocap/alloc.h"

#include <cjson/cJSON.h>
#include <pthread.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "core/util.h"
#include "mocap/status.h"

typedef struct allocator {
  mocap_malloc_fn malloc_fn;
  mocap_calloc_fn calloc_fn;
  mocap_realloc_fn realloc_fn;
  mocap_free_fn free_fn;
} allocator;

static allocator g_alloc = {malloc, calloc, realloc, free};
/* Failed allocations of this thread, so a caller can tell whether a call that
 * failed ran out of memory. */
static _Thread_local unsigned long g_failures;
static pthread_once_t g_json_once = PTHREAD_ONCE_INIT;

static void *count(void *p) {
  if (!p) ++g_failures;
  return p;
}

void *mocap__malloc(size_t n) { return count(g_alloc.malloc_fn(n ? n : 1)); }

void *mocap__calloc(size_t n, size_t size) {
  if (n == 0 || size == 0) return count(g_alloc.calloc_fn(1, 1));
  if (n > SIZE_MAX / size) return count(NULL);
  return count(g_alloc.calloc_fn(n, size));
}

void *mocap__realloc(void *p, size_t n) {
  if (!p) return mocap__malloc(n);
  return count(g_alloc.realloc_fn(p, n ? n : 1));
}

void *mocap__realloc_array(void *p, size_t n, size_t size) {
  if (size && n > SIZE_MAX / size) return count(NULL);
  return mocap__realloc(p, n * size);
}

void mocap__free(void *p) {
  if (p) g_alloc.free_fn(p);
}

unsigned long mocap__alloc_failures(void) { return g_failures; }

static void *json_malloc(size_t n) { return mocap__malloc(n); }
static void json_free(void *p) { mocap__free(p); }

static void json_install(void) {
  cJSON_Hooks h = {json_malloc, json_free};
  cJSON_InitHooks(&h);
}

void mocap__json_hooks(void) { pthread_once(&g_json_once, json_install); }

int mocap_set_allocator(mocap_malloc_fn malloc_fn, mocap_calloc_fn calloc_fn, mocap_realloc_fn realloc_fn,
                        mocap_free_fn free_fn) {
  int n_null = !malloc_fn + !calloc_fn + !realloc_fn + !free_fn;
  if (n_null != 0 && n_null != 4) return MOCAP_E_INVALID;
  mocap__json_hooks();
  if (n_null == 4) {
    g_alloc = (allocator){malloc, calloc, realloc, free};
  } else {
    g_alloc = (allocator){malloc_fn, calloc_fn, realloc_fn, free_fn};
  }
  return MOCAP_OK;
}

void *mocap_malloc(size_t size) { return mocap__malloc(size); }
void *mocap_calloc(size_t n, size_t size) { return mocap__calloc(n, size); }
void *mocap_realloc(void *p, size_t size) { return mocap__realloc(p, size); }
void mocap_free(void *p) { mocap__free(p); }

char *mocap__strdup(const char *s) {
  if (!s) return NULL;
  size_t n = strlen(s) + 1;
  char *d = mocap__malloc(n);
  if (d) memcpy(d, s, n);
  return d;
}

char *mocap__strndup(const char *s, size_t n) {
  if (!s) return NULL;
  size_t len = strnlen(s, n);
  char *d = mocap__malloc(len + 1);
  if (!d) return NULL;
  memcpy(d, s, len);
  d[len] = '\0';
  return d;
}

int mocap__alloc_is_default(void) { return g_alloc.free_fn == free && g_alloc.malloc_fn == malloc; }
