/* recording.c: to be implemented. */
