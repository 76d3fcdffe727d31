// toolbox.cu: dpp's sort, filter and histogram kernels against CUB from the
// CUDA Toolkit, in the same process, timed the same way.
//
// Each figure is the median of RUNS timed runs after 3 warm-up runs, each
// bracketed by CUDA events on the default stream, CUB's temporary storage
// allocated before the timed loop.  dpp runs on device arrays through
// dpp_run_async (a filter waits for its count inside the call, as the
// sizes after it depend on it).  Every dpp result is checked against CUB's
// (sorts and filters bit for bit, integer histograms exactly) and a float
// sum against a float64 reference (max relative error).  Memory: dpp's
// peak (its inputs, outputs and every temporary) from dpp_get_stats, CUB's
// input + output + temporary storage.
//
// CSV: bench,impl,dtype,n,median_ms,gelems,error,peak_mb,note
//
// --check runs each entry at sizes 0, 1, 7, 1001, 4097 and 2^20 + 17 (and
// the sorts on keys with NaNs, infinities, -0 and +0 and many repeats)
// against CUB or a host reference and prints one line each, "ok" or WRONG.
//
// usage: toolbox TOOLBOX.dpp [--sizes LOG2,...] [--runs R] [--check]
#include "dpp.h"

#include <cub/cub.cuh>
#include <thrust/iterator/transform_iterator.h>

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
        fprintf(stderr, "toolbox.cu:%d: %s: %s\n", line, what, cudaGetErrorString(e));
        exit(2);
    }
}

static int RUNS = 10;
static dpp_context *ctx;
static dpp_program *prog;
static int failures = 0;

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
        if (dpp_sync(ctx) != DPP_OK) {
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

static void *dalloc(size_t bytes)
{
    void *p = nullptr;
    CK(cudaMalloc(&p, bytes < 256 ? 256 : bytes));
    return p;
}

static dpp_value darray(dpp_dtype t, void *p, int64_t n)
{
    dpp_npy a;
    memset(&a, 0, sizeof a);
    a.dtype = t;
    a.ndim = 1;
    a.shape[0] = n;
    a.count = n;
    a.data = p;
    return dpp_array(&a);
}

static void run_async(const char *entry, std::vector<dpp_value> args, std::vector<dpp_value> outs)
{
    if (dpp_run_async(prog, entry, args.data(), (int)args.size(), outs.data(), (int)outs.size()) != DPP_OK) {
        fprintf(stderr, "dpp %s: %s\n", entry, dpp_last_error(ctx));
        exit(3);
    }
}

// dpp's peak device bytes over one more run of f
template <class F> static double dpp_peak_mb(F f)
{
    dpp_reset_stats(ctx);
    f();
    if (dpp_sync(ctx) != DPP_OK)
        exit(3);
    dpp_stats st;
    dpp_get_stats(ctx, &st);
    return (double)st.peak_bytes / 1e6;
}

static void emit(const char *bench, const char *impl, const char *dtype, int64_t n, double ms, double err,
                 double peak_mb, const std::string &note = "")
{
    printf("%s,%s,%s,%lld,%.4f,%.3f,%.3g,%.1f,\"%s\"\n", bench, impl, dtype, (long long)n, ms, (double)n / ms / 1e6,
           err, peak_mb, note.c_str());
    fflush(stdout);
}

template <class T> static std::vector<T> download(const void *p, int64_t n)
{
    std::vector<T> v((size_t)n);
    if (n)
        CK(cudaMemcpy(v.data(), p, sizeof(T) * (size_t)n, cudaMemcpyDeviceToHost));
    return v;
}

template <class T> static void *upload(const std::vector<T> &v)
{
    void *p = dalloc(sizeof(T) * v.size());
    if (!v.empty())
        CK(cudaMemcpy(p, v.data(), sizeof(T) * v.size(), cudaMemcpyHostToDevice));
    return p;
}

static unsigned lcg(unsigned &s) { return s = s * 1664525u + 1013904223u; }

// uniform in [0, 1); skewed: u^8, most of it near 0
static std::vector<float> random_floats(int64_t n, unsigned seed, bool skewed = false)
{
    std::vector<float> v((size_t)n);
    unsigned s = seed;
    for (auto &x : v) {
        float u = (float)(lcg(s) >> 8) / 16777216.0f;
        x = skewed ? u * u * u * u * u * u * u * u : u;
    }
    return v;
}

static std::vector<int> random_ints(int64_t n, unsigned seed)
{
    std::vector<int> v((size_t)n);
    unsigned s = seed;
    for (auto &x : v)
        x = (int)lcg(s);
    return v;
}

// keys that test the order: NaNs, infinities, both zeros, subnormals, repeats
static std::vector<float> hard_floats(int64_t n, unsigned seed)
{
    const float special[] = {NAN, -NAN, INFINITY, -INFINITY, 0.0f, -0.0f, 1e-45f, -1e-45f, 1.0f, -1.0f};
    std::vector<float> v((size_t)n);
    unsigned s = seed;
    for (auto &x : v) {
        unsigned r = lcg(s);
        x = r % 3 == 0 ? special[(r >> 8) % 10] : (float)((int)(r >> 20) - 2048) * 0.25f;
    }
    return v;
}

static unsigned f32_key(float f)
{
    unsigned v;
    memcpy(&v, &f, 4);
    if ((v & 0x7fffffffu) > 0x7f800000u)
        return 0xffffffffu;
    return v & 0x80000000u ? ~v : v | 0x80000000u;
}

static bool same_bits(const void *a, const void *b, size_t bytes) { return bytes == 0 || !memcmp(a, b, bytes); }

static void verdict(const char *what, int64_t n, bool ok, const std::string &note = "")
{
    printf("check,%s,%lld,%s,\"%s\"\n", what, (long long)n, ok ? "ok" : "WRONG", note.c_str());
    fflush(stdout);
    failures += !ok;
}

// ---- one size: sorts ----

static void bench_sorts(int64_t n, bool check_only)
{
    const size_t fb = 4 * (size_t)n;
    std::vector<float> kf = check_only ? hard_floats(n, 7) : random_floats(n, 1);
    std::vector<int> ki = random_ints(n, 2), vi(n);
    for (int64_t i = 0; i < n; i++)
        vi[(size_t)i] = (int)i;
    void *dkf = upload(kf), *dki = upload(ki), *dvi = upload(vi);
    void *out_k = dalloc(fb), *out_v = dalloc(fb), *cub_k = dalloc(fb), *cub_v = dalloc(fb);
    size_t tb = 0, t2 = 0;
    cub::DeviceRadixSort::SortKeys(nullptr, tb, (float *)dkf, (float *)cub_k, (int)n);
    cub::DeviceRadixSort::SortPairs(nullptr, t2, (float *)dkf, (float *)cub_k, (int *)dvi, (int *)cub_v, (int)n);
    tb = std::max(tb, t2);
    void *tmp = dalloc(tb);
    // f32 keys: CUB orders -0 == +0 and NaNs by bits, so the check is the
    // host's stable sort by the language's order
    auto sort_f = [&] { run_async("sort_f32", {darray(DPP_F32, dkf, n)}, {darray(DPP_F32, out_k, n)}); };
    double ms = check_only ? 0 : median_ms(sort_f);
    if (check_only)
        sort_f(), dpp_sync(ctx);
    // the reference: the host's stable sort in the language's order for the
    // hard keys; CUB's (the same order without NaNs and -0) for the timed ones
    std::vector<float> want = kf;
    if (check_only) {
        std::stable_sort(want.begin(), want.end(), [](float a, float b) { return f32_key(a) < f32_key(b); });
    } else {
        cub::DeviceRadixSort::SortKeys(tmp, tb, (float *)dkf, (float *)cub_k, (int)n);
        want = download<float>(cub_k, n);
    }
    bool ok = same_bits(download<float>(out_k, n).data(), want.data(), fb);
    if (check_only) {
        verdict("sort_f32", n, ok, "against a host stable sort in IEEE total order, NaNs last");
    } else {
        emit("sort", "dpp", "f32", n, ms, ok ? 0 : 1, dpp_peak_mb(sort_f), ok ? "equal to CUB" : "DIFFERS FROM CUB");
        ms = median_ms([&] { cub::DeviceRadixSort::SortKeys(tmp, tb, (float *)dkf, (float *)cub_k, (int)n); });
        emit("sort", "cub", "f32", n, ms, 0, (2.0 * fb + (double)tb) / 1e6, "DeviceRadixSort::SortKeys");
    }
    // i32 keys, against CUB bit for bit
    auto sort_i = [&] { run_async("sort_i32", {darray(DPP_I32, dki, n)}, {darray(DPP_I32, out_k, n)}); };
    ms = check_only ? 0 : median_ms(sort_i);
    if (check_only)
        sort_i(), dpp_sync(ctx);
    cub::DeviceRadixSort::SortKeys(tmp, tb, (int *)dki, (int *)cub_k, (int)n);
    CK(cudaDeviceSynchronize());
    ok = same_bits(download<int>(out_k, n).data(), download<int>(cub_k, n).data(), fb);
    if (check_only) {
        verdict("sort_i32", n, ok, "against CUB");
    } else {
        emit("sort", "dpp", "i32", n, ms, ok ? 0 : 1, dpp_peak_mb(sort_i), ok ? "equal to CUB" : "DIFFERS FROM CUB");
        ms = median_ms([&] { cub::DeviceRadixSort::SortKeys(tmp, tb, (int *)dki, (int *)cub_k, (int)n); });
        emit("sort", "cub", "i32", n, ms, 0, (2.0 * fb + (double)tb) / 1e6, "DeviceRadixSort::SortKeys");
    }
    // f32 keys with i32 values (stable: equal keys keep their values' order)
    auto pairs = [&] {
        run_async("sort_pairs", {darray(DPP_F32, dkf, n), darray(DPP_I32, dvi, n)},
                  {darray(DPP_F32, out_k, n), darray(DPP_I32, out_v, n)});
    };
    ms = check_only ? 0 : median_ms(pairs);
    if (check_only)
        pairs(), dpp_sync(ctx);
    std::vector<int> want_v(vi);
    if (check_only) {
        std::stable_sort(want_v.begin(), want_v.end(),
                         [&](int a, int b) { return f32_key(kf[(size_t)a]) < f32_key(kf[(size_t)b]); });
    } else {
        cub::DeviceRadixSort::SortPairs(tmp, tb, (float *)dkf, (float *)cub_k, (int *)dvi, (int *)cub_v, (int)n);
        want_v = download<int>(cub_v, n);
    }
    ok = same_bits(download<int>(out_v, n).data(), want_v.data(), fb) &&
         same_bits(download<float>(out_k, n).data(), want.data(), fb);
    if (check_only) {
        verdict("sort_pairs", n, ok, "against a host stable sort");
    } else {
        emit("sort_pairs", "dpp", "f32,i32", n, ms, ok ? 0 : 1, dpp_peak_mb(pairs), ok ? "equal to CUB" : "DIFFERS FROM CUB");
        ms = median_ms([&] {
            cub::DeviceRadixSort::SortPairs(tmp, tb, (float *)dkf, (float *)cub_k, (int *)dvi, (int *)cub_v, (int)n);
        });
        emit("sort_pairs", "cub", "f32,i32", n, ms, 0, (4.0 * fb + (double)tb) / 1e6, "DeviceRadixSort::SortPairs");
    }
    for (void *p : {dkf, dki, dvi, out_k, out_v, cub_k, cub_v, tmp})
        CK(cudaFree(p));
}

// ---- one size: filters ----

struct Below {
    float t;
    __host__ __device__ bool operator()(float v) const { return v < t; }
};
struct Above {
    float t;
    __host__ __device__ bool operator()(float v) const { return v > t; }
};
struct Square {
    __host__ __device__ float operator()(float v) const { return v * v; }
};

static void bench_filters(int64_t n, bool check_only)
{
    const size_t fb = 4 * (size_t)n;
    std::vector<float> x = random_floats(n, 3);
    void *dx = dalloc(fb), *out = dalloc(fb), *cub_out = dalloc(fb), *count = dalloc(8), *sum = dalloc(8);
    if (n)
        CK(cudaMemcpy(dx, x.data(), fb, cudaMemcpyHostToDevice));
    size_t tb = 0, t2 = 0;
    cub::DeviceSelect::If(nullptr, tb, (float *)dx, (float *)cub_out, (int *)count, (int)n, Below{0.5f});
    cub::DeviceReduce::Sum(nullptr, t2, (float *)cub_out, (float *)sum, (int)n);
    tb = std::max(tb, t2);
    void *tmp = dalloc(tb);
    for (float t : {0.5f, 0.01f}) {
        auto sel = [&] {
            dpp_value tv = dpp_float(DPP_F32, t);
            run_async("select_below", {darray(DPP_F32, dx, n), tv}, {darray(DPP_F32, out, n)});
        };
        double ms = check_only ? 0 : median_ms(sel);
        if (check_only)
            sel(), dpp_sync(ctx);
        cub::DeviceSelect::If(tmp, tb, (float *)dx, (float *)cub_out, (int *)count, (int)n, Below{t});
        int kept = 0;
        CK(cudaMemcpy(&kept, count, 4, cudaMemcpyDeviceToHost));
        bool ok = same_bits(download<float>(out, kept).data(), download<float>(cub_out, kept).data(), 4 * (size_t)kept);
        std::string note = std::to_string(kept) + " kept; " + (ok ? "equal to CUB" : "DIFFERS FROM CUB");
        if (check_only) {
            verdict(t == 0.5f ? "filter_half" : "filter_1pct", n, ok, note);
            continue;
        }
        emit(t == 0.5f ? "filter_half" : "filter_1pct", "dpp", "f32", n, ms, ok ? 0 : 1, dpp_peak_mb(sel), note);
        ms = median_ms([&] { cub::DeviceSelect::If(tmp, tb, (float *)dx, (float *)cub_out, (int *)count, (int)n, Below{t}); });
        emit(t == 0.5f ? "filter_half" : "filter_1pct", "cub", "f32", n, ms, 0, (2.0 * fb + (double)tb) / 1e6,
             "DeviceSelect::If");
    }
    // map, filter, reduce: the sum of the squares above 0.25
    double ref = 0;
    for (float v : x)
        if (v * v > 0.25f)
            ref += (double)(v * v);
    auto mfr = [&] {
        dpp_value tv = dpp_float(DPP_F32, 0.25);
        run_async("map_filter_reduce", {darray(DPP_F32, dx, n), tv}, {darray(DPP_F32, sum, 1)});
    };
    double ms = check_only ? 0 : median_ms(mfr);
    if (check_only)
        mfr(), dpp_sync(ctx);
    float got = download<float>(sum, 1)[0];
    double err = ref != 0 ? std::fabs(got - ref) / std::fabs(ref) : std::fabs(got);
    if (check_only) {
        verdict("map_filter_reduce", n, err < 1e-5, "relative error " + std::to_string(err));
    } else {
        emit("map_filter_reduce", "dpp", "f32", n, ms, err, dpp_peak_mb(mfr), "one pass");
        auto sq = thrust::make_transform_iterator((const float *)dx, Square{});
        float cub_sum = 0;
        ms = median_ms([&] {
            int kept = 0;
            cub::DeviceSelect::If(tmp, tb, sq, (float *)cub_out, (int *)count, (int)n, Above{0.25f});
            CK(cudaMemcpy(&kept, count, 4, cudaMemcpyDeviceToHost));
            cub::DeviceReduce::Sum(tmp, tb, (float *)cub_out, (float *)sum, kept);
        });
        cub_sum = download<float>(sum, 1)[0];
        emit("map_filter_reduce", "cub", "f32", n, ms, ref != 0 ? std::fabs(cub_sum - ref) / std::fabs(ref) : 0,
             (2.0 * fb + (double)tb) / 1e6, "DeviceSelect::If over a TransformInputIterator, then DeviceReduce::Sum");
    }
    for (void *p : {dx, out, cub_out, count, sum, tmp})
        CK(cudaFree(p));
}

// ---- one size: histograms ----

static void bench_hists(int64_t n, bool check_only)
{
    const size_t fb = 4 * (size_t)n;
    for (int skewed = 0; skewed < 2; skewed++) {
        std::vector<float> x = random_floats(n, 4 + skewed, skewed);
        void *dx = upload(x);
        for (int bins : {256, 1 << 16, 1 << 24}) {
            if (check_only && bins == (1 << 24))
                continue;
            void *h = dalloc(4 * (size_t)bins), *ch = dalloc(4 * (size_t)bins);
            size_t tb = 0;
            cub::DeviceHistogram::HistogramEven(nullptr, tb, (float *)dx, (int *)ch, bins + 1, 0.0f, 1.0f, (int)n);
            void *tmp = dalloc(tb);
            auto hist = [&] {
                dpp_value bv = dpp_int(DPP_I32, bins);
                run_async("hist_even", {darray(DPP_F32, dx, n), bv}, {darray(DPP_I32, h, bins)});
            };
            double ms = check_only ? 0 : median_ms(hist);
            if (check_only)
                hist(), dpp_sync(ctx);
            // exact: the host's count with the same bin arithmetic
            std::vector<int> want((size_t)bins, 0);
            for (float v : x) {
                int b = (int)(v * (float)bins);
                if (b >= 0 && b < bins)
                    want[(size_t)b]++;
            }
            std::vector<int> got = download<int>(h, bins);
            bool ok = got == want;
            CK(cudaMemset(ch, 0, 4 * (size_t)bins));
            cub::DeviceHistogram::HistogramEven(tmp, tb, (float *)dx, (int *)ch, bins + 1, 0.0f, 1.0f, (int)n);
            std::vector<int> cub_got = download<int>(ch, bins);
            long long differ = 0;
            for (int b = 0; b < bins; b++)
                differ += std::abs(cub_got[(size_t)b] - got[(size_t)b]);
            std::string what = std::string("hist_") + std::to_string(bins) + (skewed ? "_skewed" : "_uniform");
            std::string note = std::string(ok ? "exact" : "WRONG") + "; CUB's bins differ by " + std::to_string(differ) +
                               " counts in all (its bin arithmetic)";
            if (check_only) {
                verdict(what.c_str(), n, ok, note);
            } else {
                emit(what.c_str(), "dpp", "f32", n, ms, ok ? 0 : 1, dpp_peak_mb(hist), note);
                ms = median_ms([&] {
                    cub::DeviceHistogram::HistogramEven(tmp, tb, (float *)dx, (int *)ch, bins + 1, 0.0f, 1.0f, (int)n);
                });
                emit(what.c_str(), "cub", "f32", n, ms, 0, (fb + 4.0 * bins + (double)tb) / 1e6, "HistogramEven");
            }
            for (void *p : {h, ch, tmp})
                CK(cudaFree(p));
        }
        CK(cudaFree(dx));
    }
}

int main(int argc, char **argv)
{
    if (argc < 2) {
        fprintf(stderr, "usage: toolbox TOOLBOX.dpp [--sizes LOG2,...] [--runs R] [--check]\n");
        return 1;
    }
    std::vector<int> sizes = {20, 24, 28, 30};
    bool check = false;
    for (int i = 2; i < argc; i++) {
        if (!strcmp(argv[i], "--sizes") && i + 1 < argc) {
            sizes.clear();
            for (char *p = strtok(argv[++i], ","); p; p = strtok(nullptr, ","))
                sizes.push_back(atoi(p));
        } else if (!strcmp(argv[i], "--runs") && i + 1 < argc) {
            RUNS = atoi(argv[++i]);
        } else if (!strcmp(argv[i], "--check")) {
            check = true;
        } else {
            fprintf(stderr, "toolbox: unknown option %s\n", argv[i]);
            return 1;
        }
    }
    CK(cudaFree(0));
    char err[1024];
    dpp_options options;
    dpp_options_default(&options);
    if (dpp_context_create(DPP_TARGET_CUDA, &options, &ctx, err, sizeof err) != DPP_OK) {
        fprintf(stderr, "toolbox: %s\n", err);
        return 1;
    }
    if (dpp_compile_file(ctx, argv[1], &prog) != DPP_OK) {
        fprintf(stderr, "%s\n", dpp_last_error(ctx));
        return 1;
    }
    printf("# device: %s; CUB %d.%d.%d; %d timed runs after 3 warm-up runs\n", dpp_context_device(ctx),
           CUB_MAJOR_VERSION, CUB_MINOR_VERSION, CUB_SUBMINOR_VERSION, RUNS);
    if (check) {
        for (int64_t n : {0LL, 1LL, 7LL, 1001LL, 4097LL, (1LL << 20) + 17}) {
            bench_sorts(n, true);
            bench_filters(n, true);
            bench_hists(n, true);
        }
        printf("# %d wrong\n", failures);
        return failures ? 1 : 0;
    }
    printf("bench,impl,dtype,n,median_ms,gelems,error,peak_mb,note\n");
    for (int lg : sizes) {
        int64_t n = 1LL << lg;
        bench_sorts(n, false);
        bench_filters(n, false);
        bench_hists(n, false);
    }
    return failures ? 1 : 0;
}
