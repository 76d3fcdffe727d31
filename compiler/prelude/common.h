/* prelude/common.h: what both dialects share, after their header: host
 * slots and vector types, the language's integer rules, float conversions,
 * binary16, clamped gathers, trilinear sampling and table lookup. */
typedef uint16_t dpp_f16;
typedef struct { int64_t i[4]; double f[4]; } dpp_host;
#define DPP_VEC(T, name) \
    typedef struct { T v[2]; } name##x2; typedef struct { T v[3]; } name##x3; \
    typedef struct { T v[4]; } name##x4;
DPP_VEC(float, dpp_f32) DPP_VEC(double, dpp_f64) DPP_VEC(int32_t, dpp_i32) DPP_VEC(int64_t, dpp_i64)
DPP_VEC(uint8_t, dpp_u8) DPP_VEC(uint16_t, dpp_u16) DPP_VEC(dpp_bool, dpp_bool)

/* integers wrap; x / 0 = 0 and x % 0 = 0; shifts use the low bits of the count */
#define DPP_SIGNED(T, U, name, BITS) \
    DPP_FN T dpp_div_##name(T a, T b) { return b == 0 ? 0 : b == -1 ? (T)(0 - (U)a) : (T)(a / b); } \
    DPP_FN T dpp_mod_##name(T a, T b) { return b == 0 || b == -1 ? 0 : (T)(a % b); } \
    DPP_FN T dpp_shl_##name(T a, T b) { return (T)((U)a << ((U)b & (BITS - 1))); } \
    DPP_FN T dpp_shr_##name(T a, T b) { return (T)(a >> ((U)b & (BITS - 1))); }
#define DPP_UNSIGNED(T, name, BITS) \
    DPP_FN T dpp_div_##name(T a, T b) { return b == 0 ? 0 : (T)(a / b); } \
    DPP_FN T dpp_mod_##name(T a, T b) { return b == 0 ? 0 : (T)(a % b); } \
    DPP_FN T dpp_shl_##name(T a, T b) { return (T)((uint32_t)a << (b & (BITS - 1))); } \
    DPP_FN T dpp_shr_##name(T a, T b) { return (T)((uint32_t)a >> (b & (BITS - 1))); }
DPP_SIGNED(int32_t, uint32_t, i32, 32) DPP_SIGNED(int64_t, uint64_t, i64, 64)
DPP_UNSIGNED(uint8_t, u8, 8) DPP_UNSIGNED(uint16_t, u16, 16)

/* An integer x in [lo, hi] (a u8 or u16 made a float) compared with a
 * float t that the kernel does not vary: the comparison in integers
 * against a threshold made once.  x >= t is x >= ceil(t), x < t is
 * x < ceil(t), x > t is x >= floor(t) + 1, x <= t is x < floor(t) + 1, each
 * threshold clamped to [lo, hi + 1]; a NaN t gives `nan` (hi + 1 for >= and
 * >, lo for < and <=: false for every x).  Exact: every such x is a float. */
DPP_FN int32_t dpp_threshold_ceil(double t, int32_t lo, int32_t hi, int32_t nan)
{
    return t != t ? nan : t <= (double)lo ? lo : t > (double)hi ? hi + 1 : (int32_t)ceil(t);
}
DPP_FN int32_t dpp_threshold_floor1(double t, int32_t lo, int32_t hi, int32_t nan)
{
    return t != t ? nan : t < (double)lo ? lo : t >= (double)hi ? hi + 1 : (int32_t)floor(t) + 1;
}
/* i32 division by a divisor made once per kernel (the emitter's choice
 * for a divisor that is a constant or a host scalar): the quotient of |a|
 * and |b| as a multiply and a shift, m = ceil(2^(31 + l) / |b|) with l =
 * ceil(log2 |b|), exact for |a| < 2^31 (Granlund and Montgomery 1994,
 * Theorem 4.2: the product's error stays below 1/|b|), then the sign;
 * INT32_MIN, the one a with |a| = 2^31, takes the quotient made with the
 * divisor.  The same results as dpp_div_i32 and dpp_mod_i32 for every a
 * and b (b = 0 and -1 included), with no branch, so packets vectorise it
 * (a 32 x 32 -> 64-bit multiply a lane). */
typedef struct { int32_t b, negb, qmin; uint32_t m, shift; } dpp_divisor_i32;
DPP_FN dpp_divisor_i32 dpp_divisor_make_i32(int32_t b)
{
    dpp_divisor_i32 d;
    const uint32_t ab = b < 0 ? 0u - (uint32_t)b : (uint32_t)b;
    uint32_t l = 0;
    while (l < 31 && ((uint32_t)1 << l) < ab)
        l++;
    d.b = b;
    d.negb = b < 0 ? -1 : 0;
    d.qmin = dpp_div_i32(INT32_MIN, b);
    d.m = ab == 0 ? 0u : (uint32_t)((((uint64_t)1 << (31 + l)) + ab - 1) / ab);
    d.shift = 31 + l;
    return d;
}
DPP_FN int32_t dpp_divc_i32(int32_t a, dpp_divisor_i32 d)
{
    const uint32_t na = a < 0 ? 0u - (uint32_t)a : (uint32_t)a;
    const uint32_t q = (uint32_t)(((uint64_t)na * d.m) >> d.shift);
    const uint32_t sign = (uint32_t)((a < 0 ? -1 : 0) ^ d.negb);
    const int32_t r = (int32_t)((q ^ sign) - sign);
    return a == INT32_MIN ? d.qmin : r;
}
DPP_FN int32_t dpp_modc_i32(int32_t a, dpp_divisor_i32 d)
{
    const int32_t r = (int32_t)((uint32_t)a - (uint32_t)dpp_divc_i32(a, d) * (uint32_t)d.b);
    return d.b == 0 ? 0 : r;
}

/* saturating float to integer; NaN is 0 */
DPP_FN int32_t dpp_f2i_i32(double x) { return x != x ? 0 : x <= -2147483648.0 ? INT32_MIN : x >= 2147483647.0 ? INT32_MAX : (int32_t)x; }
DPP_FN uint8_t dpp_f2i_u8(double x) { return x != x ? 0 : x <= 0 ? 0 : x >= 255 ? 255 : (uint8_t)x; }
DPP_FN uint16_t dpp_f2i_u16(double x) { return x != x ? 0 : x <= 0 ? 0 : x >= 65535 ? 65535 : (uint16_t)x; }
DPP_FN int64_t dpp_f2i_i64(double x)
{
    if (x != x) return 0;
    if (x <= -9223372036854775808.0) return INT64_MIN;
    if (x >= 9223372036854774784.0) return x >= 9223372036854775807.0 ? INT64_MAX : INT64_C(9223372036854774784);
    return (int64_t)x;
}
DPP_FN dpp_bool dpp_f2i_bool(double x) { return x != 0; }

/* IEEE binary16: exact widening; narrowing rounds to nearest even */
DPP_FN float dpp_h2f(dpp_f16 h)
{
    uint32_t s = (uint32_t)(h >> 15) << 31, e = (h >> 10) & 31u, m = h & 1023u;
    if (e == 0) { float v = (float)m * 0x1p-24f; return s ? -v : v; }
    uint32_t bits = e == 31 ? (s | 0x7f800000u | (m << 13)) : (s | ((e + 112u) << 23) | (m << 13));
    return dpp_u32_as_f32(bits);
}
DPP_FN dpp_f16 dpp_f2h(double x)
{
    uint64_t bits = dpp_f64_as_u64(x);
    uint16_t sign = (uint16_t)((bits >> 48) & 0x8000);
    double a = fabs(x);
    if (x != x) return sign | 0x7e00;
    if (a >= 65520.0) return sign | 0x7c00;
    if (a <= 0x1p-25) return sign;
    int e;
    double m = frexp(a, &e);
    int exponent = e - 1;
    if (exponent < -14) return (uint16_t)(sign | (uint32_t)nearbyint(a * 0x1p24));
    uint32_t mant = (uint32_t)nearbyint((2 * m - 1) * 1024.0);
    uint32_t biased = (uint32_t)(exponent + 15);
    if (mant == 1024) { mant = 0; biased++; }
    if (biased >= 31) return sign | 0x7c00;
    return (uint16_t)(sign | (biased << 10) | mant);
}

/* gathers clamp to the nearest element; in debug mode, and always for an
 * empty array, an index out of range records where it happened */
DPP_FN int64_t dpp_index(int64_t i, int64_t n, int64_t *status, int64_t where, int debug)
{
    /* the clamp without a branch, and the test for an error on the extent
     * alone where it can only be an empty array (invariant in the loop
     * around, though LLVM does not hoist it out of a large loop body) */
    if (debug ? !(i >= 0 && i < n) : n == 0) {
        if (DPP_CLAIM(&status[0], where)) {
            status[1] = i;
            status[2] = n;
        }
        return 0;
    }
    return i < 0 ? 0 : i >= n ? n - 1 : i;
}

/* trilinear sampling, voxel centres at integer coordinates: inside the box
 * [-0.5, n - 0.5] positions clamp to the outer centres; outside it is 0.
 * R (float or double, math functions with suffix S) is the precision of
 * the weights and the blends: dpp_sample_* in float, dpp_sample64_* in double */
#define DPP_SAMPLE(name, T, LOAD, R, S, P) \
DPP_FN R name(const T *v, int64_t nz, int64_t ny, int64_t nx, P p) \
{ \
    int64_t n[3] = {nx, ny, nz}, i0[3], i1[3]; \
    R t[3]; \
    for (int a = 0; a < 3; a++) { \
        R x = p.v[a]; \
        if (n[a] == 0 || !(x >= (R)-0.5 && (double)x <= (double)n[a] - 0.5)) return (R)0; \
        R c = fmin##S(fmax##S(x, (R)0), (R)(n[a] - 1)); \
        R f = floor##S(c); \
        i0[a] = (int64_t)f; \
        i1[a] = i0[a] + 1 < n[a] ? i0[a] + 1 : n[a] - 1; \
        t[a] = c - f; \
    } \
    const T *r00 = v + (i0[2] * ny + i0[1]) * nx, *r01 = v + (i0[2] * ny + i1[1]) * nx; \
    const T *r10 = v + (i1[2] * ny + i0[1]) * nx, *r11 = v + (i1[2] * ny + i1[1]) * nx; \
    const R v000 = (R)LOAD(r00[i0[0]]), v001 = (R)LOAD(r00[i1[0]]); \
    const R v010 = (R)LOAD(r01[i0[0]]), v011 = (R)LOAD(r01[i1[0]]); \
    const R v100 = (R)LOAD(r10[i0[0]]), v101 = (R)LOAD(r10[i1[0]]); \
    const R v110 = (R)LOAD(r11[i0[0]]), v111 = (R)LOAD(r11[i1[0]]); \
    R c00 = v000 + t[0] * (v001 - v000), c01 = v010 + t[0] * (v011 - v010); \
    R c10 = v100 + t[0] * (v101 - v100), c11 = v110 + t[0] * (v111 - v110); \
    R c0 = c00 + t[1] * (c01 - c00), c1 = c10 + t[1] * (c11 - c10); \
    return c0 + t[2] * (c1 - c0); \
}
#define DPP_LOAD(x) DPP_RO(x)
#define DPP_LOAD_H(x) dpp_h2f(DPP_RO(x))
#define DPP_SAMPLES(name, T, LOAD) \
    DPP_SAMPLE(dpp_sample_##name, T, LOAD, float, f, dpp_f32x3) \
    DPP_SAMPLE(dpp_sample64_##name, T, LOAD, double, , dpp_f64x3)
DPP_SAMPLES(f32, float, DPP_LOAD) DPP_SAMPLES(f64, double, DPP_LOAD) DPP_SAMPLES(u8, uint8_t, DPP_LOAD)
DPP_SAMPLES(u16, uint16_t, DPP_LOAD) DPP_SAMPLES(f16, dpp_f16, DPP_LOAD_H)

/* 1-D table over [0, 1] with linear interpolation; x clamps, NaN reads
 * entry 0; in the table's precision (f32 or f64) */
#define DPP_LOOKUP(E, R, S) \
DPP_FN R dpp_lookup_pos_##E(int64_t n, R x, int64_t *i0, int64_t *i1) \
{ \
    R c = fmin##S(fmax##S(x, (R)0), (R)1); \
    R pos = c * (R)(n - 1); \
    R f = floor##S(pos); \
    *i0 = (int64_t)f; \
    *i1 = *i0 + 1 < n ? *i0 + 1 : n - 1; \
    return pos - f; \
} \
DPP_FN R dpp_lookup_##E(const R *tab, int64_t n, R x) \
{ \
    if (n <= 1) return n ? tab[0] : (R)0; \
    int64_t i0, i1; \
    R w = dpp_lookup_pos_##E(n, x, &i0, &i1); \
    const R y0 = DPP_RO(tab[i0]), y1 = DPP_RO(tab[i1]); \
    return y0 + w * (y1 - y0); \
}
#define DPP_LOOKUP_VEC(E, R, W) \
DPP_FN dpp_##E##x##W dpp_lookup_##E##x##W(const dpp_##E##x##W *tab, int64_t n, R x) \
{ \
    dpp_##E##x##W r = {{0}}; \
    if (n <= 1) return n ? tab[0] : r; \
    int64_t i0, i1; \
    R w = dpp_lookup_pos_##E(n, x, &i0, &i1); \
    for (int k = 0; k < W; k++) r.v[k] = tab[i0].v[k] + w * (tab[i1].v[k] - tab[i0].v[k]); \
    return r; \
}
DPP_LOOKUP(f32, float, f) DPP_LOOKUP(f64, double, )
DPP_LOOKUP_VEC(f32, float, 2) DPP_LOOKUP_VEC(f32, float, 3) DPP_LOOKUP_VEC(f32, float, 4)
DPP_LOOKUP_VEC(f64, double, 2) DPP_LOOKUP_VEC(f64, double, 3) DPP_LOOKUP_VEC(f64, double, 4)

