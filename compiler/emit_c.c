/* emit_c.c: the C dialect's kernels, for the CPU target (Clang, ORC JIT).
 *
 * A kernel is NAME_run over a range of its parallel elements, with the
 * phases and records a reduction or scan over the whole thread pool needs
 * (kernel_abi.h says which).  Partial results are kept in DPP_LANES
 * independent accumulators per chunk, combined in order.
 */
#include "emit.h"

#include <ctype.h>
#include <string.h>

/* the elements of a filter's block (E->filter_block) */
#define FILTER_BLOCK 256

static const char *kernel_params =
    "(int64_t begin, int64_t end, int64_t chunk, const dpp_host *restrict S, void *const *restrict B, "
    "char *restrict scratch, int64_t *restrict status, int64_t *restrict counts)";

/* one element of a lane: its accumulators in, the element, out; then the
 * lane's and the element loop's closing braces */
static void lane_body(Buf *out, const Buf *in, const Buf *body, const Buf *lane_out)
{
    bappend(out, in);
    bprintf(out, "            {\n");
    bappend(out, body);
    bprintf(out, "            }\n");
    bappend(out, lane_out);
    bprintf(out, "        }\n    }\n");
}

/* A kernel function's opening and prologue.  Clang gives noalias to
 * restrict parameters only, never to restrict locals, and without it LLVM
 * cannot vectorise a loop that gathers from one buffer and stores into
 * another (it cannot bound a gather for a run-time overlap check).  So the
 * body is NAME_b, whose parameters are also the buffers the body uses
 * (restrict unless a loop updates one in place), and NAME itself, with
 * the runtime's signature PARAMS, passes them from B; *wrapper gets NAME's
 * text, printed after the body's closing brace.  NAME_b is not inlined:
 * the JIT's first inlining runs before mem2reg (runtime/jit.c), where the
 * parameters' noalias, turned into scopes, would not reach their loads. */
static void open_function(Emit *E, Buf *out, Buf *wrapper, const char *name, const char *params)
{
    const IrProgram *ir = E->ir;
    size_t plen = strlen(params);
    Buf args = {0};
    /* PARAMS' names: the identifier before each ',' and the final ')' */
    for (size_t i = 1; i < plen; i++) {
        if (params[i] != ',' && params[i] != ')')
            continue;
        size_t end = i, begin = i;
        while (begin > 0 && (isalnum((unsigned char)params[begin - 1]) || params[begin - 1] == '_'))
            begin--;
        bprintf(&args, "%s%.*s", args.len ? ", " : "", (int)(end - begin), params + begin);
    }
    /* a body with packets is NAME_p, any other NAME_b: the JIT gives only
     * the first its early inlining and scalar replacement (runtime/jit.c) */
    const char *suffix = E->packet_body ? "p" : "b";
    bprintf(out, "static __attribute__((noinline)) void %s_%s%.*s", name, suffix, (int)(plen - 1), params);
    for (int i = 0; i < ir->nnodes; i++) {
        if (!E->uses_buffer[i])
            continue;
        const char *T = emit_type_name(E, ir->nodes[i]->elem);
        bprintf(out, ", %s *%s%s", T, emit_updated_in_place(ir, ir->nodes[i]) ? "" : "restrict ",
                emit_buffer_name(E, ir->nodes[i]));
        bprintf(&args, ", (%s *)B[%d]", T, i);
    }
    bprintf(out, ")\n{\n");
    E->buffers_as_params = true;
    emit_prologue(E, out);
    E->buffers_as_params = false;
    bprintf(wrapper, "void %s%s\n{\n    %s_%s(%s);\n}\n\n", name, params, name, suffix, args.data ? args.data : "");
    bfree(&args);
}

/* The element loop over [start, stop), element e at first + (e - start)
 * along the row of extent `extent`, printed as the row's interior
 * [row_lo, extent - row_hi), where the reads along the row are unchecked
 * (row_in = 1), and the rest (row_in = 0), elements in any order (a map's);
 * false, printing nothing, where no read took that form */
static bool print_row_split(Emit *E, Buf *out, const Buf *body, const char *ind, const char *start, const char *stop,
                            const char *first, const char *extent)
{
    if (!E->row_used || !body->data || strstr(body->data, "break;"))
        return false;
    bprintf(out, "%sconst int64_t in_lo = %s >= %lld ? %s : %s + (%lld - %s);\n", ind, first, (long long)E->row_lo,
            start, start, (long long)E->row_lo, first);
    bprintf(out, "%sconst int64_t in_hi = %s + (%s - %lld - %s);\n", ind, start, extent, (long long)E->row_hi, first);
    bprintf(out, "%sconst int64_t i0 = in_lo < %s ? in_lo : %s;\n", ind, stop, stop);
    bprintf(out, "%sconst int64_t i1 = in_hi < i0 ? i0 : in_hi > %s ? %s : in_hi;\n", ind, stop, stop);
    bprintf(out, "%sfor (int64_t e = i0; e < i1; e++) {\n%s    const int row_in = 1;\n", ind, ind);
    bappend(out, body);
    bprintf(out, "%s}\n%sfor (int part = 0; part < 2; part++) {\n", ind, ind);
    bprintf(out, "%sconst int64_t p0 = part ? i1 : %s, p1 = part ? %s : i0;\n", ind, start, stop);
    bprintf(out, "%sfor (int64_t e = p0; e < p1; e++) {\n%s    const int row_in = 0;\n", ind, ind);
    bappend(out, body);
    bprintf(out, "%s}\n%s}\n", ind, ind);
    return true;
}

static void emit_phase(Emit *E, Buf *out, const IrKernel *k, bool up, const char *chunk_type, const char *name)
{
    const IrProgram *ir = E->ir;
    /* the run phase of a map with sequential work per element, in packets
     * of SIMD lanes where the body allows (emit_packet.c) */
    bool packet = !up && E->mode == 0 && !E->packet_declined && emit_packet_eligible(E, k);
    E->packet = packet;
    bool lanes = (up || k->strategy == STRAT_REDUCE) && k->strategy != STRAT_HIST;
    /* a filter writing what it keeps, one element at a time over one axis:
     * in blocks, the elements computed apart from the writing */
    E->filter_block = !up && !packet && E->mode == 0 && k->strategy == STRAT_FILTER && k->npar == 1 &&
                      k->hist->materialised && !k->hist->partition &&
                      emit_leaves(k->hist->elem, "", (const char *[EMIT_MAX_LEAVES]){0},
                                  (const Type *[EMIT_MAX_LEAVES]){0}, EMIT_MAX_LEAVES, E) > 0;
    E->odometer = !lanes && !packet && k->npar > 1;
    /* (not where the kernel loops inside its elements: there a read at the
     * row's coordinate is invariant in the loops, and the copy only costs) */
    E->row_split = !E->debug && !lanes && !packet && k->nloops == 0 &&
                   (k->strategy == STRAT_ELEMENTS || k->strategy == STRAT_SEGMENTS) &&
                   (E->odometer || (k->npar == 1 && !E->filter_block));
    E->row_used = false;
    E->row_lo = E->row_hi = 0;
    E->packet_bad = false;
    E->npacket_loops = 0;
    Block *root = emit_begin_body(E, up, 1);
    emit_reset_uses(E);
    Buf pre = {0}, post = {0};
    E->cur = &pre;
    line(E, "%s *chunks = (%s *)scratch;", chunk_type, chunk_type);
    line(E, "(void)chunks;");
    line(E, "int64_t evaluated = 0, sampled = 0, ix_w = 0;");
    line(E, "(void)sampled, (void)ix_w;");
    /* Accumulating over the whole range (a reduce, a scan's totals), the
     * chunk is cut into LANES contiguous pieces walked side by side: as
     * many independent chains of the operator, combined in order at the
     * end, so the order of a non-commutative operator is kept. */
    /* When every accumulator's operator commutes (a sum, a max), the lanes
     * take consecutive elements instead (lane j: begin + 8 i + j): a map
     * stored beside the reduce writes one contiguous stream, and the loop
     * over the lanes vectorises, the lanes' accumulators one vector; the
     * order of a non-commutative operator needs the contiguous pieces. */
    bool interleaved = lanes && !up && k->strategy == STRAT_REDUCE;
    for (int i = 0; interleaved && i < k->nnodes; i++) {
        const IrNode *n = k->nodes[i];
        if (n->kind == N_REDUCE && abi_parallel_axis(ir, k, n->red_axis) && !abi_commutative_op(ir, n->op))
            interleaved = false;
    }
    if (k->strategy == STRAT_FILTER && up)
        line(E, "int64_t kept = 0;");
    if (k->strategy == STRAT_FILTER && !up) {
        line(E, "int64_t off_kept = chunks[chunk].offset, off_other = begin - off_kept;");
        line(E, "const int64_t total_kept = chunks[chunk].total;");
        line(E, "(void)off_other, (void)total_kept;");
    }
    if (E->hist_own)
        line(E, "const int64_t own_lo = ((const int64_t *)scratch)[2 * chunk], own_hi = ((const int64_t *)scratch)[2 * chunk + 1];");
    if (k->hist && k->hist->kind == N_HIST && !E->hist_atomic) {
        /* this chunk's partial histogram, from the operator's neutral element */
        const IrNode *h = k->hist;
        const char *T = emit_type_name(E, h->elem), *m = emit_extent_var(E, h->axes[0]);
        line(E, "%s *restrict part = (%s *)scratch + chunk * %s;", T, T, m);
        line(E, "for (int64_t j = 0; j < %s; j++)", m);
        line(E, "    part[j] = %s_neutral();", emit_op_name(E, h->op));
    }
    for (int i = 0; i < k->nnodes; i++) {
        const IrNode *n = k->nodes[i];
        if (up && !E->in_up[i])
            continue;
        const char *T = emit_type_name(E, n->elem);
        bool acc = (n->kind == N_REDUCE && abi_parallel_axis(ir, k, n->red_axis)) || (up && n == k->scan);
        char c = n->kind == N_REDUCE ? 'r' : 's';
        if (acc && lanes) {
            line(E, "%s %c%d_l[DPP_LANES];", T, c, n->id);
            line(E, "for (int j = 0; j < DPP_LANES; j++)");
            line(E, "    %c%d_l[j] = %s_neutral();", c, n->id, emit_op_name(E, n->op));
        } else if (n->kind == N_REDUCE && abi_parallel_axis(ir, k, n->red_axis)) {
            line(E, "%s r%d = %s_neutral();", T, n->id, emit_op_name(E, n->op));
        } else if (n == k->scan) {
            line(E, "%s s%d = %s;", T, n->id, up ? fmt(E, "%s_neutral()", emit_op_name(E, n->op)) : "chunks[chunk].carry");
        }
    }
    E->cur = &root->body;
    E->indent = 2;
    E->hoist = &pre;
    E->ndivisors = 0;
    E->nthresholds = 0;
    emit_nodes(E, k, up);
    E->hoist = NULL;
    E->cur = &post;
    E->indent = 1;
    Buf lane_in = {0}, lane_out = {0};
    for (int i = 0; lanes && i < k->nnodes; i++) {
        const IrNode *n = k->nodes[i];
        if (up && !E->in_up[i])
            continue;
        bool acc = (n->kind == N_REDUCE && abi_parallel_axis(ir, k, n->red_axis)) || (up && n == k->scan);
        if (!acc)
            continue;
        char c = n->kind == N_REDUCE ? 'r' : 's';
        const char *T = emit_type_name(E, n->elem);
        bprintf(&lane_in, "            %s %c%d = %c%d_l[j];\n", T, c, n->id, c, n->id);
        bprintf(&lane_out, "            %c%d_l[j] = %c%d;\n", c, n->id, c, n->id);
        line(E, "%s %c%d = %c%d_l[0];", T, c, n->id, c, n->id);
        line(E, "for (int j = 1; j < DPP_LANES; j++)");
        line(E, "    %c%d = %s(%c%d, %c%d_l[j]);", c, n->id, emit_op_name(E, n->op), c, n->id, c, n->id);
    }
    for (int i = 0; i < k->nnodes; i++) {
        const IrNode *n = k->nodes[i];
        if (up && !E->in_up[i])
            continue;
        if (!up && n->kind == N_REDUCE && abi_parallel_axis(ir, k, n->red_axis))
            line(E, "chunks[chunk].r%d = r%d;", n->id, n->id);
        if (up && n == k->scan)
            line(E, "chunks[chunk].total = s%d;", n->id);
    }
    if (k->strategy == STRAT_FILTER && up)
        line(E, "chunks[chunk].kept = kept;");
    if (k->strategy == STRAT_FILTER && !up) /* for the runtime's compaction of a one-pass filter */
        line(E, "chunks[chunk].kept = off_kept - chunks[chunk].offset;");
    emit_c_flush(E, E->cur);
    Buf packets = {0};
    if (packet && !emit_packet_loop(E, &packets, &root->body)) {
        /* declined: the phase again, one element at a time */
        bfree(&packets);
        bfree(&lane_in);
        bfree(&lane_out);
        bfree(&pre);
        bfree(&post);
        bfree(&root->body);
        E->packet = false;
        E->packet_declined = true;
        emit_phase(E, out, k, up, chunk_type, name);
        E->packet_declined = false;
        return;
    }
    E->packet = false;
    Buf wrapper = {0};
    if (E->row_split && E->row_used && k->npar == 1)
        (void)emit_extent_var(E, k->par[0]); /* the interior's bound: declared in the prologue */
    E->packet_body = packet;
    open_function(E, out, &wrapper, fmt(E, "%s_%s", emit_kernel_name(E, k), name), kernel_params);
    E->packet_body = false;
    bappend(out, &pre);
    if (interleaved) {
        /* whole groups of DPP_LANES (8) elements, a vector each; then the
         * rest, one element a lane.  (Not unroll(disable), as packets'
         * lanes are: a short body's lane loop LLVM unrolls and then
         * vectorises the loop over the groups, with the accumulators in
         * registers, a sum of floats twice as fast, an integer max 2.2x;
         * a long one's lanes it vectorises as before, and the vector loop
         * of one step it may then unroll, where the pragma would keep it a
         * loop whose accumulators go through memory at every step) */
        bprintf(out, "    const int64_t full = begin + (end - begin) / DPP_LANES * DPP_LANES;\n");
        for (int rest = 0; rest < 2; rest++) {
            if (rest)
                bprintf(out, "    for (int64_t e0 = full; e0 < end; e0 += DPP_LANES) {\n"
                             "        for (int j = 0; j < (int)(end - e0); j++) {\n");
            else
                bprintf(out, "    for (int64_t e0 = begin; e0 < full; e0 += DPP_LANES) {\n"
                             "        _Pragma(\"clang loop vectorize(enable) vectorize_width(8)\")\n"
                             "        for (int j = 0; j < DPP_LANES; j++) {\n");
            bprintf(out, "            const int64_t e = e0 + j;\n");
            lane_body(out, &lane_in, &root->body, &lane_out);
        }
    } else if (lanes) {
        bprintf(out, "    const int64_t sub = (end - begin + DPP_LANES - 1) / DPP_LANES;\n");
        bprintf(out, "    for (int64_t i = 0; i < sub; i++) {\n");
        bprintf(out, "        for (int j = 0; j < DPP_LANES; j++) {\n");
        bprintf(out, "            const int64_t e = begin + j * sub + i;\n");
        bprintf(out, "            if (e >= end)\n                continue;\n");
        lane_body(out, &lane_in, &root->body, &lane_out);
    } else if (packet) {
        bappend(out, &packets);
    } else if (k->npar == 0 && k->strategy == STRAT_ELEMENTS) {
        /* one element, so no loop: LLVM's loop passes (LICM) take time
         * quadratic in the body of a loop whose whole body is invariant
         * (20,000 lets: 33 s); do-while (0) keeps continue and break meaning
         * what they mean in the loop */
        bprintf(out, "    do {\n        const int64_t e = begin;\n        if (e >= end)\n            break;\n");
        bappend(out, &root->body);
        bprintf(out, "    } while (0);\n");
    } else if (E->odometer) {
        /* the coordinates of begin, then a row at a time: an inner loop over
         * the last axis (from begin's coordinate in the first row), the
         * outer coordinates advanced by a carry after each row.  No
         * division per element, and the row's loop is a counted loop over
         * neighbouring elements, which LLVM may vectorise (contiguous loads
         * and stores along the row) */
        const int last = k->npar - 1;
        const char *la = emit_axis_var(E, k->par[last]), *ln = emit_extent_var(E, k->par[last]);
        for (int d = 0; d < k->npar; d++)
            bprintf(out, "    int64_t o_%s = 0;\n", emit_axis_var(E, k->par[d]));
        bprintf(out, "    if (begin < end) {\n        int64_t rest = begin;\n");
        for (int d = last; d >= 0; d--) {
            const char *a = emit_axis_var(E, k->par[d]), *n = emit_extent_var(E, k->par[d]);
            if (d == 0)
                bprintf(out, "        o_%s = rest;\n", a);
            else
                bprintf(out, "        o_%s = rest %% %s;\n        rest /= %s;\n", a, n, n);
        }
        bprintf(out, "    }\n    for (int64_t e_row = begin; e_row < end;) {\n");
        bprintf(out, "        const int64_t e_stop = end - e_row < %s - o_%s ? end : e_row + (%s - o_%s);\n", ln, la, ln, la);
        bprintf(out, "        const int64_t row_first = o_%s;\n", la);
        if (!print_row_split(E, out, &root->body, "        ", "e_row", "e_stop", "row_first", ln)) {
            bprintf(out, "        for (int64_t e = e_row; e < e_stop; e++) {\n");
            bappend(out, &root->body);
            bprintf(out, "        }\n");
        }
        bprintf(out, "        e_row = e_stop;\n        o_%s = 0;\n", la);
        Buf carry = {0};
        for (int d = last - 1; d >= 1; d--) {
            const char *a = emit_axis_var(E, k->par[d]);
            bprintf(&carry, "%*sif (++o_%s == %s) {\n%*so_%s = 0;\n", 8 + 4 * (last - 1 - d), "", a,
                    emit_extent_var(E, k->par[d]), 12 + 4 * (last - 1 - d), "", a);
        }
        bprintf(&carry, "%*s++o_%s;\n", 8 + 4 * (last - 1), "", emit_axis_var(E, k->par[0]));
        for (int d = 1; d < last; d++)
            bprintf(&carry, "%*s}\n", 8 + 4 * (last - 1 - d), "");
        bappend(out, &carry);
        bfree(&carry);
        bprintf(out, "    }\n");
    } else if (E->filter_block) {
        /* blocks of FILTER_BLOCK elements: their keeps and values computed
         * into the block's arrays (no dependence between elements: LLVM
         * may vectorise the loop), then the kept ones written at the
         * chunk's offset, each a store at a chosen place and no branch (a
         * predicate that keeps half at random would mispredict every other
         * element) */
        const IrNode *f = k->hist;
        const char *T = emit_type_name(E, f->elem);
        const char *paths[EMIT_MAX_LEAVES];
        const Type *types[EMIT_MAX_LEAVES];
        int count = emit_leaves(f->elem, "", paths, types, EMIT_MAX_LEAVES, E);
        bprintf(out, "    dpp_bool fb_keep[%d];\n    %s fb_sink;\n", FILTER_BLOCK, T);
        for (int i = 0; i < count; i++) /* a value's leaves apart: LLVM does not vectorise a struct's store */
            bprintf(out, "    %s fb_val%d[%d];\n", emit_type_name(E, types[i]), i, FILTER_BLOCK);
        bprintf(out, "    for (int64_t fb_begin = begin; fb_begin < end; fb_begin += %d) {\n", FILTER_BLOCK);
        bprintf(out, "        const int64_t fb_end = end - fb_begin < %d ? end : fb_begin + %d;\n", FILTER_BLOCK,
                FILTER_BLOCK);
        bprintf(out, "    _Pragma(\"clang loop vectorize(enable)\")\n    for (int64_t e = fb_begin; e < fb_end; e++) {\n");
        bappend(out, &root->body);
        bprintf(out, "    }\n");
        bprintf(out, "        for (int64_t q = 0; q < fb_end - fb_begin; q++) {\n"
                     "            %s *const fb_at = fb_keep[q] ? &%s[off_kept] : &fb_sink;\n", T, emit_buffer(E, f));
        for (int i = 0; i < count; i++)
            bprintf(out, "            (*fb_at)%s = fb_val%d[q];\n", paths[i], i);
        bprintf(out, "            off_kept += fb_keep[q];\n        }\n    }\n");
    } else if (k->npar == 1 && E->row_split &&
               print_row_split(E, out, &root->body, "    ", "begin", "end", "begin", emit_extent_var(E, k->par[0]))) {
        /* one axis: the element's index e is its coordinate */
    } else {
        bprintf(out, "    for (int64_t e = begin; e < end; e++) {\n");
        bappend(out, &root->body);
        bprintf(out, "    }\n");
    }
    E->odometer = false;
    E->row_split = false;
    E->filter_block = false;
    bfree(&packets);
    bfree(&lane_in);
    bfree(&lane_out);
    bappend(out, &post);
    bprintf(out, "}\n\n");
    bappend(out, &wrapper);
    bfree(&wrapper);
    bfree(&pre);
    bfree(&post);
    bfree(&root->body);
}

/* A segment split over the pool: k<N>_part folds [begin, end) of the
 * segment axis for one row into its chunk's partial; k<N>_join combines the
 * partials in chunk order and finishes the row. */
void emit_split(Emit *E, Buf *out, const IrKernel *k, int mode, const char *chunk_type)
{
    const IrNode *r = k->split;
    Block *root = emit_begin_body(E, false, 1);
    E->mode = mode;
    E->split_done = false;
    emit_reset_uses(E);
    line(E, "%s *chunks = (%s *)scratch;", chunk_type, chunk_type);
    line(E, "(void)chunks;");
    line(E, "int64_t evaluated = 0, sampled = 0%s;", E->dialect == DIALECT_C ? ", ix_w = 0" : "");
    line(E, "(void)sampled%s;", E->dialect == DIALECT_C ? ", (void)ix_w" : "");
    line(E, "const int64_t e = row;");
    emit_decode_parallel(E, k);
    if (mode == 2) {
        const char *T = emit_type_name(E, r->elem), *opn = emit_op_name(E, r->op);
        line(E, "%s r%d = %s_neutral();", T, r->id, opn);
        line(E, "for (int64_t c = 0; c < nchunks; c++)");
        line(E, "    r%d = %s(r%d, chunks[c].p%d);", r->id, opn, r->id, r->id);
        E->emitted[r->id] = true;
    }
    for (int i = 0; i < k->nnodes; i++)
        emit_node(E, k->nodes[i]);
    while (E->depth > 0)
        emit_close_loop(E);
    E->cur = &root->body;
    E->indent = 1;
    emit_c_flush(E, E->cur);
    if (E->dialect == DIALECT_CUDA && mode == 1)
        bprintf(out, "DPP_FN void k%d_part(int64_t row, int64_t begin, int64_t end, int64_t chunk, const dpp_args &A, "
                     "char *scratch, long long *status, long long *counts)\n{\n", k->id);
    else if (E->dialect == DIALECT_CUDA)
        bprintf(out, "DPP_FN void k%d_join(int64_t row, int64_t nchunks, const dpp_args &A, char *scratch, "
                     "long long *status, long long *counts)\n{\n", k->id);
    Buf wrapper = {0};
    if (E->dialect == DIALECT_C && mode == 1)
        open_function(E, out, &wrapper, fmt(E, "%s_part", emit_kernel_name(E, k)),
                      "(int64_t row, int64_t begin, int64_t end, int64_t chunk, const dpp_host *restrict S, "
                      "void *const *restrict B, char *restrict scratch, int64_t *restrict status, "
                      "int64_t *restrict counts)");
    else if (E->dialect == DIALECT_C)
        open_function(E, out, &wrapper, fmt(E, "%s_join", emit_kernel_name(E, k)),
                      "(int64_t row, int64_t nchunks, const dpp_host *restrict S, void *const *restrict B, "
                      "char *restrict scratch, int64_t *restrict status, int64_t *restrict counts)");
    else
        emit_prologue(E, out);
    bappend(out, &root->body);
    bprintf(out, "}\n\n");
    bappend(out, &wrapper);
    bfree(&wrapper);
    bfree(&root->body);
    E->mode = 0;
}

/* A reduce_by_index's or scatter's phase over the result's elements
 * [begin, end): init starts the result from the destination (and a
 * scatter's claims from none), merge combines the destination's element
 * with the chunks' partial histograms in chunk order (chunk: their count). */
static void emit_bins_phase(Emit *E, Buf *out, const IrKernel *k, bool merge)
{
    const IrNode *n = k->hist;
    Block *root = emit_begin_body(E, false, 2);
    emit_reset_uses(E);
    E->base_indent = 2;
    const char *T = emit_type_name(E, n->elem), *m = emit_extent_var(E, n->axes[0]);
    line(E, "const int64_t %s = e;", emit_axis_var(E, n->axes[0]));
    const char *start = emit_expr(E, n->value->as.make.items[2]);
    const char *res = emit_buffer(E, n);
    if (merge) {
        const char *opn = emit_op_name(E, n->op);
        line(E, "%s acc = %s;", T, start);
        line(E, "for (int64_t c = 0; c < chunk; c++)");
        line(E, "    acc = %s(acc, parts[c * %s + e]);", opn, m);
        line(E, "%s[e] = acc;", res);
    } else {
        line(E, "%s[e] = %s;", res, start);
    }
    Buf wrapper = {0};
    open_function(E, out, &wrapper, fmt(E, "%s_%s", emit_kernel_name(E, k), merge ? "merge" : "init"), kernel_params);
    bprintf(out, "    int64_t evaluated = 0, sampled = 0, ix_w = 0;\n    (void)sampled, (void)ix_w;\n");
    if (merge)
        bprintf(out, "    const %s *parts = (const %s *)scratch;\n", T, T);
    bprintf(out, "    for (int64_t e = begin; e < end; e++) {\n");
    bappend(out, &root->body);
    bprintf(out, "    }\n");
    emit_c_flush(E, out);
    bprintf(out, "}\n\n");
    bappend(out, &wrapper);
    bfree(&wrapper);
    bfree(&root->body);
}

/* The phases of a kernel with a reduce_by_index or scatter besides its run
 * phase (kernel_abi.h): a scatter's claim (only what the index needs) and
 * init; a reduce_by_index's init, merge and, for elements updated
 * atomically, atomic. */
static void emit_hist_phases(Emit *E, Buf *out, const IrKernel *k, const char *chunk_type, bool *in_up)
{
    const IrNode *n = k->hist;
    emit_bins_phase(E, out, k, false);
    if (n->kind == N_SCATTER) {
        UpCtx up = {k, in_up};
        in_up[emit_node_pos(k, n)] = true;
        emit_mark_up_expr(n->value->as.make.items[0], &up);
        emit_phase(E, out, k, true, chunk_type, "claim");
        /* owner-computes, when no other value of the kernel is stored (each
         * task computes the kernel's values at every position) */
        bool alone = true;
        for (int i = 0; i < k->nnodes; i++)
            alone &= k->nodes[i] == n || !k->nodes[i]->materialised;
        if (alone) {
            E->hist_own = true;
            emit_phase(E, out, k, false, chunk_type, "own");
            E->hist_own = false;
        }
        return;
    }
    emit_bins_phase(E, out, k, true);
    if (abi_atomic_elem(n->elem)) {
        E->hist_atomic = true;
        emit_phase(E, out, k, false, chunk_type, "atomic");
        E->hist_atomic = false;
    }
}

void emit_kernel_c(Emit *E, Buf *out, const IrKernel *k)
{
    const IrProgram *ir = E->ir;
    E->k = k;
    /* per-chunk scratch: partial reductions, the scan's total and carry */
    const char *chunk_type = fmt(E, "k%d_chunk", k->id);
    Buf chunk = {0};
    bprintf(&chunk, "typedef struct {\n");
    if (k->strategy == STRAT_FILTER) /* first, where the runtime reads and writes them (kernel_abi.h) */
        bprintf(&chunk, "    int64_t kept, offset, total;\n");
    bprintf(&chunk, "    char unused;\n");
    for (int i = 0; i < k->nnodes; i++) {
        const IrNode *n = k->nodes[i];
        if (n->kind == N_REDUCE && abi_parallel_axis(ir, k, n->red_axis))
            bprintf(&chunk, "    %s r%d;\n", emit_type_name(E, n->elem), n->id);
        if (n == k->scan)
            bprintf(&chunk, "    %s total, carry;\n", emit_type_name(E, n->elem));
        if (n == k->split)
            bprintf(&chunk, "    %s p%d;\n", emit_type_name(E, n->elem), n->id);
    }
    bprintf(&chunk, "} %s;\n\n", chunk_type);
    bappend(out, &chunk);
    bfree(&chunk);
    bprintf(out, "int64_t %s_scratch(void) { return (int64_t)sizeof(%s); }\n\n", emit_kernel_name(E, k), chunk_type);
    /* per node of the kernel: needed by a scan's up phase */
    bool *in_up = arena_alloc(E->ir->arena, sizeof(bool) * (size_t)(k->nnodes ? k->nnodes : 1));
    memset(in_up, 0, sizeof(bool) * (size_t)(k->nnodes ? k->nnodes : 1));
    E->in_up = in_up;
    if (k->scan) {
        UpCtx up = {k, in_up};
        emit_mark_up_node(k->scan, &up);
        emit_phase(E, out, k, true, chunk_type, "up");
        const char *T = emit_type_name(E, k->scan->elem);
        const char *opn = emit_op_name(E, k->scan->op);
        /* carries for chunks [first, first + count), continuing from the chunk before */
        bprintf(out, "void %s_mid(int64_t first, int64_t count, char *scratch)\n{\n", emit_kernel_name(E, k));
        bprintf(out, "    %s *chunks = (%s *)scratch;\n", chunk_type, chunk_type);
        bprintf(out, "    %s carry = first > 0 ? %s(chunks[first - 1].carry, chunks[first - 1].total) : %s_neutral();\n",
                T, opn, opn);
        bprintf(out, "    for (int64_t c = first; c < first + count; c++) {\n        chunks[c].carry = carry;\n"
                     "        carry = %s(carry, chunks[c].total);\n    }\n}\n\n", opn);
    }
    if (k->strategy == STRAT_HIST)
        emit_hist_phases(E, out, k, chunk_type, in_up);
    if (k->strategy == STRAT_FILTER) {
        UpCtx up = {k, in_up};
        in_up[emit_node_pos(k, k->hist)] = true;
        emit_mark_up_expr(k->hist->value->as.make.items[0], &up);
        emit_phase(E, out, k, true, chunk_type, "count");
    }
    emit_phase(E, out, k, false, chunk_type, "run");
    if (k->split) {
        emit_split(E, out, k, 1, chunk_type);
        emit_split(E, out, k, 2, chunk_type);
    }
    bprintf(out, "void %s_finish(int64_t nchunks, void *const *restrict B, char *scratch)\n{\n", emit_kernel_name(E, k));
    bprintf(out, "    %s *chunks = (%s *)scratch;\n    (void)chunks;\n", chunk_type, chunk_type);
    for (int i = 0; i < k->nnodes; i++) {
        const IrNode *n = k->nodes[i];
        if (!(n->kind == N_REDUCE && abi_parallel_axis(ir, k, n->red_axis)))
            continue;
        const char *T = emit_type_name(E, n->elem);
        const char *opn = emit_op_name(E, n->op);
        bprintf(out, "    {\n        %s acc = %s_neutral();\n", T, opn);
        bprintf(out, "        for (int64_t c = 0; c < nchunks; c++)\n            acc = %s(acc, chunks[c].r%d);\n", opn,
                n->id);
        bprintf(out, "        ((%s *)B[%d])[0] = acc;\n    }\n", T, n->id);
    }
    bprintf(out, "}\n\n");
}

