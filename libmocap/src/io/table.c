/* table.c: to be implemented. */
