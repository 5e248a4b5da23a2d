/* dense.h (internal): the dense kernels of the structured solver, column-major,
 * on the Fortran BLAS/LAPACK interface (Debian's single-threaded OpenBLAS;
 * docs/solver.md has the measurements behind this choice): the BLAS and
 * LAPACK routines it calls, thin wrappers, and the kernels of dense.c for
 * blocks with known zero structure (runs and panels of rows, packed
 * triangles, small blocks, node ranges). */
#ifndef MOCAP__DENSE_H
#define MOCAP__DENSE_H

#include <math.h>
#include <stddef.h>

void dpotrf_(const char *uplo, const int *n, double *a, const int *lda, int *info);
void dtrsm_(const char *side, const char *uplo, const char *transa, const char *diag, const int *m, const int *n,
            const double *alpha, const double *a, const int *lda, double *b, const int *ldb);
void dsyrk_(const char *uplo, const char *trans, const int *n, const int *k, const double *alpha, const double *a,
            const int *lda, const double *beta, double *c, const int *ldc);
void dgemm_(const char *ta, const char *tb, const int *m, const int *n, const int *k, const double *alpha,
            const double *a, const int *lda, const double *b, const int *ldb, const double *beta, double *c,
            const int *ldc);
void dtrsv_(const char *uplo, const char *trans, const char *diag, const int *n, const double *a, const int *lda,
            double *x, const int *incx);
void dgemv_(const char *trans, const int *m, const int *n, const double *alpha, const double *a, const int *lda,
            const double *x, const int *incx, const double *beta, double *y, const int *incy);
void dtpsv_(const char *uplo, const char *trans, const char *diag, const int *n, const double *ap, double *x,
            const int *incx);

/* Lower Cholesky in place; returns 0 on success, > 0 if not positive definite. */
static inline int mocap__chol(int n, double *a) {
  int info = 0;
  if (n > 0) dpotrf_("L", &n, a, &n, &info);
  return info;
}
/* B (m x n) <- L^{-1} B, L lower m x m. */
static inline void mocap__trsm_lln(int m, int n, const double *L, double *B) {
  const double one = 1.0;
  if (m > 0 && n > 0) dtrsm_("L", "L", "N", "N", &m, &n, &one, L, &m, B, &m);
}
/* x <- L^{-1} x or L^{-T} x. */
static inline void mocap__trsv(int n, const double *L, double *x, int transpose) {
  const int inc = 1;
  if (n > 0) dtrsv_("L", transpose ? "T" : "N", "N", &n, L, &n, x, &inc);
}
/* C (n x n, lower part) += alpha A^T A, A is k x n. */
static inline void mocap__syrk_t(int n, int k, double alpha, const double *A, double *C) {
  const double one = 1.0;
  if (n > 0 && k > 0) dsyrk_("L", "T", &n, &k, &alpha, A, &k, &one, C, &n);
}
/* C (m x n) += alpha A^T B, A is k x m, B is k x n. */
static inline void mocap__gemm_tn(int m, int n, int k, double alpha, const double *A, const double *B, double *C) {
  const double one = 1.0;
  if (m > 0 && n > 0 && k > 0) dgemm_("T", "N", &m, &n, &k, &alpha, A, &k, B, &k, &one, C, &m);
}
/* y += alpha A^T x (A m x n, so y has n entries) or alpha A x (y has m). */
static inline void mocap__gemv(int m, int n, double alpha, const double *A, const double *x, double *y,
                               int transpose) {
  const double one = 1.0;
  const int inc = 1;
  if (m > 0 && n > 0) dgemv_(transpose ? "T" : "N", &m, &n, &alpha, A, &m, x, &inc, &one, y, &inc);
}

/* Lower Cholesky of the small n x n block at a (leading dimension ld), in
 * place, without a library call (the tree's node blocks are 6 x 6 or
 * smaller); 0 on success, 1 when not positive definite. */
static inline int mocap__chol_small(int n, double *a, int ld) {
  for (int j = 0; j < n; ++j) {
    double *cj = a + (size_t)j * (size_t)ld;
    double d = cj[j];
    for (int q = 0; q < j; ++q) d -= a[(size_t)q * (size_t)ld + (size_t)j] * a[(size_t)q * (size_t)ld + (size_t)j];
    if (!(d > 0.0)) return 1;
    d = sqrt(d);
    cj[j] = d;
    for (int i = j + 1; i < n; ++i) {
      double v = cj[i];
      for (int q = 0; q < j; ++q) v -= a[(size_t)q * (size_t)ld + (size_t)i] * a[(size_t)q * (size_t)ld + (size_t)j];
      cj[i] = v / d;
    }
  }
  return 0;
}

/* Runs of columns and panels of rows (trsm_runs, syrk_panels) start at
 * least this many rows apart: smaller BLAS calls cost more than the zero
 * rows they skip (docs/solver.md has the measurement behind 16). */
#define MOCAP__RUN_MIN_ROWS 16

/* B <- L^-1 B, L lower n x n, B n x (n0 + m) (leading dimension n) whose
 * columns c < n0 may be nonzero from row 0 and columns n0 + j only from row
 * lo[j] (non-decreasing): one triangular solve per run of columns whose
 * first rows are within MOCAP__RUN_MIN_ROWS of the run's first row r, on the
 * trailing L[r:, r:] (the rows above stay zero). */
void mocap__trsm_runs(int n, const double *L, int n0, int m, const int *lo, double *B);
/* T (lower, n0 + m square, overwritten) = B^T B for B of k rows with the
 * column structure of mocap__trsm_runs: the row panels [r0, r1) between
 * distinct first rows (at least MOCAP__RUN_MIN_ROWS high) meet only a prefix
 * of the columns, so one symmetric rank-k update per panel, the last (all
 * columns) first. */
void mocap__syrk_panels(int k, int n0, int m, const int *lo, const double *B, double *T);
/* Lower triangle of the n x n column-major a, packed by columns. */
void mocap__pack_lower(int n, const double *a, double *ap);
/* x <- L^{-1} x or L^{-T} x, L packed lower (dtpsv). */
void mocap__tpsv(int n, const double *Lp, double *x, int transpose);
/* x <- L^-T x for L packed lower by columns (n x n), without a library call
 * (the tree's node blocks). */
void mocap__packed_ltsolve(int n, const double *Lp, double *x);
/* The products with a matrix M (leading dimension nl) whose node a's rows
 * [off[a], off[a+1]) meet only the columns [lo[a], hi[a]): trans != 0:
 * y[cols] += M^T x (x over the rows), else y[rows] += M x (x over the
 * columns), one gemv per node on its range. */
void mocap__node_gemv(int trans, int nn, const int *off, const int *lo, const int *hi, const double *M, int nl,
                      const double *x, double *y);

#endif
