/* cpu.c: running a fused program's plan on the CPU.
 *
 * Buffers follow the compiler's plan: each is allocated before the first
 * kernel that needs it and freed after the last, so the peak measured here
 * is the peak that `dppc --emit=plan` predicts.  A kernel's index space is
 * cut into chunks that depend only on the sizes (never on the number of
 * threads), so results are the same on every machine and thread count.
 */
#include "runtime.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct {
    CpuEntry *entry;
    HostValue *hosts;
    void **B;          /* per node: the pointer kernels see */
    void **base;       /* per node: the allocation, if the runtime owns one */
    int64_t *bytes;    /* per node: bytes in the plan (0: no buffer) */
    int *first, *last; /* lifetimes in kernel positions */
    int *pos;          /* per kernel: its position */
    int *pinned;       /* per node: held by running loops, never freed inside them */
    int current_loop;  /* the innermost host loop running, -1 at the top */
    Pool *pool;
    ExecStats *stats;
    int64_t in_use;
    const Source *source;
    char *err;
    size_t err_size;
    dpp_status status;
} Exec;

typedef struct {
    KernelRun fn;
    int64_t n, grain;
    const HostValue *hosts;
    void *const *B;
    char *scratch;
    int64_t *status;
    int64_t *counts;
} Launch;

static void run_chunk(void *ctx, int64_t c)
{
    Launch *l = ctx;
    int64_t begin = c * l->grain;
    int64_t end = begin + l->grain < l->n ? begin + l->grain : l->n;
    l->fn(begin, end, c, l->hosts, l->B, l->scratch, l->status, l->counts);
}

static bool allocate(Exec *X, int node)
{
    if (X->base[node] || X->bytes[node] == 0)
        return true;
    size_t size = (size_t)X->bytes[node];
    void *p = calloc(1, size < 64 ? 64 : size); /* never empty: a clamped read of an empty array is safe */
    if (!p) {
        snprintf(X->err, X->err_size, "out of memory: %lld bytes for node %d", (long long)size, node);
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
    free(X->base[node]);
    X->base[node] = NULL;
    X->B[node] = NULL;
    X->in_use -= X->bytes[node];
}

static int64_t kernel_extent(const IrProgram *ir, const IrKernel *k, const HostValue *hosts)
{
    int64_t n = 1;
    for (int d = 0; d < k->npar; d++)
        n *= ir_axis_extent(ir, k->par[d], hosts);
    return n;
}

/* Chunk size from the sizes alone. */
static int64_t grain_for(const IrProgram *ir, const IrKernel *k, int64_t n, const HostValue *hosts)
{
    int64_t g;
    switch (k->strategy) {
    case STRAT_REDUCE: case STRAT_SCAN:
        g = (n + 255) / 256;
        return g < 8192 ? 8192 : g;
    case STRAT_SEGMENTS: {
        int64_t inner = ir_axis_extent(ir, k->inner_axis, hosts);
        int64_t per = inner > 0 ? 65536 / inner : 65536; /* about 64K inner iterations per task */
        g = (n + 511) / 512;
        if (g > per)
            g = per;
        return g < 1 ? 1 : g;
    }
    default:
        g = (n + 255) / 256;
        return g < 4096 ? 4096 : g;
    }
}

static bool launch(Exec *X, const IrKernel *k)
{
    CpuEntry *E = X->entry;
    const IrProgram *ir = E->ir;
    CpuKernel *ck = &E->kernels[k->id];
    int64_t n = kernel_extent(ir, k, X->hosts);
    int64_t grain = grain_for(ir, k, n, X->hosts);
    int64_t nchunks = n > 0 ? (n + grain - 1) / grain : 0;
    int64_t scratch_size = ck->scratch();
    bool whole = k->strategy == STRAT_REDUCE || k->strategy == STRAT_SCAN;
    int64_t scratch_chunks = nchunks > 0 ? nchunks : 1;
    char *scratch = calloc((size_t)scratch_chunks, (size_t)scratch_size);
    if (!scratch) {
        snprintf(X->err, X->err_size, "out of memory for a kernel's partial results");
        X->status = DPP_ERROR_MEMORY;
        return false;
    }
    int64_t status[3] = {0, 0, 0};
    int64_t counts = 0;
    Launch l = {ck->run, n, grain, X->hosts, X->B, scratch, status, &counts};
    if (k->strategy == STRAT_SCAN) {
        Launch up = l;
        up.fn = ck->up;
        pool_for(X->pool, nchunks, run_chunk, &up);
        ck->mid(nchunks, scratch);
    }
    pool_for(X->pool, nchunks, run_chunk, &l);
    if (whole)
        ck->finish(nchunks, X->B, scratch); /* with no chunks it stores the neutral element */
    free(scratch);
    X->stats->kernels_launched++;
    X->stats->early_exit_evaluated += counts;
    if (status[0]) {
        int32_t line = 0, col = 0;
        if (X->source && status[0] - 1 < X->source->length)
            source_position(X->source, (int32_t)(status[0] - 1), &line, &col);
        snprintf(X->err, X->err_size, "%s:%d:%d: runtime error: index %lld is out of range for extent %lld",
                 X->source ? X->source->path : "program", line, col, (long long)status[1], (long long)status[2]);
        X->status = DPP_ERROR_RUN;
        return false;
    }
    return true;
}

static bool run_steps(Exec *X, const PlanStep *steps, int nsteps);

static bool run_kernel_step(Exec *X, const IrKernel *k)
{
    const IrProgram *ir = X->entry->ir;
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
    const IrProgram *ir = X->entry->ir;
    HostValue count_v;
    if (!ir_host_eval(ir, loop->count, X->hosts, &count_v)) {
        snprintf(X->err, X->err_size, "internal error: a loop count is not computable on the host");
        X->status = DPP_ERROR_UNSUPPORTED;
        return false;
    }
    int64_t count = count_v.i[0];
    /* the results' buffers hold two values: the next state is written to
     * one half while the current one is read from the other */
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
        for (int s = 0; s < loop->nstate; s++) {
            int r = loop->result[s]->id;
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
            memcpy(X->base[r], X->B[loop->init[s]->id], (size_t)(X->bytes[r] / 2));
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

static int64_t plan_bytes(const IrProgram *ir, const IrNode *n, const HostValue *hosts)
{
    if (n->kind == N_DEAD || (n->kind == N_INPUT && n->param < 0))
        return 0;
    if (n->kind != N_INPUT && !n->materialised)
        return 0;
    int64_t b = ir_node_bytes(ir, n, hosts);
    for (int l = 0; l < ir->nloops; l++)
        for (int s = 0; s < ir->loops[l]->nstate; s++)
            if (ir->loops[l]->result[s] == n)
                b *= 2;
    return b;
}

dpp_status cpu_execute(CpuEntry *entry, Pool *pool, HostValue *hosts, void **inputs, void **outputs,
                       ExecStats *stats, const Source *source, char *err, size_t err_size)
{
    const IrProgram *ir = entry->ir;
    int nn = ir->nnodes;
    Exec X = {.entry = entry, .hosts = hosts, .pool = pool, .stats = stats, .source = source, .err = err,
              .err_size = err_size, .status = DPP_OK, .current_loop = -1};
    X.B = calloc((size_t)nn + 1, sizeof(void *));
    X.base = calloc((size_t)nn + 1, sizeof(void *));
    X.bytes = calloc((size_t)nn + 1, sizeof(int64_t));
    X.first = calloc((size_t)nn + 1, sizeof(int));
    X.last = calloc((size_t)nn + 1, sizeof(int));
    X.pos = calloc((size_t)ir->nkernels + 1, sizeof(int));
    X.pinned = calloc((size_t)nn + 1, sizeof(int));
    if (!X.B || !X.base || !X.bytes || !X.first || !X.last || !X.pos || !X.pinned)
        abort();
    ir_buffer_lifetimes(ir, X.first, X.last);
    ir_kernel_order(ir, X.pos);
    for (int i = 0; i < nn; i++)
        X.bytes[i] = plan_bytes(ir, ir->nodes[i], hosts);
    for (int i = 0; i < nn; i++) {
        const IrNode *n = ir->nodes[i];
        if (n->kind == N_INPUT && n->param >= 0) {
            X.B[i] = inputs[n->param];
            X.in_use += X.bytes[i];
        }
    }
    if (X.in_use > stats->peak_bytes)
        stats->peak_bytes = X.in_use;
    bool ok = run_steps(&X, ir->steps, ir->nsteps);
    for (int o = 0; o < ir->noutputs && ok; o++) {
        int id = ir->outputs[o]->id;
        int64_t size = ir_node_bytes(ir, ir->outputs[o], hosts);
        if (X.B[id] && X.B[id] == X.base[id] && X.bytes[id] == size) {
            outputs[o] = X.base[id]; /* hand the buffer over */
            X.base[id] = NULL;
        } else {
            outputs[o] = malloc(size > 0 ? (size_t)size : 1);
            if (!outputs[o])
                abort();
            if (size > 0 && X.B[id])
                memcpy(outputs[o], X.B[id], (size_t)size);
        }
    }
    for (int i = 0; i < nn; i++)
        free(X.base[i]);
    free(X.B);
    free(X.base);
    free(X.bytes);
    free(X.first);
    free(X.last);
    free(X.pos);
    free(X.pinned);
    return ok ? DPP_OK : X.status;
}
