/* run.c: dppc run.  The entry's arguments are read from the command line
 * (scalars) and .npy files (arrays), with each named size bound by the
 * first argument that gives it and checked against the others; the program
 * the driver checked is compiled and run by the runtime (dpp.h), and the
 * results are written to the -o files or printed as the interpreter prints
 * values.
 */
#include "dppc.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---- arguments and results of run ---- */

/* A size bound by an argument: its value and what gave it, for messages. */
typedef struct {
    const Binding *binding;
    int64_t value;
    const char *from;
    bool owned; /* from was made here and is freed with the sizes */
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
        /* a number too large for its type is an error, not inf ("inf" itself is taken) */
        if (!isinf(out->as.f) || !strpbrk(text, "iI"))
            if (isinf(out->as.f) || (errno == ERANGE && isinf(v))) {
                fprintf(stderr, "dppc: error: argument '%s': %s is beyond %s's range\n", name, text,
                        k == T_F32 ? "f32" : k == T_F16 ? "f16" : "f64");
                return false;
            }
        return true;
    }
    /* decimal, or hexadecimal after 0x; never octal (010 is ten) */
    const char *digits = text + (*text == '-' || *text == '+');
    int base = digits[0] == '0' && (digits[1] == 'x' || digits[1] == 'X') ? 16 : 10;
    long long v = strtoll(text, &end, base);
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
    sizes[(*count)++] = (BoundSize){s->var, got, what, false};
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
    if (!dpp_dtype_of_kind(elem->kind == T_VEC ? elem->base : elem->kind, &want)) {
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

static int compare_doubles(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

/* Runs the entry `repeat` more times (the first run made the result) and
 * prints the median of their run and kernel times. */
static bool repeat_runs(const Command *ro, dpp_context *ctx, dpp_program *prog, const char *entry,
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

static void print_stats(const Command *ro, const dpp_context *ctx, const dpp_stats *s)
{
    /* dppc read and checked the file once; the library's own front end runs
     * only for programs given to it as text (dpp_compile) */
    fprintf(stderr, "dppc: front end runs: 1 by dppc, %lld by the library\n", (long long)s->front_end_runs);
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
    if (s->cache_refused || !strncmp(dpp_context_cache(ctx), "none (", 6))
        fprintf(stderr, "dppc: kernel cache: %s; %d entr%s refused\n", dpp_context_cache(ctx), s->cache_refused,
                s->cache_refused == 1 ? "y" : "ies");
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

int run_entry(const Compilation *c, const Command *ro)
{
    const char *entry_name = ro->entry;
    char **args = ro->args, **outputs = ro->outputs;
    int arg_count = ro->arg_count, output_count = ro->output_count;
    const Decl *entry = program_find(c->program, entry_name);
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
        dpp_dtype_of_kind(k, &v->dtype);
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
            sizes[size_count++] = (BoundSize){entry->params[i].binding, v->i[0], strdup(what), true};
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
    dpp_options options = ro->options;
    options.check_ops = DPP_CHECK_OPS_OFF; /* dppc tested the operators itself, once */
    if (!status && dpp_context_create(ro->target, &options, &ctx, err, sizeof err) != DPP_OK) {
        fprintf(stderr, "dppc: error: %s\n", err);
        status = 1;
    }
    /* the runtime compiles the program this driver checked, without reading it again */
    if (!status && dpp_compile_checked(ctx, c->source, c->program, &prog) != DPP_OK) {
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
        if (sizes[i].owned)
            free((char *)sizes[i].from);
    return status;
}
