/* programs.c: what the host tools share (programs.h). */
#include "programs.h"

#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

const char *programs_dir(const char *env_var, const char *installed, const char *source_dir, const char *probe)
{
    const char *env = getenv(env_var);
    if (env && *env)
        return env;
    /* one answer per installed folder name (two tools' folders at most) */
    static struct {
        const char *key;
        char dir[4096];
    } found[4];
    char exe[4096], dir[4096], probe_path[4096 + 256];
    ssize_t n = readlink("/proc/self/exe", exe, sizeof exe - 1);
    if (n > 0) {
        exe[n] = 0;
        /* PREFIX/bin/TOOL: cut the last two components */
        for (int up = 0; up < 2 && n > 0; up++) {
            char *slash = strrchr(exe, '/');
            if (!slash)
                n = 0;
            else
                *slash = 0;
        }
    }
    struct stat st;
    if (n > 0 && snprintf(dir, sizeof dir, "%s/%s", exe, installed) < (int)sizeof dir &&
        snprintf(probe_path, sizeof probe_path, "%s/%s", dir, probe) < (int)sizeof probe_path &&
        stat(probe_path, &st) == 0) {
        for (size_t i = 0; i < sizeof found / sizeof found[0]; i++)
            if (!found[i].key || !strcmp(found[i].key, installed)) {
                found[i].key = installed;
                memcpy(found[i].dir, dir, sizeof dir);
                return found[i].dir;
            }
    }
    return source_dir;
}

static char *read_text(const char *path, size_t *len)
{
    FILE *f = fopen(path, "rb");
    if (!f)
        return NULL;
    char *s = NULL;
    long n = fseek(f, 0, SEEK_END) == 0 ? ftell(f) : -1;
    if (n >= 0 && fseek(f, 0, SEEK_SET) == 0)
        s = malloc((size_t)n + 1);
    if (s && fread(s, 1, (size_t)n, f) != (size_t)n) {
        free(s);
        s = NULL;
    }
    fclose(f);
    if (s) {
        s[n] = 0;
        *len = (size_t)n;
    }
    return s;
}

dpp_program *program_compile(dpp_context *ctx, const char *dir, const char *name, const char *voxel, char *err,
                             size_t err_size)
{
    const dpp_type_binding voxel_type = {"Voxel", voxel};
    return program_compile_bound(ctx, dir, name, &voxel_type, 1, err, err_size);
}

dpp_program *program_compile_bound(dpp_context *ctx, const char *dir, const char *name, const dpp_type_binding *bound,
                                   int nbound, char *err, size_t err_size)
{
    char path[4096];
    snprintf(path, sizeof path, "%s/%s", dir, name);
    size_t len;
    char *text = read_text(path, &len);
    if (!text) {
        snprintf(err, err_size, "cannot read %s", path);
        return NULL;
    }
    dpp_program *prog = NULL;
    if (dpp_compile_typed(ctx, path, text, len, bound, nbound, &prog) != DPP_OK)
        snprintf(err, err_size, "%s", dpp_last_error(ctx));
    free(text);
    return prog;
}

const char *program_voxel_type(dpp_dtype t)
{
    return t == DPP_U8 ? "u8" : t == DPP_U16 ? "u16" : t == DPP_F16 ? "f16" : "f32";
}

int volume_procedural_brick(dpp_context *ctx, const char *renderers_dir, int n, const int64_t *origin,
                            const int64_t *shape, Volume *v, char *err, size_t err_size)
{
    char path[4096];
    snprintf(path, sizeof path, "%s/procedural.dpp", renderers_dir);
    dpp_program *prog = NULL;
    if (dpp_compile_file(ctx, path, &prog) != DPP_OK) {
        snprintf(err, err_size, "%s", dpp_last_error(ctx));
        return -1;
    }
    bool whole = !origin;
    dpp_value args[7] = {dpp_int(DPP_I32, n)}, r;
    for (int i = 0; i < 3 && !whole; i++) {
        args[1 + i] = dpp_int(DPP_I32, origin[i]);
        args[4 + i] = dpp_int(DPP_I32, shape[i]);
    }
    if (dpp_run(prog, whole ? "mixing" : "mixing_brick", args, whole ? 1 : 7, &r) != DPP_OK) {
        snprintf(err, err_size, "the procedural volume: %s", dpp_last_error(ctx));
        dpp_program_free(prog);
        return -1;
    }
    dpp_program_free(prog);
    memset(v, 0, sizeof *v);
    volume_shape(v, NULL, DPP_U8, r.array.shape[2], r.array.shape[1], r.array.shape[0]);
    v->data = r.array; /* the result owns its data; the volume takes it */
    for (int i = 0; i < 3; i++) {
        v->full[i] = n;
        v->origin[i] = whole ? 0 : origin[i];
    }
    v->lo = 0;
    v->hi = 255;
    return 0;
}

int volume_procedural(dpp_context *ctx, const char *renderers_dir, int n, Volume *v, char *err, size_t err_size)
{
    return volume_procedural_brick(ctx, renderers_dir, n, NULL, NULL, v, err, err_size);
}

void programs_make_parent(const char *path)
{
    char dir[4096];
    snprintf(dir, sizeof dir, "%s", path);
    for (char *p = dir + 1; (p = strchr(p, '/')); p++) {
        *p = 0;
        mkdir(dir, 0755);
        *p = '/';
    }
}

bool parse_whole(const char **s, long lo, long hi, int *out)
{
    if (!isdigit((unsigned char)**s))
        return false;
    char *end;
    errno = 0;
    long n = strtol(*s, &end, 10);
    if (errno || n < lo || n > hi)
        return false;
    *out = (int)n;
    *s = end;
    return true;
}

bool parse_count(const char *s, long lo, long hi, int *out) { return parse_whole(&s, lo, hi, out) && !*s; }

bool parse_doubles(const char *s, double *out, int n)
{
    char *end;
    for (int i = 0; i < n; i++) {
        out[i] = strtod(s, &end);
        if (end == s || !isfinite(out[i]))
            return false;
        s = end;
        if (i + 1 < n) {
            if (*s != ',')
                return false;
            s++;
        }
    }
    return *s == 0;
}

static int compare_doubles(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

double median_of(double *v, int n)
{
    qsort(v, (size_t)n, sizeof *v, compare_doubles);
    return n % 2 ? v[n / 2] : (v[n / 2 - 1] + v[n / 2]) / 2;
}

/* the most voxels a raw volume's axis may have */
#define MAX_DIM 65536

int volume_option(int argc, char **argv, int *i, VolumeSource *src, char *err, size_t err_size)
{
    const char *a = argv[*i];
    bool takes_value = !strcmp(a, "--volume") || !strcmp(a, "--raw") || !strcmp(a, "--dims") ||
                       !strcmp(a, "--type") || !strcmp(a, "--procedural");
    if (!takes_value && strcmp(a, "--big-endian"))
        return 0;
    if (!takes_value) {
        src->big_endian = true;
        return 1;
    }
    if (*i + 1 >= argc) {
        snprintf(err, err_size, "%s needs a value", a);
        return -1;
    }
    const char *v = argv[++*i];
    if (!strcmp(a, "--volume")) {
        src->nifti = v;
    } else if (!strcmp(a, "--raw")) {
        src->raw = v;
    } else if (!strcmp(a, "--type")) {
        src->type = v;
    } else if (!strcmp(a, "--dims")) {
        double xyz[3];
        bool ok = parse_doubles(v, xyz, 3);
        for (int k = 0; k < 3 && ok; k++) {
            ok = xyz[k] >= 1 && xyz[k] <= MAX_DIM && xyz[k] == floor(xyz[k]);
            src->dims[k] = ok ? (int)xyz[k] : 0;
        }
        if (!ok) {
            snprintf(err, err_size, "--dims needs X,Y,Z with whole numbers from 1 to %d, not '%s'", MAX_DIM, v);
            return -1;
        }
        src->have_dims = true;
    } else if (!parse_count(v, 2, 4096, &src->procedural)) {
        snprintf(err, err_size, "--procedural needs a size from 2 to 4096, not '%s'", v);
        return -1;
    }
    return 1;
}

int volume_source_check(const VolumeSource *src, char *err, size_t err_size)
{
    if (!!src->nifti + !!src->raw + !!src->procedural > 1) {
        snprintf(err, err_size, "give one volume: --volume, --raw or --procedural");
        return -1;
    }
    if (src->raw && (!src->have_dims || !src->type)) {
        snprintf(err, err_size, "--raw needs --dims X,Y,Z and --type u8|u16|f16|f32");
        return -1;
    }
    return 0;
}

int volume_source_load(dpp_context *ctx, const char *renderers_dir, const VolumeSource *src, Volume *v, char *err,
                       size_t err_size)
{
    if (src->procedural)
        return volume_procedural(ctx, renderers_dir, src->procedural, v, err, err_size);
    if (src->nifti)
        return volume_read_nifti(src->nifti, v, err, err_size);
    return volume_read_raw(src->raw, src->dims, src->type, src->big_endian, v, err, err_size);
}
