/* check.c: name resolution and type checking, producing the typed AST.
 *
 * Every expression gets a Type; every name gets a Binding (a frame slot of
 * the declaration that owns it) or a Decl.  Unsuffixed literals take the
 * type their context expects (x * 2 with x: f32 makes 2 an f32), so the
 * checker passes an expected type ("hint") down and, for a binary
 * operator whose left side is a bare literal, checks the right side first.
 *
 * Array extents are symbolic: a parameter x: [n]f32 introduces the i32
 * size n, and calls substitute the caller's extents for the callee's.
 * Two known extents that differ are a D005 error; an extent known only at
 * run time (SIZE_ANY) is checked by the interpreter instead.
 *
 * After an error the offending expression has type T_ERROR, which is
 * compatible with everything, so one mistake gives one message.
 */
#include "dsl.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

typedef struct ScopeEntry {
    const char *name;
    Binding *binding;
    struct ScopeEntry *next;
} ScopeEntry;

typedef struct CallEdge {
    Decl *caller, *callee;
    Range range;
    struct CallEdge *next;
} CallEdge;

typedef struct {
    Arena *arena;
    Diag *diag;
    Program *program;
    Decl *current;
    ScopeEntry *scope;
    CallEdge *edges;
} Checker;

static const struct { const char *name; Builtin builtin; int min_args, max_args; } builtins[] = {
    {"map", BUILTIN_MAP, 2, 9}, {"reduce", BUILTIN_REDUCE, 2, 2},
    {"scan", BUILTIN_SCAN, 2, 2}, {"exscan", BUILTIN_EXSCAN, 2, 2},
    {"iota", BUILTIN_IOTA, 1, 3}, {"replicate", BUILTIN_REPLICATE, 2, 2},
    {"len", BUILTIN_LEN, 1, 1}, {"sample", BUILTIN_SAMPLE, 2, 2},
    {"lookup", BUILTIN_LOOKUP, 2, 2}, {"abs", BUILTIN_ABS, 1, 1},
    {"min", BUILTIN_MIN, 2, 2}, {"max", BUILTIN_MAX, 2, 2},
    {"clamp", BUILTIN_CLAMP, 3, 3}, {"exp", BUILTIN_EXP, 1, 1},
    {"exp2", BUILTIN_EXP2, 1, 1}, {"expm1", BUILTIN_EXPM1, 1, 1},
    {"log", BUILTIN_LOG, 1, 1}, {"log2", BUILTIN_LOG2, 1, 1},
    {"log1p", BUILTIN_LOG1P, 1, 1}, {"sqrt", BUILTIN_SQRT, 1, 1},
    {"rsqrt", BUILTIN_RSQRT, 1, 1}, {"pow", BUILTIN_POW, 2, 2},
    {"sin", BUILTIN_SIN, 1, 1}, {"cos", BUILTIN_COS, 1, 1}, {"tan", BUILTIN_TAN, 1, 1},
    {"asin", BUILTIN_ASIN, 1, 1}, {"acos", BUILTIN_ACOS, 1, 1},
    {"atan", BUILTIN_ATAN, 1, 1}, {"atan2", BUILTIN_ATAN2, 2, 2},
    {"floor", BUILTIN_FLOOR, 1, 1}, {"ceil", BUILTIN_CEIL, 1, 1},
    {"round", BUILTIN_ROUND, 1, 1}, {"trunc", BUILTIN_TRUNC, 1, 1},
    {"fma", BUILTIN_FMA, 3, 3}, {"isnan", BUILTIN_ISNAN, 1, 1},
    {"isinf", BUILTIN_ISINF, 1, 1}, {"isfinite", BUILTIN_ISFINITE, 1, 1},
    {"dot", BUILTIN_DOT, 2, 2}, {"cross", BUILTIN_CROSS, 2, 2},
    {"length", BUILTIN_LENGTH, 1, 1}, {"normalize", BUILTIN_NORMALIZE, 1, 1},
    {"mix", BUILTIN_MIX, 3, 3},
    {"scatter", BUILTIN_SCATTER, 3, 3}, {"reduce_by_index", BUILTIN_REDUCE_BY_INDEX, 4, 4},
    {"filter", BUILTIN_FILTER, 2, 2}, {"partition", BUILTIN_PARTITION, 2, 2},
    {"sort", BUILTIN_SORT, 1, 1}, {"sort_by_key", BUILTIN_SORT_BY_KEY, 2, 2},
};

const char *builtin_name(Builtin b)
{
    for (size_t i = 0; i < sizeof builtins / sizeof builtins[0]; i++)
        if (builtins[i].builtin == b)
            return builtins[i].name;
    return b == BUILTIN_CONVERT ? "conversion" : "?";
}

static int find_builtin(const char *name)
{
    for (size_t i = 0; i < sizeof builtins / sizeof builtins[0]; i++)
        if (strcmp(builtins[i].name, name) == 0)
            return (int)i;
    return -1;
}

/* f32, or f64 where the program is checked with every f32 promoted */
static TypeKind real_kind(const Checker *c, TypeKind k)
{
    return k == T_F32 && c->program->promote_f32 ? T_F64 : k;
}

static Type *real_type(const Checker *c) { return type_scalar(real_kind(c, T_F32)); }

/* Scalar and vector type names: bool, i32, ..., f32x3, i32x2, ... */
static Type *named_builtin_type(Checker *c, const char *name)
{
    static const struct { const char *name; TypeKind kind; } scalars[] = {
        {"bool", T_BOOL}, {"i32", T_I32}, {"i64", T_I64}, {"u8", T_U8},
        {"u16", T_U16}, {"f16", T_F16}, {"f32", T_F32}, {"f64", T_F64},
    };
    for (size_t i = 0; i < sizeof scalars / sizeof scalars[0]; i++) {
        size_t n = strlen(scalars[i].name);
        if (strncmp(name, scalars[i].name, n) != 0)
            continue;
        TypeKind k = real_kind(c, scalars[i].kind);
        if (name[n] == 0)
            return type_scalar(k);
        if (name[n] == 'x' && name[n + 1] >= '2' && name[n + 1] <= '4' && name[n + 2] == 0 &&
            (k == T_F32 || k == T_F64 || k == T_I32))
            return type_vec(c->arena, k, name[n + 1] - '0');
    }
    return NULL;
}

/* A type alias bound to another type for this compilation (see
 * Program.type_bindings): its declared type, checked above, is the default. */
static void bind_alias(Checker *c, Decl *d)
{
    for (int i = 0; i < c->program->type_binding_count; i++) {
        const TypeBinding *b = &c->program->type_bindings[i];
        if (strcmp(b->alias, d->name) != 0)
            continue;
        Type *t = named_builtin_type(c, b->type);
        if (d->type_def->kind == TE_RECORD)
            diag_error(c->diag, D_TYPE, d->name_range, "type binding %s=%s: '%s' is a record, not an alias of a "
                       "scalar or vector type", b->alias, b->type, d->name);
        else if (!t)
            diag_error(c->diag, D_TYPE, d->name_range, "type binding %s=%s: '%s' is not a scalar or vector type "
                       "(bool, i32, i64, u8, u16, f16, f32, f64, f32x3, ...)", b->alias, b->type, b->type);
        else
            d->type = t;
        return;
    }
}

/* A constant bound to a value for this compilation (a binding whose name is
 * a `const` of the program, such as dpprender's SKIP=false): its body is
 * replaced by the literal, which is then checked against the constant's
 * type as its body would be, so the code built on it is specialised (a
 * branch on it folds away).  The value is `true`, `false`, an integer or a
 * finite decimal number, with an optional minus sign. */
static void bind_const(Checker *c, Decl *d, const TypeBinding *b)
{
    const char *text = b->type;
    const Range at = d->body ? d->body->range : d->name_range;
    Expr *lit = arena_alloc(c->arena, sizeof *lit);
    lit->range = at;
    lit->depth = 1;
    if (!strcmp(text, "true") || !strcmp(text, "false")) {
        lit->kind = E_BOOL;
        lit->as.bool_lit = text[0] == 't';
        d->body = lit;
        return;
    }
    const bool negative = text[0] == '-';
    const char *digits = negative ? text + 1 : text;
    char *end = NULL;
    bool ok = digits[0] >= '0' && digits[0] <= '9';
    if (ok && !strpbrk(digits, ".eE")) {
        errno = 0;
        unsigned long long v = strtoull(digits, &end, 10);
        ok = *end == 0 && errno == 0 && v <= (unsigned long long)INT64_MAX + (negative ? 1u : 0u);
        lit->kind = E_INT;
        lit->as.int_lit.value = v;
    } else if (ok) {
        double v = strtod(digits, &end);
        ok = *end == 0 && isfinite(v);
        lit->kind = E_FLOAT;
        lit->as.float_lit.value = v;
    }
    if (!ok) {
        diag_error(c->diag, D_TYPE, d->name_range, "binding %s=%s: '%s' is not a value a constant can take (true, "
                   "false, an integer or a decimal number)", b->alias, text, text);
        return;
    }
    if (negative) {
        Expr *neg = arena_alloc(c->arena, sizeof *neg);
        neg->kind = E_UNARY;
        neg->range = at;
        neg->depth = 2;
        neg->as.unary.op = TOK_MINUS;
        neg->as.unary.operand = lit;
        lit = neg;
    }
    d->body = lit;
}

Decl *program_find(const Program *program, const char *name)
{
    for (int i = 0; i < program->count; i++)
        if (strcmp(program->decls[i]->name, name) == 0)
            return program->decls[i];
    return NULL;
}

/* A name whose declaration failed to parse: already reported. */
static bool is_broken(const Checker *c, const char *name)
{
    for (int i = 0; i < c->program->broken_count; i++)
        if (strcmp(c->program->broken[i], name) == 0)
            return true;
    return false;
}

static char *tstr(Checker *c, const Type *t) { return type_to_string(c->arena, t); }

static Binding *bind(Checker *c, const char *name, Range range, Type *type)
{
    Binding *b = arena_alloc(c->arena, sizeof *b);
    b->name = name;
    b->range = range;
    b->type = type;
    b->slot = c->current->slot_count++;
    ScopeEntry *e = arena_alloc(c->arena, sizeof *e);
    e->name = name;
    e->binding = b;
    e->next = c->scope;
    c->scope = e;
    return b;
}

static Binding *lookup_local(Checker *c, const char *name)
{
    for (ScopeEntry *e = c->scope; e; e = e->next)
        if (strcmp(e->name, name) == 0)
            return e->binding;
    return NULL;
}

/* ---- sizes ---- */

static bool size_known(const Size *s) { return s->kind != SIZE_ANY; }

static bool size_same(const Size *a, const Size *b)
{
    if (!size_known(a) || !size_known(b))
        return true;
    if (a->kind != b->kind)
        return false;
    return a->kind == SIZE_CONST ? a->value == b->value : a->var == b->var;
}

static char *size_str(Checker *c, const Size *s)
{
    char buf[64];
    if (s->kind == SIZE_CONST)
        snprintf(buf, sizeof buf, "%lld", (long long)s->value);
    else if (s->kind == SIZE_VAR)
        return arena_strndup(c->arena, s->var->name, strlen(s->var->name));
    else
        snprintf(buf, sizeof buf, "a size known only at run time");
    return arena_strndup(c->arena, buf, strlen(buf));
}

static Size size_of_expr(const Expr *e)
{
    if (e->kind == E_INT)
        return (Size){SIZE_CONST, (int64_t)e->as.int_lit.value, NULL};
    if (e->kind == E_NAME && e->as.name.binding && e->as.name.binding->type->kind == T_I32)
        return (Size){SIZE_VAR, 0, e->as.name.binding};
    return (Size){SIZE_ANY, 0, NULL};
}

/* ---- type expressions ---- */

typedef enum { SIZES_INTRODUCE, SIZES_REFERENCE } SizeMode;

static Type *resolve_type(Checker *c, TypeExpr *te, SizeMode mode, int param_index)
{
    if (!te)
        return TYPE_ERROR;
    switch (te->kind) {
    case TE_NAME: {
        Type *t = named_builtin_type(c, te->name);
        if (t)
            return t;
        Decl *d = program_find(c->program, te->name);
        if (d && d->kind == DECL_TYPE) {
            if (!d->type) {
                diag_error(c->diag, D_UNKNOWN_NAME, te->range,
                           "type '%s' is used before its declaration", te->name);
                return TYPE_ERROR;
            }
            return d->type;
        }
        if (!is_broken(c, te->name))
            diag_error(c->diag, D_UNKNOWN_NAME, te->range, "unknown type '%s'", te->name);
        return TYPE_ERROR;
    }
    case TE_TUPLE: {
        Type **fields = arena_alloc(c->arena, sizeof(Type *) * (size_t)te->count);
        for (int i = 0; i < te->count; i++)
            fields[i] = resolve_type(c, te->items[i], mode, param_index);
        return type_tuple(c->arena, te->count, fields);
    }
    case TE_RECORD:
        diag_error(c->diag, D_TYPE, te->range,
                   "a record type can only be given a name with 'type Name = { ... }'");
        return TYPE_ERROR;
    case TE_ARRAY: {
        Type *elem = resolve_type(c, te->elem, mode, param_index);
        if (elem->kind == T_ERROR)
            return TYPE_ERROR;
        if (elem->kind == T_ARRAY) {
            diag_error(c->diag, D_TYPE, te->range,
                       "write a multi-dimensional array as [a][b]T, not as an array of arrays");
            return TYPE_ERROR;
        }
        if (type_contains_array(elem)) {
            diag_error(c->diag, D_TYPE, te->range,
                       "array elements cannot contain arrays (use a tuple of arrays instead)");
            return TYPE_ERROR;
        }
        Size dims[3];
        for (int i = 0; i < te->rank; i++) {
            if (te->dim_any[i]) {
                if (mode == SIZES_INTRODUCE) {
                    diag_error(c->diag, D_SIZE, te->dim_ranges[i],
                               "a parameter's extent needs a name (such as [n]), not _");
                    return TYPE_ERROR;
                }
                dims[i] = (Size){SIZE_ANY, 0, NULL};
                continue;
            }
            if (!te->dim_names[i]) {
                dims[i] = (Size){SIZE_CONST, te->dim_values[i], NULL};
                continue;
            }
            Binding *b = lookup_local(c, te->dim_names[i]);
            if (b && b->type->kind != T_I32) {
                diag_error(c->diag, D_TYPE, te->dim_ranges[i],
                           "array extent '%s' has type %s; extents are i32", b->name,
                           tstr(c, b->type));
                return TYPE_ERROR;
            }
            if (!b && mode == SIZES_INTRODUCE) {
                b = bind(c, te->dim_names[i], te->dim_ranges[i], TYPE_I32);
                b->is_size = true;
                b->size_param = param_index;
                b->size_dim = i;
                Decl *d = c->current;
                Binding **list = arena_alloc(c->arena, sizeof(Binding *) * (size_t)(d->size_binding_count + 1));
                if (d->size_binding_count)
                    memcpy(list, d->size_bindings, sizeof(Binding *) * (size_t)d->size_binding_count);
                list[d->size_binding_count++] = b;
                d->size_bindings = list;
            }
            if (!b) {
                diag_error(c->diag, D_UNKNOWN_NAME, te->dim_ranges[i],
                           "unknown size '%s'", te->dim_names[i]);
                diag_note(c->diag, NO_RANGE,
                          "a size in a result type or lambda must be a parameter's size or an i32 parameter, "
                          "or _ for one known only when the program runs (a filter's result: [_]f32)");
                return TYPE_ERROR;
            }
            dims[i] = (Size){SIZE_VAR, 0, b};
        }
        return type_array(c->arena, elem, te->rank, dims);
    }
    }
    return TYPE_ERROR;
}

/* ---- expressions ---- */

static Type *check(Checker *c, Expr *e, Type *hint);

static Type *set(Expr *e, Type *t)
{
    e->type = t;
    return t;
}

static bool is_flexible_literal(const Expr *e)
{
    if (e->kind == E_UNARY && e->as.unary.op == TOK_MINUS)
        return is_flexible_literal(e->as.unary.operand);
    return (e->kind == E_INT && !e->as.int_lit.suffix) || (e->kind == E_FLOAT && !e->as.float_lit.suffix);
}

static Type *scalar_part(Type *t) { return t->kind == T_VEC ? type_scalar(t->base) : t; }

static bool literal_fits(uint64_t v, TypeKind k)
{
    switch (k) {
    case T_I32: return v <= INT32_MAX;
    case T_I64: return v <= INT64_MAX;
    case T_U8: return v <= 255;
    case T_U16: return v <= 65535;
    default: return true;
    }
}

static Type *suffix_type(const Checker *c, const char *suffix)
{
    static const struct { const char *s; TypeKind k; } map[] = {
        {"i32", T_I32}, {"i64", T_I64}, {"u8", T_U8}, {"u16", T_U16},
        {"f16", T_F16}, {"f32", T_F32}, {"f64", T_F64},
    };
    for (size_t i = 0; i < sizeof map / sizeof map[0]; i++)
        if (strcmp(map[i].s, suffix) == 0)
            return type_scalar(real_kind(c, map[i].k));
    return TYPE_ERROR;
}

static void f16_note(Checker *c, const Type *t)
{
    if (t->kind == T_F16)
        diag_note(c->diag, NO_RANGE, "f16 is a storage type; convert with f32(x) before computing");
}

static bool expect_type(Checker *c, Expr *e, Type *got, Type *want, const char *what)
{
    if (type_equal(got, want))
        return true;
    diag_error(c->diag, D_TYPE, e->range, "%s has type %s, expected %s", what, tstr(c, got),
               tstr(c, want));
    f16_note(c, got);
    return false;
}

/* Compares the extents of two array types of equal rank; reports the first
 * that differs. */
static bool check_extents(Checker *c, Range where, const Type *got, const Type *want, const char *what)
{
    if (got->kind != T_ARRAY || want->kind != T_ARRAY || got->rank != want->rank)
        return true;
    for (int i = 0; i < got->rank; i++)
        if (!size_same(&got->dims[i], &want->dims[i])) {
            diag_error(c->diag, D_SIZE, where, "%s has extent %s in dimension %d where %s is expected",
                       what, size_str(c, &got->dims[i]), i + 1, size_str(c, &want->dims[i]));
            return false;
        }
    return true;
}

static Type *check_unary(Checker *c, Expr *e, Type *hint)
{
    Type *t = check(c, e->as.unary.operand, hint);
    if (t->kind == T_ERROR)
        return set(e, t);
    switch (e->as.unary.op) {
    case TOK_MINUS:
        if (type_is_numeric(t) || (t->kind == T_VEC))
            return set(e, t);
        break;
    case TOK_NOT:
        if (t->kind == T_BOOL)
            return set(e, t);
        break;
    default: /* '~' */
        if (type_is_int(t))
            return set(e, t);
        break;
    }
    diag_error(c->diag, D_TYPE, e->range, "operator %s cannot be applied to %s",
               lex_token_name(e->as.unary.op), tstr(c, t));
    f16_note(c, t);
    return set(e, TYPE_ERROR);
}

static Type *check_binary(Checker *c, Expr *e, Type *hint)
{
    Expr *l = e->as.binary.left, *r = e->as.binary.right;
    TokenKind op = e->as.binary.op;
    bool compare = op == TOK_EQ || op == TOK_NE || op == TOK_LT || op == TOK_LE || op == TOK_GT || op == TOK_GE;
    bool logical = op == TOK_ANDAND || op == TOK_OROR;
    Type *operand_hint = compare || logical ? NULL : hint;
    if (logical)
        operand_hint = TYPE_BOOL;
    Type *lt, *rt;
    if (is_flexible_literal(l) && !is_flexible_literal(r)) {
        rt = check(c, r, operand_hint);
        lt = check(c, l, scalar_part(rt));
    } else {
        lt = check(c, l, operand_hint);
        rt = check(c, r, scalar_part(lt));
    }
    if (lt->kind == T_ERROR || rt->kind == T_ERROR)
        return set(e, TYPE_ERROR);
    const char *name = lex_token_name(op);
    if (logical) {
        if (lt->kind == T_BOOL && rt->kind == T_BOOL)
            return set(e, TYPE_BOOL);
    } else if (compare) {
        bool ok = lt->kind == rt->kind && (type_is_numeric(lt) || lt->kind == T_BOOL);
        if (ok && lt->kind == T_BOOL && op != TOK_EQ && op != TOK_NE)
            ok = false;
        if (ok)
            return set(e, TYPE_BOOL);
    } else if (op == TOK_PLUS || op == TOK_MINUS || op == TOK_STAR || op == TOK_SLASH || op == TOK_PERCENT) {
        if (type_is_numeric(lt) && lt->kind == rt->kind)
            return set(e, lt);
        if (lt->kind == T_VEC && type_equal(lt, rt))
            return set(e, lt);
        if (lt->kind == T_VEC && rt->kind == lt->base)
            return set(e, lt);
        if (rt->kind == T_VEC && lt->kind == rt->base)
            return set(e, rt);
    } else { /* bitwise and shifts */
        if (type_is_int(lt) && lt->kind == rt->kind)
            return set(e, lt);
        if (lt->kind == T_BOOL && rt->kind == T_BOOL && op != TOK_SHL && op != TOK_SHR)
            return set(e, lt);
    }
    diag_error(c->diag, D_TYPE, e->range, "operator %s cannot be applied to %s and %s", name,
               tstr(c, lt), tstr(c, rt));
    if (lt->kind == T_F16 || rt->kind == T_F16)
        f16_note(c, TYPE_ERROR == lt ? rt : (lt->kind == T_F16 ? lt : rt));
    else if (type_is_numeric(lt) && type_is_numeric(rt))
        diag_note(c->diag, NO_RANGE, "dpp never converts implicitly; write %s(x) to convert",
                  tstr(c, lt));
    return set(e, TYPE_ERROR);
}

/* A function value: its parameter types and result. */
static Type *func_type(Checker *c, Expr *lambda, Decl *fn, int count, Type **params, Type *result)
{
    Type *t = arena_alloc(c->arena, sizeof *t);
    t->kind = T_FUNC;
    t->lambda = lambda;
    t->function = fn;
    t->count = count;
    t->fields = params;
    t->elem = result;
    return t;
}

static void bind_pattern(Checker *c, Pattern *pat, Type *type)
{
    switch (pat->kind) {
    case PAT_WILDCARD:
        return;
    case PAT_NAME:
        pat->binding = bind(c, pat->name, pat->range, type);
        return;
    case PAT_TUPLE:
        if (type->kind == T_ERROR) {
            for (int i = 0; i < pat->count; i++)
                bind_pattern(c, pat->items[i], TYPE_ERROR);
            return;
        }
        if (type->kind != T_TUPLE || type->count != pat->count) {
            diag_error(c->diag, D_TYPE, pat->range, "a pattern of %d names cannot take apart a value of type %s",
                       pat->count, tstr(c, type));
            for (int i = 0; i < pat->count; i++)
                bind_pattern(c, pat->items[i], TYPE_ERROR);
            return;
        }
        for (int i = 0; i < pat->count; i++)
            bind_pattern(c, pat->items[i], type->fields[i]);
        return;
    }
}

/* Checks a lambda.  With context (the argument types a combinator will
 * pass), unannotated parameters take those types; without, every
 * parameter must be annotated. */
static Type *check_lambda(Checker *c, Expr *e, int count, Type **context, Range use)
{
    int n = e->as.lambda.count;
    if (context && n != count) {
        diag_error(c->diag, D_ARITY, e->range, "this lambda takes %d parameter%s but is applied to %d",
                   n, n == 1 ? "" : "s", count);
        diag_note(c->diag, use, "applied here");
        return set(e, TYPE_ERROR);
    }
    ScopeEntry *saved = c->scope;
    Type **params = arena_alloc(c->arena, sizeof(Type *) * (size_t)(n + 1));
    bool ok = true;
    for (int i = 0; i < n; i++) {
        Param *p = &e->as.lambda.params[i];
        Type *t;
        if (p->type) {
            c->scope = saved; /* annotations see the lambda's outer scope */
            t = resolve_type(c, p->type, SIZES_REFERENCE, -1);
            if (context && !type_equal(t, context[i])) {
                diag_error(c->diag, D_TYPE, p->type->range,
                           "parameter '%s' is declared %s but receives %s", p->name, tstr(c, t),
                           tstr(c, context[i]));
                ok = false;
            }
        } else if (context) {
            t = context[i];
        } else {
            diag_error(c->diag, D_INFER, p->range,
                       "the type of parameter '%s' cannot be inferred here; annotate it, as in |%s: f32|",
                       p->name, p->name);
            t = TYPE_ERROR;
            ok = false;
        }
        params[i] = t;
    }
    c->scope = saved;
    for (int i = 0; i < n; i++) {
        Param *p = &e->as.lambda.params[i];
        for (int j = 0; j < i; j++)
            if (strcmp(e->as.lambda.params[j].name, p->name) == 0) {
                diag_error(c->diag, D_DUPLICATE, p->range, "parameter '%s' appears twice", p->name);
                ok = false;
            }
        p->binding = bind(c, p->name, p->range, params[i]);
    }
    Type *result = check(c, e->as.lambda.body, NULL);
    c->scope = saved;
    if (!ok)
        return set(e, TYPE_ERROR);
    if (result->kind == T_FUNC) {
        diag_error(c->diag, D_TYPE, e->as.lambda.body->range, "a lambda cannot return a function");
        return set(e, TYPE_ERROR);
    }
    return set(e, func_type(c, e, NULL, n, params, result));
}

/* Resolves the function argument of a combinator to a function type,
 * given the argument types it will receive. */
static Type *check_function_arg(Checker *c, Expr *f, int count, Type **args, Range use)
{
    if (f->kind == E_LAMBDA)
        return check_lambda(c, f, count, args, use);
    Type *t = check(c, f, NULL);
    if (t->kind == T_ERROR)
        return t;
    if (t->kind != T_FUNC) {
        diag_error(c->diag, D_TYPE, f->range, "expected a function or lambda, found a value of type %s",
                   tstr(c, t));
        return TYPE_ERROR;
    }
    if (t->count != count) {
        diag_error(c->diag, D_ARITY, f->range, "this function takes %d parameter%s but is applied to %d",
                   t->count, t->count == 1 ? "" : "s", count);
        return TYPE_ERROR;
    }
    for (int i = 0; i < count; i++)
        if (!type_equal(t->fields[i], args[i])) {
            diag_error(c->diag, D_TYPE, f->range, "parameter %d of this function has type %s but receives %s",
                       i + 1, tstr(c, t->fields[i]), tstr(c, args[i]));
            return TYPE_ERROR;
        }
    if (t->function) {
        CallEdge *edge = arena_alloc(c->arena, sizeof *edge);
        *edge = (CallEdge){c->current, t->function, f->range, c->edges};
        c->edges = edge;
    }
    return t;
}

static Type *check_array_arg(Checker *c, Expr *e, const char *what)
{
    Type *t = check(c, e, NULL);
    if (t->kind == T_ERROR || t->kind == T_ARRAY)
        return t;
    diag_error(c->diag, D_TYPE, e->range, "%s must be an array, found %s", what, tstr(c, t));
    return TYPE_ERROR;
}

static Type *check_map(Checker *c, Expr *e)
{
    int n = e->as.call.count - 1;
    Expr **args = e->as.call.args + 1;
    Type *elems[8];
    Size outer[3];
    int outer_rank = 1, space_rank = 0;
    bool ok = true;
    for (int i = 0; i < n; i++) {
        Type *t = check(c, args[i], NULL);
        if (t->kind == T_ERROR) {
            ok = false;
            continue;
        }
        if (t->kind == T_INDEX_SPACE) {
            if (n != 1) {
                diag_error(c->diag, D_TYPE, args[i]->range,
                           "a multi-dimensional index space must be the only array of a map");
                ok = false;
                continue;
            }
            space_rank = t->rank;
            outer_rank = t->rank;
            for (int d = 0; d < t->rank; d++) {
                outer[d] = t->dims[d];
                elems[d] = TYPE_I32;
            }
            continue;
        }
        if (t->kind != T_ARRAY) {
            diag_error(c->diag, D_TYPE, args[i]->range, "map's argument %d must be an array, found %s",
                       i + 2, tstr(c, t));
            ok = false;
            continue;
        }
        elems[i] = type_row(c->arena, t);
        if (i == 0 || !ok) {
            outer[0] = t->dims[0];
        } else if (!size_same(&outer[0], &t->dims[0])) {
            diag_error(c->diag, D_SIZE, args[i]->range,
                       "map's arrays differ in length: this one has %s elements, the first %s",
                       size_str(c, &t->dims[0]), size_str(c, &outer[0]));
            ok = false;
        } else if (!size_known(&outer[0])) {
            outer[0] = t->dims[0];
        }
    }
    if (!ok) {
        if (e->as.call.args[0]->kind == E_LAMBDA)
            e->as.call.args[0]->type = TYPE_ERROR;
        return set(e, TYPE_ERROR);
    }
    int arity = space_rank ? space_rank : n;
    Type *f = check_function_arg(c, e->as.call.args[0], arity, elems, e->range);
    if (f->kind == T_ERROR)
        return set(e, TYPE_ERROR);
    Type *r = f->elem;
    if (r->kind == T_ERROR)
        return set(e, TYPE_ERROR);
    if (r->kind == T_INDEX_SPACE || r->kind == T_UNIT || (r->kind != T_ARRAY && type_contains_array(r))) {
        diag_error(c->diag, D_TYPE, e->as.call.args[0]->range,
                   "a map's function cannot return %s (arrays of tuples of arrays are not supported)",
                   tstr(c, r));
        return set(e, TYPE_ERROR);
    }
    Size dims[3];
    int rank = outer_rank;
    for (int d = 0; d < outer_rank; d++)
        dims[d] = outer[d];
    Type *elem = r;
    if (r->kind == T_ARRAY) {
        if (outer_rank + r->rank > 3) {
            diag_error(c->diag, D_RANK, e->range,
                       "this map would make an array of rank %d; arrays have rank 1 to 3",
                       outer_rank + r->rank);
            return set(e, TYPE_ERROR);
        }
        for (int d = 0; d < r->rank; d++)
            dims[rank++] = r->dims[d];
        elem = r->elem;
    }
    return set(e, type_array(c->arena, elem, rank, dims));
}

/* The operator argument opx of what (reduce, scan, reduce_by_index): an
 * 'op' declaration with a neutral element; NULL after a diagnostic. */
static Decl *check_op_arg(Checker *c, Expr *opx, const char *what)
{
    Decl *op = NULL;
    if (opx->kind == E_NAME) {
        Binding *local = lookup_local(c, opx->as.name.name);
        Decl *d = local ? NULL : program_find(c->program, opx->as.name.name);
        if (d && d->kind == DECL_OP)
            op = d;
        else if (!local && !d && find_builtin(opx->as.name.name) < 0) {
            if (!is_broken(c, opx->as.name.name))
                diag_error(c->diag, D_UNKNOWN_NAME, opx->range, "unknown operator '%s'", opx->as.name.name);
            return NULL;
        }
    }
    if (!op) {
        if (opx->kind == E_LAMBDA)
            opx->type = TYPE_ERROR;
        diag_error(c->diag, D_NO_NEUTRAL, opx->range,
                   "%s needs an operator with a neutral element, and this is not one", what);
        diag_note(c->diag, NO_RANGE,
                  "declare one: op add(a: f32, b: f32) -> f32 neutral 0.0 = a + b");
        return NULL;
    }
    opx->as.name.decl = op;
    opx->type = func_type(c, NULL, op, 2, op->param_types, op->result_type);
    if (!op->neutral) {
        diag_error(c->diag, D_NO_NEUTRAL, opx->range, "operator '%s' has no neutral element, so %s cannot use it",
                   op->name, what);
        diag_note(c->diag, op->name_range, "add 'neutral <value>' to the declaration of '%s'", op->name);
        return NULL;
    }
    if (!op->result_type || op->result_type->kind == T_ERROR)
        return NULL;
    CallEdge *edge = arena_alloc(c->arena, sizeof *edge);
    *edge = (CallEdge){c->current, op, opx->range, c->edges};
    c->edges = edge;
    return op;
}

/* An argument of what that must be a rank-1 array; TYPE_ERROR after a diagnostic. */
static Type *check_vector_arg(Checker *c, Expr *e, const char *what, const char *role)
{
    Type *t = check_array_arg(c, e, role);
    if (t->kind == T_ERROR || t->rank == 1)
        return t;
    diag_error(c->diag, D_RANK, e->range, "%s works over rank-1 arrays, and %s has rank %d", what, role, t->rank);
    diag_note(c->diag, NO_RANGE, "to apply %s to every row, map over the rows (map(|row| sort(row), xs) sorts each)",
              what);
    return TYPE_ERROR;
}

static Type *check_reduce_scan(Checker *c, Expr *e, Builtin b)
{
    Expr *opx = e->as.call.args[0];
    const char *what = builtin_name(b);
    Type *xs = check_array_arg(c, e->as.call.args[1], what);
    Decl *op = check_op_arg(c, opx, what);
    if (!op || xs->kind == T_ERROR)
        return set(e, TYPE_ERROR);
    if (xs->rank != 1) {
        diag_error(c->diag, D_RANK, e->as.call.args[1]->range,
                   "%s works over a rank-1 array, and this one has rank %d", what, xs->rank);
        diag_note(c->diag, NO_RANGE, "to %s every row, map over the rows: map(|row| %s(%s, row), xs)",
                  what, what, op->name);
        return set(e, TYPE_ERROR);
    }
    if (!type_equal(xs->elem, op->result_type)) {
        diag_error(c->diag, D_TYPE, e->as.call.args[1]->range,
                   "operator '%s' combines %s, but this array holds %s", op->name,
                   tstr(c, op->result_type), tstr(c, xs->elem));
        return set(e, TYPE_ERROR);
    }
    if (b == BUILTIN_REDUCE)
        return set(e, xs->elem);
    return set(e, type_array(c->arena, xs->elem, 1, xs->dims));
}

/* Two rank-1 arrays that one index runs over must agree in length. */
static bool same_length(Checker *c, Expr *second, const Type *a, const Type *b, const char *what)
{
    if (size_same(&a->dims[0], &b->dims[0]))
        return true;
    diag_error(c->diag, D_SIZE, second->range, "%s's arrays differ in length: this one has %s elements, the other %s",
               what, size_str(c, &b->dims[0]), size_str(c, &a->dims[0]));
    return false;
}

static bool sortable(const Type *t) { return t->kind == T_BOOL || type_is_numeric(t) || t->kind == T_F16; }

/* scatter, reduce_by_index, filter, partition, sort, sort_by_key */
static Type *check_toolbox(Checker *c, Expr *e, Builtin b)
{
    Expr **args = e->as.call.args;
    const char *what = builtin_name(b);
    switch (b) {
    case BUILTIN_SCATTER: case BUILTIN_REDUCE_BY_INDEX: {
        bool hist = b == BUILTIN_REDUCE_BY_INDEX;
        Type *dest = check_vector_arg(c, args[0], what, "the destination");
        Decl *op = hist ? check_op_arg(c, args[1], what) : NULL;
        Type *idx = check_vector_arg(c, args[1 + hist], what, "the indices");
        Type *vals = check_vector_arg(c, args[2 + hist], what, "the values");
        if (dest->kind == T_ERROR || idx->kind == T_ERROR || vals->kind == T_ERROR || (hist && !op))
            return set(e, TYPE_ERROR);
        if (!expect_type(c, args[1 + hist], idx->elem, TYPE_I32, "an index"))
            return set(e, TYPE_ERROR);
        if (!type_equal(vals->elem, dest->elem)) {
            diag_error(c->diag, D_TYPE, args[2 + hist]->range, "the values are %s, but the destination holds %s",
                       tstr(c, vals->elem), tstr(c, dest->elem));
            return set(e, TYPE_ERROR);
        }
        if (hist && !op->used_unordered) {
            op->used_unordered = true;
            op->unordered_use = e->range;
        }
        if (hist && !type_equal(op->result_type, dest->elem)) {
            diag_error(c->diag, D_TYPE, args[1]->range, "operator '%s' combines %s, but the destination holds %s",
                       op->name, tstr(c, op->result_type), tstr(c, dest->elem));
            return set(e, TYPE_ERROR);
        }
        if (!same_length(c, args[2 + hist], idx, vals, what))
            return set(e, TYPE_ERROR);
        return set(e, type_array(c->arena, dest->elem, 1, dest->dims));
    }
    case BUILTIN_FILTER: case BUILTIN_PARTITION: {
        Type *xs = check_vector_arg(c, args[1], what, "its array");
        if (xs->kind == T_ERROR) {
            if (args[0]->kind == E_LAMBDA)
                args[0]->type = TYPE_ERROR;
            return set(e, TYPE_ERROR);
        }
        Type *elem = xs->elem;
        Type *f = check_function_arg(c, args[0], 1, &elem, e->range);
        if (f->kind == T_ERROR || f->elem->kind == T_ERROR)
            return set(e, TYPE_ERROR);
        if (f->elem->kind != T_BOOL) {
            diag_error(c->diag, D_TYPE, args[0]->range, "%s's predicate must return bool, not %s", what,
                       tstr(c, f->elem));
            return set(e, TYPE_ERROR);
        }
        if (b == BUILTIN_FILTER) {
            Size any = {SIZE_ANY, 0, NULL};
            return set(e, type_array(c->arena, elem, 1, &any));
        }
        Type *fields[2] = {type_array(c->arena, elem, 1, xs->dims), TYPE_I32};
        return set(e, type_tuple(c->arena, 2, fields));
    }
    case BUILTIN_SORT: case BUILTIN_SORT_BY_KEY: {
        Type *keys = check_vector_arg(c, args[0], what, b == BUILTIN_SORT ? "its array" : "the keys");
        Type *vals = b == BUILTIN_SORT_BY_KEY ? check_vector_arg(c, args[1], what, "the values") : NULL;
        if (keys->kind == T_ERROR || (vals && vals->kind == T_ERROR))
            return set(e, TYPE_ERROR);
        if (!sortable(keys->elem)) {
            diag_error(c->diag, D_TYPE, args[0]->range, "%s sorts bool, integer and float keys, not %s", what,
                       tstr(c, keys->elem));
            diag_note(c->diag, NO_RANGE, "to sort records or tuples, sort_by_key on one of their fields");
            return set(e, TYPE_ERROR);
        }
        if (!vals)
            return set(e, keys);
        if (!same_length(c, args[1], keys, vals, what))
            return set(e, TYPE_ERROR);
        Type *fields[2] = {keys, vals};
        return set(e, type_tuple(c->arena, 2, fields));
    }
    default:
        return set(e, TYPE_ERROR);
    }
}

static bool float_like(const Type *t)
{
    return type_is_float(t) || (t->kind == T_VEC && (t->base == T_F32 || t->base == T_F64));
}

static Type *check_math(Checker *c, Expr *e, Builtin b, Type *hint)
{
    int n = e->as.call.count;
    Expr **args = e->as.call.args;
    Type *t[3];
    /* The first non-literal argument fixes the type the literals take. */
    int lead = 0;
    while (lead < n && is_flexible_literal(args[lead]))
        lead++;
    Type *h = lead < n ? NULL : hint;
    if (lead < n)
        h = check(c, args[lead], hint);
    for (int i = 0; i < n; i++) {
        if (i == lead)
            t[i] = h;
        else
            t[i] = check(c, args[i], b == BUILTIN_MIX && i == 2 ? scalar_part(h ? h : real_type(c)) : (h ? h : hint));
        if (t[i]->kind == T_ERROR)
            return set(e, TYPE_ERROR);
    }
    const char *name = builtin_name(b);
    Type *a = t[0];
    switch (b) {
    case BUILTIN_ABS:
        if (type_is_numeric(a) || a->kind == T_VEC)
            return set(e, a);
        break;
    case BUILTIN_MIN: case BUILTIN_MAX: case BUILTIN_CLAMP:
        if ((type_is_numeric(a) || a->kind == T_VEC)) {
            for (int i = 1; i < n; i++)
                if (!type_equal(t[i], a) && !(a->kind == T_VEC && t[i]->kind == a->base))
                    goto bad;
            return set(e, a);
        }
        break;
    case BUILTIN_ISNAN: case BUILTIN_ISINF: case BUILTIN_ISFINITE:
        if (type_is_float(a))
            return set(e, TYPE_BOOL);
        break;
    case BUILTIN_DOT: case BUILTIN_LENGTH:
        if (a->kind == T_VEC && float_like(a) && (n == 1 || type_equal(a, t[1])))
            return set(e, type_scalar(a->base));
        break;
    case BUILTIN_NORMALIZE:
        if (a->kind == T_VEC && float_like(a))
            return set(e, a);
        break;
    case BUILTIN_CROSS:
        if (a->kind == T_VEC && a->width == 3 && float_like(a) && type_equal(a, t[1]))
            return set(e, a);
        break;
    case BUILTIN_MIX:
        if (float_like(a) && type_equal(a, t[1]) && t[2]->kind == scalar_part(a)->kind)
            return set(e, a);
        break;
    default: /* elementwise float functions */
        if (float_like(a)) {
            for (int i = 1; i < n; i++)
                if (!type_equal(t[i], a))
                    goto bad;
            return set(e, a);
        }
        break;
    }
bad:
    diag_error(c->diag, D_TYPE, e->range, "%s cannot be applied to %s%s%s", name, tstr(c, a),
               n > 1 ? " and " : "", n > 1 ? tstr(c, t[1]) : "");
    f16_note(c, a);
    return set(e, TYPE_ERROR);
}

static Type *check_builtin(Checker *c, Expr *e, int index, Type *hint)
{
    Builtin b = builtins[index].builtin;
    int n = e->as.call.count;
    Expr **args = e->as.call.args;
    e->as.call.builtin = b;
    if (n < builtins[index].min_args || n > builtins[index].max_args) {
        if (builtins[index].min_args == builtins[index].max_args)
            diag_error(c->diag, D_ARITY, e->range, "%s takes %d argument%s, not %d", builtins[index].name,
                       builtins[index].min_args, builtins[index].min_args == 1 ? "" : "s", n);
        else
            diag_error(c->diag, D_ARITY, e->range, "%s takes %d to %d arguments, not %d",
                       builtins[index].name, builtins[index].min_args, builtins[index].max_args, n);
        return set(e, TYPE_ERROR);
    }
    switch (b) {
    case BUILTIN_MAP:
        return check_map(c, e);
    case BUILTIN_REDUCE: case BUILTIN_SCAN: case BUILTIN_EXSCAN:
        return check_reduce_scan(c, e, b);
    case BUILTIN_SCATTER: case BUILTIN_REDUCE_BY_INDEX: case BUILTIN_FILTER: case BUILTIN_PARTITION:
    case BUILTIN_SORT: case BUILTIN_SORT_BY_KEY:
        return check_toolbox(c, e, b);
    case BUILTIN_IOTA: {
        Size dims[3];
        for (int i = 0; i < n; i++) {
            Type *t = check(c, args[i], TYPE_I32);
            if (t->kind == T_ERROR)
                return set(e, TYPE_ERROR);
            if (!expect_type(c, args[i], t, TYPE_I32, "an extent"))
                return set(e, TYPE_ERROR);
            dims[i] = size_of_expr(args[i]);
        }
        if (n == 1)
            return set(e, type_array(c->arena, TYPE_I32, 1, dims));
        Type *t = arena_alloc(c->arena, sizeof *t);
        t->kind = T_INDEX_SPACE;
        t->rank = n;
        for (int i = 0; i < n; i++)
            t->dims[i] = dims[i];
        return set(e, t);
    }
    case BUILTIN_REPLICATE: {
        Type *t = check(c, args[0], TYPE_I32);
        Type *v = check(c, args[1], hint && hint->kind == T_ARRAY ? type_row(c->arena, hint) : NULL);
        if (t->kind == T_ERROR || v->kind == T_ERROR)
            return set(e, TYPE_ERROR);
        if (!expect_type(c, args[0], t, TYPE_I32, "the count"))
            return set(e, TYPE_ERROR);
        if (v->kind == T_FUNC || v->kind == T_INDEX_SPACE || (v->kind != T_ARRAY && type_contains_array(v))) {
            diag_error(c->diag, D_TYPE, args[1]->range, "cannot replicate a value of type %s", tstr(c, v));
            return set(e, TYPE_ERROR);
        }
        Size dims[3] = {size_of_expr(args[0])};
        if (v->kind != T_ARRAY)
            return set(e, type_array(c->arena, v, 1, dims));
        if (v->rank == 3) {
            diag_error(c->diag, D_RANK, e->range, "replicating a rank-3 array would make rank 4");
            return set(e, TYPE_ERROR);
        }
        for (int i = 0; i < v->rank; i++)
            dims[i + 1] = v->dims[i];
        return set(e, type_array(c->arena, v->elem, v->rank + 1, dims));
    }
    case BUILTIN_LEN: {
        Type *t = check_array_arg(c, args[0], "len's argument");
        return set(e, t->kind == T_ERROR ? t : TYPE_I32);
    }
    case BUILTIN_SAMPLE: {
        Type *v = check_array_arg(c, args[0], "the volume");
        Type *p = check(c, args[1], NULL);
        if (v->kind == T_ERROR || p->kind == T_ERROR)
            return set(e, TYPE_ERROR);
        if (v->rank != 3) {
            diag_error(c->diag, D_RANK, args[0]->range, "sample needs a rank-3 volume, and this array has rank %d",
                       v->rank);
            return set(e, TYPE_ERROR);
        }
        TypeKind k = v->elem->kind;
        if (k != T_U8 && k != T_U16 && k != T_F16 && k != T_F32 && k != T_F64) {
            diag_error(c->diag, D_TYPE, args[0]->range, "sample reads volumes of u8, u16, f16, f32 or f64, not %s",
                       tstr(c, v->elem));
            return set(e, TYPE_ERROR);
        }
        /* the position's precision is the weights' and the result's */
        if (!(p->kind == T_VEC && (p->base == T_F32 || p->base == T_F64) && p->width == 3)) {
            diag_error(c->diag, D_TYPE, args[1]->range, "the sample position must be an f32x3 or f64x3, found %s",
                       tstr(c, p));
            return set(e, TYPE_ERROR);
        }
        return set(e, type_scalar(p->base));
    }
    case BUILTIN_LOOKUP: {
        Type *tab = check_array_arg(c, args[0], "the table");
        if (tab->kind == T_ERROR)
            return set(e, TYPE_ERROR);
        /* the coordinate has the table's precision */
        Type *real = tab->rank == 1 && tab->elem->kind == T_VEC ? type_scalar(tab->elem->base)
                     : tab->rank == 1 && type_is_float(tab->elem) ? tab->elem : real_type(c);
        Type *x = check(c, args[1], real);
        if (x->kind == T_ERROR)
            return set(e, TYPE_ERROR);
        if (tab->rank != 1) {
            diag_error(c->diag, D_RANK, args[0]->range, "lookup needs a rank-1 table, and this array has rank %d",
                       tab->rank);
            return set(e, TYPE_ERROR);
        }
        if (!(type_is_float(tab->elem) || (tab->elem->kind == T_VEC && tab->elem->base != T_I32))) {
            diag_error(c->diag, D_TYPE, args[0]->range, "lookup tables hold f32, f64 or their vectors, not %s",
                       tstr(c, tab->elem));
            return set(e, TYPE_ERROR);
        }
        if (!expect_type(c, args[1], x, real, "the lookup coordinate"))
            return set(e, TYPE_ERROR);
        return set(e, tab->elem);
    }
    default:
        return check_math(c, e, b, hint);
    }
}

static Type *check_convert(Checker *c, Expr *e, Type *to)
{
    int n = e->as.call.count;
    Expr **args = e->as.call.args;
    e->as.call.builtin = BUILTIN_CONVERT;
    e->as.call.convert_to = to;
    if (to->kind == T_RECORD) {
        if (n != to->count) {
            diag_error(c->diag, D_ARITY, e->range, "record %s has %d fields, but %d values are given", to->name,
                       to->count, n);
            return set(e, TYPE_ERROR);
        }
        bool ok = true;
        for (int i = 0; i < n; i++) {
            Type *t = check(c, args[i], to->fields[i]);
            if (t->kind != T_ERROR && !type_equal(t, to->fields[i])) {
                diag_error(c->diag, D_TYPE, args[i]->range, "field '%s' of %s has type %s, but this value has type %s",
                           to->field_names[i], to->name, tstr(c, to->fields[i]), tstr(c, t));
                ok = false;
            }
        }
        return set(e, ok ? to : TYPE_ERROR);
    }
    if (to->kind == T_VEC) {
        Type *base = type_scalar(to->base);
        if (n == 1) {
            Type *t = check(c, args[0], base);
            if (t->kind == T_ERROR)
                return set(e, t);
            if (type_is_numeric(t) || (t->kind == T_VEC && t->width == to->width))
                return set(e, to);
            diag_error(c->diag, D_TYPE, args[0]->range, "cannot make %s from %s", tstr(c, to), tstr(c, t));
            return set(e, TYPE_ERROR);
        }
        if (n != to->width) {
            diag_error(c->diag, D_ARITY, e->range, "%s takes 1 or %d components, not %d", tstr(c, to), to->width, n);
            return set(e, TYPE_ERROR);
        }
        bool ok = true;
        for (int i = 0; i < n; i++) {
            Type *t = check(c, args[i], base);
            if (t->kind != T_ERROR && !expect_type(c, args[i], t, base, "this component"))
                ok = false;
        }
        return set(e, ok ? to : TYPE_ERROR);
    }
    if (n != 1) {
        diag_error(c->diag, D_ARITY, e->range, "conversion to %s takes 1 argument, not %d", tstr(c, to), n);
        return set(e, TYPE_ERROR);
    }
    /* A literal takes the target type, unless that would not fit: u8(300)
     * converts (wraps) an i32 300. */
    Type *hint = to->kind == T_BOOL ? NULL : to;
    if (args[0]->kind == E_INT && !args[0]->as.int_lit.suffix && !literal_fits(args[0]->as.int_lit.value, to->kind))
        hint = NULL;
    Type *t = check(c, args[0], hint);
    if (t->kind == T_ERROR)
        return set(e, t);
    bool scalar_to_scalar = (type_is_numeric(t) || t->kind == T_BOOL || t->kind == T_F16) &&
                            (type_is_numeric(to) || to->kind == T_BOOL || to->kind == T_F16);
    if (scalar_to_scalar && to->kind != T_TUPLE)
        return set(e, to);
    diag_error(c->diag, D_TYPE, e->range, "cannot convert %s to %s", tstr(c, t), tstr(c, to));
    return set(e, TYPE_ERROR);
}

/* Call of a user function: arguments are checked against the parameters,
 * the callee's extents are bound to the caller's, and the result's
 * extents are rewritten in the caller's terms. */
static Type *check_user_call(Checker *c, Expr *e, Decl *fn)
{
    int n = e->as.call.count;
    Expr **args = e->as.call.args;
    CallEdge *edge = arena_alloc(c->arena, sizeof *edge);
    *edge = (CallEdge){c->current, fn, e->range, c->edges};
    c->edges = edge;
    if (n != fn->param_count) {
        diag_error(c->diag, D_ARITY, e->range, "'%s' takes %d argument%s, but %d %s given", fn->name,
                   fn->param_count, fn->param_count == 1 ? "" : "s", n, n == 1 ? "is" : "are");
        diag_note(c->diag, fn->name_range, "'%s' is declared here", fn->name);
        for (int i = 0; i < n; i++)
            check(c, args[i], NULL);
        return set(e, TYPE_ERROR);
    }
    if (!fn->param_types)
        return set(e, TYPE_ERROR);
    typedef struct { Binding *var; Size size; int from; } Subst;
    Subst subst[64 * 3 + 64];
    int count = 0;
    bool ok = true;
    Type *arg_types[64];
    for (int i = 0; i < n; i++) {
        arg_types[i] = check(c, args[i], fn->param_types[i]);
        Type *want = fn->param_types[i];
        if (arg_types[i]->kind == T_ERROR || want->kind == T_ERROR) {
            ok = false;
            continue;
        }
        if (!type_equal(arg_types[i], want)) {
            if (want->kind == T_ARRAY && arg_types[i]->kind == T_ARRAY && want->rank != arg_types[i]->rank)
                diag_error(c->diag, D_RANK, args[i]->range,
                           "argument %d of '%s' must have rank %d, and this one has rank %d", i + 1,
                           fn->name, want->rank, arg_types[i]->rank);
            else
                diag_error(c->diag, D_TYPE, args[i]->range, "argument %d of '%s' has type %s, expected %s", i + 1,
                           fn->name, tstr(c, arg_types[i]), tstr(c, want));
            ok = false;
            continue;
        }
        if (want->kind == T_I32 && fn->params[i].binding)
            subst[count++] = (Subst){fn->params[i].binding, size_of_expr(args[i]), i};
    }
    if (!ok)
        return set(e, TYPE_ERROR);
    for (int i = 0; i < n; i++) {
        Type *want = fn->param_types[i], *got = arg_types[i];
        if (want->kind != T_ARRAY)
            continue;
        for (int d = 0; d < want->rank; d++) {
            const Size *w = &want->dims[d], *g = &got->dims[d];
            if (w->kind == SIZE_CONST) {
                if (!size_same(w, g)) {
                    diag_error(c->diag, D_SIZE, args[i]->range,
                               "argument %d of '%s' has extent %s in dimension %d, expected %s", i + 1,
                               fn->name, size_str(c, g), d + 1, size_str(c, w));
                    ok = false;
                }
                continue;
            }
            if (w->kind != SIZE_VAR)
                continue;
            int k = 0;
            while (k < count && subst[k].var != w->var)
                k++;
            if (k == count) {
                subst[count++] = (Subst){w->var, *g, i};
            } else if (!size_same(&subst[k].size, g)) {
                diag_error(c->diag, D_SIZE, args[i]->range,
                           "argument %d of '%s' has extent %s in dimension %d, but '%s' is %s from argument %d",
                           i + 1, fn->name, size_str(c, g), d + 1, w->var->name,
                           size_str(c, &subst[k].size), subst[k].from + 1);
                diag_note(c->diag, fn->name_range, "'%s' is declared here", fn->name);
                ok = false;
            } else if (!size_known(&subst[k].size)) {
                subst[k].size = *g;
            }
        }
    }
    if (!ok)
        return set(e, TYPE_ERROR);
    Type *r = fn->result_type;
    if (r->kind != T_ARRAY)
        return set(e, r);
    Size dims[3];
    for (int d = 0; d < r->rank; d++) {
        dims[d] = r->dims[d];
        if (dims[d].kind == SIZE_VAR) {
            dims[d] = (Size){SIZE_ANY, 0, NULL};
            for (int k = 0; k < count; k++)
                if (subst[k].var == r->dims[d].var)
                    dims[d] = subst[k].size;
        }
    }
    return set(e, type_array(c->arena, r->elem, r->rank, dims));
}

static Type *check_call(Checker *c, Expr *e, Type *hint)
{
    Expr *callee = e->as.call.callee;
    int n = e->as.call.count;
    if (callee->kind == E_NAME && !lookup_local(c, callee->as.name.name)) {
        const char *name = callee->as.name.name;
        Type *conv = named_builtin_type(c, name);
        if (conv)
            return check_convert(c, e, conv);
        Decl *d = program_find(c->program, name);
        if (d) {
            callee->as.name.decl = d;
            if (d->kind == DECL_TYPE) {
                if (!d->type)
                    return set(e, TYPE_ERROR);
                return check_convert(c, e, d->type);
            }
            if (d->kind == DECL_CONST) {
                diag_error(c->diag, D_TYPE, callee->range, "'%s' is a constant, not a function", name);
                return set(e, TYPE_ERROR);
            }
            return check_user_call(c, e, d);
        }
        int b = find_builtin(name);
        if (b >= 0)
            return check_builtin(c, e, b, hint);
        if (!is_broken(c, name))
            diag_error(c->diag, D_UNKNOWN_NAME, callee->range, "unknown function '%s'", name);
        for (int i = 0; i < n; i++)
            if (e->as.call.args[i]->kind != E_LAMBDA)
                check(c, e->as.call.args[i], NULL);
        return set(e, TYPE_ERROR);
    }
    /* Calling a function value (a let-bound lambda). */
    Type *f = check(c, callee, NULL);
    if (f->kind == T_ERROR)
        return set(e, f);
    if (f->kind != T_FUNC) {
        diag_error(c->diag, D_TYPE, callee->range, "a value of type %s cannot be called", tstr(c, f));
        return set(e, TYPE_ERROR);
    }
    if (n != f->count) {
        diag_error(c->diag, D_ARITY, e->range, "this function takes %d argument%s, but %d %s given", f->count,
                   f->count == 1 ? "" : "s", n, n == 1 ? "is" : "are");
        return set(e, TYPE_ERROR);
    }
    for (int i = 0; i < n; i++) {
        Type *t = check(c, e->as.call.args[i], f->fields[i]);
        if (t->kind == T_ERROR)
            return set(e, t);
        if (!expect_type(c, e->as.call.args[i], t, f->fields[i], "this argument"))
            return set(e, TYPE_ERROR);
    }
    return set(e, f->elem);
}

static bool constant_index(const Expr *e, int64_t *value)
{
    if (e->kind == E_INT) {
        *value = e->as.int_lit.value > INT64_MAX ? INT64_MAX : (int64_t)e->as.int_lit.value;
        return true;
    }
    if (e->kind == E_UNARY && e->as.unary.op == TOK_MINUS && e->as.unary.operand->kind == E_INT) {
        *value = -(int64_t)(e->as.unary.operand->as.int_lit.value & INT64_MAX);
        return true;
    }
    return false;
}

static Type *check_index(Checker *c, Expr *e)
{
    Type *base = check(c, e->as.index.base, NULL);
    Type *it = check(c, e->as.index.index, TYPE_I32);
    if (base->kind == T_ERROR || it->kind == T_ERROR)
        return set(e, TYPE_ERROR);
    if (base->kind != T_ARRAY) {
        diag_error(c->diag, D_TYPE, e->as.index.base->range, "only arrays can be indexed, and this is %s",
                   tstr(c, base));
        if (base->kind == T_VEC || base->kind == T_TUPLE)
            diag_note(c->diag, NO_RANGE, "use .x, .y, ... or .0, .1, ... for components");
        return set(e, TYPE_ERROR);
    }
    if (it->kind != T_I32 && it->kind != T_I64) {
        diag_error(c->diag, D_TYPE, e->as.index.index->range, "an index must be i32 or i64, found %s",
                   tstr(c, it));
        return set(e, TYPE_ERROR);
    }
    int64_t v;
    if (constant_index(e->as.index.index, &v)) {
        const Size *s = &base->dims[0];
        if (v < 0 || (s->kind == SIZE_CONST && v >= s->value)) {
            if (s->kind == SIZE_CONST)
                diag_error(c->diag, D_INDEX_RANGE, e->as.index.index->range,
                           "index %lld is out of range for an array of %lld elements", (long long)v,
                           (long long)s->value);
            else
                diag_error(c->diag, D_INDEX_RANGE, e->as.index.index->range,
                           "index %lld is out of range (indices start at 0)", (long long)v);
            return set(e, TYPE_ERROR);
        }
    }
    return set(e, type_row(c->arena, base));
}

static Type *check_field(Checker *c, Expr *e)
{
    Type *base = check(c, e->as.field.base, NULL);
    if (base->kind == T_ERROR)
        return set(e, base);
    const char *name = e->as.field.name;
    Range where = e->as.field.name_range;
    if (base->kind == T_VEC) {
        int pos = e->as.field.position;
        if (name) {
            static const char *const xyzw = "xyzw", *const rgba = "rgba";
            const char *p = strlen(name) == 1 ? strchr(xyzw, name[0]) : NULL;
            const char *q = strlen(name) == 1 ? strchr(rgba, name[0]) : NULL;
            if (!p && !q) {
                diag_error(c->diag, D_UNKNOWN_NAME, where, "vectors have components x, y, z, w (or r, g, b, a), not '%s'",
                           name);
                return set(e, TYPE_ERROR);
            }
            pos = p ? (int)(p - xyzw) : (int)(q - rgba);
        }
        if (pos >= base->width) {
            diag_error(c->diag, D_INDEX_RANGE, where, "component %d is out of range for %s", pos, tstr(c, base));
            return set(e, TYPE_ERROR);
        }
        e->as.field.position = pos;
        return set(e, type_scalar(base->base));
    }
    if (base->kind == T_TUPLE || base->kind == T_RECORD) {
        int pos = e->as.field.position;
        if (name) {
            pos = -1;
            if (base->kind == T_RECORD)
                for (int i = 0; i < base->count; i++)
                    if (strcmp(base->field_names[i], name) == 0)
                        pos = i;
            if (pos < 0) {
                diag_error(c->diag, D_UNKNOWN_NAME, where, "%s has no field '%s'", tstr(c, base), name);
                return set(e, TYPE_ERROR);
            }
        }
        if (pos >= base->count) {
            diag_error(c->diag, D_INDEX_RANGE, where, "position %d is out of range for %s, which has %d fields",
                       pos, tstr(c, base), base->count);
            return set(e, TYPE_ERROR);
        }
        e->as.field.position = pos;
        return set(e, base->fields[pos]);
    }
    diag_error(c->diag, D_TYPE, where, "a value of type %s has no fields", tstr(c, base));
    return set(e, TYPE_ERROR);
}

static Type *check_block(Checker *c, Expr *e, Type *hint)
{
    ScopeEntry *saved = c->scope;
    for (int i = 0; i < e->as.block.count; i++) {
        Expr *v = e->as.block.values[i];
        Pattern *pat = e->as.block.patterns[i];
        Type *t = v->kind == E_LAMBDA ? check_lambda(c, v, 0, NULL, v->range) : check(c, v, NULL);
        if (t->kind == T_INDEX_SPACE) {
            diag_error(c->diag, D_TYPE, v->range, "an index space can only be mapped over, not bound to a name");
            t = TYPE_ERROR;
        }
        if (t->kind == T_FUNC && pat->kind != PAT_NAME) {
            diag_error(c->diag, D_TYPE, pat->range, "a function can only be bound to a single name");
            t = TYPE_ERROR;
        }
        bind_pattern(c, pat, t);
    }
    Type *r = check(c, e->as.block.result, hint);
    c->scope = saved;
    return set(e, r);
}

static Type *check_loop(Checker *c, Expr *e)
{
    Type *init = check(c, e->as.loop.init, NULL);
    Type *count = check(c, e->as.loop.count, TYPE_I32);
    if (count->kind != T_ERROR)
        expect_type(c, e->as.loop.count, count, TYPE_I32, "the loop count");
    if (init->kind == T_FUNC || init->kind == T_INDEX_SPACE) {
        diag_error(c->diag, D_TYPE, e->as.loop.init->range, "a loop's state cannot be %s", tstr(c, init));
        init = TYPE_ERROR;
    }
    ScopeEntry *saved = c->scope;
    bind_pattern(c, e->as.loop.state, init);
    e->as.loop.index = bind(c, e->as.loop.index_name, e->as.loop.index_range, TYPE_I32);
    Type *body = check(c, e->as.loop.body, init);
    c->scope = saved;
    if (init->kind == T_ERROR || body->kind == T_ERROR)
        return set(e, TYPE_ERROR);
    if (!type_equal(body, init)) {
        diag_error(c->diag, D_TYPE, e->as.loop.body->range,
                   "the loop body gives %s, but the loop state has type %s", tstr(c, body), tstr(c, init));
        return set(e, TYPE_ERROR);
    }
    if (!check_extents(c, e->as.loop.body->range, body, init, "the loop body's result"))
        return set(e, TYPE_ERROR);
    return set(e, init);
}

static Type *check_list(Checker *c, Expr *e, Type *hint)
{
    int n = e->as.list.count;
    if (e->kind == E_TUPLE) {
        if (n > DSL_MAX_FIELDS) {
            diag_error(c->diag, D_TYPE, e->as.list.items[DSL_MAX_FIELDS]->range, "tuples have at most %d fields",
                       DSL_MAX_FIELDS);
            return set(e, TYPE_ERROR);
        }
        Type **fields = arena_alloc(c->arena, sizeof(Type *) * (size_t)n);
        bool ok = true;
        for (int i = 0; i < n; i++) {
            Type *h = hint && hint->kind == T_TUPLE && hint->count == n ? hint->fields[i] : NULL;
            fields[i] = check(c, e->as.list.items[i], h);
            if (fields[i]->kind == T_FUNC || fields[i]->kind == T_INDEX_SPACE) {
                diag_error(c->diag, D_TYPE, e->as.list.items[i]->range, "a tuple cannot hold %s",
                           tstr(c, fields[i]));
                ok = false;
            }
            ok &= fields[i]->kind != T_ERROR;
        }
        return set(e, ok ? type_tuple(c->arena, n, fields) : TYPE_ERROR);
    }
    /* Array literal. */
    Type *elem_hint = hint && hint->kind == T_ARRAY ? type_row(c->arena, hint) : NULL;
    if (n == 0) {
        if (elem_hint)
            return set(e, hint);
        diag_error(c->diag, D_INFER, e->range, "the element type of an empty array cannot be inferred");
        return set(e, TYPE_ERROR);
    }
    Type *first = NULL;
    bool ok = true;
    for (int i = 0; i < n; i++) {
        Expr *item = e->as.list.items[i];
        Type *t = check(c, item, first ? first : elem_hint);
        if (t->kind == T_ERROR) {
            ok = false;
            continue;
        }
        if (!first) {
            first = t;
            if (t->kind == T_FUNC || t->kind == T_INDEX_SPACE || (t->kind != T_ARRAY && type_contains_array(t))) {
                diag_error(c->diag, D_TYPE, item->range, "an array cannot hold %s", tstr(c, t));
                return set(e, TYPE_ERROR);
            }
        } else if (!type_equal(t, first)) {
            diag_error(c->diag, D_TYPE, item->range, "array element %d has type %s, but the first has type %s", i,
                       tstr(c, t), tstr(c, first));
            ok = false;
        } else if (!check_extents(c, item->range, t, first, "this row")) {
            ok = false;
        }
    }
    if (!ok || !first)
        return set(e, TYPE_ERROR);
    Size dims[3] = {{SIZE_CONST, n, NULL}};
    if (first->kind != T_ARRAY)
        return set(e, type_array(c->arena, first, 1, dims));
    if (first->rank == 3) {
        diag_error(c->diag, D_RANK, e->range, "this array literal would have rank 4; arrays have rank 1 to 3");
        return set(e, TYPE_ERROR);
    }
    for (int i = 0; i < first->rank; i++)
        dims[i + 1] = first->dims[i];
    return set(e, type_array(c->arena, first->elem, first->rank + 1, dims));
}

static Type *check(Checker *c, Expr *e, Type *hint)
{
    switch (e->kind) {
    case E_INT: {
        Type *t = e->as.int_lit.suffix ? suffix_type(c, e->as.int_lit.suffix)
                  : hint && (type_is_numeric(hint) || hint->kind == T_F16) ? hint : TYPE_I32;
        if (t->kind == T_ERROR) {
            diag_error(c->diag, D_TYPE, e->range, "'%s' is not an integer suffix (use i32, i64, u8 or u16)",
                       e->as.int_lit.suffix);
            return set(e, t);
        }
        if (!literal_fits(e->as.int_lit.value, t->kind)) {
            diag_error(c->diag, D_TYPE, e->range, "integer literal %llu does not fit in %s",
                       (unsigned long long)e->as.int_lit.value, tstr(c, t));
            return set(e, TYPE_ERROR);
        }
        return set(e, t);
    }
    case E_FLOAT: {
        Type *t = e->as.float_lit.suffix ? suffix_type(c, e->as.float_lit.suffix)
                  : hint && (type_is_float(hint) || hint->kind == T_F16) ? hint : real_type(c);
        if (!isfinite(e->as.float_lit.value)) {
            diag_error(c->diag, D_TYPE, e->range, "float literal is too large");
            return set(e, TYPE_ERROR);
        }
        if (t->kind == T_F32 && fabs(e->as.float_lit.value) > 3.4028234663852886e38) {
            diag_error(c->diag, D_TYPE, e->range, "float literal does not fit in f32 (write the suffix f64)");
            return set(e, TYPE_ERROR);
        }
        return set(e, t);
    }
    case E_BOOL:
        return set(e, TYPE_BOOL);
    case E_NAME: {
        const char *name = e->as.name.name;
        Binding *b = lookup_local(c, name);
        if (b) {
            e->as.name.binding = b;
            return set(e, b->type);
        }
        Decl *d = program_find(c->program, name);
        if (d) {
            e->as.name.decl = d;
            if (d->kind == DECL_CONST) {
                if (!d->type && !d->checked) {
                    diag_error(c->diag, D_UNKNOWN_NAME, e->range,
                               "constant '%s' is used before its declaration", name);
                    return set(e, TYPE_ERROR);
                }
                return set(e, d->type ? d->type : TYPE_ERROR);
            }
            if (d->kind == DECL_TYPE) {
                diag_error(c->diag, D_TYPE, e->range, "'%s' is a type, not a value", name);
                return set(e, TYPE_ERROR);
            }
            if (!d->param_types)
                return set(e, TYPE_ERROR);
            return set(e, func_type(c, NULL, d, d->param_count, d->param_types, d->result_type));
        }
        if (find_builtin(name) >= 0 || named_builtin_type(c, name)) {
            diag_error(c->diag, D_TYPE, e->range, "'%s' is a builtin and must be called with arguments", name);
            return set(e, TYPE_ERROR);
        }
        if (!is_broken(c, name))
            diag_error(c->diag, D_UNKNOWN_NAME, e->range, "unknown name '%s'", name);
        return set(e, TYPE_ERROR);
    }
    case E_UNARY:
        return check_unary(c, e, hint);
    case E_BINARY:
        return check_binary(c, e, hint);
    case E_CALL:
        return check_call(c, e, hint);
    case E_INDEX:
        return check_index(c, e);
    case E_FIELD:
        return check_field(c, e);
    case E_TUPLE:
    case E_ARRAY_LIT:
        return check_list(c, e, hint);
    case E_IF: {
        Type *cond = check(c, e->as.if_.cond, TYPE_BOOL);
        if (cond->kind != T_ERROR)
            expect_type(c, e->as.if_.cond, cond, TYPE_BOOL, "the condition");
        Type *a = check(c, e->as.if_.then_branch, hint);
        Type *b = check(c, e->as.if_.else_branch, a->kind == T_ERROR ? hint : a);
        if (a->kind == T_ERROR || b->kind == T_ERROR)
            return set(e, TYPE_ERROR);
        if (a->kind == T_FUNC || a->kind == T_INDEX_SPACE) {
            diag_error(c->diag, D_TYPE, e->range, "'if' cannot choose between values of type %s", tstr(c, a));
            return set(e, TYPE_ERROR);
        }
        if (!type_equal(a, b)) {
            diag_error(c->diag, D_TYPE, e->as.if_.else_branch->range,
                       "the branches of 'if' differ: %s and %s", tstr(c, a), tstr(c, b));
            return set(e, TYPE_ERROR);
        }
        if (a->kind == T_ARRAY) {
            /* Extents that differ between branches are known only at run time. */
            Type *r = type_array(c->arena, a->elem, a->rank, a->dims);
            for (int i = 0; i < a->rank; i++)
                if (!size_same(&a->dims[i], &b->dims[i]) || !size_known(&b->dims[i]))
                    r->dims[i] = (Size){SIZE_ANY, 0, NULL};
            return set(e, r);
        }
        return set(e, a);
    }
    case E_LAMBDA:
        return check_lambda(c, e, 0, NULL, e->range);
    case E_BLOCK:
        return check_block(c, e, hint);
    case E_LOOP:
        return check_loop(c, e);
    case E_WILDCARD:
        diag_error(c->diag, D_SYNTAX, e->range, "'_' is only allowed in an absorbing pattern");
        return set(e, TYPE_ERROR);
    }
    DIAG_ICE(c->diag, "unknown expression kind %d", (int)e->kind);
    return set(e, TYPE_ERROR);
}

/* ---- declarations ---- */

static void check_signature(Checker *c, Decl *d)
{
    c->current = d;
    c->scope = NULL;
    d->param_types = arena_alloc(c->arena, sizeof(Type *) * (size_t)(d->param_count + 1));
    for (int i = 0; i < d->param_count; i++) {
        Param *p = &d->params[i];
        for (int j = 0; j < i; j++)
            if (strcmp(d->params[j].name, p->name) == 0)
                diag_error(c->diag, D_DUPLICATE, p->range, "parameter '%s' appears twice", p->name);
        Type *t = resolve_type(c, p->type, SIZES_INTRODUCE, i);
        d->param_types[i] = t;
        Binding *existing = lookup_local(c, p->name);
        if (existing && existing->is_size) {
            /* fn f(x: [n]f32, n: i32) -- the parameter is the size itself. */
            diag_error(c->diag, D_DUPLICATE, p->range,
                       "'%s' is already the size of an earlier parameter; declare it first", p->name);
        }
        p->binding = bind(c, p->name, p->range, t);
    }
    d->result_type = resolve_type(c, d->result_type_expr, SIZES_REFERENCE, -1);
    if (d->result_type->kind == T_INDEX_SPACE || d->result_type->kind == T_FUNC)
        d->result_type = TYPE_ERROR;
    if (d->kind == DECL_OP) {
        bool shape_ok = d->param_count == 2 && type_equal(d->param_types[0], d->param_types[1]) &&
                        type_equal(d->param_types[0], d->result_type);
        if (!shape_ok) {
            diag_error(c->diag, D_OPERATOR, d->name_range,
                       "operator '%s' must take two values of one type and return that type", d->name);
            d->result_type = TYPE_ERROR;
        } else if (type_contains_array(d->result_type)) {
            diag_error(c->diag, D_OPERATOR, d->name_range,
                       "operator '%s' combines arrays; operators combine scalars, vectors and tuples", d->name);
            d->result_type = TYPE_ERROR;
        }
    }
}

static bool absorbing_pattern(Checker *c, Expr *e, Type *t)
{
    if (e->kind == E_WILDCARD) {
        e->type = t;
        return true;
    }
    if (e->kind == E_TUPLE && t->kind == T_TUPLE && e->as.list.count == t->count) {
        bool ok = true;
        for (int i = 0; i < t->count; i++)
            ok &= absorbing_pattern(c, e->as.list.items[i], t->fields[i]);
        e->type = t;
        return ok;
    }
    Type *got = check(c, e, t);
    if (got->kind == T_ERROR)
        return false;
    return expect_type(c, e, got, t, "the absorbing element");
}

static void check_body(Checker *c, Decl *d)
{
    c->current = d;
    /* Re-enter the parameters' scope. */
    c->scope = NULL;
    for (int i = 0; i < d->size_binding_count; i++) {
        ScopeEntry *e = arena_alloc(c->arena, sizeof *e);
        *e = (ScopeEntry){d->size_bindings[i]->name, d->size_bindings[i], c->scope};
        c->scope = e;
    }
    for (int i = 0; i < d->param_count; i++) {
        ScopeEntry *e = arena_alloc(c->arena, sizeof *e);
        *e = (ScopeEntry){d->params[i].name, d->params[i].binding, c->scope};
        c->scope = e;
    }
    Type *r = check(c, d->body, d->result_type);
    if (r->kind != T_ERROR && d->result_type->kind != T_ERROR) {
        if (!type_equal(r, d->result_type)) {
            if (r->kind == T_ARRAY && d->result_type->kind == T_ARRAY)
                diag_error(c->diag, D_RANK, d->body->range, "'%s' returns an array of rank %d, declared rank %d",
                           d->name, r->rank, d->result_type->rank);
            else
                diag_error(c->diag, D_TYPE, d->body->range, "'%s' returns %s, but its declared result is %s", d->name,
                           tstr(c, r), tstr(c, d->result_type));
        } else {
            check_extents(c, d->body->range, r, d->result_type, "the result");
        }
    }
    if (d->kind == DECL_OP && d->result_type->kind != T_ERROR) {
        c->scope = NULL; /* neutral and absorbing elements are constants */
        if (d->neutral) {
            Type *t = check(c, d->neutral, d->result_type);
            if (t->kind != T_ERROR)
                expect_type(c, d->neutral, t, d->result_type, "the neutral element");
        }
        if (d->absorbing)
            absorbing_pattern(c, d->absorbing, d->result_type);
        if (d->tolerance) {
            Type *t = check(c, d->tolerance, TYPE_F64);
            if (t->kind != T_ERROR && !type_is_float(t))
                diag_error(c->diag, D_TYPE, d->tolerance->range, "the tolerance must be a float, not %s",
                           tstr(c, t));
        }
    }
}

/* Reports each cycle in the call graph once, at the call that closes it. */
static void check_recursion(Checker *c)
{
    int n = c->program->count;
    int *state = calloc((size_t)n, sizeof(int)); /* 0 new, 1 on stack, 2 done */
    int *stack = calloc((size_t)n, sizeof(int));
    CallEdge **iter = calloc((size_t)n, sizeof(CallEdge *));
    if (!state || !stack || !iter)
        dsl_out_of_memory();
    for (int root = 0; root < n; root++) {
        if (state[root])
            continue;
        int top = 0;
        stack[top++] = root;
        state[root] = 1;
        iter[root] = c->edges;
        while (top) {
            int u = stack[top - 1];
            CallEdge *e = iter[u];
            while (e && e->caller != c->program->decls[u])
                e = e->next;
            if (!e) {
                state[u] = 2;
                top--;
                continue;
            }
            iter[u] = e->next;
            int v = e->callee->index;
            if (state[v] == 1) {
                if (v == u)
                    diag_error(c->diag, D_RECURSION, e->range, "'%s' calls itself; dpp functions cannot recurse",
                               e->callee->name);
                else
                    diag_error(c->diag, D_RECURSION, e->range,
                               "this call makes '%s' recursive (through '%s'); dpp functions cannot recurse",
                               e->callee->name, e->caller->name);
                diag_note(c->diag, NO_RANGE, "a loop (loop (s = init) for i < n do ...) expresses repetition");
            } else if (state[v] == 0) {
                state[v] = 1;
                iter[v] = c->edges;
                stack[top++] = v;
            }
        }
    }
    free(state);
    free(stack);
    free(iter);
}

bool check_program(Arena *arena, Program *program, Diag *diag)
{
    int errors_before = diag->error_count;
    Checker c = {arena, diag, program, NULL, NULL, NULL};
    /* Names are unique across declarations and distinct from builtins. */
    for (int i = 0; i < program->count; i++) {
        Decl *d = program->decls[i];
        Decl *first = program_find(program, d->name);
        if (first != d) {
            diag_error(diag, D_DUPLICATE, d->name_range, "'%s' is already defined", d->name);
            diag_note(diag, first->name_range, "first defined here");
        } else if (find_builtin(d->name) >= 0 || named_builtin_type(&c, d->name)) {
            diag_error(diag, D_DUPLICATE, d->name_range, "'%s' is the name of a builtin", d->name);
        }
    }
    /* Types in order of declaration. */
    for (int i = 0; i < program->count; i++) {
        Decl *d = program->decls[i];
        if (d->kind != DECL_TYPE)
            continue;
        c.current = d;
        c.scope = NULL;
        TypeExpr *te = d->type_def;
        if (te->kind == TE_RECORD) {
            Type *t = arena_alloc(arena, sizeof *t);
            t->kind = T_RECORD;
            t->name = d->name;
            t->count = te->count;
            t->fields = arena_alloc(arena, sizeof(Type *) * (size_t)(te->count + 1));
            t->field_names = te->names;
            bool ok = true;
            for (int f = 0; f < te->count; f++) {
                for (int g = 0; g < f; g++)
                    if (strcmp(te->names[f], te->names[g]) == 0) {
                        diag_error(diag, D_DUPLICATE, te->name_ranges[f], "field '%s' appears twice", te->names[f]);
                        ok = false;
                    }
                t->fields[f] = resolve_type(&c, te->items[f], SIZES_REFERENCE, -1);
                if (t->fields[f]->kind == T_ERROR)
                    ok = false;
                else if (type_contains_array(t->fields[f])) {
                    diag_error(diag, D_TYPE, te->items[f]->range, "record fields cannot be arrays");
                    ok = false;
                }
            }
            d->type = ok ? t : TYPE_ERROR;
        } else {
            d->type = resolve_type(&c, te, SIZES_REFERENCE, -1);
            if (d->type->kind == T_ARRAY) {
                diag_error(diag, D_TYPE, te->range, "a type alias cannot name an array type; write the array type out");
                d->type = TYPE_ERROR;
            }
        }
        bind_alias(&c, d);
    }
    for (int i = 0; i < program->type_binding_count; i++) {
        const TypeBinding *b = &program->type_bindings[i];
        Decl *d = program_find(program, b->alias);
        if (d && d->kind == DECL_CONST)
            bind_const(&c, d, b);
        else if (!d || d->kind != DECL_TYPE)
            diag_error(diag, D_UNKNOWN_NAME, NO_RANGE, "type binding %s=%s: the program declares no type alias or "
                       "constant '%s'", b->alias, b->type, b->alias);
    }
    /* Every signature before any body, so calls can be checked in any order. */
    for (int i = 0; i < program->count; i++) {
        Decl *d = program->decls[i];
        if (d->kind == DECL_FN || d->kind == DECL_OP || d->kind == DECL_ENTRY)
            check_signature(&c, d);
    }
    /* Constants in order (they may call functions), then every body. */
    for (int i = 0; i < program->count; i++) {
        Decl *d = program->decls[i];
        if (d->kind != DECL_CONST)
            continue;
        c.current = d;
        c.scope = NULL;
        Type *want = d->result_type_expr ? resolve_type(&c, d->result_type_expr, SIZES_REFERENCE, -1) : NULL;
        Type *t = check(&c, d->body, want);
        if (want && t->kind != T_ERROR && !expect_type(&c, d->body, t, want, "the constant"))
            t = TYPE_ERROR;
        if (t->kind == T_FUNC || t->kind == T_INDEX_SPACE) {
            diag_error(diag, D_TYPE, d->body->range, "a constant cannot be %s", tstr(&c, t));
            t = TYPE_ERROR;
        }
        d->type = t;
        d->result_type = t;
        d->checked = true;
    }
    for (int i = 0; i < program->count; i++) {
        Decl *d = program->decls[i];
        if (d->kind == DECL_FN || d->kind == DECL_OP || d->kind == DECL_ENTRY)
            check_body(&c, d);
        d->checked = true;
    }
    check_recursion(&c);
    return diag->error_count == errors_before;
}
