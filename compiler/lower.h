/* lower.h: what the lowering files share (lower.c, lower_loop.c,
 * lower_ops.c); private to them.  The public entry is ir_lower in
 * compiler.h.  Helpers carry the lw_ prefix (lv_ for LVal makers), so
 * that nothing here can collide with a name outside the room.
 */
#ifndef DPP_LOWER_H
#define DPP_LOWER_H

#include "compiler.h"

#include <string.h>

typedef struct LVal LVal;
typedef struct Env Env;

typedef enum { LV_EXPR, LV_VIEW, LV_FUNC, LV_SPACE, LV_TUPLE } LValKind;

struct LVal {
    LValKind kind;
    IrExpr *expr;                              /* LV_EXPR */
    IrNode *node;                              /* LV_VIEW */
    int count;                                 /* LV_VIEW: prefix length; LV_SPACE: rank; LV_TUPLE */
    IrExpr *idx[IR_MAX_AXES];                  /* LV_VIEW prefix; LV_SPACE extents */
    const Expr *lambda;                        /* LV_FUNC */
    const Decl *fn;
    Env *env;
    LVal **items;                              /* LV_TUPLE */
};

struct Env {
    const Binding *binding;
    LVal *value;
    Env *next;
};

typedef struct {
    IrProgram *ir;
    Arena *arena;
    Diag *diag;
    int nctx;
    int ctx[IR_MAX_AXES];
    int npar;
    int par[IR_MAX_AXES];
    int loop;       /* current host loop */
    int scalar_loops; /* depth of scalar loops being lowered */
    Range where;      /* the expression being lowered */
    int64_t exprs;    /* IR expressions made, against LOWER_MAX_EXPRS */
    bool failed;
} Lower;

/* Calls are inlined, so a program's IR can grow exponentially in its text
 * (a function calling the one before it twice, 40 deep, doubles 40
 * times): past this many IR expressions lowering stops with a located
 * error at the call that went past it. */
#define LOWER_MAX_EXPRS ((int64_t)1 << 21)

#define GROW(ptr, count, cap)                                                             \
    do {                                                                                  \
        if ((count) == (cap)) {                                                           \
            (cap) = (cap) ? 2 * (cap) : 16;                                               \
            void *grown = arena_alloc(L->arena, (size_t)(cap) * sizeof *(ptr));           \
            if (count)                                                                    \
                memcpy(grown, (ptr), (size_t)(count) * sizeof *(ptr));                    \
            (ptr) = grown;                                                                \
        }                                                                                 \
    } while (0)


/* Errors: a located "not supported by the compiled backends" that points
 * to the interpreter; sets L->failed. */
void lw_unsupported(Lower *L, Range where, const char *fmt, ...) __attribute__((format(printf, 3, 4)));

/* IR expressions, variables, axes, hosts and nodes. */
IrExpr *lw_mk(Lower *L, IrExprKind kind, Type *type, Range range);
IrExpr *lw_int(Lower *L, int64_t v, Type *type);
IrExpr *lw_axis(Lower *L, int axis);
IrExpr *lw_host(Lower *L, int host);
IrExpr *lw_var(Lower *L, int var);
IrExpr *lw_read(Lower *L, IrNode *node, int count, IrExpr *const *idx, Range range);
int lw_new_var(Lower *L, const char *name, Type *type, IrExpr *def);
int lw_new_axis(Lower *L, IrExpr *extent);
int lw_new_host(Lower *L, HostKind kind, const char *name, Type *type, int param, int dim);
IrNode *lw_new_node(Lower *L, IrNodeKind kind, Type *elem, Range range);
void lw_unify(Lower *L, int a, int b); /* two axes become one (union-find) */
/* Two extents a zip makes one: the same by their form, or else checked by
 * the runtime before the loop they are in runs (IrExtentCheck). */
bool lw_same_extent(const IrProgram *ir, const IrExpr *a, const IrExpr *b);
void lw_check_extents(Lower *L, IrExpr *first, IrExpr *other, Range where);

/* Wraps e in the definitions of its free variables numbered min_var or
 * more, so that it stands alone. */
IrExpr *lw_close_over(Lower *L, IrExpr *e, int min_var);

/* LVals and environments. */
LVal *lv_new(Lower *L, LValKind kind);
LVal *lv_expr(Lower *L, IrExpr *e);
LVal *lv_view(Lower *L, IrNode *node, int count, IrExpr *const *idx);
int lw_view_rank(const LVal *v);
IrExpr *lw_view_extent(Lower *L, const LVal *v, int d);
Env *lw_bind(Lower *L, Env *env, const Binding *b, LVal *v);
Env *lw_bind_pattern(Lower *L, Env *env, const Pattern *p, LVal *v, Type *type);

/* Lowering expressions (lower.c). */
LVal *lw_lower(Lower *L, const Expr *e, Env *env);
IrExpr *lw_scalar(Lower *L, const Expr *e, Env *env); /* a scalar expression's IR */
LVal *lw_as_view(Lower *L, LVal *v, Range where);
LVal *lw_result_view(Lower *L, LVal *body, int outer, Range where, const char *name);

/* Loops and loop-map interchange (lower_loop.c). */
LVal *lw_loop(Lower *L, const Expr *e, Env *env);
IrNode *lw_as_node(Lower *L, LVal *v, Range where); /* a value as a node over exactly its axes */

/* Operators as functions of two variables, with neutral and absorbing
 * elements (lower_ops.c). */
void lw_ops(Lower *L);
/* Adds an operator to ir->ops (it must not be there yet). */
void lw_add_op(Lower *L, const Decl *op);

#endif
