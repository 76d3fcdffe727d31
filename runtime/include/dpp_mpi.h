/* dpp_mpi.h: a program's operator across MPI ranks (libdpp_mpi, built
 * with -DDPP_MPI=ON).
 *
 * The distributed layer is what falls out of a reduce and a scan whose
 * operator is the program's own: each rank reduces (or scans) its part with
 * dpp_run, then these combine the ranks' results with the same operator,
 * applied by dpp_apply_op (the interpreter's definition) inside an MPI_Op
 * made non-commutative, so MPI combines in rank order: rank 0's value first.
 * The operator must be associative (as a reduce's must); it need not be
 * commutative.  Not a distributed array language: arrays stay on their
 * rank, and a scan's local result is shifted by the rank's prefix with one
 * more dpp_run (see tests/runtime/mpi_ops.c).
 *
 * Each call is collective over comm: every rank makes it with a value of
 * the same type (checked: a mismatch fails on every rank).  The MPI_Op's
 * state is the calling thread's: one call at a time per thread.
 */
#ifndef DPP_MPI_H
#define DPP_MPI_H

#include "dpp.h"

#include <mpi.h>

/* *out = op(v_0, v_1, ..., v_{P-1}) on every rank, v_r rank r's local. */
dpp_status dpp_mpi_allreduce(dpp_program *program, const char *op, const dpp_value *local, dpp_value *out,
                             MPI_Comm comm);

/* *out = op(v_0, ..., v_{r-1}) on rank r: the exclusive prefix of the ranks
 * before it (rank 0: the operator's neutral element). */
dpp_status dpp_mpi_exscan(dpp_program *program, const char *op, const dpp_value *local, dpp_value *out,
                          MPI_Comm comm);

#endif
