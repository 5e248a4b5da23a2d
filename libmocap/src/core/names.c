/* names.c: the hash index of names (core/names.h). */
#include "core/names.h"

#include <stdint.h>
#include <string.h>

#include "core/util.h"

static unsigned char lower(unsigned char c) { return c >= 'A' && c <= 'Z' ? (unsigned char)(c + 32) : c; }

/* FNV-1a over the bytes (lower-cased when nocase). */
static uint64_t hash(const char *s, size_t len, int nocase) {
  uint64_t h = 0xcbf29ce484222325ULL;
  for (size_t i = 0; i < len; ++i) h = (h ^ (nocase ? lower((unsigned char)s[i]) : (unsigned char)s[i])) * 0x100000001b3ULL;
  return h;
}

/* key (NUL-terminated) equals the len bytes of s. */
static int same(const char *key, const char *s, size_t len, int nocase) {
  for (size_t i = 0; i < len; ++i) {
    unsigned char a = (unsigned char)key[i], b = (unsigned char)s[i];
    if (!a) return 0;
    if (nocase ? lower(a) != lower(b) : a != b) return 0;
  }
  return key[len] == '\0';
}

int mocap__names_init(mocap__names *m, size_t n_expected, int nocase) {
  memset(m, 0, sizeof *m);
  m->nocase = nocase;
  size_t cap = 16;
  while (cap < 2 * n_expected && cap < SIZE_MAX / 4) cap *= 2;
  m->key = mocap__calloc(cap, sizeof *m->key);
  m->value = mocap__calloc(cap, sizeof *m->value);
  if (!m->key || !m->value) {
    mocap__names_free(m);
    return -1;
  }
  m->cap = cap;
  return 0;
}

void mocap__names_free(mocap__names *m) {
  if (!m) return;
  mocap__free(m->key);
  mocap__free(m->value);
  memset(m, 0, sizeof *m);
}

/* The slot of s, or of the empty slot where it would go. */
static size_t slot_of(const mocap__names *m, const char *s, size_t len) {
  size_t mask = m->cap - 1, i = (size_t)hash(s, len, m->nocase) & mask;
  while (m->key[i] && !same(m->key[i], s, len, m->nocase)) i = (i + 1) & mask;
  return i;
}

long mocap__names_findn(const mocap__names *m, const char *name, size_t len) {
  if (!m->cap || !name) return -1;
  size_t i = slot_of(m, name, len);
  return m->key[i] ? (long)m->value[i] : -1;
}

long mocap__names_find(const mocap__names *m, const char *name) {
  return name ? mocap__names_findn(m, name, strlen(name)) : -1;
}

static int grow(mocap__names *m) {
  if (m->cap > SIZE_MAX / 4) return -1;
  mocap__names bigger;
  memset(&bigger, 0, sizeof bigger);
  bigger.nocase = m->nocase;
  bigger.cap = 2 * m->cap;
  bigger.key = mocap__calloc(bigger.cap, sizeof *bigger.key);
  bigger.value = mocap__calloc(bigger.cap, sizeof *bigger.value);
  if (!bigger.key || !bigger.value) {
    mocap__names_free(&bigger);
    return -1;
  }
  for (size_t i = 0; i < m->cap; ++i)
    if (m->key[i]) {
      size_t j = slot_of(&bigger, m->key[i], strlen(m->key[i]));
      bigger.key[j] = m->key[i];
      bigger.value[j] = m->value[i];
    }
  bigger.n = m->n;
  mocap__names_free(m);
  *m = bigger;
  return 0;
}

long mocap__names_add(mocap__names *m, const char *name, size_t value) {
  if (!m->cap) return -2;
  size_t len = strlen(name), i = slot_of(m, name, len);
  if (m->key[i]) return (long)m->value[i];
  if (2 * (m->n + 1) > m->cap) {
    if (grow(m)) return -2;
    i = slot_of(m, name, len);
  }
  m->key[i] = name;
  m->value[i] = value;
  ++m->n;
  return -1;
}
