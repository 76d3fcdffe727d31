/* lexer.re: the dpp lexer, generated into C by re2c at build time.
 *
 * The source ends with a NUL sentinel (source.c guarantees it), so the
 * generated matcher needs no bounds checks: every character class excludes
 * NUL, and the NUL rule decides whether it is the end of input or a stray
 * NUL byte.  Block comments and strings are scanned by hand so that an
 * unterminated one is reported where it starts.  Every byte the language
 * does not use falls to the default rule and becomes one error per run of
 * bad bytes, so binary input gives few messages, not thousands.
 */
#include "dsl.h"

#include <stdlib.h>
#include <string.h>

static const char *const token_names[TOK_COUNT] = {
#define X(name, text) text,
    TOKEN_LIST(X)
#undef X
};

const char *lex_token_name(TokenKind kind)
{
    return kind < TOK_COUNT ? token_names[kind] : "?";
}

typedef struct {
    Token *items;
    int32_t count, capacity;
} TokenBuffer;

static void push(TokenBuffer *buf, TokenKind kind, int32_t begin, int32_t end)
{
    if (buf->count == buf->capacity) {
        int32_t capacity = buf->capacity ? buf->capacity * 2 : 256;
        Token *bigger = realloc(buf->items, sizeof(Token) * (size_t)capacity);
        if (!bigger)
            abort();
        buf->items = bigger;
        buf->capacity = capacity;
    }
    buf->items[buf->count++] = (Token){kind, {begin, end}};
}

static TokenKind keyword(const char *s, size_t n)
{
    static const struct { const char *word; TokenKind kind; } words[] = {
        {"fn", TOK_FN}, {"op", TOK_OP}, {"entry", TOK_ENTRY}, {"type", TOK_TYPE},
        {"const", TOK_CONST}, {"let", TOK_LET}, {"if", TOK_IF}, {"then", TOK_THEN},
        {"else", TOK_ELSE}, {"loop", TOK_LOOP}, {"for", TOK_FOR}, {"do", TOK_DO},
        {"neutral", TOK_NEUTRAL}, {"absorbing", TOK_ABSORBING}, {"within", TOK_WITHIN},
        {"true", TOK_TRUE}, {"false", TOK_FALSE}, {"_", TOK_UNDERSCORE},
    };
    for (size_t i = 0; i < sizeof words / sizeof words[0]; i++)
        if (strlen(words[i].word) == n && memcmp(words[i].word, s, n) == 0)
            return words[i].kind;
    return TOK_IDENT;
}

TokenList lex_source(Arena *arena, const Source *source, Diag *diag)
{
    const char *text = source->text;
    const char *limit = text + source->length;
    const char *cursor = text, *marker = text, *start;
    bool in_bad_run = false; /* coalesce runs of invalid bytes */
    TokenBuffer buf = {0};

#define OFFSET(p) ((int32_t)((p) - text))
#define EMIT(kind) do { push(&buf, (kind), OFFSET(start), OFFSET(cursor)); in_bad_run = false; goto next; } while (0)

next:
    start = cursor;
    /*!re2c
        re2c:define:YYCTYPE = "unsigned char";
        re2c:define:YYCURSOR = cursor;
        re2c:define:YYMARKER = marker;
        re2c:yyfill:enable = 0;
        re2c:flags:tags = 0;

        digit = [0-9];
        hex = [0-9a-fA-F];
        ident = [a-zA-Z_][a-zA-Z0-9_]*;
        int_suffix = "i32" | "i64" | "u8" | "u16";
        float_suffix = "f16" | "f32" | "f64";
        exponent = [eE] [+-]? digit+;

        "\x00" {
            if (start == limit)
                goto done;
            diag_error(diag, D_LEXICAL, (Range){OFFSET(start), OFFSET(cursor)},
                       "NUL byte in source text");
            push(&buf, TOK_ERROR, OFFSET(start), OFFSET(cursor));
            goto next;
        }
        [ \t\r\n]+ { in_bad_run = false; goto next; }
        "//" [^\n\x00]* { in_bad_run = false; goto next; }
        "/*" {
            const char *p = cursor;
            while (p + 1 < limit && !(p[0] == '*' && p[1] == '/'))
                p++;
            if (p + 1 >= limit) {
                diag_error(diag, D_LEXICAL, (Range){OFFSET(start), OFFSET(start) + 2},
                           "unterminated block comment");
                cursor = limit;
                goto next;
            }
            cursor = p + 2;
            in_bad_run = false;
            goto next;
        }
        ["] {
            const char *p = cursor;
            while (p < limit && *p != '"' && *p != '\n')
                p += (*p == '\\' && p + 1 < limit) ? 2 : 1;
            if (p >= limit || *p != '"') {
                diag_error(diag, D_LEXICAL, (Range){OFFSET(start), OFFSET(start) + 1},
                           "unterminated string literal");
                push(&buf, TOK_ERROR, OFFSET(start), OFFSET(p));
                cursor = p;
                goto next;
            }
            cursor = p + 1;
            EMIT(TOK_STRING);
        }

        digit+ int_suffix? { EMIT(TOK_INT); }
        "0x" hex+ int_suffix? { EMIT(TOK_INT); }
        digit+ "." digit+ exponent? float_suffix? { EMIT(TOK_FLOAT); }
        digit+ exponent float_suffix? { EMIT(TOK_FLOAT); }
        digit+ float_suffix { EMIT(TOK_FLOAT); }
        ident { EMIT(keyword(start, (size_t)(cursor - start))); }

        "(" { EMIT(TOK_LPAREN); }   ")" { EMIT(TOK_RPAREN); }
        "[" { EMIT(TOK_LBRACKET); } "]" { EMIT(TOK_RBRACKET); }
        "{" { EMIT(TOK_LBRACE); }   "}" { EMIT(TOK_RBRACE); }
        "," { EMIT(TOK_COMMA); }    ":" { EMIT(TOK_COLON); }
        ";" { EMIT(TOK_SEMI); }     "." { EMIT(TOK_DOT); }
        "->" { EMIT(TOK_ARROW); }   "=" { EMIT(TOK_ASSIGN); }
        "+" { EMIT(TOK_PLUS); }     "-" { EMIT(TOK_MINUS); }
        "*" { EMIT(TOK_STAR); }     "/" { EMIT(TOK_SLASH); }
        "%" { EMIT(TOK_PERCENT); }  "==" { EMIT(TOK_EQ); }
        "!=" { EMIT(TOK_NE); }      "<" { EMIT(TOK_LT); }
        "<=" { EMIT(TOK_LE); }      ">" { EMIT(TOK_GT); }
        ">=" { EMIT(TOK_GE); }      "&&" { EMIT(TOK_ANDAND); }
        "||" { EMIT(TOK_OROR); }    "!" { EMIT(TOK_NOT); }
        "&" { EMIT(TOK_AMP); }      "|" { EMIT(TOK_PIPE); }
        "^" { EMIT(TOK_CARET); }    "~" { EMIT(TOK_TILDE); }
        "<<" { EMIT(TOK_SHL); }     ">>" { EMIT(TOK_SHR); }

        * {
            if (!in_bad_run) {
                unsigned char c = (unsigned char)*start;
                if (c >= 32 && c < 127)
                    diag_error(diag, D_LEXICAL, (Range){OFFSET(start), OFFSET(cursor)},
                               "unexpected character '%c'", c);
                else
                    diag_error(diag, D_LEXICAL, (Range){OFFSET(start), OFFSET(cursor)},
                               "unexpected byte 0x%02x (dpp source is ASCII outside comments)", c);
                push(&buf, TOK_ERROR, OFFSET(start), OFFSET(cursor));
            }
            in_bad_run = true;
            goto next;
        }
    */

done:
    push(&buf, TOK_EOF, OFFSET(limit), OFFSET(limit));
    TokenList list;
    list.count = buf.count;
    list.tokens = arena_alloc(arena, sizeof(Token) * (size_t)buf.count);
    memcpy(list.tokens, buf.items, sizeof(Token) * (size_t)buf.count);
    free(buf.items);
    return list;
#undef EMIT
#undef OFFSET
}
