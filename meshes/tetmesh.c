/* tetmesh.c: VTK legacy unstructured grids of tetrahedra, read and checked
 * (tetmesh.h).  The file is read whole (at most MAX_FILE bytes) and walked
 * with a cursor: keywords and ASCII numbers as text, BINARY sections as
 * big-endian values of their declared type right after their keyword's
 * line. */
#include "tetmesh.h"

#include "dpp.h"

#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MAX_FILE ((int64_t)1 << 36)
#define MAX_COUNT ((int64_t)INT32_MAX) /* points and cells: indices are i32 in the renderer */

typedef struct {
    const char *path;
    const char *p, *end;
    int line;
    bool binary;
    char *err;
    size_t err_size;
} Cursor;

static int fail(Cursor *c, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static int fail(Cursor *c, const char *fmt, ...)
{
    int n = snprintf(c->err, c->err_size, "%s: line %d: ", c->path, c->line);
    va_list ap;
    va_start(ap, fmt);
    if (n >= 0 && (size_t)n < c->err_size)
        vsnprintf(c->err + n, c->err_size - (size_t)n, fmt, ap);
    va_end(ap);
    return -1;
}

static void skip_space(Cursor *c)
{
    while (c->p < c->end && isspace((unsigned char)*c->p)) {
        if (*c->p == '\n')
            c->line++;
        c->p++;
    }
}

/* the next word (at most size - 1 characters) */
static bool word(Cursor *c, char *out, size_t size)
{
    skip_space(c);
    size_t n = 0;
    while (c->p < c->end && !isspace((unsigned char)*c->p)) {
        /* (a byte that is not printable text reads as '?': words go into messages) */
        if (n + 1 < size)
            out[n++] = isprint((unsigned char)*c->p) ? *c->p : '?';
        c->p++;
    }
    out[n] = 0;
    return n > 0;
}

static bool count(Cursor *c, int64_t *out)
{
    char w[64];
    char *e;
    if (!word(c, w, sizeof w))
        return false;
    errno = 0;
    long long v = strtoll(w, &e, 10);
    *out = v;
    return !*e && !errno && v >= 0;
}

/* to the start of the next line (a binary section starts there) */
static void next_line(Cursor *c)
{
    while (c->p < c->end && *c->p != '\n')
        c->p++;
    if (c->p < c->end) {
        c->p++;
        c->line++;
    }
}

typedef struct {
    const char *name;
    int bytes;
    bool floating, is_signed;
} VtkType;

static const VtkType types[] = {
    {"float", 4, true, true},          {"double", 8, true, true},       {"int", 4, false, true},
    {"unsigned_int", 4, false, false}, {"long", 8, false, true},        {"unsigned_long", 8, false, false},
    {"short", 2, false, true},         {"unsigned_short", 2, false, false}, {"char", 1, false, true},
    {"unsigned_char", 1, false, false}, {"vtktypeint64", 8, false, true}, {"vtktypeint32", 4, false, true},
    {"vtkIdType", 8, false, true},     {"bit", 0, false, false},
};

static const VtkType *type_named(const char *name)
{
    for (size_t i = 0; i < sizeof types / sizeof types[0]; i++)
        if (!strcmp(types[i].name, name) && types[i].bytes)
            return &types[i];
    return NULL;
}

/* the file can hold n more values (each at least a byte, or t's size in a
 * binary file): checked before anything is allocated for them */
static int room(Cursor *c, int64_t n, int bytes, const char *what)
{
    int64_t left = (int64_t)(c->end - c->p), each = c->binary ? bytes : 1;
    if (n < 0 || n > left / each)
        return fail(c, "%s: %lld values cannot fit in the %lld bytes left of the file (truncated, or a wrong count)",
                    what, (long long)n, (long long)left);
    return 0;
}

/* n values of type t as doubles into out (NULL: skipped) */
static int values(Cursor *c, const VtkType *t, int64_t n, double *out, const char *what)
{
    if (c->binary) {
        next_line(c);
        if ((int64_t)(c->end - c->p) / t->bytes < n)
            return fail(c, "%s: truncated: %lld values of %s need %lld bytes, %lld are left", what, (long long)n,
                        t->name, (long long)n * t->bytes, (long long)(c->end - c->p));
        const unsigned char *b = (const unsigned char *)c->p;
        for (int64_t i = 0; out && i < n; i++, b += t->bytes) {
            uint64_t u = 0;
            for (int k = 0; k < t->bytes; k++)
                u = u << 8 | b[k]; /* big-endian */
            double v;
            if (t->floating) {
                if (t->bytes == 4) {
                    uint32_t u32 = (uint32_t)u;
                    float f;
                    memcpy(&f, &u32, 4);
                    v = f;
                } else {
                    memcpy(&v, &u, 8);
                }
            } else if (t->is_signed) {
                int shift = 64 - 8 * t->bytes;
                v = (double)((int64_t)(u << shift) >> shift);
            } else {
                v = (double)u;
            }
            out[i] = v;
        }
        c->p += n * t->bytes;
        return 0;
    }
    for (int64_t i = 0; i < n; i++) {
        char w[128];
        char *e;
        if (!word(c, w, sizeof w))
            return fail(c, "%s: truncated: %lld of %lld values", what, (long long)i, (long long)n);
        double v = strtod(w, &e);
        if (*e)
            return fail(c, "%s: '%s' is not a number", what, w);
        if (out)
            out[i] = v;
    }
    return 0;
}

/* an attribute block (VECTORS, NORMALS, TENSORS) skipped: items of its
 * components each */
static int skip_attribute(Cursor *c, const char *kind, int64_t items)
{
    char name[256], tname[64];
    int comps = !strcmp(kind, "VECTORS") || !strcmp(kind, "NORMALS") ? 3 : !strcmp(kind, "TENSORS") ? 9 : 0;
    if (!comps)
        return fail(c, "unexpected '%s'", kind);
    if (!word(c, name, sizeof name) || !word(c, tname, sizeof tname) || !type_named(tname))
        return fail(c, "%s: expected a name and a type", kind);
    return values(c, type_named(tname), comps * items, NULL, kind);
}

/* n values of type t as the mesh's scalars */
static int take_scalars(Cursor *c, const VtkType *t, int64_t n, const char *name, TetMesh *out)
{
    if (room(c, n, t->bytes, name))
        return -1;
    free(out->scalars);
    double *v = malloc(sizeof(double) * (size_t)(n + 1));
    out->scalars = malloc(sizeof(float) * (size_t)(n + 1));
    if (!v || !out->scalars) {
        free(v);
        return fail(c, "out of memory for %lld scalars", (long long)n);
    }
    int status = values(c, t, n, v, name);
    for (int64_t i = 0; i < n && !status; i++)
        out->scalars[i] = (float)v[i];
    free(v);
    return status;
}

void tetmesh_free(TetMesh *m)
{
    free(m->points);
    free(m->scalars);
    free(m->tets);
    memset(m, 0, sizeof *m);
}

int tetmesh_check(const char *what, TetMesh *m, char *err, size_t err_size)
{
    for (int k = 0; k < 3; k++)
        m->lo[k] = INFINITY, m->hi[k] = -INFINITY;
    m->smin = INFINITY, m->smax = -INFINITY;
    for (int64_t i = 0; i < m->npoints; i++) {
        for (int k = 0; k < 3; k++) {
            double x = m->points[3 * i + k];
            if (!isfinite(x)) {
                snprintf(err, err_size, "%s: point %lld has a non-finite coordinate (%g)", what, (long long)i, x);
                return -1;
            }
            m->lo[k] = fmin(m->lo[k], x);
            m->hi[k] = fmax(m->hi[k], x);
        }
        double s = m->scalars[i];
        if (!isfinite(s)) {
            snprintf(err, err_size, "%s: point %lld's scalar is %s", what, (long long)i, isnan(s) ? "NaN" : "infinite");
            return -1;
        }
        m->smin = fmin(m->smin, s);
        m->smax = fmax(m->smax, s);
    }
    if (m->ntets == 0) {
        snprintf(err, err_size, "%s: no tetrahedra", what);
        return -1;
    }
    double scale = 0, total = 0;
    for (int k = 0; k < 3; k++)
        scale = fmax(scale, m->hi[k] - m->lo[k]);
    for (int64_t t = 0; t < m->ntets; t++) {
        const int32_t *v = m->tets + 4 * t;
        for (int k = 0; k < 4; k++)
            if (v[k] < 0 || v[k] >= m->npoints) {
                snprintf(err, err_size, "%s: cell %lld: point index %d is out of range (%lld points)", what,
                         (long long)t, v[k], (long long)m->npoints);
                return -1;
            }
        double e[3][3];
        for (int j = 0; j < 3; j++)
            for (int k = 0; k < 3; k++)
                e[j][k] = (double)m->points[3 * v[j + 1] + k] - m->points[3 * v[0] + k];
        double det = e[0][0] * (e[1][1] * e[2][2] - e[1][2] * e[2][1]) - e[0][1] * (e[1][0] * e[2][2] - e[1][2] * e[2][0]) +
                     e[0][2] * (e[1][0] * e[2][1] - e[1][1] * e[2][0]);
        /* det = ((p1 - p0) x (p2 - p0)) . (p3 - p0), six times the volume */
        double longest = 0;
        for (int j = 0; j < 3; j++)
            longest = fmax(longest, sqrt(e[j][0] * e[j][0] + e[j][1] * e[j][1] + e[j][2] * e[j][2]));
        if (!(fabs(det) > 1e-9 * longest * longest * longest) || v[0] == v[1] || v[0] == v[2] || v[0] == v[3] ||
            v[1] == v[2] || v[1] == v[3] || v[2] == v[3]) {
            snprintf(err, err_size, "%s: cell %lld (points %d %d %d %d) is degenerate: no volume", what, (long long)t,
                     v[0], v[1], v[2], v[3]);
            return -1;
        }
        if (det < 0) {
            snprintf(err, err_size, "%s: cell %lld (points %d %d %d %d) is inverted: (p1 - p0) x (p2 - p0) points away "
                                    "from p3 (VTK orders a tetrahedron's points so that it points towards it)",
                     what, (long long)t, v[0], v[1], v[2], v[3]);
            return -1;
        }
        total += det / 6;
    }
    (void)scale;
    m->edge = cbrt(6 * total / (double)m->ntets);
    return 0;
}

int tetmesh_read_vtk(const char *path, const char *scalars, TetMesh *out, char *err, size_t err_size)
{
    memset(out, 0, sizeof *out);
    int64_t size = 0;
    FILE *f = dpp_open_regular(path, MAX_FILE, &size, err, err_size);
    if (!f)
        return -1;
    char *text = malloc((size_t)size + 1);
    if (!text || fread(text, 1, (size_t)size, f) != (size_t)size) {
        fclose(f);
        free(text);
        snprintf(err, err_size, "%s: cannot read %lld bytes", path, (long long)size);
        return -1;
    }
    fclose(f);
    text[size] = 0;
    Cursor c = {path, text, text + size, 1, false, err, err_size};
    int status = -1;
    double *buf = NULL;
    int64_t *offsets = NULL, *conn = NULL;
    char w[256];
    /* the header: version line, title line, ASCII|BINARY, DATASET UNSTRUCTURED_GRID */
    double version = 0;
    if (size < 22 || strncmp(text, "# vtk DataFile Version ", 23) || sscanf(text + 23, "%lf", &version) != 1) {
        fail(&c, "not a VTK legacy file (no '# vtk DataFile Version' line)");
        goto done;
    }
    next_line(&c);
    next_line(&c); /* the title */
    if (!word(&c, w, sizeof w) || (strcmp(w, "ASCII") && strcmp(w, "BINARY"))) {
        fail(&c, "expected ASCII or BINARY, not '%s'", w);
        goto done;
    }
    c.binary = !strcmp(w, "BINARY");
    if (!word(&c, w, sizeof w) || strcmp(w, "DATASET") || !word(&c, w, sizeof w)) {
        fail(&c, "expected DATASET UNSTRUCTURED_GRID");
        goto done;
    }
    if (strcmp(w, "UNSTRUCTURED_GRID")) {
        fail(&c, "a %s dataset; only UNSTRUCTURED_GRID (of tetrahedra) is read", w);
        goto done;
    }
    int64_t ncells = -1, nconn = -1, ntypes = -1, npoint_data = -1;
    bool have_points = false, have_scalars = false, in_point_data = false;
    while (word(&c, w, sizeof w)) {
        char tname[64], name[256];
        if (!strcmp(w, "POINTS")) {
            const VtkType *t;
            if (!count(&c, &out->npoints) || !word(&c, tname, sizeof tname) || !(t = type_named(tname)) ||
                out->npoints > MAX_COUNT) {
                fail(&c, "POINTS: expected a count (at most %lld) and a type", (long long)MAX_COUNT);
                goto done;
            }
            if (room(&c, 3 * out->npoints, t->bytes, "POINTS"))
                goto done;
            buf = realloc(buf, sizeof(double) * (size_t)(3 * out->npoints + 1));
            free(out->points); /* a second POINTS replaces the first */
            out->points = malloc(sizeof(float) * (size_t)(3 * out->npoints + 1));
            if (!buf || !out->points) {
                fail(&c, "out of memory for %lld points", (long long)out->npoints);
                goto done;
            }
            if (values(&c, t, 3 * out->npoints, buf, "POINTS"))
                goto done;
            for (int64_t i = 0; i < 3 * out->npoints; i++)
                out->points[i] = (float)buf[i];
            have_points = true;
        } else if (!strcmp(w, "CELLS")) {
            int64_t a, b;
            if (!count(&c, &a) || !count(&c, &b)) {
                fail(&c, "CELLS: expected two counts");
                goto done;
            }
            if (version >= 5) {
                /* OFFSETS (cells + 1) and CONNECTIVITY follow */
                ncells = a - 1, nconn = b;
                const VtkType *t;
                if (ncells < 0 || !word(&c, w, sizeof w) || strcmp(w, "OFFSETS") || !word(&c, tname, sizeof tname) ||
                    !(t = type_named(tname))) {
                    fail(&c, "CELLS: expected OFFSETS and a type after it");
                    goto done;
                }
                if (room(&c, a, t->bytes, "OFFSETS") || room(&c, b, 1, "CONNECTIVITY"))
                    goto done;
                buf = realloc(buf, sizeof(double) * (size_t)(a > b ? a : b) + 8);
                free(offsets);
                offsets = malloc(sizeof(int64_t) * (size_t)(a + 1));
                if (!buf || !offsets || values(&c, t, a, buf, "OFFSETS"))
                    goto done;
                for (int64_t i = 0; i < a; i++) {
                    offsets[i] = (int64_t)buf[i];
                    if (offsets[i] < (i ? offsets[i - 1] : 0) || offsets[i] > b) {
                        fail(&c, "OFFSETS: offset %lld is %lld, not between the one before and %lld", (long long)i,
                             (long long)offsets[i], (long long)b);
                        goto done;
                    }
                }
                if (!word(&c, w, sizeof w) || strcmp(w, "CONNECTIVITY") || !word(&c, tname, sizeof tname) ||
                    !(t = type_named(tname))) {
                    fail(&c, "CELLS: expected CONNECTIVITY and a type after the offsets");
                    goto done;
                }
                free(conn);
                conn = malloc(sizeof(int64_t) * (size_t)(b + 1));
                if (!conn || values(&c, t, b, buf, "CONNECTIVITY"))
                    goto done;
                for (int64_t i = 0; i < b; i++)
                    conn[i] = (int64_t)buf[i];
            } else {
                /* per cell: its point count, then its points (as int) */
                ncells = a, nconn = b;
                if (room(&c, b, 4, "CELLS"))
                    goto done;
                if (a > b) {
                    fail(&c, "CELLS: %lld cells in %lld values", (long long)a, (long long)b);
                    goto done;
                }
                buf = realloc(buf, sizeof(double) * (size_t)(b + 1));
                free(conn);
                free(offsets);
                conn = malloc(sizeof(int64_t) * (size_t)(b + 1));
                offsets = malloc(sizeof(int64_t) * (size_t)(a + 1));
                if (!buf || !conn || !offsets || values(&c, type_named("int"), b, buf, "CELLS"))
                    goto done;
                int64_t at = 0, kept = 0;
                for (int64_t i = 0; i < a; i++) {
                    int64_t k = at < b ? (int64_t)buf[at] : -1;
                    if (k < 0 || at + 1 + k > b) {
                        fail(&c, "CELLS: cell %lld's point count %lld runs past the %lld values", (long long)i,
                             (long long)k, (long long)b);
                        goto done;
                    }
                    offsets[i] = kept;
                    for (int64_t j = 0; j < k; j++)
                        conn[kept++] = (int64_t)buf[at + 1 + j];
                    at += 1 + k;
                }
                offsets[a] = kept;
                nconn = kept;
            }
            if (ncells > MAX_COUNT) {
                fail(&c, "CELLS: %lld cells, more than %lld", (long long)ncells, (long long)MAX_COUNT);
                goto done;
            }
        } else if (!strcmp(w, "CELL_TYPES")) {
            if (!count(&c, &ntypes) || ntypes != ncells) {
                fail(&c, "CELL_TYPES: expected the cells' count (%lld), after CELLS", (long long)ncells);
                goto done;
            }
            if (!offsets) {
                fail(&c, "CELL_TYPES before CELLS");
                goto done;
            }
            if (room(&c, ntypes, 4, "CELL_TYPES"))
                goto done;
            buf = realloc(buf, sizeof(double) * (size_t)(ntypes + 1));
            if (!buf || values(&c, type_named("int"), ntypes, buf, "CELL_TYPES"))
                goto done;
            out->ntets = ncells;
            free(out->tets);
            out->tets = malloc(sizeof(int32_t) * (size_t)(4 * ncells + 1));
            if (!out->tets) {
                fail(&c, "out of memory for %lld cells", (long long)ncells);
                goto done;
            }
            for (int64_t i = 0; i < ncells; i++) {
                int64_t k = offsets[i + 1] - offsets[i];
                if (buf[i] != 10 || k != 4 || offsets[i] < 0 || offsets[i + 1] > nconn) {
                    fail(&c, "cell %lld has VTK type %g with %lld points; only tetrahedra (type 10, 4 points) are "
                             "rendered", (long long)i, buf[i], (long long)k);
                    goto done;
                }
                for (int j = 0; j < 4; j++) {
                    int64_t v = conn[offsets[i] + j];
                    out->tets[4 * i + j] = v < 0 || v > INT32_MAX ? -1 : (int32_t)v;
                }
            }
        } else if (!strcmp(w, "POINT_DATA")) {
            if (!count(&c, &npoint_data) || (have_points && npoint_data != out->npoints)) {
                fail(&c, "POINT_DATA: expected the points' count (%lld)", (long long)out->npoints);
                goto done;
            }
            in_point_data = true;
        } else if (!strcmp(w, "CELL_DATA")) {
            int64_t n;
            if (!count(&c, &n)) {
                fail(&c, "CELL_DATA: expected a count");
                goto done;
            }
            in_point_data = false;
        } else if (!strcmp(w, "SCALARS")) {
            const VtkType *t;
            if (!word(&c, name, sizeof name) || !word(&c, tname, sizeof tname) || !(t = type_named(tname))) {
                fail(&c, "SCALARS: expected a name and a type");
                goto done;
            }
            /* an optional component count, then LOOKUP_TABLE NAME */
            const char *save = c.p;
            int line = c.line;
            int64_t comps = 1;
            if (!count(&c, &comps)) {
                c.p = save, c.line = line, comps = 1;
            }
            if (!word(&c, w, sizeof w) || strcmp(w, "LOOKUP_TABLE") || !word(&c, w, sizeof w)) {
                fail(&c, "SCALARS %s: expected LOOKUP_TABLE after it", name);
                goto done;
            }
            int64_t items = in_point_data ? npoint_data : ncells;
            bool take = in_point_data && !have_scalars && (!scalars || !strcmp(scalars, name));
            if (take && comps != 1) {
                fail(&c, "SCALARS %s has %lld components; one is rendered", name, (long long)comps);
                goto done;
            }
            if (take ? take_scalars(&c, t, items, name, out) : values(&c, t, comps * items, NULL, name))
                goto done;
            have_scalars = have_scalars || take;
        } else if (!strcmp(w, "METADATA")) {
            /* VTK 9's information about arrays: up to an empty line */
            next_line(&c);
            while (c.p < c.end && *c.p != '\n' && *c.p != '\r')
                next_line(&c);
        } else if (!strcmp(w, "FIELD")) {
            /* named arrays: a one-component array of the points is a scalar
             * field (the one called scalars, or the first) */
            int64_t arrays;
            if (!word(&c, name, sizeof name) || !count(&c, &arrays)) {
                fail(&c, "FIELD: expected a name and an array count");
                goto done;
            }
            for (int64_t a = 0; a < arrays; a++) {
                int64_t comps, tuples;
                const VtkType *t;
                if (!word(&c, name, sizeof name) || !count(&c, &comps) || !count(&c, &tuples) ||
                    !word(&c, tname, sizeof tname) || !(t = type_named(tname))) {
                    fail(&c, "FIELD array %lld: expected name, components, tuples and a type", (long long)a);
                    goto done;
                }
                bool take = in_point_data && !have_scalars && comps == 1 && tuples == npoint_data &&
                            (!scalars || !strcmp(scalars, name));
                if (take ? take_scalars(&c, t, tuples, name, out) : values(&c, t, comps * tuples, NULL, name))
                    goto done;
                have_scalars = have_scalars || take;
                /* VTK 9 may follow an array with METADATA, up to an empty line */
                const char *save = c.p;
                int line = c.line;
                if (word(&c, w, sizeof w) && !strcmp(w, "METADATA")) {
                    next_line(&c);
                    while (c.p < c.end && *c.p != '\n' && *c.p != '\r')
                        next_line(&c);
                } else {
                    c.p = save, c.line = line;
                }
            }
        } else if (skip_attribute(&c, w, in_point_data ? npoint_data : ncells)) {
            goto done;
        }
        if (c.binary && c.p < c.end && *c.p == '\n') {
            c.p++;
            c.line++;
        }
    }
    if (!have_points || !out->tets) {
        fail(&c, "no %s", !have_points ? "POINTS" : "CELLS and CELL_TYPES");
        goto done;
    }
    if (!have_scalars) {
        snprintf(err, err_size, "%s: no point scalars%s%s%s", path, scalars ? " named '" : "", scalars ? scalars : "",
                 scalars ? "'" : " (POINT_DATA with SCALARS)");
        goto done;
    }
    {
        char what[4096];
        snprintf(what, sizeof what, "%s", path);
        status = tetmesh_check(what, out, err, err_size);
    }
done:
    free(conn);
    free(offsets);
    free(buf);
    free(text);
    if (status)
        tetmesh_free(out);
    return status;
}

static void put_be(unsigned char *p, const void *v, int bytes)
{
    const unsigned char *b = v;
    for (int k = 0; k < bytes; k++)
        p[k] = b[bytes - 1 - k]; /* this machine is little-endian */
}

typedef struct {
    const TetMesh *m;
} Writing;

static int write_vtk(FILE *f, void *ctx)
{
    const TetMesh *m = ((Writing *)ctx)->m;
    unsigned char b[32];
    fprintf(f, "# vtk DataFile Version 4.2\ndpp tetrahedral mesh\nBINARY\nDATASET UNSTRUCTURED_GRID\n");
    fprintf(f, "POINTS %lld float\n", (long long)m->npoints);
    for (int64_t i = 0; i < 3 * m->npoints; i++) {
        put_be(b, &m->points[i], 4);
        fwrite(b, 1, 4, f);
    }
    fprintf(f, "\nCELLS %lld %lld\n", (long long)m->ntets, (long long)m->ntets * 5);
    for (int64_t t = 0; t < m->ntets; t++) {
        int32_t four = 4;
        put_be(b, &four, 4);
        for (int k = 0; k < 4; k++)
            put_be(b + 4 + 4 * k, &m->tets[4 * t + k], 4);
        fwrite(b, 1, 20, f);
    }
    fprintf(f, "\nCELL_TYPES %lld\n", (long long)m->ntets);
    for (int64_t t = 0; t < m->ntets; t++) {
        int32_t ten = 10;
        put_be(b, &ten, 4);
        fwrite(b, 1, 4, f);
    }
    fprintf(f, "\nPOINT_DATA %lld\nSCALARS scalars float 1\nLOOKUP_TABLE default\n", (long long)m->npoints);
    for (int64_t i = 0; i < m->npoints; i++) {
        put_be(b, &m->scalars[i], 4);
        fwrite(b, 1, 4, f);
    }
    fprintf(f, "\n");
    return ferror(f) ? -1 : 0;
}

int tetmesh_write_vtk(const char *path, const TetMesh *m, char *err, size_t err_size)
{
    Writing w = {m};
    return dpp_write_atomic(path, write_vtk, &w, err, err_size);
}
