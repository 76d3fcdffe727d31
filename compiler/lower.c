/* lower.c: typed AST -> IR.
 *
 * Lowering is abstract evaluation: every expression becomes an LVal, a
 * scalar IR expression, a view of a node (a node indexed by a prefix of its
 * axes), a function value (a lambda and the environment it captured), an
 * index space, or a tuple of those.  Calls and lambdas are inlined.  A map
 * adds axes to the context; array operations inside it make nodes whose
 * axes start with the context's, which is how nesting is flattened.
 */
#include "compiler.h"

#include <stdarg.h>
#include <stdio.h>
#include <string.h>

typedef struct LVal LVal;
typedef struct Env Env;

typedef enum { LV_EXPR, LV_VIEW, LV_FUNC, LV_SPACE, LV_TUPLE } LValKind;

struct LVal {
    LValKind kind;
    IrExpr *expr;                              /* LV_EXPR */
    IrNode *node;                              /* LV_VIEW */
    int count;                                 /* LV_VIEW: prefix length; LV_SPACE: rank; LV_TUPLE */
    IrExpr *idx[IR_MAX_AXES];                  /* LV_VIEW prefix; LV_SPACE extents */
    const Expr *lambda;                        /* LV_FUNC */
    const Decl *fn;
    Env *env;
    LVal **items;                              /* LV_TUPLE */
};

struct Env {
    const Binding *binding;
    LVal *value;
    Env *next;
};

typedef struct {
    IrProgram *ir;
    Arena *arena;
    Diag *diag;
    int nctx;
    int ctx[IR_MAX_AXES];
    int npar;
    int par[IR_MAX_AXES];
    int loop;       /* current host loop */
    int scalar_loops; /* depth of scalar loops being lowered */
    Range where;      /* the expression being lowered */
    bool failed;
} Lower;

#define GROW(ptr, count, cap)                                                             \
    do {                                                                                  \
        if ((count) == (cap)) {                                                           \
            (cap) = (cap) ? 2 * (cap) : 16;                                               \
            void *grown = arena_alloc(L->arena, (size_t)(cap) * sizeof *(ptr));           \
            if (count)                                                                    \
                memcpy(grown, (ptr), (size_t)(count) * sizeof *(ptr));                    \
            (ptr) = grown;                                                                \
        }                                                                                 \
    } while (0)

static void unsupported(Lower *L, Range where, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
static void unsupported(Lower *L, Range where, const char *fmt, ...)
{
    if (L->failed)
        return;
    char text[400];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    diag_error(L->diag, D_TYPE, where, "%s", text);
    diag_note(L->diag, NO_RANGE, "the reference interpreter runs this program: dppc run --target=interp");
    L->failed = true;
}

/* ---- building blocks ---- */

static IrExpr *mk(Lower *L, IrExprKind kind, Type *type, Range range)
{
    IrExpr *e = arena_alloc(L->arena, sizeof *e);
    e->kind = kind;
    e->type = type;
    e->range = range;
    return e;
}

static IrExpr *mk_int(Lower *L, int64_t v, Type *type)
{
    IrExpr *e = mk(L, X_CONST, type, NO_RANGE);
    e->as.c.i = v;
    e->as.c.f = (double)v;
    return e;
}

static IrExpr *mk_axis(Lower *L, int axis)
{
    IrExpr *e = mk(L, X_AXIS, TYPE_I32, NO_RANGE);
    e->as.axis = axis;
    return e;
}

static IrExpr *mk_host(Lower *L, int host)
{
    IrExpr *e = mk(L, X_HOST, L->ir->hosts[host].type, NO_RANGE);
    e->as.host = host;
    return e;
}

static int new_var(Lower *L, const char *name, Type *type, IrExpr *def)
{
    IrProgram *ir = L->ir;
    GROW(ir->vars, ir->nvars, ir->vars_cap);
    ir->vars[ir->nvars] = (IrVar){name, type, def};
    return ir->nvars++;
}

static IrExpr *mk_var(Lower *L, int var)
{
    IrExpr *e = mk(L, X_VAR, L->ir->vars[var].type, NO_RANGE);
    e->as.var = var;
    return e;
}

static bool depends_on_index(const IrExpr *e);
static IrExpr *close_over(Lower *L, IrExpr *e, int min_var);

static int new_axis(Lower *L, IrExpr *extent)
{
    IrProgram *ir = L->ir;
    extent = close_over(L, extent, 0);
    if (depends_on_index(extent))
        unsupported(L, L->where, "an array whose extent depends on an index or on computed data (irregular "
                                 "nesting) is not supported by the compiled backends yet");
    GROW(ir->axes, ir->naxes, ir->axes_cap);
    ir->axes[ir->naxes] = (IrAxis){extent, ir->naxes};
    return ir->naxes++;
}

int ir_find(const IrProgram *ir, int axis)
{
    while (ir->axes[axis].parent != axis)
        axis = ir->axes[axis].parent;
    return axis;
}

void ir_each_child(const IrExpr *e, IrVisit fn, void *ctx)
{
    switch (e->kind) {
    case X_LET: fn(e->as.let.value, ctx); fn(e->as.let.body, ctx); break;
    case X_UNARY: fn(e->as.op.a, ctx); break;
    case X_BINARY: fn(e->as.op.a, ctx); fn(e->as.op.b, ctx); break;
    case X_IF: fn(e->as.if_.cond, ctx); fn(e->as.if_.then_, ctx); fn(e->as.if_.else_, ctx); break;
    case X_MATH: case X_CONVERT:
        for (int i = 0; i < e->as.math.count; i++)
            fn(e->as.math.args[i], ctx);
        break;
    case X_MAKE:
        for (int i = 0; i < e->as.make.count; i++)
            fn(e->as.make.items[i], ctx);
        break;
    case X_GET: fn(e->as.get.base, ctx); break;
    case X_READ: case X_SAMPLE: case X_LOOKUP:
        for (int i = 0; i < e->as.read.count; i++)
            fn(e->as.read.idx[i], ctx);
        if (e->as.read.arg)
            fn(e->as.read.arg, ctx);
        break;
    case X_LOOP: fn(e->as.loop.init, ctx); fn(e->as.loop.count, ctx); fn(e->as.loop.body, ctx); break;
    case X_OPCALL: fn(e->as.opcall.a, ctx); fn(e->as.opcall.b, ctx); break;
    default: break;
    }
}

typedef struct {
    IrVisit fn;
    void *ctx;
} ReadVisit;

static void visit_reads(const IrExpr *e, void *ctx)
{
    ReadVisit *v = ctx;
    if (e->kind == X_READ || e->kind == X_SAMPLE || e->kind == X_LOOKUP)
        v->fn(e, v->ctx);
    ir_each_child(e, visit_reads, v);
}

int ir_op_index(const IrProgram *ir, const Decl *op)
{
    for (int i = 0; i < ir->nops; i++)
        if (ir->ops[i] == op)
            return i;
    return -1;
}

void ir_each_read(const IrExpr *e, IrVisit fn, void *ctx)
{
    if (!e)
        return;
    ReadVisit v = {fn, ctx};
    visit_reads(e, &v);
}

static void unify(Lower *L, int a, int b)
{
    a = ir_find(L->ir, a);
    b = ir_find(L->ir, b);
    if (a != b)
        L->ir->axes[b > a ? b : a].parent = b > a ? a : b;
}

static int new_host(Lower *L, HostKind kind, const char *name, Type *type, int param, int dim)
{
    IrProgram *ir = L->ir;
    GROW(ir->hosts, ir->nhosts, ir->hosts_cap);
    ir->hosts[ir->nhosts] = (IrHost){kind, name, type, param, dim};
    return ir->nhosts++;
}

static IrNode *new_node(Lower *L, IrNodeKind kind, Type *elem, Range range)
{
    IrProgram *ir = L->ir;
    IrNode *n = arena_alloc(L->arena, sizeof *n);
    n->id = ir->nnodes;
    n->kind = kind;
    n->elem = elem;
    n->range = range;
    n->param = -1;
    n->loop = L->loop;
    n->kernel = -1;
    n->npar = L->npar;
    memcpy(n->par, L->par, sizeof n->par);
    GROW(ir->nodes, ir->nnodes, ir->nodes_cap);
    ir->nodes[ir->nnodes++] = n;
    return n;
}

static LVal *lv_new(Lower *L, LValKind kind)
{
    LVal *v = arena_alloc(L->arena, sizeof *v);
    v->kind = kind;
    return v;
}

static LVal *lv_expr(Lower *L, IrExpr *e)
{
    LVal *v = lv_new(L, LV_EXPR);
    v->expr = e;
    return v;
}

static LVal *lv_view(Lower *L, IrNode *node, int count, IrExpr *const *idx)
{
    LVal *v = lv_new(L, LV_VIEW);
    v->node = node;
    v->count = count;
    for (int i = 0; i < count; i++)
        v->idx[i] = idx[i];
    return v;
}

/* The context's own index: the prefix a node made here is read with. */
static void ctx_index(Lower *L, IrExpr **idx)
{
    for (int i = 0; i < L->nctx; i++)
        idx[i] = mk_axis(L, L->ctx[i]);
}

static IrExpr *read_node(Lower *L, IrNode *node, int count, IrExpr *const *idx, Range range)
{
    IrExpr *e = mk(L, X_READ, node->elem, range);
    e->as.read.node = node;
    e->as.read.count = count;
    for (int i = 0; i < count; i++)
        e->as.read.idx[i] = idx[i];
    return e;
}

static bool is_axis_of(const IrProgram *ir, const IrExpr *e, int axis)
{
    return e->kind == X_AXIS && ir_find(ir, e->as.axis) == ir_find(ir, axis);
}

bool ir_is_identity_read(const IrProgram *ir, const IrExpr *read)
{
    const IrNode *n = read->as.read.node;
    if (read->kind != X_READ || read->as.read.count != n->naxes)
        return false;
    for (int i = 0; i < n->naxes; i++)
        if (!is_axis_of(ir, read->as.read.idx[i], n->axes[i]))
            return false;
    return true;
}

/* Is a view's prefix exactly the current context, so that its next axis
 * can be iterated in step with the context? */
static bool view_aligned(Lower *L, const LVal *v)
{
    if (v->count != L->nctx || v->node->naxes <= v->count)
        return false;
    for (int i = 0; i < v->count; i++)
        if (!is_axis_of(L->ir, v->idx[i], L->ctx[i]) || !is_axis_of(L->ir, v->idx[i], v->node->axes[i]))
            return false;
    return true;
}

static int view_rank(const LVal *v) { return v->node->naxes - v->count; }

static IrExpr *view_extent(Lower *L, const LVal *v, int d)
{
    return L->ir->axes[v->node->axes[v->count + d]].extent;
}

/* ---- closing expressions over their free variables ---- */

static void any_index(const IrExpr *e, void *ctx)
{
    bool *found = ctx;
    switch (e->kind) {
    case X_AXIS: case X_READ: case X_SAMPLE: case X_LOOKUP: case X_LOOP: case X_OPCALL: *found = true; return;
    default: ir_each_child(e, any_index, ctx); /* a variable is closed: its definition is wrapped around */
    }
}

static bool depends_on_index(const IrExpr *e)
{
    bool found = false;
    if (e)
        any_index(e, &found);
    return found;
}

typedef struct {
    int *list;
    int count, cap;
    unsigned char *seen;
    unsigned char *bound; /* defined by a let inside the expression being closed */
} VarSet;

static void mark_bound(const IrExpr *e, void *ctx)
{
    unsigned char *bound = ctx;
    if (e->kind == X_LET)
        bound[e->as.let.var] = 1;
    if (e->kind == X_LOOP) {
        bound[e->as.loop.state] = 1;
        bound[e->as.loop.index] = 1;
    }
    ir_each_child(e, mark_bound, ctx);
}

typedef struct {
    Lower *L;
    VarSet *set;
    int min_var;
} FreeCtx;

static void collect_free(const IrExpr *e, void *ctx);

static void add_free(FreeCtx *c, int var)
{
    VarSet *s = c->set;
    if (var < c->min_var || s->seen[var])
        return;
    s->seen[var] = 1;
    IrVar *v = &c->L->ir->vars[var];
    if (!v->def)
        return;
    collect_free(v->def, c); /* its own free variables come first */
    Lower *L = c->L;
    GROW(s->list, s->count, s->cap);
    s->list[s->count++] = var;
}

static void collect_free(const IrExpr *e, void *ctx)
{
    FreeCtx *c = ctx;
    if (e->kind == X_VAR && !c->set->bound[e->as.var])
        add_free(c, e->as.var);
    ir_each_child(e, collect_free, ctx);
}

/* Wraps e in the definitions of its free variables numbered min_var or
 * above, innermost dependencies first. */
static IrExpr *close_over(Lower *L, IrExpr *e, int min_var)
{
    VarSet s = {0};
    s.seen = arena_alloc(L->arena, (size_t)L->ir->nvars + 1);
    s.bound = arena_alloc(L->arena, (size_t)L->ir->nvars + 1);
    mark_bound(e, s.bound);
    FreeCtx c = {L, &s, min_var};
    collect_free(e, &c);
    for (int i = s.count - 1; i >= 0; i--) {
        IrExpr *let = mk(L, X_LET, e->type, e->range);
        let->as.let.var = s.list[i];
        let->as.let.value = L->ir->vars[s.list[i]].def;
        let->as.let.body = e;
        e = let;
    }
    return e;
}

/* A value worth naming once (so that uses share it) becomes a variable. */
static IrExpr *share(Lower *L, IrExpr *e, const char *name)
{
    if (e->kind == X_VAR || e->kind == X_CONST || e->kind == X_HOST || e->kind == X_AXIS)
        return e;
    return mk_var(L, new_var(L, name, e->type, e));
}

/* ---- environments ---- */

static Env *bind(Lower *L, Env *env, const Binding *b, LVal *v)
{
    Env *e = arena_alloc(L->arena, sizeof *e);
    e->binding = b;
    e->value = v;
    e->next = env;
    return e;
}

static LVal *lookup(Env *env, const Binding *b)
{
    for (; env; env = env->next)
        if (env->binding == b)
            return env->value;
    return NULL;
}

static LVal *field_of(Lower *L, LVal *v, int k, Type *type)
{
    if (v->kind == LV_TUPLE)
        return v->items[k];
    IrExpr *g = mk(L, X_GET, type, NO_RANGE);
    g->as.get.base = v->expr;
    g->as.get.index = k;
    return lv_expr(L, g);
}

static Env *bind_pattern(Lower *L, Env *env, const Pattern *p, LVal *v, Type *type)
{
    if (!p || p->kind == PAT_WILDCARD)
        return env;
    if (p->kind == PAT_NAME) {
        if (v->kind == LV_EXPR)
            v = lv_expr(L, share(L, v->expr, p->name));
        return bind(L, env, p->binding, v);
    }
    if (v->kind == LV_EXPR)
        v = lv_expr(L, share(L, v->expr, "tuple"));
    for (int i = 0; i < p->count; i++) {
        Type *ft = type && (type->kind == T_TUPLE || type->kind == T_RECORD) && i < type->count ? type->fields[i]
                                                                                                 : TYPE_ERROR;
        env = bind_pattern(L, env, p->items[i], field_of(L, v, i, ft), ft);
    }
    return env;
}

/* ---- lowering ---- */

static LVal *lower(Lower *L, const Expr *e, Env *env);
static LVal *apply(Lower *L, LVal *f, LVal **args, int n, Range where);

static IrExpr *scalar(Lower *L, const Expr *e, Env *env)
{
    LVal *v = lower(L, e, env);
    if (L->failed)
        return mk_int(L, 0, TYPE_I32);
    if (v->kind != LV_EXPR) {
        unsupported(L, e->range, "this value is not a scalar here");
        return mk_int(L, 0, TYPE_I32);
    }
    return v->expr;
}

/* A rank-1 iota used as an array becomes a node whose element is its index. */
static LVal *as_view(Lower *L, LVal *v, Range where)
{
    if (v->kind == LV_VIEW || L->failed)
        return v;
    if (v->kind != LV_SPACE || v->count != 1) {
        unsupported(L, where, "expected an array here");
        return NULL;
    }
    int a = new_axis(L, v->idx[0]);
    IrNode *n = new_node(L, N_MAP, TYPE_I32, where);
    n->naxes = L->nctx + 1;
    memcpy(n->axes, L->ctx, sizeof(int) * (size_t)L->nctx);
    n->axes[L->nctx] = a;
    n->value = mk_axis(L, a);
    IrExpr *idx[IR_MAX_AXES];
    ctx_index(L, idx);
    return lv_view(L, n, L->nctx, idx);
}

static bool push_axes(Lower *L, int count, const int *axes, Range where)
{
    if (L->nctx + count > IR_MAX_AXES) {
        unsupported(L, where, "maps nested more than %d axes deep are not supported", IR_MAX_AXES);
        return false;
    }
    for (int i = 0; i < count; i++)
        L->ctx[L->nctx + i] = axes[i];
    L->nctx += count;
    return true;
}

/* The result of a map body or an entry as a node over exactly ctx + rest. */
static LVal *result_view(Lower *L, LVal *body, int outer, Range where, const char *name)
{
    IrExpr *idx[IR_MAX_AXES];
    if (body->kind == LV_SPACE)
        body = as_view(L, body, where);
    if (L->failed)
        return NULL;
    const IrExpr *ex = body->kind == LV_EXPR ? body->expr : NULL;
    while (ex && ex->kind == X_VAR && L->ir->vars[ex->as.var].def)
        ex = L->ir->vars[ex->as.var].def;
    if (ex && ex->kind == X_READ && ir_is_identity_read(L->ir, ex) && ex->as.read.node->naxes == L->nctx &&
        ex->as.read.node->kind != N_INPUT) {
        /* the element of a node made here (a reduce's result): that node */
        IrNode *n = ex->as.read.node;
        bool same = true;
        for (int i = 0; i < L->nctx; i++)
            same &= ir_find(L->ir, n->axes[i]) == ir_find(L->ir, L->ctx[i]);
        if (same) {
            ctx_index(L, idx);
            return lv_view(L, n, outer, idx);
        }
    }
    if (body->kind == LV_EXPR) {
        IrNode *n = new_node(L, N_MAP, body->expr->type, where);
        n->naxes = L->nctx;
        memcpy(n->axes, L->ctx, sizeof(int) * (size_t)L->nctx);
        n->value = close_over(L, body->expr, 0);
        n->name = name;
        ctx_index(L, idx);
        return lv_view(L, n, outer, idx);
    }
    if (body->kind != LV_VIEW) {
        unsupported(L, where, "a map's function must return a scalar, a tuple of scalars or an array");
        return NULL;
    }
    /* The body's array is the node itself when its prefix is the context. */
    bool same = body->count == L->nctx && body->node->kind != N_INPUT;
    for (int i = 0; same && i < body->count; i++)
        same = is_axis_of(L->ir, body->idx[i], L->ctx[i]) && is_axis_of(L->ir, body->idx[i], body->node->axes[i]);
    if (same) {
        ctx_index(L, idx);
        return lv_view(L, body->node, outer, idx);
    }
    /* Otherwise copy it. */
    int rest = view_rank(body);
    if (L->nctx + rest > IR_MAX_AXES) {
        unsupported(L, where, "this array nests too deep");
        return NULL;
    }
    IrNode *n = new_node(L, N_MAP, body->node->elem, where);
    n->name = name;
    n->naxes = L->nctx + rest;
    memcpy(n->axes, L->ctx, sizeof(int) * (size_t)L->nctx);
    for (int i = 0; i < body->count; i++)
        idx[i] = body->idx[i];
    for (int d = 0; d < rest; d++) {
        int a = new_axis(L, view_extent(L, body, d));
        n->axes[L->nctx + d] = a;
        idx[body->count + d] = mk_axis(L, a);
    }
    n->value = close_over(L, read_node(L, body->node, body->count + rest, idx, where), 0);
    ctx_index(L, idx);
    return lv_view(L, n, outer, idx);
}

static LVal *lower_map(Lower *L, const Expr *e, Env *env)
{
    int n = e->as.call.count - 1;
    LVal *f = lower(L, e->as.call.args[0], env);
    LVal *arrays[8];
    for (int i = 0; i < n; i++) {
        arrays[i] = lower(L, e->as.call.args[1 + i], env);
        if (L->failed)
            return NULL;
    }
    int saved_nctx = L->nctx, saved_npar = L->npar;
    int new_axes[3], nnew;
    LVal *args[8];
    if (arrays[0]->kind == LV_SPACE) {
        nnew = arrays[0]->count;
        for (int d = 0; d < nnew; d++)
            new_axes[d] = new_axis(L, arrays[0]->idx[d]);
        for (int d = 0; d < nnew; d++)
            args[d] = lv_expr(L, mk_axis(L, new_axes[d]));
        n = nnew;
    } else {
        nnew = 1;
        int chosen = -1;
        for (int i = 0; i < n; i++) {
            arrays[i] = as_view(L, arrays[i], e->as.call.args[1 + i]->range);
            if (L->failed)
                return NULL;
            if (view_aligned(L, arrays[i])) {
                int a = arrays[i]->node->axes[arrays[i]->count];
                if (chosen < 0)
                    chosen = a;
                else
                    unify(L, chosen, a);
            }
        }
        if (chosen < 0)
            chosen = new_axis(L, view_extent(L, arrays[0], 0));
        new_axes[0] = chosen;
        for (int i = 0; i < n; i++) {
            LVal *v = arrays[i];
            IrExpr *idx[IR_MAX_AXES];
            for (int k = 0; k < v->count; k++)
                idx[k] = v->idx[k];
            idx[v->count] = mk_axis(L, chosen);
            if (view_rank(v) == 1)
                args[i] = lv_expr(L, read_node(L, v->node, v->count + 1, idx, e->as.call.args[1 + i]->range));
            else
                args[i] = lv_view(L, v->node, v->count + 1, idx);
        }
    }
    if (!push_axes(L, nnew, new_axes, e->range))
        return NULL;
    if (L->npar == 0) {
        L->npar = nnew;
        memcpy(L->par, new_axes, sizeof(int) * (size_t)nnew);
    }
    LVal *body = apply(L, f, args, n, e->range);
    LVal *r = L->failed ? NULL : result_view(L, body, saved_nctx, e->range, NULL);
    L->nctx = saved_nctx;
    L->npar = saved_npar;
    return r;
}

static LVal *lower_reduce_scan(Lower *L, const Expr *e, Env *env, Builtin b)
{
    const Decl *op = e->as.call.args[0]->type->function;
    LVal *xs = as_view(L, lower(L, e->as.call.args[1], env), e->as.call.args[1]->range);
    if (L->failed)
        return NULL;
    if (L->nctx + 1 > IR_MAX_AXES) {
        unsupported(L, e->range, "maps nested more than %d axes deep are not supported", IR_MAX_AXES);
        return NULL;
    }
    int axis;
    IrExpr *idx[IR_MAX_AXES];
    for (int k = 0; k < xs->count; k++)
        idx[k] = xs->idx[k];
    if (view_aligned(L, xs))
        axis = xs->node->axes[xs->count];
    else
        axis = new_axis(L, view_extent(L, xs, 0));
    idx[xs->count] = mk_axis(L, axis);
    IrExpr *elem = read_node(L, xs->node, xs->count + 1, idx, e->as.call.args[1]->range);
    IrNode *n = new_node(L, b == BUILTIN_REDUCE ? N_REDUCE : b == BUILTIN_SCAN ? N_SCAN : N_EXSCAN,
                         e->type->kind == T_ARRAY ? e->type->elem : e->type, e->range);
    n->op = op;
    n->red_axis = axis;
    n->naxes = L->nctx;
    memcpy(n->axes, L->ctx, sizeof(int) * (size_t)L->nctx);
    if (b != BUILTIN_REDUCE)
        n->axes[n->naxes++] = axis;
    if (L->npar == 0) {
        n->npar = 1;
        n->par[0] = axis;
    }
    n->value = close_over(L, elem, 0);
    if (ir_op_index(L->ir, op) < 0) {
        IrProgram *ir = L->ir;
        int cap = ir->nops;
        const Decl **grown = arena_alloc(L->arena, sizeof *grown * (size_t)(cap + 1));
        if (cap)
            memcpy(grown, ir->ops, sizeof *grown * (size_t)cap);
        grown[ir->nops++] = op;
        ir->ops = grown;
    }
    ctx_index(L, idx);
    if (b == BUILTIN_REDUCE)
        return lv_expr(L, read_node(L, n, L->nctx, idx, e->range));
    return lv_view(L, n, L->nctx, idx);
}

static LVal *lower_replicate(Lower *L, const Expr *e, Env *env)
{
    IrExpr *count = scalar(L, e->as.call.args[0], env);
    LVal *v = lower(L, e->as.call.args[1], env);
    if (L->failed)
        return NULL;
    if (v->kind == LV_SPACE)
        v = as_view(L, v, e->range);
    int rest = v->kind == LV_VIEW ? view_rank(v) : 0;
    if (L->nctx + 1 + rest > IR_MAX_AXES) {
        unsupported(L, e->range, "this array nests too deep");
        return NULL;
    }
    IrNode *n = new_node(L, N_MAP, e->type->elem, e->range);
    n->naxes = L->nctx;
    memcpy(n->axes, L->ctx, sizeof(int) * (size_t)L->nctx);
    n->axes[n->naxes++] = new_axis(L, count);
    if (v->kind == LV_EXPR) {
        n->value = close_over(L, v->expr, 0);
    } else {
        IrExpr *idx[IR_MAX_AXES];
        for (int k = 0; k < v->count; k++)
            idx[k] = v->idx[k];
        for (int d = 0; d < rest; d++) {
            int a = new_axis(L, view_extent(L, v, d));
            n->axes[n->naxes++] = a;
            idx[v->count + d] = mk_axis(L, a);
        }
        n->value = close_over(L, read_node(L, v->node, v->count + rest, idx, e->range), 0);
    }
    IrExpr *idx[IR_MAX_AXES];
    ctx_index(L, idx);
    return lv_view(L, n, L->nctx, idx);
}

static LVal *lower_call(Lower *L, const Expr *e, Env *env)
{
    Builtin b = e->as.call.builtin;
    int n = e->as.call.count;
    Expr *const *args = e->as.call.args;
    switch (b) {
    case BUILTIN_MAP:
        return lower_map(L, e, env);
    case BUILTIN_REDUCE: case BUILTIN_SCAN: case BUILTIN_EXSCAN:
        return lower_reduce_scan(L, e, env, b);
    case BUILTIN_REPLICATE:
        return lower_replicate(L, e, env);
    case BUILTIN_IOTA: {
        LVal *v = lv_new(L, LV_SPACE);
        v->count = n;
        for (int i = 0; i < n; i++)
            v->idx[i] = scalar(L, args[i], env);
        return v;
    }
    case BUILTIN_LEN: {
        LVal *v = lower(L, args[0], env);
        if (L->failed)
            return NULL;
        if (v->kind == LV_SPACE)
            return lv_expr(L, v->idx[0]);
        return lv_expr(L, view_extent(L, v, 0));
    }
    case BUILTIN_SAMPLE: case BUILTIN_LOOKUP: {
        LVal *v = as_view(L, lower(L, args[0], env), args[0]->range);
        IrExpr *at = scalar(L, args[1], env);
        if (L->failed)
            return NULL;
        IrExpr *r = mk(L, b == BUILTIN_SAMPLE ? X_SAMPLE : X_LOOKUP, e->type, e->range);
        r->as.read.node = v->node;
        r->as.read.count = v->count;
        for (int i = 0; i < v->count; i++)
            r->as.read.idx[i] = v->idx[i];
        r->as.read.arg = at;
        return lv_expr(L, r);
    }
    case BUILTIN_NONE: {
        const Expr *callee = e->as.call.callee;
        LVal *f;
        if (callee->kind == E_NAME && callee->as.name.decl && callee->as.name.decl->kind != DECL_CONST) {
            f = lv_new(L, LV_FUNC);
            f->fn = callee->as.name.decl;
        } else {
            f = lower(L, callee, env);
        }
        LVal *vals[64];
        for (int i = 0; i < n && i < 64; i++)
            vals[i] = lower(L, args[i], env);
        if (L->failed)
            return NULL;
        return apply(L, f, vals, n, e->range);
    }
    case BUILTIN_CONVERT: {
        Type *to = e->as.call.convert_to;
        if (to->kind == T_RECORD) {
            LVal *t = lv_new(L, LV_TUPLE);
            t->count = n;
            t->items = arena_alloc(L->arena, sizeof(LVal *) * (size_t)n);
            bool all_scalar = true;
            for (int i = 0; i < n; i++) {
                t->items[i] = lower(L, args[i], env);
                if (L->failed)
                    return NULL;
                all_scalar &= t->items[i]->kind == LV_EXPR;
            }
            if (!all_scalar)
                return t;
            IrExpr *m = mk(L, X_MAKE, to, e->range);
            m->as.make.count = n;
            m->as.make.items = arena_alloc(L->arena, sizeof(IrExpr *) * (size_t)n);
            for (int i = 0; i < n; i++)
                m->as.make.items[i] = t->items[i]->expr;
            return lv_expr(L, m);
        }
        if (to->kind == T_VEC && n > 1) {
            IrExpr *m = mk(L, X_MAKE, to, e->range);
            m->as.make.count = n;
            m->as.make.items = arena_alloc(L->arena, sizeof(IrExpr *) * (size_t)n);
            for (int i = 0; i < n; i++) {
                IrExpr *c = mk(L, X_CONVERT, type_scalar(to->base), args[i]->range);
                c->as.math.count = 1;
                c->as.math.args[0] = scalar(L, args[i], env);
                m->as.make.items[i] = c;
            }
            return lv_expr(L, m);
        }
        IrExpr *c = mk(L, X_CONVERT, to, e->range);
        c->as.math.count = 1;
        c->as.math.args[0] = scalar(L, args[0], env);
        return lv_expr(L, c);
    }
    default: {
        IrExpr *m = mk(L, X_MATH, e->type, e->range);
        m->as.math.fn = b;
        m->as.math.count = n;
        for (int i = 0; i < n && i < 3; i++)
            m->as.math.args[i] = scalar(L, args[i], env);
        return lv_expr(L, m);
    }
    }
}

/* Applies a function value: a declared function, a lambda with the
 * environment it captured, or an operator used as a function. */
static LVal *apply(Lower *L, LVal *f, LVal **args, int n, Range where)
{
    if (L->failed)
        return NULL;
    if (!f || f->kind != LV_FUNC) {
        unsupported(L, where, "this is not a function");
        return NULL;
    }
    if (f->fn) {
        const Decl *d = f->fn;
        if (d->kind == DECL_TYPE) {
            LVal *t = lv_new(L, LV_TUPLE);
            t->count = n;
            t->items = args;
            return t;
        }
        Env *env = NULL;
        for (int i = 0; i < n && i < d->param_count; i++) {
            LVal *a = args[i];
            if (a->kind == LV_EXPR)
                a = lv_expr(L, share(L, a->expr, d->params[i].name));
            env = bind(L, env, d->params[i].binding, a);
        }
        for (int i = 0; i < d->size_binding_count; i++) {
            Binding *sb = d->size_bindings[i];
            LVal *a = args[sb->size_param];
            IrExpr *ext = a->kind == LV_SPACE ? a->idx[sb->size_dim] : view_extent(L, a, sb->size_dim);
            env = bind(L, env, sb, lv_expr(L, ext));
        }
        return lower(L, d->body, env);
    }
    const Expr *lam = f->lambda;
    Env *env = f->env;
    for (int i = 0; i < n && i < lam->as.lambda.count; i++) {
        LVal *a = args[i];
        if (a->kind == LV_EXPR)
            a = lv_expr(L, share(L, a->expr, lam->as.lambda.params[i].name));
        env = bind(L, env, lam->as.lambda.params[i].binding, a);
    }
    return lower(L, lam->as.lambda.body, env);
}

/* A loop whose state holds no array is an expression: a sequential loop in
 * the code of whatever element needs it. */
static LVal *lower_scalar_loop(Lower *L, const Expr *e, Env *env, LVal *init, IrExpr *count)
{
    Type *st = e->as.loop.init->type;
    int state = new_var(L, "state", st, NULL);
    int index = new_var(L, e->as.loop.index_name, TYPE_I32, NULL);
    int first_var = L->ir->nvars;
    int nodes_before = L->ir->nnodes;
    Env *inner = bind_pattern(L, env, e->as.loop.state, lv_expr(L, mk_var(L, state)), st);
    inner = bind(L, inner, e->as.loop.index, lv_expr(L, mk_var(L, index)));
    L->scalar_loops++;
    IrExpr *body = scalar(L, e->as.loop.body, inner);
    L->scalar_loops--;
    if (L->failed)
        return NULL;
    if (L->ir->nnodes != nodes_before) {
        unsupported(L, e->range, "array operations inside a loop over scalar state are not supported by the "
                                 "compiled backends yet");
        return NULL;
    }
    IrExpr *loop = mk(L, X_LOOP, st, e->range);
    loop->as.loop.state = state;
    loop->as.loop.index = index;
    loop->as.loop.init = init->expr;
    loop->as.loop.count = count;
    loop->as.loop.body = close_over(L, body, first_var);
    return lv_expr(L, loop);
}

/* Replaces reads of a loop's state node at the identity with the state
 * variable, and the host loop index with the index variable; reports
 * whether any other read of the state remains. */
static IrExpr *interchange_rewrite(Lower *L, IrExpr *e, IrNode *state, int state_var, int index_host,
                                   int index_var, bool *ok)
{
    if (!e)
        return NULL;
    IrExpr *c = arena_alloc(L->arena, sizeof *c);
    *c = *e;
#define RW(x) interchange_rewrite(L, (x), state, state_var, index_host, index_var, ok)
    switch (e->kind) {
    case X_HOST:
        if (e->as.host == index_host)
            return mk_var(L, index_var);
        break;
    case X_LET: c->as.let.value = RW(e->as.let.value); c->as.let.body = RW(e->as.let.body); break;
    case X_UNARY: case X_BINARY: c->as.op.a = RW(e->as.op.a); c->as.op.b = RW(e->as.op.b); break;
    case X_IF:
        c->as.if_.cond = RW(e->as.if_.cond);
        c->as.if_.then_ = RW(e->as.if_.then_);
        c->as.if_.else_ = RW(e->as.if_.else_);
        break;
    case X_MATH: case X_CONVERT:
        for (int i = 0; i < e->as.math.count; i++)
            c->as.math.args[i] = RW(e->as.math.args[i]);
        break;
    case X_MAKE:
        c->as.make.items = arena_alloc(L->arena, sizeof(IrExpr *) * (size_t)e->as.make.count);
        for (int i = 0; i < e->as.make.count; i++)
            c->as.make.items[i] = RW(e->as.make.items[i]);
        break;
    case X_GET: c->as.get.base = RW(e->as.get.base); break;
    case X_READ: case X_SAMPLE: case X_LOOKUP:
        if (e->as.read.node == state) {
            if (e->kind == X_READ && ir_is_identity_read(L->ir, e))
                return mk_var(L, state_var);
            *ok = false;
        }
        for (int i = 0; i < e->as.read.count; i++)
            c->as.read.idx[i] = RW(e->as.read.idx[i]);
        c->as.read.arg = RW(e->as.read.arg);
        break;
    case X_LOOP:
        c->as.loop.init = RW(e->as.loop.init);
        c->as.loop.count = RW(e->as.loop.count);
        c->as.loop.body = RW(e->as.loop.body);
        break;
    case X_OPCALL: c->as.opcall.a = RW(e->as.opcall.a); c->as.opcall.b = RW(e->as.opcall.b); break;
    default: break;
    }
#undef RW
    return c;
}

static bool extents_equal(const IrExpr *a, const IrExpr *b)
{
    if (a == b)
        return true;
    if (a->kind != b->kind)
        return false;
    if (a->kind == X_HOST)
        return a->as.host == b->as.host;
    if (a->kind == X_CONST)
        return a->as.c.i == b->as.c.i;
    return false;
}

static LVal *make_state_node(Lower *L, const LVal *init, Range where)
{
    IrNode *s = new_node(L, N_INPUT, init->node->elem, where);
    s->name = "state";
    int rest = view_rank(init);
    s->naxes = rest;
    for (int d = 0; d < rest; d++)
        s->axes[d] = new_axis(L, view_extent(L, init, d));
    return lv_view(L, s, 0, NULL);
}

/* A value as a node of its own (materialisable) over exactly its axes. */
static IrNode *as_node(Lower *L, LVal *v, Range where)
{
    v = as_view(L, v, where);
    if (L->failed)
        return NULL;
    if (v->kind != LV_VIEW) {
        unsupported(L, where, "loop state must be arrays or scalars, not both");
        return NULL;
    }
    LVal *r = result_view(L, v, 0, where, NULL);
    return r ? r->node : NULL;
}

static LVal *lower_loop(Lower *L, const Expr *e, Env *env)
{
    LVal *init = lower(L, e->as.loop.init, env);
    IrExpr *count = scalar(L, e->as.loop.count, env);
    if (L->failed)
        return NULL;
    if (init->kind == LV_EXPR)
        return lower_scalar_loop(L, e, env, init, count);
    if (L->nctx != 0 || L->scalar_loops) {
        unsupported(L, e->range, "a loop with array state inside a map is not supported by the compiled "
                                 "backends yet");
        return NULL;
    }
    /* Array state: a host loop over kernels, unless every element evolves
     * on its own, when the loop moves inside a map (loop-map interchange). */
    int nstate = init->kind == LV_TUPLE ? init->count : 1;
    LVal **inits = init->kind == LV_TUPLE ? init->items : &init;
    IrLoop *loop = arena_alloc(L->arena, sizeof *loop);
    loop->id = L->ir->nloops;
    loop->parent = L->loop;
    loop->count = count;
    loop->range = e->range;
    loop->nstate = nstate;
    loop->state = arena_alloc(L->arena, sizeof(IrNode *) * (size_t)nstate);
    loop->init = arena_alloc(L->arena, sizeof(IrNode *) * (size_t)nstate);
    loop->result = arena_alloc(L->arena, sizeof(IrNode *) * (size_t)nstate);
    for (int i = 0; i < nstate; i++) {
        if (inits[i]->kind == LV_VIEW && inits[i]->count == 0)
            loop->init[i] = inits[i]->node; /* an array as it is, an input included */
        else
            loop->init[i] = as_node(L, inits[i], e->as.loop.init->range);
        if (L->failed)
            return NULL;
        if (loop->init[i]->naxes == 0) {
            unsupported(L, e->range, "loop state mixing arrays and scalars is not supported by the compiled "
                                     "backends yet");
            return NULL;
        }
    }
    IrProgram *ir = L->ir;
    GROW(ir->loops, ir->nloops, ir->loops_cap);
    ir->loops[ir->nloops++] = loop;
    int saved_loop = L->loop;
    L->loop = loop->id;
    loop->index_host = new_host(L, HOST_LOOP, e->as.loop.index_name, TYPE_I32, -1, -1);
    LVal *state;
    if (nstate == 1) {
        state = make_state_node(L, lv_view(L, loop->init[0], 0, NULL), e->range);
        loop->state[0] = state->node;
    } else {
        state = lv_new(L, LV_TUPLE);
        state->count = nstate;
        state->items = arena_alloc(L->arena, sizeof(LVal *) * (size_t)nstate);
        for (int i = 0; i < nstate; i++) {
            state->items[i] = make_state_node(L, lv_view(L, loop->init[i], 0, NULL), e->range);
            loop->state[i] = state->items[i]->node;
        }
    }
    int body_first = ir->nnodes;
    Env *inner = bind_pattern(L, env, e->as.loop.state, state, e->as.loop.init->type);
    inner = bind(L, inner, e->as.loop.index, lv_expr(L, mk_host(L, loop->index_host)));
    LVal *body = lower(L, e->as.loop.body, inner);
    if (L->failed)
        return NULL;
    LVal **results = nstate == 1 ? &body : body->items;
    if (nstate > 1 && body->kind != LV_TUPLE) {
        unsupported(L, e->range, "the loop body must return a tuple of arrays");
        return NULL;
    }
    /* Interchange: one array of state, the body one map node over the
     * state's shape that reads the state only at its own element. */
    IrNode *r = nstate == 1 && body->kind == LV_VIEW && body->count == 0 ? body->node : NULL;
    bool swap = r && r->kind == N_MAP && ir->nnodes == body_first + 1 && r->naxes == loop->state[0]->naxes;
    for (int d = 0; swap && d < r->naxes; d++)
        swap = extents_equal(ir->axes[ir_find(ir, r->axes[d])].extent,
                             ir->axes[ir_find(ir, loop->state[0]->axes[d])].extent);
    if (!swap) {
        loop->host_reason = nstate > 1 ? "its state is a tuple of arrays"
                            : !r || r->kind != N_MAP ? "its body does not end in one map over the state"
                            : ir->nnodes != body_first + 1 ? "its body makes more than one array per iteration"
                                                            : "its body's map is not over the state's shape";
        loop->reason_at = e->as.loop.body->range;
    }
    if (swap) {
        IrNode *s = loop->state[0];
        for (int d = 0; d < r->naxes; d++)
            unify(L, r->axes[d], s->axes[d]);
        int state_var = new_var(L, "state", r->elem, NULL);
        int index_var = new_var(L, e->as.loop.index_name, TYPE_I32, NULL);
        bool ok = true;
        IrExpr *step = interchange_rewrite(L, r->value, s, state_var, loop->index_host, index_var, &ok);
        if (ok) {
            for (int d = 0; d < r->naxes; d++)
                unify(L, r->axes[d], loop->init[0]->axes[d]);
            IrExpr *idx[IR_MAX_AXES];
            for (int d = 0; d < r->naxes; d++)
                idx[d] = mk_axis(L, r->axes[d]);
            IrExpr *x = mk(L, X_LOOP, r->elem, e->range);
            x->as.loop.state = state_var;
            x->as.loop.index = index_var;
            x->as.loop.init = read_node(L, loop->init[0], r->naxes, idx, e->range);
            x->as.loop.count = count;
            x->as.loop.body = step;
            r->kind = N_DEAD;
            s->kind = N_DEAD;
            L->loop = saved_loop;
            ir->nloops--;
            IrNode *m = new_node(L, N_MAP, r->elem, e->range);
            m->naxes = r->naxes;
            memcpy(m->axes, r->axes, sizeof m->axes);
            m->value = x;
            m->name = "loop";
            return lv_view(L, m, 0, NULL);
        }
        loop->host_reason = "its body reads elements of the state other than the one it computes";
        loop->reason_at = e->as.loop.body->range;
    }
    for (int i = 0; i < nstate; i++) {
        loop->result[i] = as_node(L, results[i], e->range);
        if (L->failed)
            return NULL;
        if (loop->result[i]->kind == N_INPUT || loop->result[i]->loop != loop->id) {
            /* the body returned a state or outer array unchanged: copy it */
            IrNode *src = loop->result[i];
            IrNode *c = new_node(L, N_MAP, src->elem, e->range);
            c->naxes = src->naxes;
            IrExpr *idx[IR_MAX_AXES];
            for (int d = 0; d < src->naxes; d++) {
                c->axes[d] = new_axis(L, ir->axes[src->axes[d]].extent);
                idx[d] = mk_axis(L, c->axes[d]);
            }
            c->value = read_node(L, src, src->naxes, idx, e->range);
            loop->result[i] = c;
        }
    }
    L->loop = saved_loop;
    /* After the loop, its value is the state: read from the loop's result
     * buffers, which the runtime leaves holding the final state. */
    if (nstate == 1)
        return lv_view(L, loop->result[0], 0, NULL);
    LVal *t = lv_new(L, LV_TUPLE);
    t->count = nstate;
    t->items = arena_alloc(L->arena, sizeof(LVal *) * (size_t)nstate);
    for (int i = 0; i < nstate; i++)
        t->items[i] = lv_view(L, loop->result[i], 0, NULL);
    return t;
}

static LVal *lower_block(Lower *L, const Expr *e, Env *env)
{
    for (int i = 0; i < e->as.block.count; i++) {
        LVal *v = lower(L, e->as.block.values[i], env);
        if (L->failed)
            return NULL;
        const Pattern *p = e->as.block.patterns[i];
        if (v->kind == LV_VIEW && p && p->kind == PAT_NAME && !v->node->name)
            v->node->name = p->name;
        env = bind_pattern(L, env, p, v, e->as.block.values[i]->type);
    }
    return lower(L, e->as.block.result, env);
}

/* Leaves of a nested array literal in row-major order. */
static bool literal_leaves(Lower *L, const Expr *e, Env *env, int depth, int rank, int64_t *shape, IrExpr ***out,
                           int *count, int *cap)
{
    if (depth == rank) {
        if (*count == *cap) {
            *cap = *cap ? 2 * *cap : 16;
            IrExpr **g = arena_alloc(L->arena, sizeof(IrExpr *) * (size_t)*cap);
            if (*count)
                memcpy(g, *out, sizeof(IrExpr *) * (size_t)*count);
            *out = g;
        }
        (*out)[(*count)++] = scalar(L, e, env);
        return !L->failed;
    }
    if (e->kind != E_ARRAY_LIT) {
        unsupported(L, e->range, "an array literal's rows must be array literals here");
        return false;
    }
    if (shape[depth] < 0)
        shape[depth] = e->as.list.count;
    for (int i = 0; i < e->as.list.count; i++)
        if (!literal_leaves(L, e->as.list.items[i], env, depth + 1, rank, shape, out, count, cap))
            return false;
    return true;
}

static LVal *lower_array_literal(Lower *L, const Expr *e, Env *env)
{
    int rank = e->type->rank;
    if (e->type->kind != T_ARRAY || L->nctx + rank > IR_MAX_AXES) {
        unsupported(L, e->range, "this array literal nests too deep");
        return NULL;
    }
    int64_t shape[3] = {-1, -1, -1};
    IrExpr **items = NULL;
    int n = 0, cap = 0;
    if (!literal_leaves(L, e, env, 0, rank, shape, &items, &n, &cap))
        return NULL;
    IrNode *node = new_node(L, N_MAP, e->type->elem, e->range);
    node->naxes = L->nctx + rank;
    memcpy(node->axes, L->ctx, sizeof(int) * (size_t)L->nctx);
    IrExpr *lin = NULL;
    for (int d = 0; d < rank; d++) {
        int a = new_axis(L, mk_int(L, shape[d] < 0 ? 0 : shape[d], TYPE_I32));
        node->axes[L->nctx + d] = a;
        if (!lin) {
            lin = mk_axis(L, a);
        } else {
            IrExpr *mul = mk(L, X_BINARY, TYPE_I32, e->range);
            mul->as.op.op = TOK_STAR;
            mul->as.op.a = lin;
            mul->as.op.b = mk_int(L, shape[d], TYPE_I32);
            IrExpr *add = mk(L, X_BINARY, TYPE_I32, e->range);
            add->as.op.op = TOK_PLUS;
            add->as.op.a = mul;
            add->as.op.b = mk_axis(L, a);
            lin = add;
        }
    }
    /* element i: a chain of selects on the flat index */
    IrExpr *v = n ? items[n - 1] : mk_int(L, 0, e->type->elem);
    IrExpr *flat = n > 1 ? share(L, lin, "i") : lin;
    for (int i = n - 2; i >= 0; i--) {
        IrExpr *cond = mk(L, X_BINARY, TYPE_BOOL, e->range);
        cond->as.op.op = TOK_EQ;
        cond->as.op.a = flat;
        cond->as.op.b = mk_int(L, i, TYPE_I32);
        IrExpr *sel = mk(L, X_IF, e->type->elem, e->range);
        sel->as.if_.cond = cond;
        sel->as.if_.then_ = items[i];
        sel->as.if_.else_ = v;
        v = sel;
    }
    node->value = close_over(L, v, 0);
    IrExpr *idx[IR_MAX_AXES];
    ctx_index(L, idx);
    return lv_view(L, node, L->nctx, idx);
}

static LVal *lower(Lower *L, const Expr *e, Env *env)
{
    if (L->failed)
        return NULL;
    L->where = e->range;
    switch (e->kind) {
    case E_INT: case E_BOOL: {
        IrExpr *c = mk(L, X_CONST, e->type, e->range);
        if (e->kind == E_BOOL) {
            c->as.c.i = e->as.bool_lit;
        } else if (type_is_float(e->type)) {
            c->as.c.f = (double)e->as.int_lit.value;
            if (e->type->kind == T_F32)
                c->as.c.f = (double)(float)c->as.c.f;
        } else {
            c->as.c.i = (int64_t)e->as.int_lit.value;
        }
        return lv_expr(L, c);
    }
    case E_FLOAT: {
        IrExpr *c = mk(L, X_CONST, e->type, e->range);
        c->as.c.f = e->type->kind == T_F32 ? (double)(float)e->as.float_lit.value : e->as.float_lit.value;
        return lv_expr(L, c);
    }
    case E_NAME: {
        if (e->as.name.binding) {
            LVal *v = lookup(env, e->as.name.binding);
            if (!v) {
                unsupported(L, e->range, "'%s' has no value here", e->as.name.name);
                return NULL;
            }
            return v;
        }
        const Decl *d = e->as.name.decl;
        if (d && d->kind == DECL_CONST)
            return lower(L, d->body, NULL);
        LVal *f = lv_new(L, LV_FUNC);
        f->fn = d;
        if (!d)
            unsupported(L, e->range, "built-in '%s' cannot be used as a value", e->as.name.name);
        return f;
    }
    case E_UNARY: {
        IrExpr *x = mk(L, X_UNARY, e->type, e->range);
        x->as.op.op = e->as.unary.op;
        x->as.op.a = scalar(L, e->as.unary.operand, env);
        return lv_expr(L, x);
    }
    case E_BINARY: {
        IrExpr *x = mk(L, X_BINARY, e->type, e->range);
        x->as.op.op = e->as.binary.op;
        x->as.op.a = scalar(L, e->as.binary.left, env);
        x->as.op.b = scalar(L, e->as.binary.right, env);
        return lv_expr(L, x);
    }
    case E_CALL:
        return lower_call(L, e, env);
    case E_INDEX: {
        LVal *base = as_view(L, lower(L, e->as.index.base, env), e->as.index.base->range);
        IrExpr *i = scalar(L, e->as.index.index, env);
        if (L->failed)
            return NULL;
        if (base->kind != LV_VIEW) {
            unsupported(L, e->range, "only arrays can be indexed here");
            return NULL;
        }
        IrExpr *idx[IR_MAX_AXES];
        for (int k = 0; k < base->count; k++)
            idx[k] = base->idx[k];
        idx[base->count] = i;
        if (view_rank(base) == 1)
            return lv_expr(L, read_node(L, base->node, base->count + 1, idx, e->as.index.index->range));
        return lv_view(L, base->node, base->count + 1, idx);
    }
    case E_FIELD: {
        LVal *base = lower(L, e->as.field.base, env);
        if (L->failed)
            return NULL;
        return field_of(L, base, e->as.field.position, e->type);
    }
    case E_TUPLE: {
        int n = e->as.list.count;
        LVal *t = lv_new(L, LV_TUPLE);
        t->count = n;
        t->items = arena_alloc(L->arena, sizeof(LVal *) * (size_t)n);
        bool all_scalar = true;
        for (int i = 0; i < n; i++) {
            t->items[i] = lower(L, e->as.list.items[i], env);
            if (L->failed)
                return NULL;
            all_scalar &= t->items[i]->kind == LV_EXPR;
        }
        if (!all_scalar)
            return t;
        IrExpr *m = mk(L, X_MAKE, e->type, e->range);
        m->as.make.count = n;
        m->as.make.items = arena_alloc(L->arena, sizeof(IrExpr *) * (size_t)n);
        for (int i = 0; i < n; i++)
            m->as.make.items[i] = t->items[i]->expr;
        return lv_expr(L, m);
    }
    case E_ARRAY_LIT:
        return lower_array_literal(L, e, env);
    case E_IF: {
        IrExpr *cond = scalar(L, e->as.if_.cond, env);
        int first = L->ir->nvars;
        int nodes = L->ir->nnodes;
        LVal *a = lower(L, e->as.if_.then_branch, env);
        LVal *b = L->failed ? NULL : lower(L, e->as.if_.else_branch, env);
        if (L->failed)
            return NULL;
        if (a->kind != LV_EXPR || b->kind != LV_EXPR || L->ir->nnodes != nodes) {
            unsupported(L, e->range, "an if whose branches hold arrays or array operations is not supported by "
                                     "the compiled backends yet");
            return NULL;
        }
        IrExpr *x = mk(L, X_IF, e->type, e->range);
        x->as.if_.cond = cond;
        x->as.if_.then_ = close_over(L, a->expr, first);
        x->as.if_.else_ = close_over(L, b->expr, first);
        return lv_expr(L, x);
    }
    case E_LAMBDA: {
        LVal *f = lv_new(L, LV_FUNC);
        f->lambda = e;
        f->env = env;
        return f;
    }
    case E_BLOCK:
        return lower_block(L, e, env);
    case E_LOOP:
        return lower_loop(L, e, env);
    default:
        unsupported(L, e->range, "this expression is not supported by the compiled backends");
        return NULL;
    }
}

static IrExpr *constant(Lower *L, const Expr *e)
{
    LVal *v = lower(L, e, NULL);
    return L->failed || v->kind != LV_EXPR ? mk_int(L, 0, TYPE_I32) : v->expr;
}

static double const_value(const IrExpr *e)
{
    if (e->kind == X_CONST)
        return type_is_float(e->type) ? e->as.c.f : (double)e->as.c.i;
    if (e->kind == X_UNARY && e->as.op.op == TOK_MINUS)
        return -const_value(e->as.op.a);
    return 0;
}

/* Whether x is y with the variables a and b exchanged, taking the operands
 * of commutative arithmetic in either order.  Conservative: reads, samples,
 * loops and operator calls never match. */
static bool swapped_equal(const IrExpr *x, const IrExpr *y, int a, int b)
{
    if (x->kind != y->kind || !type_equal(x->type, y->type))
        return false;
    switch (x->kind) {
    case X_CONST: return x->as.c.i == y->as.c.i && memcmp(&x->as.c.f, &y->as.c.f, sizeof(double)) == 0;
    case X_HOST: return x->as.host == y->as.host;
    case X_AXIS: return x->as.axis == y->as.axis;
    case X_VAR: {
        int v = y->as.var == a ? b : y->as.var == b ? a : y->as.var;
        return x->as.var == v;
    }
    case X_LET:
        return x->as.let.var == y->as.let.var && swapped_equal(x->as.let.value, y->as.let.value, a, b) &&
               swapped_equal(x->as.let.body, y->as.let.body, a, b);
    case X_UNARY: return x->as.op.op == y->as.op.op && swapped_equal(x->as.op.a, y->as.op.a, a, b);
    case X_BINARY: {
        if (x->as.op.op != y->as.op.op)
            return false;
        if (swapped_equal(x->as.op.a, y->as.op.a, a, b) && swapped_equal(x->as.op.b, y->as.op.b, a, b))
            return true;
        TokenKind t = x->as.op.op;
        const Type *ty = x->as.op.a->type;
        TypeKind k = ty->kind == T_VEC ? ty->base : ty->kind;
        bool integer = k == T_I32 || k == T_I64 || k == T_U8 || k == T_U16;
        bool commutes = t == TOK_PLUS || t == TOK_STAR || (integer && (t == TOK_AMP || t == TOK_PIPE || t == TOK_CARET));
        return commutes && swapped_equal(x->as.op.a, y->as.op.b, a, b) && swapped_equal(x->as.op.b, y->as.op.a, a, b);
    }
    case X_IF:
        return swapped_equal(x->as.if_.cond, y->as.if_.cond, a, b) &&
               swapped_equal(x->as.if_.then_, y->as.if_.then_, a, b) &&
               swapped_equal(x->as.if_.else_, y->as.if_.else_, a, b);
    case X_MATH: case X_CONVERT:
        if (x->as.math.fn != y->as.math.fn || x->as.math.count != y->as.math.count)
            return false;
        for (int i = 0; i < x->as.math.count; i++)
            if (!swapped_equal(x->as.math.args[i], y->as.math.args[i], a, b))
                return false;
        return true;
    case X_MAKE:
        if (x->as.make.count != y->as.make.count)
            return false;
        for (int i = 0; i < x->as.make.count; i++)
            if (!swapped_equal(x->as.make.items[i], y->as.make.items[i], a, b))
                return false;
        return true;
    case X_GET: return x->as.get.index == y->as.get.index && swapped_equal(x->as.get.base, y->as.get.base, a, b);
    default: return false;
    }
}

/* Operators become functions of two variables; the absorbing pattern
 * becomes per-component values compared within the tolerance. */
static void lower_ops(Lower *L)
{
    IrProgram *ir = L->ir;
    ir->opinfo = arena_alloc(L->arena, sizeof(IrOp) * (size_t)(ir->nops ? ir->nops : 1));
    for (int i = 0; i < ir->nops; i++) {
        const Decl *d = ir->ops[i];
        IrOp *op = &ir->opinfo[i];
        op->decl = d;
        op->a = new_var(L, d->params[0].name, d->param_types[0], NULL);
        op->b = new_var(L, d->params[1].name, d->param_types[1], NULL);
        int first = ir->nvars;
        Env *env = bind(L, NULL, d->params[0].binding, lv_expr(L, mk_var(L, op->a)));
        env = bind(L, env, d->params[1].binding, lv_expr(L, mk_var(L, op->b)));
        op->body = close_over(L, scalar(L, d->body, env), first);
        op->neutral = close_over(L, constant(L, d->neutral), 0);
        op->commutative = swapped_equal(op->body, op->body, op->a, op->b);
        const Expr *ab = d->absorbing;
        if (ab) {
            op->tolerance = d->tolerance ? const_value(constant(L, d->tolerance)) : 0.0;
            if (ab->kind == E_TUPLE) {
                for (int k = 0; k < ab->as.list.count && op->nabsorb < 4; k++) {
                    if (ab->as.list.items[k]->kind == E_WILDCARD)
                        continue;
                    op->absorb_index[op->nabsorb] = k;
                    op->absorb_value[op->nabsorb++] = constant(L, ab->as.list.items[k]);
                }
            } else if (ab->kind != E_WILDCARD) {
                op->absorb_index[0] = -1;
                op->absorb_value[0] = constant(L, ab);
                op->nabsorb = 1;
            }
        }
        if (L->failed)
            return;
    }
}

static void add_output(Lower *L, LVal *v, Range where)
{
    IrProgram *ir = L->ir;
    if (v->kind == LV_TUPLE) {
        for (int i = 0; i < v->count; i++)
            add_output(L, v->items[i], where);
        return;
    }
    IrNode *n;
    if (v->kind == LV_EXPR && v->expr->kind == X_MAKE && v->expr->type->kind == T_TUPLE) {
        /* a tuple of scalars: each its own output, so that each reduction
         * can be the output of the kernel that computes it */
        for (int i = 0; i < v->expr->as.make.count; i++)
            add_output(L, lv_expr(L, v->expr->as.make.items[i]), where);
        return;
    }
    if (v->kind == LV_EXPR) {
        LVal *r = result_view(L, v, 0, where, "result");
        n = r ? r->node : NULL;
    } else {
        n = as_node(L, v, where);
    }
    if (!n)
        return;
    /* An output named twice, or an input returned as is, gets its own copy. */
    bool twice = false;
    for (int i = 0; i < ir->noutputs; i++)
        twice |= ir->outputs[i] == n;
    if (twice || n->kind == N_INPUT) {
        IrNode *c = new_node(L, N_MAP, n->elem, where);
        c->naxes = n->naxes;
        IrExpr *idx[IR_MAX_AXES];
        for (int d = 0; d < n->naxes; d++) {
            c->axes[d] = new_axis(L, ir->axes[n->axes[d]].extent);
            idx[d] = mk_axis(L, c->axes[d]);
        }
        c->value = read_node(L, n, n->naxes, idx, where);
        c->name = "result";
        n = c;
    }
    IrNode **grown = arena_alloc(L->arena, sizeof(IrNode *) * (size_t)(ir->noutputs + 1));
    if (ir->noutputs)
        memcpy(grown, ir->outputs, sizeof(IrNode *) * (size_t)ir->noutputs);
    grown[ir->noutputs++] = n;
    ir->outputs = grown;
}

IrProgram *ir_lower(Arena *arena, const Program *program, const Decl *entry, const CompileOptions *options,
                    Diag *diag)
{
    IrProgram *ir = arena_alloc(arena, sizeof *ir);
    ir->options = *options;
    ir->source = diag->source;
    ir->arena = arena;
    ir->ast = program;
    ir->entry = entry;
    Lower lower_state = {.ir = ir, .arena = arena, .diag = diag, .loop = -1};
    Lower *L = &lower_state;
    int np = entry->param_count;
    ir->inputs = arena_alloc(arena, sizeof(IrNode *) * (size_t)(np ? np : 1));
    ir->param_host = arena_alloc(arena, sizeof(int) * (size_t)(np ? np : 1));
    Env *env = NULL;
    for (int i = 0; i < np; i++) {
        Type *t = entry->param_types[i];
        const Param *p = &entry->params[i];
        ir->param_host[i] = -1;
        if (t->kind == T_ARRAY) {
            IrNode *n = new_node(L, N_INPUT, t->elem, p->range);
            n->param = i;
            n->name = p->name;
            n->naxes = t->rank;
            for (int d = 0; d < t->rank; d++) {
                const Size *sz = &t->dims[d];
                const char *dim_name = sz->kind == SIZE_VAR ? sz->var->name
                                                            : arena_strndup(arena, p->name, strlen(p->name));
                if (sz->kind != SIZE_VAR) {
                    char text[200];
                    snprintf(text, sizeof text, "len(%s, %d)", p->name, d);
                    dim_name = arena_strndup(arena, text, strlen(text));
                }
                int h = new_host(L, HOST_DIM, dim_name, TYPE_I32, i, d);
                n->axes[d] = new_axis(L, mk_host(L, h));
            }
            ir->inputs[i] = n;
            env = bind(L, env, p->binding, lv_view(L, n, 0, NULL));
        } else if (t->kind == T_VEC || type_is_numeric(t) || t->kind == T_BOOL || t->kind == T_F16) {
            int h = new_host(L, HOST_PARAM, p->name, t, i, -1);
            ir->param_host[i] = h;
            env = bind(L, env, p->binding, lv_expr(L, mk_host(L, h)));
        } else {
            unsupported(L, p->range, "entry parameters of type %s are not supported by the compiled backends yet",
                        type_to_string(arena, t));
            return NULL;
        }
    }
    /* Sizes named by the parameters read the extents of the first array
     * that names them; the runtime checks that the others agree. */
    for (int i = 0; i < entry->size_binding_count; i++) {
        const Binding *b = entry->size_bindings[i];
        IrNode *n = ir->inputs[b->size_param];
        env = bind(L, env, b, lv_expr(L, ir->axes[n->axes[b->size_dim]].extent));
    }
    LVal *result = lower(L, entry->body, env);
    if (!L->failed)
        add_output(L, result, entry->body->range);
    if (!L->failed)
        lower_ops(L);
    return L->failed ? NULL : ir;
}
