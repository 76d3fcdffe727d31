/* handwritten.h: hand-written OpenMP versions of the benchmark pipelines. */
#ifndef DPP_BENCH_HANDWRITTEN_H
#define DPP_BENCH_HANDWRITTEN_H
#include <stdint.h>
void hw_saxpy(int64_t n, float a, const float *x, const float *y, float *out);
float hw_sum(int64_t n, const float *x);
void hw_prefix_sum(int64_t n, const float *x, float *out);
void hw_map_scan_map(int64_t n, const float *x, float *out);
void hw_map_scan_map_passes(int64_t n, const float *x, float *t1, float *t2, float *out);
#endif
