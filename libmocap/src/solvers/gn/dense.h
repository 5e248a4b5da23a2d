/* dense.h (internal): the dense kernels of the structured solver, column-major,
 * on the Fortran BLAS/LAPACK interface (the packaged ATLAS or reference
 * implementation; docs/solver.md has the measurements behind this choice). */
#ifndef MOCAP__DENSE_H
#define MOCAP__DENSE_H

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

#endif
