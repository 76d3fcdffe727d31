/* ir.c: walking the IR (the graph's types are in compiler.h): axes'
 * union-find, children and reads of an expression, identity reads.
 */
#include "compiler.h"

int ir_find(const IrProgram *ir, int axis)
{
    while (ir->axes[axis].parent != axis)
        axis = ir->axes[axis].parent;
    return axis;
}

void ir_each_child(const IrExpr *e, IrVisit fn, void *ctx)
{
    switch (e->kind) {
    case X_LET: fn(e->as.let.value, ctx); fn(e->as.let.body, ctx); break;
    case X_UNARY: fn(e->as.op.a, ctx); break;
    case X_BINARY: fn(e->as.op.a, ctx); fn(e->as.op.b, ctx); break;
    case X_IF: fn(e->as.if_.cond, ctx); fn(e->as.if_.then_, ctx); fn(e->as.if_.else_, ctx); break;
    case X_MATH: case X_CONVERT:
        for (int i = 0; i < e->as.math.count; i++)
            fn(e->as.math.args[i], ctx);
        break;
    case X_MAKE:
        for (int i = 0; i < e->as.make.count; i++)
            fn(e->as.make.items[i], ctx);
        break;
    case X_GET: fn(e->as.get.base, ctx); break;
    case X_READ: case X_SAMPLE: case X_LOOKUP:
        for (int i = 0; i < e->as.read.count; i++)
            fn(e->as.read.idx[i], ctx);
        if (e->as.read.arg)
            fn(e->as.read.arg, ctx);
        break;
    case X_LOOP: fn(e->as.loop.init, ctx); fn(e->as.loop.count, ctx); fn(e->as.loop.body, ctx); break;
    case X_OPCALL: fn(e->as.opcall.a, ctx); fn(e->as.opcall.b, ctx); break;
    default: break;
    }
}

typedef struct {
    IrVisit fn;
    void *ctx;
} ReadVisit;

static void visit_reads(const IrExpr *e, void *ctx)
{
    ReadVisit *v = ctx;
    if (e->kind == X_READ || e->kind == X_SAMPLE || e->kind == X_LOOKUP)
        v->fn(e, v->ctx);
    ir_each_child(e, visit_reads, v);
}

int ir_op_index(const IrProgram *ir, const Decl *op)
{
    for (int i = 0; i < ir->nops; i++)
        if (ir->ops[i] == op)
            return i;
    return -1;
}

void ir_each_read(const IrExpr *e, IrVisit fn, void *ctx)
{
    if (!e)
        return;
    ReadVisit v = {fn, ctx};
    visit_reads(e, &v);
}


bool ir_is_axis(const IrProgram *ir, const IrExpr *e, int axis)
{
    return e->kind == X_AXIS && ir_find(ir, e->as.axis) == ir_find(ir, axis);
}

bool ir_is_identity_read(const IrProgram *ir, const IrExpr *read)
{
    const IrNode *n = read->as.read.node;
    if (read->kind != X_READ || read->as.read.count != n->naxes)
        return false;
    for (int i = 0; i < n->naxes; i++)
        if (!ir_is_axis(ir, read->as.read.idx[i], n->axes[i]))
            return false;
    return true;
}
