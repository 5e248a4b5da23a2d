/* names.h (internal): a hash index of names, so that the parsers look a name
 * up in O(1) expected time instead of comparing it with every name before it
 * (docs/hardening.md: every parser is O(n log n) or better).
 *
 * The index keeps pointers to the callers' strings (which must outlive it)
 * and maps each to a size_t value; open addressing with linear probing, kept
 * at most half full. Names may compare exactly or ignoring ASCII case. */
#ifndef MOCAP__NAMES_H
#define MOCAP__NAMES_H

#include <stddef.h>

typedef struct mocap__names {
  const char **key; /* cap slots, NULL = empty */
  size_t *value;
  size_t cap, n;
  int nocase;       /* compare ignoring ASCII case */
} mocap__names;

/* An empty index for about n_expected names (it grows as needed). Returns 0,
 * or -1 when out of memory (then mocap__names_free is still safe). */
int mocap__names_init(mocap__names *m, size_t n_expected, int nocase);
void mocap__names_free(mocap__names *m);
/* The value of name, or -1 (as a long) when it is absent. */
long mocap__names_find(const mocap__names *m, const char *name);
/* The same for the first len bytes of name (no NUL needed). */
long mocap__names_findn(const mocap__names *m, const char *name, size_t len);
/* Adds name -> value. If name is present already, changes nothing and
 * returns its value; returns -1 after adding, -2 when out of memory. */
long mocap__names_add(mocap__names *m, const char *name, size_t value);

#endif
