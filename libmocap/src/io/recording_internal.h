/* recording_internal.h (internal to io/): what the Motion-BIDS recording
 * reader (recording.c) and writer (recording_write.c) share: the file
 * suffixes and the channel types, tags and components. */
#ifndef MOCAP__IO_RECORDING_INTERNAL_H
#define MOCAP__IO_RECORDING_INTERNAL_H

#include <string.h>

#define MOTION_SUFFIX "_motion.tsv"
#define CHANNELS_SUFFIX "_channels.tsv"
#define JSON_SUFFIX "_motion.json"

enum { K_ACC = 0, K_GYR = 1, K_MAG = 2, N_KINDS = 3 };
static const char *const KIND_TYPE[N_KINDS] = {"ACCEL", "GYRO", "MAGN"};
static const char *const KIND_TAG[N_KINDS] = {"ACC", "GYR", "MAG"};
static const char *const AXIS_NAME[3] = {"x", "y", "z"};
/* Device strapdown increments: DELTAQ (w, x, y, z) and DELTAV (x, y, z). */
enum { D_Q = 0, D_V = 1, N_DKINDS = 2 };
static const char *const DKIND_TYPE[N_DKINDS] = {"DELTAQ", "DELTAV"};
static const char *const DKIND_TAG[N_DKINDS] = {"DQ", "DV"};
static const int DKIND_N[N_DKINDS] = {4, 3};
static const char *const DQ_COMP[4] = {"w", "x", "y", "z"};

static inline int ends_with(const char *s, const char *suffix) {
  size_t n = strlen(s), m = strlen(suffix);
  return n >= m && strcmp(s + n - m, suffix) == 0;
}

#endif
