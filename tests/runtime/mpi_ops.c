/* dpp_mpi_allreduce and dpp_mpi_exscan (dpp_mpi.h) against the
 * interpreter, run by mpiexec on any number of ranks: each rank reduces its
 * part of an array with dpp_run, the ranks' results are combined with the
 * program's operator, and the result must be the interpreter's reduce (and
 * exclusive scan) of the whole array.  The integer operator is not
 * commutative (composition of maps x -> m x + c), so a wrong order is
 * caught; a float sum checks the float path within reassociation.  Then
 * misuse: an unknown operator, and ranks passing values of different types,
 * fail on every rank with a message.  Rank 0 prints "N passed, M failed". */
#include "dpp_mpi.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const char program[] =
    "op aff(a: (i32, i32), b: (i32, i32)) -> (i32, i32) neutral (1, 0) = (a.0 * b.0, a.1 * b.0 + b.1)\n"
    "op addf(a: f32, b: f32) -> f32 neutral 0.0 = a + b\n"
    "entry total(m: [n]i32, c: [n]i32) -> (i32, i32) = reduce(aff, map(|a, b| (a, b), m, c))\n"
    "entry sum(x: [n]f32) -> f32 = reduce(addf, x)\n"
    "entry scanned(o0: i32, o1: i32, m: [n]i32, c: [n]i32) -> [n](i32, i32) =\n"
    "    map(|p| aff((o0, o1), p), exscan(aff, map(|a, b| (a, b), m, c)))\n";

static int passed, failed, rank, nranks;

static void check(const char *what, int ok)
{
    if (ok) {
        passed++;
    } else {
        failed++;
        fprintf(stderr, "FAIL rank %d: %s\n", rank, what);
    }
}

static dpp_npy array(dpp_dtype t, int64_t n, void *data)
{
    dpp_npy a = {.dtype = t, .ndim = 1, .count = n, .data = data};
    a.shape[0] = n;
    return a;
}

static dpp_program *compile(dpp_target t, dpp_context **ctx)
{
    char err[1024];
    dpp_options o;
    dpp_options_default(&o);
    o.threads = 1;
    if (dpp_context_create(t, &o, ctx, err, sizeof err) != DPP_OK &&
        dpp_context_create(DPP_TARGET_INTERP, &o, ctx, err, sizeof err) != DPP_OK) {
        fprintf(stderr, "rank %d: %s\n", rank, err);
        exit(1);
    }
    dpp_program *p = NULL;
    if (dpp_compile(*ctx, "mpi_ops.dpp", program, sizeof program - 1, &p) != DPP_OK) {
        fprintf(stderr, "rank %d: %s\n", rank, dpp_last_error(*ctx));
        exit(1);
    }
    return p;
}

/* total (a tuple of two i32) of m, c over [lo, hi) */
static dpp_value total(dpp_program *p, const int32_t *m, const int32_t *c, int64_t lo, int64_t hi)
{
    dpp_npy a = array(DPP_I32, hi - lo, (void *)(m + lo)), b = array(DPP_I32, hi - lo, (void *)(c + lo));
    dpp_value args[2] = {dpp_array(&a), dpp_array(&b)}, r = {0};
    if (dpp_run(p, "total", args, 2, &r) != DPP_OK)
        fprintf(stderr, "rank %d: total: %s\n", rank, dpp_last_error(dpp_program_context(p)));
    return r;
}

static int same_pair(const dpp_value *a, const dpp_value *b)
{
    return a->kind == DPP_VALUE_TUPLE && b->kind == DPP_VALUE_TUPLE && a->count == 2 && b->count == 2 &&
           a->items[0].i[0] == b->items[0].i[0] && a->items[1].i[0] == b->items[1].i[0];
}

int main(int argc, char **argv)
{
    MPI_Init(&argc, &argv);
    MPI_Comm_rank(MPI_COMM_WORLD, &rank);
    MPI_Comm_size(MPI_COMM_WORLD, &nranks);
    enum { N = 1000 };
    int32_t m[N], c[N];
    float x[N];
    for (int i = 0; i < N; i++) {
        m[i] = i * 7 % 3 == 0 ? -1 : 1;
        c[i] = i * 13 % 11 - 5;
        x[i] = (float)(1.0 / (1 + i % 17));
    }
    int64_t lo = (int64_t)N * rank / nranks, hi = (int64_t)N * (rank + 1) / nranks;
    dpp_context *ctx, *ref_ctx;
    dpp_program *p = compile(DPP_TARGET_CPU, &ctx), *ref = compile(DPP_TARGET_INTERP, &ref_ctx);

    /* the reduce: the ranks' totals combined, against the whole */
    dpp_value local = total(p, m, c, lo, hi), all = {0}, whole = total(ref, m, c, 0, N);
    check("allreduce runs", dpp_mpi_allreduce(p, "aff", &local, &all, MPI_COMM_WORLD) == DPP_OK ||
                                (fprintf(stderr, "rank %d: %s\n", rank, dpp_last_error(ctx)), 0));
    check("allreduce is the whole array's reduce, in rank order", same_pair(&all, &whole));

    /* the exclusive scan: each rank's prefix is the reduce of the ranks before it */
    dpp_value prefix = {0}, before = total(ref, m, c, 0, lo);
    check("exscan runs", dpp_mpi_exscan(p, "aff", &local, &prefix, MPI_COMM_WORLD) == DPP_OK);
    check("exscan is the reduce of the elements before this rank's", same_pair(&prefix, &before));

    /* the whole distributed scan: the local exclusive scan shifted by the prefix */
    if (prefix.kind == DPP_VALUE_TUPLE && hi > lo) {
        dpp_npy a = array(DPP_I32, hi - lo, m + lo), b = array(DPP_I32, hi - lo, c + lo);
        dpp_npy wa = array(DPP_I32, N, m), wb = array(DPP_I32, N, c);
        dpp_value args[4] = {dpp_int(DPP_I32, prefix.items[0].i[0]), dpp_int(DPP_I32, prefix.items[1].i[0]),
                             dpp_array(&a), dpp_array(&b)};
        dpp_value wargs[4] = {dpp_int(DPP_I32, 1), dpp_int(DPP_I32, 0), dpp_array(&wa), dpp_array(&wb)};
        dpp_value mine = {0}, want = {0};
        int ok = dpp_run(p, "scanned", args, 4, &mine) == DPP_OK && dpp_run(ref, "scanned", wargs, 4, &want) == DPP_OK;
        for (int k = 0; k < 2 && ok; k++)
            ok = !memcmp(mine.items[k].array.data, (int32_t *)want.items[k].array.data + lo,
                         sizeof(int32_t) * (size_t)(hi - lo));
        check("the distributed exclusive scan is the whole array's", ok);
        dpp_value_free(&mine);
        dpp_value_free(&want);
    }

    /* a float operator: within the reassociation of 1000 additions */
    dpp_npy xs = array(DPP_F32, hi - lo, x + lo), wx = array(DPP_F32, N, x);
    dpp_value xa = dpp_array(&xs), wxa = dpp_array(&wx), s = {0}, fs = {0}, ws = {0};
    dpp_run(p, "sum", &xa, 1, &s);
    dpp_run(ref, "sum", &wxa, 1, &ws);
    check("float allreduce runs", dpp_mpi_allreduce(p, "addf", &s, &fs, MPI_COMM_WORLD) == DPP_OK);
    check("float allreduce within 1000 u of the whole array's sum",
          fabs(fs.f[0] - ws.f[0]) <= 1000 * 0x1p-24 * fabs(ws.f[0]));

    /* misuse fails on every rank, with a message */
    dpp_value bad = {0};
    dpp_status st = dpp_mpi_allreduce(p, "no_such_op", &local, &bad, MPI_COMM_WORLD);
    check("an unknown operator is an error", st == DPP_ERROR_ARGUMENT &&
                                                 strstr(dpp_last_error(ctx), "no operator 'no_such_op'"));
    if (nranks > 1) {
        dpp_value scalar = dpp_int(DPP_I32, 3);
        st = dpp_mpi_allreduce(p, "aff", rank == 1 ? &scalar : &local, &bad, MPI_COMM_WORLD);
        check("values of different types on different ranks are an error on every rank",
              st == DPP_ERROR_ARGUMENT && strstr(dpp_last_error(ctx), "differ in type"));
    }

    dpp_value_free(&local);
    dpp_value_free(&all);
    dpp_value_free(&whole);
    dpp_value_free(&prefix);
    dpp_value_free(&before);
    dpp_program_free(p);
    dpp_program_free(ref);
    dpp_context_destroy(ctx);
    dpp_context_destroy(ref_ctx);
    int counts[2] = {passed, failed}, sums[2] = {0, 0};
    MPI_Reduce(counts, sums, 2, MPI_INT, MPI_SUM, 0, MPI_COMM_WORLD);
    if (rank == 0)
        printf("%d ranks: %d passed, %d failed\n", nranks, sums[0], sums[1]);
    int any = failed, all_failed = 0;
    MPI_Allreduce(&any, &all_failed, 1, MPI_INT, MPI_MAX, MPI_COMM_WORLD);
    MPI_Finalize();
    return all_failed ? 1 : 0;
}
