/* fuzz_dsl.c: libFuzzer target over the whole front end and interpreter.
 *
 * Each input is a dpp source: it is lexed, parsed and checked; when it
 * checks, every entry point whose parameters are all scalars runs in the
 * interpreter under a step budget and a memory budget, so that no input
 * can hang or exhaust the machine.  Diagnostics go to /dev/null.  Any
 * crash, sanitizer report, leak or internal compiler error is a finding.
 *
 * Every entry is printed in both dialects.  Built with DPP_FUZZ_COMPILE and
 * run with DPP_FUZZ_COMPILE=1 in the environment, what is printed is also
 * compiled: C by clang -fsyntax-only (DPP_FUZZ_CLANG, default clang), CUDA
 * by NVRTC when it can be loaded; a kernel file that does not compile is a
 * finding too (the compiler must have refused the program instead).
 */
#include "compiler.h"
#include "dsl.h"

#include <signal.h>
#include <stdlib.h>
#include <string.h>

#ifdef DPP_FUZZ_COMPILE
#include "cuda_lib.h"

static bool compiling(void)
{
    static int on = -1;
    if (on < 0) {
        const char *e = getenv("DPP_FUZZ_COMPILE");
        on = e && strcmp(e, "0") != 0;
        if (on)
            signal(SIGPIPE, SIG_IGN); /* a compiler that exits early must not kill the fuzzer */
    }
    return on;
}

static void compile_c(const char *code)
{
    const char *cc = getenv("DPP_FUZZ_CLANG");
    char command[1024];
    snprintf(command, sizeof command, "'%s' -fsyntax-only -x c -std=c11 -w -", cc && *cc ? cc : "clang");
    FILE *p = popen(command, "w");
    if (!p) {
        perror("fuzz: cannot start the C compiler");
        abort();
    }
    fputs(code, p);
    int status = pclose(p);
    if (status != 0) {
        fprintf(stderr, "fuzz: the emitted C does not compile (%s: status %d)\n", command, status);
        abort();
    }
}

static void compile_cuda(const char *code, const char *name)
{
    static int have = -1;
    static char log[1 << 16];
    if (have < 0) {
        have = nvrtc_available(log, sizeof log, NULL, NULL);
        if (!have)
            fprintf(stderr, "fuzz: CUDA kernels are printed, not compiled: %s\n", log);
    }
    if (!have)
        return;
    char *ptx = NULL;
    size_t size = 0;
    if (dpp_cuda_compile(code, name, "compute_90", 0, &ptx, &size, log, sizeof log) != DPP_OK) {
        fprintf(stderr, "fuzz: the emitted CUDA does not compile:\n%s\n", log);
        abort();
    }
    free(ptx);
}
#else
static bool compiling(void) { return false; }
static void compile_c(const char *code) { (void)code; }
static void compile_cuda(const char *code, const char *name) { (void)code, (void)name; }
#endif

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static FILE *sink(void)
{
    static FILE *null_file;
    if (!null_file)
        null_file = fopen("/dev/null", "w");
    return null_file;
}

/* Every entry through lowering, fusion (both ways) and the kernel printer:
 * none may crash on any checked program; unsupported constructs are
 * diagnostics. */
static void compile_entries(const Program *program, const Source *source)
{
    for (int i = 0; i < program->count; i++) {
        const Decl *d = program->decls[i];
        if (d->kind != DECL_ENTRY)
            continue;
        for (int mode = 0; mode < 4; mode++) {
            bool no_fuse = mode & 1;
            Dialect dialect = mode & 2 ? DIALECT_CUDA : DIALECT_C;
            Arena *arena = arena_new();
            Diag diag;
            diag_init(&diag, source, sink());
            CompileOptions options = {.no_fuse = no_fuse, .debug = no_fuse};
            CompiledEntry compiled;
            if (compile_entry(arena, program, d, &options, STAGE_EMIT, dialect, &diag, &compiled)) {
                if (compiling() && dialect == DIALECT_C)
                    compile_c(compiled.code);
                else if (compiling())
                    compile_cuda(compiled.code, d->name);
                free(compiled.code);
            }
            if (diag.internal_count)
                abort(); /* an internal compiler error is a finding */
            arena_free(arena);
        }
    }
}

static void run_entries(const Program *program, const Source *source)
{
    InterpOptions options = {.step_budget = 200000, .memory_budget = 64 << 20};
    for (int i = 0; i < program->count; i++) {
        const Decl *d = program->decls[i];
        if (d->kind != DECL_ENTRY || d->param_count > 8)
            continue;
        Value args[8];
        bool scalar_only = true;
        for (int p = 0; p < d->param_count; p++) {
            const Type *t = d->param_types[p];
            memset(&args[p], 0, sizeof args[p]);
            if (t->kind == T_ARRAY || t->kind == T_TUPLE || t->kind == T_RECORD) {
                scalar_only = false;
                break;
            }
            args[p].kind = t->kind == T_VEC ? VAL_VEC : VAL_SCALAR;
            if (type_is_float(t) || t->kind == T_F16)
                args[p].as.f = 3.0;
            else if (t->kind == T_VEC)
                args[p].as.v[0] = args[p].as.v[1] = args[p].as.v[2] = args[p].as.v[3] = 1.0;
            else
                args[p].as.i = 3;
        }
        if (!scalar_only)
            continue;
        for (int mode = 0; mode < 2; mode++) {
            options.float64 = mode == 1;
            options.debug = mode == 1;
            Interp *interp = interp_new(program, source, options);
            Value result;
            if (interp_run(interp, d, args, &result))
                value_release(result);
            interp_free(interp);
        }
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    Source *source = source_from_memory("fuzz.dpp", (const char *)data, size);
    if (!source)
        return 0;
    Arena *arena = arena_new();
    Diag diag;
    diag_init(&diag, source, sink());
    TokenList tokens = lex_source(arena, source, &diag);
    Program *program = parse_program(arena, source, &tokens, &diag);
    if (!diag.gave_up && check_program(arena, program, &diag) && diag.error_count == 0) {
        compile_entries(program, source);
        run_entries(program, source);
    }
    arena_free(arena);
    source_free(source);
    return 0;
}
