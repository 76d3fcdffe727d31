// prims.cu: dpp's generated GPU primitives against CUB and Thrust from the
// CUDA Toolkit, built and run in the same process, timed the same way.
//
// Every figure is the median of RUNS timed runs after 3 warm-up runs, each
// bracketed by CUDA events on the default stream; temporary storage for CUB
// and the intermediates of the multi-kernel baselines are allocated before
// the timed loop.  dpp runs on arrays already on the GPU through
// dpp_run_async, queued as CUB's calls are, so its figure (impl "dpp")
// includes its host-side work per call before the launches; its status
// words are read by dpp_sync after the closing event.  "dpp_wait" rows
// time dpp_run_device, which waits for the status words (and copies a
// scalar result to the host); "dpp_kernels" rows are dpp's own events
// around its launches, the device time alone.
// Results are checked equal between dpp and CUB (integers bit for bit) and
// each float figure carries its error against a float64 reference computed
// on the host: max |got - ref| / max |ref|.
// The bandwidth ceiling is cudaMemcpy from device to device ("copy"); the
// same copy as a kernel ("kernel_copy": dpp's identity map, Thrust's copy)
// shows what a kernel's own loads and stores reach.
//
// It prints CSV: bench,impl,dtype,n,median_ms,gbps,error,note
// and, with --check, the correctness sweep at sizes 0, 1, 1023, 2^20+17,
// 2^28 and down again (scans, reduces, 8-row segmented reduces) and the
// repeated 2^30 matrix-product scan checked bit for bit
// against a sequential host loop.
//
// --items N compiles the scans and reduces with at most N items a thread in
// a tile (dpp_options.cuda_items; default 16), --threads N with N threads a
// block (cuda_threads; default 256), --backoff NS with a look-back that
// sleeps NS nanoseconds before each look at a tile not yet published
// (cuda_backoff_ns; default 0, a spin): to tune the kernels.
//
// --only GROUP,... runs those groups of benchmarks alone: copy (with
// kernel_copy), plain (scans and reduces of i32 and f32, map-scan-map),
// tuple, segmented, madd50.
//
// usage: prims PRIMS.dpp [--sizes LOG2,...] [--runs R] [--check] [--repeat N] [--only GROUP,...]
//              [--items N] [--threads N] [--backoff NS]
#include "dpp.h"

#include <cub/cub.cuh>
#include <thrust/copy.h>
#include <thrust/device_ptr.h>
#include <thrust/execution_policy.h>
#include <thrust/iterator/transform_iterator.h>
#include <thrust/iterator/transform_output_iterator.h>
#include <thrust/iterator/zip_iterator.h>
#include <thrust/transform.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#define CK(call) check_cuda((call), #call, __LINE__)
static void check_cuda(cudaError_t e, const char *what, int line)
{
    if (e != cudaSuccess) {
        fprintf(stderr, "prims.cu:%d: %s: %s\n", line, what, cudaGetErrorString(e));
        exit(2);
    }
}

static int RUNS = 20;
static dpp_context *ctx;
static dpp_program *prog;

static double median(std::vector<double> t)
{
    std::sort(t.begin(), t.end());
    return t.size() % 2 ? t[t.size() / 2] : 0.5 * (t[t.size() / 2 - 1] + t[t.size() / 2]);
}

template <class F> static double median_ms(F f)
{
    cudaEvent_t a, b;
    CK(cudaEventCreate(&a));
    CK(cudaEventCreate(&b));
    for (int i = 0; i < 3; i++)
        f();
    CK(cudaDeviceSynchronize());
    std::vector<double> t;
    for (int i = 0; i < RUNS; i++) {
        CK(cudaEventRecord(a, 0));
        f();
        CK(cudaEventRecord(b, 0));
        CK(cudaEventSynchronize(b));
        if (dpp_sync(ctx) != DPP_OK) { // what a queued dpp run found, outside the timing
            fprintf(stderr, "dpp: %s\n", dpp_last_error(ctx));
            exit(3);
        }
        float ms = 0;
        CK(cudaEventElapsedTime(&ms, a, b));
        t.push_back(ms);
    }
    CK(cudaEventDestroy(a));
    CK(cudaEventDestroy(b));
    return median(t);
}

// The median of dpp's own device time over the same runs: its events around
// a run's launches (memsets included), without the host work of the call
// before them and the wait for the status words after them, which
// median_ms counts for a waiting call.  dpp_run_device's time per call less
// this is its fixed overhead.
template <class F> static double median_kernel_ms(F f)
{
    for (int i = 0; i < 3; i++)
        f();
    std::vector<double> t;
    for (int i = 0; i < RUNS; i++) {
        dpp_reset_stats(ctx);
        f();
        dpp_stats st;
        dpp_get_stats(ctx, &st);
        t.push_back(st.kernel_ms);
    }
    return median(t);
}

static void *dalloc(size_t bytes)
{
    void *p = nullptr;
    CK(cudaMalloc(&p, bytes < 256 ? 256 : bytes));
    return p;
}

static dpp_value darray(dpp_dtype t, void *p, int64_t n0, int64_t n1 = -1)
{
    dpp_npy a;
    memset(&a, 0, sizeof a);
    a.dtype = t;
    a.ndim = n1 < 0 ? 1 : 2;
    a.shape[0] = n0;
    if (n1 >= 0)
        a.shape[1] = n1;
    a.count = n1 < 0 ? n0 : n0 * n1;
    a.data = p;
    return dpp_array(&a);
}

// Runs an entry on device arrays; outputs written in place; returns the
// scalar result (if any) in *result.
static void run_dpp(const char *entry, std::vector<dpp_value> args, std::vector<dpp_value> outs, dpp_value *result)
{
    dpp_value r;
    if (dpp_run_device(prog, entry, args.data(), (int)args.size(), outs.data(), (int)outs.size(), &r) != DPP_OK) {
        fprintf(stderr, "dpp %s: %s\n", entry, dpp_last_error(ctx));
        exit(3);
    }
    if (result)
        *result = r;
    else
        dpp_value_free(&r);
}

// Queues an entry on device arrays (dpp_run_async): every part of the
// result, scalars too, is written to outs; median_ms checks it.
static void run_async(const char *entry, std::vector<dpp_value> args, std::vector<dpp_value> outs)
{
    if (dpp_run_async(prog, entry, args.data(), (int)args.size(), outs.data(), (int)outs.size()) != DPP_OK) {
        fprintf(stderr, "dpp %s: %s\n", entry, dpp_last_error(ctx));
        exit(3);
    }
}

static void emit(const char *bench, const char *impl, const char *dtype, int64_t n, double ms, double bytes,
                 double err, const std::string &note = "")
{
    // dtype and note quoted: a tuple's dtype has commas
    printf("%s,%s,\"%s\",%lld,%.4f,%.1f,%.3g,\"%s\"\n", bench, impl, dtype, (long long)n, ms, bytes / ms / 1e6, err,
           note.c_str());
    fflush(stdout);
}

template <class T> static std::vector<T> download(const void *p, int64_t n)
{
    std::vector<T> v((size_t)n);
    if (n)
        CK(cudaMemcpy(v.data(), p, sizeof(T) * (size_t)n, cudaMemcpyDeviceToHost));
    return v;
}

static double rel_error(const std::vector<float> &got, const std::vector<double> &ref)
{
    double scale = 0, err = 0;
    for (size_t i = 0; i < ref.size(); i++) {
        scale = std::max(scale, std::fabs(ref[i]));
        err = std::max(err, std::fabs((double)got[i] - ref[i]));
    }
    return scale > 0 ? err / scale : err;
}

// the float64 sum of each of rows rows of cols elements of m (row-major)
static std::vector<double> row_sums(const std::vector<float> &m, int64_t rows, int64_t cols)
{
    std::vector<double> sums((size_t)rows, 0.0);
    for (int64_t r = 0; r < rows; r++)
        for (int64_t j = 0; j < cols; j++)
            sums[(size_t)r] += m[(size_t)(r * cols + j)];
    return sums;
}

static std::vector<float> random_floats(int64_t n, unsigned seed, float lo, float hi)
{
    std::vector<float> v((size_t)n);
    unsigned s = seed;
    for (auto &x : v) {
        s = s * 1664525u + 1013904223u;
        x = lo + (hi - lo) * (float)(s >> 8) / 16777216.0f;
    }
    return v;
}

static std::vector<int> random_ints(int64_t n, unsigned seed)
{
    std::vector<int> v((size_t)n);
    unsigned s = seed;
    for (auto &x : v) {
        s = s * 1664525u + 1013904223u;
        x = (int)(s >> 16) - 32768;
    }
    return v;
}

template <class T> static void *upload(const std::vector<T> &v)
{
    void *p = dalloc(sizeof(T) * v.size());
    if (!v.empty())
        CK(cudaMemcpy(p, v.data(), sizeof(T) * v.size(), cudaMemcpyHostToDevice));
    return p;
}

struct Compose {
    __host__ __device__ float2 operator()(float2 p, float2 q) const
    {
        return make_float2(q.x * p.x, q.x * p.y + q.y);
    }
};
struct MakePair {
    __host__ __device__ float2 operator()(thrust::tuple<float, float> t) const
    {
        return make_float2(thrust::get<0>(t), thrust::get<1>(t));
    }
};
struct Second {
    __host__ __device__ float operator()(float2 p) const { return p.y; }
};
struct Square {
    __host__ __device__ float operator()(float v) const { return v * v; }
};
struct Half {
    __host__ __device__ float operator()(float v) const { return 0.5f * v; }
};
struct Madd50 {
    __device__ float operator()(float v) const
    {
        for (int t = 0; t < 50; t++)
            v = __fadd_rn(__fmul_rn(0.999f, v), 0.001f); // no contraction, as dpp
        return v;
    }
};

// ---- benchmarks at one size ----

// the groups of benchmarks --only names (empty: all of them)
static std::vector<std::string> ONLY;
static const char *const GROUPS[] = {"copy", "plain", "tuple", "segmented", "madd50"};

static bool wanted(const char *group)
{
    return ONLY.empty() || std::find(ONLY.begin(), ONLY.end(), group) != ONLY.end();
}

static void bench_size(int64_t n)
{
    const size_t fb = sizeof(float) * (size_t)n;
    // copy: the bandwidth ceiling
    if (wanted("copy")) {
        void *a = dalloc(fb), *b = dalloc(fb);
        CK(cudaMemset(a, 1, fb));
        double ms = median_ms([&] { CK(cudaMemcpyAsync(b, a, fb, cudaMemcpyDeviceToDevice, 0)); });
        emit("copy", "cudaMemcpy", "f32", n, ms, 2.0 * fb, 0);
        // the same copy as a kernel: dpp's identity map, and Thrust's copy
        ms = median_ms([&] { run_async("copy_f32", {darray(DPP_F32, a, n)}, {darray(DPP_F32, b, n)}); });
        std::vector<float> want = download<float>(a, n);
        bool same = download<float>(b, n) == want;
        emit("kernel_copy", "dpp", "f32", n, ms, 2.0 * fb, same ? 0 : 1, same ? "equal" : "DIFFERS");
        CK(cudaMemset(b, 0, fb));
        thrust::device_ptr<float> from((float *)a), to((float *)b);
        ms = median_ms([&] { thrust::copy(thrust::cuda::par, from, from + n, to); });
        same = download<float>(b, n) == want;
        emit("kernel_copy", "thrust", "f32", n, ms, 2.0 * fb, same ? 0 : 1, same ? "equal" : "DIFFERS");
        CK(cudaFree(a));
        CK(cudaFree(b));
    }
    // inclusive scans and reductions of i32 and f32, and map-scan-map
    if (wanted("plain")) {
        std::vector<int> xi = random_ints(n, 1);
        std::vector<float> xf = random_floats(n, 2, 0.0f, 1.0f);
        void *di = upload(xi), *df = upload(xf);
        void *oi = dalloc(fb), *of = dalloc(fb), *ci = dalloc(fb), *cf = dalloc(fb);
        void *r1 = dalloc(8);
        size_t tmp_bytes = 0, t2 = 0;
        cub::DeviceScan::InclusiveSum(nullptr, tmp_bytes, (int *)di, (int *)ci, n);
        cub::DeviceScan::InclusiveSum(nullptr, t2, (float *)df, (float *)cf, n);
        tmp_bytes = std::max(tmp_bytes, t2);
        cub::DeviceReduce::Sum(nullptr, t2, (int *)di, (int *)r1, n);
        tmp_bytes = std::max(tmp_bytes, t2);
        cub::DeviceReduce::Sum(nullptr, t2, (float *)df, (float *)r1, n);
        tmp_bytes = std::max(tmp_bytes, t2);
        void *tmp = dalloc(tmp_bytes);
        // float64 references
        std::vector<double> ref((size_t)n);
        double acc = 0;
        for (int64_t i = 0; i < n; i++)
            ref[(size_t)i] = acc += xf[(size_t)i];
        double sum_ref = acc;
        long long isum = 0;
        for (int64_t i = 0; i < n; i++)
            isum += xi[(size_t)i];

        double ms = median_ms([&] { run_async("scan_i32", {darray(DPP_I32, di, n)}, {darray(DPP_I32, oi, n)}); });
        double ms_cub = median_ms([&] { cub::DeviceScan::InclusiveSum(tmp, tmp_bytes, (int *)di, (int *)ci, n); });
        bool same = download<int>(oi, n) == download<int>(ci, n);
        emit("scan", "dpp", "i32", n, ms, 2.0 * fb, same ? 0 : 1, same ? "equal to CUB" : "DIFFERS FROM CUB");
        emit("scan", "dpp_wait", "i32", n, median_ms([&] {
            run_dpp("scan_i32", {darray(DPP_I32, di, n)}, {darray(DPP_I32, oi, n)}, nullptr); }), 2.0 * fb, 0,
             "dpp_run_device: waits for the status words");
        emit("scan", "dpp_kernels", "i32", n, median_kernel_ms([&] {
            run_dpp("scan_i32", {darray(DPP_I32, di, n)}, {darray(DPP_I32, oi, n)}, nullptr); }), 2.0 * fb, 0,
             "dpp's device time alone");
        emit("scan", "cub", "i32", n, ms_cub, 2.0 * fb, 0);

        ms = median_ms([&] { run_async("scan_f32", {darray(DPP_F32, df, n)}, {darray(DPP_F32, of, n)}); });
        ms_cub = median_ms([&] { cub::DeviceScan::InclusiveSum(tmp, tmp_bytes, (float *)df, (float *)cf, n); });
        emit("scan", "dpp", "f32", n, ms, 2.0 * fb, rel_error(download<float>(of, n), ref));
        emit("scan", "cub", "f32", n, ms_cub, 2.0 * fb, rel_error(download<float>(cf, n), ref));

        dpp_value res;
        void *rd = dalloc(8);
        ms = median_ms([&] { run_async("reduce_i32", {darray(DPP_I32, di, n)}, {darray(DPP_I32, rd, 1)}); });
        int got = download<int>(rd, 1)[0];
        run_dpp("reduce_i32", {darray(DPP_I32, di, n)}, {}, &res);
        ms_cub = median_ms([&] { cub::DeviceReduce::Sum(tmp, tmp_bytes, (int *)di, (int *)r1, n); });
        int cub_sum = download<int>(r1, 1)[0];
        bool ok = got == cub_sum && got == (int)(unsigned)(unsigned long long)isum && (int)res.i[0] == got;
        emit("reduce", "dpp", "i32", n, ms, 1.0 * fb, ok ? 0 : 1, ok ? "equal to CUB and the host" : "DIFFERS");
        emit("reduce", "dpp_wait", "i32", n, median_ms([&] { run_dpp("reduce_i32", {darray(DPP_I32, di, n)}, {}, nullptr); }),
             1.0 * fb, 0, "dpp_run_device: waits, and copies the sum to the host");
        emit("reduce", "dpp_kernels", "i32", n, median_kernel_ms([&] {
            run_dpp("reduce_i32", {darray(DPP_I32, di, n)}, {}, nullptr); }), 1.0 * fb, 0, "dpp's device time alone");
        emit("reduce", "cub", "i32", n, ms_cub, 1.0 * fb, 0);

        ms = median_ms([&] { run_async("reduce_f32", {darray(DPP_F32, df, n)}, {darray(DPP_F32, rd, 1)}); });
        double gotf = download<float>(rd, 1)[0];
        ms_cub = median_ms([&] { cub::DeviceReduce::Sum(tmp, tmp_bytes, (float *)df, (float *)r1, n); });
        double cubf = download<float>(r1, 1)[0];
        double scale = std::fabs(sum_ref) > 0 ? std::fabs(sum_ref) : 1;
        emit("reduce", "dpp", "f32", n, ms, 1.0 * fb, std::fabs(gotf - sum_ref) / scale);
        emit("reduce", "cub", "f32", n, ms_cub, 1.0 * fb, std::fabs(cubf - sum_ref) / scale);

        // map-scan-map: fused by dpp; CUB's scan between two Thrust transforms
        void *m1 = dalloc(fb), *m2 = dalloc(fb);
        for (int64_t i = 0; i < n; i++)
            ref[(size_t)i] = 0;
        acc = 0;
        for (int64_t i = 0; i < n; i++) {
            acc += (double)xf[(size_t)i] * xf[(size_t)i];
            ref[(size_t)i] = 0.5 * acc;
        }
        dpp_reset_stats(ctx);
        ms = median_ms([&] { run_async("map_scan_map", {darray(DPP_F32, df, n)}, {darray(DPP_F32, of, n)}); });
        dpp_stats st;
        dpp_get_stats(ctx, &st);
        thrust::device_ptr<float> in((float *)df), t1((float *)m1), t2p((float *)m2), out((float *)cf);
        ms_cub = median_ms([&] {
            thrust::transform(thrust::cuda::par, in, in + n, t1, Square());
            cub::DeviceScan::InclusiveSum(tmp, tmp_bytes, (float *)m1, (float *)m2, n);
            thrust::transform(thrust::cuda::par, t2p, t2p + n, out, Half());
        });
        char note[160];
        snprintf(note, sizeof note, "peak %lld bytes (input + output %lld); %.2fx the three-kernel time",
                 (long long)st.peak_bytes, (long long)(2 * fb), ms_cub / ms);
        emit("map_scan_map", "dpp", "f32", n, ms, 2.0 * fb, rel_error(download<float>(of, n), ref), note);
        emit("map_scan_map", "dpp_kernels", "f32", n, median_kernel_ms([&] {
            run_dpp("map_scan_map", {darray(DPP_F32, df, n)}, {darray(DPP_F32, of, n)}, nullptr); }), 2.0 * fb, 0,
             "dpp's device time alone");
        emit("map_scan_map", "thrust+cub+thrust", "f32", n, ms_cub, 6.0 * fb, rel_error(download<float>(cf, n), ref),
             "two intermediates of n floats");
        for (void *p : {di, df, oi, of, ci, cf, r1, rd, tmp, m1, m2})
            CK(cudaFree(p));
    }
    // a tuple user operator: the affine-map composition
    if (wanted("tuple")) {
        std::vector<float> a = random_floats(n, 3, 0.5f, 1.0f), b = random_floats(n, 4, -1.0f, 1.0f);
        void *da = upload(a), *db = upload(b), *o = dalloc(fb), *c = dalloc(fb), *r2 = dalloc(8), *d2 = dalloc(8);
        std::vector<double> ref((size_t)n);
        double A = 1, B = 0;
        for (int64_t i = 0; i < n; i++) {
            A = a[(size_t)i] * A;
            B = a[(size_t)i] * B + b[(size_t)i];
            ref[(size_t)i] = B;
        }
        auto pairs = thrust::make_transform_iterator(
            thrust::make_zip_iterator(thrust::make_tuple((float *)da, (float *)db)), MakePair());
        auto seconds = thrust::make_transform_output_iterator((float *)c, Second());
        size_t tmp_bytes = 0, t2 = 0;
        cub::DeviceScan::InclusiveScan(nullptr, tmp_bytes, pairs, seconds, Compose(), n);
        cub::DeviceReduce::Reduce(nullptr, t2, pairs, (float2 *)r2, n, Compose(), make_float2(1, 0));
        tmp_bytes = std::max(tmp_bytes, t2);
        void *tmp = dalloc(tmp_bytes);
        double ms = median_ms([&] {
            run_async("scan_compose", {darray(DPP_F32, da, n), darray(DPP_F32, db, n)}, {darray(DPP_F32, o, n)});
        });
        double ms_cub = median_ms([&] { cub::DeviceScan::InclusiveScan(tmp, tmp_bytes, pairs, seconds, Compose(), n); });
        emit("scan", "dpp", "compose(f32,f32)", n, ms, 3.0 * fb, rel_error(download<float>(o, n), ref));
        emit("scan", "cub", "compose(f32,f32)", n, ms_cub, 3.0 * fb, rel_error(download<float>(c, n), ref));
        // queued, the tuple scalar written to a device array of its two fields
        ms = median_ms([&] {
            run_async("reduce_compose", {darray(DPP_F32, da, n), darray(DPP_F32, db, n)}, {darray(DPP_F32, d2, 2)});
        });
        double got = download<float>(d2, 2)[1];
        dpp_value res;
        double ms_wait =
            median_ms([&] { run_dpp("reduce_compose", {darray(DPP_F32, da, n), darray(DPP_F32, db, n)}, {}, nullptr); });
        run_dpp("reduce_compose", {darray(DPP_F32, da, n), darray(DPP_F32, db, n)}, {}, &res);
        double got_wait = res.count == 2 ? res.items[1].f[0] : NAN;
        dpp_value_free(&res);
        ms_cub = median_ms([&] { cub::DeviceReduce::Reduce(tmp, tmp_bytes, pairs, (float2 *)r2, n, Compose(), make_float2(1, 0)); });
        float2 cr = download<float2>(r2, 1)[0];
        double scale = std::max(1e-30, std::fabs(B));
        emit("reduce", "dpp", "compose(f32,f32)", n, ms, 2.0 * fb, std::fabs(got - B) / scale,
             "dpp_run_async: the tuple scalar given as an array of its 2 fields");
        emit("reduce", "dpp_wait", "compose(f32,f32)", n, ms_wait, 2.0 * fb, std::fabs(got_wait - B) / scale,
             "dpp_run_device: waits, and copies the tuple to the host");
        emit("reduce", "cub", "compose(f32,f32)", n, ms_cub, 2.0 * fb, std::fabs(cr.y - B) / scale);
        for (void *p : {da, db, o, c, r2, d2, tmp})
            CK(cudaFree(p));
    }
    // segmented reduce: 8 segments, and segments of 512
    for (int64_t cols : {n / 8, (int64_t)512}) {
        int64_t rows = cols > 0 ? n / cols : 0;
        if (rows == 0 || cols == 0 || !wanted("segmented"))
            continue;
        std::vector<float> m = random_floats(rows * cols, 5, 0.0f, 1.0f);
        std::vector<int> offsets((size_t)rows + 1);
        for (int64_t r = 0; r <= rows; r++)
            offsets[(size_t)r] = (int)(r * cols);
        void *dm = upload(m), *doff = upload(offsets), *o = dalloc(4 * (size_t)rows), *c = dalloc(4 * (size_t)rows);
        std::vector<double> ref = row_sums(m, rows, cols);
        size_t tmp_bytes = 0;
        cub::DeviceSegmentedReduce::Sum(nullptr, tmp_bytes, (float *)dm, (float *)c, (int)rows, (int *)doff,
                                        (int *)doff + 1);
        void *tmp = dalloc(tmp_bytes);
        double ms = median_ms([&] {
            run_async("segreduce_f32", {darray(DPP_F32, dm, rows, cols)}, {darray(DPP_F32, o, rows)});
        });
        double ms_cub = median_ms([&] {
            cub::DeviceSegmentedReduce::Sum(tmp, tmp_bytes, (float *)dm, (float *)c, (int)rows, (int *)doff,
                                            (int *)doff + 1);
        });
        char what[64];
        snprintf(what, sizeof what, "%lld segments of %lld", (long long)rows, (long long)cols);
        emit("segmented_reduce", "dpp", "f32", n, ms, 1.0 * fb, rel_error(download<float>(o, rows), ref), what);
        emit("segmented_reduce", "cub", "f32", n, ms_cub, 1.0 * fb, rel_error(download<float>(c, rows), ref), what);
        for (void *p : {dm, doff, o, c, tmp})
            CK(cudaFree(p));
    }
    // 50 multiply-adds per element
    if (wanted("madd50")) {
        std::vector<float> x = random_floats(n, 6, -1.0f, 1.0f);
        void *dx = upload(x), *o = dalloc(fb), *c = dalloc(fb);
        // the 50 steps y -> 0.999 y + 0.001 are one affine map, composed once
        // in float64 (stepping each of 2^30 elements took most of a minute)
        double A = 1, C = 0;
        for (int t = 0; t < 50; t++) {
            A = 0.999 * A;
            C = 0.999 * C + 0.001;
        }
        std::vector<double> ref((size_t)n);
        for (int64_t i = 0; i < n; i++)
            ref[(size_t)i] = A * x[(size_t)i] + C;
        double ms = median_ms([&] { run_async("madd50", {darray(DPP_F32, dx, n)}, {darray(DPP_F32, o, n)}); });
        thrust::device_ptr<float> in((float *)dx), out((float *)c);
        double ms_t = median_ms([&] { thrust::transform(thrust::cuda::par, in, in + n, out, Madd50()); });
        emit("madd50", "dpp", "f32", n, ms, 2.0 * fb, rel_error(download<float>(o, n), ref));
        emit("madd50", "thrust", "f32", n, ms_t, 2.0 * fb, rel_error(download<float>(c, n), ref));
        for (void *p : {dx, o, c})
            CK(cudaFree(p));
    }
}

// ---- correctness at awkward sizes, and the repeated long scan ----

static int check_sizes(void)
{
    int failures = 0;
    // up, then down again: a scan after longer ones meets their tile states
    // (tagged with older epochs) in the buffer the runtime keeps
    for (int64_t n : {(int64_t)0, (int64_t)1, (int64_t)1023, ((int64_t)1 << 20) + 17, (int64_t)1 << 28,
                      ((int64_t)1 << 20) + 17, (int64_t)1023}) {
        std::vector<int> xi = random_ints(n, 7);
        std::vector<float> xf = random_floats(n, 8, 0.0f, 1.0f);
        void *di = upload(xi), *df = upload(xf), *o = dalloc(4 * (size_t)n);
        dpp_reset_stats(ctx);
        run_dpp("scan_i32", {darray(DPP_I32, di, n)}, {darray(DPP_I32, o, n)}, nullptr);
        dpp_stats launched;
        dpp_get_stats(ctx, &launched);
        // one launch; a memset each of the runtime's kept counters and tile
        // states only when they are new or have grown
        bool one = launched.device_launches == 1 && launched.device_memsets <= 2;
        printf("check,scan_i32 launches,n=%lld,%lld kernel launch and %lld memsets,%s\n", (long long)n,
               (long long)launched.device_launches, (long long)launched.device_memsets, one ? "ok" : "WRONG");
        failures += !one;
        std::vector<int> got = download<int>(o, n);
        unsigned acc = 0;
        bool ok = true;
        for (int64_t i = 0; i < n; i++) {
            acc += (unsigned)xi[(size_t)i];
            ok &= got[(size_t)i] == (int)acc;
        }
        printf("check,scan_i32,n=%lld,%s\n", (long long)n, ok ? "exact" : "WRONG");
        failures += !ok;
        dpp_value res;
        run_dpp("reduce_i32", {darray(DPP_I32, di, n)}, {}, &res);
        ok = res.i[0] == (int)acc;
        printf("check,reduce_i32,n=%lld,%s\n", (long long)n, ok ? "exact" : "WRONG");
        failures += !ok;
        run_dpp("scan_f32", {darray(DPP_F32, df, n)}, {darray(DPP_F32, o, n)}, nullptr);
        std::vector<double> ref((size_t)n);
        double s = 0;
        for (int64_t i = 0; i < n; i++)
            ref[(size_t)i] = s += xf[(size_t)i];
        double err = n ? rel_error(download<float>(o, n), ref) : 0;
        // float32 running sums: the error of a blocked scan grows like log2(n) eps
        ok = err < 1e-5;
        printf("check,scan_f32,n=%lld,error %.3g (bound 1e-5),%s\n", (long long)n, err, ok ? "ok" : "WRONG");
        failures += !ok;
        // 8 long segments, after the scans: a row split over blocks counts
        // its finished parts in the counters the scans' tickets used
        const int64_t rows = 8, cols = n / rows;
        if (cols > 0) {
            run_dpp("segreduce_f32", {darray(DPP_F32, df, rows, cols)}, {darray(DPP_F32, o, rows)}, nullptr);
            err = rel_error(download<float>(o, rows), row_sums(xf, rows, cols));
            ok = err < 1e-5;
            printf("check,segreduce_f32 8 rows,n=%lld,error %.3g (bound 1e-5),%s\n", (long long)(rows * cols), err,
                   ok ? "ok" : "WRONG");
            failures += !ok;
        }
        for (void *p : {di, df, o})
            CK(cudaFree(p));
    }
    return failures;
}

// Queued runs: many in a row are right after one dpp_sync; an index out of
// range in a queued run (debug mode) is reported by dpp_sync with its
// position, and by the next run that waits; then runs work again.
static int check_async(void)
{
    int failures = 0;
    auto report = [&](const char *what, bool ok, const char *detail) {
        printf("check,async %s,%s,%s\n", what, detail, ok ? "ok" : "WRONG");
        failures += !ok;
    };
    // 20 scans queued back to back, each into its own output
    int64_t n = ((int64_t)1 << 22) + 5;
    std::vector<int> x = random_ints(n, 11);
    void *dx = upload(x);
    std::vector<void *> outs;
    for (int r = 0; r < 20; r++) {
        outs.push_back(dalloc(4 * (size_t)n));
        run_async("scan_i32", {darray(DPP_I32, dx, n)}, {darray(DPP_I32, outs.back(), n)});
    }
    bool synced = dpp_sync(ctx) == DPP_OK;
    std::vector<int> ref((size_t)n);
    unsigned acc = 0;
    for (int64_t i = 0; i < n; i++)
        ref[(size_t)i] = (int)(acc += (unsigned)x[(size_t)i]);
    int right = 0;
    for (void *o : outs) {
        right += download<int>(o, n) == ref;
        CK(cudaFree(o));
    }
    char detail[256];
    snprintf(detail, sizeof detail, "%d of 20 queued scans of %lld exact", right, (long long)n);
    report("queued", synced && right == 20, detail);
    CK(cudaFree(dx));

    dpp_options o;
    dpp_options_default(&o);
    o.debug = 1;
    dpp_context *dc = nullptr;
    dpp_program *dp = nullptr;
    char err[1024];
    static const char text[] = "entry pick(x: [n]i32, idx: [m]i32) -> [m]i32 = map(|i| x[i], idx)\n";
    if (dpp_context_create(DPP_TARGET_CUDA, &o, &dc, err, sizeof err) != DPP_OK ||
        dpp_compile(dc, "pick.dpp", text, sizeof text - 1, &dp) != DPP_OK) {
        report("setup", false, dc ? dpp_last_error(dc) : err);
        dpp_context_destroy(dc);
        return failures;
    }
    std::vector<int> xs = {10, 20, 30}, good = {2, 0, 1}, bad = {1, 3, 0};
    void *dxs = upload(xs), *dg = upload(good), *db = upload(bad), *out = dalloc(12);
    auto pick = [&](void *idx, bool wait) {
        dpp_value args[2] = {darray(DPP_I32, dxs, 3), darray(DPP_I32, idx, 3)}, res = darray(DPP_I32, out, 3), r;
        dpp_status st = wait ? dpp_run_device(dp, "pick", args, 2, &res, 1, &r) : dpp_run_async(dp, "pick", args, 2, &res, 1);
        if (wait && st == DPP_OK)
            dpp_value_free(&r);
        return st;
    };
    dpp_status st = pick(db, false);
    dpp_status ss = dpp_sync(dc);
    report("error at dpp_sync", st == DPP_OK && ss == DPP_ERROR_RUN && strstr(dpp_last_error(dc), "pick.dpp:1:") &&
           strstr(dpp_last_error(dc), "index 3 is out of range for extent 3"), dpp_last_error(dc));
    st = pick(dg, false);
    ss = dpp_sync(dc);
    report("after the error", st == DPP_OK && ss == DPP_OK && download<int>(out, 3) == std::vector<int>({30, 10, 20}),
           "a queued run then succeeds");
    pick(db, false);
    st = pick(dg, true);
    report("error at the next wait", st == DPP_ERROR_RUN && strstr(dpp_last_error(dc), "an earlier asynchronous run"),
           dpp_last_error(dc));
    st = pick(dg, true);
    report("waiting run after it", st == DPP_OK && dpp_sync(dc) == DPP_OK, "dpp_run_device then succeeds");
    for (void *p : {dxs, dg, db, out})
        CK(cudaFree(p));
    dpp_program_free(dp);
    dpp_context_destroy(dc);
    return failures;
}

static int check_matscan(int64_t n, int repeat)
{
    std::vector<int> x = random_ints(n, 9);
    std::vector<int> ref((size_t)n);
    unsigned m0 = 1, m1 = 0, m2 = 0, m3 = 1; // running product of 2x2 matrices, wrapping
    for (int64_t i = 0; i < n; i++) {
        unsigned v = (unsigned)x[(size_t)i];
        unsigned q0 = 1, q1 = v & 3, q2 = (unsigned)(((int)v >> 2) & 1), q3 = 1;
        unsigned r0 = m0 * q0 + m1 * q2, r1 = m0 * q1 + m1 * q3, r2 = m2 * q0 + m3 * q2, r3 = m2 * q1 + m3 * q3;
        m0 = r0, m1 = r1, m2 = r2, m3 = r3;
        ref[(size_t)i] = (int)(m0 ^ m1 ^ m2 ^ m3);
    }
    void *dx = upload(x), *o = dalloc(4 * (size_t)n);
    int bad = 0;
    std::vector<int> got((size_t)n);
    for (int r = 0; r < repeat; r++) {
        CK(cudaMemset(o, 0, 4 * (size_t)n));
        run_dpp("matscan", {darray(DPP_I32, dx, n)}, {darray(DPP_I32, o, n)}, nullptr);
        CK(cudaMemcpy(got.data(), o, 4 * (size_t)n, cudaMemcpyDeviceToHost));
        bad += memcmp(got.data(), ref.data(), 4 * (size_t)n) != 0;
    }
    printf("check,matscan,n=%lld,%d of %d runs bit-exact against the sequential host loop\n", (long long)n,
           repeat - bad, repeat);
    CK(cudaFree(dx));
    CK(cudaFree(o));
    return bad;
}

// The runtime's peak against the fall in the GPU's free memory, for host
// arrays through dpp_run on a fresh context (its buffer cache empty), fused
// and --no-fuse; allocations are rounded up to the driver's granularity, so
// the two agree within 2 MiB per buffer.
static int check_memory(const char *path)
{
    int failures = 0;
    const int64_t n = (int64_t)1 << 26;
    std::vector<float> x = random_floats(n, 10, 0.0f, 1.0f);
    std::vector<float> y((size_t)n);
    for (int no_fuse = 0; no_fuse < 2; no_fuse++) {
        dpp_options o;
        dpp_options_default(&o);
        o.no_fuse = no_fuse;
        dpp_context *c;
        dpp_program *p;
        char err[1024];
        if (dpp_context_create(DPP_TARGET_CUDA, &o, &c, err, sizeof err) != DPP_OK ||
            dpp_compile_file(c, path, &p) != DPP_OK) {
            printf("check,memory,WRONG: %s\n", err);
            return 1;
        }
        dpp_npy a;
        memset(&a, 0, sizeof a);
        a.dtype = DPP_F32, a.ndim = 1, a.shape[0] = n, a.count = n, a.data = x.data();
        dpp_value arg = dpp_array(&a), r;
        if (dpp_run(p, "map_scan_map", &arg, 1, &r) != DPP_OK) {
            printf("check,memory,WRONG: %s\n", dpp_last_error(c));
            return 1;
        }
        dpp_value_free(&r);
        dpp_stats st;
        dpp_get_stats(c, &st);
        long long plan = st.peak_bytes, drop = st.device_drop_bytes;
        /* agreement within 8 of the driver's 2 MiB pages: small allocations
         * (status words, tile flags) may come from pages the driver already
         * holds, so the drop can be a little below the runtime's count */
        bool ok = llabs(drop - plan) <= 8LL * (2 << 20);
        printf("check,memory,map_scan_map n=2^26%s: runtime peak %lld bytes, free memory fell %lld bytes,%s\n",
               no_fuse ? " --no-fuse" : "", plan, drop, ok ? "ok" : "WRONG");
        failures += !ok;
        dpp_program_free(p);
        dpp_context_destroy(c);
    }
    return failures;
}

// Out of memory: with all but 1.5 GiB of the GPU taken, a run that needs 2
// is a clear error naming the array, its size and the free memory; the same
// context then runs correctly once the memory is back.
static int check_out_of_memory(void)
{
    size_t free_b = 0, total_b = 0;
    dpp_context_trim(ctx);
    CK(cudaMemGetInfo(&free_b, &total_b));
    void *hog = nullptr;
    size_t hog_bytes = free_b - ((size_t)3 << 29); // leaves 1.5 GiB
    CK(cudaMalloc(&hog, hog_bytes));
    const int64_t n = (int64_t)1 << 28; // 1 GiB in, 1 GiB out
    // the input (copied to the GPU) fits, the result does not
    dpp_value r;
    std::vector<float> x((size_t)n, 0.5f);
    dpp_npy a;
    memset(&a, 0, sizeof a);
    a.dtype = DPP_F32, a.ndim = 1, a.shape[0] = n, a.count = n, a.data = x.data();
    dpp_value harg = dpp_array(&a);
    dpp_status st = dpp_run(prog, "madd50", &harg, 1, &r);
    std::string msg = dpp_last_error(ctx);
    bool ok = st == DPP_ERROR_MEMORY && msg.find("out of memory") != std::string::npos &&
              msg.find("bytes free") != std::string::npos;
    printf("check,out_of_memory,status %d: %s,%s\n", (int)st, msg.c_str(), ok ? "ok" : "WRONG");
    CK(cudaFree(hog));
    st = dpp_run(prog, "madd50", &harg, 1, &r);
    bool again = st == DPP_OK && r.kind == DPP_VALUE_ARRAY && r.array.count == n;
    if (again) {
        float v = 0.5f;
        for (int t = 0; t < 50; t++)
            v = 0.999f * v + 0.001f;
        again = ((float *)r.array.data)[n - 1] == v;
        dpp_value_free(&r);
    }
    printf("check,out_of_memory,the same context then runs madd50 on 2^28 elements: %s,%s\n",
           again ? "correct" : dpp_last_error(ctx), again ? "ok" : "WRONG");
    return !ok + !again;
}

int main(int argc, char **argv)
{
    if (argc < 2) {
        fprintf(stderr, "usage: prims PRIMS.dpp [--sizes LOG2,...] [--runs R] [--check] [--repeat N] "
                        "[--only GROUP,...] [--items N] [--threads N] [--backoff NS]\n");
        return 1;
    }
    std::vector<int> sizes = {20, 22, 24, 26, 28, 30};
    bool check = false;
    int repeat = 50;
    dpp_options options;
    dpp_options_default(&options);
    for (int i = 2; i < argc; i++) {
        if (!strcmp(argv[i], "--sizes") && i + 1 < argc) {
            sizes.clear();
            for (char *p = strtok(argv[++i], ","); p; p = strtok(nullptr, ","))
                sizes.push_back(atoi(p));
        } else if (!strcmp(argv[i], "--runs") && i + 1 < argc) {
            RUNS = atoi(argv[++i]);
        } else if (!strcmp(argv[i], "--check")) {
            check = true;
        } else if (!strcmp(argv[i], "--repeat") && i + 1 < argc) {
            repeat = atoi(argv[++i]);
        } else if (!strcmp(argv[i], "--items") && i + 1 < argc) {
            options.cuda_items = atoi(argv[++i]); // the most items a thread takes in a scan or reduce tile
        } else if (!strcmp(argv[i], "--only") && i + 1 < argc) {
            for (char *p = strtok(argv[++i], ","); p; p = strtok(nullptr, ",")) {
                if (std::find(std::begin(GROUPS), std::end(GROUPS), std::string(p)) == std::end(GROUPS)) {
                    fprintf(stderr, "prims: --only takes copy, plain, tuple, segmented or madd50, not '%s'\n", p);
                    return 1;
                }
                ONLY.push_back(p);
            }
        } else if (!strcmp(argv[i], "--threads") && i + 1 < argc) {
            options.cuda_threads = atoi(argv[++i]); // a block's threads
        } else if (!strcmp(argv[i], "--backoff") && i + 1 < argc) {
            options.cuda_backoff_ns = atoi(argv[++i]); // the look-back's sleep before each look
        } else {
            fprintf(stderr, "prims: unknown option %s\n", argv[i]);
            return 1;
        }
    }
    CK(cudaFree(0)); // the runtime's primary context, shared with dpp's
    char err[1024];
    if (dpp_context_create(DPP_TARGET_CUDA, &options, &ctx, err, sizeof err) != DPP_OK) {
        fprintf(stderr, "prims: %s\n", err);
        return 1;
    }
    if (dpp_compile_file(ctx, argv[1], &prog) != DPP_OK) {
        fprintf(stderr, "%s\n", dpp_last_error(ctx));
        return 1;
    }
    int version = 0;
    cudaRuntimeGetVersion(&version);
    printf("# device: %s; CUDA runtime %d; CUB %d.%d.%d; %d timed runs after 3 warm-up runs; at most %d items a thread, "
           "%d threads a block, look-back sleep %d ns\n",
           dpp_context_device(ctx), version, CUB_MAJOR_VERSION, CUB_MINOR_VERSION, CUB_SUBMINOR_VERSION, RUNS,
           options.cuda_items ? options.cuda_items : 16, options.cuda_threads ? options.cuda_threads : 256,
           options.cuda_backoff_ns);
    int failures = 0;
    if (check) {
        failures += check_sizes();
        failures += check_memory(argv[1]);
        failures += check_out_of_memory();
        failures += check_async();
        failures += check_matscan((int64_t)1 << 30, repeat);
    } else {
        printf("bench,impl,dtype,n,median_ms,gbps,error,note\n");
        for (int lg : sizes)
            bench_size((int64_t)1 << lg);
    }
    dpp_program_free(prog);
    dpp_context_destroy(ctx);
    return failures ? 1 : 0;
}
