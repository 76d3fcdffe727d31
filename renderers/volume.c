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

#include <unistd.h>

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

#define NIFTI_HEADER 348
#define MAX_OFFSET ((size_t)1 << 24) /* 16 MiB of header extensions: more is not a volume */

/* A regular file (dpp_open_regular: a directory, a device or a FIFO is
 * refused before anything is read), read through zlib, gzip-compressed or
 * not. */
gzFile volume_open(const char *path, int64_t *file_size, char *err, size_t err_size)
{
    FILE *file = dpp_open_regular(path, 0, file_size, err, err_size);
    if (!file)
        return NULL;
    int fd = dup(fileno(file)); /* zlib's own, closed by gzclose */
    fclose(file);
    gzFile f = fd >= 0 ? gzdopen(fd, "rb") : NULL;
    if (!f) {
        if (fd >= 0)
            close(fd);
        fail(err, err_size, path, "cannot open: %s", fd < 0 ? strerror(errno) : "out of memory");
    }
    return f;
}

/* zlib's message without the "<fd:N>: " that gzdopen's streams put first */
static const char *zlib_message(gzFile f)
{
    int code;
    const char *msg = gzerror(f, &code);
    const char *colon = strncmp(msg, "<fd:", 4) == 0 ? strstr(msg, ">: ") : NULL;
    return colon ? colon + 3 : msg;
}

/* Reads exactly size bytes (fewer only at the end of the data: *got says
 * how many); -1 with zlib's message for damaged compressed data. */
int volume_read_bytes(gzFile f, unsigned char *buf, size_t size, size_t *got, const char *path, char *err,
                        size_t err_size)
{
    *got = 0;
    while (*got < size) {
        size_t want = size - *got > (1u << 30) ? (1u << 30) : size - *got;
        int n = gzread(f, buf + *got, (unsigned)want);
        if (n < 0) {
            /* the message belongs to f: copied before f is closed */
            fail(err, err_size, path, "damaged compressed data: %s", zlib_message(f));
            return -1;
        }
        if (n == 0) {
            int code = Z_OK;
            gzerror(f, &code);
            if (code != Z_OK) /* a stream cut short (no trailer) ends so */
                return fail(err, err_size, path, "damaged compressed data: %s", zlib_message(f));
            break;
        }
        *got += (size_t)n;
    }
    return 0;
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

int volume_scan(const char *path, Volume *v, char *err, size_t err_size)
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
                        (long long)(i % nx + v->origin[2]), (long long)(i / nx % ny + v->origin[1]),
                        (long long)(i / (nx * ny) + v->origin[0]),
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

void volume_shape(Volume *v, const VolumeHeader *h, dpp_dtype t, int64_t nx, int64_t ny, int64_t nz)
{
    dpp_npy *a = &v->data;
    memset(a, 0, sizeof *a);
    a->dtype = t;
    a->ndim = 3;
    a->shape[0] = nz;
    a->shape[1] = ny;
    a->shape[2] = nx;
    a->count = nx * ny * nz;
    for (int i = 0; i < 3; i++) {
        v->full[i] = h ? h->dims[2 - i] : a->shape[i];
        v->origin[i] = 0;
        v->spacing[i] = h ? h->spacing[i] : 1;
    }
    v->slope = h ? h->slope : 1;
    v->inter = h ? h->inter : 0;
}

/* The header in buf (NIFTI_HEADER bytes) of a file of file_size bytes
 * (its voxels there too unless compressed); 0, or -1 with the message. */
static int parse_header(const char *path, const unsigned char *buf, int64_t file_size, bool compressed,
                        VolumeHeader *h, char *err, size_t err_size)
{
    memset(h, 0, sizeof *h);
    h->compressed = compressed;
    bool swap = false;
    if (get32(buf, false) != 348) {
        swap = true;
        if (get32(buf, true) != 348)
            return fail(err, err_size, path, "not a NIfTI-1 file (the header size field is not 348)");
    }
    h->swap = swap;
    if (memcmp(buf + 344, "n+1", 4) != 0) {
        if (memcmp(buf + 344, "ni1", 4) == 0)
            return fail(err, err_size, path, "a NIfTI header with separate image data (.hdr/.img) is not supported; "
                                             "convert it to a single .nii");
        return fail(err, err_size, path, "not a NIfTI-1 file (no 'n+1' magic)");
    }
    int ndim = (int16_t)get16(buf + 40, swap);
    int64_t dim[8];
    for (int i = 0; i < 8; i++)
        dim[i] = (int16_t)get16(buf + 40 + 2 * i, swap);
    if (ndim < 3 || ndim > 7)
        return fail(err, err_size, path, "has %d dimensions; a volume has 3", ndim);
    for (int i = 4; i <= ndim; i++)
        if (dim[i] != 1)
            return fail(err, err_size, path, "has %d dimensions (dimension %d is %lld); only 3-D volumes render", ndim,
                        i, (long long)dim[i]);
    for (int i = 1; i <= 3; i++)
        if (dim[i] <= 0)
            return fail(err, err_size, path, "dimension %d has extent %lld", i, (long long)dim[i]);
    h->type = (int16_t)get16(buf + 70, swap);
    switch (h->type) {
    case 2: case 256: h->bytes = 1; break;
    case 4: case 512: h->bytes = 2; break;
    case 8: case 16: case 768: h->bytes = 4; break;
    case 64: h->bytes = 8; break;
    default:
        return fail(err, err_size, path, "NIfTI datatype %d is not supported (u8, i8, i16, u16, i32, u32, f32, f64 are)",
                    h->type);
    }
    for (int i = 1; i <= 3; i++) {
        double d = getf(buf + 76 + 4 * i, swap);
        if (!isfinite(d))
            return fail(err, err_size, path, "the voxel spacing pixdim[%d] is %g, not a finite number", i, d);
        h->spacing[i - 1] = fabs(d) > 0 ? fabs(d) : 1.0; /* 0: not given */
    }
    double offset = getf(buf + 108, swap);
    if (!(offset >= NIFTI_HEADER && offset <= (double)MAX_OFFSET) || offset != floor(offset))
        return fail(err, err_size, path, "the voxel data's offset %g is not a byte position from 348 to %zu", offset,
                    (size_t)MAX_OFFSET);
    h->offset = (int64_t)offset;
    h->slope = getf(buf + 112, swap);
    h->inter = getf(buf + 116, swap);
    if (!isfinite(h->slope) || h->slope == 0) {
        h->slope = 1; /* the standard: a zero slope means no scaling */
        h->inter = 0;
    }
    if (!isfinite(h->inter))
        h->inter = 0;
    int64_t nx = dim[1], ny = dim[2], nz = dim[3]; /* each below 2^15: no overflow */
    h->dims[0] = nx, h->dims[1] = ny, h->dims[2] = nz;
    size_t need = (size_t)(nx * ny * nz) * h->bytes, at = (size_t)offset;
    if (need > MAX_BYTES)
        return fail(err, err_size, path, "%lld x %lld x %lld voxels of %zu bytes are %zu bytes, more than the %zu a "
                                         "volume may have", (long long)nx, (long long)ny, (long long)nz, h->bytes,
                    need, (size_t)MAX_BYTES);
    /* an uncompressed file must hold them; a compressed one is inflated
     * only as far as they go */
    if (!compressed && (uint64_t)file_size < at + need)
        return fail(err, err_size, path, "truncated: %lld x %lld x %lld voxels of %zu bytes need %zu bytes after offset "
                                         "%zu, the file has %lld", (long long)nx, (long long)ny, (long long)nz,
                    h->bytes, need, at, (long long)(file_size > (int64_t)at ? file_size - (int64_t)at : 0));
    return 0;
}

int volume_header_nifti(const char *path, VolumeHeader *h, char *err, size_t err_size)
{
    int64_t file_size = 0;
    gzFile f = volume_open(path, &file_size, err, err_size);
    if (!f)
        return -1;
    unsigned char header[NIFTI_HEADER];
    size_t size = 0;
    int status = volume_read_bytes(f, header, sizeof header, &size, path, err, err_size);
    if (!status && size < NIFTI_HEADER)
        status = fail(err, err_size, path, "not a NIfTI-1 file: %zu bytes, shorter than its 348-byte header", size);
    if (!status)
        status = parse_header(path, header, file_size, gzdirect(f) == 0, h, err, err_size);
    gzclose(f);
    return status;
}

int volume_header_raw(const char *path, const int dims[3], const char *type, bool big_endian, VolumeHeader *h,
                      char *err, size_t err_size)
{
    memset(h, 0, sizeof *h);
    static const struct {
        const char *name;
        int code;
        size_t bytes;
    } types[] = {{"u8", 2, 1}, {"u16", 512, 2}, {"f16", VOLUME_F16, 2}, {"f32", 16, 4}};
    for (size_t i = 0; i < sizeof types / sizeof types[0]; i++)
        if (!strcmp(type, types[i].name))
            h->type = types[i].code, h->bytes = types[i].bytes;
    if (!h->type)
        return fail(err, err_size, path, "unknown voxel type '%s' (u8, u16, f16 or f32)", type);
    for (int i = 0; i < 3; i++)
        if (dims[i] <= 0)
            return fail(err, err_size, path, "--dims needs three positive extents");
    size_t need = (size_t)dims[0] * (size_t)dims[1] * (size_t)dims[2] * h->bytes;
    int64_t have = 0;
    FILE *f = dpp_open_regular(path, 0, &have, err, err_size);
    if (!f)
        return -1;
    fclose(f);
    if ((uint64_t)have != need)
        return fail(err, err_size, path, "%lld bytes, but %d x %d x %d voxels of %s need %zu", (long long)have,
                    dims[0], dims[1], dims[2], type, need);
    for (int i = 0; i < 3; i++)
        h->dims[i] = dims[i], h->spacing[i] = 1;
    h->slope = 1;
    h->swap = big_endian && h->bytes > 1;
    return 0;
}

bool volume_has_negative(const VolumeHeader *h, const unsigned char *src, int64_t count)
{
    if (h->type == 4)
        for (int64_t i = 0; i < count; i++)
            if ((int16_t)get16(src + 2 * (size_t)i, h->swap) < 0)
                return true;
    return false;
}

dpp_dtype volume_dtype(const VolumeHeader *h, bool negative)
{
    switch (h->type) {
    case 2: return DPP_U8;
    case 512: return DPP_U16;
    case 4: return negative ? DPP_F32 : DPP_U16;
    case VOLUME_F16: return DPP_F16;
    default: return DPP_F32;
    }
}

int volume_convert(const VolumeHeader *h, dpp_dtype dt, unsigned char *src, int64_t count, dpp_npy *out, char *err,
                   size_t err_size)
{
    if (h->swap && h->bytes > 1)
        swap_bytes(src, (size_t)count, h->bytes);
    out->data = malloc((size_t)count * dpp_dtype_size(dt) + 1);
    if (!out->data) {
        snprintf(err, err_size, "out of memory for %lld voxels", (long long)count);
        return -1;
    }
    if (dpp_dtype_size(dt) == h->bytes && (dt != DPP_F32 || h->type == 16)) {
        memcpy(out->data, src, (size_t)count * h->bytes);
        return 0;
    }
    float *values = out->data;
    for (int64_t i = 0; i < count; i++) {
        const unsigned char *p = src + (size_t)i * h->bytes;
        double x;
        switch (h->type) {
        case 256: x = (int8_t)p[0]; break;
        case 4: { int16_t v; memcpy(&v, p, 2); x = v; break; }
        case 8: { int32_t v; memcpy(&v, p, 4); x = v; break; }
        case 768: { uint32_t v; memcpy(&v, p, 4); x = v; break; }
        case 16: { float v; memcpy(&v, p, 4); x = v; break; }
        default: { double v; memcpy(&v, p, 8); x = v; break; }
        }
        values[i] = (float)x;
    }
    return 0;
}

int volume_read_nifti(const char *path, Volume *out, char *err, size_t err_size)
{
    memset(out, 0, sizeof *out);
    int64_t file_size = 0;
    gzFile f = volume_open(path, &file_size, err, err_size);
    if (!f)
        return -1;
    /* the header first; then exactly the voxels it states, never more */
    unsigned char header[NIFTI_HEADER];
    unsigned char *data = NULL;
    size_t size = 0;
    int status = -1;
    VolumeHeader h;
    bool compressed = gzdirect(f) == 0;
    if (volume_read_bytes(f, header, sizeof header, &size, path, err, err_size))
        goto done;
    if (size < NIFTI_HEADER) {
        fail(err, err_size, path, "not a NIfTI-1 file: %zu bytes, shorter than its 348-byte header", size);
        goto done;
    }
    if (parse_header(path, header, file_size, compressed, &h, err, err_size))
        goto done;
    int64_t nx = h.dims[0], ny = h.dims[1], nz = h.dims[2], count = nx * ny * nz;
    size_t need = (size_t)count * h.bytes, at = (size_t)h.offset;
    data = malloc(at - NIFTI_HEADER + need + 1);
    if (!data) {
        fail(err, err_size, path, "out of memory for %zu bytes of voxels", need);
        goto done;
    }
    /* one byte more than the voxels, so that zlib looks past them: a
     * stream cut short is found where the data ends */
    size_t got = 0;
    if (volume_read_bytes(f, data, at - NIFTI_HEADER + need + 1, &got, path, err, err_size))
        goto done;
    if (got < at - NIFTI_HEADER + need) {
        fail(err, err_size, path, "truncated: %lld x %lld x %lld voxels of %zu bytes need %zu bytes after offset %zu, "
                                  "the file has %zu", (long long)nx, (long long)ny, (long long)nz, h.bytes, need, at,
             got > at - NIFTI_HEADER ? got - (at - NIFTI_HEADER) : 0);
        goto done;
    }
    /* a compressed stream must also end well (its length and checksum),
     * looked for in at most 64 KiB after the voxels */
    unsigned char extra[4096];
    for (size_t more = got > at - NIFTI_HEADER + need, seen = 0; compressed && more > 0 && seen < ((size_t)1 << 16);
         seen += more)
        if (volume_read_bytes(f, extra, sizeof extra, &more, path, err, err_size))
            goto done;
    unsigned char *src = data + (at - NIFTI_HEADER);
    dpp_dtype dt = volume_dtype(&h, volume_has_negative(&h, src, count));
    volume_shape(out, &h, dt, nx, ny, nz);
    char why[256];
    if (volume_convert(&h, dt, src, count, &out->data, why, sizeof why)) {
        fail(err, err_size, path, "%s", why);
        goto done;
    }
    status = volume_scan(path, out, err, err_size);
done:
    gzclose(f);
    free(data);
    if (status)
        volume_free(out);
    return status;
}

int volume_read_raw(const char *path, const int dims[3], const char *type, bool big_endian, Volume *out, char *err,
                    size_t err_size)
{
    memset(out, 0, sizeof *out);
    VolumeHeader h;
    if (volume_header_raw(path, dims, type, big_endian, &h, err, err_size))
        return -1;
    int64_t count = h.dims[0] * h.dims[1] * h.dims[2];
    size_t need = (size_t)count * h.bytes;
    FILE *f = dpp_open_regular(path, 0, NULL, err, err_size);
    if (!f)
        return -1;
    unsigned char *data = malloc(need + 1);
    if (!data || fread(data, 1, need, f) != need) {
        fclose(f);
        free(data);
        return fail(err, err_size, path, "cannot read %zu bytes", need);
    }
    fclose(f);
    dpp_dtype dt = volume_dtype(&h, false);
    volume_shape(out, &h, dt, h.dims[0], h.dims[1], h.dims[2]);
    char why[256];
    int status = volume_convert(&h, dt, data, count, &out->data, why, sizeof why) ? fail(err, err_size, path, "%s", why)
                 : volume_scan(path, out, err, err_size);
    free(data);
    if (status)
        volume_free(out);
    return status;
}

void volume_free(Volume *v)
{
    free(v->data.data);
    memset(v, 0, sizeof *v);
}
