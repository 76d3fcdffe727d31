/* programs.h: the .dpp programs the host tools run (render.dpp and
 * procedural.dpp for dpprender and dppiso, meshes/isosurface.dpp for
 * dppiso): where they are, and compiling one with its Voxel alias bound to
 * a volume's type. */
#ifndef DPP_PROGRAMS_H
#define DPP_PROGRAMS_H

#include "dpp.h"
#include "volume.h"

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

/* The language's name of a volume's voxel type. */
const char *program_voxel_type(dpp_dtype t);

/* procedural.dpp's mixing layer of n^3 u8 voxels, made on the context's
 * target: 0, or -1 with the reason in err. */
int volume_procedural(dpp_context *ctx, const char *renderers_dir, int n, Volume *v, char *err, size_t err_size);

/* Makes the folders above path that do not exist (as mkdir -p would; an
 * error shows when the file is written). */
void programs_make_parent(const char *path);

#endif
