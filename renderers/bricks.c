/* bricks.c: bricks of a volume over MPI ranks: the k-d split, reading a
 * brick, the visibility order and sort-last compositing (bricks.h). */
#include "bricks.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* the ranks' boxes and nodes, built depth first from node */
static int split(BrickTree *t, int node, int *next, const BrickBox *box, int first, int count, char *err,
                 size_t err_size)
{
    BrickNode *n = &t->nodes[node];
    if (count == 1) {
        *n = (BrickNode){.axis = -1, .rank = first};
        t->boxes[first] = *box;
        return 0;
    }
    /* a brick of at least one voxel a rank */
    int64_t voxels = (box->hi[0] - box->lo[0]) * (box->hi[1] - box->lo[1]) * (box->hi[2] - box->lo[2]);
    if (voxels < count) {
        snprintf(err, err_size, "%d ranks for a brick of %lld voxels: each rank needs a voxel at least; use fewer "
                 "ranks", count, (long long)voxels);
        return -1;
    }
    /* the longest axis, x first among equals (the fastest in memory) */
    int axis = 2;
    for (int a = 1; a >= 0; a--)
        if (box->hi[a] - box->lo[a] > box->hi[axis] - box->lo[axis])
            axis = a;
    int64_t extent = box->hi[axis] - box->lo[axis];
    /* the sides' voxels in proportion to their ranks, each side a plane at
     * least, and each with a voxel for each of its ranks */
    int low = count / 2;
    int64_t across = voxels / extent; /* voxels a plane */
    int64_t plane = box->lo[axis] + (extent * low + count / 2) / count;
    int64_t least = box->lo[axis] + (low + across - 1) / across, most = box->hi[axis] - (count - low + across - 1) / across;
    plane = plane < least ? least : plane > most ? most : plane;
    BrickBox a = *box, b = *box;
    a.hi[axis] = plane;
    b.lo[axis] = plane;
    n->axis = axis;
    n->plane = plane;
    n->low = (*next)++;
    n->high = (*next)++;
    return split(t, n->low, next, &a, first, low, err, err_size) ||
           split(t, t->nodes[node].high, next, &b, first + low, count - low, err, err_size) ? -1 : 0;
}

int bricks_dims(const VolumeSource *src, int64_t full[3], char *err, size_t err_size)
{
    if (src->procedural) {
        full[0] = full[1] = full[2] = src->procedural;
        return 0;
    }
    VolumeHeader h;
    if (src->nifti ? volume_header_nifti(src->nifti, &h, err, err_size)
                   : volume_header_raw(src->raw, src->dims, src->type, src->big_endian, &h, err, err_size))
        return -1;
    for (int a = 0; a < 3; a++)
        full[a] = h.dims[2 - a];
    return 0;
}

int bricks_split(const int64_t full[3], int nranks, BrickTree *tree, char *err, size_t err_size)
{
    memset(tree, 0, sizeof *tree);
    tree->nranks = nranks;
    memcpy(tree->full, full, sizeof tree->full);
    tree->nodes = calloc((size_t)(2 * nranks), sizeof *tree->nodes);
    tree->boxes = calloc((size_t)nranks, sizeof *tree->boxes);
    if (!tree->nodes || !tree->boxes) {
        bricks_free(tree);
        snprintf(err, err_size, "out of memory for the bricks of %d ranks", nranks);
        return -1;
    }
    BrickBox whole = {{0, 0, 0}, {full[0], full[1], full[2]}};
    int next = 1;
    if (split(tree, 0, &next, &whole, 0, nranks, err, err_size)) {
        bricks_free(tree);
        return -1;
    }
    return 0;
}

void bricks_free(BrickTree *tree)
{
    free(tree->nodes);
    free(tree->boxes);
    memset(tree, 0, sizeof *tree);
}

static void order_from(const BrickTree *t, int node, const float eye[3], int *order, int *n)
{
    const BrickNode *d = &t->nodes[node];
    if (d->axis < 0) {
        order[(*n)++] = d->rank;
        return;
    }
    /* eye is x, y, z; the tree's axes are z, y, x.  A sample on the plane
     * is the high side's, so an eye on it is too. */
    bool eye_high = eye[2 - d->axis] >= (float)d->plane;
    order_from(t, eye_high ? d->high : d->low, eye, order, n);
    order_from(t, eye_high ? d->low : d->high, eye, order, n);
}

void bricks_order(const BrickTree *tree, const float eye[3], int *order)
{
    int n = 0;
    order_from(tree, 0, eye, order, &n);
}

static int mpi_fail(int code, const char *what, char *err, size_t err_size)
{
    char text[MPI_MAX_ERROR_STRING];
    int len = 0;
    MPI_Error_string(code, text, &len);
    snprintf(err, err_size, "%s: %.*s", what, len, text);
    return -1;
}

/* The brick's stored voxels, data[z][y][x] from start over count (z, y, x),
 * by MPI-IO from an uncompressed file. */
static int read_mpi_io(MPI_Comm comm, const char *path, const VolumeHeader *h, const int64_t *start,
                       const int64_t *count, unsigned char *data, char *err, size_t err_size)
{
    MPI_File f;
    int code = MPI_File_open(comm, path, MPI_MODE_RDONLY, MPI_INFO_NULL, &f);
    if (code != MPI_SUCCESS)
        return mpi_fail(code, path, err, err_size);
    MPI_Datatype voxel, brick, plane;
    int sizes[3] = {(int)h->dims[2], (int)h->dims[1], (int)h->dims[0]};
    int sub[3] = {(int)count[0], (int)count[1], (int)count[2]};
    int at[3] = {(int)start[0], (int)start[1], (int)start[2]};
    MPI_Type_contiguous((int)h->bytes, MPI_BYTE, &voxel);
    MPI_Type_commit(&voxel);
    MPI_Type_create_subarray(3, sizes, sub, at, MPI_ORDER_C, voxel, &brick);
    MPI_Type_commit(&brick);
    /* the brick read a z plane of it at a time (a count that fits an int) */
    MPI_Type_contiguous(sub[1] * sub[2], voxel, &plane);
    MPI_Type_commit(&plane);
    code = MPI_File_set_view(f, (MPI_Offset)h->offset, voxel, brick, "native", MPI_INFO_NULL);
    MPI_Status st;
    if (code == MPI_SUCCESS)
        code = MPI_File_read_at_all(f, 0, data, sub[0], plane, &st);
    int got = 0;
    if (code == MPI_SUCCESS)
        MPI_Get_count(&st, plane, &got);
    MPI_Type_free(&plane);
    MPI_Type_free(&brick);
    MPI_Type_free(&voxel);
    MPI_File_close(&f);
    if (code != MPI_SUCCESS)
        return mpi_fail(code, path, err, err_size);
    if (got != sub[0]) {
        snprintf(err, err_size, "%s: read %d of the brick's %d z planes (the file changed?)", path, got, sub[0]);
        return -1;
    }
    return 0;
}

/* The same from a gzip-compressed file, inflated in order up to the
 * brick's last row, keeping the brick's part of each row. */
static int read_inflated(const char *path, const VolumeHeader *h, const int64_t *start, const int64_t *count,
                         unsigned char *data, char *err, size_t err_size)
{
    gzFile f = volume_open(path, NULL, err, err_size);
    if (!f)
        return -1;
    size_t row = (size_t)h->dims[0] * h->bytes, got = 0;
    unsigned char *buf = malloc(row > 4096 ? row : 4096);
    int status = buf ? 0 : (snprintf(err, err_size, "out of memory for a row of voxels"), -1);
    /* the header and its extensions */
    for (int64_t skip = h->offset; !status && skip > 0; skip -= (int64_t)got) {
        size_t want = skip > 4096 ? 4096 : (size_t)skip;
        status = volume_read_bytes(f, buf, want, &got, path, err, err_size);
        if (!status && got < want)
            status = (snprintf(err, err_size, "%s: truncated in its header", path), -1);
    }
    int64_t rows_before = start[0] * h->dims[1] + start[1];
    int64_t last = (start[0] + count[0] - 1) * h->dims[1] + start[1] + count[1] - 1;
    for (int64_t r = 0; !status && r <= last; r++) {
        status = volume_read_bytes(f, buf, row, &got, path, err, err_size);
        if (!status && got < row)
            status = (snprintf(err, err_size, "%s: truncated: the voxels end in row %lld (y %lld, z %lld)", path,
                               (long long)r, (long long)(r % h->dims[1]), (long long)(r / h->dims[1])),
                      -1);
        int64_t z = r / h->dims[1], y = r % h->dims[1];
        if (status || r < rows_before || z < start[0] || y < start[1] || y >= start[1] + count[1])
            continue;
        size_t to = ((size_t)(z - start[0]) * (size_t)count[1] + (size_t)(y - start[1])) * (size_t)count[2] * h->bytes;
        memcpy(data + to, buf + (size_t)start[2] * h->bytes, (size_t)count[2] * h->bytes);
    }
    free(buf);
    gzclose(f);
    return status;
}

int bricks_read(MPI_Comm comm, dpp_context *ctx, const char *renderers_dir, const VolumeSource *src,
                const BrickTree *tree, int rank, Volume *out, char *err, size_t err_size)
{
    memset(out, 0, sizeof *out);
    const BrickBox *b = &tree->boxes[rank];
    int64_t start[3], count[3];
    for (int a = 0; a < 3; a++) {
        start[a] = b->lo[a];
        count[a] = (b->hi[a] < tree->full[a] ? b->hi[a] + 1 : b->hi[a]) - b->lo[a]; /* the ghost layer */
    }
    if (src->procedural)
        return volume_procedural_brick(ctx, renderers_dir, src->procedural, start, count, out, err, err_size);
    VolumeHeader h;
    const char *path = src->nifti ? src->nifti : src->raw;
    int status = src->nifti ? volume_header_nifti(path, &h, err, err_size)
                            : volume_header_raw(path, src->dims, src->type, src->big_endian, &h, err, err_size);
    int64_t voxels = count[0] * count[1] * count[2];
    unsigned char *stored = status ? NULL : malloc((size_t)voxels * h.bytes + 1);
    if (!status && !stored)
        status = (snprintf(err, err_size, "out of memory for a brick of %lld voxels", (long long)voxels), -1);
    /* the MPI-IO read is collective: every rank takes part or none (the
     * header is the same file's on every rank) */
    int ok = !status, all_ok = 0;
    MPI_Allreduce(&ok, &all_ok, 1, MPI_INT, MPI_LAND, comm);
    if (!all_ok) {
        free(stored);
        if (!status)
            err[0] = 0; /* another rank's failure, which it reports */
        return -1;
    }
    status = h.compressed ? read_inflated(path, &h, start, count, stored, err, err_size)
                          : read_mpi_io(comm, path, &h, start, count, stored, err, err_size);
    /* an i16 volume is u16 if no voxel of the whole is negative */
    int negative = !status && volume_has_negative(&h, stored, voxels), any_negative = 0;
    MPI_Allreduce(&negative, &any_negative, 1, MPI_INT, MPI_LOR, comm);
    if (!status) {
        dpp_dtype dt = volume_dtype(&h, any_negative);
        volume_shape(out, &h, dt, count[2], count[1], count[0]);
        memcpy(out->origin, start, sizeof out->origin);
        char why[256];
        status = volume_convert(&h, dt, stored, voxels, &out->data, why, sizeof why)
                     ? (snprintf(err, err_size, "%s: %s", path, why), -1)
                     : volume_scan(path, out, err, err_size);
    }
    free(stored);
    /* the whole volume's range */
    double range[2] = {status ? INFINITY : out->lo, status ? INFINITY : -out->hi}, whole[2];
    MPI_Allreduce(range, whole, 2, MPI_DOUBLE, MPI_MIN, comm);
    if (!status) {
        out->lo = whole[0];
        out->hi = -whole[1];
    } else {
        volume_free(out);
    }
    return status;
}

int bricks_composite(MPI_Comm comm, const float *partial, int w, int h, const int *order, const float background[3],
                     float *image, char *err, size_t err_size)
{
    int nranks, rank;
    MPI_Comm_size(comm, &nranks);
    MPI_Comm_rank(comm, &rank);
    int *counts = calloc((size_t)nranks * 4, sizeof(int));
    if (!counts) {
        snprintf(err, err_size, "out of memory");
        return -1;
    }
    int *displs = counts + nranks, *rcounts = counts + 2 * nranks, *rdispls = counts + 3 * nranks;
    /* band r: rows [h r / n, h (r + 1) / n) */
#define BAND(r) ((int)((int64_t)h * (r) / nranks))
    int mine = BAND(rank + 1) - BAND(rank);
    for (int r = 0; r < nranks; r++) {
        counts[r] = (BAND(r + 1) - BAND(r)) * w * 4;
        displs[r] = BAND(r) * w * 4;
        rcounts[r] = mine * w * 4;
        rdispls[r] = r * mine * w * 4;
    }
    float *bands = malloc(sizeof(float) * ((size_t)nranks * (size_t)mine * (size_t)w * 4 + 1));
    float *lit = malloc(sizeof(float) * ((size_t)mine * (size_t)w * 3 + 1));
    int code = bands && lit ? MPI_Alltoallv(partial, counts, displs, MPI_FLOAT, bands, rcounts, rdispls, MPI_FLOAT,
                                            comm)
                            : MPI_ERR_NO_MEM;
    if (code == MPI_SUCCESS) {
        /* front to back: (L, T) over (L', T') = (L + T L', T T') */
        size_t pixels = (size_t)mine * (size_t)w;
        for (size_t p = 0; p < pixels; p++) {
            float l[3] = {0, 0, 0}, t = 1;
            for (int k = 0; k < nranks; k++) {
                const float *q = bands + ((size_t)order[k] * pixels + p) * 4;
                for (int c = 0; c < 3; c++)
                    l[c] += t * q[c];
                t *= q[3];
            }
            for (int c = 0; c < 3; c++)
                lit[3 * p + c] = l[c] + background[c] * t;
        }
        for (int r = 0; r < nranks; r++) {
            counts[r] = (BAND(r + 1) - BAND(r)) * w * 3;
            displs[r] = BAND(r) * w * 3;
        }
        code = MPI_Gatherv(lit, mine * w * 3, MPI_FLOAT, image, counts, displs, MPI_FLOAT, 0, comm);
    }
#undef BAND
    free(bands);
    free(lit);
    free(counts);
    return code == MPI_SUCCESS ? 0 : mpi_fail(code, "compositing", err, err_size);
}

/* the node whose ranks are [first, first + count), below node */
static const BrickNode *group_node(const BrickTree *t, int node, int lo, int count, int first, int want)
{
    if (count == want)
        return &t->nodes[node];
    const BrickNode *d = &t->nodes[node];
    int low = count / 2;
    return first < lo + low ? group_node(t, d->low, lo, low, first, want)
                            : group_node(t, d->high, lo + low, count - low, first, want);
}

/* front over back, per pixel, into front: (L, T) over (L', T') = (L + T L', T T') */
static void over(float *front, const float *back, size_t pixels)
{
    for (size_t p = 0; p < pixels; p++) {
        float *f = front + 4 * p;
        const float *b = back + 4 * p;
        f[0] += f[3] * b[0];
        f[1] += f[3] * b[1];
        f[2] += f[3] * b[2];
        f[3] *= b[3];
    }
}

int bricks_composite_swap(MPI_Comm comm, const BrickTree *tree, float *partial, int w, int h, const float eye[3],
                          const float background[3], float *image, char *err, size_t err_size)
{
    int nranks, rank;
    MPI_Comm_size(comm, &nranks);
    MPI_Comm_rank(comm, &rank);
    if (nranks & (nranks - 1)) {
        snprintf(err, err_size, "binary swap needs a power of two of ranks, not %d", nranks);
        return -1;
    }
    /* this rank's region of pixels [p0, p1), halved each round */
    int64_t p0 = 0, p1 = (int64_t)w * h;
    float *theirs = malloc(sizeof(float) * (size_t)(4 * ((p1 + 1) / 2) + 4));
    int code = theirs ? MPI_SUCCESS : MPI_ERR_NO_MEM;
    for (int g = 2; g <= nranks && code == MPI_SUCCESS; g *= 2) {
        /* the group of g ranks holding this rank, its two halves the
         * node's children; the partner holds the same region */
        int base = rank - rank % g, half = g / 2;
        bool low = rank - base < half;
        int partner = low ? rank + half : rank - half;
        const BrickNode *d = group_node(tree, 0, 0, nranks, base, g);
        bool eye_high = eye[2 - d->axis] >= (float)d->plane;
        int64_t mid = p0 + (p1 - p0) / 2;
        int64_t keep0 = low ? p0 : mid, keep1 = low ? mid : p1, give0 = low ? mid : p0, give1 = low ? p1 : mid;
        code = MPI_Sendrecv(partial + 4 * give0, (int)(4 * (give1 - give0)), MPI_FLOAT, partner, g,
                            theirs, (int)(4 * (keep1 - keep0)), MPI_FLOAT, partner, g, comm, MPI_STATUS_IGNORE);
        if (code != MPI_SUCCESS)
            break;
        float *mine = partial + 4 * keep0;
        size_t n = (size_t)(keep1 - keep0);
        if (low != eye_high) {
            over(mine, theirs, n); /* this rank's side is in front */
        } else {
            over(theirs, mine, n);
            memcpy(mine, theirs, sizeof(float) * 4 * n);
        }
        p0 = keep0, p1 = keep1;
    }
    free(theirs);
    /* the background, and rank 0 gathers the regions */
    size_t n = (size_t)(p1 - p0);
    float *lit = malloc(sizeof(float) * (3 * n + 1));
    int *counts = rank == 0 ? calloc((size_t)nranks * 2, sizeof(int)) : NULL;
    int region[2] = {(int)p0, (int)(p1 - p0)}, *regions = rank == 0 ? malloc(sizeof(int) * 2 * (size_t)nranks) : NULL;
    if (code == MPI_SUCCESS && (!lit || (rank == 0 && (!counts || !regions))))
        code = MPI_ERR_NO_MEM;
    if (code == MPI_SUCCESS) {
        for (size_t q = 0; q < n; q++) {
            const float *f = partial + 4 * ((size_t)p0 + q);
            for (int c = 0; c < 3; c++)
                lit[3 * q + c] = f[c] + background[c] * f[3];
        }
        code = MPI_Gather(region, 2, MPI_INT, regions, 2, MPI_INT, 0, comm);
    }
    if (code == MPI_SUCCESS) {
        for (int r = 0; rank == 0 && r < nranks; r++) {
            counts[r] = 3 * regions[2 * r + 1];
            counts[nranks + r] = 3 * regions[2 * r];
        }
        code = MPI_Gatherv(lit, (int)(3 * n), MPI_FLOAT, image, counts, counts ? counts + nranks : NULL, MPI_FLOAT, 0,
                           comm);
    }
    free(lit);
    free(counts);
    free(regions);
    return code == MPI_SUCCESS ? 0 : mpi_fail(code, "compositing", err, err_size);
}

int bricks_agree(MPI_Comm comm, int failed, const char *tool, const char *step)
{
    int rank, nranks;
    MPI_Comm_rank(comm, &rank);
    MPI_Comm_size(comm, &nranks);
    int mine[2] = {failed ? rank : nranks, failed ? 1 : 0}, first = nranks, count = 0;
    MPI_Allreduce(&mine[0], &first, 1, MPI_INT, MPI_MIN, comm);
    MPI_Allreduce(&mine[1], &count, 1, MPI_INT, MPI_SUM, comm);
    if (count && rank == 0) {
        fflush(stdout);
        fprintf(stderr, "%s: error: %s failed on %d of %d ranks (rank %d first, its error above); every rank stops\n",
                tool, step, count, nranks, first);
    }
    return count > 0;
}
