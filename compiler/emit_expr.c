/* emit_expr.c: the functor printer both dialects share.
 *
 * An expression becomes a sequence of named constants, never one nested
 * expression, so that the program's depth is not the generated code's; a
 * let's variable is defined where it is first read, so a let that only one
 * branch of an if reads is computed in that branch alone.  Reads of other
 * nodes are loads from their buffers, recomputations of cheap maps, or the
 * value a loop of the nest holds; samples and lookups call the preludes'
 * functions.  Names carry the IR's (h4_vscale, b0_vol, v2_dir).
 */
#include "emit.h"

#include <stdarg.h>

/* ---- types ---- */

const char *emit_scalar_name(TypeKind k)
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

const char *emit_type_name(Emit *E, const Type *t)
{
    if (t->kind == T_VEC)
        return fmt(E, "dpp_%sx%d", short_name(t->base), t->width);
    if (t->kind != T_TUPLE && t->kind != T_RECORD)
        return emit_scalar_name(t->kind);
    const char *key = type_to_string(E->ir->arena, t);
    for (int i = 0; i < E->ntypes; i++)
        if (strcmp(E->type_keys[i], key) == 0)
            return E->type_names[i];
    /* fields first, so that definitions come in dependency order */
    const char **fields = arena_alloc(E->ir->arena, sizeof(char *) * (size_t)(t->count ? t->count : 1));
    for (int i = 0; i < t->count; i++)
        fields[i] = emit_type_name(E, t->fields[i]);
    const char *name = fmt(E, "dpp_t%d", E->ntypes);
    const char **keys = arena_alloc(E->ir->arena, sizeof(char *) * (size_t)(E->ntypes + 1));
    const char **names = arena_alloc(E->ir->arena, sizeof(char *) * (size_t)(E->ntypes + 1));
    const Type **defs = arena_alloc(E->ir->arena, sizeof(Type *) * (size_t)(E->ntypes + 1));
    if (E->ntypes) {
        memcpy(keys, E->type_keys, sizeof(char *) * (size_t)E->ntypes);
        memcpy(names, E->type_names, sizeof(char *) * (size_t)E->ntypes);
        memcpy(defs, E->type_defs, sizeof(Type *) * (size_t)E->ntypes);
    }
    keys[E->ntypes] = key;
    names[E->ntypes] = name;
    defs[E->ntypes] = t;
    E->type_keys = keys;
    E->type_names = names;
    E->type_defs = defs;
    E->ntypes++;
    bprintf(&E->types, "typedef struct { ");
    for (int i = 0; i < t->count; i++)
        bprintf(&E->types, "%s f%d; ", fields[i], i);
    bprintf(&E->types, "} %s; /* %s */\n", name, key);
    return name;
}


/* ---- names ---- */

/* A generated name: a letter and a number, then the program's own name for
 * the value where it has one that C can spell ("h4_vscale", "b0_vol",
 * "v3_dir"), so that the generated code reads like the program. */
static const char *named(Emit *E, char letter, int id, const char *name)
{
    size_t n = name ? strlen(name) : 0;
    bool ok = n > 0 && n <= 48;
    for (size_t i = 0; ok && i < n; i++)
        ok = (name[i] >= 'a' && name[i] <= 'z') || (name[i] >= 'A' && name[i] <= 'Z') ||
             (name[i] >= '0' && name[i] <= '9') || name[i] == '_';
    return ok ? fmt(E, "%c%d_%s", letter, id, name) : fmt(E, "%c%d", letter, id);
}

const char *emit_host_name(Emit *E, int host)
{
    E->uses_host[host] = true;
    return named(E, 'h', host, E->ir->hosts[host].name);
}
const char *emit_kernel_name(Emit *E, const IrKernel *k)
{
    char name[ABI_NAME_BYTES];
    abi_kernel_name(E->ir, k, NULL, name);
    return fmt(E, "%s", name);
}

const char *emit_var_name(Emit *E, int var) { return named(E, 'v', var, E->ir->vars[var].name); }
const char *emit_buffer_name(Emit *E, const IrNode *n) { return named(E, 'b', n->id, n->name); }

const char *emit_internal(Emit *E, const char *file, int line, const char *fmt, ...)
{
    if (!E->internal_file) {
        E->internal_file = file;
        E->internal_line = line;
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(E->internal_what, sizeof E->internal_what, fmt, ap);
        va_end(ap);
    }
    return "0";
}

/* ---- variables in scope ---- */

bool emit_var_defined(Emit *E, int var)
{
    for (int i = E->scope_floor; i < E->nscope; i++)
        if (E->scope[i] == var)
            return true;
    return false;
}

void emit_define_var(Emit *E, int var)
{
    if (E->nscope == E->scope_cap) {
        E->scope_cap = E->scope_cap ? 2 * E->scope_cap : 64;
        int *grown = realloc(E->scope, sizeof(int) * (size_t)E->scope_cap);
        if (!grown)
            dsl_out_of_memory();
        E->scope = grown;
    }
    E->scope[E->nscope++] = var;
    E->var_depth[var] = E->depth;
}

/* ---- expressions ---- */

const char *emit_expr(Emit *E, const IrExpr *e);

static const char *temp(Emit *E, const Type *t, const char *value)
{
    const char *name = fmt(E, "t%d", E->tmp++);
    line(E, "%s %s = %s;", emit_type_name(E, t), name, value);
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
    return fmt(E, "((%s)%" PRId64 ")", emit_scalar_name(k), e->as.c.i);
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
    const char *T = emit_scalar_name(k);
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
    case TOK_SLASH: return fmt(E, "dpp_div%s_%s(%s, %s)", E->packet ? "_pk" : "", s, a, b);
    case TOK_PERCENT: return fmt(E, "dpp_mod%s_%s(%s, %s)", E->packet ? "_pk" : "", s, a, b);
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
    size_t used = (size_t)snprintf(text, sizeof text, "DPP_LIT(%s){{", emit_type_name(E, t));
    for (int i = 0; i < t->width && used < sizeof text; i++)
        used += (size_t)snprintf(text + used, sizeof text - used, "%s%s", i ? ", " : "", parts[i]);
    if (used < sizeof text)
        snprintf(text + used, sizeof text - used, "}}");
    return temp(E, t, text);
}

/* e's value is the same for every element of the kernel: constants, host
 * scalars and arithmetic on them, and (with lets) variables whose let in
 * scope binds such a value */
static bool kernel_invariant_in(Emit *E, const IrExpr *e, int depth, bool lets)
{
    if (depth > 8)
        return false;
    switch (e->kind) {
    case X_CONST: case X_HOST:
        return true;
    case X_VAR:
        return lets && E->let_value[e->as.var] && kernel_invariant_in(E, E->let_value[e->as.var], depth + 1, lets);
    case X_UNARY:
        return kernel_invariant_in(E, e->as.op.a, depth + 1, lets);
    case X_BINARY:
        return e->as.op.op != TOK_ANDAND && e->as.op.op != TOK_OROR && kernel_invariant_in(E, e->as.op.a, depth + 1, lets)
               && kernel_invariant_in(E, e->as.op.b, depth + 1, lets);
    default:
        return false;
    }
}

/* the same, its text the expression's own (no variable in it) */
static bool kernel_invariant(const IrExpr *e, int depth) { return kernel_invariant_in(NULL, e, depth, false); }

/* The name of a value made once before the element loop (E->hoist): `make`
 * (a format with one %s) of invariant r, a C `type` named PREFIX<i>, one per
 * distinct text in the cache `texts` (of `cap`), or NULL where there is no
 * room for another.  r is computed in a block of its own, where the lets it
 * reads (`let m = brick + 1` in `q / (m * m)`) are declared again. */
static __attribute__((noinline)) const char *hoisted(Emit *E, const IrExpr *r, const char *type, const char *make,
                                                     const char *prefix, const char **texts, int *count, int cap)
{
    Buf *was = E->cur;
    int indent = E->indent, mark = E->nscope, floor = E->scope_floor;
    Buf block = {0};
    E->cur = &block;
    E->indent = 2;
    E->scope_floor = E->nscope; /* nothing printed in the element's code is visible here */
    const char *text = fmt(E, make, emit_expr(E, r));
    E->nscope = mark;
    E->scope_floor = floor;
    const char *name = NULL;
    for (int i = 0; i < *count && !name; i++)
        if (!strcmp(texts[i], text))
            name = fmt(E, "%s%d", prefix, i);
    if (!name && *count < cap) {
        name = fmt(E, "%s%d", prefix, *count);
        texts[(*count)++] = text;
        E->cur = E->hoist;
        E->indent = 1;
        if (block.len == 0) {
            line(E, "const %s %s = %s;", type, name, text);
        } else {
            line(E, "%s %s;", type, name);
            line(E, "{");
            bappend(E->hoist, &block);
            line(E, "    %s = %s;", name, text);
            line(E, "}");
        }
    }
    bfree(&block);
    E->cur = was;
    E->indent = indent;
    return name;
}

/* the divisor r, made once (dpp_divisor_make_i32) */
static const char *hoisted_divisor(Emit *E, const IrExpr *r)
{
    return hoisted(E, r, "dpp_divisor_i32", "dpp_divisor_make_i32(%s)", "dv", E->divisor_text, &E->ndivisors,
                   (int)(sizeof E->divisor_text / sizeof E->divisor_text[0]));
}

/* a comparison's threshold, made once: fn (dpp_threshold_ceil or _floor1)
 * of invariant t for an integer in [lo, hi], nan for a NaN t */
static const char *hoisted_threshold(Emit *E, const IrExpr *t, const char *fn, int lo, int hi, int nan)
{
    return hoisted(E, t, "int32_t", fmt(E, "%s((double)(%%s), %d, %d, %d)", fn, lo, hi, nan), "th", E->threshold_text,
                   &E->nthresholds, (int)(sizeof E->threshold_text / sizeof E->threshold_text[0]));
}

/* A comparison of a u8 or u16 made a float with a float the kernel does not
 * vary (`f64(vol[k][i][j]) >= value`), in integers against a threshold made
 * once (no conversion of x, and a vector of 8 or 16 lanes where LLVM
 * vectorises, not of 4 doubles); NULL where it does not apply */
static const char *integer_comparison(Emit *E, TokenKind op, const IrExpr *l, const IrExpr *r)
{
    if (!E->hoist || (op != TOK_LT && op != TOK_LE && op != TOK_GT && op != TOK_GE))
        return NULL;
    const IrExpr *x = l, *t = r;
    if (!(l->kind == X_CONVERT && l->as.math.count == 1)) {
        /* t op x is x op' t */
        x = r, t = l;
        op = op == TOK_LT ? TOK_GT : op == TOK_LE ? TOK_GE : op == TOK_GT ? TOK_LT : TOK_LE;
    }
    if (x->kind != X_CONVERT || x->as.math.count != 1 || !x->type ||
        (x->type->kind != T_F32 && x->type->kind != T_F64) || !t->type || t->type->kind != x->type->kind)
        return NULL;
    const IrExpr *v = x->as.math.args[0];
    if (!v->type || (v->type->kind != T_U8 && v->type->kind != T_U16) || !kernel_invariant_in(E, t, 0, true))
        return NULL;
    int hi = v->type->kind == T_U8 ? 255 : 65535;
    bool ceil_ = op == TOK_GE || op == TOK_LT;
    bool low = op == TOK_LT || op == TOK_LE; /* x < threshold */
    const char *th = hoisted_threshold(E, t, ceil_ ? "dpp_threshold_ceil" : "dpp_threshold_floor1", 0, hi,
                                       low ? 0 : hi + 1);
    if (!th)
        return NULL;
    const char *a = emit_expr(E, v);
    return fmt(E, "((dpp_bool)((int32_t)%s %s %s))", a, low ? "<" : ">=", th);
}

static const char *binary(Emit *E, const IrExpr *e)
{
    TokenKind op = e->as.op.op;
    const IrExpr *l = e->as.op.a, *r = e->as.op.b;
    if ((op == TOK_SLASH || op == TOK_PERCENT) && E->hoist && e->type->kind == T_I32 && r->type->kind == T_I32
        && kernel_invariant_in(E, r, 0, true) && !(r->kind == X_CONST && r->as.c.i > 0 && (r->as.c.i & (r->as.c.i - 1)) == 0)) {
        /* by an invariant: a multiply and a shift per element (a constant
         * power of two is left to LLVM, which shifts) */
        const char *a = emit_expr(E, l);
        const char *dv = hoisted_divisor(E, r);
        if (dv)
            return fmt(E, "dpp_%sc_i32(%s, %s)", op == TOK_SLASH ? "div" : "mod", a, dv);
        return arith(E, op, T_I32, a, emit_expr(E, r));
    }
    if ((op == TOK_ANDAND || op == TOK_OROR) && E->packet) {
        /* in packets, no branch: the right operand is computed always (every
         * read is in bounds), what it records as an error only where the
         * scalar code would have computed it */
        const char *a = emit_expr(E, l);
        const char *res = fmt(E, "t%d", E->tmp++);
        line(E, "dpp_bool %s = %s;", res, a);
        line(E, "{");
        E->indent++;
        int mark = E->nscope;
        const char *outer = E->pk_pred;
        const char *when = fmt(E, "%s%s", op == TOK_ANDAND ? "" : "!", res);
        E->pk_pred = outer ? fmt(E, "(%s && %s)", outer, when) : when;
        const char *b = emit_expr(E, r);
        E->pk_pred = outer;
        line(E, "%s = (dpp_bool)(%s %s %s);", res, res, op == TOK_ANDAND ? "&" : "|", b);
        E->nscope = mark;
        E->indent--;
        line(E, "}");
        return res;
    }
    if (op == TOK_ANDAND || op == TOK_OROR) {
        /* short circuit: the right operand's statements run only when needed */
        const char *a = emit_expr(E, l);
        const char *res = fmt(E, "t%d", E->tmp++);
        line(E, "dpp_bool %s = %s;", res, a);
        line(E, "if (%s%s) {", op == TOK_ANDAND ? "" : "!", res);
        E->indent++;
        int mark = E->nscope;
        const char *b = emit_expr(E, r);
        line(E, "%s = %s;", res, b);
        E->nscope = mark;
        E->indent--;
        line(E, "}");
        return res;
    }
    const char *cmp = integer_comparison(E, op, l, r);
    if (cmp)
        return cmp;
    const char *a = emit_expr(E, l);
    const char *b = emit_expr(E, r);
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
    const char *a = emit_expr(E, e->as.op.a);
    const Type *t = e->type;
    switch (e->as.op.op) {
    case TOK_NOT: return fmt(E, "((dpp_bool)!%s)", a);
    case TOK_TILDE: return fmt(E, "((%s)~%s)", emit_scalar_name(t->kind), a);
    default: break;
    }
    TypeKind k = t->kind == T_VEC ? t->base : t->kind;
    const char *parts[4];
    int n = t->kind == T_VEC ? t->width : 1;
    for (int i = 0; i < n; i++) {
        const char *x = component(E, t, a, i);
        parts[i] = kind_is_arith_float(k) ? fmt(E, "(-%s)", x)
                                    : fmt(E, "((%s)(0 - (%s)%s))", emit_scalar_name(k), unsigned_of(k), x);
    }
    return t->kind == T_VEC ? make_vec(E, t, parts) : parts[0];
}

static const char *math_scalar(Emit *E, Builtin b, TypeKind k, const char **v)
{
    bool f = k == T_F32;
    const char *sfx = f ? "f" : "";
    if (!kind_is_arith_float(k)) {
        const char *T = emit_scalar_name(k);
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
    case BUILTIN_EXP:
        if (f && E->dialect == DIALECT_C) /* inline, no call: prelude/header_c.h */
            return fmt(E, "dpp_expf(%s)", v[0]);
        return fmt(E, "exp%s(%s)", sfx, v[0]);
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
        v[i] = temp(E, e->as.math.args[i]->type, emit_expr(E, e->as.math.args[i]));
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
        return fmt(E, "((%s)%s)", emit_scalar_name(to), v);
    if (to == T_BOOL)
        return fmt(E, "((dpp_bool)(%s != 0))", v);
    if (kind_is_arith_float(from))
        return fmt(E, "dpp_f2i_%s((double)%s)", short_name(to), v);
    return fmt(E, "((%s)%s)", emit_scalar_name(to), v);
}

static const char *convert(Emit *E, const IrExpr *e)
{
    const Type *to = e->type, *from = e->as.math.args[0]->type;
    const char *v = emit_expr(E, e->as.math.args[0]);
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

int emit_node_pos(const IrKernel *k, const IrNode *n)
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

const char *emit_axis_var(Emit *E, int axis)
{
    int rep = ir_find(E->ir, axis);
    for (int i = E->noverride - 1; i >= 0; i--)
        if (E->override_axis[i] == rep)
            return E->override_expr[i];
    return fmt(E, "a%d", rep);
}
const char *emit_extent_var(Emit *E, int axis)
{
    int a = ir_find(E->ir, axis);
    E->uses_extent[a] = true;
    return fmt(E, "n%d", a);
}

const char *emit_linear(Emit *E, const IrNode *n, const char **idx, int count)
{
    const char *lin = count ? idx[0] : "0";
    for (int d = 1; d < count; d++)
        lin = fmt(E, "(%s * %s + %s)", lin, emit_extent_var(E, n->axes[d]), idx[d]);
    return lin;
}

const char *emit_buffer(Emit *E, const IrNode *n)
{
    E->uses_buffer[n->id] = true;
    return emit_buffer_name(E, n);
}

/* the bit of ix_w for the read at `where` (the same for every read
 * there), -1 once the function's 64 bits are taken */
static int ix_slot(Emit *E, int64_t where)
{
    for (int s = 0; s < E->nix; s++)
        if (E->ix_where[s] == where)
            return s;
    if (E->nix == 64)
        return -1;
    E->ix_where[E->nix] = where;
    return E->nix++;
}

void emit_c_flush(Emit *E, Buf *out)
{
    bprintf(out, "    DPP_FLUSH_COUNTS();\n");
    if (E->nix == 0)
        return;
    bprintf(out, "    if (ix_w)\n        dpp_claim_site(status, ix_w, (const int64_t[]){");
    for (int s = 0; s < E->nix; s++)
        bprintf(out, "%s%lld", s ? ", " : "", (long long)E->ix_where[s]);
    bprintf(out, "});\n");
}

/* whether two extents are the same expression (so the same value) */
static bool same_extent(const IrExpr *a, const IrExpr *b)
{
    if (a == b)
        return true;
    if (!a || !b || a->kind != b->kind || !type_equal(a->type, b->type))
        return false;
    switch (a->kind) {
    case X_CONST:
        return a->as.c.i == b->as.c.i && a->as.c.f == b->as.c.f;
    case X_HOST:
        return a->as.host == b->as.host;
    case X_BINARY:
        return a->as.op.op == b->as.op.op && same_extent(a->as.op.a, b->as.op.a) &&
               same_extent(a->as.op.b, b->as.op.b);
    case X_CONVERT:
        return a->as.math.count == 1 && b->as.math.count == 1 && same_extent(a->as.math.args[0], b->as.math.args[0]);
    default:
        return false;
    }
}

/* The iteration axis whose index ix is, where that index is certainly in
 * [0, extent of the array's axis `of`): the axis is the array's own, or
 * its extent is the same i32 expression (at most 2^31 - 1, so the index's
 * i32 is the loop's value), and no override stands in for it; else -1.
 * Such an index needs no clamp, and as the loop's own variable it keeps
 * the read affine, a contiguous vector load once LLVM vectorises. */
static int index_axis_in_range(Emit *E, const IrExpr *ix, int of)
{
    if (ix->kind != X_AXIS)
        return -1;
    const IrProgram *ir = E->ir;
    int a = ir_find(ir, ix->as.axis), b = ir_find(ir, of);
    for (int i = 0; i < E->noverride; i++)
        if (E->override_axis[i] == a)
            return -1;
    if (a == b)
        return a;
    const IrExpr *ea = ir->axes[a].extent, *eb = ir->axes[b].extent;
    return ea && ea->type && ea->type->kind == T_I32 && same_extent(ea, eb) ? a : -1;
}

/* ---- reads along the row of a split row loop (E->row_split) ---- */

#define ROW_MAX_OFFSET 65536 /* constants past this are left to the checked read */

/* x is the row's extent plus k (k <= 0: w, w - 1; never wrapping) */
static bool row_extent_plus(const IrExpr *x, const IrExpr *extent, int64_t *k)
{
    if (same_extent(x, extent)) {
        *k = 0;
        return true;
    }
    if (x->kind == X_BINARY && x->as.op.op == TOK_MINUS && x->as.op.b->kind == X_CONST &&
        same_extent(x->as.op.a, extent) && x->as.op.b->as.c.i >= 0 && x->as.op.b->as.c.i <= ROW_MAX_OFFSET) {
        *k = -x->as.op.b->as.c.i;
        return true;
    }
    return false;
}

static void row_need(int64_t *lo, int64_t *hi, int64_t c)
{
    /* 0 <= a + c < extent: a >= -c, a < extent - c */
    if (-c > *lo)
        *lo = -c;
    if (c > *hi)
        *hi = c;
}

/* Whether x, an i32, is the row's coordinate `last` plus a constant *c
 * wherever the coordinate a lies in [*lo, extent - *hi) (each bound raised
 * to what x needs), every value on the way in [0, extent), so that no i32
 * operation wraps and a min or max against the extent or a constant
 * picks the row's side. */
static bool row_affine(Emit *E, const IrExpr *x, int last, const IrExpr *extent, int64_t *c, int64_t *lo,
                       int64_t *hi, int depth)
{
    const IrProgram *ir = E->ir;
    if (depth > 16 || !x->type || x->type->kind != T_I32)
        return false;
    switch (x->kind) {
    case X_AXIS:
        if (ir_find(ir, x->as.axis) != last)
            return false;
        *c = 0;
        return true;
    case X_VAR: {
        const IrExpr *def = ir->vars[x->as.var].def;
        return def && row_affine(E, def, last, extent, c, lo, hi, depth + 1);
    }
    case X_BINARY: {
        const IrExpr *a = x->as.op.a, *b = x->as.op.b;
        if (x->as.op.op != TOK_PLUS && x->as.op.op != TOK_MINUS)
            return false;
        if (x->as.op.op == TOK_PLUS && a->kind == X_CONST) {
            const IrExpr *t = a;
            a = b, b = t;
        }
        if (b->kind != X_CONST || b->as.c.i < -ROW_MAX_OFFSET || b->as.c.i > ROW_MAX_OFFSET ||
            !row_affine(E, a, last, extent, c, lo, hi, depth + 1))
            return false;
        *c += x->as.op.op == TOK_PLUS ? b->as.c.i : -b->as.c.i;
        if (*c < -ROW_MAX_OFFSET || *c > ROW_MAX_OFFSET)
            return false;
        row_need(lo, hi, *c);
        return true;
    }
    case X_MATH: {
        Builtin fn = x->as.math.fn;
        const IrExpr *const *args = (const IrExpr *const *)x->as.math.args;
        int64_t k;
        if ((fn == BUILTIN_MIN || fn == BUILTIN_MAX) && x->as.math.count == 2) {
            for (int side = 0; side < 2; side++) {
                const IrExpr *row = args[side], *other = args[1 - side];
                int64_t c1 = 0, lo1 = *lo, hi1 = *hi;
                if (fn == BUILTIN_MIN && row_extent_plus(other, extent, &k) &&
                    row_affine(E, row, last, extent, &c1, &lo1, &hi1, depth + 1)) {
                    /* a + c1 <= extent + k: a < extent - (c1 - k - 1) */
                    if (c1 - k - 1 > hi1)
                        hi1 = c1 - k - 1;
                } else if (fn == BUILTIN_MAX && other->kind == X_CONST && other->as.c.i >= -ROW_MAX_OFFSET &&
                           other->as.c.i <= ROW_MAX_OFFSET && row_affine(E, row, last, extent, &c1, &lo1, &hi1, depth + 1)) {
                    /* a + c1 >= k0: a >= k0 - c1 */
                    if (other->as.c.i - c1 > lo1)
                        lo1 = other->as.c.i - c1;
                } else {
                    continue;
                }
                row_need(&lo1, &hi1, c1);
                *c = c1, *lo = lo1, *hi = hi1;
                return true;
            }
            return false;
        }
        if (fn == BUILTIN_CLAMP && x->as.math.count == 3 && args[1]->kind == X_CONST &&
            args[1]->as.c.i >= -ROW_MAX_OFFSET && args[1]->as.c.i <= ROW_MAX_OFFSET &&
            row_extent_plus(args[2], extent, &k) && row_affine(E, args[0], last, extent, c, lo, hi, depth + 1)) {
            if (args[1]->as.c.i - *c > *lo)
                *lo = args[1]->as.c.i - *c;
            if (*c - k - 1 > *hi)
                *hi = *c - k - 1;
            row_need(lo, hi, *c);
            return true;
        }
        return false;
    }
    default:
        return false;
    }
}

/* In a split row loop: the C of read index ix into an axis of extent
 * `of`'s when it is the row's coordinate plus a constant (the interior's
 * bounds raised to what it needs), else NULL */
static const char *row_index(Emit *E, const IrExpr *ix, int of)
{
    const IrProgram *ir = E->ir;
    const IrKernel *k = E->k;
    if (!E->row_split || !k || k->npar < 1)
        return NULL;
    int last = ir_find(ir, k->par[k->npar - 1]);
    for (int i = 0; i < E->noverride; i++)
        if (E->override_axis[i] == last)
            return NULL;
    const IrExpr *extent = ir->axes[last].extent, *eof = ir->axes[ir_find(ir, of)].extent;
    if (!extent || !extent->type || extent->type->kind != T_I32 || (ir_find(ir, of) != last && !same_extent(extent, eof)))
        return NULL;
    int64_t c = 0, lo = 0, hi = 0;
    if (!row_affine(E, ix, last, extent, &c, &lo, &hi, 0))
        return NULL;
    row_need(&lo, &hi, c);
    if (lo > E->row_lo)
        E->row_lo = lo;
    if (hi > E->row_hi)
        E->row_hi = hi;
    E->row_used = true;
    return fmt(E, "%s + %lld", emit_axis_var(E, last), (long long)c);
}

static const char *index_exprs(Emit *E, const IrExpr *r, const char **idx, bool identity)
{
    const IrNode *n = r->as.read.node;
    for (int d = 0; d < r->as.read.count; d++) {
        if (identity) {
            idx[d] = emit_axis_var(E, n->axes[d]);
            continue;
        }
        int own = index_axis_in_range(E, r->as.read.idx[d], n->axes[d]);
        if (own >= 0) {
            idx[d] = emit_axis_var(E, own);
            continue;
        }
        const char *i = emit_expr(E, r->as.read.idx[d]);
        const IrExpr *ix = r->as.read.idx[d];
        Range at = ix->range.begin >= 0 ? ix->range : r->range;
        int32_t where = at.begin >= 0 ? at.begin + 1 : 1;
        int bit;
        if (E->packet && (bit = ix_slot(E, where)) >= 0) /* branch-free: a bit of the lane's pk_b */
            idx[d] = temp(E, type_scalar(T_I64),
                          fmt(E, "dpp_index_pkb((int64_t)%s, %s, INT64_C(1) << %d, %s, &pk_b)", i,
                              emit_extent_var(E, n->axes[d]), bit, E->pk_pred ? E->pk_pred : "1"));
        else if (E->packet) /* branch-free; the lane's first error is kept in pk_w, pk_i, pk_n */
            idx[d] = temp(E, type_scalar(T_I64),
                          fmt(E, "dpp_index_pk((int64_t)%s, %s, %d, %s, &pk_w, &pk_i, &pk_n)", i,
                              emit_extent_var(E, n->axes[d]), where, E->pk_pred ? E->pk_pred : "1"));
        else if (E->dialect == DIALECT_C && !E->debug && (bit = ix_slot(E, where)) >= 0) { /* branch-free: a bit of ix_w */
            const char *row = row_index(E, ix, n->axes[d]);
            const char *checked = fmt(E, "dpp_index_c((int64_t)%s, %s, INT64_C(1) << %d, &ix_w)", i,
                                      emit_extent_var(E, n->axes[d]), bit);
            idx[d] = temp(E, type_scalar(T_I64), row ? fmt(E, "row_in ? %s : %s", row, checked) : checked);
        }
        else
            idx[d] = temp(E, type_scalar(T_I64),
                          fmt(E, "dpp_index((int64_t)%s, %s, status, %d, %d)", i, emit_extent_var(E, n->axes[d]),
                              where, E->debug ? 1 : 0));
    }
    return NULL;
}

static const char *node_value(Emit *E, const IrExpr *r);

/* While E->vec: whether a read (count indices) or store of n addresses
 * the element the kernel's own index e stands for, n's axes being the
 * kernel's parallel axes in order, so that its neighbours in memory are a
 * thread's neighbouring items. */
bool emit_vec_element(Emit *E, const IrNode *n, int count, bool identity)
{
    const IrKernel *k = E->k;
    if (!E->vec || !identity || E->noverride > 0 || count != n->naxes || n->naxes == 0 || n->naxes != k->npar ||
        emit_updated_in_place(E->ir, n))
        return false;
    for (int d = 0; d < n->naxes; d++)
        if (ir_find(E->ir, n->axes[d]) != ir_find(E->ir, k->par[d]))
            return false;
    return true;
}

static bool loop_open(Emit *E, int loop);

/* Whether node_value recomputes n's element for a read of n at its own
 * index (rather than reading it from memory or from a value in scope). */
static bool recomputed_at_identity(Emit *E, const IrNode *n)
{
    if (n->inlined)
        return true;
    if (n->kind != N_MAP || n->kernel != E->k->id || n->materialised)
        return false;
    int place = E->k->place[emit_node_pos(E->k, n)];
    return !(E->emitted[n->id] && loop_open(E, place));
}

typedef struct {
    Emit *E;
    const IrNode **nodes;
    int count, cap;
} Producers;

static void collect_producer(const IrExpr *r, void *ctx)
{
    Producers *p = ctx;
    const IrNode *n = r->as.read.node;
    if (r->kind != X_READ || !ir_is_identity_read(p->E->ir, r) || p->E->recomputed[n->id] ||
        !recomputed_at_identity(p->E, n))
        return;
    for (int i = 0; i < p->count; i++)
        if (p->nodes[i] == n)
            return;
    if (p->count == p->cap) {
        p->cap = p->cap ? 2 * p->cap : 8;
        const IrNode **grown = arena_alloc(p->E->ir->arena, sizeof(IrNode *) * (size_t)p->cap);
        if (p->count)
            memcpy(grown, p->nodes, sizeof(IrNode *) * (size_t)p->count);
        p->nodes = grown;
    }
    p->nodes[p->count++] = n;
}

static const char *recompute(Emit *E, const IrNode *n);
static const char *recompute_block(Emit *E, const IrNode *n);

/* A map's element computed again here, in a block of its own: its lets
 * may stand for other values than where the map was first computed (a
 * gather recomputes it at another index), so none is shared.  The maps it
 * reads at its own index that would be recomputed inside it are recomputed
 * first, before its block, so that a chain of them is a sequence of blocks
 * and not a nest as deep as the chain (clang and NVRTC stop at 256). */
static const char *recompute(Emit *E, const IrNode *n)
{
    Producers before = {E, NULL, 0, 0};
    if (E->noverride == 0 && n->value)
        ir_each_read(n->value, collect_producer, &before);
    for (int i = 0; i < before.count; i++)
        E->recomputed[before.nodes[i]->id] = recompute(E, before.nodes[i]);
    const char *res = recompute_block(E, n);
    for (int i = 0; i < before.count; i++)
        E->recomputed[before.nodes[i]->id] = NULL;
    return res;
}

static const char *recompute_block(Emit *E, const IrNode *n)
{
    const char *res = fmt(E, "t%d", E->tmp++);
    line(E, "%s %s;", emit_type_name(E, n->elem), res);
    line(E, "{");
    E->indent++;
    int mark = E->nscope, floor = E->scope_floor;
    E->scope_floor = E->nscope;
    const char *v = emit_expr(E, n->value);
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
    if (identity && E->noverride == 0 && E->recomputed[n->id])
        return E->recomputed[n->id];
    if (n->inlined && !identity && E->noverride + n->naxes > EMIT_MAX_OVERRIDES)
        return EMIT_INTERNAL(E, "maps recomputed inside one another at other indices, %d axes deep (at most %d)",
                             E->noverride + n->naxes, EMIT_MAX_OVERRIDES);
    if (n->inlined && !identity)
        return recompute_at(E, r);
    if (n->inlined)
        return recompute(E, n);
    if (n->kind != N_INPUT && n->kernel == k->id) {
        int pos = emit_node_pos(k, n);
        int place = k->place[pos];
        if (n->kind == N_REDUCE && E->emitted[n->id])
            return fmt(E, "r%d", n->id);
        if ((n->kind == N_MAP || n->kind == N_SCAN || n->kind == N_EXSCAN) && E->emitted[n->id] && loop_open(E, place))
            return fmt(E, "x%d", n->id);
        if (n->materialised && identity)
            goto from_memory;
        if (n->kind == N_MAP && !identity && ir_cheap_map(E->ir, n)) {
            if (E->noverride + n->naxes > EMIT_MAX_OVERRIDES)
                return EMIT_INTERNAL(E, "maps recomputed inside one another at other indices, %d axes deep "
                                        "(at most %d)", E->noverride + n->naxes, EMIT_MAX_OVERRIDES);
            return recompute_at(E, r);
        }
        if (n->kind == N_MAP && identity)
            return recompute(E, n);
        /* fusion guarantees this is unreachable */
        return EMIT_INTERNAL(E, "node n%d is read in kernel k%d where it is not available", n->id, k->id);
    }
from_memory:;
    if (emit_vec_element(E, n, r->as.read.count, identity)) {
        if (E->vec_store[n->id])
            E->vec_bad = true;
        else {
            E->vec_load[n->id] = true;
            emit_buffer(E, n);
            return fmt(E, "vl%d[i]", n->id);
        }
    }
    E->vec_gathers = true;
    const char *idx[IR_MAX_AXES] = {0};
    index_exprs(E, r, idx, identity);
    const char *at = emit_linear(E, n, idx, r->as.read.count);
    if (E->packet && n->elem->kind == T_VEC) {
        /* a component at a time: LLVM's vectoriser does not take the
         * load of a whole struct (a lane's f32x2) */
        at = temp(E, type_scalar(T_I64), at);
        const char *b = emit_buffer(E, n), *items = "";
        for (int c = 0; c < n->elem->width; c++)
            items = fmt(E, "%s%s%s[%s].v[%d]", items, c ? ", " : "", b, at, c);
        return fmt(E, "DPP_LIT(%s){{%s}}", emit_type_name(E, n->elem), items);
    }
    return fmt(E, "%s[%s]", emit_buffer(E, n), at);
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
    const char *lin = emit_linear(E, n, idx, count);
    const char *size = "1";
    for (int d = count; d < n->naxes; d++)
        size = fmt(E, "(%s * %s)", size, emit_extent_var(E, n->axes[d]));
    const char *base = fmt(E, "(%s + (%s) * %s)", emit_buffer(E, n), count ? lin : "0", size);
    const char *at = emit_expr(E, r->as.read.arg);
    if (r->kind == X_SAMPLE && E->ir->options.count_samples)
        return fmt(E, "(%s, %s)", E->packet ? "sampled += pk_real" : "sampled++", sample_call(E, r, n, base, at, count, rest));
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
        return fmt(E, "dpp_tex_sample(A.t[%d], %s, %s, %s, %s, %s)", E->tex_slot[n->id], emit_extent_var(E, n->axes[0]),
                   emit_extent_var(E, n->axes[1]), emit_extent_var(E, n->axes[2]), at, scale);
    }
    /* the sample's type (f32 or f64) is the precision of its weights */
    if (r->kind == X_SAMPLE && rest == 3)
        return fmt(E, "dpp_sample%s%s_%s(%s, %s, %s, %s, %s)", E->packet ? "_pk" : "", r->type->kind == T_F64 ? "64" : "",
                   short_name(n->elem->kind), base, emit_extent_var(E, n->axes[count]),
                   emit_extent_var(E, n->axes[count + 1]), emit_extent_var(E, n->axes[count + 2]), at);
    const Type *t = n->elem;
    const char *which = t->kind == T_VEC ? fmt(E, "%sx%d", short_name(t->base), t->width) : short_name(t->kind);
    return fmt(E, "dpp_lookup%s_%s(%s, %s, %s)", E->packet ? "_pk" : "", which, base, emit_extent_var(E, n->axes[count]),
               at);
}

const char *emit_op_name(Emit *E, const Decl *op)
{
    int i = ir_op_index(E->ir, op);
    return i >= 0 ? fmt(E, "op%d_%s", i, op->name) : "op_unknown";
}

/* The deepest nesting of brackets in an expression's text. */
static int nesting(const char *s)
{
    int depth = 0, most = 0;
    for (; *s; s++) {
        if (*s == '(' || *s == '[' || *s == '{')
            most = ++depth > most ? depth : most;
        else if (*s == ')' || *s == ']' || *s == '}')
            depth--;
    }
    return most;
}

static const char *expr_text(Emit *E, const IrExpr *e);

/* An expression's C text.  Nested operations are written inline, fully
 * bracketed, until the brackets are EMIT_MAX_NESTING deep: then the value
 * becomes a temporary, so that the generated code's nesting never follows
 * the program's depth (clang stops at 256). */
/* dst = c ? dst : src, leaf by leaf (path: the leaf reached so far) */
static void select_leaves(Emit *E, const Type *t, const char *dst, const char *c, const char *src, const char *path)
{
    if (t->kind == T_VEC) {
        for (int i = 0; i < t->width; i++)
            line(E, "%s%s.v[%d] = %s ? %s%s.v[%d] : %s%s.v[%d];", dst, path, i, c, dst, path, i, src, path, i);
    } else if (t->kind == T_TUPLE || t->kind == T_RECORD) {
        for (int i = 0; i < t->count; i++)
            select_leaves(E, t->fields[i], dst, c, src, fmt(E, "%s.f%d", path, i));
    } else {
        line(E, "%s%s = %s ? %s%s : %s%s;", dst, path, c, dst, path, src, path);
    }
}

/* In packets, an if without a branch: both sides computed (every read is
 * in bounds), the errors each records only where the condition takes it,
 * the result chosen leaf by leaf (a select of scalars, which vectorises;
 * a struct chosen whole would be a branch again). */
static void find_costly(const IrExpr *e, void *ctx)
{
    bool *found = ctx;
    if (e->kind == X_SAMPLE || e->kind == X_LOOKUP || (e->kind == X_MATH && ir_costly_builtin(e->as.math.fn)))
        *found = true;
    else if (!*found)
        ir_each_child(e, find_costly, ctx);
}

/* An if at the top of the body of a loop over scalar state that is one of
 * the packet's loops, whose then side samples, looks up or calls exp, log,
 * pow or trigonometry: its then side is marked, and the packet skips it in
 * a step where no lane takes it (emit_packet.c: the array-of-rays
 * renderer's slots outside the rays' spans); anywhere else both sides are
 * computed in every lane.  (Not in the kernel's own loops: sr and over end
 * them at the span by their guards, and skipping an empty brick's samples
 * there cost more than it saved, 0.98-1.3x the time on the CPU: the body up
 * to the if, the brick's index, is computed twice.) */
static bool skippable_if(Emit *E, const IrExpr *e)
{
    if (!E->packet || !E->pk_loop_body || E->depth != 0 || E->indent != E->base_indent + 1 || E->pk_pred)
        return false;
    bool found = false;
    find_costly(e->as.if_.then_, &found);
    return found;
}

static const char *packet_if(Emit *E, const IrExpr *e)
{
    const char *c = emit_expr(E, e->as.if_.cond);
    const char *cv = fmt(E, "t%d", E->tmp++);
    line(E, "const dpp_bool %s = %s;", cv, c);
    const char *res = fmt(E, "t%d", E->tmp++);
    const char *T = emit_type_name(E, e->type);
    line(E, "%s %s;", T, res);
    const char *outer = E->pk_pred;
    bool skip = skippable_if(E, e);
    for (int side = 0; side < 2; side++) {
        if (skip && side == 0)
            line(E, "/* dpp-pk-skip %s %s */", cv, res);
        if (skip && side == 1)
            line(E, "/* dpp-pk-skip-end */");
        line(E, "{");
        E->indent++;
        int mark = E->nscope;
        const char *when = side == 0 ? cv : fmt(E, "!%s", cv);
        E->pk_pred = outer ? fmt(E, "(%s && %s)", outer, when) : when;
        const char *v = emit_expr(E, side == 0 ? e->as.if_.then_ : e->as.if_.else_);
        if (side == 0) {
            line(E, "%s = %s;", res, v);
        } else {
            const char *other = fmt(E, "t%d", E->tmp++);
            line(E, "const %s %s = %s;", T, other, v);
            select_leaves(E, e->type, res, cv, other, "");
        }
        E->pk_pred = outer;
        E->nscope = mark;
        E->indent--;
        line(E, "}");
    }
    return res;
}

const char *emit_expr(Emit *E, const IrExpr *e)
{
    const char *text = expr_text(E, e);
    if (e->kind != X_VAR && nesting(text) > EMIT_MAX_NESTING)
        return temp(E, e->type, text);
    return text;
}

/* ---- a scalar loop's invariants ---- */

typedef struct {
    const int *vars;
    int nvars;
    bool varying;
} Varying;

/* whether e reads one of the variables, or reads memory or calls what a
 * loop that never runs must not (a read, a sample, a loop, an operator) */
static void varying_visit(const IrExpr *e, void *ctx)
{
    Varying *v = ctx;
    if (v->varying)
        return;
    switch (e->kind) {
    case X_VAR:
        for (int i = 0; i < v->nvars; i++)
            if (v->vars[i] == e->as.var)
                v->varying = true;
        return;
    case X_READ: case X_SAMPLE: case X_LOOKUP: case X_LOOP: case X_OPCALL:
        v->varying = true;
        return;
    default:
        ir_each_child(e, varying_visit, ctx);
    }
}

static void count_visit(const IrExpr *e, void *ctx)
{
    int *n = ctx;
    if (++*n < 100000)
        ir_each_child(e, count_visit, ctx);
}

/* A loop of a few constant steps over a small body, which LLVM unrolls
 * whole and then vectorises over the elements itself, with the state in
 * registers (Newton's 20 steps of a square root: 11 ms so, 17 ms in
 * packets, whose lane arrays put a store and a load in every step's
 * chain); LLVM's threshold for unrolling whole is some 300 operations. */
static bool unrolled_whole(const IrExpr *loop)
{
    const IrExpr *c = loop->as.loop.count;
    if (c->kind != X_CONST)
        return false;
    int size = 0;
    count_visit(loop->as.loop.body, &size);
    return c->as.c.i * (int64_t)size <= 300;
}

/* The lets at the top of a scalar loop's body whose values depend neither
 * on its state nor on its index (a ray's direction and span in the array-of-
 * rays renderer's loop over samples), computed once before the loop.  Only
 * arithmetic is moved: computing it where the loop would not have run (a
 * count of 0) has no effect, and the debug build, whose arithmetic can
 * report, moves nothing. */
#define LOOP_HOIST_MAX 64
static __attribute__((noinline)) void hoist_loop_invariants(Emit *E, const IrExpr *loop)
{
    if (E->debug)
        return;
    int vars[LOOP_HOIST_MAX];
    int nvars = 0;
    vars[nvars++] = loop->as.loop.state;
    vars[nvars++] = loop->as.loop.index;
    const IrExpr *outer[LOOP_HOIST_MAX];
    int saved = 0;
    const IrExpr *b = loop->as.loop.body;
    for (; b->kind == X_LET && saved < LOOP_HOIST_MAX && nvars < LOOP_HOIST_MAX; b = b->as.let.body) {
        int var = b->as.let.var;
        outer[saved++] = E->let_value[var];
        E->let_value[var] = b->as.let.value;
        if (emit_var_defined(E, var))
            continue;
        Varying v = {vars, nvars, false};
        varying_visit(b->as.let.value, &v);
        if (v.varying) {
            vars[nvars++] = var;
            continue;
        }
        const char *text = emit_expr(E, b->as.let.value);
        line(E, "const %s %s = %s;", emit_type_name(E, E->ir->vars[var].type), emit_var_name(E, var), text);
        emit_define_var(E, var);
    }
    b = loop->as.loop.body;
    for (int k = 0; k < saved; k++, b = b->as.let.body)
        E->let_value[b->as.let.var] = outer[k];
}

/* A loop over scalar state, printed where its value is needed (out of
 * expr_text's frame, which every level of a deep expression repeats) */
static __attribute__((noinline)) const char *scalar_loop(Emit *E, const IrExpr *e)
{
    const char *init = emit_expr(E, e->as.loop.init);
    const char *count = emit_expr(E, e->as.loop.count);
    const char *T = emit_type_name(E, e->type);
    int s = e->as.loop.state, i = e->as.loop.index;
    const char *state = emit_var_name(E, s), *index = emit_var_name(E, i);
    line(E, "%s %s = %s;", T, state, init);
    hoist_loop_invariants(E, e);
    /* in packets, a loop at the element level with a count the same for
     * every lane is one of the packet's loops: its lanes side by side
     * inside it (emit_packet.c) */
    bool packet_loop = E->packet && !E->packet_bad && E->depth == 0 && E->indent == E->base_indent &&
                       kernel_invariant(e->as.loop.count, 0) && !unrolled_whole(e) &&
                       E->npacket_loops < (int)(sizeof E->packet_loops / sizeof E->packet_loops[0]);
    size_t loop_begin = E->cur->len;
    line(E, "for (int32_t %s = 0; %s < %s; %s++) {", index, index, count, index);
    E->indent++;
    int mark = E->nscope;
    emit_define_var(E, s);
    emit_define_var(E, i);
    bool was_body = E->pk_loop_body;
    E->pk_loop_body = packet_loop;
    const char *next = emit_expr(E, e->as.loop.body);
    E->pk_loop_body = was_body;
    line(E, "%s = %s;", state, next);
    E->nscope = mark;
    E->indent--;
    line(E, "}");
    if (packet_loop)
        emit_record_packet_loop(E, loop_begin, false);
    emit_define_var(E, s);
    return temp(E, e->type, state);
}

/* The variables not yet defined that an expression reads, directly or
 * through the values of others (at most 32), looking at no more than
 * `budget` of its nodes; `complete` false where it ran out. */
typedef struct {
    Emit *E;
    int vars[32];
    int count, budget;
    bool complete;
} VarUses;

static void var_uses_visit(const IrExpr *e, void *ctx)
{
    VarUses *u = ctx;
    if (!u->complete)
        return;
    if (--u->budget < 0) {
        u->complete = false;
        return;
    }
    if (e->kind == X_VAR && u->E->let_value[e->as.var] && !emit_var_defined(u->E, e->as.var)) {
        bool seen = false;
        for (int i = 0; i < u->count && !seen; i++)
            seen = u->vars[i] == e->as.var;
        if (!seen && u->count < 32) {
            u->vars[u->count++] = e->as.var;
            var_uses_visit(u->E->let_value[e->as.var], ctx); /* and what its value reads */
        }
        return;
    }
    ir_each_child(e, var_uses_visit, ctx);
}

/* let-bound variable var (its let_value set, not yet defined) defined
 * here, as its first read would define it (expr_text's X_VAR) */
static void define_now(Emit *E, int var, Range at)
{
    IrExpr use = {.kind = X_VAR, .type = E->ir->vars[var].type, .range = at};
    use.as.var = var;
    emit_expr(E, &use);
}

/* Before an if's branches (one element at a time): the variables both
 * branches read are defined here, once, rather than in each branch (where
 * the scalar emitter's first-use placement put them): every path computes
 * them anyway (the language's lets are evaluated where they are bound),
 * and a read copied into both branches is what turns a chain of ifs into
 * a switch that LLVM will not vectorise. */
static __attribute__((noinline)) void define_shared_vars(Emit *E, const IrExpr *e)
{
    VarUses a = {E, {0}, 0, 4096, true}, b = {E, {0}, 0, 4096, true};
    var_uses_visit(e->as.if_.then_, &a);
    if (!a.complete || a.count == 0)
        return;
    var_uses_visit(e->as.if_.else_, &b);
    if (!b.complete)
        return;
    for (int i = 0; i < a.count; i++)
        for (int j = 0; j < b.count; j++)
            if (a.vars[i] == b.vars[j] && !emit_var_defined(E, a.vars[i]))
                define_now(E, a.vars[i], e->range);
}

/* ---- lets that a kernel loop's maps bind but do not vary in it ----
 *
 * A map computed in a kernel loop (a reduce's elements along an inner axis)
 * binds its element's lets afresh at each step, and the scalar printer
 * defines each where it is first read, inside the loop.  One that depends
 * on nothing the loop varies (a brick's value range, read against each
 * knot of a transfer function) is defined before the loop opens instead.
 * LLVM would hoist it out of a plain loop itself, but not out of a packet's
 * loop, whose lanes are a loop inside it.  Only what cannot fail is moved
 * (arithmetic and selects on values, values already in registers: no read
 * of memory, sample, lookup or loop), since the loop may run no step; the
 * debug build, whose arithmetic can report, moves nothing. */
typedef struct {
    Emit *E;
    int loop_axis;     /* the axis of the loop being opened */
    const int *moved;  /* the chain's lets already found invariant */
    int nmoved;
    const int *local;  /* lets bound inside the expression being tested */
    int nlocal;
    int budget;
    bool ok;
} Invariant;

static bool axis_open(Emit *E, int axis)
{
    const IrKernel *k = E->k;
    int rep = ir_find(E->ir, axis);
    for (int d = 0; d < k->npar; d++)
        if (ir_find(E->ir, k->par[d]) == rep)
            return true;
    for (int d = 1; d <= E->depth; d++)
        if (ir_find(E->ir, k->loops[E->blocks[d].loop].axis) == rep)
            return true;
    return false;
}

static void invariant_visit(const IrExpr *e, void *ctx)
{
    Invariant *v = ctx;
    if (!v->ok)
        return;
    if (--v->budget < 0) {
        v->ok = false;
        return;
    }
    switch (e->kind) {
    case X_AXIS:
        v->ok = ir_find(v->E->ir, e->as.axis) != ir_find(v->E->ir, v->loop_axis) && axis_open(v->E, e->as.axis);
        return;
    case X_VAR: {
        int var = e->as.var;
        bool known = emit_var_defined(v->E, var) && v->E->let_value[var];
        for (int i = 0; i < v->nmoved && !known; i++)
            known = v->moved[i] == var;
        for (int i = 0; i < v->nlocal && !known; i++)
            known = v->local[i] == var;
        v->ok = known;
        return;
    }
    case X_LET: {
        invariant_visit(e->as.let.value, ctx);
        if (v->nlocal >= 32) {
            v->ok = false;
            return;
        }
        int local[33];
        memcpy(local, v->local, sizeof(int) * (size_t)v->nlocal);
        local[v->nlocal] = e->as.let.var;
        Invariant inner = *v;
        inner.local = local;
        inner.nlocal = v->nlocal + 1;
        invariant_visit(e->as.let.body, &inner);
        v->ok = inner.ok;
        v->budget = inner.budget;
        return;
    }
    case X_READ: {
        /* a reduce's result, or a map's element, already in a register */
        const IrNode *n = e->as.read.node;
        Emit *E = v->E;
        int pos = n->kernel == E->k->id && n->kind != N_INPUT ? emit_node_pos(E->k, n) : -1;
        v->ok = pos >= 0 && !n->inlined && E->emitted[n->id] && ir_is_identity_read(E->ir, e) &&
                (n->kind == N_REDUCE || (n->kind == N_MAP && loop_open(E, E->k->place[pos])));
        return;
    }
    case X_SAMPLE: case X_LOOKUP: case X_LOOP: case X_OPCALL:
        v->ok = false;
        return;
    default:
        ir_each_child(e, invariant_visit, ctx);
    }
}

void emit_hoist_loop_lets(Emit *E, int loop)
{
    if (E->debug || E->mode != 0 || E->up || E->noverride)
        return;
    const IrKernel *k = E->k;
    int moved[LOOP_HOIST_MAX];
    int nmoved = 0;
    for (int i = 0; i < k->nnodes; i++) {
        const IrNode *n = k->nodes[i];
        if (k->place[i] != loop || n->kind != N_MAP || n->inlined || E->emitted[n->id] || !n->value)
            continue;
        const IrExpr *chain[LOOP_HOIST_MAX], *outer[LOOP_HOIST_MAX];
        int nchain = 0;
        for (const IrExpr *b = n->value; b->kind == X_LET && nchain < LOOP_HOIST_MAX; b = b->as.let.body) {
            chain[nchain] = b;
            outer[nchain] = E->let_value[b->as.let.var];
            E->let_value[b->as.let.var] = b->as.let.value;
            nchain++;
        }
        for (int c = 0; c < nchain && nmoved < LOOP_HOIST_MAX; c++) {
            int var = chain[c]->as.let.var;
            if (emit_var_defined(E, var))
                continue;
            Invariant v = {E, k->loops[loop].axis, moved, nmoved, NULL, 0, 4096, true};
            invariant_visit(chain[c]->as.let.value, &v);
            if (!v.ok)
                continue;
            define_now(E, var, chain[c]->range);
            moved[nmoved++] = var;
        }
        for (int c = nchain - 1; c >= 0; c--)
            E->let_value[chain[c]->as.let.var] = outer[c];
    }
}

/* a scalar number, which a C select (?:) can give */
static bool selectable(const Type *t) { return type_is_int(t) || type_is_float(t); }

/* An if's side that is worth computing whether or not it is taken: a few
 * operations on values (defined, or defined by as few), with no read,
 * call, division or branch of its own (so nothing in it can fail or cost) */
static bool cheap_side(Emit *E, const IrExpr *e, int *budget)
{
    if (--*budget < 0)
        return false;
    switch (e->kind) {
    case X_CONST: case X_HOST: case X_AXIS:
        return true;
    case X_VAR: /* defined, or its value is cheap too (and is defined here) */
        return !E->let_value[e->as.var] || emit_var_defined(E, e->as.var) ||
               cheap_side(E, E->let_value[e->as.var], budget);
    case X_UNARY:
        return cheap_side(E, e->as.op.a, budget);
    case X_BINARY:
        return e->as.op.op != TOK_SLASH && e->as.op.op != TOK_PERCENT && e->as.op.op != TOK_ANDAND &&
               e->as.op.op != TOK_OROR && cheap_side(E, e->as.op.a, budget) && cheap_side(E, e->as.op.b, budget);
    case X_CONVERT:
        return e->as.math.count == 1 && selectable(e->type) && cheap_side(E, e->as.math.args[0], budget);
    case X_IF: /* itself selected */
        return selectable(e->type) && cheap_side(E, e->as.if_.cond, budget) &&
               cheap_side(E, e->as.if_.then_, budget) && cheap_side(E, e->as.if_.else_, budget);
    default:
        return false;
    }
}

static const char *expr_text(Emit *E, const IrExpr *e)
{
    switch (e->kind) {
    case X_CONST: return constant(E, e);
    case X_HOST: return emit_host_name(E, e->as.host);
    case X_AXIS: return fmt(E, "((int32_t)%s)", emit_axis_var(E, e->as.axis));
    case X_VAR: {
        int var = e->as.var;
        const IrExpr *value = E->let_value[var];
        if (value && !emit_var_defined(E, var)) {
            const char *v = emit_expr(E, value);
            line(E, "const %s %s = %s;", emit_type_name(E, E->ir->vars[var].type), emit_var_name(E, var), v);
            emit_define_var(E, var);
        }
        return emit_var_name(E, var);
    }
    case X_LET: {
        int var = e->as.let.var;
        const IrExpr *outer = E->let_value[var];
        E->let_value[var] = e->as.let.value;
        const char *body = emit_expr(E, e->as.let.body);
        E->let_value[var] = outer;
        return body;
    }
    case X_UNARY: return unary(E, e);
    case X_BINARY: return binary(E, e);
    case X_IF: {
        if (E->packet)
            return packet_if(E, e);
        const char *c = emit_expr(E, e->as.if_.cond);
        define_shared_vars(E, e);
        int budget = 16;
        if (selectable(e->type) && cheap_side(E, e->as.if_.then_, &budget) &&
            cheap_side(E, e->as.if_.else_, &budget)) {
            /* both sides computed and one selected: no branch, so a chain
             * of such ifs (`if axis == 0 then ... else if axis == 1 ...`)
             * stays selects, where LLVM would make a switch of the
             * branches that its vectoriser does not take */
            const char *a = emit_expr(E, e->as.if_.then_), *b = emit_expr(E, e->as.if_.else_);
            return temp(E, e->type, fmt(E, "(%s ? %s : %s)", c, a, b));
        }
        const char *res = fmt(E, "t%d", E->tmp++);
        line(E, "%s %s;", emit_type_name(E, e->type), res);
        line(E, "if (%s) {", c);
        E->indent++;
        int mark = E->nscope;
        line(E, "%s = %s;", res, emit_expr(E, e->as.if_.then_));
        E->nscope = mark;
        E->indent--;
        line(E, "} else {");
        E->indent++;
        line(E, "%s = %s;", res, emit_expr(E, e->as.if_.else_));
        E->nscope = mark;
        E->indent--;
        line(E, "}");
        return res;
    }
    case X_MATH: return math(E, e);
    case X_CONVERT: return convert(E, e);
    case X_MAKE: {
        bool vec = e->type->kind == T_VEC;
        int n = e->as.make.count;
        const char **items = arena_alloc(E->ir->arena, sizeof(char *) * (size_t)(n ? n : 1));
        for (int i = 0; i < n; i++)
            items[i] = emit_expr(E, e->as.make.items[i]);
        Buf text = {0};
        bprintf(&text, "DPP_LIT(%s){%s", emit_type_name(E, e->type), vec ? "{" : "");
        for (int i = 0; i < n; i++)
            bprintf(&text, "%s%s", i ? ", " : "", items[i]);
        bprintf(&text, "%s}", vec ? "}" : "");
        const char *made = temp(E, e->type, text.data);
        free(text.data);
        return made;
    }
    case X_GET: {
        const char *b = emit_expr(E, e->as.get.base);
        if (e->as.get.base->type->kind == T_VEC)
            return fmt(E, "%s.v[%d]", b, e->as.get.index);
        return fmt(E, "%s.f%d", b, e->as.get.index);
    }
    case X_READ: return node_value(E, e);
    case X_SAMPLE: case X_LOOKUP: return sample(E, e);
    case X_LOOP: return scalar_loop(E, e);
    case X_OPCALL: {
        const char *a = emit_expr(E, e->as.opcall.a);
        const char *b = emit_expr(E, e->as.opcall.b);
        return fmt(E, "%s(%s, %s)", emit_op_name(E, e->as.opcall.op), a, b);
    }
    }
    return "0";
}

/* ---- operators ---- */

void emit_ops(Emit *E, Buf *out)
{
    const IrProgram *ir = E->ir;
    for (int i = 0; i < ir->nops; i++) {
        const IrOp *op = &ir->opinfo[i];
        const char *T = emit_type_name(E, op->decl->result_type);
        const char *A = emit_type_name(E, ir->vars[op->a].type);
        const char *Bt = emit_type_name(E, ir->vars[op->b].type);
        Buf body = {0};
        E->cur = &body;
        E->indent = 1;
        E->nscope = 0;
        emit_define_var(E, op->a);
        emit_define_var(E, op->b);
        const char *r = emit_expr(E, op->body);
        line(E, "return %s;", r);
        bprintf(out, "DPP_FN %s %s(%s %s, %s %s)\n{\n", T, emit_op_name(E, op->decl), A, emit_var_name(E, op->a), Bt,
                emit_var_name(E, op->b));
        bappend(out, &body);
        bprintf(out, "}\n\n");
        bfree(&body);
        /* the neutral element */
        Buf nb = {0};
        E->cur = &nb;
        E->nscope = 0;
        r = emit_expr(E, op->neutral);
        line(E, "return %s;", r);
        bprintf(out, "DPP_FN %s %s_neutral(void)\n{\n", T, emit_op_name(E, op->decl));
        bappend(out, &nb);
        bprintf(out, "}\n\n");
        bfree(&nb);
        if (op->nabsorb) {
            bprintf(out, "DPP_FN int %s_absorbed(%s x)\n{\n    return 1", emit_op_name(E, op->decl), T);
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

/* A loop state updated in place and its next value share one buffer: their
 * pointers may not be restrict. */
bool emit_updated_in_place(const IrProgram *ir, const IrNode *n)
{
    for (int l = 0; l < ir->nloops; l++)
        for (int s = 0; s < ir->loops[l]->nstate; s++)
            if (ir->loops[l]->in_place && ir->loops[l]->in_place[s] &&
                (ir->loops[l]->state[s] == n || ir->loops[l]->result[s] == n))
                return true;
    return false;
}
