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
    IrProgram *ir = ir_lower(arena, program, entry, &o, diag);
    if (!ir)
        return false;
    out->ir = ir;
    if (last == STAGE_LOWER)
        return true;
    if (dialect == DIALECT_CUDA && last == STAGE_EMIT)
        for (int i = 0; i < ir->nnodes; i++)
            if (ir->nodes[i]->kind == N_HIST || ir->nodes[i]->kind == N_SCATTER || ir->nodes[i]->kind == N_SORT ||
                ir->nodes[i]->kind == N_FILTER) {
                IrNodeKind kind = ir->nodes[i]->kind;
                diag_error(diag, D_TYPE, ir->nodes[i]->range, "%s runs on the interpreter and the CPU target only "
                           "so far; the CUDA target does not support it yet",
                           kind == N_HIST      ? "reduce_by_index"
                           : kind == N_SCATTER ? "scatter"
                           : kind == N_SORT    ? "sort"
                           : ir->nodes[i]->partition ? "partition" : "filter");
                diag_note(diag, NO_RANGE, "dppc run --target=cpu (or --target=interp) runs this program");
                return false;
            }
    ir_fuse(ir);
    if (last == STAGE_FUSE)
        return true;
    out->code = emit_kernels(ir, dialect, diag);
    return out->code != NULL;
}
