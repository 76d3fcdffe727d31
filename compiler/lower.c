/* lower.c: typed AST -> IR.
 *
 * Lowering is abstract evaluation: every expression becomes an LVal, a
 * scalar IR expression, a view of a node (a node indexed by a prefix of its
 * axes), a function value (a lambda and the environment it captured), an
 * index space, or a tuple of those.  Calls and lambdas are inlined.  A map
 * adds axes to the context; array operations inside it make nodes whose
 * axes start with the context's, which is how nesting is flattened.
 */
#include "lower.h"

#include <stdarg.h>
#include <stdio.h>
#include <string.h>

void lw_unsupported(Lower *L, Range where, const char *fmt, ...)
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

IrExpr *lw_mk(Lower *L, IrExprKind kind, Type *type, Range range)
{
    L->exprs++;
    IrExpr *e = arena_alloc(L->arena, sizeof *e);
    e->kind = kind;
    e->type = type;
    e->range = range;
    return e;
}

IrExpr *lw_int(Lower *L, int64_t v, Type *type)
{
    IrExpr *e = lw_mk(L, X_CONST, type, NO_RANGE);
    e->as.c.i = v;
    e->as.c.f = (double)v;
    return e;
}

IrExpr *lw_axis(Lower *L, int axis)
{
    IrExpr *e = lw_mk(L, X_AXIS, TYPE_I32, NO_RANGE);
    e->as.axis = axis;
    return e;
}

IrExpr *lw_host(Lower *L, int host)
{
    IrExpr *e = lw_mk(L, X_HOST, L->ir->hosts[host].type, NO_RANGE);
    e->as.host = host;
    return e;
}

int lw_new_var(Lower *L, const char *name, Type *type, IrExpr *def)
{
    IrProgram *ir = L->ir;
    GROW(ir->vars, ir->nvars, ir->vars_cap);
    ir->vars[ir->nvars] = (IrVar){name, type, def};
    return ir->nvars++;
}

IrExpr *lw_var(Lower *L, int var)
{
    IrExpr *e = lw_mk(L, X_VAR, L->ir->vars[var].type, NO_RANGE);
    e->as.var = var;
    return e;
}

static bool depends_on_index(const IrExpr *e);

/* The HOST_DATA slot that holds scalar node n's value once its kernel has
 * run (one slot a node, so that extents made from it are one extent). */
static int scalar_host(Lower *L, IrNode *n, const char *name)
{
    IrProgram *ir = L->ir;
    for (int h = 0; h < ir->nhosts; h++)
        if (ir->hosts[h].kind == HOST_DATA && ir->hosts[h].node == n)
            return h;
    int h = lw_new_host(L, HOST_DATA, n->name ? n->name : name ? name : "size", n->elem, -1, -1);
    ir->hosts[h].node = n;
    return h;
}

/* An extent computed by the program: each read of a top-level integer
 * scalar node becomes its HOST_DATA slot, known once the node's kernel has
 * run (fusion puts what it sizes in later kernels). */
static IrExpr *data_extent_named(Lower *L, IrExpr *e, const char *name);

static IrExpr *data_extent(Lower *L, IrExpr *e) { return data_extent_named(L, e, NULL); }

/* name: the variable e defines, for the slot's name */
static IrExpr *data_extent_named(Lower *L, IrExpr *e, const char *name)
{
    IrExpr *c = NULL;
    switch (e->kind) {
    case X_READ: {
        IrNode *n = e->as.read.node;
        if (e->as.read.count == 0 && !e->as.read.arg && n->naxes == 0 && n->kind != N_INPUT && n->loop < 0 &&
            (n->elem->kind == T_I32 || n->elem->kind == T_I64 || n->elem->kind == T_U8 || n->elem->kind == T_U16))
            return lw_host(L, scalar_host(L, n, name));
        return e;
    }
    case X_VAR: {
        /* a variable defined from a computed scalar is replaced by its
         * definition, rewritten (the host evaluates variables by their
         * definitions) */
        IrExpr *def = L->ir->vars[e->as.var].def;
        IrExpr *d = def ? data_extent_named(L, def, L->ir->vars[e->as.var].name) : def;
        return d != def ? d : e;
    }
    case X_LET: {
        IrExpr *b = data_extent(L, e->as.let.body), *v = data_extent(L, e->as.let.value); /* the body names the slot */
        if (v == e->as.let.value && b == e->as.let.body)
            return e;
        return v != e->as.let.value ? b : e; /* the variable's uses were replaced */
    }
    case X_UNARY: case X_BINARY: {
        IrExpr *a = data_extent(L, e->as.op.a), *b = e->kind == X_BINARY ? data_extent(L, e->as.op.b) : NULL;
        if (a == e->as.op.a && b == e->as.op.b)
            return e;
        c = lw_mk(L, e->kind, e->type, e->range);
        *c = *e;
        c->as.op.a = a;
        c->as.op.b = b;
        return c;
    }
    case X_IF: {
        IrExpr *x = data_extent(L, e->as.if_.cond), *y = data_extent(L, e->as.if_.then_),
               *z = data_extent(L, e->as.if_.else_);
        if (x == e->as.if_.cond && y == e->as.if_.then_ && z == e->as.if_.else_)
            return e;
        c = lw_mk(L, X_IF, e->type, e->range);
        *c = *e;
        c->as.if_.cond = x;
        c->as.if_.then_ = y;
        c->as.if_.else_ = z;
        return c;
    }
    case X_MATH: case X_CONVERT: {
        IrExpr *args[3] = {NULL, NULL, NULL};
        bool same = true;
        for (int i = 0; i < e->as.math.count; i++) {
            args[i] = data_extent(L, e->as.math.args[i]);
            same &= args[i] == e->as.math.args[i];
        }
        if (same)
            return e;
        c = lw_mk(L, e->kind, e->type, e->range);
        *c = *e;
        for (int i = 0; i < e->as.math.count; i++)
            c->as.math.args[i] = args[i];
        return c;
    }
    default: return e;
    }
}

int lw_new_axis(Lower *L, IrExpr *extent)
{
    IrProgram *ir = L->ir;
    extent = data_extent(L, lw_close_over(L, extent, 0));
    if (depends_on_index(extent))
        lw_unsupported(L, L->where, "an array whose extent depends on an index or on computed data (irregular "
                                 "nesting) is not supported by the compiled backends yet");
    GROW(ir->axes, ir->naxes, ir->axes_cap);
    ir->axes[ir->naxes] = (IrAxis){extent, ir->naxes};
    return ir->naxes++;
}

void lw_unify(Lower *L, int a, int b)
{
    a = ir_find(L->ir, a);
    b = ir_find(L->ir, b);
    if (a != b)
        L->ir->axes[b > a ? b : a].parent = b > a ? a : b;
}

/* Whether two extents are the same by their form: the same host value or
 * constant.  Others may still be equal; the runtime checks them. */
bool lw_same_extent(const IrProgram *ir, const IrExpr *a, const IrExpr *b)
{
    if (a == b)
        return true;
    if (a->kind != b->kind)
        return false;
    if (a->kind == X_HOST) {
        /* extents of parameters that name the same size: the runtime
         * checks that the arrays agree before the entry runs */
        const IrHost *x = &ir->hosts[a->as.host], *y = &ir->hosts[b->as.host];
        return a->as.host == b->as.host || (x->kind != HOST_LOOP && y->kind != HOST_LOOP && x->kind != HOST_DATA &&
                                            y->kind != HOST_DATA &&
                                            strcmp(x->name, y->name) == 0 && strncmp(x->name, "len(", 4) != 0);
    }
    if (a->kind == X_CONST)
        return a->as.c.i == b->as.c.i;
    /* the same arithmetic on the same extents (m * 2 - 1 twice, m computed) */
    if (!type_equal(a->type, b->type))
        return false;
    if (a->kind == X_BINARY)
        return a->as.op.op == b->as.op.op && lw_same_extent(ir, a->as.op.a, b->as.op.a) &&
               lw_same_extent(ir, a->as.op.b, b->as.op.b);
    if (a->kind == X_UNARY)
        return a->as.op.op == b->as.op.op && lw_same_extent(ir, a->as.op.a, b->as.op.a);
    if (a->kind == X_CONVERT || a->kind == X_MATH) {
        if (a->as.math.fn != b->as.math.fn || a->as.math.count != b->as.math.count)
            return false;
        for (int i = 0; i < a->as.math.count; i++)
            if (!lw_same_extent(ir, a->as.math.args[i], b->as.math.args[i]))
                return false;
        return true;
    }
    return false;
}

void lw_check_extents(Lower *L, IrExpr *first, IrExpr *other, Range where)
{
    if (lw_same_extent(L->ir, first, other))
        return;
    if ((ir_uses_data_host(L->ir, first, NULL) || ir_uses_data_host(L->ir, other, NULL)) && L->loop >= 0) {
        lw_unsupported(L, where, "this zips arrays whose lengths are known only when the program runs (a "
                                 "filter's result) inside a loop, which the compiled targets cannot check yet");
        return;
    }
    IrProgram *ir = L->ir;
    GROW(ir->checks, ir->nchecks, ir->checks_cap);
    ir->checks[ir->nchecks++] = (IrExtentCheck){first, other, where, L->loop, NULL};
}

int lw_new_host(Lower *L, HostKind kind, const char *name, Type *type, int param, int dim)
{
    IrProgram *ir = L->ir;
    GROW(ir->hosts, ir->nhosts, ir->hosts_cap);
    ir->hosts[ir->nhosts] = (IrHost){kind, name, type, param, dim, NULL, NULL};
    return ir->nhosts++;
}

IrNode *lw_new_node(Lower *L, IrNodeKind kind, Type *elem, Range range)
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

LVal *lv_new(Lower *L, LValKind kind)
{
    LVal *v = arena_alloc(L->arena, sizeof *v);
    v->kind = kind;
    return v;
}

LVal *lv_expr(Lower *L, IrExpr *e)
{
    LVal *v = lv_new(L, LV_EXPR);
    v->expr = e;
    return v;
}

LVal *lv_view(Lower *L, IrNode *node, int count, IrExpr *const *idx)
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
        idx[i] = lw_axis(L, L->ctx[i]);
}

IrExpr *lw_read(Lower *L, IrNode *node, int count, IrExpr *const *idx, Range range)
{
    IrExpr *e = lw_mk(L, X_READ, node->elem, range);
    e->as.read.node = node;
    e->as.read.count = count;
    for (int i = 0; i < count; i++)
        e->as.read.idx[i] = idx[i];
    return e;
}

/* Is a view's prefix exactly the current context, so that its next axis
 * can be iterated in step with the context? */
static bool view_aligned(Lower *L, const LVal *v)
{
    if (v->count != L->nctx || v->node->naxes <= v->count)
        return false;
    for (int i = 0; i < v->count; i++)
        if (!ir_is_axis(L->ir, v->idx[i], L->ctx[i]) || !ir_is_axis(L->ir, v->idx[i], v->node->axes[i]))
            return false;
    return true;
}

int lw_view_rank(const LVal *v) { return v->node->naxes - v->count; }

IrExpr *lw_view_extent(Lower *L, const LVal *v, int d)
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
IrExpr *lw_close_over(Lower *L, IrExpr *e, int min_var)
{
    VarSet s = {0};
    s.seen = arena_alloc(L->arena, (size_t)L->ir->nvars + 1);
    s.bound = arena_alloc(L->arena, (size_t)L->ir->nvars + 1);
    mark_bound(e, s.bound);
    FreeCtx c = {L, &s, min_var};
    collect_free(e, &c);
    for (int i = s.count - 1; i >= 0; i--) {
        IrExpr *let = lw_mk(L, X_LET, e->type, e->range);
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
    return lw_var(L, lw_new_var(L, name, e->type, e));
}

/* ---- environments ---- */

Env *lw_bind(Lower *L, Env *env, const Binding *b, LVal *v)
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
    IrExpr *g = lw_mk(L, X_GET, type, NO_RANGE);
    g->as.get.base = v->expr;
    g->as.get.index = k;
    return lv_expr(L, g);
}

Env *lw_bind_pattern(Lower *L, Env *env, const Pattern *p, LVal *v, Type *type)
{
    if (!p || p->kind == PAT_WILDCARD)
        return env;
    if (p->kind == PAT_NAME) {
        if (v->kind == LV_EXPR)
            v = lv_expr(L, share(L, v->expr, p->name));
        return lw_bind(L, env, p->binding, v);
    }
    if (v->kind == LV_EXPR)
        v = lv_expr(L, share(L, v->expr, "tuple"));
    for (int i = 0; i < p->count; i++) {
        Type *ft = type && (type->kind == T_TUPLE || type->kind == T_RECORD) && i < type->count ? type->fields[i]
                                                                                                 : TYPE_ERROR;
        env = lw_bind_pattern(L, env, p->items[i], field_of(L, v, i, ft), ft);
    }
    return env;
}

/* ---- lowering ---- */

static LVal *apply(Lower *L, LVal *f, LVal **args, int n, Range where);

IrExpr *lw_scalar(Lower *L, const Expr *e, Env *env)
{
    LVal *v = lw_lower(L, e, env);
    if (L->failed)
        return lw_int(L, 0, TYPE_I32);
    if (v->kind != LV_EXPR) {
        lw_unsupported(L, e->range, "this value is not a scalar here");
        return lw_int(L, 0, TYPE_I32);
    }
    return v->expr;
}

/* A rank-1 iota used as an array becomes a node whose element is its index. */
LVal *lw_as_view(Lower *L, LVal *v, Range where)
{
    if (!v || L->failed || v->kind == LV_VIEW)
        return L->failed ? NULL : v;
    if (v->kind != LV_SPACE || v->count != 1) {
        lw_unsupported(L, where, "expected an array here");
        return NULL;
    }
    int a = lw_new_axis(L, v->idx[0]);
    IrNode *n = lw_new_node(L, N_MAP, TYPE_I32, where);
    n->naxes = L->nctx + 1;
    memcpy(n->axes, L->ctx, sizeof(int) * (size_t)L->nctx);
    n->axes[L->nctx] = a;
    n->value = lw_axis(L, a);
    IrExpr *idx[IR_MAX_AXES];
    ctx_index(L, idx);
    return lv_view(L, n, L->nctx, idx);
}

static bool push_axes(Lower *L, int count, const int *axes, Range where)
{
    if (L->nctx + count > IR_MAX_AXES) {
        lw_unsupported(L, where, "maps nested more than %d axes deep are not supported", IR_MAX_AXES);
        return false;
    }
    for (int i = 0; i < count; i++)
        L->ctx[L->nctx + i] = axes[i];
    L->nctx += count;
    return true;
}

/* The result of a map body or an entry as a node over exactly ctx + rest. */
LVal *lw_result_view(Lower *L, LVal *body, int outer, Range where, const char *name)
{
    IrExpr *idx[IR_MAX_AXES];
    if (body->kind == LV_SPACE)
        body = lw_as_view(L, body, where);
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
        IrNode *n = lw_new_node(L, N_MAP, body->expr->type, where);
        n->naxes = L->nctx;
        memcpy(n->axes, L->ctx, sizeof(int) * (size_t)L->nctx);
        n->value = lw_close_over(L, body->expr, 0);
        n->name = name;
        ctx_index(L, idx);
        return lv_view(L, n, outer, idx);
    }
    if (body->kind != LV_VIEW) {
        lw_unsupported(L, where, "a map's function must return a scalar, a tuple of scalars or an array");
        return NULL;
    }
    /* The body's array is the node itself when its prefix is the context. */
    bool same = body->count == L->nctx && body->node->kind != N_INPUT;
    for (int i = 0; same && i < body->count; i++)
        same = ir_is_axis(L->ir, body->idx[i], L->ctx[i]) && ir_is_axis(L->ir, body->idx[i], body->node->axes[i]);
    if (same) {
        ctx_index(L, idx);
        return lv_view(L, body->node, outer, idx);
    }
    /* Otherwise copy it. */
    int rest = lw_view_rank(body);
    if (L->nctx + rest > IR_MAX_AXES) {
        lw_unsupported(L, where, "this array nests too deep");
        return NULL;
    }
    IrNode *n = lw_new_node(L, N_MAP, body->node->elem, where);
    n->name = name;
    n->naxes = L->nctx + rest;
    memcpy(n->axes, L->ctx, sizeof(int) * (size_t)L->nctx);
    for (int i = 0; i < body->count; i++)
        idx[i] = body->idx[i];
    for (int d = 0; d < rest; d++) {
        int a = lw_new_axis(L, lw_view_extent(L, body, d));
        n->axes[L->nctx + d] = a;
        idx[body->count + d] = lw_axis(L, a);
    }
    n->value = lw_close_over(L, lw_read(L, body->node, body->count + rest, idx, where), 0);
    ctx_index(L, idx);
    return lv_view(L, n, outer, idx);
}

static LVal *lower_map(Lower *L, const Expr *e, Env *env)
{
    int n = e->as.call.count - 1;
    LVal *f = lw_lower(L, e->as.call.args[0], env);
    LVal *arrays[8];
    for (int i = 0; i < n; i++) {
        arrays[i] = lw_lower(L, e->as.call.args[1 + i], env);
        if (L->failed)
            return NULL;
    }
    int saved_nctx = L->nctx, saved_npar = L->npar;
    int new_axes[3], nnew;
    LVal *args[8];
    if (arrays[0]->kind == LV_SPACE && n == 1) { /* map(f, iota(h, w)): over an index space */
        nnew = arrays[0]->count;
        for (int d = 0; d < nnew; d++)
            new_axes[d] = lw_new_axis(L, arrays[0]->idx[d]);
        for (int d = 0; d < nnew; d++)
            args[d] = lv_expr(L, lw_axis(L, new_axes[d]));
        n = nnew;
    } else {
        nnew = 1;
        int chosen = -1;
        for (int i = 0; i < n; i++) {
            arrays[i] = lw_as_view(L, arrays[i], e->as.call.args[1 + i]->range);
            if (L->failed)
                return NULL;
            if (i > 0)
                lw_check_extents(L, lw_view_extent(L, arrays[0], 0), lw_view_extent(L, arrays[i], 0),
                                 e->as.call.args[1 + i]->range);
            if (view_aligned(L, arrays[i])) {
                int a = arrays[i]->node->axes[arrays[i]->count];
                if (chosen < 0)
                    chosen = a;
                else
                    lw_unify(L, chosen, a);
            }
        }
        if (chosen < 0)
            chosen = lw_new_axis(L, lw_view_extent(L, arrays[0], 0));
        new_axes[0] = chosen;
        for (int i = 0; i < n; i++) {
            LVal *v = arrays[i];
            IrExpr *idx[IR_MAX_AXES];
            for (int k = 0; k < v->count; k++)
                idx[k] = v->idx[k];
            idx[v->count] = lw_axis(L, chosen);
            if (lw_view_rank(v) == 1)
                args[i] = lv_expr(L, lw_read(L, v->node, v->count + 1, idx, e->as.call.args[1 + i]->range));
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
    LVal *r = L->failed ? NULL : lw_result_view(L, body, saved_nctx, e->range, NULL);
    L->nctx = saved_nctx;
    L->npar = saved_npar;
    return r;
}

void lw_add_op(Lower *L, const Decl *op)
{
    IrProgram *ir = L->ir;
    int cap = ir->nops;
    const Decl **grown = arena_alloc(L->arena, sizeof *grown * (size_t)(cap + 1));
    if (cap)
        memcpy(grown, ir->ops, sizeof *grown * (size_t)cap);
    grown[ir->nops++] = op;
    ir->ops = grown;
}

/* reduce(op, filter(p, xs)): a reduce over the positions of xs of each
 * kept element and op's neutral element for the others, so that the
 * filter's result is not needed in memory (nor, when nothing else reads
 * it, at all) and the maps feeding xs fuse into the reduce. */
static LVal *reduce_of_filter(Lower *L, const Expr *e, const Decl *op, IrNode *f)
{
    LVal *neutral = lw_lower(L, op->neutral, NULL);
    if (L->failed || neutral->kind != LV_EXPR)
        return NULL;
    IrExpr *const *it = f->value->as.make.items;
    IrExpr *pick = lw_mk(L, X_IF, f->elem, e->range);
    pick->as.if_.cond = it[0];
    pick->as.if_.then_ = it[1];
    pick->as.if_.else_ = neutral->expr;
    IrNode *n = lw_new_node(L, N_REDUCE, f->elem, e->range);
    n->op = op;
    n->red_axis = f->red_axis;
    n->naxes = 0;
    n->npar = 1;
    n->par[0] = f->red_axis;
    n->value = lw_close_over(L, pick, 0);
    if (ir_op_index(L->ir, op) < 0)
        lw_add_op(L, op);
    return lv_expr(L, lw_read(L, n, 0, NULL, e->range));
}

static LVal *lower_reduce_scan(Lower *L, const Expr *e, Env *env, Builtin b)
{
    const Decl *op = e->as.call.args[0]->type->function;
    LVal *xs = lw_as_view(L, lw_lower(L, e->as.call.args[1], env), e->as.call.args[1]->range);
    if (L->failed)
        return NULL;
    if (b == BUILTIN_REDUCE && L->nctx == 0 && xs->count == 0 && xs->node->kind == N_FILTER && !xs->node->partition)
        return reduce_of_filter(L, e, op, xs->node);
    if (L->nctx + 1 > IR_MAX_AXES) {
        lw_unsupported(L, e->range, "maps nested more than %d axes deep are not supported", IR_MAX_AXES);
        return NULL;
    }
    int axis;
    IrExpr *idx[IR_MAX_AXES];
    for (int k = 0; k < xs->count; k++)
        idx[k] = xs->idx[k];
    if (view_aligned(L, xs))
        axis = xs->node->axes[xs->count];
    else
        axis = lw_new_axis(L, lw_view_extent(L, xs, 0));
    idx[xs->count] = lw_axis(L, axis);
    IrExpr *elem = lw_read(L, xs->node, xs->count + 1, idx, e->as.call.args[1]->range);
    IrNode *n = lw_new_node(L, b == BUILTIN_REDUCE ? N_REDUCE : b == BUILTIN_SCAN ? N_SCAN : N_EXSCAN,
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
    n->value = lw_close_over(L, elem, 0);
    if (ir_op_index(L->ir, op) < 0)
        lw_add_op(L, op);
    ctx_index(L, idx);
    if (b == BUILTIN_REDUCE)
        return lv_expr(L, lw_read(L, n, L->nctx, idx, e->range));
    return lv_view(L, n, L->nctx, idx);
}

static LVal *lower_replicate(Lower *L, const Expr *e, Env *env)
{
    IrExpr *count = lw_scalar(L, e->as.call.args[0], env);
    LVal *v = lw_lower(L, e->as.call.args[1], env);
    if (L->failed)
        return NULL;
    if (v->kind == LV_SPACE)
        v = lw_as_view(L, v, e->range);
    int rest = v->kind == LV_VIEW ? lw_view_rank(v) : 0;
    if (L->nctx + 1 + rest > IR_MAX_AXES) {
        lw_unsupported(L, e->range, "this array nests too deep");
        return NULL;
    }
    IrNode *n = lw_new_node(L, N_MAP, e->type->elem, e->range);
    n->naxes = L->nctx;
    memcpy(n->axes, L->ctx, sizeof(int) * (size_t)L->nctx);
    n->axes[n->naxes++] = lw_new_axis(L, count);
    if (v->kind == LV_EXPR) {
        n->value = lw_close_over(L, v->expr, 0);
    } else {
        IrExpr *idx[IR_MAX_AXES];
        for (int k = 0; k < v->count; k++)
            idx[k] = v->idx[k];
        for (int d = 0; d < rest; d++) {
            int a = lw_new_axis(L, lw_view_extent(L, v, d));
            n->axes[n->naxes++] = a;
            idx[v->count + d] = lw_axis(L, a);
        }
        n->value = lw_close_over(L, lw_read(L, v->node, v->count + rest, idx, e->range), 0);
    }
    IrExpr *idx[IR_MAX_AXES];
    ctx_index(L, idx);
    return lv_view(L, n, L->nctx, idx);
}

/* The element of a rank-1 view at the index of axis (made to iterate it
 * when it has none of its own: *axis < 0 on entry), aligned with the others
 * of one call. */
static IrExpr *toolbox_element(Lower *L, LVal *v, int *axis, Range where)
{
    IrExpr *idx[IR_MAX_AXES];
    for (int k = 0; k < v->count; k++)
        idx[k] = v->idx[k];
    if (view_aligned(L, v)) {
        int a = v->node->axes[v->count];
        if (*axis < 0)
            *axis = a;
        else
            lw_unify(L, *axis, a);
    } else if (*axis < 0) {
        *axis = lw_new_axis(L, lw_view_extent(L, v, 0));
    }
    idx[v->count] = lw_axis(L, *axis);
    return lw_read(L, v->node, v->count + 1, idx, where);
}

/* reduce_by_index(dest, op, idx, vals) and scatter(dest, idx, vals): a node
 * over the positions of idx and vals (its kernel's parallel axis) into an
 * array of dest's length, whose value is (index, value, dest's element). */
static LVal *lower_hist(Lower *L, const Expr *e, Env *env, Builtin b)
{
    bool hist = b == BUILTIN_REDUCE_BY_INDEX;
    Expr *const *args = e->as.call.args;
    if (L->nctx > 0) {
        lw_unsupported(L, e->range, "%s inside a map runs on the interpreter only so far (--target=interp)",
                       builtin_name(b));
        return NULL;
    }
    LVal *dest = lw_as_view(L, lw_lower(L, args[0], env), args[0]->range);
    LVal *idx = lw_as_view(L, lw_lower(L, args[1 + hist], env), args[1 + hist]->range);
    LVal *vals = lw_as_view(L, lw_lower(L, args[2 + hist], env), args[2 + hist]->range);
    if (L->failed)
        return NULL;
    lw_check_extents(L, lw_view_extent(L, idx, 0), lw_view_extent(L, vals, 0), args[2 + hist]->range);
    int pos = -1;
    IrExpr *at = toolbox_element(L, idx, &pos, args[1 + hist]->range);
    IrExpr *val = toolbox_element(L, vals, &pos, args[2 + hist]->range);
    /* the result's own axis, unified with nothing: reading dest there is a
     * gather, so dest is in memory (or recomputed) when the result starts */
    int out = lw_new_axis(L, lw_view_extent(L, dest, 0));
    IrExpr *didx[IR_MAX_AXES];
    for (int k = 0; k < dest->count; k++)
        didx[k] = dest->idx[k];
    didx[dest->count] = lw_axis(L, out);
    IrExpr *start = lw_read(L, dest->node, dest->count + 1, didx, args[0]->range);
    Type *elem = e->type->elem;
    IrNode *n = lw_new_node(L, hist ? N_HIST : N_SCATTER, elem, e->range);
    n->naxes = 1;
    n->axes[0] = out;
    n->red_axis = pos;
    n->npar = 1;
    n->par[0] = pos;
    n->op = hist ? args[1]->type->function : NULL;
    Type *fields[3] = {TYPE_I32, elem, elem};
    IrExpr *make = lw_mk(L, X_MAKE, type_tuple(L->arena, 3, fields), e->range);
    make->as.make.count = 3;
    make->as.make.items = arena_alloc(L->arena, sizeof(IrExpr *) * 3);
    make->as.make.items[0] = lw_close_over(L, at, 0);
    make->as.make.items[1] = lw_close_over(L, val, 0);
    make->as.make.items[2] = lw_close_over(L, start, 0);
    n->value = make;
    if (hist && ir_op_index(L->ir, n->op) < 0)
        lw_add_op(L, n->op);
    return lv_view(L, n, 0, NULL);
}

/* sort(xs): a node over the positions of xs whose elements the runtime
 * sorts once the kernel has computed them.  sort_by_key(keys, vals): the
 * sorted node holds (key, position) pairs; the sorted keys are their first
 * field, the values a gather of vals at their second. */
static LVal *lower_sort(Lower *L, const Expr *e, Env *env, Builtin b)
{
    Expr *const *args = e->as.call.args;
    if (L->nctx > 0 && b == BUILTIN_SORT_BY_KEY) {
        lw_unsupported(L, e->range, "%s inside a map runs on the interpreter only so far (--target=interp)",
                       builtin_name(b));
        return NULL;
    }
    if (L->nctx + 1 > IR_MAX_AXES) {
        lw_unsupported(L, e->range, "maps nested more than %d axes deep are not supported", IR_MAX_AXES);
        return NULL;
    }
    LVal *keys = lw_as_view(L, lw_lower(L, args[0], env), args[0]->range);
    LVal *vals = b == BUILTIN_SORT_BY_KEY ? lw_as_view(L, lw_lower(L, args[1], env), args[1]->range) : NULL;
    if (L->failed)
        return NULL;
    int pos = -1;
    IrExpr *key = toolbox_element(L, keys, &pos, args[0]->range);
    Type *K = key->type;
    IrNode *n = lw_new_node(L, N_SORT, K, e->range);
    if (L->nctx > 0) {
        /* a segmented sort: each row of the enclosing maps' elements is
         * sorted on its own, the rows one after another in the buffer */
        n->naxes = L->nctx + 1;
        memcpy(n->axes, L->ctx, sizeof(int) * (size_t)L->nctx);
        n->axes[L->nctx] = pos;
        n->value = lw_close_over(L, key, 0);
        IrExpr *idx[IR_MAX_AXES];
        ctx_index(L, idx);
        return lv_view(L, n, L->nctx, idx);
    }
    n->naxes = 1;
    n->axes[0] = pos;
    n->npar = 1;
    n->par[0] = pos;
    if (!vals) {
        n->value = lw_close_over(L, key, 0);
        return lv_view(L, n, 0, NULL);
    }
    lw_check_extents(L, lw_view_extent(L, keys, 0), lw_view_extent(L, vals, 0), args[1]->range);
    Type *fields[2] = {K, TYPE_I32};
    n->elem = type_tuple(L->arena, 2, fields);
    IrExpr *make = lw_mk(L, X_MAKE, n->elem, e->range);
    make->as.make.count = 2;
    make->as.make.items = arena_alloc(L->arena, sizeof(IrExpr *) * 2);
    make->as.make.items[0] = key;
    make->as.make.items[1] = lw_axis(L, pos);
    n->value = lw_close_over(L, make, 0);
    /* the results, over an axis of their own */
    int out = lw_new_axis(L, lw_view_extent(L, keys, 0));
    IrExpr *at[1] = {lw_axis(L, out)};
    IrExpr *pair = lw_read(L, n, 1, at, e->range);
    IrExpr *k = lw_mk(L, X_GET, K, e->range);
    k->as.get.base = pair;
    k->as.get.index = 0;
    IrNode *ks = lw_new_node(L, N_MAP, K, e->range);
    ks->naxes = 1;
    ks->axes[0] = out;
    ks->value = lw_close_over(L, k, 0);
    IrExpr *p = lw_mk(L, X_GET, TYPE_I32, e->range);
    p->as.get.base = lw_read(L, n, 1, at, e->range);
    p->as.get.index = 1;
    IrExpr *vidx[IR_MAX_AXES];
    for (int i = 0; i < vals->count; i++)
        vidx[i] = vals->idx[i];
    vidx[vals->count] = p;
    IrExpr *v = lw_read(L, vals->node, vals->count + 1, vidx, args[1]->range);
    IrNode *vs = lw_new_node(L, N_MAP, v->type, e->range);
    vs->naxes = 1;
    vs->axes[0] = out;
    vs->value = lw_close_over(L, v, 0);
    LVal *t = lv_new(L, LV_TUPLE);
    t->count = 2;
    t->items = arena_alloc(L->arena, sizeof(LVal *) * 2);
    t->items[0] = lv_view(L, ks, 0, NULL);
    t->items[1] = lv_view(L, vs, 0, NULL);
    return t;
}

/* filter(pred, xs) and partition(pred, xs): a node over the positions of
 * xs into an array whose length (filter) is the number kept, a host slot
 * set when the node's kernel has run; until then the buffers it sizes are
 * sized by its bound, len(xs).  partition's split point is that slot. */
static LVal *lower_filter(Lower *L, const Expr *e, Env *env, Builtin b)
{
    Expr *const *args = e->as.call.args;
    bool partition = b == BUILTIN_PARTITION;
    if (L->nctx > 0) {
        lw_unsupported(L, e->range, "%s inside a map runs on the interpreter only so far (--target=interp)",
                       builtin_name(b));
        return NULL;
    }
    LVal *f = lw_lower(L, args[0], env);
    LVal *xs = lw_as_view(L, lw_lower(L, args[1], env), args[1]->range);
    if (L->failed)
        return NULL;
    int pos = -1;
    IrExpr *x = toolbox_element(L, xs, &pos, args[1]->range);
    int saved_nctx = L->nctx, saved_npar = L->npar;
    if (!push_axes(L, 1, &pos, e->range))
        return NULL;
    if (L->npar == 0) {
        L->npar = 1;
        L->par[0] = pos;
    }
    LVal *arg = lv_expr(L, x);
    LVal *keep = apply(L, f, &arg, 1, e->range);
    L->nctx = saved_nctx;
    L->npar = saved_npar;
    if (L->failed)
        return NULL;
    if (keep->kind != LV_EXPR) {
        lw_unsupported(L, args[0]->range, "%s's predicate must give a bool", builtin_name(b));
        return NULL;
    }
    IrExpr *bound = lw_view_extent(L, xs, 0);
    int h = lw_new_host(L, HOST_DATA, partition ? "split" : "kept", TYPE_I32, -1, -1);
    L->ir->hosts[h].bound = bound;
    int out = lw_new_axis(L, partition ? bound : lw_host(L, h));
    IrNode *n = lw_new_node(L, N_FILTER, x->type, e->range);
    n->naxes = 1;
    n->axes[0] = out;
    n->red_axis = pos;
    n->npar = 1;
    n->par[0] = pos;
    n->count_host = h;
    n->partition = partition;
    L->ir->hosts[h].node = n;
    Type *fields[2] = {TYPE_BOOL, x->type};
    IrExpr *make = lw_mk(L, X_MAKE, type_tuple(L->arena, 2, fields), e->range);
    make->as.make.count = 2;
    make->as.make.items = arena_alloc(L->arena, sizeof(IrExpr *) * 2);
    make->as.make.items[0] = lw_close_over(L, keep->expr, 0);
    make->as.make.items[1] = lw_close_over(L, x, 0);
    n->value = make;
    if (!partition)
        return lv_view(L, n, 0, NULL);
    LVal *t = lv_new(L, LV_TUPLE);
    t->count = 2;
    t->items = arena_alloc(L->arena, sizeof(LVal *) * 2);
    t->items[0] = lv_view(L, n, 0, NULL);
    t->items[1] = lv_expr(L, lw_host(L, h));
    return t;
}

static LVal *lower_call(Lower *L, const Expr *e, Env *env)
{
    if (L->exprs > LOWER_MAX_EXPRS && !L->failed) {
        diag_error(L->diag, D_NESTING, e->range,
                   "the entry is too large once its calls are inlined (more than %lld operations)",
                   (long long)LOWER_MAX_EXPRS);
        diag_note(L->diag, NO_RANGE, "the compiled targets inline every call, so a function that calls "
                                     "another twice doubles its size; compute the value once with a let");
        L->failed = true;
        return NULL;
    }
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
    case BUILTIN_SCATTER: case BUILTIN_REDUCE_BY_INDEX:
        return lower_hist(L, e, env, b);
    case BUILTIN_SORT: case BUILTIN_SORT_BY_KEY:
        return lower_sort(L, e, env, b);
    case BUILTIN_FILTER: case BUILTIN_PARTITION:
        return lower_filter(L, e, env, b);
    case BUILTIN_IOTA: {
        LVal *v = lv_new(L, LV_SPACE);
        v->count = n;
        for (int i = 0; i < n; i++)
            v->idx[i] = lw_scalar(L, args[i], env);
        return v;
    }
    case BUILTIN_LEN: {
        LVal *v = lw_lower(L, args[0], env);
        if (L->failed)
            return NULL;
        if (v->kind == LV_SPACE)
            return lv_expr(L, v->idx[0]);
        return lv_expr(L, lw_view_extent(L, v, 0));
    }
    case BUILTIN_SAMPLE: case BUILTIN_LOOKUP: {
        LVal *v = lw_as_view(L, lw_lower(L, args[0], env), args[0]->range);
        IrExpr *at = lw_scalar(L, args[1], env);
        if (L->failed)
            return NULL;
        IrExpr *r = lw_mk(L, b == BUILTIN_SAMPLE ? X_SAMPLE : X_LOOKUP, e->type, e->range);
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
            f = lw_lower(L, callee, env);
        }
        LVal *vals[64];
        for (int i = 0; i < n && i < 64; i++)
            vals[i] = lw_lower(L, args[i], env);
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
                t->items[i] = lw_lower(L, args[i], env);
                if (L->failed)
                    return NULL;
                all_scalar &= t->items[i]->kind == LV_EXPR;
            }
            if (!all_scalar)
                return t;
            IrExpr *m = lw_mk(L, X_MAKE, to, e->range);
            m->as.make.count = n;
            m->as.make.items = arena_alloc(L->arena, sizeof(IrExpr *) * (size_t)n);
            for (int i = 0; i < n; i++)
                m->as.make.items[i] = t->items[i]->expr;
            return lv_expr(L, m);
        }
        if (to->kind == T_VEC && n > 1) {
            IrExpr *m = lw_mk(L, X_MAKE, to, e->range);
            m->as.make.count = n;
            m->as.make.items = arena_alloc(L->arena, sizeof(IrExpr *) * (size_t)n);
            for (int i = 0; i < n; i++) {
                IrExpr *c = lw_mk(L, X_CONVERT, type_scalar(to->base), args[i]->range);
                c->as.math.count = 1;
                c->as.math.args[0] = lw_scalar(L, args[i], env);
                m->as.make.items[i] = c;
            }
            return lv_expr(L, m);
        }
        IrExpr *c = lw_mk(L, X_CONVERT, to, e->range);
        c->as.math.count = 1;
        c->as.math.args[0] = lw_scalar(L, args[0], env);
        return lv_expr(L, c);
    }
    default: {
        IrExpr *m = lw_mk(L, X_MATH, e->type, e->range);
        m->as.math.fn = b;
        m->as.math.count = n;
        for (int i = 0; i < n && i < 3; i++)
            m->as.math.args[i] = lw_scalar(L, args[i], env);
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
        lw_unsupported(L, where, "this is not a function");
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
            env = lw_bind(L, env, d->params[i].binding, a);
        }
        for (int i = 0; i < d->size_binding_count; i++) {
            Binding *sb = d->size_bindings[i];
            LVal *a = args[sb->size_param];
            IrExpr *ext = a->kind == LV_SPACE ? a->idx[sb->size_dim] : lw_view_extent(L, a, sb->size_dim);
            env = lw_bind(L, env, sb, lv_expr(L, ext));
        }
        return lw_lower(L, d->body, env);
    }
    const Expr *lam = f->lambda;
    Env *env = f->env;
    for (int i = 0; i < n && i < lam->as.lambda.count; i++) {
        LVal *a = args[i];
        if (a->kind == LV_EXPR)
            a = lv_expr(L, share(L, a->expr, lam->as.lambda.params[i].name));
        env = lw_bind(L, env, lam->as.lambda.params[i].binding, a);
    }
    return lw_lower(L, lam->as.lambda.body, env);
}

static LVal *lower_block(Lower *L, const Expr *e, Env *env)
{
    for (int i = 0; i < e->as.block.count; i++) {
        LVal *v = lw_lower(L, e->as.block.values[i], env);
        if (L->failed)
            return NULL;
        const Pattern *p = e->as.block.patterns[i];
        if (v->kind == LV_VIEW && p && p->kind == PAT_NAME && !v->node->name)
            v->node->name = p->name;
        env = lw_bind_pattern(L, env, p, v, e->as.block.values[i]->type);
    }
    return lw_lower(L, e->as.block.result, env);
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
        (*out)[(*count)++] = lw_scalar(L, e, env);
        return !L->failed;
    }
    if (e->kind != E_ARRAY_LIT || depth >= 3) {
        lw_unsupported(L, e->range, "an array literal's rows must be array literals here");
        return false;
    }
    if (shape[depth] < 0)
        shape[depth] = e->as.list.count;
    for (int i = 0; i < e->as.list.count; i++)
        if (!literal_leaves(L, e->as.list.items[i], env, depth + 1, rank, shape, out, count, cap))
            return false;
    return true;
}

/* items[flat] for flat in [lo, hi): halves compared with "flat < mid" */
static IrExpr *select_item(Lower *L, IrExpr *flat, IrExpr **items, int lo, int hi, Range where)
{
    if (hi - lo == 1)
        return items[lo];
    int mid = lo + (hi - lo) / 2;
    IrExpr *cond = lw_mk(L, X_BINARY, TYPE_BOOL, where);
    cond->as.op.op = TOK_LT;
    cond->as.op.a = flat;
    cond->as.op.b = lw_int(L, mid, TYPE_I32);
    IrExpr *sel = lw_mk(L, X_IF, items[lo]->type, where);
    sel->as.if_.cond = cond;
    sel->as.if_.then_ = select_item(L, flat, items, lo, mid, where);
    sel->as.if_.else_ = select_item(L, flat, items, mid, hi, where);
    return sel;
}

static LVal *lower_array_literal(Lower *L, const Expr *e, Env *env)
{
    int rank = e->type->rank;
    if (e->type->kind != T_ARRAY || L->nctx + rank > IR_MAX_AXES) {
        lw_unsupported(L, e->range, "this array literal nests too deep");
        return NULL;
    }
    int64_t shape[3] = {-1, -1, -1};
    IrExpr **items = NULL;
    int n = 0, cap = 0;
    if (!literal_leaves(L, e, env, 0, rank, shape, &items, &n, &cap))
        return NULL;
    IrNode *node = lw_new_node(L, N_MAP, e->type->elem, e->range);
    node->naxes = L->nctx + rank;
    memcpy(node->axes, L->ctx, sizeof(int) * (size_t)L->nctx);
    IrExpr *lin = NULL;
    for (int d = 0; d < rank; d++) {
        int a = lw_new_axis(L, lw_int(L, shape[d] < 0 ? 0 : shape[d], TYPE_I32));
        node->axes[L->nctx + d] = a;
        if (!lin) {
            lin = lw_axis(L, a);
        } else {
            IrExpr *mul = lw_mk(L, X_BINARY, TYPE_I32, e->range);
            mul->as.op.op = TOK_STAR;
            mul->as.op.a = lin;
            mul->as.op.b = lw_int(L, shape[d], TYPE_I32);
            IrExpr *add = lw_mk(L, X_BINARY, TYPE_I32, e->range);
            add->as.op.op = TOK_PLUS;
            add->as.op.a = mul;
            add->as.op.b = lw_axis(L, a);
            lin = add;
        }
    }
    /* element i: a balanced tree of selects on the flat index, log2(n)
     * deep, so that the code grows as the literal does */
    IrExpr *flat = n > 1 ? share(L, lin, "i") : lin;
    IrExpr *v = n ? select_item(L, flat, items, 0, n, e->range) : lw_int(L, 0, e->type->elem);
    node->value = lw_close_over(L, v, 0);
    IrExpr *idx[IR_MAX_AXES];
    ctx_index(L, idx);
    return lv_view(L, node, L->nctx, idx);
}

/* A const's value depends on no lambda's parameters, so it is lowered
 * outside the maps around its use: a table `const T: [256]i32 = [...]`
 * read in a map is one array of 256 elements, not a row of it per element
 * of the map. */
static LVal *lower_const(Lower *L, const Decl *d)
{
    int saved_nctx = L->nctx, saved_npar = L->npar, saved_scalar_loops = L->scalar_loops;
    L->nctx = 0;
    L->npar = 0;
    L->scalar_loops = 0;
    LVal *v = lw_lower(L, d->body, NULL);
    L->nctx = saved_nctx;
    L->npar = saved_npar;
    L->scalar_loops = saved_scalar_loops;
    return v;
}

LVal *lw_lower(Lower *L, const Expr *e, Env *env)
{
    if (L->failed)
        return NULL;
    L->where = e->range;
    switch (e->kind) {
    case E_INT: case E_BOOL: {
        IrExpr *c = lw_mk(L, X_CONST, e->type, e->range);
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
        IrExpr *c = lw_mk(L, X_CONST, e->type, e->range);
        c->as.c.f = e->type->kind == T_F32 ? (double)(float)e->as.float_lit.value : e->as.float_lit.value;
        return lv_expr(L, c);
    }
    case E_NAME: {
        if (e->as.name.binding) {
            LVal *v = lookup(env, e->as.name.binding);
            if (!v) {
                lw_unsupported(L, e->range, "'%s' has no value here", e->as.name.name);
                return NULL;
            }
            return v;
        }
        const Decl *d = e->as.name.decl;
        if (d && d->kind == DECL_CONST)
            return lower_const(L, d);
        LVal *f = lv_new(L, LV_FUNC);
        f->fn = d;
        if (!d)
            lw_unsupported(L, e->range, "built-in '%s' cannot be used as a value", e->as.name.name);
        return f;
    }
    case E_UNARY: {
        IrExpr *x = lw_mk(L, X_UNARY, e->type, e->range);
        x->as.op.op = e->as.unary.op;
        x->as.op.a = lw_scalar(L, e->as.unary.operand, env);
        return lv_expr(L, x);
    }
    case E_BINARY: {
        IrExpr *x = lw_mk(L, X_BINARY, e->type, e->range);
        x->as.op.op = e->as.binary.op;
        x->as.op.a = lw_scalar(L, e->as.binary.left, env);
        x->as.op.b = lw_scalar(L, e->as.binary.right, env);
        return lv_expr(L, x);
    }
    case E_CALL:
        return lower_call(L, e, env);
    case E_INDEX: {
        LVal *base = lw_as_view(L, lw_lower(L, e->as.index.base, env), e->as.index.base->range);
        IrExpr *i = lw_scalar(L, e->as.index.index, env);
        if (L->failed)
            return NULL;
        if (base->kind != LV_VIEW) {
            lw_unsupported(L, e->range, "only arrays can be indexed here");
            return NULL;
        }
        IrExpr *idx[IR_MAX_AXES];
        for (int k = 0; k < base->count; k++)
            idx[k] = base->idx[k];
        idx[base->count] = i;
        if (lw_view_rank(base) == 1)
            return lv_expr(L, lw_read(L, base->node, base->count + 1, idx, e->as.index.index->range));
        return lv_view(L, base->node, base->count + 1, idx);
    }
    case E_FIELD: {
        LVal *base = lw_lower(L, e->as.field.base, env);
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
            t->items[i] = lw_lower(L, e->as.list.items[i], env);
            if (L->failed)
                return NULL;
            all_scalar &= t->items[i]->kind == LV_EXPR;
        }
        if (!all_scalar)
            return t;
        IrExpr *m = lw_mk(L, X_MAKE, e->type, e->range);
        m->as.make.count = n;
        m->as.make.items = arena_alloc(L->arena, sizeof(IrExpr *) * (size_t)n);
        for (int i = 0; i < n; i++)
            m->as.make.items[i] = t->items[i]->expr;
        return lv_expr(L, m);
    }
    case E_ARRAY_LIT:
        return lower_array_literal(L, e, env);
    case E_IF: {
        IrExpr *cond = lw_scalar(L, e->as.if_.cond, env);
        int first = L->ir->nvars;
        int nodes = L->ir->nnodes;
        LVal *a = lw_lower(L, e->as.if_.then_branch, env);
        LVal *b = L->failed ? NULL : lw_lower(L, e->as.if_.else_branch, env);
        if (L->failed)
            return NULL;
        if (a->kind != LV_EXPR || b->kind != LV_EXPR || L->ir->nnodes != nodes) {
            lw_unsupported(L, e->range, "an if whose branches hold arrays or array operations is not supported by "
                                     "the compiled backends yet");
            return NULL;
        }
        IrExpr *x = lw_mk(L, X_IF, e->type, e->range);
        x->as.if_.cond = cond;
        x->as.if_.then_ = lw_close_over(L, a->expr, first);
        x->as.if_.else_ = lw_close_over(L, b->expr, first);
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
        return lw_loop(L, e, env);
    default:
        lw_unsupported(L, e->range, "this expression is not supported by the compiled backends");
        return NULL;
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
        LVal *r = lw_result_view(L, v, 0, where, "result");
        n = r ? r->node : NULL;
    } else {
        n = lw_as_node(L, v, where);
    }
    if (!n)
        return;
    /* An output named twice, or an input returned as is, gets its own copy. */
    bool twice = false;
    for (int i = 0; i < ir->noutputs; i++)
        twice |= ir->outputs[i] == n;
    if (twice || n->kind == N_INPUT) {
        IrNode *c = lw_new_node(L, N_MAP, n->elem, where);
        c->naxes = n->naxes;
        IrExpr *idx[IR_MAX_AXES];
        for (int d = 0; d < n->naxes; d++) {
            c->axes[d] = lw_new_axis(L, ir->axes[n->axes[d]].extent);
            idx[d] = lw_axis(L, c->axes[d]);
        }
        c->value = lw_read(L, n, n->naxes, idx, where);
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
            IrNode *n = lw_new_node(L, N_INPUT, t->elem, p->range);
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
                int h = lw_new_host(L, HOST_DIM, dim_name, TYPE_I32, i, d);
                n->axes[d] = lw_new_axis(L, lw_host(L, h));
            }
            ir->inputs[i] = n;
            env = lw_bind(L, env, p->binding, lv_view(L, n, 0, NULL));
        } else if (t->kind == T_VEC || type_is_numeric(t) || t->kind == T_BOOL || t->kind == T_F16) {
            int h = lw_new_host(L, HOST_PARAM, p->name, t, i, -1);
            ir->param_host[i] = h;
            env = lw_bind(L, env, p->binding, lv_expr(L, lw_host(L, h)));
        } else {
            lw_unsupported(L, p->range, "entry parameters of type %s are not supported by the compiled backends yet",
                        type_to_string(arena, t));
            return NULL;
        }
    }
    /* Sizes named by the parameters read the extents of the first array
     * that names them; the runtime checks that the others agree. */
    for (int i = 0; i < entry->size_binding_count; i++) {
        const Binding *b = entry->size_bindings[i];
        IrNode *n = ir->inputs[b->size_param];
        env = lw_bind(L, env, b, lv_expr(L, ir->axes[n->axes[b->size_dim]].extent));
    }
    LVal *result = lw_lower(L, entry->body, env);
    if (!L->failed)
        add_output(L, result, entry->body->range);
    if (!L->failed)
        lw_ops(L);
    return L->failed ? NULL : ir;
}
