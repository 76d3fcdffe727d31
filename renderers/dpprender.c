/* dpprender: renders a volume with one of the dpp renderers of
 * renderers/render.dpp on the CPU or a GPU, and writes a PNG (and the
 * linear image as float32 .npy).
 *
 * The volume is a NIfTI-1 file, a raw file, or the built-in procedural
 * mixing layer (renderers/procedural.dpp, made by dpp on the target).  The
 * camera orbits the volume's centre.  Every bad input is an error naming the
 * option or file and the problem.
 */
#include "dpp.h"
#include "programs.h"
#include "volume.h"
#ifndef DPP_MPI
#include "tetmesh.h"
#endif
#ifdef DPP_MPI
#include "bricks.h"

#include <sys/resource.h>
#endif

#include <ctype.h>
#include <errno.h>
#include <float.h>
#include <math.h>
#include <png.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#ifndef DPP_RENDERERS_DIR
#define DPP_RENDERERS_DIR "renderers"
#endif

/* a transfer-function file is at most this long */
#define TF_MAX_BYTES ((int64_t)16 << 20)

static const char usage[] =
    "usage: dpprender [VOLUME] [OPTIONS]\n"
    "volume (one of):\n"
    "  --volume FILE           a NIfTI-1 volume (.nii or .nii.gz); voxel spacing and\n"
    "                          scl_slope/scl_inter are honoured\n"
    "  --raw FILE --dims X,Y,Z --type u8|u16|f16|f32 [--big-endian]\n"
    "  --procedural N          the built-in mixing layer, N^3 voxels (default 128)\n"
    "camera and image:\n"
    "  --size WxH[,WxH...]     image size (default 512x512); with a list, or a list of\n"
    "                          methods, every method at every size: FILE_METHOD_WxH.png\n"
    "  --azimuth DEG --elevation DEG  orbit angles (default 30, 20)\n"
    "  --distance D            eye distance in volume diagonals (default 1.6)\n"
    "  --fov DEG               vertical field of view (default 30)\n"
    "  --up x|y|z              the volume axis that is up on screen (default: z for\n"
    "                          NIfTI volumes, superior in RAS; y otherwise)\n"
    "rendering:\n"
    "  --method sr|tsr|aor|over|surface[,...]  the renderer (default sr); surface: the\n"
    "                          isosurface at --value, ray-marched and shaded\n"
    "  --value V               surface: the iso value, in the volume's physical units\n"
    "  --tiles N               tsr: image tiles rendered in turn (default 4)\n"
    "  --step S                sample spacing in voxels (default 0.5)\n"
    "  --tf PRESET|FILE.csv|FILE.json  transfer function: gray, fire, mixing, mri, a CSV\n"
    "                          of value,r,g,b,kappa rows (value in [0, 1], kappa per\n"
    "                          voxel) or JSON {\"points\": [[value, r, g, b, kappa], ...]}\n"
    "  --range LO,HI           the values the transfer function's [0, 1] spans\n"
    "                          (default: the volume's range)\n"
    "  --density K             scales every kappa (default 1)\n"
    "  --background R,G,B      (default 0,0,0)\n"
    "  --target cpu|cuda|interp  (default cuda when a GPU is usable, else cpu)\n"
    "  --threads N             cpu: worker threads (default one per core)\n"
    "  --no-fuse               one kernel per operation, every array in memory (the\n"
    "                          renders; the occupancy grid is still made fused)\n"
    "  --texture               cuda: sample with the texture unit's filter\n"
    "  --pairwise              each ray's sums folded pairwise (error log2(n) u, not n u)\n"
    "  --no-packets            cpu: each ray on its own, not 8 side by side in SIMD lanes\n"
    "  --f64                   the renderer compiled in float64 (every f32 a double; an\n"
    "                          f32 volume is widened): the reference for a render's error\n"
    "  --brick N               empty-space skipping over bricks of N^3 voxels (default 8\n"
    "                          on a GPU; on the CPU none unless given: there the test\n"
    "                          per sample costs about as much as, or more than, the\n"
    "                          samples it saves)\n"
    "  --no-skip               take every sample inside the volume's box\n"
    "  --max-samples N         the most samples a render may take (default 1e11)\n"
    "  --count-samples         count the volume samples taken (the counting kernels\n"
    "                          are a little slower: time without it)\n"
    "  --preclassify           sr on an RGBA volume classified first (four f32 a voxel),\n"
    "                          as the paper's PyTorch renderers did, to measure its cost\n"
    "output:\n"
    "  -o FILE.png             the image (default out/render.png)\n"
    "  --npy FILE.npy          the linear image, float32 [h][w][3] (float64 with --f64);\n"
    "                          named as the PNGs are with --frames or lists\n"
    "  --allow-nonfinite       write an image that holds NaN or inf (otherwise an\n"
    "                          error naming the first such pixel)\n"
    "  --repeat N              render N more times and print their median kernel time\n"
    "  --scene DIR             also write the render's inputs (volume, transfer\n"
    "                          function, occupancy grid, camera) for bench/gpu/marcher\n"
    "  --frames N              an orbit of N frames, FILE_0000.png ...\n"
    "  --eye X,Y,Z             the eye at this voxel position (inside the volume or\n"
    "                          out), looking the way the orbit's eye at --azimuth and\n"
    "                          --elevation looks\n"
#ifndef DPP_MPI
    "tetrahedral meshes (meshes/unstructured.dpp, sampled as Larsen et al. do):\n"
    "  --mesh FILE.vtk         a VTK legacy unstructured grid of tetrahedra with point\n"
    "                          scalars (ASCII or binary, file versions 2 to 5.1)\n"
    "  --scalars NAME          the point scalars to render (default: the first)\n"
    "  --tetrahedralize        the volume's cells split into six tetrahedra each,\n"
    "                          rendered as a mesh (the volume's box and camera)\n"
    "  --write-mesh FILE.vtk   the mesh rendered, as a binary VTK legacy file\n"
    "  --sample-bytes N        a tile of rows' sample buffer and candidate samples at\n"
    "                          most about N bytes (default 2^30; one row at least);\n"
    "                          --step is in cells (the mean tetrahedron's size)\n"
#endif
#ifdef DPP_MPI
    "over MPI ranks (mpirun -n N dpprender-mpi ...): every rank is given the same\n"
    "options; each renders a brick of the volume (reading only its brick), and the\n"
    "partial images are composited in visibility order on rank 0 (--method over)\n"
    "  --composite swap|direct binary swap along the bricks' tree (a power of two of\n"
    "                          ranks; the default there) or direct send (any count)\n"
#endif
    ;

#ifdef DPP_MPI
/* dpprender-mpi: the ranks, the bricks and this rank's */
static struct {
    MPI_Comm comm;
    int rank, size, local_rank;
    bool all_speak; /* false while every rank parses the same options: rank 0 alone reports their errors */
    BrickTree tree;
} mpi;
static const char *const tool = "dpprender-mpi";
#else
static const char *const tool = "dpprender";
#endif

/* the process that prints what one process prints */
#ifdef DPP_MPI
#define LEAD (mpi.rank == 0)
#else
#define LEAD 1
#endif

static int die(const char *fmt, ...) __attribute__((format(printf, 1, 2)));
static int die(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
#ifdef DPP_MPI
    if (!mpi.all_speak && mpi.rank != 0) {
        va_end(ap);
        return 1;
    }
    fprintf(stderr, "%s: rank %d: error: ", tool, mpi.rank);
#else
    fprintf(stderr, "%s: error: ", tool);
#endif
    vfprintf(stderr, fmt, ap);
    fprintf(stderr, "\n");
    va_end(ap);
    return 1;
}

/* ---- transfer functions: 256 entries of (r, g, b, kappa per voxel) ---- */

#define TF_SIZE 256

typedef struct {
    double at, r, g, b, k;
} TfPoint;

static void tf_from_points(const TfPoint *p, int n, float *tf)
{
    for (int i = 0; i < TF_SIZE; i++) {
        double s = (double)i / (TF_SIZE - 1);
        int j = 0;
        while (j + 1 < n && p[j + 1].at < s)
            j++;
        const TfPoint *a = &p[j], *b = &p[j + 1 < n ? j + 1 : j];
        double t = b->at > a->at ? (s - a->at) / (b->at - a->at) : 0;
        t = t < 0 ? 0 : t > 1 ? 1 : t;
        tf[4 * i + 0] = (float)(a->r + t * (b->r - a->r));
        tf[4 * i + 1] = (float)(a->g + t * (b->g - a->g));
        tf[4 * i + 2] = (float)(a->b + t * (b->b - a->b));
        tf[4 * i + 3] = (float)(a->k + t * (b->k - a->k));
    }
}

/* Checks and appends one control point; 0, or an error naming where. */
/* x is a finite number float32 can hold */
static bool fits_f32(double x) { return isfinite(x) && fabs(x) <= FLT_MAX; }

static int tf_point(const char *name, const char *where, const double *v, TfPoint *pts, int *n)
{
    if (v[0] < 0 || v[0] > 1 || v[4] < 0)
        return die("%s:%s: expected value,r,g,b,kappa with value in [0, 1] and kappa >= 0", name, where);
    for (int k = 1; k < 5; k++)
        if (!fits_f32(v[k]))
            return die("%s:%s: %g is beyond float32's range, in which the renderers compute", name, where, v[k]);
    if (*n && v[0] < pts[*n - 1].at)
        return die("%s:%s: values must not decrease", name, where);
    if (*n == 1024)
        return die("%s: more than 1024 control points", name);
    pts[(*n)++] = (TfPoint){v[0], v[1], v[2], v[3], v[4]};
    return 0;
}

#ifdef DPP_HAVE_CJSON
#include <cjson/cJSON.h>

/* {"points": [[value, r, g, b, kappa], ...]}, the CSV's rows as arrays */
static int tf_json(const char *name, FILE *f, TfPoint *pts, int *n)
{
    char *text = NULL;
    size_t len = 0, cap = 0;
    for (;;) {
        if (len + 4096 > cap) {
            cap = 2 * cap + 8192;
            char *grown = realloc(text, cap);
            if (!grown) {
                free(text);
                return die("%s: out of memory", name);
            }
            text = grown;
        }
        size_t got = fread(text + len, 1, cap - len - 1, f);
        len += got;
        if (got == 0)
            break;
    }
    text[len] = 0;
    /* one JSON value, then only white space (a NUL byte inside ends the text early: refused too) */
    const char *after = NULL;
    cJSON *root = strlen(text) == len ? cJSON_ParseWithOpts(text, &after, 1) : NULL;
    int status = 0;
    if (!root) {
        const char *at = strlen(text) == len ? cJSON_GetErrorPtr() : text + strlen(text);
        status = die("%s: not valid JSON, or text after its value (near byte %lld)", name,
                     at ? (long long)(at - text) : -1LL);
    } else {
        const cJSON *points = cJSON_GetObjectItemCaseSensitive(root, "points");
        if (!cJSON_IsArray(points)) {
            status = die("%s: expected an object with \"points\": [[value, r, g, b, kappa], ...]", name);
        } else {
            int i = 0;
            const cJSON *p;
            cJSON_ArrayForEach(p, points) {
                char where[64];
                snprintf(where, sizeof where, "points[%d]", i++);
                double v[5];
                int k = 0;
                const cJSON *x;
                bool numbers = cJSON_IsArray(p) && cJSON_GetArraySize(p) == 5;
                cJSON_ArrayForEach(x, p) {
                    numbers = numbers && cJSON_IsNumber(x) && isfinite(x->valuedouble);
                    if (k < 5)
                        v[k++] = x->valuedouble;
                }
                if (!numbers) {
                    status = die("%s:%s: expected [value, r, g, b, kappa], five numbers", name, where);
                    break;
                }
                if ((status = tf_point(name, where, v, pts, n)))
                    break;
            }
        }
        cJSON_Delete(root);
    }
    free(text);
    return status;
}
#endif

static int tf_load(const char *name, float *tf)
{
    static const TfPoint gray[] = {{0, 0, 0, 0, 0}, {1, 1, 1, 1, 0.2}};
    static const TfPoint fire[] = {{0, 0, 0, 0, 0}, {0.3, 0.6, 0.1, 0, 0.01}, {0.6, 1, 0.5, 0.1, 0.06},
                                   {1, 1, 1, 0.8, 0.3}};
    /* the mixing layer: light fluid clear, the mixed band bright, heavy fluid dim blue */
    static const TfPoint mixing[] = {{0, 0, 0, 0, 0},           {0.08, 0, 0, 0, 0},        {0.3, 1, 0.6, 0.2, 0.08},
                                     {0.5, 1, 0.9, 0.6, 0.15},  {0.7, 0.3, 0.5, 1, 0.08},  {1, 0.1, 0.2, 0.5, 0.02}};
    /* a T1 brain: background and CSF clear, grey matter faint, white matter bright */
    static const TfPoint mri[] = {{0, 0, 0, 0, 0},           {0.3, 0, 0, 0, 0},            {0.45, 0.5, 0.18, 0.12, 0.015},
                                  {0.62, 0.75, 0.42, 0.3, 0.03}, {0.8, 0.95, 0.85, 0.7, 0.125}, {1, 1, 1, 0.95, 0.2}};
    const TfPoint *p = NULL;
    int n = 0;
    if (!strcmp(name, "gray"))
        p = gray, n = 2;
    else if (!strcmp(name, "fire"))
        p = fire, n = 4;
    else if (!strcmp(name, "mixing"))
        p = mixing, n = 6;
    else if (!strcmp(name, "mri"))
        p = mri, n = 6;
    if (p) {
        tf_from_points(p, n, tf);
        return 0;
    }
    /* a transfer function is a small regular file: not a device, a FIFO
     * or a directory, and at most TF_MAX_BYTES */
    char why[1024];
    struct stat st;
    if (stat(name, &st) != 0)
        return die("--tf %s: not a preset (gray, fire, mixing, mri) and cannot open it as a file: %s", name,
                   strerror(errno));
    FILE *f = dpp_open_regular(name, TF_MAX_BYTES, NULL, why, sizeof why);
    if (!f)
        return die("--tf %s", why);
    TfPoint pts[1024];
    size_t name_len = strlen(name);
    if (name_len > 5 && !strcmp(name + name_len - 5, ".json")) {
#ifdef DPP_HAVE_CJSON
        int status = tf_json(name, f, pts, &n);
        fclose(f);
        if (!status && n == 0)
            status = die("%s: no control points", name);
        if (!status)
            tf_from_points(pts, n, tf);
        return status;
#else
        fclose(f);
        return die("%s: this dpprender was built without JSON support (cJSON: libcjson-dev); use CSV", name);
#endif
    }
    char line[512];
    int lineno = 0;
    while (fgets(line, sizeof line, f)) {
        lineno++;
        char *s = line;
        while (*s == ' ' || *s == '\t')
            s++;
        if (*s == '#' || *s == '\n' || *s == 0 || !strncmp(s, "value", 5))
            continue;
        double v[5];
        s[strcspn(s, "\r\n")] = 0;
        char where[32];
        snprintf(where, sizeof where, "%d", lineno);
        if (!parse_doubles(s, v, 5))
            v[0] = -1; /* reported as the malformed row it is */
        if (tf_point(name, where, v, pts, &n)) {
            fclose(f);
            return 1;
        }
    }
    fclose(f);
    if (n == 0)
        return die("%s: no control points", name);
    tf_from_points(pts, n, tf);
    return 0;
}

/* ---- output ---- */

typedef struct {
    png_image image;
    const unsigned char *rgb;
} PngJob;

static int png_to_stdio(FILE *f, void *ctx)
{
    PngJob *job = ctx;
    return png_image_write_to_stdio(&job->image, f, 0, job->rgb, 0, NULL) ? 0 : -1;
}

/* img: [h][w][3] floats of the given dtype (float32, or float64 with --f64) */
static int write_png(const char *path, const dpp_npy *img, int w, int h)
{
    programs_make_parent(path);
    unsigned char *rgb = malloc((size_t)w * (size_t)h * 3);
    if (!rgb)
        return die("out of memory for the PNG");
    for (size_t i = 0; i < (size_t)w * (size_t)h * 3; i++) {
        double v = img->dtype == DPP_F64 ? ((const double *)img->data)[i] : ((const float *)img->data)[i];
        v = !(v > 0) ? 0 : v > 1 ? 1 : v;
        rgb[i] = (unsigned char)lrint(255 * pow(v, 1 / 2.2)); /* linear to display gamma */
    }
    PngJob job = {.rgb = rgb};
    memset(&job.image, 0, sizeof job.image);
    job.image.version = PNG_IMAGE_VERSION;
    job.image.width = (png_uint_32)w;
    job.image.height = (png_uint_32)h;
    job.image.format = PNG_FORMAT_RGB;
    /* whole or not at all: a failed write leaves a PNG already there as it
     * was (libpng's own file writer removes it) */
    char err[1024];
    int status = dpp_write_atomic(path, png_to_stdio, &job, err, sizeof err);
    free(rgb);
    if (status)
        return die("%s%s%s", err, job.image.message[0] ? "; libpng: " : "", job.image.message);
    return 0;
}

/* ---- programs ---- */

/* Where render.dpp and procedural.dpp are: $DPP_RENDERERS, else
 * PREFIX/share/dpp/renderers beside an installed dpprender (PREFIX/bin),
 * else the source tree this dpprender was built from. */
static const char *renderers_dir(void)
{
    return programs_dir("DPP_RENDERERS", DPP_RENDERERS_INSTALLED, DPP_RENDERERS_DIR, "render.dpp");
}

/* render.dpp compiled with its Voxel alias bound to the volume's type, and
 * without skipping (SKIP=false) with no brick test in its samples */
static dpp_program *compile_renderer(dpp_context *ctx, dpp_dtype voxel, bool skip)
{
    char err[4096];
    const dpp_type_binding bound[2] = {{"Voxel", program_voxel_type(voxel)}, {"SKIP", skip ? "true" : "false"}};
    dpp_program *prog = program_compile_bound(ctx, renderers_dir(), "render.dpp", bound, 2, err, sizeof err);
    if (!prog)
        die("%s%s", err, strncmp(err, "cannot read", 11) ? "" : " (set DPP_RENDERERS to the renderers folder)");
    return prog;
}

typedef struct {
    const char *method;
    int w, h, tiles;
    int up_axis; /* 0, 1, 2: x, y, z is up on screen */
    double azimuth, elevation, distance, fov, step, density;
    double background[3];
    double range[2];
    bool have_range;
    bool preclassify;
    bool have_iso;
    double iso; /* --value: the surface method's iso value, in physical units */
    int brick; /* empty-space skipping over bricks of brick^3 voxels; 0: none */
    bool count_samples;
    bool allow_nonfinite;  /* --allow-nonfinite: write images that hold NaN or inf */
    double max_samples;    /* --max-samples: the most samples a render may take */
    const char *scene_dir; /* --scene: where the render's inputs are written */
    int repeat;            /* --repeat: renders after the first, for a median kernel time */
    const char *composite; /* dpprender-mpi --composite: "swap" or "direct"; NULL: swap for 2^k ranks */
    bool have_eye;         /* --eye: the eye here (voxel coordinates x, y, z), looking the orbit's way */
    double eye[3];
} Scene;

/* The occupancy grid of a volume and transfer function (render.dpp's
 * occupancy entry), made once for all frames; with --no-fuse by a fused
 * context of its own (ctx, prog), since --no-fuse measures the renders. */
typedef struct {
    dpp_context *ctx;
    dpp_program *prog;
    bool made;
    dpp_value grid;
    double ms;
    int64_t bricks, occupied;
} Occupancy;

/* A render's inputs by the names render.dpp gives its parameters; each
 * entry's arguments are gathered from them in that entry's own order. */
#define MAX_INPUTS 32 /* more than any entry of render.dpp takes */
typedef struct {
    int count;
    const char *names[MAX_INPUTS];
    dpp_value values[MAX_INPUTS];
} Inputs;

static void set_input(Inputs *in, const char *name, dpp_value v)
{
    for (int i = 0; i < in->count; i++)
        if (!strcmp(in->names[i], name)) {
            in->values[i] = v;
            return;
        }
    if (in->count < MAX_INPUTS) {
        in->names[in->count] = name;
        in->values[in->count++] = v;
    }
}

static const dpp_value *input(const Inputs *in, const char *name)
{
    for (int i = 0; i < in->count; i++)
        if (!strcmp(in->names[i], name))
            return &in->values[i];
    return NULL;
}

/* The arguments of entry, by name; *nargs their count.  Returns 1 (after
 * saying which) when the entry needs a parameter that is not among the
 * inputs, or takes more than MAX_INPUTS. */
static int gather(const dpp_program *prog, const char *entry, const Inputs *in, dpp_value *args, int *nargs)
{
    const char *names[MAX_INPUTS];
    int n = dpp_entry_params(prog, entry, names, MAX_INPUTS);
    if (n < 0 || n > MAX_INPUTS)
        return die("render.dpp: entry '%s' %s", entry, n < 0 ? "is missing" : "takes too many parameters");
    for (int i = 0; i < n; i++) {
        const dpp_value *v = input(in, names[i]);
        if (!v)
            return die("render.dpp: entry '%s' takes a parameter '%s' that dpprender does not give", entry, names[i]);
        args[i] = *v;
    }
    *nargs = n;
    return 0;
}

static int make_occupancy(dpp_context *ctx, dpp_program *prog, const Inputs *inputs, int brick, Occupancy *oc)
{
    if (oc->ctx) {
        ctx = oc->ctx;
        prog = oc->prog;
    }
    const dpp_npy *a = &input(inputs, "vol")->array;
    Inputs in = *inputs;
    set_input(&in, "brick", dpp_int(DPP_I32, brick));
    static const char *const counts[3] = {"obz", "oby", "obx"};
    for (int i = 0; i < 3; i++)
        set_input(&in, counts[i], dpp_int(DPP_I32, (int)((a->shape[i] + brick - 1) / brick)));
    dpp_value args[MAX_INPUTS];
    int nargs;
    if (gather(prog, "occupancy", &in, args, &nargs))
        return 1;
    dpp_reset_stats(ctx);
    if (dpp_run(prog, "occupancy", args, nargs, &oc->grid) != DPP_OK)
        return die("the occupancy grid: %s", dpp_last_error(ctx));
    dpp_stats s;
    dpp_get_stats(ctx, &s);
    oc->ms = s.run_ms;
    oc->bricks = oc->grid.array.count;
    dpp_npy *g = &oc->grid.array; /* float32, or float64 with --f64 */
    if (g->dtype == DPP_F64 && dpp_context_target(ctx) == DPP_TARGET_INTERP) {
        /* the interpreter's float64 mode keeps the program's f32 types, so
         * its renders take the grid as float32: narrowed, rounded away from
         * zero, so that no occupied brick becomes empty */
        float *narrow = malloc(sizeof(float) * (size_t)(g->count ? g->count : 1));
        if (!narrow)
            return die("out of memory for the occupancy grid");
        for (int64_t i = 0; i < g->count; i++) {
            double d = ((const double *)g->data)[i];
            float f = (float)d;
            narrow[i] = f < d ? nextafterf(f, INFINITY) : f;
        }
        free(g->data);
        g->data = narrow;
        g->dtype = DPP_F32;
    }
    oc->occupied = 0;
    for (int64_t i = 0; i < oc->bricks; i++)
        oc->occupied += g->dtype == DPP_F64 ? ((const double *)g->data)[i] != 0 : ((const float *)g->data)[i] != 0;
    oc->made = true;
    return 0;
}

static void cross3(const double *a, const double *b, double *c)
{
    c[0] = a[1] * b[2] - a[2] * b[1];
    c[1] = a[2] * b[0] - a[0] * b[2];
    c[2] = a[0] * b[1] - a[1] * b[0];
}

static void normalize3(double *a)
{
    double n = sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
    for (int i = 0; i < 3; i++)
        a[i] /= n;
}

/* an f32x3 argument: each component rounded to float32 (dpp_round_to),
 * the same values for the float32 render and the float64 one that
 * measures its error */
static dpp_value vec3(const double *v)
{
    dpp_value x = dpp_float(DPP_F32, v[0]);
    x.width = 3;
    for (int i = 0; i < 3; i++)
        x.f[i] = dpp_round_to(DPP_F32, v[i]);
    return x;
}

/* the most samples a ray takes (a 4096^3 volume at the default step takes 14,189) */
#define MAX_SAMPLES (1 << 24)

/* the most samples a render takes unless --max-samples raises it: a
 * 4096x4096 image of a 1024^3 volume at the default step takes 6e10 */
#define DEFAULT_MAX_SAMPLES 1e11

/* The camera, the sample step and the transfer function's kappa per world
 * unit (tfk, already scaled) as the renderers receive them, in float32:
 * a voxel spacing so small or so large that they leave float32's range
 * would give NaN or blank images, so it is refused here. */
static int check_camera(const Volume *vol, const double *eye, const double *right, const double *up, double step,
                        const float *tf, double density, double vox)
{
    const double *sp = vol->spacing;
    for (int i = 0; i < 3; i++)
        if (!(sp[i] >= FLT_MIN && sp[i] <= FLT_MAX))
            return die("the voxel spacing %g x %g x %g is outside float32's normal range (%g to %g), in which the "
                       "renderers compute; rescale the volume's spacing",
                       sp[0], sp[1], sp[2], FLT_MIN, FLT_MAX);
    double worst = step;
    for (int i = 0; i < 3; i++)
        worst = fmax(worst, fmax(fabs(eye[i]), fmax(fabs(right[i]), fabs(up[i]))));
    if (!(step >= FLT_MIN) || !fits_f32(worst))
        return die("the voxel spacing %g x %g x %g puts the camera %g from the origin with a sample step of %g, "
                   "beyond float32's range; rescale the volume's spacing",
                   sp[0], sp[1], sp[2], worst, step);
    double kmax = 0;
    for (int i = 0; i < TF_SIZE; i++)
        kmax = fmax(kmax, tf[4 * i + 3]);
    double k = kmax * density / vox;
    if (!fits_f32(k) || !fits_f32(k * step))
        return die("the transfer function's kappa %g times --density %g over the voxel spacing %g is %g a world "
                   "unit, beyond float32's range; lower --density or the transfer function's kappa",
                   kmax, density, vox, k);
    return 0;
}

/* A rendered image holds only finite numbers, or the render is an error
 * naming the first pixel that does not (the image is [h][w][3]). */
static int check_finite(const dpp_npy *img, const Scene *sc)
{
    for (int64_t i = 0; i < img->count; i++) {
        double x = img->dtype == DPP_F64 ? ((const double *)img->data)[i] : ((const float *)img->data)[i];
        if (!isfinite(x))
            return die("pixel (%lld, %lld) of the %dx%d image is %s in %s: the render left float32's range or read "
                       "a non-finite value; likely causes: the transfer function's colours or kappa, or --density %g, "
                       "too large; --allow-nonfinite writes the image anyway",
                       (long long)(i / 3 % sc->w), (long long)(i / 3 / sc->w), sc->w, sc->h, isnan(x) ? "NaN" : "inf",
                       (const char *[]){"red", "green", "blue"}[i % 3], sc->density);
    }
    return 0;
}

/* --scene DIR: the inputs of a render as a hand-written renderer reads them
 * (bench/gpu/marcher.cu): the volume, the transfer function (r, g, b, kappa
 * per world unit) and the occupancy grid as .npy, the scalars in scene.txt,
 * one name and its values a line, as the renderers receive them (float). */
static int write_scene(const char *dir, const Inputs *in)
{
    static const char *const names[] = {"volume.npy", "tf.npy", "occupancy.npy"};
    static const char *const arrays[] = {"vol", "tf", "occ"};
    char path[4096], err[512];
    for (int i = 0; i < 3; i++) {
        snprintf(path, sizeof path, "%s/%s", dir, names[i]);
        programs_make_parent(path);
        if (dpp_npy_write(path, &input(in, arrays[i])->array, err, sizeof err))
            return die("%s", err);
    }
    snprintf(path, sizeof path, "%s/scene.txt", dir);
    FILE *f = fopen(path, "w");
    if (!f)
        return die("%s: cannot write: %s", path, strerror(errno));
    /* the scalars by parameter name, vectors of three */
    static const char *const rows[] = {"vscale", "voff", "spacing", "brick", "eye", "right", "up",
                                       "fwd",    "w",    "h",       "step",  "nsamples", "background"};
    for (size_t r = 0; r < sizeof rows / sizeof rows[0]; r++) {
        const dpp_value *v = input(in, rows[r]);
        fputs(rows[r], f);
        for (int c = 0; c < v->width; c++)
            if (v->dtype == DPP_I32)
                fprintf(f, " %lld", (long long)v->i[c]);
            else
                fprintf(f, " %.9g", v->f[c]);
        fputc('\n', f);
    }
    if (fclose(f))
        return die("%s: cannot write: %s", path, strerror(errno));
    return 0;
}

/* The transfer function as the renderers take it: [TF_SIZE][4] float32,
 * kappa times density over the length of a voxel (or cell), per world
 * unit; *table is the caller's to free. */
static dpp_npy tf_array(const float *tf, double density, double unit, float **table)
{
    float *tfk = malloc(sizeof(float) * 4 * TF_SIZE);
    if (tfk) {
        memcpy(tfk, tf, sizeof(float) * 4 * TF_SIZE);
        for (int i = 0; i < TF_SIZE; i++)
            tfk[4 * i + 3] = (float)(tfk[4 * i + 3] * density / unit);
    }
    dpp_npy a = {.dtype = DPP_F32, .ndim = 2, .count = TF_SIZE * 4, .data = tfk};
    a.shape[0] = TF_SIZE;
    a.shape[1] = 4;
    *table = tfk;
    return a;
}

/* vscale and voff: the transfer function's [0, 1] over --range (or lo to
 * hi) of physical values, stored values times slope plus inter */
static void tf_scale(const Scene *sc, double lo, double hi, double slope, double inter, double *vscale, double *voff)
{
    if (sc->have_range)
        lo = sc->range[0], hi = sc->range[1];
    double span = hi > lo ? hi - lo : 1;
    *vscale = slope / span;
    *voff = (inter - lo) / span;
}

/* The camera of an orbit around centre at --distance diagonals (diag in
 * world units), or at --eye (voxel coordinates: times spacing) looking the
 * orbit's way: the eye, right and up scaled by tan(fov / 2) (right by the
 * aspect ratio too), and fwd a unit vector, as render.dpp takes them. */
static void orbit_camera(const Scene *sc, const double *centre, double diag, const double *spacing, double azimuth,
                         double *eye, double *right, double *up, double *fwd)
{
    double az = azimuth * M_PI / 180, el = sc->elevation * M_PI / 180;
    /* the orbit in a frame whose third axis is up: (a, b) the ground plane */
    int c = sc->up_axis, a0 = (c + 1) % 3, b0 = (c + 2) % 3;
    double offset[3];
    offset[a0] = cos(el) * sin(az);
    offset[b0] = -cos(el) * cos(az);
    offset[c] = sin(el);
    if (c == 1) { /* y up: keep x to the right of an eye looking along +z */
        offset[0] = cos(el) * sin(az);
        offset[2] = -cos(el) * cos(az);
    }
    for (int i = 0; i < 3; i++)
        eye[i] = sc->have_eye ? sc->eye[i] * spacing[i] : centre[i] + sc->distance * diag * offset[i];
    /* towards the centre, or with --eye the orbit's direction there */
    for (int i = 0; i < 3; i++)
        fwd[i] = -offset[i];
    if (!sc->have_eye)
        for (int i = 0; i < 3; i++)
            fwd[i] = centre[i] - eye[i];
    normalize3(fwd);
    double world_up[3] = {0, 0, 0};
    world_up[c] = 1;
    cross3(fwd, world_up, right);
    if (fabs(right[0]) + fabs(right[1]) + fabs(right[2]) < 1e-9) {
        /* looking straight along the up axis: the next axis is up on screen */
        world_up[c] = 0;
        world_up[(c + 2) % 3] = 1;
        cross3(fwd, world_up, right);
    }
    normalize3(right);
    cross3(right, fwd, up);
    double t = tan(sc->fov * M_PI / 360);
    for (int i = 0; i < 3; i++) {
        right[i] *= t * sc->w / sc->h;
        up[i] *= t;
    }
}

#ifdef DPP_MPI
/* the most memory this process has held, in bytes (Linux: ru_maxrss in KiB) */
static int64_t peak_rss(void)
{
    struct rusage u;
    return getrusage(RUSAGE_SELF, &u) ? -1 : (int64_t)u.ru_maxrss * 1024;
}

/* dpprender-mpi's frame: this rank's brick rendered by render.dpp's
 * partial entry (the inputs in, with the camera's), the partial images
 * composited in visibility order, and rank 0 writing the image. */
static int render_bricks(dpp_context *ctx, dpp_program *prog, const Volume *vol, const Scene *sc, Inputs *in,
                         const double *eye, double step, const char *png, const char *npy, bool quiet)
{
    const BrickBox *b = &mpi.tree.boxes[mpi.rank];
    double own_lo[3], own_hi[3], box0[3], box1[3], origin[3];
    for (int i = 0; i < 3; i++) {
        int a = 2 - i; /* x, y, z here; z, y, x in the tree */
        double sp = vol->spacing[i], lo = (double)b->lo[a], hi = (double)b->hi[a], n = (double)vol->full[a];
        own_lo[i] = b->lo[a] == 0 ? -1e30 : lo;
        own_hi[i] = b->hi[a] == vol->full[a] ? 1e30 : hi;
        box0[i] = (b->lo[a] == 0 ? -0.5 : lo) * sp - step;
        box1[i] = (b->hi[a] == vol->full[a] ? n - 0.5 : hi) * sp + step;
        origin[i] = (double)vol->origin[a];
    }
    int nsamples = (int)input(in, "nsamples")->i[0];
    set_input(in, "gnx", dpp_int(DPP_I32, vol->full[2]));
    set_input(in, "gny", dpp_int(DPP_I32, vol->full[1]));
    set_input(in, "gnz", dpp_int(DPP_I32, vol->full[0]));
    set_input(in, "origin", vec3(origin));
    set_input(in, "own_lo", vec3(own_lo));
    set_input(in, "own_hi", vec3(own_hi));
    set_input(in, "box0", vec3(box0));
    set_input(in, "box1", vec3(box1));
    dpp_value args[MAX_INPUTS], r = {0};
    int nargs = 0, failed = gather(prog, "partial", in, args, &nargs);
    /* the render, and with --repeat that many more for the median time
     * (wall and this process's CPU time: with more ranks than cores the
     * CPU time is what a rank on a core of its own would take) */
    double *wall = calloc((size_t)sc->repeat + 1, sizeof(double)), *cpu = calloc((size_t)sc->repeat + 1, sizeof(double));
    int runs = 0;
    dpp_reset_stats(ctx);
    for (int k = 0; k <= sc->repeat && !failed; k++) {
        dpp_value again = {0};
        double t = MPI_Wtime();
        clock_t c = clock();
        if (dpp_run(prog, "partial", args, nargs, k ? &again : &r) != DPP_OK)
            failed = die("%s", dpp_last_error(ctx));
        wall[runs] = 1e3 * (MPI_Wtime() - t);
        cpu[runs++] = 1e3 * (double)(clock() - c) / CLOCKS_PER_SEC;
        dpp_value_free(&again);
    }
    /* the first alone, or the median of the repeats (the first loads the kernels) */
    double render_ms = runs > 1 ? median_of(wall + 1, runs - 1) : wall[0];
    double cpu_ms = runs > 1 ? median_of(cpu + 1, runs - 1) : cpu[0];
    free(wall);
    free(cpu);
    double rendered = MPI_Wtime();
    dpp_stats s;
    dpp_get_stats(ctx, &s);
    if (bricks_agree(mpi.comm, failed, tool, "the render")) {
        dpp_value_free(&r);
        return 1;
    }
    /* the order from the eye as the renderer places samples: eye / spacing in float32 */
    float eye_voxel[3];
    for (int i = 0; i < 3; i++)
        eye_voxel[i] = (float)eye[i] / (float)vol->spacing[i];
    int *order = malloc(sizeof(int) * (size_t)mpi.size);
    float bg[3] = {(float)sc->background[0], (float)sc->background[1], (float)sc->background[2]};
    dpp_npy img = {.dtype = DPP_F32, .ndim = 3, .count = (int64_t)sc->w * sc->h * 3};
    img.shape[0] = sc->h;
    img.shape[1] = sc->w;
    img.shape[2] = 3;
    img.data = mpi.rank == 0 ? malloc(sizeof(float) * (size_t)img.count) : NULL;
    char err[512] = "";
    failed = !order || (mpi.rank == 0 && !img.data);
    if (failed)
        die("out of memory for the image");
    /* compositing, timed from when every rank has rendered */
    MPI_Barrier(mpi.comm);
    double t2 = MPI_Wtime();
    bool swap = sc->composite ? !strcmp(sc->composite, "swap") : !(mpi.size & (mpi.size - 1));
    if (!failed) {
        bricks_order(&mpi.tree, eye_voxel, order);
        if (swap ? bricks_composite_swap(mpi.comm, &mpi.tree, r.array.data, sc->w, sc->h, eye_voxel, bg, img.data, err,
                                         sizeof err)
                 : bricks_composite(mpi.comm, r.array.data, sc->w, sc->h, order, bg, img.data, err, sizeof err))
            failed = die("%s", err);
    }
    double t3 = MPI_Wtime();
    dpp_value_free(&r);
    free(order);
    /* per rank: render ms, waiting ms, compositing ms, the runtime's peak
     * bytes (the brick, the occupancy grid and the partial image), the
     * process's peak memory, the brick's bytes */
    enum { STATS = 7 };
    double mine[STATS] = {render_ms, cpu_ms, 1e3 * (t2 - rendered), 1e3 * (t3 - t2), (double)s.peak_bytes,
                          (double)peak_rss(), (double)(vol->data.count * (int64_t)dpp_dtype_size(vol->data.dtype))};
    double *all = mpi.rank == 0 ? malloc(sizeof mine * (size_t)mpi.size) : NULL;
    MPI_Gather(mine, STATS, MPI_DOUBLE, all, STATS, MPI_DOUBLE, 0, mpi.comm);
    if (bricks_agree(mpi.comm, failed, tool, "compositing")) {
        free(all);
        free(img.data);
        return 1;
    }
    int status = 0;
    if (mpi.rank == 0) {
        if (!quiet && all) {
            int64_t whole = vol->full[0] * vol->full[1] * vol->full[2] * (int64_t)dpp_dtype_size(vol->data.dtype);
            printf("%s: %d ranks, %dx%d, %d samples a ray; the volume is %lld bytes, a partial image %lld; "
                   "composited by %s\n", tool, mpi.size, sc->w, sc->h, nsamples, (long long)whole,
                   (long long)sc->w * sc->h * 16, swap ? "binary swap" : "direct send");
            for (int k = 0; k < mpi.size; k++) {
                const double *q = all + STATS * k;
                const BrickBox *bk = &mpi.tree.boxes[k];
                printf("%s: rank %d: brick x %lld-%lld y %lld-%lld z %lld-%lld (%.0f bytes with ghosts): render "
                       "%.2f ms (CPU %.2f ms)%s, wait %.2f ms, composite %.2f ms; peak %.0f bytes in the runtime, "
                       "%.0f in the process\n",
                       tool, k, (long long)bk->lo[2], (long long)bk->hi[2], (long long)bk->lo[1], (long long)bk->hi[1],
                       (long long)bk->lo[0], (long long)bk->hi[0], q[6], q[0], q[1],
                       sc->repeat ? " (median of the repeats)" : "", q[2], q[3], q[4], q[5]);
            }
        }
        status = sc->allow_nonfinite ? 0 : check_finite(&img, sc);
        if (png && !status)
            status = write_png(png, &img, sc->w, sc->h);
        if (!status && npy) {
            programs_make_parent(npy);
            if (dpp_npy_write(npy, &img, err, sizeof err))
                status = die("%s", err);
        }
    }
    free(all);
    free(img.data);
    MPI_Bcast(&status, 1, MPI_INT, 0, mpi.comm);
    return status;
}
#endif

static int render_frame(dpp_context *ctx, dpp_program *prog, const Volume *vol, const float *tf, const Scene *sc,
                        Occupancy *oc, double azimuth, const char *png, const char *npy, bool quiet)
{
#ifdef DPP_MPI
    bool lead_quiet = quiet; /* rank 0 prints the table of ranks */
    quiet = quiet || !LEAD;
#endif
    const dpp_npy *a = &vol->data;
    /* the camera sees the whole volume (of which a brick may be all this process has) */
    double n[3] = {(double)vol->full[2], (double)vol->full[1], (double)vol->full[0]};
    double centre[3], size[3];
    for (int i = 0; i < 3; i++) {
        centre[i] = (n[i] - 1) / 2 * vol->spacing[i];
        size[i] = n[i] * vol->spacing[i];
    }
    double diag = sqrt(size[0] * size[0] + size[1] * size[1] + size[2] * size[2]);
    double eye[3], right[3], up[3], fwd[3];
    orbit_camera(sc, centre, diag, vol->spacing, azimuth, eye, right, up, fwd);
    double vox = fmin(vol->spacing[0], fmin(vol->spacing[1], vol->spacing[2]));
    double step = sc->step * vox, steps = ceil(diag / step);
    if (steps > MAX_SAMPLES)
        return die("--step %g gives %.0f samples a ray across this volume, more than the %d a render takes", sc->step,
                   steps, MAX_SAMPLES);
    int nsamples = (int)steps;
    double total = steps * sc->w * sc->h;
    if (total > sc->max_samples)
        return die("a %dx%d render at --step %g takes %.3g samples (%d a ray), more than --max-samples %.3g; "
                   "raise --step or --max-samples",
                   sc->w, sc->h, sc->step, total, nsamples, sc->max_samples);
    /* the transfer function's [0, 1] spans the range; kappa is per voxel of the smallest spacing */
    double vscale, voff;
    tf_scale(sc, vol->lo, vol->hi, vol->slope, vol->inter, &vscale, &voff);
    float *tfk;
    dpp_npy tfa = tf_array(tf, sc->density, vox, &tfk);
    if (!tfk)
        return die("out of memory for the transfer function");
    double sp[3] = {vol->spacing[0], vol->spacing[1], vol->spacing[2]};
    if (check_camera(vol, eye, right, up, step, tf, sc->density, vox)) {
        free(tfk);
        return 1;
    }
    /* without skipping: one brick, occupied */
    float one = 1;
    dpp_npy whole = {.dtype = DPP_F32, .ndim = 3, .count = 1, .data = &one};
    whole.shape[0] = whole.shape[1] = whole.shape[2] = 1;
    Inputs in = {0};
    set_input(&in, "vol", dpp_array(a));
    set_input(&in, "tf", dpp_array(&tfa));
    set_input(&in, "vscale", dpp_float(DPP_F32, vscale));
    set_input(&in, "voff", dpp_float(DPP_F32, voff));
    set_input(&in, "spacing", vec3(sp));
    set_input(&in, "occ", dpp_array(&whole));
    set_input(&in, "brick", dpp_int(DPP_I32, 1 << 30));
    set_input(&in, "eye", vec3(eye));
    set_input(&in, "right", vec3(right));
    set_input(&in, "up", vec3(up));
    set_input(&in, "fwd", vec3(fwd));
    set_input(&in, "w", dpp_int(DPP_I32, sc->w));
    set_input(&in, "h", dpp_int(DPP_I32, sc->h));
    set_input(&in, "step", dpp_float(DPP_F32, step));
    set_input(&in, "nsamples", dpp_int(DPP_I32, nsamples));
    set_input(&in, "background", vec3(sc->background));
    if (!strcmp(sc->method, "surface")) {
        if (!sc->have_iso)
            return die("--method surface needs --value V, the iso value");
        if (vol->slope < 0)
            return die("--method surface: scl_slope %g is negative (the inside would be the values below the value); "
                       "not supported", vol->slope);
        double stored = (sc->iso - vol->inter) / vol->slope;
        if (!fits_f32(stored))
            return die("--value %g is %g in the volume's stored units, beyond float32", sc->iso, stored);
        set_input(&in, "iso", dpp_float(DPP_F32, stored));
    }
    set_input(&in, "tiles", dpp_int(DPP_I32, sc->tiles));
    /* a brick larger than the volume is one brick over all of it */
    int64_t largest = a->shape[0] > a->shape[1] ? a->shape[0] : a->shape[1];
    largest = largest > a->shape[2] ? largest : a->shape[2];
    int brick = sc->brick < largest ? sc->brick : (int)largest;
    if (sc->brick && !sc->preclassify && strcmp(sc->method, "surface")) {
        int occ_failed = !oc->made && make_occupancy(ctx, prog, &in, brick, oc);
#ifdef DPP_MPI
        occ_failed = bricks_agree(mpi.comm, occ_failed, tool, "the occupancy grid");
#endif
        if (occ_failed) {
            free(tfk);
            return 1;
        }
        if (!quiet)
            printf("dpprender: occupancy grid: %lld of %lld bricks of %d^3 voxels occupied, made in %.2f ms\n",
                   (long long)oc->occupied, (long long)oc->bricks, brick, oc->ms);
        set_input(&in, "occ", dpp_array(&oc->grid.array));
        set_input(&in, "brick", dpp_int(DPP_I32, brick));
    }
#ifdef DPP_MPI
    int bricked = render_bricks(ctx, prog, vol, sc, &in, eye, step, png, npy, lead_quiet);
    free(tfk);
    return bricked;
#endif
    dpp_value args[MAX_INPUTS];
    int nargs = 0;
    if (gather(prog, sc->preclassify ? "preclassify" : sc->method, &in, args, &nargs) ||
        (sc->scene_dir && write_scene(sc->scene_dir, &in))) {
        free(tfk);
        return 1;
    }
    dpp_reset_stats(ctx);
    dpp_value r;
    dpp_status st;
    double classify_ms = 0;
    int64_t rgba_bytes = 0;
    if (sc->preclassify) {
        /* the RGBA volume first, then SR over it */
        dpp_value rgba;
        st = dpp_run(prog, "preclassify", args, nargs, &rgba);
        if (st == DPP_OK) {
            dpp_stats cs;
            dpp_get_stats(ctx, &cs);
            classify_ms = cs.run_ms;
            static const char *const channels[4] = {"r", "g", "b", "kappa"};
            for (int i = 0; i < 4; i++) {
                set_input(&in, channels[i], dpp_array(&rgba.items[i].array));
                rgba_bytes += rgba.items[i].array.count * (int64_t)dpp_dtype_size(rgba.items[i].array.dtype);
            }
            dpp_value pre[MAX_INPUTS];
            int npre = 0;
            if (gather(prog, "sr_rgba", &in, pre, &npre)) {
                dpp_value_free(&rgba);
                free(tfk);
                return 1;
            }
            dpp_reset_stats(ctx);
            st = dpp_run(prog, "sr_rgba", pre, npre, &r);
            dpp_value_free(&rgba);
        }
    } else {
        st = dpp_run(prog, sc->method, args, nargs, &r);
    }
    dpp_stats s;
    dpp_get_stats(ctx, &s);
    /* --repeat: the same render again, for the median kernel time */
    double *times = calloc((size_t)sc->repeat + 1, sizeof(double));
    int ntimes = 0;
    for (int i = 0; i < sc->repeat && st == DPP_OK && !sc->preclassify; i++) {
        dpp_value again;
        dpp_reset_stats(ctx);
        st = dpp_run(prog, sc->method, args, nargs, &again);
        dpp_stats rs;
        dpp_get_stats(ctx, &rs);
        if (st == DPP_OK)
            times[ntimes++] = rs.kernel_ms;
        dpp_value_free(&again);
    }
    free(tfk);
    if (st != DPP_OK) {
        free(times);
        return die("%s", dpp_last_error(ctx));
    }
    if (!quiet && sc->preclassify)
        printf("dpprender: preclassified: an RGBA volume of %lld bytes (the volume: %lld), classified in %.2f ms\n",
               (long long)rgba_bytes, (long long)(a->count * (int64_t)dpp_dtype_size(a->dtype)), classify_ms);
    if (!quiet) {
        int64_t volume_bytes = a->count * (int64_t)dpp_dtype_size(a->dtype);
        int64_t image_bytes = 3 * (int64_t)dpp_dtype_size(r.array.dtype) * sc->w * sc->h;
        printf("dpprender: %s on %s: %dx%d, %d samples a ray, %.2f ms (kernels %.2f ms), %lld kernel launches, "
               "peak %lld bytes (volume + image: %lld bytes)",
               sc->preclassify ? "sr (preclassified)" : sc->method, dpp_context_device(ctx), sc->w, sc->h, nsamples,
               s.run_ms, s.kernel_ms, (long long)s.kernels_launched, (long long)s.peak_bytes,
               (long long)(volume_bytes + image_bytes));
        if (s.device_launches)
            printf(", GPU free memory fell by %lld bytes", (long long)s.device_drop_bytes);
        printf("\n");
        if (ntimes)
            printf("dpprender: %s: kernels %.3f ms, the median of %d more renders\n", sc->method,
                   median_of(times, ntimes), ntimes);
    }
    free(times);
    if (!quiet && !strcmp(sc->method, "over") && !sc->preclassify)
        printf("dpprender: early termination: %lld of %lld samples evaluated\n", (long long)s.early_exit_evaluated,
               (long long)nsamples * sc->w * sc->h);
    if (!quiet && sc->count_samples)
        printf("dpprender: samples taken: %lld of %lld (%d a ray)\n", (long long)s.samples_evaluated,
               (long long)nsamples * sc->w * sc->h, nsamples);
    int status = sc->allow_nonfinite ? 0 : check_finite(&r.array, sc);
    if (png && !status)
        status = write_png(png, &r.array, sc->w, sc->h);
    if (!status && npy) {
        char err[512];
        programs_make_parent(npy);
        if (dpp_npy_write(npy, &r.array, err, sizeof err))
            status = die("%s", err);
    }
    dpp_value_free(&r);
    return status;
}

#ifndef DPP_MPI
/* ---- tetrahedral meshes (meshes/unstructured.dpp) ---- */

static const char *meshes_dir(void)
{
    return programs_dir("DPP_MESHES", DPP_MESHES_INSTALLED, DPP_MESHES_DIR, "unstructured.dpp");
}

/* what --mesh, --tetrahedralize and their options ask */
typedef struct {
    const char *file;       /* --mesh FILE.vtk */
    const char *scalars;    /* --scalars NAME */
    bool tetrahedralize;    /* the volume's cells split into tetrahedra */
    const char *write;      /* --write-mesh FILE.vtk */
    double sample_bytes;    /* --sample-bytes: a tile's sample buffer at most */
} MeshJob;

/* the mesh of the volume's cells (unstructured.dpp's tetrahedralize) */
static int tetrahedralize(dpp_context *ctx, dpp_program *prog, const Volume *vol, TetMesh *m)
{
    dpp_value args[2] = {dpp_array(&vol->data), vec3(vol->spacing)}, r;
    if (dpp_run(prog, "tetrahedralize", args, 2, &r) != DPP_OK)
        return die("tetrahedralizing the volume: %s", dpp_last_error(ctx));
    memset(m, 0, sizeof *m);
    m->npoints = r.items[0].array.shape[0];
    m->ntets = r.items[2].array.shape[0];
    m->points = r.items[0].array.data;
    m->scalars = r.items[1].array.data;
    m->tets = r.items[2].array.data;
    /* the mesh takes the arrays */
    for (int i = 0; i < 3; i++)
        r.items[i].array.data = NULL;
    dpp_value_free(&r);
    char err[512];
    return tetmesh_check("the tetrahedralized volume", m, err, sizeof err) ? die("%s", err) : 0;
}

static int render_mesh(dpp_context *ctx, const VolumeSource *src, const MeshJob *job, const char *tfname,
                       const Scene *sc, const char *png, const char *npy)
{
    char err[1024];
    TetMesh m = {0};
    Volume vol = {0};
    float tf[4 * TF_SIZE];
    double vscale = 1, voff = 0, cell, box0[3], box1[3], spacing[3] = {1, 1, 1};
    dpp_program *prog = NULL;
    int status = tf_load(tfname ? tfname : src->procedural ? "mixing" : "gray", tf);
    /* the volume to split first: the program's Voxel is its type */
    if (!status && job->tetrahedralize && volume_source_load(ctx, renderers_dir(), src, &vol, err, sizeof err))
        status = die("%s", err);
    if (!status && !(prog = program_compile(ctx, meshes_dir(), "unstructured.dpp",
                                            program_voxel_type(job->tetrahedralize ? vol.data.dtype : DPP_F32), err,
                                            sizeof err)))
        status = die("%s", err);
    if (!status && job->tetrahedralize) {
        /* the volume's field, linear in each tetrahedron; the box and
         * the camera the volume's own, so that the renders compare */
        status = tetrahedralize(ctx, prog, &vol, &m);
        for (int i = 0; i < 3 && !status; i++) {
            spacing[i] = vol.spacing[i];
            box0[i] = -0.5 * vol.spacing[i];
            box1[i] = ((double)vol.full[2 - i] - 0.5) * vol.spacing[i];
        }
        cell = fmin(vol.spacing[0], fmin(vol.spacing[1], vol.spacing[2]));
        tf_scale(sc, vol.lo, vol.hi, vol.slope, vol.inter, &vscale, &voff);
    } else if (!status) {
        if (tetmesh_read_vtk(job->file, job->scalars, &m, err, sizeof err))
            status = die("%s", err);
        for (int i = 0; i < 3 && !status; i++)
            box0[i] = m.lo[i], box1[i] = m.hi[i];
        cell = m.edge;
        tf_scale(sc, m.smin, m.smax, 1, 0, &vscale, &voff);
    }
    if (!status && job->write && tetmesh_write_vtk(job->write, &m, err, sizeof err))
        status = die("%s", err);
    if (status) {
        tetmesh_free(&m);
        volume_free(&vol);
        dpp_program_free(prog);
        return 1;
    }
    double centre[3], size2 = 0;
    for (int i = 0; i < 3; i++) {
        centre[i] = (box0[i] + box1[i]) / 2;
        size2 += (box1[i] - box0[i]) * (box1[i] - box0[i]);
    }
    double diag = sqrt(size2), eye[3], right[3], up[3], fwd[3];
    orbit_camera(sc, centre, diag, spacing, sc->azimuth, eye, right, up, fwd);
    double step = sc->step * cell, steps = ceil(diag / step);
    if (!(steps <= MAX_SAMPLES))
        status = die("--step %g gives %.0f samples a ray across this mesh, more than the %d a render takes", sc->step,
                     steps, MAX_SAMPLES);
    int nsamples = (int)steps;
    float *tfk;
    dpp_npy tfa = tf_array(tf, sc->density, cell, &tfk);
    if (!tfk)
        status = die("out of memory for the transfer function");
    dpp_npy pa = {.dtype = DPP_F32, .ndim = 2, .count = 3 * m.npoints, .data = m.points};
    pa.shape[0] = m.npoints, pa.shape[1] = 3;
    dpp_npy sa = {.dtype = DPP_F32, .ndim = 1, .count = m.npoints, .data = m.scalars};
    sa.shape[0] = m.npoints;
    dpp_npy ta = {.dtype = DPP_I32, .ndim = 2, .count = 4 * m.ntets, .data = m.tets};
    ta.shape[0] = m.ntets, ta.shape[1] = 4;
    /* tiles of rows: each tile's sample buffer within --sample-bytes, and
     * its candidates fewer than 2^31 (halved until they are) */
    double row_bytes = 4.0 * sc->w * nsamples;
    int rows = (int)fmax(1, fmin(sc->h, floor(job->sample_bytes / row_bytes))), max_rows = rows;
    bool grow = false;
    dpp_npy img = {.dtype = DPP_F32, .ndim = 3, .count = (int64_t)sc->w * sc->h * 3};
    img.shape[0] = sc->h, img.shape[1] = sc->w, img.shape[2] = 3;
    img.data = calloc((size_t)img.count, sizeof(float));
    int tiles = 0;
    int64_t most = 0;
    double biggest = 0;
    dpp_reset_stats(ctx);
    int first_rows = 0;
    for (int r0 = 0; r0 < sc->h && !status;) {
        for (;;) {
            int n = rows < sc->h - r0 ? rows : sc->h - r0;
            dpp_value cargs[14] = {dpp_array(&pa), dpp_array(&ta), vec3(eye), vec3(right), vec3(up), vec3(fwd),
                                   dpp_int(DPP_I32, sc->w), dpp_int(DPP_I32, sc->h), dpp_float(DPP_F32, step),
                                   dpp_int(DPP_I32, nsamples), vec3(box0), vec3(box1), dpp_int(DPP_I32, r0),
                                   dpp_int(DPP_I32, n)};
            dpp_value count;
            if (dpp_run(prog, "candidates", cargs, 14, &count) != DPP_OK) {
                status = die("%s", dpp_last_error(ctx));
                break;
            }
            int64_t pairs = count.items[0].i[0], samples = count.items[1].i[0];
            dpp_value_free(&count);
            /* the tile's memory: its sample buffer, and its pairs and
             * candidate samples (their arrays: about 32 and 24 bytes each) */
            double bytes = row_bytes * n + 32.0 * (double)pairs + 24.0 * (double)samples;
            if (pairs < INT32_MAX && samples < INT32_MAX && (bytes <= job->sample_bytes || n == 1)) {
                most = samples > most ? samples : most;
                biggest = bytes > biggest ? bytes : biggest;
                /* a sparse tile lets the next one grow again */
                grow = bytes < job->sample_bytes / 4 && 2 * n <= max_rows;
                break;
            }
            if (n == 1) {
                status = die("one row of the image has %lld (tetrahedron, pixel) pairs and %lld candidate samples, "
                             "more than 2^31 - 1: raise --step or lower --size", (long long)pairs, (long long)samples);
                break;
            }
            rows = (n + 1) / 2;
        }
        if (status)
            break;
        int n = rows < sc->h - r0 ? rows : sc->h - r0;
        first_rows = n > first_rows ? n : first_rows;
        dpp_value args[19] = {dpp_array(&pa), dpp_array(&sa), dpp_array(&ta), dpp_array(&tfa),
                              dpp_float(DPP_F32, vscale), dpp_float(DPP_F32, voff), vec3(eye), vec3(right), vec3(up),
                              vec3(fwd), dpp_int(DPP_I32, sc->w), dpp_int(DPP_I32, sc->h), dpp_float(DPP_F32, step),
                              dpp_int(DPP_I32, nsamples), vec3(sc->background), vec3(box0), vec3(box1),
                              dpp_int(DPP_I32, r0), dpp_int(DPP_I32, n)};
        dpp_value r;
        if (dpp_run(prog, "tile", args, 19, &r) != DPP_OK) {
            status = die("%s", dpp_last_error(ctx));
            break;
        }
        memcpy((float *)img.data + (size_t)r0 * sc->w * 3, r.array.data, sizeof(float) * (size_t)n * sc->w * 3);
        dpp_value_free(&r);
        tiles++;
        r0 += n;
        if (grow)
            rows *= 2;
    }
    dpp_stats s;
    dpp_get_stats(ctx, &s);
    if (!status) {
        printf("dpprender: %s: %lld tetrahedra, %lld points, scalars %g to %g, cell size %g\n",
               job->tetrahedralize ? "the tetrahedralized volume" : job->file, (long long)m.ntets,
               (long long)m.npoints, m.smin, m.smax, cell);
        printf("dpprender: unstructured on %s: %dx%d, %d samples a ray, %d tile%s of up to %d rows (a tile's sample "
               "buffer and candidates at most %.0f bytes, --sample-bytes %.0f; at most %lld candidate samples a tile), "
               "%.2f ms (kernels %.2f ms), peak %lld bytes (mesh + image: %lld bytes)\n",
               dpp_context_device(ctx), sc->w, sc->h, nsamples, tiles, tiles == 1 ? "" : "s", first_rows, biggest,
               job->sample_bytes, (long long)most, s.run_ms, s.kernel_ms, (long long)s.peak_bytes,
               (long long)(m.npoints * 16 + m.ntets * 16 + (int64_t)sc->w * sc->h * 12));
    }
    if (!status && !sc->allow_nonfinite)
        status = check_finite(&img, sc);
    if (!status && png)
        status = write_png(png, &img, sc->w, sc->h);
    if (!status && npy) {
        programs_make_parent(npy);
        if (dpp_npy_write(npy, &img, err, sizeof err))
            status = die("%s", err);
    }
    if (!status)
        printf("dpprender: wrote %s%s%s\n", png, npy ? " and " : "", npy ? npy : "");
    free(img.data);
    free(tfk);
    tetmesh_free(&m);
    volume_free(&vol);
    dpp_program_free(prog);
    return status;
}
#endif

/* The scene's field an option of one number sets, or NULL. */
static double *number_option(const char *name, Scene *sc)
{
    const struct {
        const char *name;
        double *field;
    } options[] = {{"--azimuth", &sc->azimuth}, {"--elevation", &sc->elevation}, {"--distance", &sc->distance},
                   {"--fov", &sc->fov},         {"--step", &sc->step},           {"--density", &sc->density}};
    for (size_t i = 0; i < sizeof options / sizeof options[0]; i++)
        if (!strcmp(name, options[i].name))
            return options[i].field;
    return NULL;
}

#ifdef DPP_MPI
/* FNV-1a of the arguments, each with its terminating NUL */
static uint64_t options_hash(int argc, char **argv)
{
    uint64_t h = 14695981039346656037ull;
    for (int i = 1; i < argc; i++)
        for (const char *c = argv[i];; c++) {
            h = (h ^ (unsigned char)*c) * 1099511628211ull;
            if (!*c)
                break;
        }
    return h;
}

/* every rank was given rank 0's options, or every rank stops */
static int same_options(int argc, char **argv)
{
    uint64_t mine = options_hash(argc, argv), first = mine;
    MPI_Bcast(&first, 1, MPI_UINT64_T, 0, mpi.comm);
    int differ = mine != first;
    if (differ) {
        fprintf(stderr, "%s: rank %d: error: its options differ from rank 0's (every rank must get the same); its are:",
                tool, mpi.rank);
        for (int i = 1; i < argc; i++)
            fprintf(stderr, " %s", argv[i]);
        fprintf(stderr, "\n");
    }
    return bricks_agree(mpi.comm, differ, tool, "the options check");
}
#endif

static int dpprender_main(int argc, char **argv)
{
#ifdef DPP_MPI
    if (same_options(argc, argv))
        return 1;
#endif
    VolumeSource src = {0};
    const char *tfname = NULL, *target = NULL;
    const char *png = "out/render.png", *npy = NULL;
    int frames = 0;
    bool no_fuse = false, texture = false, float64 = false, pairwise = false,
         no_packets = false;
    int up_axis = -1;
    enum { MAX_LIST = 16 };
    const char *methods[MAX_LIST] = {"sr"};
    int nmethods = 1, nsizes = 1, sizes[MAX_LIST][2] = {{512, 512}};
    bool method_given = false, brick_given = false;
    int threads = 0;
#ifndef DPP_MPI
    MeshJob mesh = {.sample_bytes = 1 << 30};
#endif
    Scene sc = {.method = "sr", .w = 512, .h = 512, .tiles = 4, .azimuth = 30, .elevation = 20, .distance = 1.6,
                .fov = 30, .step = 0.5, .density = 1, .brick = 8,
                .max_samples = DEFAULT_MAX_SAMPLES};
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
        double d[3];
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
        } else if (!strcmp(a, "--size")) {
            NEED();
            nsizes = 0;
            for (const char *p = v; *p && nsizes < MAX_LIST; nsizes++) {
                bool ok = parse_whole(&p, 1, 16384, &sizes[nsizes][0]) && *p++ == 'x' &&
                          parse_whole(&p, 1, 16384, &sizes[nsizes][1]) && (!*p || *p == ',');
                if (!ok)
                    return die("--size needs WxH from 1x1 to 16384x16384 (or a list WxH,WxH), not '%s'", v);
                p += *p == ',';
            }
        } else if (number_option(a, &sc)) {
            NEED();
            if (!parse_doubles(v, d, 1))
                return die("%s needs a number, not '%s'", a, v);
            *number_option(a, &sc) = d[0];
#ifdef DPP_MPI
        } else if (!strcmp(a, "--composite")) {
            NEED();
            if (strcmp(v, "swap") && strcmp(v, "direct"))
                return die("--composite is swap or direct, not '%s'", v);
            sc.composite = v;
#endif
#ifndef DPP_MPI
        } else if (!strcmp(a, "--mesh")) {
            NEED();
            mesh.file = v;
        } else if (!strcmp(a, "--scalars")) {
            NEED();
            mesh.scalars = v;
        } else if (!strcmp(a, "--tetrahedralize")) {
            mesh.tetrahedralize = true;
        } else if (!strcmp(a, "--write-mesh")) {
            NEED();
            mesh.write = v;
        } else if (!strcmp(a, "--sample-bytes")) {
            NEED();
            if (!parse_doubles(v, d, 1) || !(d[0] >= 1))
                return die("--sample-bytes needs a number of bytes, not '%s'", v);
            mesh.sample_bytes = d[0];
#endif
        } else if (!strcmp(a, "--eye")) {
            NEED();
            if (!parse_doubles(v, sc.eye, 3))
                return die("--eye needs X,Y,Z, a position in voxel coordinates, not '%s'", v);
            sc.have_eye = true;
        } else if (!strcmp(a, "--up")) {
            NEED();
            if (strlen(v) != 1 || !strchr("xyz", v[0]))
                return die("--up is x, y or z, not '%s'", v);
            up_axis = v[0] - 'x';
        } else if (!strcmp(a, "--background")) {
            NEED();
            if (!parse_doubles(v, sc.background, 3) || !fits_f32(sc.background[0]) || !fits_f32(sc.background[1]) ||
                !fits_f32(sc.background[2]))
                return die("--background needs R,G,B, numbers float32 can hold, not '%s'", v);
        } else if (!strcmp(a, "--range")) {
            NEED();
            if (!parse_doubles(v, sc.range, 2) || !(sc.range[1] > sc.range[0]))
                return die("--range needs LO,HI with LO < HI, not '%s'", v);
            sc.have_range = true;
        } else if (!strcmp(a, "--tf")) {
            NEED();
            tfname = v;
        } else if (!strcmp(a, "--method")) {
            NEED();
            nmethods = 0;
            method_given = true;
            for (const char *p = v; *p && nmethods < MAX_LIST; nmethods++) {
                size_t len = strcspn(p, ",");
                static const char *const known[] = {"sr", "tsr", "aor", "over", "surface"};
                methods[nmethods] = NULL;
                for (int k = 0; k < 5; k++)
                    if (strlen(known[k]) == len && !strncmp(p, known[k], len))
                        methods[nmethods] = known[k];
                if (!methods[nmethods])
                    return die("--method is sr, tsr, aor, over or surface (or a list such as sr,over), not '%s'", v);
                p += len + (p[len] == ',');
            }
        } else if (!strcmp(a, "--tiles")) {
            NEED();
            if (!parse_count(v, 1, 16384, &sc.tiles))
                return die("--tiles needs a count from 1 to 16384, not '%s'", v);
        } else if (!strcmp(a, "--target")) {
            NEED();
            if (strcmp(v, "cpu") && strcmp(v, "cuda") && strcmp(v, "interp"))
                return die("--target is cpu, cuda or interp, not '%s'", v);
            target = v;
        } else if (!strcmp(a, "--no-fuse")) {
            no_fuse = true;
        } else if (!strcmp(a, "--threads")) {
            NEED();
            if (!parse_count(v, 1, DPP_MAX_THREADS, &threads))
                return die("--threads needs a count from 1 to %d, not '%s'", DPP_MAX_THREADS, v);
        } else if (!strcmp(a, "--brick")) {
            NEED();
            if (!parse_count(v, 1, 1024, &sc.brick))
                return die("--brick needs a size from 1 to 1024 voxels, not '%s'", v);
            brick_given = true;
        } else if (!strcmp(a, "--no-skip")) {
            sc.brick = 0;
            brick_given = true;
        } else if (!strcmp(a, "--max-samples")) {
            NEED();
            if (!parse_doubles(v, d, 1) || !(d[0] >= 1))
                return die("--max-samples needs a number of samples of at least 1, not '%s'", v);
            sc.max_samples = d[0];
        } else if (!strcmp(a, "--allow-nonfinite")) {
            sc.allow_nonfinite = true;
        } else if (!strcmp(a, "--count-samples")) {
            sc.count_samples = true;
        } else if (!strcmp(a, "--texture")) {
            texture = true;
        } else if (!strcmp(a, "--f64")) {
            float64 = true;
        } else if (!strcmp(a, "--pairwise")) {
            pairwise = true;
        } else if (!strcmp(a, "--no-packets")) {
            no_packets = true;
        } else if (!strcmp(a, "--value")) {
            NEED();
            if (!parse_doubles(v, &sc.iso, 1))
                return die("--value needs a finite number, not '%s'", v);
            sc.have_iso = true;
        } else if (!strcmp(a, "--preclassify")) {
            sc.preclassify = true;
        } else if (!strcmp(a, "-o")) {
            NEED();
            png = v;
        } else if (!strcmp(a, "--npy")) {
            NEED();
            npy = v;
        } else if (!strcmp(a, "--scene")) {
            NEED();
            sc.scene_dir = v;
        } else if (!strcmp(a, "--repeat")) {
            NEED();
            if (!parse_count(v, 0, 1000, &sc.repeat))
                return die("--repeat needs a count from 0 to 1000, not '%s'", v);
        } else if (!strcmp(a, "--frames")) {
            NEED();
            if (!parse_count(v, 1, 100000, &frames))
                return die("--frames needs a count from 1 to 100000, not '%s'", v);
        } else {
            return die("unknown option '%s' (dpprender --help lists them)", a);
        }
    }
    char verr[256];
    if (volume_source_check(&src, verr, sizeof verr))
        return die("%s", verr);
    if (!(sc.step > 0) || sc.step > 1e4)
        return die("--step needs a positive number of voxels");
    if (!(sc.fov > 0 && sc.fov < 180))
        return die("--fov needs an angle between 0 and 180 degrees");
    if (!(sc.distance > 0.5) && !sc.have_eye)
        return die("--distance must be more than 0.5 diagonals (outside the volume)");
    if (!(sc.density >= 0))
        return die("--density must not be negative");
    if (float64 && texture)
        return die("--f64 and --texture do not go together (the texture unit filters in float)");
    if (!src.nifti && !src.raw && !src.procedural
#ifndef DPP_MPI
        && !mesh.file
#endif
    )
        src.procedural = 128;
    sc.w = sizes[0][0];
    sc.h = sizes[0][1];
    sc.method = methods[0];
    sc.up_axis = up_axis >= 0 ? up_axis : src.nifti ? 2 : 1;
#ifdef DPP_MPI
    /* the bricks are rendered with the over operator, image and frames alone */
    if (nmethods > 1 || nsizes > 1)
        return die("one --method and one --size a run");
    if (method_given && strcmp(sc.method, "over"))
        return die("--method %s: the bricks are composited with the over operator (--method over, the default: "
                   "the same image as sr, tsr and aor)", sc.method);
    sc.method = "over";
    if (sc.composite && !strcmp(sc.composite, "swap") && (mpi.size & (mpi.size - 1)))
        return die("--composite swap needs a power of two of ranks, not %d (direct send takes any)", mpi.size);
    if (float64 || sc.preclassify || sc.scene_dir)
        return die("--%s is for one process (dpprender)",
                   float64 ? "f64" : sc.preclassify ? "preclassify" : "scene");
    mpi.all_speak = true;
    /* a GPU each by local rank, unless DPP_CUDA_DEVICE says which */
    int gpus = !target || !strcmp(target, "cuda") ? dpp_cuda_device_count() : 0;
    if (gpus > 0 && !getenv("DPP_CUDA_DEVICE")) {
        char ordinal[32];
        snprintf(ordinal, sizeof ordinal, "%d", mpi.local_rank % gpus);
        setenv("DPP_CUDA_DEVICE", ordinal, 1);
    }
#else
    (void)method_given;
#endif
    /* the target: a GPU when one is usable */
    dpp_options o;
    dpp_options_default(&o);
    o.no_fuse = no_fuse;
    o.texture = texture;
    o.float64 = float64;
    o.pairwise = pairwise;
    o.no_packets = no_packets;
    o.threads = threads;
    o.count_samples = sc.count_samples;
    /* the renderers' operators are the project's own, tested once by
     * tests/compiler/check_ops.py rather than sampled at every start */
    o.check_ops = DPP_CHECK_OPS_OFF;
    dpp_context *ctx = NULL;
    char err[1024];
    dpp_target t = !target ? DPP_TARGET_CUDA : !strcmp(target, "cuda") ? DPP_TARGET_CUDA
                   : !strcmp(target, "cpu") ? DPP_TARGET_CPU : DPP_TARGET_INTERP;
    int status = 0;
    if (dpp_context_create(t, &o, &ctx, err, sizeof err) != DPP_OK) {
        if (target || dpp_context_create(DPP_TARGET_CPU, &o, &ctx, err, sizeof err) != DPP_OK)
            status = die("%s", err);
        t = DPP_TARGET_CPU;
    }
    /* On the CPU, skipping is asked for, not the default: rays go 8 to a
     * packet of SIMD lanes, which computes every lane's sample whatever its
     * brick, so the test only adds work, and one ray at a time the test
     * costs about what the samples it saves do (bench/results/
     * cpu-2026-12-17-render.md: sr and over 1.2-1.7x the time without it,
     * aor 0.90-0.92x on the procedural volumes and 1.4x on the MRI head) */
    if (!brick_given && t != DPP_TARGET_CUDA)
        sc.brick = 0;
#ifndef DPP_MPI
    if (mesh.file || mesh.tetrahedralize) {
        /* a tetrahedral mesh: its own program, one image */
        if (status || (mesh.file && (src.nifti || src.raw || src.procedural)) || (mesh.file && mesh.tetrahedralize) ||
            frames || nmethods * nsizes > 1 || (method_given && strcmp(sc.method, "over")) || sc.preclassify ||
            float64)
            status = status ? 1 : die("--mesh FILE (or --tetrahedralize with a volume) renders one image by the over "
                                      "operator: not with another volume, --frames, lists, --method other than over, "
                                      "--preclassify or --f64");
        else
            status = render_mesh(ctx, &src, &mesh, tfname, &sc, png, npy);
        dpp_context_destroy(ctx);
        return status;
    }
    if (mesh.scalars || mesh.write)
        return die("--%s goes with --mesh or --tetrahedralize", mesh.scalars ? "scalars" : "write-mesh");
#endif
    Volume vol = {0};
#ifdef DPP_MPI
    if (bricks_agree(mpi.comm, status, tool, "making the target's context")) {
        dpp_context_destroy(ctx);
        return 1;
    }
    int64_t full[3];
    status = bricks_dims(&src, full, err, sizeof err) || bricks_split(full, mpi.size, &mpi.tree, err, sizeof err)
                 ? die("%s", err)
             : bricks_read(mpi.comm, ctx, renderers_dir(), &src, &mpi.tree, mpi.rank, &vol, err, sizeof err)
                 ? (err[0] ? die("%s", err) : 1)
                 : 0;
    if (bricks_agree(mpi.comm, status, tool, "reading the bricks"))
        status = 1;
#else
    if (status)
        return 1;
    if (src.procedural && float64) {
        /* the same u8 volume as without --f64: made in float32 */
        dpp_context *gen = NULL;
        dpp_options go = o;
        go.float64 = 0;
        status = dpp_context_create(t, &go, &gen, err, sizeof err) != DPP_OK ? die("%s", err)
                 : volume_source_load(gen, renderers_dir(), &src, &vol, err, sizeof err) ? die("%s", err) : 0;
        dpp_context_destroy(gen);
    } else {
        status = volume_source_load(ctx, renderers_dir(), &src, &vol, err, sizeof err) ? die("%s", err) : 0;
    }
#endif
    if (status) {
        dpp_context_destroy(ctx);
        return status;
    }
    float tf[4 * TF_SIZE];
    dpp_program *prog = NULL;
    status = tf_load(tfname ? tfname : src.procedural ? "mixing" : "gray", tf) ||
             !(prog = compile_renderer(ctx, vol.data.dtype, sc.brick != 0));
#ifdef DPP_MPI
    status = bricks_agree(mpi.comm, status, tool, "the transfer function or the renderer's program");
#endif
    if (status) {
        dpp_program_free(prog);
        volume_free(&vol);
        dpp_context_destroy(ctx);
        return 1;
    }
    if (LEAD)
        printf("%s: volume %lld x %lld x %lld %s, spacing %g x %g x %g, values %g to %g\n", tool,
               (long long)vol.full[2], (long long)vol.full[1], (long long)vol.full[0],
               program_voxel_type(vol.data.dtype), vol.spacing[0], vol.spacing[1], vol.spacing[2], vol.lo, vol.hi);
    Occupancy oc = {0};
    if (no_fuse && sc.brick && !sc.preclassify) {
        dpp_options go = o;
        go.no_fuse = false;
        if (dpp_context_create(t, &go, &oc.ctx, err, sizeof err) != DPP_OK ||
            !(oc.prog = compile_renderer(oc.ctx, vol.data.dtype, true))) {
            if (oc.ctx)
                dpp_context_destroy(oc.ctx);
            dpp_program_free(prog);
            volume_free(&vol);
            dpp_context_destroy(ctx);
            return oc.ctx ? 1 : die("%s", err);
        }
    }
    /* with --frames or lists, FILE.npy becomes FILE_0000.npy ... as the PNGs do */
    char npyname[4096];
    const char *npydot = npy ? strrchr(npy, '.') : NULL;
    int npystem = npy ? (int)(npydot ? (size_t)(npydot - npy) : strlen(npy)) : 0;
    if (frames) {
        /* an orbit: FILE_0000.png ... with a progress bar */
        const char *dot = strrchr(png, '.');
        size_t stem = dot ? (size_t)(dot - png) : strlen(png);
        for (int f = 0; f < frames && !status; f++) {
            char name[4096];
            snprintf(name, sizeof name, "%.*s_%04d.png", (int)stem, png, f);
            if (npy)
                snprintf(npyname, sizeof npyname, "%.*s_%04d.npy", npystem, npy, f);
            status = render_frame(ctx, prog, &vol, tf, &sc, &oc, sc.azimuth + 360.0 * f / frames, name,
                                  npy ? npyname : NULL, true);
            int done = 40 * (f + 1) / frames;
            if (LEAD)
                fprintf(stderr, "\r[%.*s%*s] %d/%d", done, "########################################", 40 - done, "", f + 1,
                    frames);
        }
        if (LEAD)
            fprintf(stderr, "\n");
        if (!status && LEAD)
            printf("%s: wrote %d frames, %.*s_0000.png%s%.*s%s ...\n", tool, frames, (int)stem, png,
                   npy ? " and " : "", npystem, npy ? npy : "", npy ? "_0000.npy" : "");
    } else if (nmethods * nsizes == 1) {
        status = render_frame(ctx, prog, &vol, tf, &sc, &oc, sc.azimuth, png, npy, false);
        if (!status && LEAD)
            printf("%s: wrote %s%s%s\n", tool, png, npy ? " and " : "", npy ? npy : "");
    } else {
        /* every method at every size, in one context: a render that fails
         * (out of memory, say) is reported and the next one still runs */
        const char *dot = strrchr(png, '.');
        size_t stem = dot ? (size_t)(dot - png) : strlen(png);
        int failed = 0;
        for (int i = 0; i < nsizes; i++) {
            for (int m = 0; m < nmethods; m++) {
                char name[4096];
                sc.w = sizes[i][0];
                sc.h = sizes[i][1];
                sc.method = methods[m];
                snprintf(name, sizeof name, "%.*s_%s_%dx%d.png", (int)stem, png, sc.method, sc.w, sc.h);
                if (npy)
                    snprintf(npyname, sizeof npyname, "%.*s_%s_%dx%d.npy", npystem, npy, sc.method, sc.w, sc.h);
                if (render_frame(ctx, prog, &vol, tf, &sc, &oc, sc.azimuth, name, npy ? npyname : NULL, false))
                    failed++;
                else
                    printf("dpprender: wrote %s%s%s\n", name, npy ? " and " : "", npy ? npyname : "");
            }
        }
        if (failed)
            status = die("%d of %d renders failed", failed, nmethods * nsizes);
    }
    if (oc.made)
        dpp_value_free(&oc.grid);
    dpp_program_free(oc.prog);
    dpp_context_destroy(oc.ctx);
    dpp_program_free(prog);
    volume_free(&vol);
    dpp_context_destroy(ctx);
#ifdef DPP_MPI
    bricks_free(&mpi.tree);
#endif
    return status;
}

int main(int argc, char **argv)
{
#ifdef DPP_MPI
    MPI_Init(&argc, &argv);
    mpi.comm = MPI_COMM_WORLD;
    MPI_Comm_rank(mpi.comm, &mpi.rank);
    MPI_Comm_size(mpi.comm, &mpi.size);
    MPI_Comm local;
    MPI_Comm_split_type(mpi.comm, MPI_COMM_TYPE_SHARED, mpi.rank, MPI_INFO_NULL, &local);
    MPI_Comm_rank(local, &mpi.local_rank);
    MPI_Comm_free(&local);
    int status = dpprender_main(argc, argv);
    MPI_Finalize();
    return status;
#else
    return dpprender_main(argc, argv);
#endif
}
