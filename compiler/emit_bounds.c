/* emit_bounds.c: loops of the kernel's nest that may end before their
 * extent, from the program's own guards.
 *
 * A ray's sample loop runs over every slot to nsamples, and its samples
 * are guarded by their position: `if t < t_far && ... then sample else
 * nothing`, with t = t_near + (k + 1/2) step.  Such a guard is monotone in
 * the loop's index k: once false, false for every later k.  Where it is,
 * and where, with it false, an iteration computes the same from the same
 * accumulators whatever k is (nothing else it reads depends on k), the
 * iterations after the first one with the guard false that leaves every
 * accumulator bit for bit unchanged change nothing either (each computes
 * what that one did, from the same state); the loop ends there.  Exact,
 * whatever the operators, NaNs and signed zeros: the test is at run time
 * on the accumulators' bits, so the loop ends only where its remaining
 * iterations provably do nothing.
 *
 * Monotone: k, conversions of what is monotone, a monotone float plus or
 * minus an invariant, times an invariant that is >= 0 or over one that is
 * > 0 (checked at run time where not a constant: a negative step keeps
 * the whole loop); compared `<` or `<=` with an invariant.  Float rounding
 * is monotone, so these are monotone in float arithmetic too.  Integer
 * arithmetic (which wraps) is not taken.
 */
#include "emit.h"

typedef struct {
    Emit *E;
    int loop;                /* the kernel loop */
    int axis;                /* its axis (ir_find) */
    const IrExpr *guard;     /* while verifying: the comparison taken as false */
    const IrExpr **lets;     /* per variable: its let's value, while in scope */
    signed char *let_dep;    /* per variable: its value depends on k (given the guard), -1 unknown */
    LoopGuard *out;
    bool found;
} GuardCtx;

static bool in_loop(GuardCtx *c, const IrNode *n)
{
    const IrKernel *k = c->E->k;
    int pos = emit_node_pos(k, n);
    return pos >= 0 && k->place[pos] == c->loop;
}

static bool depends(GuardCtx *c, const IrExpr *e);

/* e is false when the guard is: the guard itself, or a conjunction with it */
static bool false_by_guard(GuardCtx *c, const IrExpr *e)
{
    if (!c->guard)
        return false;
    if (e == c->guard)
        return true;
    if (e->kind == X_BINARY && e->as.op.op == TOK_ANDAND)
        return false_by_guard(c, e->as.op.a) || false_by_guard(c, e->as.op.b);
    if (e->kind == X_LET)
        return false_by_guard(c, e->as.let.body);
    return false;
}

typedef struct {
    GuardCtx *c;
    bool dep;
} DepWalk;

static void dep_child(const IrExpr *e, void *ctx)
{
    DepWalk *w = ctx;
    if (!w->dep && depends(w->c, e))
        w->dep = true;
}

/* Whether e may differ between iterations of the loop (given the guard
 * false, when c->guard): it reads k, or a value computed in the loop
 * other than an accumulator, or what cannot be told. */
static bool depends(GuardCtx *c, const IrExpr *e)
{
    switch (e->kind) {
    case X_CONST: case X_HOST:
        return false;
    case X_AXIS:
        return ir_find(c->E->ir, e->as.axis) == c->axis;
    case X_VAR: {
        int v = e->as.var;
        return c->let_dep[v] != 0; /* unknown (-1): a variable not bound by a let seen here */
    }
    case X_LET: {
        int v = e->as.let.var;
        const IrExpr *outer = c->lets[v];
        signed char outer_dep = c->let_dep[v];
        c->let_dep[v] = (signed char)depends(c, e->as.let.value);
        c->lets[v] = e->as.let.value;
        bool d = depends(c, e->as.let.body);
        c->lets[v] = outer;
        c->let_dep[v] = outer_dep;
        return d;
    }
    case X_IF:
        if (false_by_guard(c, e->as.if_.cond))
            return depends(c, e->as.if_.else_);
        break;
    case X_BINARY:
        if (e->as.op.op == TOK_ANDAND && false_by_guard(c, e))
            return false; /* false, whatever else it reads */
        break;
    case X_LOOP:
        return true;
    case X_READ: case X_SAMPLE: case X_LOOKUP: {
        const IrNode *n = e->as.read.node;
        if (in_loop(c, n)) {
            if (n->kind == N_REDUCE || n->kind == N_SCAN || n->kind == N_EXSCAN)
                return false; /* an accumulator: the state, compared at run time */
            if (n->kind != N_MAP || n->materialised || !ir_is_identity_read(c->E->ir, e) || e->kind != X_READ)
                return true;
            return depends(c, n->value);
        }
        if (n->inlined && e->kind == X_READ && ir_is_identity_read(c->E->ir, e) && n->kind == N_MAP)
            return depends(c, n->value); /* recomputed here, as it is */
        if (n->inlined)
            return true; /* recomputed where read, at indices of its own: not followed */
        break; /* memory, or a value of the element: as its indices */
    }
    default:
        break;
    }
    DepWalk w = {c, false};
    ir_each_child(e, dep_child, &w);
    return w.dep;
}

static bool invariant(GuardCtx *c, const IrExpr *e)
{
    const IrExpr *saved = c->guard;
    c->guard = NULL;
    bool d = depends(c, e);
    c->guard = saved;
    return !d;
}

static bool is_float(const Type *t) { return t && (t->kind == T_F32 || t->kind == T_F64); }

/* Whether e is non-decreasing in k; the run-time conditions it needs are
 * added to the result (an invariant that must be >= 0, or > 0). */
static bool increasing(GuardCtx *c, const IrExpr *e, LoopGuard *g)
{
    switch (e->kind) {
    case X_AXIS:
        return ir_find(c->E->ir, e->as.axis) == c->axis;
    case X_VAR: {
        const IrExpr *v = c->lets[e->as.var];
        return v && increasing(c, v, g);
    }
    case X_CONVERT: {
        const IrExpr *a = e->as.math.args[0];
        TypeKind to = e->type->kind, from = a->type->kind;
        bool ints = (from == T_I32 || from == T_I64) && (to == T_I32 || to == T_I64 || is_float(e->type));
        bool floats = is_float(a->type) && is_float(e->type);
        return (ints || floats) && increasing(c, a, g);
    }
    case X_BINARY: {
        const IrExpr *a = e->as.op.a, *b = e->as.op.b;
        if (!is_float(e->type))
            return false;
        switch (e->as.op.op) {
        case TOK_PLUS:
            return (increasing(c, a, g) && (invariant(c, b) || increasing(c, b, g))) ||
                   (invariant(c, a) && increasing(c, b, g));
        case TOK_MINUS:
            return increasing(c, a, g) && invariant(c, b);
        case TOK_STAR: case TOK_SLASH: {
            bool strict = e->as.op.op == TOK_SLASH;
            const IrExpr *factor = NULL;
            if (increasing(c, a, g) && invariant(c, b))
                factor = b;
            else if (!strict && invariant(c, a) && increasing(c, b, g))
                factor = a;
            if (!factor)
                return false;
            if (factor->kind == X_CONST)
                return strict ? factor->as.c.f > 0 : factor->as.c.f >= 0;
            if (g->npre >= LOOP_GUARD_MAX_PRE)
                return false;
            g->pre[g->npre] = factor;
            g->pre_strict[g->npre++] = strict;
            return true;
        }
        default:
            return false;
        }
    }
    default:
        return false;
    }
}

/* the guard's comparison: true while k is below a bound, then false */
static bool monotone_guard(GuardCtx *c, const IrExpr *e, LoopGuard *g)
{
    if (e->kind != X_BINARY)
        return false;
    TokenKind op = e->as.op.op;
    const IrExpr *lo = NULL, *hi = NULL;
    if (op == TOK_LT || op == TOK_LE)
        lo = e->as.op.a, hi = e->as.op.b;
    else if (op == TOK_GT || op == TOK_GE)
        lo = e->as.op.b, hi = e->as.op.a;
    else
        return false;
    g->npre = 0;
    return invariant(c, hi) && increasing(c, lo, g);
}

static bool inert_loop(GuardCtx *c, const IrExpr *guard);

typedef struct {
    GuardCtx *c;
    int depth;
    bool found;
} ReadWalk;

static bool reads(GuardCtx *c, const IrExpr *e, int depth);

static void read_child(const IrExpr *e, void *ctx)
{
    ReadWalk *w = ctx;
    if (!w->found && reads(w->c, e, w->depth))
        w->found = true;
}

/* Whether e (and the lets it reads) reads memory or loops: the guard is
 * computed where the loop opens, where such a read might be one the
 * element would not have made (an error for an empty array) */
static bool reads(GuardCtx *c, const IrExpr *e, int depth)
{
    if (depth > 64)
        return true;
    /* (a read at the element's own indices is in range: no error to make) */
    if (e->kind == X_READ && ir_is_identity_read(c->E->ir, e) && !in_loop(c, e->as.read.node))
        return false;
    if (e->kind == X_READ || e->kind == X_SAMPLE || e->kind == X_LOOKUP || e->kind == X_LOOP)
        return true;
    if (e->kind == X_VAR) {
        const IrExpr *v = c->lets[e->as.var];
        return v && reads(c, v, depth + 1);
    }
    ReadWalk w = {c, depth, false};
    ir_each_child(e, read_child, &w);
    return w.found;
}

/* candidates: the conjuncts of if conditions and of && */
static void find_in(GuardCtx *c, const IrExpr *e);

typedef struct {
    GuardCtx *c;
} FindWalk;

static void find_child(const IrExpr *e, void *ctx) { find_in(((FindWalk *)ctx)->c, e); }

static void try_candidate(GuardCtx *c, const IrExpr *e)
{
    if (c->found)
        return;
    if (e->kind == X_BINARY && e->as.op.op == TOK_ANDAND) {
        try_candidate(c, e->as.op.a);
        try_candidate(c, e->as.op.b);
        return;
    }
    LoopGuard g = {0};
    if (monotone_guard(c, e, &g) && !reads(c, e, 0) && inert_loop(c, e)) {
        for (int i = 0; i < g.npre; i++)
            if (reads(c, g.pre[i], 0))
                return;
        /* the lets in scope, for printing the guard where the loop opens */
        for (int v = 0; v < c->E->ir->nvars; v++)
            if (c->lets[v]) {
                if (g.nlets >= LOOP_GUARD_MAX_LETS)
                    return;
                g.let_vars[g.nlets] = v;
                g.let_values[g.nlets++] = c->lets[v];
            }
        g.guard = e;
        *c->out = g;
        c->found = true;
    }
}

static void find_in(GuardCtx *c, const IrExpr *e)
{
    if (c->found)
        return;
    if (e->kind == X_LET) {
        int v = e->as.let.var;
        const IrExpr *outer = c->lets[v];
        signed char outer_dep = c->let_dep[v];
        find_in(c, e->as.let.value);
        c->let_dep[v] = (signed char)depends(c, e->as.let.value);
        c->lets[v] = e->as.let.value;
        find_in(c, e->as.let.body);
        c->lets[v] = outer;
        c->let_dep[v] = outer_dep;
        return;
    }
    if (e->kind == X_IF)
        try_candidate(c, e->as.if_.cond);
    if (e->kind == X_READ && e->as.read.node->inlined && e->as.read.node->kind == N_MAP &&
        ir_is_identity_read(c->E->ir, e))
        find_in(c, e->as.read.node->value); /* a map recomputed here, as it is */
    FindWalk w = {c};
    ir_each_child(e, find_child, &w);
}

/* With `guard` false, every value of the loop the same in each iteration
 * but for the accumulators, and nothing stored per iteration. */
static bool inert_loop(GuardCtx *c, const IrExpr *guard)
{
    const IrKernel *k = c->E->k;
    const IrExpr *saved = c->guard;
    c->guard = guard;
    bool ok = true;
    for (int i = 0; i < k->nnodes && ok; i++) {
        const IrNode *n = k->nodes[i];
        if (k->place[i] != c->loop)
            continue;
        if (n->materialised && n->kind != N_REDUCE)
            ok = false; /* stored at every k */
        else if (n->kind == N_REDUCE || n->kind == N_SCAN || n->kind == N_EXSCAN || n->kind == N_MAP)
            ok = !depends(c, n->value);
        else
            ok = false;
    }
    c->guard = saved;
    return ok;
}

bool emit_loop_guard(Emit *E, int loop, LoopGuard *out)
{
    const IrKernel *k = E->k;
    const IrProgram *ir = E->ir;
    *out = (LoopGuard){0};
    for (int l = 0; l < k->nloops; l++)
        if (k->loops[l].parent == loop)
            return false; /* a loop inside: its own iterations are not followed */
    for (int i = 0; i < k->nnodes; i++) {
        const IrNode *n = k->nodes[i];
        if (k->place[i] != loop)
            continue;
        /* pairwise folds keep levels besides the accumulator */
        if (n->kind == N_REDUCE && ir->options.pairwise && !n->stops_early)
            return false;
        if (n->kind != N_MAP && n->kind != N_REDUCE && n->kind != N_SCAN && n->kind != N_EXSCAN)
            return false;
    }
    GuardCtx c = {.E = E, .loop = loop, .axis = ir_find(ir, k->loops[loop].axis), .out = out};
    c.lets = calloc((size_t)ir->nvars + 1, sizeof *c.lets);
    c.let_dep = malloc((size_t)ir->nvars + 1);
    if (!c.lets || !c.let_dep)
        dsl_out_of_memory();
    memset(c.let_dep, -1, (size_t)ir->nvars + 1);
    for (int i = 0; i < k->nnodes && !c.found; i++)
        if (k->place[i] == loop && k->nodes[i]->value)
            find_in(&c, k->nodes[i]->value);
    free(c.lets);
    free(c.let_dep);
    return c.found;
}
