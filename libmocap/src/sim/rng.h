/* rng.h (internal): the simulator's random stream, xoshiro256** seeded by
 * splitmix64, with uniform and standard normal draws. Bit-reproducible for a
 * seed on every platform: only integer arithmetic, sqrt and log are used. */
#ifndef MOCAP__RNG_H
#define MOCAP__RNG_H

#include <stdint.h>

typedef struct mocap__rng {
  uint64_t s[4];
  int has_spare;   /* the polar method makes normals in pairs */
  double spare;
} mocap__rng;

/* Seeds the state from one 64-bit seed (any value, 0 included). */
void mocap__rng_seed(mocap__rng *r, uint64_t seed);
/* The next 64 random bits. */
uint64_t mocap__rng_next(mocap__rng *r);
/* Uniform in [0, 1), 53 random bits. */
double mocap__rng_uniform(mocap__rng *r);
/* Standard normal N(0, 1) (Marsaglia's polar method). */
double mocap__rng_normal(mocap__rng *r);

#endif
