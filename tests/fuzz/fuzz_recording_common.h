/* fuzz_recording_common.h: the recording round trip both recording
 * harnesses run. */
#ifndef MOCAP_FUZZ_RECORDING_COMMON_H
#define MOCAP_FUZZ_RECORDING_COMMON_H

#include <mocap/mocap.h>

#include "fuzz_util.h"

/* Writes the three files, loads them (with body when non-NULL), and checks
 * the write -> load round trip of whatever loaded. */
void fz_recording_round_trip(const char *channels, const char *json, const char *motion, const mocap_body *body);
/* Aborts unless the two recordings hold the same sensors and samples, bit for
 * bit. */
void fz_same_recordings(const mocap_recording *a, const mocap_recording *b);

#endif
