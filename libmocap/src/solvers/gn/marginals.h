/* marginals.h (internal): the posterior marginal covariances of groups of
 * blocks from the Riccati back end's factors (riccati/marginals.c), for
 * mocap_gn_marginals and a solve's mocap_gn_options.marginals (marginals.c;
 * docs/solver.md, "Posterior uncertainty").
 *
 * The covariance is the primal block of the inverse of the KKT matrix
 *   [H + reg I  A^T]
 *   [A          0  ]
 * that the last factorisation made (H the Gauss-Newton matrix, with the
 * constraint curvature when it had multipliers), i.e. the inverse of H
 * restricted to the constraints' null space. Group g holds the blocks
 * blocks[start[g] .. start[g+1]): all local blocks of one stage, all
 * coupled blocks of one stage, or all global (border) blocks; its d x d
 * covariance (d the sum of their tangent sizes, in the given order) is
 * written column-major at cov + off[g]. */
#ifndef MOCAP__GN_MARGINALS_H
#define MOCAP__GN_MARGINALS_H

#include <stddef.h>

#include "solvers/gn/backend.h"
#include "solvers/gn/riccati.h"

/* After a successful factorisation of k whose factors are all kept (one or
 * two parts, no chunks; a step since does not matter): MOCAP_E_UNSUPPORTED
 * otherwise (or for a group that mixes kinds or stages, or holds a constant
 * block), MOCAP_SINGULAR when a stage's local KKT block is singular,
 * MOCAP_E_NOMEM. With two parts, the parts' passes run in the back end's
 * threads. */
int mocap__ric_marginals(mocap__kkt_riccati *k, size_t n_groups, const size_t *start, const int *blocks,
                         const size_t *off, double *cov);

/* The groups' covariances from be's last factorisation (Riccati only), with
 * err filled ("gn: marginals: ...") on failure. */
int mocap__gn_marginals_of(mocap__backend *be, const mocap_problem *p, size_t n_groups, const size_t *group_start,
                           const int *blocks, double *cov, mocap_error *err);

#endif
