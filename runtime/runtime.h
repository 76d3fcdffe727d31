/* runtime.h: what the runtime's files share; not part of the public API. */
#ifndef DPP_RUNTIME_H
#define DPP_RUNTIME_H

#include "compiler.h"
#include "dpp.h"
#include "dsl.h"

#include <stdarg.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <time.h>

/* Milliseconds on the monotonic clock, for the statistics. */
static inline double runtime_now_ms(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec * 1e3 + (double)t.tv_nsec / 1e6;
}

/* ---- thread pool ---- */

typedef struct Pool Pool;
/* threads: workers besides the caller, who always takes part. */
Pool *pool_new(int threads);
void pool_free(Pool *pool);
int pool_size(const Pool *pool); /* workers + the caller */
/* Calls fn(ctx, i) for i in [0, count), spread over the pool; returns when
 * all are done.  Not reentrant. */
void pool_for(Pool *pool, int64_t count, void (*fn)(void *ctx, int64_t i), void *ctx);

/* ---- JIT ---- */

typedef struct JitModule JitModule;
typedef struct {
    double clang_ms, opt_ms, load_ms;
    int clang_runs, opt_runs;
    int cache_hits, cache_misses, cache_rebuilt;
} JitStats;

const char *jit_clang_path(void);
void jit_default_cache_dir(char *out, size_t size);
/* cache_dir NULL or "": no cache. */
JitModule *jit_load(const char *source, const char *options, const char *cache_dir, JitStats *stats, char *err,
                    size_t err_size);
void *jit_lookup(JitModule *module, const char *name, char *err, size_t err_size);
void jit_free(JitModule *module);

/* ---- CPU execution of a fused program ---- */

typedef void (*KernelRun)(int64_t begin, int64_t end, int64_t chunk, const void *hosts, void *const *buffers,
                          char *scratch, int64_t *status, int64_t *counts);
typedef void (*KernelMid)(int64_t first, int64_t count, char *scratch);
typedef void (*KernelFinish)(int64_t nchunks, void *const *buffers, char *scratch);
typedef int64_t (*KernelScratch)(void);

typedef void (*KernelPart)(int64_t row, int64_t begin, int64_t end, int64_t chunk, const void *hosts,
                           void *const *buffers, char *scratch, int64_t *status, int64_t *counts);
typedef void (*KernelJoin)(int64_t row, int64_t nchunks, const void *hosts, void *const *buffers, char *scratch,
                           int64_t *status, int64_t *counts);

typedef struct {
    KernelRun run, up;
    KernelMid mid;
    KernelFinish finish;
    KernelScratch scratch;
    KernelPart part; /* segments split over the pool */
    KernelJoin join;
} CpuKernel;

typedef struct {
    IrProgram *ir;
    JitModule *jit;
    CpuKernel *kernels;
    /* the plan's order and buffer lifetimes, which no size changes */
    int *first, *last, *pos;
} CpuEntry;

/* Buffers kept for reuse between runs, as an array library's caching
 * allocator keeps them: a run's temporaries come back without new pages. */
typedef struct BufferCache BufferCache;
BufferCache *buffer_cache_new(int64_t limit_bytes);
void buffer_cache_free(BufferCache *cache);
void *buffer_cache_get(BufferCache *cache, size_t size);  /* NULL: none of that size */
void buffer_cache_put(BufferCache *cache, void *p, size_t size); /* frees when over the limit */

typedef struct {
    int64_t kernels_launched;
    int64_t bytes_allocated;
    int64_t peak_bytes;
    int64_t early_exit_evaluated;
    double kernel_ms;
    int64_t segments_split; /* segments reduced by the whole pool */
} ExecStats;

/* Runs a compiled entry: hosts hold the host scalars (parameters and
 * extents) and inputs the entry's array parameters by node.  An output
 * given memory in outputs[o] is written there; the others receive
 * malloc'd buffers. */
dpp_status cpu_execute(CpuEntry *entry, Pool *pool, BufferCache *cache, HostValue *hosts, void **inputs,
                       void **outputs, ExecStats *stats, const Source *source, char *err, size_t err_size);

#endif
