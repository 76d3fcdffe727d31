/* options.c: dppc's command line, read into a Command (dppc.h), and the
 * texts it prints: the usage and the explanations of diagnostic codes.
 * Nothing here compiles or runs; a usage error is printed and returns 2.
 */
#include "dppc.h"

#include <errno.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

const char dppc_usage[] =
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
    "options of every command that reads FILE:\n"
    "  --type ALIAS=TYPE       the program's `type ALIAS = ...` stands for TYPE (a\n"
    "                          scalar or vector type such as u8 or f32x3) instead\n"
    "                          of its declared type; repeatable\n"
    "  --const NAME=VALUE      the program's `const NAME: T = ...` is VALUE (true,\n"
    "                          false, an integer or a decimal number) for this\n"
    "                          compilation, and code on it is specialised; repeatable\n"
    "  --op-checks=warn|error|off\n"
    "                          each user operator is tested for associativity and\n"
    "                          its neutral element on sampled values, as --check-ops\n"
    "                          does: a failure is a warning (the default), an error\n"
    "                          (exit 1), or not tested\n"
    "\n"
    "options of --emit=ir, fused-ir, plan, c, cuda, ptx and --explain-fusion:\n"
    "  --entry NAME            only this entry point\n"
    "  --no-fuse               one kernel per operation, every array in memory\n"
    "  --size NAME=VALUE       a size or scalar parameter, for the plan\n"
    "  --f64                   the program with every f32 made f64 (as run --f64\n"
    "                          compiles it)\n"
    "  --pairwise              one thread's reduces folded pairwise (as run --pairwise)\n"
    "  --no-packets            c: every element on its own (as run --no-packets)\n"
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
    "  --no-packets            cpu: every element of a map on its own; by default a\n"
    "                          map whose elements loop (a ray's samples) computes\n"
    "                          8 side by side in SIMD lanes, to the same bits\n"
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

int explain_code(const char *code)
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


/* ---- reading the command line ---- */

static int usage_error(const char *fmt, const char *arg)
{
    fputs("dppc: error: ", stderr);
    fprintf(stderr, fmt, arg);
    fputs("\n(see dppc --help)\n", stderr);
    return 2;
}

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

static const struct {
    const char *name;
    View view;
} views[] = {
    {"tokens", VIEW_TOKENS}, {"ast", VIEW_AST}, {"ir", VIEW_IR},     {"fused-ir", VIEW_FUSED},
    {"plan", VIEW_PLAN},     {"c", VIEW_C},     {"cuda", VIEW_CUDA}, {"ptx", VIEW_PTX},
};

/* --emit=KIND FILE [options] and --explain-fusion FILE [options] */
static int parse_emit(int argc, char **argv, Command *cmd)
{
    const char *what = argv[1];
    cmd->kind = CMD_EMIT;
    cmd->arch = "sm_90";
    if (!strcmp(what, "--explain-fusion")) {
        cmd->view = VIEW_EXPLAIN;
    } else {
        what += 7;
        size_t i = 0;
        while (i < sizeof views / sizeof views[0] && strcmp(views[i].name, what))
            i++;
        if (i == sizeof views / sizeof views[0])
            return usage_error("unknown --emit kind '%s' (tokens, ast, ir, fused-ir, plan, c, cuda or ptx)", what);
        cmd->view = views[i].view;
    }
    View view = cmd->view;
    bool front_only = view == VIEW_TOKENS || view == VIEW_AST;
    bool cuda = view == VIEW_PTX || view == VIEW_CUDA;
    int bad = 0;
    cmd->sizes = calloc((size_t)argc, sizeof(SizeOption));
    for (int i = 2; i < argc; i++) {
        const char *a = argv[i];
        if (!front_only && (!strcmp(a, "--entry") || !strcmp(a, "--size"))) {
            if (i + 1 >= argc)
                return usage_error("%s needs a value", a);
            const char *v = argv[++i];
            if (!strcmp(a, "--entry")) {
                cmd->entry = v;
                continue;
            }
            const char *eq = strchr(v, '=');
            char *end = NULL;
            errno = 0;
            long long n = eq ? strtoll(eq + 1, &end, 10) : -1;
            if (!eq || eq == v || !*(eq + 1) || *end || n < 0 || errno == ERANGE || n > INT32_MAX)
                return usage_error("--size needs NAME=VALUE with an integer from 0 to 2147483647, not '%s'", v);
            cmd->sizes[cmd->nsizes].name = strndup(v, (size_t)(eq - v));
            cmd->sizes[cmd->nsizes++].value = n;
        } else if (!front_only && !strcmp(a, "--no-fuse")) {
            cmd->compile.no_fuse = true;
        } else if (!front_only && !strcmp(a, "--f64")) {
            cmd->float64 = true;
        } else if (!front_only && !strcmp(a, "--pairwise")) {
            cmd->compile.pairwise = true;
        } else if (!front_only && !strcmp(a, "--no-packets")) {
            cmd->compile.no_packets = true;
        } else if (view == VIEW_PTX && !strncmp(a, "--arch=", 7) && a[7]) {
            cmd->arch = a + 7;
        } else if (cuda && !strcmp(a, "--texture")) {
            cmd->compile.texture = true;
        } else if (cuda && tuning_option(a, &cmd->compile.cuda, &bad)) {
            if (bad)
                return bad;
        } else if (a[0] == '-' && a[1]) {
            return usage_error("unknown option '%s'", a);
        } else if (!cmd->file) {
            cmd->file = a;
        } else {
            return usage_error("%s needs exactly one FILE", argv[1]);
        }
    }
    if (!cmd->file)
        return usage_error("%s needs exactly one FILE", argv[1]);
    return -1;
}

/* run FILE --entry NAME [options] [ARG...] */
static int parse_run(int argc, char **argv, Command *cmd)
{
    cmd->kind = CMD_RUN;
    cmd->args = calloc((size_t)argc, sizeof(char *));
    cmd->outputs = calloc((size_t)argc, sizeof(char *));
    cmd->target = DPP_HAVE_CPU ? DPP_TARGET_CPU : DPP_TARGET_INTERP;
    dpp_options_default(&cmd->options);
    dpp_options *o = &cmd->options;
    bool rest = false, tuned = false;
    CudaTuning tuning = {0};
    int bad = 0;
    for (int i = 2; i < argc; i++) {
        const char *a = argv[i];
        /* an argument, or a negative number (-inf and -nan too) */
        if (rest || a[0] != '-' || (a[1] >= '0' && a[1] <= '9') || a[1] == '.' || !strcasecmp(a + 1, "inf") ||
            !strcasecmp(a + 1, "nan")) {
            if (!cmd->file)
                cmd->file = a;
            else
                cmd->args[cmd->arg_count++] = argv[i];
        } else if (!strcmp(a, "--")) {
            rest = true;
        } else if (!strcmp(a, "--entry") || !strcmp(a, "-o") || !strcmp(a, "--steps") || !strcmp(a, "--threads")) {
            if (i + 1 >= argc)
                return usage_error("%s needs a value", a);
            const char *v = argv[++i];
            if (!strcmp(a, "--entry")) {
                cmd->entry = v;
            } else if (!strcmp(a, "-o")) {
                cmd->outputs[cmd->output_count++] = argv[i];
            } else {
                char *end;
                long long n = strtoll(v, &end, 10);
                if (*end || n <= 0 || (a[2] == 't' && n > 4096))
                    return usage_error(a[2] == 't' ? "--threads needs an integer from 1 to 4096, not '%s'"
                                                   : "--steps needs a positive integer, not '%s'", v);
                if (a[2] == 't')
                    o->threads = (int)n;
                else
                    o->step_budget = n;
            }
        } else if (!strncmp(a, "--target=", 9)) {
            const char *t = a + 9;
            if (!strcmp(t, "interp"))
                cmd->target = DPP_TARGET_INTERP;
            else if (!strcmp(t, "cpu"))
                cmd->target = DPP_TARGET_CPU;
            else if (!strcmp(t, "cuda"))
                cmd->target = DPP_TARGET_CUDA;
            else
                return usage_error("unknown target '%s' (interp, cpu or cuda)", t);
        } else if (!strcmp(a, "--f64")) {
            o->float64 = 1;
        } else if (!strcmp(a, "--debug")) {
            o->debug = 1;
        } else if (!strcmp(a, "--no-fuse")) {
            o->no_fuse = 1;
        } else if (!strcmp(a, "--texture")) {
            o->texture = 1;
        } else if (!strcmp(a, "--pairwise")) {
            o->pairwise = 1;
        } else if (!strcmp(a, "--no-packets")) {
            o->no_packets = 1;
        } else if (!strcmp(a, "--count-samples")) {
            o->count_samples = 1;
        } else if (!strcmp(a, "--repeat") && i + 1 < argc) {
            char *end;
            long n = strtol(argv[++i], &end, 10);
            if (*end || n < 0 || n > 100000)
                return usage_error("--repeat needs a count from 0 to 100000, not '%s'", argv[i]);
            cmd->repeat = (int)n;
        } else if (!strcmp(a, "--stats")) {
            cmd->stats = true;
        } else if (tuning_option(a, &tuning, &bad)) {
            if (bad)
                return bad;
            tuned = true;
        } else {
            return usage_error("unknown option '%s'", a);
        }
    }
    if (!cmd->file)
        return usage_error("%s", "run needs a FILE");
    if (!cmd->entry)
        return usage_error("%s", "run needs --entry NAME");
    if (cmd->target == DPP_TARGET_INTERP && o->pairwise)
        return usage_error("%s", "--pairwise needs --target=cpu or cuda (the interpreter's reduce is the left "
                                 "fold that defines the result)");
    if (cmd->target != DPP_TARGET_INTERP && o->step_budget)
        return usage_error("%s", "--steps needs --target=interp"); /* a property of the interpreter */
    if (tuned && cmd->target != DPP_TARGET_CUDA)
        return usage_error("%s", "--cuda-items, --cuda-threads and --cuda-backoff need --target=cuda");
    o->cuda_items = tuning.items;
    o->cuda_threads = tuning.threads;
    o->cuda_backoff_ns = tuning.backoff_ns;
    if (cmd->target == DPP_TARGET_CUDA && o->float64 && o->texture)
        return usage_error("%s", "--f64 and --texture do not go together (the texture unit filters in float)");
    /* compiled float64: the program itself is checked with f64 for f32 */
    cmd->float64 = o->float64 && cmd->target != DPP_TARGET_INTERP;
    return -1;
}

int options_parse(int argc, char **argv, Command *cmd)
{
    memset(cmd, 0, sizeof *cmd);
    if (argc < 2)
        return usage_error("%s", "no command given");
    const char *a = argv[1];
    if (!strcmp(a, "--help") || !strcmp(a, "-h") || !strcmp(a, "help")) {
        cmd->kind = CMD_HELP;
        return -1;
    }
    if (!strcmp(a, "--version")) {
        cmd->kind = CMD_VERSION;
        return -1;
    }
    if (!strcmp(a, "--explain")) {
        if (argc != 3)
            return usage_error("%s", "--explain takes one diagnostic code");
        cmd->kind = CMD_EXPLAIN;
        cmd->code = argv[2];
        return -1;
    }
    /* --type NAME=TYPE and --const NAME=VALUE (the same bindings: the program's
     * declaration says which), taken by every command that reads a program */
    int kept = 2;
    cmd->types = calloc((size_t)argc, sizeof(TypeBinding));
    for (int i = 2; i < argc; i++) {
        if (!strncmp(argv[i], "--op-checks=", 12)) {
            const char *v = argv[i] + 12;
            cmd->op_checks = !strcmp(v, "warn") ? DPP_CHECK_OPS_WARN : !strcmp(v, "error") ? DPP_CHECK_OPS_ERROR
                             : !strcmp(v, "off") ? DPP_CHECK_OPS_OFF : -1;
            if (cmd->op_checks < 0)
                return usage_error("--op-checks takes warn, error or off, not '%s'", v);
            continue;
        }
        const bool is_const = !strcmp(argv[i], "--const");
        if (strcmp(argv[i], "--type") != 0 && !is_const) {
            argv[kept++] = argv[i];
            continue;
        }
        const char *v = i + 1 < argc ? argv[++i] : NULL;
        const char *eq = v ? strchr(v, '=') : NULL;
        if (!eq || eq == v || !eq[1])
            return usage_error(is_const ? "--const needs NAME=VALUE (such as SKIP=false), not '%s'"
                                        : "--type needs ALIAS=TYPE (such as Voxel=u8), not '%s'", v ? v : "");
        cmd->types[cmd->ntypes].alias = strndup(v, (size_t)(eq - v));
        cmd->types[cmd->ntypes++].type = eq + 1;
    }
    argc = kept;
    if (!strncmp(a, "--emit=", 7) || !strcmp(a, "--explain-fusion"))
        return parse_emit(argc, argv, cmd);
    if (!strcmp(a, "--check-ops") || !strcmp(a, "check")) {
        if (argc != 3)
            return usage_error("%s", a[0] == '-' ? "--check-ops needs exactly one FILE" : "check needs exactly one FILE");
        cmd->kind = a[0] == '-' ? CMD_CHECK_OPS : CMD_CHECK;
        cmd->file = argv[2];
        return -1;
    }
    if (!strcmp(a, "run"))
        return parse_run(argc, argv, cmd);
    return usage_error("unknown command '%s'", a);
}

void command_free(Command *cmd)
{
    for (int i = 0; i < cmd->nsizes; i++)
        free((char *)cmd->sizes[i].name);
    free(cmd->sizes);
    for (int i = 0; i < cmd->ntypes; i++)
        free((char *)cmd->types[i].alias);
    free(cmd->types);
    free(cmd->args);
    free(cmd->outputs);
}
