/* Reading a scene that dpprender --scene DIR wrote (volume.npy, tf.npy,
 * occupancy.npy and scene.txt), and writing the marcher's image. */
#ifndef DPP_MARCHER_LOAD_H
#define DPP_MARCHER_LOAD_H

#include "dpp.h"
#include "marcher.h"

#include <stdio.h>
#include <string.h>

/* The scene in dir as a MarchScene whose arrays point into arrays[0..2]
 * (host memory, freed with dpp_npy_free).  0, or 1 with a message naming
 * the file and the problem in err. */
static int march_load(const char *dir, MarchScene *s, dpp_npy arrays[3], char *err, size_t err_size)
{
    static const char *const names[3] = {"volume.npy", "tf.npy", "occupancy.npy"};
    static const int ranks[3] = {3, 2, 3};
    static const dpp_dtype types[3] = {DPP_U8, DPP_F32, DPP_F32};
    char path[900]; /* leaves room for a message about it in err */
    memset(s, 0, sizeof *s);
    memset(arrays, 0, 3 * sizeof arrays[0]);
    for (int i = 0; i < 3; i++) {
        snprintf(path, sizeof path, "%s/%s", dir, names[i]);
        if (dpp_npy_read(path, &arrays[i], err, err_size))
            return 1;
        if (arrays[i].ndim != ranks[i] || arrays[i].dtype != types[i] || (i == 1 && arrays[i].shape[1] != 4)) {
            snprintf(err, err_size, "%s: expected %s", path,
                     i == 0 ? "a u8 volume [nz][ny][nx]" : i == 1 ? "an f32 table [n][4]" : "an f32 grid [z][y][x]");
            return 1;
        }
    }
    s->vol = (const uint8_t *)arrays[0].data;
    s->nz = (int)arrays[0].shape[0], s->ny = (int)arrays[0].shape[1], s->nx = (int)arrays[0].shape[2];
    s->tf = (const float *)arrays[1].data;
    s->ntf = (int)arrays[1].shape[0];
    s->occ = (const float *)arrays[2].data;
    s->obz = (int)arrays[2].shape[0], s->oby = (int)arrays[2].shape[1], s->obx = (int)arrays[2].shape[2];
    snprintf(path, sizeof path, "%s/scene.txt", dir);
    FILE *f = fopen(path, "r");
    if (!f) {
        snprintf(err, err_size, "%s: cannot open", path);
        return 1;
    }
    struct {
        const char *name;
        float *v;
        int n;
    } floats[] = {{"vscale", &s->vscale, 1},    {"voff", &s->voff, 1},   {"step", &s->step, 1},
                  {"spacing", &s->spacing.x, 3}, {"eye", &s->eye.x, 3},   {"right", &s->right.x, 3},
                  {"up", &s->up.x, 3},           {"fwd", &s->fwd.x, 3},   {"background", &s->background.x, 3}};
    struct {
        const char *name;
        int *v;
    } ints[] = {{"brick", &s->brick}, {"w", &s->w}, {"h", &s->h}, {"nsamples", &s->nsamples}};
    int seen = 0, line = 0;
    char text[512], name[64];
    while (fgets(text, sizeof text, f)) {
        line++;
        int used = 0, ok = 0;
        if (sscanf(text, "%63s%n", name, &used) != 1)
            continue;
        for (size_t i = 0; i < sizeof floats / sizeof floats[0]; i++)
            if (!strcmp(name, floats[i].name)) {
                float *v = floats[i].v; /* x, y, z of a MarchVec are consecutive floats */
                ok = floats[i].n == 1 ? sscanf(text + used, "%f", v) == 1
                                      : sscanf(text + used, "%f %f %f", v, v + 1, v + 2) == 3;
                seen++;
            }
        for (size_t i = 0; i < sizeof ints / sizeof ints[0]; i++)
            if (!strcmp(name, ints[i].name)) {
                ok = sscanf(text + used, "%d", ints[i].v) == 1;
                seen++;
            }
        if (!ok) {
            fclose(f);
            snprintf(err, err_size, "%s:%d: cannot read '%s'", path, line, name);
            return 1;
        }
    }
    fclose(f);
    if (seen != 13 || s->w < 1 || s->h < 1 || s->nsamples < 1 || s->brick < 1 || s->ntf < 1) {
        snprintf(err, err_size, "%s: expected the 13 settings dpprender --scene writes", path);
        return 1;
    }
    if (s->obx == 1 && s->oby == 1 && s->obz == 1)
        s->brick = 1 << 30; /* one brick: no skipping */
    return 0;
}

/* img, [h][w][3] floats, to path as .npy: 0, or 1 with the message in err */
static int march_write(const char *path, float *img, const MarchScene *s, char *err, size_t err_size)
{
    dpp_npy out;
    memset(&out, 0, sizeof out);
    out.dtype = DPP_F32;
    out.ndim = 3;
    out.shape[0] = s->h, out.shape[1] = s->w, out.shape[2] = 3;
    out.count = 3 * (int64_t)s->w * s->h;
    out.data = img;
    return dpp_npy_write(path, &out, err, err_size) ? 1 : 0;
}

#endif
