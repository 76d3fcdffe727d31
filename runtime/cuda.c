/* cuda.c: the CUDA target.
 *
 * An entry's kernels (the CUDA dialect of emit_c.c) are compiled by NVRTC
 * to a cubin for the device's architecture, or to PTX for the newest
 * architecture NVRTC knows when it does not know the device's, and cached
 * on disk like the CPU's object code.  Runs follow the same plan executor
 * as the CPU (plan_execute): every device allocation goes through it or
 * through a launch's scratch here, both counted, so the peak it reports
 * counts everything the run holds.
 */
#include "cuda_lib.h"
#include "runtime.h"

#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* a run's status words: where an index was out of range (3), the elements
 * evaluated by reductions that may stop early, the volume samples taken */
enum { STATUS_WORDS = 5, STATUS_BYTES = STATUS_WORDS * sizeof(long long) };

/* 32-bit words on the device, kept by the target */
typedef struct {
    CUdeviceptr p;
    size_t words;
    bool zeroed; /* cleared since it was allocated (or the epochs ran out) */
} KeptWords;

struct CudaTarget {
    CUdevice device;
    CUcontext context;
    int ordinal; /* of the GPU among the driver's */
    int sm_count, cc_major, cc_minor;
    char name[256];
    int nvrtc_major, nvrtc_minor;
    BufferCache *cache;   /* device buffers kept for reuse between runs */
    CUdeviceptr status;   /* [STATUS_WORDS] long long: the index status words, the early-exit and sample counts */
    long long *status_host; /* pinned: where each run's status words are copied */
    bool status_dirty;    /* the words may not be zero: cleared before the next run */
    CUevent start, stop;  /* around a run's launches (reused by every run) */
    CUevent done;         /* after the status words' copy */
    /* of the run in progress: the GPU's free memory before its first fresh
     * allocation (asked of the driver only then: a run served from the
     * buffer cache asks nothing), and the lowest seen since */
    bool free_known;
    size_t free_at_start;
    size_t lowest_free;
    /* runs queued by dpp_run_async since the last wait: their status words
     * add up on the device (the first index error wins) until cuda_sync */
    int pending;
    const Source *pending_source; /* the program they ran, NULL if several */
    /* the staged kernels' counters and a scan's tile states, kept between
     * launches: each launch puts its counters back to 0 and tags its tile
     * states with its epoch, so only a new (or grown) buffer needs a memset */
    KeptWords counters, states;
    unsigned epoch; /* of the last launch; below 2^30 */
};

struct CudaEntry {
    IrProgram *ir;
    CUmodule module;
    CUfunction *fn;
    CUfunction *fn_warp, *fn_rows; /* segments shared by a warp, by blocks */
    /* the toolbox's other kernels (kernel_abi.h): a reduce_by_index's or
     * scatter's _init and _claim, a partition's _count, a sort's
     * _sort_hist, _sort_pass and _sort_pass64 */
    CUfunction (*fn_extra)[3];
    int *resident, *resident_rows; /* blocks of fn and fn_rows an SM holds at once */
    CudaKernelInfo *info;
    PlanOrder order;
    char arch[32]; /* what the module was built for: sm_NN, or compute_NN for PTX */
    int ntex;      /* volumes sampled through textures (ir->options.texture) */
    size_t args_size; /* the kernels' dpp_args record */
    int *tex_slot; /* per node: its texture slot, or -1 */
};

/* A volume's texture during a run: made from the node's buffer before the
 * first launch after the buffer was written, destroyed at the end. */
typedef struct {
    CUarray array;
    CUtexObject tex;
    void *made_from;
    int64_t bytes;
    bool valid;
} Texture;

#define CHECK(call, what)                                                                                        \
    do {                                                                                                         \
        CUresult r_ = (call);                                                                                    \
        if (r_ != CUDA_SUCCESS) {                                                                                \
            snprintf(err, err_size, "%s failed: %s", what, cuda_error_text(r_));                                 \
            return false;                                                                                        \
        }                                                                                                        \
    } while (0)

static void device_dispose(void *p, size_t size, void *ctx)
{
    (void)size, (void)ctx;
    cu.MemFree((CUdeviceptr)p);
}

int dpp_cuda_device_count(void)
{
    char err[256];
    int count = 0;
    if (!cuda_driver_load(err, sizeof err) || cu.DeviceGetCount(&count) != CUDA_SUCCESS)
        return 0;
    return count;
}

CudaTarget *cuda_target_new(char *err, size_t err_size)
{
    if (!cuda_driver_load(err, err_size))
        return NULL;
    int count = 0;
    CUresult r = cu.DeviceGetCount(&count);
    if (r != CUDA_SUCCESS || count == 0) {
        snprintf(err, err_size, "the CUDA driver reports no GPU%s%s", r ? ": " : "", r ? cuda_error_text(r) : "");
        return NULL;
    }
    const char *want = getenv("DPP_CUDA_DEVICE");
    char *end = NULL;
    long ordinal = want && *want ? strtol(want, &end, 10) : 0;
    if (end && *end) {
        snprintf(err, err_size, "DPP_CUDA_DEVICE=%s: not a device number", want);
        return NULL;
    }
    if (ordinal < 0 || ordinal >= count) {
        snprintf(err, err_size, "DPP_CUDA_DEVICE=%s: there %s %d GPU%s (0 to %d)", want, count == 1 ? "is" : "are",
                 count, count == 1 ? "" : "s", count - 1);
        return NULL;
    }
    CudaTarget *t = calloc(1, sizeof *t);
    if (!t) {
        snprintf(err, err_size, "out of memory");
        return NULL;
    }
    bool ok = true;
#define TRY(call, what)                                                                                          \
    if (ok && (r = (call)) != CUDA_SUCCESS) {                                                                    \
        snprintf(err, err_size, "%s failed: %s", what, cuda_error_text(r));                                      \
        ok = false;                                                                                              \
    }
    t->ordinal = (int)ordinal;
    TRY(cu.DeviceGet(&t->device, (int)ordinal), "cuDeviceGet");
    TRY(cu.DeviceGetName(t->name, (int)sizeof t->name, t->device), "cuDeviceGetName");
    TRY(cu.DeviceGetAttribute(&t->sm_count, CU_ATTR_MULTIPROCESSOR_COUNT, t->device), "cuDeviceGetAttribute");
    TRY(cu.DeviceGetAttribute(&t->cc_major, CU_ATTR_CC_MAJOR, t->device), "cuDeviceGetAttribute");
    TRY(cu.DeviceGetAttribute(&t->cc_minor, CU_ATTR_CC_MINOR, t->device), "cuDeviceGetAttribute");
    TRY(cu.DevicePrimaryCtxRetain(&t->context, t->device), "cuDevicePrimaryCtxRetain");
    TRY(cu.CtxSetCurrent(t->context), "cuCtxSetCurrent");
    TRY(cu.MemAlloc(&t->status, STATUS_BYTES), "cuMemAlloc of the status words");
    TRY(cu.MemAllocHost((void **)&t->status_host, STATUS_BYTES), "cuMemAllocHost of the status words");
    t->status_dirty = true;
    TRY(cu.EventCreate(&t->start, 0), "cuEventCreate");
    TRY(cu.EventCreate(&t->stop, 0), "cuEventCreate");
    TRY(cu.EventCreate(&t->done, CU_EVENT_DISABLE_TIMING), "cuEventCreate");
#undef TRY
    if (ok && !nvrtc_available(err, err_size, &t->nvrtc_major, &t->nvrtc_minor))
        ok = false;
    if (!ok) {
        cuda_target_free(t);
        return NULL;
    }
    size_t free_b = 0, total_b = 0;
    if (cu.MemGetInfo(&free_b, &total_b) != CUDA_SUCCESS)
        total_b = 0; /* then no buffers are kept for reuse */
    /* keep up to a quarter of the device for reuse between runs */
    t->cache = buffer_cache_new((int64_t)(total_b / 4), device_dispose, t);
    return t;
}

void cuda_target_free(CudaTarget *t)
{
    if (!t)
        return;
    if (t->context) {
        cu.CtxSetCurrent(t->context);
        if (t->cache)
            buffer_cache_free(t->cache);
        if (t->status)
            cu.MemFree(t->status);
        if (t->counters.p)
            cu.MemFree(t->counters.p);
        if (t->states.p)
            cu.MemFree(t->states.p);
        if (t->status_host)
            cu.MemFreeHost(t->status_host);
        if (t->start)
            cu.EventDestroy(t->start);
        if (t->stop)
            cu.EventDestroy(t->stop);
        if (t->done)
            cu.EventDestroy(t->done);
        cu.DevicePrimaryCtxRelease(t->device);
    }
    free(t);
}

void cuda_target_describe(const CudaTarget *t, char *out, size_t size)
{
    snprintf(out, size, "%s (sm_%d%d, %d SMs), driver %d.%d, NVRTC %d.%d", t->name, t->cc_major, t->cc_minor,
             t->sm_count, cu.version / 1000, cu.version % 1000 / 10, t->nvrtc_major, t->nvrtc_minor);
}

int cuda_target_ordinal(const CudaTarget *t) { return t->ordinal; }

dpp_status cuda_device_alloc(CudaTarget *t, size_t bytes, uint64_t *ptr, char *err, size_t err_size)
{
    CUdeviceptr d = 0;
    CUresult r = cu.CtxSetCurrent(t->context);
    if (r == CUDA_SUCCESS) {
        r = cu.MemAlloc(&d, bytes ? bytes : 1);
        if (r == CUDA_ERROR_OUT_OF_MEMORY) { /* the runs' kept buffers may be what is missing */
            buffer_cache_trim(t->cache);
            r = cu.MemAlloc(&d, bytes ? bytes : 1);
        }
    }
    if (r != CUDA_SUCCESS) {
        snprintf(err, err_size, "cuMemAlloc of %zu bytes failed: %s", bytes, cuda_error_text(r));
        return r == CUDA_ERROR_OUT_OF_MEMORY ? DPP_ERROR_MEMORY : DPP_ERROR_TARGET;
    }
    *ptr = (uint64_t)d;
    return DPP_OK;
}

dpp_status cuda_device_free(CudaTarget *t, uint64_t ptr, char *err, size_t err_size)
{
    CUresult r = cu.CtxSetCurrent(t->context);
    if (r == CUDA_SUCCESS)
        r = cu.MemFree((CUdeviceptr)ptr);
    if (r != CUDA_SUCCESS) {
        snprintf(err, err_size, "cuMemFree of %#llx failed: %s", (unsigned long long)ptr, cuda_error_text(r));
        return DPP_ERROR_TARGET;
    }
    return DPP_OK;
}

void cuda_target_trim(CudaTarget *t)
{
    if (cu.CtxSetCurrent(t->context) == CUDA_SUCCESS) /* else the buffers stay cached */
        buffer_cache_trim(t->cache);
}

/* ---- compiling ---- */

/* NVRTC's messages name lines of the generated code; each node's code
 * begins with a comment naming where in the program it comes from ("from
 * FILE:LINE:COL: map 'x'"), so a message can say which line of the program
 * the failing code came from. */
static void map_log(const char *code, const char *log, const Source *source, char *out, size_t size)
{
    size_t used = (size_t)snprintf(out, size, "%s", log);
    if (!source || used >= size)
        return;
    const char *p = log;
    int mapped = 0;
    while ((p = strstr(p, ".cu(")) && mapped < 8) {
        char *end;
        long at = strtol(p + 4, &end, 10);
        p = end;
        if (strncmp(end, "): error", 8) || at <= 0)
            continue;
        /* the marker nearest before line `at` of the code */
        const char *c = code, *mark = NULL;
        for (long l = 1; l < at && c; l++) {
            const char *nl = strchr(c, '\n');
            const char *m = strstr(c, "/* from ");
            if (m && nl && m < nl)
                mark = m;
            c = nl ? nl + 1 : NULL;
        }
        if (!mark)
            continue;
        const char *from = mark + 8, *end_of = strstr(from, " */");
        if (!end_of)
            continue;
        used += (size_t)snprintf(out + used, size - used, "%sgenerated line %ld comes from %.*s",
                                 mapped ? "; " : "\nwhere: ", at, (int)(end_of - from), from);
        mapped++;
        if (used >= size)
            return;
    }
}

CudaEntry *cuda_entry_new(CudaTarget *t, IrProgram *ir, const char *code, const char *cache_dir, const Source *source,
                          CudaCompileStats *st, char *err, size_t err_size)
{
    double t0 = runtime_now_ms();
    CudaEntry *e = calloc(1, sizeof *e);
    if (!e) {
        snprintf(err, err_size, "out of memory");
        return NULL;
    }
    e->ir = ir;
    int sm = t->cc_major * 10 + t->cc_minor;
    if (nvrtc_supports(sm)) {
        snprintf(e->arch, sizeof e->arch, "sm_%d", sm);
    } else {
        int newest = nvrtc_newest_arch();
        if (newest == 0 || newest > sm) {
            snprintf(err, err_size, "NVRTC %d.%d cannot compile for %s (sm_%d)", t->nvrtc_major, t->nvrtc_minor,
                     t->name, sm);
            free(e);
            return NULL;
        }
        /* a device newer than NVRTC: PTX, which the driver compiles */
        snprintf(e->arch, sizeof e->arch, "compute_%d", newest);
    }
    char nvrtc_version[64];
    snprintf(nvrtc_version, sizeof nvrtc_version, "nvrtc %d.%d", t->nvrtc_major, t->nvrtc_minor);
    CacheKey key = cache_key_start();
    key = cache_key_add(key, code);
    key = cache_key_add(key, e->arch);
    key = cache_key_add(key, nvrtc_version);
    key = cache_key_add(key, "cuda: -std=c++17 --fmad=false");
    const char *ext = e->arch[0] == 's' ? "cubin" : "ptx";
    size_t size = 0;
    char *image = cache_fetch(cache_dir, key, ext, &size, &st->cache);
    bool cached = image != NULL;
    if (!image) {
        double t1 = runtime_now_ms();
        char log[16384];
        dpp_status s = dpp_cuda_compile(code, ir->entry->name, e->arch, e->arch[0] == 's', &image, &size, log,
                                        sizeof log);
        st->nvrtc_ms += runtime_now_ms() - t1;
        st->nvrtc_runs++;
        if (s != DPP_OK) {
            map_log(code, log, source, err, err_size);
            free(e);
            return NULL;
        }
        cache_store(cache_dir, key, ext, image, size);
    }
    CUresult r = cu.CtxSetCurrent(t->context);
    if (r == CUDA_SUCCESS)
        r = cu.ModuleLoadData(&e->module, image);
    if (r != CUDA_SUCCESS && r != CUDA_ERROR_OUT_OF_MEMORY && cached) {
        /* a cached image that does not load: removed, compiled again */
        cache_forget(cache_dir, key, ext);
        st->cache.rebuilt++;
        free(image);
        image = NULL;
        char log[16384];
        if (dpp_cuda_compile(code, ir->entry->name, e->arch, e->arch[0] == 's', &image, &size, log, sizeof log) !=
            DPP_OK) {
            map_log(code, log, source, err, err_size);
            free(e);
            return NULL;
        }
        st->nvrtc_runs++;
        cache_store(cache_dir, key, ext, image, size);
        r = cu.ModuleLoadData(&e->module, image);
    }
    free(image);
    if (r != CUDA_SUCCESS) {
        snprintf(err, err_size, "cuModuleLoadData (%s) failed: %s", e->arch, cuda_error_text(r));
        free(e);
        return NULL;
    }
    e->fn = calloc((size_t)ir->nkernels + 1, sizeof(CUfunction));
    e->fn_warp = calloc((size_t)ir->nkernels + 1, sizeof(CUfunction));
    e->fn_rows = calloc((size_t)ir->nkernels + 1, sizeof(CUfunction));
    e->fn_extra = calloc((size_t)ir->nkernels + 1, sizeof *e->fn_extra);
    e->info = calloc((size_t)ir->nkernels + 1, sizeof(CudaKernelInfo));
    e->resident = calloc((size_t)ir->nkernels + 1, sizeof(int));
    e->resident_rows = calloc((size_t)ir->nkernels + 1, sizeof(int));
    if (!e->fn || !e->fn_warp || !e->fn_rows || !e->fn_extra || !e->info || !e->resident || !e->resident_rows) {
        snprintf(err, err_size, "out of memory loading entry '%s'", ir->entry->name);
        cuda_entry_free(e);
        return NULL;
    }
    for (int k = 0; k < ir->nkernels; k++) {
        char name[ABI_NAME_BYTES];
        abi_kernel_name(ir, ir->kernels[k], NULL, name);
        r = cu.ModuleGetFunction(&e->fn[k], e->module, name);
        if (r != CUDA_SUCCESS) {
            snprintf(err, err_size, "kernel %s is missing from the module: %s", name, cuda_error_text(r));
            cuda_entry_free(e);
            return NULL;
        }
        cuda_kernel_info(ir, ir->kernels[k], &e->info[k]);
        const IrNode *h = ir->kernels[k]->hist;
        const char *extra[3] = {NULL, NULL, NULL};
        if (e->info[k].shape == CUDA_HIST) {
            extra[0] = "init";
            extra[1] = h->kind == N_SCATTER ? "claim" : NULL;
        } else if (e->info[k].shape == CUDA_FILTER && h->partition) {
            extra[0] = "count";
        } else if (e->info[k].shape == CUDA_SORT) {
            extra[0] = "sort_hist";
            extra[1] = "sort_pass";
            extra[2] = "sort_pass64";
        }
        for (int x = 0; x < 3; x++) {
            if (!extra[x])
                continue;
            abi_kernel_name(ir, ir->kernels[k], extra[x], name);
            r = cu.ModuleGetFunction(&e->fn_extra[k][x], e->module, name);
            if (r != CUDA_SUCCESS) {
                snprintf(err, err_size, "kernel %s is missing from the module: %s", name, cuda_error_text(r));
                cuda_entry_free(e);
                return NULL;
            }
        }
        if (e->info[k].split) {
            abi_kernel_name(ir, ir->kernels[k], "rows_warp", name);
            r = cu.ModuleGetFunction(&e->fn_warp[k], e->module, name);
            if (r == CUDA_SUCCESS) {
                abi_kernel_name(ir, ir->kernels[k], "rows", name);
                r = cu.ModuleGetFunction(&e->fn_rows[k], e->module, name);
            }
            if (r != CUDA_SUCCESS) {
                snprintf(err, err_size, "kernel %s is missing from the module: %s", name, cuda_error_text(r));
                cuda_entry_free(e);
                return NULL;
            }
        }
        /* the grid-sized kernels launch as many blocks as the SMs hold at
         * once (registers and shared memory decide), one wave */
        r = cu.OccupancyMaxActiveBlocksPerMultiprocessor(&e->resident[k], e->fn[k], e->info[k].threads, 0);
        if (r == CUDA_SUCCESS && e->info[k].split)
            r = cu.OccupancyMaxActiveBlocksPerMultiprocessor(&e->resident_rows[k], e->fn_rows[k],
                                                             e->info[k].threads, 0);
        if (r != CUDA_SUCCESS || e->resident[k] < 1 || (e->info[k].split && e->resident_rows[k] < 1)) {
            snprintf(err, err_size, "kernel k%d cannot run on this device (cuOccupancyMaxActiveBlocksPerMultiprocessor: "
                                    "%s)", k, r != CUDA_SUCCESS ? cuda_error_text(r) : "no block fits an SM");
            cuda_entry_free(e);
            return NULL;
        }
    }
    e->args_size = abi_args_size(ir);
    if (e->args_size > 32000) {
        snprintf(err, err_size, "entry '%s' has too many arrays and scalars for one kernel's parameters (%zu bytes)",
                 ir->entry->name, e->args_size);
        cuda_entry_free(e);
        return NULL;
    }
    if (ir->options.texture) {
        e->tex_slot = calloc((size_t)ir->nnodes + 1, sizeof(int));
        if (!e->tex_slot) {
            snprintf(err, err_size, "out of memory loading entry '%s'", ir->entry->name);
            cuda_entry_free(e);
            return NULL;
        }
        e->ntex = abi_texture_slots(ir, e->tex_slot);
    }
    st->load_ms += runtime_now_ms() - t0;
    return e;
}

void cuda_entry_free(CudaEntry *e)
{
    if (!e)
        return;
    if (e->module)
        cu.ModuleUnload(e->module);
    free(e->fn);
    free(e->fn_warp);
    free(e->fn_rows);
    free(e->fn_extra);
    free(e->info);
    free(e->resident);
    free(e->resident_rows);
    free(e->tex_slot);
    plan_order_free(&e->order);
    free(e);
}

const char *cuda_entry_arch(const CudaEntry *e) { return e->arch; }

/* ---- running ---- */

typedef struct {
    CudaTarget *t;
    CudaEntry *e;
    bool async;          /* queued only: cuda_sync waits for it */
    const Source *source; /* the program's, for the status words' positions */
    Texture *tex;        /* per slot */
    bool *produced;      /* per node: written by a launch of this run */
    int64_t tex_bytes;   /* held by textures' arrays now */
} CudaRun;

/* before an allocation that may take memory from the GPU */
static void learn_free_memory(CudaTarget *t)
{
    size_t total_b = 0;
    if (!t->free_known && cu.MemGetInfo(&t->free_at_start, &total_b) == CUDA_SUCCESS) {
        t->lowest_free = t->free_at_start;
        t->free_known = true;
    }
}

static void note_free_memory(CudaTarget *t)
{
    size_t free_b = 0, total_b = 0;
    if (cu.MemGetInfo(&free_b, &total_b) == CUDA_SUCCESS && free_b < t->lowest_free)
        t->lowest_free = free_b;
}

static void *cuda_alloc(void *ctx, size_t size)
{
    CudaRun *R = ctx;
    void *p = buffer_cache_get(R->t->cache, size);
    if (p)
        return p;
    CUdeviceptr d = 0;
    learn_free_memory(R->t);
    CUresult r = cu.MemAlloc(&d, size);
    if (r == CUDA_ERROR_OUT_OF_MEMORY) {
        /* what the cache holds may be what is missing */
        buffer_cache_trim(R->t->cache);
        r = cu.MemAlloc(&d, size);
    }
    if (r != CUDA_SUCCESS)
        return NULL;
    note_free_memory(R->t);
    return (void *)d;
}

static void cuda_release(void *ctx, void *p, size_t size)
{
    CudaRun *R = ctx;
    buffer_cache_put(R->t->cache, p, size);
}

static dpp_status cuda_copy(void *ctx, void *dst, const void *src, size_t size, char *err, size_t err_size)
{
    CudaRun *R = ctx;
    CUresult r = size ? cu.MemcpyDtoD((CUdeviceptr)dst, (CUdeviceptr)src, size) : CUDA_SUCCESS;
    if (r == CUDA_SUCCESS)
        return DPP_OK;
    snprintf(err, err_size, "copying %zu bytes on the GPU for entry '%s' failed: %s", size, R->e->ir->entry->name,
             cuda_error_text(r));
    return DPP_ERROR_TARGET;
}

static dpp_status cuda_fetch(void *ctx, void *dst, const void *src, size_t size, char *err, size_t err_size)
{
    CudaRun *R = ctx;
    CUresult r = cu.MemcpyDtoH(dst, (CUdeviceptr)src, size);
    if (r == CUDA_SUCCESS)
        return DPP_OK;
    snprintf(err, err_size, "reading a computed size of entry '%s' from the GPU failed: %s", R->e->ir->entry->name,
             cuda_error_text(r));
    return DPP_ERROR_TARGET;
}

static void cuda_describe_memory(void *ctx, char *out, size_t size)
{
    CudaRun *R = ctx;
    size_t free_b = 0, total_b = 0;
    cu.MemGetInfo(&free_b, &total_b);
    snprintf(out, size, "; the GPU (%s) has %zu of %zu bytes free", R->t->name, free_b, total_b);
}

static void texture_free(Texture *x)
{
    if (x->tex)
        cu.TexObjectDestroy(x->tex);
    if (x->array)
        cu.ArrayDestroy(x->array);
    *x = (Texture){0};
}

/* Makes (or remakes) the textures whose volumes are ready and whose
 * texture is missing or stale; DPP_ERROR_MEMORY when one does not fit. */
static dpp_status update_textures(CudaRun *R, LaunchArgs *a, char *err, size_t err_size)
{
    const IrProgram *ir = R->e->ir;
    for (int i = 0; i < ir->nnodes; i++) {
        int slot = R->e->tex_slot ? R->e->tex_slot[i] : -1;
        if (slot < 0 || !a->B[i])
            continue;
        const IrNode *n = ir->nodes[i];
        Texture *x = &R->tex[slot];
        if (x->valid && x->made_from == a->B[i])
            continue;
        if (n->kind != N_INPUT && !R->produced[i])
            continue; /* not written yet */
        R->tex_bytes -= x->bytes;
        CUresult r = x->array ? cu.CtxSynchronize() : CUDA_SUCCESS; /* launches queued before may still read it */
        if (r != CUDA_SUCCESS) {
            snprintf(err, err_size, "a kernel of entry '%s' failed: %s", ir->entry->name, cuda_error_text(r));
            return DPP_ERROR_TARGET;
        }
        texture_free(x);
        size_t nz = (size_t)ir_axis_extent(ir, n->axes[0], a->hosts);
        size_t ny = (size_t)ir_axis_extent(ir, n->axes[1], a->hosts);
        size_t nx = (size_t)ir_axis_extent(ir, n->axes[2], a->hosts);
        if (!nx || !ny || !nz)
            continue; /* an empty volume samples 0 without reading */
        int format = n->elem->kind == T_U8 ? CU_AD_FORMAT_UNSIGNED_INT8 : n->elem->kind == T_U16 ? CU_AD_FORMAT_UNSIGNED_INT16
                     : n->elem->kind == T_F16 ? CU_AD_FORMAT_HALF : CU_AD_FORMAT_FLOAT;
        size_t elem = ir_type_size(n->elem);
        CudaArray3DDesc ad = {nx, ny, nz, format, 1, 0};
        learn_free_memory(R->t);
        r = cu.Array3DCreate(&x->array, &ad);
        if (r == CUDA_ERROR_OUT_OF_MEMORY) {
            /* what the cache holds may be what is missing, as for buffers */
            buffer_cache_trim(R->t->cache);
            r = cu.Array3DCreate(&x->array, &ad);
        }
        if (r == CUDA_ERROR_OUT_OF_MEMORY) {
            snprintf(err, err_size, "out of memory: %zu bytes for the texture of '%s'", nx * ny * nz * elem,
                     n->name ? n->name : "a volume");
            size_t used = strlen(err);
            cuda_describe_memory(R, err + used, err_size - used);
            return DPP_ERROR_MEMORY;
        }
        CudaMemcpy3D cp = {0};
        cp.srcMemoryType = CU_MEMORYTYPE_DEVICE;
        cp.srcDevice = (CUdeviceptr)a->B[i];
        cp.srcPitch = nx * elem;
        cp.srcHeight = ny;
        cp.dstMemoryType = CU_MEMORYTYPE_ARRAY;
        cp.dstArray = x->array;
        cp.WidthInBytes = nx * elem;
        cp.Height = ny;
        cp.Depth = nz;
        if (r == CUDA_SUCCESS)
            r = cu.Memcpy3DAsync(&cp, NULL);
        CudaResourceDesc rd = {0};
        rd.resType = CU_RESOURCE_TYPE_ARRAY;
        rd.res.array.hArray = x->array;
        CudaTextureDesc td = {0};
        td.addressMode[0] = td.addressMode[1] = td.addressMode[2] = CU_TR_ADDRESS_MODE_CLAMP;
        td.filterMode = CU_TR_FILTER_MODE_LINEAR; /* integers are read normalised to [0, 1] */
        if (r == CUDA_SUCCESS)
            r = cu.TexObjectCreate(&x->tex, &rd, &td, NULL);
        if (r != CUDA_SUCCESS) {
            snprintf(err, err_size, "making the texture of a volume failed: %s", cuda_error_text(r));
            texture_free(x);
            return DPP_ERROR_TARGET;
        }
        x->made_from = a->B[i];
        x->bytes = (int64_t)(nx * ny * nz * elem);
        x->valid = true;
        R->tex_bytes += x->bytes;
        note_free_memory(R->t);
    }
    return DPP_OK;
}

/* At least words of k, grown when too few (to twice as many, at least); a
 * new buffer (from the buffer cache, holding anything) is to be zeroed
 * before use (clear_words). */
static bool keep_words(CudaRun *R, KeptWords *k, size_t words)
{
    if (words <= k->words)
        return true;
    size_t want = words < 2 * k->words ? 2 * k->words : words;
    void *p = cuda_alloc(R, 4 * want);
    if (!p)
        return false;
    if (k->p)
        cuda_release(R, (void *)k->p, 4 * k->words);
    k->p = (CUdeviceptr)p;
    k->words = want;
    k->zeroed = false;
    return true;
}

/* Zeroes k unless it is known to be zero. */
static CUresult clear_words(KeptWords *k, ExecStats *stats)
{
    if (k->zeroed)
        return CUDA_SUCCESS;
    CUresult r = cu.MemsetD32Async(k->p, 0, k->words, NULL);
    stats->device_memsets++;
    k->zeroed = r == CUDA_SUCCESS;
    return r;
}

/* The launch policy's numbers.  cuda_kernel_info (compiler/kernel_abi.c)
 * decides a kernel's shape; these decide its grid for a run's sizes. */
/* an elementwise kernel's grid-stride loop: at most this many blocks an SM,
 * enough to hide memory latency without a block per element */
#define CUDA_ELEMENT_BLOCKS_PER_SM 32
/* the warps an sm_90 SM holds at once (2048 threads): rows enough to give
 * each of them one fill the GPU with a warp per row */
#define CUDA_WARPS_PER_SM 64
/* rows shorter than a warp are a thread's each; with rows enough to fill
 * every warp, so are rows shorter than this */
#define CUDA_ROW_FOR_A_WARP 32
#define CUDA_ROW_FOR_A_WARP_WHEN_MANY 256
/* gridDim.x's limit */
#define CUDA_GRID_MAX 0x7fffffffLL

/* The kernel's record of host scalars and buffers, passed by value, laid
 * out as kernel_abi.h states and the generated dpp_args declares. */
static dpp_status make_args(CudaRun *R, LaunchArgs *a, char **out, char *err, size_t err_size)
{
    const IrProgram *ir = R->e->ir;
    char *args = calloc(1, R->e->args_size);
    if (!args) {
        snprintf(err, err_size, "out of memory");
        return DPP_ERROR_MEMORY;
    }
    _Static_assert(sizeof(void *) == ABI_POINTER_BYTES && sizeof(CUtexObject) == ABI_POINTER_BYTES,
                   "dpp_args holds buffer pointers and texture objects of ABI_POINTER_BYTES");
    for (int h = 0; h < ir->nhosts; h++)
        memcpy(args + ABI_HOST_SLOT_BYTES * (size_t)h, &a->hosts[h], ABI_HOST_SLOT_BYTES);
    for (int i = 0; i < ir->nnodes; i++)
        memcpy(args + abi_buffers_offset(ir) + ABI_POINTER_BYTES * (size_t)i, &a->B[i], ABI_POINTER_BYTES);
    if (R->e->ntex) {
        dpp_status st = update_textures(R, a, err, err_size);
        if (st != DPP_OK) {
            free(args);
            return st;
        }
        for (int s = 0; s < R->e->ntex; s++)
            memcpy(args + abi_textures_offset(ir) + ABI_POINTER_BYTES * (size_t)s, &R->tex[s].tex, ABI_POINTER_BYTES);
    }
    *out = args;
    return DPP_OK;
}

/* What kernel k wrote: textures made from it are stale. */
static void mark_produced(CudaRun *R, const IrKernel *k)
{
    for (int i = 0; i < k->nnodes && R->e->ntex; i++) {
        int id = k->nodes[i]->id;
        R->produced[id] = true;
        if (R->e->tex_slot[id] >= 0)
            R->tex[R->e->tex_slot[id]].valid = false;
    }
}

/* ---- the toolbox's launches (kernel_abi.h) ---- */

/* a reduce_by_index's histogram goes in each block's shared memory up to this */
#define CUDA_HIST_SHARED_MAX 49152
/* a sort's digit-counting kernel: blocks an SM */
#define CUDA_SORT_HIST_BLOCKS_PER_SM 4

/* One toolbox launch: its kernel, the standard parameters, and the
 * device memory it holds for the peak.  Sets *what for an error. */
typedef struct {
    CudaRun *R;
    LaunchArgs *a;
    char *args;
    const IrKernel *k;
    int64_t held;   /* temporary device bytes held now */
    char *err;
    size_t err_size;
} Toolbox;

static bool tb_fail(Toolbox *T, const char *what, CUresult r)
{
    snprintf(T->err, T->err_size, "%s for kernel k%d of entry '%s' failed: %s", what, T->k->id,
             T->R->e->ir->entry->name, cuda_error_text(r));
    return false;
}

static void *tb_alloc(Toolbox *T, size_t size, const char *what, bool *ok)
{
    if (!*ok || size == 0)
        return NULL;
    void *p = cuda_alloc(T->R, size);
    if (!p) {
        snprintf(T->err, T->err_size, "out of memory: %zu bytes of %s, with %lld bytes in use", size, what,
                 (long long)(T->a->in_use + T->held));
        size_t used = strlen(T->err);
        cuda_describe_memory(T->R, T->err + used, T->err_size - used);
        *ok = false;
        return NULL;
    }
    T->held += (int64_t)size;
    int64_t peak = T->a->in_use + T->R->tex_bytes + T->held;
    if (peak > T->a->stats->peak_bytes)
        T->a->stats->peak_bytes = peak;
    return p;
}

static bool tb_launch(Toolbox *T, CUfunction fn, long long blocks, unsigned shared, long long total,
                      long long per_block, CUdeviceptr scratch, CUdeviceptr flags, CUdeviceptr states)
{
    CudaTarget *t = T->R->t;
    const CudaKernelInfo *info = &T->R->e->info[T->k->id];
    if (blocks < 1)
        return true;
    if (blocks > CUDA_GRID_MAX) {
        snprintf(T->err, T->err_size, "%lld elements are too many for one launch of kernel k%d", total, T->k->id);
        return false;
    }
    CUdeviceptr status = t->status, counts = t->status + 3 * sizeof(long long);
    unsigned epoch = t->epoch;
    void *params[] = {T->args, &total, &per_block, &status, &counts, &scratch, &flags, &states, &epoch};
    CUresult r = cu.LaunchKernel(fn, (unsigned)blocks, 1, 1, (unsigned)info->threads, 1, 1, shared, NULL, params, NULL);
    if (r != CUDA_SUCCESS)
        return tb_fail(T, "launching", r);
    T->a->stats->device_launches++;
    return true;
}

/* blocks for a grid-stride loop over count elements */
static long long tb_grid(const CudaTarget *t, const CudaKernelInfo *info, long long count)
{
    long long want = (count + info->threads - 1) / info->threads, most = (long long)t->sm_count * CUDA_ELEMENT_BLOCKS_PER_SM;
    return want < most ? want : most;
}

/* A reduce_by_index or scatter: the result from the destination, a
 * scatter's claims, then the positions. */
static bool tb_hist(Toolbox *T, long long n)
{
    CudaRun *R = T->R;
    const IrProgram *ir = R->e->ir;
    const IrKernel *k = T->k;
    const CudaKernelInfo *info = &R->e->info[k->id];
    const IrNode *h = k->hist;
    long long m = (long long)ir_axis_extent(ir, h->axes[0], T->a->hosts);
    bool ok = true;
    CUdeviceptr claims = 0;
    if (h->kind == N_SCATTER)
        claims = (CUdeviceptr)tb_alloc(T, (size_t)m * 8, "a scatter's claims", &ok);
    if (!ok)
        return false;
    ok = tb_launch(T, R->e->fn_extra[k->id][0], tb_grid(R->t, info, m), 0, m, 0, claims, 0, 0);
    if (ok && h->kind == N_SCATTER) {
        ok = tb_launch(T, R->e->fn_extra[k->id][1], tb_grid(R->t, info, n), 0, n, 0, claims, 0, 0) &&
             tb_launch(T, R->e->fn[k->id], tb_grid(R->t, info, n), 0, n, 0, claims, 0, 0);
    } else if (ok) {
        /* the block's own histogram in shared memory when it fits there:
         * as many blocks as the SMs hold with it */
        size_t bytes = (size_t)m * ir_type_size(h->elem);
        bool shared = m > 0 && bytes <= CUDA_HIST_SHARED_MAX;
        long long blocks = tb_grid(R->t, info, n);
        int resident = 0;
        if (shared) {
            bytes = (bytes + 7) / 8 * 8;
            CUresult r = cu.OccupancyMaxActiveBlocksPerMultiprocessor(&resident, R->e->fn[k->id], info->threads, bytes);
            if (r != CUDA_SUCCESS)
                return tb_fail(T, "cuOccupancyMaxActiveBlocksPerMultiprocessor", r);
            shared = resident > 0;
            long long most = (long long)R->t->sm_count * resident;
            if (shared && blocks > most)
                blocks = most;
        }
        ok = tb_launch(T, R->e->fn[k->id], blocks, shared ? (unsigned)bytes : 0, n, shared ? 1 : 0, 0, 0, 0);
    }
    if (claims)
        cuda_release(R, (void *)claims, (size_t)m * 8);
    return ok;
}

/* A filter or partition: one pass with decoupled look-back (a partition's
 * count first), then the number kept, which the plan needs now. */
static bool tb_filter(Toolbox *T, long long n)
{
    CudaRun *R = T->R;
    CudaTarget *t = R->t;
    const IrKernel *k = T->k;
    const CudaKernelInfo *info = &R->e->info[k->id];
    T->a->kept = 0;
    if (n == 0)
        return true;
    long long tile = (long long)info->threads * info->items, tiles = (n + tile - 1) / tile;
    if (tiles > CUDA_GRID_MAX) {
        snprintf(T->err, T->err_size, "a filter of %lld elements is too long for one launch", n);
        return false;
    }
    size_t scratch_size = 16 * (size_t)tiles + 16;
    bool ok = true;
    CUdeviceptr scratch = (CUdeviceptr)tb_alloc(T, scratch_size, "a filter's tile states", &ok);
    if (ok && (!keep_words(R, &t->counters, 2) || !keep_words(R, &t->states, 2 * (size_t)tiles))) {
        snprintf(T->err, T->err_size, "out of memory for a filter's tile states");
        ok = false;
    }
    if (!ok) {
        if (scratch)
            cuda_release(R, (void *)scratch, scratch_size);
        return false;
    }
    if (++t->epoch >= 1u << 30)
        t->states.zeroed = false;
    CUresult r = clear_words(&t->counters, T->a->stats);
    if (r == CUDA_SUCCESS && !t->states.zeroed) {
        r = clear_words(&t->states, T->a->stats);
        t->epoch = 1;
    }
    CUdeviceptr word = scratch + 16 * (size_t)tiles;
    if (r == CUDA_SUCCESS)
        r = cu.MemsetD32Async(word, 0, 2, NULL);
    if (r != CUDA_SUCCESS)
        ok = tb_fail(T, "clearing the tile states", r);
    if (ok && k->hist->partition)
        ok = tb_launch(T, R->e->fn_extra[k->id][0], tb_grid(t, info, n), 0, n, tiles, scratch, 0, 0);
    if (ok)
        ok = tb_launch(T, R->e->fn[k->id], tiles, 0, n, 0, scratch, t->counters.p, t->states.p);
    long long kept = 0;
    if (ok && (r = cu.MemcpyDtoH(&kept, word, sizeof kept)) != CUDA_SUCCESS)
        ok = tb_fail(T, "reading the number kept", r);
    cuda_release(R, (void *)scratch, scratch_size);
    if (ok && (kept < 0 || kept > n)) {
        snprintf(T->err, T->err_size, "kernel k%d of entry '%s' kept %lld of %lld elements", k->id,
                 R->e->ir->entry->name, kept, n);
        ok = false;
    }
    T->a->kept = kept;
    return ok;
}

/* A sort: the elements computed into the node's buffer, every digit
 * counted, then a stable pass per 8-bit digit (passes whose digit every
 * element shares skipped), through a second buffer of the same size. */
static bool tb_sort(Toolbox *T, long long n)
{
    CudaRun *R = T->R;
    CudaTarget *t = R->t;
    const IrKernel *k = T->k;
    const CudaKernelInfo *info = &R->e->info[k->id];
    const IrNode *sn = k->hist;
    if (n == 0)
        return true;
    if (!tb_launch(T, R->e->fn[k->id], tb_grid(t, info, n), 0, n, 0, 0, 0, 0))
        return false;
    if (n == 1)
        return true;
    size_t size = ir_type_size(sn->elem), passes = (size_t)info->key_bytes;
    long long tile = (long long)info->sort_threads * info->sort_items, tiles = (n + tile - 1) / tile;
    bool wide = n >= (1LL << 30); /* a tile state's count takes 30 bits in a 4-byte word */
    size_t state_bytes = (size_t)tiles * 256 * (wide ? 8 : 4), hist_bytes = passes * 256 * 8;
    bool ok = true;
    CUdeviceptr hist = (CUdeviceptr)tb_alloc(T, 2 * hist_bytes, "a sort's digit counts", &ok);
    CUdeviceptr other = (CUdeviceptr)tb_alloc(T, (size_t)n * size, "a sort's second buffer", &ok);
    CUdeviceptr state = (CUdeviceptr)tb_alloc(T, state_bytes, "a sort's tile states", &ok);
    if (ok && !keep_words(R, &t->counters, 2)) {
        snprintf(T->err, T->err_size, "out of memory for a sort's ticket");
        ok = false;
    }
    CUresult r = CUDA_SUCCESS;
    if (ok && ((r = clear_words(&t->counters, T->a->stats)) != CUDA_SUCCESS ||
               (r = cu.MemsetD32Async(hist, 0, hist_bytes / 4, NULL)) != CUDA_SUCCESS))
        ok = tb_fail(T, "clearing a sort's digit counts", r);
    if (ok) {
        long long blocks = (n + 255) / 256, most = (long long)t->sm_count * CUDA_SORT_HIST_BLOCKS_PER_SM;
        CUdeviceptr in = (CUdeviceptr)T->a->B[sn->id];
        void *params[] = {&in, &n, &hist};
        r = cu.LaunchKernel(R->e->fn_extra[k->id][0], (unsigned)(blocks < most ? blocks : most), 1, 1,
                            (unsigned)info->sort_threads, 1, 1, 0, NULL, params, NULL);
        if (r != CUDA_SUCCESS)
            ok = tb_fail(T, "launching the digit counts", r);
        else
            T->a->stats->device_launches++;
    }
    unsigned long long counts[8 * 256], starts[8 * 256];
    bool skip[8] = {false};
    if (ok && (r = cu.MemcpyDtoH(counts, hist, hist_bytes)) != CUDA_SUCCESS)
        ok = tb_fail(T, "reading a sort's digit counts", r);
    for (size_t p = 0; ok && p < passes; p++) {
        unsigned long long sum = 0;
        for (int d = 0; d < 256; d++) {
            starts[p * 256 + d] = sum;
            sum += counts[p * 256 + d];
            skip[p] |= counts[p * 256 + d] == (unsigned long long)n;
        }
        if (sum != (unsigned long long)n) {
            snprintf(T->err, T->err_size, "kernel k%d of entry '%s': a sort counted %llu of %lld elements", k->id,
                     R->e->ir->entry->name, sum, n);
            ok = false;
        }
    }
    if (ok && (r = cu.MemcpyHtoD(hist + hist_bytes, starts, hist_bytes)) != CUDA_SUCCESS)
        ok = tb_fail(T, "copying a sort's digit starts", r);
    CUdeviceptr from = (CUdeviceptr)T->a->B[sn->id], to = other;
    for (size_t p = 0; ok && p < passes; p++) {
        if (skip[p])
            continue;
        if ((r = cu.MemsetD32Async(state, 0, state_bytes / 4, NULL)) != CUDA_SUCCESS) {
            ok = tb_fail(T, "clearing a sort's tile states", r);
            break;
        }
        int shift = 8 * (int)p;
        CUdeviceptr start = hist + hist_bytes + p * 256 * 8, ticket = t->counters.p;
        void *params[] = {&from, &to, &n, &shift, &start, &state, &ticket};
        r = cu.LaunchKernel(R->e->fn_extra[k->id][wide ? 2 : 1], (unsigned)tiles, 1, 1, (unsigned)info->sort_threads,
                            1, 1, 0, NULL, params, NULL);
        if (r != CUDA_SUCCESS) {
            ok = tb_fail(T, "launching a sort pass", r);
            break;
        }
        T->a->stats->device_launches++;
        CUdeviceptr swap = from;
        from = to;
        to = swap;
    }
    if (ok && from != (CUdeviceptr)T->a->B[sn->id] &&
        (r = cu.MemcpyDtoD((CUdeviceptr)T->a->B[sn->id], from, (size_t)n * size)) != CUDA_SUCCESS)
        ok = tb_fail(T, "copying the sorted elements", r);
    if (hist)
        cuda_release(R, (void *)hist, 2 * hist_bytes);
    if (other)
        cuda_release(R, (void *)other, (size_t)n * size);
    if (state)
        cuda_release(R, (void *)state, state_bytes);
    return ok;
}

static dpp_status cuda_launch_toolbox(CudaRun *R, const IrKernel *k, LaunchArgs *a, char *err, size_t err_size)
{
    const CudaKernelInfo *info = &R->e->info[k->id];
    long long n = (long long)ir_kernel_extent(R->e->ir, k, a->hosts);
    Toolbox T = {R, a, NULL, k, 0, err, err_size};
    dpp_status st = make_args(R, a, &T.args, err, err_size);
    if (st != DPP_OK)
        return st;
    bool ok = info->shape == CUDA_HIST ? tb_hist(&T, n) : info->shape == CUDA_FILTER ? tb_filter(&T, n) : tb_sort(&T, n);
    free(T.args);
    if (!ok)
        return strstr(err, "out of memory") ? DPP_ERROR_MEMORY : DPP_ERROR_TARGET;
    mark_produced(R, k);
    return DPP_OK;
}

static dpp_status cuda_launch(void *ctx, const IrKernel *k, LaunchArgs *a, char *err, size_t err_size)
{
    CudaRun *R = ctx;
    CudaTarget *t = R->t;
    const IrProgram *ir = R->e->ir;
    const CudaKernelInfo *info = &R->e->info[k->id];
    long long total = (long long)ir_kernel_extent(ir, k, a->hosts);
    long long per_block = 0;
    long long tile = (long long)info->threads * info->items;
    unsigned blocks = 0;
    size_t ncounters = 2, nstates = 0;
    CUfunction fn = R->e->fn[k->id];
    size_t scratch_size = 0;
    bool staged = info->shape != CUDA_ELEMENTS;
    if (info->shape == CUDA_HIST || info->shape == CUDA_FILTER || info->shape == CUDA_SORT)
        return cuda_launch_toolbox(R, k, a, err, err_size);
    switch (info->shape) {
    case CUDA_ELEMENTS: {
        if (total == 0)
            return DPP_OK;
        long long want = (total + info->threads - 1) / info->threads, most = (long long)t->sm_count * CUDA_ELEMENT_BLOCKS_PER_SM;
        blocks = (unsigned)(want < most ? want : most);
        if (!info->split)
            break;
        /* a segmented reduce: a thread per row when rows are many and short,
         * a warp per row when there are enough rows to fill the GPU with
         * warps, else blocks per row, as many as fill it */
        long long inner = (long long)ir_axis_extent(ir, k->inner_axis, a->hosts);
        long long warps = (long long)t->sm_count * CUDA_WARPS_PER_SM;
        if (inner < CUDA_ROW_FOR_A_WARP || (total >= warps * 32 && inner < CUDA_ROW_FOR_A_WARP_WHEN_MANY))
            break;
        long long warps_per_block = info->threads / 32;
        if (total >= warps && total <= CUDA_GRID_MAX * warps_per_block) {
            fn = R->e->fn_warp[k->id];
            blocks = (unsigned)((total + warps_per_block - 1) / warps_per_block);
        } else {
            long long tiles = (inner + tile - 1) / tile,
                      target = (long long)t->sm_count * R->e->resident_rows[k->id];
            long long parts = (target + total - 1) / total;
            if (parts > tiles)
                parts = tiles;
            if (parts < 1)
                parts = 1;
            per_block = (tiles + parts - 1) / parts * tile;
            parts = (inner + per_block - 1) / per_block;
            if (total * parts > CUDA_GRID_MAX) {
                snprintf(err, err_size, "%lld segments are too many for one launch", total);
                return DPP_ERROR_TARGET;
            }
            fn = R->e->fn_rows[k->id];
            blocks = (unsigned)(total * parts);
            if (parts > 1) {
                staged = true;
                ncounters += (size_t)total;
                scratch_size = (size_t)info->chunk_bytes * blocks;
            }
        }
        a->stats->segments_split += total;
        break;
    }
    case CUDA_REDUCE: {
        /* contiguous ranges of whole tiles, as many blocks as the SMs hold
         * at once; with no elements one block stores the neutral element */
        long long tiles = (total + tile - 1) / tile, most = (long long)t->sm_count * R->e->resident[k->id];
        long long nb = tiles < most ? tiles : most;
        if (nb < 1)
            nb = 1;
        per_block = (tiles + nb - 1) / nb * tile;
        nb = per_block > 0 ? (total + per_block - 1) / per_block : 1;
        blocks = (unsigned)(nb < 1 ? 1 : nb);
        break;
    }
    case CUDA_HIST: case CUDA_FILTER: case CUDA_SORT:
        break; /* cuda_launch_toolbox */
    case CUDA_SCAN: {
        long long tiles = (total + tile - 1) / tile;
        if (tiles > CUDA_GRID_MAX) {
            snprintf(err, err_size, "a scan of %lld elements is too long for one launch", total);
            return DPP_ERROR_TARGET;
        }
        blocks = (unsigned)(tiles < 1 ? 1 : tiles);
        nstates = 2 * (size_t)blocks; /* a tile's state: two words (dpp_look_back) */
        break;
    }
    }
    char *args = NULL;
    dpp_status st = make_args(R, a, &args, err, err_size);
    if (st != DPP_OK)
        return st;
    /* scratch: partials or tile state, and the flags, counted in the peak */
    if (info->shape != CUDA_ELEMENTS)
        scratch_size = (size_t)info->slot_bytes * blocks;
    CUdeviceptr scratch = 0;
    bool ok = true;
    if (scratch_size && !(scratch = (CUdeviceptr)cuda_alloc(R, scratch_size)))
        ok = false;
    if (ok && staged && !keep_words(R, &t->counters, ncounters))
        ok = false;
    if (ok && nstates && !keep_words(R, &t->states, nstates))
        ok = false;
    size_t flags_size = staged ? 4 * (t->counters.words + (nstates ? t->states.words : 0)) : 0;
    if (!ok) {
        free(args);
        if (scratch)
            cuda_release(R, (void *)scratch, scratch_size);
        snprintf(err, err_size, "out of memory: %zu bytes of a kernel's %s, with %lld bytes in use",
                 scratch_size + 4 * (ncounters + nstates), info->shape == CUDA_SCAN ? "tile state" : "partial results",
                 (long long)a->in_use);
        size_t used = strlen(err);
        cuda_describe_memory(R, err + used, err_size - used);
        return DPP_ERROR_MEMORY;
    }
    int64_t held = a->in_use + R->tex_bytes + (int64_t)scratch_size + (int64_t)flags_size;
    if (held > a->stats->peak_bytes)
        a->stats->peak_bytes = held;
    /* the status words are shared by the run's launches (the first error
     * wins) and read once at the end; launches are stream-ordered, so the
     * scratch can go back to the cache as soon as this one is queued */
    CUdeviceptr status = t->status, counts = t->status + 3 * sizeof(long long);
    CUdeviceptr flags = staged ? t->counters.p : 0, states = nstates ? t->states.p : 0;
    if (nstates && ++t->epoch >= 1u << 30)
        t->states.zeroed = false; /* the epochs have run out: cleared, and from 1 again */
    CUresult r = staged ? clear_words(&t->counters, a->stats) : CUDA_SUCCESS;
    if (r == CUDA_SUCCESS && nstates && !t->states.zeroed) {
        r = clear_words(&t->states, a->stats);
        t->epoch = 1;
    }
    const char *what = "clearing the counters and tile states of";
    unsigned epoch = t->epoch;
    void *params[] = {args, &total, &per_block, &status, &counts, &scratch, &flags, &states, &epoch};
    if (r == CUDA_SUCCESS) {
        what = "launching";
        r = cu.LaunchKernel(fn, blocks, 1, 1, (unsigned)info->threads, 1, 1, 0, NULL, params, NULL);
    }
    if (r == CUDA_SUCCESS)
        a->stats->device_launches++;
    free(args);
    if (scratch)
        cuda_release(R, (void *)scratch, scratch_size);
    if (r != CUDA_SUCCESS) {
        snprintf(err, err_size, "%s kernel k%d of entry '%s' failed: %s", what, k->id, ir->entry->name,
                 cuda_error_text(r));
        return DPP_ERROR_TARGET;
    }
    mark_produced(R, k);
    return DPP_OK;
}

/* Copies the status words to the host and waits for them (and so for
 * every launch before); notes whether they need clearing before the next run. */
static CUresult read_status_words(CudaTarget *t)
{
    CUresult r = cu.MemcpyDtoHAsync(t->status_host, t->status, STATUS_BYTES, NULL);
    if (r == CUDA_SUCCESS)
        r = cu.EventRecord(t->done, NULL);
    if (r == CUDA_SUCCESS)
        r = cu.EventSynchronize(t->done);
    if (r != CUDA_SUCCESS)
        return r;
    /* most runs leave every word 0, and the next needs no memset */
    t->status_dirty = false;
    for (int i = 0; i < STATUS_WORDS; i++)
        t->status_dirty |= t->status_host[i] != 0;
    return CUDA_SUCCESS;
}

static bool cuda_finish(void *ctx, int64_t *status, int64_t *counts, ExecStats *stats, char *err, size_t err_size)
{
    CudaRun *R = ctx;
    long long *words = R->t->status_host;
    if (R->async) {
        /* nothing to wait for: the words are read by cuda_sync */
        CudaTarget *t = R->t;
        if (t->pending++ == 0)
            t->pending_source = R->source;
        else if (t->pending_source != R->source)
            t->pending_source = NULL;
        return true;
    }
    CUresult r = cu.EventRecord(R->t->stop, NULL);
    if (r == CUDA_SUCCESS)
        r = read_status_words(R->t);
    if (r != CUDA_SUCCESS) {
        if (err)
            snprintf(err, err_size, "a kernel of entry '%s' failed: %s", R->e->ir->entry->name, cuda_error_text(r));
        return false;
    }
    float ms = 0;
    if (cu.EventElapsedTime(&ms, R->t->start, R->t->stop) == CUDA_SUCCESS)
        stats->kernel_ms += ms;
    for (int i = 0; i < 3; i++)
        status[i] = words[i];
    counts[0] = words[3];
    counts[1] = words[4];
    return true;
}

bool cuda_pending(const CudaTarget *t, const Source *source)
{
    return t && t->pending > 0 && (!source || !t->pending_source || t->pending_source == source);
}

dpp_status cuda_sync(CudaTarget *t, int64_t counts[2], char *err, size_t err_size)
{
    counts[0] = counts[1] = 0;
    if (!t || t->pending == 0)
        return DPP_OK;
    int runs = t->pending;
    const Source *source = t->pending_source;
    t->pending = 0;
    t->pending_source = NULL;
    const long long *words = t->status_host;
    CUresult r = cu.CtxSetCurrent(t->context);
    if (r == CUDA_SUCCESS)
        r = read_status_words(t);
    if (r != CUDA_SUCCESS) {
        snprintf(err, err_size, "a kernel of the %d asynchronous run%s since the last wait failed: %s", runs,
                 runs == 1 ? "" : "s", cuda_error_text(r));
        return DPP_ERROR_TARGET;
    }
    counts[0] = words[3];
    counts[1] = words[4];
    if (!words[0])
        return DPP_OK;
    if (source) {
        const int64_t status[3] = {words[0], words[1], words[2]};
        index_error_text(source, status, err, err_size);
        size_t used = strlen(err);
        snprintf(err + used, err_size - used, " (in one of the %d asynchronous runs since the last wait)", runs);
    } else
        snprintf(err, err_size, "runtime error: index %lld is out of range for extent %lld, in one of the %d "
                 "asynchronous runs (of several programs) since the last wait", words[1], words[2], runs);
    return DPP_ERROR_RUN;
}

dpp_status cuda_execute(CudaTarget *t, CudaEntry *e, HostValue *hosts, void **inputs, const int64_t *input_bytes,
                        int ninputs, void **outputs, RunMode mode, ExecStats *stats, const Source *source,
                        char *err, size_t err_size)
{
    const IrProgram *ir = e->ir;
    if (cu.CtxSetCurrent(t->context) != CUDA_SUCCESS) {
        snprintf(err, err_size, "cannot make the GPU's context current");
        return DPP_ERROR_TARGET;
    }
    if (mode != RUN_QUEUED && t->pending) {
        /* the words would mix this run's status with the queued runs' */
        int64_t counts[2];
        char why[1024];
        dpp_status st = cuda_sync(t, counts, why, sizeof why);
        stats->early_exit_evaluated += counts[0];
        stats->samples_evaluated += counts[1];
        if (st != DPP_OK) {
            snprintf(err, err_size, "an earlier asynchronous run failed: %s", why);
            return st;
        }
    }
    t->free_known = false;
    CudaRun R = {.t = t, .e = e, .async = mode == RUN_QUEUED, .source = source};
    R.tex = calloc((size_t)e->ntex + 1, sizeof(Texture));
    R.produced = calloc((size_t)ir->nnodes + 1, sizeof(bool));
    static const ExecBackend be = {cuda_alloc, cuda_release, cuda_copy, cuda_launch, cuda_describe_memory, cuda_finish,
                                   cuda_fetch};
    void **dev_in = calloc((size_t)ninputs + 1, sizeof(void *));
    void **dev_out = calloc((size_t)ir->noutputs + 1, sizeof(void *));
    bool *given = calloc((size_t)ir->noutputs + 1, sizeof(bool));
    if (!R.tex || !R.produced || !dev_in || !dev_out || !given) {
        free(R.tex);
        free(R.produced);
        free(dev_in);
        free(dev_out);
        free(given);
        snprintf(err, err_size, "out of memory for a run's bookkeeping");
        return DPP_ERROR_MEMORY;
    }
    for (int o = 0; o < ir->noutputs; o++)
        if (mode != RUN_HOST && outputs[o]) {
            dev_out[o] = outputs[o]; /* the caller's device memory, written in place */
            given[o] = true;
        }
    dpp_status st = DPP_OK;
    /* queued runs' words are kept until they are read */
    CUresult r0 = t->status_dirty && !t->pending ? cu.MemsetD32Async(t->status, 0, STATUS_BYTES / 4, NULL)
                                                 : CUDA_SUCCESS;
    t->status_dirty = true; /* until this run's words are read back as 0 */
    if (r0 != CUDA_SUCCESS) {
        snprintf(err, err_size, "preparing a run on the GPU failed: %s", cuda_error_text(r0));
        st = DPP_ERROR_TARGET;
    }
    for (int i = 0; i < ninputs && st == DPP_OK; i++) {
        if (input_bytes[i] < 0)
            continue; /* a scalar */
        if (mode != RUN_HOST) {
            dev_in[i] = inputs[i];
            continue;
        }
        size_t size = input_bytes[i] < 64 ? 64 : (size_t)input_bytes[i];
        dev_in[i] = cuda_alloc(&R, size);
        if (!dev_in[i]) {
            snprintf(err, err_size, "out of memory: %zu bytes for argument %d ('%s')", size, i + 1,
                     ir->entry->params[i].name);
            size_t used = strlen(err);
            cuda_describe_memory(&R, err + used, err_size - used);
            st = DPP_ERROR_MEMORY;
        } else if (input_bytes[i] > 0 && inputs[i]) {
            CUresult r = cu.MemcpyHtoD((CUdeviceptr)dev_in[i], inputs[i], (size_t)input_bytes[i]);
            if (r != CUDA_SUCCESS) {
                snprintf(err, err_size, "copying argument %d to the GPU failed: %s", i + 1, cuda_error_text(r));
                st = DPP_ERROR_TARGET;
            }
        }
    }
    if (st == DPP_OK && mode != RUN_QUEUED && cu.EventRecord(t->start, NULL) != CUDA_SUCCESS) {
        snprintf(err, err_size, "cuEventRecord failed");
        st = DPP_ERROR_TARGET;
    }
    if (st == DPP_OK)
        st = plan_execute(ir, &e->order, &be, &R, hosts, dev_in, dev_out, stats, source, err, err_size);
    for (int o = 0; o < ir->noutputs && st == DPP_OK; o++) {
        if (given[o])
            continue;
        int64_t size = ir_node_bytes(ir, ir->outputs[o], hosts);
        outputs[o] = malloc(size > 0 ? (size_t)size : 1);
        if (!outputs[o]) {
            snprintf(err, err_size, "out of memory: %lld bytes for result %d", (long long)size, o + 1);
            st = DPP_ERROR_MEMORY;
            break;
        }
        if (size > 0 && dev_out[o]) {
            CUresult r = cu.MemcpyDtoH(outputs[o], (CUdeviceptr)dev_out[o], (size_t)size);
            if (r != CUDA_SUCCESS) {
                snprintf(err, err_size, "copying result %d from the GPU failed: %s", o + 1, cuda_error_text(r));
                st = DPP_ERROR_TARGET;
            }
        }
    }
    for (int o = 0; o < ir->noutputs; o++)
        if (dev_out[o] && !given[o]) {
            int64_t size = ir_node_bytes(ir, ir->outputs[o], hosts);
            cuda_release(&R, dev_out[o], size < 64 ? 64 : (size_t)size);
        }
    for (int i = 0; i < ninputs; i++)
        if (dev_in[i] && mode == RUN_HOST)
            cuda_release(&R, dev_in[i], input_bytes[i] < 64 ? 64 : (size_t)input_bytes[i]);

    stats->device_drop_bytes = t->free_known ? (int64_t)(t->free_at_start - t->lowest_free) : 0;
    /* a queued run's textures are freed here: its kernels must be done */
    if (mode == RUN_QUEUED && e->ntex && st == DPP_OK) {
        CUresult r = cu.CtxSynchronize();
        if (r != CUDA_SUCCESS) {
            snprintf(err, err_size, "a kernel of entry '%s' failed: %s", ir->entry->name, cuda_error_text(r));
            st = DPP_ERROR_TARGET;
        }
    }
    for (int i = 0; i < e->ntex; i++)
        texture_free(&R.tex[i]);
    free(R.tex);
    free(R.produced);
    free(dev_in);
    free(dev_out);
    free(given);
    return st;
}
