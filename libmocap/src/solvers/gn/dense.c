/* dense.c: the dense kernels of dense.h with zero structure of their own. */
#include <string.h>

#include "solvers/gn/dense.h"

void mocap__trsm_runs(int n, const double *L, int n0, int m, const int *lo, double *B) {
  const double one = 1.0;
  int c0 = 0;
  while (c0 < n0 + m) {
    const int r = c0 < n0 ? 0 : lo[c0 - n0];
    int c1 = c0 + 1;
    while (c1 < n0 + m && (c1 < n0 ? 0 : lo[c1 - n0]) - r < MOCAP__RUN_MIN_ROWS) ++c1;
    const int rows = n - r, cols = c1 - c0;
    if (rows > 0)
      dtrsm_("L", "L", "N", "N", &rows, &cols, &one, L + (size_t)r * (size_t)n + (size_t)r, &n,
             B + (size_t)c0 * (size_t)n + (size_t)r, &n);
    c0 = c1;
  }
}

void mocap__syrk_panels(int k, int n0, int m, const int *lo, const double *B, double *T) {
  const double one = 1.0, zero = 0.0;
  const int n2 = n0 + m;
  int c = m, r1 = k, first = 1;
  if (n2 <= 0) return;
  if (k <= 0) {
    memset(T, 0, (size_t)n2 * (size_t)n2 * sizeof *T);
    return;
  }
  while (r1 > 0) {
    while (c > 0 && lo[c - 1] >= r1) --c;
    int r0 = c > 0 ? lo[c - 1] : 0;
    if (r1 - r0 < MOCAP__RUN_MIN_ROWS) r0 = r1 > MOCAP__RUN_MIN_ROWS ? r1 - MOCAP__RUN_MIN_ROWS : 0;
    const int kr = r1 - r0;
    int ncol = first ? n2 : n0 + c; /* columns n0 .. n0+c-1 start at or above r0 */
    if (ncol > 0) dsyrk_("L", "T", &ncol, &kr, &one, B + r0, &k, first ? &zero : &one, T, &n2);
    first = 0;
    r1 = r0;
  }
}

void mocap__pack_lower(int n, const double *a, double *ap) {
  for (int j = 0; j < n; ++j) {
    memcpy(ap, a + (size_t)j * (size_t)n + j, (size_t)(n - j) * sizeof *ap);
    ap += n - j;
  }
}

void mocap__tpsv(int n, const double *Lp, double *x, int transpose) {
  const int inc = 1;
  if (n > 0) dtpsv_("L", transpose ? "T" : "N", "N", &n, Lp, x, &inc);
}

void mocap__packed_ltsolve(int n, const double *Lp, double *x) {
  for (int c = n - 1; c >= 0; --c) {
    const double *lc = Lp + (size_t)c * (size_t)n - (size_t)c * (size_t)(c - 1) / 2;
    double v = x[c];
    for (int i = c + 1; i < n; ++i) v -= lc[i - c] * x[i];
    x[c] = v / lc[0];
  }
}

void mocap__node_gemv(int trans, int nn, const int *off, const int *lo, const int *hi, const double *M, int nl,
                      const double *x, double *y) {
  const double one = 1.0;
  const int inc = 1;
  for (int a = 0; a < nn; ++a) {
    int nj = off[a + 1] - off[a], r = hi[a] - lo[a];
    if (r <= 0) continue;
    const double *Ma = M + (size_t)lo[a] * (size_t)nl + (size_t)off[a];
    if (trans) dgemv_("T", &nj, &r, &one, Ma, &nl, x + off[a], &inc, &one, y + lo[a], &inc);
    else dgemv_("N", &nj, &r, &one, Ma, &nl, x + lo[a], &inc, &one, y + off[a], &inc);
  }
}
