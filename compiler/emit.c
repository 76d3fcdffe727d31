/* emit.c: the loop-nest printer both dialects share, and the entry.
 *
 * A functor is printed once (emit_expr.c), as C that both Clang (the C
 * dialect, for the CPU) and NVRTC (the CUDA dialect) compile; a kernel's
 * nodes are placed in the loop nest fusion chose for them (KernelLoop),
 * opened and closed as the nodes need, with the lets that do not need a
 * loop computed outside it.  What differs between the dialects, how the parallel element
 * loop is written and the primitives around it, is in emit_c.c and
 * emit_cuda.c; the text that every kernel file begins with is in
 * prelude/, embedded at build time (preludes.h).
 */
#include "emit.h"

#include "preludes.h"

int emit_leaves(const Type *t, const char *prefix, const char **paths, const Type **types, int max, Emit *E)
{
    if (t->kind == T_TUPLE || t->kind == T_RECORD) {
        int count = 0;
        for (int f = 0; f < t->count; f++) {
            int c = emit_leaves(t->fields[f], fmt(E, "%s.f%d", prefix, f), paths + count, types + count,
                                max - count, E);
            if (c < 0)
                return -1;
            count += c;
        }
        return count;
    }
    if (t->kind == T_VEC) {
        if (max < t->width)
            return -1;
        for (int c = 0; c < t->width; c++) {
            paths[c] = fmt(E, "%s.v[%d]", prefix, c);
            types[c] = type_scalar(t->base);
        }
        return t->width;
    }
    if (max < 1)
        return -1;
    paths[0] = prefix;
    types[0] = t;
    return 1;
}

/* ---- kernels ---- */

static Block *top(Emit *E) { return &E->blocks[E->depth]; }

/* bits of a and b the same, leaf by leaf (floats compared as bits: NaN to
 * itself, -0 not to +0) */
static const char *same_bits(Emit *E, const Type *t, const char *a, const char *b, const char *path)
{
    if (t->kind == T_VEC) {
        const char *all = NULL;
        for (int i = 0; i < t->width; i++) {
            const char *p = fmt(E, "%s.v[%d]", path, i);
            const char *one = t->base == T_F32   ? fmt(E, "dpp_same_f32(%s%s, %s%s)", a, p, b, p)
                              : t->base == T_F64 ? fmt(E, "dpp_same_f64(%s%s, %s%s)", a, p, b, p)
                                                 : fmt(E, "(%s%s == %s%s)", a, p, b, p);
            all = all ? fmt(E, "%s & %s", all, one) : one;
        }
        return all ? all : "1";
    }
    if (t->kind == T_TUPLE || t->kind == T_RECORD) {
        const char *all = NULL;
        for (int i = 0; i < t->count; i++) {
            const char *one = same_bits(E, t->fields[i], a, b, fmt(E, "%s.f%d", path, i));
            all = all ? fmt(E, "%s & %s", all, one) : one;
        }
        return all ? all : "1";
    }
    if (t->kind == T_F32)
        return fmt(E, "dpp_same_f32(%s%s, %s%s)", a, path, b, path);
    if (t->kind == T_F64)
        return fmt(E, "dpp_same_f64(%s%s, %s%s)", a, path, b, path);
    return fmt(E, "(%s%s == %s%s)", a, path, b, path);
}

/* The accumulators of kernel loop `loop`: its reduces' and scans' states. */
static bool loop_accumulator(const IrKernel *k, int i, int loop)
{
    const IrNode *n = k->nodes[i];
    return k->place[i] == loop && (n->kind == N_REDUCE || n->kind == N_SCAN || n->kind == N_EXSCAN) && n != k->scan;
}

static void open_loop(Emit *E, int loop)
{
    emit_hoist_loop_lets(E, loop);
    E->depth++;
    Block *b = top(E);
    *b = (Block){.loop = loop, .scope_mark = E->nscope, .early_reduce = -1};
    E->cur = &b->body;
    E->indent = E->base_indent + E->depth;
    /* a loop its guard may end (emit_bounds.c): the guard and the
     * accumulators as the iteration starts, for the test at its end */
    LoopGuard g;
    if (E->mode != 0 || E->up || E->noverride || !emit_loop_guard(E, loop, &g))
        return;
    const IrExpr *saved[LOOP_GUARD_MAX_LETS];
    for (int i = 0; i < g.nlets; i++) {
        saved[i] = E->let_value[g.let_vars[i]];
        E->let_value[g.let_vars[i]] = g.let_values[i];
    }
    line(E, "/* the loop ends once its guard is false and an iteration changes nothing */");
    const char *gv = emit_expr(E, g.guard);
    const char *pre = "1";
    for (int i = 0; i < g.npre; i++)
        pre = fmt(E, "%s & (%s %s 0)", pre, emit_expr(E, g.pre[i]), g.pre_strict[i] ? ">" : ">=");
    for (int i = 0; i < g.nlets; i++)
        E->let_value[g.let_vars[i]] = saved[i];
    line(E, "const dpp_bool g%d_on = %s;", loop, gv);
    line(E, "const dpp_bool g%d_mono = %s;", loop, pre);
    const IrKernel *k = E->k;
    for (int i = 0; i < k->nnodes; i++)
        if (loop_accumulator(k, i, loop)) {
            const IrNode *n = k->nodes[i];
            char c = n->kind == N_REDUCE ? 'r' : 's';
            line(E, "const %s %c%d_was = %c%d;", emit_type_name(E, n->elem), c, n->id, c, n->id);
        }
    b->guarded = true;
}

void emit_close_loop(Emit *E)
{
    Block *b = top(E);
    const IrProgram *ir = E->ir;
    int axis = E->k->loops[b->loop].axis;
    /* in packets, a loop at the element level ends a lane's work by its
     * flag (pk_done<N>[pk]) and the packet's when every lane's is set */
    bool packet_loop = E->packet && E->depth == 1;
    if (E->packet && (E->depth != 1 || E->npacket_loops >= (int)(sizeof E->packet_loops / sizeof E->packet_loops[0])))
        E->packet_bad = true;
    if (b->early_reduce >= 0 || b->guarded) {
        E->cur = &b->body;
        const char *ends = NULL;
        if (b->early_reduce >= 0) {
            const IrNode *r = ir->nodes[b->early_reduce];
            ends = fmt(E, "%s_absorbed(r%d)", emit_op_name(E, r->op), r->id);
        }
        if (b->guarded) {
            const IrKernel *k = E->k;
            const char *tail = fmt(E, "!g%d_on & g%d_mono", b->loop, b->loop);
            for (int i = 0; i < k->nnodes; i++)
                if (loop_accumulator(k, i, b->loop)) {
                    const IrNode *n = k->nodes[i];
                    char c = n->kind == N_REDUCE ? 'r' : 's';
                    tail = fmt(E, "%s & %s", tail,
                               same_bits(E, n->elem, fmt(E, "%c%d", c, n->id), fmt(E, "%c%d_was", c, n->id), ""));
                }
            line(E, "const dpp_bool g%d_tail = %s;", b->loop, tail);
            ends = ends ? fmt(E, "%s | g%d_tail", ends, b->loop) : fmt(E, "g%d_tail", b->loop);
        }
        if (packet_loop && !E->packet_bad) {
            /* a lane already done computes on, and what it computes is dropped */
            if (b->early_reduce >= 0)
                line(E, "evaluated += pk_real & !pk_was_done;");
            line(E, "const int32_t pk_now_done = pk_was_done | (%s);", ends);
            line(E, "pk_done%d[pk] = pk_now_done;", E->npacket_loops);
            line(E, "pk_live |= !pk_now_done;");
        } else {
            if (b->early_reduce >= 0)
                line(E, "evaluated++;");
            line(E, "if (%s)", ends);
            line(E, "    break;");
        }
    }
    E->nscope = b->scope_mark;
    E->depth--;
    Block *parent = top(E);
    E->cur = &parent->body;
    E->indent = E->base_indent + E->depth;
    bappend(E->cur, &b->decls);
    const char *a = emit_axis_var(E, axis), *n = emit_extent_var(E, axis);
    size_t loop_begin = E->cur->len;
    if (E->mode == 1)
        line(E, "for (int64_t %s = begin; %s < end; %s++) {", a, a, a);
    else
        line(E, "for (int64_t %s = 0; %s < %s; %s++) {", a, a, n, a);
    bappend(E->cur, &b->body);
    line(E, "}");
    if (packet_loop && !E->packet_bad)
        emit_record_packet_loop(E, loop_begin, b->early_reduce >= 0 || b->guarded);
    bappend(E->cur, &b->post);
    bfree(&b->decls);
    bfree(&b->body);
    bfree(&b->post);
}

/* The kernel loops from the element level down to `loop`, outermost
 * first (none for -1, the element itself); returns their count. */
static int loop_chain(const IrKernel *k, int loop, int chain[IR_MAX_AXES + 1])
{
    int n = 0;
    for (int l = loop; l >= 0 && n <= IR_MAX_AXES; l = k->loops[l].parent)
        n++;
    int d = n;
    for (int l = loop; l >= 0 && d > 0; l = k->loops[l].parent)
        chain[--d] = l;
    return n;
}

/* How many of the open loops, from the outermost, are the chain's first. */
static int open_prefix(const Emit *E, const int *chain, int n)
{
    int keep = 0;
    while (keep < E->depth && keep < n && E->blocks[keep + 1].loop == chain[keep])
        keep++;
    return keep;
}

/* Opens and closes loops so that the innermost open one is `loop`. */
static void navigate(Emit *E, int loop)
{
    int chain[IR_MAX_AXES + 1];
    int n = loop_chain(E->k, loop, chain);
    int keep = open_prefix(E, chain, n);
    while (E->depth > keep)
        emit_close_loop(E);
    for (int d = keep; d < n; d++)
        open_loop(E, chain[d]);
}

static void store(Emit *E, const IrNode *n, const char *value)
{
    if (emit_vec_element(E, n, n->naxes, true) && E->depth == 0 && !E->vec_load[n->id]) {
        E->vec_store[n->id] = true;
        emit_buffer(E, n);
        line(E, "vs%d[i] = %s;", n->id, value);
        return;
    }
    const char *idx[IR_MAX_AXES] = {0};
    for (int d = 0; d < n->naxes; d++)
        idx[d] = emit_axis_var(E, n->axes[d]);
    line(E, "%s[%s] = %s;", emit_buffer(E, n), emit_linear(E, n, idx, n->naxes), value);
}

/* ---- loop-invariant lets ---- */

/* The depth of the block, on the chain of loops chain[0..n-1] (outermost
 * first) that ends at the node's place, below which e cannot be computed:
 * 0 for the element level, n when e needs the innermost loop (or when that
 * cannot be shown: loop state, another node's value). */
static int needed_depth(Emit *E, const IrExpr *e, const int *chain, int n);

typedef struct {
    Emit *E;
    const int *chain;
    int n, depth;
} DepthCtx;

static void child_depth(const IrExpr *e, void *ctx)
{
    DepthCtx *c = ctx;
    int d = needed_depth(c->E, e, c->chain, c->n);
    if (d > c->depth)
        c->depth = d;
}

static int needed_depth(Emit *E, const IrExpr *e, const int *chain, int n)
{
    const IrKernel *k = E->k;
    switch (e->kind) {
    case X_AXIS: {
        int a = ir_find(E->ir, e->as.axis);
        if (abi_parallel_axis(E->ir, k, a))
            return 0;
        for (int d = 0; d < n; d++)
            if (ir_find(E->ir, k->loops[chain[d]].axis) == a)
                return d + 1;
        return n;
    }
    case X_VAR: {
        int var = e->as.var;
        if (emit_var_defined(E, var))
            return E->var_depth[var];
        return E->let_value[var] ? needed_depth(E, E->let_value[var], chain, n) : n;
    }
    case X_LET: {
        /* the let's own variable is read through let_value inside its body */
        const IrExpr *outer = E->let_value[e->as.let.var];
        E->let_value[e->as.let.var] = e->as.let.value;
        int d = needed_depth(E, e->as.let.body, chain, n);
        E->let_value[e->as.let.var] = outer;
        return d;
    }
    case X_LOOP: case X_OPCALL:
        return n; /* their state and parameters are variables of their own */
    case X_READ: case X_SAMPLE: case X_LOOKUP: {
        const IrNode *r = e->as.read.node;
        if (emit_node_pos(k, r) >= 0 || r->inlined)
            return n; /* a value of this kernel, or recomputed where read */
        break;        /* memory: as its indices */
    }
    default:
        break;
    }
    DepthCtx c = {E, chain, n, 0};
    ir_each_child(e, child_depth, &c);
    return c.depth;
}

/* The lets that wrap a node's value (the values of an enclosing map that it
 * reads, made self-contained) are computed in the outermost block that has
 * what they read, not in the loop the node is placed in: a ray's set-up once
 * per ray, not once per sample.  Only the lets the value always evaluates
 * (the chain at its top, never those inside a branch), and only while the
 * node's loop is not yet open, so that no loop is split. */
/* the lets of one chain hoisted at most; past it the rest are computed
 * where first read, as any let is (correct, only not hoisted) */
#define HOIST_MAX_LETS 64

static void provenance_at(Emit *E, Range range, const char *kind, const char *name);
static void emit_hist_update(Emit *E, const IrNode *n);

static void hoist_lets(Emit *E, const IrNode *n, int place)
{
    if (place < 0 || !n->value || n->value->kind != X_LET || E->noverride)
        return;
    int chain[IR_MAX_AXES + 1];
    int count = loop_chain(E->k, place, chain);
    /* the open loops must be a prefix of the chain, not yet all of it */
    int open = open_prefix(E, chain, count);
    if (open != E->depth || open == count)
        return;
    const IrExpr *outer[HOIST_MAX_LETS];
    int saved = 0;
    const IrExpr *e = n->value;
    for (; e->kind == X_LET && saved < HOIST_MAX_LETS; e = e->as.let.body) {
        int var = e->as.let.var;
        outer[saved++] = E->let_value[var];
        E->let_value[var] = e->as.let.value;
        if (emit_var_defined(E, var))
            continue;
        int depth = needed_depth(E, e->as.let.value, chain, count);
        if (depth >= count)
            continue;
        while (E->depth < depth)
            open_loop(E, chain[E->depth]);
        const IrVar *iv = &E->ir->vars[var];
        provenance_at(E, iv->def ? iv->def->range : e->as.let.value->range, "let", iv->name);
        const char *v = emit_expr(E, e->as.let.value);
        line(E, "const %s %s = %s;", emit_type_name(E, E->ir->vars[var].type), emit_var_name(E, var), v);
        emit_define_var(E, var);
    }
    e = n->value;
    for (int i = 0; i < saved; i++, e = e->as.let.body)
        E->let_value[e->as.let.var] = outer[i];
}

/* The program's path as a comment may hold it: "*" "/" would end the
 * comment (a folder named "a*" would), so a "/" after a "*" becomes "\/";
 * control characters become "?". */
static const char *comment_path(Emit *E, const char *path)
{
    size_t n = strlen(path);
    char *out = arena_alloc(E->ir->arena, 2 * n + 1), *o = out;
    for (size_t i = 0; i < n; i++) {
        unsigned char ch = (unsigned char)path[i];
        if (ch == '/' && i > 0 && path[i - 1] == '*')
            *o++ = '\\';
        *o++ = ch < 32 || ch == 127 ? '?' : (char)ch;
    }
    *o = 0;
    return out;
}

/* A comment naming where in the program a statement comes from (file,
 * line, column and construct), in both dialects: for a reader, a
 * profiler's source view, and NVRTC's messages (runtime/cuda.c maps them
 * back). */
static void provenance_at(Emit *E, Range range, const char *kind, const char *name)
{
    const Source *source = E->ir->source;
    if (!source || range.begin < 0 || range.begin >= source->length)
        return;
    int32_t l = 0, c = 0;
    source_position(source, range.begin, &l, &c);
    line(E, "/* from %s:%d:%d: %s%s%s%s */", comment_path(E, source->path), l, c, kind, name ? " '" : "",
         name ? name : "", name ? "'" : "");
}

static void provenance(Emit *E, const IrNode *n)
{
    static const char *const kinds[] = {"input", "map", "reduce", "scan", "exscan", "dead", "reduce_by_index", "scatter", "sort", "filter"};
    provenance_at(E, n->range, kinds[n->kind], n->name);
}

void emit_node(Emit *E, const IrNode *n)
{
    const IrKernel *k = E->k;
    const IrProgram *ir = E->ir;
    int pos = emit_node_pos(k, n);
    int place = k->place[pos];
    if (E->mode == 1 && place < 0 && E->split_done)
        return; /* after the segment's reduce: the join's work */
    if (E->mode == 2 && place >= 0) {
        if (n == k->split && n->materialised)
            store(E, n, fmt(E, "r%d", n->id));
        return; /* the parts' work */
    }
    hoist_lets(E, n, place);
    navigate(E, place);
    provenance(E, n);
    bool par_reduce = n->kind == N_REDUCE && abi_parallel_axis(ir, k, n->red_axis);
    bool par_scan = n == k->scan;
    const char *opn = n->op ? emit_op_name(E, n->op) : NULL;
    switch (n->kind) {
    case N_MAP: {
        const char *v = emit_expr(E, n->value);
        line(E, "const %s x%d = %s;", emit_type_name(E, n->elem), n->id, v);
        if (n->materialised && !E->up && !(E->mode == 1 && place < 0))
            store(E, n, fmt(E, "x%d", n->id));
        break;
    }
    case N_REDUCE: {
        if (par_reduce && E->dialect == DIALECT_CUDA && abi_register_reduce(ir, E->k, n, E->reduce_shape)) {
            /* folded in registers: the operator commutes */
            const char *v = emit_expr(E, n->value);
            line(E, "acc_r%d = %s(acc_r%d, %s);", n->id, opn, n->id, v);
            break;
        }
        if (par_reduce && E->dialect == DIALECT_CUDA) {
            /* staged in shared memory, folded in order by the block */
            const char *v = emit_expr(E, n->value);
            line(E, "stage_r%d[DPP_PAD(slot)] = %s;", n->id, v);
            break;
        }
        /* pairwise: a binary counter of partial folds, level l holding the
         * fold of the 2^l elements before the current run; combined from the
         * oldest (highest) level down at the end, so the order is kept */
        bool cascade = !par_reduce && ir->options.pairwise && !n->stops_early;
        if (!par_reduce) {
            Block *b = top(E);
            Buf *saved = E->cur;
            E->cur = &b->decls;
            E->indent = E->base_indent + E->depth - 1;
            line(E, "%s r%d = %s_neutral();", emit_type_name(E, n->elem), n->id, opn);
            if (cascade)
                line(E, "%s r%d_lv[32]; uint32_t r%d_n = 0;", emit_type_name(E, n->elem), n->id, n->id);
            E->cur = &b->post;
            if (cascade)
                line(E, "for (int pw_l = 31; pw_l >= 0; pw_l--) if (r%d_n >> pw_l & 1) r%d = %s(r%d, r%d_lv[pw_l]);",
                     n->id, n->id, opn, n->id, n->id);
            if (E->mode == 1 && n == k->split) {
                line(E, "chunks[chunk].p%d = r%d;", n->id, n->id);
                E->split_done = true;
            } else if (n->materialised) {
                store(E, n, fmt(E, "r%d", n->id));
            }
            E->cur = saved;
            E->indent = E->base_indent + E->depth;
            if (n->stops_early && !E->up)
                b->early_reduce = n->id;
        }
        const char *v = emit_expr(E, n->value);
        if (cascade) {
            line(E, "{ %s pw_v = %s; uint32_t pw_c = r%d_n++; int pw_l = 0;", emit_type_name(E, n->elem), v, n->id);
            line(E, "  for (; pw_c & 1; pw_c >>= 1, pw_l++) pw_v = %s(r%d_lv[pw_l], pw_v);", opn, n->id);
            line(E, "  r%d_lv[pw_l] = pw_v; }", n->id);
        } else {
            line(E, "r%d = %s(r%d, %s);", n->id, opn, n->id, v);
        }
        break;
    }
    case N_SCAN: case N_EXSCAN: {
        if (par_scan && E->dialect == DIALECT_CUDA) {
            /* the tile's values are staged in shared memory by the up phase
             * and scanned in place there; the run phase reads them back */
            const char *T = emit_type_name(E, n->elem);
            if (E->up) {
                const char *v = emit_expr(E, n->value);
                line(E, "stage_s%d[DPP_PAD(slot)] = %s;", n->id, v);
                break;
            }
            /* the thread-local scan in stage, after what comes before that thread */
            const char *opn_s = emit_op_name(E, n->op);
            if (n->kind == N_EXSCAN)
                line(E, "const %s x%d = slot == 0 ? prefix_s%d : %s(carry_s%d[(slot - 1) / DPP_ITEMS], "
                        "stage_s%d[DPP_PAD(slot - 1)]);", T, n->id, n->id, opn_s, n->id, n->id);
            else
                line(E, "const %s x%d = %s(carry_s%d[slot / DPP_ITEMS], stage_s%d[DPP_PAD(slot)]);", T, n->id, opn_s,
                     n->id, n->id);
            if (n->materialised)
                store(E, n, fmt(E, "x%d", n->id));
            break;
        }
        if (!par_scan) {
            Block *b = top(E);
            Buf *saved = E->cur;
            E->cur = &b->decls;
            E->indent = E->base_indent + E->depth - 1;
            line(E, "%s s%d = %s_neutral();", emit_type_name(E, n->elem), n->id, opn);
            E->cur = saved;
            E->indent = E->base_indent + E->depth;
        }
        const char *v = emit_expr(E, n->value);
        if (E->up) {
            line(E, "s%d = %s(s%d, %s);", n->id, opn, n->id, v);
            break;
        }
        const char *T = emit_type_name(E, n->elem);
        if (n->kind == N_EXSCAN) {
            line(E, "const %s x%d = s%d;", T, n->id, n->id);
            line(E, "s%d = %s(s%d, %s);", n->id, opn, n->id, v);
        } else {
            line(E, "s%d = %s(s%d, %s);", n->id, opn, n->id, v);
            line(E, "const %s x%d = s%d;", T, n->id, n->id);
        }
        if (n->materialised)
            store(E, n, fmt(E, "x%d", n->id));
        break;
    }
    case N_HIST: case N_SCATTER:
        emit_hist_update(E, n);
        break;
    case N_FILTER: { /* count what the chunk keeps (up), or write it at the chunk's offset */
        IrExpr *const *it = n->value->as.make.items;
        if (!E->up && !n->materialised)
            break; /* only its count is needed */
        const char *keep = emit_expr(E, it[0]);
        if (E->up) {
            line(E, "if (%s) kept++;", keep);
            break;
        }
        const char *T = emit_type_name(E, n->elem);
        line(E, "const dpp_bool k%d = %s;", n->id, keep);
        if (E->filter_stage) {
            line(E, "keep_f%d[slot] = k%d;", n->id, n->id);
            if (n->materialised) {
                const char *x = emit_expr(E, it[1]);
                line(E, "stage_f%d[DPP_PAD(slot)] = %s;", n->id, x);
            }
            break;
        }
        const char *v = emit_expr(E, it[1]);
        line(E, "const %s x%d = %s;", T, n->id, v);
        if (E->filter_block) {
            (void)emit_buffer(E, n); /* the second loop's (emit_c.c), a parameter of the function */
            line(E, "fb_keep[e - fb_begin] = k%d;", n->id);
            const char *paths[EMIT_MAX_LEAVES];
            const Type *types[EMIT_MAX_LEAVES];
            int count = emit_leaves(n->elem, "", paths, types, EMIT_MAX_LEAVES, E);
            for (int i = 0; i < count; i++)
                line(E, "fb_val%d[e - fb_begin] = x%d%s;", i, n->id, paths[i]);
            break;
        }
        const char *out = emit_buffer(E, n);
        /* one store at a chosen place and no branch: a predicate that keeps
         * half at random would mispredict every other element */
        if (n->partition) {
            line(E, "%s[k%d ? off_kept : total_kept + off_other] = x%d;", out, n->id, n->id);
            line(E, "off_other += !k%d;", n->id);
        } else {
            line(E, "%s sink%d;", T, n->id);
            line(E, "*(k%d ? &%s[off_kept] : &sink%d) = x%d;", n->id, out, n->id, n->id);
        }
        line(E, "off_kept += k%d;", n->id);
        break;
    }
    case N_SORT: { /* the element at its position; the runtime sorts them after */
        const char *v = emit_expr(E, n->value);
        line(E, "const %s x%d = %s;", emit_type_name(E, n->elem), n->id, v);
        store(E, n, fmt(E, "x%d", n->id));
        break;
    }
    default:
        break;
    }
    E->emitted[n->id] = true;
}

/* Which kernel nodes the scan's up phase needs: the scan and what it reads. */
static void mark_up_read(const IrExpr *r, void *ctx);

void emit_mark_up_node(const IrNode *n, UpCtx *c)
{
    int pos = emit_node_pos(c->k, n);
    if (pos < 0 || c->in_up[pos])
        return;
    c->in_up[pos] = true;
    ir_each_read(n->value, mark_up_read, c);
}

static void mark_up_read(const IrExpr *r, void *ctx) { emit_mark_up_node(r->as.read.node, ctx); }

void emit_mark_up_expr(const IrExpr *e, UpCtx *c) { ir_each_read(e, mark_up_read, c); }


/* reduce_by_index n's operator adds integers (the C dialect's atomic
 * fetch-and-add, wrapping as the language's integers do) */
static bool op_adds_integers(Emit *E, const IrNode *n)
{
    int oi = ir_op_index(E->ir, n->op);
    TypeKind tk = n->elem->kind;
    return oi >= 0 && E->ir->opinfo[oi].adds && (tk == T_I32 || tk == T_I64 || tk == T_U8 || tk == T_U16);
}

/* CUDA: the statement that combines v into *at atomically with a
 * reduce_by_index's operator: the GPU's atomic add for an addition of a
 * type it adds, else a compare-and-swap loop. */
const char *emit_atomic_update(Emit *E, const IrNode *n, const char *at, const char *v)
{
    int oi = ir_op_index(E->ir, n->op);
    bool adds = oi >= 0 && E->ir->opinfo[oi].adds;
    TypeKind tk = n->elem->kind;
    if (adds && (tk == T_I32 || tk == T_F32 || tk == T_F64))
        return fmt(E, "atomicAdd(%s, %s);", at, v);
    if (adds && tk == T_I64)
        return fmt(E, "atomicAdd((unsigned long long *)(%s), (unsigned long long)(%s));", at, v);
    return fmt(E, "dpp_atomic_combine<%s, %s>(%s, %s);", emit_type_name(E, n->elem), emit_op_name(E, n->op), at, v);
}

/* A reduce_by_index or scatter at one position: its index, then (in
 * range) the update the phase makes; out of range it is dropped, or with
 * --debug an error at the index's source. */
static void emit_hist_update(Emit *E, const IrNode *n)
{
    IrExpr *const *it = n->value->as.make.items;
    const char *m = emit_extent_var(E, n->axes[0]);
    const char *T = emit_type_name(E, n->elem);
    const char *at = emit_expr(E, it[0]);
    line(E, "const int64_t h%d = (int64_t)%s;", n->id, at);
    bool claim = n->kind == N_SCATTER && E->up;
    Range r = it[0]->range.begin >= 0 ? it[0]->range : n->range;
    const char *out = emit_buffer(E, n);
    if (E->hist_own) {
        /* this task's range of the result, in position order: the value
         * only for the positions it owns */
        line(E, "if (h%d < 0 || h%d >= %s) {", n->id, n->id, m);
        if (E->debug)
            line(E, "    if (chunk == 0 && DPP_CLAIM(&status[0], %d)) { status[1] = h%d; status[2] = %s; }",
                 r.begin + 1, n->id, m);
        line(E, "} else if (h%d >= own_lo && h%d < own_hi) {", n->id, n->id);
        E->indent++;
        int mark = E->nscope;
        const char *v = emit_expr(E, it[1]);
        line(E, "%s[h%d] = %s;", out, n->id, v);
        E->nscope = mark;
        E->indent--;
        line(E, "}");
        return;
    }
    const char *v = NULL;
    if (!claim) {
        v = emit_expr(E, it[1]);
        line(E, "const %s x%d = %s;", T, n->id, v);
    }
    line(E, "if (h%d < 0 || h%d >= %s) {", n->id, n->id, m);
    if (E->debug && (claim || n->kind == N_HIST))
        line(E, "    if (DPP_CLAIM(&status[0], %d)) { status[1] = h%d; status[2] = %s; }", r.begin + 1, n->id, m);
    line(E, "} else {");
    if (claim)
        line(E, "    DPP_ATOMIC_MAX_I64(&((int64_t *)scratch)[h%d], e);", n->id);
    else if (n->kind == N_SCATTER)
        line(E, "    if (((const int64_t *)scratch)[h%d] == e) %s[h%d] = x%d;", n->id, out, n->id, n->id);
    else if (E->hist_atomic && E->dialect == DIALECT_CUDA)
        line(E, "    %s", emit_atomic_update(E, n, fmt(E, "&%s[h%d]", E->hist_bins ? fmt(E, "bins%d", n->id) : out, n->id),
                                           fmt(E, "x%d", n->id)));
    else if (E->hist_atomic && op_adds_integers(E, n))
        line(E, "    __atomic_fetch_add(&%s[h%d], x%d, __ATOMIC_RELAXED);", out, n->id, n->id);
    else if (E->hist_atomic)
        line(E, "    DPP_ATOMIC_COMBINE(%s, &%s[h%d], x%d, %s);", T, out, n->id, n->id, emit_op_name(E, n->op));
    else
        line(E, "    part[h%d] = %s(part[h%d], x%d);", n->id, emit_op_name(E, n->op), n->id, n->id);
    line(E, "}");
}


/* The prologue: host scalars, extents and buffer pointers the body uses. */

void emit_reset_uses(Emit *E)
{
    memset(E->uses_buffer, 0, sizeof(bool) * (size_t)E->ir->nnodes);
    memset(E->uses_host, 0, sizeof(bool) * (size_t)E->ir->nhosts);
    memset(E->uses_extent, 0, sizeof(bool) * (size_t)E->ir->naxes);
}

/* Only what the kernel's text used is declared: its extents first (which
 * read host slots), then the host slots, then the buffers. */
void emit_prologue(Emit *E, Buf *out)
{
    const IrProgram *ir = E->ir;
    /* CUDA: hosts and buffers are fields of the kernel's by-value argument
     * record, read from parameter space */
    const char *S = E->dialect == DIALECT_CUDA ? "A.s" : "S";
    const char *B = E->dialect == DIALECT_CUDA ? "A.b" : "B";
    Buf extents = {0};
    Emit saved = *E;
    E->nscope = 0;
    for (int a = 0; a < ir->naxes; a++) {
        if (ir_find(ir, a) != a || !E->uses_extent[a])
            continue;
        Buf tmp = {0};
        E->cur = &tmp;
        E->indent = 1;
        const char *v = emit_expr(E, ir->axes[a].extent);
        bappend(&extents, &tmp);
        bfree(&tmp);
        bprintf(&extents, "    const int64_t n%d = (int64_t)(%s) < 0 ? 0 : (int64_t)(%s);\n", a, v, v);
    }
    E->cur = saved.cur;
    E->indent = saved.indent;
    E->nscope = saved.nscope;
    for (int h = 0; h < ir->nhosts; h++) {
        if (!E->uses_host[h])
            continue;
        const Type *t = ir->hosts[h].type;
        const char *name = emit_host_name(E, h);
        if (t->kind == T_VEC) {
            bprintf(out, "    const %s %s = {{", emit_type_name(E, t), name);
            for (int c = 0; c < t->width; c++)
                bprintf(out, "%s(%s)%s[%d].%s[%d]", c ? ", " : "", emit_scalar_name(t->base), S, h,
                        kind_is_arith_float(t->base) ? "f" : "i", c);
            bprintf(out, "}};\n");
        } else if (t->kind == T_F16) {
            bprintf(out, "    const dpp_f16 %s = (dpp_f16)%s[%d].i[0];\n", name, S, h);
        } else {
            bprintf(out, "    const %s %s = (%s)%s[%d].%s[0];\n", emit_scalar_name(t->kind), name, emit_scalar_name(t->kind), S, h,
                    kind_is_arith_float(t->kind) ? "f" : "i");
        }
    }
    bappend(out, &extents);
    bfree(&extents);
    for (int i = 0; i < ir->nnodes && !E->buffers_as_params; i++)
        if (E->uses_buffer[i])
            bprintf(out, "    %s *%s%s = (%s *)%s[%d];\n", emit_type_name(E, ir->nodes[i]->elem),
                    emit_updated_in_place(ir, ir->nodes[i]) ? "" : "restrict ", emit_buffer_name(E, ir->nodes[i]),
                    emit_type_name(E, ir->nodes[i]->elem), B, i);
}

void emit_decode_parallel(Emit *E, const IrKernel *k)
{
    if (k->npar == 0)
        return;
    if (E->odometer) { /* the outer coordinates are the row's; the last, the element's place in it */
        for (int d = 0; d + 1 < k->npar; d++)
            line(E, "const int64_t %s = o_%s;", emit_axis_var(E, k->par[d]), emit_axis_var(E, k->par[d]));
        line(E, "const int64_t %s = row_first + (e - e_row);", emit_axis_var(E, k->par[k->npar - 1]));
        return;
    }
    line(E, "int64_t rest = e;");
    for (int d = k->npar - 1; d >= 0; d--) {
        const char *a = emit_axis_var(E, k->par[d]);
        if (d == 0)
            line(E, "const int64_t %s = rest;", a);
        else {
            line(E, "const int64_t %s = rest %% %s;", a, emit_extent_var(E, k->par[d]));
            line(E, "rest /= %s;", emit_extent_var(E, k->par[d]));
        }
    }
    line(E, "(void)rest;");
}

/* One element's nodes (those of the up phase only, when up), in the
 * loops the kernel opens for them. */
void emit_nodes(Emit *E, const IrKernel *k, bool up)
{
    E->base_indent = E->indent;
    emit_decode_parallel(E, k);
    for (int i = 0; i < k->nnodes; i++)
        if (!up || E->in_up[i])
            emit_node(E, k->nodes[i]);
    while (E->depth > 0)
        emit_close_loop(E);
}

/* Clears what emitting a kernel body leaves behind (the nodes emitted, the
 * open loops, scopes and temporaries) and starts the body of the root block
 * at the given indent; returns the root block. */
Block *emit_begin_body(Emit *E, bool up, int indent)
{
    E->up = up;
    memset(E->emitted, 0, sizeof(bool) * (size_t)E->ir->nnodes);
    E->depth = 0;
    E->nscope = 0;
    E->tmp = 0;
    E->nix = 0;
    Block *root = &E->blocks[0];
    *root = (Block){.loop = -1, .early_reduce = -1};
    E->cur = &root->body;
    E->indent = indent;
    return root;
}


char *emit_kernels(const IrProgram *ir, Dialect dialect, Diag *diag)
{
    Emit emit_state = {.ir = ir, .dialect = dialect, .debug = ir->options.debug};
    Emit *E = &emit_state;
    E->emitted = calloc((size_t)ir->nnodes + 1, sizeof(bool));
    E->recomputed = calloc((size_t)ir->nnodes + 1, sizeof(char *));
    E->uses_buffer = calloc((size_t)ir->nnodes + 1, sizeof(bool));
    E->uses_host = calloc((size_t)ir->nhosts + 1, sizeof(bool));
    E->uses_extent = calloc((size_t)ir->naxes + 1, sizeof(bool));
    E->vec_load = calloc((size_t)ir->nnodes + 1, sizeof(bool));
    E->vec_store = calloc((size_t)ir->nnodes + 1, sizeof(bool));
    E->let_value = calloc((size_t)ir->nvars + 1, sizeof(IrExpr *));
    E->var_depth = calloc((size_t)ir->nvars + 1, sizeof(int));
    if (!E->emitted || !E->recomputed || !E->uses_buffer || !E->vec_load || !E->vec_store || !E->let_value || !E->var_depth ||
        !E->uses_host || !E->uses_extent)
        dsl_out_of_memory();
    int ntex = 0;
    if (dialect == DIALECT_CUDA && ir->options.texture) {
        E->tex_slot = calloc((size_t)ir->nnodes + 1, sizeof(int));
        if (!E->tex_slot)
            dsl_out_of_memory();
        ntex = abi_texture_slots(ir, E->tex_slot);
    }
    Buf ops = {0}, kernels = {0};
    emit_ops(E, &ops);
    for (int i = 0; i < ir->nkernels; i++) {
        if (dialect == DIALECT_CUDA)
            emit_kernel_cuda(E, &kernels, ir->kernels[i]);
        else
            emit_kernel_c(E, &kernels, ir->kernels[i]);
    }
    Buf out = {0};
    bprintf(&out, "/* generated by dppc from entry '%s': %d kernel%s */\n", ir->entry->name, ir->nkernels,
            ir->nkernels == 1 ? "" : "s");
    bprintf(&out, "%s%s%s", dialect == DIALECT_CUDA ? prelude_header_cuda : prelude_header_c, prelude_common,
            dialect == DIALECT_CUDA ? "" : prelude_packet_c);
    bprintf(&out, "#define DPP_COUNT_SAMPLES %d\n", ir->options.count_samples ? 1 : 0);
    bappend(&out, &E->types);
    if (dialect == DIALECT_CUDA) {
        bprintf(&out, "typedef struct { dpp_host s[%d]; void *b[%d];", ir->nhosts > 0 ? ir->nhosts : 1,
                ir->nnodes > 0 ? ir->nnodes : 1);
        if (ntex)
            bprintf(&out, " unsigned long long t[%d];", ntex);
        bprintf(&out, " } dpp_args;\n#define DPP_THREADS %d\n#define DPP_BACKOFF_NS %d\n%s", abi_cuda_threads(ir),
                ir->options.cuda.backoff_ns, prelude_prims_cuda);
    }
    bprintf(&out, "\n");
    bappend(&out, &ops);
    bappend(&out, &kernels);
    bfree(&ops);
    bfree(&kernels);
    bfree(&E->types);
    free(E->emitted);
    free(E->recomputed);
    free(E->uses_buffer);
    free(E->uses_host);
    free(E->uses_extent);
    free(E->vec_load);
    free(E->vec_store);
    free(E->scope);
    free(E->let_value);
    free(E->var_depth);
    free(E->tex_slot);
    if (E->internal_file) {
        diag_internal(diag, E->internal_file, E->internal_line, "emitting entry '%s': %s", ir->entry->name,
                      E->internal_what);
        free(out.data);
        return NULL;
    }
    return out.data;
}

