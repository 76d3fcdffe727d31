/* kernel_abi.c: the decisions both the CUDA dialect and the runtime read
 * (kernel_abi.h): a kernel's name, its launch shape, the size of its
 * argument record and its texture slots.
 */
#include "compiler.h"

#include <stdio.h>
#include <stdlib.h>

#define CUDA_THREADS 256 /* a block's threads unless ir->options.cuda.threads says otherwise */
#define CUDA_STAGE_BYTES 36864 /* shared memory for the staged tiles of one block */
/* the most items a thread takes in a tile unless ir->options.cuda.items
 * says otherwise: 16 four-byte values, four 16-byte vector moves */
#define CUDA_ITEMS 16
/* a sort pass's block (one thread a digit) and the bytes of its tile */
#define CUDA_SORT_THREADS 256
#define CUDA_SORT_TILE_BYTES 16384
/* a staged tile is padded by one word in every 32 (DPP_PAD in prims.cuh:
 * no shared-memory bank conflicts), so it takes 33/32 of its values' bytes */
#define STAGE_PADDED(bytes) ((bytes) * 33 / 32 + 1)

size_t abi_slot_size(const Type *t) { return (ir_type_size(t) + 7) / 8 * 8; }

int abi_cuda_threads(const IrProgram *ir) { return ir->options.cuda.threads ? ir->options.cuda.threads : CUDA_THREADS; }

bool abi_staged_reduce(const IrProgram *ir, const IrKernel *k, const IrNode *n)
{
    return n->kind == N_REDUCE && abi_parallel_axis(ir, k, n->red_axis);
}

bool abi_commutative_op(const IrProgram *ir, const Decl *op)
{
    int i = ir_op_index(ir, op);
    return i >= 0 && ir->opinfo[i].commutative;
}

/* A reduce over a CUDA reduce kernel's whole range whose operator commutes:
 * each thread folds its own elements (one in every DPP_THREADS of each
 * tile) in registers across all of its block's tiles, and the block's
 * threads are combined once at the end.  Any other parallel reduce keeps
 * the order of its elements: it is staged in shared memory tile by tile. */
bool abi_register_reduce(const IrProgram *ir, const IrKernel *k, const IrNode *n, bool reduce_shape)
{
    return reduce_shape && abi_staged_reduce(ir, k, n) && abi_commutative_op(ir, n->op);
}

void cuda_kernel_info(const IrProgram *ir, const IrKernel *k, CudaKernelInfo *info)
{
    const int threads = abi_cuda_threads(ir);
    *info = (CudaKernelInfo){.shape = CUDA_ELEMENTS, .threads = threads, .items = 1};
    if (k->split) {
        /* segments shared by a warp or by blocks: items as for a staged reduce */
        size_t per_item = STAGE_PADDED(ir_type_size(k->split->elem) * (size_t)threads);
        int items = (int)(CUDA_STAGE_BYTES / per_item);
        info->split = true;
        info->items = items < 1 ? 1 : items > CUDA_ITEMS ? CUDA_ITEMS : items;
        info->chunk_bytes = (int64_t)ir_type_size(k->split->elem) + 16;
    }
    if (k->strategy == STRAT_HIST) {
        info->shape = CUDA_HIST;
        return;
    }
    if (k->strategy == STRAT_SORT) {
        const Type *elem = k->hist->elem;
        const Type *key = elem->kind == T_TUPLE ? elem->fields[0] : elem;
        info->shape = CUDA_SORT;
        info->key_bytes = (int)ir_type_size(key);
        info->sort_threads = CUDA_SORT_THREADS;
        /* 4096 elements a tile for 4-byte ones, so that the tile and its
         * ranks stay in registers and one block's shared memory */
        int items = (int)(CUDA_SORT_TILE_BYTES / ((size_t)CUDA_SORT_THREADS * ir_type_size(elem)));
        info->sort_items = items < 1 ? 1 : items > 16 ? 16 : items;
        return;
    }
    if (k->strategy == STRAT_FILTER) {
        /* the value and its keep staged, two 8-byte slots a tile */
        info->shape = CUDA_FILTER;
        size_t staged = (k->hist->materialised ? ir_type_size(k->hist->elem) : 0) + 1;
        info->slot_bytes = 16;
        int items = (int)(CUDA_STAGE_BYTES / STAGE_PADDED(staged * (size_t)threads));
        int most = ir->options.cuda.items ? ir->options.cuda.items : CUDA_ITEMS;
        info->items = items < 1 ? 1 : items > most ? most : items;
        return;
    }
    if (k->strategy != STRAT_REDUCE && k->strategy != STRAT_SCAN)
        return;
    info->shape = k->scan ? CUDA_SCAN : CUDA_REDUCE;
    size_t staged = 0;
    for (int i = 0; i < k->nnodes; i++) {
        const IrNode *n = k->nodes[i];
        if (abi_staged_reduce(ir, k, n)) {
            staged += ir_type_size(n->elem);
            info->slot_bytes += (int64_t)abi_slot_size(n->elem);
        }
        if (n == k->scan) {
            staged += ir_type_size(n->elem);
            info->slot_bytes += 2 * (int64_t)abi_slot_size(n->elem); /* aggregate, inclusive prefix */
        }
    }
    /* items per thread: as many as the shared memory allows, at most
     * CUDA_ITEMS or ir->options.cuda.items; above CUDA_ITEMS a multiple of 4
     * (the vector moves) */
    size_t per_item = STAGE_PADDED(staged * (size_t)threads);
    int items = (int)(CUDA_STAGE_BYTES / per_item), most = ir->options.cuda.items ? ir->options.cuda.items : CUDA_ITEMS;
    if (most > CUDA_ITEMS && items > CUDA_ITEMS)
        items = items / 4 * 4;
    info->items = items < 1 ? 1 : items > most ? most : items;
}

typedef struct {
    int *slot;
    int count;
} TexCtx;

static void mark_texture(const IrExpr *r, void *ctx)
{
    TexCtx *c = ctx;
    const IrNode *n = r->as.read.node;
    TypeKind k = n->elem->kind;
    /* the texture unit filters in float: f64 samples read memory */
    if (r->kind == X_SAMPLE && r->as.read.count == 0 && n->naxes == 3 && r->type->kind == T_F32 &&
        (k == T_F32 || k == T_F16 || k == T_U8 || k == T_U16) && c->slot[n->id] < 0)
        c->slot[n->id] = 0; /* numbered below, in node order */
}

int abi_texture_slots(const IrProgram *ir, int *slot_of_node)
{
    TexCtx c = {slot_of_node, 0};
    for (int i = 0; i < ir->nnodes; i++)
        slot_of_node[i] = -1;
    for (int i = 0; i < ir->nnodes; i++)
        if (ir->nodes[i]->value && ir->nodes[i]->kind != N_DEAD)
            ir_each_read(ir->nodes[i]->value, mark_texture, &c);
    for (int i = 0; i < ir->nnodes; i++)
        if (slot_of_node[i] >= 0)
            slot_of_node[i] = c.count++;
    return c.count;
}

size_t abi_args_size(const IrProgram *ir)
{
    size_t size = abi_textures_offset(ir);
    if (ir->options.texture) {
        int *slot = calloc((size_t)ir->nnodes + 1, sizeof(int));
        if (!slot)
            dsl_out_of_memory();
        size += ABI_POINTER_BYTES * (size_t)abi_texture_slots(ir, slot);
        free(slot);
    }
    return size;
}


bool abi_parallel_axis(const IrProgram *ir, const IrKernel *k, int axis)
{
    for (int i = 0; i < k->npar; i++)
        if (ir_find(ir, k->par[i]) == ir_find(ir, axis))
            return true;
    return false;
}


void abi_kernel_name(const IrProgram *ir, const IrKernel *k, const char *suffix, char out[ABI_NAME_BYTES])
{
    int32_t line = 0, col = 0;
    Range at = k->nnodes ? k->nodes[0]->range : ir->entry->range;
    if (ir->source && at.begin >= 0 && at.begin < ir->source->length)
        source_position(ir->source, at.begin, &line, &col);
    /* entry names are identifiers; a long one is cut so the name always fits */
    int n = snprintf(out, ABI_NAME_BYTES, "%.100s_L%d_k%d", ir->entry->name, (int)line, k->id);
    if (suffix && n > 0 && n < ABI_NAME_BYTES)
        snprintf(out + n, ABI_NAME_BYTES - (size_t)n, "_%s", suffix);
}

bool abi_atomic_elem(const Type *t)
{
    size_t size = ir_type_size(t);
    return size == ir_type_align(t) && (size == 1 || size == 2 || size == 4 || size == 8);
}
