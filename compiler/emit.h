/* emit.h: the kernel printer's private header, shared by emit.c (the
 * expression and loop-nest printer and the entry, emit_kernels), emit_c.c
 * (the C dialect's kernels) and emit_cuda.c (the CUDA dialect's).  The
 * contract with the runtime (names, parameters, slots, launch shapes) is
 * kernel_abi.h, not this.
 */
#ifndef DPP_EMIT_H
#define DPP_EMIT_H

#include "compiler.h"

#include <inttypes.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct {
    char *data;
    size_t len, cap;
} Buf;

/* Brackets an expression's C text may nest before it becomes a temporary
 * (emit_expr): well below clang's and NVRTC's limit of 256, with room for
 * the statement around it. */
#define EMIT_MAX_NESTING 48
/* Axes a gathered map's recomputation may stand in for at once (maps
 * recomputed inside maps recomputed at other indices). */
#define EMIT_MAX_OVERRIDES 64

/* Records an internal error (see Emit.internal_file) and gives the
 * placeholder value the code, discarded, goes on with. */
#define EMIT_INTERNAL(E, ...) emit_internal((E), __FILE__, __LINE__, __VA_ARGS__)

static inline void bvprintf(Buf *b, const char *fmt, va_list ap)
{
    va_list copy;
    va_copy(copy, ap);
    int n = vsnprintf(NULL, 0, fmt, copy);
    va_end(copy);
    if (n < 0)
        return;
    if (b->len + (size_t)n + 1 > b->cap) {
        size_t cap = b->cap ? b->cap : 256;
        while (cap < b->len + (size_t)n + 1)
            cap *= 2;
        char *grown = realloc(b->data, cap);
        if (!grown)
            dsl_out_of_memory();
        b->data = grown;
        b->cap = cap;
    }
    vsnprintf(b->data + b->len, (size_t)n + 1, fmt, ap);
    b->len += (size_t)n;
}

static inline void bprintf(Buf *b, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static inline void bprintf(Buf *b, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    bvprintf(b, fmt, ap);
    va_end(ap);
}

static inline void bappend(Buf *b, const Buf *src)
{
    if (src->len)
        bprintf(b, "%s", src->data);
}

static inline void bfree(Buf *b)
{
    free(b->data);
    *b = (Buf){0};
}

/* A loop's guard (emit_bounds.c): a comparison of a value non-decreasing
 * in the loop's index with an invariant, under which, once false, an
 * iteration computes the same whatever the index; the lets it is read
 * under; invariants that must be >= 0 (> 0 where strict) for it to be
 * monotone, checked when the loop runs. */
#define LOOP_GUARD_MAX_PRE 4
#define LOOP_GUARD_MAX_LETS 32
typedef struct {
    const IrExpr *guard;
    const IrExpr *pre[LOOP_GUARD_MAX_PRE];
    bool pre_strict[LOOP_GUARD_MAX_PRE];
    int npre;
    int nlets;
    int let_vars[LOOP_GUARD_MAX_LETS];
    const IrExpr *let_values[LOOP_GUARD_MAX_LETS];
} LoopGuard;

/* A C block being built: a loop of the nest, or an if branch. */
typedef struct {
    Buf decls; /* before the loop opens (accumulators) */
    Buf body;
    Buf post;  /* after it closes (stores of reductions) */
    int loop;  /* kernel loop, or -1 */
    int scope_mark;
    int early_reduce; /* node id of a reduce that may stop this loop early, or -1 */
    bool guarded;     /* the loop ends where its guard (emit_loop_guard) says its tail does nothing */
} Block;

typedef struct {
    const IrProgram *ir;
    Dialect dialect;
    bool debug;
    Buf types;
    int ntypes;
    const char **type_keys;
    const char **type_names;
    const Type **type_defs; /* the tuple type each of type_names names */
    /* the kernel being printed */
    const IrKernel *k;
    bool up;           /* printing the scan's up phase */
    bool reduce_shape; /* printing a CUDA reduce kernel (CUDA_REDUCE) */
    bool *in_up;       /* per kernel node: needed by the up phase */
    Block blocks[IR_MAX_AXES + 64];
    int depth;
    int *scope;        /* defined variables, innermost last */
    /* per variable: the value of the let whose body is being emitted; the
     * variable is defined where it is first used, so a let that only one
     * branch of an if reads is computed in that branch alone */
    const IrExpr **let_value;
    int nscope, scope_cap;
    int scope_floor;   /* variables below it are hidden (a recomputation's block) */
    bool *emitted;     /* per node id, in this phase */
    const char **recomputed; /* per node id: the name its element was recomputed
                                into for the recomputation being printed, or NULL */
    bool *uses_buffer; /* per node id */
    bool *uses_host;   /* per host slot: read by the kernel being printed */
    bool *uses_extent; /* per axis */
    int tmp;
    Buf *cur;          /* where statements go */
    int indent;
    int base_indent;   /* the indent of the element level; a loop of depth d is at base + d */
    int *var_depth;    /* per variable: the block depth it was defined at, while in scope */
    /* 0: a kernel phase; 1: k<N>_part, one piece of one segment; 2: k<N>_join */
    int mode;
    bool split_done;
    int *tex_slot;     /* CUDA with textures: per node id, its texture slot or -1 */
    /* while recomputing a gathered map: its axes stand for the indices */
    int noverride;
    int override_axis[EMIT_MAX_OVERRIDES];
    const char *override_expr[EMIT_MAX_OVERRIDES];
    /* the first internal error (a case fusion should have made impossible):
     * emit_kernels reports it with the compiler's file and line and returns
     * no code, instead of code computing a placeholder */
    const char *internal_file;
    int internal_line;
    char internal_what[200];
    /* printing a CUDA full tile's body whose elements move four at a time
     * (cuda_vec_body): a read of a node's element at e is vl<id>[i], a
     * store of one is vs<id>[i]; vec_bad when the body reads back what it
     * stores, which then cannot wait to be stored */
    bool vec, vec_bad;
    bool vec_gathers; /* the body reads memory elsewhere than at e (gathers, samples) */
    bool *vec_load, *vec_store; /* per node id */
    /* printing a STRAT_HIST kernel's phase over the positions: a
     * reduce_by_index's values go into the chunk's partial histogram, or
     * (hist_atomic) straight into the result by atomic updates; a scatter's
     * up phase claims indices, its run phase writes the winners */
    bool hist_atomic;
    /* a scatter's own phase: the task (chunk) writes the result's elements
     * [own_lo, own_hi) from every position, in order */
    bool hist_own;
    /* CUDA: a reduce_by_index's atomic updates go into bins<id> (the
     * block's histogram in shared memory or the result) */
    bool hist_bins;
    /* CUDA: a filter's keep and value go into its tile's stage
     * (keep_f<id>[slot], stage_f<id>[slot]) */
    bool filter_stage;
    /* C: a filter's run phase in blocks (emit_c.c): the element loop
     * computes each element's keep and value into the block's arrays
     * (fb_keep, fb_val), a loop with no dependence from one element to
     * the next, which LLVM can vectorise; a second loop writes the kept
     * ones at the chunk's offset */
    bool filter_block;
    /* C: printing a run phase whose elements go in packets of DPP_PACKET
     * SIMD lanes (emit_packet.c): gathers, samples and lookups in their
     * branch-free forms; each loop closed at the element level is recorded
     * (where its text lies in the element's body, whether a reduce may stop
     * it early), and packet_bad when the body has what packets cannot take */
    bool packet, packet_bad, packet_declined;
    bool packet_body; /* the function being opened holds packets: named NAME_p, not NAME_b (runtime/jit.c) */
    bool buffers_as_params; /* C: emit_prologue leaves the buffers to the function's parameters */
    /* C, outside debug mode: the places of the function's reads that
     * record an empty array in a bit of ix_w (dpp_index_c), in bit order */
    int64_t ix_where[64];
    int nix;
    /* in packets, printing the body of a loop over scalar state that is one
     * of the packet's loops (where an if may be skipped by the packet) */
    bool pk_loop_body;
    /* C dialect, one element at a time over several parallel axes: the
     * element's coordinates come from an odometer the loop advances, not
     * from divisions of e (emit_decode_parallel, emit_phase) */
    bool odometer;
    /* and, a map's elements (no order between them), the row's loop in two
     * versions (emit_c.c): an interior, where every read whose index is the
     * row's coordinate plus a constant (through lets and clamps against the
     * row's extent: j + 1, min(j + 1, w - 1), max(j - 1, 0)) is certainly in
     * range, reads at that index unchecked (`row_in` is 1: an affine address,
     * a contiguous vector load once LLVM vectorises), and the rest of the
     * row, checked as everywhere.  The interior is [row_lo, extent - row_hi)
     * along the row; row_used once a read took the form. */
    bool row_split, row_used;
    int64_t row_lo, row_hi;
    const char *pk_pred; /* in packets: where the code being printed would run in a single element
                            (the conditions of the ifs around it), or NULL: always */
    /* C dialect, a kernel phase: where an i32 division or remainder by an
     * invariant of the kernel (constants and host scalars) gets its divisor
     * made once, before the element loop (dpp_divisor_i32 in
     * prelude/common.h), or NULL: divided where it is used; the divisors
     * made so far, by the divisor's C text */
    Buf *hoist;
    int ndivisors;
    const char *divisor_text[16];
    int nthresholds; /* the same for comparisons' integer thresholds (dpp_threshold_*) */
    const char *threshold_text[16];
    int npacket_loops;
    struct {
        const Buf *buf; /* the text it lies in: the element's body, or it is not cut */
        size_t begin, end;
        int early;
    } packet_loops[64];
} Emit;

/* records the loop whose text lies in E->cur from begin to its end as one
 * of the packet's loops (emit_packet.c cuts the element's body there) */
static inline void emit_record_packet_loop(Emit *E, size_t begin, bool early)
{
    int i = E->npacket_loops++;
    E->packet_loops[i].buf = E->cur;
    E->packet_loops[i].begin = begin;
    E->packet_loops[i].end = E->cur->len;
    E->packet_loops[i].early = early;
}

static inline const char *fmt(Emit *E, const char *f, ...) __attribute__((format(printf, 2, 3)));
static inline const char *fmt(Emit *E, const char *f, ...)
{
    va_list ap;
    va_start(ap, f);
    char small[512];
    int n = vsnprintf(small, sizeof small, f, ap);
    va_end(ap);
    if (n < (int)sizeof small)
        return arena_strndup(E->ir->arena, small, (size_t)n);
    char *big = arena_alloc(E->ir->arena, (size_t)n + 1);
    va_start(ap, f);
    vsnprintf(big, (size_t)n + 1, f, ap);
    va_end(ap);
    return big;
}

static inline void line(Emit *E, const char *f, ...) __attribute__((format(printf, 2, 3)));
static inline void line(Emit *E, const char *f, ...)
{
    for (int i = 0; i < E->indent; i++)
        bprintf(E->cur, "    ");
    va_list ap;
    va_start(ap, f);
    bvprintf(E->cur, f, ap);
    va_end(ap);
    bprintf(E->cur, "\n");
}

/* ---- shared by the printers (emit_expr.c, emit.c) and the dialects (emit_c.c, emit_cuda.c) ---- */

typedef struct {
    const IrKernel *k;
    bool *in_up;
} UpCtx;

/* emit.c: a CUDA atomic update of *at by v with reduce_by_index n's operator */
const char *emit_atomic_update(Emit *E, const IrNode *n, const char *at, const char *v);

/* emit_expr.c: types, names, variables in scope, expressions, node values */
const char *emit_scalar_name(TypeKind k);
const char *emit_type_name(Emit *E, const Type *t);
const char *emit_buffer_name(Emit *E, const IrNode *n);
/* emit_expr.c: before kernel loop `loop` opens, the lets its maps bind
 * that do not vary in it, defined once */
void emit_hoist_loop_lets(Emit *E, int loop);
/* emit.c: the scalar leaves of a value of type t (a tuple's fields, a
 * vector's components, in order): their paths from the value (".f0.v[1]")
 * and types, at most max (-1 where there are more) */
#define EMIT_MAX_LEAVES 64
int emit_leaves(const Type *t, const char *prefix, const char **paths, const Type **types, int max, Emit *E);
const char *emit_axis_var(Emit *E, int axis);
const char *emit_extent_var(Emit *E, int axis);
const char *emit_linear(Emit *E, const IrNode *n, const char **idx, int count);
int emit_node_pos(const IrKernel *k, const IrNode *n);
bool emit_var_defined(Emit *E, int var);
void emit_define_var(Emit *E, int var);
/* a loop state updated in place and its next value share one buffer:
 * their pointers may not be restrict */
bool emit_updated_in_place(const IrProgram *ir, const IrNode *n);
const char *emit_expr(Emit *E, const IrExpr *e);
const char *emit_buffer(Emit *E, const IrNode *n);
const char *emit_op_name(Emit *E, const Decl *op);
const char *emit_host_name(Emit *E, int host);
/* the kernel's name (abi_kernel_name), which the runtime looks up */
const char *emit_kernel_name(Emit *E, const IrKernel *k);
const char *emit_var_name(Emit *E, int var);
bool emit_vec_element(Emit *E, const IrNode *n, int count, bool identity);
/* the user operators as functions, before the kernels */
void emit_ops(Emit *E, Buf *out);
/* one node of the kernel E->k, in the loop of the nest it is placed in */
void emit_node(Emit *E, const IrNode *n);
void emit_close_loop(Emit *E);
/* marks what the scan's up phase needs of node n and its producers */
void emit_mark_up_node(const IrNode *n, UpCtx *c);
/* marks what the nodes read in e, for the up phase */
void emit_mark_up_expr(const IrExpr *e, UpCtx *c);

/* host scalars, extents and buffer pointers the body uses */
void emit_prologue(Emit *E, Buf *out);
/* the lines that end a kernel function's body, to out: its counters and,
 * in C, its first read of an empty array (ix_w), if any */
void emit_c_flush(Emit *E, Buf *out);
/* forgets what the last kernel used, before printing the next */
void emit_reset_uses(Emit *E);
void emit_decode_parallel(Emit *E, const IrKernel *k);
void emit_nodes(Emit *E, const IrKernel *k, bool up);
Block *emit_begin_body(Emit *E, bool up, int indent);

/* emit_packet.c: whether kernel k's run phase may go in packets, and the
 * element loop of that phase in packets from the element body printed with
 * E->packet (false, and nothing printed, where it cannot) */
bool emit_packet_eligible(Emit *E, const IrKernel *k);
bool emit_packet_loop(Emit *E, Buf *out, const Buf *body);
/* emit_bounds.c: whether kernel loop `loop` of E->k has a guard that ends
 * it early (the loop's tail then does nothing, which the run checks) */
bool emit_loop_guard(Emit *E, int loop, LoopGuard *out);
/* the C dialect (emit_c.c) */
void emit_kernel_c(Emit *E, Buf *out, const IrKernel *k);
/* a segmented reduce's k<N>_part (mode 1) or k<N>_join (mode 2), both dialects */
void emit_split(Emit *E, Buf *out, const IrKernel *k, int mode, const char *chunk_type);
/* the CUDA dialect (emit_cuda.c) */
void emit_kernel_cuda(Emit *E, Buf *out, const IrKernel *k);

const char *emit_internal(Emit *E, const char *file, int line, const char *fmt, ...)
    __attribute__((format(printf, 4, 5)));

#endif
