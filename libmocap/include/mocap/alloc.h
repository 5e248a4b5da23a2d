/* alloc.h: the allocator every part of libmocap allocates through.
 *
 * By default the library calls the C library's malloc, calloc, realloc and
 * free. mocap_set_allocator replaces all four, for the library and for the
 * cJSON calls it makes (cJSON_InitHooks), so that an application can count,
 * limit or fail allocations; the library's out-of-memory test fails each
 * allocation in turn this way (tests/test_oom.c, docs/hardening.md).
 *
 * Set it once, before any other libmocap call, and do not change it while
 * libmocap objects are alive or other threads are inside the library: memory
 * is freed with the allocator that is current at the time. It is the one
 * piece of process-wide state of the library. Allocations made by the
 * libraries libmocap calls (CHOLMOD, Ceres, BLAS, the C++ runtime) do not go
 * through it. */
#ifndef MOCAP_ALLOC_H
#define MOCAP_ALLOC_H

#include <stddef.h>
#include "mocap/export.h"

MOCAP_BEGIN_DECLS

typedef void *(*mocap_malloc_fn)(size_t size);
typedef void *(*mocap_calloc_fn)(size_t n, size_t size);
typedef void *(*mocap_realloc_fn)(void *p, size_t size);
typedef void (*mocap_free_fn)(void *p);

/* Installs the four functions (all four, or all NULL to go back to the C
 * library's). They must behave like their C library namesakes: realloc of
 * NULL allocates, a failed realloc leaves the block as it was, free(NULL) is
 * a no-op. The library never asks for 0 bytes. Returns MOCAP_OK, or
 * MOCAP_E_INVALID (and changes nothing) when only some are NULL. */
MOCAP_API int mocap_set_allocator(mocap_malloc_fn malloc_fn, mocap_calloc_fn calloc_fn,
                                  mocap_realloc_fn realloc_fn, mocap_free_fn free_fn);

/* The current allocator's functions. Memory that the library hands to the
 * caller to free (the device ID of mocap_import_file_id) is freed with
 * mocap_free. mocap_calloc returns NULL when n * size overflows. */
MOCAP_API void *mocap_malloc(size_t size);
MOCAP_API void *mocap_calloc(size_t n, size_t size);
MOCAP_API void *mocap_realloc(void *p, size_t size);
MOCAP_API void mocap_free(void *p);

MOCAP_END_DECLS

#endif
