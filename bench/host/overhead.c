/* The runtime's host work per CUDA call, measured without a GPU: with the
 * null driver (bench/host/null_driver.c, through DPP_LIBCUDA) every driver
 * call returns at once, so the wall time of a call is dpp's own work on the
 * host (argument checks, the plan, the kernel records, the buffer cache)
 * plus the null driver's trivial functions.  On a GPU this time comes before
 * the first launch reaches the device; a real driver adds its own cost per
 * launch.  Prints CSV: entry,call,n,us_per_call.
 * usage: host_overhead PRIMS.dpp [CALLS] */
#define _POSIX_C_SOURCE 200809L
#include "dpp.h"

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static double now_us(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec * 1e6 + (double)t.tv_nsec / 1e3;
}

static dpp_value device_array(dpp_dtype dtype, void *data, int64_t n0, int64_t n1)
{
    dpp_npy a;
    memset(&a, 0, sizeof a);
    a.dtype = dtype;
    a.ndim = n1 < 0 ? 1 : 2;
    a.shape[0] = n0;
    a.shape[1] = n1 < 0 ? 0 : n1;
    a.count = n1 < 0 ? n0 : n0 * n1;
    a.data = data;
    return dpp_array(&a);
}

int main(int argc, char **argv)
{
    if (argc < 2) {
        fprintf(stderr, "usage: host_overhead PRIMS.dpp [CALLS]\n");
        return 2;
    }
    int calls = argc > 2 ? atoi(argv[2]) : 20000;
    char err[1024];
    dpp_context *c = NULL;
    dpp_program *p = NULL;
    if (dpp_context_create(DPP_TARGET_CUDA, NULL, &c, err, sizeof err) != DPP_OK) {
        fprintf(stderr, "host_overhead: %s\n", err);
        return 1;
    }
    if (dpp_compile_file(c, argv[1], &p) != DPP_OK) {
        fprintf(stderr, "host_overhead: %s\n", dpp_last_error(c));
        return 1;
    }
    fprintf(stderr, "host_overhead: %s\n", dpp_context_device(c));
    const int64_t n = (int64_t)1 << 24;
    /* the null driver never reads these: they stand for device arrays,
     * apart as real ones would be (the API refuses an output that
     * overlaps an argument) */
    char *in = (char *)((uintptr_t)1 << 40), *in2 = in + ((uintptr_t)1 << 34), *out = in2 + ((uintptr_t)1 << 34);
    struct {
        const char *entry;
        int nargs, nouts;
        dpp_dtype dtype;
        int64_t n0, n1;
        int64_t scalar; /* the elements of a scalar result (a tuple's fields), or 0 */
    } cases[] = {
        {"scan_i32", 1, 1, DPP_I32, n, -1, 0},         {"reduce_i32", 1, 1, DPP_I32, n, -1, 1},
        {"map_scan_map", 1, 1, DPP_F32, n, -1, 0},     {"scan_compose", 2, 1, DPP_F32, n, -1, 0},
        {"reduce_compose", 2, 1, DPP_F32, n, -1, 2},   {"segreduce_f32", 1, 1, DPP_F32, n / 512, 512, 0},
        {"madd50", 1, 1, DPP_F32, n, -1, 0},
    };
    printf("entry,call,n,us_per_call\n");
    for (size_t k = 0; k < sizeof cases / sizeof cases[0]; k++) {
        dpp_value args[2] = {device_array(cases[k].dtype, in, cases[k].n0, cases[k].n1),
                             device_array(cases[k].dtype, in2, cases[k].n0, cases[k].n1)};
        int64_t out_n = cases[k].scalar ? cases[k].scalar : cases[k].n0;
        dpp_value outs[1] = {device_array(cases[k].dtype, out, out_n, -1)};
        for (int mode = 0; mode < 2; mode++) {
            double best = 1e300;
            for (int rep = 0; rep < 3; rep++) {
                double t0 = now_us();
                for (int i = 0; i < calls; i++) {
                    dpp_status st;
                    dpp_value r;
                    if (mode == 0) {
                        st = dpp_run_async(p, cases[k].entry, args, cases[k].nargs, outs, cases[k].nouts);
                    } else {
                        int nouts = cases[k].scalar ? 0 : cases[k].nouts; /* a scalar comes back in r */
                        st = dpp_run_device(p, cases[k].entry, args, cases[k].nargs, outs, nouts, &r);
                        if (st == DPP_OK)
                            dpp_value_free(&r);
                    }
                    if (st != DPP_OK) {
                        fprintf(stderr, "host_overhead: %s: %s\n", cases[k].entry, dpp_last_error(c));
                        return 1;
                    }
                }
                if (dpp_sync(c) != DPP_OK) {
                    fprintf(stderr, "host_overhead: %s\n", dpp_last_error(c));
                    return 1;
                }
                double us = (now_us() - t0) / calls;
                best = us < best ? us : best;
            }
            printf("%s,%s,%lld,%.2f\n", cases[k].entry, mode == 0 ? "dpp_run_async" : "dpp_run_device",
                   (long long)(cases[k].n0 * (cases[k].n1 < 0 ? 1 : cases[k].n1)), best);
        }
    }
    /* the staged kernels' counters and tile states are cleared only when
     * their buffer is new or grows: a handful of memsets in all these runs */
    dpp_stats st;
    dpp_get_stats(c, &st);
    fprintf(stderr, "host_overhead: %lld launches, %lld memsets\n", (long long)st.device_launches,
            (long long)st.device_memsets);
    if (st.device_memsets > 4 || st.device_launches < calls) {
        fprintf(stderr, "host_overhead: expected at most 4 memsets of tile state in %lld launches\n",
                (long long)st.device_launches);
        return 1;
    }
    dpp_program_free(p);
    dpp_context_destroy(c);
    return 0;
}
