/* sort.c: the CPU target's sort (sort and sort_by_key): a stable
 * least-significant-digit radix sort, 8 bits a pass, over the thread pool.
 *
 * Each element is `size` bytes with its key at offset 0.  The key's bits
 * are mapped to an unsigned integer in the language's order (dsl/README:
 * integers by value, false before true, floats in IEEE total order with
 * -0 before +0 and every NaN after every number, NaNs equal among
 * themselves so that they keep their order), one digit at a time, from the
 * element as stored, so that the sorted elements are the original bytes.
 *
 * A pass counts its digit per chunk of the input (in parallel), turns the
 * counts into each chunk's start per digit (digit major, chunk minor: the
 * order of equal digits is kept, so the sort is stable), then moves each
 * chunk's elements to their places (in parallel).  A pass whose digit is
 * the same for every element is skipped.
 */
#include "runtime.h"

#include <stdlib.h>
#include <string.h>

#define SORT_MAX_CHUNKS 64
#define SORT_MIN_CHUNK 32768

/* The key in the language's order, as an unsigned integer of its width. */
static inline __attribute__((always_inline)) uint64_t ordered_key(const unsigned char *p, TypeKind kind)
{
    switch (kind) {
    case T_BOOL: return p[0] != 0;
    case T_U8: return p[0];
    case T_U16: {
        uint16_t v;
        memcpy(&v, p, 2);
        return v;
    }
    case T_I32: {
        uint32_t v;
        memcpy(&v, p, 4);
        return v ^ 0x80000000u;
    }
    case T_I64: {
        uint64_t v;
        memcpy(&v, p, 8);
        return v ^ 0x8000000000000000ull;
    }
    case T_F16: {
        uint16_t v;
        memcpy(&v, p, 2);
        if ((v & 0x7fffu) > 0x7c00u)
            return 0xffffu; /* NaN: after every number */
        return v & 0x8000u ? (uint16_t)~v : (uint16_t)(v | 0x8000u);
    }
    case T_F32: {
        uint32_t v;
        memcpy(&v, p, 4);
        if ((v & 0x7fffffffu) > 0x7f800000u)
            return 0xffffffffu;
        return v & 0x80000000u ? (uint32_t)~v : v | 0x80000000u;
    }
    case T_F64: {
        uint64_t v;
        memcpy(&v, p, 8);
        if ((v & 0x7fffffffffffffffull) > 0x7ff0000000000000ull)
            return ~0ull;
        return v & 0x8000000000000000ull ? ~v : v | 0x8000000000000000ull;
    }
    default: return 0;
    }
}

static int key_bytes(TypeKind kind)
{
    switch (kind) {
    case T_BOOL: case T_U8: return 1;
    case T_U16: case T_F16: return 2;
    case T_I32: case T_F32: return 4;
    case T_I64: case T_F64: return 8;
    default: return 0;
    }
}

typedef struct {
    const unsigned char *src;
    unsigned char *dst;
    int64_t n, grain;
    size_t size;
    TypeKind kind;
    int shift;
    int64_t (*counts)[256]; /* per chunk: its digits' counts, then their starts */
} Pass;

/* A pass's two steps, made for each key kind so that the key's mapping
 * is inlined without a switch per element: count_K counts a chunk's
 * digits, move_K moves its elements to their places (the copy with a
 * size the compiler knows, for the usual sizes). */
#define MOVE_CHUNK(KIND, SIZE)                                                                             \
    for (int64_t i = begin; i < end; i++) {                                                                \
        const unsigned char *from = P->src + (size_t)i * (SIZE);                                           \
        int64_t to = start[(ordered_key(from, KIND) >> shift) & 255]++;                                    \
        memcpy(P->dst + (size_t)to * (SIZE), from, (SIZE));                                                \
    }
#define PASS_STEPS(NAME, KIND)                                                                             \
    static void count_##NAME(void *ctx, int64_t c)                                                         \
    {                                                                                                      \
        Pass *P = ctx;                                                                                     \
        int64_t *count = P->counts[c];                                                                     \
        const int shift = P->shift;                                                                        \
        const size_t size = P->size;                                                                       \
        memset(count, 0, sizeof P->counts[c]);                                                             \
        int64_t begin = c * P->grain, end = begin + P->grain < P->n ? begin + P->grain : P->n;             \
        for (int64_t i = begin; i < end; i++)                                                              \
            count[(ordered_key(P->src + (size_t)i * size, KIND) >> shift) & 255]++;                        \
    }                                                                                                      \
    static void move_##NAME(void *ctx, int64_t c)                                                          \
    {                                                                                                      \
        Pass *P = ctx;                                                                                     \
        int64_t *start = P->counts[c];                                                                     \
        const int shift = P->shift;                                                                        \
        int64_t begin = c * P->grain, end = begin + P->grain < P->n ? begin + P->grain : P->n;             \
        switch (P->size) {                                                                                 \
        case 1: MOVE_CHUNK(KIND, 1) break;                                                                 \
        case 2: MOVE_CHUNK(KIND, 2) break;                                                                 \
        case 4: MOVE_CHUNK(KIND, 4) break;                                                                 \
        case 8: MOVE_CHUNK(KIND, 8) break;                                                                 \
        case 16: MOVE_CHUNK(KIND, 16) break;                                                               \
        default: MOVE_CHUNK(KIND, P->size) break;                                                          \
        }                                                                                                  \
    }
PASS_STEPS(bool, T_BOOL)
PASS_STEPS(u8, T_U8)
PASS_STEPS(u16, T_U16)
PASS_STEPS(i32, T_I32)
PASS_STEPS(i64, T_I64)
PASS_STEPS(f16, T_F16)
PASS_STEPS(f32, T_F32)
PASS_STEPS(f64, T_F64)

typedef void (*ChunkStep)(void *ctx, int64_t c);

static void steps_of(TypeKind kind, ChunkStep *count, ChunkStep *move)
{
    switch (kind) {
    case T_BOOL: *count = count_bool, *move = move_bool; break;
    case T_U8: *count = count_u8, *move = move_u8; break;
    case T_U16: *count = count_u16, *move = move_u16; break;
    case T_I32: *count = count_i32, *move = move_i32; break;
    case T_I64: *count = count_i64, *move = move_i64; break;
    case T_F16: *count = count_f16, *move = move_f16; break;
    case T_F32: *count = count_f32, *move = move_f32; break;
    default: *count = count_f64, *move = move_f64; break;
    }
}

/* pool_for, or (no pool) the same calls in order on this thread */
static void each_chunk(Pool *pool, int64_t count, void (*fn)(void *ctx, int64_t i), void *ctx)
{
    if (pool) {
        pool_for(pool, count, fn, ctx);
        return;
    }
    for (int64_t i = 0; i < count; i++)
        fn(ctx, i);
}

/* The radix sort of one array, over the pool or (pool NULL) on this thread;
 * tmp holds n elements. */
static bool radix_sort(Pool *pool, void *data, void *tmp, int64_t n, size_t size, TypeKind kind)
{
    int width = key_bytes(kind);
    /* a chunk a thread: each chunk moves its elements to 256 places at
     * once, and more chunks mean more places written at a time (the
     * result is the same for any chunking: the sort is stable) */
    int64_t chunks = n / SORT_MIN_CHUNK, threads = pool ? pool_size(pool) : 1;
    if (chunks > threads)
        chunks = threads;
    chunks = chunks < 1 ? 1 : chunks > SORT_MAX_CHUNKS ? SORT_MAX_CHUNKS : chunks;
    int64_t grain = (n + chunks - 1) / chunks;
    chunks = (n + grain - 1) / grain;
    int64_t(*counts)[256] = malloc(sizeof *counts * (size_t)chunks);
    if (!counts)
        return false;
    Pass P = {data, tmp, n, grain, size, kind, 0, counts};
    ChunkStep count_step, move_step;
    steps_of(kind, &count_step, &move_step);
    for (int digit = 0; digit < width; digit++) {
        P.shift = 8 * digit;
        each_chunk(pool, chunks, count_step, &P);
        int64_t total[256] = {0};
        for (int64_t c = 0; c < chunks; c++)
            for (int d = 0; d < 256; d++)
                total[d] += counts[c][d];
        bool constant = false;
        for (int d = 0; d < 256; d++)
            constant |= total[d] == n;
        if (constant)
            continue; /* every element has this digit: the order stays */
        int64_t at = 0;
        for (int d = 0; d < 256; d++)
            for (int64_t c = 0; c < chunks; c++) {
                int64_t count = counts[c][d];
                counts[c][d] = at;
                at += count;
            }
        each_chunk(pool, chunks, move_step, &P);
        const unsigned char *s = P.src;
        P.src = P.dst;
        P.dst = (unsigned char *)s;
    }
    if (P.src != data)
        memcpy(data, P.src, (size_t)n * size);
    free(counts);
    return true;
}

/* Rows this short are sorted by insertion (stable), without scratch. */
#define SORT_INSERTION_MAX 32

static void insertion_sort(unsigned char *row, int64_t n, size_t size, TypeKind kind)
{
    unsigned char held[64];
    for (int64_t i = 1; i < n; i++) {
        memcpy(held, row + (size_t)i * size, size);
        uint64_t key = ordered_key(held, kind);
        int64_t j = i;
        while (j > 0 && ordered_key(row + (size_t)(j - 1) * size, kind) > key) {
            memcpy(row + (size_t)j * size, row + (size_t)(j - 1) * size, size);
            j--;
        }
        memcpy(row + (size_t)j * size, held, size);
    }
}

bool runtime_sort(Pool *pool, void *data, int64_t n, size_t size, TypeKind kind, char *err, size_t err_size)
{
    if (n < 2 || key_bytes(kind) == 0)
        return true;
    void *tmp = malloc((size_t)n * size);
    if (!tmp || !radix_sort(pool, data, tmp, n, size, kind)) {
        free(tmp);
        snprintf(err, err_size, "out of memory for a sort of %lld elements (%lld bytes of scratch)", (long long)n,
                 (long long)(n * (int64_t)size));
        return false;
    }
    free(tmp);
    return true;
}

typedef struct {
    unsigned char *data;
    int64_t rows, len, per_task;
    size_t size;
    TypeKind kind;
    bool failed;
} Rows;

static void sort_rows_task(void *ctx, int64_t t)
{
    Rows *R = ctx;
    int64_t first = t * R->per_task, last = first + R->per_task < R->rows ? first + R->per_task : R->rows;
    void *tmp = R->len > SORT_INSERTION_MAX ? malloc((size_t)R->len * R->size) : NULL;
    if (R->len > SORT_INSERTION_MAX && !tmp) {
        R->failed = true; /* every task writes true or nothing */
        return;
    }
    for (int64_t r = first; r < last; r++) {
        unsigned char *row = R->data + (size_t)(r * R->len) * R->size;
        if (R->len <= SORT_INSERTION_MAX)
            insertion_sort(row, R->len, R->size, R->kind);
        else if (!radix_sort(NULL, row, tmp, R->len, R->size, R->kind))
            R->failed = true;
    }
    free(tmp);
}

bool runtime_sort_rows(Pool *pool, void *data, int64_t rows, int64_t len, size_t size, TypeKind kind, char *err,
                       size_t err_size)
{
    if (rows <= 0 || len < 2 || key_bytes(kind) == 0)
        return true;
    if (rows == 1)
        return runtime_sort(pool, data, len, size, kind, err, err_size);
    /* about 64K elements a task */
    int64_t per_task = len >= 65536 ? 1 : 65536 / len;
    Rows R = {data, rows, len, per_task, size, kind, false};
    pool_for(pool, (rows + per_task - 1) / per_task, sort_rows_task, &R);
    if (R.failed)
        snprintf(err, err_size, "out of memory for a sort of rows of %lld elements", (long long)len);
    return !R.failed;
}
