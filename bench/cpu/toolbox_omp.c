/* toolbox_omp.c: the toolbox benchmark's operations written by hand in C
 * with OpenMP, compiled with -O3 -march=native, the baseline a user who
 * writes their own would have (bench/cpu/toolbox.py calls it through
 * ctypes):
 *   histogram  a private histogram per thread, merged by the bins;
 *   scatter    a copy, then each thread writes its own range of the result
 *              from every position in order (the last write wins);
 *   filter     each thread counts its block, the counts are scanned, each
 *              thread writes its block's kept at its offset;
 *   sort       LSD radix sort, 8-bit digits: per pass each thread counts
 *              its block's digits, the counts are scanned digit-major,
 *              each thread moves its block (stable); float keys mapped to
 *              their IEEE total order.
 * No NaN handling beyond the bit order: the benchmark's keys have none. */
#include <omp.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

void hand_histogram(int64_t n, const int32_t *x, int32_t bins, int32_t *out);
void hand_histogram_f32(int64_t n, const int32_t *x, const float *w, int32_t bins, float *out);
void hand_scatter(int64_t m, const float *d, int64_t n, const int32_t *idx, const float *v, float *out);
int64_t hand_filter(int64_t n, const float *x, float t, float *out);
float hand_filter_sum(int64_t n, const float *x, float t);
int hand_sort_u32(int64_t n, uint32_t *keys, int is_float);

void hand_histogram(int64_t n, const int32_t *x, int32_t bins, int32_t *out)
{
    memset(out, 0, sizeof(int32_t) * (size_t)bins);
#pragma omp parallel
    {
        int32_t *mine = calloc((size_t)bins, sizeof(int32_t));
#pragma omp for schedule(static)
        for (int64_t i = 0; i < n; i++)
            if ((uint32_t)x[i] < (uint32_t)bins)
                mine[x[i]]++;
#pragma omp critical
        for (int32_t b = 0; b < bins; b++)
            out[b] += mine[b];
        free(mine);
    }
}

void hand_histogram_f32(int64_t n, const int32_t *x, const float *w, int32_t bins, float *out)
{
    memset(out, 0, sizeof(float) * (size_t)bins);
#pragma omp parallel
    {
        float *mine = calloc((size_t)bins, sizeof(float));
#pragma omp for schedule(static)
        for (int64_t i = 0; i < n; i++)
            if ((uint32_t)x[i] < (uint32_t)bins)
                mine[x[i]] += w[i];
#pragma omp critical
        for (int32_t b = 0; b < bins; b++)
            out[b] += mine[b];
        free(mine);
    }
}

void hand_scatter(int64_t m, const float *d, int64_t n, const int32_t *idx, const float *v, float *out)
{
#pragma omp parallel
    {
        int t = omp_get_thread_num(), T = omp_get_num_threads();
        int64_t lo = m * t / T, hi = m * (t + 1) / T;
        memcpy(out + lo, d + lo, sizeof(float) * (size_t)(hi - lo));
        for (int64_t i = 0; i < n; i++)
            if (idx[i] >= lo && idx[i] < hi)
                out[idx[i]] = v[i];
    }
}

int64_t hand_filter(int64_t n, const float *x, float t, float *out)
{
    int nt = omp_get_max_threads();
    int64_t *start = calloc((size_t)nt + 1, sizeof(int64_t));
#pragma omp parallel
    {
        int k = omp_get_thread_num(), T = omp_get_num_threads();
        int64_t lo = n * k / T, hi = n * (k + 1) / T, c = 0;
        for (int64_t i = lo; i < hi; i++)
            c += x[i] > t;
        start[k + 1] = c;
#pragma omp barrier
#pragma omp single
        for (int j = 1; j <= T; j++)
            start[j] += start[j - 1];
        int64_t at = start[k];
        for (int64_t i = lo; i < hi; i++)
            if (x[i] > t)
                out[at++] = x[i];
    }
    int64_t kept = start[nt];
    free(start);
    return kept;
}

float hand_filter_sum(int64_t n, const float *x, float t)
{
    float s = 0.0f;
#pragma omp parallel for schedule(static) reduction(+ : s)
    for (int64_t i = 0; i < n; i++)
        s += x[i] > t ? x[i] : 0.0f;
    return s;
}

static inline uint32_t order_bits(uint32_t v, int is_float)
{
    if (!is_float)
        return v ^ 0x80000000u; /* i32 */
    return v & 0x80000000u ? ~v : v | 0x80000000u;
}

/* sorts n 4-byte keys (i32, or f32 when is_float) in place; 0 if out of memory */
int hand_sort_u32(int64_t n, uint32_t *keys, int is_float)
{
    uint32_t *tmp = malloc(sizeof(uint32_t) * (size_t)(n ? n : 1));
    int nt = omp_get_max_threads();
    int64_t *count = malloc(sizeof(int64_t) * 256 * (size_t)nt);
    if (!tmp || !count) {
        free(tmp);
        free(count);
        return 0;
    }
    uint32_t *from = keys, *to = tmp;
    for (int shift = 0; shift < 32; shift += 8) {
#pragma omp parallel
        {
            int k = omp_get_thread_num(), T = omp_get_num_threads();
            int64_t lo = n * k / T, hi = n * (k + 1) / T;
            int64_t *c = count + 256 * k;
            memset(c, 0, sizeof(int64_t) * 256);
            for (int64_t i = lo; i < hi; i++)
                c[order_bits(from[i], is_float) >> shift & 255]++;
#pragma omp barrier
#pragma omp single
            {
                int64_t sum = 0;
                for (int d = 0; d < 256; d++)
                    for (int j = 0; j < T; j++) {
                        int64_t x = count[256 * j + d];
                        count[256 * j + d] = sum;
                        sum += x;
                    }
            }
            for (int64_t i = lo; i < hi; i++)
                to[c[order_bits(from[i], is_float) >> shift & 255]++] = from[i];
        }
        uint32_t *swap = from;
        from = to;
        to = swap;
    }
    /* four passes: the keys are back in place */
    free(tmp);
    free(count);
    return 1;
}
