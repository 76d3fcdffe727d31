/* prelude/header_c.h: the start of every C-dialect kernel file (the CPU
 * target, compiled by Clang): the C library's headers and the macros in
 * which the dialects differ (qualifiers, read-only loads, bit casts,
 * atomics).  prelude/common.h follows it. */
#include <stdint.h>
#include <math.h>

#define DPP_LANES 8 /* independent accumulators per chunk */
#define DPP_FN static inline
#define DPP_RO(x) (x)
#define DPP_LIT(T) (T)
#define DPP_NANF __builtin_nanf("")
#define DPP_NAN __builtin_nan("")
#define DPP_INFF __builtin_inff()
#define DPP_INF __builtin_inf()
#define DPP_ISNAN(x) __builtin_isnan(x)
#define DPP_ISINF(x) __builtin_isinf(x)
#define DPP_ISFINITE(x) __builtin_isfinite(x)
#define DPP_COUNT(p, n) __atomic_fetch_add(p, n, __ATOMIC_RELAXED)
/* true for the first caller only: records where an error happened */
#define DPP_CLAIM(p, v) __extension__({ int64_t none_ = 0; \
    __atomic_compare_exchange_n(p, &none_, v, 0, __ATOMIC_RELAXED, __ATOMIC_RELAXED); })
/* a kernel's counters, added to the run's: elements evaluated by reductions
 * that may stop early, and volume samples taken (when counted) */
#define DPP_FLUSH_COUNTS() do { \
    if (evaluated) DPP_COUNT(counts, evaluated); \
    if (sampled) DPP_COUNT(counts + 1, sampled); } while (0)
/* An index outside debug mode: clamped into the extent; a read of an empty
 * array (where every index is out of range) sets the read's bit in the
 * kernel's *w, and after its loop dpp_claim_site reports the first such
 * read.  An or and a select, with no branch and no store to memory, so the
 * element loop around stays vectorisable (a claim, an atomic store under a
 * branch, keeps LLVM from vectorising it); the read itself goes to element
 * 0, which an empty buffer has (plan_exec.c). */
static inline int64_t dpp_index_c(int64_t i, int64_t n, int64_t bit, int64_t *w)
{
    *w |= n == 0 ? bit : 0;
    return i < 0 ? 0 : i >= n ? (n > 0 ? n - 1 : 0) : i;
}
/* the place of the read of w's lowest bit, from the kernel's table */
static inline void dpp_claim_site(int64_t *status, int64_t w, const int64_t *where)
{
    if (DPP_CLAIM(&status[0], where[__builtin_ctzll((unsigned long long)w)])) {
        status[1] = 0;
        status[2] = 0;
    }
}
/* reduce_by_index with atomic updates: *p = op(*p, v), retried while
 * another thread changed *p in between (elements of 1, 2, 4 or 8 bytes) */
#define DPP_ATOMIC_COMBINE(T, p, v, op) do { T *p_ = (p); T v_ = (v), o_, n_; \
    __atomic_load(p_, &o_, __ATOMIC_RELAXED); \
    do n_ = op(o_, v_); while (!__atomic_compare_exchange(p_, &o_, &n_, 1, __ATOMIC_RELAXED, __ATOMIC_RELAXED)); \
} while (0)
/* scatter: the highest position that writes an index claims it */
#define DPP_ATOMIC_MAX_I64(p, v) do { int64_t *p_ = (p), v_ = (v), o_ = __atomic_load_n(p_, __ATOMIC_RELAXED); \
    while (o_ < v_ && !__atomic_compare_exchange_n(p_, &o_, v_, 1, __ATOMIC_RELAXED, __ATOMIC_RELAXED)) {} \
} while (0)
typedef _Bool dpp_bool;
static inline float dpp_u32_as_f32(uint32_t u) { float f; __builtin_memcpy(&f, &u, 4); return f; }
static inline uint64_t dpp_f64_as_u64(double x) { uint64_t u; __builtin_memcpy(&u, &x, 8); return u; }
static inline uint32_t dpp_f32_as_u32(float f) { uint32_t u; __builtin_memcpy(&u, &f, 4); return u; }
/* the same bits (a loop's accumulators unchanged by an iteration) */
static inline int dpp_same_f32(float a, float b) { return dpp_f32_as_u32(a) == dpp_f32_as_u32(b); }
static inline int dpp_same_f64(double a, double b) { return dpp_f64_as_u64(a) == dpp_f64_as_u64(b); }

/* exp(x) in float with no library call and no branch, so that a loop over
 * SIMD lanes vectorises around it (a call to expf spills every live vector
 * register): x = n ln2 + r, |r| <= ln2/2, with ln2 in two parts (Cody and
 * Waite), e^r by a degree-6 polynomial (Cephes' expf coefficients), then
 * scaled by 2^n in two steps so that subnormal results round once.
 * Within 1 ulp of the correctly rounded exp (0.99 at worst over every
 * float; tests/compiler/test_expf.c checks a sample of the whole range and
 * every float past |x| = 87); exp(NaN) is NaN, exp(x) is inf above
 * 88.72284 and 0 below -103.97208, as expf's. */
static inline float dpp_expf(float x)
{
    /* (compares, not fminf/fmaxf, whose NaN rules cost a compare and a
     * blend each in vector code; a NaN x goes to -104, and is returned) */
    const float xl = x > -104.0f ? x : -104.0f;
    const float xc = xl < 89.0f ? xl : 89.0f;
    const float n = floorf(xc * 1.44269504088896341f + 0.5f);
    const float r = (xc - n * 0.693359375f) - n * -2.12194440e-4f;
    float p = 1.9875691500e-4f;
    p = p * r + 1.3981999507e-3f;
    p = p * r + 8.3334519073e-3f;
    p = p * r + 4.1665795894e-2f;
    p = p * r + 1.6666665459e-1f;
    p = p * r + 5.0000001201e-1f;
    const float y = p * (r * r) + r + 1.0f;
    /* (halves by a shift: for odd negative n the halves swap, and the
     * result is the same, y times the first one being exact) */
    const int32_t ni = (int32_t)n, n1 = ni >> 1, n2 = ni - n1;
    const float s1 = dpp_u32_as_f32((uint32_t)(n1 + 127) << 23), s2 = dpp_u32_as_f32((uint32_t)(n2 + 127) << 23);
    const float e = y * s1 * s2;
    return x != x ? x : e;
}

