/* pipeline.c: the compiler's one entry, in the order its stages run.
 *
 *   lower   typed AST of one entry -> IR dataflow graph     (lower.c)
 *   fuse    nodes -> kernels, strategies, plan steps        (fuse.c)
 *   emit    kernels -> C or CUDA C source text              (emit_*.c)
 *
 * The buffer plan's sizes need the run's host values, so the plan itself
 * is evaluated later (plan.c) from what this returns.  dppc and the
 * runtime's dpp_compile both come here; neither repeats a stage.
 */
#include "compiler.h"

#include <stdlib.h>

bool compile_entry(Arena *arena, const Program *program, const Decl *entry, const CompileOptions *options,
                   CompileStage last, Dialect dialect, Diag *diag, CompiledEntry *out)
{
    *out = (CompiledEntry){0};
    CompileOptions o = *options;
    if (dialect != DIALECT_CUDA)
        o.texture = false; /* the C dialect has no texture unit */
    o.costly_math = dialect != DIALECT_CUDA;
    IrProgram *ir = ir_lower(arena, program, entry, &o, diag);
    if (!ir)
        return false;
    out->ir = ir;
    if (last == STAGE_LOWER)
        return true;
    /* what the CUDA dialect does not print yet: a sort inside a map (a
     * segmented sort) and a reduce_by_index whose element no atomic
     * update holds (a tuple, say) */
    if (dialect == DIALECT_CUDA && last == STAGE_EMIT)
        for (int i = 0; i < ir->nnodes; i++) {
            const IrNode *n = ir->nodes[i];
            const char *what = n->kind == N_SORT && n->naxes > 1 ? "a sort inside a map (a segmented sort)"
                               : n->kind == N_HIST && !abi_atomic_elem(n->elem)
                                   ? "a reduce_by_index whose element is not a single number"
                                   : NULL;
            if (what) {
                diag_error(diag, D_TYPE, n->range, "%s runs on the interpreter and the CPU target only so far; the "
                           "CUDA target does not support it yet", what);
                diag_note(diag, NO_RANGE, "dppc run --target=cpu (or --target=interp) runs this program");
                return false;
            }
        }
    ir_fuse(ir);
    if (last == STAGE_FUSE)
        return true;
    out->code = emit_kernels(ir, dialect, diag);
    return out->code != NULL;
}
