/* volume.c: reading NIfTI-1 and raw volumes, with every problem named. */
#include "volume.h"

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <zlib.h>

#define MAX_BYTES ((size_t)1 << 36) /* 64 GiB: larger is not a volume we render */

static int fail(char *err, size_t size, const char *path, const char *fmt, ...) __attribute__((format(printf, 4, 5)));
static int fail(char *err, size_t size, const char *path, const char *fmt, ...)
{
    int n = snprintf(err, size, "%s: ", path);
    va_list ap;
    va_start(ap, fmt);
    if (n >= 0 && (size_t)n < size)
        vsnprintf(err + n, size - (size_t)n, fmt, ap);
    va_end(ap);
    return -1;
}

/* The whole file, through zlib when it is gzip-compressed. */
static unsigned char *slurp(const char *path, size_t *size, char *err, size_t err_size)
{
    gzFile f = gzopen(path, "rb");
    if (!f) {
        fail(err, err_size, path, "cannot open: %s", strerror(errno ? errno : ENOENT));
        return NULL;
    }
    size_t cap = 1 << 20, used = 0;
    unsigned char *buf = malloc(cap);
    for (;;) {
        if (!buf) {
            gzclose(f);
            fail(err, err_size, path, "out of memory reading it");
            return NULL;
        }
        if (used == cap) {
            if (cap >= MAX_BYTES) {
                free(buf);
                gzclose(f);
                fail(err, err_size, path, "larger than %zu bytes", (size_t)MAX_BYTES);
                return NULL;
            }
            unsigned char *grown = realloc(buf, cap * 2);
            if (!grown)
                free(buf);
            buf = grown;
            cap *= 2;
            continue;
        }
        size_t want = cap - used > (1u << 30) ? (1u << 30) : cap - used;
        int got = gzread(f, buf + used, (unsigned)want);
        if (got < 0) {
            int code;
            const char *msg = gzerror(f, &code);
            free(buf);
            gzclose(f);
            fail(err, err_size, path, "damaged compressed data: %s", msg);
            return NULL;
        }
        if (got == 0)
            break;
        used += (size_t)got;
    }
    gzclose(f);
    *size = used;
    return buf;
}

static uint16_t get16(const unsigned char *p, bool swap)
{
    uint16_t v;
    memcpy(&v, p, 2);
    return swap ? (uint16_t)((v >> 8) | (v << 8)) : v;
}

static uint32_t get32(const unsigned char *p, bool swap)
{
    uint32_t v;
    memcpy(&v, p, 4);
    return swap ? __builtin_bswap32(v) : v;
}

static float getf(const unsigned char *p, bool swap)
{
    uint32_t u = get32(p, swap);
    float f;
    memcpy(&f, &u, 4);
    return f;
}

static void swap_bytes(unsigned char *p, size_t count, size_t size)
{
    for (size_t i = 0; i < count; i++, p += size)
        for (size_t a = 0, b = size - 1; a < b; a++, b--) {
            unsigned char t = p[a];
            p[a] = p[b];
            p[b] = t;
        }
}

/* Checks every voxel is finite and finds the range. */
static int scan_range(const char *path, Volume *v, char *err, size_t err_size)
{
    const dpp_npy *a = &v->data;
    double lo = INFINITY, hi = -INFINITY;
    int64_t nx = a->shape[2], ny = a->shape[1];
    for (int64_t i = 0; i < a->count; i++) {
        double x;
        switch (a->dtype) {
        case DPP_U8: x = ((const uint8_t *)a->data)[i]; break;
        case DPP_U16: x = ((const uint16_t *)a->data)[i]; break;
        case DPP_F16: {
            uint16_t h = ((const uint16_t *)a->data)[i];
            unsigned e = (h >> 10) & 31u, m = h & 1023u;
            x = e == 31 ? (m ? NAN : INFINITY) : e == 0 ? ldexp(m, -24) : ldexp(m + 1024, (int)e - 25);
            if (h & 0x8000)
                x = -x;
            break;
        }
        default: x = ((const float *)a->data)[i]; break;
        }
        if (!isfinite(x))
            return fail(err, err_size, path, "voxel (x %lld, y %lld, z %lld) is %s; dpp renders finite volumes only",
                        (long long)(i % nx), (long long)(i / nx % ny), (long long)(i / (nx * ny)),
                        isnan(x) ? "NaN" : "infinite");
        lo = x < lo ? x : lo;
        hi = x > hi ? x : hi;
    }
    if (a->count == 0)
        lo = hi = 0;
    double p = lo * v->slope + v->inter, q = hi * v->slope + v->inter;
    v->lo = p < q ? p : q;
    v->hi = p < q ? q : p;
    return 0;
}

static void set_shape(dpp_npy *a, dpp_dtype t, int64_t nx, int64_t ny, int64_t nz)
{
    memset(a, 0, sizeof *a);
    a->dtype = t;
    a->ndim = 3;
    a->shape[0] = nz;
    a->shape[1] = ny;
    a->shape[2] = nx;
    a->count = nx * ny * nz;
}

int volume_read_nifti(const char *path, Volume *out, char *err, size_t err_size)
{
    memset(out, 0, sizeof *out);
    size_t size = 0;
    unsigned char *buf = slurp(path, &size, err, err_size);
    if (!buf)
        return -1;
    int status = -1;
    if (size < 348) {
        fail(err, err_size, path, "not a NIfTI-1 file: %zu bytes, shorter than its 348-byte header", size);
        goto done;
    }
    bool swap = false;
    if (get32(buf, false) != 348) {
        swap = true;
        if (get32(buf, true) != 348) {
            fail(err, err_size, path, "not a NIfTI-1 file (the header size field is not 348)");
            goto done;
        }
    }
    if (memcmp(buf + 344, "n+1", 4) != 0) {
        if (memcmp(buf + 344, "ni1", 4) == 0)
            fail(err, err_size, path, "a NIfTI header with separate image data (.hdr/.img) is not supported; "
                                      "convert it to a single .nii");
        else
            fail(err, err_size, path, "not a NIfTI-1 file (no 'n+1' magic)");
        goto done;
    }
    int ndim = (int16_t)get16(buf + 40, swap);
    int64_t dim[8];
    for (int i = 0; i < 8; i++)
        dim[i] = (int16_t)get16(buf + 40 + 2 * i, swap);
    if (ndim < 3 || ndim > 7) {
        fail(err, err_size, path, "has %d dimensions; a volume has 3", ndim);
        goto done;
    }
    for (int i = 4; i <= ndim; i++)
        if (dim[i] != 1) {
            fail(err, err_size, path, "has %d dimensions (dimension %d is %lld); only 3-D volumes render", ndim, i,
                 (long long)dim[i]);
            goto done;
        }
    for (int i = 1; i <= 3; i++)
        if (dim[i] <= 0) {
            fail(err, err_size, path, "dimension %d has extent %lld", i, (long long)dim[i]);
            goto done;
        }
    int type = (int16_t)get16(buf + 70, swap);
    size_t bytes;
    switch (type) {
    case 2: case 256: bytes = 1; break;
    case 4: case 512: bytes = 2; break;
    case 8: case 16: case 768: bytes = 4; break;
    case 64: bytes = 8; break;
    default:
        fail(err, err_size, path, "NIfTI datatype %d is not supported (u8, i8, i16, u16, i32, u32, f32, f64 are)", type);
        goto done;
    }
    for (int i = 1; i <= 3; i++)
        out->spacing[i - 1] = fabs(getf(buf + 76 + 4 * i, swap)) > 0 ? fabs(getf(buf + 76 + 4 * i, swap)) : 1.0;
    double offset = getf(buf + 108, swap);
    if (!(offset >= 348 && offset <= (double)size)) {
        fail(err, err_size, path, "the voxel data's offset %g is outside the file (%zu bytes)", offset, size);
        goto done;
    }
    out->slope = getf(buf + 112, swap);
    out->inter = getf(buf + 116, swap);
    if (!isfinite(out->slope) || out->slope == 0) {
        out->slope = 1; /* the standard: a zero slope means no scaling */
        out->inter = 0;
    }
    if (!isfinite(out->inter))
        out->inter = 0;
    int64_t nx = dim[1], ny = dim[2], nz = dim[3], count = nx * ny * nz;
    size_t need = (size_t)count * bytes, at = (size_t)offset;
    if (size - at < need) {
        fail(err, err_size, path, "truncated: %lld x %lld x %lld voxels of %zu bytes need %zu bytes after offset %zu, "
                                  "the file has %zu", (long long)nx, (long long)ny, (long long)nz, bytes, need, at,
             size - at);
        goto done;
    }
    unsigned char *src = buf + at;
    if (swap && bytes > 1)
        swap_bytes(src, (size_t)count, bytes);
    bool negative = false;
    if (type == 4)
        for (int64_t i = 0; i < count && !negative; i++) {
            int16_t v;
            memcpy(&v, src + 2 * (size_t)i, 2);
            negative = v < 0;
        }
    dpp_dtype dt = type == 2 ? DPP_U8 : type == 512 || (type == 4 && !negative) ? DPP_U16 : DPP_F32;
    set_shape(&out->data, dt, nx, ny, nz);
    out->data.data = malloc((size_t)count * dpp_dtype_size(dt) + 1);
    if (!out->data.data) {
        fail(err, err_size, path, "out of memory for %lld voxels", (long long)count);
        goto done;
    }
    if (dt == DPP_U8 || (dt == DPP_U16 && bytes == 2)) {
        memcpy(out->data.data, src, need);
    } else {
        float *f = out->data.data;
        for (int64_t i = 0; i < count; i++) {
            const unsigned char *p = src + (size_t)i * bytes;
            double x;
            switch (type) {
            case 256: x = (int8_t)p[0]; break;
            case 4: { int16_t v; memcpy(&v, p, 2); x = v; break; }
            case 8: { int32_t v; memcpy(&v, p, 4); x = v; break; }
            case 768: { uint32_t v; memcpy(&v, p, 4); x = v; break; }
            case 16: { float v; memcpy(&v, p, 4); x = v; break; }
            default: { double v; memcpy(&v, p, 8); x = v; break; }
            }
            f[i] = (float)x;
        }
    }
    status = scan_range(path, out, err, err_size);
done:
    free(buf);
    if (status)
        volume_free(out);
    return status;
}

int volume_read_raw(const char *path, const int dims[3], const char *type, bool big_endian, Volume *out, char *err,
                    size_t err_size)
{
    memset(out, 0, sizeof *out);
    dpp_dtype dt;
    if (!strcmp(type, "u8"))
        dt = DPP_U8;
    else if (!strcmp(type, "u16"))
        dt = DPP_U16;
    else if (!strcmp(type, "f16"))
        dt = DPP_F16;
    else if (!strcmp(type, "f32"))
        dt = DPP_F32;
    else
        return fail(err, err_size, path, "unknown voxel type '%s' (u8, u16, f16 or f32)", type);
    for (int i = 0; i < 3; i++)
        if (dims[i] <= 0)
            return fail(err, err_size, path, "--dims needs three positive extents");
    size_t es = dpp_dtype_size(dt), need = (size_t)dims[0] * (size_t)dims[1] * (size_t)dims[2] * es;
    FILE *f = fopen(path, "rb");
    if (!f)
        return fail(err, err_size, path, "cannot open: %s", strerror(errno));
    fseek(f, 0, SEEK_END);
    long have = ftell(f);
    fseek(f, 0, SEEK_SET);
    if (have < 0 || (size_t)have != need) {
        fclose(f);
        return fail(err, err_size, path, "%ld bytes, but %d x %d x %d voxels of %s need %zu", have, dims[0], dims[1],
                    dims[2], type, need);
    }
    set_shape(&out->data, dt, dims[0], dims[1], dims[2]);
    out->data.data = malloc(need + 1);
    if (!out->data.data || fread(out->data.data, 1, need, f) != need) {
        fclose(f);
        volume_free(out);
        return fail(err, err_size, path, "cannot read %zu bytes", need);
    }
    fclose(f);
    if (big_endian && es > 1)
        swap_bytes(out->data.data, (size_t)out->data.count, es);
    out->spacing[0] = out->spacing[1] = out->spacing[2] = 1;
    out->slope = 1;
    if (scan_range(path, out, err, err_size)) {
        volume_free(out);
        return -1;
    }
    return 0;
}

void volume_free(Volume *v)
{
    free(v->data.data);
    memset(v, 0, sizeof *v);
}
