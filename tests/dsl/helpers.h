/* helpers.h: shared set-up for the dsl unit tests: compile a source held
 * in a string, capturing diagnostics in memory. */
#ifndef DPP_TEST_HELPERS_H
#define DPP_TEST_HELPERS_H

#include "dsl.h"

#include <stdlib.h>
#include <string.h>

typedef struct {
    Source *source;
    Arena *arena;
    TokenList tokens;
    Program *program;
    Diag diag;
    char *messages; /* everything the diagnostics printed */
    size_t messages_length;
    FILE *stream;
    bool ok;
} Compiled;

static inline Compiled *compile_text(const char *text, size_t length, bool check)
{
    Compiled *c = calloc(1, sizeof *c);
    c->source = source_from_memory("t.dpp", text, length);
    c->arena = arena_new();
    c->stream = open_memstream(&c->messages, &c->messages_length);
    diag_init(&c->diag, c->source, c->stream);
    c->tokens = lex_source(c->arena, c->source, &c->diag);
    c->program = parse_program(c->arena, c->source, &c->tokens, &c->diag);
    if (check && !c->diag.gave_up)
        check_program(c->arena, c->program, &c->diag);
    fflush(c->stream);
    c->ok = c->diag.error_count == 0;
    return c;
}

static inline Compiled *compile(const char *text) { return compile_text(text, strlen(text), true); }

static inline void compiled_free(Compiled *c)
{
    fclose(c->stream);
    free(c->messages);
    arena_free(c->arena);
    source_free(c->source);
    free(c);
}

#endif
