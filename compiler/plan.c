/* plan.c: the buffer plan of a fused entry for a run's host values: host
 * evaluation of extents and loop counts, element layout as the generated
 * code lays it out, each node's buffer bytes, their lifetimes in plan
 * order, and the peak (--emit=plan prints it; both targets' executor,
 * runtime/plan_exec.c, allocates by it). */
#include "compiler.h"

#include <inttypes.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

/* ---- host evaluation ---- */

static bool host_int(const IrExpr *e)
{
    return !type_is_float(e->type);
}

bool ir_host_eval(const IrProgram *ir, const IrExpr *e, const HostValue *hosts, HostValue *out)
{
    memset(out, 0, sizeof *out);
    HostValue a, b;
    switch (e->kind) {
    case X_CONST:
        out->i[0] = e->as.c.i;
        out->f[0] = e->as.c.f;
        return true;
    case X_HOST:
        *out = hosts[e->as.host];
        return true;
    case X_LET:
        return ir_host_eval(ir, e->as.let.body, hosts, out);
    case X_VAR:
        return ir->vars[e->as.var].def && ir_host_eval(ir, ir->vars[e->as.var].def, hosts, out);
    case X_UNARY:
        if (!ir_host_eval(ir, e->as.op.a, hosts, &a))
            return false;
        if (e->as.op.op == TOK_NOT)
            out->i[0] = !a.i[0];
        else if (e->as.op.op == TOK_TILDE)
            out->i[0] = ~a.i[0];
        else if (host_int(e))
            out->i[0] = (int64_t)(0 - (uint64_t)a.i[0]);
        else
            out->f[0] = -a.f[0];
        break;
    case X_BINARY: {
        if (!ir_host_eval(ir, e->as.op.a, hosts, &a) || !ir_host_eval(ir, e->as.op.b, hosts, &b))
            return false;
        bool fl = type_is_float(e->as.op.a->type);
        int64_t x = a.i[0], y = b.i[0];
        double p = a.f[0], q = b.f[0];
        switch (e->as.op.op) {
        case TOK_PLUS: out->i[0] = (int64_t)((uint64_t)x + (uint64_t)y); out->f[0] = p + q; break;
        case TOK_MINUS: out->i[0] = (int64_t)((uint64_t)x - (uint64_t)y); out->f[0] = p - q; break;
        case TOK_STAR: out->i[0] = (int64_t)((uint64_t)x * (uint64_t)y); out->f[0] = p * q; break;
        case TOK_SLASH: out->i[0] = y == 0 ? 0 : y == -1 ? (int64_t)(0 - (uint64_t)x) : x / y; out->f[0] = p / q; break;
        case TOK_PERCENT: out->i[0] = y == 0 || y == -1 ? 0 : x % y; out->f[0] = fmod(p, q); break;
        case TOK_LT: out->i[0] = fl ? p < q : x < y; break;
        case TOK_LE: out->i[0] = fl ? p <= q : x <= y; break;
        case TOK_GT: out->i[0] = fl ? p > q : x > y; break;
        case TOK_GE: out->i[0] = fl ? p >= q : x >= y; break;
        case TOK_EQ: out->i[0] = fl ? p == q : x == y; break;
        case TOK_NE: out->i[0] = fl ? p != q : x != y; break;
        case TOK_ANDAND: out->i[0] = x && y; break;
        case TOK_OROR: out->i[0] = x || y; break;
        case TOK_AMP: out->i[0] = x & y; break;
        case TOK_PIPE: out->i[0] = x | y; break;
        case TOK_CARET: out->i[0] = x ^ y; break;
        default: return false;
        }
        if (e->type->kind == T_I32)
            out->i[0] = (int32_t)(uint32_t)(uint64_t)out->i[0];
        if (e->type->kind == T_F32)
            out->f[0] = (float)out->f[0];
        break;
    }
    case X_IF:
        if (!ir_host_eval(ir, e->as.if_.cond, hosts, &a))
            return false;
        return ir_host_eval(ir, a.i[0] ? e->as.if_.then_ : e->as.if_.else_, hosts, out);
    case X_CONVERT:
        if (!ir_host_eval(ir, e->as.math.args[0], hosts, &a))
            return false;
        if (type_is_float(e->type)) {
            out->f[0] = host_int(e->as.math.args[0]) ? (double)a.i[0] : a.f[0];
            if (e->type->kind == T_F32)
                out->f[0] = (float)out->f[0];
        } else if (host_int(e->as.math.args[0])) {
            out->i[0] = e->type->kind == T_I32 ? (int32_t)(uint32_t)(uint64_t)a.i[0] : a.i[0];
        } else {
            double v = a.f[0];
            out->i[0] = isnan(v) ? 0 : v <= -2147483648.0 ? INT32_MIN : v >= 2147483647.0 ? INT32_MAX : (int64_t)v;
        }
        break;
    case X_MATH: {
        HostValue v[3];
        for (int i = 0; i < e->as.math.count; i++)
            if (!ir_host_eval(ir, e->as.math.args[i], hosts, &v[i]))
                return false;
        if (!host_int(e))
            return false;
        switch (e->as.math.fn) {
        case BUILTIN_MIN: out->i[0] = v[0].i[0] < v[1].i[0] ? v[0].i[0] : v[1].i[0]; break;
        case BUILTIN_MAX: out->i[0] = v[0].i[0] > v[1].i[0] ? v[0].i[0] : v[1].i[0]; break;
        case BUILTIN_ABS: out->i[0] = v[0].i[0] < 0 ? -v[0].i[0] : v[0].i[0]; break;
        case BUILTIN_CLAMP: {
            int64_t r = v[0].i[0] < v[1].i[0] ? v[1].i[0] : v[0].i[0];
            out->i[0] = r > v[2].i[0] ? v[2].i[0] : r;
            break;
        }
        default: return false;
        }
        break;
    }
    default:
        return false;
    }
    return true;
}

int64_t ir_axis_extent(const IrProgram *ir, int axis, const HostValue *hosts)
{
    HostValue v;
    if (!ir_host_eval(ir, ir->axes[ir_find(ir, axis)].extent, hosts, &v))
        return 0;
    return v.i[0] < 0 ? 0 : v.i[0];
}

int64_t ir_saturating_mul(int64_t a, int64_t b)
{
    int64_t r;
    return __builtin_mul_overflow(a, b, &r) ? IR_TOO_LARGE : r;
}

int64_t ir_saturating_add(int64_t a, int64_t b)
{
    int64_t r;
    return __builtin_add_overflow(a, b, &r) ? IR_TOO_LARGE : r;
}

const char *ir_bytes_text(int64_t bytes, char out[32])
{
    if (bytes == IR_TOO_LARGE)
        return "more than 2^63";
    snprintf(out, 32, "%" PRId64, bytes);
    return out;
}

int64_t ir_kernel_extent(const IrProgram *ir, const IrKernel *k, const HostValue *hosts)
{
    int64_t n = 1;
    for (int d = 0; d < k->npar; d++)
        n = ir_saturating_mul(n, ir_axis_extent(ir, k->par[d], hosts));
    return n;
}

/* ---- layout ---- */

size_t ir_type_size(const Type *t)
{
    switch (t->kind) {
    case T_BOOL: case T_U8: return 1;
    case T_U16: case T_F16: return 2;
    case T_I32: case T_F32: return 4;
    case T_I64: case T_F64: return 8;
    case T_VEC: return ir_type_size(type_scalar(t->base)) * (size_t)t->width;
    case T_TUPLE: case T_RECORD: {
        size_t size = 0;
        for (int i = 0; i < t->count; i++) {
            size_t a = ir_type_align(t->fields[i]);
            size = (size + a - 1) / a * a + ir_type_size(t->fields[i]);
        }
        size_t a = ir_type_align(t);
        return (size + a - 1) / a * a;
    }
    default: return 0;
    }
}

size_t ir_type_align(const Type *t)
{
    if (t->kind == T_VEC)
        return ir_type_size(type_scalar(t->base));
    if (t->kind == T_TUPLE || t->kind == T_RECORD) {
        size_t a = 1;
        for (int i = 0; i < t->count; i++)
            if (ir_type_align(t->fields[i]) > a)
                a = ir_type_align(t->fields[i]);
        return a;
    }
    size_t s = ir_type_size(t);
    return s ? s : 1;
}

int64_t ir_node_bytes(const IrProgram *ir, const IrNode *n, const HostValue *hosts)
{
    int64_t count = 1;
    for (int d = 0; d < n->naxes; d++)
        count = ir_saturating_mul(count, ir_axis_extent(ir, n->axes[d], hosts));
    return ir_saturating_mul(count, (int64_t)ir_type_size(n->elem));
}

/* ---- buffer plan ---- */

typedef struct {
    int first, last; /* kernel positions in execution order */
} Life;

/* Kernel positions in plan order, with loops counted as one span. */
static void plan_order(const IrProgram *ir, const PlanStep *steps, int n, int *pos, int *counter, int *loop_span)
{
    for (int i = 0; i < n; i++) {
        const PlanStep *s = &steps[i];
        if (s->kind == PLAN_KERNEL) {
            pos[s->kernel->id] = (*counter)++;
        } else {
            int begin = *counter;
            plan_order(ir, s->steps, s->nsteps, pos, counter, loop_span);
            loop_span[2 * s->loop->id] = begin;
            loop_span[2 * s->loop->id + 1] = *counter - 1;
        }
    }
}

typedef struct {
    const IrProgram *ir;
    Life *life;
    int at;
    int reader_loop; /* the host loop of the kernel reading */
    const int *span; /* per loop: first and last kernel position */
} LifeCtx;

static bool loop_contains(const IrProgram *ir, int outer, int inner)
{
    for (int l = inner; l >= 0; l = ir->loops[l]->parent)
        if (l == outer)
            return true;
    return outer < 0;
}

static void extend(LifeCtx *c, const IrNode *n)
{
    Life *l = &c->life[n->id];
    if (c->at < l->first)
        l->first = c->at;
    if (c->at > l->last)
        l->last = c->at;
}

/* A read extends the lifetime of what it reads to the reader's kernel;
 * read on every iteration of loops that do not make it, to the end of the
 * outermost of them. */
static void read_life(const IrExpr *r, void *ctx)
{
    LifeCtx *c = ctx;
    const IrNode *x = r->as.read.node;
    if (x->inlined) /* recomputed by its reader: its reads are the reader's */
        ir_each_read(x->value, read_life, c);
    extend(c, x);
    int outermost = -1;
    for (int l = c->reader_loop; l >= 0 && !loop_contains(c->ir, l, x->loop); l = c->ir->loops[l]->parent)
        outermost = l;
    if (outermost >= 0) {
        int saved = c->at;
        c->at = c->span[2 * outermost + 1];
        extend(c, x);
        c->at = saved;
    }
}

/* Which buffers exist, from which kernel to which: a buffer is allocated
 * before the first kernel that touches it and freed after the last;
 * inputs and outputs live throughout; a loop's buffers live through it. */
static Life *lifetimes(const IrProgram *ir, int *nkernels_out)
{
    int nk = ir->nkernels;
    int *pos = arena_alloc(ir->arena, sizeof(int) * (size_t)(nk + 1));
    int *span = arena_alloc(ir->arena, sizeof(int) * 2 * (size_t)(ir->nloops + 1));
    int counter = 0;
    plan_order(ir, ir->steps, ir->nsteps, pos, &counter, span);
    Life *life = arena_alloc(ir->arena, sizeof(Life) * (size_t)(ir->nnodes + 1));
    for (int i = 0; i < ir->nnodes; i++)
        life[i] = (Life){nk + 1, -1};
    LifeCtx c = {ir, life, 0, -1, span};
    for (int i = 0; i < ir->nnodes; i++) {
        const IrNode *n = ir->nodes[i];
        if (n->kind == N_INPUT || n->kind == N_DEAD || n->kernel < 0)
            continue;
        c.at = pos[n->kernel];
        c.reader_loop = n->loop;
        extend(&c, n);
        ir_each_read(n->value, read_life, &c);
    }
    for (int l = 0; l < ir->nloops; l++) {
        const IrLoop *loop = ir->loops[l];
        if (span[2 * l + 1] < span[2 * l])
            continue;
        for (int s = 0; s < loop->nstate; s++) {
            const IrNode *keep[3] = {loop->state[s], loop->init[s], loop->result[s]};
            for (int k = 0; k < 3; k++) {
                c.reader_loop = -1;
                c.at = span[2 * l];
                extend(&c, keep[k]);
                c.at = span[2 * l + 1];
                extend(&c, keep[k]);
            }
            if (loop->init_shared && loop->init_shared[s] && life[loop->init[s]->id].first < life[loop->result[s]->id].first)
                life[loop->result[s]->id].first = life[loop->init[s]->id].first;
        }
    }
    for (int i = 0; i < ir->nnodes; i++) {
        const IrNode *n = ir->nodes[i];
        if (n->kind != N_INPUT || n->param < 0)
            continue;
        life[i] = (Life){0, nk};
    }
    for (int i = 0; i < ir->noutputs; i++)
        life[ir->outputs[i]->id].last = nk;
    *nkernels_out = nk;
    return life;
}

/* Bytes of every buffer: a loop's state needs a second buffer for the
 * next value unless it is updated in place (double buffering); the state
 * node's own buffer is the view the runtime points at the current one, so
 * it holds no bytes. */
int64_t ir_buffer_bytes(const IrProgram *ir, const IrNode *n, const HostValue *hosts)
{
    if (n->kind == N_DEAD)
        return 0;
    if (n->kind == N_INPUT && n->param < 0)
        return 0;
    if (n->kind != N_INPUT && !n->materialised)
        return 0;
    int64_t bytes = ir_node_bytes(ir, n, hosts);
    for (int l = 0; l < ir->nloops; l++)
        for (int s = 0; s < ir->loops[l]->nstate; s++) {
            const IrLoop *loop = ir->loops[l];
            if (loop->result[s] == n && !(loop->in_place && loop->in_place[s]))
                bytes = ir_saturating_mul(bytes, 2);
            if (loop->init[s] == n && loop->init_shared && loop->init_shared[s])
                return 0; /* in the result's buffer */
        }
    return bytes;
}

PlanSummary ir_plan_summary(const IrProgram *ir, const HostValue *hosts)
{
    PlanSummary s = {0};
    int nk;
    Life *life = lifetimes(ir, &nk);
    for (int at = 0; at <= nk; at++) {
        int64_t live = 0;
        for (int i = 0; i < ir->nnodes; i++)
            if (life[i].first <= at && at <= life[i].last)
                live = ir_saturating_add(live, ir_buffer_bytes(ir, ir->nodes[i], hosts));
        if (live > s.peak_bytes)
            s.peak_bytes = live;
    }
    for (int i = 0; i < ir->nnodes; i++) {
        const IrNode *n = ir->nodes[i];
        int64_t b = ir_buffer_bytes(ir, n, hosts);
        s.total_bytes = ir_saturating_add(s.total_bytes, b);
        bool output = false;
        for (int o = 0; o < ir->noutputs; o++)
            output |= ir->outputs[o] == n;
        if (n->kind == N_INPUT)
            s.input_bytes = ir_saturating_add(s.input_bytes, b);
        else if (output)
            s.output_bytes = ir_saturating_add(s.output_bytes, b);
        else
            s.intermediate_bytes = ir_saturating_add(s.intermediate_bytes, b);
    }
    return s;
}

/* For the runtime: the kernel position after which each buffer is freed
 * (-1: never), and before which it is allocated. */
void ir_buffer_lifetimes(const IrProgram *ir, int *first, int *last)
{
    int nk;
    Life *life = lifetimes(ir, &nk);
    for (int i = 0; i < ir->nnodes; i++) {
        first[i] = life[i].first;
        last[i] = life[i].last;
    }
}

int ir_kernel_order(const IrProgram *ir, int *pos)
{
    int counter = 0;
    int *span = arena_alloc(ir->arena, sizeof(int) * 2 * (size_t)(ir->nloops + 1));
    plan_order(ir, ir->steps, ir->nsteps, pos, &counter, span);
    return counter;
}

void ir_print_plan(FILE *out, const IrProgram *ir, const Source *source, const HostValue *hosts)
{
    fprintf(out, "entry %s: %d kernel%s\n", ir->entry->name, ir->nkernels, ir->nkernels == 1 ? "" : "s");
    fprintf(out, "%-6s %-10s %-14s %-22s %14s\n", "node", "kind", "name", "shape", "bytes");
    for (int i = 0; i < ir->nnodes; i++) {
        const IrNode *n = ir->nodes[i];
        int64_t b = ir_buffer_bytes(ir, n, hosts);
        if (b == 0 && !(n->kind == N_INPUT && n->param >= 0) && !n->materialised)
            continue;
        if (n->kind == N_DEAD || (n->kind == N_INPUT && n->param < 0))
            continue;
        char shape[64] = "";
        size_t used = 0;
        for (int d = 0; d < n->naxes && used < sizeof shape - 24; d++)
            used += (size_t)snprintf(shape + used, sizeof shape - used, "[%" PRId64 "]",
                                     ir_axis_extent(ir, n->axes[d], hosts));
        snprintf(shape + used, sizeof shape - used, "%s", type_to_string(ir->arena, n->elem));
        bool output = false;
        for (int o = 0; o < ir->noutputs; o++)
            output |= ir->outputs[o] == n;
        const char *role = n->kind == N_INPUT ? "input" : output ? "output" : "temporary";
        char text[32];
        fprintf(out, "n%-5d %-10s %-14s %-22s %14s\n", n->id, role, n->name ? n->name : "-", shape,
                ir_bytes_text(b, text));
    }
    PlanSummary s = ir_plan_summary(ir, hosts);
    char t1[32], t2[32], t3[32];
    fprintf(out, "inputs %s bytes, outputs %s bytes, intermediates %s bytes\n", ir_bytes_text(s.input_bytes, t1),
            ir_bytes_text(s.output_bytes, t2), ir_bytes_text(s.intermediate_bytes, t3));
    fprintf(out, "peak %s bytes\n", ir_bytes_text(s.peak_bytes, t1));
    for (int h = 0; h < ir->nhosts; h++) {
        const IrHost *host = &ir->hosts[h];
        if (host->kind != HOST_DATA)
            continue;
        int32_t line = 0, col = 0;
        if (source && host->node->range.begin >= 0)
            source_position(source, host->node->range.begin, &line, &col);
        if (host->node->kind != N_FILTER)
            fprintf(out, "the size computed at line %d (%s) is known when its kernel k%d has run; every size above that "
                         "depends on it is 0 here, and the runtime allocates the buffers it sizes once it is known\n",
                    line, host->name, host->node->kernel);
        else
            fprintf(out, "the number the %s at line %d keeps is known when its kernel k%d has run; every size above "
                         "that depends on it is its bound, %" PRId64 ", and so are the buffers the runtime allocates\n",
                    host->node->partition ? "partition" : "filter", line, host->node->kernel, hosts[h].i[0]);
    }
}

void ir_init_data_hosts(const IrProgram *ir, HostValue *hosts, const bool *known)
{
    for (int h = 0; h < ir->nhosts; h++) {
        if (ir->hosts[h].kind != HOST_DATA || (known && known[h]))
            continue;
        HostValue v;
        memset(&v, 0, sizeof v);
        /* a computed scalar has no bound: 0 until it is read back */
        if (!ir->hosts[h].bound || !ir_host_eval(ir, ir->hosts[h].bound, hosts, &v))
            v.i[0] = 0;
        hosts[h] = (HostValue){.i = {v.i[0]}, .f = {(double)v.i[0]}};
    }
}

typedef struct {
    const IrProgram *ir;
    const IrNode *node;
    bool found;
} DataUse;

static void data_use(const IrExpr *e, void *ctx)
{
    DataUse *u = ctx;
    if (e->kind == X_HOST && u->ir->hosts[e->as.host].kind == HOST_DATA) {
        const IrNode *n = u->ir->hosts[e->as.host].node;
        if (!u->node || n->id > u->node->id)
            u->node = n;
        u->found = true;
    }
    ir_each_child(e, data_use, ctx);
}

typedef struct {
    const IrProgram *ir;
    int depth;
    bool known;
} BoundUse;

/* every HOST_DATA slot e reads has a bound made, in turn, of the inputs and
 * of such slots (a filter's count, bounded by its input's length); a size a
 * reduce computes has none */
static void bound_use(const IrExpr *e, void *ctx)
{
    BoundUse *u = ctx;
    if (!u->known)
        return;
    if (e->kind == X_HOST && u->ir->hosts[e->as.host].kind == HOST_DATA) {
        const IrExpr *bound = u->ir->hosts[e->as.host].bound;
        if (!bound || u->depth > 64) {
            u->known = false;
            return;
        }
        u->depth++;
        bound_use(bound, ctx);
        u->depth--;
    }
    ir_each_child(e, bound_use, ctx);
}

bool ir_bounded_before_run(const IrProgram *ir, const IrExpr *e)
{
    BoundUse u = {ir, 0, true};
    if (e)
        bound_use(e, &u);
    return u.known;
}

bool ir_uses_data_host(const IrProgram *ir, const IrExpr *e, const IrNode **node)
{
    DataUse u = {ir, NULL, false};
    if (e)
        data_use(e, &u);
    if (node)
        *node = u.node;
    return u.found;
}
