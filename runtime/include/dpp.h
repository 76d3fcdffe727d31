/* dpp.h: the public C API of the dpp runtime.
 *
 * A context runs programs on one target: the reference interpreter, the
 * CPU (C compiled by Clang, optimised by LLVM and run by ORC's JIT over a
 * thread pool) or an NVIDIA GPU (CUDA C compiled by NVRTC, run through the
 * driver API; both libraries opened when first needed).  Compile a
 * program's text once (or, for a tool that ran the front end, its checked
 * AST: dpp_compile_checked), then run its entry points with values:
 * scalars, host arrays in NumPy layout, and tuples of them.  Every function reports failure by its status and a
 * message (dpp_last_error); the library never exits the process and never
 * prints on its own.  Memory that runs out is DPP_ERROR_MEMORY: on the
 * device or for arrays, with nothing left behind; inside the compiler or
 * the interpreter, with what that call had built left allocated (it
 * cannot be freed piece by piece), the context still usable.
 *
 * Thread safety: contexts are independent.  Different threads may use
 * different contexts at the same time; one context (and its programs) is
 * used by one thread at a time.  The .npy functions are thread-safe.
 */
#ifndef DPP_H
#define DPP_H

#include <stddef.h>
#include <stdint.h>

/* The version of this header (CMakeLists.txt takes the project's version
 * from these lines); dpp_version() gives the library's. */
#define DPP_VERSION_MAJOR 0
#define DPP_VERSION_MINOR 1
#define DPP_VERSION_PATCH 0
#define DPP_VERSION_STRING "0.1.0"

#ifdef __cplusplus
extern "C" {
#endif

/* "0.1.0": the version of the library the program runs with */
const char *dpp_version(void);

typedef enum {
    DPP_BOOL, DPP_U8, DPP_U16, DPP_F16, DPP_I32, DPP_I64, DPP_F32, DPP_F64,
    DPP_DTYPE_COUNT
} dpp_dtype;

#define DPP_NPY_MAX_DIMS 8

/* A dense, C-ordered, little-endian host array as stored in a .npy file.
 * An array of vectors (f32x3) has a last dimension of the vector width. */
typedef struct {
    dpp_dtype dtype;
    int ndim;
    int64_t shape[DPP_NPY_MAX_DIMS];
    int64_t count; /* product of shape */
    void *data;    /* count * dpp_dtype_size(dtype) bytes */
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

/* ---- files ---- */

/* Opens a regular file to read: a directory, a device, a FIFO (not waited
 * on) or a socket is refused before anything is read, as is a file over
 * max_bytes (0: no limit).  *size (if not NULL) gets its length.  NULL
 * with a message naming the file in err. */
#include <stdio.h>
FILE *dpp_open_regular(const char *path, int64_t max_bytes, int64_t *size, char *err, size_t err_size);
/* Writes path through write(f, ctx) (0 on success) into a temporary in the
 * same folder, flushed to disk, then renamed over path: a failure leaves
 * an existing file as it was.  0, or -1 with a message in err. */
int dpp_write_atomic(const char *path, int (*write)(FILE *f, void *ctx), void *ctx, char *err, size_t err_size);

/* ---- contexts, programs, runs ---- */

typedef enum { DPP_TARGET_INTERP, DPP_TARGET_CPU, DPP_TARGET_CUDA } dpp_target;

typedef enum {
    DPP_OK = 0,
    DPP_ERROR_PROGRAM,     /* the program has errors (diagnostics in the message) */
    DPP_ERROR_ARGUMENT,    /* wrong entry name, argument count, type or shape */
    DPP_ERROR_UNSUPPORTED, /* valid, but not supported by this target yet */
    DPP_ERROR_TARGET,      /* the target is unavailable or its compiler failed */
    DPP_ERROR_RUN,         /* a run-time error such as an index out of range in debug mode */
    DPP_ERROR_MEMORY
} dpp_status;

typedef struct {
    int no_fuse;           /* materialise every operation (the benchmark baseline) */
    int debug;             /* an out-of-range index is an error rather than clamped */
    int float64;           /* evaluate f32 in double: the interpreter rounds nothing; a compiled
                              target compiles the program with every f32 made f64 (f32 arguments
                              are widened, f32 results come back as f64) */
    int threads;           /* CPU worker threads, at most DPP_MAX_THREADS; 0 for one per core */
    int64_t step_budget;   /* interpreter only: stop after this many evaluation steps; 0: no limit */
    int texture;           /* CUDA only: sample whole volumes with the texture unit's trilinear filter
                              (weights with 8 fraction bits: faster, less exact than the default) */
    int count_samples;     /* compiled targets: count every volume sample taken (dpp_stats.samples_evaluated);
                              the kernels then do a little more work than the uncounted ones */
    int pairwise;          /* compiled targets: a reduce that one thread folds along its axis (a ray's
                              samples, a row of a segmented reduce) is folded as a cascade, the
                              pairwise sum in the same order (error bound log2(n) u for sums, not
                              n u), except a reduce that stops early at its absorbing element */
    const char *cache_dir; /* NULL: $DPP_CACHE_DIR, $XDG_CACHE_HOME/dpp or ~/.cache/dpp; "": no cache.
                              Used only if it is a folder of this user's that no one else can write
                              (made 0700 if missing); see dpp_context_cache */
    int cuda_items;        /* CUDA only, for tuning: the most items a thread takes in a tile of a scan or
                              reduce kernel, a multiple of 4 from 4 to 32 (fewer where shared memory
                              is short); 0: 16 */
    int cuda_threads;      /* CUDA only, for tuning: the threads of a block, a multiple of 32 from 64 to
                              512; 0: 256 */
    int cuda_backoff_ns;   /* CUDA only, for tuning: nanoseconds a scan's look-back sleeps before each
                              look at a tile whose state is not yet published, 0 to 10000; 0: it spins */
    int check_ops;         /* each user operator is tested for associativity and its neutral element on
                              sampled values when a program is compiled (as dppc --check-ops does):
                              DPP_CHECK_OPS_WARN (0, the default) keeps what failed, with the operands
                              and the operator's location, in dpp_program_warnings; _ERROR makes it a
                              DPP_ERROR_PROGRAM; _OFF skips the test */
    int no_packets;        /* CPU only: every element of a map computed on its own; by default a map whose
                              elements loop (a ray's samples) computes 8 of them side by side in SIMD
                              lanes, to the same bits */
} dpp_options;

enum { DPP_CHECK_OPS_WARN = 0, DPP_CHECK_OPS_ERROR = 1, DPP_CHECK_OPS_OFF = 2 };
#define DPP_MAX_THREADS 4096

void dpp_options_default(dpp_options *options);

typedef struct dpp_context dpp_context;
typedef struct dpp_program dpp_program;

/* On failure *out is NULL and the message is in err. */
dpp_status dpp_context_create(dpp_target target, const dpp_options *options, dpp_context **out, char *err,
                              size_t err_size);
/* The context goes once no program of it is left: destroying it first is
 * allowed, and it is freed with its last program. */
void dpp_context_destroy(dpp_context *context);
/* The message of the last failed call on this context (or ""). */
const char *dpp_last_error(const dpp_context *context);
const char *dpp_target_name(dpp_target target);
dpp_target dpp_context_target(const dpp_context *context);
/* What the context runs on, such as "NVIDIA H100 80GB HBM3 (sm_90, 132 SMs),
 * driver 13.0, NVRTC 13.0" or "the CPU". */
const char *dpp_context_device(const dpp_context *context);
/* The GPUs the CUDA driver reports (0 without a driver or a GPU); a context
 * for DPP_TARGET_CUDA uses GPU $DPP_CUDA_DEVICE of them (default 0). */
int dpp_cuda_device_count(void);
/* The kernel cache's folder, or "none" and why it is not used (a folder
 * another user owns, or that others can write). */
const char *dpp_context_cache(const dpp_context *context);
/* Gives back the buffers kept for reuse between runs (host or device). */
void dpp_context_trim(dpp_context *context);

/* Compiles program text; path names it in diagnostics. */
dpp_status dpp_compile(dpp_context *context, const char *path, const char *text, size_t length,
                       dpp_program **out);
dpp_status dpp_compile_file(dpp_context *context, const char *path, dpp_program **out);
/* As dpp_compile, with some of the program's type aliases bound to other
 * types for this compilation: each binding names a `type NAME = ...` of the
 * program (whose declared type is then its default) and a scalar or vector
 * type name ("u8", "f16", "f32x3").  A binding that names no alias of the
 * program, or no such type, is an error of the program (DPP_ERROR_PROGRAM).
 * A renderer written over `type Voxel = f32` is compiled for u8 volumes
 * with {"Voxel", "u8"}. */
typedef struct {
    const char *alias;
    const char *type;
} dpp_type_binding;
dpp_status dpp_compile_typed(dpp_context *context, const char *path, const char *text, size_t length,
                             const dpp_type_binding *types, int ntypes, dpp_program **out);
/* For a tool that ran dpp's front end itself (dsl.h: lex, parse, check; dppc
 * does): the program is compiled from that checked AST, without reading the
 * text again.  source and ast are borrowed and must outlive the program; the
 * AST must have been checked with promote_f32 set as the context needs it
 * (float64 on a compiled target). */
struct Source;
struct Program;
dpp_status dpp_compile_checked(dpp_context *context, const struct Source *source, const struct Program *ast,
                               dpp_program **out);
/* The dtype of arrays of a dsl.h scalar TypeKind; false for the kinds that
 * have none (vectors, tuples, records). */
int dpp_dtype_of_kind(int type_kind, dpp_dtype *out);
void dpp_program_free(dpp_program *program);
/* What compiling the program warned about (operators that failed the
 * sampled checks of dpp_options.check_ops), "FILE:LINE:COL: warning: ..."
 * lines, or "" when nothing; valid while the program lives. */
const char *dpp_program_warnings(const dpp_program *program);
/* The parameters of an entry point by name, so that a caller can bind its
 * arguments by name rather than by position: the count, with the first
 * min(count, max) names in names (each valid while the program lives), or
 * -1 when the program has no entry of that name. */
int dpp_entry_params(const dpp_program *program, const char *entry, const char **names, int max);
/* An entry point's signature as text, one parameter a line ("x: [n]f32")
 * then the result ("-> [n]f32"), for bindings that convert arguments by
 * their declared types: written into buf (cut at size), returning the
 * text's full length, or -1 when the program has no entry of that name. */
int dpp_entry_signature(const dpp_program *program, const char *entry, char *buf, size_t size);

typedef enum { DPP_VALUE_SCALAR, DPP_VALUE_ARRAY, DPP_VALUE_TUPLE } dpp_value_kind;

/* A value passed to or returned from an entry point.  A scalar of a vector
 * type has width 2..4.  Results own their memory (dpp_value_free); an
 * argument's array is borrowed for the call.  An array of tuples or
 * records comes back as a tuple of arrays, one per field. */
typedef struct dpp_value dpp_value;
struct dpp_value {
    dpp_value_kind kind;
    dpp_dtype dtype; /* scalar */
    int width;       /* scalar: 1, or a vector's width */
    int64_t i[4];    /* bool and integer scalars */
    double f[4];     /* float scalars (f16 and f32 hold their exact value) */
    dpp_npy array;
    int count;
    dpp_value *items;
};

dpp_value dpp_int(dpp_dtype dtype, int64_t v);
/* v rounded to the precision of dtype (float32 and float16; others as they
 * are): what dpp_float stores, so that a float64 run (dpp_options.float64)
 * of float32 inputs sees exactly the float32 run's values. */
double dpp_round_to(dpp_dtype dtype, double v);
dpp_value dpp_float(dpp_dtype dtype, double v);
dpp_value dpp_array(const dpp_npy *array); /* borrows */
void dpp_value_free(dpp_value *value);

/* Runs an entry point; on success *result holds the result. */
dpp_status dpp_run(dpp_program *program, const char *entry, const dpp_value *args, int nargs,
                   dpp_value *result);

/* Like dpp_run, writing array results into memory the caller provides:
 * outputs[0..noutputs) are arrays of the result's dtype and shape, in the
 * order the result lists them (a tuple's arrays from left to right), whose
 * data is written in place; scalar parts of the result go to *result as
 * dpp_run gives them.  For repeated runs over large arrays (no allocation,
 * no page faults on fresh memory).  An output may not share memory with an
 * array argument or another output (DPP_ERROR_ARGUMENT): the kernels
 * assume their buffers apart.  The same holds for dpp_run_device and
 * dpp_run_async. */
dpp_status dpp_run_into(dpp_program *program, const char *entry, const dpp_value *args, int nargs,
                        dpp_value *outputs, int noutputs, dpp_value *result);

/* CUDA: like dpp_run_into with device memory: every array argument's data
 * and every output's data is a device pointer (CUdeviceptr, as from
 * cudaMalloc in this process's primary context), used in place; nothing is
 * copied between host and device but scalar results.  For benchmarks and
 * for pipelines whose data stays on the GPU.  A part of the result whose
 * length the program computes (a filter's) is given at its bound's length
 * (the filter's input's) and holds the result at its start; the program
 * returns the length too (len) where the caller needs it.  A part whose
 * length comes from a size the program computes with no bound before the
 * run (iota(m) with m a reduce's value) cannot be given: DPP_ERROR_UNSUPPORTED
 * (dpp_run returns it). */
dpp_status dpp_run_device(dpp_program *program, const char *entry, const dpp_value *args, int nargs,
                          dpp_value *outputs, int noutputs, dpp_value *result);

/* CUDA: dpp_run_device without the wait: returns once the run's kernels
 * are queued on the default stream (in order with the caller's work there),
 * so that runs and the caller's kernels follow each other on the GPU with
 * no host round trip between them.  Every part of the result is given in
 * outputs as device memory, a scalar part as an array of one element (of
 * its width, for a vector; of its fields, for a tuple whose fields share
 * one type); a tuple scalar of mixed field types cannot be.  The outputs are
 * ready after dpp_sync, which reports the first error a queued run's
 * kernels found (an index out of range, a failed launch); a run that waits
 * (dpp_run, dpp_run_device) waits for the queued runs first and fails with
 * their error.  Async runs add nothing to kernel_ms.  A run that samples
 * through textures (dpp_options.texture) waits for its kernels before it
 * returns, as its texture objects are made and freed by the run. */
dpp_status dpp_run_async(dpp_program *program, const char *entry, const dpp_value *args, int nargs,
                         dpp_value *outputs, int noutputs);
/* Compiled targets: the arrays of an entry's result for these arguments, as
 * dpp_run_device and dpp_run_into take them (in order; scalar parts left
 * out): arrays[0..max) are set to arrays with their dtype, ndim, shape and
 * count and no data (a vector element type's width is the last extent; a
 * part whose length the program computes is at its bound's length).
 * Returns how many arrays the result has (more than max: only max are
 * described), or -1 with the message in dpp_last_error (a wrong entry or
 * argument; an array of tuples, which no dtype describes).  Compiles the
 * entry if it has not run yet; runs nothing. */
int dpp_result_arrays(dpp_program *program, const char *entry, const dpp_value *args, int nargs,
                      dpp_value *arrays, int max);

/* CUDA: device memory on the context's GPU (cuMemAlloc in the primary
 * context the runs use), for callers with no allocator of their own, such
 * as a binding's result arrays; *ptr is a CUdeviceptr, given back with
 * dpp_device_free (before the context goes). */
dpp_status dpp_device_alloc(dpp_context *context, size_t bytes, uint64_t *ptr);
dpp_status dpp_device_free(dpp_context *context, uint64_t ptr);
/* CUDA: the driver's number of the GPU the context runs on; -1 for the
 * other targets. */
int dpp_context_gpu(const dpp_context *context);

/* Waits for the runs dpp_run_async queued on this context. */
dpp_status dpp_sync(dpp_context *context);

/* A program's operator (an `op` declaration) on host values, as the
 * reference interpreter defines it: *out = op(a, b), a and b of its operand
 * type (a scalar, vector or tuple value, as an entry takes them); and its
 * neutral element.  For combining partial results outside a run: across
 * processes (dpp_mpi.h), threads or files.  *out is the caller's to free. */
dpp_status dpp_apply_op(dpp_program *program, const char *op, const dpp_value *a, const dpp_value *b,
                        dpp_value *out);
dpp_status dpp_op_neutral(dpp_program *program, const char *op, dpp_value *out);
/* the context a program was compiled in (its errors are that context's) */
dpp_context *dpp_program_context(const dpp_program *program);

/* Totals since the context was made (or last reset). */
typedef struct {
    int64_t runs;
    int64_t front_end_runs;   /* programs lexed, parsed and checked by the library (dpp_compile) */
    int64_t interp_steps;     /* interpreter: evaluation steps */
    int64_t kernels_launched;
    int64_t bytes_allocated;  /* device buffers, in total */
    int64_t peak_bytes;       /* most device bytes in use at once (inputs included), over runs */
    int64_t early_exit_evaluated; /* elements evaluated by reductions that may stop early */
    int64_t samples_evaluated;    /* volume samples taken: always by the interpreter, with
                                     dpp_options.count_samples by the compiled targets */
    int64_t segments_split;   /* segments of a nested reduce shared by the whole pool */
    double compile_ms;        /* front end, fusion, code generation, Clang, LLVM, loading */
    double clang_ms, optimise_ms;
    double run_ms;            /* dpp_run calls, allocation and copies included */
    double kernel_ms;         /* inside kernel launches only */
    int clang_runs, optimiser_runs;
    double nvrtc_ms;          /* CUDA: NVRTC's compile time */
    int nvrtc_runs;
    int cache_hits, cache_misses, cache_rebuilt;
    int cache_refused;        /* entries not read: not a regular file of this user's, or writable by others */
    int64_t device_drop_bytes; /* CUDA: the most the GPU's free memory (cuMemGetInfo) fell in a run */
    int64_t device_launches;   /* CUDA: kernels launched on the GPU (none for an empty index space) */
    int64_t device_memsets;    /* CUDA: resets of tile state and counters before launches */
} dpp_stats;

/* Compiles CUDA C (dppc --emit=cuda) with NVRTC, loaded at run time, for
 * arch ("sm_90": a cubin; "compute_90": PTX).  want_cubin 0 asks for PTX.
 * Needs the NVRTC library but no GPU.  *out is malloc'd; on failure log
 * holds NVRTC's log or why NVRTC could not be loaded.  name names the
 * program in the log. */
dpp_status dpp_cuda_compile(const char *source, const char *name, const char *arch, int want_cubin, char **out,
                            size_t *size, char *log, size_t log_size);

void dpp_get_stats(const dpp_context *context, dpp_stats *stats);
void dpp_reset_stats(dpp_context *context);

#ifdef __cplusplus
}
#endif

#endif
