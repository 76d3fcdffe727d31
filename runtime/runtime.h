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

/* ---- the library's stack (stack.c) ---- */

#define RUNTIME_STACK_BYTES ((size_t)256 << 20)
/* Calls fn(arg) on a thread of the library's with RUNTIME_STACK_BYTES of
 * stack and waits for it; false (fn not called) when no thread starts. */
bool runtime_on_stack(void (*fn)(void *), void *arg);

/* ---- thread pool ---- */

typedef struct Pool Pool;
/* threads: workers besides the caller, who always takes part. */
Pool *pool_new(int threads);
void pool_free(Pool *pool);
int pool_size(const Pool *pool); /* workers + the caller */
/* Calls fn(ctx, i) for i in [0, count), spread over the pool; returns when
 * all are done.  Not reentrant. */
void pool_for(Pool *pool, int64_t count, void (*fn)(void *ctx, int64_t i), void *ctx);

/* Sorts n elements of size bytes, each with its key (of the given kind: bool,
 * an integer or a float) at offset 0, stably in the language's order
 * (sort.c); false (err set) when its scratch does not fit. */
bool runtime_sort(Pool *pool, void *data, int64_t n, size_t size, TypeKind kind, char *err, size_t err_size);
/* The same for each of rows consecutive rows of len elements (a segmented
 * sort), rows spread over the pool. */
bool runtime_sort_rows(Pool *pool, void *data, int64_t rows, int64_t len, size_t size, TypeKind kind, char *err,
                       size_t err_size);

/* ---- the kernel cache on disk (cache.c) ---- */

/* SHA-256 (sha256.c) */
typedef struct {
    uint32_t h[8];
    uint64_t bytes;
    unsigned char block[64];
    size_t used;
} Sha256;
void sha256_init(Sha256 *s);
void sha256_add(Sha256 *s, const void *data, size_t n);
void sha256_finish(Sha256 *s, unsigned char digest[32]);
void sha256(const void *data, size_t n, unsigned char digest[32]);

/* An entry's key: the SHA-256 of the fields that decide its bytes. */
typedef struct {
    Sha256 sha;
} CacheKey;
CacheKey cache_key_start(void);
CacheKey cache_key_add(CacheKey k, const char *field); /* fields are NUL-separated */
/* $DPP_CACHE_DIR, else $XDG_CACHE_HOME/dpp, else ~/.cache/dpp (the home
 * folder from the password database when $HOME is unset), else "" (none) */
void cache_default_dir(char *out, size_t size);
/* Makes dir (0700) if it is missing; whether it is this user's folder and
 * writable by no one else, else false with the reason in why. */
bool cache_dir_usable(const char *dir, char *why, size_t why_size);
typedef struct {
    int hits, misses, rebuilt, refused;
} CacheCounts;
/* The bytes of the entry for key in dir (the file <key>.<ext>), counted as a
 * hit; or NULL, counted as a miss (and as rebuilt when an entry was there
 * but damaged or another key's, which is removed; as refused when it is not
 * a regular file of this user's that only this user can write), after
 * which the caller compiles and stores.  dir NULL or "": no cache. */
char *cache_fetch(const char *dir, CacheKey key, const char *ext, size_t *size, CacheCounts *counts);
/* best effort: an unwritable cache is not an error */
void cache_store(const char *dir, CacheKey key, const char *ext, const char *data, size_t size);
/* Removes the entry for key: a fetched entry that its target could not load. */
void cache_forget(const char *dir, CacheKey key, const char *ext);

/* ---- JIT ---- */

typedef struct JitModule JitModule;
typedef struct {
    double clang_ms, opt_ms, load_ms;
    int clang_runs, opt_runs;
    CacheCounts cache;
} JitStats;

const char *jit_clang_path(void);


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
    /* a reduce_by_index's or scatter's phases (kernel_abi.h); atomic only
     * for elements of 1, 2, 4 or 8 bytes */
    KernelRun init, merge, claim, atomic;
    KernelRun own; /* a scatter's owner-computes pass, when the kernel stores nothing else */
    KernelRun count; /* a filter's count per chunk */
} CpuKernel;

/* The plan's kernel order and buffer lifetimes, which no size changes. */
typedef struct {
    int *first, *last; /* per node */
    int *pos;          /* per kernel */
} PlanOrder;
bool plan_order_init(const IrProgram *ir, PlanOrder *order); /* false: out of memory */
void plan_order_free(PlanOrder *order);

typedef struct {
    IrProgram *ir;
    JitModule *jit;
    CpuKernel *kernels;
    PlanOrder order;
} CpuEntry;

/* Buffers kept for reuse between runs, as an array library's caching
 * allocator keeps them: a run's temporaries come back without new pages. */
typedef struct BufferCache BufferCache;
/* dispose frees a buffer (NULL: free()). */
BufferCache *buffer_cache_new(int64_t limit_bytes, void (*dispose)(void *p, size_t size, void *ctx), void *ctx);
void buffer_cache_trim(BufferCache *cache); /* gives every cached buffer back */
void buffer_cache_free(BufferCache *cache);
void *buffer_cache_get(BufferCache *cache, size_t size);  /* NULL: none of that size */
void buffer_cache_put(BufferCache *cache, void *p, size_t size); /* frees when over the limit */

typedef struct {
    int64_t kernels_launched;
    int64_t bytes_allocated;
    int64_t peak_bytes;
    int64_t early_exit_evaluated;
    int64_t samples_evaluated;
    double kernel_ms;
    int64_t segments_split; /* segments reduced by the whole pool */
    int64_t device_drop_bytes; /* CUDA: the most the GPU's free memory fell during the run */
    int64_t device_launches;   /* CUDA: kernels launched on the GPU */
    int64_t device_memsets;    /* CUDA: tile-state and counter resets before launches */
} ExecStats;

/* What one kernel launch is given. */
typedef struct {
    const HostValue *hosts;
    void *const *B;     /* per node: its buffer (device memory on a GPU) */
    int64_t in_use;     /* bytes of buffers held now, for the peak */
    int64_t *status;    /* [3]: where an index was out of range, the index, the extent */
    int64_t *counts;    /* [2]: elements evaluated by reductions that may stop early, volume samples taken */
    ExecStats *stats;
    int64_t kept;       /* out: a filter's kernel (STRAT_FILTER), the number it kept */
} LaunchArgs;

/* A target's memory and launches, for the plan executor. */
typedef struct {
    void *(*alloc)(void *ctx, size_t size); /* NULL when it does not fit */
    void (*release)(void *ctx, void *p, size_t size);
    /* within the target's memory: DPP_OK, or DPP_ERROR_TARGET with the
     * message in err */
    dpp_status (*copy)(void *ctx, void *dst, const void *src, size_t size, char *err, size_t err_size);
    /* DPP_OK, or the failure's status (DPP_ERROR_MEMORY when something does
     * not fit) with the message in err */
    dpp_status (*launch)(void *ctx, const IrKernel *k, LaunchArgs *args, char *err, size_t err_size);
    /* appends what memory the target has free, for out-of-memory errors; may be NULL */
    void (*describe_memory)(void *ctx, char *out, size_t size);
    /* NULL for a target whose launches finish before they return; else called
     * once after the last launch: waits for the target, gives the status words
     * and early-exit count the launches accumulated, and adds the kernels' time
     * to stats->kernel_ms; false (with err, if not NULL) on a failure */
    bool (*finish)(void *ctx, int64_t *status, int64_t *counts, ExecStats *stats, char *err, size_t err_size);
    /* copies size bytes of the target's memory at src to the host (a
     * computed size, read back once its kernel has run); NULL where the
     * target's memory is the host's */
    dpp_status (*fetch)(void *ctx, void *dst, const void *src, size_t size, char *err, size_t err_size);
} ExecBackend;

/* The message of an index out of range that a run's status words report
 * (status[0]: its source offset + 1, then the index and the extent). */
void index_error_text(const Source *source, const int64_t *status, char *out, size_t size);

/* Runs a fused program's plan on a backend: buffers are allocated before
 * the first kernel that needs them and released after the last, so the
 * peak is the plan's.  inputs are the entry's arrays (in the target's
 * memory) by parameter; outputs[o] given is written in place, else it
 * receives a buffer of the backend's. */
dpp_status plan_execute(const IrProgram *ir, PlanOrder *order, const ExecBackend *be, void *be_ctx,
                        HostValue *hosts, void **inputs, void **outputs, ExecStats *stats, const Source *source,
                        char *err, size_t err_size);

/* Runs a compiled entry: hosts hold the host scalars (parameters and
 * extents) and inputs the entry's array parameters by node.  An output
 * given memory in outputs[o] is written there; the others receive
 * malloc'd buffers. */
dpp_status cpu_execute(CpuEntry *entry, Pool *pool, BufferCache *cache, HostValue *hosts, void **inputs,
                       void **outputs, ExecStats *stats, const Source *source, char *err, size_t err_size);

/* ---- the CUDA target (cuda.c) ---- */

typedef struct CudaTarget CudaTarget;
typedef struct CudaEntry CudaEntry;
typedef struct {
    double nvrtc_ms, load_ms;
    int nvrtc_runs;
    CacheCounts cache;
} CudaCompileStats;

/* The first GPU (or $DPP_CUDA_DEVICE); NULL with the reason when there is
 * no driver, no GPU or no NVRTC. */
CudaTarget *cuda_target_new(char *err, size_t err_size);
void cuda_target_free(CudaTarget *target);
/* "NVIDIA H100 80GB HBM3 (sm_90, 132 SMs), driver 13.0, NVRTC 13.0" */
void cuda_target_describe(const CudaTarget *target, char *out, size_t size);
/* Frees the device buffers kept for reuse. */
void cuda_target_trim(CudaTarget *target);
/* which of the driver's GPUs it runs on */
int cuda_target_ordinal(const CudaTarget *target);
/* device memory outside the runs' buffers (dpp_device_alloc) */
dpp_status cuda_device_alloc(CudaTarget *target, size_t bytes, uint64_t *ptr, char *err, size_t err_size);
dpp_status cuda_device_free(CudaTarget *target, uint64_t ptr, char *err, size_t err_size);
/* Compiles an entry's kernels (or finds them in the cache) and loads them;
 * a compiler message names the program's lines (source may be NULL). */
CudaEntry *cuda_entry_new(CudaTarget *target, IrProgram *ir, const char *code, const char *cache_dir,
                          const Source *source, CudaCompileStats *stats, char *err, size_t err_size);
void cuda_entry_free(CudaEntry *entry);
const char *cuda_entry_arch(const CudaEntry *entry);
/* Where a CUDA run's arrays live, and whether the call waits for it. */
typedef enum {
    RUN_HOST,   /* host arrays, uploaded and downloaded; the call waits */
    RUN_DEVICE, /* device arrays used in place (outputs not given are
                 * downloaded); the call waits */
    RUN_QUEUED, /* device arrays, every output given; queued and not waited
                 * for: cuda_sync reads its status */
    RUN_LAYOUT, /* nothing runs: the arrays RUN_DEVICE would be given are
                 * described (dpp_result_arrays) */
} RunMode;
/* Uploads the inputs (host memory, input_bytes each, by parameter; -1 for
 * a scalar parameter), runs the plan and downloads each output into a
 * malloc'd buffer, or, as mode says, uses device arrays in place. */
dpp_status cuda_execute(CudaTarget *target, CudaEntry *entry, HostValue *hosts, void **inputs,
                        const int64_t *input_bytes, int ninputs, void **outputs, RunMode mode,
                        ExecStats *stats, const Source *source, char *err, size_t err_size);
/* Waits for the runs queued asynchronously since the last wait and reads
 * their status words (counts: early-exit elements and samples). */
dpp_status cuda_sync(CudaTarget *target, int64_t counts[2], char *err, size_t err_size);
/* Whether queued runs wait to be read (of source, or of any program when
 * source is NULL). */
bool cuda_pending(const CudaTarget *target, const Source *source);

/* ---- values (values.c) ---- */

/* Sets the context's message (dpp_last_error) and returns status. */
dpp_status runtime_fail(dpp_context *c, dpp_status status, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
/* A tuple whose fields are all one scalar type lies in memory as an array
 * of that type: the field type, with *count the fields; NULL otherwise. */
const Type *uniform_tuple(const Type *t, int64_t *count);
/* The entry's result of type t from the output buffers the plan left
 * (outputs[*next] onwards), as the generated C laid them out.  false: the
 * buffers do not match t, or (*oom set) memory ran out; what was built of
 * *v is then for dpp_value_free. */
bool build_result(const IrProgram *ir, const Type *t, void **outputs, int *next, const HostValue *hosts,
                  dpp_value *v, bool *preset, bool *oom);
/* An argument as the interpreter's value, and its result back. */
dpp_status to_interp(dpp_context *c, Interp *I, const Type *t, const dpp_value *a, bool float64, Value *out);
void from_interp(const Type *t, Value x, bool float64, dpp_value *v);

#endif
