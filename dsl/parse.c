/* parse.c: recursive-descent parser from tokens to the AST.
 *
 * Declarations start with a keyword (fn, op, entry, type, const), which is
 * what error recovery relies on: after the first syntax error in a
 * declaration the parser is "panicking", reports nothing more, and skips
 * to the next top-level keyword.  A TOK_ERROR token (already reported by
 * the lexer) starts a silent panic, so one bad character is one message.
 *
 * Expressions use precedence climbing for the binary operators.  Two
 * limits keep every later recursive walk safe: bracket nesting is at most
 * DSL_MAX_NESTING, and every tree is at most DSL_MAX_DEPTH high (a long
 * chain a+b+c+... is a deep left spine); both are located D010 errors.
 */
#include "dsl.h"

#include <errno.h>
#include <stdlib.h>
#include <string.h>

typedef struct {
    Arena *arena;
    const Source *source;
    Diag *diag;
    const Token *tokens;
    int32_t count, pos;
    int nesting;
    bool panic;
} Parser;

static const Token *peek(Parser *p) { return &p->tokens[p->pos]; }
static TokenKind peek_kind(Parser *p) { return p->tokens[p->pos].kind; }
static const Token *advance(Parser *p)
{
    const Token *t = &p->tokens[p->pos];
    if (t->kind != TOK_EOF)
        p->pos++;
    return t;
}
static bool accept(Parser *p, TokenKind kind)
{
    if (peek_kind(p) != kind)
        return false;
    advance(p);
    return true;
}

static char *token_text(Parser *p, const Token *t)
{
    return arena_strndup(p->arena, p->source->text + t->range.begin,
                         (size_t)(t->range.end - t->range.begin));
}

static void syntax_error(Parser *p, const char *what)
{
    if (p->panic)
        return;
    p->panic = true;
    const Token *t = peek(p);
    if (t->kind == TOK_ERROR)
        return; /* the lexer has said what is wrong here */
    if (t->kind == TOK_EOF)
        diag_error(p->diag, D_SYNTAX, t->range, "expected %s, found end of file", what);
    else
        diag_error(p->diag, D_SYNTAX, t->range, "expected %s, found %s", what,
                   lex_token_name(t->kind));
}

static bool expect(Parser *p, TokenKind kind, const char *what)
{
    if (accept(p, kind))
        return true;
    syntax_error(p, what);
    return false;
}

static bool enter(Parser *p)
{
    if (++p->nesting <= DSL_MAX_NESTING)
        return true;
    if (!p->panic) {
        diag_error(p->diag, D_NESTING, peek(p)->range,
                   "nesting too deep (more than %d levels)", DSL_MAX_NESTING);
        p->panic = true;
    }
    return false;
}
static void leave(Parser *p) { p->nesting--; }

static Range span(Range a, Range b) { return (Range){a.begin, b.end > a.end ? b.end : a.end}; }

static Expr *new_expr(Parser *p, ExprKind kind, Range range)
{
    Expr *e = arena_alloc(p->arena, sizeof *e);
    e->kind = kind;
    e->range = range;
    e->depth = 1;
    return e;
}

/* Records the height of e from its children and enforces DSL_MAX_DEPTH. */
static Expr *finish_depth(Parser *p, Expr *e, int child_depth)
{
    e->depth = child_depth + 1;
    if (e->depth > DSL_MAX_DEPTH && !p->panic) {
        diag_error(p->diag, D_NESTING, e->range,
                   "expression nested too deep (more than %d levels)", DSL_MAX_DEPTH);
        p->panic = true;
    }
    return e;
}
static int max_depth(int a, int b) { return a > b ? a : b; }

static Expr *parse_expr(Parser *p);
static TypeExpr *parse_type(Parser *p);

/* ---- types ---- */

static TypeExpr *new_type_expr(Parser *p, TypeExprKind kind, Range range)
{
    TypeExpr *t = arena_alloc(p->arena, sizeof *t);
    t->kind = kind;
    t->range = range;
    return t;
}

static TypeExpr *parse_type_inner(Parser *p)
{
    const Token *t = peek(p);
    if (t->kind == TOK_IDENT) {
        advance(p);
        TypeExpr *te = new_type_expr(p, TE_NAME, t->range);
        te->name = token_text(p, t);
        return te;
    }
    if (t->kind == TOK_LBRACKET) {
        TypeExpr *te = new_type_expr(p, TE_ARRAY, t->range);
        while (peek_kind(p) == TOK_LBRACKET) {
            const Token *open = advance(p);
            const Token *dim = peek(p);
            if (te->rank == 3) {
                diag_error(p->diag, D_RANK, span(open->range, dim->range),
                           "arrays have rank 1 to 3; this type has more dimensions");
                p->panic = true;
                return NULL;
            }
            if (dim->kind == TOK_IDENT) {
                te->dim_names[te->rank] = token_text(p, dim);
            } else if (dim->kind == TOK_UNDERSCORE) {
                te->dim_any[te->rank] = true;
            } else if (dim->kind == TOK_INT) {
                char *text = token_text(p, dim);
                errno = 0;
                long long v = strtoll(text, NULL, 0);
                if (errno || v < 0 || v > INT32_MAX) {
                    diag_error(p->diag, D_SIZE, dim->range,
                               "array extent %s is out of range (0 to 2147483647)", text);
                    v = 0;
                }
                te->dim_values[te->rank] = v;
            } else {
                syntax_error(p, "an array extent (a name, an integer or _)");
                return NULL;
            }
            te->dim_ranges[te->rank++] = dim->range;
            advance(p);
            if (!expect(p, TOK_RBRACKET, "']'"))
                return NULL;
        }
        te->elem = parse_type(p);
        if (!te->elem)
            return NULL;
        te->range = span(te->range, te->elem->range);
        return te;
    }
    if (t->kind == TOK_LPAREN) {
        advance(p);
        TypeExpr *items[DSL_MAX_FIELDS];
        int count = 0;
        do {
            TypeExpr *item = parse_type(p);
            if (!item)
                return NULL;
            if (count == DSL_MAX_FIELDS) {
                diag_error(p->diag, D_TYPE, item->range, "tuples have at most %d fields", DSL_MAX_FIELDS);
                p->panic = true;
                return NULL;
            }
            items[count++] = item;
        } while (accept(p, TOK_COMMA));
        Range close = peek(p)->range;
        if (!expect(p, TOK_RPAREN, "')' or ','"))
            return NULL;
        if (count == 1)
            return items[0];
        TypeExpr *te = new_type_expr(p, TE_TUPLE, span(t->range, close));
        te->count = count;
        te->items = arena_alloc(p->arena, sizeof(TypeExpr *) * (size_t)count);
        memcpy(te->items, items, sizeof(TypeExpr *) * (size_t)count);
        return te;
    }
    if (t->kind == TOK_LBRACE) {
        advance(p);
        TypeExpr *items[DSL_MAX_FIELDS];
        const char *names[DSL_MAX_FIELDS];
        Range ranges[DSL_MAX_FIELDS];
        int count = 0;
        do {
            if (peek_kind(p) == TOK_RBRACE)
                break;
            const Token *name = peek(p);
            if (!expect(p, TOK_IDENT, "a field name"))
                return NULL;
            if (!expect(p, TOK_COLON, "':' after the field name"))
                return NULL;
            TypeExpr *item = parse_type(p);
            if (!item)
                return NULL;
            if (count == DSL_MAX_FIELDS) {
                diag_error(p->diag, D_TYPE, item->range, "records have at most %d fields", DSL_MAX_FIELDS);
                p->panic = true;
                return NULL;
            }
            names[count] = token_text(p, name);
            ranges[count] = name->range;
            items[count++] = item;
        } while (accept(p, TOK_COMMA));
        Range close = peek(p)->range;
        if (!expect(p, TOK_RBRACE, "'}' or ','"))
            return NULL;
        TypeExpr *te = new_type_expr(p, TE_RECORD, span(t->range, close));
        te->count = count;
        te->items = arena_alloc(p->arena, sizeof(TypeExpr *) * (size_t)(count + 1));
        te->names = arena_alloc(p->arena, sizeof(char *) * (size_t)(count + 1));
        te->name_ranges = arena_alloc(p->arena, sizeof(Range) * (size_t)(count + 1));
        memcpy(te->items, items, sizeof(TypeExpr *) * (size_t)count);
        memcpy(te->names, names, sizeof(char *) * (size_t)count);
        memcpy(te->name_ranges, ranges, sizeof(Range) * (size_t)count);
        return te;
    }
    syntax_error(p, "a type");
    return NULL;
}

static TypeExpr *parse_type(Parser *p)
{
    if (!enter(p)) {
        leave(p);
        return NULL;
    }
    TypeExpr *t = parse_type_inner(p);
    leave(p);
    return t;
}

/* ---- patterns ---- */

static Pattern *parse_pattern(Parser *p)
{
    if (!enter(p)) {
        leave(p);
        return NULL;
    }
    Pattern *pat = arena_alloc(p->arena, sizeof *pat);
    const Token *t = peek(p);
    pat->range = t->range;
    if (accept(p, TOK_IDENT)) {
        pat->kind = PAT_NAME;
        pat->name = token_text(p, t);
    } else if (accept(p, TOK_UNDERSCORE)) {
        pat->kind = PAT_WILDCARD;
    } else if (accept(p, TOK_LPAREN)) {
        Pattern *items[DSL_MAX_FIELDS];
        int count = 0;
        do {
            Pattern *item = parse_pattern(p);
            if (!item || count == DSL_MAX_FIELDS) {
                if (item)
                    syntax_error(p, "at most 64 names in a pattern");
                leave(p);
                return NULL;
            }
            items[count++] = item;
        } while (accept(p, TOK_COMMA));
        Range close = peek(p)->range;
        if (!expect(p, TOK_RPAREN, "')' or ','")) {
            leave(p);
            return NULL;
        }
        pat->range = span(t->range, close);
        if (count == 1) {
            leave(p);
            return items[0];
        }
        pat->kind = PAT_TUPLE;
        pat->count = count;
        pat->items = arena_alloc(p->arena, sizeof(Pattern *) * (size_t)count);
        memcpy(pat->items, items, sizeof(Pattern *) * (size_t)count);
    } else {
        syntax_error(p, "a name, '_' or a tuple pattern");
        pat = NULL;
    }
    leave(p);
    return pat;
}

/* ---- expressions ---- */

/* Comma-separated expressions up to `close`; the opening token has been
 * consumed.  Returns the count, or -1 on a syntax error. */
static int parse_list(Parser *p, TokenKind close, const char *close_text, Expr ***out, int *depth,
                      Range *end)
{
    Expr **items = NULL;
    int count = 0, capacity = 0;
    *depth = 0;
    if (peek_kind(p) != close) {
        do {
            if (peek_kind(p) == close)
                break; /* trailing comma */
            Expr *e = parse_expr(p);
            if (!e) {
                free(items);
                return -1;
            }
            if (count == capacity) {
                capacity = capacity ? capacity * 2 : 4;
                Expr **bigger = realloc(items, sizeof(Expr *) * (size_t)capacity);
                if (!bigger)
                    dsl_out_of_memory();
                items = bigger;
            }
            items[count++] = e;
            *depth = max_depth(*depth, e->depth);
        } while (accept(p, TOK_COMMA));
    }
    *end = peek(p)->range;
    if (!expect(p, close, close_text)) {
        free(items);
        return -1;
    }
    *out = arena_alloc(p->arena, sizeof(Expr *) * (size_t)(count + 1));
    if (count)
        memcpy(*out, items, sizeof(Expr *) * (size_t)count);
    free(items);
    return count;
}

static Expr *parse_lambda(Parser *p)
{
    const Token *open = advance(p); /* '|' or '||' */
    Param params[DSL_MAX_PARAMS];
    int count = 0;
    if (open->kind == TOK_PIPE) {
        while (peek_kind(p) != TOK_PIPE) {
            const Token *name = peek(p);
            if (!expect(p, TOK_IDENT, "a parameter name"))
                return NULL;
            if (count == DSL_MAX_PARAMS) {
                diag_error(p->diag, D_ARITY, name->range, "a lambda has at most %d parameters", DSL_MAX_PARAMS);
                p->panic = true;
                return NULL;
            }
            Param *param = &params[count++];
            memset(param, 0, sizeof *param);
            param->name = token_text(p, name);
            param->range = name->range;
            if (accept(p, TOK_COLON)) {
                param->type = parse_type(p);
                if (!param->type)
                    return NULL;
            }
            if (!accept(p, TOK_COMMA))
                break;
        }
        if (!expect(p, TOK_PIPE, "'|' to close the lambda's parameters"))
            return NULL;
    }
    Expr *body = parse_expr(p);
    if (!body)
        return NULL;
    Expr *e = new_expr(p, E_LAMBDA, span(open->range, body->range));
    e->as.lambda.count = count;
    e->as.lambda.params = arena_alloc(p->arena, sizeof(Param) * (size_t)(count + 1));
    memcpy(e->as.lambda.params, params, sizeof(Param) * (size_t)count);
    e->as.lambda.body = body;
    return finish_depth(p, e, body->depth);
}

static Expr *parse_block(Parser *p)
{
    const Token *open = advance(p); /* '{' */
    Pattern **patterns = NULL;
    Expr **values = NULL;
    int count = 0, capacity = 0, depth = 0;
    Expr *result = NULL;
    while (peek_kind(p) == TOK_LET) {
        advance(p);
        Pattern *pat = parse_pattern(p);
        if (!pat || !expect(p, TOK_ASSIGN, "'=' in a let binding"))
            goto fail;
        Expr *value = parse_expr(p);
        if (!value || !expect(p, TOK_SEMI, "';' after a let binding"))
            goto fail;
        if (count == capacity) {
            capacity = capacity ? capacity * 2 : 4;
            Pattern **pp = realloc(patterns, sizeof(Pattern *) * (size_t)capacity);
            Expr **vv = realloc(values, sizeof(Expr *) * (size_t)capacity);
            if (!pp || !vv)
                dsl_out_of_memory();
            patterns = pp;
            values = vv;
        }
        patterns[count] = pat;
        values[count++] = value;
        depth = max_depth(depth, value->depth);
    }
    result = parse_expr(p);
    if (!result)
        goto fail;
    Range close = peek(p)->range;
    if (!expect(p, TOK_RBRACE, "'}' after the block's result expression"))
        goto fail;
    Expr *e = new_expr(p, E_BLOCK, span(open->range, close));
    e->as.block.count = count;
    e->as.block.patterns = arena_alloc(p->arena, sizeof(Pattern *) * (size_t)(count + 1));
    e->as.block.values = arena_alloc(p->arena, sizeof(Expr *) * (size_t)(count + 1));
    if (count) {
        memcpy(e->as.block.patterns, patterns, sizeof(Pattern *) * (size_t)count);
        memcpy(e->as.block.values, values, sizeof(Expr *) * (size_t)count);
    }
    e->as.block.result = result;
    free(patterns);
    free(values);
    return finish_depth(p, e, max_depth(depth, result->depth));
fail:
    free(patterns);
    free(values);
    return NULL;
}

static Expr *parse_loop(Parser *p)
{
    const Token *kw = advance(p); /* 'loop' */
    if (!expect(p, TOK_LPAREN, "'(' after 'loop'"))
        return NULL;
    Pattern *state = parse_pattern(p);
    if (!state || !expect(p, TOK_ASSIGN, "'=' giving the loop state's initial value"))
        return NULL;
    Expr *init = parse_expr(p);
    if (!init || !expect(p, TOK_RPAREN, "')' after the loop state"))
        return NULL;
    if (!expect(p, TOK_FOR, "'for' after the loop state"))
        return NULL;
    const Token *index = peek(p);
    if (!expect(p, TOK_IDENT, "the loop index name"))
        return NULL;
    if (!expect(p, TOK_LT, "'<' after the loop index"))
        return NULL;
    Expr *count = parse_expr(p);
    if (!count || !expect(p, TOK_DO, "'do' before the loop body"))
        return NULL;
    Expr *body = parse_expr(p);
    if (!body)
        return NULL;
    Expr *e = new_expr(p, E_LOOP, span(kw->range, body->range));
    e->as.loop.state = state;
    e->as.loop.init = init;
    e->as.loop.index_name = token_text(p, index);
    e->as.loop.index_range = index->range;
    e->as.loop.count = count;
    e->as.loop.body = body;
    return finish_depth(p, e, max_depth(init->depth, max_depth(count->depth, body->depth)));
}

static Expr *parse_primary(Parser *p)
{
    const Token *t = peek(p);
    switch (t->kind) {
    case TOK_INT: {
        advance(p);
        Expr *e = new_expr(p, E_INT, t->range);
        char *text = token_text(p, t);
        char *suffix = text;
        bool is_hex = text[0] == '0' && (text[1] == 'x' || text[1] == 'X');
        if (is_hex)
            suffix += 2;
        while (*suffix && (is_hex ? strchr("0123456789abcdefABCDEF", *suffix) != NULL
                                  : (*suffix >= '0' && *suffix <= '9')))
            suffix++;
        e->as.int_lit.suffix = *suffix ? arena_strndup(p->arena, suffix, strlen(suffix)) : NULL;
        *suffix = 0;
        errno = 0;
        unsigned long long v = strtoull(text, NULL, 0);
        if (errno == ERANGE) {
            diag_error(p->diag, D_TYPE, t->range, "integer literal is too large for any type");
            v = 0;
        }
        e->as.int_lit.value = v;
        return e;
    }
    case TOK_FLOAT: {
        advance(p);
        Expr *e = new_expr(p, E_FLOAT, t->range);
        char *text = token_text(p, t);
        size_t n = strlen(text);
        if (n > 3 && text[n - 3] == 'f') {
            e->as.float_lit.suffix = arena_strndup(p->arena, text + n - 3, 3);
            text[n - 3] = 0;
        }
        e->as.float_lit.value = strtod(text, NULL);
        return e;
    }
    case TOK_TRUE:
    case TOK_FALSE: {
        advance(p);
        Expr *e = new_expr(p, E_BOOL, t->range);
        e->as.bool_lit = t->kind == TOK_TRUE;
        return e;
    }
    case TOK_IDENT: {
        advance(p);
        Expr *e = new_expr(p, E_NAME, t->range);
        e->as.name.name = token_text(p, t);
        return e;
    }
    case TOK_UNDERSCORE:
        advance(p);
        return new_expr(p, E_WILDCARD, t->range);
    case TOK_LPAREN: {
        advance(p);
        Expr **items;
        int depth;
        Range end;
        int count = parse_list(p, TOK_RPAREN, "')' or ','", &items, &depth, &end);
        if (count < 0)
            return NULL;
        if (count == 1)
            return items[0];
        if (count == 0) {
            diag_error(p->diag, D_SYNTAX, span(t->range, end), "empty parentheses are not a value");
            p->panic = true;
            return NULL;
        }
        Expr *e = new_expr(p, E_TUPLE, span(t->range, end));
        e->as.list.count = count;
        e->as.list.items = items;
        return finish_depth(p, e, depth);
    }
    case TOK_LBRACKET: {
        advance(p);
        Expr **items;
        int depth;
        Range end;
        int count = parse_list(p, TOK_RBRACKET, "']' or ','", &items, &depth, &end);
        if (count < 0)
            return NULL;
        Expr *e = new_expr(p, E_ARRAY_LIT, span(t->range, end));
        e->as.list.count = count;
        e->as.list.items = items;
        return finish_depth(p, e, depth);
    }
    case TOK_LBRACE:
        return parse_block(p);
    case TOK_PIPE:
    case TOK_OROR:
        return parse_lambda(p);
    case TOK_LOOP:
        return parse_loop(p);
    case TOK_IF: {
        advance(p);
        Expr *cond = parse_expr(p);
        if (!cond || !expect(p, TOK_THEN, "'then' after the condition"))
            return NULL;
        Expr *a = parse_expr(p);
        if (!a || !expect(p, TOK_ELSE, "'else' (every 'if' has one)"))
            return NULL;
        Expr *b = parse_expr(p);
        if (!b)
            return NULL;
        Expr *e = new_expr(p, E_IF, span(t->range, b->range));
        e->as.if_.cond = cond;
        e->as.if_.then_branch = a;
        e->as.if_.else_branch = b;
        return finish_depth(p, e, max_depth(cond->depth, max_depth(a->depth, b->depth)));
    }
    case TOK_STRING:
        diag_error(p->diag, D_SYNTAX, t->range, "string literals have no use in dpp expressions");
        p->panic = true;
        return NULL;
    default:
        syntax_error(p, "an expression");
        return NULL;
    }
}

static Expr *parse_postfix(Parser *p)
{
    Expr *e = parse_primary(p);
    while (e && !p->panic) {
        TokenKind k = peek_kind(p);
        if (k == TOK_LPAREN) {
            advance(p);
            Expr **args;
            int depth;
            Range end;
            int count = parse_list(p, TOK_RPAREN, "')' or ','", &args, &depth, &end);
            if (count < 0)
                return NULL;
            Expr *call = new_expr(p, E_CALL, span(e->range, end));
            call->as.call.callee = e;
            call->as.call.count = count;
            call->as.call.args = args;
            e = finish_depth(p, call, max_depth(depth, e->depth));
        } else if (k == TOK_LBRACKET) {
            advance(p);
            Expr **idx;
            int depth;
            Range end;
            int count = parse_list(p, TOK_RBRACKET, "']' or ','", &idx, &depth, &end);
            if (count < 0)
                return NULL;
            if (count == 0) {
                diag_error(p->diag, D_SYNTAX, end, "expected an index");
                p->panic = true;
                return NULL;
            }
            for (int i = 0; i < count; i++) {
                Expr *ix = new_expr(p, E_INDEX, span(e->range, end));
                ix->as.index.base = e;
                ix->as.index.index = idx[i];
                e = finish_depth(p, ix, max_depth(e->depth, idx[i]->depth));
            }
        } else if (k == TOK_DOT) {
            advance(p);
            const Token *t = peek(p);
            if (t->kind == TOK_IDENT || t->kind == TOK_INT) {
                advance(p);
                Expr *f = new_expr(p, E_FIELD, span(e->range, t->range));
                f->as.field.base = e;
                f->as.field.name_range = t->range;
                if (t->kind == TOK_IDENT) {
                    f->as.field.name = token_text(p, t);
                } else {
                    char *text = token_text(p, t);
                    f->as.field.position = strlen(text) > 6 ? 1000000 : atoi(text);
                }
                e = finish_depth(p, f, e->depth);
            } else if (t->kind == TOK_FLOAT) {
                /* x.0.1 lexes as x . 0.1: split into two positions. */
                advance(p);
                char *text = token_text(p, t);
                char *dot = strchr(text, '.');
                if (!dot || strpbrk(text, "eEf") || strlen(text) > 13) {
                    diag_error(p->diag, D_SYNTAX, t->range, "expected a field name or position");
                    p->panic = true;
                    return NULL;
                }
                *dot = 0;
                int positions[2] = {atoi(text), atoi(dot + 1)};
                Range ranges[2] = {{t->range.begin, t->range.begin + (int32_t)(dot - text)},
                                   {t->range.begin + (int32_t)(dot - text) + 1, t->range.end}};
                for (int i = 0; i < 2; i++) {
                    Expr *f = new_expr(p, E_FIELD, span(e->range, ranges[i]));
                    f->as.field.base = e;
                    f->as.field.position = positions[i];
                    f->as.field.name_range = ranges[i];
                    e = finish_depth(p, f, e->depth);
                }
            } else {
                syntax_error(p, "a field name or position after '.'");
                return NULL;
            }
        } else {
            break;
        }
    }
    return p->panic ? NULL : e;
}

static Expr *parse_unary(Parser *p)
{
    TokenKind k = peek_kind(p);
    if (k == TOK_MINUS || k == TOK_NOT || k == TOK_TILDE) {
        const Token *t = advance(p);
        if (!enter(p)) {
            leave(p);
            return NULL;
        }
        Expr *operand = parse_unary(p);
        leave(p);
        if (!operand)
            return NULL;
        Expr *e = new_expr(p, E_UNARY, span(t->range, operand->range));
        e->as.unary.op = k;
        e->as.unary.operand = operand;
        return finish_depth(p, e, operand->depth);
    }
    return parse_postfix(p);
}

static int precedence(TokenKind k)
{
    switch (k) {
    case TOK_OROR: return 1;
    case TOK_ANDAND: return 2;
    case TOK_EQ: case TOK_NE: case TOK_LT: case TOK_LE: case TOK_GT: case TOK_GE: return 3;
    case TOK_PIPE: return 4;
    case TOK_CARET: return 5;
    case TOK_AMP: return 6;
    case TOK_SHL: case TOK_SHR: return 7;
    case TOK_PLUS: case TOK_MINUS: return 8;
    case TOK_STAR: case TOK_SLASH: case TOK_PERCENT: return 9;
    default: return 0;
    }
}

static Expr *parse_binary(Parser *p, int min_prec)
{
    Expr *left = parse_unary(p);
    while (left) {
        TokenKind op = peek_kind(p);
        int prec = precedence(op);
        if (prec == 0 || prec < min_prec)
            break;
        advance(p);
        /* Comparisons do not chain: a < b < c is an error, not (a<b)<c. */
        Expr *right = parse_binary(p, prec + 1);
        if (!right)
            return NULL;
        if (prec == 3 && precedence(peek_kind(p)) == 3) {
            diag_error(p->diag, D_SYNTAX, peek(p)->range,
                       "comparisons do not chain; use '&&' between them");
            p->panic = true;
            return NULL;
        }
        Expr *e = new_expr(p, E_BINARY, span(left->range, right->range));
        e->as.binary.op = op;
        e->as.binary.left = left;
        e->as.binary.right = right;
        left = finish_depth(p, e, max_depth(left->depth, right->depth));
        if (p->panic)
            return NULL;
    }
    return left;
}

static Expr *parse_expr(Parser *p)
{
    if (p->panic)
        return NULL;
    if (!enter(p)) {
        leave(p);
        return NULL;
    }
    Expr *e = parse_binary(p, 1);
    leave(p);
    return p->panic ? NULL : e;
}

/* ---- declarations ---- */

static bool parse_params(Parser *p, Decl *d)
{
    if (!expect(p, TOK_LPAREN, "'(' before the parameters"))
        return false;
    Param params[DSL_MAX_PARAMS];
    int count = 0;
    while (peek_kind(p) != TOK_RPAREN) {
        const Token *name = peek(p);
        if (!expect(p, TOK_IDENT, "a parameter name"))
            return false;
        if (count == DSL_MAX_PARAMS) {
            diag_error(p->diag, D_ARITY, name->range, "a function has at most %d parameters", DSL_MAX_PARAMS);
            p->panic = true;
            return false;
        }
        if (!expect(p, TOK_COLON, "':' and the parameter's type"))
            return false;
        TypeExpr *type = parse_type(p);
        if (!type)
            return false;
        params[count++] = (Param){token_text(p, name), name->range, type, NULL};
        if (!accept(p, TOK_COMMA))
            break;
    }
    if (!expect(p, TOK_RPAREN, "')' or ',' in the parameter list"))
        return false;
    d->param_count = count;
    d->params = arena_alloc(p->arena, sizeof(Param) * (size_t)(count + 1));
    memcpy(d->params, params, sizeof(Param) * (size_t)count);
    return true;
}

static Expr *parse_body(Parser *p)
{
    if (peek_kind(p) == TOK_LBRACE)
        return parse_block(p);
    if (!expect(p, TOK_ASSIGN, "'=' or '{' before the body"))
        return NULL;
    return parse_expr(p);
}

static Decl *parse_decl(Parser *p)
{
    const Token *kw = advance(p);
    Decl *d = arena_alloc(p->arena, sizeof *d);
    d->range = kw->range;
    const Token *name = peek(p);
    if (!expect(p, TOK_IDENT, "a name after the keyword"))
        return NULL;
    d->name = token_text(p, name);
    d->name_range = name->range;
    switch (kw->kind) {
    case TOK_TYPE:
        d->kind = DECL_TYPE;
        if (!expect(p, TOK_ASSIGN, "'=' after the type's name"))
            return NULL;
        d->type_def = parse_type(p);
        if (!d->type_def)
            return NULL;
        d->range = span(d->range, d->type_def->range);
        return d;
    case TOK_CONST:
        d->kind = DECL_CONST;
        if (accept(p, TOK_COLON) && !(d->result_type_expr = parse_type(p)))
            return NULL;
        if (!expect(p, TOK_ASSIGN, "'=' after the constant's name"))
            return NULL;
        d->body = parse_expr(p);
        if (!d->body)
            return NULL;
        d->range = span(d->range, d->body->range);
        return d;
    default:
        break;
    }
    d->kind = kw->kind == TOK_FN ? DECL_FN : kw->kind == TOK_OP ? DECL_OP : DECL_ENTRY;
    if (!parse_params(p, d))
        return NULL;
    if (!expect(p, TOK_ARROW, "'->' and the result type"))
        return NULL;
    d->result_type_expr = parse_type(p);
    if (!d->result_type_expr)
        return NULL;
    if (d->kind == DECL_OP) {
        if (accept(p, TOK_NEUTRAL) && !(d->neutral = parse_expr(p)))
            return NULL;
        if (accept(p, TOK_ABSORBING)) {
            if (!(d->absorbing = parse_expr(p)))
                return NULL;
            if (accept(p, TOK_WITHIN) && !(d->tolerance = parse_expr(p)))
                return NULL;
        }
    }
    d->body = parse_body(p);
    if (!d->body)
        return NULL;
    d->range = span(d->range, d->body->range);
    return d;
}

static bool is_decl_start(TokenKind k)
{
    return k == TOK_FN || k == TOK_OP || k == TOK_ENTRY || k == TOK_TYPE || k == TOK_CONST;
}

Program *parse_program(Arena *arena, const Source *source, const TokenList *tokens, Diag *diag)
{
    Parser p = {arena, source, diag, tokens->tokens, tokens->count, 0, 0, false};
    Program *program = arena_alloc(arena, sizeof *program);
    Decl **decls = NULL;
    int count = 0, capacity = 0;
    const char **broken = NULL;
    int broken_count = 0;
    while (peek_kind(&p) != TOK_EOF) {
        int32_t start = p.pos;
        p.panic = false;
        p.nesting = 0;
        if (!is_decl_start(peek_kind(&p))) {
            syntax_error(&p, "a declaration ('fn', 'op', 'entry', 'type' or 'const')");
        } else {
            const Token *name = &p.tokens[p.pos + 1 < p.count ? p.pos + 1 : p.pos];
            Decl *d = parse_decl(&p);
            if ((!d || p.panic) && name->kind == TOK_IDENT) {
                const char **bigger = realloc(broken, sizeof(char *) * (size_t)(broken_count + 1));
                if (!bigger)
                    dsl_out_of_memory();
                broken = bigger;
                broken[broken_count++] = token_text(&p, name);
            }
            if (d && !p.panic) {
                if (count == capacity) {
                    capacity = capacity ? capacity * 2 : 16;
                    Decl **bigger = realloc(decls, sizeof(Decl *) * (size_t)capacity);
                    if (!bigger)
                        dsl_out_of_memory();
                    decls = bigger;
                }
                d->index = count;
                decls[count++] = d;
                continue;
            }
        }
        /* Recover: skip to the next declaration keyword, but never back
         * over the one this declaration started with. */
        while (peek_kind(&p) != TOK_EOF && !(p.pos > start && is_decl_start(peek_kind(&p))))
            advance(&p);
    }
    if (count == 0 && broken_count == 0 && diag->error_count == 0)
        diag_error(diag, D_SYNTAX, peek(&p)->range,
                   "expected a declaration ('fn', 'op', 'entry', 'type' or 'const'), found %s",
                   source->length ? "only comments and white space" : "an empty file");
    program->count = count;
    program->decls = arena_alloc(arena, sizeof(Decl *) * (size_t)(count + 1));
    if (count)
        memcpy(program->decls, decls, sizeof(Decl *) * (size_t)count);
    free(decls);
    program->broken_count = broken_count;
    program->broken = arena_alloc(arena, sizeof(char *) * (size_t)(broken_count + 1));
    if (broken_count)
        memcpy(program->broken, broken, sizeof(char *) * (size_t)broken_count);
    free(broken);
    return program;
}
