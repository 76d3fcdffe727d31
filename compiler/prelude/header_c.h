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
/* a kernel's counters, added to the run's: elements evaluated by reductions
 * that may stop early, and volume samples taken (when counted) */
#define DPP_FLUSH_COUNTS() do { \
    if (evaluated) DPP_COUNT(counts, evaluated); \
    if (sampled) DPP_COUNT(counts + 1, sampled); } while (0)
/* true for the first caller only: records where an error happened */
#define DPP_CLAIM(p, v) __extension__({ int64_t none_ = 0; \
    __atomic_compare_exchange_n(p, &none_, v, 0, __ATOMIC_RELAXED, __ATOMIC_RELAXED); })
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

