/* arena.c: the compilation arena.
 *
 * Every AST node, type and string of one compilation is allocated here and
 * freed at once by arena_free, so that a compiler living inside a
 * long-running host leaks nothing and the passes need no ownership rules.
 */
#include "dsl.h"

#include <stdlib.h>
#include <string.h>

typedef struct Chunk {
    struct Chunk *next;
    size_t used, capacity;
    max_align_t data[];
} Chunk;

struct Arena {
    Chunk *chunks;
};

static _Thread_local jmp_buf *oom_target;

jmp_buf *dsl_oom_swap(jmp_buf *target)
{
    jmp_buf *before = oom_target;
    oom_target = target;
    return before;
}

_Noreturn void dsl_out_of_memory(void)
{
    if (oom_target)
        longjmp(*oom_target, 1);
    fputs("dppc: fatal: out of memory\n", stderr);
    abort();
}

#ifdef DPP_TEST_HOOKS
/* chunks to allocate before one fails; -1: none fails */
static long chunks_before_failure = -1;

void dsl_test_fail_chunk_after(long n);
void dsl_test_fail_chunk_after(long n) { __atomic_store_n(&chunks_before_failure, n, __ATOMIC_SEQ_CST); }

static bool chunk_fails(void)
{
    long n = __atomic_load_n(&chunks_before_failure, __ATOMIC_SEQ_CST);
    while (n >= 0) {
        if (n == 0)
            return true;
        if (__atomic_compare_exchange_n(&chunks_before_failure, &n, n - 1, false, __ATOMIC_SEQ_CST, __ATOMIC_SEQ_CST))
            return false;
    }
    return false;
}
#endif

Arena *arena_new(void)
{
    Arena *arena = calloc(1, sizeof *arena);
    if (!arena)
        dsl_out_of_memory();
    return arena;
}

void arena_free(Arena *arena)
{
    if (!arena)
        return;
    for (Chunk *c = arena->chunks, *next; c; c = next) {
        next = c->next;
        free(c);
    }
    free(arena);
}

void *arena_alloc(Arena *arena, size_t size)
{
    size = (size + sizeof(max_align_t) - 1) & ~(sizeof(max_align_t) - 1);
    Chunk *c = arena->chunks;
    if (!c || c->capacity - c->used < size) {
#ifdef DPP_TEST_HOOKS
        /* while a failure is armed, small chunks: many places for one to fail */
        const size_t least = __atomic_load_n(&chunks_before_failure, __ATOMIC_SEQ_CST) >= 0 ? 1024 : 65536;
#else
        const size_t least = 65536;
#endif
        size_t capacity = size > least ? size : least;
#ifdef DPP_TEST_HOOKS
        c = chunk_fails() ? NULL : malloc(sizeof *c + capacity);
#else
        c = malloc(sizeof *c + capacity);
#endif
        if (!c)
            dsl_out_of_memory(); /* the compiler's own memory: nothing sensible to return */
        c->used = 0;
        c->capacity = capacity;
        c->next = arena->chunks;
        arena->chunks = c;
    }
    void *p = (char *)c->data + c->used;
    c->used += size;
    memset(p, 0, size);
    return p;
}

char *arena_strndup(Arena *arena, const char *s, size_t n)
{
    char *p = arena_alloc(arena, n + 1);
    memcpy(p, s, n);
    p[n] = 0;
    return p;
}
