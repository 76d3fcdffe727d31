/* print.c: the IR as text (--emit=ir, --emit=fused-ir), fusion
 * boundaries (--explain-fusion), host evaluation of extents and the
 * buffer plan (--emit=plan). */
#include "compiler.h"

#include <inttypes.h>
#include <math.h>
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

int64_t ir_kernel_extent(const IrProgram *ir, const IrKernel *k, const HostValue *hosts)
{
    int64_t n = 1;
    for (int d = 0; d < k->npar; d++)
        n *= ir_axis_extent(ir, k->par[d], hosts);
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
        count *= ir_axis_extent(ir, n->axes[d], hosts);
    return count * (int64_t)ir_type_size(n->elem);
}

/* ---- expressions ---- */

static void print_expr(FILE *out, const IrProgram *ir, const IrExpr *e, int depth);

static void print_axis(FILE *out, const IrProgram *ir, int axis)
{
    fprintf(out, "a%d", ir_find(ir, axis));
}

static void print_node_ref(FILE *out, const IrNode *n)
{
    fprintf(out, "n%d", n->id);
}

static const char *op_text(TokenKind op)
{
    switch (op) {
    case TOK_PLUS: return "+"; case TOK_MINUS: return "-"; case TOK_STAR: return "*";
    case TOK_SLASH: return "/"; case TOK_PERCENT: return "%"; case TOK_EQ: return "==";
    case TOK_NE: return "!="; case TOK_LT: return "<"; case TOK_LE: return "<=";
    case TOK_GT: return ">"; case TOK_GE: return ">="; case TOK_ANDAND: return "&&";
    case TOK_OROR: return "||"; case TOK_NOT: return "!"; case TOK_AMP: return "&";
    case TOK_PIPE: return "|"; case TOK_CARET: return "^"; case TOK_TILDE: return "~";
    case TOK_SHL: return "<<"; case TOK_SHR: return ">>";
    default: return "?";
    }
}

static void print_expr(FILE *out, const IrProgram *ir, const IrExpr *e, int depth)
{
    if (depth > 40) {
        fputs("...", out);
        return;
    }
    switch (e->kind) {
    case X_CONST:
        if (type_is_float(e->type))
            fprintf(out, "%.9g", e->as.c.f);
        else
            fprintf(out, "%" PRId64, e->as.c.i);
        break;
    case X_HOST: fprintf(out, "%s", ir->hosts[e->as.host].name); break;
    case X_AXIS: print_axis(out, ir, e->as.axis); break;
    case X_VAR: fprintf(out, "%s.%d", ir->vars[e->as.var].name, e->as.var); break;
    case X_LET:
        fprintf(out, "let %s.%d = ", ir->vars[e->as.let.var].name, e->as.let.var);
        print_expr(out, ir, e->as.let.value, depth + 1);
        fputs("; ", out);
        print_expr(out, ir, e->as.let.body, depth + 1);
        break;
    case X_UNARY:
        fputs(op_text(e->as.op.op), out);
        print_expr(out, ir, e->as.op.a, depth + 1);
        break;
    case X_BINARY:
        fputc('(', out);
        print_expr(out, ir, e->as.op.a, depth + 1);
        fprintf(out, " %s ", op_text(e->as.op.op));
        print_expr(out, ir, e->as.op.b, depth + 1);
        fputc(')', out);
        break;
    case X_IF:
        fputs("(if ", out);
        print_expr(out, ir, e->as.if_.cond, depth + 1);
        fputs(" then ", out);
        print_expr(out, ir, e->as.if_.then_, depth + 1);
        fputs(" else ", out);
        print_expr(out, ir, e->as.if_.else_, depth + 1);
        fputc(')', out);
        break;
    case X_MATH: case X_CONVERT:
        if (e->kind == X_CONVERT)
            type_print(out, e->type);
        else
            fputs(builtin_name(e->as.math.fn), out);
        fputc('(', out);
        for (int i = 0; i < e->as.math.count; i++) {
            if (i)
                fputs(", ", out);
            print_expr(out, ir, e->as.math.args[i], depth + 1);
        }
        fputc(')', out);
        break;
    case X_MAKE:
        fputc('(', out);
        for (int i = 0; i < e->as.make.count; i++) {
            if (i)
                fputs(", ", out);
            print_expr(out, ir, e->as.make.items[i], depth + 1);
        }
        fputc(')', out);
        break;
    case X_GET:
        print_expr(out, ir, e->as.get.base, depth + 1);
        fprintf(out, ".%d", e->as.get.index);
        break;
    case X_READ: case X_SAMPLE: case X_LOOKUP:
        if (e->kind != X_READ)
            fputs(e->kind == X_SAMPLE ? "sample(" : "lookup(", out);
        print_node_ref(out, e->as.read.node);
        for (int i = 0; i < e->as.read.count; i++) {
            fputc('[', out);
            print_expr(out, ir, e->as.read.idx[i], depth + 1);
            fputc(']', out);
        }
        if (e->kind != X_READ) {
            fputs(", ", out);
            print_expr(out, ir, e->as.read.arg, depth + 1);
            fputc(')', out);
        }
        break;
    case X_LOOP:
        fprintf(out, "loop (%s.%d = ", ir->vars[e->as.loop.state].name, e->as.loop.state);
        print_expr(out, ir, e->as.loop.init, depth + 1);
        fprintf(out, ") for %s.%d < ", ir->vars[e->as.loop.index].name, e->as.loop.index);
        print_expr(out, ir, e->as.loop.count, depth + 1);
        fputs(" do ", out);
        print_expr(out, ir, e->as.loop.body, depth + 1);
        break;
    case X_OPCALL:
        fprintf(out, "%s(", e->as.opcall.op->name);
        print_expr(out, ir, e->as.opcall.a, depth + 1);
        fputs(", ", out);
        print_expr(out, ir, e->as.opcall.b, depth + 1);
        fputc(')', out);
        break;
    }
}

static const char *kind_name(IrNodeKind k)
{
    switch (k) {
    case N_INPUT: return "input";
    case N_MAP: return "map";
    case N_REDUCE: return "reduce";
    case N_SCAN: return "scan";
    case N_EXSCAN: return "exscan";
    default: return "dead";
    }
}

static void print_line(FILE *out, const Source *source, Range r)
{
    if (!source || r.begin < 0)
        return;
    int32_t line, col;
    source_position(source, r.begin, &line, &col);
    fprintf(out, "  (line %d)", line);
}

static void print_node(FILE *out, const IrProgram *ir, const IrNode *n, const Source *source)
{
    fprintf(out, "  n%d = %s", n->id, kind_name(n->kind));
    if (n->op)
        fprintf(out, "(%s)", n->op->name);
    fputs(" [", out);
    for (int d = 0; d < n->naxes; d++) {
        if (d)
            fputc(' ', out);
        print_axis(out, ir, n->axes[d]);
    }
    fputs("] ", out);
    type_print(out, n->elem);
    if (n->kind == N_REDUCE || n->kind == N_SCAN || n->kind == N_EXSCAN) {
        fputs(" along ", out);
        print_axis(out, ir, n->red_axis);
    }
    if (n->name)
        fprintf(out, " '%s'", n->name);
    if (n->kind == N_INPUT)
        fprintf(out, n->param >= 0 ? " parameter %d" : " loop state", n->param);
    if (n->loop >= 0)
        fprintf(out, " in loop %d", n->loop);
    if (ir->fused && n->kind != N_INPUT && !n->inlined)
        fputs(n->materialised ? " -> memory" : " -> registers", out);
    print_line(out, source, n->range);
    fputc('\n', out);
    if (n->value) {
        fputs("      = ", out);
        print_expr(out, ir, n->value, 0);
        fputc('\n', out);
    }
}

static const char *strategy_text(const IrProgram *ir, const IrKernel *k)
{
    (void)ir;
    switch (k->strategy) {
    case STRAT_ELEMENTS: return "elements: many elements per task";
    case STRAT_SEGMENTS: return "segments: a sequential loop per element; many segments per task when short, "
                                "one per task when long";
    case STRAT_REDUCE: return "reduce: the whole pool over one segment, partial results per task combined in order";
    case STRAT_SCAN: return "scan: the whole pool over one segment, reduce then scan, carries between tasks in order";
    }
    return "?";
}

void ir_print(FILE *out, const IrProgram *ir, const Source *source)
{
    fprintf(out, "entry %s\n", ir->entry->name);
    fputs("axes:", out);
    for (int a = 0; a < ir->naxes; a++) {
        if (ir_find(ir, a) != a)
            continue;
        fprintf(out, " a%d=", a);
        print_expr(out, ir, ir->axes[a].extent, 0);
    }
    fputc('\n', out);
    for (int i = 0; i < ir->nloops; i++) {
        const IrLoop *l = ir->loops[i];
        fprintf(out, "loop %d: %s times", l->id, "count");
        fputs(" = ", out);
        print_expr(out, ir, l->count, 0);
        fputs(", state", out);
        for (int s = 0; s < l->nstate; s++)
            fprintf(out, " n%d (from n%d, next n%d%s)", l->state[s]->id, l->init[s]->id, l->result[s]->id,
                    l->in_place && l->in_place[s] ? ", in place" : "");
        print_line(out, source, l->range);
        fputc('\n', out);
    }
    if (!ir->fused) {
        for (int i = 0; i < ir->nnodes; i++)
            if (ir->nodes[i]->kind != N_DEAD)
                print_node(out, ir, ir->nodes[i], source);
    } else {
        for (int i = 0; i < ir->nnodes; i++)
            if (ir->nodes[i]->kind == N_INPUT)
                print_node(out, ir, ir->nodes[i], source);
        bool any = false;
        for (int i = 0; i < ir->nnodes; i++)
            if (ir->nodes[i]->inlined) {
                if (!any)
                    fputs("inlined (recomputed wherever read):\n", out);
                any = true;
                print_node(out, ir, ir->nodes[i], source);
            }
        for (int i = 0; i < ir->nkernels; i++) {
            const IrKernel *k = ir->kernels[i];
            fprintf(out, "kernel k%d: parallel over [", k->id);
            for (int d = 0; d < k->npar; d++) {
                if (d)
                    fputc(' ', out);
                print_axis(out, ir, k->par[d]);
            }
            fputc(']', out);
            if (k->loop >= 0)
                fprintf(out, " in loop %d", k->loop);
            fprintf(out, "; strategy %s", strategy_text(ir, k));
            if (k->nloops) {
                fputs("; inner loops", out);
                for (int l = 0; l < k->nloops; l++) {
                    fputc(' ', out);
                    print_axis(out, ir, k->loops[l].axis);
                }
            }
            if (k->early_exit)
                fputs("; stops early at an absorbing element", out);
            if (k->split)
                fprintf(out, "; the whole pool per segment when segments are few and long (n%d)", k->split->id);
            fputc('\n', out);
            for (int j = 0; j < k->nnodes; j++)
                print_node(out, ir, k->nodes[j], source);
        }
    }
    fputs("outputs:", out);
    for (int i = 0; i < ir->noutputs; i++)
        fprintf(out, " n%d", ir->outputs[i]->id);
    fputc('\n', out);
}

void ir_explain_fusion(FILE *out, const IrProgram *ir, const Source *source)
{
    int kernels = ir->nkernels;
    fprintf(out, "%s: %d kernel%s, %d boundar%s where a value goes through memory\n", ir->entry->name, kernels,
            kernels == 1 ? "" : "s", ir->nboundaries, ir->nboundaries == 1 ? "y" : "ies");
    for (int i = 0; i < ir->nloops; i++) {
        const IrLoop *l = ir->loops[i];
        int32_t line = 0, col = 0;
        if (l->range.begin >= 0)
            source_position(source, l->range.begin, &line, &col);
        fprintf(out, "%s:%d:%d: not fused: loop %d stays on the host, one launch per iteration: %s\n",
                source->path, line, col, l->id, l->host_reason ? l->host_reason : "it holds array state");
    }
    for (int i = 0; i < ir->nboundaries; i++) {
        const IrBoundary *b = &ir->boundaries[i];
        int32_t line = 0, col = 0, pline = 0, pcol = 0;
        if (b->where.begin >= 0)
            source_position(source, b->where.begin, &line, &col);
        if (b->producer->range.begin >= 0)
            source_position(source, b->producer->range.begin, &pline, &pcol);
        fprintf(out, "%s:%d:%d: not fused: %s n%d", source->path, line, col, kind_name(b->consumer->kind),
                b->consumer->id);
        fprintf(out, " reads %s n%d", kind_name(b->producer->kind), b->producer->id);
        if (b->producer->name)
            fprintf(out, " '%s'", b->producer->name);
        fprintf(out, " (line %d) from memory: %s\n", pline, b->reason);
    }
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
                bytes *= 2;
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
                live += ir_buffer_bytes(ir, ir->nodes[i], hosts);
        if (live > s.peak_bytes)
            s.peak_bytes = live;
    }
    for (int i = 0; i < ir->nnodes; i++) {
        const IrNode *n = ir->nodes[i];
        int64_t b = ir_buffer_bytes(ir, n, hosts);
        s.total_bytes += b;
        bool output = false;
        for (int o = 0; o < ir->noutputs; o++)
            output |= ir->outputs[o] == n;
        if (n->kind == N_INPUT)
            s.input_bytes += b;
        else if (output)
            s.output_bytes += b;
        else
            s.intermediate_bytes += b;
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
        fprintf(out, "n%-5d %-10s %-14s %-22s %14" PRId64 "\n", n->id, role, n->name ? n->name : "-", shape, b);
    }
    PlanSummary s = ir_plan_summary(ir, hosts);
    fprintf(out, "inputs %" PRId64 " bytes, outputs %" PRId64 " bytes, intermediates %" PRId64 " bytes\n",
            s.input_bytes, s.output_bytes, s.intermediate_bytes);
    fprintf(out, "peak %" PRId64 " bytes\n", s.peak_bytes);
    (void)source;
}
