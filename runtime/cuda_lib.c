/* cuda_lib.c: NVRTC and the CUDA driver, opened with dlopen.
 *
 * Nothing links against libcuda or libnvrtc, so one binary runs on machines
 * with and without them; each library is opened once (pthread_once) and
 * every entry point is looked up by its versioned name.  The handful of
 * driver types needed are declared here rather than taken from cuda.h, so
 * that the build needs no CUDA Toolkit either.
 */
#include "cuda_lib.h"

#include <dlfcn.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---- NVRTC ---- */

typedef struct _nvrtcProgram *nvrtcProgram;
typedef int nvrtcResult;

static struct {
    void *lib;
    char error[1024];
    int major, minor;
    const char *(*GetErrorString)(nvrtcResult);
    nvrtcResult (*Version)(int *, int *);
    nvrtcResult (*CreateProgram)(nvrtcProgram *, const char *, const char *, int, const char *const *,
                                 const char *const *);
    nvrtcResult (*DestroyProgram)(nvrtcProgram *);
    nvrtcResult (*CompileProgram)(nvrtcProgram, int, const char *const *);
    nvrtcResult (*GetProgramLogSize)(nvrtcProgram, size_t *);
    nvrtcResult (*GetProgramLog)(nvrtcProgram, char *);
    nvrtcResult (*GetPTXSize)(nvrtcProgram, size_t *);
    nvrtcResult (*GetPTX)(nvrtcProgram, char *);
    nvrtcResult (*GetCUBINSize)(nvrtcProgram, size_t *);
    nvrtcResult (*GetCUBIN)(nvrtcProgram, char *);
    nvrtcResult (*GetNumSupportedArchs)(int *);
    nvrtcResult (*GetSupportedArchs)(int *);
} nv;

static pthread_once_t nv_once = PTHREAD_ONCE_INIT;

static void *open_first(const char *env, const char *const *names, char *tried, size_t tried_size)
{
    const char *given = getenv(env);
    size_t used = 0;
    if (given && *given) {
        void *h = dlopen(given, RTLD_NOW | RTLD_LOCAL);
        if (h)
            return h;
        snprintf(tried, tried_size, "%s=%s: %s", env, given, dlerror());
        return NULL;
    }
    for (int i = 0; names[i]; i++) {
        void *h = dlopen(names[i], RTLD_NOW | RTLD_LOCAL);
        if (h)
            return h;
        if (used < tried_size)
            used += (size_t)snprintf(tried + used, tried_size - used, "%s%s", i ? ", " : "", names[i]);
    }
    return NULL;
}

#define LOOKUP(table, lib, field, name)                                                                         \
    do {                                                                                                       \
        *(void **)&table.field = dlsym(lib, name);                                                             \
        if (!table.field) {                                                                                    \
            snprintf(table.error, sizeof table.error, "the library it loaded has no %s", name);                           \
            ok = false;                                                                                        \
        }                                                                                                      \
    } while (0)

static void nv_load(void)
{
    static const char *const names[] = {"libnvrtc.so.13", "libnvrtc.so.12", "libnvrtc.so",
                                        "/usr/local/cuda/lib64/libnvrtc.so.13", "/usr/local/cuda/lib64/libnvrtc.so",
                                        NULL};
    char tried[768] = "";
    void *lib = open_first("DPP_NVRTC", names, tried, sizeof tried);
    if (!lib) {
        snprintf(nv.error, sizeof nv.error,
                 "NVRTC could not be loaded (tried %s); install the CUDA Toolkit or set DPP_NVRTC to libnvrtc.so",
                 tried);
        return;
    }
    bool ok = true;
    LOOKUP(nv, lib, GetErrorString, "nvrtcGetErrorString");
    LOOKUP(nv, lib, Version, "nvrtcVersion");
    LOOKUP(nv, lib, CreateProgram, "nvrtcCreateProgram");
    LOOKUP(nv, lib, DestroyProgram, "nvrtcDestroyProgram");
    LOOKUP(nv, lib, CompileProgram, "nvrtcCompileProgram");
    LOOKUP(nv, lib, GetProgramLogSize, "nvrtcGetProgramLogSize");
    LOOKUP(nv, lib, GetProgramLog, "nvrtcGetProgramLog");
    LOOKUP(nv, lib, GetPTXSize, "nvrtcGetPTXSize");
    LOOKUP(nv, lib, GetPTX, "nvrtcGetPTX");
    LOOKUP(nv, lib, GetCUBINSize, "nvrtcGetCUBINSize");
    LOOKUP(nv, lib, GetCUBIN, "nvrtcGetCUBIN");
    LOOKUP(nv, lib, GetNumSupportedArchs, "nvrtcGetNumSupportedArchs");
    LOOKUP(nv, lib, GetSupportedArchs, "nvrtcGetSupportedArchs");
    if (!ok) {
        dlclose(lib);
        return;
    }
    if (nv.Version(&nv.major, &nv.minor) != 0) {
        snprintf(nv.error, sizeof nv.error, "nvrtcVersion failed");
        dlclose(lib);
        return;
    }
    nv.lib = lib;
}

bool nvrtc_available(char *err, size_t err_size, int *major, int *minor)
{
    pthread_once(&nv_once, nv_load);
    if (!nv.lib) {
        snprintf(err, err_size, "%s", nv.error);
        return false;
    }
    if (major)
        *major = nv.major;
    if (minor)
        *minor = nv.minor;
    return true;
}

/* The architectures NVRTC compiles for; 0 when it cannot say. */
static int supported_archs(int archs[256])
{
    int n = 0;
    if (!nvrtc_available(NULL, 0, NULL, NULL) || nv.GetNumSupportedArchs(&n) != 0 || n <= 0 || n > 256 ||
        nv.GetSupportedArchs(archs) != 0)
        return 0;
    return n;
}

bool nvrtc_supports(int sm)
{
    int archs[256], n = supported_archs(archs);
    for (int i = 0; i < n; i++)
        if (archs[i] == sm)
            return true;
    return false;
}

int nvrtc_newest_arch(void)
{
    int archs[256], n = supported_archs(archs), best = 0;
    for (int i = 0; i < n; i++)
        if (archs[i] > best)
            best = archs[i];
    return best;
}

/* arch: sm_NN (a cubin unless PTX is asked for) or compute_NN (PTX). */
dpp_status dpp_cuda_compile(const char *source, const char *name, const char *arch, int want_cubin, char **out,
                            size_t *size, char *log, size_t log_size)
{
    *out = NULL;
    *size = 0;
    if (!nvrtc_available(log, log_size, NULL, NULL))
        return DPP_ERROR_TARGET;
    int number = 0;
    bool real = !strncmp(arch, "sm_", 3), virt = !strncmp(arch, "compute_", 8);
    const char *digits = real ? arch + 3 : virt ? arch + 8 : "";
    char *end = NULL;
    number = (int)strtol(digits, &end, 10);
    if ((!real && !virt) || !*digits || (*end && strcmp(end, "a")) || number <= 0) {
        snprintf(log, log_size, "unknown architecture '%s' (expected sm_NN or compute_NN, such as sm_90)", arch);
        return DPP_ERROR_ARGUMENT;
    }
    if (!nvrtc_supports(number)) {
        snprintf(log, log_size, "NVRTC %d.%d does not support %s (newest: sm_%d)", nv.major, nv.minor, arch,
                 nvrtc_newest_arch());
        return DPP_ERROR_TARGET;
    }
    bool cubin = want_cubin && real;
    char archopt[64];
    /* PTX from an sm_ name: ask for the virtual architecture */
    snprintf(archopt, sizeof archopt, "--gpu-architecture=%s%s", cubin ? "sm_" : "compute_", digits);
    /* the CPU's rules: no contraction of a * b + c into one rounding,
     * IEEE division and square root, denormals kept */
    const char *opts[] = {archopt, "-std=c++17", "--fmad=false", "--prec-div=true", "--prec-sqrt=true", "--ftz=false",
                          "-default-device", "--diag-suppress=177" /* unused prelude functions */};
    nvrtcProgram prog;
    char file[256];
    snprintf(file, sizeof file, "%s.cu", name ? name : "dpp");
    nvrtcResult r = nv.CreateProgram(&prog, source, file, 0, NULL, NULL);
    if (r != 0) {
        snprintf(log, log_size, "nvrtcCreateProgram: %s", nv.GetErrorString(r));
        return DPP_ERROR_TARGET;
    }
    r = nv.CompileProgram(prog, (int)(sizeof opts / sizeof opts[0]), opts);
    size_t nlog = 0;
    if (nv.GetProgramLogSize(prog, &nlog) != 0)
        nlog = 0; /* no log to show */
    char *text = malloc(nlog + 1);
    if (text) {
        text[0] = 0;
        if (nlog && nv.GetProgramLog(prog, text) != 0)
            text[0] = 0;
        text[nlog] = 0;
    }
    if (r != 0) {
        snprintf(log, log_size, "NVRTC could not compile the generated kernels (%s):\n%s", nv.GetErrorString(r),
                 text ? text : "(no log)");
        free(text);
        nv.DestroyProgram(&prog);
        return DPP_ERROR_TARGET;
    }
    free(text);
    size_t n = 0;
    r = cubin ? nv.GetCUBINSize(prog, &n) : nv.GetPTXSize(prog, &n);
    char *data = r == 0 ? malloc(n ? n : 1) : NULL;
    if (data)
        r = cubin ? nv.GetCUBIN(prog, data) : nv.GetPTX(prog, data);
    nv.DestroyProgram(&prog);
    if (r != 0 || !data) {
        free(data);
        snprintf(log, log_size, "NVRTC gave no %s", cubin ? "cubin" : "PTX");
        return DPP_ERROR_TARGET;
    }
    *out = data;
    *size = n;
    if (log_size)
        log[0] = 0;
    return DPP_OK;
}

/* ---- the driver ---- */

CudaDriver cu;
static pthread_once_t cu_once = PTHREAD_ONCE_INIT;

static void cu_load(void)
{
    static const char *const names[] = {"libcuda.so.1", "libcuda.so", NULL};
    char tried[256] = "";
    void *lib = open_first("DPP_LIBCUDA", names, tried, sizeof tried);
    if (!lib) {
        snprintf(cu.error, sizeof cu.error, "no CUDA driver on this machine (could not load %s)", tried);
        return;
    }
    bool ok = true;
    LOOKUP(cu, lib, Init, "cuInit");
    LOOKUP(cu, lib, DriverGetVersion, "cuDriverGetVersion");
    LOOKUP(cu, lib, GetErrorString, "cuGetErrorString");
    LOOKUP(cu, lib, GetErrorName, "cuGetErrorName");
    LOOKUP(cu, lib, DeviceGetCount, "cuDeviceGetCount");
    LOOKUP(cu, lib, DeviceGet, "cuDeviceGet");
    LOOKUP(cu, lib, DeviceGetName, "cuDeviceGetName");
    LOOKUP(cu, lib, DeviceGetAttribute, "cuDeviceGetAttribute");
    LOOKUP(cu, lib, DevicePrimaryCtxRetain, "cuDevicePrimaryCtxRetain");
    LOOKUP(cu, lib, DevicePrimaryCtxRelease, "cuDevicePrimaryCtxRelease_v2");
    LOOKUP(cu, lib, CtxSetCurrent, "cuCtxSetCurrent");
    LOOKUP(cu, lib, CtxSynchronize, "cuCtxSynchronize");
    LOOKUP(cu, lib, ModuleLoadData, "cuModuleLoadData");
    LOOKUP(cu, lib, ModuleUnload, "cuModuleUnload");
    LOOKUP(cu, lib, ModuleGetFunction, "cuModuleGetFunction");
    LOOKUP(cu, lib, OccupancyMaxActiveBlocksPerMultiprocessor, "cuOccupancyMaxActiveBlocksPerMultiprocessor");
    LOOKUP(cu, lib, LaunchKernel, "cuLaunchKernel");
    LOOKUP(cu, lib, MemAlloc, "cuMemAlloc_v2");
    LOOKUP(cu, lib, MemFree, "cuMemFree_v2");
    LOOKUP(cu, lib, MemGetInfo, "cuMemGetInfo_v2");
    LOOKUP(cu, lib, MemcpyHtoD, "cuMemcpyHtoD_v2");
    LOOKUP(cu, lib, MemcpyDtoH, "cuMemcpyDtoH_v2");
    LOOKUP(cu, lib, MemcpyDtoHAsync, "cuMemcpyDtoHAsync_v2");
    LOOKUP(cu, lib, MemAllocHost, "cuMemAllocHost_v2");
    LOOKUP(cu, lib, MemFreeHost, "cuMemFreeHost");
    LOOKUP(cu, lib, MemcpyDtoD, "cuMemcpyDtoD_v2");
    LOOKUP(cu, lib, MemsetD32Async, "cuMemsetD32Async");
    LOOKUP(cu, lib, EventCreate, "cuEventCreate");
    LOOKUP(cu, lib, EventRecord, "cuEventRecord");
    LOOKUP(cu, lib, EventSynchronize, "cuEventSynchronize");
    LOOKUP(cu, lib, EventElapsedTime, "cuEventElapsedTime");
    LOOKUP(cu, lib, EventDestroy, "cuEventDestroy_v2");
    LOOKUP(cu, lib, Array3DCreate, "cuArray3DCreate_v2");
    LOOKUP(cu, lib, ArrayDestroy, "cuArrayDestroy");
    LOOKUP(cu, lib, Memcpy3DAsync, "cuMemcpy3DAsync_v2");
    LOOKUP(cu, lib, TexObjectCreate, "cuTexObjectCreate");
    LOOKUP(cu, lib, TexObjectDestroy, "cuTexObjectDestroy");
    if (!ok) {
        dlclose(lib);
        return;
    }
    CUresult r = cu.Init(0);
    if (r != 0) {
        const char *name = NULL;
        cu.GetErrorName(r, &name);
        snprintf(cu.error, sizeof cu.error, "the CUDA driver found no usable GPU (cuInit: %s)",
                 name ? name : "unknown error");
        dlclose(lib);
        return;
    }
    cu.DriverGetVersion(&cu.version);
    cu.lib = lib;
}

bool cuda_driver_load(char *err, size_t err_size)
{
    pthread_once(&cu_once, cu_load);
    if (!cu.lib) {
        snprintf(err, err_size, "%s", cu.error);
        return false;
    }
    return true;
}

const char *cuda_error_text(CUresult r)
{
    static __thread char text[256];
    const char *name = NULL, *what = NULL;
    if (cu.lib) {
        cu.GetErrorName(r, &name);
        cu.GetErrorString(r, &what);
    }
    snprintf(text, sizeof text, "%s (%s)", name ? name : "CUDA error", what ? what : "no description");
    return text;
}
