/* print.c: the IR as text (--emit=ir, --emit=fused-ir) and the fusion
 * boundaries (--explain-fusion). */
#include "compiler.h"

#include <inttypes.h>
#include <math.h>
#include <string.h>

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
    case N_HIST: return "reduce_by_index";
    case N_SCATTER: return "scatter";
    case N_SORT: return "sort";
    case N_FILTER: return "filter";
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
    if (n->kind == N_REDUCE || n->kind == N_SCAN || n->kind == N_EXSCAN || n->kind == N_HIST ||
        n->kind == N_SCATTER || n->kind == N_FILTER) {
        fputs(n->kind == N_HIST || n->kind == N_SCATTER || n->kind == N_FILTER ? " from " : " along ", out);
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
    case STRAT_FILTER: return "filter: the whole pool counts what each chunk keeps, then each chunk writes at its offset";
    case STRAT_SORT: return "sort: the elements computed over the whole pool, then a stable radix sort by key over it";
    case STRAT_HIST:
        return k->hist && k->hist->kind == N_SCATTER
                   ? "scatter: the whole pool over the positions, each index claimed by its highest position, then written"
                   : "histogram: the whole pool over the values, into a partial histogram per task combined in "
                     "order (atomic updates of the result when bins are many)";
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
    for (int c = 0; c < ir->nchecks; c++) {
        const IrExtentCheck *k = &ir->checks[c];
        fputs("check: ", out);
        print_expr(out, ir, k->first, 0);
        fputs(" == ", out);
        print_expr(out, ir, k->other, 0);
        if (k->loop >= 0)
            fprintf(out, " in loop %d", k->loop);
        if (k->when) {
            fputs(" if ", out);
            print_expr(out, ir, k->when, 0);
        }
        fputs(": zipped lengths", out);
        print_line(out, source, k->range);
        fputc('\n', out);
    }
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
