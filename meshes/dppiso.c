/* dppiso: the isosurface of a volume at a value, by meshes/isosurface.dpp
 * (marching cubes as data-parallel passes), written as a binary PLY of
 * vertices, normals and triangles that ParaView and MeshLab open.
 *
 * The volume is a NIfTI-1 file, a raw file, or the renderers' procedural
 * mixing layer (renderers/procedural.dpp, made on the target), read by
 * renderers/volume.c as dpprender reads it.  The value is in the volume's
 * physical units (NIfTI's scl_slope and scl_inter); positions are written in
 * world units (voxel index times spacing, the grid's first point at the
 * origin) or, with --voxel-units, in voxels.
 */
#include "dpp.h"
#include "programs.h"
#include "volume.h"

#include <math.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifndef DPP_MESHES_DIR
#define DPP_MESHES_DIR "meshes"
#endif
#ifndef DPP_RENDERERS_DIR
#define DPP_RENDERERS_DIR "renderers"
#endif

static const char usage[] =
    "usage: dppiso VOLUME --value V [OPTIONS]\n"
    "volume (one of):\n"
    "  --volume FILE           a NIfTI-1 volume (.nii or .nii.gz)\n"
    "  --raw FILE --dims X,Y,Z --type u8|u16|f16|f32 [--big-endian]\n"
    "  --procedural N          the renderers' mixing layer, N^3 voxels (values 0 to 255)\n"
    "surface:\n"
    "  --value V               the iso value, in the volume's physical units (required);\n"
    "                          a point is inside where its value is V or more\n"
    "  --target cpu|cuda|interp  (default cuda when a GPU is usable, else cpu)\n"
    "  --threads N             CPU threads (default: one per core)\n"
    "output:\n"
    "  -o FILE.ply             binary PLY: x y z nx ny nz per vertex, triangles\n"
    "                          (default out/surface.ply)\n"
    "  --voxel-units           positions in voxels, not world units (index * spacing)\n"
    "  --repeat N              extract N more times and print their median kernel time\n"
    "  --no-write              extract only (for timing)\n";

static int die(const char *fmt, ...) __attribute__((format(printf, 1, 2)));
static int die(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    fprintf(stderr, "dppiso: error: ");
    vfprintf(stderr, fmt, ap);
    fprintf(stderr, "\n");
    va_end(ap);
    return 1;
}

typedef struct {
    const float *pos, *normal; /* [n][3] */
    const int32_t *tris;       /* [m][3] */
    int64_t n, m;
    double scale[3];           /* world units per voxel along x, y, z */
    const char *comment;
} Mesh;

static int write_ply(FILE *f, void *ctx)
{
    const Mesh *mesh = ctx;
    fprintf(f, "ply\nformat binary_little_endian 1.0\ncomment %s\n", mesh->comment);
    fprintf(f, "element vertex %lld\nproperty float x\nproperty float y\nproperty float z\n"
               "property float nx\nproperty float ny\nproperty float nz\n",
            (long long)mesh->n);
    fprintf(f, "element face %lld\nproperty list uchar int vertex_indices\nend_header\n", (long long)mesh->m);
    /* x86 and the other targets dpp builds for are little-endian, as the
     * file's format line says */
    for (int64_t i = 0; i < mesh->n; i++) {
        float v[6];
        for (int c = 0; c < 3; c++) {
            v[c] = (float)(mesh->pos[3 * i + c] * mesh->scale[c]);
            v[3 + c] = mesh->normal[3 * i + c];
        }
        if (fwrite(v, sizeof v, 1, f) != 1)
            return -1;
    }
    for (int64_t t = 0; t < mesh->m; t++) {
        unsigned char rec[13];
        rec[0] = 3;
        memcpy(rec + 1, mesh->tris + 3 * t, 12);
        if (fwrite(rec, sizeof rec, 1, f) != 1)
            return -1;
    }
    return ferror(f) ? -1 : 0;
}

/* One extraction: its result in *r, its run and kernel milliseconds and
 * kernel launches; 1 with the error printed if it fails. */
static int extract(dpp_context *ctx, dpp_program *prog, dpp_value *args, const char *source, dpp_value *r,
                   double *ms, double *kernel_ms, int64_t *launches)
{
    dpp_stats s0, s1;
    dpp_get_stats(ctx, &s0);
    if (dpp_run(prog, "isosurface", args, 3, r) != DPP_OK)
        return die("%s: %s", source, dpp_last_error(ctx));
    dpp_get_stats(ctx, &s1);
    *ms = s1.run_ms - s0.run_ms;
    *kernel_ms = s1.kernel_ms - s0.kernel_ms;
    *launches = s1.kernels_launched - s0.kernels_launched;
    return 0;
}

int main(int argc, char **argv)
{
    VolumeSource src = {0};
    const char *target = NULL, *ply = "out/surface.ply";
    int threads = 0, repeat = 0;
    bool have_value = false, voxel_units = false, no_write = false;
    double value = 0;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
#define NEED()                                                                                                    \
    do {                                                                                                          \
        if (!v)                                                                                                   \
            return die("%s needs a value", a);                                                                    \
        i++;                                                                                                      \
    } while (0)
        char verr[256];
        int taken = volume_option(argc, argv, &i, &src, verr, sizeof verr);
        if (taken < 0)
            return die("%s", verr);
        if (taken)
            continue;
        if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
            fputs(usage, stdout);
            return 0;
        } else if (!strcmp(a, "--value")) {
            NEED();
            if (!parse_doubles(v, &value, 1))
                return die("--value needs a finite number, not '%s'", v);
            have_value = true;
        } else if (!strcmp(a, "--target")) {
            NEED();
            if (strcmp(v, "cpu") && strcmp(v, "cuda") && strcmp(v, "interp"))
                return die("--target is cpu, cuda or interp, not '%s'", v);
            target = v;
        } else if (!strcmp(a, "--threads")) {
            NEED();
            if (!parse_count(v, 1, DPP_MAX_THREADS, &threads))
                return die("--threads needs a number from 1 to %d, not '%s'", DPP_MAX_THREADS, v);
        } else if (!strcmp(a, "--repeat")) {
            NEED();
            if (!parse_count(v, 0, 1000, &repeat))
                return die("--repeat needs a number from 0 to 1000, not '%s'", v);
        } else if (!strcmp(a, "-o")) {
            NEED();
            ply = v;
        } else if (!strcmp(a, "--voxel-units")) {
            voxel_units = true;
        } else if (!strcmp(a, "--no-write")) {
            no_write = true;
        } else {
            return die("unknown option '%s' (dppiso --help lists them)", a);
        }
    }
    char verr[256];
    if (volume_source_check(&src, verr, sizeof verr))
        return die("%s", verr);
    if (!src.nifti && !src.raw && !src.procedural)
        return die("give one volume: --volume, --raw or --procedural");
    if (!src.raw && (src.have_dims || src.type || src.big_endian))
        return die("--dims, --type and --big-endian describe a --raw file");
    if (!have_value)
        return die("--value V is required (the iso value)");

    dpp_options o;
    dpp_options_default(&o);
    o.threads = threads;
    /* isosurface.dpp's operators are the project's own, tested by
     * tests/compiler/check_ops.py rather than sampled at every start */
    o.check_ops = DPP_CHECK_OPS_OFF;
    dpp_context *ctx = NULL;
    char err[4096];
    dpp_target t = !target || !strcmp(target, "cuda") ? DPP_TARGET_CUDA
                   : !strcmp(target, "cpu")             ? DPP_TARGET_CPU
                                                        : DPP_TARGET_INTERP;
    if (dpp_context_create(t, &o, &ctx, err, sizeof err) != DPP_OK) {
        if (target)
            return die("%s", err);
        if (dpp_context_create(DPP_TARGET_CPU, &o, &ctx, err, sizeof err) != DPP_OK)
            return die("%s", err);
        t = DPP_TARGET_CPU;
    }
    const char *renderers = programs_dir("DPP_RENDERERS", DPP_RENDERERS_INSTALLED, DPP_RENDERERS_DIR, "render.dpp");
    const char *meshes = programs_dir("DPP_MESHES", DPP_MESHES_INSTALLED, DPP_MESHES_DIR, "isosurface.dpp");
    Volume vol;
    int status = volume_source_load(ctx, renderers, &src, &vol, err, sizeof err) ? die("%s", err) : 0;
    if (status) {
        dpp_context_destroy(ctx);
        return status;
    }
    const char *source = src.procedural ? "the procedural volume" : src.nifti ? src.nifti : src.raw;
    int64_t nz = vol.data.shape[0], ny = vol.data.shape[1], nx = vol.data.shape[2];
    if (nx < 2 || ny < 2 || nz < 2)
        status = die("%s: %lld x %lld x %lld voxels: an isosurface needs at least 2 along each axis", source,
                     (long long)nx, (long long)ny, (long long)nz);
    else if (nx * ny * nz > INT32_MAX)
        status = die("%s: %lld x %lld x %lld voxels: isosurface.dpp numbers the points in i32, at most %d", source,
                     (long long)nx, (long long)ny, (long long)nz, INT32_MAX);
    else if (vol.slope < 0)
        status = die("%s: scl_slope %g is negative: the inside of the surface would be the values below it; "
                     "not supported",
                     source, vol.slope);
    dpp_program *prog = NULL;
    if (!status && !(prog = program_compile(ctx, meshes, "isosurface.dpp", program_voxel_type(vol.data.dtype), err,
                                            sizeof err)))
        status = die("%s%s", err, strncmp(err, "cannot read", 11) ? "" : " (set DPP_MESHES to the meshes folder)");
    if (status) {
        volume_free(&vol);
        dpp_context_destroy(ctx);
        return status;
    }
    /* the value in the stored voxels' units: stored * slope + inter >= value */
    double stored = (value - vol.inter) / vol.slope;
    double spacing[3] = {vol.spacing[0], vol.spacing[1], vol.spacing[2]};
    dpp_value sp = {.kind = DPP_VALUE_SCALAR, .dtype = DPP_F32, .width = 3};
    for (int c = 0; c < 3; c++)
        sp.f[c] = dpp_round_to(DPP_F32, spacing[c]);
    dpp_value args[3] = {dpp_array(&vol.data), dpp_float(DPP_F64, stored), sp};
    dpp_value r;
    double ms, kernel_ms;
    int64_t launches;
    if (extract(ctx, prog, args, source, &r, &ms, &kernel_ms, &launches)) {
        dpp_program_free(prog);
        volume_free(&vol);
        dpp_context_destroy(ctx);
        return 1;
    }
    dpp_stats st;
    dpp_get_stats(ctx, &st);
    const dpp_npy *pos = &r.items[0].array, *nrm = &r.items[1].array, *tri = &r.items[2].array;
    int64_t nverts = pos->count / 3, ntris = tri->count / 3;
    int64_t input = vol.data.count * (int64_t)dpp_dtype_size(vol.data.dtype);
    int64_t mesh_bytes = nverts * 24 + ntris * 12;
    printf("dppiso: %s, %lld x %lld x %lld %s, value %g (stored %.17g)\n", source, (long long)nx, (long long)ny,
           (long long)nz, program_voxel_type(vol.data.dtype), value, stored);
    printf("dppiso: %lld vertices, %lld triangles on %s: %.2f ms (kernels %.2f ms, compile %.0f ms), %lld kernel "
           "launches, peak %lld bytes (volume + mesh: %lld bytes)\n",
           (long long)nverts, (long long)ntris, dpp_context_device(ctx), ms, kernel_ms, st.compile_ms,
           (long long)launches, (long long)st.peak_bytes, (long long)(input + mesh_bytes));
    if (repeat > 0) {
        double *runs = malloc(sizeof(double) * (size_t)repeat), *kms = malloc(sizeof(double) * (size_t)repeat);
        for (int k = 0; runs && kms && k < repeat && !status; k++) {
            dpp_value again;
            status = extract(ctx, prog, args, source, &again, &runs[k], &kms[k], &launches);
            if (!status)
                dpp_value_free(&again);
        }
        if (runs && kms && !status) {
            double run_median = median_of(runs, repeat), kernel_median = median_of(kms, repeat);
            printf("dppiso: %d more runs: median %.2f ms (kernels %.2f ms), fastest %.2f ms\n", repeat, run_median,
                   kernel_median, runs[0]);
        } else if (!status) {
            status = die("out of memory for the timings");
        }
        free(runs);
        free(kms);
    }
    if (!status && !no_write) {
        char comment[512];
        snprintf(comment, sizeof comment, "dppiso: isosurface of %s at %g, %s units", source, value,
                 voxel_units ? "voxel" : "world");
        for (char *c = comment; *c; c++)
            if (*c == '\n' || *c == '\r')
                *c = ' ';
        Mesh mesh = {pos->data, nrm->data, tri->data, nverts, ntris, {1, 1, 1}, comment};
        if (!voxel_units)
            for (int c = 0; c < 3; c++)
                mesh.scale[c] = spacing[c];
        programs_make_parent(ply);
        if (dpp_write_atomic(ply, write_ply, &mesh, err, sizeof err))
            status = die("%s", err);
        else
            printf("dppiso: wrote %s\n", ply);
    }
    dpp_value_free(&r);
    dpp_program_free(prog);
    volume_free(&vol);
    dpp_context_destroy(ctx);
    return status;
}
