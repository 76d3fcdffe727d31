/* emit_cuda.c: the CUDA dialect's kernels, for NVRTC and the driver API.
 *
 * Each IR kernel is one __global__ function in the shape cuda_kernel_info
 * chose (kernel_abi.h): a grid-stride loop over elements, a single-pass
 * reduce whose last block combines the partials, or a single-pass scan
 * with decoupled look-back; segmented reduces also get a warp-per-row and
 * a blocks-per-row kernel.  The block-wide primitives they call are in
 * prelude/prims.cuh.
 */
#include "emit.h"

/* A is __grid_constant__: read in place in parameter space, also through
 * the references k<N>_part and k<N>_join take.  flags are counters (a
 * scan's tile tickets, the blocks of a reduce or a row that have finished),
 * 0 at a launch and put back to 0 by it; states are a scan's tile states,
 * tagged with the launch's epoch, left as they are. */
static const char *cuda_params =
    "(const __grid_constant__ dpp_args A, long long total, long long per_block, long long *restrict status, "
    "long long *restrict counts, char *restrict scratch, unsigned *restrict flags, unsigned *restrict states, "
    "unsigned epoch)";

/* The body of one element (the parallel index e) for the up or run phase. */
static void cuda_body(Emit *E, const IrKernel *k, bool up, Buf *body, int indent)
{
    Block *root = emit_begin_body(E, up, indent);
    emit_nodes(E, k, up);
    *body = root->body;
    root->body = (Buf){0};
}

/* A body this short is unrolled over a full tile's items: their loads are
 * issued together and their addresses are one base plus constants. */
#define CUDA_UNROLL_BODY 2048

/* The loop over a tile's items that runs the body for those below count
 * (the last tile's, or any tile's when the full tile's loop does not apply),
 * and closes the full tile's branch. */
static void cuda_guarded_items(Buf *out, const Buf *body, const char *index, const char *below)
{
    bprintf(out, "        } else {\n");
    bprintf(out, "        for (int i = 0; i < DPP_ITEMS; i++) {\n%s            if (%s < count) {\n", index, below);
    bappend(out, body);
    bprintf(out, "            }\n        }\n        }\n");
}

/* A tile loop: items rows of width elements, the body (with slot, its
 * stage index, and e, its element, as index defines them) run for each
 * element below count, the number of the tile's elements that exist; a
 * full tile (all but the last) runs unguarded. */
static void cuda_items_loop(Buf *out, const Buf *body, const char *width, const char *index, const char *below)
{
    bprintf(out, "        if (count == %s * DPP_ITEMS) {\n", width);
    if (body->len < CUDA_UNROLL_BODY)
        bprintf(out, "#pragma unroll\n");
    bprintf(out, "        for (int i = 0; i < DPP_ITEMS; i++) {\n%s            {\n", index);
    bappend(out, body);
    bprintf(out, "            }\n        }\n");
    cuda_guarded_items(out, body, index, below);
}

/* A full tile's body whose elements move four at a time: each thread's
 * items are groups of four neighbouring elements, so that the nodes read
 * and stored at the element (vec_element) move as 16-byte (or smaller)
 * vector accesses, and more of a thread's loads are in flight at once
 * (ptxas keeps about four loads of a thread outstanding, whatever their
 * width).  The order of a thread's items changes, which only the staged
 * slots and commutative register folds see.  Empty where no node moves,
 * where the body reads back what it stores, where it is too long to be
 * unrolled (the vectors must live in registers) or where the moved items
 * would take more than CUDA_VEC_BYTES of registers. */
typedef struct {
    Buf body;
    int loads[16], nloads;
    int stores[16], nstores;
} VecBody;

#define CUDA_VEC_BYTES 256

static void cuda_vec_body(Emit *E, const IrKernel *k, bool up, VecBody *v, int indent, int items)
{
    *v = (VecBody){0};
    if (items % 4)
        return;
    memset(E->vec_load, 0, sizeof(bool) * (size_t)E->ir->nnodes);
    memset(E->vec_store, 0, sizeof(bool) * (size_t)E->ir->nnodes);
    E->vec = true;
    E->vec_bad = false;
    E->vec_gathers = false;
    cuda_body(E, k, up, &v->body, indent);
    E->vec = false;
    size_t bytes = 0;
    bool fits = !E->vec_bad && v->body.len < CUDA_UNROLL_BODY;
    for (int i = 0; i < E->ir->nnodes && fits; i++) {
        const IrNode *n = E->ir->nodes[i];
        if (E->vec_load[i] && v->nloads < 16) {
            v->loads[v->nloads++] = i;
            bytes += ir_type_size(n->elem) * (size_t)items;
        } else if (E->vec_store[i] && v->nstores < 16) {
            v->stores[v->nstores++] = i;
            bytes += ir_type_size(n->elem) * 4;
        } else if (E->vec_load[i] || E->vec_store[i])
            fits = false;
    }
    if (!fits || bytes > CUDA_VEC_BYTES || v->nloads + v->nstores == 0) {
        bfree(&v->body);
        *v = (VecBody){0};
    }
}

/* " && dpp_aligned4(b<id>)" for each array a vector body moves */
static void vec_aligned(Emit *E, Buf *out, const VecBody *v)
{
    for (int j = 0; j < v->nloads; j++)
        bprintf(out, " && dpp_aligned4(%s)", emit_buffer(E, E->ir->nodes[v->loads[j]]));
    for (int j = 0; j < v->nstores; j++)
        bprintf(out, " && dpp_aligned4(%s)", emit_buffer(E, E->ir->nodes[v->stores[j]]));
}

/* The tile loop of a staged kernel: items rows of threads elements, each
 * element's body run by the thread of its column; with a vector body,
 * full tiles whose moved arrays are aligned run it instead. */
static void cuda_tile_loop(Emit *E, Buf *out, const Buf *body, const VecBody *v)
{
    static const char index[] = "            const int slot = i * DPP_THREADS + (int)threadIdx.x;\n"
                                "            const int64_t e = tile + slot;\n";
    if (!v || v->nloads + v->nstores == 0) {
        cuda_items_loop(out, body, "DPP_THREADS", index, "slot");
        return;
    }
    bprintf(out, "        if (count == DPP_THREADS * DPP_ITEMS");
    vec_aligned(E, out, v);
    bprintf(out, ") {\n");
    for (int j = 0; j < v->nloads; j++)
        bprintf(out, "        %s vl%d[DPP_ITEMS];\n", emit_type_name(E, E->ir->nodes[v->loads[j]]->elem), v->loads[j]);
    for (int j = 0; j < v->nstores; j++)
        bprintf(out, "        %s vs%d[DPP_ITEMS];\n", emit_type_name(E, E->ir->nodes[v->stores[j]]->elem), v->stores[j]);
    bprintf(out, "#pragma unroll\n        for (int i = 0; i < DPP_ITEMS; i += 4) {\n");
    for (int j = 0; j < v->nloads; j++)
        bprintf(out, "            dpp_load4(vl%d + i, %s + tile + DPP_VSLOT(i));\n", v->loads[j],
                emit_buffer(E, E->ir->nodes[v->loads[j]]));
    bprintf(out, "        }\n#pragma unroll\n        for (int i = 0; i < DPP_ITEMS; i++) {\n"
                 "            const int slot = DPP_VSLOT(i);\n            const int64_t e = tile + slot;\n"
                 "            {\n");
    bappend(out, &v->body);
    bprintf(out, "            }\n");
    if (v->nstores) {
        bprintf(out, "            if ((i & 3) == 3) {\n");
        for (int j = 0; j < v->nstores; j++)
            bprintf(out, "                dpp_store4(%s + tile + DPP_VSLOT(i - 3), vs%d + i - 3);\n",
                    emit_buffer(E, E->ir->nodes[v->stores[j]]), v->stores[j]);
        bprintf(out, "            }\n");
    }
    bprintf(out, "        }\n");
    cuda_guarded_items(out, body, index, "slot");
}

/* The grid-stride loop of an elementwise kernel.  With a vector body, and
 * when every thread of the grid has at least four elements (fewer would
 * leave threads idle), each thread takes four neighbouring elements at a
 * time, their moved arrays read and written as vectors; the last
 * total % 4, and everything when an array is not aligned, take the loop
 * of one element at a time. */
static void cuda_elements_loop(Emit *E, Buf *out, const Buf *body, const VecBody *v)
{
    bprintf(out, "    const int64_t stride = (int64_t)gridDim.x * blockDim.x;\n"
                 "    const int64_t first = (int64_t)blockIdx.x * blockDim.x + threadIdx.x;\n"
                 "    int64_t done = 0;\n");
    if (v->nloads + v->nstores) {
        bprintf(out, "    if (total >= 4 * stride");
        vec_aligned(E, out, v);
        bprintf(out, ") {\n        done = total / 4 * 4;\n"
                     "        for (int64_t g = first; g < total / 4; g += stride) {\n");
        for (int j = 0; j < v->nloads; j++)
            bprintf(out, "            %s vl%d[4];\n            dpp_load4(vl%d, %s + g * 4);\n",
                    emit_type_name(E, E->ir->nodes[v->loads[j]]->elem), v->loads[j], v->loads[j],
                    emit_buffer(E, E->ir->nodes[v->loads[j]]));
        for (int j = 0; j < v->nstores; j++)
            bprintf(out, "            %s vs%d[4];\n", emit_type_name(E, E->ir->nodes[v->stores[j]]->elem), v->stores[j]);
        bprintf(out, "#pragma unroll\n            for (int i = 0; i < 4; i++) {\n"
                     "                const int64_t e = g * 4 + i;\n                {\n");
        bappend(out, &v->body);
        bprintf(out, "                }\n            }\n");
        for (int j = 0; j < v->nstores; j++)
            bprintf(out, "            dpp_store4(%s + g * 4, vs%d);\n", emit_buffer(E, E->ir->nodes[v->stores[j]]),
                    v->stores[j]);
        bprintf(out, "        }\n    }\n");
    }
    bprintf(out, "    for (int64_t e = done + first; e < total; e += stride) {\n");
    bappend(out, body);
    bprintf(out, "    }\n");
}

/* count, the elements of the tile at tile that lie below hi */
static const char cuda_tile_count[] =
    "        const int count = (int)(hi - tile < DPP_THREADS * DPP_ITEMS ? hi - tile : DPP_THREADS * DPP_ITEMS);\n";

/* A single-pass kernel's tile: its ticket taken in order from flags[0]
 * (put back to 0 by the last), its first element tile, its end hi and
 * count, the number of its elements that exist (a scan's, a filter's). */
static const char cuda_tile_ticket[] =
    "    __shared__ long long tile_id;\n"
    "    if (threadIdx.x == 0) {\n        tile_id = atomicAdd(&flags[0], 1u);\n"
    "        if (tile_id == gridDim.x - 1)\n"
    "            flags[0] = 0; /* the last tile handed out: ready for the next launch */\n    }\n"
    "    __syncthreads();\n"
    "    const int64_t tile = (int64_t)tile_id * (DPP_THREADS * DPP_ITEMS);\n"
    "    const int64_t hi = tile + DPP_THREADS * DPP_ITEMS < total ? tile + DPP_THREADS * DPP_ITEMS : total;\n"
    "    const int count = (int)(hi - tile);\n";

/* The shared memory and the block's accumulator of one staged reduce. */
static void cuda_staged_decl(Emit *E, Buf *out, const IrNode *n)
{
    const char *T = emit_type_name(E, n->elem);
    if (!E->k || !abi_register_reduce(E->ir, E->k, n, E->reduce_shape))
        bprintf(out, "    __shared__ %s stage_r%d[DPP_PAD(DPP_THREADS * DPP_ITEMS)];\n", T, n->id);
    bprintf(out, "    __shared__ %s warp_r%d[DPP_WARPS + 1];\n", T, n->id);
    bprintf(out, "    %s acc_r%d = %s_neutral();\n", T, n->id, emit_op_name(E, n->op));
}

/* Folds one staged reduce's tile in order: each thread its own items, then
 * the block, into the block's accumulator (thread 0). */
static void cuda_fold_staged(Emit *E, Buf *out, const IrNode *n)
{
    const char *T = emit_type_name(E, n->elem), *op = emit_op_name(E, n->op);
    bprintf(out, "        {\n            %s x = %s_neutral();\n", T, op);
    bprintf(out, "            for (int j = 0; j < DPP_ITEMS; j++) {\n"
                 "                const int idx = (int)threadIdx.x * DPP_ITEMS + j;\n"
                 "                if (idx < count)\n"
                 "                    x = %s(x, stage_r%d[DPP_PAD(idx)]);\n            }\n", op, n->id);
    bprintf(out, "            x = dpp_block_reduce<%s, %s>(x, warp_r%d, %s_neutral());\n", T, op, n->id, op);
    bprintf(out, "            if (threadIdx.x == 0)\n                acc_r%d = %s(acc_r%d, x);\n        }\n", n->id, op,
            n->id);
}

static void cuda_fold_tile(Emit *E, Buf *out, const IrKernel *k)
{
    for (int i = 0; i < k->nnodes; i++)
        if (abi_staged_reduce(E->ir, k, k->nodes[i]) && !abi_register_reduce(E->ir, k, k->nodes[i], E->reduce_shape))
            cuda_fold_staged(E, out, k->nodes[i]);
}

/* A reduce kernel with an ordered (staged) reduce gives each warp a
 * contiguous part of its block's range, folded tile by tile through the
 * warp's own rows of the stage: no block-wide barrier until the end, where
 * the warps' folds are combined in order.  count is how many of the warp
 * tile's 32 * items elements exist; the body's slot is its stage index, e
 * its element. */
static void cuda_warp_tile_loop(Buf *out, const Buf *body)
{
    cuda_items_loop(out, body, "32",
                    "            const int slot = warp * 32 * DPP_ITEMS + i * 32 + lane;\n"
                    "            const int64_t e = tile + i * 32 + lane;\n",
                    "i * 32 + lane");
}

/* Each lane folds its own items of a warp's tile (those where guard holds)
 * from stage at base in order, the warp its lanes, lane 0 into acc. */
static void cuda_warp_fold(Buf *out, const char *T, const char *op, const char *stage, const char *base,
                           const char *guard, const char *acc)
{
    bprintf(out, "        {\n            %s x = %s_neutral();\n", T, op);
    bprintf(out, "            for (int j = 0; j < DPP_ITEMS; j++) {\n"
                 "                const int idx = lane * DPP_ITEMS + j;\n"
                 "                if (%s)\n"
                 "                    x = %s(x, %s[DPP_PAD(%s + idx)]);\n            }\n",
            guard, op, stage, base);
    bprintf(out, "            x = dpp_warp_reduce<%s, %s>(x);\n"
                 "            if (lane == 0)\n                %s = %s(%s, x);\n        }\n",
            T, op, acc, op, acc);
}

/* The warp tile's fold of each ordered reduce, into the warp's accumulator. */
static void cuda_fold_warp_tile(Emit *E, Buf *out, const IrKernel *k)
{
    for (int i = 0; i < k->nnodes; i++) {
        const IrNode *n = k->nodes[i];
        if (!abi_staged_reduce(E->ir, k, n) || abi_register_reduce(E->ir, k, n, true))
            continue;
        cuda_warp_fold(out, emit_type_name(E, n->elem), emit_op_name(E, n->op), fmt(E, "stage_r%d", n->id), "warp * 32 * DPP_ITEMS",
                       "idx < count", fmt(E, "acc_r%d", n->id));
    }
}

/* Thread 0 combines the warps' accumulators in warp order. */
static void cuda_join_warps(Emit *E, Buf *out, const IrKernel *k)
{
    for (int i = 0; i < k->nnodes; i++) {
        const IrNode *n = k->nodes[i];
        if (!abi_staged_reduce(E->ir, k, n) || abi_register_reduce(E->ir, k, n, true))
            continue;
        const char *op = emit_op_name(E, n->op);
        bprintf(out, "    if (lane == 0)\n        warp_r%d[warp] = acc_r%d;\n    __syncthreads();\n"
                     "    if (threadIdx.x == 0) {\n        acc_r%d = warp_r%d[0];\n"
                     "        for (int w = 1; w < DPP_WARPS; w++)\n            acc_r%d = %s(acc_r%d, warp_r%d[w]);\n    }\n"
                     "    __syncthreads();\n",
                n->id, n->id, n->id, n->id, n->id, op, n->id, n->id);
    }
}

/* Publishes each block's (or tile's) partial; the last to finish combines
 * them in order and stores the result. */
static void cuda_complete(Emit *E, Buf *out, const IrKernel *k, const char *slot, int64_t offset0)
{
    int64_t offset = offset0;
    bool any = false;
    for (int i = 0; i < k->nnodes; i++) {
        const IrNode *n = k->nodes[i];
        if (!abi_staged_reduce(E->ir, k, n))
            continue;
        const char *T = emit_type_name(E, n->elem);
        bprintf(out, "    dpp_slot<%s> *part_r%d = (dpp_slot<%s> *)(scratch + (size_t)%lld * gridDim.x);\n", T, n->id, T,
                (long long)offset);
        offset += (int64_t)abi_slot_size(n->elem);
        any = true;
    }
    if (!any)
        return;
    bprintf(out, "    __shared__ bool last;\n    if (threadIdx.x == 0) {\n");
    for (int i = 0; i < k->nnodes; i++) {
        const IrNode *n = k->nodes[i];
        if (abi_staged_reduce(E->ir, k, n))
            bprintf(out, "        dpp_store_cg(&part_r%d[%s], acc_r%d);\n", n->id, slot, n->id);
    }
    bprintf(out, "        __threadfence();\n"
                 "        last = atomicAdd(&flags[1], 1u) == gridDim.x - 1;\n"
                 "        if (last)\n            flags[1] = 0; /* every block has counted: ready for the next launch */\n    }\n"
                 "    __syncthreads();\n    if (last) {\n        __threadfence();\n");
    for (int i = 0; i < k->nnodes; i++) {
        const IrNode *n = k->nodes[i];
        if (!abi_staged_reduce(E->ir, k, n))
            continue;
        const char *T = emit_type_name(E, n->elem), *op = emit_op_name(E, n->op);
        const char *b = emit_buffer(E, n);
        bprintf(out, "        {\n            %s x = dpp_combine<%s, %s>(part_r%d, gridDim.x, %s_neutral(), warp_r%d);\n", T, T,
                op, n->id, op, n->id);
        bprintf(out, "            if (threadIdx.x == 0)\n                %s[0] = x;\n        }\n", b);
    }
    bprintf(out, "    }\n");
}

static void cuda_stage_decls(Emit *E, Buf *out, const IrKernel *k)
{
    for (int i = 0; i < k->nnodes; i++) {
        const IrNode *n = k->nodes[i];
        const char *T = emit_type_name(E, n->elem);
        if (abi_staged_reduce(E->ir, k, n))
            cuda_staged_decl(E, out, n);
        if (n == k->scan) {
            bprintf(out, "    __shared__ %s stage_s%d[DPP_PAD(DPP_THREADS * DPP_ITEMS)];\n", T, n->id);
            bprintf(out, "    __shared__ %s warp_s%d[DPP_WARPS + 1];\n", T, n->id);
            bprintf(out, "    __shared__ %s prefix_s%d;\n", T, n->id);
            bprintf(out, "    __shared__ %s carry_s%d[DPP_THREADS];\n", T, n->id);
        }
    }
}

/* The segment length, in a block of its own: what it defines (its lets)
 * may also be defined by the prologue. */
static void cuda_inner_extent(Buf *out, Buf *ext, const char *inner)
{
    bprintf(out, "    int64_t inner;\n    {\n");
    bappend(out, ext);
    bprintf(out, "        inner = (int64_t)(%s) < 0 ? 0 : (int64_t)(%s);\n    }\n", inner, inner);
}

/* Segments shared by threads, for a kernel whose segmented reduce can be
 * split (k->split): k<N>_part gives one element's value, k<N>_join finishes
 * a row from its partials in order.  k<N>_rows_warp gives each row a warp;
 * k<N>_rows gives each row one or more blocks, each a contiguous range of
 * per_block elements, the last block of a row to finish joining it.  Both
 * stage the values in shared memory and fold them in order, or, when the
 * operator commutes, fold them in registers. */
static void emit_rows_cuda(Emit *E, Buf *out, const IrKernel *k)
{
    const IrNode *r = k->split;
    const char *T = emit_type_name(E, r->elem), *op = emit_op_name(E, r->op);
    const char *chunk = fmt(E, "k%d_chunk", k->id);
    bprintf(out, "typedef struct { char unused; %s p%d; } %s;\n\n", T, r->id, chunk);
    emit_split(E, out, k, 1, chunk);
    emit_split(E, out, k, 2, chunk);
    /* the inner extent, from the host scalars */
    Buf ext = {0};
    Emit saved = *E;
    E->nscope = 0;
    E->cur = &ext;
    E->indent = 2;
    const char *inner = emit_expr(E, E->ir->axes[ir_find(E->ir, k->inner_axis)].extent);
    E->cur = saved.cur;
    E->indent = saved.indent;
    E->nscope = saved.nscope;
    const char *value = fmt(E, "{ %s c; k%d_part(row, a, a + 1, 0, A, (char *)&c, status, counts); v = c.p%d; }", chunk,
                            k->id, r->id);
    /* a warp per row */
    bprintf(out, "extern \"C\" __global__ void __launch_bounds__(DPP_THREADS) %s_rows_warp%s\n{\n",
            emit_kernel_name(E, k), cuda_params);
    bprintf(out, "    (void)per_block; (void)scratch; (void)flags; (void)states; (void)epoch;\n");
    emit_prologue(E, out);
    cuda_inner_extent(out, &ext, inner);
    bool commutes = abi_commutative_op(E->ir, r->op);
    bprintf(out, "    const int warp = threadIdx.x >> 5, lane = threadIdx.x & 31;\n"
                 "    const int64_t row = (int64_t)blockIdx.x * DPP_WARPS + warp;\n"
                 "    if (row >= total)\n        return;\n");
    bprintf(out, "    %s acc = %s_neutral();\n", T, op);
    /* with a commuting operator, one element's value folded into the
     * warp's (acc) or the block's (acc_r<N>) accumulator */
    Buf fold = {0}, fold_block = {0};
    bprintf(&fold, "                %s v;\n                %s\n                acc = %s(acc, v);\n", T, value, op);
    bprintf(&fold_block, "                %s v;\n                %s\n                acc_r%d = %s(acc_r%d, v);\n", T, value,
            r->id, op, r->id);
    if (commutes) {
        /* each lane folds its elements in registers, the warp its lanes at the end */
        bprintf(out, "    for (int64_t tile = 0; tile < inner; tile += 32 * DPP_ITEMS) {\n"
                     "        const int count = (int)(inner - tile < 32 * DPP_ITEMS ? inner - tile : 32 * DPP_ITEMS);\n");
        cuda_items_loop(out, &fold, "32",
                        "            const int slot = i * 32 + lane;\n"
                        "            const int64_t a = tile + slot;\n",
                        "slot");
        bprintf(out, "    }\n    acc = dpp_warp_reduce<%s, %s>(acc);\n", T, op);
    } else {
    bprintf(out, "    __shared__ %s stage[DPP_PAD(DPP_THREADS * DPP_ITEMS)];\n"
                 "    const int base = warp * 32 * DPP_ITEMS;\n", T);
    bprintf(out, "    for (int64_t tile = 0; tile < inner; tile += 32 * DPP_ITEMS) {\n"
                 "        for (int i = 0; i < DPP_ITEMS; i++) {\n"
                 "            const int slot = i * 32 + lane;\n"
                 "            const int64_t a = tile + slot;\n"
                 "            if (a < inner) {\n                %s v;\n                %s\n"
                 "                stage[DPP_PAD(base + slot)] = v;\n            }\n        }\n"
                 "        __syncwarp();\n", T, value);
    cuda_warp_fold(out, T, op, "stage", "base", "tile + idx < inner", "acc");
    bprintf(out, "        __syncwarp();\n    }\n");
    }
    bprintf(out, "    if (lane == 0) {\n        %s c;\n        c.p%d = acc;\n"
                 "        k%d_join(row, 1, A, (char *)&c, status, counts);\n    }\n}\n\n", chunk, r->id, k->id);
    /* blocks per row */
    bprintf(out, "extern \"C\" __global__ void __launch_bounds__(DPP_THREADS) %s_rows%s\n{\n", emit_kernel_name(E, k),
            cuda_params);
    emit_prologue(E, out);
    cuda_inner_extent(out, &ext, inner);
    bprintf(out, "    const int64_t parts = inner > 0 ? (inner + per_block - 1) / per_block : 1;\n"
                 "    const int64_t row = (int64_t)blockIdx.x / parts, part = (int64_t)blockIdx.x %% parts;\n"
                 "    const int64_t lo = part * per_block;\n"
                 "    const int64_t hi = lo + per_block < inner ? lo + per_block : inner;\n"
                 "    (void)total;\n");
    if (commutes) {
        /* in registers, as in the warp kernel; the block's threads at the end */
        bprintf(out, "    __shared__ %s warp_r%d[DPP_WARPS + 1];\n    %s acc_r%d = %s_neutral();\n", T, r->id, T, r->id, op);
        bprintf(out, "    for (int64_t tile = lo; tile < hi; tile += DPP_THREADS * DPP_ITEMS) {\n%s", cuda_tile_count);
        cuda_items_loop(out, &fold_block, "DPP_THREADS",
                        "            const int slot = i * DPP_THREADS + (int)threadIdx.x;\n"
                        "            const int64_t a = tile + slot;\n",
                        "slot");
        bprintf(out, "    }\n    acc_r%d = dpp_block_reduce<%s, %s>(acc_r%d, warp_r%d, %s_neutral());\n", r->id, T, op,
                r->id, r->id, op);
    } else {
    cuda_staged_decl(E, out, r);
    bprintf(out, "    for (int64_t tile = lo; tile < hi; tile += DPP_THREADS * DPP_ITEMS) {\n%s"
                 "        for (int i = 0; i < DPP_ITEMS; i++) {\n"
                 "            const int slot = i * DPP_THREADS + (int)threadIdx.x;\n"
                 "            const int64_t a = tile + slot;\n"
                 "            if (slot < count) {\n                %s v;\n                %s\n"
                 "                stage_r%d[DPP_PAD(slot)] = v;\n            }\n        }\n"
                 "        __syncthreads();\n", cuda_tile_count, T, value, r->id);
    cuda_fold_staged(E, out, r);
    bprintf(out, "    }\n");
    }
    bprintf(out, "    if (threadIdx.x != 0)\n        return;\n"
                 "    if (parts == 1) {\n        %s c;\n        c.p%d = acc_r%d;\n"
                 "        k%d_join(row, 1, A, (char *)&c, status, counts);\n        return;\n    }\n",
            chunk, r->id, r->id, k->id);
    bprintf(out, "    %s *chunks = (%s *)scratch + row * parts;\n"
                 "    chunks[part].p%d = acc_r%d;\n"
                 "    __threadfence();\n"
                 "    if (atomicAdd(&flags[2 + row], 1u) == parts - 1) {\n"
                 "        flags[2 + row] = 0; /* the row's parts have all counted */\n"
                 "        __threadfence();\n"
                 "        k%d_join(row, parts, A, (char *)chunks, status, counts);\n    }\n}\n\n",
            chunk, chunk, r->id, r->id, k->id);
    bfree(&ext);
    bfree(&fold);
    bfree(&fold_block);
}

/* ---- the toolbox's kernels (kernel_abi.h) ---- */

/* The kernel NAME_suffix (NAME when suffix is NULL) around code, with the
 * prologue of what its text used. */
static void cuda_wrap(Emit *E, Buf *out, const IrKernel *k, const char *suffix, const Buf *code)
{
    bprintf(out, "extern \"C\" __global__ void __launch_bounds__(DPP_THREADS) %s%s%s%s\n{\n", emit_kernel_name(E, k),
            suffix ? "_" : "", suffix ? suffix : "", cuda_params);
    bprintf(out, "    (void)per_block; (void)status; (void)scratch; (void)flags; (void)states; (void)epoch;\n");
    emit_prologue(E, out);
    bprintf(out, "    int64_t evaluated = 0, sampled = 0;\n    (void)sampled;\n");
    bappend(out, code);
    bprintf(out, "    DPP_FLUSH_COUNTS();\n}\n\n");
}

/* A reduce_by_index's or scatter's NAME_init over the result's elements:
 * the destination's element (and, for a scatter, no claim yet). */
static void cuda_hist_init(Emit *E, Buf *out, const IrKernel *k)
{
    const IrNode *n = k->hist;
    emit_reset_uses(E);
    Block *root = emit_begin_body(E, false, 2);
    E->base_indent = 2;
    line(E, "const int64_t %s = e;", emit_axis_var(E, n->axes[0]));
    const char *start = emit_expr(E, n->value->as.make.items[2]);
    line(E, "%s[e] = %s;", emit_buffer(E, n), start);
    if (n->kind == N_SCATTER)
        line(E, "((int64_t *)scratch)[e] = -1;");
    Buf code = {0};
    VecBody none = {0};
    cuda_elements_loop(E, &code, &root->body, &none);
    bfree(&root->body);
    cuda_wrap(E, out, k, "init", &code);
    bfree(&code);
}

/* A reduce_by_index's or scatter's kernels: NAME_init, a scatter's
 * NAME_claim, and NAME over the positions, whose reduce_by_index updates
 * a histogram of the block's own in shared memory when per_block != 0. */
static void cuda_hist_kernels(Emit *E, Buf *out, const IrKernel *k)
{
    const IrNode *n = k->hist;
    cuda_hist_init(E, out, k);
    VecBody none = {0};
    if (n->kind == N_SCATTER) {
        UpCtx up = {k, E->in_up};
        E->in_up[emit_node_pos(k, n)] = true;
        emit_mark_up_expr(n->value->as.make.items[0], &up);
        emit_reset_uses(E);
        Buf body = {0}, code = {0};
        cuda_body(E, k, true, &body, 2);
        cuda_elements_loop(E, &code, &body, &none);
        cuda_wrap(E, out, k, "claim", &code);
        bfree(&body);
        bfree(&code);
    }
    emit_reset_uses(E);
    Buf body = {0}, code = {0};
    E->hist_atomic = n->kind == N_HIST;
    E->hist_bins = n->kind == N_HIST;
    cuda_body(E, k, false, &body, 2);
    E->hist_atomic = E->hist_bins = false;
    if (n->kind == N_HIST) {
        const char *T = emit_type_name(E, n->elem), *m = emit_extent_var(E, n->axes[0]);
        const char *res = emit_buffer(E, n);
        bprintf(&code, "    extern __shared__ unsigned long long dpp_dynamic_shared[];\n"
                       "    %s *bins%d = per_block ? (%s *)dpp_dynamic_shared : %s;\n"
                       "    if (per_block) {\n"
                       "        for (int64_t j = threadIdx.x; j < %s; j += blockDim.x)\n"
                       "            bins%d[j] = %s_neutral();\n"
                       "        __syncthreads();\n    }\n",
                T, n->id, T, res, m, n->id, emit_op_name(E, n->op));
        cuda_elements_loop(E, &code, &body, &none);
        bprintf(&code, "    if (per_block) {\n        __syncthreads();\n"
                       "        for (int64_t j = threadIdx.x; j < %s; j += blockDim.x)\n            %s\n    }\n",
                m, emit_atomic_update(E, n, fmt(E, "&%s[j]", res), fmt(E, "bins%d[j]", n->id)));
    } else {
        cuda_elements_loop(E, &code, &body, &none);
    }
    cuda_wrap(E, out, k, NULL, &code);
    bfree(&body);
    bfree(&code);
}

/* A filter's or partition's kernel: one block a tile, taken in order; the
 * keeps and values staged (striped), each thread counts its own items
 * (blocked), the block scans the counts and the tile's total is carried by
 * decoupled look-back; the tile is compacted in place in shared memory
 * (the kept, then for a partition the others, each in order) and written
 * out.  A partition's NAME_count first adds the number kept into the word
 * after the tile states, where the others begin. */
static void cuda_filter_kernels(Emit *E, Buf *out, const IrKernel *k, const CudaKernelInfo *info)
{
    const IrNode *f = k->hist;
    const int id = f->id;
    bool stores = f->materialised;
    const char *T = emit_type_name(E, f->elem);
    VecBody none = {0};
    if (f->partition) {
        UpCtx up = {k, E->in_up};
        E->in_up[emit_node_pos(k, f)] = true;
        emit_mark_up_expr(f->value->as.make.items[0], &up);
        emit_reset_uses(E);
        Buf body = {0}, code = {0};
        cuda_body(E, k, true, &body, 2);
        bprintf(&code, "    long long kept = 0;\n    __shared__ long long warp_c[DPP_WARPS + 1];\n");
        cuda_elements_loop(E, &code, &body, &none);
        bprintf(&code, "    kept = dpp_block_reduce<long long, dpp_add_i64>(kept, warp_c, 0);\n"
                       "    if (threadIdx.x == 0 && kept)\n"
                       "        atomicAdd((unsigned long long *)(scratch + 16 * (size_t)per_block), (unsigned long long)kept);\n");
        cuda_wrap(E, out, k, "count", &code);
        bfree(&body);
        bfree(&code);
    }
    emit_reset_uses(E);
    Buf body = {0}, code = {0};
    E->filter_stage = true;
    cuda_body(E, k, false, &body, 4);
    E->filter_stage = false;
    if (stores)
        bprintf(&code, "    __shared__ %s stage_f%d[DPP_PAD(DPP_THREADS * DPP_ITEMS)];\n", T, id);
    bprintf(&code, "    __shared__ dpp_bool keep_f%d[DPP_THREADS * DPP_ITEMS];\n"
                   "    __shared__ long long warp_f%d[DPP_WARPS + 1];\n"
                   "    __shared__ long long prefix_f%d, kept_f%d;\n", id, id, id, id);
    bprintf(&code, "    long long *total_kept = (long long *)(scratch + 16 * (size_t)gridDim.x);\n%s"
                   "    /* the keeps and values, staged */\n    {\n", cuda_tile_ticket);
    cuda_tile_loop(E, &code, &body, NULL);
    bprintf(&code, "    }\n    __syncthreads();\n");
    bprintf(&code, "    long long c = 0;\n"
                   "#pragma unroll\n    for (int i = 0; i < DPP_ITEMS; i++) {\n"
                   "        const int idx = (int)threadIdx.x * DPP_ITEMS + i;\n"
                   "        if (idx < count)\n            c += keep_f%d[idx];\n    }\n"
                   "    long long aggregate;\n"
                   "    const long long before = dpp_block_exclusive_scan<long long, dpp_add_i64>(c, 0, warp_f%d, &aggregate);\n"
                   "    {\n        dpp_slot<long long> *agg = (dpp_slot<long long> *)scratch, *inc = agg + gridDim.x;\n"
                   "        if (threadIdx.x < 32) {\n"
                   "            const long long p = dpp_look_back<long long, dpp_add_i64>(agg, inc, states, epoch, tile_id, aggregate, 0);\n"
                   "            if (threadIdx.x == 0) {\n                prefix_f%d = p;\n                kept_f%d = aggregate;\n"
                   "            }\n        }\n    }\n    __syncthreads();\n"
                   "    const long long prefix = prefix_f%d, kept = kept_f%d;\n"
                   "    if (tile_id == gridDim.x - 1 && threadIdx.x == 0)\n        *total_kept = prefix + kept;\n",
            id, id, id, id, id, id);
    if (stores) {
        const char *res = emit_buffer(E, f);
        bprintf(&code, "    %s v[DPP_ITEMS];\n"
                       "#pragma unroll\n    for (int i = 0; i < DPP_ITEMS; i++) {\n"
                       "        const int idx = (int)threadIdx.x * DPP_ITEMS + i;\n"
                       "        if (idx < count)\n            v[i] = stage_f%d[DPP_PAD(idx)];\n    }\n"
                       "    __syncthreads();\n"
                       "    long long pos = before;\n"
                       "#pragma unroll\n    for (int i = 0; i < DPP_ITEMS; i++) {\n"
                       "        const int idx = (int)threadIdx.x * DPP_ITEMS + i;\n"
                       "        if (idx < count) {\n            const dpp_bool kk = keep_f%d[idx];\n",
                T, id, id);
        if (f->partition)
            bprintf(&code, "            stage_f%d[DPP_PAD(kk ? pos : kept + (idx - pos))] = v[i];\n", id);
        else
            bprintf(&code, "            if (kk)\n                stage_f%d[DPP_PAD(pos)] = v[i];\n", id);
        bprintf(&code, "            pos += kk;\n        }\n    }\n    __syncthreads();\n");
        if (f->partition)
            bprintf(&code, "    const long long others = *(volatile long long *)total_kept + (tile - prefix);\n"
                           "    for (int j = threadIdx.x; j < count; j += DPP_THREADS)\n"
                           "        %s[j < kept ? prefix + j : others + (j - kept)] = stage_f%d[DPP_PAD(j)];\n",
                    res, id);
        else
            bprintf(&code, "    for (int j = threadIdx.x; j < kept; j += DPP_THREADS)\n"
                           "        %s[prefix + j] = stage_f%d[DPP_PAD(j)];\n",
                    res, id);
    } else {
        bprintf(&code, "    (void)before;\n");
    }
    bprintf(out, "#undef DPP_ITEMS\n#define DPP_ITEMS %d\n", info->items);
    cuda_wrap(E, out, k, NULL, &code);
    bfree(&body);
    bfree(&code);
}

/* A sort's passes: the radix sort of prims.cuh for the element's type and
 * its key's (kernel_abi.h). */
static void cuda_sort_kernels(Emit *E, Buf *out, const IrKernel *k, const CudaKernelInfo *info)
{
    const IrNode *n = k->hist;
    const Type *key = n->elem->kind == T_TUPLE ? n->elem->fields[0] : n->elem;
    const char *T = emit_type_name(E, n->elem), *K = info->key_bytes == 8 ? "unsigned long long" : "unsigned";
    const char *name = emit_kernel_name(E, k);
    static const char *const keys[] = {[T_BOOL] = "bool", [T_U8] = "u8", [T_U16] = "u16", [T_I32] = "i32",
                                       [T_I64] = "i64", [T_F16] = "f16", [T_F32] = "f32", [T_F64] = "f64"};
    const char *fn = fmt(E, "dpp_key_%s", key->kind < sizeof keys / sizeof *keys && keys[key->kind] ? keys[key->kind] : "i32");
    bprintf(out, "extern \"C\" __global__ void __launch_bounds__(DPP_SORT_THREADS) %s_sort_hist(const %s *in, long long n, "
                 "unsigned long long *hist)\n{\n    dpp_sort_hist<%s, %s, %s, %d>(in, n, hist);\n}\n\n",
            name, T, T, K, fn, info->key_bytes);
    for (int wide = 0; wide < 2; wide++)
        bprintf(out, "extern \"C\" __global__ void __launch_bounds__(DPP_SORT_THREADS) %s_sort_pass%s(const %s *in, %s *out, "
                     "long long n, int shift, const unsigned long long *start, %s *tile_state, unsigned *ticket)\n{\n"
                     "    dpp_sort_pass<%s, %s, %s, %d, %s>(in, out, n, shift, start, tile_state, ticket);\n}\n\n",
                name, wide ? "64" : "", T, T, wide ? "unsigned long long" : "unsigned", T, K, fn, info->sort_items,
                wide ? "unsigned long long" : "unsigned");
}

void emit_kernel_cuda(Emit *E, Buf *out, const IrKernel *k)
{
    E->k = k;
    CudaKernelInfo info;
    cuda_kernel_info(E->ir, k, &info);
    emit_reset_uses(E);
    /* per node of the kernel: needed by a scan's up phase */
    bool *in_up = arena_alloc(E->ir->arena, sizeof(bool) * (size_t)(k->nnodes ? k->nnodes : 1));
    memset(in_up, 0, sizeof(bool) * (size_t)(k->nnodes ? k->nnodes : 1));
    E->in_up = in_up;
    if (info.shape == CUDA_HIST) {
        cuda_hist_kernels(E, out, k);
        return;
    }
    if (info.shape == CUDA_FILTER) {
        cuda_filter_kernels(E, out, k, &info);
        return;
    }
    Buf code = {0};
    if (info.shape == CUDA_ELEMENTS || info.shape == CUDA_SORT) {
        Buf body = {0};
        cuda_body(E, k, false, &body, 2);
        /* one element a thread where four would spread a warp's reads over
         * four times the memory: a segmented kernel's rows, a body's gathers */
        VecBody vec = {0};
        if (!k->split) {
            cuda_vec_body(E, k, false, &vec, 4, 4);
            if (E->vec_gathers) {
                bfree(&vec.body);
                vec = (VecBody){0};
            }
        }
        bprintf(&code, "    int64_t evaluated = 0, sampled = 0;\n    (void)sampled;\n");
        cuda_elements_loop(E, &code, &body, &vec);
        bfree(&body);
        bfree(&vec.body);
    } else if (info.shape == CUDA_REDUCE) {
        Buf body = {0};
        E->reduce_shape = true;
        cuda_body(E, k, false, &body, 4);
        bprintf(&code, "    int64_t evaluated = 0, sampled = 0;\n    (void)sampled;\n");
        cuda_stage_decls(E, &code, k);
        bool staged = false;
        for (int i = 0; i < k->nnodes; i++)
            staged |= abi_staged_reduce(E->ir, k, k->nodes[i]) && !abi_register_reduce(E->ir, k, k->nodes[i], true);
        bprintf(&code, "    const int64_t lo = (int64_t)blockIdx.x * per_block;\n"
                       "    const int64_t hi = lo + per_block < total ? lo + per_block : total;\n");
        if (staged) {
            /* per_block is a whole number of tiles: of warp tiles per warp */
            bprintf(&code, "    const int warp = threadIdx.x >> 5, lane = threadIdx.x & 31;\n"
                           "    const int64_t wlo = lo + warp * (per_block / DPP_WARPS);\n"
                           "    const int64_t whi = wlo + per_block / DPP_WARPS < hi ? wlo + per_block / DPP_WARPS : hi;\n"
                           "    for (int64_t tile = wlo; tile < whi; tile += 32 * DPP_ITEMS) {\n"
                           "        const int count = (int)(whi - tile < 32 * DPP_ITEMS ? whi - tile : 32 * DPP_ITEMS);\n");
            cuda_warp_tile_loop(&code, &body);
            bprintf(&code, "        __syncwarp();\n");
            cuda_fold_warp_tile(E, &code, k);
            bprintf(&code, "        __syncwarp();\n    }\n");
            cuda_join_warps(E, &code, k);
        } else {
            VecBody vec;
            cuda_vec_body(E, k, false, &vec, 4, info.items);
            bprintf(&code, "    for (int64_t tile = lo; tile < hi; tile += DPP_THREADS * DPP_ITEMS) {\n");
            bprintf(&code, "%s", cuda_tile_count);
            cuda_tile_loop(E, &code, &body, &vec);
            bprintf(&code, "    }\n");
            bfree(&vec.body);
        }
        for (int i = 0; i < k->nnodes; i++) {
            const IrNode *n = k->nodes[i];
            if (!abi_register_reduce(E->ir, k, n, true))
                continue;
            const char *T = emit_type_name(E, n->elem), *op = emit_op_name(E, n->op);
            bprintf(&code, "    acc_r%d = dpp_block_reduce<%s, %s>(acc_r%d, warp_r%d, %s_neutral());\n", n->id, T, op,
                    n->id, n->id, op);
        }
        E->reduce_shape = false;
        cuda_complete(E, &code, k, "blockIdx.x", 0);
        bfree(&body);
    } else {
        const IrNode *s = k->scan;
        const char *T = emit_type_name(E, s->elem), *op = emit_op_name(E, s->op);
        UpCtx up = {k, in_up};
        emit_mark_up_node(s, &up);
        Buf upb = {0}, runb = {0};
        cuda_body(E, k, true, &upb, 4);
        cuda_body(E, k, false, &runb, 4);
        VecBody upv, runv;
        cuda_vec_body(E, k, true, &upv, 4, info.items);
        cuda_vec_body(E, k, false, &runv, 4, info.items);
        bprintf(&code, "    int64_t evaluated = 0, sampled = 0;\n    (void)sampled;\n");
        cuda_stage_decls(E, &code, k);
        bprintf(&code, "%s    /* up: the scan's inputs, staged */\n    {\n", cuda_tile_ticket);
        cuda_tile_loop(E, &code, &upb, &upv);
        bprintf(&code, "    }\n    __syncthreads();\n");
        bprintf(&code, "    {\n        /* each thread scans its own items, the block its threads' totals */\n"
                       "        %s x = %s_neutral();\n", T, op);
        Buf local = {0};
        bprintf(&local, "                x = %s(x, stage_s%d[DPP_PAD(idx)]);\n"
                        "                stage_s%d[DPP_PAD(idx)] = x;\n", op, s->id, s->id);
        cuda_items_loop(&code, &local, "DPP_THREADS", "            const int idx = (int)threadIdx.x * DPP_ITEMS + i;\n",
                        "idx");
        bfree(&local);
        bprintf(&code, "        %s aggregate;\n"
                       "        const %s before = dpp_block_exclusive_scan<%s, %s>(x, %s_neutral(), warp_s%d, &aggregate);\n",
                T, T, T, op, op, s->id);
        bprintf(&code, "        dpp_slot<%s> *agg = (dpp_slot<%s> *)scratch, *inc = agg + gridDim.x;\n", T, T);
        bprintf(&code, "        if (threadIdx.x < 32) {\n"
                       "            const %s p = dpp_look_back<%s, %s>(agg, inc, states, epoch, tile_id, aggregate, %s_neutral());\n"
                       "            if (threadIdx.x == 0)\n                prefix_s%d = p;\n        }\n"
                       "        __syncthreads();\n"
                       "        /* what comes before each thread's items; the run phase adds it */\n"
                       "        carry_s%d[threadIdx.x] = %s(prefix_s%d, before);\n"
                       "        __syncthreads();\n    }\n",
                T, T, op, op, s->id, s->id, op, s->id);
        bprintf(&code, "    /* run: the scan's values and what reads them */\n    {\n");
        cuda_tile_loop(E, &code, &runb, &runv);
        bprintf(&code, "        __syncthreads();\n");
        cuda_fold_tile(E, &code, k);
        bprintf(&code, "    }\n");
        cuda_complete(E, &code, k, "tile_id", 2 * (int64_t)abi_slot_size(s->elem));
        bfree(&upb);
        bfree(&runb);
        bfree(&upv.body);
        bfree(&runv.body);
    }
    bprintf(&code, "    DPP_FLUSH_COUNTS();\n");
    bprintf(out, "#undef DPP_ITEMS\n#define DPP_ITEMS %d\n", info.items);
    bprintf(out, "extern \"C\" __global__ void __launch_bounds__(DPP_THREADS) %s%s\n{\n", emit_kernel_name(E, k),
            cuda_params);
    emit_prologue(E, out);
    bappend(out, &code);
    bprintf(out, "}\n\n");
    bfree(&code);
    if (k->split)
        emit_rows_cuda(E, out, k);
    if (info.shape == CUDA_SORT)
        cuda_sort_kernels(E, out, k, &info);
}

