/* lower_ops.c: user operators (op declarations) as IR.
 *
 * Each operator used by the entry becomes a function of two variables
 * (IrOp), with its neutral element, whether it commutes (its body equals
 * itself with the operands exchanged), and its absorbing pattern as
 * per-component values compared within the declared tolerance.
 */
#include "lower.h"

static IrExpr *constant(Lower *L, const Expr *e)
{
    LVal *v = lw_lower(L, e, NULL);
    return L->failed || v->kind != LV_EXPR ? lw_int(L, 0, TYPE_I32) : v->expr;
}

static double const_value(const IrExpr *e)
{
    if (e->kind == X_CONST)
        return type_is_float(e->type) ? e->as.c.f : (double)e->as.c.i;
    if (e->kind == X_UNARY && e->as.op.op == TOK_MINUS)
        return -const_value(e->as.op.a);
    return 0;
}

/* Whether x is y with the variables a and b exchanged, taking the operands
 * of commutative arithmetic in either order.  Conservative: reads, samples,
 * loops and operator calls never match. */
/* an integer scalar, or a vector of integers */
static bool integer_type(const Type *ty)
{
    TypeKind k = ty->kind == T_VEC ? ty->base : ty->kind;
    return k == T_I32 || k == T_I64 || k == T_U8 || k == T_U16;
}

static bool swapped_equal(const IrExpr *x, const IrExpr *y, int a, int b)
{
    if (x->kind != y->kind || !type_equal(x->type, y->type))
        return false;
    switch (x->kind) {
    case X_CONST: return x->as.c.i == y->as.c.i && memcmp(&x->as.c.f, &y->as.c.f, sizeof(double)) == 0;
    case X_HOST: return x->as.host == y->as.host;
    case X_AXIS: return x->as.axis == y->as.axis;
    case X_VAR: {
        int v = y->as.var == a ? b : y->as.var == b ? a : y->as.var;
        return x->as.var == v;
    }
    case X_LET:
        return x->as.let.var == y->as.let.var && swapped_equal(x->as.let.value, y->as.let.value, a, b) &&
               swapped_equal(x->as.let.body, y->as.let.body, a, b);
    case X_UNARY: return x->as.op.op == y->as.op.op && swapped_equal(x->as.op.a, y->as.op.a, a, b);
    case X_BINARY: {
        if (x->as.op.op != y->as.op.op)
            return false;
        if (swapped_equal(x->as.op.a, y->as.op.a, a, b) && swapped_equal(x->as.op.b, y->as.op.b, a, b))
            return true;
        TokenKind t = x->as.op.op;
        bool commutes = t == TOK_PLUS || t == TOK_STAR ||
                        (integer_type(x->as.op.a->type) && (t == TOK_AMP || t == TOK_PIPE || t == TOK_CARET));
        return commutes && swapped_equal(x->as.op.a, y->as.op.b, a, b) && swapped_equal(x->as.op.b, y->as.op.a, a, b);
    }
    case X_IF:
        return swapped_equal(x->as.if_.cond, y->as.if_.cond, a, b) &&
               swapped_equal(x->as.if_.then_, y->as.if_.then_, a, b) &&
               swapped_equal(x->as.if_.else_, y->as.if_.else_, a, b);
    case X_MATH: case X_CONVERT: {
        if (x->as.math.fn != y->as.math.fn || x->as.math.count != y->as.math.count)
            return false;
        bool in_order = true;
        for (int i = 0; i < x->as.math.count && in_order; i++)
            in_order = swapped_equal(x->as.math.args[i], y->as.math.args[i], a, b);
        if (in_order)
            return true;
        /* min and max of integers commute (of floats they do not, bit for
         * bit: a NaN or a zero's sign picks a side) */
        return x->kind == X_MATH && integer_type(x->type) && x->as.math.count == 2 &&
               (x->as.math.fn == BUILTIN_MIN || x->as.math.fn == BUILTIN_MAX) &&
               swapped_equal(x->as.math.args[0], y->as.math.args[1], a, b) &&
               swapped_equal(x->as.math.args[1], y->as.math.args[0], a, b);
    }
    case X_MAKE:
        if (x->as.make.count != y->as.make.count)
            return false;
        for (int i = 0; i < x->as.make.count; i++)
            if (!swapped_equal(x->as.make.items[i], y->as.make.items[i], a, b))
                return false;
        return true;
    case X_GET: return x->as.get.index == y->as.get.index && swapped_equal(x->as.get.base, y->as.get.base, a, b);
    default: return false;
    }
}

/* Operators become functions of two variables; the absorbing pattern
 * becomes per-component values compared within the tolerance. */
void lw_ops(Lower *L)
{
    IrProgram *ir = L->ir;
    ir->opinfo = arena_alloc(L->arena, sizeof(IrOp) * (size_t)(ir->nops ? ir->nops : 1));
    for (int i = 0; i < ir->nops; i++) {
        const Decl *d = ir->ops[i];
        IrOp *op = &ir->opinfo[i];
        op->decl = d;
        op->a = lw_new_var(L, d->params[0].name, d->param_types[0], NULL);
        op->b = lw_new_var(L, d->params[1].name, d->param_types[1], NULL);
        int first = ir->nvars;
        Env *env = lw_bind(L, NULL, d->params[0].binding, lv_expr(L, lw_var(L, op->a)));
        env = lw_bind(L, env, d->params[1].binding, lv_expr(L, lw_var(L, op->b)));
        op->body = lw_close_over(L, lw_scalar(L, d->body, env), first);
        op->neutral = lw_close_over(L, constant(L, d->neutral), 0);
        op->commutative = swapped_equal(op->body, op->body, op->a, op->b);
        const IrExpr *x = op->body;
        op->adds = x->kind == X_BINARY && x->as.op.op == TOK_PLUS && x->as.op.a->kind == X_VAR &&
                   x->as.op.b->kind == X_VAR &&
                   ((x->as.op.a->as.var == op->a && x->as.op.b->as.var == op->b) ||
                    (x->as.op.a->as.var == op->b && x->as.op.b->as.var == op->a));
        const Expr *ab = d->absorbing;
        if (ab) {
            op->tolerance = d->tolerance ? const_value(constant(L, d->tolerance)) : 0.0;
            if (ab->kind == E_TUPLE) {
                for (int k = 0; k < ab->as.list.count && op->nabsorb < 4; k++) {
                    if (ab->as.list.items[k]->kind == E_WILDCARD)
                        continue;
                    op->absorb_index[op->nabsorb] = k;
                    op->absorb_value[op->nabsorb++] = constant(L, ab->as.list.items[k]);
                }
            } else if (ab->kind != E_WILDCARD) {
                op->absorb_index[0] = -1;
                op->absorb_value[0] = constant(L, ab);
                op->nabsorb = 1;
            }
        }
        if (L->failed)
            return;
    }
}

