/* A stand-in libcuda.so.1 for machines without a GPU: every entry point the
 * runtime looks up exists, and cuInit reports what DPP_STUB_MODE says
 * ("no-device": CUDA_ERROR_NO_DEVICE, the default; "zero": success, then
 * no devices; "broken": CUDA_ERROR_UNKNOWN from cuInit).  The CUDA target
 * must turn each into a clear error, never a crash. */
#include <stdlib.h>
#include <string.h>

typedef int CUresult;
enum { OK = 0, NOT_INITIALIZED = 3, NO_DEVICE = 100, UNKNOWN = 999 };

static const char *mode(void)
{
    const char *m = getenv("DPP_STUB_MODE");
    return m ? m : "no-device";
}

CUresult cuInit(unsigned flags)
{
    (void)flags;
    if (!strcmp(mode(), "zero"))
        return OK;
    return !strcmp(mode(), "broken") ? UNKNOWN : NO_DEVICE;
}

CUresult cuGetErrorName(CUresult r, const char **name)
{
    *name = r == NO_DEVICE ? "CUDA_ERROR_NO_DEVICE" : r == NOT_INITIALIZED ? "CUDA_ERROR_NOT_INITIALIZED"
                                                                            : "CUDA_ERROR_UNKNOWN";
    return OK;
}

CUresult cuGetErrorString(CUresult r, const char **text)
{
    *text = r == NO_DEVICE ? "no CUDA-capable device is detected" : "unknown error";
    return OK;
}

CUresult cuDriverGetVersion(int *v)
{
    *v = 13000;
    return OK;
}

CUresult cuDeviceGetCount(int *n)
{
    *n = 0;
    return OK;
}

/* everything else fails as an uninitialised driver would */
#define FAILS(name) \
    CUresult name(void) { return NOT_INITIALIZED; }
FAILS(cuDeviceGet)
FAILS(cuDeviceGetName)
FAILS(cuDeviceGetAttribute)
FAILS(cuDevicePrimaryCtxRetain)
FAILS(cuDevicePrimaryCtxRelease_v2)
FAILS(cuCtxSetCurrent)
FAILS(cuCtxSynchronize)
FAILS(cuModuleLoadData)
FAILS(cuModuleUnload)
FAILS(cuModuleGetFunction)
FAILS(cuOccupancyMaxActiveBlocksPerMultiprocessor)
FAILS(cuLaunchKernel)
FAILS(cuMemAlloc_v2)
FAILS(cuMemFree_v2)
FAILS(cuMemGetInfo_v2)
FAILS(cuMemcpyHtoD_v2)
FAILS(cuMemcpyDtoH_v2)
FAILS(cuMemcpyDtoHAsync_v2)
FAILS(cuMemAllocHost_v2)
FAILS(cuMemFreeHost)
FAILS(cuMemcpyDtoD_v2)
FAILS(cuMemsetD32Async)
FAILS(cuEventCreate)
FAILS(cuEventRecord)
FAILS(cuEventSynchronize)
FAILS(cuEventElapsedTime)
FAILS(cuEventDestroy_v2)
FAILS(cuArray3DCreate_v2)
FAILS(cuArrayDestroy)
FAILS(cuMemcpy3DAsync_v2)
FAILS(cuTexObjectCreate)
FAILS(cuTexObjectDestroy)
