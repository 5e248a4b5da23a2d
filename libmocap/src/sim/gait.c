/* gait.c: to be implemented. */
