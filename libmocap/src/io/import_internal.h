/* import_internal.h (internal): one vendor file read in two steps, so that
 * mocap_import_run opens and reads each file once: the header lines (enough
 * to know the device and whether the file is wanted), then, from the same
 * open stream, the data rows. */
#ifndef MOCAP__IMPORT_INTERNAL_H
#define MOCAP__IMPORT_INTERNAL_H

#include "io/reader.h"
#include "mocap/import.h"

/* Packet counters above this are an error (so that a counter plus a
 * sample count, or a 16-bit counter placed beside it, cannot overflow). */
#define MOCAP__IMPORT_MAX_COUNTER (1LL << 62)

typedef struct mocap__xsens_header {
  mocap_import_format format;
  char *device_id;   /* from the header, or NULL */
  double rate_hz;    /* from the header, or 0 */
  char *columns;     /* the header row */
  long columns_line; /* its line number */
  int saw_mtm, saw_dot;
} mocap__xsens_header;

typedef struct mocap__xsens_file {
  const char *path;
  mocap__reader r;
  mocap__xsens_header h;
  char *id;          /* the device ID (header, else file name) */
} mocap__xsens_file;

/* Opens path and reads its header lines and device ID. On failure x is
 * closed already. */
int mocap__xsens_open(const char *path, mocap_import_format format, mocap__xsens_file *x, mocap_error *err);
/* Reads the data rows after mocap__xsens_open into a new file. */
int mocap__xsens_read(mocap__xsens_file *x, const mocap_import_options *opt, mocap_import_file **out,
                      mocap_error *err);
void mocap__xsens_close(mocap__xsens_file *x);

#endif
