/* tetmesh.h: tetrahedral meshes with a scalar per point, read from VTK's
 * legacy format and checked. */
#ifndef DPP_TETMESH_H
#define DPP_TETMESH_H

#include <stddef.h>
#include <stdint.h>

typedef struct {
    int64_t npoints, ntets;
    float *points;  /* [npoints][3], x y z */
    float *scalars; /* [npoints] */
    int32_t *tets;  /* [ntets][4], VTK's order: (0, 1, 2) by the right-hand rule points to 3 */
    double lo[3], hi[3];   /* the points' bounding box */
    double smin, smax;     /* the scalars' range */
    double edge;           /* the cube root of the mean tetrahedron's volume times 6: a cell's size */
} TetMesh;

/* A VTK legacy file (ASCII or BINARY; file versions 2 to 5.1: CELLS with
 * per-cell counts, or OFFSETS and CONNECTIVITY) holding an
 * UNSTRUCTURED_GRID of tetrahedra (cell type 10) and POINT_DATA SCALARS
 * (the array called scalars, or the first; one component).  Every cell
 * checked: its type, its indices in range, its orientation (an inverted
 * or degenerate tetrahedron is an error), and every point and scalar
 * finite.  0, or -1 with a message naming the file and the first bad
 * element. */
int tetmesh_read_vtk(const char *path, const char *scalars, TetMesh *out, char *err, size_t err_size);

/* Checks a mesh made elsewhere (the orientation, the indices, finite
 * values) and sets its box, range and cell size; what names it in errors. */
int tetmesh_check(const char *what, TetMesh *m, char *err, size_t err_size);

/* Writes it as a binary VTK legacy file (version 4.2). */
int tetmesh_write_vtk(const char *path, const TetMesh *m, char *err, size_t err_size);

void tetmesh_free(TetMesh *m);

#endif
