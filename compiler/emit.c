/* emit.c: the kernel printer both dialects share, and its entry.
 *
 * A functor is printed once, as C that both Clang (the C dialect, for the
 * CPU) and NVRTC (the CUDA dialect) compile: expressions become a sequence
 * of named constants (never one nested expression, so the program's depth
 * is not the generated code's), and a kernel's nodes are placed in the
 * loop nest fusion chose for them (KernelLoop), opened and closed as the
 * nodes need.  What differs between the dialects, how the parallel element
 * loop is written and the primitives around it, is in emit_c.c and
 * emit_cuda.c; the text that every kernel file begins with is in
 * prelude/, embedded at build time (preludes.h).
 */
#include "emit.h"
#include "preludes.h"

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

const char *emit_type_name(Emit *E, const Type *t)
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
        fields[i] = emit_type_name(E, t->fields[i]);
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
static const char *buffer_name(Emit *E, const IrNode *n) { return named(E, 'b', n->id, n->name); }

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
    size_t used = (size_t)snprintf(text, sizeof text, "DPP_LIT(%s){{", emit_type_name(E, t));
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
static const char *extent_var(Emit *E, int axis)
{
    int a = ir_find(E->ir, axis);
    E->uses_extent[a] = true;
    return fmt(E, "n%d", a);
}

static const char *linear(Emit *E, const IrNode *n, const char **idx, int count)
{
    const char *lin = count ? idx[0] : "0";
    for (int d = 1; d < count; d++)
        lin = fmt(E, "(%s * %s + %s)", lin, extent_var(E, n->axes[d]), idx[d]);
    return lin;
}

const char *emit_buffer(Emit *E, const IrNode *n)
{
    E->uses_buffer[n->id] = true;
    return buffer_name(E, n);
}

static const char *index_exprs(Emit *E, const IrExpr *r, const char **idx, bool identity)
{
    const IrNode *n = r->as.read.node;
    for (int d = 0; d < r->as.read.count; d++) {
        if (identity) {
            idx[d] = axis_var(E, n->axes[d]);
            continue;
        }
        const char *i = emit_expr(E, r->as.read.idx[d]);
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
bool emit_vec_element(Emit *E, const IrNode *n, int count, bool identity)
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
    return fmt(E, "%s[%s]", emit_buffer(E, n), linear(E, n, idx, r->as.read.count));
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
    const char *base = fmt(E, "(%s + (%s) * %s)", emit_buffer(E, n), count ? lin : "0", size);
    const char *at = emit_expr(E, r->as.read.arg);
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

const char *emit_op_name(Emit *E, const Decl *op)
{
    int i = ir_op_index(E->ir, op);
    return i >= 0 ? fmt(E, "op%d_%s", i, op->name) : "op_unknown";
}

const char *emit_expr(Emit *E, const IrExpr *e)
{
    switch (e->kind) {
    case X_CONST: return constant(E, e);
    case X_HOST: return emit_host_name(E, e->as.host);
    case X_AXIS: return fmt(E, "((int32_t)%s)", axis_var(E, e->as.axis));
    case X_VAR: {
        int var = e->as.var;
        const IrExpr *value = E->let_value[var];
        if (value && !var_defined(E, var)) {
            const char *v = emit_expr(E, value);
            line(E, "const %s %s = %s;", emit_type_name(E, E->ir->vars[var].type), emit_var_name(E, var), v);
            define_var(E, var);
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
        const char *c = emit_expr(E, e->as.if_.cond);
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
        char text[4096];
        bool vec = e->type->kind == T_VEC;
        const char *items[64];
        int n = e->as.make.count < 64 ? e->as.make.count : 64;
        for (int i = 0; i < n; i++)
            items[i] = emit_expr(E, e->as.make.items[i]);
        size_t used = (size_t)snprintf(text, sizeof text, "DPP_LIT(%s){%s", emit_type_name(E, e->type), vec ? "{" : "");
        for (int i = 0; i < n && used < sizeof text; i++)
            used += (size_t)snprintf(text + used, sizeof text - used, "%s%s", i ? ", " : "", items[i]);
        if (used < sizeof text)
            snprintf(text + used, sizeof text - used, "%s}", vec ? "}" : "");
        return temp(E, e->type, text);
    }
    case X_GET: {
        const char *b = emit_expr(E, e->as.get.base);
        if (e->as.get.base->type->kind == T_VEC)
            return fmt(E, "%s.v[%d]", b, e->as.get.index);
        return fmt(E, "%s.f%d", b, e->as.get.index);
    }
    case X_READ: return node_value(E, e);
    case X_SAMPLE: case X_LOOKUP: return sample(E, e);
    case X_LOOP: {
        const char *init = emit_expr(E, e->as.loop.init);
        const char *count = emit_expr(E, e->as.loop.count);
        const char *T = emit_type_name(E, e->type);
        int s = e->as.loop.state, i = e->as.loop.index;
        const char *state = emit_var_name(E, s), *index = emit_var_name(E, i);
        line(E, "%s %s = %s;", T, state, init);
        line(E, "for (int32_t %s = 0; %s < %s; %s++) {", index, index, count, index);
        E->indent++;
        int mark = E->nscope;
        define_var(E, s);
        define_var(E, i);
        const char *next = emit_expr(E, e->as.loop.body);
        line(E, "%s = %s;", state, next);
        E->nscope = mark;
        E->indent--;
        line(E, "}");
        define_var(E, s);
        return temp(E, e->type, state);
    }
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
        define_var(E, op->a);
        define_var(E, op->b);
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

/* ---- kernels ---- */

static Block *top(Emit *E) { return &E->blocks[E->depth]; }

static void open_loop(Emit *E, int loop)
{
    E->depth++;
    Block *b = top(E);
    *b = (Block){.loop = loop, .scope_mark = E->nscope, .early_reduce = -1};
    E->cur = &b->body;
    E->indent = E->base_indent + E->depth;
}

void emit_close_loop(Emit *E)
{
    Block *b = top(E);
    const IrProgram *ir = E->ir;
    int axis = E->k->loops[b->loop].axis;
    if (b->early_reduce >= 0) {
        E->cur = &b->body;
        const IrNode *r = ir->nodes[b->early_reduce];
        line(E, "evaluated++;");
        line(E, "if (%s_absorbed(r%d))", emit_op_name(E, r->op), r->id);
        line(E, "    break;");
    }
    E->nscope = b->scope_mark;
    E->depth--;
    Block *parent = top(E);
    E->cur = &parent->body;
    E->indent = E->base_indent + E->depth;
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

/* The kernel loops from the element level down to `loop`, outermost
 * first (none for -1, the element itself); returns their count. */
static int loop_chain(const IrKernel *k, int loop, int chain[IR_MAX_AXES + 1])
{
    int n = 0;
    for (int l = loop; l >= 0 && n <= IR_MAX_AXES; l = k->loops[l].parent)
        n++;
    int d = n;
    for (int l = loop; l >= 0 && d > 0; l = k->loops[l].parent)
        chain[--d] = l;
    return n;
}

/* How many of the open loops, from the outermost, are the chain's first. */
static int open_prefix(const Emit *E, const int *chain, int n)
{
    int keep = 0;
    while (keep < E->depth && keep < n && E->blocks[keep + 1].loop == chain[keep])
        keep++;
    return keep;
}

/* Opens and closes loops so that the innermost open one is `loop`. */
static void navigate(Emit *E, int loop)
{
    int chain[IR_MAX_AXES + 1];
    int n = loop_chain(E->k, loop, chain);
    int keep = open_prefix(E, chain, n);
    while (E->depth > keep)
        emit_close_loop(E);
    for (int d = keep; d < n; d++)
        open_loop(E, chain[d]);
}

static void store(Emit *E, const IrNode *n, const char *value)
{
    if (emit_vec_element(E, n, n->naxes, true) && E->depth == 0 && !E->vec_load[n->id]) {
        E->vec_store[n->id] = true;
        emit_buffer(E, n);
        line(E, "vs%d[i] = %s;", n->id, value);
        return;
    }
    const char *idx[IR_MAX_AXES] = {0};
    for (int d = 0; d < n->naxes; d++)
        idx[d] = axis_var(E, n->axes[d]);
    line(E, "%s[%s] = %s;", emit_buffer(E, n), linear(E, n, idx, n->naxes), value);
}

/* ---- loop-invariant lets ---- */

/* The depth of the block, on the chain of loops chain[0..n-1] (outermost
 * first) that ends at the node's place, below which e cannot be computed:
 * 0 for the element level, n when e needs the innermost loop (or when that
 * cannot be shown: loop state, another node's value). */
static int needed_depth(Emit *E, const IrExpr *e, const int *chain, int n);

typedef struct {
    Emit *E;
    const int *chain;
    int n, depth;
} DepthCtx;

static void child_depth(const IrExpr *e, void *ctx)
{
    DepthCtx *c = ctx;
    int d = needed_depth(c->E, e, c->chain, c->n);
    if (d > c->depth)
        c->depth = d;
}

static int needed_depth(Emit *E, const IrExpr *e, const int *chain, int n)
{
    const IrKernel *k = E->k;
    switch (e->kind) {
    case X_AXIS: {
        int a = ir_find(E->ir, e->as.axis);
        if (abi_parallel_axis(E->ir, k, a))
            return 0;
        for (int d = 0; d < n; d++)
            if (ir_find(E->ir, k->loops[chain[d]].axis) == a)
                return d + 1;
        return n;
    }
    case X_VAR: {
        int var = e->as.var;
        if (var_defined(E, var))
            return E->var_depth[var];
        return E->let_value[var] ? needed_depth(E, E->let_value[var], chain, n) : n;
    }
    case X_LET: {
        /* the let's own variable is read through let_value inside its body */
        const IrExpr *outer = E->let_value[e->as.let.var];
        E->let_value[e->as.let.var] = e->as.let.value;
        int d = needed_depth(E, e->as.let.body, chain, n);
        E->let_value[e->as.let.var] = outer;
        return d;
    }
    case X_LOOP: case X_OPCALL:
        return n; /* their state and parameters are variables of their own */
    case X_READ: case X_SAMPLE: case X_LOOKUP: {
        const IrNode *r = e->as.read.node;
        if (node_pos(k, r) >= 0 || r->inlined)
            return n; /* a value of this kernel, or recomputed where read */
        break;        /* memory: as its indices */
    }
    default:
        break;
    }
    DepthCtx c = {E, chain, n, 0};
    ir_each_child(e, child_depth, &c);
    return c.depth;
}

/* The lets that wrap a node's value (the values of an enclosing map that it
 * reads, made self-contained) are computed in the outermost block that has
 * what they read, not in the loop the node is placed in: a ray's set-up once
 * per ray, not once per sample.  Only the lets the value always evaluates
 * (the chain at its top, never those inside a branch), and only while the
 * node's loop is not yet open, so that no loop is split. */
/* the lets of one chain hoisted at most; past it the rest are computed
 * where first read, as any let is (correct, only not hoisted) */
#define HOIST_MAX_LETS 64

static void hoist_lets(Emit *E, const IrNode *n, int place)
{
    if (place < 0 || !n->value || n->value->kind != X_LET || E->noverride)
        return;
    int chain[IR_MAX_AXES + 1];
    int count = loop_chain(E->k, place, chain);
    /* the open loops must be a prefix of the chain, not yet all of it */
    int open = open_prefix(E, chain, count);
    if (open != E->depth || open == count)
        return;
    const IrExpr *outer[HOIST_MAX_LETS];
    int saved = 0;
    const IrExpr *e = n->value;
    for (; e->kind == X_LET && saved < HOIST_MAX_LETS; e = e->as.let.body) {
        int var = e->as.let.var;
        outer[saved++] = E->let_value[var];
        E->let_value[var] = e->as.let.value;
        if (var_defined(E, var))
            continue;
        int depth = needed_depth(E, e->as.let.value, chain, count);
        if (depth >= count)
            continue;
        while (E->depth < depth)
            open_loop(E, chain[E->depth]);
        const char *v = emit_expr(E, e->as.let.value);
        line(E, "const %s %s = %s;", emit_type_name(E, E->ir->vars[var].type), emit_var_name(E, var), v);
        define_var(E, var);
    }
    e = n->value;
    for (int i = 0; i < saved; i++, e = e->as.let.body)
        E->let_value[e->as.let.var] = outer[i];
}

/* The program's path as a comment may hold it: "*" "/" would end the
 * comment (a folder named "a*" would), so a "/" after a "*" becomes "\/";
 * control characters become "?". */
static const char *comment_path(Emit *E, const char *path)
{
    size_t n = strlen(path);
    char *out = arena_alloc(E->ir->arena, 2 * n + 1), *o = out;
    for (size_t i = 0; i < n; i++) {
        unsigned char ch = (unsigned char)path[i];
        if (ch == '/' && i > 0 && path[i - 1] == '*')
            *o++ = '\\';
        *o++ = ch < 32 || ch == 127 ? '?' : (char)ch;
    }
    *o = 0;
    return out;
}

/* A comment naming where in the program a node comes from (file, line,
 * column and construct), in both dialects: for a reader, a profiler's
 * source view, and NVRTC's messages (runtime/cuda.c maps them back). */
static void provenance(Emit *E, const IrNode *n)
{
    const Source *source = E->ir->source;
    if (!source || n->range.begin < 0 || n->range.begin >= source->length)
        return;
    int32_t l = 0, c = 0;
    source_position(source, n->range.begin, &l, &c);
    static const char *const kinds[] = {"input", "map", "reduce", "scan", "exscan", "dead"};
    line(E, "/* from %s:%d:%d: %s%s%s%s */", comment_path(E, source->path), l, c, kinds[n->kind],
         n->name ? " '" : "", n->name ? n->name : "", n->name ? "'" : "");
}

void emit_node(Emit *E, const IrNode *n)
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
    hoist_lets(E, n, place);
    navigate(E, place);
    provenance(E, n);
    bool par_reduce = n->kind == N_REDUCE && abi_parallel_axis(ir, k, n->red_axis);
    bool par_scan = n == k->scan;
    const char *opn = n->op ? emit_op_name(E, n->op) : NULL;
    switch (n->kind) {
    case N_MAP: {
        const char *v = emit_expr(E, n->value);
        line(E, "const %s x%d = %s;", emit_type_name(E, n->elem), n->id, v);
        if (n->materialised && !E->up && !(E->mode == 1 && place < 0))
            store(E, n, fmt(E, "x%d", n->id));
        break;
    }
    case N_REDUCE: {
        if (par_reduce && E->dialect == DIALECT_CUDA && abi_register_reduce(ir, E->k, n, E->reduce_shape)) {
            /* folded in registers: the operator commutes */
            const char *v = emit_expr(E, n->value);
            line(E, "acc_r%d = %s(acc_r%d, %s);", n->id, opn, n->id, v);
            break;
        }
        if (par_reduce && E->dialect == DIALECT_CUDA) {
            /* staged in shared memory, folded in order by the block */
            const char *v = emit_expr(E, n->value);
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
            E->indent = E->base_indent + E->depth - 1;
            line(E, "%s r%d = %s_neutral();", emit_type_name(E, n->elem), n->id, opn);
            if (cascade)
                line(E, "%s r%d_lv[32]; uint32_t r%d_n = 0;", emit_type_name(E, n->elem), n->id, n->id);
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
            E->indent = E->base_indent + E->depth;
            if (n->stops_early && !E->up)
                b->early_reduce = n->id;
        }
        const char *v = emit_expr(E, n->value);
        if (cascade) {
            line(E, "{ %s pw_v = %s; uint32_t pw_c = r%d_n++; int pw_l = 0;", emit_type_name(E, n->elem), v, n->id);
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
            const char *T = emit_type_name(E, n->elem);
            if (E->up) {
                const char *v = emit_expr(E, n->value);
                line(E, "stage_s%d[DPP_PAD(slot)] = %s;", n->id, v);
                break;
            }
            /* the thread-local scan in stage, after what comes before that thread */
            const char *opn_s = emit_op_name(E, n->op);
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
            E->indent = E->base_indent + E->depth - 1;
            line(E, "%s s%d = %s_neutral();", emit_type_name(E, n->elem), n->id, opn);
            E->cur = saved;
            E->indent = E->base_indent + E->depth;
        }
        const char *v = emit_expr(E, n->value);
        if (E->up) {
            line(E, "s%d = %s(s%d, %s);", n->id, opn, n->id, v);
            break;
        }
        const char *T = emit_type_name(E, n->elem);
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
static void mark_up_read(const IrExpr *r, void *ctx);

void emit_mark_up_node(const IrNode *n, UpCtx *c)
{
    int pos = node_pos(c->k, n);
    if (pos < 0 || c->in_up[pos])
        return;
    c->in_up[pos] = true;
    ir_each_read(n->value, mark_up_read, c);
}

static void mark_up_read(const IrExpr *r, void *ctx) { emit_mark_up_node(r->as.read.node, ctx); }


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

void emit_reset_uses(Emit *E)
{
    memset(E->uses_buffer, 0, sizeof(bool) * (size_t)E->ir->nnodes);
    memset(E->uses_host, 0, sizeof(bool) * (size_t)E->ir->nhosts);
    memset(E->uses_extent, 0, sizeof(bool) * (size_t)E->ir->naxes);
}

/* Only what the kernel's text used is declared: its extents first (which
 * read host slots), then the host slots, then the buffers. */
void emit_prologue(Emit *E, Buf *out)
{
    const IrProgram *ir = E->ir;
    /* CUDA: hosts and buffers are fields of the kernel's by-value argument
     * record, read from parameter space */
    const char *S = E->dialect == DIALECT_CUDA ? "A.s" : "S";
    const char *B = E->dialect == DIALECT_CUDA ? "A.b" : "B";
    Buf extents = {0};
    Emit saved = *E;
    E->nscope = 0;
    for (int a = 0; a < ir->naxes; a++) {
        if (ir_find(ir, a) != a || !E->uses_extent[a])
            continue;
        Buf tmp = {0};
        E->cur = &tmp;
        E->indent = 1;
        const char *v = emit_expr(E, ir->axes[a].extent);
        bappend(&extents, &tmp);
        bfree(&tmp);
        bprintf(&extents, "    const int64_t n%d = (int64_t)(%s) < 0 ? 0 : (int64_t)(%s);\n", a, v, v);
    }
    E->cur = saved.cur;
    E->indent = saved.indent;
    E->nscope = saved.nscope;
    for (int h = 0; h < ir->nhosts; h++) {
        if (!E->uses_host[h])
            continue;
        const Type *t = ir->hosts[h].type;
        const char *name = emit_host_name(E, h);
        if (t->kind == T_VEC) {
            bprintf(out, "    const %s %s = {{", emit_type_name(E, t), name);
            for (int c = 0; c < t->width; c++)
                bprintf(out, "%s(%s)%s[%d].%s[%d]", c ? ", " : "", scalar_name(t->base), S, h,
                        kind_is_arith_float(t->base) ? "f" : "i", c);
            bprintf(out, "}};\n");
        } else if (t->kind == T_F16) {
            bprintf(out, "    const dpp_f16 %s = (dpp_f16)%s[%d].i[0];\n", name, S, h);
        } else {
            bprintf(out, "    const %s %s = (%s)%s[%d].%s[0];\n", scalar_name(t->kind), name, scalar_name(t->kind), S, h,
                    kind_is_arith_float(t->kind) ? "f" : "i");
        }
    }
    bappend(out, &extents);
    bfree(&extents);
    for (int i = 0; i < ir->nnodes; i++)
        if (E->uses_buffer[i])
            bprintf(out, "    %s *%s%s = (%s *)%s[%d];\n", emit_type_name(E, ir->nodes[i]->elem),
                    updated_in_place(ir, ir->nodes[i]) ? "" : "restrict ", buffer_name(E, ir->nodes[i]),
                    emit_type_name(E, ir->nodes[i]->elem), B, i);
}

void emit_decode_parallel(Emit *E, const IrKernel *k)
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
void emit_nodes(Emit *E, const IrKernel *k, bool up)
{
    E->base_indent = E->indent;
    emit_decode_parallel(E, k);
    for (int i = 0; i < k->nnodes; i++)
        if (!up || E->in_up[i])
            emit_node(E, k->nodes[i]);
    while (E->depth > 0)
        emit_close_loop(E);
}

/* Clears what emitting a kernel body leaves behind (the nodes emitted, the
 * open loops, scopes and temporaries) and starts the body of the root block
 * at the given indent; returns the root block. */
Block *emit_begin_body(Emit *E, bool up, int indent)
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


char *emit_kernels(const IrProgram *ir, Dialect dialect)
{
    Emit emit_state = {.ir = ir, .dialect = dialect, .debug = ir->options.debug};
    Emit *E = &emit_state;
    E->emitted = calloc((size_t)ir->nnodes + 1, sizeof(bool));
    E->uses_buffer = calloc((size_t)ir->nnodes + 1, sizeof(bool));
    E->uses_host = calloc((size_t)ir->nhosts + 1, sizeof(bool));
    E->uses_extent = calloc((size_t)ir->naxes + 1, sizeof(bool));
    E->vec_load = calloc((size_t)ir->nnodes + 1, sizeof(bool));
    E->vec_store = calloc((size_t)ir->nnodes + 1, sizeof(bool));
    E->let_value = calloc((size_t)ir->nvars + 1, sizeof(IrExpr *));
    E->var_depth = calloc((size_t)ir->nvars + 1, sizeof(int));
    if (!E->emitted || !E->uses_buffer || !E->vec_load || !E->vec_store || !E->let_value || !E->var_depth ||
        !E->uses_host || !E->uses_extent)
        abort();
    int ntex = 0;
    if (dialect == DIALECT_CUDA && ir->options.texture) {
        E->tex_slot = calloc((size_t)ir->nnodes + 1, sizeof(int));
        if (!E->tex_slot)
            abort();
        ntex = abi_texture_slots(ir, E->tex_slot);
    }
    Buf ops = {0}, kernels = {0};
    emit_ops(E, &ops);
    for (int i = 0; i < ir->nkernels; i++) {
        if (dialect == DIALECT_CUDA)
            emit_kernel_cuda(E, &kernels, ir->kernels[i]);
        else
            emit_kernel_c(E, &kernels, ir->kernels[i]);
    }
    Buf out = {0};
    bprintf(&out, "/* generated by dppc from entry '%s': %d kernel%s */\n", ir->entry->name, ir->nkernels,
            ir->nkernels == 1 ? "" : "s");
    bprintf(&out, "%s%s", dialect == DIALECT_CUDA ? prelude_header_cuda : prelude_header_c, prelude_common);
    bprintf(&out, "#define DPP_COUNT_SAMPLES %d\n", ir->options.count_samples ? 1 : 0);
    bappend(&out, &E->types);
    if (dialect == DIALECT_CUDA) {
        bprintf(&out, "typedef struct { dpp_host s[%d]; void *b[%d];", ir->nhosts > 0 ? ir->nhosts : 1,
                ir->nnodes > 0 ? ir->nnodes : 1);
        if (ntex)
            bprintf(&out, " unsigned long long t[%d];", ntex);
        bprintf(&out, " } dpp_args;\n#define DPP_THREADS %d\n#define DPP_BACKOFF_NS %d\n%s", abi_cuda_threads(ir),
                ir->options.cuda.backoff_ns, prelude_prims_cuda);
    }
    bprintf(&out, "\n");
    bappend(&out, &ops);
    bappend(&out, &kernels);
    bfree(&ops);
    bfree(&kernels);
    bfree(&E->types);
    free(E->emitted);
    free(E->uses_buffer);
    free(E->uses_host);
    free(E->uses_extent);
    free(E->vec_load);
    free(E->vec_store);
    free(E->scope);
    free(E->let_value);
    free(E->var_depth);
    free(E->tex_slot);
    return out.data;
}

