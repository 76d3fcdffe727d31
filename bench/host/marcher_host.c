/* The hand-written ray marcher of bench/gpu/marcher.h on the CPU, one pixel
 * after another: checks that it renders what dpp's renderers render for
 * the same inputs (tests/renderers/marcher_baseline.py), on a machine
 * without a GPU.  usage: marcher_host SCENE_DIR OUT.npy */
#include "marcher_load.h"

#include <stdlib.h>

int main(int argc, char **argv)
{
    if (argc != 3) {
        fprintf(stderr, "usage: marcher_host SCENE_DIR OUT.npy\n");
        return 2;
    }
    MarchScene s;
    dpp_npy arrays[3];
    char err[1024];
    if (march_load(argv[1], &s, arrays, err, sizeof err)) {
        fprintf(stderr, "marcher_host: %s\n", err);
        return 1;
    }
    float *img = malloc(sizeof(float) * 3 * (size_t)s.w * (size_t)s.h);
    if (!img) {
        fprintf(stderr, "marcher_host: out of memory\n");
        return 1;
    }
    int64_t taken = 0;
    for (int py = 0; py < s.h; py++)
        for (int px = 0; px < s.w; px++) {
            MarchVec c = march_pixel(&s, py, px, &taken);
            float *o = img + 3 * ((size_t)py * (size_t)s.w + (size_t)px);
            o[0] = c.x, o[1] = c.y, o[2] = c.z;
        }
    int status = march_write(argv[2], img, &s, err, sizeof err);
    if (status)
        fprintf(stderr, "marcher_host: %s\n", err);
    else
        printf("marcher_host: %dx%d, %d samples a ray, %lld samples taken\n", s.w, s.h, s.nsamples, (long long)taken);
    free(img);
    for (int i = 0; i < 3; i++)
        dpp_npy_free(&arrays[i]);
    return status;
}
