/* preint.c: to be implemented. */
