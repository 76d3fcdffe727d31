/* programs.h: what the host tools (dpprender, dppiso) share: the .dpp
 * programs they run (render.dpp and procedural.dpp, meshes/isosurface.dpp):
 * where they are, and compiling one with its Voxel alias bound to a volume's
 * type; the volume options of their command lines; option values. */
#ifndef DPP_PROGRAMS_H
#define DPP_PROGRAMS_H

#include "dpp.h"
#include "volume.h"

#include <stdbool.h>
#include <stddef.h>

/* The folder of a tool's programs: $env_var when set, else
 * PREFIX/installed (such as "share/dpp/renderers") beside the running tool
 * when it is installed as PREFIX/bin/TOOL and that folder holds probe,
 * else source_dir (the source tree the tool was built from). */
const char *programs_dir(const char *env_var, const char *installed, const char *source_dir, const char *probe);

/* DIR/NAME compiled, its `type Voxel` bound to voxel ("u8", "u16", "f16"
 * or "f32"), or NULL with the reason in err (the file named). */
dpp_program *program_compile(dpp_context *ctx, const char *dir, const char *name, const char *voxel, char *err,
                             size_t err_size);
/* The same with the program's aliases and constants bound as given (such
 * as {"Voxel", "u8"} and {"SKIP", "false"}). */
dpp_program *program_compile_bound(dpp_context *ctx, const char *dir, const char *name, const dpp_type_binding *bound,
                                   int nbound, char *err, size_t err_size);

/* The language's name of a volume's voxel type. */
const char *program_voxel_type(dpp_dtype t);

/* procedural.dpp's mixing layer of n^3 u8 voxels, made on the context's
 * target: 0, or -1 with the reason in err. */
/* the bricks' form (dpprender-mpi): shape[0..2] (z, y, x) voxels of the
 * n^3 volume from origin[0..2] on, made by procedural.dpp's mixing_brick */
int volume_procedural_brick(dpp_context *ctx, const char *renderers_dir, int n, const int64_t *origin,
                            const int64_t *shape, Volume *v, char *err, size_t err_size);
int volume_procedural(dpp_context *ctx, const char *renderers_dir, int n, Volume *v, char *err, size_t err_size);

/* A whole number from lo to hi at *s (digits only, no sign or spaces);
 * advances *s past it. */
bool parse_whole(const char **s, long lo, long hi, int *out);
/* The whole option value s as a number from lo to hi. */
bool parse_count(const char *s, long lo, long hi, int *out);
/* n finite numbers separated by commas, the whole of s. */
bool parse_doubles(const char *s, double *out, int n);

/* The median of v[0 .. n) (n > 0), sorting v in place (v[0] is then the
 * least): of an even count, the mean of the middle two. */
double median_of(double *v, int n);

/* The volume a command line names: --volume FILE (NIfTI-1), --raw FILE
 * --dims X,Y,Z --type T [--big-endian], or --procedural N. */
typedef struct {
    const char *nifti, *raw, *type;
    int dims[3];
    bool have_dims, big_endian;
    int procedural; /* N, or 0 */
} VolumeSource;

/* When argv[*i] is one of the volume options, takes it and its value
 * (advancing *i) and returns 1; 0 when it is none of them; -1 with the
 * reason in err for a missing or malformed value. */
int volume_option(int argc, char **argv, int *i, VolumeSource *src, char *err, size_t err_size);

/* 0, or -1 with the reason in err when the options name more than one
 * volume or a raw file without its dims and type. */
int volume_source_check(const VolumeSource *src, char *err, size_t err_size);

/* The volume src names, read, or made on ctx's target for the procedural
 * one: 0, or -1 with the reason in err. */
int volume_source_load(dpp_context *ctx, const char *renderers_dir, const VolumeSource *src, Volume *v, char *err,
                       size_t err_size);

/* Makes the folders above path that do not exist (as mkdir -p would; an
 * error shows when the file is written). */
void programs_make_parent(const char *path);

#endif
