/* emit_c.c: kernels as C source.
 *
 * One printer for both dialects: the C dialect is compiled by Clang for the
 * CPU; the CUDA dialect (next) differs in the prelude and in how the
 * parallel element loop is written, not in how a functor is printed.
 *
 * Every kernel is a function over a range [begin, end) of its flattened
 * parallel index space, run by one task:
 *   void k<N>_run(int64_t begin, int64_t end, int64_t chunk, const dpp_host *S,
 *                 void *const *B, char *scratch, int64_t *status, int64_t *counts)
 * S holds host scalars (parameters, extents, loop indices), B one pointer
 * per IR node (its buffer, or NULL), scratch one record per chunk for
 * partial reductions and scan carries.  Kernels over one long segment also
 * have k<N>_up (scan: the chunk's total), k<N>_mid (carries in chunk
 * order), k<N>_finish (partials combined in chunk order) and k<N>_scratch.
 */
#include "compiler.h"

#include <inttypes.h>
#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>

typedef struct {
    char *data;
    size_t len, cap;
} Buf;

static void bvprintf(Buf *b, const char *fmt, va_list ap)
{
    va_list copy;
    va_copy(copy, ap);
    int n = vsnprintf(NULL, 0, fmt, copy);
    va_end(copy);
    if (n < 0)
        return;
    if (b->len + (size_t)n + 1 > b->cap) {
        size_t cap = b->cap ? b->cap : 256;
        while (cap < b->len + (size_t)n + 1)
            cap *= 2;
        char *grown = realloc(b->data, cap);
        if (!grown)
            abort();
        b->data = grown;
        b->cap = cap;
    }
    vsnprintf(b->data + b->len, (size_t)n + 1, fmt, ap);
    b->len += (size_t)n;
}

static void bprintf(Buf *b, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void bprintf(Buf *b, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    bvprintf(b, fmt, ap);
    va_end(ap);
}

static void bappend(Buf *b, const Buf *src)
{
    if (src->len)
        bprintf(b, "%s", src->data);
}

static void bfree(Buf *b)
{
    free(b->data);
    *b = (Buf){0};
}

/* A C block being built: a loop of the nest, or an if branch. */
typedef struct {
    Buf decls; /* before the loop opens (accumulators) */
    Buf body;
    Buf post;  /* after it closes (stores of reductions) */
    int loop;  /* kernel loop, or -1 */
    int scope_mark;
    int early_reduce; /* node id of a reduce that may stop this loop early, or -1 */
} Block;

typedef struct {
    const IrProgram *ir;
    Dialect dialect;
    bool debug;
    Buf types;
    int ntypes;
    const char **type_keys;
    const char **type_names;
    /* the kernel being printed */
    const IrKernel *k;
    bool up;           /* printing the scan's up phase */
    bool reduce_shape; /* printing a CUDA reduce kernel (CUDA_REDUCE) */
    bool *in_up;       /* per kernel node: needed by the up phase */
    Block blocks[IR_MAX_AXES + 64];
    int depth;
    int *scope;        /* defined variables, innermost last */
    /* per variable: the value of the let whose body is being emitted; the
     * variable is defined where it is first used, so a let that only one
     * branch of an if reads is computed in that branch alone */
    const IrExpr **let_value;
    int nscope, scope_cap;
    int scope_floor;   /* variables below it are hidden (a recomputation's block) */
    bool *emitted;     /* per node id, in this phase */
    bool *uses_buffer; /* per node id */
    int tmp;
    Buf *cur;          /* where statements go */
    int indent;
    /* 0: a kernel phase; 1: k<N>_part, one piece of one segment; 2: k<N>_join */
    int mode;
    bool split_done;
    int *tex_slot;     /* CUDA with textures: per node id, its texture slot or -1 */
    /* while recomputing a gathered map: its axes stand for the indices */
    int noverride;
    int override_axis[64];
    const char *override_expr[64];
    /* printing a CUDA full tile's body whose elements move four at a time
     * (cuda_vec_body): a read of a node's element at e is vl<id>[i], a
     * store of one is vs<id>[i]; vec_bad when the body reads back what it
     * stores, which then cannot wait to be stored */
    bool vec, vec_bad;
    bool vec_gathers; /* the body reads memory elsewhere than at e (gathers, samples) */
    bool *vec_load, *vec_store; /* per node id */
} Emit;

static const char *fmt(Emit *E, const char *f, ...) __attribute__((format(printf, 2, 3)));
static const char *fmt(Emit *E, const char *f, ...)
{
    va_list ap;
    va_start(ap, f);
    char small[512];
    int n = vsnprintf(small, sizeof small, f, ap);
    va_end(ap);
    if (n < (int)sizeof small)
        return arena_strndup(E->ir->arena, small, (size_t)n);
    char *big = arena_alloc(E->ir->arena, (size_t)n + 1);
    va_start(ap, f);
    vsnprintf(big, (size_t)n + 1, f, ap);
    va_end(ap);
    return big;
}

static void line(Emit *E, const char *f, ...) __attribute__((format(printf, 2, 3)));
static void line(Emit *E, const char *f, ...)
{
    for (int i = 0; i < E->indent; i++)
        bprintf(E->cur, "    ");
    va_list ap;
    va_start(ap, f);
    bvprintf(E->cur, f, ap);
    va_end(ap);
    bprintf(E->cur, "\n");
}

/* ---- types ---- */

static const char *scalar_name(TypeKind k)
{
    switch (k) {
    case T_BOOL: return "dpp_bool";
    case T_I32: return "int32_t";
    case T_I64: return "int64_t";
    case T_U8: return "uint8_t";
    case T_U16: return "uint16_t";
    case T_F16: return "dpp_f16";
    case T_F32: return "float";
    case T_F64: return "double";
    default: return "int32_t";
    }
}

static const char *short_name(TypeKind k)
{
    switch (k) {
    case T_BOOL: return "bool";
    case T_I32: return "i32";
    case T_I64: return "i64";
    case T_U8: return "u8";
    case T_U16: return "u16";
    case T_F16: return "f16";
    case T_F32: return "f32";
    case T_F64: return "f64";
    default: return "i32";
    }
}

static const char *tname(Emit *E, const Type *t)
{
    if (t->kind == T_VEC)
        return fmt(E, "dpp_%sx%d", short_name(t->base), t->width);
    if (t->kind != T_TUPLE && t->kind != T_RECORD)
        return scalar_name(t->kind);
    const char *key = type_to_string(E->ir->arena, t);
    for (int i = 0; i < E->ntypes; i++)
        if (strcmp(E->type_keys[i], key) == 0)
            return E->type_names[i];
    /* fields first, so that definitions come in dependency order */
    const char *fields[16];
    for (int i = 0; i < t->count && i < 16; i++)
        fields[i] = tname(E, t->fields[i]);
    const char *name = fmt(E, "dpp_t%d", E->ntypes);
    const char **keys = arena_alloc(E->ir->arena, sizeof(char *) * (size_t)(E->ntypes + 1));
    const char **names = arena_alloc(E->ir->arena, sizeof(char *) * (size_t)(E->ntypes + 1));
    if (E->ntypes) {
        memcpy(keys, E->type_keys, sizeof(char *) * (size_t)E->ntypes);
        memcpy(names, E->type_names, sizeof(char *) * (size_t)E->ntypes);
    }
    keys[E->ntypes] = key;
    names[E->ntypes] = name;
    E->type_keys = keys;
    E->type_names = names;
    E->ntypes++;
    bprintf(&E->types, "typedef struct { ");
    for (int i = 0; i < t->count && i < 16; i++)
        bprintf(&E->types, "%s f%d; ", fields[i], i);
    bprintf(&E->types, "} %s; /* %s */\n", name, key);
    return name;
}


/* ---- variables in scope ---- */

static bool var_defined(Emit *E, int var)
{
    for (int i = E->scope_floor; i < E->nscope; i++)
        if (E->scope[i] == var)
            return true;
    return false;
}

static void define_var(Emit *E, int var)
{
    if (E->nscope == E->scope_cap) {
        E->scope_cap = E->scope_cap ? 2 * E->scope_cap : 64;
        int *grown = realloc(E->scope, sizeof(int) * (size_t)E->scope_cap);
        if (!grown)
            abort();
        E->scope = grown;
    }
    E->scope[E->nscope++] = var;
}

/* ---- expressions ---- */

static const char *expr(Emit *E, const IrExpr *e);

static const char *temp(Emit *E, const Type *t, const char *value)
{
    const char *name = fmt(E, "t%d", E->tmp++);
    line(E, "%s %s = %s;", tname(E, t), name, value);
    return name;
}

static const char *float_literal(Emit *E, double v, TypeKind k)
{
    if (isnan(v))
        return k == T_F32 ? "DPP_NANF" : "DPP_NAN";
    if (isinf(v))
        return v > 0 ? (k == T_F32 ? "DPP_INFF" : "DPP_INF") : (k == T_F32 ? "(-DPP_INFF)" : "(-DPP_INF)");
    return fmt(E, k == T_F32 ? "%af" : "%a", v);
}

static const char *constant(Emit *E, const IrExpr *e)
{
    TypeKind k = e->type->kind;
    if (kind_is_arith_float(k))
        return float_literal(E, e->as.c.f, k);
    if (k == T_F16)
        return fmt(E, "dpp_f2h(%a)", e->as.c.f);
    if (k == T_I64)
        return fmt(E, "INT64_C(%" PRId64 ")", e->as.c.i);
    if (k == T_I32 && e->as.c.i == INT32_MIN)
        return "INT32_MIN";
    return fmt(E, "((%s)%" PRId64 ")", scalar_name(k), e->as.c.i);
}

static const char *unsigned_of(TypeKind k)
{
    switch (k) {
    case T_I64: return "uint64_t";
    default: return "uint32_t";
    }
}

/* Scalar arithmetic with the language's rules: integers wrap, x / 0 = 0. */
static const char *arith(Emit *E, TokenKind op, TypeKind k, const char *a, const char *b)
{
    const char *T = scalar_name(k);
    if (k == T_BOOL) {
        const char *c = op == TOK_AMP ? "&" : op == TOK_PIPE ? "|" : "^";
        return fmt(E, "((dpp_bool)(%s %s %s))", a, c, b);
    }
    if (kind_is_arith_float(k)) {
        switch (op) {
        case TOK_PLUS: return fmt(E, "(%s + %s)", a, b);
        case TOK_MINUS: return fmt(E, "(%s - %s)", a, b);
        case TOK_STAR: return fmt(E, "(%s * %s)", a, b);
        case TOK_SLASH: return fmt(E, "(%s / %s)", a, b);
        default: return fmt(E, "%s(%s, %s)", k == T_F32 ? "fmodf" : "fmod", a, b);
        }
    }
    const char *U = unsigned_of(k);
    const char *s = short_name(k);
    switch (op) {
    case TOK_PLUS: return fmt(E, "((%s)((%s)%s + (%s)%s))", T, U, a, U, b);
    case TOK_MINUS: return fmt(E, "((%s)((%s)%s - (%s)%s))", T, U, a, U, b);
    case TOK_STAR: return fmt(E, "((%s)((%s)%s * (%s)%s))", T, U, a, U, b);
    case TOK_SLASH: return fmt(E, "dpp_div_%s(%s, %s)", s, a, b);
    case TOK_PERCENT: return fmt(E, "dpp_mod_%s(%s, %s)", s, a, b);
    case TOK_AMP: return fmt(E, "((%s)(%s & %s))", T, a, b);
    case TOK_PIPE: return fmt(E, "((%s)(%s | %s))", T, a, b);
    case TOK_CARET: return fmt(E, "((%s)(%s ^ %s))", T, a, b);
    case TOK_SHL: return fmt(E, "dpp_shl_%s(%s, %s)", s, a, b);
    case TOK_SHR: return fmt(E, "dpp_shr_%s(%s, %s)", s, a, b);
    default: return "0";
    }
}

static const char *component(Emit *E, const Type *t, const char *v, int k)
{
    return t->kind == T_VEC ? fmt(E, "%s.v[%d]", v, k) : v;
}

static const char *make_vec(Emit *E, const Type *t, const char **parts)
{
    char text[2048];
    size_t used = (size_t)snprintf(text, sizeof text, "DPP_LIT(%s){{", tname(E, t));
    for (int i = 0; i < t->width && used < sizeof text; i++)
        used += (size_t)snprintf(text + used, sizeof text - used, "%s%s", i ? ", " : "", parts[i]);
    if (used < sizeof text)
        snprintf(text + used, sizeof text - used, "}}");
    return temp(E, t, text);
}

static const char *binary(Emit *E, const IrExpr *e)
{
    TokenKind op = e->as.op.op;
    const IrExpr *l = e->as.op.a, *r = e->as.op.b;
    if (op == TOK_ANDAND || op == TOK_OROR) {
        /* short circuit: the right operand's statements run only when needed */
        const char *a = expr(E, l);
        const char *res = fmt(E, "t%d", E->tmp++);
        line(E, "dpp_bool %s = %s;", res, a);
        line(E, "if (%s%s) {", op == TOK_ANDAND ? "" : "!", res);
        E->indent++;
        int mark = E->nscope;
        const char *b = expr(E, r);
        line(E, "%s = %s;", res, b);
        E->nscope = mark;
        E->indent--;
        line(E, "}");
        return res;
    }
    const char *a = expr(E, l);
    const char *b = expr(E, r);
    switch (op) {
    case TOK_EQ: case TOK_NE: case TOK_LT: case TOK_LE: case TOK_GT: case TOK_GE: {
        const char *c = op == TOK_EQ ? "==" : op == TOK_NE ? "!=" : op == TOK_LT ? "<" : op == TOK_LE ? "<="
                        : op == TOK_GT ? ">" : ">=";
        return fmt(E, "((dpp_bool)(%s %s %s))", a, c, b);
    }
    default:
        break;
    }
    if (e->type->kind != T_VEC)
        return arith(E, op, e->type->kind, a, b);
    const char *parts[4];
    for (int k = 0; k < e->type->width; k++)
        parts[k] = arith(E, op, e->type->base, component(E, l->type, a, k), component(E, r->type, b, k));
    return make_vec(E, e->type, parts);
}

static const char *unary(Emit *E, const IrExpr *e)
{
    const char *a = expr(E, e->as.op.a);
    const Type *t = e->type;
    switch (e->as.op.op) {
    case TOK_NOT: return fmt(E, "((dpp_bool)!%s)", a);
    case TOK_TILDE: return fmt(E, "((%s)~%s)", scalar_name(t->kind), a);
    default: break;
    }
    TypeKind k = t->kind == T_VEC ? t->base : t->kind;
    const char *parts[4];
    int n = t->kind == T_VEC ? t->width : 1;
    for (int i = 0; i < n; i++) {
        const char *x = component(E, t, a, i);
        parts[i] = kind_is_arith_float(k) ? fmt(E, "(-%s)", x)
                                    : fmt(E, "((%s)(0 - (%s)%s))", scalar_name(k), unsigned_of(k), x);
    }
    return t->kind == T_VEC ? make_vec(E, t, parts) : parts[0];
}

static const char *math_scalar(Emit *E, Builtin b, TypeKind k, const char **v)
{
    bool f = k == T_F32;
    const char *sfx = f ? "f" : "";
    if (!kind_is_arith_float(k)) {
        const char *T = scalar_name(k);
        switch (b) {
        case BUILTIN_ABS: return fmt(E, "((%s)(%s < 0 ? (%s)(0 - (%s)%s) : %s))", T, v[0], T, unsigned_of(k), v[0], v[0]);
        case BUILTIN_MIN: return fmt(E, "(%s < %s ? %s : %s)", v[0], v[1], v[0], v[1]);
        case BUILTIN_MAX: return fmt(E, "(%s > %s ? %s : %s)", v[0], v[1], v[0], v[1]);
        case BUILTIN_CLAMP: {
            const char *lo = fmt(E, "(%s < %s ? %s : %s)", v[0], v[1], v[1], v[0]);
            return fmt(E, "(%s > %s ? %s : %s)", lo, v[2], v[2], lo);
        }
        default: return "0";
        }
    }
    switch (b) {
    case BUILTIN_ABS: return fmt(E, "fabs%s(%s)", sfx, v[0]);
    case BUILTIN_MIN: return fmt(E, "fmin%s(%s, %s)", sfx, v[0], v[1]);
    case BUILTIN_MAX: return fmt(E, "fmax%s(%s, %s)", sfx, v[0], v[1]);
    case BUILTIN_CLAMP: return fmt(E, "fmin%s(fmax%s(%s, %s), %s)", sfx, sfx, v[0], v[1], v[2]);
    case BUILTIN_EXP: return fmt(E, "exp%s(%s)", sfx, v[0]);
    case BUILTIN_EXP2: return fmt(E, "exp2%s(%s)", sfx, v[0]);
    case BUILTIN_EXPM1: return fmt(E, "expm1%s(%s)", sfx, v[0]);
    case BUILTIN_LOG: return fmt(E, "log%s(%s)", sfx, v[0]);
    case BUILTIN_LOG2: return fmt(E, "log2%s(%s)", sfx, v[0]);
    case BUILTIN_LOG1P: return fmt(E, "log1p%s(%s)", sfx, v[0]);
    case BUILTIN_SQRT: return fmt(E, "sqrt%s(%s)", sfx, v[0]);
    case BUILTIN_RSQRT: return fmt(E, "(%s / sqrt%s(%s))", f ? "1.0f" : "1.0", sfx, v[0]);
    case BUILTIN_POW: return fmt(E, "pow%s(%s, %s)", sfx, v[0], v[1]);
    case BUILTIN_SIN: return fmt(E, "sin%s(%s)", sfx, v[0]);
    case BUILTIN_COS: return fmt(E, "cos%s(%s)", sfx, v[0]);
    case BUILTIN_TAN: return fmt(E, "tan%s(%s)", sfx, v[0]);
    case BUILTIN_ASIN: return fmt(E, "asin%s(%s)", sfx, v[0]);
    case BUILTIN_ACOS: return fmt(E, "acos%s(%s)", sfx, v[0]);
    case BUILTIN_ATAN: return fmt(E, "atan%s(%s)", sfx, v[0]);
    case BUILTIN_ATAN2: return fmt(E, "atan2%s(%s, %s)", sfx, v[0], v[1]);
    case BUILTIN_FLOOR: return fmt(E, "floor%s(%s)", sfx, v[0]);
    case BUILTIN_CEIL: return fmt(E, "ceil%s(%s)", sfx, v[0]);
    case BUILTIN_ROUND: return fmt(E, "round%s(%s)", sfx, v[0]);
    case BUILTIN_TRUNC: return fmt(E, "trunc%s(%s)", sfx, v[0]);
    case BUILTIN_FMA: return fmt(E, "fma%s(%s, %s, %s)", sfx, v[0], v[1], v[2]);
    case BUILTIN_MIX: return fmt(E, "(%s + %s * (%s - %s))", v[0], v[2], v[1], v[0]);
    case BUILTIN_ISNAN: return fmt(E, "((dpp_bool)DPP_ISNAN(%s))", v[0]);
    case BUILTIN_ISINF: return fmt(E, "((dpp_bool)DPP_ISINF(%s))", v[0]);
    case BUILTIN_ISFINITE: return fmt(E, "((dpp_bool)DPP_ISFINITE(%s))", v[0]);
    default: return "0";
    }
}

static const char *math(Emit *E, const IrExpr *e)
{
    Builtin b = e->as.math.fn;
    int n = e->as.math.count;
    const char *v[3];
    for (int i = 0; i < n; i++)
        v[i] = temp(E, e->as.math.args[i]->type, expr(E, e->as.math.args[i]));
    const Type *t0 = e->as.math.args[0]->type;
    if (b == BUILTIN_DOT || b == BUILTIN_LENGTH || b == BUILTIN_NORMALIZE) {
        const char *w = b == BUILTIN_DOT ? v[1] : v[0];
        char sum[1024];
        size_t used = (size_t)snprintf(sum, sizeof sum, "(%s", b == BUILTIN_DOT || t0->base != T_F32 ? "" : "");
        for (int i = 0; i < t0->width; i++)
            used += (size_t)snprintf(sum + used, sizeof sum - used, "%s%s.v[%d] * %s.v[%d]", i ? " + " : "", v[0], i,
                                     w, i);
        snprintf(sum + used, sizeof sum - used, ")");
        if (b == BUILTIN_DOT)
            return fmt(E, "%s", sum);
        const char *sfx = t0->base == T_F32 ? "f" : "";
        const char *len = temp(E, type_scalar(t0->base), fmt(E, "sqrt%s%s", sfx, sum));
        if (b == BUILTIN_LENGTH)
            return len;
        const char *parts[4];
        for (int i = 0; i < t0->width; i++)
            parts[i] = fmt(E, "(%s.v[%d] / %s)", v[0], i, len);
        return make_vec(E, t0, parts);
    }
    if (b == BUILTIN_CROSS) {
        const char *parts[3];
        for (int i = 0; i < 3; i++) {
            int j = (i + 1) % 3, l = (i + 2) % 3;
            parts[i] = fmt(E, "(%s.v[%d] * %s.v[%d] - %s.v[%d] * %s.v[%d])", v[0], j, v[1], l, v[0], l, v[1], j);
        }
        return make_vec(E, t0, parts);
    }
    if (t0->kind != T_VEC)
        return math_scalar(E, b, t0->kind, v);
    const char *parts[4];
    for (int i = 0; i < t0->width; i++) {
        const char *c[3];
        for (int a = 0; a < n; a++)
            c[a] = component(E, e->as.math.args[a]->type, v[a], i);
        parts[i] = math_scalar(E, b, t0->base, c);
    }
    if (e->type->kind != T_VEC)
        return parts[0];
    return make_vec(E, e->type, parts);
}

static const char *convert_scalar(Emit *E, TypeKind from, TypeKind to, const char *v)
{
    if (from == to)
        return v;
    if (from == T_F16)
        return convert_scalar(E, T_F32, to, fmt(E, "dpp_h2f(%s)", v));
    if (to == T_F16)
        return fmt(E, "dpp_f2h((double)%s)", v);
    if (kind_is_arith_float(to))
        return fmt(E, "((%s)%s)", scalar_name(to), v);
    if (to == T_BOOL)
        return fmt(E, "((dpp_bool)(%s != 0))", v);
    if (kind_is_arith_float(from))
        return fmt(E, "dpp_f2i_%s((double)%s)", short_name(to), v);
    return fmt(E, "((%s)%s)", scalar_name(to), v);
}

static const char *convert(Emit *E, const IrExpr *e)
{
    const Type *to = e->type, *from = e->as.math.args[0]->type;
    const char *v = expr(E, e->as.math.args[0]);
    if (to->kind != T_VEC)
        return convert_scalar(E, from->kind == T_VEC ? from->base : from->kind, to->kind, v);
    v = temp(E, from, v);
    const char *parts[4];
    for (int k = 0; k < to->width; k++)
        parts[k] = convert_scalar(E, from->kind == T_VEC ? from->base : from->kind, to->base,
                                  component(E, from, v, k));
    return make_vec(E, to, parts);
}

/* ---- node values ---- */

static int node_pos(const IrKernel *k, const IrNode *n)
{
    for (int i = 0; i < k->nnodes; i++)
        if (k->nodes[i] == n)
            return i;
    return -1;
}

static bool loop_open(Emit *E, int loop)
{
    if (loop < 0)
        return true;
    for (int d = 1; d <= E->depth; d++)
        if (E->blocks[d].loop == loop)
            return true;
    return false;
}

static const char *axis_var(Emit *E, int axis)
{
    int rep = ir_find(E->ir, axis);
    for (int i = E->noverride - 1; i >= 0; i--)
        if (E->override_axis[i] == rep)
            return E->override_expr[i];
    return fmt(E, "a%d", rep);
}
static const char *extent_var(Emit *E, int axis) { return fmt(E, "n%d", ir_find(E->ir, axis)); }

static const char *linear(Emit *E, const IrNode *n, const char **idx, int count)
{
    const char *lin = count ? idx[0] : "0";
    for (int d = 1; d < count; d++)
        lin = fmt(E, "(%s * %s + %s)", lin, extent_var(E, n->axes[d]), idx[d]);
    return lin;
}

static const char *buffer(Emit *E, const IrNode *n)
{
    E->uses_buffer[n->id] = true;
    return fmt(E, "b%d", n->id);
}

static const char *index_exprs(Emit *E, const IrExpr *r, const char **idx, bool identity)
{
    const IrNode *n = r->as.read.node;
    for (int d = 0; d < r->as.read.count; d++) {
        if (identity) {
            idx[d] = axis_var(E, n->axes[d]);
            continue;
        }
        const char *i = expr(E, r->as.read.idx[d]);
        const IrExpr *ix = r->as.read.idx[d];
        Range at = ix->range.begin >= 0 ? ix->range : r->range;
        int32_t where = at.begin >= 0 ? at.begin + 1 : 1;
        idx[d] = temp(E, type_scalar(T_I64),
                      fmt(E, "dpp_index((int64_t)%s, %s, status, %d, %d)", i, extent_var(E, n->axes[d]), where,
                          E->debug ? 1 : 0));
    }
    return NULL;
}

static const char *node_value(Emit *E, const IrExpr *r);
static bool updated_in_place(const IrProgram *ir, const IrNode *n);

/* While E->vec: whether a read (count indices) or store of n addresses
 * the element the kernel's own index e stands for, n's axes being the
 * kernel's parallel axes in order, so that its neighbours in memory are a
 * thread's neighbouring items. */
static bool vec_element(Emit *E, const IrNode *n, int count, bool identity)
{
    const IrKernel *k = E->k;
    if (!E->vec || !identity || E->noverride > 0 || count != n->naxes || n->naxes == 0 || n->naxes != k->npar ||
        updated_in_place(E->ir, n))
        return false;
    for (int d = 0; d < n->naxes; d++)
        if (ir_find(E->ir, n->axes[d]) != ir_find(E->ir, k->par[d]))
            return false;
    return true;
}

/* A map's element computed again here, in a block of its own: its lets
 * may stand for other values than where the map was first computed (a
 * gather recomputes it at another index), so none is shared. */
static const char *recompute(Emit *E, const IrNode *n)
{
    const char *res = fmt(E, "t%d", E->tmp++);
    line(E, "%s %s;", tname(E, n->elem), res);
    line(E, "{");
    E->indent++;
    int mark = E->nscope, floor = E->scope_floor;
    E->scope_floor = E->nscope;
    const char *v = expr(E, n->value);
    line(E, "%s = %s;", res, v);
    E->nscope = mark;
    E->scope_floor = floor;
    E->indent--;
    line(E, "}");
    return res;
}

/* A map recomputed at a gathered (clamped) index: while its element is
 * printed, its axes stand for the index. */
static const char *recompute_at(Emit *E, const IrExpr *r)
{
    const IrNode *n = r->as.read.node;
    const char *idx[IR_MAX_AXES] = {0};
    index_exprs(E, r, idx, false);
    int saved = E->noverride;
    for (int d = 0; d < n->naxes; d++) {
        E->override_axis[E->noverride] = ir_find(E->ir, n->axes[d]);
        E->override_expr[E->noverride++] = idx[d];
    }
    const char *v = recompute(E, n);
    E->noverride = saved;
    return v;
}

static const char *node_value(Emit *E, const IrExpr *r)
{
    const IrNode *n = r->as.read.node;
    const IrKernel *k = E->k;
    bool identity = ir_is_identity_read(E->ir, r);
    if (n->inlined && !identity && E->noverride + n->naxes <= 64)
        return recompute_at(E, r);
    if (n->inlined)
        return recompute(E, n);
    if (n->kind != N_INPUT && n->kernel == k->id) {
        int pos = node_pos(k, n);
        int place = k->place[pos];
        if (n->kind == N_REDUCE && E->emitted[n->id])
            return fmt(E, "r%d", n->id);
        if ((n->kind == N_MAP || n->kind == N_SCAN || n->kind == N_EXSCAN) && E->emitted[n->id] && loop_open(E, place))
            return fmt(E, "x%d", n->id);
        if (n->materialised && identity)
            goto from_memory;
        if (n->kind == N_MAP && !identity && ir_cheap_map(n) && E->noverride + n->naxes <= 64)
            return recompute_at(E, r);
        if (n->kind == N_MAP)
            return recompute(E, n);
        /* fusion guarantees this is unreachable */
        line(E, "/* internal: n%d is not available here */", n->id);
        return "0";
    }
from_memory:;
    if (vec_element(E, n, r->as.read.count, identity)) {
        if (E->vec_store[n->id])
            E->vec_bad = true;
        else {
            E->vec_load[n->id] = true;
            buffer(E, n);
            return fmt(E, "vl%d[i]", n->id);
        }
    }
    E->vec_gathers = true;
    const char *idx[IR_MAX_AXES] = {0};
    index_exprs(E, r, idx, identity);
    return fmt(E, "%s[%s]", buffer(E, n), linear(E, n, idx, r->as.read.count));
}

static const char *sample_call(Emit *E, const IrExpr *r, const IrNode *n, const char *base, const char *at, int count,
                               int rest);

/* a sample or lookup; volume samples are counted when options.count_samples */
static const char *sample(Emit *E, const IrExpr *r)
{
    const IrNode *n = r->as.read.node;
    E->vec_gathers = true;
    const char *idx[IR_MAX_AXES] = {0};
    index_exprs(E, r, idx, false);
    int count = r->as.read.count;
    int rest = n->naxes - count;
    /* the base of the addressed sub-array */
    const char *lin = linear(E, n, idx, count);
    const char *size = "1";
    for (int d = count; d < n->naxes; d++)
        size = fmt(E, "(%s * %s)", size, extent_var(E, n->axes[d]));
    const char *base = fmt(E, "(%s + (%s) * %s)", buffer(E, n), count ? lin : "0", size);
    const char *at = expr(E, r->as.read.arg);
    if (r->kind == X_SAMPLE && E->ir->options.count_samples)
        return fmt(E, "(sampled++, %s)", sample_call(E, r, n, base, at, count, rest));
    return sample_call(E, r, n, base, at, count, rest);
}

static const char *sample_call(Emit *E, const IrExpr *r, const IrNode *n, const char *base, const char *at, int count,
                               int rest)
{
    if (r->kind == X_SAMPLE && rest == 3 && count == 0 && E->dialect == DIALECT_CUDA && E->ir->options.texture &&
        E->tex_slot && E->tex_slot[n->id] >= 0 && r->type->kind == T_F32) {
        TypeKind k = n->elem->kind;
        /* integer texels are read normalised to [0, 1]: scaled back */
        const char *scale = k == T_U8 ? "255.0f" : k == T_U16 ? "65535.0f" : "1.0f";
        return fmt(E, "dpp_tex_sample(A.t[%d], %s, %s, %s, %s, %s)", E->tex_slot[n->id], extent_var(E, n->axes[0]),
                   extent_var(E, n->axes[1]), extent_var(E, n->axes[2]), at, scale);
    }
    /* the sample's type (f32 or f64) is the precision of its weights */
    if (r->kind == X_SAMPLE && rest == 3)
        return fmt(E, "dpp_sample%s_%s(%s, %s, %s, %s, %s)", r->type->kind == T_F64 ? "64" : "",
                   short_name(n->elem->kind), base, extent_var(E, n->axes[count]),
                   extent_var(E, n->axes[count + 1]), extent_var(E, n->axes[count + 2]), at);
    const Type *t = n->elem;
    const char *which = t->kind == T_VEC ? fmt(E, "%sx%d", short_name(t->base), t->width) : short_name(t->kind);
    return fmt(E, "dpp_lookup_%s(%s, %s, %s)", which, base, extent_var(E, n->axes[count]), at);
}

static const char *op_name(Emit *E, const Decl *op)
{
    int i = ir_op_index(E->ir, op);
    return i >= 0 ? fmt(E, "op%d_%s", i, op->name) : "op_unknown";
}

static const char *expr(Emit *E, const IrExpr *e)
{
    switch (e->kind) {
    case X_CONST: return constant(E, e);
    case X_HOST: return fmt(E, "h%d", e->as.host);
    case X_AXIS: return fmt(E, "((int32_t)%s)", axis_var(E, e->as.axis));
    case X_VAR: {
        int var = e->as.var;
        const IrExpr *value = E->let_value[var];
        if (value && !var_defined(E, var)) {
            const char *v = expr(E, value);
            line(E, "const %s v%d = %s;", tname(E, E->ir->vars[var].type), var, v);
            define_var(E, var);
        }
        return fmt(E, "v%d", var);
    }
    case X_LET: {
        int var = e->as.let.var;
        const IrExpr *outer = E->let_value[var];
        E->let_value[var] = e->as.let.value;
        const char *body = expr(E, e->as.let.body);
        E->let_value[var] = outer;
        return body;
    }
    case X_UNARY: return unary(E, e);
    case X_BINARY: return binary(E, e);
    case X_IF: {
        const char *c = expr(E, e->as.if_.cond);
        const char *res = fmt(E, "t%d", E->tmp++);
        line(E, "%s %s;", tname(E, e->type), res);
        line(E, "if (%s) {", c);
        E->indent++;
        int mark = E->nscope;
        line(E, "%s = %s;", res, expr(E, e->as.if_.then_));
        E->nscope = mark;
        E->indent--;
        line(E, "} else {");
        E->indent++;
        line(E, "%s = %s;", res, expr(E, e->as.if_.else_));
        E->nscope = mark;
        E->indent--;
        line(E, "}");
        return res;
    }
    case X_MATH: return math(E, e);
    case X_CONVERT: return convert(E, e);
    case X_MAKE: {
        char text[4096];
        bool vec = e->type->kind == T_VEC;
        const char *items[64];
        int n = e->as.make.count < 64 ? e->as.make.count : 64;
        for (int i = 0; i < n; i++)
            items[i] = expr(E, e->as.make.items[i]);
        size_t used = (size_t)snprintf(text, sizeof text, "DPP_LIT(%s){%s", tname(E, e->type), vec ? "{" : "");
        for (int i = 0; i < n && used < sizeof text; i++)
            used += (size_t)snprintf(text + used, sizeof text - used, "%s%s", i ? ", " : "", items[i]);
        if (used < sizeof text)
            snprintf(text + used, sizeof text - used, "%s}", vec ? "}" : "");
        return temp(E, e->type, text);
    }
    case X_GET: {
        const char *b = expr(E, e->as.get.base);
        if (e->as.get.base->type->kind == T_VEC)
            return fmt(E, "%s.v[%d]", b, e->as.get.index);
        return fmt(E, "%s.f%d", b, e->as.get.index);
    }
    case X_READ: return node_value(E, e);
    case X_SAMPLE: case X_LOOKUP: return sample(E, e);
    case X_LOOP: {
        const char *init = expr(E, e->as.loop.init);
        const char *count = expr(E, e->as.loop.count);
        const char *T = tname(E, e->type);
        int s = e->as.loop.state, i = e->as.loop.index;
        line(E, "%s v%d = %s;", T, s, init);
        line(E, "for (int32_t v%d = 0; v%d < %s; v%d++) {", i, i, count, i);
        E->indent++;
        int mark = E->nscope;
        define_var(E, s);
        define_var(E, i);
        const char *next = expr(E, e->as.loop.body);
        line(E, "v%d = %s;", s, next);
        E->nscope = mark;
        E->indent--;
        line(E, "}");
        define_var(E, s);
        return temp(E, e->type, fmt(E, "v%d", s));
    }
    case X_OPCALL: {
        const char *a = expr(E, e->as.opcall.a);
        const char *b = expr(E, e->as.opcall.b);
        return fmt(E, "%s(%s, %s)", op_name(E, e->as.opcall.op), a, b);
    }
    }
    return "0";
}

/* ---- operators ---- */

static void emit_ops(Emit *E, Buf *out)
{
    const IrProgram *ir = E->ir;
    for (int i = 0; i < ir->nops; i++) {
        const IrOp *op = &ir->opinfo[i];
        const char *T = tname(E, op->decl->result_type);
        const char *A = tname(E, ir->vars[op->a].type);
        const char *Bt = tname(E, ir->vars[op->b].type);
        Buf body = {0};
        E->cur = &body;
        E->indent = 1;
        E->nscope = 0;
        define_var(E, op->a);
        define_var(E, op->b);
        const char *r = expr(E, op->body);
        line(E, "return %s;", r);
        bprintf(out, "DPP_FN %s %s(%s v%d, %s v%d)\n{\n", T, op_name(E, op->decl), A, op->a, Bt, op->b);
        bappend(out, &body);
        bprintf(out, "}\n\n");
        bfree(&body);
        /* the neutral element */
        Buf nb = {0};
        E->cur = &nb;
        E->nscope = 0;
        r = expr(E, op->neutral);
        line(E, "return %s;", r);
        bprintf(out, "DPP_FN %s %s_neutral(void)\n{\n", T, op_name(E, op->decl));
        bappend(out, &nb);
        bprintf(out, "}\n\n");
        bfree(&nb);
        if (op->nabsorb) {
            bprintf(out, "DPP_FN int %s_absorbed(%s x)\n{\n    return 1", op_name(E, op->decl), T);
            for (int c = 0; c < op->nabsorb; c++) {
                const IrExpr *v = op->absorb_value[c];
                const char *field = op->absorb_index[c] < 0 ? "x" : fmt(E, "x.f%d", op->absorb_index[c]);
                double value = v->kind == X_CONST ? (type_is_float(v->type) ? v->as.c.f : (double)v->as.c.i)
                               : v->kind == X_UNARY && v->as.op.a->kind == X_CONST ? -v->as.op.a->as.c.f : 0.0;
                bprintf(out, " && fabs((double)%s - %a) <= %a", field, value, op->tolerance);
            }
            bprintf(out, ";\n}\n\n");
        }
    }
}

/* ---- kernels ---- */

static Block *top(Emit *E) { return &E->blocks[E->depth]; }

static void open_loop(Emit *E, int loop)
{
    E->depth++;
    Block *b = top(E);
    *b = (Block){.loop = loop, .scope_mark = E->nscope, .early_reduce = -1};
    E->cur = &b->body;
    E->indent = E->depth + 1;
}

static void close_loop(Emit *E)
{
    Block *b = top(E);
    const IrProgram *ir = E->ir;
    int axis = E->k->loops[b->loop].axis;
    if (b->early_reduce >= 0) {
        E->cur = &b->body;
        const IrNode *r = ir->nodes[b->early_reduce];
        line(E, "evaluated++;");
        line(E, "if (%s_absorbed(r%d))", op_name(E, r->op), r->id);
        line(E, "    break;");
    }
    E->nscope = b->scope_mark;
    E->depth--;
    Block *parent = top(E);
    E->cur = &parent->body;
    E->indent = E->depth + 1;
    bappend(E->cur, &b->decls);
    const char *a = axis_var(E, axis), *n = extent_var(E, axis);
    if (E->mode == 1)
        line(E, "for (int64_t %s = begin; %s < end; %s++) {", a, a, a);
    else
        line(E, "for (int64_t %s = 0; %s < %s; %s++) {", a, a, n, a);
    bappend(E->cur, &b->body);
    line(E, "}");
    bappend(E->cur, &b->post);
    bfree(&b->decls);
    bfree(&b->body);
    bfree(&b->post);
}

/* Opens and closes loops so that the innermost open one is `loop`. */
static void navigate(Emit *E, int loop)
{
    const IrKernel *k = E->k;
    int chain[IR_MAX_AXES + 1], n = 0;
    for (int l = loop; l >= 0 && n <= IR_MAX_AXES; l = k->loops[l].parent)
        chain[n++] = l;
    /* chain is innermost first; the open path must be a prefix of it */
    int keep = 0;
    while (keep < E->depth && keep < n && E->blocks[keep + 1].loop == chain[n - 1 - keep])
        keep++;
    while (E->depth > keep)
        close_loop(E);
    for (int d = keep; d < n; d++)
        open_loop(E, chain[n - 1 - d]);
}

static bool parallel_axis(const IrProgram *ir, const IrKernel *k, int axis)
{
    for (int i = 0; i < k->npar; i++)
        if (ir_find(ir, k->par[i]) == ir_find(ir, axis))
            return true;
    return false;
}

static void store(Emit *E, const IrNode *n, const char *value)
{
    if (vec_element(E, n, n->naxes, true) && E->depth == 0 && !E->vec_load[n->id]) {
        E->vec_store[n->id] = true;
        buffer(E, n);
        line(E, "vs%d[i] = %s;", n->id, value);
        return;
    }
    const char *idx[IR_MAX_AXES] = {0};
    for (int d = 0; d < n->naxes; d++)
        idx[d] = axis_var(E, n->axes[d]);
    line(E, "%s[%s] = %s;", buffer(E, n), linear(E, n, idx, n->naxes), value);
}

static bool register_reduce(const IrProgram *ir, const IrKernel *k, const IrNode *n, bool reduce_shape);

static void emit_node(Emit *E, const IrNode *n)
{
    const IrKernel *k = E->k;
    const IrProgram *ir = E->ir;
    int pos = node_pos(k, n);
    int place = k->place[pos];
    if (E->mode == 1 && place < 0 && E->split_done)
        return; /* after the segment's reduce: the join's work */
    if (E->mode == 2 && place >= 0) {
        if (n == k->split && n->materialised)
            store(E, n, fmt(E, "r%d", n->id));
        return; /* the parts' work */
    }
    navigate(E, place);
    if (E->dialect == DIALECT_CUDA && n->range.begin >= 0)
        line(E, "/* dpp@%d */", n->range.begin); /* where in the program, for NVRTC's messages */
    bool par_reduce = n->kind == N_REDUCE && parallel_axis(ir, k, n->red_axis);
    bool par_scan = n == k->scan;
    const char *opn = n->op ? op_name(E, n->op) : NULL;
    switch (n->kind) {
    case N_MAP: {
        const char *v = expr(E, n->value);
        line(E, "const %s x%d = %s;", tname(E, n->elem), n->id, v);
        if (n->materialised && !E->up && !(E->mode == 1 && place < 0))
            store(E, n, fmt(E, "x%d", n->id));
        break;
    }
    case N_REDUCE: {
        if (par_reduce && E->dialect == DIALECT_CUDA && register_reduce(ir, E->k, n, E->reduce_shape)) {
            /* folded in registers: the operator commutes */
            const char *v = expr(E, n->value);
            line(E, "acc_r%d = %s(acc_r%d, %s);", n->id, opn, n->id, v);
            break;
        }
        if (par_reduce && E->dialect == DIALECT_CUDA) {
            /* staged in shared memory, folded in order by the block */
            const char *v = expr(E, n->value);
            line(E, "stage_r%d[DPP_PAD(slot)] = %s;", n->id, v);
            break;
        }
        /* pairwise: a binary counter of partial folds, level l holding the
         * fold of the 2^l elements before the current run; combined from the
         * oldest (highest) level down at the end, so the order is kept */
        bool cascade = !par_reduce && ir->options.pairwise && !n->stops_early;
        if (!par_reduce) {
            Block *b = top(E);
            Buf *saved = E->cur;
            E->cur = &b->decls;
            E->indent = E->depth;
            line(E, "%s r%d = %s_neutral();", tname(E, n->elem), n->id, opn);
            if (cascade)
                line(E, "%s r%d_lv[32]; uint32_t r%d_n = 0;", tname(E, n->elem), n->id, n->id);
            E->cur = &b->post;
            if (cascade)
                line(E, "for (int pw_l = 31; pw_l >= 0; pw_l--) if (r%d_n >> pw_l & 1) r%d = %s(r%d, r%d_lv[pw_l]);",
                     n->id, n->id, opn, n->id, n->id);
            if (E->mode == 1 && n == k->split) {
                line(E, "chunks[chunk].p%d = r%d;", n->id, n->id);
                E->split_done = true;
            } else if (n->materialised) {
                store(E, n, fmt(E, "r%d", n->id));
            }
            E->cur = saved;
            E->indent = E->depth + 1;
            if (n->stops_early && !E->up)
                b->early_reduce = n->id;
        }
        const char *v = expr(E, n->value);
        if (cascade) {
            line(E, "{ %s pw_v = %s; uint32_t pw_c = r%d_n++; int pw_l = 0;", tname(E, n->elem), v, n->id);
            line(E, "  for (; pw_c & 1; pw_c >>= 1, pw_l++) pw_v = %s(r%d_lv[pw_l], pw_v);", opn, n->id);
            line(E, "  r%d_lv[pw_l] = pw_v; }", n->id);
        } else {
            line(E, "r%d = %s(r%d, %s);", n->id, opn, n->id, v);
        }
        break;
    }
    case N_SCAN: case N_EXSCAN: {
        if (par_scan && E->dialect == DIALECT_CUDA) {
            /* the tile's values are staged in shared memory by the up phase
             * and scanned in place there; the run phase reads them back */
            const char *T = tname(E, n->elem);
            if (E->up) {
                const char *v = expr(E, n->value);
                line(E, "stage_s%d[DPP_PAD(slot)] = %s;", n->id, v);
                break;
            }
            /* the thread-local scan in stage, after what comes before that thread */
            const char *opn_s = op_name(E, n->op);
            if (n->kind == N_EXSCAN)
                line(E, "const %s x%d = slot == 0 ? prefix_s%d : %s(carry_s%d[(slot - 1) / DPP_ITEMS], "
                        "stage_s%d[DPP_PAD(slot - 1)]);", T, n->id, n->id, opn_s, n->id, n->id);
            else
                line(E, "const %s x%d = %s(carry_s%d[slot / DPP_ITEMS], stage_s%d[DPP_PAD(slot)]);", T, n->id, opn_s,
                     n->id, n->id);
            if (n->materialised)
                store(E, n, fmt(E, "x%d", n->id));
            break;
        }
        if (!par_scan) {
            Block *b = top(E);
            Buf *saved = E->cur;
            E->cur = &b->decls;
            E->indent = E->depth;
            line(E, "%s s%d = %s_neutral();", tname(E, n->elem), n->id, opn);
            E->cur = saved;
            E->indent = E->depth + 1;
        }
        const char *v = expr(E, n->value);
        if (E->up) {
            line(E, "s%d = %s(s%d, %s);", n->id, opn, n->id, v);
            break;
        }
        const char *T = tname(E, n->elem);
        if (n->kind == N_EXSCAN) {
            line(E, "const %s x%d = s%d;", T, n->id, n->id);
            line(E, "s%d = %s(s%d, %s);", n->id, opn, n->id, v);
        } else {
            line(E, "s%d = %s(s%d, %s);", n->id, opn, n->id, v);
            line(E, "const %s x%d = s%d;", T, n->id, n->id);
        }
        if (n->materialised)
            store(E, n, fmt(E, "x%d", n->id));
        break;
    }
    default:
        break;
    }
    E->emitted[n->id] = true;
}

/* Which kernel nodes the scan's up phase needs: the scan and what it reads. */
typedef struct {
    const IrKernel *k;
    bool *in_up;
} UpCtx;

static void mark_up_read(const IrExpr *r, void *ctx);

static void mark_up_node(const IrNode *n, UpCtx *c)
{
    int pos = node_pos(c->k, n);
    if (pos < 0 || c->in_up[pos])
        return;
    c->in_up[pos] = true;
    ir_each_read(n->value, mark_up_read, c);
}

static void mark_up_read(const IrExpr *r, void *ctx) { mark_up_node(r->as.read.node, ctx); }

static const char *kernel_params =
    "(int64_t begin, int64_t end, int64_t chunk, const dpp_host *restrict S, void *const *restrict B, "
    "char *restrict scratch, int64_t *restrict status, int64_t *restrict counts)";

/* The prologue: host scalars, extents and buffer pointers the body uses. */
/* A loop state updated in place and its next value share one buffer: their
 * pointers may not be restrict. */
static bool updated_in_place(const IrProgram *ir, const IrNode *n)
{
    for (int l = 0; l < ir->nloops; l++)
        for (int s = 0; s < ir->loops[l]->nstate; s++)
            if (ir->loops[l]->in_place && ir->loops[l]->in_place[s] &&
                (ir->loops[l]->state[s] == n || ir->loops[l]->result[s] == n))
                return true;
    return false;
}

static void prologue(Emit *E, Buf *out)
{
    const IrProgram *ir = E->ir;
    /* CUDA: hosts and buffers are fields of the kernel's by-value argument
     * record, read from parameter space */
    const char *S = E->dialect == DIALECT_CUDA ? "A.s" : "S";
    const char *B = E->dialect == DIALECT_CUDA ? "A.b" : "B";
    for (int h = 0; h < ir->nhosts; h++) {
        const Type *t = ir->hosts[h].type;
        if (t->kind == T_VEC) {
            bprintf(out, "    const %s h%d = {{", tname(E, t), h);
            for (int c = 0; c < t->width; c++)
                bprintf(out, "%s(%s)%s[%d].%s[%d]", c ? ", " : "", scalar_name(t->base), S, h,
                        kind_is_arith_float(t->base) ? "f" : "i", c);
            bprintf(out, "}};\n");
        } else if (t->kind == T_F16) {
            bprintf(out, "    const dpp_f16 h%d = (dpp_f16)%s[%d].i[0];\n", h, S, h);
        } else {
            bprintf(out, "    const %s h%d = (%s)%s[%d].%s[0];\n", scalar_name(t->kind), h, scalar_name(t->kind), S, h,
                    kind_is_arith_float(t->kind) ? "f" : "i");
        }
        bprintf(out, "    (void)h%d;\n", h);
    }
    Emit saved = *E;
    E->nscope = 0;
    for (int a = 0; a < ir->naxes; a++) {
        if (ir_find(ir, a) != a)
            continue;
        Buf tmp = {0};
        E->cur = &tmp;
        E->indent = 1;
        const char *v = expr(E, ir->axes[a].extent);
        bappend(out, &tmp);
        bfree(&tmp);
        bprintf(out, "    const int64_t n%d = (int64_t)(%s) < 0 ? 0 : (int64_t)(%s);\n    (void)n%d;\n", a, v, v, a);
    }
    E->cur = saved.cur;
    E->indent = saved.indent;
    E->nscope = saved.nscope;
    for (int i = 0; i < ir->nnodes; i++)
        if (E->uses_buffer[i])
            bprintf(out, "    %s *%sb%d = (%s *)%s[%d];\n", tname(E, ir->nodes[i]->elem),
                    updated_in_place(ir, ir->nodes[i]) ? "" : "restrict ", i, tname(E, ir->nodes[i]->elem), B, i);
}

static void decode_parallel(Emit *E, const IrKernel *k)
{
    if (k->npar == 0)
        return;
    line(E, "int64_t rest = e;");
    for (int d = k->npar - 1; d >= 0; d--) {
        const char *a = axis_var(E, k->par[d]);
        if (d == 0)
            line(E, "const int64_t %s = rest;", a);
        else {
            line(E, "const int64_t %s = rest %% %s;", a, extent_var(E, k->par[d]));
            line(E, "rest /= %s;", extent_var(E, k->par[d]));
        }
    }
    line(E, "(void)rest;");
}

/* One element's nodes (those of the up phase only, when up), in the
 * loops the kernel opens for them. */
static void emit_nodes(Emit *E, const IrKernel *k, bool up)
{
    decode_parallel(E, k);
    for (int i = 0; i < k->nnodes; i++)
        if (!up || E->in_up[i])
            emit_node(E, k->nodes[i]);
    while (E->depth > 0)
        close_loop(E);
}

/* Clears what emitting a kernel body leaves behind (the nodes emitted, the
 * open loops, scopes and temporaries) and starts the body of the root block
 * at the given indent; returns the root block. */
static Block *begin_body(Emit *E, bool up, int indent)
{
    E->up = up;
    memset(E->emitted, 0, sizeof(bool) * (size_t)E->ir->nnodes);
    E->depth = 0;
    E->nscope = 0;
    E->tmp = 0;
    Block *root = &E->blocks[0];
    *root = (Block){.loop = -1, .early_reduce = -1};
    E->cur = &root->body;
    E->indent = indent;
    return root;
}

static void emit_phase(Emit *E, Buf *out, const IrKernel *k, bool up, const char *chunk_type)
{
    const IrProgram *ir = E->ir;
    Block *root = begin_body(E, up, 1);
    memset(E->uses_buffer, 0, sizeof(bool) * (size_t)ir->nnodes);
    Buf pre = {0}, post = {0};
    E->cur = &pre;
    line(E, "%s *chunks = (%s *)scratch;", chunk_type, chunk_type);
    line(E, "(void)chunks;");
    line(E, "int64_t evaluated = 0, sampled = 0;");
    line(E, "(void)sampled;");
    /* Accumulating over the whole range (a reduce, a scan's totals), the
     * chunk is cut into LANES contiguous pieces walked side by side: as
     * many independent chains of the operator, combined in order at the
     * end, so the order of a non-commutative operator is kept. */
    bool lanes = up || k->strategy == STRAT_REDUCE;
    for (int i = 0; i < k->nnodes; i++) {
        const IrNode *n = k->nodes[i];
        if (up && !E->in_up[i])
            continue;
        const char *T = tname(E, n->elem);
        bool acc = (n->kind == N_REDUCE && parallel_axis(ir, k, n->red_axis)) || (up && n == k->scan);
        char c = n->kind == N_REDUCE ? 'r' : 's';
        if (acc && lanes) {
            line(E, "%s %c%d_l[DPP_LANES];", T, c, n->id);
            line(E, "for (int j = 0; j < DPP_LANES; j++)");
            line(E, "    %c%d_l[j] = %s_neutral();", c, n->id, op_name(E, n->op));
        } else if (n->kind == N_REDUCE && parallel_axis(ir, k, n->red_axis)) {
            line(E, "%s r%d = %s_neutral();", T, n->id, op_name(E, n->op));
        } else if (n == k->scan) {
            line(E, "%s s%d = %s;", T, n->id, up ? fmt(E, "%s_neutral()", op_name(E, n->op)) : "chunks[chunk].carry");
        }
    }
    E->cur = &root->body;
    E->indent = 2;
    emit_nodes(E, k, up);
    E->cur = &post;
    E->indent = 1;
    Buf lane_in = {0}, lane_out = {0};
    for (int i = 0; lanes && i < k->nnodes; i++) {
        const IrNode *n = k->nodes[i];
        if (up && !E->in_up[i])
            continue;
        bool acc = (n->kind == N_REDUCE && parallel_axis(ir, k, n->red_axis)) || (up && n == k->scan);
        if (!acc)
            continue;
        char c = n->kind == N_REDUCE ? 'r' : 's';
        const char *T = tname(E, n->elem);
        bprintf(&lane_in, "            %s %c%d = %c%d_l[j];\n", T, c, n->id, c, n->id);
        bprintf(&lane_out, "            %c%d_l[j] = %c%d;\n", c, n->id, c, n->id);
        line(E, "%s %c%d = %c%d_l[0];", T, c, n->id, c, n->id);
        line(E, "for (int j = 1; j < DPP_LANES; j++)");
        line(E, "    %c%d = %s(%c%d, %c%d_l[j]);", c, n->id, op_name(E, n->op), c, n->id, c, n->id);
    }
    for (int i = 0; i < k->nnodes; i++) {
        const IrNode *n = k->nodes[i];
        if (up && !E->in_up[i])
            continue;
        if (!up && n->kind == N_REDUCE && parallel_axis(ir, k, n->red_axis))
            line(E, "chunks[chunk].r%d = r%d;", n->id, n->id);
        if (up && n == k->scan)
            line(E, "chunks[chunk].total = s%d;", n->id);
    }
    line(E, "DPP_FLUSH_COUNTS();");
    bprintf(out, "void k%d_%s%s\n{\n", k->id, up ? "up" : "run", kernel_params);
    prologue(E, out);
    bappend(out, &pre);
    if (lanes) {
        bprintf(out, "    const int64_t sub = (end - begin + DPP_LANES - 1) / DPP_LANES;\n");
        bprintf(out, "    for (int64_t i = 0; i < sub; i++) {\n");
        bprintf(out, "        for (int j = 0; j < DPP_LANES; j++) {\n");
        bprintf(out, "            const int64_t e = begin + j * sub + i;\n");
        bprintf(out, "            if (e >= end)\n                continue;\n");
        bappend(out, &lane_in);
        bprintf(out, "            {\n");
        bappend(out, &root->body);
        bprintf(out, "            }\n");
        bappend(out, &lane_out);
        bprintf(out, "        }\n    }\n");
    } else {
        bprintf(out, "    for (int64_t e = begin; e < end; e++) {\n");
        bappend(out, &root->body);
        bprintf(out, "    }\n");
    }
    bfree(&lane_in);
    bfree(&lane_out);
    bappend(out, &post);
    bprintf(out, "}\n\n");
    bfree(&pre);
    bfree(&post);
    bfree(&root->body);
}

/* A segment split over the pool: k<N>_part folds [begin, end) of the
 * segment axis for one row into its chunk's partial; k<N>_join combines the
 * partials in chunk order and finishes the row. */
static void emit_split(Emit *E, Buf *out, const IrKernel *k, int mode, const char *chunk_type)
{
    const IrProgram *ir = E->ir;
    const IrNode *r = k->split;
    Block *root = begin_body(E, false, 1);
    E->mode = mode;
    E->split_done = false;
    memset(E->uses_buffer, 0, sizeof(bool) * (size_t)ir->nnodes);
    line(E, "%s *chunks = (%s *)scratch;", chunk_type, chunk_type);
    line(E, "(void)chunks;");
    line(E, "int64_t evaluated = 0, sampled = 0;");
    line(E, "(void)sampled;");
    line(E, "const int64_t e = row;");
    decode_parallel(E, k);
    if (mode == 2) {
        const char *T = tname(E, r->elem), *opn = op_name(E, r->op);
        line(E, "%s r%d = %s_neutral();", T, r->id, opn);
        line(E, "for (int64_t c = 0; c < nchunks; c++)");
        line(E, "    r%d = %s(r%d, chunks[c].p%d);", r->id, opn, r->id, r->id);
        E->emitted[r->id] = true;
    }
    for (int i = 0; i < k->nnodes; i++)
        emit_node(E, k->nodes[i]);
    while (E->depth > 0)
        close_loop(E);
    E->cur = &root->body;
    E->indent = 1;
    line(E, "DPP_FLUSH_COUNTS();");
    if (E->dialect == DIALECT_CUDA && mode == 1)
        bprintf(out, "DPP_FN void k%d_part(int64_t row, int64_t begin, int64_t end, int64_t chunk, const dpp_args &A, "
                     "char *scratch, long long *status, long long *counts)\n{\n", k->id);
    else if (E->dialect == DIALECT_CUDA)
        bprintf(out, "DPP_FN void k%d_join(int64_t row, int64_t nchunks, const dpp_args &A, char *scratch, "
                     "long long *status, long long *counts)\n{\n", k->id);
    else if (mode == 1)
        bprintf(out, "void k%d_part(int64_t row, int64_t begin, int64_t end, int64_t chunk, const dpp_host *restrict S, "
                     "void *const *restrict B, char *restrict scratch, int64_t *restrict status, "
                     "int64_t *restrict counts)\n{\n", k->id);
    else
        bprintf(out, "void k%d_join(int64_t row, int64_t nchunks, const dpp_host *restrict S, void *const *restrict B, "
                     "char *restrict scratch, int64_t *restrict status, int64_t *restrict counts)\n{\n", k->id);
    prologue(E, out);
    bappend(out, &root->body);
    bprintf(out, "}\n\n");
    bfree(&root->body);
    E->mode = 0;
}

static void emit_kernel(Emit *E, Buf *out, const IrKernel *k)
{
    const IrProgram *ir = E->ir;
    E->k = k;
    /* per-chunk scratch: partial reductions, the scan's total and carry */
    const char *chunk_type = fmt(E, "k%d_chunk", k->id);
    Buf chunk = {0};
    bprintf(&chunk, "typedef struct {\n    char unused;\n");
    for (int i = 0; i < k->nnodes; i++) {
        const IrNode *n = k->nodes[i];
        if (n->kind == N_REDUCE && parallel_axis(ir, k, n->red_axis))
            bprintf(&chunk, "    %s r%d;\n", tname(E, n->elem), n->id);
        if (n == k->scan)
            bprintf(&chunk, "    %s total, carry;\n", tname(E, n->elem));
        if (n == k->split)
            bprintf(&chunk, "    %s p%d;\n", tname(E, n->elem), n->id);
    }
    bprintf(&chunk, "} %s;\n\n", chunk_type);
    bappend(out, &chunk);
    bfree(&chunk);
    bprintf(out, "int64_t k%d_scratch(void) { return (int64_t)sizeof(%s); }\n\n", k->id, chunk_type);
    bool in_up[512] = {0};
    E->in_up = in_up;
    if (k->scan && k->nnodes <= 512) {
        UpCtx up = {k, in_up};
        mark_up_node(k->scan, &up);
        emit_phase(E, out, k, true, chunk_type);
        const char *T = tname(E, k->scan->elem);
        const char *opn = op_name(E, k->scan->op);
        /* carries for chunks [first, first + count), continuing from the chunk before */
        bprintf(out, "void k%d_mid(int64_t first, int64_t count, char *scratch)\n{\n", k->id);
        bprintf(out, "    %s *chunks = (%s *)scratch;\n", chunk_type, chunk_type);
        bprintf(out, "    %s carry = first > 0 ? %s(chunks[first - 1].carry, chunks[first - 1].total) : %s_neutral();\n",
                T, opn, opn);
        bprintf(out, "    for (int64_t c = first; c < first + count; c++) {\n        chunks[c].carry = carry;\n"
                     "        carry = %s(carry, chunks[c].total);\n    }\n}\n\n", opn);
    }
    emit_phase(E, out, k, false, chunk_type);
    if (k->split) {
        emit_split(E, out, k, 1, chunk_type);
        emit_split(E, out, k, 2, chunk_type);
    }
    bprintf(out, "void k%d_finish(int64_t nchunks, void *const *restrict B, char *scratch)\n{\n", k->id);
    bprintf(out, "    %s *chunks = (%s *)scratch;\n    (void)chunks;\n", chunk_type, chunk_type);
    for (int i = 0; i < k->nnodes; i++) {
        const IrNode *n = k->nodes[i];
        if (!(n->kind == N_REDUCE && parallel_axis(ir, k, n->red_axis)))
            continue;
        const char *T = tname(E, n->elem);
        const char *opn = op_name(E, n->op);
        bprintf(out, "    {\n        %s acc = %s_neutral();\n", T, opn);
        bprintf(out, "        for (int64_t c = 0; c < nchunks; c++)\n            acc = %s(acc, chunks[c].r%d);\n", opn,
                n->id);
        bprintf(out, "        ((%s *)B[%d])[0] = acc;\n    }\n", T, n->id);
    }
    bprintf(out, "}\n\n");
}

/* ---- the CUDA dialect's kernels ---- */

#define CUDA_THREADS 256 /* a block's threads unless ir->options.cuda.threads says otherwise */
#define CUDA_STAGE_BYTES 36864 /* shared memory for the staged tiles of one block */

static size_t slot_size(const Type *t) { return (ir_type_size(t) + 7) / 8 * 8; }

static int cuda_threads(const IrProgram *ir) { return ir->options.cuda.threads ? ir->options.cuda.threads : CUDA_THREADS; }

static bool staged_reduce(const IrProgram *ir, const IrKernel *k, const IrNode *n)
{
    return n->kind == N_REDUCE && parallel_axis(ir, k, n->red_axis);
}

static bool commutative_op(const IrProgram *ir, const Decl *op)
{
    int i = ir_op_index(ir, op);
    return i >= 0 && ir->opinfo[i].commutative;
}

/* A reduce over a CUDA reduce kernel's whole range whose operator commutes:
 * each thread folds its own elements (one in every DPP_THREADS of each
 * tile) in registers across all of its block's tiles, and the block's
 * threads are combined once at the end.  Any other parallel reduce keeps
 * the order of its elements: it is staged in shared memory tile by tile. */
static bool register_reduce(const IrProgram *ir, const IrKernel *k, const IrNode *n, bool reduce_shape)
{
    return reduce_shape && staged_reduce(ir, k, n) && commutative_op(ir, n->op);
}

void cuda_kernel_info(const IrProgram *ir, const IrKernel *k, CudaKernelInfo *info)
{
    const int threads = cuda_threads(ir);
    *info = (CudaKernelInfo){.shape = CUDA_ELEMENTS, .threads = threads, .items = 1};
    if (k->split) {
        /* segments shared by a warp or by blocks: items as for a staged reduce */
        size_t per_item = ir_type_size(k->split->elem) * (size_t)threads * 33 / 32 + 1;
        int items = (int)(CUDA_STAGE_BYTES / per_item);
        info->split = true;
        info->items = items < 1 ? 1 : items > 16 ? 16 : items;
        info->chunk_bytes = (int64_t)ir_type_size(k->split->elem) + 16;
    }
    if (k->strategy != STRAT_REDUCE && k->strategy != STRAT_SCAN)
        return;
    info->shape = k->scan ? CUDA_SCAN : CUDA_REDUCE;
    size_t staged = 0;
    for (int i = 0; i < k->nnodes; i++) {
        const IrNode *n = k->nodes[i];
        if (staged_reduce(ir, k, n)) {
            staged += ir_type_size(n->elem);
            info->slot_bytes += (int64_t)slot_size(n->elem);
        }
        if (n == k->scan) {
            staged += ir_type_size(n->elem);
            info->slot_bytes += 2 * (int64_t)slot_size(n->elem); /* aggregate, inclusive prefix */
        }
    }
    /* items per thread: as many as the shared memory allows, at most 16 or
     * ir->options.cuda.items; above 16 a multiple of 4 (the vector moves) */
    size_t per_item = staged * (size_t)threads * 33 / 32 + 1;
    int items = (int)(CUDA_STAGE_BYTES / per_item), most = ir->options.cuda.items ? ir->options.cuda.items : 16;
    if (most > 16 && items > 16)
        items = items / 4 * 4;
    info->items = items < 1 ? 1 : items > most ? most : items;
}

typedef struct {
    int *slot;
    int count;
} TexCtx;

static void mark_texture(const IrExpr *r, void *ctx)
{
    TexCtx *c = ctx;
    const IrNode *n = r->as.read.node;
    TypeKind k = n->elem->kind;
    /* the texture unit filters in float: f64 samples read memory */
    if (r->kind == X_SAMPLE && r->as.read.count == 0 && n->naxes == 3 && r->type->kind == T_F32 &&
        (k == T_F32 || k == T_F16 || k == T_U8 || k == T_U16) && c->slot[n->id] < 0)
        c->slot[n->id] = 0; /* numbered below, in node order */
}

int cuda_texture_slots(const IrProgram *ir, int *slot_of_node)
{
    TexCtx c = {slot_of_node, 0};
    for (int i = 0; i < ir->nnodes; i++)
        slot_of_node[i] = -1;
    for (int i = 0; i < ir->nnodes; i++)
        if (ir->nodes[i]->value && ir->nodes[i]->kind != N_DEAD)
            ir_each_read(ir->nodes[i]->value, mark_texture, &c);
    for (int i = 0; i < ir->nnodes; i++)
        if (slot_of_node[i] >= 0)
            slot_of_node[i] = c.count++;
    return c.count;
}

size_t cuda_args_size(const IrProgram *ir)
{
    size_t size = 64 * (size_t)(ir->nhosts > 0 ? ir->nhosts : 1) + 8 * (size_t)(ir->nnodes > 0 ? ir->nnodes : 1);
    if (ir->options.texture) {
        int *slot = calloc((size_t)ir->nnodes + 1, sizeof(int));
        if (!slot)
            abort();
        size += 8 * (size_t)cuda_texture_slots(ir, slot);
        free(slot);
    }
    return size;
}

/* A is __grid_constant__: read in place in parameter space, also through
 * the references k<N>_part and k<N>_join take.  flags are counters (a
 * scan's tile tickets, the blocks of a reduce or a row that have finished),
 * 0 at a launch and put back to 0 by it; states are a scan's tile states,
 * tagged with the launch's epoch, left as they are. */
static const char *cuda_params =
    "(const __grid_constant__ dpp_args A, long long total, long long per_block, long long *restrict status, "
    "long long *restrict counts, char *restrict scratch, unsigned *restrict flags, unsigned *restrict states, "
    "unsigned epoch)";

/* The body of one element (the parallel index e) for the up or run phase. */
static void cuda_body(Emit *E, const IrKernel *k, bool up, Buf *body, int indent)
{
    Block *root = begin_body(E, up, indent);
    emit_nodes(E, k, up);
    *body = root->body;
    root->body = (Buf){0};
}

/* A body this short is unrolled over a full tile's items: their loads are
 * issued together and their addresses are one base plus constants. */
#define CUDA_UNROLL_BODY 2048

/* The loop over a tile's items that runs the body for those below count
 * (the last tile's, or any tile's when the full tile's loop does not apply),
 * and closes the full tile's branch. */
static void cuda_guarded_items(Buf *out, const Buf *body, const char *index, const char *below)
{
    bprintf(out, "        } else {\n");
    bprintf(out, "        for (int i = 0; i < DPP_ITEMS; i++) {\n%s            if (%s < count) {\n", index, below);
    bappend(out, body);
    bprintf(out, "            }\n        }\n        }\n");
}

/* A tile loop: items rows of width elements, the body (with slot, its
 * stage index, and e, its element, as index defines them) run for each
 * element below count, the number of the tile's elements that exist; a
 * full tile (all but the last) runs unguarded. */
static void cuda_items_loop(Buf *out, const Buf *body, const char *width, const char *index, const char *below)
{
    bprintf(out, "        if (count == %s * DPP_ITEMS) {\n", width);
    if (body->len < CUDA_UNROLL_BODY)
        bprintf(out, "#pragma unroll\n");
    bprintf(out, "        for (int i = 0; i < DPP_ITEMS; i++) {\n%s            {\n", index);
    bappend(out, body);
    bprintf(out, "            }\n        }\n");
    cuda_guarded_items(out, body, index, below);
}

/* A full tile's body whose elements move four at a time: each thread's
 * items are groups of four neighbouring elements, so that the nodes read
 * and stored at the element (vec_element) move as 16-byte (or smaller)
 * vector accesses, and more of a thread's loads are in flight at once
 * (ptxas keeps about four loads of a thread outstanding, whatever their
 * width).  The order of a thread's items changes, which only the staged
 * slots and commutative register folds see.  Empty where no node moves,
 * where the body reads back what it stores, where it is too long to be
 * unrolled (the vectors must live in registers) or where the moved items
 * would take more than CUDA_VEC_BYTES of registers. */
typedef struct {
    Buf body;
    int loads[16], nloads;
    int stores[16], nstores;
} VecBody;

#define CUDA_VEC_BYTES 256

static void cuda_vec_body(Emit *E, const IrKernel *k, bool up, VecBody *v, int indent, int items)
{
    *v = (VecBody){0};
    if (items % 4)
        return;
    memset(E->vec_load, 0, sizeof(bool) * (size_t)E->ir->nnodes);
    memset(E->vec_store, 0, sizeof(bool) * (size_t)E->ir->nnodes);
    E->vec = true;
    E->vec_bad = false;
    E->vec_gathers = false;
    cuda_body(E, k, up, &v->body, indent);
    E->vec = false;
    size_t bytes = 0;
    bool fits = !E->vec_bad && v->body.len < CUDA_UNROLL_BODY;
    for (int i = 0; i < E->ir->nnodes && fits; i++) {
        const IrNode *n = E->ir->nodes[i];
        if (E->vec_load[i] && v->nloads < 16) {
            v->loads[v->nloads++] = i;
            bytes += ir_type_size(n->elem) * (size_t)items;
        } else if (E->vec_store[i] && v->nstores < 16) {
            v->stores[v->nstores++] = i;
            bytes += ir_type_size(n->elem) * 4;
        } else if (E->vec_load[i] || E->vec_store[i])
            fits = false;
    }
    if (!fits || bytes > CUDA_VEC_BYTES || v->nloads + v->nstores == 0) {
        bfree(&v->body);
        *v = (VecBody){0};
    }
}

/* " && dpp_aligned4(b<id>)" for each array a vector body moves */
static void vec_aligned(Buf *out, const VecBody *v)
{
    for (int j = 0; j < v->nloads; j++)
        bprintf(out, " && dpp_aligned4(b%d)", v->loads[j]);
    for (int j = 0; j < v->nstores; j++)
        bprintf(out, " && dpp_aligned4(b%d)", v->stores[j]);
}

/* The tile loop of a staged kernel: items rows of threads elements, each
 * element's body run by the thread of its column; with a vector body,
 * full tiles whose moved arrays are aligned run it instead. */
static void cuda_tile_loop(Emit *E, Buf *out, const Buf *body, const VecBody *v)
{
    static const char index[] = "            const int slot = i * DPP_THREADS + (int)threadIdx.x;\n"
                                "            const int64_t e = tile + slot;\n";
    if (!v || v->nloads + v->nstores == 0) {
        cuda_items_loop(out, body, "DPP_THREADS", index, "slot");
        return;
    }
    bprintf(out, "        if (count == DPP_THREADS * DPP_ITEMS");
    vec_aligned(out, v);
    bprintf(out, ") {\n");
    for (int j = 0; j < v->nloads; j++)
        bprintf(out, "        %s vl%d[DPP_ITEMS];\n", tname(E, E->ir->nodes[v->loads[j]]->elem), v->loads[j]);
    for (int j = 0; j < v->nstores; j++)
        bprintf(out, "        %s vs%d[DPP_ITEMS];\n", tname(E, E->ir->nodes[v->stores[j]]->elem), v->stores[j]);
    bprintf(out, "#pragma unroll\n        for (int i = 0; i < DPP_ITEMS; i += 4) {\n");
    for (int j = 0; j < v->nloads; j++)
        bprintf(out, "            dpp_load4(vl%d + i, b%d + tile + DPP_VSLOT(i));\n", v->loads[j], v->loads[j]);
    bprintf(out, "        }\n#pragma unroll\n        for (int i = 0; i < DPP_ITEMS; i++) {\n"
                 "            const int slot = DPP_VSLOT(i);\n            const int64_t e = tile + slot;\n"
                 "            {\n");
    bappend(out, &v->body);
    bprintf(out, "            }\n");
    if (v->nstores) {
        bprintf(out, "            if ((i & 3) == 3) {\n");
        for (int j = 0; j < v->nstores; j++)
            bprintf(out, "                dpp_store4(b%d + tile + DPP_VSLOT(i - 3), vs%d + i - 3);\n", v->stores[j],
                    v->stores[j]);
        bprintf(out, "            }\n");
    }
    bprintf(out, "        }\n");
    cuda_guarded_items(out, body, index, "slot");
}

/* The grid-stride loop of an elementwise kernel.  With a vector body, and
 * when every thread of the grid has at least four elements (fewer would
 * leave threads idle), each thread takes four neighbouring elements at a
 * time, their moved arrays read and written as vectors; the last
 * total % 4, and everything when an array is not aligned, take the loop
 * of one element at a time. */
static void cuda_elements_loop(Emit *E, Buf *out, const Buf *body, const VecBody *v)
{
    bprintf(out, "    const int64_t stride = (int64_t)gridDim.x * blockDim.x;\n"
                 "    const int64_t first = (int64_t)blockIdx.x * blockDim.x + threadIdx.x;\n"
                 "    int64_t done = 0;\n");
    if (v->nloads + v->nstores) {
        bprintf(out, "    if (total >= 4 * stride");
        vec_aligned(out, v);
        bprintf(out, ") {\n        done = total / 4 * 4;\n"
                     "        for (int64_t g = first; g < total / 4; g += stride) {\n");
        for (int j = 0; j < v->nloads; j++)
            bprintf(out, "            %s vl%d[4];\n            dpp_load4(vl%d, b%d + g * 4);\n",
                    tname(E, E->ir->nodes[v->loads[j]]->elem), v->loads[j], v->loads[j], v->loads[j]);
        for (int j = 0; j < v->nstores; j++)
            bprintf(out, "            %s vs%d[4];\n", tname(E, E->ir->nodes[v->stores[j]]->elem), v->stores[j]);
        bprintf(out, "#pragma unroll\n            for (int i = 0; i < 4; i++) {\n"
                     "                const int64_t e = g * 4 + i;\n                {\n");
        bappend(out, &v->body);
        bprintf(out, "                }\n            }\n");
        for (int j = 0; j < v->nstores; j++)
            bprintf(out, "            dpp_store4(b%d + g * 4, vs%d);\n", v->stores[j], v->stores[j]);
        bprintf(out, "        }\n    }\n");
    }
    bprintf(out, "    for (int64_t e = done + first; e < total; e += stride) {\n");
    bappend(out, body);
    bprintf(out, "    }\n");
}

/* count, the elements of the tile at tile that lie below hi */
static const char cuda_tile_count[] =
    "        const int count = (int)(hi - tile < DPP_THREADS * DPP_ITEMS ? hi - tile : DPP_THREADS * DPP_ITEMS);\n";

/* The shared memory and the block's accumulator of one staged reduce. */
static void cuda_staged_decl(Emit *E, Buf *out, const IrNode *n)
{
    const char *T = tname(E, n->elem);
    if (!E->k || !register_reduce(E->ir, E->k, n, E->reduce_shape))
        bprintf(out, "    __shared__ %s stage_r%d[DPP_PAD(DPP_THREADS * DPP_ITEMS)];\n", T, n->id);
    bprintf(out, "    __shared__ %s warp_r%d[DPP_WARPS + 1];\n", T, n->id);
    bprintf(out, "    %s acc_r%d = %s_neutral();\n", T, n->id, op_name(E, n->op));
}

/* Folds one staged reduce's tile in order: each thread its own items, then
 * the block, into the block's accumulator (thread 0). */
static void cuda_fold_staged(Emit *E, Buf *out, const IrNode *n)
{
    const char *T = tname(E, n->elem), *op = op_name(E, n->op);
    bprintf(out, "        {\n            %s x = %s_neutral();\n", T, op);
    bprintf(out, "            for (int j = 0; j < DPP_ITEMS; j++) {\n"
                 "                const int idx = (int)threadIdx.x * DPP_ITEMS + j;\n"
                 "                if (idx < count)\n"
                 "                    x = %s(x, stage_r%d[DPP_PAD(idx)]);\n            }\n", op, n->id);
    bprintf(out, "            x = dpp_block_reduce<%s, %s>(x, warp_r%d, %s_neutral());\n", T, op, n->id, op);
    bprintf(out, "            if (threadIdx.x == 0)\n                acc_r%d = %s(acc_r%d, x);\n        }\n", n->id, op,
            n->id);
}

static void cuda_fold_tile(Emit *E, Buf *out, const IrKernel *k)
{
    for (int i = 0; i < k->nnodes; i++)
        if (staged_reduce(E->ir, k, k->nodes[i]) && !register_reduce(E->ir, k, k->nodes[i], E->reduce_shape))
            cuda_fold_staged(E, out, k->nodes[i]);
}

/* A reduce kernel with an ordered (staged) reduce gives each warp a
 * contiguous part of its block's range, folded tile by tile through the
 * warp's own rows of the stage: no block-wide barrier until the end, where
 * the warps' folds are combined in order.  count is how many of the warp
 * tile's 32 * items elements exist; the body's slot is its stage index, e
 * its element. */
static void cuda_warp_tile_loop(Buf *out, const Buf *body)
{
    cuda_items_loop(out, body, "32",
                    "            const int slot = warp * 32 * DPP_ITEMS + i * 32 + lane;\n"
                    "            const int64_t e = tile + i * 32 + lane;\n",
                    "i * 32 + lane");
}

/* Each lane folds its own items of a warp's tile (those where guard holds)
 * from stage at base in order, the warp its lanes, lane 0 into acc. */
static void cuda_warp_fold(Buf *out, const char *T, const char *op, const char *stage, const char *base,
                           const char *guard, const char *acc)
{
    bprintf(out, "        {\n            %s x = %s_neutral();\n", T, op);
    bprintf(out, "            for (int j = 0; j < DPP_ITEMS; j++) {\n"
                 "                const int idx = lane * DPP_ITEMS + j;\n"
                 "                if (%s)\n"
                 "                    x = %s(x, %s[DPP_PAD(%s + idx)]);\n            }\n",
            guard, op, stage, base);
    bprintf(out, "            x = dpp_warp_reduce<%s, %s>(x);\n"
                 "            if (lane == 0)\n                %s = %s(%s, x);\n        }\n",
            T, op, acc, op, acc);
}

/* The warp tile's fold of each ordered reduce, into the warp's accumulator. */
static void cuda_fold_warp_tile(Emit *E, Buf *out, const IrKernel *k)
{
    for (int i = 0; i < k->nnodes; i++) {
        const IrNode *n = k->nodes[i];
        if (!staged_reduce(E->ir, k, n) || register_reduce(E->ir, k, n, true))
            continue;
        cuda_warp_fold(out, tname(E, n->elem), op_name(E, n->op), fmt(E, "stage_r%d", n->id), "warp * 32 * DPP_ITEMS",
                       "idx < count", fmt(E, "acc_r%d", n->id));
    }
}

/* Thread 0 combines the warps' accumulators in warp order. */
static void cuda_join_warps(Emit *E, Buf *out, const IrKernel *k)
{
    for (int i = 0; i < k->nnodes; i++) {
        const IrNode *n = k->nodes[i];
        if (!staged_reduce(E->ir, k, n) || register_reduce(E->ir, k, n, true))
            continue;
        const char *op = op_name(E, n->op);
        bprintf(out, "    if (lane == 0)\n        warp_r%d[warp] = acc_r%d;\n    __syncthreads();\n"
                     "    if (threadIdx.x == 0) {\n        acc_r%d = warp_r%d[0];\n"
                     "        for (int w = 1; w < DPP_WARPS; w++)\n            acc_r%d = %s(acc_r%d, warp_r%d[w]);\n    }\n"
                     "    __syncthreads();\n",
                n->id, n->id, n->id, n->id, n->id, op, n->id, n->id);
    }
}

/* Publishes each block's (or tile's) partial; the last to finish combines
 * them in order and stores the result. */
static void cuda_complete(Emit *E, Buf *out, const IrKernel *k, const char *slot, int64_t offset0)
{
    int64_t offset = offset0;
    bool any = false;
    for (int i = 0; i < k->nnodes; i++) {
        const IrNode *n = k->nodes[i];
        if (!staged_reduce(E->ir, k, n))
            continue;
        const char *T = tname(E, n->elem);
        bprintf(out, "    dpp_slot<%s> *part_r%d = (dpp_slot<%s> *)(scratch + (size_t)%lld * gridDim.x);\n", T, n->id, T,
                (long long)offset);
        offset += (int64_t)slot_size(n->elem);
        any = true;
    }
    if (!any)
        return;
    bprintf(out, "    __shared__ bool last;\n    if (threadIdx.x == 0) {\n");
    for (int i = 0; i < k->nnodes; i++) {
        const IrNode *n = k->nodes[i];
        if (staged_reduce(E->ir, k, n))
            bprintf(out, "        dpp_store_cg(&part_r%d[%s], acc_r%d);\n", n->id, slot, n->id);
    }
    bprintf(out, "        __threadfence();\n"
                 "        last = atomicAdd(&flags[1], 1u) == gridDim.x - 1;\n"
                 "        if (last)\n            flags[1] = 0; /* every block has counted: ready for the next launch */\n    }\n"
                 "    __syncthreads();\n    if (last) {\n        __threadfence();\n");
    for (int i = 0; i < k->nnodes; i++) {
        const IrNode *n = k->nodes[i];
        if (!staged_reduce(E->ir, k, n))
            continue;
        const char *T = tname(E, n->elem), *op = op_name(E, n->op);
        const char *b = buffer(E, n);
        bprintf(out, "        {\n            %s x = dpp_combine<%s, %s>(part_r%d, gridDim.x, %s_neutral(), warp_r%d);\n", T, T,
                op, n->id, op, n->id);
        bprintf(out, "            if (threadIdx.x == 0)\n                %s[0] = x;\n        }\n", b);
    }
    bprintf(out, "    }\n");
}

static void cuda_stage_decls(Emit *E, Buf *out, const IrKernel *k)
{
    for (int i = 0; i < k->nnodes; i++) {
        const IrNode *n = k->nodes[i];
        const char *T = tname(E, n->elem);
        if (staged_reduce(E->ir, k, n))
            cuda_staged_decl(E, out, n);
        if (n == k->scan) {
            bprintf(out, "    __shared__ %s stage_s%d[DPP_PAD(DPP_THREADS * DPP_ITEMS)];\n", T, n->id);
            bprintf(out, "    __shared__ %s warp_s%d[DPP_WARPS + 1];\n", T, n->id);
            bprintf(out, "    __shared__ %s prefix_s%d;\n", T, n->id);
            bprintf(out, "    __shared__ %s carry_s%d[DPP_THREADS];\n", T, n->id);
        }
    }
}

/* The segment length, in a block of its own: what it defines (its lets)
 * may also be defined by the prologue. */
static void cuda_inner_extent(Buf *out, Buf *ext, const char *inner)
{
    bprintf(out, "    int64_t inner;\n    {\n");
    bappend(out, ext);
    bprintf(out, "        inner = (int64_t)(%s) < 0 ? 0 : (int64_t)(%s);\n    }\n", inner, inner);
}

/* Segments shared by threads, for a kernel whose segmented reduce can be
 * split (k->split): k<N>_part gives one element's value, k<N>_join finishes
 * a row from its partials in order.  k<N>_rows_warp gives each row a warp;
 * k<N>_rows gives each row one or more blocks, each a contiguous range of
 * per_block elements, the last block of a row to finish joining it.  Both
 * stage the values in shared memory and fold them in order, or, when the
 * operator commutes, fold them in registers. */
static void emit_rows_cuda(Emit *E, Buf *out, const IrKernel *k)
{
    const IrNode *r = k->split;
    const char *T = tname(E, r->elem), *op = op_name(E, r->op);
    const char *chunk = fmt(E, "k%d_chunk", k->id);
    bprintf(out, "typedef struct { char unused; %s p%d; } %s;\n\n", T, r->id, chunk);
    emit_split(E, out, k, 1, chunk);
    emit_split(E, out, k, 2, chunk);
    /* the inner extent, from the host scalars */
    Buf ext = {0};
    Emit saved = *E;
    E->nscope = 0;
    E->cur = &ext;
    E->indent = 2;
    const char *inner = expr(E, E->ir->axes[ir_find(E->ir, k->inner_axis)].extent);
    E->cur = saved.cur;
    E->indent = saved.indent;
    E->nscope = saved.nscope;
    const char *value = fmt(E, "{ %s c; k%d_part(row, a, a + 1, 0, A, (char *)&c, status, counts); v = c.p%d; }", chunk,
                            k->id, r->id);
    /* a warp per row */
    bprintf(out, "extern \"C\" __global__ void __launch_bounds__(DPP_THREADS) k%d_rows_warp%s\n{\n", k->id,
            cuda_params);
    bprintf(out, "    (void)per_block; (void)scratch; (void)flags; (void)states; (void)epoch;\n");
    prologue(E, out);
    cuda_inner_extent(out, &ext, inner);
    bool commutes = commutative_op(E->ir, r->op);
    bprintf(out, "    const int warp = threadIdx.x >> 5, lane = threadIdx.x & 31;\n"
                 "    const int64_t row = (int64_t)blockIdx.x * DPP_WARPS + warp;\n"
                 "    if (row >= total)\n        return;\n");
    bprintf(out, "    %s acc = %s_neutral();\n", T, op);
    /* with a commuting operator, one element's value folded into the
     * warp's (acc) or the block's (acc_r<N>) accumulator */
    Buf fold = {0}, fold_block = {0};
    bprintf(&fold, "                %s v;\n                %s\n                acc = %s(acc, v);\n", T, value, op);
    bprintf(&fold_block, "                %s v;\n                %s\n                acc_r%d = %s(acc_r%d, v);\n", T, value,
            r->id, op, r->id);
    if (commutes) {
        /* each lane folds its elements in registers, the warp its lanes at the end */
        bprintf(out, "    for (int64_t tile = 0; tile < inner; tile += 32 * DPP_ITEMS) {\n"
                     "        const int count = (int)(inner - tile < 32 * DPP_ITEMS ? inner - tile : 32 * DPP_ITEMS);\n");
        cuda_items_loop(out, &fold, "32",
                        "            const int slot = i * 32 + lane;\n"
                        "            const int64_t a = tile + slot;\n",
                        "slot");
        bprintf(out, "    }\n    acc = dpp_warp_reduce<%s, %s>(acc);\n", T, op);
    } else {
    bprintf(out, "    __shared__ %s stage[DPP_PAD(DPP_THREADS * DPP_ITEMS)];\n"
                 "    const int base = warp * 32 * DPP_ITEMS;\n", T);
    bprintf(out, "    for (int64_t tile = 0; tile < inner; tile += 32 * DPP_ITEMS) {\n"
                 "        for (int i = 0; i < DPP_ITEMS; i++) {\n"
                 "            const int slot = i * 32 + lane;\n"
                 "            const int64_t a = tile + slot;\n"
                 "            if (a < inner) {\n                %s v;\n                %s\n"
                 "                stage[DPP_PAD(base + slot)] = v;\n            }\n        }\n"
                 "        __syncwarp();\n", T, value);
    cuda_warp_fold(out, T, op, "stage", "base", "tile + idx < inner", "acc");
    bprintf(out, "        __syncwarp();\n    }\n");
    }
    bprintf(out, "    if (lane == 0) {\n        %s c;\n        c.p%d = acc;\n"
                 "        k%d_join(row, 1, A, (char *)&c, status, counts);\n    }\n}\n\n", chunk, r->id, k->id);
    /* blocks per row */
    bprintf(out, "extern \"C\" __global__ void __launch_bounds__(DPP_THREADS) k%d_rows%s\n{\n", k->id, cuda_params);
    prologue(E, out);
    cuda_inner_extent(out, &ext, inner);
    bprintf(out, "    const int64_t parts = inner > 0 ? (inner + per_block - 1) / per_block : 1;\n"
                 "    const int64_t row = (int64_t)blockIdx.x / parts, part = (int64_t)blockIdx.x %% parts;\n"
                 "    const int64_t lo = part * per_block;\n"
                 "    const int64_t hi = lo + per_block < inner ? lo + per_block : inner;\n"
                 "    (void)total;\n");
    if (commutes) {
        /* in registers, as in the warp kernel; the block's threads at the end */
        bprintf(out, "    __shared__ %s warp_r%d[DPP_WARPS + 1];\n    %s acc_r%d = %s_neutral();\n", T, r->id, T, r->id, op);
        bprintf(out, "    for (int64_t tile = lo; tile < hi; tile += DPP_THREADS * DPP_ITEMS) {\n%s", cuda_tile_count);
        cuda_items_loop(out, &fold_block, "DPP_THREADS",
                        "            const int slot = i * DPP_THREADS + (int)threadIdx.x;\n"
                        "            const int64_t a = tile + slot;\n",
                        "slot");
        bprintf(out, "    }\n    acc_r%d = dpp_block_reduce<%s, %s>(acc_r%d, warp_r%d, %s_neutral());\n", r->id, T, op,
                r->id, r->id, op);
    } else {
    cuda_staged_decl(E, out, r);
    bprintf(out, "    for (int64_t tile = lo; tile < hi; tile += DPP_THREADS * DPP_ITEMS) {\n%s"
                 "        for (int i = 0; i < DPP_ITEMS; i++) {\n"
                 "            const int slot = i * DPP_THREADS + (int)threadIdx.x;\n"
                 "            const int64_t a = tile + slot;\n"
                 "            if (slot < count) {\n                %s v;\n                %s\n"
                 "                stage_r%d[DPP_PAD(slot)] = v;\n            }\n        }\n"
                 "        __syncthreads();\n", cuda_tile_count, T, value, r->id);
    cuda_fold_staged(E, out, r);
    bprintf(out, "    }\n");
    }
    bprintf(out, "    if (threadIdx.x != 0)\n        return;\n"
                 "    if (parts == 1) {\n        %s c;\n        c.p%d = acc_r%d;\n"
                 "        k%d_join(row, 1, A, (char *)&c, status, counts);\n        return;\n    }\n",
            chunk, r->id, r->id, k->id);
    bprintf(out, "    %s *chunks = (%s *)scratch + row * parts;\n"
                 "    chunks[part].p%d = acc_r%d;\n"
                 "    __threadfence();\n"
                 "    if (atomicAdd(&flags[2 + row], 1u) == parts - 1) {\n"
                 "        flags[2 + row] = 0; /* the row's parts have all counted */\n"
                 "        __threadfence();\n"
                 "        k%d_join(row, parts, A, (char *)chunks, status, counts);\n    }\n}\n\n",
            chunk, chunk, r->id, r->id, k->id);
    bfree(&ext);
    bfree(&fold);
    bfree(&fold_block);
}

static void emit_kernel_cuda(Emit *E, Buf *out, const IrKernel *k)
{
    E->k = k;
    CudaKernelInfo info;
    cuda_kernel_info(E->ir, k, &info);
    memset(E->uses_buffer, 0, sizeof(bool) * (size_t)E->ir->nnodes);
    bool in_up[512] = {0};
    E->in_up = in_up;
    Buf code = {0};
    if (info.shape == CUDA_ELEMENTS) {
        Buf body = {0};
        cuda_body(E, k, false, &body, 2);
        /* one element a thread where four would spread a warp's reads over
         * four times the memory: a segmented kernel's rows, a body's gathers */
        VecBody vec = {0};
        if (!k->split) {
            cuda_vec_body(E, k, false, &vec, 4, 4);
            if (E->vec_gathers) {
                bfree(&vec.body);
                vec = (VecBody){0};
            }
        }
        bprintf(&code, "    int64_t evaluated = 0, sampled = 0;\n    (void)sampled;\n");
        cuda_elements_loop(E, &code, &body, &vec);
        bfree(&body);
        bfree(&vec.body);
    } else if (info.shape == CUDA_REDUCE) {
        Buf body = {0};
        E->reduce_shape = true;
        cuda_body(E, k, false, &body, 4);
        bprintf(&code, "    int64_t evaluated = 0, sampled = 0;\n    (void)sampled;\n");
        cuda_stage_decls(E, &code, k);
        bool staged = false;
        for (int i = 0; i < k->nnodes; i++)
            staged |= staged_reduce(E->ir, k, k->nodes[i]) && !register_reduce(E->ir, k, k->nodes[i], true);
        bprintf(&code, "    const int64_t lo = (int64_t)blockIdx.x * per_block;\n"
                       "    const int64_t hi = lo + per_block < total ? lo + per_block : total;\n");
        if (staged) {
            /* per_block is a whole number of tiles: of warp tiles per warp */
            bprintf(&code, "    const int warp = threadIdx.x >> 5, lane = threadIdx.x & 31;\n"
                           "    const int64_t wlo = lo + warp * (per_block / DPP_WARPS);\n"
                           "    const int64_t whi = wlo + per_block / DPP_WARPS < hi ? wlo + per_block / DPP_WARPS : hi;\n"
                           "    for (int64_t tile = wlo; tile < whi; tile += 32 * DPP_ITEMS) {\n"
                           "        const int count = (int)(whi - tile < 32 * DPP_ITEMS ? whi - tile : 32 * DPP_ITEMS);\n");
            cuda_warp_tile_loop(&code, &body);
            bprintf(&code, "        __syncwarp();\n");
            cuda_fold_warp_tile(E, &code, k);
            bprintf(&code, "        __syncwarp();\n    }\n");
            cuda_join_warps(E, &code, k);
        } else {
            VecBody vec;
            cuda_vec_body(E, k, false, &vec, 4, info.items);
            bprintf(&code, "    for (int64_t tile = lo; tile < hi; tile += DPP_THREADS * DPP_ITEMS) {\n");
            bprintf(&code, "%s", cuda_tile_count);
            cuda_tile_loop(E, &code, &body, &vec);
            bprintf(&code, "    }\n");
            bfree(&vec.body);
        }
        for (int i = 0; i < k->nnodes; i++) {
            const IrNode *n = k->nodes[i];
            if (!register_reduce(E->ir, k, n, true))
                continue;
            const char *T = tname(E, n->elem), *op = op_name(E, n->op);
            bprintf(&code, "    acc_r%d = dpp_block_reduce<%s, %s>(acc_r%d, warp_r%d, %s_neutral());\n", n->id, T, op,
                    n->id, n->id, op);
        }
        E->reduce_shape = false;
        cuda_complete(E, &code, k, "blockIdx.x", 0);
        bfree(&body);
    } else {
        const IrNode *s = k->scan;
        const char *T = tname(E, s->elem), *op = op_name(E, s->op);
        if (k->nnodes <= 512) {
            UpCtx up = {k, in_up};
            mark_up_node(s, &up);
        }
        Buf upb = {0}, runb = {0};
        cuda_body(E, k, true, &upb, 4);
        cuda_body(E, k, false, &runb, 4);
        VecBody upv, runv;
        cuda_vec_body(E, k, true, &upv, 4, info.items);
        cuda_vec_body(E, k, false, &runv, 4, info.items);
        bprintf(&code, "    int64_t evaluated = 0, sampled = 0;\n    (void)sampled;\n");
        cuda_stage_decls(E, &code, k);
        bprintf(&code, "    __shared__ long long tile_id;\n"
                       "    if (threadIdx.x == 0) {\n        tile_id = atomicAdd(&flags[0], 1u);\n"
                       "        if (tile_id == gridDim.x - 1)\n"
                       "            flags[0] = 0; /* the last tile handed out: ready for the next launch */\n    }\n"
                       "    __syncthreads();\n"
                       "    const int64_t tile = (int64_t)tile_id * (DPP_THREADS * DPP_ITEMS);\n"
                       "    const int64_t hi = tile + DPP_THREADS * DPP_ITEMS < total ? tile + DPP_THREADS * DPP_ITEMS : total;\n"
                       "    const int count = (int)(hi - tile);\n"
                       "    /* up: the scan's inputs, staged */\n    {\n");
        cuda_tile_loop(E, &code, &upb, &upv);
        bprintf(&code, "    }\n    __syncthreads();\n");
        bprintf(&code, "    {\n        /* each thread scans its own items, the block its threads' totals */\n"
                       "        %s x = %s_neutral();\n", T, op);
        Buf local = {0};
        bprintf(&local, "                x = %s(x, stage_s%d[DPP_PAD(idx)]);\n"
                        "                stage_s%d[DPP_PAD(idx)] = x;\n", op, s->id, s->id);
        cuda_items_loop(&code, &local, "DPP_THREADS", "            const int idx = (int)threadIdx.x * DPP_ITEMS + i;\n",
                        "idx");
        bfree(&local);
        bprintf(&code, "        %s aggregate;\n"
                       "        const %s before = dpp_block_exclusive_scan<%s, %s>(x, %s_neutral(), warp_s%d, &aggregate);\n",
                T, T, T, op, op, s->id);
        bprintf(&code, "        dpp_slot<%s> *agg = (dpp_slot<%s> *)scratch, *inc = agg + gridDim.x;\n", T, T);
        bprintf(&code, "        if (threadIdx.x < 32) {\n"
                       "            const %s p = dpp_look_back<%s, %s>(agg, inc, states, epoch, tile_id, aggregate, %s_neutral());\n"
                       "            if (threadIdx.x == 0)\n                prefix_s%d = p;\n        }\n"
                       "        __syncthreads();\n"
                       "        /* what comes before each thread's items; the run phase adds it */\n"
                       "        carry_s%d[threadIdx.x] = %s(prefix_s%d, before);\n"
                       "        __syncthreads();\n    }\n",
                T, T, op, op, s->id, s->id, op, s->id);
        bprintf(&code, "    /* run: the scan's values and what reads them */\n    {\n");
        cuda_tile_loop(E, &code, &runb, &runv);
        bprintf(&code, "        __syncthreads();\n");
        cuda_fold_tile(E, &code, k);
        bprintf(&code, "    }\n");
        cuda_complete(E, &code, k, "tile_id", 2 * (int64_t)slot_size(s->elem));
        bfree(&upb);
        bfree(&runb);
        bfree(&upv.body);
        bfree(&runv.body);
    }
    bprintf(&code, "    DPP_FLUSH_COUNTS();\n");
    bprintf(out, "#undef DPP_ITEMS\n#define DPP_ITEMS %d\n", info.items);
    bprintf(out, "extern \"C\" __global__ void __launch_bounds__(DPP_THREADS) k%d%s\n{\n", k->id, cuda_params);
    prologue(E, out);
    bappend(out, &code);
    bprintf(out, "}\n\n");
    bfree(&code);
    if (k->split)
        emit_rows_cuda(E, out, k);
}

/* Block-wide primitives for user operators of any element type: values
 * move between lanes word by word; every combination keeps the operands'
 * order, so non-commutative operators are right. */
static const char prims_cuda[] =
    "#define DPP_WARPS (DPP_THREADS / 32)\n"
    "#define DPP_PAD(i) ((i) + ((i) >> 5)) /* one word of padding per 32: no bank conflicts */\n"
    "/* a value as the 32-bit words shuffles and L2 accesses move */\n"
    "template <typename T> union dpp_slot { T v; unsigned w[(sizeof(T) + 3) / 4]; };\n"
    "template <typename T> __device__ __forceinline__ T dpp_shfl_down(T v, int d)\n"
    "{\n"
    "    dpp_slot<T> u;\n"
    "    u.v = v;\n"
    "#pragma unroll\n"
    "    for (int i = 0; i < (int)(sizeof(u.w) / 4); i++) u.w[i] = __shfl_down_sync(0xffffffffu, u.w[i], d);\n"
    "    return u.v;\n"
    "}\n"
    "template <typename T> __device__ __forceinline__ T dpp_shfl(T v, int src)\n"
    "{\n"
    "    dpp_slot<T> u;\n"
    "    u.v = v;\n"
    "#pragma unroll\n"
    "    for (int i = 0; i < (int)(sizeof(u.w) / 4); i++) u.w[i] = __shfl_sync(0xffffffffu, u.w[i], src);\n"
    "    return u.v;\n"
    "}\n"
    "template <typename T> __device__ __forceinline__ T dpp_shfl_up(T v, int d)\n"
    "{\n"
    "    dpp_slot<T> u;\n"
    "    u.v = v;\n"
    "#pragma unroll\n"
    "    for (int i = 0; i < (int)(sizeof(u.w) / 4); i++) u.w[i] = __shfl_up_sync(0xffffffffu, u.w[i], d);\n"
    "    return u.v;\n"
    "}\n"
    "/* a full tile's items in groups of four neighbouring elements (cuda_vec_body) */\n"
    "#define DPP_VSLOT(i) (((i) >> 2) * DPP_THREADS * 4 + (int)threadIdx.x * 4 + ((i) & 3))\n"
    "/* four neighbouring elements as one to four vector accesses of 16, 8 or 4\n"
    " * bytes, for which p must be aligned */\n"
    "template <typename T> __device__ __forceinline__ bool dpp_aligned4(const T *p)\n"
    "{\n"
    "    const unsigned long long a = 4 * sizeof(T) % 16 == 0 ? 16 : 4 * sizeof(T) % 8 == 0 ? 8 : 4;\n"
    "    return ((unsigned long long)p & (a - 1)) == 0;\n"
    "}\n"
    "template <typename W, typename T> __device__ __forceinline__ void dpp_move4(T *to, const T *from)\n"
    "{\n"
    "    W w[4 * sizeof(T) / sizeof(W)];\n"
    "#pragma unroll\n"
    "    for (int k = 0; k < (int)(4 * sizeof(T) / sizeof(W)); k++) w[k] = ((const W *)from)[k];\n"
    "    memcpy(to, w, sizeof w);\n"
    "}\n"
    "template <typename T> __device__ __forceinline__ void dpp_load4(T *to, const T *from)\n"
    "{\n"
    "    if constexpr (4 * sizeof(T) % 16 == 0) dpp_move4<uint4>(to, from);\n"
    "    else if constexpr (4 * sizeof(T) % 8 == 0) dpp_move4<uint2>(to, from);\n"
    "    else dpp_move4<unsigned>(to, from);\n"
    "}\n"
    "template <typename W, typename T> __device__ __forceinline__ void dpp_put4(T *to, const T *from)\n"
    "{\n"
    "    W w[4 * sizeof(T) / sizeof(W)];\n"
    "    memcpy(w, from, sizeof w);\n"
    "#pragma unroll\n"
    "    for (int k = 0; k < (int)(4 * sizeof(T) / sizeof(W)); k++) ((W *)to)[k] = w[k];\n"
    "}\n"
    "template <typename T> __device__ __forceinline__ void dpp_store4(T *to, const T *from)\n"
    "{\n"
    "    if constexpr (4 * sizeof(T) % 16 == 0) dpp_put4<uint4>(to, from);\n"
    "    else if constexpr (4 * sizeof(T) % 8 == 0) dpp_put4<uint2>(to, from);\n"
    "    else dpp_put4<unsigned>(to, from);\n"
    "}\n"
    "/* stores and loads that bypass L1, for values other blocks publish */\n"
    "template <typename T> __device__ __forceinline__ void dpp_store_cg(dpp_slot<T> *p, T v)\n"
    "{\n"
    "    dpp_slot<T> u;\n"
    "    u.v = v;\n"
    "#pragma unroll\n"
    "    for (int i = 0; i < (int)(sizeof(u.w) / 4); i++) __stcg(&p->w[i], u.w[i]);\n"
    "}\n"
    "template <typename T> __device__ __forceinline__ T dpp_load_cg(const dpp_slot<T> *p)\n"
    "{\n"
    "    dpp_slot<T> u;\n"
    "#pragma unroll\n"
    "    for (int i = 0; i < (int)(sizeof(u.w) / 4); i++) u.w[i] = __ldcg(&p->w[i]);\n"
    "    return u.v;\n"
    "}\n"
    "/* lane 0 gets x[0] op x[1] op ... op x[31] */\n"
    "template <typename T, T (*OP)(T, T)> __device__ __forceinline__ T dpp_warp_reduce(T x)\n"
    "{\n"
    "    const int lane = threadIdx.x & 31;\n"
    "#pragma unroll\n"
    "    for (int d = 1; d < 32; d *= 2) {\n"
    "        T y = dpp_shfl_down(x, d);\n"
    "        if (lane + d < 32) x = OP(x, y);\n"
    "    }\n"
    "    return x;\n"
    "}\n"
    "/* thread 0 gets the block's values combined in thread order */\n"
    "template <typename T, T (*OP)(T, T)> __device__ T dpp_block_reduce(T x, T *warp_sh, T neutral)\n"
    "{\n"
    "    const int lane = threadIdx.x & 31, warp = threadIdx.x >> 5;\n"
    "    x = dpp_warp_reduce<T, OP>(x);\n"
    "    if (lane == 0) warp_sh[warp] = x;\n"
    "    __syncthreads();\n"
    "    if (warp == 0) x = dpp_warp_reduce<T, OP>(lane < DPP_WARPS ? warp_sh[lane] : neutral);\n"
    "    __syncthreads();\n"
    "    return x;\n"
    "}\n"
    "template <typename T, T (*OP)(T, T)> __device__ __forceinline__ T dpp_warp_scan(T x)\n"
    "{\n"
    "    const int lane = threadIdx.x & 31;\n"
    "#pragma unroll\n"
    "    for (int d = 1; d < 32; d *= 2) {\n"
    "        T y = dpp_shfl_up(x, d);\n"
    "        if (lane >= d) x = OP(y, x);\n"
    "    }\n"
    "    return x;\n"
    "}\n"
    "/* each thread gets the combination of the threads before it; *total the block's */\n"
    "template <typename T, T (*OP)(T, T)> __device__ T dpp_block_exclusive_scan(T x, T neutral, T *warp_sh, T *total)\n"
    "{\n"
    "    const int lane = threadIdx.x & 31, warp = threadIdx.x >> 5;\n"
    "    T inc = dpp_warp_scan<T, OP>(x);\n"
    "    T exc = dpp_shfl_up(inc, 1);\n"
    "    if (lane == 0) exc = neutral;\n"
    "    if (lane == 31) warp_sh[warp] = inc;\n"
    "    __syncthreads();\n"
    "    if (warp == 0) {\n"
    "        T w = dpp_warp_scan<T, OP>(lane < DPP_WARPS ? warp_sh[lane] : neutral);\n"
    "        T before = dpp_shfl_up(w, 1);\n"
    "        if (lane == 0) before = neutral;\n"
    "        if (lane < DPP_WARPS) warp_sh[lane] = before;\n"
    "        if (lane == DPP_WARPS - 1) warp_sh[DPP_WARPS] = w;\n"
    "    }\n"
    "    __syncthreads();\n"
    "    T r = OP(warp_sh[warp], exc);\n"
    "    *total = warp_sh[DPP_WARPS];\n"
    "    __syncthreads();\n"
    "    return r;\n"
    "}\n"
    "/* the block combines n published partials in order */\n"
    "template <typename T, T (*OP)(T, T)> __device__ T dpp_combine(const dpp_slot<T> *part, unsigned n, T neutral, T *warp_sh)\n"
    "{\n"
    "    const unsigned per = (n + DPP_THREADS - 1) / DPP_THREADS;\n"
    "    const unsigned lo = threadIdx.x * per, hi = lo + per < n ? lo + per : n;\n"
    "    T x = neutral;\n"
    "    for (unsigned i = lo; i < hi; i++) x = OP(x, dpp_load_cg(&part[i]));\n"
    "    return dpp_block_reduce<T, OP>(x, warp_sh, neutral);\n"
    "}\n"
    "/* hardware trilinear filtering, texel centres at integer coordinates and\n"
    " * the same border rule as dpp_sample: outside [-0.5, n - 0.5] it is 0,\n"
    " * inside the clamp address mode repeats the outer texels */\n"
    "__device__ __forceinline__ float dpp_tex_sample(unsigned long long tex, int64_t nz, int64_t ny, int64_t nx,\n"
    "                                                dpp_f32x3 p, float scale)\n"
    "{\n"
    "    const int64_t n[3] = {nx, ny, nz};\n"
    "#pragma unroll\n"
    "    for (int a = 0; a < 3; a++)\n"
    "        if (n[a] == 0 || !(p.v[a] >= -0.5f && (double)p.v[a] <= (double)n[a] - 0.5)) return 0.0f;\n"
    "    return scale * tex3D<float>(tex, p.v[0] + 0.5f, p.v[1] + 0.5f, p.v[2] + 0.5f);\n"
    "}\n"
    "/* a look-back's wait for a tile's state: a spin, or with DPP_BACKOFF_NS a\n"
    " * sleep, which leaves L2 to other blocks' loads and stores (for tuning) */\n"
    "__device__ __forceinline__ void dpp_backoff()\n"
    "{\n"
    "    if (DPP_BACKOFF_NS > 0) __nanosleep(DPP_BACKOFF_NS);\n"
    "}\n"
    "/* a look-back window's values (lane l: tile p - l; neutral past the nearest\n"
    " * inclusive prefix) combined in tile order, on every lane */\n"
    "template <typename T, T (*OP)(T, T)> __device__ __forceinline__ T dpp_window(T v)\n"
    "{\n"
    "    /* tiles in ascending order are lanes in descending order */\n"
    "    const T w = dpp_warp_reduce<T, OP>(dpp_shfl(v, 31 - (int)(threadIdx.x & 31)));\n"
    "    return dpp_shfl(w, 0);\n"
    "}\n"
    "/* decoupled look-back, by the first warp of a tile: publishes the tile's\n"
    " * aggregate, then looks at the 32 tiles before it at once: where one has\n"
    " * its inclusive prefix, the nearest such and the aggregates after it are\n"
    " * combined in tile order and the walk ends; else all 32 aggregates are, and\n"
    " * the window moves back.  Publishes the tile's inclusive prefix and returns\n"
    " * the exclusive one.  A flag is the launch's epoch times 4 plus 1 for an\n"
    " * aggregate, 2 for an inclusive prefix; a flag of another epoch (an earlier\n"
    " * launch's, or 0) is nothing yet, so the state needs no clearing between\n"
    " * launches.  The values are in agg and inc, published before their flag. */\n"
    "template <typename T, T (*OP)(T, T)>\n"
    "__device__ T dpp_look_back_split(dpp_slot<T> *agg, dpp_slot<T> *inc, unsigned *flags, unsigned epoch, long long tile,\n"
    "                                T aggregate, T neutral)\n"
    "{\n"
    "    const int lane = threadIdx.x & 31;\n"
    "    if (tile == 0) {\n"
    "        if (lane == 0) {\n"
    "            dpp_store_cg(&inc[0], aggregate);\n"
    "            __threadfence();\n"
    "            atomicExch(&flags[0], epoch << 2 | 2u);\n"
    "        }\n"
    "        return neutral;\n"
    "    }\n"
    "    if (lane == 0) {\n"
    "        dpp_store_cg(&agg[tile], aggregate);\n"
    "        __threadfence();\n"
    "        atomicExch(&flags[tile], epoch << 2 | 1u);\n"
    "    }\n"
    "    dpp_backoff(); /* the tiles before have a moment to publish */\n"
    "    T prefix = neutral;\n"
    "    for (long long p = tile - 1;; p -= 32) {\n"
    "        const long long q = p - lane; /* lane l looks at tile p - l */\n"
    "        unsigned f = 2;\n"
    "        if (q >= 0)\n"
    "            while (((f = *(volatile unsigned *)&flags[q]) >> 2) != epoch)\n"
    "                dpp_backoff();\n"
    "        f &= 3u;\n"
    "        __syncwarp();\n"
    "        __threadfence();\n"
    "        const unsigned have = __ballot_sync(0xffffffffu, f == 2);\n"
    "        const int first = have ? __ffs(have) - 1 : 32; /* the nearest tile with its prefix */\n"
    "        T v = neutral;\n"
    "        if (q >= 0 && lane <= first)\n"
    "            v = f == 2 ? dpp_load_cg(&inc[q]) : dpp_load_cg(&agg[q]);\n"
    "        prefix = OP(dpp_window<T, OP>(v), prefix);\n"
    "        if (have)\n"
    "            break;\n"
    "    }\n"
    "    if (lane == 0) {\n"
    "        dpp_store_cg(&inc[tile], OP(prefix, aggregate));\n"
    "        __threadfence();\n"
    "        atomicExch(&flags[tile], epoch << 2 | 2u);\n"
    "    }\n"
    "    return prefix;\n"
    "}\n"
    "/* The same walk for a value of at most 4 bytes: a tile's state is one\n"
    " * 8-byte word, its flag (with the epoch) in the high half and the value's bits in the low,\n"
    " * published and read in one access (no fence between value and flag, one\n"
    " * trip to L2 a step, as CUB's tile state for primitive types). */\n"
    "template <typename T> __device__ __forceinline__ unsigned long long dpp_pack(unsigned flag, T v)\n"
    "{\n"
    "    unsigned bits = 0;\n"
    "    memcpy(&bits, &v, sizeof(T));\n"
    "    return (unsigned long long)flag << 32 | bits;\n"
    "}\n"
    "template <typename T> __device__ __forceinline__ T dpp_unpack(unsigned long long w)\n"
    "{\n"
    "    const unsigned bits = (unsigned)w;\n"
    "    T v;\n"
    "    memcpy(&v, &bits, sizeof(T));\n"
    "    return v;\n"
    "}\n"
    "template <typename T, T (*OP)(T, T)>\n"
    "__device__ T dpp_look_back_packed(unsigned long long *state, unsigned epoch, long long tile, T aggregate, T neutral)\n"
    "{\n"
    "    const int lane = threadIdx.x & 31;\n"
    "    if (tile == 0) {\n"
    "        if (lane == 0)\n"
    "            atomicExch(&state[0], dpp_pack(epoch << 2 | 2u, aggregate));\n"
    "        return neutral;\n"
    "    }\n"
    "    if (lane == 0)\n"
    "        atomicExch(&state[tile], dpp_pack(epoch << 2 | 1u, aggregate));\n"
    "    dpp_backoff(); /* the tiles before have a moment to publish */\n"
    "    T prefix = neutral;\n"
    "    for (long long p = tile - 1;; p -= 32) {\n"
    "        const long long q = p - lane; /* lane l looks at tile p - l */\n"
    "        unsigned long long w = (unsigned long long)(epoch << 2 | 2u) << 32;\n"
    "        if (q >= 0)\n"
    "            while (((w = *(volatile unsigned long long *)&state[q]) >> 34) != epoch)\n"
    "                dpp_backoff();\n"
    "        const unsigned f = (unsigned)(w >> 32) & 3u;\n"
    "        const unsigned have = __ballot_sync(0xffffffffu, f == 2);\n"
    "        const int first = have ? __ffs(have) - 1 : 32; /* the nearest tile with its prefix */\n"
    "        const T v = q >= 0 && lane <= first ? dpp_unpack<T>(w) : neutral;\n"
    "        prefix = OP(dpp_window<T, OP>(v), prefix);\n"
    "        if (have)\n"
    "            break;\n"
    "    }\n"
    "    if (lane == 0)\n"
    "        atomicExch(&state[tile], dpp_pack(epoch << 2 | 2u, OP(prefix, aggregate)));\n"
    "    return prefix;\n"
    "}\n"
    "/* two words a tile: the packed states, or the split flags */\n"
    "template <typename T, T (*OP)(T, T)>\n"
    "__device__ T dpp_look_back(dpp_slot<T> *agg, dpp_slot<T> *inc, unsigned *flags, unsigned epoch, long long tile,\n"
    "                          T aggregate, T neutral)\n"
    "{\n"
    "    if constexpr (sizeof(T) <= 4)\n"
    "        return dpp_look_back_packed<T, OP>((unsigned long long *)flags, epoch, tile, aggregate, neutral);\n"
    "    else\n"
    "        return dpp_look_back_split<T, OP>(agg, inc, flags, epoch, tile, aggregate, neutral);\n"
    "}\n"
    "\n";

/* What differs between the dialects: headers, qualifiers, bit casts and atomics. */
static const char header_c[] =
    "#include <stdint.h>\n"
    "#include <math.h>\n"
    "\n"
    "#define DPP_LANES 8 /* independent accumulators per chunk */\n"
    "#define DPP_FN static inline\n"
    "#define DPP_RO(x) (x)\n"
    "#define DPP_LIT(T) (T)\n"
    "#define DPP_NANF __builtin_nanf(\"\")\n"
    "#define DPP_NAN __builtin_nan(\"\")\n"
    "#define DPP_INFF __builtin_inff()\n"
    "#define DPP_INF __builtin_inf()\n"
    "#define DPP_ISNAN(x) __builtin_isnan(x)\n"
    "#define DPP_ISINF(x) __builtin_isinf(x)\n"
    "#define DPP_ISFINITE(x) __builtin_isfinite(x)\n"
    "#define DPP_COUNT(p, n) __atomic_fetch_add(p, n, __ATOMIC_RELAXED)\n"
    "/* a kernel's counters, added to the run's: elements evaluated by reductions\n"
    " * that may stop early, and volume samples taken (when counted) */\n"
    "#define DPP_FLUSH_COUNTS() do { \\\n"
    "    if (evaluated) DPP_COUNT(counts, evaluated); \\\n"
    "    if (sampled) DPP_COUNT(counts + 1, sampled); } while (0)\n"
    "/* true for the first caller only: records where an error happened */\n"
    "#define DPP_CLAIM(p, v) __extension__({ int64_t none_ = 0; \\\n"
    "    __atomic_compare_exchange_n(p, &none_, v, 0, __ATOMIC_RELAXED, __ATOMIC_RELAXED); })\n"
    "typedef _Bool dpp_bool;\n"
    "static inline float dpp_u32_as_f32(uint32_t u) { float f; __builtin_memcpy(&f, &u, 4); return f; }\n"
    "static inline uint64_t dpp_f64_as_u64(double x) { uint64_t u; __builtin_memcpy(&u, &x, 8); return u; }\n"
    "\n";

/* NVRTC compiles C++ without the C library's headers: the fixed-width types
 * and limits are defined here, math functions are the device's own. */
static const char header_cuda[] =
    "typedef signed char int8_t;\n"
    "typedef short int16_t;\n"
    "typedef int int32_t;\n"
    "typedef long long int64_t;\n"
    "typedef unsigned char uint8_t;\n"
    "typedef unsigned short uint16_t;\n"
    "typedef unsigned int uint32_t;\n"
    "typedef unsigned long long uint64_t;\n"
    "#define INT32_MIN (-2147483647 - 1)\n"
    "#define INT32_MAX 2147483647\n"
    "#define INT64_MIN (-9223372036854775807LL - 1)\n"
    "#define INT64_MAX 9223372036854775807LL\n"
    "#define INT64_C(x) x##LL\n"
    "#define restrict __restrict__\n"
    "#define DPP_FN static __device__ __forceinline__\n"
    "/* an element of an array no thread writes while the kernel runs (a sampled\n"
    " * volume, a table), read through the read-only data cache */\n"
    "#define DPP_RO(x) __ldg(&(x))\n"
    "#define DPP_LIT(T) T\n"
    "#define DPP_NANF __int_as_float(0x7fc00000)\n"
    "#define DPP_NAN __longlong_as_double(0x7ff8000000000000LL)\n"
    "#define DPP_INFF __int_as_float(0x7f800000)\n"
    "#define DPP_INF __longlong_as_double(0x7ff0000000000000LL)\n"
    "#define DPP_ISNAN(x) isnan(x)\n"
    "#define DPP_ISINF(x) isinf(x)\n"
    "#define DPP_ISFINITE(x) isfinite(x)\n"
    "#define DPP_COUNT(p, n) atomicAdd((unsigned long long *)(p), (unsigned long long)(n))\n"
    "/* the samples taken are summed over the warp's active threads first: one\n"
    " * atomic a warp, not one a thread */\n"
    "static __device__ __forceinline__ void dpp_count_warp(long long *p, long long n)\n"
    "{\n"
    "    const unsigned m = __activemask();\n"
    "    const unsigned long long lo = __reduce_add_sync(m, (unsigned)(n & 0xffffffff));\n"
    "    const unsigned long long hi = __reduce_add_sync(m, (unsigned)(n >> 32));\n"
    "    if ((int)(threadIdx.x & 31) == __ffs(m) - 1 && (lo | hi))\n"
    "        atomicAdd((unsigned long long *)p, lo + (hi << 32));\n"
    "}\n"
    "#define DPP_FLUSH_COUNTS() do { \\\n"
    "    if (evaluated) DPP_COUNT(counts, evaluated); \\\n"
    "    if (DPP_COUNT_SAMPLES) dpp_count_warp(counts + 1, sampled); } while (0)\n"
    "#define DPP_CLAIM(p, v) (atomicCAS((unsigned long long *)(p), 0ull, (unsigned long long)(v)) == 0ull)\n"
    "typedef bool dpp_bool;\n"
    "DPP_FN float dpp_u32_as_f32(uint32_t u) { return __uint_as_float(u); }\n"
    "DPP_FN uint64_t dpp_f64_as_u64(double x) { return (uint64_t)__double_as_longlong(x); }\n"
    "\n";

/* The same in both dialects. */
static const char prelude_common[] =
    "typedef uint16_t dpp_f16;\n"
    "typedef struct { int64_t i[4]; double f[4]; } dpp_host;\n"
    "#define DPP_VEC(T, name) \\\n"
    "    typedef struct { T v[2]; } name##x2; typedef struct { T v[3]; } name##x3; \\\n"
    "    typedef struct { T v[4]; } name##x4;\n"
    "DPP_VEC(float, dpp_f32) DPP_VEC(double, dpp_f64) DPP_VEC(int32_t, dpp_i32) DPP_VEC(int64_t, dpp_i64)\n"
    "DPP_VEC(uint8_t, dpp_u8) DPP_VEC(uint16_t, dpp_u16) DPP_VEC(dpp_bool, dpp_bool)\n"
    "\n"
    "/* integers wrap; x / 0 = 0 and x % 0 = 0; shifts use the low bits of the count */\n"
    "#define DPP_SIGNED(T, U, name, BITS) \\\n"
    "    DPP_FN T dpp_div_##name(T a, T b) { return b == 0 ? 0 : b == -1 ? (T)(0 - (U)a) : (T)(a / b); } \\\n"
    "    DPP_FN T dpp_mod_##name(T a, T b) { return b == 0 || b == -1 ? 0 : (T)(a % b); } \\\n"
    "    DPP_FN T dpp_shl_##name(T a, T b) { return (T)((U)a << ((U)b & (BITS - 1))); } \\\n"
    "    DPP_FN T dpp_shr_##name(T a, T b) { return (T)(a >> ((U)b & (BITS - 1))); }\n"
    "#define DPP_UNSIGNED(T, name, BITS) \\\n"
    "    DPP_FN T dpp_div_##name(T a, T b) { return b == 0 ? 0 : (T)(a / b); } \\\n"
    "    DPP_FN T dpp_mod_##name(T a, T b) { return b == 0 ? 0 : (T)(a % b); } \\\n"
    "    DPP_FN T dpp_shl_##name(T a, T b) { return (T)((uint32_t)a << (b & (BITS - 1))); } \\\n"
    "    DPP_FN T dpp_shr_##name(T a, T b) { return (T)((uint32_t)a >> (b & (BITS - 1))); }\n"
    "DPP_SIGNED(int32_t, uint32_t, i32, 32) DPP_SIGNED(int64_t, uint64_t, i64, 64)\n"
    "DPP_UNSIGNED(uint8_t, u8, 8) DPP_UNSIGNED(uint16_t, u16, 16)\n"
    "\n"
    "/* saturating float to integer; NaN is 0 */\n"
    "DPP_FN int32_t dpp_f2i_i32(double x) { return x != x ? 0 : x <= -2147483648.0 ? INT32_MIN : x >= 2147483647.0 ? INT32_MAX : (int32_t)x; }\n"
    "DPP_FN uint8_t dpp_f2i_u8(double x) { return x != x ? 0 : x <= 0 ? 0 : x >= 255 ? 255 : (uint8_t)x; }\n"
    "DPP_FN uint16_t dpp_f2i_u16(double x) { return x != x ? 0 : x <= 0 ? 0 : x >= 65535 ? 65535 : (uint16_t)x; }\n"
    "DPP_FN int64_t dpp_f2i_i64(double x)\n"
    "{\n"
    "    if (x != x) return 0;\n"
    "    if (x <= -9223372036854775808.0) return INT64_MIN;\n"
    "    if (x >= 9223372036854774784.0) return x >= 9223372036854775807.0 ? INT64_MAX : INT64_C(9223372036854774784);\n"
    "    return (int64_t)x;\n"
    "}\n"
    "DPP_FN dpp_bool dpp_f2i_bool(double x) { return x != 0; }\n"
    "\n"
    "/* IEEE binary16: exact widening; narrowing rounds to nearest even */\n"
    "DPP_FN float dpp_h2f(dpp_f16 h)\n"
    "{\n"
    "    uint32_t s = (uint32_t)(h >> 15) << 31, e = (h >> 10) & 31u, m = h & 1023u;\n"
    "    if (e == 0) { float v = (float)m * 0x1p-24f; return s ? -v : v; }\n"
    "    uint32_t bits = e == 31 ? (s | 0x7f800000u | (m << 13)) : (s | ((e + 112u) << 23) | (m << 13));\n"
    "    return dpp_u32_as_f32(bits);\n"
    "}\n"
    "DPP_FN dpp_f16 dpp_f2h(double x)\n"
    "{\n"
    "    uint64_t bits = dpp_f64_as_u64(x);\n"
    "    uint16_t sign = (uint16_t)((bits >> 48) & 0x8000);\n"
    "    double a = fabs(x);\n"
    "    if (x != x) return sign | 0x7e00;\n"
    "    if (a >= 65520.0) return sign | 0x7c00;\n"
    "    if (a <= 0x1p-25) return sign;\n"
    "    int e;\n"
    "    double m = frexp(a, &e);\n"
    "    int exponent = e - 1;\n"
    "    if (exponent < -14) return (uint16_t)(sign | (uint32_t)nearbyint(a * 0x1p24));\n"
    "    uint32_t mant = (uint32_t)nearbyint((2 * m - 1) * 1024.0);\n"
    "    uint32_t biased = (uint32_t)(exponent + 15);\n"
    "    if (mant == 1024) { mant = 0; biased++; }\n"
    "    if (biased >= 31) return sign | 0x7c00;\n"
    "    return (uint16_t)(sign | (biased << 10) | mant);\n"
    "}\n"
    "\n"
    "/* gathers clamp to the nearest element; in debug mode, and always for an\n"
    " * empty array, an index out of range records where it happened */\n"
    "DPP_FN int64_t dpp_index(int64_t i, int64_t n, int64_t *status, int64_t where, int debug)\n"
    "{\n"
    "    if (i >= 0 && i < n) return i;\n"
    "    if (debug || n == 0) {\n"
    "        if (DPP_CLAIM(&status[0], where)) {\n"
    "            status[1] = i;\n"
    "            status[2] = n;\n"
    "        }\n"
    "        return 0;\n"
    "    }\n"
    "    return i < 0 ? 0 : n - 1;\n"
    "}\n"
    "\n"
    "/* trilinear sampling, voxel centres at integer coordinates: inside the box\n"
    " * [-0.5, n - 0.5] positions clamp to the outer centres; outside it is 0.\n"
    " * R (float or double, math functions with suffix S) is the precision of\n"
    " * the weights and the blends: dpp_sample_* in float, dpp_sample64_* in double */\n"
    "#define DPP_SAMPLE(name, T, LOAD, R, S, P) \\\n"
    "DPP_FN R name(const T *v, int64_t nz, int64_t ny, int64_t nx, P p) \\\n"
    "{ \\\n"
    "    int64_t n[3] = {nx, ny, nz}, i0[3], i1[3]; \\\n"
    "    R t[3]; \\\n"
    "    for (int a = 0; a < 3; a++) { \\\n"
    "        R x = p.v[a]; \\\n"
    "        if (n[a] == 0 || !(x >= (R)-0.5 && (double)x <= (double)n[a] - 0.5)) return (R)0; \\\n"
    "        R c = fmin##S(fmax##S(x, (R)0), (R)(n[a] - 1)); \\\n"
    "        R f = floor##S(c); \\\n"
    "        i0[a] = (int64_t)f; \\\n"
    "        i1[a] = i0[a] + 1 < n[a] ? i0[a] + 1 : n[a] - 1; \\\n"
    "        t[a] = c - f; \\\n"
    "    } \\\n"
    "    const T *r00 = v + (i0[2] * ny + i0[1]) * nx, *r01 = v + (i0[2] * ny + i1[1]) * nx; \\\n"
    "    const T *r10 = v + (i1[2] * ny + i0[1]) * nx, *r11 = v + (i1[2] * ny + i1[1]) * nx; \\\n"
    "    const R v000 = (R)LOAD(r00[i0[0]]), v001 = (R)LOAD(r00[i1[0]]); \\\n"
    "    const R v010 = (R)LOAD(r01[i0[0]]), v011 = (R)LOAD(r01[i1[0]]); \\\n"
    "    const R v100 = (R)LOAD(r10[i0[0]]), v101 = (R)LOAD(r10[i1[0]]); \\\n"
    "    const R v110 = (R)LOAD(r11[i0[0]]), v111 = (R)LOAD(r11[i1[0]]); \\\n"
    "    R c00 = v000 + t[0] * (v001 - v000), c01 = v010 + t[0] * (v011 - v010); \\\n"
    "    R c10 = v100 + t[0] * (v101 - v100), c11 = v110 + t[0] * (v111 - v110); \\\n"
    "    R c0 = c00 + t[1] * (c01 - c00), c1 = c10 + t[1] * (c11 - c10); \\\n"
    "    return c0 + t[2] * (c1 - c0); \\\n"
    "}\n"
    "#define DPP_LOAD(x) DPP_RO(x)\n"
    "#define DPP_LOAD_H(x) dpp_h2f(DPP_RO(x))\n"
    "#define DPP_SAMPLES(name, T, LOAD) \\\n"
    "    DPP_SAMPLE(dpp_sample_##name, T, LOAD, float, f, dpp_f32x3) \\\n"
    "    DPP_SAMPLE(dpp_sample64_##name, T, LOAD, double, , dpp_f64x3)\n"
    "DPP_SAMPLES(f32, float, DPP_LOAD) DPP_SAMPLES(f64, double, DPP_LOAD) DPP_SAMPLES(u8, uint8_t, DPP_LOAD)\n"
    "DPP_SAMPLES(u16, uint16_t, DPP_LOAD) DPP_SAMPLES(f16, dpp_f16, DPP_LOAD_H)\n"
    "\n"
    "/* 1-D table over [0, 1] with linear interpolation; x clamps, NaN reads\n"
    " * entry 0; in the table's precision (f32 or f64) */\n"
    "#define DPP_LOOKUP(E, R, S) \\\n"
    "DPP_FN R dpp_lookup_pos_##E(int64_t n, R x, int64_t *i0, int64_t *i1) \\\n"
    "{ \\\n"
    "    R c = fmin##S(fmax##S(x, (R)0), (R)1); \\\n"
    "    R pos = c * (R)(n - 1); \\\n"
    "    R f = floor##S(pos); \\\n"
    "    *i0 = (int64_t)f; \\\n"
    "    *i1 = *i0 + 1 < n ? *i0 + 1 : n - 1; \\\n"
    "    return pos - f; \\\n"
    "} \\\n"
    "DPP_FN R dpp_lookup_##E(const R *tab, int64_t n, R x) \\\n"
    "{ \\\n"
    "    if (n <= 1) return n ? tab[0] : (R)0; \\\n"
    "    int64_t i0, i1; \\\n"
    "    R w = dpp_lookup_pos_##E(n, x, &i0, &i1); \\\n"
    "    const R y0 = DPP_RO(tab[i0]), y1 = DPP_RO(tab[i1]); \\\n"
    "    return y0 + w * (y1 - y0); \\\n"
    "}\n"
    "#define DPP_LOOKUP_VEC(E, R, W) \\\n"
    "DPP_FN dpp_##E##x##W dpp_lookup_##E##x##W(const dpp_##E##x##W *tab, int64_t n, R x) \\\n"
    "{ \\\n"
    "    dpp_##E##x##W r = {{0}}; \\\n"
    "    if (n <= 1) return n ? tab[0] : r; \\\n"
    "    int64_t i0, i1; \\\n"
    "    R w = dpp_lookup_pos_##E(n, x, &i0, &i1); \\\n"
    "    for (int k = 0; k < W; k++) r.v[k] = tab[i0].v[k] + w * (tab[i1].v[k] - tab[i0].v[k]); \\\n"
    "    return r; \\\n"
    "}\n"
    "DPP_LOOKUP(f32, float, f) DPP_LOOKUP(f64, double, )\n"
    "DPP_LOOKUP_VEC(f32, float, 2) DPP_LOOKUP_VEC(f32, float, 3) DPP_LOOKUP_VEC(f32, float, 4)\n"
    "DPP_LOOKUP_VEC(f64, double, 2) DPP_LOOKUP_VEC(f64, double, 3) DPP_LOOKUP_VEC(f64, double, 4)\n"
    "\n";

char *emit_kernels(const IrProgram *ir, Dialect dialect)
{
    Emit emit_state = {.ir = ir, .dialect = dialect, .debug = ir->options.debug};
    Emit *E = &emit_state;
    E->emitted = calloc((size_t)ir->nnodes + 1, sizeof(bool));
    E->uses_buffer = calloc((size_t)ir->nnodes + 1, sizeof(bool));
    E->vec_load = calloc((size_t)ir->nnodes + 1, sizeof(bool));
    E->vec_store = calloc((size_t)ir->nnodes + 1, sizeof(bool));
    E->let_value = calloc((size_t)ir->nvars + 1, sizeof(IrExpr *));
    if (!E->emitted || !E->uses_buffer || !E->vec_load || !E->vec_store || !E->let_value)
        abort();
    int ntex = 0;
    if (dialect == DIALECT_CUDA && ir->options.texture) {
        E->tex_slot = calloc((size_t)ir->nnodes + 1, sizeof(int));
        if (!E->tex_slot)
            abort();
        ntex = cuda_texture_slots(ir, E->tex_slot);
    }
    Buf ops = {0}, kernels = {0};
    emit_ops(E, &ops);
    for (int i = 0; i < ir->nkernels; i++) {
        if (dialect == DIALECT_CUDA)
            emit_kernel_cuda(E, &kernels, ir->kernels[i]);
        else
            emit_kernel(E, &kernels, ir->kernels[i]);
    }
    Buf out = {0};
    bprintf(&out, "/* generated by dppc from entry '%s': %d kernel%s */\n", ir->entry->name, ir->nkernels,
            ir->nkernels == 1 ? "" : "s");
    bprintf(&out, "%s%s", dialect == DIALECT_CUDA ? header_cuda : header_c, prelude_common);
    bprintf(&out, "#define DPP_COUNT_SAMPLES %d\n", ir->options.count_samples ? 1 : 0);
    bappend(&out, &E->types);
    if (dialect == DIALECT_CUDA) {
        bprintf(&out, "typedef struct { dpp_host s[%d]; void *b[%d];", ir->nhosts > 0 ? ir->nhosts : 1,
                ir->nnodes > 0 ? ir->nnodes : 1);
        if (ntex)
            bprintf(&out, " unsigned long long t[%d];", ntex);
        bprintf(&out, " } dpp_args;\n#define DPP_THREADS %d\n#define DPP_BACKOFF_NS %d\n%s", cuda_threads(ir),
                ir->options.cuda.backoff_ns, prims_cuda);
    }
    bprintf(&out, "\n");
    bappend(&out, &ops);
    bappend(&out, &kernels);
    bfree(&ops);
    bfree(&kernels);
    bfree(&E->types);
    free(E->emitted);
    free(E->uses_buffer);
    free(E->vec_load);
    free(E->vec_store);
    free(E->scope);
    free(E->let_value);
    free(E->tex_slot);
    return out.data;
}
