/* handwritten.c: the same pipelines as kernels.dpp written by hand in C
 * with OpenMP, compiled with -O3 -march=native: one fused loop each, and a
 * multi-pass version of map-scan-map (one parallel loop per operation, as
 * an eager array library runs it) for --no-fuse to be compared against.
 * The scans are the classic two-pass parallel scan: each thread sums its
 * block, the block sums are scanned, then each thread scans its block
 * again from its offset. */
#include "handwritten.h"

#include <omp.h>
#include <stdlib.h>

void hw_saxpy(int64_t n, float a, const float *x, const float *y, float *out)
{
#pragma omp parallel for schedule(static)
    for (int64_t i = 0; i < n; i++)
        out[i] = a * x[i] + y[i];
}

float hw_sum(int64_t n, const float *x)
{
    float s = 0.0f;
#pragma omp parallel for schedule(static) reduction(+ : s)
    for (int64_t i = 0; i < n; i++)
        s += x[i];
    return s;
}

/* f(x) before the scan and g(s) after it; mode 0: identity, identity;
 * mode 1: square, half */
static void scan2(int64_t n, const float *x, float *out, int mode)
{
    int nt = omp_get_max_threads();
    float *block = calloc((size_t)nt + 1, sizeof(float));
#pragma omp parallel
    {
        int t = omp_get_thread_num(), T = omp_get_num_threads();
        int64_t lo = n * t / T, hi = n * (t + 1) / T;
        float s = 0.0f;
        for (int64_t i = lo; i < hi; i++)
            s += mode ? x[i] * x[i] : x[i];
        block[t + 1] = s;
#pragma omp barrier
#pragma omp single
        for (int k = 1; k <= T; k++)
            block[k] += block[k - 1];
        float run = block[t];
        if (mode) {
            for (int64_t i = lo; i < hi; i++) {
                run += x[i] * x[i];
                out[i] = 0.5f * run;
            }
        } else {
            for (int64_t i = lo; i < hi; i++) {
                run += x[i];
                out[i] = run;
            }
        }
    }
    free(block);
}

void hw_prefix_sum(int64_t n, const float *x, float *out) { scan2(n, x, out, 0); }

void hw_map_scan_map(int64_t n, const float *x, float *out) { scan2(n, x, out, 1); }

void hw_map_scan_map_passes(int64_t n, const float *x, float *t1, float *t2, float *out)
{
#pragma omp parallel for schedule(static)
    for (int64_t i = 0; i < n; i++)
        t1[i] = x[i] * x[i];
    scan2(n, t1, t2, 0);
#pragma omp parallel for schedule(static)
    for (int64_t i = 0; i < n; i++)
        out[i] = 0.5f * t2[i];
}
