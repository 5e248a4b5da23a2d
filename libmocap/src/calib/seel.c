/* seel.c: the functional joint axis and joint position fits of Seel, Raisch
 * & Schauer 2014 ("IMU-based joint angle measurement for gait analysis",
 * Sensors 14:6891), as small dense Levenberg-Marquardt problems (at most six
 * unknowns). Reads only the samples it is given; allocates nothing. */
#include <math.h>
#include <string.h>

#include "calib/calib_internal.h"
#include "mocap/vec3.h"

/* Levenberg-Marquardt constants: start, shrink and growth of the damping,
 * its ceiling (give up), and the relative cost change that ends the fit. */
#define LM_MU0 1e-3
#define LM_MU_DOWN (1.0 / 3.0)
#define LM_MU_UP 4.0
#define LM_MU_MAX 1e10
#define LM_REL_COST_TOL 1e-12
/* Below this norm |g x j| (rad/s) the residual's gradient is not defined and
 * the sample is left out of the normal equations. */
#define AXIS_EPS 1e-9

#define NP_MAX 6

/* Cost and (if H, gr non-NULL) the Gauss-Newton normal equations at x. */
typedef double (*lm_eval_fn)(void *ctx, const double *x, double *H, double *gr);
typedef void (*lm_retract_fn)(const double *x, const double *dx, double *out);

/* Solves A x = b for a symmetric positive definite A (n <= NP_MAX) by
 * Cholesky; returns -1 if A is not positive definite. */
static int chol_solve(const double *A, const double *b, int n, double *x) {
  double L[NP_MAX * NP_MAX];
  memset(L, 0, sizeof L);
  for (int i = 0; i < n; i++) {
    for (int j = 0; j <= i; j++) {
      double s = A[i * n + j];
      for (int k = 0; k < j; k++) s -= L[i * n + k] * L[j * n + k];
      if (i == j) {
        if (!(s > 0)) return -1;
        L[i * n + i] = sqrt(s);
      } else {
        L[i * n + j] = s / L[j * n + j];
      }
    }
  }
  double y[NP_MAX];
  for (int i = 0; i < n; i++) {
    double s = b[i];
    for (int k = 0; k < i; k++) s -= L[i * n + k] * y[k];
    y[i] = s / L[i * n + i];
  }
  for (int i = n - 1; i >= 0; i--) {
    double s = y[i];
    for (int k = i + 1; k < n; k++) s -= L[k * n + i] * x[k];
    x[i] = s / L[i * n + i];
  }
  return 0;
}

/* Minimises the cost of eval over x (nx stored values, np tangent
 * dimensions); returns the iterations, or -1 if the cost is not finite. */
static int lm_run(void *ctx, lm_eval_fn eval, lm_retract_fn retract, int nx, int np, int max_it,
                  double *x, double *cost_out) {
  double H[NP_MAX * NP_MAX], gr[NP_MAX], A[NP_MAX * NP_MAX], dx[NP_MAX], xn[NP_MAX];
  double mu = LM_MU0;
  double cost = eval(ctx, x, H, gr);
  if (!isfinite(cost)) return -1;
  int it = 0;
  while (it < max_it) {
    it++;
    memcpy(A, H, sizeof(double) * (size_t)(np * np));
    double tr = 0;
    for (int i = 0; i < np; i++) tr += H[i * np + i];
    for (int i = 0; i < np; i++) A[i * np + i] += mu * H[i * np + i] + 1e-12 * tr + 1e-300;
    double b[NP_MAX];
    for (int i = 0; i < np; i++) b[i] = -gr[i];
    if (chol_solve(A, b, np, dx) != 0) {
      mu *= LM_MU_UP;
      if (mu > LM_MU_MAX) break;
      continue;
    }
    retract(x, dx, xn);
    double cn = eval(ctx, xn, NULL, NULL);
    if (isfinite(cn) && cn <= cost) {
      double drop = cost - cn;
      memcpy(x, xn, sizeof(double) * (size_t)nx);
      cost = eval(ctx, x, H, gr);
      mu = fmax(mu * LM_MU_DOWN, 1e-12);
      if (drop <= LM_REL_COST_TOL * cost) break;
    } else {
      mu *= LM_MU_UP;
      if (mu > LM_MU_MAX) break;
    }
  }
  *cost_out = cost;
  return it;
}

/* ---- joint axis ---------------------------------------------------------
 * x = [j1 (3), j2 (3)], unit vectors; tangent d = [d1 (2), d2 (2)]. */

/* An orthonormal basis b1, b2 of the plane orthogonal to the unit vector j. */
static void tangent_basis(const double j[3], double b1[3], double b2[3]) {
  double e[3] = {0, 0, 0};
  int m = 0;
  for (int i = 1; i < 3; i++)
    if (fabs(j[i]) < fabs(j[m])) m = i;
  e[m] = 1.0;
  mocap_vec3_cross(j, e, b1);
  mocap_vec3_scale(b1, 1.0 / mocap_vec3_norm(b1), b1);
  mocap_vec3_cross(j, b1, b2);
}

static void axis_retract(const double *x, const double *dx, double *out) {
  for (int s = 0; s < 2; s++) {
    double b1[3], b2[3];
    tangent_basis(x + 3 * s, b1, b2);
    for (int i = 0; i < 3; i++) out[3 * s + i] = x[3 * s + i] + b1[i] * dx[2 * s] + b2[i] * dx[2 * s + 1];
    double n = mocap_vec3_norm(out + 3 * s);
    mocap_vec3_scale(out + 3 * s, 1.0 / n, out + 3 * s);
  }
}

/* |g x j| and its gradient with respect to j: (j |g|^2 - g (g . j)) / |g x j|. */
static double cross_norm(const double g[3], const double j[3], double d[3]) {
  double c[3];
  mocap_vec3_cross(g, j, c);
  double f = mocap_vec3_norm(c);
  if (d) {
    if (f > AXIS_EPS) {
      double gg = mocap_vec3_dot(g, g), gj = mocap_vec3_dot(g, j);
      for (int i = 0; i < 3; i++) d[i] = (j[i] * gg - g[i] * gj) / f;
    } else {
      d[0] = d[1] = d[2] = 0;
    }
  }
  return f;
}

static double axis_eval(void *ctx, const double *x, double *H, double *gr) {
  const mocap__calib_pair *p = ctx;
  double b[4][3];
  if (H) {
    tangent_basis(x, b[0], b[1]);
    tangent_basis(x + 3, b[2], b[3]);
    memset(H, 0, sizeof(double) * 16);
    memset(gr, 0, sizeof(double) * 4);
  }
  double cost = 0;
  for (size_t k = 0; k < p->n; k++) {
    double d1[3], d2[3];
    double e = cross_norm(p->g1 + 3 * k, x, H ? d1 : NULL) - cross_norm(p->g2 + 3 * k, x + 3, H ? d2 : NULL);
    cost += e * e;
    if (H) {
      double r[4] = {mocap_vec3_dot(d1, b[0]), mocap_vec3_dot(d1, b[1]), -mocap_vec3_dot(d2, b[2]),
                     -mocap_vec3_dot(d2, b[3])};
      for (int i = 0; i < 4; i++) {
        gr[i] += r[i] * e;
        for (int j = 0; j < 4; j++) H[i * 4 + j] += r[i] * r[j];
      }
    }
  }
  return cost;
}

int mocap__calib_fit_axis(const mocap__calib_pair *p, int max_iterations, double j1[3], double j2[3],
                          double *rms) {
  if (!p || p->n == 0) return -1;
  double x[6];
  for (int i = 0; i < 3; i++) {
    x[i] = j1[i];
    x[3 + i] = j2[i];
  }
  for (int s = 0; s < 2; s++) {
    double n = mocap_vec3_norm(x + 3 * s);
    if (!(n > 0) || !isfinite(n)) return -1;
    mocap_vec3_scale(x + 3 * s, 1.0 / n, x + 3 * s);
  }
  double cost = 0;
  mocap__calib_pair pc = *p;
  int it = lm_run(&pc, axis_eval, axis_retract, 6, 4, max_iterations, x, &cost);
  if (it < 0) return -1;
  for (int i = 0; i < 6; i++)
    if (!isfinite(x[i])) return -1;
  for (int i = 0; i < 3; i++) {
    j1[i] = x[i];
    j2[i] = x[3 + i];
  }
  *rms = sqrt(cost / (double)p->n);
  return it;
}

/* ---- joint position -----------------------------------------------------
 * x = [o1 (3), o2 (3)], Euclidean. */

typedef struct pos_ctx {
  const mocap__calib_pair *p;
  double w;                 /* prior weight, (m/s^2)/m */
  double prior[6];
  double data_cost;         /* of the last evaluation */
} pos_ctx;

static void pos_retract(const double *x, const double *dx, double *out) {
  for (int i = 0; i < 6; i++) out[i] = x[i] + dx[i];
}

/* v = a + g x (g x o) + dg x o, and M with v = a + M o. */
static void point_acc(const double a[3], const double g[3], const double dg[3], const double o[3], double v[3],
                      double M[9]) {
  double S[9], D[9], SS[9];
  mocap_mat3_skew(g, S);
  mocap_mat3_skew(dg, D);
  mocap_mat3_mul(S, S, SS);
  for (int i = 0; i < 9; i++) M[i] = SS[i] + D[i];
  mocap_mat3_mulv(M, o, v);
  mocap_vec3_add(v, a, v);
}

static double pos_eval(void *vctx, const double *x, double *H, double *gr) {
  pos_ctx *c = vctx;
  const mocap__calib_pair *p = c->p;
  if (H) {
    memset(H, 0, sizeof(double) * 36);
    memset(gr, 0, sizeof(double) * 6);
  }
  double cost = 0;
  for (size_t k = 0; k < p->n; k++) {
    double v1[3], v2[3], M1[9], M2[9];
    point_acc(p->a1 + 3 * k, p->g1 + 3 * k, p->dg1 + 3 * k, x, v1, M1);
    point_acc(p->a2 + 3 * k, p->g2 + 3 * k, p->dg2 + 3 * k, x + 3, v2, M2);
    double n1 = mocap_vec3_norm(v1), n2 = mocap_vec3_norm(v2);
    double e = n1 - n2;
    cost += e * e;
    if (H && n1 > 0 && n2 > 0) {
      double r[6], t1[3], t2[3];
      mocap_mat3_tmulv(M1, v1, t1);
      mocap_mat3_tmulv(M2, v2, t2);
      for (int i = 0; i < 3; i++) {
        r[i] = t1[i] / n1;
        r[3 + i] = -t2[i] / n2;
      }
      for (int i = 0; i < 6; i++) {
        gr[i] += r[i] * e;
        for (int j = 0; j < 6; j++) H[i * 6 + j] += r[i] * r[j];
      }
    }
  }
  c->data_cost = cost;
  for (int i = 0; i < 6; i++) {
    double e = c->w * (x[i] - c->prior[i]);
    cost += e * e;
    if (H) {
      gr[i] += c->w * e;
      H[i * 6 + i] += c->w * c->w;
    }
  }
  return cost;
}

int mocap__calib_fit_position(const mocap__calib_pair *p, int max_iterations, double prior, const double p1[3],
                              const double p2[3], double o1[3], double o2[3], double *rms) {
  if (!p || p->n == 0) return -1;
  pos_ctx c;
  c.p = p;
  c.w = prior * sqrt((double)p->n);
  c.data_cost = 0;
  double x[6];
  for (int i = 0; i < 3; i++) {
    c.prior[i] = p1[i];
    c.prior[3 + i] = p2[i];
    x[i] = o1[i];
    x[3 + i] = o2[i];
  }
  double cost = 0;
  int it = lm_run(&c, pos_eval, pos_retract, 6, 6, max_iterations, x, &cost);
  if (it < 0) return -1;
  for (int i = 0; i < 6; i++)
    if (!isfinite(x[i])) return -1;
  pos_eval(&c, x, NULL, NULL);
  for (int i = 0; i < 3; i++) {
    o1[i] = x[i];
    o2[i] = x[3 + i];
  }
  *rms = sqrt(c.data_cost / (double)p->n);
  return it;
}
