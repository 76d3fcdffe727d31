/* bricks.h: a volume split into bricks over MPI ranks, for dpprender-mpi.
 *
 * A k-d tree splits the whole volume's voxels into one brick per rank: each
 * node cuts its box across its longest axis at a voxel plane, giving its two
 * sides voxels in proportion to their ranks, so bricks are balanced to a
 * voxel plane.  A rank owns the points of its brick's box in voxel
 * coordinates (lo <= p < hi; a face of the whole volume reaches out to
 * infinity) and holds its voxels and one voxel more past each inner high
 * face, which trilinear samples just below that face read (samples read
 * floor(p) and floor(p) + 1, so the low faces need none).
 *
 * The visibility order is found from the same tree: at each node the side
 * holding the eye comes first, decided on the eye's voxel position as the
 * renderer computes a sample's (in float32).  Along any ray the samples'
 * voxel coordinates are monotone in t (every operation that makes them is
 * correctly rounded and monotone), so a node's plane splits each ray's
 * samples into a run before it and a run after it, and the run on the eye's
 * side is first: the order is right for every pixel of a perspective camera,
 * inside the volume or out.
 */
#ifndef DPP_BRICKS_H
#define DPP_BRICKS_H

#include "programs.h"
#include "volume.h"

#include <mpi.h>

typedef struct {
    int64_t lo[3], hi[3]; /* the owned voxels [lo, hi), z, y, x */
} BrickBox;

typedef struct {
    int axis;      /* 0, 1, 2: z, y, x; -1 for a leaf */
    int64_t plane; /* voxels below it go low */
    int low, high; /* child nodes */
    int rank;      /* a leaf's rank */
} BrickNode;

typedef struct {
    int nranks;
    int64_t full[3]; /* the whole volume, z, y, x */
    BrickNode *nodes; /* nodes[0] is the root */
    BrickBox *boxes;  /* by rank */
} BrickTree;

/* The whole volume's voxels (z, y, x) from its header or options; 0, or
 * -1 with the message. */
int bricks_dims(const VolumeSource *src, int64_t full[3], char *err, size_t err_size);

/* The tree for nranks over a volume of full voxels (z, y, x); 0, or -1
 * with the reason (more ranks than voxels to give them). */
int bricks_split(const int64_t full[3], int nranks, BrickTree *tree, char *err, size_t err_size);
void bricks_free(BrickTree *tree);

/* The ranks front to back for an eye at voxel position eye (x, y, z, as
 * float32 computes eye / spacing). */
void bricks_order(const BrickTree *tree, const float eye[3], int *order);

/* Rank's brick of the volume src names, with its ghost voxels: from MPI-IO
 * (a subarray view, MPI_File_read_at_all) for raw and uncompressed NIfTI
 * files; a gzip-compressed NIfTI is inflated in order by every rank, each
 * keeping only its rows; the procedural volume is made per brick on ctx.
 * The range (lo, hi) and the choice of type are the whole volume's.  A
 * collective call: every rank must make it.  0, or -1 with the message. */
int bricks_read(MPI_Comm comm, dpp_context *ctx, const char *renderers_dir, const VolumeSource *src,
                const BrickTree *tree, int rank, Volume *out, char *err, size_t err_size);

/* Sort-last compositing by direct send (radix-k with one round of k =
 * nranks): rank r gets band r of image rows from every rank, composites the
 * bands front to back with the over operator, adds the background, and rank
 * 0 gathers the bands into image ([h][w][3] floats, rank 0 only).  partial
 * is this rank's [h][w][4] (premultiplied radiance, transmittance).  0, or
 * -1 with the MPI error. */
int bricks_composite(MPI_Comm comm, const float *partial, int w, int h, const int *order, const float background[3],
                     float *image, char *err, size_t err_size);

/* The same by binary swap along the tree, for a power of two of ranks:
 * log2(ranks) rounds, in each of which the two halves of a node's ranks
 * pair up and swap halves of the pixels they hold, each compositing its
 * half in the node's visibility order (the eye's side first); each rank
 * ends with 1/ranks of the image, and rank 0 gathers them.  partial is
 * overwritten.  0, or -1 with the reason. */
int bricks_composite_swap(MPI_Comm comm, const BrickTree *tree, float *partial, int w, int h, const float eye[3],
                          const float background[3], float *image, char *err, size_t err_size);

/* After a step that may fail on some ranks: every rank learns whether any
 * did (each failed rank has printed its own error), and rank 0 says which
 * failed.  Returns 1 on every rank if any failed, else 0. */
int bricks_agree(MPI_Comm comm, int failed, const char *tool, const char *step);

#endif
