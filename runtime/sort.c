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
static inline uint64_t ordered_key(const unsigned char *p, TypeKind kind)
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

static void count_chunk(void *ctx, int64_t c)
{
    Pass *P = ctx;
    int64_t *count = P->counts[c];
    memset(count, 0, sizeof P->counts[c]);
    int64_t begin = c * P->grain, end = begin + P->grain < P->n ? begin + P->grain : P->n;
    for (int64_t i = begin; i < end; i++)
        count[(ordered_key(P->src + (size_t)i * P->size, P->kind) >> P->shift) & 255]++;
}

/* the element copy with a size the compiler knows, for the usual sizes */
#define MOVE_CHUNK(SIZE)                                                                                   \
    for (int64_t i = begin; i < end; i++) {                                                                \
        const unsigned char *from = P->src + (size_t)i * (SIZE);                                           \
        int64_t to = start[(ordered_key(from, P->kind) >> P->shift) & 255]++;                              \
        memcpy(P->dst + (size_t)to * (SIZE), from, (SIZE));                                                \
    }

static void move_chunk(void *ctx, int64_t c)
{
    Pass *P = ctx;
    int64_t *start = P->counts[c];
    int64_t begin = c * P->grain, end = begin + P->grain < P->n ? begin + P->grain : P->n;
    switch (P->size) {
    case 1: MOVE_CHUNK(1) break;
    case 2: MOVE_CHUNK(2) break;
    case 4: MOVE_CHUNK(4) break;
    case 8: MOVE_CHUNK(8) break;
    case 16: MOVE_CHUNK(16) break;
    default: MOVE_CHUNK(P->size) break;
    }
}

bool runtime_sort(Pool *pool, void *data, int64_t n, size_t size, TypeKind kind, char *err, size_t err_size)
{
    int width = key_bytes(kind);
    if (n < 2 || width == 0)
        return true;
    int64_t chunks = n / SORT_MIN_CHUNK;
    chunks = chunks < 1 ? 1 : chunks > SORT_MAX_CHUNKS ? SORT_MAX_CHUNKS : chunks;
    int64_t grain = (n + chunks - 1) / chunks;
    chunks = (n + grain - 1) / grain;
    unsigned char *tmp = malloc((size_t)n * size);
    int64_t(*counts)[256] = malloc(sizeof *counts * (size_t)chunks);
    if (!tmp || !counts) {
        free(tmp);
        free(counts);
        snprintf(err, err_size, "out of memory for a sort of %lld elements (%lld bytes of scratch)", (long long)n,
                 (long long)(n * (int64_t)size));
        return false;
    }
    Pass P = {data, tmp, n, grain, size, kind, 0, counts};
    for (int digit = 0; digit < width; digit++) {
        P.shift = 8 * digit;
        pool_for(pool, chunks, count_chunk, &P);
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
        pool_for(pool, chunks, move_chunk, &P);
        const unsigned char *s = P.src;
        P.src = P.dst;
        P.dst = (unsigned char *)s;
    }
    if (P.src != data)
        memcpy(data, P.src, (size_t)n * size);
    free(tmp);
    free(counts);
    return true;
}
