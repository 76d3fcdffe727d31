/* plan_exec.c: running a fused entry's plan, for both targets.
 *
 * Buffers follow the compiler's plan (compiler/plan.c): each is allocated
 * before the first kernel that needs it and freed after the last, so the
 * peak measured here is the peak that `dppc --emit=plan` predicts.  Host
 * loops run their body's steps count times, with their state double
 * buffered or updated in place as fusion decided.  What a target does is
 * behind an ExecBackend (allocate, release, copy, launch, finish): the CPU's
 * is in cpu.c, the GPU's in cuda.c.  The buffer cache that both keep for
 * reuse between runs is here too.
 */
#include "runtime.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

typedef struct {
    const IrProgram *ir;
    const ExecBackend *be;
    void *be_ctx;
    HostValue *hosts;
    void **B;          /* per node: the pointer kernels see */
    void **base;       /* per node: the allocation, if the runtime owns one */
    int64_t *bytes;    /* per node: bytes in the plan (0: no buffer) */
    int *first, *last; /* lifetimes in kernel positions */
    int *pos;          /* per kernel: its position */
    int *pinned;       /* per node: held by running loops, never freed inside them */
    int *shares;       /* per node: the node whose buffer it is computed in (a loop's
                          initial value in the in-place result's), or -1 */
    int current_loop;  /* the innermost host loop running, -1 at the top */
    void **preset;     /* per node: a caller's buffer for an output, or NULL */
    bool *computed;    /* per host slot: a HOST_DATA slot whose kernel has run */
    bool *checked;     /* per extent check: made */
    ExecStats *stats;
    int64_t in_use;
    const Source *source;
    char *err;
    size_t err_size;
    dpp_status status;
} Exec;


/* The line and column of a place in the program, 0 and 0 when unknown. */
static void locate(const Exec *X, Range range, int32_t *line, int32_t *col)
{
    *line = *col = 0;
    if (X->source && range.begin >= 0 && range.begin < X->source->length)
        source_position(X->source, range.begin, line, col);
}

/* never empty: a clamped read of an empty array reads valid memory */
static size_t alloc_size(int64_t bytes) { return bytes < 64 ? 64 : (size_t)bytes; }

static bool allocate(Exec *X, int node)
{
    if (X->shares[node] >= 0) {
        int owner = X->shares[node];
        if (!X->B[owner] && !allocate(X, owner))
            return false;
        X->B[node] = X->B[owner];
        return true;
    }
    if (X->base[node] || X->bytes[node] == 0)
        return true;
    if (X->preset[node]) {
        /* the caller's memory: counted, never freed here */
        if (!X->B[node]) {
            X->B[node] = X->preset[node];
            X->in_use += X->bytes[node];
            if (X->in_use > X->stats->peak_bytes)
                X->stats->peak_bytes = X->in_use;
        }
        return true;
    }
    size_t size = alloc_size(X->bytes[node]);
    void *p = X->be->alloc(X->be_ctx, size);
    if (!p) {
        const IrNode *n = X->ir->nodes[node];
        int32_t line, col;
        locate(X, n->range, &line, &col);
        static const char *const kinds[] = {"input", "map", "reduce", "scan", "exclusive scan", "array"};
        char what[160];
        if (n->name)
            snprintf(what, sizeof what, "array '%s'", n->name);
        else
            snprintf(what, sizeof what, "the %s", kinds[n->kind <= N_EXSCAN ? n->kind : 5]);
        if (X->bytes[node] == IR_TOO_LARGE) {
            snprintf(X->err, X->err_size, "out of memory: %s at %s:%d:%d has more bytes than 64 bits can count",
                     what, X->source ? X->source->path : "program", line, col);
            X->status = DPP_ERROR_MEMORY;
            return false;
        }
        size_t used = (size_t)snprintf(X->err, X->err_size,
                                       "out of memory: %lld bytes for %s at %s:%d:%d, with %lld bytes in use",
                                       (long long)size, what, X->source ? X->source->path : "program", line, col,
                                       (long long)X->in_use);
        if (X->be->describe_memory && used < X->err_size)
            X->be->describe_memory(X->be_ctx, X->err + used, X->err_size - used);
        X->status = DPP_ERROR_MEMORY;
        return false;
    }
    X->base[node] = p;
    X->B[node] = p;
    X->in_use += X->bytes[node];
    X->stats->bytes_allocated += X->bytes[node];
    if (X->in_use > X->stats->peak_bytes)
        X->stats->peak_bytes = X->in_use;
    return true;
}

static void release(Exec *X, int node)
{
    if (!X->base[node])
        return;
    X->be->release(X->be_ctx, X->base[node], alloc_size(X->bytes[node]));
    X->base[node] = NULL;
    X->B[node] = NULL;
    X->in_use -= X->bytes[node];
    for (int i = 0; i < X->ir->nnodes; i++)
        if (X->shares[i] == node)
            X->B[i] = NULL;
}
void index_error_text(const Source *source, const int64_t *status, char *out, size_t size)
{
    int32_t line = 0, col = 0;
    if (source && status[0] - 1 < source->length)
        source_position(source, (int32_t)(status[0] - 1), &line, &col);
    if (status[2] == 0) /* an empty array: every index is out of range, and which one is not kept */
        snprintf(out, size, "%s:%d:%d: runtime error: index into an empty array (extent 0)",
                 source ? source->path : "program", line, col);
    else
        snprintf(out, size, "%s:%d:%d: runtime error: index %lld is out of range for extent %lld",
                 source ? source->path : "program", line, col, (long long)status[1], (long long)status[2]);
}

static bool check_status(Exec *X, const int64_t *status)
{
    if (!status[0])
        return true;
    index_error_text(X->source, status, X->err, X->err_size);
    X->status = DPP_ERROR_RUN;
    return false;
}

/* The extents each zip in the loop (-1: the entry) made one axis agree, as
 * the interpreter requires: checked on the host before its kernels run. */
/* Whether every HOST_DATA slot e reads has been computed. */
typedef struct {
    const Exec *X;
    bool known;
} KnownCtx;

static void known_hosts(const IrExpr *e, void *ctx)
{
    KnownCtx *c = ctx;
    if (e->kind == X_HOST && c->X->ir->hosts[e->as.host].kind == HOST_DATA && !c->X->computed[e->as.host])
        c->known = false;
    if (e->kind == X_VAR && c->X->ir->vars[e->as.var].def)
        known_hosts(c->X->ir->vars[e->as.var].def, ctx);
    ir_each_child(e, known_hosts, ctx);
}

static bool check_extents(Exec *X, int loop)
{
    const IrProgram *ir = X->ir;
    for (int c = 0; c < ir->nchecks; c++) {
        const IrExtentCheck *k = &ir->checks[c];
        if (k->loop != loop || X->checked[c])
            continue;
        /* lengths the program computes: once they are known (read_sizes) */
        KnownCtx kc = {X, true};
        known_hosts(k->first, &kc);
        known_hosts(k->other, &kc);
        if (k->when)
            known_hosts(k->when, &kc);
        if (!kc.known)
            continue;
        if (loop < 0)
            X->checked[c] = true;
        HostValue a, b, when = {.i = {1}};
        if ((k->when && !ir_host_eval(ir, k->when, X->hosts, &when)) || !ir_host_eval(ir, k->first, X->hosts, &a) ||
            !ir_host_eval(ir, k->other, X->hosts, &b)) {
            snprintf(X->err, X->err_size, "internal error (%s:%d): a zip's extent is not computable on the host",
                     __FILE__, __LINE__);
            X->status = DPP_ERROR_UNSUPPORTED;
            return false;
        }
        /* an extent below zero is an empty axis, as the interpreter counts it */
        long long na = a.i[0] < 0 ? 0 : (long long)a.i[0], nb = b.i[0] < 0 ? 0 : (long long)b.i[0];
        if (!when.i[0] || na == nb)
            continue;
        int32_t line, col;
        locate(X, k->range, &line, &col);
        snprintf(X->err, X->err_size, "%s:%d:%d: runtime error: map over arrays of different lengths: %lld and %lld",
                 X->source ? X->source->path : "program", line, col, na, nb);
        X->status = DPP_ERROR_RUN;
        return false;
    }
    return true;
}

/* The most elements an extent the program computes may have. */
#define COMPUTED_EXTENT_MAX ((int64_t)1 << 40)

/* After kernel k: the sizes the program computed there (scalar nodes whose
 * values are extents, HOST_DATA) read back, checked, and the buffers not
 * yet allocated sized by them. */
static bool read_sizes(Exec *X, const IrKernel *k)
{
    const IrProgram *ir = X->ir;
    bool changed = k->strategy == STRAT_FILTER;
    for (int h = 0; h < ir->nhosts; h++) {
        const IrHost *host = &ir->hosts[h];
        if (host->kind != HOST_DATA || host->node->kind == N_FILTER || host->node->kernel != k->id)
            continue;
        const IrNode *n = host->node;
        size_t size = ir_type_size(n->elem);
        unsigned char bits[8] = {0};
        dpp_status st = X->be->fetch ? X->be->fetch(X->be_ctx, bits, X->B[n->id], size, X->err, X->err_size) : DPP_OK;
        if (!X->be->fetch)
            memcpy(bits, X->B[n->id], size);
        if (st != DPP_OK) {
            X->status = st;
            return false;
        }
        int64_t v = 0;
        switch (n->elem->kind) {
        case T_I32: { int32_t x; memcpy(&x, bits, 4); v = x; break; }
        case T_I64: memcpy(&v, bits, 8); break;
        case T_U16: { uint16_t x; memcpy(&x, bits, 2); v = x; break; }
        default: v = bits[0]; break;
        }
        X->hosts[h] = (HostValue){.i = {v}, .f = {(double)v}};
        X->computed[h] = true;
        changed = true;
    }
    if (k->strategy == STRAT_FILTER)
        X->computed[k->hist->count_host] = true;
    if (!changed)
        return true;
    /* what a filter not yet run keeps is at its bound, which may be a
     * length known only now (a filter over iota(m), m a reduce's) */
    ir_init_data_hosts(ir, X->hosts, X->computed);
    /* the zips of lengths now known */
    if (!check_extents(X, -1))
        return false;
    /* every extent made from them: checked, then the sizes of what is to come */
    for (int a = 0; a < ir->naxes; a++) {
        if (ir_find(ir, a) != a || !ir_uses_data_host(ir, ir->axes[a].extent, NULL))
            continue;
        HostValue v;
        if (!ir_host_eval(ir, ir->axes[a].extent, X->hosts, &v) || v.i[0] <= COMPUTED_EXTENT_MAX)
            continue;
        const IrNode *from = NULL;
        ir_uses_data_host(ir, ir->axes[a].extent, &from);
        int32_t line, col;
        locate(X, from->range, &line, &col);
        snprintf(X->err, X->err_size, "%s:%d:%d: runtime error: an array's length computed from this value is %lld, "
                 "more than the %lld elements an array may have", X->source ? X->source->path : "program", line, col,
                 (long long)v.i[0], (long long)COMPUTED_EXTENT_MAX);
        X->status = DPP_ERROR_RUN;
        return false;
    }
    for (int i = 0; i < ir->nnodes; i++)
        if (!X->B[i] && !X->preset[i])
            X->bytes[i] = ir_buffer_bytes(ir, ir->nodes[i], X->hosts);
    return true;
}

static bool launch(Exec *X, const IrKernel *k)
{
    int64_t status[3] = {0, 0, 0};
    int64_t counts[2] = {0, 0};
    LaunchArgs a = {X->hosts, X->B, X->in_use, status, counts, X->stats, 0};
    double t0 = runtime_now_ms();
    dpp_status st = X->be->launch(X->be_ctx, k, &a, X->err, X->err_size);
    if (st != DPP_OK) {
        X->status = st;
        return false;
    }
    if (k->strategy == STRAT_FILTER) /* the size it computed, for the kernels after it */
        X->hosts[k->hist->count_host] = (HostValue){.i = {a.kept}, .f = {(double)a.kept}};
    if (!read_sizes(X, k))
        return false;
    if (!X->be->finish)
        X->stats->kernel_ms += runtime_now_ms() - t0;
    X->stats->kernels_launched++;
    X->stats->early_exit_evaluated += counts[0];
    X->stats->samples_evaluated += counts[1];
    return check_status(X, status);
}

static bool run_steps(Exec *X, const PlanStep *steps, int nsteps);

static bool run_kernel_step(Exec *X, const IrKernel *k)
{
    const IrProgram *ir = X->ir;
    int p = X->pos[k->id];
    for (int i = 0; i < ir->nnodes; i++)
        if (X->first[i] <= p && p <= X->last[i] && !X->B[i] && !allocate(X, i))
            return false;
    if (!launch(X, k))
        return false;
    /* a buffer made outside the running loop is read again next iteration */
    for (int i = 0; i < ir->nnodes; i++)
        if (X->last[i] == p && !X->pinned[i] && ir->nodes[i]->loop == X->current_loop)
            release(X, i);
    return true;
}

static bool run_loop(Exec *X, const IrLoop *loop, const PlanStep *steps, int nsteps)
{
    const IrProgram *ir = X->ir;
    HostValue count_v;
    if (!ir_host_eval(ir, loop->count, X->hosts, &count_v)) {
        snprintf(X->err, X->err_size, "internal error: a loop count is not computable on the host");
        X->status = DPP_ERROR_UNSUPPORTED;
        return false;
    }
    int64_t count = count_v.i[0];
    /* the results' buffers hold two values: the next state is written to
     * one half while the current one is read from the other; or one, which
     * the next state overwrites in place */
    for (int s = 0; s < loop->nstate; s++) {
        if (!allocate(X, loop->result[s]->id))
            return false;
        X->pinned[loop->result[s]->id]++;
        X->pinned[loop->init[s]->id]++;
    }
    int end = -1; /* the loop's last kernel position */
    for (int i = 0; i < nsteps; i++)
        if (steps[i].kind == PLAN_KERNEL && X->pos[steps[i].kernel->id] > end)
            end = X->pos[steps[i].kernel->id];
    int saved_loop = X->current_loop;
    X->current_loop = loop->id;
    for (int64_t t = 0; t < count; t++) {
        X->hosts[loop->index_host].i[0] = t;
        if (!check_extents(X, loop->id)) {
            X->current_loop = saved_loop;
            return false;
        }
        for (int s = 0; s < loop->nstate; s++) {
            int r = loop->result[s]->id;
            if (loop->in_place[s]) {
                X->B[loop->state[s]->id] = t == 0 ? X->B[loop->init[s]->id] : X->base[r];
                X->B[r] = X->base[r];
                continue;
            }
            char *half = (char *)X->base[r] + (X->bytes[r] / 2) * (t % 2);
            char *prev = (char *)X->base[r] + (X->bytes[r] / 2) * ((t + 1) % 2);
            X->B[loop->state[s]->id] = t == 0 ? X->B[loop->init[s]->id] : prev;
            X->B[r] = half;
        }
        if (!run_steps(X, steps, nsteps)) {
            X->current_loop = saved_loop;
            return false;
        }
    }
    X->current_loop = saved_loop;
    for (int s = 0; s < loop->nstate; s++) {
        X->pinned[loop->result[s]->id]--;
        X->pinned[loop->init[s]->id]--;
    }
    if (count <= 0)
        for (int s = 0; s < loop->nstate; s++) {
            int r = loop->result[s]->id;
            if (X->base[r] != X->B[loop->init[s]->id] && X->bytes[r] > 0) {
                dpp_status st = X->be->copy(X->be_ctx, X->base[r], X->B[loop->init[s]->id],
                                            (size_t)(loop->in_place[s] ? X->bytes[r] : X->bytes[r] / 2), X->err,
                                            X->err_size);
                if (st != DPP_OK) {
                    X->status = st;
                    return false;
                }
            }
            X->B[r] = X->base[r];
        }
    /* what the loop read or held that nothing after it reads */
    for (int i = 0; i < ir->nnodes; i++)
        if (X->base[i] && !X->pinned[i] && X->last[i] <= end &&
            (ir->nodes[i]->loop == loop->parent || ir->nodes[i]->loop == loop->id))
            release(X, i);
    return true;
}

static bool run_steps(Exec *X, const PlanStep *steps, int nsteps)
{
    for (int i = 0; i < nsteps; i++) {
        const PlanStep *s = &steps[i];
        bool ok = s->kind == PLAN_KERNEL ? run_kernel_step(X, s->kernel) : run_loop(X, s->loop, s->steps, s->nsteps);
        if (!ok)
            return false;
    }
    return true;
}

void plan_order_free(PlanOrder *order)
{
    free(order->first);
    free(order->last);
    free(order->pos);
    *order = (PlanOrder){0};
}

bool plan_order_init(const IrProgram *ir, PlanOrder *order)
{
    if (order->first)
        return true;
    order->first = calloc((size_t)ir->nnodes + 1, sizeof(int));
    order->last = calloc((size_t)ir->nnodes + 1, sizeof(int));
    order->pos = calloc((size_t)ir->nkernels + 1, sizeof(int));
    if (!order->first || !order->last || !order->pos) {
        plan_order_free(order);
        return false;
    }
    ir_buffer_lifetimes(ir, order->first, order->last);
    ir_kernel_order(ir, order->pos);
    return true;
}

/* The per-run tables of plan_execute (the plan order is the entry's own). */
static void free_exec(Exec *X)
{
    free(X->B);
    free(X->base);
    free(X->bytes);
    free(X->pinned);
    free(X->shares);
    free(X->preset);
    free(X->computed);
    free(X->checked);
}

dpp_status plan_execute(const IrProgram *ir, PlanOrder *order, const ExecBackend *be, void *be_ctx,
                        HostValue *hosts, void **inputs, void **outputs, ExecStats *stats, const Source *source,
                        char *err, size_t err_size)
{
    int nn = ir->nnodes;
    Exec X = {.ir = ir, .be = be, .be_ctx = be_ctx, .hosts = hosts, .stats = stats, .source = source, .err = err,
              .err_size = err_size, .status = DPP_OK, .current_loop = -1};
    X.B = calloc((size_t)nn + 1, sizeof(void *));
    X.base = calloc((size_t)nn + 1, sizeof(void *));
    X.bytes = calloc((size_t)nn + 1, sizeof(int64_t));
    bool planned = plan_order_init(ir, order);
    X.first = order->first;
    X.last = order->last;
    X.pos = order->pos;
    X.pinned = calloc((size_t)nn + 1, sizeof(int));
    X.shares = malloc(sizeof(int) * ((size_t)nn + 1));
    for (int i = 0; X.shares && i <= nn; i++)
        X.shares[i] = -1;
    for (int l = 0; X.shares && l < ir->nloops; l++)
        for (int s = 0; s < ir->loops[l]->nstate; s++)
            if (ir->loops[l]->init_shared && ir->loops[l]->init_shared[s])
                X.shares[ir->loops[l]->init[s]->id] = ir->loops[l]->result[s]->id;
    X.preset = calloc((size_t)nn + 1, sizeof(void *));
    X.computed = calloc((size_t)ir->nhosts + 1, sizeof(bool));
    X.checked = calloc((size_t)ir->nchecks + 1, sizeof(bool));
    /* outputs the caller gave memory for (loop results excepted: they are
     * double buffered) */
    for (int o = 0; o < ir->noutputs; o++) {
        const IrNode *n = ir->outputs[o];
        bool loop_result = false;
        for (int l = 0; l < ir->nloops; l++)
            for (int s2 = 0; s2 < ir->loops[l]->nstate; s2++)
                loop_result |= ir->loops[l]->result[s2] == n;
        if (outputs[o] && !loop_result)
            X.preset[n->id] = outputs[o];
    }
    if (!planned || !X.B || !X.base || !X.bytes || !X.pinned || !X.preset || !X.shares || !X.computed || !X.checked) {
        free_exec(&X);
        snprintf(err, err_size, "out of memory for the plan of %d buffers", nn);
        return DPP_ERROR_MEMORY;
    }
    /* sizes the program computes are at their bounds until computed: the
     * buffers they size are allocated for the most they can hold */
    ir_init_data_hosts(ir, hosts, NULL);
    for (int i = 0; i < nn; i++)
        X.bytes[i] = ir_buffer_bytes(ir, ir->nodes[i], hosts);
    for (int i = 0; i < nn; i++) {
        const IrNode *n = ir->nodes[i];
        if (n->kind == N_INPUT && n->param >= 0) {
            X.B[i] = inputs[n->param];
            X.in_use += X.bytes[i];
        }
    }
    if (X.in_use > stats->peak_bytes)
        stats->peak_bytes = X.in_use;
    bool ok = check_extents(&X, -1) && run_steps(&X, ir->steps, ir->nsteps);
    if (be->finish) {
        /* a target that runs asynchronously reports its status words at the end */
        int64_t status[3] = {0, 0, 0}, counts[2] = {0, 0};
        if (!be->finish(be_ctx, status, counts, stats, ok ? err : NULL, err_size)) {
            if (ok)
                X.status = DPP_ERROR_TARGET;
            ok = false;
        }
        stats->early_exit_evaluated += counts[0];
        stats->samples_evaluated += counts[1];
        if (ok)
            ok = check_status(&X, status);
    }
    for (int o = 0; o < ir->noutputs && ok; o++) {
        int id = ir->outputs[o]->id;
        int64_t size = ir_node_bytes(ir, ir->outputs[o], hosts);
        if (X.preset[id])
            continue; /* written in place */
        /* a length the program computed: the buffer of its bound holds it */
        bool computed = false;
        for (int d = 0; d < ir->outputs[o]->naxes; d++)
            computed |= ir_uses_data_host(ir, ir->axes[ir_find(ir, ir->outputs[o]->axes[d])].extent, NULL);
        if (!outputs[o] && X.B[id] && X.B[id] == X.base[id] && (X.bytes[id] == size || (computed && X.bytes[id] > size))) {
            outputs[o] = X.base[id]; /* hand the buffer over */
            X.base[id] = NULL;
            continue;
        }
        if (!outputs[o] && !(outputs[o] = be->alloc(be_ctx, alloc_size(size)))) {
            snprintf(err, err_size, "out of memory: %lld bytes for a result", (long long)size);
            X.status = DPP_ERROR_MEMORY;
            ok = false;
            break;
        }
        dpp_status st = size > 0 && X.B[id] ? be->copy(be_ctx, outputs[o], X.B[id], (size_t)size, err, err_size)
                                            : DPP_OK;
        if (st != DPP_OK) {
            X.status = st;
            ok = false;
            break;
        }
    }
    for (int i = 0; i < nn; i++)
        if (X.base[i])
            be->release(be_ctx, X.base[i], alloc_size(X.bytes[i]));
    free_exec(&X);
    return ok ? DPP_OK : X.status;
}

/* ---- the buffer cache ---- */

typedef struct {
    void *p;
    size_t size;
} Cached;

struct BufferCache {
    Cached *items;
    int count, cap;
    int64_t bytes, limit;
    void (*dispose)(void *p, size_t size, void *ctx);
    void *ctx;
};

static void dispose(BufferCache *c, void *p, size_t size)
{
    if (c && c->dispose)
        c->dispose(p, size, c->ctx);
    else
        free(p);
}

BufferCache *buffer_cache_new(int64_t limit, void (*dispose_fn)(void *p, size_t size, void *ctx), void *ctx)
{
    BufferCache *c = calloc(1, sizeof *c);
    if (c) {
        c->limit = limit;
        c->dispose = dispose_fn;
        c->ctx = ctx;
    }
    return c;
}

void buffer_cache_trim(BufferCache *c)
{
    if (!c)
        return;
    for (int i = 0; i < c->count; i++)
        dispose(c, c->items[i].p, c->items[i].size);
    c->count = 0;
    c->bytes = 0;
}

void buffer_cache_free(BufferCache *c)
{
    if (!c)
        return;
    buffer_cache_trim(c);
    free(c->items);
    free(c);
}

void *buffer_cache_get(BufferCache *c, size_t size)
{
    if (!c)
        return NULL;
    for (int i = c->count - 1; i >= 0; i--)
        if (c->items[i].size == size) {
            void *p = c->items[i].p;
            c->items[i] = c->items[--c->count];
            c->bytes -= (int64_t)size;
            return p;
        }
    return NULL;
}

void buffer_cache_put(BufferCache *c, void *p, size_t size)
{
    if (!c || (int64_t)size > c->limit) {
        dispose(c, p, size);
        return;
    }
    /* make room by dropping the oldest */
    while (c->count && c->bytes + (int64_t)size > c->limit) {
        dispose(c, c->items[0].p, c->items[0].size);
        c->bytes -= (int64_t)c->items[0].size;
        c->items[0] = c->items[--c->count];
    }
    if (c->count == c->cap) {
        int cap = c->cap ? 2 * c->cap : 16;
        Cached *g = realloc(c->items, sizeof *g * (size_t)cap);
        if (!g) {
            dispose(c, p, size);
            return;
        }
        c->items = g;
        c->cap = cap;
    }
    c->items[c->count++] = (Cached){p, size};
    c->bytes += (int64_t)size;
}

