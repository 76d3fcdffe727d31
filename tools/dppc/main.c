/* main.c: the dpp compiler driver, read as the pipeline.
 *
 *   options (options.c) -> front end: load, lex, parse, check (dsl.h)
 *   -> per entry: lower, fuse, plan, emit (compile_entry, compiler.h)
 *   -> print what --emit asked for, or run the entry (run.c, dpp.h)
 *
 * The work happens on a thread with a large stack, so that the bounded but
 * deep recursion of the front end on extreme input (DSL_MAX_DEPTH) can
 * never overflow.
 */
#include "dppc.h"

#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static void compilation_free(Compilation *c)
{
    arena_free(c->arena);
    source_free(c->source);
}

/* Load and lex, then (unless only the tokens are wanted) parse and check.
 * Returns false after reporting errors. */
static bool front_end(Compilation *c, const char *path, bool check, bool promote_f32, const Command *cmd)
{
    memset(c, 0, sizeof *c);
    c->source = source_load(path, stderr);
    if (!c->source)
        return false;
    c->arena = arena_new();
    diag_init(&c->diag, c->source, stderr);
    c->tokens = lex_source(c->arena, c->source, &c->diag);
    if (!check)
        return c->diag.error_count == 0;
    c->program = parse_program(c->arena, c->source, &c->tokens, &c->diag);
    c->program->promote_f32 = promote_f32;
    c->program->type_bindings = cmd->types;
    c->program->type_binding_count = cmd->ntypes;
    /* Check what parsed even after syntax errors, to report more at once. */
    if (!c->diag.gave_up)
        check_program(c->arena, c->program, &c->diag);
    if (c->diag.error_count) {
        fprintf(stderr, "%d error%s generated.\n", c->diag.error_count, c->diag.error_count == 1 ? "" : "s");
        return false;
    }
    return true;
}

static void print_tokens(const Compilation *c)
{
    for (int32_t i = 0; i < c->tokens.count; i++) {
        const Token *t = &c->tokens.tokens[i];
        int32_t line, col;
        source_position(c->source, t->range.begin, &line, &col);
        printf("%d:%d\t%s", line, col, lex_token_name(t->kind));
        if (t->kind == TOK_IDENT || t->kind == TOK_INT || t->kind == TOK_FLOAT || t->kind == TOK_STRING)
            printf("\t%.*s", (int)(t->range.end - t->range.begin), c->source->text + t->range.begin);
        putchar('\n');
    }
}

static int print_version(void)
{
    printf("dppc %s\ntargets: interpreter (available); cpu (%s); ", DPP_VERSION,
           DPP_HAVE_CPU ? "available: Clang, LLVM and ORC JIT" : "not in this build: no LLVM");
    dpp_context *ctx = NULL;
    char why[1024];
    if (dpp_context_create(DPP_TARGET_CUDA, NULL, &ctx, why, sizeof why) == DPP_OK) {
        printf("cuda (available: %s)\n", dpp_context_device(ctx));
        dpp_context_destroy(ctx);
    } else {
        printf("cuda (%s)\n", why);
    }
    return 0;
}

/* ---- the compiler's views: IR, fused IR, plan, C, CUDA, PTX ---- */

/* The value of every host slot from --size NAME=VALUE (extents by the size
 * names of the parameters, scalars by parameter name). */
static bool plan_hosts(const IrProgram *ir, const SizeOption *opts, int nopts, HostValue *hosts)
{
    const Decl *e = ir->entry;
    bool ok = true;
    for (int h = 0; h < ir->nhosts; h++) {
        const IrHost *host = &ir->hosts[h];
        const char *name = host->name;
        if (host->kind == HOST_DIM) {
            const Size *s = &e->param_types[host->param]->dims[host->dim];
            if (s->kind == SIZE_CONST) {
                hosts[h].i[0] = s->value;
                continue;
            }
            if (s->kind == SIZE_VAR)
                name = s->var->name;
        }
        if (host->kind == HOST_LOOP || host->kind == HOST_DATA)
            continue; /* a loop's index; a size the program computes: its bound, below */
        bool found = false;
        for (int i = 0; i < nopts; i++)
            if (!strcmp(opts[i].name, name)) {
                hosts[h].i[0] = opts[i].value;
                hosts[h].f[0] = (double)opts[i].value;
                found = true;
            }
        if (!found && (host->kind == HOST_DIM || host->type->kind == T_I32)) {
            fprintf(stderr, "dppc: error: the plan of '%s' needs --size %s=VALUE\n", e->name, name);
            ok = false;
        }
    }
    ir_init_data_hosts(ir, hosts, NULL);
    return ok;
}

/* The plan, then what fusion saves against the same entry compiled the
 * other way (fused against --no-fuse). */
static int show_plan(const Compilation *c, const Command *cmd, const IrProgram *ir)
{
    HostValue *hosts = calloc((size_t)ir->nhosts + 1, sizeof(HostValue));
    if (!hosts || !plan_hosts(ir, cmd->sizes, cmd->nsizes, hosts)) {
        free(hosts);
        return 1;
    }
    ir_print_plan(stdout, ir, c->source, hosts);
    CompileOptions other_options = cmd->compile;
    other_options.no_fuse = !cmd->compile.no_fuse;
    CompiledEntry other;
    Diag diag;
    diag_init(&diag, c->source, stderr);
    if (!compile_entry(c->arena, c->program, ir->entry, &other_options, STAGE_FUSE, DIALECT_C, &diag, &other)) {
        free(hosts);
        return 1;
    }
    const IrProgram *fused = cmd->compile.no_fuse ? other.ir : ir, *unfused = cmd->compile.no_fuse ? ir : other.ir;
    PlanSummary f = ir_plan_summary(fused, hosts), u = ir_plan_summary(unfused, hosts);
    char t1[32], t2[32];
    printf("fused: %d kernel%s, peak %s bytes, intermediates %s bytes\n", fused->nkernels,
           fused->nkernels == 1 ? "" : "s", ir_bytes_text(f.peak_bytes, t1), ir_bytes_text(f.intermediate_bytes, t2));
    printf("unfused: %d kernel%s, peak %s bytes, intermediates %s bytes\n", unfused->nkernels,
           unfused->nkernels == 1 ? "" : "s", ir_bytes_text(u.peak_bytes, t1),
           ir_bytes_text(u.intermediate_bytes, t2));
    if (f.peak_bytes == IR_TOO_LARGE || u.peak_bytes == IR_TOO_LARGE || u.intermediate_bytes == IR_TOO_LARGE)
        printf("these sizes overflow 64 bits: no machine can run them\n");
    else
        printf("fusion removes %lld bytes of intermediates and %lld bytes of peak\n",
               (long long)(u.intermediate_bytes - f.intermediate_bytes), (long long)(u.peak_bytes - f.peak_bytes));
    free(hosts);
    return 0;
}

static int show_ptx(const Compilation *c, const Command *cmd, const Decl *entry, const char *code)
{
    char *ptx = NULL, log[16384] = "";
    size_t size = 0;
    int status = 0;
    if (dpp_cuda_compile(code, entry->name, cmd->arch, 0, &ptx, &size, log, sizeof log) == DPP_OK) {
        fwrite(ptx, 1, size && ptx[size - 1] == 0 ? size - 1 : size, stdout);
    } else {
        fprintf(stderr, "%s: error: entry '%s': %s\n", c->source->path, entry->name, log);
        status = 1;
    }
    free(ptx);
    return status;
}

/* Compiles each entry (or the one named) as far as the view needs and
 * prints it. */
static int show_entries(const Compilation *c, const Command *cmd)
{
    View view = cmd->view;
    CompileStage last = view == VIEW_IR ? STAGE_LOWER
                        : view == VIEW_C || view == VIEW_CUDA || view == VIEW_PTX ? STAGE_EMIT
                                                                                   : STAGE_FUSE;
    Dialect dialect = view == VIEW_CUDA || view == VIEW_PTX ? DIALECT_CUDA : DIALECT_C;
    int status = 0;
    bool any = false;
    for (int i = 0; i < c->program->count; i++) {
        const Decl *d = c->program->decls[i];
        if (d->kind != DECL_ENTRY || (cmd->entry && strcmp(d->name, cmd->entry)))
            continue;
        any = true;
        Diag diag;
        diag_init(&diag, c->source, stderr);
        CompiledEntry compiled;
        if (!compile_entry(c->arena, c->program, d, &cmd->compile, last, dialect, &diag, &compiled)) {
            status = 1;
            continue;
        }
        switch (view) {
        case VIEW_IR: case VIEW_FUSED: ir_print(stdout, compiled.ir, c->source); break;
        case VIEW_EXPLAIN: ir_explain_fusion(stdout, compiled.ir, c->source); break;
        case VIEW_C: case VIEW_CUDA: fputs(compiled.code, stdout); break;
        case VIEW_PTX: status |= show_ptx(c, cmd, d, compiled.code); break;
        case VIEW_PLAN: status |= show_plan(c, cmd, compiled.ir); break;
        case VIEW_TOKENS: case VIEW_AST: break;
        }
        free(compiled.code);
    }
    if (!any) {
        fprintf(stderr, "dppc: error: %s has no entry point%s%s\n", c->source->path, cmd->entry ? " " : "s",
                cmd->entry ? cmd->entry : "");
        return 1;
    }
    return status;
}

/* ---- the pipeline ---- */

static int dppc_main(int argc, char **argv)
{
    Command cmd;
    int status = options_parse(argc, argv, &cmd);
    if (status < 0) {
        switch (cmd.kind) {
        case CMD_HELP: fputs(dppc_usage, stdout); status = 0; break;
        case CMD_VERSION: status = print_version(); break;
        case CMD_EXPLAIN: status = explain_code(cmd.code); break;
        default: {
            Compilation c;
            bool tokens_only = cmd.kind == CMD_EMIT && cmd.view == VIEW_TOKENS;
            bool ok = front_end(&c, cmd.file, !tokens_only, cmd.float64, &cmd);
            status = ok ? 0 : 1;
            /* the operators' sampled checks, once, before anything is shown or run */
            if (ok && !tokens_only && cmd.kind != CMD_CHECK_OPS && cmd.op_checks != DPP_CHECK_OPS_OFF &&
                check_ops(stderr, c.program, c.source, false) && cmd.op_checks == DPP_CHECK_OPS_ERROR) {
                fprintf(stderr, "dppc: error: an operator failed its checks (--op-checks=error)\n");
                ok = false;
                status = 1;
            }
            if (tokens_only && c.source)
                print_tokens(&c);
            else if (ok && cmd.kind == CMD_CHECK_OPS)
                status = check_ops(stdout, c.program, c.source, true) ? 1 : 0;
            else if (ok && cmd.kind == CMD_EMIT && cmd.view == VIEW_AST)
                ast_print(stdout, c.source, c.program);
            else if (ok && cmd.kind == CMD_EMIT)
                status = show_entries(&c, &cmd);
            else if (ok && cmd.kind == CMD_RUN)
                status = run_entry(&c, &cmd);
            compilation_free(&c);
        }
        }
    }
    command_free(&cmd);
    return status;
}

typedef struct {
    int argc;
    char **argv;
    int status;
} Job;

static void *job_thread(void *arg)
{
    Job *job = arg;
    job->status = dppc_main(job->argc, job->argv);
    fflush(stdout);
    return NULL;
}

int main(int argc, char **argv)
{
    Job job = {argc, argv, 0};
    pthread_attr_t attr;
    pthread_t thread;
    if (pthread_attr_init(&attr) != 0 || pthread_attr_setstacksize(&attr, (size_t)512 << 20) != 0 ||
        pthread_create(&thread, &attr, job_thread, &job) != 0) {
        /* Fall back to the main thread's stack. */
        return dppc_main(argc, argv);
    }
    pthread_join(thread, NULL);
    pthread_attr_destroy(&attr);
    return job.status;
}
