/* The C half of bench/gpu/python_vs_c.py: the pipelines of
 * bench/gpu/python_vs_c.dpp over device arrays of N elements through the C
 * API (dpp_run_device, outputs allocated once), timed call by call as the
 * Python half times its calls.  Prints one CSV row per entry:
 *   c,ENTRY,N,RUNS,MEDIAN_MS,MIN_MS,KERNEL_MS_PER_RUN,CHECKSUM
 * where CHECKSUM is the sum (in double, on the host) of the result's
 * elements (the scalar result itself for a scalar entry), for the Python
 * half to compare with its own.
 * usage: python_vs_c PROGRAM.dpp LOG2_N RUNS */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "dpp.h"

static double now_ms(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec * 1e3 + (double)t.tv_nsec * 1e-6;
}

static int cmp(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

#define CHECK(call)                                                                                              \
    do {                                                                                                         \
        dpp_status st_ = (call);                                                                                 \
        if (st_ != DPP_OK) {                                                                                     \
            fprintf(stderr, "%s:%d: %s failed (%d): %s\n", __FILE__, __LINE__, #call, (int)st_,                   \
                    dpp_last_error(ctx));                                                                        \
            exit(1);                                                                                             \
        }                                                                                                        \
    } while (0)

static dpp_value device_array(dpp_context *ctx, int64_t n)
{
    dpp_npy a = {.dtype = DPP_F32, .ndim = 1, .count = n};
    a.shape[0] = n;
    uint64_t p;
    CHECK(dpp_device_alloc(ctx, (size_t)n * sizeof(float), &p));
    a.data = (void *)(uintptr_t)p;
    return dpp_array(&a);
}

/* the sum of a device array's elements: its reduce through the program */
static double device_sum(dpp_program *prog, dpp_context *ctx, dpp_value *a)
{
    dpp_value r;
    CHECK(dpp_run_device(prog, "sum64", a, 1, NULL, 0, &r));
    return r.f[0];
}

int main(int argc, char **argv)
{
    if (argc != 4) {
        fprintf(stderr, "usage: %s PROGRAM.dpp LOG2_N RUNS\n", argv[0]);
        return 2;
    }
    int64_t n = (int64_t)1 << atoi(argv[2]);
    int runs = atoi(argv[3]);
    dpp_options o;
    dpp_options_default(&o);
    dpp_context *ctx = NULL;
    char err[1024];
    if (dpp_context_create(DPP_TARGET_CUDA, &o, &ctx, err, sizeof err) != DPP_OK) {
        fprintf(stderr, "%s\n", err);
        return 1;
    }
    dpp_program *prog = NULL;
    CHECK(dpp_compile_file(ctx, argv[1], &prog));
    /* the inputs, made on the device by the program itself */
    dpp_value x = device_array(ctx, n), y = device_array(ctx, n), out = device_array(ctx, n);
    dpp_value len = dpp_int(DPP_I32, n), seed, r;
    seed = dpp_int(DPP_I32, 1);
    dpp_value gen_args[2] = {len, seed};
    CHECK(dpp_run_device(prog, "inputs", gen_args, 2, &x, 1, &r));
    gen_args[1] = dpp_int(DPP_I32, 2);
    CHECK(dpp_run_device(prog, "inputs", gen_args, 2, &y, 1, &r));
    const char *entries[] = {"saxpy", "dotp", "pipe"};
    double *ms = malloc((size_t)runs * sizeof *ms);
    for (int e = 0; e < 3; e++) {
        const char *name = entries[e];
        int scalar = !strcmp(name, "dotp");
        dpp_value args[3] = {dpp_float(DPP_F32, 1.5), x, y};
        dpp_stats s0, s1;
        /* the first run compiles and loads the kernels */
        CHECK(dpp_run_device(prog, name, args, 3, scalar ? NULL : &out, !scalar, &r));
        dpp_get_stats(ctx, &s0);
        for (int i = 0; i < runs; i++) {
            double t0 = now_ms();
            CHECK(dpp_run_device(prog, name, args, 3, scalar ? NULL : &out, !scalar, &r));
            ms[i] = now_ms() - t0;
        }
        dpp_get_stats(ctx, &s1);
        double checksum = scalar ? r.f[0] : device_sum(prog, ctx, &out);
        qsort(ms, (size_t)runs, sizeof *ms, cmp);
        printf("c,%s,%lld,%d,%.4f,%.4f,%.4f,%.17g\n", name, (long long)n, runs, ms[runs / 2], ms[0],
               (s1.kernel_ms - s0.kernel_ms) / runs, checksum);
        fflush(stdout);
    }
    free(ms);
    uint64_t ptrs[3] = {(uint64_t)(uintptr_t)x.array.data, (uint64_t)(uintptr_t)y.array.data,
                        (uint64_t)(uintptr_t)out.array.data};
    for (int i = 0; i < 3; i++)
        CHECK(dpp_device_free(ctx, ptrs[i]));
    dpp_program_free(prog);
    dpp_context_destroy(ctx);
    return 0;
}
