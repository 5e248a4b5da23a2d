/* status.c: status strings (from the X-macro table) and the error record. */
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "mocap/status.h"

const char *mocap_status_string(int status) {
  switch (status) {
#define MOCAP__STATUS_CASE(name, value, text) \
  case value:                                 \
    return text;
    MOCAP_STATUS_TABLE(MOCAP__STATUS_CASE)
#undef MOCAP__STATUS_CASE
    default:
      return "unknown status";
  }
}

int mocap_error_set(mocap_error *err, int status, const char *file, long line,
                    const char *fmt, ...) {
  if (!err) return status;
  size_t n = 0;
  err->status = status;
  err->msg[0] = '\0';
  if (file) {
    int w = line > 0 ? snprintf(err->msg, sizeof err->msg, "%s:%ld: ", file, line)
                     : snprintf(err->msg, sizeof err->msg, "%s: ", file);
    n = w < 0 ? 0 : ((size_t)w < sizeof err->msg ? (size_t)w : sizeof err->msg - 1);
  }
  va_list ap;
  va_start(ap, fmt);
  vsnprintf(err->msg + n, sizeof err->msg - n, fmt, ap);
  va_end(ap);
  /* One line: replace any newline a caller's text brought in. */
  for (char *c = err->msg; *c; ++c)
    if (*c == '\n' || *c == '\r') *c = ' ';
  return status;
}

void mocap_error_clear(mocap_error *err) {
  if (!err) return;
  err->status = 0;
  err->msg[0] = '\0';
}
