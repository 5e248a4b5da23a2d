/* riccati.h (internal): the structured KKT back end (riccati/, docs/solver.md):
 * per stage the local variables and their constraints are eliminated onto the
 * coupled state, and the block-tridiagonal system that remains, with the
 * global blocks as a border, is factorised by the Riccati recursion. It
 * implements backend.h (mocap__riccati_backend_create); what is particular to
 * it is here, for tests and benchmarks. */
#ifndef MOCAP__RICCATI_H
#define MOCAP__RICCATI_H

#include "solvers/gn/backend.h"

typedef struct mocap__kkt_riccati mocap__kkt_riccati;

/* The Riccati back end behind be, or NULL when be is another. */
mocap__kkt_riccati *mocap__riccati_of(const mocap__backend *be);
/* Stages per chunk: the number of stages when every factor is kept. */
int mocap__kkt_riccati_chunk(const mocap__kkt_riccati *k);
/* Whether the store holds every factor of the last successful factorisation
 * (no chunks, and no factorisation failed since): what the selected
 * inversion (riccati/marginals.c) needs. */
int mocap__riccati_factors_kept(const mocap__kkt_riccati *k);
/* Stages whose local block is eliminated along its tree; *kkt (if not NULL)
 * gets those of them that eliminate the constraints node by node too. */
int mocap__kkt_riccati_tree_stages(const mocap__kkt_riccati *k, int *kkt);
/* Whether the process's BLAS may be called from several threads at once
 * (riccati/partition.c). */
int mocap__riccati_blas_thread_safe(void);

#endif
