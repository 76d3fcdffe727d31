/* bench_cpu.c: dpp's CPU target against hand-written C with OpenMP.
 *
 * For saxpy, sum, prefix sum and map-scan-map at each size: dpp fused,
 * dpp --no-fuse, the hand-written fused loop and (map-scan-map) a
 * hand-written multi-pass version, all on the same machine in the same
 * run with the same number of threads.  Each figure is the median of
 * RUNS warm runs (after one untimed run); dpp writes into preallocated
 * outputs (dpp_run_into) like the hand-written code, so neither pays for
 * fresh pages.  Compile time is reported apart.  Every result is compared
 * with a float64 reference: the error is max |got - ref| / max |ref|.
 *
 * It prints one CSV line per measurement:
 *   n,pipeline,variant,median_ms,kernel_ms,compile_ms,kernels,peak_bytes,error
 * --variants dpp or hand runs only one side, so that a process holds only
 * one thread pool (OpenMP's spinning threads would otherwise compete with
 * dpp's on a small machine); bench/cpu/run.py runs both and makes tables.
 *
 * usage: bench_cpu KERNELS.dpp [--sizes N,N,...] [--runs R] [--threads T] [--variants dpp|hand|all]
 */
#include "dpp.h"
#include "handwritten.h"

#include <math.h>
#include <omp.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

static double now_ms(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec * 1e3 + (double)t.tv_nsec / 1e6;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

static double median(double *v, int n)
{
    qsort(v, (size_t)n, sizeof *v, cmp_double);
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

static double array_error(const float *got, const double *ref, int64_t n)
{
    double scale = 0, err = 0;
    for (int64_t i = 0; i < n; i++) {
        scale = fmax(scale, fabs(ref[i]));
        err = fmax(err, fabs((double)got[i] - ref[i]));
    }
    return scale > 0 ? err / scale : err;
}

typedef struct {
    const char *pipeline;
    int64_t bytes; /* the least memory traffic: inputs read once, outputs written once */
} Pipeline;

static dpp_context *make_context(int threads, int no_fuse)
{
    dpp_options o;
    dpp_options_default(&o);
    o.threads = threads;
    o.no_fuse = no_fuse;
    dpp_context *c;
    char err[512];
    if (dpp_context_create(DPP_TARGET_CPU, &o, &c, err, sizeof err) != DPP_OK) {
        fprintf(stderr, "bench_cpu: %s\n", err);
        exit(1);
    }
    return c;
}

static dpp_program *load(dpp_context *c, const char *path)
{
    dpp_program *p;
    if (dpp_compile_file(c, path, &p) != DPP_OK) {
        fprintf(stderr, "bench_cpu: %s\n", dpp_last_error(c));
        exit(1);
    }
    return p;
}

typedef struct {
    double call_ms, kernel_ms, compile_ms, error;
    int64_t peak;
    int64_t launches;
} DppResult;

/* Runs one entry RUNS times after a first (compiling) run. */
static DppResult run_dpp(dpp_context *c, dpp_program *p, const char *entry, const dpp_value *args, int nargs,
                         float *out, int64_t n, const double *ref_array, double ref_scalar, int runs)
{
    DppResult r = {0};
    dpp_npy o = {.dtype = DPP_F32, .ndim = 1, .count = n, .data = out};
    o.shape[0] = n;
    dpp_value outv = dpp_array(&o), res;
    int nout = ref_array ? 1 : 0;
    dpp_reset_stats(c);
    if (dpp_run_into(p, entry, args, nargs, &outv, nout, &res) != DPP_OK) {
        fprintf(stderr, "bench_cpu: %s: %s\n", entry, dpp_last_error(c));
        exit(1);
    }
    dpp_stats s;
    dpp_get_stats(c, &s);
    r.compile_ms = s.compile_ms;
    double *call = calloc((size_t)runs, sizeof(double)), *kern = calloc((size_t)runs, sizeof(double));
    for (int k = 0; k < runs; k++) {
        dpp_value_free(&res);
        dpp_get_stats(c, &s);
        double k0 = s.kernel_ms;
        double t0 = now_ms();
        dpp_run_into(p, entry, args, nargs, &outv, nout, &res);
        call[k] = now_ms() - t0;
        dpp_get_stats(c, &s);
        kern[k] = s.kernel_ms - k0;
    }
    r.call_ms = median(call, runs);
    r.kernel_ms = median(kern, runs);
    r.peak = s.peak_bytes;
    r.launches = s.kernels_launched / (runs + 1);
    r.error = ref_array ? array_error(out, ref_array, n) : fabs(res.f[0] - ref_scalar) / fmax(fabs(ref_scalar), 1e-300);
    dpp_value_free(&res);
    free(call);
    free(kern);
    return r;
}

int main(int argc, char **argv)
{
    if (argc < 2) {
        fprintf(stderr, "usage: bench_cpu KERNELS.dpp [--sizes N,N,...] [--runs R] [--threads T]\n");
        return 2;
    }
    const char *path = argv[1];
    int64_t sizes[16] = {1 << 16, 1 << 26};
    int nsizes = 2, runs = 11;
    const char *variants = "all";
    long cores = sysconf(_SC_NPROCESSORS_ONLN);
    int threads = cores > 0 ? (int)cores : 1;
    for (int i = 2; i < argc; i++) {
        if (!strcmp(argv[i], "--sizes") && i + 1 < argc) {
            nsizes = 0;
            for (char *t = strtok(argv[++i], ","); t && nsizes < 16; t = strtok(NULL, ","))
                sizes[nsizes++] = atoll(t);
        } else if (!strcmp(argv[i], "--runs") && i + 1 < argc) {
            runs = atoi(argv[++i]);
        } else if (!strcmp(argv[i], "--threads") && i + 1 < argc) {
            threads = atoi(argv[++i]);
        } else if (!strcmp(argv[i], "--variants") && i + 1 < argc) {
            variants = argv[++i];
        } else {
            fprintf(stderr, "bench_cpu: unknown argument '%s'\n", argv[i]);
            return 2;
        }
    }
    if (runs < 1 || threads < 1) {
        fprintf(stderr, "bench_cpu: --runs and --threads must be positive\n");
        return 2;
    }
    bool do_dpp = strcmp(variants, "hand") != 0, do_hand = strcmp(variants, "dpp") != 0;
    omp_set_num_threads(threads);
    dpp_context *fused_c = NULL, *unfused_c = NULL;
    dpp_program *fused = NULL, *unfused = NULL;
    if (do_dpp) {
        fused_c = make_context(threads, 0);
        unfused_c = make_context(threads, 1);
        fused = load(fused_c, path);
        unfused = load(unfused_c, path);
    }
    printf("n,pipeline,variant,median_ms,kernel_ms,compile_ms,kernels,peak_bytes,error\n");
    for (int si = 0; si < nsizes; si++) {
        int64_t n = sizes[si];
        float *x = malloc((size_t)n * 4), *y = malloc((size_t)n * 4), *out = malloc((size_t)n * 4);
        float *t1 = malloc((size_t)n * 4), *t2 = malloc((size_t)n * 4);
        double *ref = malloc((size_t)n * 8);
        uint64_t state = 12345;
        for (int64_t i = 0; i < n; i++) {
            state = state * 6364136223846793005ULL + 1442695040888963407ULL;
            x[i] = (float)((state >> 40) * (1.0 / 16777216.0));
            state = state * 6364136223846793005ULL + 1442695040888963407ULL;
            y[i] = (float)((state >> 40) * (1.0 / 16777216.0));
        }
        /* touch every output page once, for both sides alike */
        memset(out, 0, (size_t)n * 4);
        memset(t1, 0, (size_t)n * 4);
        memset(t2, 0, (size_t)n * 4);
        dpp_npy xa = {.dtype = DPP_F32, .ndim = 1, .count = n, .data = x};
        xa.shape[0] = n;
        dpp_npy ya = xa;
        ya.data = y;
        double *times = calloc((size_t)runs, sizeof(double));
        for (int pi = 0; pi < 5; pi++) {
            const char *names[] = {"saxpy", "sum", "prefix_sum", "map_scan_map", "softmax"};
            const char *name = names[pi];
            double ref_scalar = 0;
            if (pi == 0)
                for (int64_t i = 0; i < n; i++)
                    ref[i] = 2.5 * (double)x[i] + (double)y[i];
            else if (pi == 1)
                for (int64_t i = 0; i < n; i++)
                    ref_scalar += (double)x[i];
            else if (pi == 4) {
                double m = -INFINITY, sum = 0;
                for (int64_t i = 0; i < n; i++)
                    m = fmax(m, (double)x[i]);
                for (int64_t i = 0; i < n; i++)
                    sum += ref[i] = exp((double)x[i] - m);
                for (int64_t i = 0; i < n; i++)
                    ref[i] /= sum;
            } else {
                double run = 0;
                for (int64_t i = 0; i < n; i++) {
                    run += pi == 2 ? (double)x[i] : (double)x[i] * (double)x[i];
                    ref[i] = pi == 2 ? run : 0.5 * run;
                }
            }
            dpp_value args2[3] = {dpp_float(DPP_F32, 2.5), dpp_array(&xa), dpp_array(&ya)};
            dpp_value args1[1] = {dpp_array(&xa)};
            const dpp_value *args = pi == 0 ? args2 : args1;
            int nargs = pi == 0 ? 3 : 1;
            const double *ra = pi == 1 ? NULL : ref;
            if (do_dpp) {
                DppResult f = run_dpp(fused_c, fused, name, args, nargs, out, n, ra, ref_scalar, runs);
                DppResult u = run_dpp(unfused_c, unfused, name, args, nargs, out, n, ra, ref_scalar, runs);
                printf("%lld,%s,dpp fused,%.4f,%.4f,%.1f,%lld,%lld,%.3e\n", (long long)n, name, f.call_ms, f.kernel_ms,
                       f.compile_ms, (long long)f.launches, (long long)f.peak, f.error);
                printf("%lld,%s,dpp --no-fuse,%.4f,%.4f,%.1f,%lld,%lld,%.3e\n", (long long)n, name, u.call_ms,
                       u.kernel_ms, u.compile_ms, (long long)u.launches, (long long)u.peak, u.error);
            }
            if (!do_hand || pi == 4)
                continue; /* (no hand-written softmax: it is there for fused against --no-fuse) */
            float s = 0;
            for (int k = 0; k <= runs; k++) {
                double t0 = now_ms();
                switch (pi) {
                case 0: hw_saxpy(n, 2.5f, x, y, out); break;
                case 1: s = hw_sum(n, x); break;
                case 2: hw_prefix_sum(n, x, out); break;
                default: hw_map_scan_map(n, x, out); break;
                }
                if (k)
                    times[k - 1] = now_ms() - t0;
            }
            double hw = median(times, runs);
            double hw_err = pi == 1 ? fabs((double)s - ref_scalar) / ref_scalar : array_error(out, ref, n);
            int64_t hw_peak = pi == 0 ? 12 * n : pi == 1 ? 4 * n : 8 * n;
            printf("%lld,%s,hand-written OpenMP fused,%.4f,,,1,%lld,%.3e\n", (long long)n, name, hw,
                   (long long)hw_peak, hw_err);
            if (pi == 3) {
                for (int k = 0; k <= runs; k++) {
                    double t0 = now_ms();
                    hw_map_scan_map_passes(n, x, t1, t2, out);
                    if (k)
                        times[k - 1] = now_ms() - t0;
                }
                printf("%lld,%s,hand-written OpenMP multi-pass,%.4f,,,3,%lld,%.3e\n", (long long)n, name,
                       median(times, runs), (long long)(16 * n), array_error(out, ref, n));
            }
            fflush(stdout);
        }
        free(times);
        free(x);
        free(y);
        free(out);
        free(t1);
        free(t2);
        free(ref);
    }
    if (do_dpp) {
        dpp_program_free(fused);
        dpp_program_free(unfused);
        dpp_context_destroy(fused_c);
        dpp_context_destroy(unfused_c);
    }
    return 0;
}
