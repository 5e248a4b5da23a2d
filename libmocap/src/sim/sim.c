/* sim.c: to be implemented. */
