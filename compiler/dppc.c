/* dppc.c: the dpp compiler driver.
 *
 * It reads as the pipeline: load, lex, parse, check, then either emit what
 * was asked for or run an entry point.  Today `run` uses the reference
 * interpreter; the IR, fusion and the CPU and CUDA targets come after it
 * in the same order.  The work happens on a thread with a large stack, so
 * that the bounded but deep recursion of the front end on extreme input
 * (DSL_MAX_DEPTH) can never overflow.
 *
 * Exit status: 0 on success, 1 for an error in the user's program, files
 * or arguments to the program, 2 for a misuse of dppc itself.
 */
#include "compiler.h"
#include "dpp.h"
#include "dsl.h"

#include <errno.h>
#include <math.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>

static const char usage[] =
    "usage: dppc <command> [options] FILE\n"
    "\n"
    "commands:\n"
    "  check FILE              parse and type-check FILE; print diagnostics\n"
    "  run FILE --entry NAME [ARG...]\n"
    "                          run the entry point NAME\n"
    "  --emit=tokens FILE      print the tokens of FILE\n"
    "  --emit=ast FILE         print the typed syntax tree of FILE\n"
    "  --emit=ir FILE          print the IR of each entry point, before fusion\n"
    "  --emit=fused-ir FILE    print the kernels fusion made, with their strategies\n"
    "  --emit=plan FILE --size NAME=VALUE ...\n"
    "                          list each device array, its bytes and the peak\n"
    "  --emit=c FILE           print the generated C kernels\n"
    "  --emit=cuda FILE        print the generated CUDA C kernels\n"
    "  --emit=ptx FILE [--arch=sm_90]\n"
    "                          compile the CUDA kernels with NVRTC and print the PTX\n"
    "                          (no GPU needed; --arch=compute_90 style names work too)\n"
    "  --explain-fusion FILE   name each boundary where fusion did not happen, and why\n"
    "  --check-ops FILE        test each operator for associativity and its neutral\n"
    "                          element on sampled values; exit 1 if one fails\n"
    "  --explain CODE          explain a diagnostic code such as D005\n"
    "  --help                  show this text\n"
    "  --version               show the version and the available targets\n"
    "\n"
    "options of --emit=ir, fused-ir, plan, c, cuda, ptx and --explain-fusion:\n"
    "  --entry NAME            only this entry point\n"
    "  --no-fuse               one kernel per operation, every array in memory\n"
    "  --size NAME=VALUE       a size or scalar parameter, for the plan\n"
    "  --f64                   the program with every f32 made f64 (as run --f64\n"
    "                          compiles it)\n"
    "  --pairwise              one thread's reduces folded pairwise (as run --pairwise)\n"
    "  --cuda-items=N          cuda, ptx: the most items a thread takes in a scan or\n"
    "                          reduce kernel's tile (4 to 32, a multiple of 4;\n"
    "                          default 16), for tuning\n"
    "  --cuda-threads=N        cuda, ptx: the threads of a block (64 to 512, a\n"
    "                          multiple of 32; default 256), for tuning\n"
    "  --cuda-backoff=NS       cuda, ptx: a scan's look-back sleeps NS nanoseconds\n"
    "                          before each look at a tile not yet published (0 to\n"
    "                          10000; default 0, a spin), for tuning\n"
    "\n"
    "options of run:\n"
    "  --entry NAME            the entry point to run (required)\n"
    "  --target=cpu|cuda|interp\n"
    "                          where to run it: the CPU through LLVM (the default\n"
    "                          when this build has it), an NVIDIA GPU through NVRTC\n"
    "                          and the CUDA driver, or the reference interpreter\n"
    "  --no-fuse               materialise every operation (the baseline of benchmarks)\n"
    "  --texture               cuda: sample volumes with the texture unit's trilinear\n"
    "                          filter (8-bit weights: faster, less exact; also for\n"
    "                          --emit=cuda and --emit=ptx)\n"
    "  --pairwise              cpu, cuda: a reduce one thread folds along its axis\n"
    "                          (a ray's samples, a row) is summed pairwise, in\n"
    "                          order: error log2(n) u, not n u (not one that stops\n"
    "                          early at its absorbing element)\n"
    "  --count-samples         cpu, cuda: count the volume samples taken (shown by\n"
    "                          --stats; the counting kernels are a little slower)\n"
    "  --repeat N              run the entry N more times and print their median\n"
    "                          run and kernel times (for benchmarks)\n"
    "  --threads N             CPU threads (default: one per core)\n"
    "  -o FILE.npy             write the next array result to FILE.npy; repeat it\n"
    "                          for each array of a tuple result, in order; results\n"
    "                          without a file are printed to standard output\n"
    "  --f64                   float64 mode, every f32 operation, built-in and array\n"
    "                          element in double (the accuracy oracle); f32 array\n"
    "                          results are then written as float64.  interp: f32\n"
    "                          is evaluated in double; cpu, cuda: the program is\n"
    "                          compiled with every f32 made f64, f32 arguments are\n"
    "                          widened and scalars read as f64 (also for --emit)\n"
    "  --debug                 an out-of-range array index is an error (otherwise\n"
    "                          it is clamped to the nearest element)\n"
    "  --steps N               interpreter: stop with an error after N evaluation steps\n"
    "  --cuda-items=N, --cuda-threads=N, --cuda-backoff=NS\n"
    "                          cuda: the kernels' shape, as for --emit=cuda\n"
    "  --stats                 print statistics to standard error: evaluation steps\n"
    "                          (interpreter); kernels, bytes, peak, compile and run\n"
    "                          times and the kernel cache (cpu)\n"
    "\n"
    "Arguments follow the entry's parameters in order: a number for a scalar\n"
    "(true or false for bool, 1,2,3 for a vector), a .npy file for an array.\n"
    "An array of a vector type such as [n]f32x3 is an (n, 3) float32 .npy.\n"
    "\n"
    "Compiled CPU kernels are cached in $DPP_CACHE_DIR, else $XDG_CACHE_HOME/dpp,\n"
    "else ~/.cache/dpp.  DPP_CLANG names the clang 14 binary to use.\n";

typedef struct {
    int argc;
    char **argv;
    int status;
} Job;

/* ---- explaining codes ---- */

static const char *const explanations[D_CODE_COUNT] = {
    [D_SYNTAX] = "The text does not follow dpp's grammar: a token is missing or out of place.\n"
                 "dsl/README.md gives the grammar.",
    [D_UNKNOWN_NAME] = "A name is used that no parameter, let, function, operator, type or builtin defines\n"
                       "in scope. Names are case-sensitive; types and constants must be declared\n"
                       "before use.",
    [D_TYPE] = "An operation received values of types it does not accept. dpp never converts\n"
               "implicitly: write f32(x), i32(x), ... Unsuffixed literals take the type their\n"
               "context needs.",
    [D_RANK] = "An array has a different number of dimensions than required. reduce and scan\n"
               "work over rank-1 arrays; to reduce rows, map over the rows (a segmented reduce).",
    [D_SIZE] = "Two array extents that must be equal are known to differ, for example two arrays\n"
               "of a map, or an argument whose extent is bound to another argument's.",
    [D_ARITY] = "A function, builtin, lambda or constructor is given the wrong number of arguments.",
    [D_NO_NEUTRAL] = "reduce, scan and exscan need an operator declared with 'op' and a neutral\n"
                     "element, so that the result is defined for empty arrays and the operation can\n"
                     "be split into parallel pieces: op add(a: f32, b: f32) -> f32 neutral 0.0 = a + b",
    [D_INDEX_RANGE] = "A constant index or component is outside the array, vector or tuple.",
    [D_DUPLICATE] = "A name is defined twice in the same place, or reuses a builtin's name.",
    [D_NESTING] = "The program nests brackets or expressions deeper than dppc accepts.",
    [D_LEXICAL] = "The text holds a character dpp does not use, a NUL byte, or an unterminated\n"
                  "comment or string.",
    [D_RECURSION] = "dpp functions cannot call themselves, directly or through others, because GPU\n"
                    "kernels cannot recurse. Use loop for repetition.",
    [D_INFER] = "A type cannot be inferred: annotate the lambda parameter (|x: f32| ...) or give\n"
                "the empty array a context.",
    [D_OPERATOR] = "An 'op' must take two values of one type and return that type, without arrays.",
};

static int explain(const char *code)
{
    int n = 0;
    if ((code[0] == 'D' || code[0] == 'd') && sscanf(code + 1, "%d", &n) == 1 && n > 0 && n < D_CODE_COUNT) {
        printf("D%03d: %s\n\n%s\n", n, diag_code_summary((DiagCode)n), explanations[n]);
        return 0;
    }
    fprintf(stderr, "dppc: error: unknown diagnostic code '%s' (codes are D001 to D%03d)\n", code,
            D_CODE_COUNT - 1);
    return 1;
}

/* ---- front end ---- */

typedef struct {
    Arena *arena;
    Source *source;
    TokenList tokens;
    Program *program;
    Diag diag;
} Compilation;

static void compilation_free(Compilation *c)
{
    arena_free(c->arena);
    source_free(c->source);
}

/* Load, lex, parse and check. Returns false after reporting errors. */
static bool front_end(Compilation *c, const char *path, bool check, bool promote_f32)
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
    /* Check what parsed even after syntax errors, to report more at once. */
    if (!c->diag.gave_up)
        check_program(c->arena, c->program, &c->diag);
    if (c->diag.error_count) {
        fprintf(stderr, "%d error%s generated.\n", c->diag.error_count, c->diag.error_count == 1 ? "" : "s");
        return false;
    }
    return true;
}

static void emit_tokens(const Compilation *c)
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

/* ---- arguments and results of run ---- */

static bool dtype_for(TypeKind k, dpp_dtype *out)
{
    switch (k) {
    case T_BOOL: *out = DPP_BOOL; return true;
    case T_U8: *out = DPP_U8; return true;
    case T_U16: *out = DPP_U16; return true;
    case T_F16: *out = DPP_F16; return true;
    case T_I32: *out = DPP_I32; return true;
    case T_I64: *out = DPP_I64; return true;
    case T_F32: *out = DPP_F32; return true;
    case T_F64: *out = DPP_F64; return true;
    default: return false;
    }
}


typedef struct {
    const Binding *binding;
    int64_t value;
    const char *from;
} BoundSize;

static bool parse_scalar(const char *text, TypeKind k, Value *out, const char *name)
{
    char *end;
    errno = 0;
    out->kind = VAL_SCALAR;
    if (k == T_BOOL) {
        if (strcmp(text, "true") && strcmp(text, "false")) {
            fprintf(stderr, "dppc: error: argument '%s' must be true or false, not '%s'\n", name, text);
            return false;
        }
        out->as.i = strcmp(text, "true") == 0;
        return true;
    }
    if (k == T_F32 || k == T_F64 || k == T_F16) {
        double v = strtod(text, &end);
        if (end == text || *end) {
            fprintf(stderr, "dppc: error: argument '%s' must be a number, not '%s'\n", name, text);
            return false;
        }
        out->as.f = k == T_F32 ? (double)(float)v : k == T_F16 ? f16_to_double(f16_from_double(v)) : v;
        return true;
    }
    long long v = strtoll(text, &end, 0);
    long long lo = k == T_I32 ? INT32_MIN : k == T_I64 ? INT64_MIN : 0;
    long long hi = k == T_I32 ? INT32_MAX : k == T_U8 ? 255 : k == T_U16 ? 65535 : INT64_MAX;
    if (end == text || *end || errno || v < lo || v > hi) {
        fprintf(stderr, "dppc: error: argument '%s' must be an integer from %lld to %lld, not '%s'\n", name, lo,
                hi, text);
        return false;
    }
    out->as.i = v;
    return true;
}

static bool bind_extent(BoundSize *sizes, int *count, const Size *s, int64_t got, const char *what,
                        int dim)
{
    if (s->kind == SIZE_CONST) {
        if (s->value != got) {
            fprintf(stderr, "dppc: error: %s: wrong shape: dimension %d has %lld elements, the program expects %lld\n",
                    what, dim + 1, (long long)got, (long long)s->value);
            return false;
        }
        return true;
    }
    if (s->kind != SIZE_VAR)
        return true;
    for (int i = 0; i < *count; i++)
        if (sizes[i].binding == s->var) {
            if (sizes[i].value != got) {
                fprintf(stderr,
                        "dppc: error: %s: wrong shape: dimension %d has %lld elements, but %s is %lld from %s\n",
                        what, dim + 1, (long long)got, s->var->name, (long long)sizes[i].value, sizes[i].from);
                return false;
            }
            return true;
        }
    sizes[(*count)++] = (BoundSize){s->var, got, what};
    return true;
}

/* widen: a compiled float64 run, whose f64 parameters take float32 files
 * (the runtime widens them) */
static bool load_array(const char *path, const Type *t, bool widen, BoundSize *sizes, int *size_count,
                       dpp_value *out)
{
    dpp_npy npy;
    char err[512];
    if (dpp_npy_read(path, &npy, err, sizeof err) != 0) {
        fprintf(stderr, "dppc: error: %s\n", err);
        return false;
    }
    const Type *elem = t->elem;
    int width = elem->kind == T_VEC ? elem->width : 1;
    dpp_dtype want;
    if (!dtype_for(elem->kind == T_VEC ? elem->base : elem->kind, &want)) {
        fprintf(stderr, "dppc: error: %s: arrays of %s cannot be read from .npy files\n", path,
                elem->kind == T_RECORD ? elem->name : "tuples");
        dpp_npy_free(&npy);
        return false;
    }
    bool ok = true;
    if (npy.dtype != want && !(widen && npy.dtype == DPP_F32 && want == DPP_F64)) {
        fprintf(stderr, "dppc: error: %s: wrong dtype: the file holds %s, the parameter needs %s\n", path,
                dpp_dtype_name(npy.dtype), dpp_dtype_name(want));
        ok = false;
    }
    int ndim = t->rank + (width > 1);
    if (ok && npy.ndim != ndim) {
        fprintf(stderr, "dppc: error: %s: wrong shape: the file has %d dimension%s, the parameter needs %d\n", path,
                npy.ndim, npy.ndim == 1 ? "" : "s", ndim);
        ok = false;
    }
    if (ok && width > 1 && npy.shape[ndim - 1] != width) {
        fprintf(stderr, "dppc: error: %s: wrong shape: the last dimension must be %d for %sx%d elements, not %lld\n",
                path, width, elem->base == T_F32 ? "f32" : elem->base == T_F64 ? "f64" : "i32", width,
                (long long)npy.shape[ndim - 1]);
        ok = false;
    }
    for (int d = 0; ok && d < t->rank; d++)
        ok = bind_extent(sizes, size_count, &t->dims[d], npy.shape[d], path, d);
    for (int d = 0; ok && d < t->rank; d++)
        if (npy.shape[d] > INT32_MAX) {
            fprintf(stderr, "dppc: error: %s: extent %lld exceeds the limit of 2^31-1\n", path,
                    (long long)npy.shape[d]);
            ok = false;
        }
    if (!ok) {
        dpp_npy_free(&npy);
        return false;
    }
    *out = dpp_array(&npy);
    return true;
}

/* ---- printing results as the interpreter prints values ---- */

static void print_number(TypeKind k, const dpp_value *v, int c, bool float64)
{
    switch (k) {
    case T_BOOL: fputs(v->i[c] ? "true" : "false", stdout); break;
    case T_F16: printf("%.5g", v->f[c]); break;
    case T_F32: printf(float64 ? "%.17g" : "%.9g", v->f[c]); break;
    case T_F64: printf("%.17g", v->f[c]); break;
    default: printf("%lld", (long long)v->i[c]); break;
    }
}

static double array_float(const dpp_npy *a, int64_t i)
{
    switch (a->dtype) {
    case DPP_F16: return f16_to_double(((const uint16_t *)a->data)[i]);
    case DPP_F32: return ((const float *)a->data)[i];
    case DPP_F64: return ((const double *)a->data)[i];
    default: return 0;
    }
}

static int64_t array_int(const dpp_npy *a, int64_t i)
{
    switch (a->dtype) {
    case DPP_BOOL: case DPP_U8: return ((const uint8_t *)a->data)[i];
    case DPP_U16: return ((const uint16_t *)a->data)[i];
    case DPP_I32: return ((const int32_t *)a->data)[i];
    case DPP_I64: return ((const int64_t *)a->data)[i];
    default: return 0;
    }
}

static void print_value(const Type *t, const dpp_value *v, int64_t i, bool float64);

static const dpp_npy *first_leaf(const dpp_value *v)
{
    while (v->kind == DPP_VALUE_TUPLE)
        v = &v->items[0];
    return &v->array;
}

static void print_rows(const Type *t, const dpp_value *v, int dim, int64_t offset, bool float64)
{
    const dpp_npy *leaf = first_leaf(v);
    putchar('[');
    int64_t per = 1;
    for (int d = dim + 1; d < t->rank; d++)
        per *= leaf->shape[d];
    for (int64_t i = 0; i < leaf->shape[dim]; i++) {
        if (i)
            fputs(", ", stdout);
        if (dim + 1 < t->rank)
            print_rows(t, v, dim + 1, offset + i * per, float64);
        else
            print_value(t->elem, v, offset + i, float64);
    }
    putchar(']');
}

/* A value of type t; with i >= 0, element i of an array value of elements
 * of type t (a tuple of arrays for tuple elements). */
static void print_value(const Type *t, const dpp_value *v, int64_t i, bool float64)
{
    if (t->kind == T_ARRAY) {
        print_rows(t, v, 0, 0, float64);
        return;
    }
    if (t->kind == T_TUPLE || t->kind == T_RECORD) {
        if (t->kind == T_RECORD)
            fputs(t->name, stdout);
        putchar('(');
        for (int k = 0; k < t->count; k++) {
            if (k)
                fputs(", ", stdout);
            print_value(t->fields[k], &v->items[k], i, float64);
        }
        putchar(')');
        return;
    }
    int width = t->kind == T_VEC ? t->width : 1;
    dpp_value s = {.kind = DPP_VALUE_SCALAR};
    if (i >= 0) { /* the element's lanes as a scalar */
        bool fl = v->array.dtype == DPP_F16 || v->array.dtype == DPP_F32 || v->array.dtype == DPP_F64;
        for (int c = 0; c < width; c++) {
            if (fl)
                s.f[c] = array_float(&v->array, i * width + c);
            else
                s.i[c] = array_int(&v->array, i * width + c);
        }
        v = &s;
    }
    if (width > 1)
        putchar('(');
    for (int c = 0; c < width; c++) {
        if (c)
            fputs(", ", stdout);
        print_number(t->kind == T_VEC ? t->base : t->kind, v, c, float64);
    }
    if (width > 1)
        putchar(')');
}

/* Writes array results to the -o files in order and prints the rest. */
static bool emit_results(const Type *t, const dpp_value *v, char **outputs, int output_count, int *next,
                         bool float64)
{
    if (t->kind == T_TUPLE) {
        bool ok = true;
        for (int i = 0; i < t->count; i++)
            ok &= emit_results(t->fields[i], &v->items[i], outputs, output_count, next, float64);
        return ok;
    }
    if (t->kind == T_ARRAY && *next < output_count) {
        const char *path = outputs[(*next)++];
        if (v->kind != DPP_VALUE_ARRAY) {
            fprintf(stderr, "dppc: error: %s: arrays of tuples or records cannot be written to .npy; "
                            "return a tuple of arrays instead\n", path);
            return false;
        }
        char err[512];
        if (dpp_npy_write(path, &v->array, err, sizeof err) != 0) {
            fprintf(stderr, "dppc: error: %s\n", err);
            return false;
        }
        printf("wrote %s\n", path);
        return true;
    }
    print_value(t, v, -1, float64);
    putchar('\n');
    return true;
}

typedef struct {
    dpp_target target;
    dpp_options options;
    bool stats;
    int repeat; /* runs after the first, for a median time */
} RunOptions;

static int compare_doubles(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

/* Runs the entry `repeat` more times (the first run made the result) and
 * prints the median of their run and kernel times. */
static bool repeat_runs(const RunOptions *ro, dpp_context *ctx, dpp_program *prog, const char *entry,
                        const dpp_value *values, int nargs)
{
    double *run = calloc((size_t)ro->repeat, sizeof(double)), *kernel = calloc((size_t)ro->repeat, sizeof(double));
    bool ok = run && kernel;
    for (int i = 0; i < ro->repeat && ok; i++) {
        dpp_stats before, after;
        dpp_get_stats(ctx, &before);
        dpp_value r;
        if (dpp_run(prog, entry, values, nargs, &r) != DPP_OK) {
            fprintf(stderr, "%s\n", dpp_last_error(ctx));
            ok = false;
            break;
        }
        dpp_value_free(&r);
        dpp_get_stats(ctx, &after);
        run[i] = after.run_ms - before.run_ms;
        kernel[i] = after.kernel_ms - before.kernel_ms;
    }
    if (ok) {
        qsort(run, (size_t)ro->repeat, sizeof(double), compare_doubles);
        qsort(kernel, (size_t)ro->repeat, sizeof(double), compare_doubles);
        fprintf(stderr, "dppc: %d more runs: median run %.3f ms (kernels %.3f ms), fastest %.3f ms\n", ro->repeat,
                run[ro->repeat / 2], kernel[ro->repeat / 2], run[0]);
    }
    free(run);
    free(kernel);
    return ok;
}

static void print_stats(const RunOptions *ro, const dpp_context *ctx, const dpp_stats *s)
{
    if (ro->target == DPP_TARGET_INTERP) {
        fprintf(stderr, "dppc: %lld evaluation steps, %lld volume samples taken\n", (long long)s->interp_steps,
                (long long)s->samples_evaluated);
        return;
    }
    fprintf(stderr, "dppc: target %s on %s: %lld kernel launches, %lld bytes allocated, peak %lld bytes\n",
            dpp_target_name(ro->target), dpp_context_device(ctx), (long long)s->kernels_launched,
            (long long)s->bytes_allocated, (long long)s->peak_bytes);
    if (ro->target == DPP_TARGET_CUDA)
        fprintf(stderr, "dppc: %lld launches and %lld tile-state resets on the GPU; its free memory fell by at "
                        "most %lld bytes during the run\n",
                (long long)s->device_launches, (long long)s->device_memsets, (long long)s->device_drop_bytes);
    if (ro->target == DPP_TARGET_CUDA)
        fprintf(stderr, "dppc: compile %.1f ms (NVRTC %.1f ms in %d runs), ", s->compile_ms, s->nvrtc_ms, s->nvrtc_runs);
    else
        fprintf(stderr, "dppc: compile %.1f ms (clang %.1f ms in %d runs, optimiser %.1f ms in %d runs), ",
                s->compile_ms, s->clang_ms, s->clang_runs, s->optimise_ms, s->optimiser_runs);
    fprintf(stderr, "cache %d hit%s, %d miss%s, %d rebuilt; run %.3f ms (kernels %.3f ms)\n", s->cache_hits,
            s->cache_hits == 1 ? "" : "s", s->cache_misses, s->cache_misses == 1 ? "" : "es", s->cache_rebuilt,
            s->run_ms, s->kernel_ms);
    fprintf(stderr, "dppc: %lld elements evaluated by reductions that can stop early\n",
            (long long)s->early_exit_evaluated);
    fprintf(stderr, "dppc: %lld segments reduced by the whole pool\n", (long long)s->segments_split);
    if (ro->options.count_samples)
        fprintf(stderr, "dppc: %lld volume samples taken\n", (long long)s->samples_evaluated);
}

static int run_entry(Compilation *c, const char *entry_name, char **args, int arg_count, char **outputs,
                     int output_count, const RunOptions *ro)
{
    Decl *entry = program_find(c->program, entry_name);
    if (!entry || entry->kind != DECL_ENTRY) {
        fprintf(stderr, "dppc: error: %s has no entry point '%s'", c->source->path, entry_name);
        const char *sep = "; its entry points are: ";
        for (int i = 0; i < c->program->count; i++)
            if (c->program->decls[i]->kind == DECL_ENTRY) {
                fprintf(stderr, "%s%s", sep, c->program->decls[i]->name);
                sep = ", ";
            }
        fputc('\n', stderr);
        return 1;
    }
    if (arg_count != entry->param_count) {
        fprintf(stderr, "dppc: error: entry '%s' takes %d argument%s (", entry->name, entry->param_count,
                entry->param_count == 1 ? "" : "s");
        for (int i = 0; i < entry->param_count; i++) {
            fprintf(stderr, "%s%s: ", i ? ", " : "", entry->params[i].name);
            type_print(stderr, entry->param_types[i]);
        }
        fprintf(stderr, "), but %d %s given\n", arg_count, arg_count == 1 ? "was" : "were");
        return 1;
    }
    dpp_value values[64];
    memset(values, 0, sizeof values);
    BoundSize sizes[64 * 3 + 64];
    int size_count = 0;
    int status = 0;
    /* Scalars first: an i32 parameter may name an array's extent. */
    for (int i = 0; i < arg_count && !status; i++) {
        const Type *t = entry->param_types[i];
        const char *name = entry->params[i].name;
        if (t->kind == T_ARRAY)
            continue;
        if (t->kind == T_TUPLE || t->kind == T_RECORD) {
            fprintf(stderr, "dppc: error: parameter '%s' is a tuple or record, which dppc run cannot pass\n", name);
            status = 1;
            break;
        }
        int width = t->kind == T_VEC ? t->width : 1;
        TypeKind k = t->kind == T_VEC ? t->base : t->kind;
        dpp_value *v = &values[i];
        v->kind = DPP_VALUE_SCALAR;
        v->width = width;
        dtype_for(k, &v->dtype);
        const char *p = args[i];
        for (int comp = 0; comp < width && !status; comp++) {
            char part[64];
            size_t len = strcspn(p, ",");
            if (len >= sizeof part || (comp + 1 < width && p[len] != ',') || (comp + 1 == width && p[len])) {
                fprintf(stderr, "dppc: error: argument '%s' must be %d comma-separated numbers, not '%s'\n", name,
                        width, args[i]);
                status = 1;
                break;
            }
            memcpy(part, p, len);
            part[len] = 0;
            Value s;
            if (!parse_scalar(width > 1 ? part : args[i], k, &s, name)) {
                status = 1;
                break;
            }
            bool fl = k == T_F16 || k == T_F32 || k == T_F64;
            v->f[comp] = fl ? s.as.f : (double)s.as.i;
            v->i[comp] = fl ? 0 : s.as.i;
            p += len + 1;
        }
        if (!status && t->kind == T_I32) {
            char what[128];
            snprintf(what, sizeof what, "argument '%s'", name);
            sizes[size_count++] = (BoundSize){entry->params[i].binding, v->i[0], strdup(what)};
        }
    }
    bool widen = ro->options.float64 && ro->target != DPP_TARGET_INTERP;
    for (int i = 0; i < arg_count && !status; i++)
        if (entry->param_types[i]->kind == T_ARRAY &&
            !load_array(args[i], entry->param_types[i], widen, sizes, &size_count, &values[i]))
            status = 1;
    dpp_context *ctx = NULL;
    dpp_program *prog = NULL;
    char err[1024];
    if (!status && dpp_context_create(ro->target, &ro->options, &ctx, err, sizeof err) != DPP_OK) {
        fprintf(stderr, "dppc: error: %s\n", err);
        status = 1;
    }
    if (!status && dpp_compile(ctx, c->source->path, c->source->text, (size_t)c->source->length, &prog) != DPP_OK) {
        fprintf(stderr, "%s\n", dpp_last_error(ctx));
        status = 1;
    }
    if (!status) {
        dpp_value result;
        if (dpp_run(prog, entry->name, values, arg_count, &result) != DPP_OK) {
            fprintf(stderr, "%s\n", dpp_last_error(ctx));
            status = 1;
        } else {
            int next = 0;
            bool f64 = ro->options.float64 != 0;
            if (!emit_results(entry->result_type, &result, outputs, output_count, &next, f64))
                status = 1;
            else if (next < output_count) {
                fprintf(stderr, "dppc: error: %d -o file%s given but the result has only %d array%s\n",
                        output_count, output_count == 1 ? "" : "s", next, next == 1 ? "" : "s");
                status = 1;
            }
            dpp_value_free(&result);
        }
        if (!status && ro->repeat > 0 && !repeat_runs(ro, ctx, prog, entry->name, values, arg_count))
            status = 1;
        if (ro->stats) {
            dpp_stats st;
            dpp_get_stats(ctx, &st);
            print_stats(ro, ctx, &st);
        }
    }
    dpp_program_free(prog);
    dpp_context_destroy(ctx);
    for (int i = 0; i < arg_count; i++)
        if (values[i].kind == DPP_VALUE_ARRAY)
            dpp_npy_free(&values[i].array);
    for (int i = 0; i < size_count; i++)
        if (sizes[i].from && strncmp(sizes[i].from, "argument '", 10) == 0)
            free((char *)sizes[i].from);
    return status;
}

/* ---- the compiler's views: IR, fused IR, plan, C ---- */

typedef struct {
    const char *name;
    int64_t value;
} SizeOption;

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
        if (host->kind == HOST_LOOP)
            continue;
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
    return ok;
}

typedef enum { VIEW_IR, VIEW_FUSED, VIEW_PLAN, VIEW_C, VIEW_CUDA, VIEW_PTX, VIEW_EXPLAIN } View;

static int emit_view(Compilation *c, View view, const char *entry_name, bool no_fuse, const SizeOption *sizes,
                     int nsizes, const char *arch, bool texture, bool pairwise, CudaTuning tuning)
{
    int status = 0;
    bool any = false;
    for (int i = 0; i < c->program->count; i++) {
        const Decl *d = c->program->decls[i];
        if (d->kind != DECL_ENTRY || (entry_name && strcmp(d->name, entry_name)))
            continue;
        any = true;
        Diag diag;
        diag_init(&diag, c->source, stderr);
        IrProgram *ir = ir_lower(c->arena, c->program, d, &diag);
        if (!ir) {
            status = 1;
            continue;
        }
        if (view != VIEW_IR)
            ir_fuse(ir, (FuseOptions){.no_fuse = no_fuse});
        ir->texture = texture && (view == VIEW_CUDA || view == VIEW_PTX);
        ir->pairwise = pairwise;
        ir->cuda = tuning;
        switch (view) {
        case VIEW_IR: case VIEW_FUSED:
            ir_print(stdout, ir, c->source);
            break;
        case VIEW_EXPLAIN:
            ir_explain_fusion(stdout, ir, c->source);
            break;
        case VIEW_C: case VIEW_CUDA: {
            char *code = emit_kernels(ir, view == VIEW_C ? DIALECT_C : DIALECT_CUDA, false);
            fputs(code, stdout);
            free(code);
            break;
        }
        case VIEW_PTX: {
            char *code = emit_kernels(ir, DIALECT_CUDA, false);
            char *ptx = NULL, log[16384] = "";
            size_t size = 0;
            dpp_status st = dpp_cuda_compile(code, d->name, arch, 0, &ptx, &size, log, sizeof log);
            if (st == DPP_OK) {
                fwrite(ptx, 1, size && ptx[size - 1] == 0 ? size - 1 : size, stdout);
            } else {
                fprintf(stderr, "%s: error: entry '%s': %s\n", c->source->path, d->name, log);
                status = 1;
            }
            free(ptx);
            free(code);
            break;
        }
        case VIEW_PLAN: {
            HostValue *hosts = calloc((size_t)ir->nhosts + 1, sizeof(HostValue));
            if (plan_hosts(ir, sizes, nsizes, hosts)) {
                ir_print_plan(stdout, ir, c->source, hosts);
                /* the same entry the other way, for what fusion saves */
                IrProgram *other = ir_lower(c->arena, c->program, d, &diag);
                ir_fuse(other, (FuseOptions){.no_fuse = !no_fuse});
                PlanSummary f = ir_plan_summary(no_fuse ? other : ir, hosts);
                PlanSummary u = ir_plan_summary(no_fuse ? ir : other, hosts);
                printf("fused: %d kernel%s, peak %lld bytes, intermediates %lld bytes\n",
                       (no_fuse ? other : ir)->nkernels, (no_fuse ? other : ir)->nkernels == 1 ? "" : "s",
                       (long long)f.peak_bytes, (long long)f.intermediate_bytes);
                printf("unfused: %d kernel%s, peak %lld bytes, intermediates %lld bytes\n",
                       (no_fuse ? ir : other)->nkernels, (no_fuse ? ir : other)->nkernels == 1 ? "" : "s",
                       (long long)u.peak_bytes, (long long)u.intermediate_bytes);
                printf("fusion removes %lld bytes of intermediates and %lld bytes of peak\n",
                       (long long)(u.intermediate_bytes - f.intermediate_bytes), (long long)(u.peak_bytes - f.peak_bytes));
            } else {
                status = 1;
            }
            free(hosts);
            break;
        }
        }
    }
    if (!any) {
        fprintf(stderr, "dppc: error: %s has no entry point%s%s\n", c->source->path, entry_name ? " " : "s",
                entry_name ? entry_name : "");
        return 1;
    }
    return status;
}

/* ---- command line ---- */

/* Whether a is the option "PREFIX=N"; *value is N, or -1 where N is not a
 * whole number from 0 to 1000000. */
static bool int_option(const char *a, const char *prefix, int *value)
{
    size_t len = strlen(prefix);
    if (strncmp(a, prefix, len))
        return false;
    char *end = NULL;
    long n = strtol(a + len, &end, 10);
    *value = !a[len] || *end || n < 0 || n > 1000000 ? -1 : (int)n;
    return true;
}

static int usage_error(const char *fmt, const char *arg);

/* Whether a is --cuda-items=, --cuda-threads= or --cuda-backoff=, read into
 * *t; *status is then 0, or a usage error's status for a bad value. */
static bool tuning_option(const char *a, CudaTuning *t, int *status)
{
    *status = 0;
    if (int_option(a, "--cuda-items=", &t->items)) {
        if (!cuda_items_valid(t->items) || t->items == 0)
            *status = usage_error("--cuda-items needs " CUDA_ITEMS_RULE ", not '%s'", a + 13);
    } else if (int_option(a, "--cuda-threads=", &t->threads)) {
        if (!cuda_threads_valid(t->threads) || t->threads == 0)
            *status = usage_error("--cuda-threads needs " CUDA_THREADS_RULE ", not '%s'", a + 15);
    } else if (int_option(a, "--cuda-backoff=", &t->backoff_ns)) {
        if (!cuda_backoff_valid(t->backoff_ns))
            *status = usage_error("--cuda-backoff needs nanoseconds " CUDA_BACKOFF_RULE ", not '%s'", a + 15);
    } else {
        return false;
    }
    return true;
}

static int usage_error(const char *fmt, const char *arg)
{
    fputs("dppc: error: ", stderr);
    fprintf(stderr, fmt, arg);
    fputs("\n(see dppc --help)\n", stderr);
    return 2;
}

static int dppc_main(int argc, char **argv)
{
    if (argc < 2)
        return usage_error("%s", "no command given");
    const char *cmd = argv[1];
    if (!strcmp(cmd, "--help") || !strcmp(cmd, "-h") || !strcmp(cmd, "help")) {
        fputs(usage, stdout);
        return 0;
    }
    if (!strcmp(cmd, "--version")) {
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
    if (!strcmp(cmd, "--explain")) {
        if (argc != 3)
            return usage_error("%s", "--explain takes one diagnostic code");
        return explain(argv[2]);
    }
    if (!strncmp(cmd, "--emit=", 7) || !strcmp(cmd, "--explain-fusion")) {
        const char *what = cmd[2] == 'e' && cmd[3] == 'm' ? cmd + 7 : "explain-fusion";
        View view = VIEW_IR;
        bool front_only = !strcmp(what, "tokens") || !strcmp(what, "ast");
        if (!strcmp(what, "ir"))
            view = VIEW_IR;
        else if (!strcmp(what, "fused-ir"))
            view = VIEW_FUSED;
        else if (!strcmp(what, "plan"))
            view = VIEW_PLAN;
        else if (!strcmp(what, "c"))
            view = VIEW_C;
        else if (!strcmp(what, "cuda"))
            view = VIEW_CUDA;
        else if (!strcmp(what, "ptx"))
            view = VIEW_PTX;
        else if (!strcmp(what, "explain-fusion"))
            view = VIEW_EXPLAIN;
        else if (!front_only)
            return usage_error("unknown --emit kind '%s' (tokens, ast, ir, fused-ir, plan, c, cuda or ptx)", what);
        const char *file = NULL, *entry = NULL, *arch = "sm_90";
        bool no_fuse = false, texture = false, float64 = false, pairwise = false;
        CudaTuning tuning = {0};
        int bad = 0;
        SizeOption *sizes = calloc((size_t)argc, sizeof(SizeOption));
        int nsizes = 0;
        for (int i = 2; i < argc; i++) {
            const char *a = argv[i];
            if (!front_only && (!strcmp(a, "--entry") || !strcmp(a, "--size"))) {
                if (i + 1 >= argc) {
                    free(sizes);
                    return usage_error("%s needs a value", a);
                }
                const char *v = argv[++i];
                if (!strcmp(a, "--entry")) {
                    entry = v;
                    continue;
                }
                const char *eq = strchr(v, '=');
                char *end = NULL;
                long long n = eq ? strtoll(eq + 1, &end, 10) : -1;
                if (!eq || eq == v || !*(eq + 1) || *end || n < 0) {
                    free(sizes);
                    return usage_error("--size needs NAME=VALUE with a non-negative integer, not '%s'", v);
                }
                sizes[nsizes].name = strndup(v, (size_t)(eq - v));
                sizes[nsizes++].value = n;
            } else if (!front_only && !strcmp(a, "--no-fuse")) {
                no_fuse = true;
            } else if (!front_only && !strcmp(a, "--f64")) {
                float64 = true;
            } else if (!front_only && !strcmp(a, "--pairwise")) {
                pairwise = true;
            } else if (view == VIEW_PTX && !strncmp(a, "--arch=", 7) && a[7]) {
                arch = a + 7;
            } else if ((view == VIEW_PTX || view == VIEW_CUDA) && !strcmp(a, "--texture")) {
                texture = true;
            } else if ((view == VIEW_PTX || view == VIEW_CUDA) && tuning_option(a, &tuning, &bad)) {
                if (bad) {
                    free(sizes);
                    return bad;
                }
            } else if (a[0] == '-' && a[1]) {
                free(sizes);
                return usage_error("unknown option '%s'", a);
            } else if (!file) {
                file = a;
            } else {
                free(sizes);
                return usage_error("%s needs exactly one FILE", cmd);
            }
        }
        if (!file) {
            free(sizes);
            return usage_error("%s needs exactly one FILE", cmd);
        }
        bool tokens = !strcmp(what, "tokens");
        Compilation c;
        bool ok = front_end(&c, file, !tokens, float64);
        int status = ok ? 0 : 1;
        if (ok || (tokens && c.source)) {
            if (tokens)
                emit_tokens(&c);
            else if (!strcmp(what, "ast"))
                ast_print(stdout, c.source, c.program);
            else if (ok)
                status = emit_view(&c, view, entry, no_fuse, sizes, nsizes, arch, texture, pairwise, tuning);
        }
        compilation_free(&c);
        for (int i = 0; i < nsizes; i++)
            free((char *)sizes[i].name);
        free(sizes);
        return status;
    }
    if (!strcmp(cmd, "--check-ops")) {
        if (argc != 3)
            return usage_error("%s", "--check-ops needs exactly one FILE");
        Compilation c;
        bool ok = front_end(&c, argv[2], true, false);
        int failed = ok ? check_ops(stdout, c.program, c.source) : 0;
        compilation_free(&c);
        return ok ? (failed ? 1 : 0) : 1;
    }
    if (!strcmp(cmd, "check")) {
        if (argc != 3)
            return usage_error("%s", "check needs exactly one FILE");
        Compilation c;
        bool ok = front_end(&c, argv[2], true, false);
        compilation_free(&c);
        return ok ? 0 : 1;
    }
    if (!strcmp(cmd, "run")) {
        const char *file = NULL, *entry = NULL;
        char **args = calloc((size_t)argc, sizeof(char *));
        char **outputs = calloc((size_t)argc, sizeof(char *));
        int arg_count = 0, output_count = 0;
        RunOptions ro = {.target = DPP_HAVE_CPU ? DPP_TARGET_CPU : DPP_TARGET_INTERP};
        dpp_options_default(&ro.options);
        bool rest = false, tuned = false;
        CudaTuning tuning = {0};
        int status = 0, bad = 0;
        for (int i = 2; i < argc && !status; i++) {
            const char *a = argv[i];
            if (rest || a[0] != '-' || (a[1] >= '0' && a[1] <= '9') || a[1] == '.') {
                if (!file)
                    file = a;
                else
                    args[arg_count++] = argv[i];
            } else if (!strcmp(a, "--")) {
                rest = true;
            } else if (!strcmp(a, "--entry") || !strcmp(a, "-o") || !strcmp(a, "--steps") ||
                       !strcmp(a, "--threads")) {
                if (i + 1 >= argc) {
                    status = usage_error("%s needs a value", a);
                    break;
                }
                const char *v = argv[++i];
                if (!strcmp(a, "--entry"))
                    entry = v;
                else if (!strcmp(a, "-o"))
                    outputs[output_count++] = argv[i];
                else {
                    char *end;
                    long long n = strtoll(v, &end, 10);
                    if (*end || n <= 0 || (a[2] == 't' && n > 4096))
                        status = usage_error(a[2] == 't' ? "--threads needs an integer from 1 to 4096, not '%s'"
                                                         : "--steps needs a positive integer, not '%s'", v);
                    else if (a[2] == 't')
                        ro.options.threads = (int)n;
                    else
                        ro.options.step_budget = n;
                }
            } else if (!strncmp(a, "--target=", 9)) {
                const char *t = a + 9;
                if (!strcmp(t, "interp"))
                    ro.target = DPP_TARGET_INTERP;
                else if (!strcmp(t, "cpu"))
                    ro.target = DPP_TARGET_CPU;
                else if (!strcmp(t, "cuda"))
                    ro.target = DPP_TARGET_CUDA;
                else
                    status = usage_error("unknown target '%s' (interp, cpu or cuda)", t);
            } else if (!strcmp(a, "--f64")) {
                ro.options.float64 = 1;
            } else if (!strcmp(a, "--debug")) {
                ro.options.debug = 1;
            } else if (!strcmp(a, "--no-fuse")) {
                ro.options.no_fuse = 1;
            } else if (!strcmp(a, "--texture")) {
                ro.options.texture = 1;
            } else if (!strcmp(a, "--pairwise")) {
                ro.options.pairwise = 1;
            } else if (!strcmp(a, "--count-samples")) {
                ro.options.count_samples = 1;
            } else if (!strcmp(a, "--repeat") && i + 1 < argc) {
                char *end;
                long n = strtol(argv[++i], &end, 10);
                if (*end || n < 0 || n > 100000)
                    status = usage_error("--repeat needs a count from 0 to 100000, not '%s'", argv[i]);
                ro.repeat = (int)n;
            } else if (!strcmp(a, "--stats")) {
                ro.stats = true;
            } else if (tuning_option(a, &tuning, &bad)) {
                status = bad;
                tuned = true;
            } else {
                status = usage_error("unknown option '%s'", a);
            }
        }
        if (!status && !file)
            status = usage_error("%s", "run needs a FILE");
        if (!status && !entry)
            status = usage_error("%s", "run needs --entry NAME");
        if (!status && ro.target == DPP_TARGET_INTERP && ro.options.pairwise)
            status = usage_error("%s", "--pairwise needs --target=cpu or cuda (the interpreter's reduce is the left "
                                       "fold that defines the result)");
        if (!status && ro.target != DPP_TARGET_INTERP && ro.options.step_budget)
            status = usage_error("%s", "--steps needs --target=interp"); /* a property of the interpreter */
        if (!status && tuned && ro.target != DPP_TARGET_CUDA)
            status = usage_error("%s", "--cuda-items, --cuda-threads and --cuda-backoff need --target=cuda");
        ro.options.cuda_items = tuning.items;
        ro.options.cuda_threads = tuning.threads;
        ro.options.cuda_backoff_ns = tuning.backoff_ns;
        if (!status && ro.target == DPP_TARGET_CUDA && ro.options.float64 && ro.options.texture)
            status = usage_error("%s", "--f64 and --texture do not go together (the texture unit filters in float)");
        if (!status) {
            Compilation c;
            if (front_end(&c, file, true, ro.options.float64 && ro.target != DPP_TARGET_INTERP))
                status = run_entry(&c, entry, args, arg_count, outputs, output_count, &ro);
            else
                status = 1;
            compilation_free(&c);
        }
        free(args);
        free(outputs);
        return status;
    }
    return usage_error("unknown command '%s'", cmd);
}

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
