/* A hand-written front-to-back ray marcher for one pixel, the baseline that
 * dpp's fused renderers are measured against (bench/gpu/marcher.cu on the
 * GPU, bench/host/marcher_host.c on the CPU).  It renders what render.dpp's
 * renderers render for the same inputs (dpprender --scene): sample k of a
 * ray at t_near + (k + 1/2) step inside the volume's box [-1/2, n - 1/2]
 * voxels, trilinear samples of a u8 volume (0 outside the box, clamped to
 * the outer voxel centres inside it), the transfer function's (r, g, b,
 * kappa) interpolated linearly over s = sample * vscale + voff in [0, 1],
 * emission-absorption compositing, samples in empty bricks of the occupancy
 * grid skipped, and the ray ended once its transmittance is below 1e-4.
 * Written as one would by hand: one thread a ray, a loop that stops at the
 * ray's exit, everything in registers.  C99 and CUDA C++ alike. */
#ifndef DPP_MARCHER_H
#define DPP_MARCHER_H

#include <math.h>
#include <stdint.h>

#ifdef __CUDACC__
#define MARCH_FN __host__ __device__ static inline
#else
#define MARCH_FN static inline
#endif
/* the scene's arrays are read-only for a render: on the GPU through the
 * read-only data cache */
#ifdef __CUDA_ARCH__
#define MARCH_LOAD(p) __ldg(p)
#else
#define MARCH_LOAD(p) (*(p))
#endif

typedef struct {
    float x, y, z;
} MarchVec;

/* the render's inputs, as dpprender --scene writes them */
typedef struct {
    const uint8_t *vol;    /* [nz][ny][nx] */
    int nx, ny, nz;
    const float *tf;       /* [ntf][4]: r, g, b, kappa per world unit */
    int ntf;
    const float *occ;      /* [obz][oby][obx]: 0 where a brick adds nothing */
    int obx, oby, obz, brick;
    float vscale, voff, step;
    MarchVec spacing, eye, right, up, fwd, background;
    int w, h, nsamples;
} MarchScene;

MARCH_FN MarchVec mv(float x, float y, float z)
{
    MarchVec r = {x, y, z};
    return r;
}

/* trilinear sample at p in voxel coordinates (x along nx) */
MARCH_FN float march_sample(const MarchScene *s, MarchVec p)
{
    const float q[3] = {p.x, p.y, p.z};
    const int n[3] = {s->nx, s->ny, s->nz};
    int i0[3], i1[3];
    float t[3];
    for (int a = 0; a < 3; a++) {
        if (!(q[a] >= -0.5f && q[a] <= (float)n[a] - 0.5f))
            return 0.0f;
        float c = fminf(fmaxf(q[a], 0.0f), (float)(n[a] - 1));
        float f = floorf(c);
        i0[a] = (int)f;
        i1[a] = i0[a] + 1 < n[a] ? i0[a] + 1 : n[a] - 1;
        t[a] = c - f;
    }
    const int64_t nx = s->nx, ny = s->ny;
    const uint8_t *r00 = s->vol + (i0[2] * ny + i0[1]) * nx, *r01 = s->vol + (i0[2] * ny + i1[1]) * nx;
    const uint8_t *r10 = s->vol + (i1[2] * ny + i0[1]) * nx, *r11 = s->vol + (i1[2] * ny + i1[1]) * nx;
    float v000 = MARCH_LOAD(r00 + i0[0]), v001 = MARCH_LOAD(r00 + i1[0]);
    float v010 = MARCH_LOAD(r01 + i0[0]), v011 = MARCH_LOAD(r01 + i1[0]);
    float v100 = MARCH_LOAD(r10 + i0[0]), v101 = MARCH_LOAD(r10 + i1[0]);
    float v110 = MARCH_LOAD(r11 + i0[0]), v111 = MARCH_LOAD(r11 + i1[0]);
    float c00 = v000 + t[0] * (v001 - v000), c01 = v010 + t[0] * (v011 - v010);
    float c10 = v100 + t[0] * (v101 - v100), c11 = v110 + t[0] * (v111 - v110);
    float c0 = c00 + t[1] * (c01 - c00), c1 = c10 + t[1] * (c11 - c10);
    return c0 + t[2] * (c1 - c0);
}

/* whether the brick a sample at p reads from can add anything */
MARCH_FN int march_occupied(const MarchScene *s, MarchVec p)
{
    int i = (int)fminf(fmaxf(p.x, 0.0f), (float)(s->nx - 1)) / s->brick;
    int j = (int)fminf(fmaxf(p.y, 0.0f), (float)(s->ny - 1)) / s->brick;
    int k = (int)fminf(fmaxf(p.z, 0.0f), (float)(s->nz - 1)) / s->brick;
    i = i < s->obx - 1 ? i : s->obx - 1;
    j = j < s->oby - 1 ? j : s->oby - 1;
    k = k < s->obz - 1 ? k : s->obz - 1;
    return MARCH_LOAD(s->occ + ((int64_t)k * s->oby + j) * s->obx + i) != 0.0f;
}

/* the radiance through pixel (py, px); *taken counts the samples classified */
MARCH_FN MarchVec march_pixel(const MarchScene *s, int py, int px, int64_t *taken)
{
    float u = ((float)px + 0.5f) / (float)s->w * 2.0f - 1.0f;
    float v = 1.0f - ((float)py + 0.5f) / (float)s->h * 2.0f;
    MarchVec d = mv(s->fwd.x + u * s->right.x + v * s->up.x, s->fwd.y + u * s->right.y + v * s->up.y,
                    s->fwd.z + u * s->right.z + v * s->up.z);
    float len = sqrtf(d.x * d.x + d.y * d.y + d.z * d.z);
    d = mv(d.x / len, d.y / len, d.z / len);
    /* the span inside the box [-1/2, n - 1/2] voxels, in world units */
    const float lo[3] = {-0.5f * s->spacing.x, -0.5f * s->spacing.y, -0.5f * s->spacing.z};
    const float hi[3] = {((float)s->nx - 0.5f) * s->spacing.x, ((float)s->ny - 0.5f) * s->spacing.y,
                         ((float)s->nz - 0.5f) * s->spacing.z};
    const float e[3] = {s->eye.x, s->eye.y, s->eye.z}, dd[3] = {d.x, d.y, d.z};
    float t0 = 0.0f, t1 = INFINITY;
    for (int a = 0; a < 3; a++) {
        float ta = (lo[a] - e[a]) / dd[a], tb = (hi[a] - e[a]) / dd[a];
        t0 = fmaxf(t0, fminf(ta, tb));
        t1 = fminf(t1, fmaxf(ta, tb));
    }
    float lr = 0.0f, lg = 0.0f, lb = 0.0f, trans = 1.0f;
    for (int k = 0; k < s->nsamples; k++) {
        float t = t0 + ((float)k + 0.5f) * s->step;
        if (!(t < t1))
            break; /* past the exit: the rest add nothing */
        MarchVec p = mv((s->eye.x + t * d.x) / s->spacing.x, (s->eye.y + t * d.y) / s->spacing.y,
                        (s->eye.z + t * d.z) / s->spacing.z);
        if (!march_occupied(s, p))
            continue;
        ++*taken;
        float x = march_sample(s, p) * s->vscale + s->voff;
        float c = fminf(fmaxf(x, 0.0f), 1.0f), pos = c * (float)(s->ntf - 1), f = floorf(pos), wgt = pos - f;
        int i0 = (int)f, i1 = i0 + 1 < s->ntf ? i0 + 1 : s->ntf - 1;
        float a[4], b[4];
        for (int q = 0; q < 4; q++) {
            a[q] = MARCH_LOAD(s->tf + 4 * i0 + q);
            b[q] = MARCH_LOAD(s->tf + 4 * i1 + q);
        }
        float kd = (a[3] + wgt * (b[3] - a[3])) * s->step;
        float alpha = 1.0f - expf(-kd);
        lr += trans * (a[0] + wgt * (b[0] - a[0])) * kd;
        lg += trans * (a[1] + wgt * (b[1] - a[1])) * kd;
        lb += trans * (a[2] + wgt * (b[2] - a[2])) * kd;
        trans *= 1.0f - alpha;
        if (trans < 1e-4f)
            break; /* opaque: what is behind adds less than 1e-4 */
    }
    return mv(lr + s->background.x * trans, lg + s->background.y * trans, lb + s->background.z * trans);
}

#endif
