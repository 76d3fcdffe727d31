/* lower_loop.c: sequential loops.
 *
 * A loop whose state holds no array is an expression (X_LOOP), run in the
 * code of whatever element needs it.  A loop with array state at the top
 * level is a host loop (IrLoop) over the kernels of its body, unless its
 * body is one map over the state's shape that reads the state only at its
 * own element: then the loop moves inside the map (loop-map interchange),
 * one map of per-element loops, which is how the array-of-rays renderer
 * becomes one kernel.  Interchange is decided here, as the body is lowered,
 * because it needs what only lowering knows: which nodes the body made and
 * the variables the rewritten step binds.
 */
#include "lower.h"

/* A loop whose state holds no array is an expression: a sequential loop in
 * the code of whatever element needs it. */
static LVal *lower_scalar_loop(Lower *L, const Expr *e, Env *env, LVal *init, IrExpr *count)
{
    Type *st = e->as.loop.init->type;
    int state = lw_new_var(L, "state", st, NULL);
    int index = lw_new_var(L, e->as.loop.index_name, TYPE_I32, NULL);
    int first_var = L->ir->nvars;
    int nodes_before = L->ir->nnodes;
    Env *inner = lw_bind_pattern(L, env, e->as.loop.state, lv_expr(L, lw_var(L, state)), st);
    inner = lw_bind(L, inner, e->as.loop.index, lv_expr(L, lw_var(L, index)));
    L->scalar_loops++;
    IrExpr *body = lw_scalar(L, e->as.loop.body, inner);
    L->scalar_loops--;
    if (L->failed)
        return NULL;
    if (L->ir->nnodes != nodes_before) {
        lw_unsupported(L, e->range, "array operations inside a loop over scalar state are not supported by the "
                                 "compiled backends yet");
        return NULL;
    }
    IrExpr *loop = lw_mk(L, X_LOOP, st, e->range);
    loop->as.loop.state = state;
    loop->as.loop.index = index;
    loop->as.loop.init = init->expr;
    loop->as.loop.count = count;
    loop->as.loop.body = lw_close_over(L, body, first_var);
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
            return lw_var(L, index_var);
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
                return lw_var(L, state_var);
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

static void find_host(const IrExpr *e, void *ctx)
{
    int *want = ctx;
    if (e->kind == X_HOST && e->as.host == want[0])
        want[1] = 1;
    ir_each_child(e, find_host, ctx);
}

static bool reads_host(const IrExpr *e, int host)
{
    int want[2] = {host, 0};
    find_host(e, want);
    return want[1];
}

static LVal *make_state_node(Lower *L, const LVal *init, Range where)
{
    IrNode *s = lw_new_node(L, N_INPUT, init->node->elem, where);
    s->name = "state";
    int rest = lw_view_rank(init);
    s->naxes = rest;
    for (int d = 0; d < rest; d++)
        s->axes[d] = lw_new_axis(L, lw_view_extent(L, init, d));
    return lv_view(L, s, 0, NULL);
}

/* A value as a node of its own (materialisable) over exactly its axes. */
IrNode *lw_as_node(Lower *L, LVal *v, Range where)
{
    v = lw_as_view(L, v, where);
    if (L->failed)
        return NULL;
    if (v->kind != LV_VIEW) {
        lw_unsupported(L, where, "loop state must be arrays or scalars, not both");
        return NULL;
    }
    LVal *r = lw_result_view(L, v, 0, where, NULL);
    return r ? r->node : NULL;
}

LVal *lw_loop(Lower *L, const Expr *e, Env *env)
{
    LVal *init = lw_lower(L, e->as.loop.init, env);
    IrExpr *count = lw_scalar(L, e->as.loop.count, env);
    if (L->failed)
        return NULL;
    if (init->kind == LV_EXPR)
        return lower_scalar_loop(L, e, env, init, count);
    if (L->nctx != 0 || L->scalar_loops) {
        lw_unsupported(L, e->range, "a loop with array state inside a map is not supported by the compiled "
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
            loop->init[i] = lw_as_node(L, inits[i], e->as.loop.init->range);
        if (L->failed)
            return NULL;
        if (loop->init[i]->naxes == 0) {
            lw_unsupported(L, e->range, "loop state mixing arrays and scalars is not supported by the compiled "
                                     "backends yet");
            return NULL;
        }
    }
    IrProgram *ir = L->ir;
    GROW(ir->loops, ir->nloops, ir->loops_cap);
    ir->loops[ir->nloops++] = loop;
    int saved_loop = L->loop;
    L->loop = loop->id;
    loop->index_host = lw_new_host(L, HOST_LOOP, e->as.loop.index_name, TYPE_I32, -1, -1);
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
    Env *inner = lw_bind_pattern(L, env, e->as.loop.state, state, e->as.loop.init->type);
    inner = lw_bind(L, inner, e->as.loop.index, lv_expr(L, lw_host(L, loop->index_host)));
    LVal *body = lw_lower(L, e->as.loop.body, inner);
    if (L->failed)
        return NULL;
    LVal **results = nstate == 1 ? &body : body->items;
    if (nstate > 1 && body->kind != LV_TUPLE) {
        lw_unsupported(L, e->range, "the loop body must return a tuple of arrays");
        return NULL;
    }
    /* Interchange: one array of state, the body one map node over the
     * state's shape that reads the state only at its own element. */
    IrNode *r = nstate == 1 && body->kind == LV_VIEW && body->count == 0 ? body->node : NULL;
    bool swap = r && r->kind == N_MAP && ir->nnodes == body_first + 1 && r->naxes == loop->state[0]->naxes;
    for (int d = 0; swap && d < r->naxes; d++)
        swap = lw_same_extent(ir, ir->axes[ir_find(ir, r->axes[d])].extent,
                             ir->axes[ir_find(ir, loop->state[0]->axes[d])].extent);
    if (!swap) {
        loop->host_reason = nstate > 1 ? "its state is a tuple of arrays"
                            : !r || r->kind != N_MAP ? "its body does not end in one map over the state"
                            : ir->nnodes != body_first + 1 ? "its body makes more than one array per iteration"
                                                            : "its body's map is not over the state's shape";
        loop->reason_at = e->as.loop.body->range;
    }
    /* a zip's extent check that reads the loop's index must run per
     * iteration, which only a host loop does */
    for (int c = 0; swap && c < ir->nchecks; c++)
        if (ir->checks[c].loop == loop->id &&
            (reads_host(ir->checks[c].first, loop->index_host) || reads_host(ir->checks[c].other, loop->index_host))) {
            swap = false;
            loop->host_reason = "the lengths its body zips depend on the loop index";
            loop->reason_at = ir->checks[c].range;
        }
    if (swap) {
        IrNode *s = loop->state[0];
        for (int d = 0; d < r->naxes; d++)
            lw_unify(L, r->axes[d], s->axes[d]);
        int state_var = lw_new_var(L, "state", r->elem, NULL);
        int index_var = lw_new_var(L, e->as.loop.index_name, TYPE_I32, NULL);
        bool ok = true;
        IrExpr *step = interchange_rewrite(L, r->value, s, state_var, loop->index_host, index_var, &ok);
        if (ok) {
            for (int d = 0; d < r->naxes; d++)
                lw_unify(L, r->axes[d], loop->init[0]->axes[d]);
            IrExpr *idx[IR_MAX_AXES];
            for (int d = 0; d < r->naxes; d++)
                idx[d] = lw_axis(L, r->axes[d]);
            IrExpr *x = lw_mk(L, X_LOOP, r->elem, e->range);
            x->as.loop.state = state_var;
            x->as.loop.index = index_var;
            x->as.loop.init = lw_read(L, loop->init[0], r->naxes, idx, e->range);
            x->as.loop.count = count;
            x->as.loop.body = step;
            r->kind = N_DEAD;
            s->kind = N_DEAD;
            L->loop = saved_loop;
            ir->nloops--;
            /* its zips' checks run before the map, if the loop runs at all */
            for (int c = 0; c < ir->nchecks; c++) {
                IrExtentCheck *ck = &ir->checks[c];
                if (ck->loop != loop->id)
                    continue;
                ck->loop = saved_loop;
                IrExpr *runs = lw_mk(L, X_BINARY, TYPE_BOOL, e->range);
                runs->as.op.op = TOK_GT;
                runs->as.op.a = count;
                runs->as.op.b = lw_int(L, 0, TYPE_I32);
                if (ck->when) {
                    IrExpr *both = lw_mk(L, X_BINARY, TYPE_BOOL, e->range);
                    both->as.op.op = TOK_ANDAND;
                    both->as.op.a = runs;
                    both->as.op.b = ck->when;
                    runs = both;
                }
                ck->when = runs;
            }
            IrNode *m = lw_new_node(L, N_MAP, r->elem, e->range);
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
        loop->result[i] = lw_as_node(L, results[i], e->range);
        if (L->failed)
            return NULL;
        if (loop->result[i]->kind == N_INPUT || loop->result[i]->loop != loop->id) {
            /* the body returned a state or outer array unchanged: copy it */
            IrNode *src = loop->result[i];
            IrNode *c = lw_new_node(L, N_MAP, src->elem, e->range);
            c->naxes = src->naxes;
            IrExpr *idx[IR_MAX_AXES];
            for (int d = 0; d < src->naxes; d++) {
                c->axes[d] = lw_new_axis(L, ir->axes[src->axes[d]].extent);
                idx[d] = lw_axis(L, c->axes[d]);
            }
            c->value = lw_read(L, src, src->naxes, idx, e->range);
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

