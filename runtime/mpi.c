/* mpi.c: a program's operator across MPI ranks (dpp_mpi.h).
 *
 * A value (a scalar, vector or tuple of them) travels as a flat record of
 * 8-byte slots, one per component (int64 for bools and integers, double for
 * floats: each holds its dtype's values exactly), in the order of a depth-
 * first walk; its shape is the local value's, the same on every rank. */
#include "dpp_mpi.h"
#include "runtime.h" /* runtime_fail: the context's message */

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static bool is_float(dpp_dtype t) { return t == DPP_F16 || t == DPP_F32 || t == DPP_F64; }

/* the slots of v (its scalars' components); -1 for an array inside */
static int slots(const dpp_value *v)
{
    if (v->kind == DPP_VALUE_SCALAR)
        return v->width;
    if (v->kind == DPP_VALUE_ARRAY)
        return -1;
    int n = 0;
    for (int i = 0; i < v->count; i++) {
        int k = slots(&v->items[i]);
        if (k < 0)
            return -1;
        n += k;
    }
    return n;
}

/* a hash of v's shape and dtypes, to find ranks that disagree */
static uint64_t shape_hash(const dpp_value *v, uint64_t h)
{
    h = (h ^ (uint64_t)(v->kind * 64 + v->dtype * 8 + v->width)) * 1099511628211ull;
    for (int i = 0; v->kind == DPP_VALUE_TUPLE && i < v->count; i++)
        h = shape_hash(&v->items[i], h);
    return (h ^ (uint64_t)v->count) * 1099511628211ull;
}

static void pack(const dpp_value *v, int64_t **at)
{
    if (v->kind == DPP_VALUE_TUPLE) {
        for (int i = 0; i < v->count; i++)
            pack(&v->items[i], at);
        return;
    }
    for (int c = 0; c < v->width; c++, (*at)++)
        if (is_float(v->dtype))
            memcpy(*at, &v->f[c], 8);
        else
            **at = v->i[c];
}

/* the slots into a copy of the shape v (whose tuples are allocated) */
static void unpack(dpp_value *v, const int64_t **at)
{
    if (v->kind == DPP_VALUE_TUPLE) {
        for (int i = 0; i < v->count; i++)
            unpack(&v->items[i], at);
        return;
    }
    for (int c = 0; c < v->width; c++, (*at)++)
        if (is_float(v->dtype))
            memcpy(&v->f[c], *at, 8);
        else
            v->i[c] = **at;
}

/* a deep copy of v's shape (tuples allocated; scalars as they are) */
static bool copy_shape(const dpp_value *v, dpp_value *out)
{
    *out = *v;
    if (v->kind != DPP_VALUE_TUPLE)
        return true;
    out->items = calloc((size_t)v->count + 1, sizeof *out->items);
    if (!out->items)
        return false;
    for (int i = 0; i < v->count; i++)
        if (!copy_shape(&v->items[i], &out->items[i]))
            return false;
    return true;
}

/* what the MPI_Op's function needs, the calling thread's */
static _Thread_local struct {
    dpp_program *program;
    const char *op;
    const dpp_value *shape;
    int nslots;
    dpp_status status;
    char error[512];
} call;

/* inout = op(in, inout): MPI's order, in from the lower ranks */
static void combine(void *in, void *inout, int *len, MPI_Datatype *type)
{
    (void)type;
    for (int e = 0; e < *len; e++) {
        const int64_t *a = (const int64_t *)in + (size_t)e * (size_t)call.nslots;
        int64_t *b = (int64_t *)inout + (size_t)e * (size_t)call.nslots;
        dpp_value x, y, r;
        if (call.status != DPP_OK || !copy_shape(call.shape, &x) || !copy_shape(call.shape, &y)) {
            call.status = call.status != DPP_OK ? call.status : DPP_ERROR_MEMORY;
            return;
        }
        const int64_t *p = a, *q = b;
        unpack(&x, &p);
        unpack(&y, &q);
        dpp_status st = dpp_apply_op(call.program, call.op, &x, &y, &r);
        if (st == DPP_OK) {
            int64_t *w = b;
            pack(&r, &w);
            dpp_value_free(&r);
        } else {
            call.status = st;
        }
        dpp_value_free(&x);
        dpp_value_free(&y);
    }
}

typedef enum { ALLREDUCE, EXSCAN } Collective;

static dpp_status across(dpp_program *program, const char *op, const dpp_value *local, dpp_value *out,
                         MPI_Comm comm, Collective what)
{
    memset(out, 0, sizeof *out);
    int n = slots(local);
    /* every rank's value has one shape, or every rank fails */
    uint64_t mine = n < 0 ? 0 : shape_hash(local, 14695981039346656037ull), lo = 0, hi = 0;
    MPI_Allreduce(&mine, &lo, 1, MPI_UINT64_T, MPI_MIN, comm);
    MPI_Allreduce(&mine, &hi, 1, MPI_UINT64_T, MPI_MAX, comm);
    if (n < 0 || lo != hi)
        return runtime_fail(dpp_program_context(program), DPP_ERROR_ARGUMENT,
                            n < 0 ? "dpp_mpi: operator '%s' combines scalars and tuples, not arrays"
                                  : "dpp_mpi: operator '%s': the ranks' values differ in type or shape", op ? op : "");
    /* the operator checked on the local value first, so that a wrong name
     * or type fails here (on every rank: the shapes agree) */
    dpp_value check;
    dpp_status st = dpp_apply_op(program, op, local, local, &check);
    if (st != DPP_OK)
        return st;
    dpp_value_free(&check);
    int64_t *send = calloc((size_t)n + 1, 8), *recv = calloc((size_t)n + 1, 8);
    if (!send || !recv || !copy_shape(local, out)) {
        free(send);
        free(recv);
        dpp_value_free(out);
        return DPP_ERROR_MEMORY;
    }
    int64_t *w = send;
    pack(local, &w);
    MPI_Datatype record;
    MPI_Type_contiguous(n * 8, MPI_BYTE, &record);
    MPI_Type_commit(&record);
    MPI_Op mpi_op;
    MPI_Op_create(combine, 0 /* not commutative: rank order */, &mpi_op);
    call.program = program;
    call.op = op;
    call.shape = local;
    call.nslots = n;
    call.status = DPP_OK;
    int code = what == ALLREDUCE ? MPI_Allreduce(send, recv, 1, record, mpi_op, comm)
                                 : MPI_Exscan(send, recv, 1, record, mpi_op, comm);
    MPI_Op_free(&mpi_op);
    MPI_Type_free(&record);
    /* a failure inside the operator on any rank fails every rank */
    int failed = code != MPI_SUCCESS || call.status != DPP_OK, any = 0;
    MPI_Allreduce(&failed, &any, 1, MPI_INT, MPI_LOR, comm);
    int rank = 0;
    MPI_Comm_rank(comm, &rank);
    if (!any) {
        if (what == EXSCAN && rank == 0) {
            /* MPI leaves rank 0's exclusive prefix undefined: the neutral element */
            dpp_value_free(out);
            st = dpp_op_neutral(program, op, out);
        } else {
            const int64_t *r = recv;
            unpack(out, &r);
        }
    } else {
        dpp_value_free(out);
        st = call.status != DPP_OK ? call.status
             : runtime_fail(dpp_program_context(program), DPP_ERROR_RUN, "dpp_mpi: operator '%s' failed on another rank%s", op,
                            code != MPI_SUCCESS ? " (or MPI failed here)" : "");
    }
    free(send);
    free(recv);
    return st;
}

dpp_status dpp_mpi_allreduce(dpp_program *program, const char *op, const dpp_value *local, dpp_value *out,
                             MPI_Comm comm)
{
    return across(program, op, local, out, comm, ALLREDUCE);
}

dpp_status dpp_mpi_exscan(dpp_program *program, const char *op, const dpp_value *local, dpp_value *out,
                          MPI_Comm comm)
{
    return across(program, op, local, out, comm, EXSCAN);
}
