
/* prelude/packet_c.h: the C dialect's branch-free forms of what a kernel
 * calls per element, used where its elements go in packets of DPP_PACKET
 * SIMD lanes (compiler/emit_packet.c).  Each computes exactly what its
 * counterpart in common.h computes, with the same operations in the same
 * order (so packets and single elements give the same bits), but loads
 * only in-bounds addresses and has no early return, so that LLVM's loop
 * vectoriser turns a loop over the lanes into vector code. */
#define DPP_PACKET 8

/* clamps as dpp_index does outside debug mode; an index into an empty
 * array is an error where the element's code would have read it (`taken`:
 * the ifs around the read, which packets compute either way), kept (the
 * lane's first) in *w, *wi, *wn for the packet to record after its lanes
 * (debug builds never go in packets) */
DPP_FN int64_t dpp_index_pk(int64_t i, int64_t n, int64_t where, int taken, int64_t *w, int64_t *wi, int64_t *wn)
{
    const int first = n == 0 && taken && *w == 0;
    *w = first ? where : *w;
    *wi = first ? i : *wi;
    *wn = first ? n : *wn;
    return i < 0 ? 0 : i >= n ? (n > 0 ? n - 1 : 0) : i;
}
/* the same, the read's error a bit (`bit`) ORed into *b, as dpp_index_c
 * does: the packet ORs its lanes' bits into the function's ix_w, whose
 * dpp_claim_site reports the first read (for a function's first 64 reads;
 * later ones take dpp_index_pk) */
DPP_FN int64_t dpp_index_pkb(int64_t i, int64_t n, int64_t bit, int taken, int64_t *b)
{
    *b |= n == 0 && taken ? bit : 0;
    return i < 0 ? 0 : i >= n ? (n > 0 ? n - 1 : 0) : i;
}

/* integer division and remainder by a divisor that may be 0 or -1, with
 * no branch: 32-bit and smaller operands are divided in double, whose
 * quotient truncates to the exact integer one (|a| < 2^53, and a quotient
 * that is not an integer lies at least 1/|b| from one, far more than its
 * rounding error); INT32_MIN / -1 wraps as dpp_div_i32's does; 64-bit ones
 * divide as integers */
DPP_FN int32_t dpp_div_pk_i32(int32_t a, int32_t b)
{
    const int special = (b == 0) | (b == -1);
    const double q = (double)a / (double)(special ? 1 : b);
    const int32_t neg = (int32_t)(0u - (uint32_t)a);
    int32_t r = (int32_t)q;
    r = b == -1 ? neg : r;
    r = b == 0 ? 0 : r;
    return r;
}
DPP_FN int32_t dpp_mod_pk_i32(int32_t a, int32_t b)
{
    const int32_t r = (int32_t)((uint32_t)a - (uint32_t)dpp_div_pk_i32(a, b) * (uint32_t)b);
    const int special = (b == 0) | (b == -1);
    return special ? 0 : r;
}
#define DPP_DIVIDE_PK_U(T, name) \
    DPP_FN T dpp_div_pk_##name(T a, T b) { \
        const double q = (double)a / (double)(b == 0 ? 1 : b); \
        const T r = (T)(int32_t)q; \
        return b == 0 ? (T)0 : r; } \
    DPP_FN T dpp_mod_pk_##name(T a, T b) { \
        const T r = (T)((uint32_t)a - (uint32_t)dpp_div_pk_##name(a, b) * (uint32_t)b); \
        return b == 0 ? (T)0 : r; }
DPP_DIVIDE_PK_U(uint8_t, u8) DPP_DIVIDE_PK_U(uint16_t, u16)
DPP_FN int64_t dpp_div_pk_i64(int64_t a, int64_t b) { return dpp_div_i64(a, b); }
DPP_FN int64_t dpp_mod_pk_i64(int64_t a, int64_t b) { return dpp_mod_i64(a, b); }

/* dpp_sample_* without its early returns: every index clamped into the
 * volume (an empty volume reads a zero of its own), the result 0 where the
 * position is outside the box, as dpp_sample's.  Indices in 32 bits (AVX2
 * converts floats to 32-bit integers only): the same as dpp_sample's for
 * axes of up to 2^31 - 128 voxels (along a longer one, a position past
 * 2147483520 reads that voxel) */
#define DPP_SAMPLE_PK(name, T, LOAD, R, S, P) \
DPP_FN R name(const T *v, int64_t nz, int64_t ny, int64_t nx, P p) \
{ \
    static const T zero_[1]; \
    const int empty_ = nx == 0 || ny == 0 || nz == 0; \
    const T *vv = empty_ ? zero_ : v; \
    const int64_t n[3] = {empty_ ? 1 : nx, empty_ ? 1 : ny, empty_ ? 1 : nz}; \
    int32_t i0[3], d[3]; \
    R t[3]; \
    int inside = !empty_; \
    for (int a = 0; a < 3; a++) { \
        R x = p.v[a]; \
        inside &= x >= (R)-0.5 && (double)x <= (double)n[a] - 0.5; \
        R c = fmin##S(fmax##S(x, (R)0), (R)(n[a] - 1)); \
        R f = floor##S(c); \
        i0[a] = (int32_t)fmin##S(f, (R)2147483520.0f); \
        d[a] = i0[a] + 1 < n[a]; \
        t[a] = c - f; \
    } \
    /* the eight corners from one offset (32-bit products where they fit); \
     * outside the box, all eight are the zero, and so is the blend (the \
     * weights are finite), with no select on the result, which would make \
     * LLVM load each lane's corners under a branch of their own */ \
    const int64_t plane = n[0] * n[1]; \
    const int64_t o = inside ? (int64_t)i0[2] * plane + (int64_t)(uint32_t)i0[1] * (int64_t)(uint32_t)n[0] + i0[0] : 0; \
    const int64_t dx = inside & d[0], dy = inside & d[1] ? n[0] : 0, dz = inside & d[2] ? plane : 0; \
    const T *src = inside ? vv : zero_; \
    const R v000 = (R)LOAD(src[o]), v001 = (R)LOAD(src[o + dx]); \
    const R v010 = (R)LOAD(src[o + dy]), v011 = (R)LOAD(src[o + dy + dx]); \
    const R v100 = (R)LOAD(src[o + dz]), v101 = (R)LOAD(src[o + dz + dx]); \
    const R v110 = (R)LOAD(src[o + dz + dy]), v111 = (R)LOAD(src[o + dz + dy + dx]); \
    R c00 = v000 + t[0] * (v001 - v000), c01 = v010 + t[0] * (v011 - v010); \
    R c10 = v100 + t[0] * (v101 - v100), c11 = v110 + t[0] * (v111 - v110); \
    R c0 = c00 + t[1] * (c01 - c00), c1 = c10 + t[1] * (c11 - c10); \
    return c0 + t[2] * (c1 - c0); \
}
/* For integer voxels, the same bits with the same corner steps in every
 * lane: the cell's lowest corner is at most n - 2 along an axis of two or
 * more points, so that every lane reads its eight corners at one offset
 * plus the same four steps (1, nx, nx ny, nx ny + nx), in bounds whether
 * or not the position is inside (the result is selected after), and the
 * loads need no per-lane base or steps.  On the last point of an axis
 * dpp_sample blends that point with itself, here with the point before at
 * weight 1: along x, v0 + 1 * (v1 - v0) is v1 exactly (integers below
 * 2^24, their difference exact); along y and z, whose operands are blends,
 * the blend of the last point's side is selected as it is (dpp_sample's
 * c + 0 * 0, c being at least +0). */
#define DPP_SAMPLE_PK_INT(name, T, R, S, P) \
DPP_FN R name(const T *v, int64_t nz, int64_t ny, int64_t nx, P p) \
{ \
    static const T zero_[1]; \
    const int empty_ = nx == 0 || ny == 0 || nz == 0; \
    const T *vv = empty_ ? zero_ : v; \
    const int64_t n[3] = {empty_ ? 1 : nx, empty_ ? 1 : ny, empty_ ? 1 : nz}; \
    int32_t i0[3], last[3]; \
    R t[3]; \
    int inside = !empty_; \
    for (int a = 0; a < 3; a++) { \
        R x = p.v[a]; \
        inside &= x >= (R)-0.5 && (double)x <= (double)n[a] - 0.5; \
        const R top = (R)(n[a] - 1); \
        R c = fmin##S(fmax##S(x, (R)0), top); \
        R f = fmin##S(floor##S(c), (R)(n[a] >= 2 ? n[a] - 2 : 0)); \
        i0[a] = (int32_t)fmin##S(f, (R)2147483520.0f); \
        last[a] = n[a] >= 2 && c == top; \
        t[a] = c - f; \
    } \
    const int64_t plane = n[0] * n[1]; \
    const int64_t dx = n[0] >= 2, dy = n[1] >= 2 ? n[0] : 0, dz = n[2] >= 2 ? plane : 0; \
    const int64_t o = (int64_t)i0[2] * plane + (int64_t)(uint32_t)i0[1] * (int64_t)(uint32_t)n[0] + i0[0]; \
    const T *s0 = vv + o, *s1 = s0 + dy, *s2 = s0 + dz, *s3 = s2 + dy; \
    const R v000 = (R)DPP_RO(s0[0]), v001 = (R)DPP_RO(s0[dx]); \
    const R v010 = (R)DPP_RO(s1[0]), v011 = (R)DPP_RO(s1[dx]); \
    const R v100 = (R)DPP_RO(s2[0]), v101 = (R)DPP_RO(s2[dx]); \
    const R v110 = (R)DPP_RO(s3[0]), v111 = (R)DPP_RO(s3[dx]); \
    R c00 = v000 + t[0] * (v001 - v000), c01 = v010 + t[0] * (v011 - v010); \
    R c10 = v100 + t[0] * (v101 - v100), c11 = v110 + t[0] * (v111 - v110); \
    R c0 = last[1] ? c01 : c00 + t[1] * (c01 - c00), c1 = last[1] ? c11 : c10 + t[1] * (c11 - c10); \
    const R r = last[2] ? c1 : c0 + t[2] * (c1 - c0); \
    return inside ? r : (R)0; \
}
#define DPP_SAMPLES_PK(name, T, LOAD) \
    DPP_SAMPLE_PK(dpp_sample_pk_##name, T, LOAD, float, f, dpp_f32x3) \
    DPP_SAMPLE_PK(dpp_sample_pk64_##name, T, LOAD, double, , dpp_f64x3)
#define DPP_SAMPLES_PK_INT(name, T) \
    DPP_SAMPLE_PK_INT(dpp_sample_pk_##name, T, float, f, dpp_f32x3) \
    DPP_SAMPLE_PK_INT(dpp_sample_pk64_##name, T, double, , dpp_f64x3)
DPP_SAMPLES_PK(f32, float, DPP_LOAD) DPP_SAMPLES_PK(f64, double, DPP_LOAD) DPP_SAMPLES_PK_INT(u8, uint8_t)
DPP_SAMPLES_PK_INT(u16, uint16_t) DPP_SAMPLES_PK(f16, dpp_f16, DPP_LOAD_H)

/* dpp_lookup_pos_* with a 32-bit index (tables have fewer than 2^31 entries) */
#define DPP_LOOKUP_POS_PK(E, R, S) \
DPP_FN R dpp_lookup_pos_pk_##E(int64_t n, R x, int64_t *i0, int64_t *i1) \
{ \
    R c = fmin##S(fmax##S(x, (R)0), (R)1); \
    R pos = c * (R)(n - 1); \
    R f = floor##S(pos); \
    const int32_t i = (int32_t)fmin##S(f, (R)2147483520.0f); \
    *i0 = i; \
    *i1 = i + 1 < n ? i + 1 : n - 1; \
    return pos - f; \
}
DPP_LOOKUP_POS_PK(f32, float, f) DPP_LOOKUP_POS_PK(f64, double, )
/* dpp_lookup_* without its early return: a table of one entry reads it, of
 * none a zero */
#define DPP_LOOKUP_PK(E, R, S) \
DPP_FN R dpp_lookup_pk_##E(const R *tab, int64_t n, R x) \
{ \
    static const R zero_[1]; \
    const R *tt = n ? tab : zero_; \
    int64_t i0, i1; \
    R w = dpp_lookup_pos_pk_##E(n > 1 ? n : 2, x, &i0, &i1); \
    i0 = n > 1 ? i0 : 0; \
    i1 = n > 1 ? i1 : 0; \
    const R y0 = DPP_RO(tt[i0]), y1 = DPP_RO(tt[i1]); \
    /* a table of one entry reads it: y0 and y1 are then the same entry, and \
     * fmin(y0, y1) is it; with y1 read by both sides, LLVM keeps its load \
     * out of a branch of its own */ \
    const R blend = y0 + w * (y1 - y0), one = fmin##S(y0, y1); \
    return n > 1 ? blend : one; \
}
/* (the vector forms write their result through a pointer: a returned
 * struct of floats comes back as <2 x float> pieces, which the loop
 * vectoriser cannot take) */
#define DPP_LOOKUP_VEC_PK(E, R, W, S) \
DPP_FN void dpp_lookup_pk_into_##E##x##W(const dpp_##E##x##W *tab, int64_t n, R x, dpp_##E##x##W *r) \
{ \
    static const dpp_##E##x##W zero_[1]; \
    const dpp_##E##x##W *tt = n ? tab : zero_; \
    int64_t i0, i1; \
    R w = dpp_lookup_pos_pk_##E(n > 1 ? n : 2, x, &i0, &i1); \
    i0 = n > 1 ? i0 : 0; \
    i1 = n > 1 ? i1 : 0; \
    for (int k = 0; k < W; k++) { \
        const R y0 = tt[i0].v[k], y1 = tt[i1].v[k]; \
        const R blend = y0 + w * (y1 - y0), one = fmin##S(y0, y1); \
        r->v[k] = n > 1 ? blend : one; \
    } \
}
#define DPP_LOOKUP_VEC_PK_CALL(EW, tab, n, x) \
    __extension__({ dpp_##EW r_; dpp_lookup_pk_into_##EW(tab, n, x, &r_); r_; })
#define dpp_lookup_pk_f32x2(t, n, x) DPP_LOOKUP_VEC_PK_CALL(f32x2, t, n, x)
#define dpp_lookup_pk_f32x3(t, n, x) DPP_LOOKUP_VEC_PK_CALL(f32x3, t, n, x)
#define dpp_lookup_pk_f32x4(t, n, x) DPP_LOOKUP_VEC_PK_CALL(f32x4, t, n, x)
#define dpp_lookup_pk_f64x2(t, n, x) DPP_LOOKUP_VEC_PK_CALL(f64x2, t, n, x)
#define dpp_lookup_pk_f64x3(t, n, x) DPP_LOOKUP_VEC_PK_CALL(f64x3, t, n, x)
#define dpp_lookup_pk_f64x4(t, n, x) DPP_LOOKUP_VEC_PK_CALL(f64x4, t, n, x)
DPP_LOOKUP_PK(f32, float, f) DPP_LOOKUP_PK(f64, double, )
DPP_LOOKUP_VEC_PK(f32, float, 2, f) DPP_LOOKUP_VEC_PK(f32, float, 3, f) DPP_LOOKUP_VEC_PK(f32, float, 4, f)
DPP_LOOKUP_VEC_PK(f64, double, 2, ) DPP_LOOKUP_VEC_PK(f64, double, 3, ) DPP_LOOKUP_VEC_PK(f64, double, 4, )
