/* fuzz_import_common.h: what the two vendor-import harnesses share. The
 * input is one vendor file, or two separated by a NUL (devices AAAA and
 * BBBB, the pelvis and right thigh of a two-segment body). Each file is read
 * alone (mocap_import_file_read); both are imported together
 * (mocap_import_run: alignment across files); an import that succeeds is
 * written as a recording and read back, which must give the same recording
 * bit for bit (D3: a rate that did not survive the sidecars). */
#ifndef MOCAP_FUZZ_IMPORT_COMMON_H
#define MOCAP_FUZZ_IMPORT_COMMON_H

#include <stddef.h>
#include <stdint.h>

#include <mocap/mocap.h>

void fz_import(const uint8_t *data, size_t size, mocap_import_format format, const char *ext);

#endif
