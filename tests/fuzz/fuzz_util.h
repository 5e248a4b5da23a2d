/* fuzz_util.h: what the libFuzzer harnesses of tests/fuzz/ share: a scratch
 * folder of their own (in /dev/shm where it exists, so the round trips
 * through files cost no disk), inputs split into parts at NUL bytes (the
 * parsed files are text, so a NUL never belongs to one), and a loud stop when
 * a round trip does not give back what was written. */
#ifndef MOCAP_FUZZ_UTIL_H
#define MOCAP_FUZZ_UTIL_H

#include <stddef.h>
#include <stdint.h>

/* The harness's scratch folder, created on first use (one per process). */
const char *fz_dir(void);
/* fz_dir()/name, in a static buffer per slot (0..7). */
const char *fz_path(int slot, const char *name);
/* Writes n bytes to path; aborts on failure (the machine's fault, not the
 * input's). */
void fz_write(const char *path, const void *data, size_t n);
/* Splits data at NUL bytes into at most max parts, each a NUL-terminated
 * copy (free with fz_free_parts); returns the number of parts. */
size_t fz_split(const uint8_t *data, size_t n, char **parts, size_t max);
void fz_free_parts(char **parts, size_t n);
/* The input as one NUL-terminated string (up to its first NUL). */
char *fz_string(const uint8_t *data, size_t n);
/* Prints "fuzz: round trip: <what>" and aborts (libFuzzer keeps the input). */
void fz_fail(const char *fmt, ...) __attribute__((format(printf, 1, 2), noreturn));
/* Bitwise equality of doubles, NaN equal to any NaN. */
int fz_same_doubles(const double *a, const double *b, size_t n);

#endif
