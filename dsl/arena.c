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

Arena *arena_new(void)
{
    Arena *arena = calloc(1, sizeof *arena);
    if (!arena) {
        fputs("dppc: fatal: out of memory\n", stderr);
        abort();
    }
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
        size_t capacity = size > 65536 ? size : 65536;
        c = malloc(sizeof *c + capacity);
        if (!c) {
            /* The compiler's own memory: nothing sensible to return. */
            fputs("dppc: fatal: out of memory\n", stderr);
            abort();
        }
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
