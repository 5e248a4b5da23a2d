/* rng.c: to be implemented. */
