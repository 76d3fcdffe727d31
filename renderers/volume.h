/* volume.h: volumes for dpprender: NIfTI-1 (.nii, .nii.gz) and raw files. */
#ifndef DPP_VOLUME_H
#define DPP_VOLUME_H

#include "dpp.h"

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <zlib.h>

/* A volume, or a brick of one (dpprender-mpi): data holds the voxels from
 * origin on of a volume of full voxels (both [z][y][x]); the whole volume
 * has origin 0 and full its shape. */
typedef struct {
    dpp_npy data;      /* [nz][ny][nx] of u8, u16, f16 or f32 */
    int64_t full[3];   /* the whole volume's nz, ny, nx */
    int64_t origin[3]; /* where data[0][0][0] is in it, z, y, x */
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

/* What a volume file holds, from its header (NIfTI) or its options (raw),
 * for reading a part of it (dpprender-mpi's bricks). */
#define VOLUME_F16 (-16) /* the stored type of a raw f16 file (NIfTI has none) */
typedef struct {
    int64_t dims[3];   /* nx, ny, nz */
    int type;          /* the NIfTI datatype code of the stored voxels, or VOLUME_F16 */
    size_t bytes;      /* of a stored voxel */
    int64_t offset;    /* of the first voxel in the file (inflated, if compressed) */
    bool swap;         /* the stored voxels' bytes are the other way round */
    bool compressed;   /* gzip: the voxels can only be read in order */
    double spacing[3], slope, inter;
} VolumeHeader;

/* The header of a NIfTI-1 file (and, uncompressed, that the file holds its
 * voxels), or of a raw file (its size checked); 0 or -1 with the message. */
int volume_header_nifti(const char *path, VolumeHeader *h, char *err, size_t err_size);
int volume_header_raw(const char *path, const int dims[3], const char *type, bool big_endian, VolumeHeader *h,
                      char *err, size_t err_size);
/* the type the renderers take stored voxels of h as (negative: whether an
 * i16 volume has a value below 0, over all of it; volume_has_negative reads
 * the stored voxels in h's byte order) */
dpp_dtype volume_dtype(const VolumeHeader *h, bool negative);
bool volume_has_negative(const VolumeHeader *h, const unsigned char *stored, int64_t count);
/* count stored voxels (their bytes swapped here if h says so) into
 * out->data, a new buffer, as dtype */
int volume_convert(const VolumeHeader *h, dpp_dtype dtype, unsigned char *stored, int64_t count, dpp_npy *out,
                   char *err, size_t err_size);
/* v's data shaped [nz][ny][nx] (not allocated), a whole volume of h (or
 * with h NULL, of spacing 1 and no scaling) */
void volume_shape(Volume *v, const VolumeHeader *h, dpp_dtype dtype, int64_t nx, int64_t ny, int64_t nz);
/* every voxel finite (else an error naming the first, in the whole
 * volume's coordinates) and v's lo and hi */
int volume_scan(const char *path, Volume *v, char *err, size_t err_size);
/* a regular file through zlib (compressed or not), and exactly size bytes
 * of it (fewer only at its end: *got) */
gzFile volume_open(const char *path, int64_t *file_size, char *err, size_t err_size);
int volume_read_bytes(gzFile f, unsigned char *buf, size_t size, size_t *got, const char *path, char *err,
                      size_t err_size);

#endif
