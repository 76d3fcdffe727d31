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

