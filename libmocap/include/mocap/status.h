/* status.h: the one status enum of libmocap and the error record.
 *
 * Every fallible function returns a mocap_status. 0 is success, negative
 * values are misuse or failure (bad input, out of memory, I/O), positive values
 * are numerical outcomes (not converged, NaN met). The enum and its strings are
 * generated from one X-macro table so they cannot drift apart.
 *
 * Functions that can fail on user input also take a mocap_error *, which they
 * fill with one line "<file>[:<line>]: <what is wrong>" (no trailing newline).
 * The library never prints; applications print "mocap: " + err.msg. */
#ifndef MOCAP_STATUS_H
#define MOCAP_STATUS_H

#include <stddef.h>
#include "mocap/export.h"

MOCAP_BEGIN_DECLS

#define MOCAP_STATUS_TABLE(X)                                              \
  X(MOCAP_OK, 0, "ok")                                                      \
  X(MOCAP_E_INVALID, -1, "invalid argument")                                \
  X(MOCAP_E_NOMEM, -2, "out of memory")                                     \
  X(MOCAP_E_IO, -3, "input/output error")                                   \
  X(MOCAP_E_PARSE, -4, "malformed input")                                   \
  X(MOCAP_E_MODEL, -5, "invalid model")                                     \
  X(MOCAP_E_UNSUPPORTED, -6, "unsupported")                                 \
  X(MOCAP_E_INTERNAL, -7, "internal error")                                 \
  X(MOCAP_NOT_CONVERGED, 1, "not converged")                                \
  X(MOCAP_NAN, 2, "NaN or infinity met")                                    \
  X(MOCAP_SINGULAR, 3, "singular system")

typedef enum mocap_status {
#define MOCAP__STATUS_ENUM(name, value, text) name = value,
  MOCAP_STATUS_TABLE(MOCAP__STATUS_ENUM)
#undef MOCAP__STATUS_ENUM
} mocap_status;

/* The text of a status code ("ok", "invalid argument", ...); never NULL. */
MOCAP_API const char *mocap_status_string(int status);

#define MOCAP_ERROR_MAX 512

/* One error message. The caller owns it (usually on the stack); functions fill
 * it on failure and leave it untouched on success. A NULL mocap_error * is
 * accepted everywhere and means "do not report". */
typedef struct mocap_error {
  int status;                 /* the mocap_status returned with this message */
  char msg[MOCAP_ERROR_MAX];  /* "<file>[:<line>]: <what>" */
} mocap_error;

/* Fills err with "<file>:<line>: <fmt...>" (line <= 0 omits ":<line>", a NULL
 * file omits "<file>: ") and returns status, so callers can write
 * `return mocap_error_set(err, MOCAP_E_PARSE, path, line, "...")`. */
MOCAP_API int mocap_error_set(mocap_error *err, int status, const char *file,
                              long line, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 5, 6)))
#endif
    ;

/* Clears err to status 0 and an empty message. */
MOCAP_API void mocap_error_clear(mocap_error *err);

MOCAP_END_DECLS

#endif
