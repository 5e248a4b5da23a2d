/* detect_internal.h (internal): what the detectors of the detect module share.
 * Each detector turns per-sample flags into runs (intervals) of a minimum
 * length; the result struct is built by detect.c. */
#ifndef MOCAP__DETECT_INTERNAL_H
#define MOCAP__DETECT_INTERNAL_H

#include "mocap/detect.h"

/* Runs of mask[k] != 0 of at least min_len samples, appended to out (which
 * may already hold intervals; they stay first). MOCAP_OK or MOCAP_E_NOMEM. */
int mocap__detect_runs(const unsigned char *mask, size_t n, size_t min_len, mocap_intervals *out);
/* Samples in a duration at a rate, at least min. */
size_t mocap__detect_samples(double seconds, double rate_hz, size_t min);

/* Per sensor: the still mask of sensor s (1 where still) into mask[n_samples]. */
void mocap__detect_still_mask(const mocap_recording *rec, size_t s, const mocap_detect_options *o,
                              unsigned char *mask);
/* Per sensor: the stance mask (gravity g) into mask. */
void mocap__detect_stance_mask(const mocap_recording *rec, size_t s, const mocap_detect_options *o, double g,
                               unsigned char *mask);
/* Which segments are ground-contact (seg[n_segments], 1 or 0). */
int mocap__detect_ground_segments(const mocap_body *body, char *seg);
/* The faults of sensor s, appended to *v (count *n). */
int mocap__detect_faults(const mocap_recording *rec, size_t s, const mocap_detect_options *o, mocap_fault **v,
                         size_t *n);

#endif
