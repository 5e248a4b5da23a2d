/* body.c: to be implemented. */
