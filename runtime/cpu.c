/* cpu.c: the CPU target's backend of the plan executor (plan_exec.c).
 *
 * A kernel's index space is cut into chunks that depend only on the sizes
 * (never on the number of threads), so results are the same on every
 * machine and thread count; the thread pool runs the chunks, and the
 * phases of a reduction or scan over the whole pool run in chunk order.
 */
#include "runtime.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

typedef struct {
    KernelRun fn;
    int64_t n, grain;
    int64_t base; /* the first chunk of this launch */
    const HostValue *hosts;
    void *const *B;
    char *scratch;
    int64_t *status;
    int64_t *counts;
} Launch;

static void run_chunk(void *ctx, int64_t c)
{
    Launch *l = ctx;
    c += l->base;
    int64_t begin = c * l->grain;
    int64_t end = begin + l->grain < l->n ? begin + l->grain : l->n;
    l->fn(begin, end, c, l->hosts, l->B, l->scratch, l->status, l->counts);
}

/* A reduce_by_index's merge over chunks of the result: its chunk argument
 * is the number of partial histograms. */
typedef struct {
    KernelRun fn;
    int64_t n, grain, parts;
    const HostValue *hosts;
    void *const *B;
    char *scratch;
    int64_t *status;
    int64_t *counts;
} MergeLaunch;

static void run_merge(void *ctx, int64_t c)
{
    MergeLaunch *l = ctx;
    int64_t begin = c * l->grain;
    int64_t end = begin + l->grain < l->n ? begin + l->grain : l->n;
    l->fn(begin, end, l->parts, l->hosts, l->B, l->scratch, l->status, l->counts);
}

/* Chunk size from the sizes alone. */
static int64_t grain_for(const IrProgram *ir, const IrKernel *k, int64_t n, const HostValue *hosts)
{
    int64_t g;
    switch (k->strategy) {
    case STRAT_REDUCE:
        g = (n + 255) / 256;
        return g < 8192 ? 8192 : g;
    case STRAT_SCAN:
        /* a chunk is read twice (its total, then its scan): small enough
         * that the second read finds it in the core's cache */
        g = (n + 255) / 256;
        return g < 8192 ? 8192 : g > 65536 ? 65536 : g;
    case STRAT_SEGMENTS: {
        int64_t inner = ir_axis_extent(ir, k->inner_axis, hosts);
        /* at most about 1M inner iterations a task (and at least 512
         * tasks where there are that many elements): a chunk of many whole
         * rows lets a packet kernel's row tiles be full (the occupancy
         * grid's pass over columns, 81 steps an element, on a 512^3 volume:
         * 32 -> 24 ms on 2 threads from chunks of 64K iterations;
         * render.dpp's sr 0.9x the time) */
        int64_t per = inner > 0 ? 1048576 / inner : 1048576;
        g = (n + 511) / 512;
        if (g > per)
            g = per;
        /* whole rows of a map over several axes where a task holds one or
         * more: no task cuts a row tile (emit_packet.c) */
        int64_t row = k->npar >= 2 ? ir_axis_extent(ir, k->par[k->npar - 1], hosts) : 0;
        if (row > 0 && g >= row)
            g = g / row * row;
        return g < 1 ? 1 : g;
    }
    default:
        g = (n + 255) / 256;
        return g < 4096 ? 4096 : g;
    }
}

/* Few long segments: each is reduced by the whole pool in chunks, then
 * joined.  Decided by the sizes alone (never the thread count), so that the
 * order of the fold, and its rounding, is the same on every machine. */
#define SPLIT_MAX_SEGMENTS 16
#define SPLIT_MIN_LENGTH 65536

typedef struct {
    KernelPart fn;
    int64_t row, inner, grain;
    const HostValue *hosts;
    void *const *B;
    char *scratch;
    int64_t *status, *counts;
} PartLaunch;

static void run_part(void *ctx, int64_t c)
{
    PartLaunch *l = ctx;
    int64_t begin = c * l->grain;
    int64_t end = begin + l->grain < l->inner ? begin + l->grain : l->inner;
    l->fn(l->row, begin, end, c, l->hosts, l->B, l->scratch, l->status, l->counts);
}

static bool launch_split(Pool *pool, CpuKernel *ck, LaunchArgs *a, int64_t rows, int64_t inner, char *err,
                         size_t err_size)
{
    int64_t grain = (inner + 255) / 256;
    if (grain < 16384)
        grain = 16384;
    int64_t nchunks = (inner + grain - 1) / grain;
    char *scratch = calloc((size_t)nchunks, (size_t)ck->scratch());
    if (!scratch) {
        snprintf(err, err_size, "out of memory for a kernel's partial results");
        return false;
    }
    PartLaunch l = {ck->part, 0, inner, grain, a->hosts, a->B, scratch, a->status, a->counts};
    for (int64_t row = 0; row < rows && !a->status[0]; row++) {
        l.row = row;
        pool_for(pool, nchunks, run_part, &l);
        ck->join(row, nchunks, a->hosts, a->B, scratch, a->status, a->counts);
    }
    free(scratch);
    a->stats->segments_split += rows;
    return true;
}

typedef struct {
    CpuEntry *entry;
    Pool *pool;
    BufferCache *cache;
} CpuBackend;

/* reduce_by_index and scatter (kernel_abi.h).  Partial histograms, one per
 * chunk of positions, are combined in chunk order; their count depends on
 * the sizes alone, so a sum of floats rounds the same on every machine.
 * They take at most HIST_PARTIAL_BYTES; an element updated atomically
 * (1, 2, 4 or 8 bytes) is, instead, when fewer than HIST_MIN_PARTIALS would
 * fit, and the order of those updates varies from run to run. */
#define HIST_PARTIAL_BYTES ((int64_t)32 << 20)
#define HIST_MIN_PARTIALS 8
#define HIST_MAX_PARTIALS 64
#define HIST_POSITIONS_PER_PARTIAL 65536
#define SCATTER_MAX_OWNERS 8

typedef struct {
    KernelRun fn;
    int64_t n;
    const HostValue *hosts;
    void *const *B;
    char *scratch;
    int64_t *status;
    int64_t *counts;
} OwnLaunch;

static void run_own(void *ctx, int64_t t)
{
    OwnLaunch *l = ctx;
    l->fn(0, l->n, t, l->hosts, l->B, l->scratch, l->status, l->counts);
}

static int64_t chunks_of(int64_t n, int64_t grain) { return n > 0 ? (n + grain - 1) / grain : 0; }

static dpp_status launch_hist(Pool *pool, CpuKernel *ck, const IrProgram *ir, const IrKernel *k, LaunchArgs *a,
                              int64_t n, char *err, size_t err_size)
{
    const IrNode *h = k->hist;
    int64_t m = ir_axis_extent(ir, h->axes[0], a->hosts);
    int64_t size = h->kind == N_SCATTER ? 8 : (int64_t)ir_type_size(h->elem);
    int64_t parts = 1;
    bool atomic = false;
    if (h->kind == N_HIST) {
        parts = n / HIST_POSITIONS_PER_PARTIAL;
        parts = parts < 1 ? 1 : parts > HIST_MAX_PARTIALS ? HIST_MAX_PARTIALS : parts;
        /* starting and merging the partials costs parts * m: at most an
         * eighth of the positions' work, unless that leaves fewer than
         * HIST_MIN_PARTIALS (then as many as that, or atomics) */
        int64_t cheap = m > 0 ? n / (8 * m) : parts;
        if (cheap < HIST_MIN_PARTIALS)
            cheap = HIST_MIN_PARTIALS;
        if (parts > cheap)
            parts = cheap;
        int64_t fit = m > 0 ? HIST_PARTIAL_BYTES / (m * size) : parts;
        if (fit < HIST_MIN_PARTIALS && parts > fit && ck->atomic)
            atomic = true;
        else if (parts > fit)
            parts = fit < 1 ? 1 : fit;
    }
    /* a scatter: owner-computes reads every position once per task, so only
     * for small pools; otherwise claims, 8 bytes per element of the result */
    int64_t owners = pool_size(pool);
    bool own = h->kind == N_SCATTER && ck->own && owners <= SCATTER_MAX_OWNERS;
    int64_t scratch_bytes = own ? 2 * owners * (int64_t)sizeof(int64_t)
                            : h->kind == N_SCATTER ? m * size
                            : atomic ? 0 : ir_saturating_mul(parts, ir_saturating_mul(m, size));
    char *scratch = scratch_bytes > 0 ? malloc((size_t)scratch_bytes) : NULL;
    if (scratch_bytes > 0 && !scratch) {
        snprintf(err, err_size, "out of memory for the %lld bytes of a %s's partial results", (long long)scratch_bytes,
                 h->kind == N_SCATTER ? "scatter" : "reduce_by_index");
        return DPP_ERROR_MEMORY;
    }
    int64_t bins_grain = m / 256 > 4096 ? m / 256 : 4096;
    int64_t grain = n / 256 > 4096 ? n / 256 : 4096;
    Launch bins = {ck->init, m, bins_grain, 0, a->hosts, a->B, scratch, a->status, a->counts};
    Launch pos = {ck->run, n, grain, 0, a->hosts, a->B, scratch, a->status, a->counts};
    if (h->kind == N_SCATTER && own) {
        /* owner-computes: task t writes its range of the result from every
         * position in order, so the last write wins without atomics */
        pool_for(pool, chunks_of(m, bins_grain), run_chunk, &bins);
        int64_t *bounds = (int64_t *)scratch;
        for (int64_t t = 0; t < owners; t++) {
            bounds[2 * t] = m * t / owners;
            bounds[2 * t + 1] = m * (t + 1) / owners;
        }
        OwnLaunch ol = {ck->own, n, a->hosts, a->B, scratch, a->status, a->counts};
        pool_for(pool, owners, run_own, &ol);
    } else if (h->kind == N_SCATTER) {
        pool_for(pool, chunks_of(m, bins_grain), run_chunk, &bins);
        if (scratch)
            memset(scratch, 0xff, (size_t)(m * size)); /* no claims: -1 */
        pos.fn = ck->claim;
        pool_for(pool, chunks_of(n, grain), run_chunk, &pos);
        pos.fn = ck->run;
        pool_for(pool, chunks_of(n, grain), run_chunk, &pos);
    } else if (atomic) {
        pool_for(pool, chunks_of(m, bins_grain), run_chunk, &bins);
        pos.fn = ck->atomic;
        pool_for(pool, chunks_of(n, grain), run_chunk, &pos);
    } else {
        pos.grain = n > 0 ? (n + parts - 1) / parts : 1;
        parts = chunks_of(n, pos.grain);
        pool_for(pool, parts, run_chunk, &pos);
        MergeLaunch ml = {ck->merge, m, bins_grain, parts, a->hosts, a->B, scratch, a->status, a->counts};
        pool_for(pool, chunks_of(m, bins_grain), run_merge, &ml);
    }
    free(scratch);
    return DPP_OK;
}



static dpp_status cpu_launch(void *ctx, const IrKernel *k, LaunchArgs *a, char *err, size_t err_size);

/* An index out of range (status[0] is where, plus one) becomes a located error. */


static dpp_status cpu_launch(void *ctx, const IrKernel *k, LaunchArgs *a, char *err, size_t err_size)
{
    CpuBackend *cb = ctx;
    CpuEntry *E = cb->entry;
    const IrProgram *ir = E->ir;
    CpuKernel *ck = &E->kernels[k->id];
    const HostValue *hosts = a->hosts;
    int64_t *status = a->status, *counts = a->counts;
    int64_t n = ir_kernel_extent(ir, k, hosts);
    if (k->strategy == STRAT_HIST)
        return launch_hist(cb->pool, ck, ir, k, a, n, err, err_size);
    int64_t grain = grain_for(ir, k, n, hosts);
    int64_t nchunks = n > 0 ? (n + grain - 1) / grain : 0;
    int64_t scratch_size = ck->scratch();
    bool whole = k->strategy == STRAT_REDUCE || k->strategy == STRAT_SCAN;
    int64_t scratch_chunks = nchunks > 0 ? nchunks : 1;
    char *scratch = calloc((size_t)scratch_chunks, (size_t)scratch_size);
    if (!scratch) {
        snprintf(err, err_size, "out of memory for a kernel's partial results");
        return DPP_ERROR_MEMORY;
    }
    Launch l = {ck->run, n, grain, 0, hosts, a->B, scratch, status, counts};
    if (k->strategy == STRAT_FILTER && k->hist->materialised && !k->hist->partition) {
        /* one pass: each chunk writes what it keeps from its own first
         * position on (never past its last: the result is sized by the
         * positions), then the chunks' runs move down to their offsets, in
         * chunk order (a run's destination ends before the next run
         * starts); the predicate is evaluated once, not once to count and
         * again to write */
        const int64_t esize = ir_type_size(k->hist->elem);
        char *out = a->B[k->hist->id];
        for (int64_t c = 0; c < nchunks; c++)
            ((int64_t *)(scratch + c * scratch_size))[1] = c * grain;
        pool_for(cb->pool, nchunks, run_chunk, &l);
        int64_t total = 0;
        for (int64_t c = 0; c < nchunks && !status[0]; c++) {
            int64_t *rec = (int64_t *)(scratch + c * scratch_size);
            if (total != c * grain && rec[0] > 0)
                memmove(out + total * esize, out + c * grain * esize, (size_t)(rec[0] * esize));
            total += rec[0];
        }
        a->kept = total;
        free(scratch);
        return DPP_OK;
    }
    if (k->strategy == STRAT_FILTER) {
        /* count per chunk, each chunk's offset, then each chunk writes there */
        Launch cl = l;
        cl.fn = ck->count;
        pool_for(cb->pool, nchunks, run_chunk, &cl);
        int64_t total = 0;
        for (int64_t c = 0; c < nchunks; c++) {
            int64_t *rec = (int64_t *)(scratch + c * scratch_size);
            rec[1] = total;
            total += rec[0];
        }
        for (int64_t c = 0; c < nchunks; c++)
            ((int64_t *)(scratch + c * scratch_size))[2] = total;
        /* the write phase, unless nothing in the kernel is stored (only the
         * filter's count is needed) */
        bool stores = false;
        for (int i = 0; i < k->nnodes; i++)
            stores |= k->nodes[i]->materialised;
        if (!status[0] && stores)
            pool_for(cb->pool, nchunks, run_chunk, &l);
        a->kept = total;
        free(scratch);
        return DPP_OK;
    }
    int64_t inner = k->strategy == STRAT_SEGMENTS ? ir_axis_extent(ir, k->inner_axis, hosts) : 0;
    if (ck->part && n > 0 && n <= SPLIT_MAX_SEGMENTS && inner >= SPLIT_MIN_LENGTH) {
        if (!launch_split(cb->pool, ck, a, n, inner, err, err_size)) {
            free(scratch);
            return DPP_ERROR_MEMORY; /* its partial results did not fit */
        }
    } else if (k->strategy == STRAT_SCAN) {
        /* in tiles of one chunk per thread: totals, carries, then the scan
         * of the same chunks while they are still in cache */
        Launch up = l;
        up.fn = ck->up;
        int64_t tile = pool_size(cb->pool);
        for (int64_t first = 0; first < nchunks; first += tile) {
            int64_t count = nchunks - first < tile ? nchunks - first : tile;
            up.base = l.base = first;
            pool_for(cb->pool, count, run_chunk, &up);
            ck->mid(first, count, scratch);
            pool_for(cb->pool, count, run_chunk, &l);
        }
    } else {
        pool_for(cb->pool, nchunks, run_chunk, &l);
    }
    if (k->strategy == STRAT_SORT && !status[0]) {
        const IrNode *sn = k->hist;
        const Type *key = sn->elem->kind == T_TUPLE ? sn->elem->fields[0] : sn->elem;
        /* one array over the whole pool, or (a segmented sort) each of the
         * kernel's elements' rows */
        int64_t len = ir_axis_extent(ir, sn->axes[sn->naxes - 1], hosts), rows = 1;
        for (int d = 0; d < sn->naxes - 1; d++)
            rows = ir_saturating_mul(rows, ir_axis_extent(ir, sn->axes[d], hosts));
        if (!runtime_sort_rows(cb->pool, a->B[sn->id], rows, len, ir_type_size(sn->elem), key->kind, err, err_size)) {
            free(scratch);
            return DPP_ERROR_MEMORY;
        }
    }
    if (whole)
        ck->finish(nchunks, a->B, scratch); /* with no chunks it stores the neutral element */
    free(scratch);
    return DPP_OK;
}


/* ---- the CPU backend ---- */

static void *cpu_alloc(void *ctx, size_t size)
{
    CpuBackend *cb = ctx;
    void *p = buffer_cache_get(cb->cache, size);
    return p ? p : malloc(size);
}

static void cpu_release(void *ctx, void *p, size_t size)
{
    CpuBackend *cb = ctx;
    buffer_cache_put(cb->cache, p, size);
}

static dpp_status cpu_copy(void *ctx, void *dst, const void *src, size_t size, char *err, size_t err_size)
{
    (void)ctx, (void)err, (void)err_size;
    if (size) /* an empty array may have no buffer at all */
        memcpy(dst, src, size);
    return DPP_OK;
}

dpp_status cpu_execute(CpuEntry *entry, Pool *pool, BufferCache *cache, HostValue *hosts, void **inputs,
                       void **outputs, ExecStats *stats, const Source *source, char *err, size_t err_size)
{
    static const ExecBackend be = {cpu_alloc, cpu_release, cpu_copy, cpu_launch, NULL, NULL, NULL};
    CpuBackend cb = {entry, pool, cache};
    return plan_execute(entry->ir, &entry->order, &be, &cb, hosts, inputs, outputs, stats, source, err, err_size);
}

