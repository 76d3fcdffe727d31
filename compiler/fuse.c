/* fuse.c: grouping IR nodes into kernels, and the plan of steps.
 *
 * Nodes are visited in order (producers before consumers).  A node joins
 * the kernel of its latest producer, or else the latest kernel over the
 * same parallel axes (horizontal fusion), when every value it reads from
 * that kernel can be had in registers where it is computed:
 *   - an element read at the consumer's own index (vertical fusion; a
 *     broadcast of an outer value counts), never a gather from neighbours;
 *   - not the result of a reduction over the kernel's parallel axes (that
 *     needs every element first: a barrier);
 *   - an inner value visible at the consumer's place in the loop nest, or
 *     a map that can be recomputed there.
 * Otherwise it starts a new kernel, and what it reads from earlier kernels
 * is materialised in memory; each such boundary is recorded with the reason.
 */
#include "compiler.h"

#include <stdio.h>
#include <string.h>

typedef struct {
    IrProgram *ir;
    CompileOptions options;
    int cap;          /* kernels allocated */
    int *open;        /* per kernel: the open loop path */
    int *nopen;
    int *node_pos;    /* per node id: position in its kernel */
    char reason[300];
} Fuse;

static void grow_kernels(Fuse *F)
{
    IrProgram *ir = F->ir;
    if (ir->nkernels < F->cap)
        return;
    int cap = F->cap ? 2 * F->cap : 16;
    IrKernel **k = arena_alloc(ir->arena, sizeof *k * (size_t)cap);
    int *open = arena_alloc(ir->arena, sizeof(int) * IR_MAX_AXES * (size_t)cap);
    int *nopen = arena_alloc(ir->arena, sizeof(int) * (size_t)cap);
    if (F->cap) {
        memcpy(k, ir->kernels, sizeof *k * (size_t)F->cap);
        memcpy(open, F->open, sizeof(int) * IR_MAX_AXES * (size_t)F->cap);
        memcpy(nopen, F->nopen, sizeof(int) * (size_t)F->cap);
    }
    ir->kernels = k;
    F->open = open;
    F->nopen = nopen;
    F->cap = cap;
}

static int iteration_axes(const IrNode *n, int *out)
{
    memcpy(out, n->axes, sizeof(int) * (size_t)n->naxes);
    int count = n->naxes;
    if (n->kind == N_REDUCE)
        out[count++] = n->red_axis;
    if (n->kind == N_HIST || n->kind == N_SCATTER || n->kind == N_FILTER) { /* over the positions, not the result */
        out[0] = n->red_axis;
        count = 1;
    }
    return count;
}

static bool in_par(const IrProgram *ir, const IrKernel *k, int axis)
{
    for (int i = 0; i < k->npar; i++)
        if (ir_find(ir, k->par[i]) == ir_find(ir, axis))
            return true;
    return false;
}

static bool parallel_reduce(const IrProgram *ir, const IrKernel *k, const IrNode *n)
{
    return n->kind == N_REDUCE && in_par(ir, k, n->red_axis);
}

static bool parallel_scan(const IrProgram *ir, const IrKernel *k, const IrNode *n)
{
    return (n->kind == N_SCAN || n->kind == N_EXSCAN) && in_par(ir, k, n->red_axis);
}

static bool is_hist(const IrNode *n)
{
    return n->kind == N_HIST || n->kind == N_SCATTER || n->kind == N_SORT || n->kind == N_FILTER;
}

/* A scalar whose value is an extent (a HOST_DATA slot's node other than a
 * filter): the runtime reads it back once its kernel has run. */
static bool sizes_extent(const IrProgram *ir, const IrNode *n)
{
    if (n->kind == N_FILTER)
        return false;
    for (int h = 0; h < ir->nhosts; h++)
        if (ir->hosts[h].kind == HOST_DATA && ir->hosts[h].node == n)
            return true;
    return false;
}

/* The latest node whose number kept (a HOST_DATA slot) n depends on: in its
 * value or in the extents it iterates; NULL for none. */
typedef struct {
    const IrProgram *ir;
    const IrNode *latest;
} Producer;

/* the node of each HOST_DATA slot e reads (through variables' definitions
 * too): the one in the latest kernel */
static void later_producer(const IrExpr *e, void *ctx)
{
    Producer *P = ctx;
    if (e->kind == X_HOST && P->ir->hosts[e->as.host].kind == HOST_DATA) {
        const IrNode *p = P->ir->hosts[e->as.host].node;
        if (!P->latest || p->kernel > P->latest->kernel)
            P->latest = p;
    }
    if (e->kind == X_VAR && P->ir->vars[e->as.var].def)
        later_producer(P->ir->vars[e->as.var].def, ctx);
    ir_each_child(e, later_producer, ctx);
}

static const IrNode *data_producer(const IrProgram *ir, const IrNode *n)
{
    Producer P = {ir, NULL};
    if (n->value)
        later_producer(n->value, &P);
    int it[IR_MAX_AXES + 1];
    int count = iteration_axes(n, it);
    for (int i = 0; i < count; i++)
        later_producer(ir->axes[ir_find(ir, it[i])].extent, &P);
    return P.latest;
}

/* The kernel already holds work over its whole parallel space that ends in
 * its own phase (a reduce over every element, a scan, a histogram or a
 * scatter), which one kernel cannot combine with another such. */
static bool whole_pool_work(const IrProgram *ir, const IrKernel *k, const IrNode *except)
{
    if (k->scan || k->hist)
        return true;
    for (int i = 0; i < k->nnodes; i++)
        if (k->nodes[i] != except && parallel_reduce(ir, k, k->nodes[i]))
            return true;
    return false;
}

/* ---- reads ---- */


/* A map whose element is a few operations on its indices and on input
 * arrays (iota, replicate, a broadcast constant): a gather from it is
 * cheaper recomputed than read back from memory.  With costly_math, a call
 * of exp, log, pow or a trigonometric function alone is more than a few. */
typedef struct {
    int size;
    bool reads;
    bool costly_math;
} Measure;

bool ir_costly_builtin(Builtin fn)
{
    switch (fn) {
    case BUILTIN_EXP: case BUILTIN_EXP2: case BUILTIN_EXPM1: case BUILTIN_LOG: case BUILTIN_LOG2:
    case BUILTIN_LOG1P: case BUILTIN_POW: case BUILTIN_SIN: case BUILTIN_COS: case BUILTIN_TAN:
    case BUILTIN_ASIN: case BUILTIN_ACOS: case BUILTIN_ATAN: case BUILTIN_ATAN2:
        return true;
    default:
        return false;
    }
}

static void measure(const IrExpr *e, void *ctx)
{
    Measure *m = ctx;
    switch (e->kind) {
    case X_READ: { /* its indices are not counted, but what they read is */
        m->size++;
        /* a scalar (a reduce's result) is one value for every element, in
         * a register, not a read per element */
        if (e->as.read.node->kind != N_INPUT && !e->as.read.node->inlined && e->as.read.node->naxes > 0)
            m->reads = true;
        Measure inner = {0, false, m->costly_math};
        for (int i = 0; i < e->as.read.count; i++)
            measure(e->as.read.idx[i], &inner);
        m->reads |= inner.reads;
        return;
    }
    case X_SAMPLE: case X_LOOKUP: case X_LOOP: case X_OPCALL:
        m->size += 100;
        m->reads = true;
        return;
    case X_MATH:
        m->size += m->costly_math && ir_costly_builtin(e->as.math.fn) ? 100 : 1;
        ir_each_child(e, measure, ctx);
        return;
    default:
        m->size++;
        ir_each_child(e, measure, ctx);
    }
}

bool ir_cheap_map(const IrProgram *ir, const IrNode *n)
{
    if (n->kind != N_MAP)
        return false;
    Measure m = {0, false, ir->options.costly_math};
    if (n->value)
        measure(n->value, &m);
    return !m.reads && m.size <= 12;
}

/* ---- placing a node in a kernel's loop nest ---- */

typedef struct {
    Fuse *F;
    IrKernel *k;
    IrNode *n;
    int path[IR_MAX_AXES]; /* the loops the node is computed in */
    int npath;
    int trunc;
    bool ok;
    int depth; /* recursion through recomputed maps */
} Place;

static int loop_depth_on_open(Fuse *F, const IrKernel *k, int loop)
{
    const int *open = F->open + IR_MAX_AXES * k->id;
    for (int d = 0; d < F->nopen[k->id]; d++)
        if (open[d] == loop)
            return d;
    return -1;
}

static bool on_path(const IrKernel *k, int loop, const int *path, int npath)
{
    if (loop < 0)
        return true;
    for (int d = 0; d < npath; d++)
        if (path[d] == loop)
            return true;
    (void)k;
    return false;
}

static bool in_kernel(const IrNode *x, const IrKernel *k)
{
    return x->kind != N_INPUT && x->kernel == k->id;
}

static void fail(Place *P, const char *fmt, const IrNode *x)
{
    if (!P->ok)
        return;
    P->ok = false;
    char name[80];
    if (x->name)
        snprintf(name, sizeof name, "'%s'", x->name);
    else
        snprintf(name, sizeof name, "node %d", x->id);
    snprintf(P->F->reason, sizeof P->F->reason, fmt, name);
}

/* First pass: which open loops must close before the node (it needs a
 * reduction accumulated in them), and whether its reads are fusable. */
static void check_read(const IrExpr *r, void *ctx)
{
    Place *P = ctx;
    const IrNode *x = r->as.read.node;
    Fuse *F = P->F;
    if (x->inlined && P->depth < 64) {
        /* recomputed here: what it reads (inputs, other inlined maps, and
         * scalars such as a reduce's result) is read here */
        P->depth++;
        ir_each_read(x->value, check_read, P);
        P->depth--;
        return;
    }
    if (x->inlined || !in_kernel(x, P->k))
        return;
    bool identity = r->kind == X_READ && ir_is_identity_read(F->ir, r);
    if (!identity && r->kind == X_READ && ir_cheap_map(F->ir, x)) {
        /* recomputed at the gathered index, like an inlined function */
        P->depth++;
        ir_each_read(x->value, check_read, P);
        P->depth--;
        return;
    }
    if (!identity) {
        fail(P, "it gathers elements of %s at other indices than its own, so they must all exist in memory "
                "first", x);
        return;
    }
    if (parallel_reduce(F->ir, P->k, x) && !F->options.wrong_barrier_fusion) {
        fail(P, "it needs the complete result of the reduction %s over every element (a barrier)", x);
        return;
    }
    if (is_hist(x)) {
        fail(P, x->kind == N_HIST      ? "it needs the complete histogram %s (a barrier)"
                : x->kind == N_SORT ? "it needs the sorted array %s (a barrier)"
                : x->kind == N_FILTER ? "it needs the complete result of the filter %s (a barrier)"
                                    : "it needs the complete result of the scatter %s (a barrier)", x);
        return;
    }
    if (parallel_scan(F->ir, P->k, x) && parallel_scan(F->ir, P->k, P->n)) {
        fail(P, "it is a second scan over the whole array that depends on the scan %s", x);
        return;
    }
    int pl = P->k->place[P->F->node_pos[x->id]];
    if (x->kind == N_REDUCE && pl >= 0) {
        int d = loop_depth_on_open(F, P->k, pl);
        if (d >= 0 && d < P->trunc)
            P->trunc = d;
    }
    if (x->kind == N_MAP && P->depth < 64) {
        /* it may be recomputed: its own reads count too */
        P->depth++;
        ir_each_read(x->value, check_read, P);
        P->depth--;
    }
}

/* Second pass, once the path is known: every value read is visible there
 * or recomputable. */
static void check_visible(const IrExpr *r, void *ctx)
{
    Place *P = ctx;
    const IrNode *x = r->as.read.node;
    if (P->ok && x->inlined && P->depth < 64) {
        P->depth++;
        ir_each_read(x->value, check_visible, P);
        P->depth--;
        return;
    }
    if (!P->ok || x->inlined || !in_kernel(x, P->k))
        return;
    IrKernel *k = P->k;
    int pl = k->place[P->F->node_pos[x->id]];
    if (x->kind == N_REDUCE) {
        if (parallel_reduce(P->F->ir, k, x))
            return;
        int parent = k->loops[pl].parent;
        if (!on_path(k, parent, P->path, P->npath) || on_path(k, pl, P->path, P->npath))
            fail(P, "the reduction %s is not complete where it is needed", x);
        return;
    }
    if (on_path(k, pl, P->path, P->npath))
        return;
    if (x->kind == N_MAP && P->depth < 64) {
        P->depth++;
        ir_each_read(x->value, check_visible, P);
        P->depth--;
        return;
    }
    fail(P, "it needs the scan %s again after the loop that computed it ended", x);
}

static void add_loop(IrProgram *ir, IrKernel *k, int axis, int parent, int depth)
{
    KernelLoop *grown = arena_alloc(ir->arena, sizeof *grown * (size_t)(k->nloops + 1));
    if (k->nloops)
        memcpy(grown, k->loops, sizeof *grown * (size_t)k->nloops);
    grown[k->nloops++] = (KernelLoop){axis, parent, depth};
    k->loops = grown;
}

/* The parallel axes of the nest a node was made in: a kernel holds only
 * nodes of one nest. */
static int effective_par(const IrNode *n, int *par)
{
    if (n->npar == 0 && n->kind == N_MAP) {
        memcpy(par, n->axes, sizeof(int) * (size_t)n->naxes);
        return n->naxes;
    }
    memcpy(par, n->par, sizeof(int) * (size_t)n->npar);
    return n->npar;
}

static bool try_place(Fuse *F, IrKernel *k, IrNode *n, bool commit)
{
    IrProgram *ir = F->ir;
    Place P = {.F = F, .k = k, .n = n, .ok = true};
    int it[IR_MAX_AXES + 1];
    int nit = iteration_axes(n, it);
    if (n->loop != k->loop) {
        snprintf(F->reason, sizeof F->reason, "it runs in a different loop");
        return false;
    }
    const IrNode *counted = data_producer(ir, n);
    if (counted && counted->kernel == k->id) {
        snprintf(F->reason, sizeof F->reason, "it needs the number of elements the filter %s%s%s keeps, known only "
                 "after its kernel", counted->name ? "'" : "", counted->name ? counted->name : "", counted->name ? "'" : "");
        return false;
    }
    P.trunc = F->nopen[k->id];
    ir_each_read(n->value, check_read, &P); /* a gather is the first reason to give */
    if (!P.ok)
        return false;
    int par[IR_MAX_AXES];
    int npar = effective_par(n, par);
    bool same = npar == k->npar && nit >= k->npar;
    for (int i = 0; same && i < npar; i++)
        same = ir_find(ir, par[i]) == ir_find(ir, k->par[i]);
    if (!same) {
        snprintf(F->reason, sizeof F->reason, "it is computed over a different parallel index space");
        return false;
    }
    for (int i = 0; i < k->npar; i++)
        if (ir_find(ir, it[i]) != ir_find(ir, k->par[i])) {
            snprintf(F->reason, sizeof F->reason, "it iterates over a different index space");
            return false;
        }
    if (parallel_scan(ir, k, n) && k->scan) {
        snprintf(F->reason, sizeof F->reason, "the kernel already scans the whole array once");
        return false;
    }
    if ((is_hist(n) && whole_pool_work(ir, k, n)) ||
        (k->hist && (parallel_scan(ir, k, n) || parallel_reduce(ir, k, n)))) {
        snprintf(F->reason, sizeof F->reason, "the kernel already %s over the whole array",
                 k->hist ? "makes a histogram, a scatter or a sort" : "reduces or scans");
        return false;
    }
    /* the path: reuse open loops over the same axes, then open new ones */
    const int *open = F->open + IR_MAX_AXES * k->id;
    int inner = nit - k->npar;
    int reuse = 0;
    while (reuse < inner && reuse < P.trunc && ir_find(ir, k->loops[open[reuse]].axis) == ir_find(ir, it[k->npar + reuse]))
        reuse++;
    for (int d = 0; d < reuse; d++)
        P.path[d] = open[d];
    int first_new = k->nloops;
    for (int d = reuse; d < inner; d++)
        P.path[d] = first_new + (d - reuse);
    P.npath = inner;
    /* check visibility against the would-be loops */
    int saved = k->nloops;
    KernelLoop *saved_loops = k->loops;
    for (int d = reuse; d < inner; d++)
        add_loop(ir, k, it[k->npar + d], d ? P.path[d - 1] : -1, d);
    k->place[F->node_pos[n->id]] = inner ? P.path[inner - 1] : -1;
    ir_each_read(n->value, check_visible, &P);
    if (!P.ok || !commit) {
        k->nloops = saved;
        k->loops = saved_loops;
        return P.ok;
    }
    int *o = F->open + IR_MAX_AXES * k->id;
    for (int d = 0; d < inner; d++)
        o[d] = P.path[d];
    F->nopen[k->id] = inner;
    if (parallel_scan(ir, k, n))
        k->scan = n;
    if (is_hist(n))
        k->hist = n;
    return true;
}

static void append_node(IrProgram *ir, IrKernel *k, IrNode *n, Fuse *F)
{
    IrNode **nodes = arena_alloc(ir->arena, sizeof *nodes * (size_t)(k->nnodes + 1));
    int *place = arena_alloc(ir->arena, sizeof(int) * (size_t)(k->nnodes + 1));
    if (k->nnodes) {
        memcpy(nodes, k->nodes, sizeof *nodes * (size_t)k->nnodes);
        memcpy(place, k->place, sizeof(int) * (size_t)k->nnodes);
    }
    F->node_pos[n->id] = k->nnodes;
    nodes[k->nnodes] = n;
    place[k->nnodes] = -1;
    k->nodes = nodes;
    k->place = place;
    k->nnodes++;
    n->kernel = k->id;
}

static bool join(Fuse *F, IrKernel *k, IrNode *n)
{
    append_node(F->ir, k, n, F);
    if (try_place(F, k, n, true))
        return true;
    k->nnodes--;
    n->kernel = -1;
    return false;
}

static IrKernel *new_kernel(Fuse *F, IrNode *n)
{
    IrProgram *ir = F->ir;
    grow_kernels(F);
    IrKernel *k = arena_alloc(ir->arena, sizeof *k);
    k->id = ir->nkernels;
    k->loop = n->loop;
    k->npar = effective_par(n, k->par);
    ir->kernels[ir->nkernels++] = k;
    F->nopen[k->id] = 0;
    append_node(ir, k, n, F);
    if (!try_place(F, k, n, true)) {
        /* a node always fits a kernel of its own */
        F->nopen[k->id] = 0;
    }
    return k;
}

/* ---- boundaries and materialisation ---- */

typedef struct {
    Fuse *F;
    IrNode *consumer;
    const char *reason; /* why it is not in the kernel of `tried` */
    int tried;          /* the kernel it tried to join (its last producer's), -1 for none */
    bool no_fuse;
} Mark;

static void add_boundary(IrProgram *ir, IrNode *producer, IrNode *consumer, const char *reason)
{
    for (int i = 0; i < ir->nboundaries; i++)
        if (ir->boundaries[i].producer == producer && ir->boundaries[i].consumer == consumer)
            return;
    if (ir->nboundaries == ir->boundaries_cap) {
        int cap = ir->boundaries_cap ? 2 * ir->boundaries_cap : 16;
        IrBoundary *b = arena_alloc(ir->arena, sizeof *b * (size_t)cap);
        if (ir->nboundaries)
            memcpy(b, ir->boundaries, sizeof *b * (size_t)ir->nboundaries);
        ir->boundaries = b;
        ir->boundaries_cap = cap;
    }
    ir->boundaries[ir->nboundaries++] = (IrBoundary){producer, consumer, consumer->range,
                                                     arena_strndup(ir->arena, reason, strlen(reason))};
}

static void mark_read(const IrExpr *r, void *ctx)
{
    Mark *M = ctx;
    IrNode *x = r->as.read.node;
    if (x->inlined) /* what a recomputed map reads, its reader reads */
        ir_each_read(x->value, mark_read, M);
    if (x->kind == N_INPUT || x->inlined)
        return;
    if (x->kernel != M->consumer->kernel) {
        x->materialised = true;
        /* a producer in an earlier kernel than the one tried is in memory
         * whatever kept the consumer out of that one */
        const bool earlier = !M->no_fuse && M->tried >= 0 && x->kernel < M->tried;
        add_boundary(M->F->ir, x, M->consumer,
                     earlier ? "it is computed by an earlier kernel than the last one its reader reads from"
                             : M->reason);
    }
}

static int max_producer_kernel(const IrExpr *e);

typedef struct {
    int max;
} MaxK;

static void max_read(const IrExpr *r, void *ctx)
{
    MaxK *m = ctx;
    const IrNode *x = r->as.read.node;
    if (x->inlined)
        ir_each_read(x->value, max_read, m);
    if (x->kind != N_INPUT && !x->inlined && x->kernel > m->max)
        m->max = x->kernel;
}

static int max_producer_kernel(const IrExpr *e)
{
    MaxK m = {-1};
    ir_each_read(e, max_read, &m);
    return m.max;
}

static void mark_loop_nodes(IrProgram *ir)
{
    for (int i = 0; i < ir->nloops; i++) {
        IrLoop *l = ir->loops[i];
        for (int s = 0; s < l->nstate; s++) {
            if (l->init[s]->kind != N_INPUT)
                l->init[s]->materialised = true;
            l->result[s]->materialised = true;
        }
    }
}

/* ---- plan steps ---- */

static void loop_chain(const IrProgram *ir, int loop, int *chain, int *n)
{
    int tmp[64], c = 0;
    for (; loop >= 0 && c < 64; loop = ir->loops[loop]->parent)
        tmp[c++] = loop;
    *n = c;
    for (int i = 0; i < c; i++)
        chain[i] = tmp[c - 1 - i];
}

static PlanStep *push_step(Arena *arena, PlanStep **steps, int *count)
{
    PlanStep *grown = arena_alloc(arena, sizeof *grown * (size_t)(*count + 1));
    if (*count)
        memcpy(grown, *steps, sizeof *grown * (size_t)*count);
    *steps = grown;
    return &grown[(*count)++];
}

static void build_steps(IrProgram *ir)
{
    /* Steps are built as a tree by walking kernels in order and keeping the
     * chain of open loop steps. */
    for (int i = 0; i < ir->nkernels; i++) {
        IrKernel *k = ir->kernels[i];
        int chain[64], n;
        loop_chain(ir, k->loop, chain, &n);
        PlanStep **steps = &ir->steps;
        int *count = &ir->nsteps;
        for (int d = 0; d < n; d++) {
            PlanStep *last = *count ? &(*steps)[*count - 1] : NULL;
            if (!last || last->kind != PLAN_LOOP || last->loop->id != chain[d]) {
                last = push_step(ir->arena, steps, count);
                last->kind = PLAN_LOOP;
                last->loop = ir->loops[chain[d]];
            }
            steps = &last->steps;
            count = &last->nsteps;
        }
        PlanStep *s = push_step(ir->arena, steps, count);
        s->kind = PLAN_KERNEL;
        s->kernel = k;
    }
}

/* May the loop over an inner reduce stop at its operator's absorbing
 * element?  Only when nothing else in that loop is needed by anything but
 * this reduction: no other reduce or stored value in it, and no node of the
 * loop read from outside it. */
static bool loop_within(const IrKernel *k, int loop, int ancestor)
{
    for (int l = loop; l >= 0; l = k->loops[l].parent)
        if (l == ancestor)
            return true;
    return false;
}

typedef struct {
    const IrKernel *k;
    const bool *inside;
    const IrNode *target;
    const IrNode *reader;
    bool ok;
} Early;

static void early_read(const IrExpr *r, void *ctx)
{
    Early *c = ctx;
    const IrNode *x = r->as.read.node;
    for (int i = 0; i < c->k->nnodes; i++)
        if (c->k->nodes[i] == x && c->inside[i] && x != c->target) {
            /* read outside the loop (but by the reduce itself, whose
             * input it is): it would miss the iterations not run */
            for (int j = 0; j < c->k->nnodes; j++)
                if (c->k->nodes[j] == c->reader && !c->inside[j] && c->reader != c->target)
                    c->ok = false;
        }
}

static bool can_stop_early(const IrProgram *ir, const IrKernel *k, int pos)
{
    const IrNode *r = k->nodes[pos];
    if (r->kind != N_REDUCE || parallel_reduce(ir, k, r) || k->place[pos] < 0)
        return false;
    int op = ir_op_index(ir, r->op);
    if (op < 0 || ir->opinfo[op].nabsorb == 0)
        return false;
    int loop = k->place[pos];
    bool *inside = arena_alloc(ir->arena, sizeof(bool) * (size_t)k->nnodes);
    for (int i = 0; i < k->nnodes; i++) {
        inside[i] = i != pos && loop_within(k, k->place[i], loop);
        if (inside[i] && (k->nodes[i]->materialised || k->nodes[i]->kind == N_REDUCE))
            return false;
    }
    Early c = {k, inside, r, NULL, true};
    for (int i = 0; i < k->nnodes; i++) {
        c.reader = k->nodes[i];
        ir_each_read(k->nodes[i]->value, early_read, &c);
    }
    return c.ok;
}

static void find_filter_read(const IrExpr *e, void *ctx)
{
    const IrNode **target = ctx;
    if (e->as.read.node == *target)
        *target = NULL;
}

/* Whether anything reads a filter's result or returns it. */
static bool filter_read(const IrProgram *ir, const IrNode *f)
{
    for (int o = 0; o < ir->noutputs; o++)
        if (ir->outputs[o] == f)
            return true;
    for (int l = 0; l < ir->nloops; l++)
        for (int s = 0; s < ir->loops[l]->nstate; s++)
            if (ir->loops[l]->init[s] == f || ir->loops[l]->result[s] == f)
                return true;
    for (int i = 0; i < ir->nnodes; i++) {
        const IrNode *probe = f;
        if (ir->nodes[i]->kind != N_DEAD && ir->nodes[i]->value && ir->nodes[i] != f)
            ir_each_read(ir->nodes[i]->value, find_filter_read, &probe);
        if (!probe)
            return true;
    }
    return false;
}

static void choose_strategy(IrProgram *ir, IrKernel *k)
{
    k->strategy = STRAT_ELEMENTS;
    k->inner_axis = -1;
    if (k->nloops > 0) {
        k->strategy = STRAT_SEGMENTS;
        k->inner_axis = k->loops[0].axis;
    }
    for (int i = 0; i < k->nnodes; i++)
        if (parallel_reduce(ir, k, k->nodes[i])) {
            k->strategy = STRAT_REDUCE;
            k->nodes[i]->materialised = true;
        }
    if (k->scan)
        k->strategy = STRAT_SCAN;
    if (k->hist) {
        k->strategy = k->hist->kind == N_SORT ? STRAT_SORT : k->hist->kind == N_FILTER ? STRAT_FILTER : STRAT_HIST;
        /* a filter that only its count is needed of (len, a reduce of it
         * made a reduce over the positions) counts and writes nothing */
        k->hist->materialised = k->hist->kind != N_FILTER || filter_read(ir, k->hist);
    }
    for (int i = 0; i < k->nnodes; i++)
        if (can_stop_early(ir, k, i)) {
            k->nodes[i]->stops_early = true;
            k->early_exit = true;
        }
    /* One loop holding one reduce and maps that only it reads: each
     * segment can be split over the pool like a reduce of its own. */
    if (k->strategy == STRAT_SEGMENTS && k->nloops == 1) {
        IrNode *r = NULL;
        bool ok = true;
        for (int i = 0; i < k->nnodes && ok; i++) {
            const IrNode *n = k->nodes[i];
            if (k->place[i] < 0)
                continue;
            if (n->kind == N_REDUCE && !r && !n->stops_early)
                r = k->nodes[i];
            else if (n->kind != N_MAP || n->materialised)
                ok = false;
        }
        if (ok && r)
            k->split = r;
    }
}

static void mark_sampled(const IrExpr *r, void *ctx)
{
    bool *sampled = ctx;
    if (r->kind != X_READ)
        sampled[r->as.read.node->id] = true;
}

/* In-place loop state: every read of the state is an X_READ at the result's
 * own index (its axes, in order), made by the result or by a node of the
 * result's kernel that comes before it, none of them inlined elsewhere. */
typedef struct {
    const IrProgram *ir;
    const IrNode *state, *result, *reader;
    bool found, ok;
} InPlace;

static void in_place_read(const IrExpr *e, void *ctx)
{
    InPlace *c = ctx;
    if (e->as.read.node != c->state)
        return;
    c->found = true;
    const IrNode *r = c->result, *m = c->reader;
    if (e->kind != X_READ || m->inlined || m->kernel != r->kernel || e->as.read.count != r->naxes) {
        c->ok = false;
        return;
    }
    for (int i = 0; i < r->naxes; i++) {
        const IrExpr *x = e->as.read.idx[i];
        if (x->kind != X_AXIS || ir_find(c->ir, x->as.axis) != ir_find(c->ir, r->axes[i])) {
            c->ok = false;
            return;
        }
    }
}

static bool state_in_place(const IrProgram *ir, const IrLoop *loop, int s)
{
    const IrNode *r = loop->result[s];
    if (r->kind != N_MAP || !r->materialised || r->kernel < 0 || r->loop != loop->id || loop->state[s] == r)
        return false;
    const IrKernel *k = ir->kernels[r->kernel];
    int at = -1; /* the result's place in its kernel */
    for (int i = 0; i < k->nnodes; i++)
        if (k->nodes[i] == r)
            at = i;
    if (at < 0)
        return false;
    InPlace c = {ir, loop->state[s], r, NULL, false, true};
    for (int i = 0; i < ir->nnodes && c.ok; i++) {
        const IrNode *m = ir->nodes[i];
        if (m->kind == N_DEAD || !m->value)
            continue;
        c.reader = m;
        c.found = false;
        ir_each_read(m->value, in_place_read, &c);
        if (c.found && m != r) {
            /* a reader after the result in the kernel would see the new value */
            bool before = false;
            for (int j = 0; j < at; j++)
                before |= k->nodes[j] == m;
            c.ok = c.ok && before;
        }
    }
    return c.ok;
}

static void find_read(const IrExpr *e, void *ctx)
{
    const IrNode **target = ctx;
    if (e->as.read.node == *target)
        *target = NULL;
}

/* An in-place state's initial value can live in the result's buffer when it
 * is a map computed for the loop alone: read by no expression, no output,
 * and no other loop's initial value, state or result. */
static bool init_can_share(const IrProgram *ir, const IrLoop *loop, int s)
{
    const IrNode *init = loop->init[s];
    if (init->kind != N_MAP || !init->materialised || init->kernel < 0 || init->loop != loop->parent)
        return false;
    for (int i = 0; i < ir->noutputs; i++)
        if (ir->outputs[i] == init)
            return false;
    for (int l = 0; l < ir->nloops; l++)
        for (int t = 0; t < ir->loops[l]->nstate; t++)
            if ((ir->loops[l] != loop || t != s) && (ir->loops[l]->init[t] == init ||
                ir->loops[l]->state[t] == init || ir->loops[l]->result[t] == init))
                return false;
    for (int i = 0; i < ir->nnodes; i++) {
        const IrNode *probe = init;
        if (ir->nodes[i]->kind != N_DEAD && ir->nodes[i]->value)
            ir_each_read(ir->nodes[i]->value, find_read, &probe);
        if (!probe)
            return false;
    }
    return true;
}

static void mark_in_place(IrProgram *ir)
{
    for (int l = 0; l < ir->nloops; l++) {
        IrLoop *loop = ir->loops[l];
        loop->in_place = arena_alloc(ir->arena, sizeof(bool) * (size_t)(loop->nstate + 1));
        loop->init_shared = arena_alloc(ir->arena, sizeof(bool) * (size_t)(loop->nstate + 1));
        for (int s = 0; s < loop->nstate; s++) {
            loop->in_place[s] = state_in_place(ir, loop, s);
            loop->init_shared[s] = loop->in_place[s] && init_can_share(ir, loop, s);
        }
    }
}

static void any_read(const IrExpr *r, void *ctx)
{
    (void)r;
    *(bool *)ctx = true;
}

/* a map at the top level whose elements read no array: its kernel may run
 * before any other */
static bool reads_nothing(const IrProgram *ir, const IrNode *n)
{
    bool reads = false;
    if (n->kind != N_MAP || n->loop >= 0 || !n->value || data_producer(ir, n))
        return false;
    ir_each_read(n->value, any_read, &reads);
    /* nor do its extents (a size the program computes, iota(m)) */
    for (int d = 0; d < n->naxes && !reads; d++)
        ir_each_read(ir->axes[ir_find(ir, n->axes[d])].extent, any_read, &reads);
    return !reads;
}

void ir_fuse(IrProgram *ir)
{
    const CompileOptions options = ir->options;
    Fuse fuse_state = {.ir = ir, .options = options};
    Fuse *F = &fuse_state;
    F->node_pos = arena_alloc(ir->arena, sizeof(int) * (size_t)(ir->nnodes + 1));
    if (!options.no_fuse) {
        /* cheap maps that nothing needs in memory are recomputed where read;
         * sample and lookup read memory, so what they read stays there */
        bool *sampled = arena_alloc(ir->arena, sizeof(bool) * (size_t)(ir->nnodes + 1));
        for (int i = 0; i < ir->nnodes; i++)
            ir_each_read(ir->nodes[i]->value, mark_sampled, sampled);
        for (int i = 0; i < ir->nnodes; i++) {
            IrNode *n = ir->nodes[i];
            bool keep = false;
            for (int o = 0; o < ir->noutputs; o++)
                keep |= ir->outputs[o] == n;
            for (int l = 0; l < ir->nloops; l++)
                for (int s = 0; s < ir->loops[l]->nstate; s++)
                    keep |= ir->loops[l]->init[s] == n || ir->loops[l]->result[s] == n;
            keep |= sizes_extent(ir, n);
            if (!keep && !sampled[n->id] && ir_cheap_map(ir, n))
                n->inlined = true;
        }
    }
    /* Maps that read nothing (a const table, lowered where it is first
     * used) first, in kernels of their own: a node joins the kernel of its
     * latest producer, and a table read by a filter's predicate after the
     * map feeding the filter would otherwise be that producer, keeping the
     * map out of the filter's kernel. */
    for (int pass = 0; pass < 2; pass++)
    for (int i = 0; i < ir->nnodes; i++) {
        IrNode *n = ir->nodes[i];
        if (n->kind == N_INPUT || n->kind == N_DEAD || n->inlined)
            continue;
        if (reads_nothing(ir, n) != (pass == 0))
            continue;
        IrKernel *joined = NULL;
        const char *reason = "--no-fuse materialises every operation";
        char why[300] = "";
        int maxk = -1;
        if (!options.no_fuse) {
            maxk = max_producer_kernel(n->value);
            const IrNode *counted = data_producer(ir, n);
            if (counted && counted->kernel > maxk)
                maxk = counted->kernel; /* after the kernel that counts */
            if (maxk >= 0) {
                IrKernel *k = ir->kernels[maxk];
                if (join(F, k, n))
                    joined = k;
                else
                    snprintf(why, sizeof why, "%.250s", F->reason);
            }
            if (!joined) {
                /* horizontal: the latest later kernel over the same space */
                for (int j = ir->nkernels - 1; j > maxk && !joined; j--) {
                    IrKernel *k = ir->kernels[j];
                    if (k->loop == n->loop && join(F, k, n))
                        joined = k;
                }
            }
            reason = why[0] ? why : "it is computed by an earlier kernel";
        }
        if (!joined)
            new_kernel(F, n);
        Mark M = {F, n, reason, maxk, options.no_fuse != 0};
        ir_each_read(n->value, mark_read, &M);
    }
    for (int i = 0; i < ir->noutputs; i++)
        ir->outputs[i]->materialised = true;
    for (int i = 0; i < ir->nnodes; i++)
        if (sizes_extent(ir, ir->nodes[i]))
            ir->nodes[i]->materialised = true; /* read back by the runtime */
    mark_loop_nodes(ir);
    if (options.no_fuse)
        for (int i = 0; i < ir->nnodes; i++)
            if (ir->nodes[i]->kind != N_DEAD)
                ir->nodes[i]->materialised = true;
    for (int i = 0; i < ir->nkernels; i++)
        choose_strategy(ir, ir->kernels[i]);
    mark_in_place(ir);
    build_steps(ir);
    ir->fused = true;
}
