/* prelude/prims.cuh: block-wide primitives of the CUDA dialect for user
 * operators of any element type, after dpp_args, DPP_THREADS and
 * DPP_BACKOFF_NS are defined: values move between lanes word by word;
 * every combination keeps the operands' order, so non-commutative
 * operators are right.  The scan's carry is decoupled look-back. */
#define DPP_WARPS (DPP_THREADS / 32)
#define DPP_PAD(i) ((i) + ((i) >> 5)) /* one word of padding per 32: no bank conflicts */
/* a value as the 32-bit words shuffles and L2 accesses move */
template <typename T> union dpp_slot { T v; unsigned w[(sizeof(T) + 3) / 4]; };
template <typename T> __device__ __forceinline__ T dpp_shfl_down(T v, int d)
{
    dpp_slot<T> u;
    u.v = v;
#pragma unroll
    for (int i = 0; i < (int)(sizeof(u.w) / 4); i++) u.w[i] = __shfl_down_sync(0xffffffffu, u.w[i], d);
    return u.v;
}
template <typename T> __device__ __forceinline__ T dpp_shfl(T v, int src)
{
    dpp_slot<T> u;
    u.v = v;
#pragma unroll
    for (int i = 0; i < (int)(sizeof(u.w) / 4); i++) u.w[i] = __shfl_sync(0xffffffffu, u.w[i], src);
    return u.v;
}
template <typename T> __device__ __forceinline__ T dpp_shfl_up(T v, int d)
{
    dpp_slot<T> u;
    u.v = v;
#pragma unroll
    for (int i = 0; i < (int)(sizeof(u.w) / 4); i++) u.w[i] = __shfl_up_sync(0xffffffffu, u.w[i], d);
    return u.v;
}
/* a full tile's items in groups of four neighbouring elements (cuda_vec_body) */
#define DPP_VSLOT(i) (((i) >> 2) * DPP_THREADS * 4 + (int)threadIdx.x * 4 + ((i) & 3))
/* four neighbouring elements as one to four vector accesses of 16, 8 or 4
 * bytes, for which p must be aligned */
template <typename T> __device__ __forceinline__ bool dpp_aligned4(const T *p)
{
    const unsigned long long a = 4 * sizeof(T) % 16 == 0 ? 16 : 4 * sizeof(T) % 8 == 0 ? 8 : 4;
    return ((unsigned long long)p & (a - 1)) == 0;
}
template <typename W, typename T> __device__ __forceinline__ void dpp_move4(T *to, const T *from)
{
    W w[4 * sizeof(T) / sizeof(W)];
#pragma unroll
    for (int k = 0; k < (int)(4 * sizeof(T) / sizeof(W)); k++) w[k] = ((const W *)from)[k];
    memcpy(to, w, sizeof w);
}
template <typename T> __device__ __forceinline__ void dpp_load4(T *to, const T *from)
{
    if constexpr (4 * sizeof(T) % 16 == 0) dpp_move4<uint4>(to, from);
    else if constexpr (4 * sizeof(T) % 8 == 0) dpp_move4<uint2>(to, from);
    else dpp_move4<unsigned>(to, from);
}
template <typename W, typename T> __device__ __forceinline__ void dpp_put4(T *to, const T *from)
{
    W w[4 * sizeof(T) / sizeof(W)];
    memcpy(w, from, sizeof w);
#pragma unroll
    for (int k = 0; k < (int)(4 * sizeof(T) / sizeof(W)); k++) ((W *)to)[k] = w[k];
}
template <typename T> __device__ __forceinline__ void dpp_store4(T *to, const T *from)
{
    if constexpr (4 * sizeof(T) % 16 == 0) dpp_put4<uint4>(to, from);
    else if constexpr (4 * sizeof(T) % 8 == 0) dpp_put4<uint2>(to, from);
    else dpp_put4<unsigned>(to, from);
}
/* stores and loads that bypass L1, for values other blocks publish */
template <typename T> __device__ __forceinline__ void dpp_store_cg(dpp_slot<T> *p, T v)
{
    dpp_slot<T> u;
    u.v = v;
#pragma unroll
    for (int i = 0; i < (int)(sizeof(u.w) / 4); i++) __stcg(&p->w[i], u.w[i]);
}
template <typename T> __device__ __forceinline__ T dpp_load_cg(const dpp_slot<T> *p)
{
    dpp_slot<T> u;
#pragma unroll
    for (int i = 0; i < (int)(sizeof(u.w) / 4); i++) u.w[i] = __ldcg(&p->w[i]);
    return u.v;
}
/* lane 0 gets x[0] op x[1] op ... op x[31] */
template <typename T, T (*OP)(T, T)> __device__ __forceinline__ T dpp_warp_reduce(T x)
{
    const int lane = threadIdx.x & 31;
#pragma unroll
    for (int d = 1; d < 32; d *= 2) {
        T y = dpp_shfl_down(x, d);
        if (lane + d < 32) x = OP(x, y);
    }
    return x;
}
/* thread 0 gets the block's values combined in thread order */
template <typename T, T (*OP)(T, T)> __device__ T dpp_block_reduce(T x, T *warp_sh, T neutral)
{
    const int lane = threadIdx.x & 31, warp = threadIdx.x >> 5;
    x = dpp_warp_reduce<T, OP>(x);
    if (lane == 0) warp_sh[warp] = x;
    __syncthreads();
    if (warp == 0) x = dpp_warp_reduce<T, OP>(lane < DPP_WARPS ? warp_sh[lane] : neutral);
    __syncthreads();
    return x;
}
template <typename T, T (*OP)(T, T)> __device__ __forceinline__ T dpp_warp_scan(T x)
{
    const int lane = threadIdx.x & 31;
#pragma unroll
    for (int d = 1; d < 32; d *= 2) {
        T y = dpp_shfl_up(x, d);
        if (lane >= d) x = OP(y, x);
    }
    return x;
}
/* each thread gets the combination of the threads before it; *total the block's */
template <typename T, T (*OP)(T, T)> __device__ T dpp_block_exclusive_scan(T x, T neutral, T *warp_sh, T *total)
{
    const int lane = threadIdx.x & 31, warp = threadIdx.x >> 5;
    T inc = dpp_warp_scan<T, OP>(x);
    T exc = dpp_shfl_up(inc, 1);
    if (lane == 0) exc = neutral;
    if (lane == 31) warp_sh[warp] = inc;
    __syncthreads();
    if (warp == 0) {
        T w = dpp_warp_scan<T, OP>(lane < DPP_WARPS ? warp_sh[lane] : neutral);
        T before = dpp_shfl_up(w, 1);
        if (lane == 0) before = neutral;
        if (lane < DPP_WARPS) warp_sh[lane] = before;
        if (lane == DPP_WARPS - 1) warp_sh[DPP_WARPS] = w;
    }
    __syncthreads();
    T r = OP(warp_sh[warp], exc);
    *total = warp_sh[DPP_WARPS];
    __syncthreads();
    return r;
}
/* the block combines n published partials in order */
template <typename T, T (*OP)(T, T)> __device__ T dpp_combine(const dpp_slot<T> *part, unsigned n, T neutral, T *warp_sh)
{
    const unsigned per = (n + DPP_THREADS - 1) / DPP_THREADS;
    const unsigned lo = threadIdx.x * per, hi = lo + per < n ? lo + per : n;
    T x = neutral;
    for (unsigned i = lo; i < hi; i++) x = OP(x, dpp_load_cg(&part[i]));
    return dpp_block_reduce<T, OP>(x, warp_sh, neutral);
}
/* hardware trilinear filtering, texel centres at integer coordinates and
 * the same border rule as dpp_sample: outside [-0.5, n - 0.5] it is 0,
 * inside the clamp address mode repeats the outer texels */
__device__ __forceinline__ float dpp_tex_sample(unsigned long long tex, int64_t nz, int64_t ny, int64_t nx,
                                                dpp_f32x3 p, float scale)
{
    const int64_t n[3] = {nx, ny, nz};
#pragma unroll
    for (int a = 0; a < 3; a++)
        if (n[a] == 0 || !(p.v[a] >= -0.5f && (double)p.v[a] <= (double)n[a] - 0.5)) return 0.0f;
    return scale * tex3D<float>(tex, p.v[0] + 0.5f, p.v[1] + 0.5f, p.v[2] + 0.5f);
}
/* a look-back's wait for a tile's state: a spin, or with DPP_BACKOFF_NS a
 * sleep, which leaves L2 to other blocks' loads and stores (for tuning) */
__device__ __forceinline__ void dpp_backoff()
{
    if (DPP_BACKOFF_NS > 0) __nanosleep(DPP_BACKOFF_NS);
}
/* a look-back window's values (lane l: tile p - l; neutral past the nearest
 * inclusive prefix) combined in tile order, on every lane */
template <typename T, T (*OP)(T, T)> __device__ __forceinline__ T dpp_window(T v)
{
    /* tiles in ascending order are lanes in descending order */
    const T w = dpp_warp_reduce<T, OP>(dpp_shfl(v, 31 - (int)(threadIdx.x & 31)));
    return dpp_shfl(w, 0);
}
/* decoupled look-back, by the first warp of a tile: publishes the tile's
 * aggregate, then looks at the 32 tiles before it at once: where one has
 * its inclusive prefix, the nearest such and the aggregates after it are
 * combined in tile order and the walk ends; else all 32 aggregates are, and
 * the window moves back.  Publishes the tile's inclusive prefix and returns
 * the exclusive one.  A flag is the launch's epoch times 4 plus 1 for an
 * aggregate, 2 for an inclusive prefix; a flag of another epoch (an earlier
 * launch's, or 0) is nothing yet, so the state needs no clearing between
 * launches.  The values are in agg and inc, published before their flag. */
template <typename T, T (*OP)(T, T)>
__device__ T dpp_look_back_split(dpp_slot<T> *agg, dpp_slot<T> *inc, unsigned *flags, unsigned epoch, long long tile,
                                T aggregate, T neutral)
{
    const int lane = threadIdx.x & 31;
    if (tile == 0) {
        if (lane == 0) {
            dpp_store_cg(&inc[0], aggregate);
            __threadfence();
            atomicExch(&flags[0], epoch << 2 | 2u);
        }
        return neutral;
    }
    if (lane == 0) {
        dpp_store_cg(&agg[tile], aggregate);
        __threadfence();
        atomicExch(&flags[tile], epoch << 2 | 1u);
    }
    dpp_backoff(); /* the tiles before have a moment to publish */
    T prefix = neutral;
    for (long long p = tile - 1;; p -= 32) {
        const long long q = p - lane; /* lane l looks at tile p - l */
        unsigned f = 2;
        if (q >= 0)
            while (((f = *(volatile unsigned *)&flags[q]) >> 2) != epoch)
                dpp_backoff();
        f &= 3u;
        __syncwarp();
        __threadfence();
        const unsigned have = __ballot_sync(0xffffffffu, f == 2);
        const int first = have ? __ffs(have) - 1 : 32; /* the nearest tile with its prefix */
        T v = neutral;
        if (q >= 0 && lane <= first)
            v = f == 2 ? dpp_load_cg(&inc[q]) : dpp_load_cg(&agg[q]);
        prefix = OP(dpp_window<T, OP>(v), prefix);
        if (have)
            break;
    }
    if (lane == 0) {
        dpp_store_cg(&inc[tile], OP(prefix, aggregate));
        __threadfence();
        atomicExch(&flags[tile], epoch << 2 | 2u);
    }
    return prefix;
}
/* The same walk for a value of at most 4 bytes: a tile's state is one
 * 8-byte word, its flag (with the epoch) in the high half and the value's bits in the low,
 * published and read in one access (no fence between value and flag, one
 * trip to L2 a step, as CUB's tile state for primitive types). */
template <typename T> __device__ __forceinline__ unsigned long long dpp_pack(unsigned flag, T v)
{
    unsigned bits = 0;
    memcpy(&bits, &v, sizeof(T));
    return (unsigned long long)flag << 32 | bits;
}
template <typename T> __device__ __forceinline__ T dpp_unpack(unsigned long long w)
{
    const unsigned bits = (unsigned)w;
    T v;
    memcpy(&v, &bits, sizeof(T));
    return v;
}
template <typename T, T (*OP)(T, T)>
__device__ T dpp_look_back_packed(unsigned long long *state, unsigned epoch, long long tile, T aggregate, T neutral)
{
    const int lane = threadIdx.x & 31;
    if (tile == 0) {
        if (lane == 0)
            atomicExch(&state[0], dpp_pack(epoch << 2 | 2u, aggregate));
        return neutral;
    }
    if (lane == 0)
        atomicExch(&state[tile], dpp_pack(epoch << 2 | 1u, aggregate));
    dpp_backoff(); /* the tiles before have a moment to publish */
    T prefix = neutral;
    for (long long p = tile - 1;; p -= 32) {
        const long long q = p - lane; /* lane l looks at tile p - l */
        unsigned long long w = (unsigned long long)(epoch << 2 | 2u) << 32;
        if (q >= 0)
            while (((w = *(volatile unsigned long long *)&state[q]) >> 34) != epoch)
                dpp_backoff();
        const unsigned f = (unsigned)(w >> 32) & 3u;
        const unsigned have = __ballot_sync(0xffffffffu, f == 2);
        const int first = have ? __ffs(have) - 1 : 32; /* the nearest tile with its prefix */
        const T v = q >= 0 && lane <= first ? dpp_unpack<T>(w) : neutral;
        prefix = OP(dpp_window<T, OP>(v), prefix);
        if (have)
            break;
    }
    if (lane == 0)
        atomicExch(&state[tile], dpp_pack(epoch << 2 | 2u, OP(prefix, aggregate)));
    return prefix;
}
/* two words a tile: the packed states, or the split flags */
template <typename T, T (*OP)(T, T)>
__device__ T dpp_look_back(dpp_slot<T> *agg, dpp_slot<T> *inc, unsigned *flags, unsigned epoch, long long tile,
                          T aggregate, T neutral)
{
    if constexpr (sizeof(T) <= 4)
        return dpp_look_back_packed<T, OP>((unsigned long long *)flags, epoch, tile, aggregate, neutral);
    else
        return dpp_look_back_split<T, OP>(agg, inc, flags, epoch, tile, aggregate, neutral);
}


/* ---- the toolbox: atomic updates (reduce_by_index), the radix sort ---- */

/* *p = OP(*p, v) atomically, by a compare-and-swap loop on the word that
 * holds it (the aligned 4-byte word for 1 and 2 bytes); in shared or
 * global memory. */
template <typename T, T (*OP)(T, T)> __device__ __forceinline__ void dpp_atomic_combine(T *p, T v)
{
    static_assert(sizeof(T) == 1 || sizeof(T) == 2 || sizeof(T) == 4 || sizeof(T) == 8, "an atomic element");
    if constexpr (sizeof(T) == 8) {
        unsigned long long *w = (unsigned long long *)p, old = *(volatile unsigned long long *)w, seen;
        do {
            seen = old;
            T o;
            memcpy(&o, &seen, 8);
            const T n = OP(o, v);
            unsigned long long bits;
            memcpy(&bits, &n, 8);
            old = atomicCAS(w, seen, bits);
        } while (old != seen);
    } else if constexpr (sizeof(T) == 4) {
        unsigned *w = (unsigned *)p, old = *(volatile unsigned *)w, seen;
        do {
            seen = old;
            T o;
            memcpy(&o, &seen, 4);
            const T n = OP(o, v);
            unsigned bits;
            memcpy(&bits, &n, 4);
            old = atomicCAS(w, seen, bits);
        } while (old != seen);
    } else {
        unsigned *w = (unsigned *)((size_t)p & ~(size_t)3);
        const int shift = (int)((size_t)p & 3) * 8;
        const unsigned mask = (sizeof(T) == 1 ? 0xffu : 0xffffu) << shift;
        unsigned old = *(volatile unsigned *)w, seen;
        do {
            seen = old;
            const unsigned bits = (seen & mask) >> shift;
            T o;
            memcpy(&o, &bits, sizeof(T));
            const T n = OP(o, v);
            unsigned nbits = 0;
            memcpy(&nbits, &n, sizeof(T));
            old = atomicCAS(w, seen, (seen & ~mask) | (nbits << shift & mask));
        } while (old != seen);
    }
}

DPP_FN long long dpp_add_i64(long long a, long long b) { return a + b; }

/* A sort key's bits as an unsigned integer in the language's order (as
 * runtime/sort.c maps them): integers by value, false before true, floats
 * in IEEE total order with -0 before +0 and every NaN after every number,
 * NaNs equal among themselves. */
DPP_FN unsigned dpp_key_bool(const void *p) { return *(const unsigned char *)p != 0; }
DPP_FN unsigned dpp_key_u8(const void *p) { return *(const unsigned char *)p; }
DPP_FN unsigned dpp_key_u16(const void *p)
{
    unsigned short v;
    memcpy(&v, p, 2);
    return v;
}
DPP_FN unsigned dpp_key_i32(const void *p)
{
    unsigned v;
    memcpy(&v, p, 4);
    return v ^ 0x80000000u;
}
DPP_FN unsigned long long dpp_key_i64(const void *p)
{
    unsigned long long v;
    memcpy(&v, p, 8);
    return v ^ 0x8000000000000000ull;
}
DPP_FN unsigned dpp_key_f16(const void *p)
{
    unsigned short v;
    memcpy(&v, p, 2);
    if ((v & 0x7fffu) > 0x7c00u)
        return 0xffffu;
    return v & 0x8000u ? (unsigned short)~v : (unsigned)(v | 0x8000u);
}
DPP_FN unsigned dpp_key_f32(const void *p)
{
    unsigned v;
    memcpy(&v, p, 4);
    if ((v & 0x7fffffffu) > 0x7f800000u)
        return 0xffffffffu;
    return v & 0x80000000u ? ~v : v | 0x80000000u;
}
DPP_FN unsigned long long dpp_key_f64(const void *p)
{
    unsigned long long v;
    memcpy(&v, p, 8);
    if ((v & 0x7fffffffffffffffull) > 0x7ff0000000000000ull)
        return ~0ull;
    return v & 0x8000000000000000ull ? ~v : v | 0x8000000000000000ull;
}

/* Every pass's digit counted at once: hist[pass * 256 + digit]. */
#define DPP_SORT_THREADS 256
template <typename T, typename K, K (*KEY)(const void *), int PASSES>
__device__ void dpp_sort_hist(const T *in, long long n, unsigned long long *hist)
{
    __shared__ unsigned h[PASSES * 256];
    for (int j = threadIdx.x; j < PASSES * 256; j += DPP_SORT_THREADS)
        h[j] = 0;
    __syncthreads();
    const long long stride = (long long)gridDim.x * DPP_SORT_THREADS;
    for (long long i = (long long)blockIdx.x * DPP_SORT_THREADS + threadIdx.x; i < n; i += stride) {
        const K k = KEY(&in[i]);
#pragma unroll
        for (int p = 0; p < PASSES; p++)
            atomicAdd(&h[p * 256 + (unsigned)(k >> (8 * p) & 255u)], 1u);
    }
    __syncthreads();
    for (int j = threadIdx.x; j < PASSES * 256; j += DPP_SORT_THREADS)
        if (h[j])
            atomicAdd(&hist[j], (unsigned long long)h[j]);
}

/* One pass of the LSD radix sort: the elements of in moved to out, stably
 * by their digit at shift, start[digit] being where the digit's elements
 * begin.  One block a tile (tickets in order), one thread a digit.  Each
 * warp ranks its part of the tile (contiguous, its lanes striped over it)
 * in order by matching digits across lanes; the warps' counts give each
 * element its place among the tile's elements of its digit.  The tile's
 * count of each digit is published in tile_state[tile * 256 + digit]
 * (flag bits: 1 its own count, 2 with every tile's before it) and each
 * digit's thread looks back over the tiles before for theirs (decoupled
 * look-back, as the onesweep sort of Adinets and Merrill 2022).  The tile
 * is then put in digit order in shared memory and written out, each
 * digit's run to its place. */
template <typename T, typename K, K (*KEY)(const void *), int ITEMS, typename W>
__device__ void dpp_sort_pass(const T *in, T *out, long long n, int shift, const unsigned long long *start,
                              W *tile_state, unsigned *ticket)
{
    constexpr int THREADS = DPP_SORT_THREADS, WARPS = THREADS / 32, TILE = THREADS * ITEMS;
    constexpr W OWN = (W)1 << (sizeof(W) * 8 - 2), ALL = (W)2 << (sizeof(W) * 8 - 2), VALUE = OWN - 1;
    __shared__ unsigned counts[WARPS][256];
    __shared__ unsigned tile_start[256];
    __shared__ long long place[256];
    __shared__ unsigned warp_sum[WARPS];
    __shared__ unsigned tile_sh;
    __shared__ T stage[TILE];
    const int warp = threadIdx.x >> 5, lane = threadIdx.x & 31;
    if (threadIdx.x == 0) {
        tile_sh = atomicAdd(ticket, 1u);
        if (tile_sh == gridDim.x - 1)
            *ticket = 0; /* the last tile handed out: ready for the next launch */
    }
    for (int j = threadIdx.x; j < WARPS * 256; j += THREADS)
        (&counts[0][0])[j] = 0;
    __syncthreads();
    const long long tile = tile_sh, first = tile * TILE;
    T x[ITEMS];
    unsigned d[ITEMS], r[ITEMS];
#pragma unroll
    for (int i = 0; i < ITEMS; i++) {
        const long long at = first + warp * 32 * ITEMS + i * 32 + lane;
        d[i] = 256u + lane; /* past the end: a digit of its own, counted nowhere */
        if (at < n) {
            x[i] = in[at];
            d[i] = (unsigned)(KEY(&x[i]) >> shift & 255u);
        }
    }
#pragma unroll
    for (int i = 0; i < ITEMS; i++) {
        const unsigned peers = __match_any_sync(0xffffffffu, d[i]);
        const int leader = __ffs(peers) - 1;
        unsigned before = 0;
        if (lane == leader && d[i] < 256u) {
            before = counts[warp][d[i]];
            counts[warp][d[i]] = before + __popc(peers);
        }
        before = __shfl_sync(0xffffffffu, before, leader);
        r[i] = before + __popc(peers & ((1u << lane) - 1u));
        __syncwarp();
    }
    __syncthreads();
    /* thread dg: digit dg's count in the tile, the warps' starts within it */
    const int dg = threadIdx.x;
    unsigned total = 0;
    for (int w = 0; w < WARPS; w++) {
        const unsigned c = counts[w][dg];
        counts[w][dg] = total;
        total += c;
    }
    W *mine = tile_state + tile * 256 + dg;
    long long prefix = 0;
    if (tile == 0) {
        *(volatile W *)mine = ALL | (W)total;
    } else {
        *(volatile W *)mine = OWN | (W)total;
        for (long long p = tile - 1;; p--) {
            W w;
            while ((w = *(volatile W *)&tile_state[p * 256 + dg]) == 0) {
            }
            prefix += (long long)(w & VALUE);
            if (w & ALL)
                break;
        }
        *(volatile W *)mine = ALL | (W)(prefix + total);
    }
    /* the digits' starts within the tile: an exclusive scan over digits */
    unsigned v = total;
#pragma unroll
    for (int o = 1; o < 32; o <<= 1) {
        const unsigned y = __shfl_up_sync(0xffffffffu, v, o);
        if (lane >= o)
            v += y;
    }
    if (lane == 31)
        warp_sum[warp] = v;
    __syncthreads();
    unsigned before = 0;
    for (int w = 0; w < warp; w++)
        before += warp_sum[w];
    const unsigned own_start = before + v - total;
    tile_start[dg] = own_start;
    place[dg] = (long long)start[dg] + prefix - (long long)own_start;
    __syncthreads();
#pragma unroll
    for (int i = 0; i < ITEMS; i++)
        if (d[i] < 256u)
            stage[tile_start[d[i]] + counts[warp][d[i]] + r[i]] = x[i];
    __syncthreads();
    const int count = (int)(n - first < TILE ? n - first : TILE);
    for (int j = threadIdx.x; j < count; j += THREADS) {
        const T y = stage[j];
        out[place[(unsigned)(KEY(&y) >> shift & 255u)] + j] = y;
    }
}
