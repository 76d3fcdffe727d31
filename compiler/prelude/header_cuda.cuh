/* prelude/header_cuda.cuh: the start of every CUDA-dialect kernel file.
 * NVRTC compiles C++ without the C library's headers: the fixed-width types
 * and limits are defined here, math functions are the device's own; the
 * same macros as prelude/header_c.h, for the GPU.  prelude/common.h follows. */
typedef signed char int8_t;
typedef short int16_t;
typedef int int32_t;
typedef long long int64_t;
typedef unsigned char uint8_t;
typedef unsigned short uint16_t;
typedef unsigned int uint32_t;
typedef unsigned long long uint64_t;
#define INT32_MIN (-2147483647 - 1)
#define INT32_MAX 2147483647
#define INT64_MIN (-9223372036854775807LL - 1)
#define INT64_MAX 9223372036854775807LL
#define INT64_C(x) x##LL
#define restrict __restrict__
#define DPP_FN static __device__ __forceinline__
/* an element of an array no thread writes while the kernel runs (a sampled
 * volume, a table), read through the read-only data cache */
#define DPP_RO(x) __ldg(&(x))
#define DPP_LIT(T) T
#define DPP_NANF __int_as_float(0x7fc00000)
#define DPP_NAN __longlong_as_double(0x7ff8000000000000LL)
#define DPP_INFF __int_as_float(0x7f800000)
#define DPP_INF __longlong_as_double(0x7ff0000000000000LL)
#define DPP_ISNAN(x) isnan(x)
#define DPP_ISINF(x) isinf(x)
#define DPP_ISFINITE(x) isfinite(x)
#define DPP_COUNT(p, n) atomicAdd((unsigned long long *)(p), (unsigned long long)(n))
/* the samples taken are summed over the warp's active threads first: one
 * atomic a warp, not one a thread */
static __device__ __forceinline__ void dpp_count_warp(long long *p, long long n)
{
    const unsigned m = __activemask();
    const unsigned long long lo = __reduce_add_sync(m, (unsigned)(n & 0xffffffff));
    const unsigned long long hi = __reduce_add_sync(m, (unsigned)(n >> 32));
    if ((int)(threadIdx.x & 31) == __ffs(m) - 1 && (lo | hi))
        atomicAdd((unsigned long long *)p, lo + (hi << 32));
}
#define DPP_FLUSH_COUNTS() do { \
    if (evaluated) DPP_COUNT(counts, evaluated); \
    if (DPP_COUNT_SAMPLES) dpp_count_warp(counts + 1, sampled); } while (0)
#define DPP_CLAIM(p, v) (atomicCAS((unsigned long long *)(p), 0ull, (unsigned long long)(v)) == 0ull)
#define DPP_ATOMIC_MAX_I64(p, v) atomicMax((long long *)(p), (long long)(v))
typedef bool dpp_bool;
DPP_FN float dpp_u32_as_f32(uint32_t u) { return __uint_as_float(u); }
DPP_FN uint64_t dpp_f64_as_u64(double x) { return (uint64_t)__double_as_longlong(x); }
/* the same bits (a loop's accumulators unchanged by an iteration) */
DPP_FN int dpp_same_f32(float a, float b) { return __float_as_uint(a) == __float_as_uint(b); }
DPP_FN int dpp_same_f64(double a, double b) { return __double_as_longlong(a) == __double_as_longlong(b); }

