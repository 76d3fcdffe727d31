/* npy.c: reading and writing NumPy .npy files.
 *
 * The format: the magic "\x93NUMPY", a version (1.0, 2.0 or 3.0), a
 * header length (2 bytes in 1.0, 4 bytes after), then a Python dict
 * literal such as {'descr': '<f4', 'fortran_order': False, 'shape': (3,)}
 * and the raw data.  The dict is parsed by hand; anything unexpected is an
 * error that names the file and what was found, never a guess.
 */
#include "dpp.h"

#include <ctype.h>
#include <errno.h>
#include <stdbool.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const struct {
    const char *name, *code; /* code: kind and size after the byte order */
    size_t size;
} dtypes[DPP_DTYPE_COUNT] = {
    [DPP_BOOL] = {"bool", "b1", 1}, [DPP_U8] = {"uint8", "u1", 1},
    [DPP_U16] = {"uint16", "u2", 2}, [DPP_F16] = {"float16", "f2", 2},
    [DPP_I32] = {"int32", "i4", 4}, [DPP_I64] = {"int64", "i8", 8},
    [DPP_F32] = {"float32", "f4", 4}, [DPP_F64] = {"float64", "f8", 8},
};

const char *dpp_dtype_name(dpp_dtype d) { return d < DPP_DTYPE_COUNT ? dtypes[d].name : "?"; }
size_t dpp_dtype_size(dpp_dtype d) { return d < DPP_DTYPE_COUNT ? dtypes[d].size : 0; }

static int failf(char *err, size_t n, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
static int failf(char *err, size_t n, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(err, n, fmt, ap);
    va_end(ap);
    return -1;
}

static void skip_spaces(const char **p)
{
    while (**p == ' ' || **p == '\t')
        (*p)++;
}

/* A quoted Python string of at most cap - 1 characters, without escapes. */
static bool quoted(const char **p, char *out, size_t cap)
{
    char quote = **p;
    if (quote != '\'' && quote != '"')
        return false;
    const char *end = strchr(*p + 1, quote);
    if (!end || (size_t)(end - *p - 1) >= cap || memchr(*p + 1, '\\', (size_t)(end - *p - 1)))
        return false;
    memcpy(out, *p + 1, (size_t)(end - *p - 1));
    out[end - *p - 1] = 0;
    *p = end + 1;
    return true;
}

static int parse_descr(const char *path, const char *descr, dpp_npy *out, char *err, size_t n)
{
    char order = descr[0];
    const char *code = descr + 1;
    if (order != '<' && order != '>' && order != '|' && order != '=') {
        order = '|';
        code = descr;
    }
    int found = -1;
    for (int i = 0; i < DPP_DTYPE_COUNT; i++)
        if (strcmp(code, dtypes[i].code) == 0)
            found = i;
    if (found < 0)
        return failf(err, n, "%s: dtype '%s' is not supported (use bool, uint8, uint16, float16, int32, int64, "
                             "float32 or float64)", path, descr);
    if (order == '>' && dtypes[found].size > 1)
        return failf(err, n, "%s: big-endian data ('%s') is not supported; save it little-endian, "
                             "for example with a.astype('<%s')", path, descr, code);
    out->dtype = (dpp_dtype)found;
    return 0;
}

/* The shape tuple at *p: (), (n,) or (n, m, ...), a trailing comma allowed
 * after more than one extent and required after one, as Python has it. */
static int parse_shape(const char *path, const char **p, dpp_npy *out, char *err, size_t n)
{
    const char *s = *p;
    if (*s++ != '(')
        return failf(err, n, "%s: malformed .npy header: 'shape' is not a tuple", path);
    out->ndim = 0;
    out->count = 1;
    bool comma = false;
    for (;;) {
        skip_spaces(&s);
        if (*s == ')')
            break;
        if (!isdigit((unsigned char)*s))
            return failf(err, n, "%s: malformed .npy header: bad 'shape'", path);
        errno = 0;
        char *stop;
        long long v = strtoll(s, &stop, 10);
        if (errno || v < 0 || v > ((int64_t)1 << 40))
            return failf(err, n, "%s: extent %.20s in 'shape' is out of range", path, s);
        if (out->ndim == DPP_NPY_MAX_DIMS)
            return failf(err, n, "%s: more than %d dimensions", path, DPP_NPY_MAX_DIMS);
        out->shape[out->ndim++] = v;
        if (v && out->count > ((int64_t)1 << 40) / v)
            return failf(err, n, "%s: the array's element count is too large", path);
        out->count *= v;
        s = stop;
        skip_spaces(&s);
        comma = *s == ',';
        if (comma)
            s++;
        else if (*s != ')')
            return failf(err, n, "%s: malformed .npy header: bad 'shape'", path);
    }
    if (out->ndim == 1 && !comma)
        return failf(err, n, "%s: malformed .npy header: 'shape' (n) is a number, not a tuple (n,)", path);
    *p = s + 1;
    return 0;
}

/* The header: a dict of exactly 'descr', 'fortran_order' and 'shape', each
 * once, in any order, then spaces and a newline; anything else (another
 * key, a key twice, text after the dict) is refused, since NumPy itself
 * would read some of it differently (a repeated key: the last one). */
static int parse_header(const char *path, const char *header, dpp_npy *out, char *err, size_t n)
{
    static const char *const keys[3] = {"descr", "fortran_order", "shape"};
    bool seen[3] = {false, false, false};
    int fortran = 0;
    const char *p = header;
    skip_spaces(&p);
    if (*p++ != '{')
        return failf(err, n, "%s: malformed .npy header: not a dict", path);
    for (;;) {
        skip_spaces(&p);
        if (*p == '}')
            break;
        char key[32];
        if (!quoted(&p, key, sizeof key))
            return failf(err, n, "%s: malformed .npy header: expected a quoted key at '%.20s'", path, p);
        int k = 0;
        while (k < 3 && strcmp(key, keys[k]))
            k++;
        if (k == 3)
            return failf(err, n, "%s: malformed .npy header: unexpected key '%s' (a .npy header has 'descr', "
                                 "'fortran_order' and 'shape')", path, key);
        if (seen[k])
            return failf(err, n, "%s: malformed .npy header: key '%s' appears twice", path, key);
        seen[k] = true;
        skip_spaces(&p);
        if (*p++ != ':')
            return failf(err, n, "%s: malformed .npy header: expected ':' after '%s'", path, key);
        skip_spaces(&p);
        if (k == 0) {
            char descr[20];
            if (*p == '[')
                return failf(err, n, "%s: structured dtypes are not supported (descr is a list)", path);
            if (!quoted(&p, descr, sizeof descr))
                return failf(err, n, "%s: malformed .npy header: 'descr' is not a short string", path);
            if (parse_descr(path, descr, out, err, n))
                return -1;
        } else if (k == 1) {
            size_t len = !strncmp(p, "True", 4) ? 4 : !strncmp(p, "False", 5) ? 5 : 0;
            if (!len || isalnum((unsigned char)p[len]) || p[len] == '_')
                return failf(err, n, "%s: malformed .npy header: 'fortran_order' is neither True nor False", path);
            fortran = len == 4;
            p += len;
        } else if (parse_shape(path, &p, out, err, n)) {
            return -1;
        }
        skip_spaces(&p);
        if (*p == ',')
            p++;
        else if (*p != '}')
            return failf(err, n, "%s: malformed .npy header: expected ',' or '}' at '%.20s'", path, p);
    }
    p++;
    while (*p == ' ' || *p == '\t' || *p == '\n')
        p++;
    if (*p)
        return failf(err, n, "%s: malformed .npy header: text after the dict: '%.20s'", path, p);
    for (int k = 0; k < 3; k++)
        if (!seen[k])
            return failf(err, n, "%s: malformed .npy header: no '%s'", path, keys[k]);
    int nontrivial = 0;
    for (int i = 0; i < out->ndim; i++)
        nontrivial += out->shape[i] > 1;
    if (fortran && nontrivial > 1)
        return failf(err, n, "%s: Fortran-order (column-major) arrays are not supported; save it with "
                             "np.ascontiguousarray(a)", path);
    return 0;
}

int dpp_npy_read(const char *path, dpp_npy *out, char *err, size_t n)
{
    memset(out, 0, sizeof *out);
    int64_t file_size = 0;
    FILE *file = dpp_open_regular(path, 0, &file_size, err, n);
    if (!file)
        return -1;
    unsigned char pre[12];
    size_t got = fread(pre, 1, 10, file);
    int rc = -1;
    char *header = NULL;
    if (got < 10 || memcmp(pre, "\x93NUMPY", 6) != 0) {
        failf(err, n, "%s: not a NumPy .npy file (bad magic bytes)", path);
        goto out;
    }
    int major = pre[6];
    size_t header_len;
    if (major == 1) {
        header_len = (size_t)pre[8] | (size_t)pre[9] << 8;
    } else if (major == 2 || major == 3) {
        if (fread(pre + 10, 1, 2, file) != 2) {
            failf(err, n, "%s: truncated .npy header", path);
            goto out;
        }
        header_len = (size_t)pre[8] | (size_t)pre[9] << 8 | (size_t)pre[10] << 16 | (size_t)pre[11] << 24;
    } else {
        failf(err, n, "%s: .npy format version %d.%d is not supported (1.0, 2.0 and 3.0 are)", path, major, pre[7]);
        goto out;
    }
    if (header_len > (1 << 24)) {
        failf(err, n, "%s: .npy header of %zu bytes is implausibly large", path, header_len);
        goto out;
    }
    header = malloc(header_len + 1);
    if (!header) {
        failf(err, n, "%s: out of memory", path);
        goto out;
    }
    if (fread(header, 1, header_len, file) != header_len) {
        failf(err, n, "%s: truncated .npy header", path);
        goto out;
    }
    header[header_len] = 0;
    if (strlen(header) != header_len) {
        failf(err, n, "%s: malformed .npy header (NUL byte)", path);
        goto out;
    }
    if (parse_header(path, header, out, err, n) != 0)
        goto out;
    size_t bytes = (size_t)out->count * dtypes[out->dtype].size;
    int64_t after_header = file_size - (int64_t)ftell(file);
    if (after_header < 0 || (uint64_t)after_header < bytes) {
        failf(err, n, "%s: truncated: the header promises %zu bytes of data but the file holds %lld", path, bytes,
              (long long)(after_header < 0 ? 0 : after_header));
        goto out;
    }
    out->data = malloc(bytes ? bytes : 1);
    if (!out->data) {
        failf(err, n, "%s: out of memory for %zu bytes of data", path, bytes);
        goto out;
    }
    size_t have = fread(out->data, 1, bytes, file);
    if (have != bytes) {
        failf(err, n, "%s: truncated: the header promises %zu bytes of data but the file holds %zu", path, bytes,
              have);
        goto out;
    }
    if (fgetc(file) != EOF) {
        failf(err, n, "%s: unexpected bytes after the array data", path);
        goto out;
    }
    rc = 0;
out:
    free(header);
    fclose(file);
    if (rc != 0) {
        free(out->data);
        out->data = NULL;
    }
    return rc;
}

static int write_npy(FILE *f, void *ctx)
{
    const dpp_npy *a = ctx;
    char dict[512];
    int len = snprintf(dict, sizeof dict, "{'descr': '%c%s', 'fortran_order': False, 'shape': (",
                       dtypes[a->dtype].size == 1 ? '|' : '<', dtypes[a->dtype].code);
    for (int i = 0; i < a->ndim; i++)
        len += snprintf(dict + len, sizeof dict - (size_t)len, "%lld,%s", (long long)a->shape[i],
                        i + 1 < a->ndim ? " " : "");
    len += snprintf(dict + len, sizeof dict - (size_t)len, "), }");
    /* Pad with spaces so that the data starts on a 64-byte boundary. */
    int total = 10 + len + 1;
    int pad = (64 - total % 64) % 64;
    unsigned header_len = (unsigned)(len + pad + 1);
    unsigned char pre[10] = {0x93, 'N', 'U', 'M', 'P', 'Y', 1, 0, (unsigned char)(header_len & 0xff),
                             (unsigned char)(header_len >> 8)};
    size_t bytes = (size_t)a->count * dtypes[a->dtype].size;
    int ok = fwrite(pre, 1, 10, f) == 10 && fwrite(dict, 1, (size_t)len, f) == (size_t)len;
    for (int i = 0; i < pad && ok; i++)
        ok = fputc(' ', f) != EOF;
    ok = ok && fputc('\n', f) != EOF && (bytes == 0 || fwrite(a->data, 1, bytes, f) == bytes);
    return ok ? 0 : -1;
}

/* Written whole or not at all (dpp_write_atomic): a failure leaves a file
 * already at path as it was. */
int dpp_npy_write(const char *path, const dpp_npy *a, char *err, size_t n)
{
    return dpp_write_atomic(path, write_npy, (void *)a, err, n);
}

void dpp_npy_free(dpp_npy *a)
{
    free(a->data);
    a->data = NULL;
}
