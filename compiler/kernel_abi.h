/* kernel_abi.h: the contract between the kernels the compiler prints and
 * the runtime that loads and launches them.  Both rooms include it (the
 * compiler through compiler.h); what one side writes the other reads, so a
 * layout is stated here once, with a static assertion where the two must
 * agree byte for byte.
 *
 * Names.  Kernel N of an entry is named after the entry and the program
 * line of its first operation, abi_kernel_name: "sr_L101_k0", so that a
 * profiler's row points back to the program.  The C dialect's functions
 * add a phase ("sr_L101_k0_run"); the CUDA dialect's kernels are the name
 * itself and, for a segmented reduce that threads share, "_rows_warp" and
 * "_rows".
 *
 * The C dialect: every kernel is a function over a range [begin, end) of
 * its flattened parallel index space, run by one task:
 *   void NAME_run(int64_t begin, int64_t end, int64_t chunk, const dpp_host *S,
 *                 void *const *B, char *scratch, int64_t *status, int64_t *counts)
 * S holds the host slots (parameters, extents, loop indices), B one pointer
 * per IR node (its buffer, or NULL), scratch one record per chunk for
 * partial reductions and scan carries.  Kernels over one long segment also
 * have NAME_up (a scan's chunk totals), NAME_mid (carries in chunk order),
 * NAME_finish (partials combined in chunk order) and NAME_scratch (the
 * record's bytes); a segmented reduce shared by the pool NAME_part and
 * NAME_join.
 *
 * The CUDA dialect: one kernel per IR kernel, extern "C", of the signature
 *   (const __grid_constant__ dpp_args A, long long total, long long per_block,
 *    long long *status, long long *counts, char *scratch, unsigned *flags,
 *    unsigned *states, unsigned epoch)
 * where A holds the host slots, the buffer pointers and the texture objects
 * by value (abi_args_size).  Its shape (cuda_kernel_info) says how the
 * runtime launches it:
 *   elements: threads over [0, total) with a grid-stride loop;
 *   reduce:   blocks over contiguous ranges of per_block elements, each
 *             folding its range in tiles of threads * items; the last block
 *             to finish combines the blocks' partials in order (single pass);
 *   scan:     one block per tile, tiles taken in order from a counter, the
 *             carry between tiles by decoupled look-back (single pass).
 * flags are counters (a scan's tile tickets, the finished blocks of a
 * reduce or of a row), 0 at a launch and put back to 0 by it; states are a
 * scan's tile states, tagged with the launch's epoch; scratch: slot_bytes
 * per block (reduce) or per tile (scan).
 */
#ifndef DPP_KERNEL_ABI_H
#define DPP_KERNEL_ABI_H

#include <stddef.h>

/* ---- the host slots, buffers and textures a kernel is given ---- */

/* One host slot: the generated code's dpp_host (prelude/common.h),
 * { int64_t i[4]; double f[4]; }, which is the compiler's HostValue. */
#define ABI_HOST_SLOT_BYTES 64
_Static_assert(sizeof(HostValue) == ABI_HOST_SLOT_BYTES, "a host slot is one HostValue");
#define ABI_POINTER_BYTES 8 /* a buffer pointer or a texture object in dpp_args */

/* Where dpp_args holds its parts: ABI_HOST_SLOT_BYTES per host slot, then
 * one pointer per node, then one texture object per slot (each part at
 * least one entry long, as the generated struct's arrays are). */
static inline size_t abi_buffers_offset(const IrProgram *ir)
{
    return ABI_HOST_SLOT_BYTES * (size_t)(ir->nhosts > 0 ? ir->nhosts : 1);
}
static inline size_t abi_textures_offset(const IrProgram *ir)
{
    return abi_buffers_offset(ir) + ABI_POINTER_BYTES * (size_t)(ir->nnodes > 0 ? ir->nnodes : 1);
}
/* Bytes of the dpp_args record, with its texture slots when
 * options.texture. */
size_t abi_args_size(const IrProgram *ir);
/* The volumes sampled whole (rank 3, f32, f16, u8 or u16), which the CUDA
 * dialect reads through textures when options.texture is set:
 * slot_of_node[id] is the texture's slot in dpp_args.t, or -1; returns the
 * count. */
int abi_texture_slots(const IrProgram *ir, int *slot_of_node);

/* The name of kernel k (see above), with "_" and suffix after it unless
 * suffix is NULL.  Always fits ABI_NAME_BYTES. */
#define ABI_NAME_BYTES 160
void abi_kernel_name(const IrProgram *ir, const IrKernel *k, const char *suffix, char out[ABI_NAME_BYTES]);

/* ---- reduce_by_index and scatter (STRAT_HIST) in the C dialect ----
 *
 * Besides NAME_run, over ranges of the positions, a kernel with a
 * reduce_by_index or scatter has NAME_init over ranges of the result's
 * elements (the result starts as the destination).  A scatter's
 * NAME_claim records in scratch (int64_t per element of the result, set to
 * -1 by the runtime) the highest position that writes each index, and its
 * NAME_run writes the value of that position; or, where the kernel stores
 * nothing else, NAME_own(0, positions, t) writes the result's elements
 * [scratch[2t], scratch[2t + 1]) (int64_t) from every position in order,
 * so that the last write wins with no atomics.  A reduce_by_index's
 * NAME_run folds a chunk of positions into that chunk's partial histogram
 * (scratch + chunk * elements), and NAME_merge (chunk: the number of
 * partials) combines the destination with the partials in chunk order;
 * or, for an element that abi_atomic_elem admits, NAME_atomic updates the
 * result (started by NAME_init) with atomic compare-and-swap loops. */
bool abi_atomic_elem(const Type *t);

/* ---- CUDA launch shapes ---- */

/* The toolbox's kernels in the CUDA dialect:
 *   hist:   a reduce_by_index or scatter.  NAME_init, elements over the
 *           result's [0, total), starts it from the destination (and a
 *           scatter's claims, int64_t per element of the result in
 *           scratch, from -1); NAME_claim (a scatter), elements over the
 *           positions, records the highest position writing each index;
 *           NAME, elements over the positions, writes a scatter's winners
 *           or updates a reduce_by_index's result atomically, through a
 *           histogram of its own in dynamic shared memory when launched
 *           with per_block != 0 (the result's elements fit there; merged
 *           into the result at the end by atomic updates).
 *   filter: NAME, one block per tile taken in order, keeps and values
 *           staged, the tile's count scanned and carried by decoupled
 *           look-back (states, scratch: 2 * 8 bytes per tile), the kept
 *           (a partition: then the others) compacted in shared memory and
 *           written out; the last tile stores the number kept at
 *           scratch + 16 * tiles (int64_t).  A partition first runs
 *           NAME_count (elements over the positions), which adds the
 *           number kept into that word, read by NAME as the others' start.
 *   sort:   NAME fills the node's buffer, as an elementwise kernel; then
 *           NAME_sort_hist(const T *in, long long n, unsigned *hist)
 *           counts every pass's 8-bit digit into hist[pass * 256 + digit]
 *           and NAME_sort_pass(const T *in, T *out, long long n, int shift,
 *           const unsigned long long *start, unsigned *tile_state,
 *           unsigned *ticket) (and NAME_sort_pass64, tile states of 8
 *           bytes, for 2^30 elements and more) moves the elements stably
 *           by the digit at shift, onesweep style: tiles of
 *           sort_threads * sort_items taken in order from *ticket (0 at a
 *           launch, put back to 0 by it), each digit's count carried
 *           between tiles by decoupled look-back in tile_state
 *           (tiles * 256 words, 0 at a launch), start[digit] the digit's
 *           first place. */
typedef enum { CUDA_ELEMENTS, CUDA_REDUCE, CUDA_SCAN, CUDA_HIST, CUDA_FILTER, CUDA_SORT } CudaShape;
typedef struct {
    CudaShape shape;
    int threads;        /* per block */
    int items;          /* per thread in a tile */
    int64_t slot_bytes; /* scratch per block or tile */
    /* a segmented reduce that threads can share: NAME_rows_warp (a warp per
     * row) and NAME_rows (blocks of per_block elements per row; scratch of
     * chunk_bytes per block, flags[2 + row] counting a row's finished
     * blocks) besides NAME (a thread per row) */
    bool split;
    int64_t chunk_bytes;
    /* a sort: its passes' tiles, and the bytes of its key */
    int sort_threads, sort_items, key_bytes;
} CudaKernelInfo;
/* The one place a CUDA kernel's shape is decided; the CUDA dialect prints
 * the kernel for it and the runtime launches it so. */
void cuda_kernel_info(const IrProgram *ir, const IrKernel *k, CudaKernelInfo *info);

/* The CudaTuning settings (dpp_options.cuda_items, cuda_threads and
 * cuda_backoff_ns) each may take, 0 aside for items and threads (their
 * default), and the rules as the error messages of dppc and the API say them. */
#define CUDA_ITEMS_RULE "a multiple of 4 from 4 to 32"
#define CUDA_THREADS_RULE "a multiple of 32 from 64 to 512"
#define CUDA_BACKOFF_RULE "from 0 to 10000"
static inline bool cuda_items_valid(int n) { return n == 0 || (n >= 4 && n <= 32 && n % 4 == 0); }
static inline bool cuda_threads_valid(int n) { return n == 0 || (n >= 64 && n <= 512 && n % 32 == 0); }
static inline bool cuda_backoff_valid(int ns) { return ns >= 0 && ns <= 10000; }

/* Helpers of the shape decision that the CUDA dialect prints by. */
int abi_cuda_threads(const IrProgram *ir);
size_t abi_slot_size(const Type *t);
bool abi_parallel_axis(const IrProgram *ir, const IrKernel *k, int axis);
bool abi_staged_reduce(const IrProgram *ir, const IrKernel *k, const IrNode *n);
bool abi_commutative_op(const IrProgram *ir, const Decl *op);
bool abi_register_reduce(const IrProgram *ir, const IrKernel *k, const IrNode *n, bool reduce_shape);

#endif
