/* mount.h (internal): random sensor mountings (mount.c). */
#ifndef MOCAP__MOUNT_H
#define MOCAP__MOUNT_H

#include "mocap/body.h"
#include "sim/rng.h"

/* The long axis of a segment in its frame by name (0 x, 1 y, 2 z): x for
 * feet and toes, y for the shoulder girdle, z for every other segment. */
int mocap__mount_long_axis(const char *segment_name);

/* Replaces every sensor's q^{BS} and offset of b by a random mounting drawn
 * from rng (tilt: rad, the largest tilt about the two other axes). */
void mocap__mount_random(mocap_body *b, mocap__rng *rng, double tilt);

#endif
