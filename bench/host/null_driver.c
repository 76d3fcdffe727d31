/* A libcuda.so.1 that does nothing: one device (sm_90, 132 SMs) whose
 * modules load, kernels launch and events complete at once, memory is
 * host memory never touched, and copies to the host give zeros.  With it
 * (DPP_LIBCUDA) bench/host/overhead.c measures the runtime's own host work
 * per call on a machine without a GPU; nothing computed is meaningful.
 * DPP_NULL_FAIL=NAME,... makes those entry points fail (cuMemAlloc_v2 as
 * out of memory, the others as not supported), so that tests can see how
 * the runtime reports each failure (tests/runtime/cuda_failures.py). */
#include <stdlib.h>
#include <string.h>

typedef int CUresult;
typedef unsigned long long CUdeviceptr;
enum { OK = 0, INVALID_VALUE = 1, OUT_OF_MEMORY = 2, NOT_SUPPORTED = 801 };

static char handle; /* what every context, module, function and event is */

static const char *failing = ""; /* DPP_NULL_FAIL, read once when loaded */

__attribute__((constructor)) static void read_failing(void)
{
    const char *v = getenv("DPP_NULL_FAIL");
    failing = v ? v : "";
}

/* failure where DPP_NULL_FAIL names the entry point, else OK */
static CUresult outcome(const char *name, CUresult failure)
{
    size_t len = strlen(name);
    for (const char *p = failing; *p;) {
        const char *end = strchr(p, ',');
        size_t n = end ? (size_t)(end - p) : strlen(p);
        if (n == len && !strncmp(p, name, n))
            return failure;
        p += n + (end != NULL);
    }
    return OK;
}
#define OUTCOME(failure) outcome(__func__, (failure))

CUresult cuInit(unsigned flags) { (void)flags; return OK; }
CUresult cuDriverGetVersion(int *v) { *v = 13000; return OK; }
CUresult cuGetErrorName(CUresult r, const char **s)
{
    *s = r == OK ? "CUDA_SUCCESS" : r == OUT_OF_MEMORY ? "CUDA_ERROR_OUT_OF_MEMORY" : "CUDA_ERROR_NOT_SUPPORTED";
    return OK;
}

CUresult cuGetErrorString(CUresult r, const char **s)
{
    *s = r == OK ? "no error" : r == OUT_OF_MEMORY ? "out of memory" : "not supported by the null driver";
    return OK;
}
CUresult cuDeviceGetCount(int *n) { *n = 1; return OK; }
CUresult cuDeviceGet(int *d, int ordinal) { *d = 0; return ordinal == 0 ? OK : INVALID_VALUE; }

CUresult cuDeviceGetName(char *name, int len, int dev)
{
    (void)dev;
    strncpy(name, "null driver (no GPU)", (size_t)len - 1);
    name[len - 1] = 0;
    return OK;
}

CUresult cuDeviceGetAttribute(int *v, int attribute, int dev)
{
    (void)dev;
    *v = attribute == 16 ? 132 : attribute == 75 ? 9 : 0; /* SMs, compute capability 9.0 */
    return OK;
}

CUresult cuDevicePrimaryCtxRetain(void **ctx, int dev) { (void)dev; *ctx = &handle; return OK; }
CUresult cuDevicePrimaryCtxRelease_v2(int dev) { (void)dev; return OK; }
CUresult cuCtxSetCurrent(void *ctx) { (void)ctx; return OK; }
CUresult cuCtxSynchronize(void) { return OK; }
CUresult cuModuleLoadData(void **m, const void *image)
{
    (void)image;
    *m = &handle;
    return OUTCOME(NOT_SUPPORTED);
}
CUresult cuModuleUnload(void *m) { (void)m; return OK; }
CUresult cuModuleGetFunction(void **f, void *m, const char *name) { (void)m; (void)name; *f = &handle; return OK; }

CUresult cuOccupancyMaxActiveBlocksPerMultiprocessor(int *n, void *f, int threads, size_t shared)
{
    (void)f, (void)shared;
    *n = threads > 0 ? 2048 / threads : 0;
    return OK;
}

CUresult cuLaunchKernel(void *f, unsigned gx, unsigned gy, unsigned gz, unsigned bx, unsigned by, unsigned bz,
                        unsigned shared, void *stream, void **params, void **extra)
{
    (void)f, (void)gx, (void)gy, (void)gz, (void)bx, (void)by, (void)bz, (void)shared, (void)stream, (void)params,
        (void)extra;
    return OUTCOME(NOT_SUPPORTED);
}

CUresult cuMemAlloc_v2(CUdeviceptr *p, size_t size)
{
    CUresult r = OUTCOME(OUT_OF_MEMORY);
    if (r != OK)
        return r;
    void *m = malloc(size ? size : 1);
    *p = (CUdeviceptr)m;
    return m ? OK : OUT_OF_MEMORY;
}

CUresult cuMemFree_v2(CUdeviceptr p) { free((void *)p); return OK; }

CUresult cuMemGetInfo_v2(size_t *free_b, size_t *total_b)
{
    *free_b = (size_t)80 << 30;
    *total_b = (size_t)80 << 30;
    return OK;
}

CUresult cuMemAllocHost_v2(void **p, size_t size) { *p = malloc(size); return *p ? OK : OUT_OF_MEMORY; }
CUresult cuMemFreeHost(void *p) { free(p); return OK; }
CUresult cuMemcpyHtoD_v2(CUdeviceptr d, const void *s, size_t n)
{
    (void)d, (void)s, (void)n;
    return OUTCOME(NOT_SUPPORTED);
}
CUresult cuMemcpyDtoH_v2(void *d, CUdeviceptr s, size_t n) { (void)s; memset(d, 0, n); return OK; }

CUresult cuMemcpyDtoHAsync_v2(void *d, CUdeviceptr s, size_t n, void *stream)
{
    (void)s, (void)stream;
    memset(d, 0, n);
    return OK;
}

CUresult cuMemcpyDtoD_v2(CUdeviceptr d, CUdeviceptr s, size_t n)
{
    (void)d, (void)s, (void)n;
    return OUTCOME(NOT_SUPPORTED);
}

CUresult cuMemsetD32Async(CUdeviceptr d, unsigned v, size_t n, void *stream)
{
    (void)d, (void)v, (void)n, (void)stream;
    return OUTCOME(NOT_SUPPORTED);
}

CUresult cuEventCreate(void **e, unsigned flags) { (void)flags; *e = &handle; return OK; }
CUresult cuEventRecord(void *e, void *stream) { (void)e, (void)stream; return OK; }
CUresult cuEventSynchronize(void *e) { (void)e; return OUTCOME(NOT_SUPPORTED); }
CUresult cuEventElapsedTime(float *ms, void *a, void *b) { (void)a, (void)b; *ms = 0; return OK; }
CUresult cuEventDestroy_v2(void *e) { (void)e; return OK; }

/* textures: not needed for the primitives */
#define UNSUPPORTED(name) \
    CUresult name(void) { return NOT_SUPPORTED; }
UNSUPPORTED(cuArray3DCreate_v2)
UNSUPPORTED(cuArrayDestroy)
UNSUPPORTED(cuMemcpy3DAsync_v2)
UNSUPPORTED(cuTexObjectCreate)
UNSUPPORTED(cuTexObjectDestroy)
