/* volume.h: volumes for dpprender: NIfTI-1 (.nii, .nii.gz) and raw files. */
#ifndef DPP_VOLUME_H
#define DPP_VOLUME_H

#include "dpp.h"

#include <stdbool.h>
#include <stddef.h>

typedef struct {
    dpp_npy data;      /* [nz][ny][nx] of u8, u16, f16 or f32 */
    double spacing[3]; /* x, y, z, in millimetres (NIfTI) or voxels (raw) */
    double slope, inter; /* physical value = stored * slope + inter */
    double lo, hi;     /* the physical values' range */
} Volume;

/* .nii or .nii.gz (by the gzip magic, whatever the name).  u8 and u16 stay
 * as they are; i8, i16, i32, u32, f64 become f32 (i16 becomes u16 when it has
 * no negative value).  A NaN or infinite voxel is an error naming it.
 * Returns 0, or -1 with a message naming the file and the problem. */
int volume_read_nifti(const char *path, Volume *out, char *err, size_t err_size);

/* A raw file of nx * ny * nz voxels, x fastest; type "u8", "u16", "f16" or
 * "f32"; big_endian for big-endian multi-byte voxels. */
int volume_read_raw(const char *path, const int dims[3], const char *type, bool big_endian, Volume *out, char *err,
                    size_t err_size);

void volume_free(Volume *v);

#endif
