/* dpp.h: the public C API of the dpp runtime.
 *
 * For now this is the host side that every target shares: NumPy .npy
 * files in and out.  Every function reports failure by its return value
 * and a message in a caller-provided buffer; none exits the process.
 */
#ifndef DPP_H
#define DPP_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef enum {
    DPP_BOOL, DPP_U8, DPP_U16, DPP_F16, DPP_I32, DPP_I64, DPP_F32, DPP_F64,
    DPP_DTYPE_COUNT
} dpp_dtype;

#define DPP_NPY_MAX_DIMS 8

/* A dense, C-ordered, little-endian host array as stored in a .npy file. */
typedef struct {
    dpp_dtype dtype;
    int ndim;
    int64_t shape[DPP_NPY_MAX_DIMS];
    int64_t count; /* product of shape */
    void *data;    /* count * dpp_dtype_size(dtype) bytes, owned */
} dpp_npy;

const char *dpp_dtype_name(dpp_dtype dtype); /* "float32", "uint8", ... */
size_t dpp_dtype_size(dpp_dtype dtype);

/* Reads a .npy file (format versions 1, 2 and 3).  Big-endian data,
 * Fortran order (for more than one dimension), unsupported dtypes,
 * truncated files and malformed headers are errors naming the file.
 * Returns 0 on success, -1 with a message in err. */
int dpp_npy_read(const char *path, dpp_npy *out, char *err, size_t err_size);
/* Writes a version 1.0 file; returns 0 or -1 with a message. */
int dpp_npy_write(const char *path, const dpp_npy *array, char *err, size_t err_size);
void dpp_npy_free(dpp_npy *array);

#ifdef __cplusplus
}
#endif

#endif
