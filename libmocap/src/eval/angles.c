/* angles.c: to be implemented. */
