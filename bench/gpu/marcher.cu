// marcher.cu: the hand-written ray marcher of marcher.h on the GPU, one
// thread a pixel, over a scene that dpprender --scene DIR wrote, so that
// dpp's fused renderers are timed against what one would write by hand.
// Times the kernel with CUDA events (median of RUNS after 3 warm-ups), then
// runs a counting copy once for the samples taken, and writes the image.
// Prints: marcher: WxH, N samples a ray, M ms (kernel median of R), S
// samples taken, peak device bytes.
//
// usage: marcher SCENE_DIR OUT.npy [RUNS]
#include "marcher_load.h"

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <vector>

#define CK(call) check_cuda((call), #call, __LINE__)
static void check_cuda(cudaError_t e, const char *what, int line)
{
    if (e != cudaSuccess) {
        fprintf(stderr, "marcher: %s failed at line %d: %s\n", what, line, cudaGetErrorString(e));
        exit(1);
    }
}

template <bool COUNT>
__global__ void __launch_bounds__(256) march_kernel(MarchScene s, float *img, unsigned long long *taken)
{
    const int px = blockIdx.x * blockDim.x + threadIdx.x, py = blockIdx.y * blockDim.y + threadIdx.y;
    if (px >= s.w || py >= s.h)
        return;
    int64_t n = 0;
    MarchVec c = march_pixel(&s, py, px, &n);
    float *o = img + 3 * ((size_t)py * s.w + px);
    o[0] = c.x, o[1] = c.y, o[2] = c.z;
    if (COUNT)
        atomicAdd(taken, (unsigned long long)n);
}

template <class T> static T *upload(const dpp_npy &a, size_t *bytes)
{
    T *p = nullptr;
    size_t n = (size_t)a.count * sizeof(T);
    CK(cudaMalloc(&p, n ? n : 1));
    CK(cudaMemcpy(p, a.data, n, cudaMemcpyHostToDevice));
    *bytes += n;
    return p;
}

int main(int argc, char **argv)
{
    if (argc < 3) {
        fprintf(stderr, "usage: marcher SCENE_DIR OUT.npy [RUNS]\n");
        return 2;
    }
    int runs = argc > 3 ? atoi(argv[3]) : 20;
    MarchScene s;
    dpp_npy arrays[3];
    char err[1024];
    if (march_load(argv[1], &s, arrays, err, sizeof err)) {
        fprintf(stderr, "marcher: %s\n", err);
        return 1;
    }
    size_t bytes = 0, image = sizeof(float) * 3 * (size_t)s.w * s.h;
    MarchScene d = s;
    d.vol = upload<uint8_t>(arrays[0], &bytes);
    d.tf = upload<float>(arrays[1], &bytes);
    d.occ = upload<float>(arrays[2], &bytes);
    float *img = nullptr;
    unsigned long long *taken = nullptr;
    CK(cudaMalloc(&img, image));
    CK(cudaMalloc(&taken, sizeof *taken));
    bytes += image + sizeof *taken;
    dim3 block(16, 16), grid((s.w + 15) / 16, (s.h + 15) / 16);
    cudaEvent_t start, stop;
    CK(cudaEventCreate(&start));
    CK(cudaEventCreate(&stop));
    std::vector<double> ms;
    for (int i = 0; i < runs + 3; i++) {
        CK(cudaEventRecord(start));
        march_kernel<false><<<grid, block>>>(d, img, taken);
        CK(cudaGetLastError());
        CK(cudaEventRecord(stop));
        CK(cudaEventSynchronize(stop));
        float t = 0;
        CK(cudaEventElapsedTime(&t, start, stop));
        if (i >= 3)
            ms.push_back(t);
    }
    std::sort(ms.begin(), ms.end());
    double median = ms.empty() ? 0 : ms.size() % 2 ? ms[ms.size() / 2] : (ms[ms.size() / 2 - 1] + ms[ms.size() / 2]) / 2;
    CK(cudaMemset(taken, 0, sizeof *taken));
    march_kernel<true><<<grid, block>>>(d, img, taken);
    CK(cudaGetLastError());
    unsigned long long count = 0;
    CK(cudaMemcpy(&count, taken, sizeof count, cudaMemcpyDeviceToHost));
    std::vector<float> host(3 * (size_t)s.w * s.h);
    CK(cudaMemcpy(host.data(), img, image, cudaMemcpyDeviceToHost));
    if (march_write(argv[2], host.data(), &s, err, sizeof err)) {
        fprintf(stderr, "marcher: %s\n", err);
        return 1;
    }
    cudaDeviceProp prop;
    CK(cudaGetDeviceProperties(&prop, 0));
    printf("marcher on %s: %dx%d, %d samples a ray, %.3f ms (kernel, median of %d), %llu samples taken, "
           "device bytes %zu\n", prop.name, s.w, s.h, s.nsamples, median, runs, count, bytes);
    for (void *p : {(void *)d.vol, (void *)d.tf, (void *)d.occ, (void *)img, (void *)taken})
        CK(cudaFree(p));
    for (int i = 0; i < 3; i++)
        dpp_npy_free(&arrays[i]);
    return 0;
}
