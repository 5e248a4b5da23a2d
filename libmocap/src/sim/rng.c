/* rng.c: xoshiro256** (Blackman & Vigna 2018) seeded by splitmix64, and the
 * polar method for normals. Our own generator, so a seed gives the same
 * simulated data on every machine and C library. */
#include "sim/rng.h"

#include <math.h>

static uint64_t splitmix64(uint64_t *x) {
  uint64_t z = (*x += 0x9E3779B97F4A7C15ULL);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

static uint64_t rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }

void mocap__rng_seed(mocap__rng *r, uint64_t seed) {
  uint64_t x = seed;
  /* splitmix64 never yields four zero words, so the state is valid. */
  for (int i = 0; i < 4; ++i) r->s[i] = splitmix64(&x);
  r->has_spare = 0;
  r->spare = 0.0;
}

uint64_t mocap__rng_next(mocap__rng *r) {
  uint64_t *s = r->s;
  uint64_t result = rotl(s[1] * 5, 7) * 9;
  uint64_t t = s[1] << 17;
  s[2] ^= s[0];
  s[3] ^= s[1];
  s[1] ^= s[2];
  s[0] ^= s[3];
  s[2] ^= t;
  s[3] = rotl(s[3], 45);
  return result;
}

double mocap__rng_uniform(mocap__rng *r) {
  return (double)(mocap__rng_next(r) >> 11) * 0x1.0p-53;
}

double mocap__rng_normal(mocap__rng *r) {
  if (r->has_spare) {
    r->has_spare = 0;
    return r->spare;
  }
  double u, v, s;
  do {
    u = 2.0 * mocap__rng_uniform(r) - 1.0;
    v = 2.0 * mocap__rng_uniform(r) - 1.0;
    s = u * u + v * v;
  } while (s >= 1.0 || s == 0.0);
  double m = sqrt(-2.0 * log(s) / s);
  r->spare = v * m;
  r->has_spare = 1;
  return u * m;
}
