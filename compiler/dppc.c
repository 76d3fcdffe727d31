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
    "                          run the entry point NAME in the reference interpreter\n"
    "  --emit=tokens FILE      print the tokens of FILE\n"
    "  --emit=ast FILE         print the typed syntax tree of FILE\n"
    "  --explain CODE          explain a diagnostic code such as D005\n"
    "  --help                  show this text\n"
    "  --version               show the version and the available targets\n"
    "\n"
    "options of run:\n"
    "  --entry NAME            the entry point to run (required)\n"
    "  -o FILE.npy             write the next array result to FILE.npy; repeat it\n"
    "                          for each array of a tuple result, in order; results\n"
    "                          without a file are printed to standard output\n"
    "  --f64                   float64 mode: evaluate every f32 operation, built-in\n"
    "                          and array element in double (the accuracy oracle);\n"
    "                          f32 array results are then written as float64\n"
    "  --debug                 an out-of-range array index is an error (otherwise\n"
    "                          it is clamped to the nearest element)\n"
    "  --steps N               stop with an error after N evaluation steps\n"
    "  --stats                 print evaluation steps to standard error\n"
    "\n"
    "Arguments follow the entry's parameters in order: a number for a scalar\n"
    "(true or false for bool, 1,2,3 for a vector), a .npy file for an array.\n"
    "An array of a vector type such as [n]f32x3 is an (n, 3) float32 .npy.\n"
    "\n"
    "Targets: the reference interpreter is always available; the CPU (LLVM)\n"
    "and CUDA targets are not part of this build yet.\n";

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
static bool front_end(Compilation *c, const char *path, bool check)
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

static Storage storage_of_dtype(dpp_dtype d)
{
    static const Storage map[] = {STORE_BOOL, STORE_U8, STORE_U16, STORE_F16, STORE_I32, STORE_I64, STORE_F32,
                                  STORE_F64};
    return map[d];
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

static bool load_array(Interp *interp, const char *path, const Type *t, BoundSize *sizes,
                       int *size_count, Value *out)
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
    if (npy.dtype != want) {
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
    Array *a = array_new(interp, (Type *)elem, t->rank, npy.shape);
    if (!a) {
        fprintf(stderr, "dppc: error: %s: out of memory\n", path);
        dpp_npy_free(&npy);
        return false;
    }
    if (a->storage == storage_of_dtype(npy.dtype)) {
        memcpy(a->data, npy.data, (size_t)npy.count * dpp_dtype_size(npy.dtype));
    } else { /* f32 data held as double in float64 mode */
        for (int64_t i = 0; i < npy.count; i++)
            ((double *)a->data)[i] = ((float *)npy.data)[i];
    }
    dpp_npy_free(&npy);
    out->kind = VAL_ARRAY;
    out->as.array = a;
    return true;
}

static bool save_array(const char *path, const Array *a)
{
    dpp_npy npy = {0};
    static const dpp_dtype map[] = {DPP_BOOL, DPP_U8, DPP_U16, DPP_F16, DPP_I32, DPP_I64, DPP_F32, DPP_F64};
    if (a->storage == STORE_VALUE) {
        fprintf(stderr, "dppc: error: %s: arrays of tuples or records cannot be written to .npy; "
                        "return a tuple of arrays instead\n", path);
        return false;
    }
    npy.dtype = map[a->storage];
    npy.ndim = a->rank;
    for (int d = 0; d < a->rank; d++)
        npy.shape[d] = a->shape[d];
    if (a->components > 1)
        npy.shape[npy.ndim++] = a->components;
    npy.count = a->count * a->components;
    npy.data = a->data;
    char err[512];
    if (dpp_npy_write(path, &npy, err, sizeof err) != 0) {
        fprintf(stderr, "dppc: error: %s\n", err);
        return false;
    }
    return true;
}

/* Writes array results to the -o files in order and prints the rest. */
static bool emit_results(const Type *t, Value v, char **outputs, int output_count, int *next, bool float64)
{
    if (t->kind == T_TUPLE) {
        bool ok = true;
        for (int i = 0; i < t->count; i++)
            ok &= emit_results(t->fields[i], v.as.tuple->items[i], outputs, output_count, next, float64);
        return ok;
    }
    if (t->kind == T_ARRAY && *next < output_count) {
        const char *path = outputs[(*next)++];
        if (!save_array(path, v.as.array))
            return false;
        printf("wrote %s\n", path);
        return true;
    }
    value_print(stdout, t, v, float64);
    putchar('\n');
    return true;
}

static int run_entry(Compilation *c, const char *entry_name, char **args, int arg_count, char **outputs,
                     int output_count, InterpOptions options, bool stats)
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
    Interp *interp = interp_new(c->program, c->source, options);
    Value values[64] = {{0}};
    BoundSize sizes[64 * 3 + 64];
    int size_count = 0;
    int status = 0;
    /* Scalars first: an i32 parameter may name an array's extent. */
    for (int i = 0; i < arg_count && !status; i++) {
        const Type *t = entry->param_types[i];
        const char *name = entry->params[i].name;
        if (t->kind == T_ARRAY)
            continue;
        if (t->kind == T_VEC) {
            values[i].kind = VAL_VEC;
            const char *p = args[i];
            for (int k = 0; k < t->width && !status; k++) {
                char part[64];
                size_t len = strcspn(p, ",");
                if (len >= sizeof part || (k + 1 < t->width && p[len] != ',') || (k + 1 == t->width && p[len])) {
                    fprintf(stderr, "dppc: error: argument '%s' must be %d comma-separated numbers, not '%s'\n",
                            name, t->width, args[i]);
                    status = 1;
                    break;
                }
                memcpy(part, p, len);
                part[len] = 0;
                Value s;
                if (!parse_scalar(part, t->base, &s, name))
                    status = 1;
                values[i].as.v[k] = t->base == T_I32 ? (double)s.as.i : s.as.f;
                p += len + 1;
            }
        } else if (t->kind == T_TUPLE || t->kind == T_RECORD) {
            fprintf(stderr, "dppc: error: parameter '%s' is a tuple or record, which dppc run cannot pass\n", name);
            status = 1;
        } else if (!parse_scalar(args[i], t->kind, &values[i], name)) {
            status = 1;
        } else if (t->kind == T_I32) {
            char what[128];
            snprintf(what, sizeof what, "argument '%s'", name);
            sizes[size_count++] = (BoundSize){entry->params[i].binding, values[i].as.i, strdup(what)};
        }
    }
    for (int i = 0; i < arg_count && !status; i++)
        if (entry->param_types[i]->kind == T_ARRAY &&
            !load_array(interp, args[i], entry->param_types[i], sizes, &size_count, &values[i]))
            status = 1;
    Value result = {0};
    if (!status) {
        if (!interp_run(interp, entry, values, &result)) {
            fprintf(stderr, "%s\n", interp_error(interp));
            status = 1;
        } else {
            int next = 0;
            if (!emit_results(entry->result_type, result, outputs, output_count, &next, options.float64))
                status = 1;
            else if (next < output_count) {
                fprintf(stderr, "dppc: error: %d -o file%s given but the result has only %d array%s\n",
                        output_count, output_count == 1 ? "" : "s", next, next == 1 ? "" : "s");
                status = 1;
            }
            value_release(result);
        }
    }
    if (stats)
        fprintf(stderr, "dppc: %lld evaluation steps\n", (long long)interp_steps(interp));
    for (int i = 0; i < arg_count; i++)
        value_release(values[i]);
    for (int i = 0; i < size_count; i++)
        if (sizes[i].from && strncmp(sizes[i].from, "argument '", 10) == 0)
            free((char *)sizes[i].from);
    interp_free(interp);
    return status;
}

/* ---- command line ---- */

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
        printf("dppc %s\ntargets: interpreter (available); cpu (not in this build); cuda (%s)\n", DPP_VERSION,
               DPP_HAVE_CUDA ? "toolkit found at build time; backend not in this build" : "unavailable: no CUDA Toolkit");
        return 0;
    }
    if (!strcmp(cmd, "--explain")) {
        if (argc != 3)
            return usage_error("%s", "--explain takes one diagnostic code");
        return explain(argv[2]);
    }
    if (!strncmp(cmd, "--emit=", 7)) {
        const char *what = cmd + 7;
        if (argc != 3)
            return usage_error("%s needs exactly one FILE", cmd);
        bool tokens = !strcmp(what, "tokens");
        if (!tokens && strcmp(what, "ast"))
            return usage_error("unknown --emit kind '%s' (tokens or ast)", what);
        Compilation c;
        bool ok = front_end(&c, argv[2], !tokens);
        if (ok || (tokens && c.source)) {
            if (tokens)
                emit_tokens(&c);
            else
                ast_print(stdout, c.source, c.program);
        }
        compilation_free(&c);
        return ok ? 0 : 1;
    }
    if (!strcmp(cmd, "check")) {
        if (argc != 3)
            return usage_error("%s", "check needs exactly one FILE");
        Compilation c;
        bool ok = front_end(&c, argv[2], true);
        compilation_free(&c);
        return ok ? 0 : 1;
    }
    if (!strcmp(cmd, "run")) {
        const char *file = NULL, *entry = NULL;
        char **args = calloc((size_t)argc, sizeof(char *));
        char **outputs = calloc((size_t)argc, sizeof(char *));
        int arg_count = 0, output_count = 0;
        InterpOptions options = {0};
        bool stats = false, rest = false;
        int status = 0;
        for (int i = 2; i < argc && !status; i++) {
            const char *a = argv[i];
            if (rest || a[0] != '-' || (a[1] >= '0' && a[1] <= '9') || a[1] == '.') {
                if (!file)
                    file = a;
                else
                    args[arg_count++] = argv[i];
            } else if (!strcmp(a, "--")) {
                rest = true;
            } else if (!strcmp(a, "--entry") || !strcmp(a, "-o") || !strcmp(a, "--steps")) {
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
                    options.step_budget = strtoll(v, &end, 10);
                    if (*end || options.step_budget <= 0)
                        status = usage_error("--steps needs a positive integer, not '%s'", v);
                }
            } else if (!strcmp(a, "--f64")) {
                options.float64 = true;
            } else if (!strcmp(a, "--debug")) {
                options.debug = true;
            } else if (!strcmp(a, "--stats")) {
                stats = true;
            } else {
                status = usage_error("unknown option '%s'", a);
            }
        }
        if (!status && !file)
            status = usage_error("%s", "run needs a FILE");
        if (!status && !entry)
            status = usage_error("%s", "run needs --entry NAME");
        if (!status) {
            Compilation c;
            if (front_end(&c, file, true))
                status = run_entry(&c, entry, args, arg_count, outputs, output_count, options, stats);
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
