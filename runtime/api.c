/* api.c: the public C API (dpp.h): contexts, programs and runs on the
 * interpreter, CPU and CUDA targets; the values they take and give are in
 * values.c. */
#include "runtime.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

struct dpp_context {
    int refs;       /* the caller's (until dpp_context_destroy), and one a live program */
    dpp_target target;
    dpp_options options;
    char cache_dir[4096];  /* "" when there is no cache */
    char cache_note[4400]; /* dpp_context_cache's answer */
    Pool *pool;
    BufferCache *buffers;
    CudaTarget *cuda;
    char device[512];
    dpp_stats stats;
    char error[16384];
};

typedef struct {
    const Decl *decl;
    Arena *arena;
    CpuEntry cpu;
    CudaEntry *cuda;
    bool failed;
} Entry;

struct dpp_program {
    dpp_context *ctx;
    Arena *arena;
    Source *source;
    Program *ast;
    bool owned; /* arena, source and ast are the program's to free */
    char *warnings; /* the operator checks' warnings, or NULL */
    int nentries;
    Entry *entries;
};

#define fail runtime_fail /* the context's message, and the status */

dpp_status runtime_fail(dpp_context *c, dpp_status status, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(c->error, sizeof c->error, fmt, ap);
    va_end(ap);
    return status;
}

/* A message from a diagnostics stream (or the fallback), without its last
 * newline. */
static void set_message(dpp_context *c, const char *text, const char *fallback)
{
    snprintf(c->error, sizeof c->error, "%s", text ? text : fallback);
    size_t n = strlen(c->error);
    if (n && c->error[n - 1] == '\n')
        c->error[n - 1] = 0;
}

void dpp_options_default(dpp_options *o)
{
    memset(o, 0, sizeof *o);
}

const char *dpp_context_cache(const dpp_context *c) { return c ? c->cache_note : ""; }

dpp_target dpp_context_target(const dpp_context *c) { return c ? c->target : DPP_TARGET_INTERP; }

const char *dpp_version(void) { return DPP_VERSION_STRING; }

const char *dpp_target_name(dpp_target t)
{
    return t == DPP_TARGET_INTERP ? "interp" : t == DPP_TARGET_CPU ? "cpu" : "cuda";
}

dpp_status dpp_context_create(dpp_target target, const dpp_options *options, dpp_context **out, char *err,
                              size_t err_size)
{
    char ignored[8];
    if (!err) {
        err = ignored;
        err_size = sizeof ignored;
    }
    if (!out) {
        snprintf(err, err_size, "dpp_context_create: out is NULL");
        return DPP_ERROR_ARGUMENT;
    }
    *out = NULL;
    if (target != DPP_TARGET_INTERP && target != DPP_TARGET_CPU && target != DPP_TARGET_CUDA) {
        snprintf(err, err_size, "unknown target %d", (int)target);
        return DPP_ERROR_ARGUMENT;
    }
    if (options && (options->threads < 0 || options->threads > DPP_MAX_THREADS)) {
        snprintf(err, err_size, "dpp_options.threads must be from 0 (one per core) to %d, not %d", DPP_MAX_THREADS,
                 options->threads);
        return DPP_ERROR_ARGUMENT;
    }
    if (options && (options->check_ops < DPP_CHECK_OPS_WARN || options->check_ops > DPP_CHECK_OPS_OFF)) {
        snprintf(err, err_size, "dpp_options.check_ops must be DPP_CHECK_OPS_WARN, _ERROR or _OFF, not %d",
                 options->check_ops);
        return DPP_ERROR_ARGUMENT;
    }
    if (options && options->step_budget < 0) {
        snprintf(err, err_size, "dpp_options.step_budget must be 0 (no limit) or more, not %lld",
                 (long long)options->step_budget);
        return DPP_ERROR_ARGUMENT;
    }
    if (target == DPP_TARGET_INTERP && options && options->pairwise) {
        snprintf(err, err_size, "pairwise folds are for compiled targets (the interpreter's reduce is the left fold "
                                "that defines the result)");
        return DPP_ERROR_ARGUMENT;
    }
    if (options && !cuda_items_valid(options->cuda_items)) {
        snprintf(err, err_size, "dpp_options.cuda_items must be 0 or " CUDA_ITEMS_RULE ", not %d",
                 options->cuda_items);
        return DPP_ERROR_ARGUMENT;
    }
    if (options && !cuda_threads_valid(options->cuda_threads)) {
        snprintf(err, err_size, "dpp_options.cuda_threads must be 0 or " CUDA_THREADS_RULE ", not %d",
                 options->cuda_threads);
        return DPP_ERROR_ARGUMENT;
    }
    if (options && !cuda_backoff_valid(options->cuda_backoff_ns)) {
        snprintf(err, err_size, "dpp_options.cuda_backoff_ns must be " CUDA_BACKOFF_RULE ", not %d",
                 options->cuda_backoff_ns);
        return DPP_ERROR_ARGUMENT;
    }
    dpp_context *c = calloc(1, sizeof *c);
    if (!c) {
        snprintf(err, err_size, "out of memory");
        return DPP_ERROR_MEMORY;
    }
    c->refs = 1;
    c->target = target;
    if (options)
        c->options = *options;
    if (c->options.cache_dir)
        snprintf(c->cache_dir, sizeof c->cache_dir, "%s", c->options.cache_dir);
    else
        cache_default_dir(c->cache_dir, sizeof c->cache_dir);
    c->options.cache_dir = NULL;
    /* only a folder of this user's that no one else can write */
    if (!c->cache_dir[0]) {
        snprintf(c->cache_note, sizeof c->cache_note, "none");
    } else if (target != DPP_TARGET_INTERP) {
        char why[4200];
        if (cache_dir_usable(c->cache_dir, why, sizeof why)) {
            snprintf(c->cache_note, sizeof c->cache_note, "%s", c->cache_dir);
        } else {
            snprintf(c->cache_note, sizeof c->cache_note, "none (%s)", why);
            c->cache_dir[0] = 0;
        }
    }
    snprintf(c->device, sizeof c->device, "%s", target == DPP_TARGET_INTERP ? "the reference interpreter" : "the CPU");
    if (target == DPP_TARGET_CUDA) {
        char why[1024];
        c->cuda = cuda_target_new(why, sizeof why);
        if (!c->cuda) {
            snprintf(err, err_size, "the CUDA target is unavailable: %s", why);
            free(c);
            return DPP_ERROR_TARGET;
        }
        cuda_target_describe(c->cuda, c->device, sizeof c->device);
    }
    if (target == DPP_TARGET_CPU) {
        int threads = c->options.threads;
        if (threads <= 0) {
            long n = sysconf(_SC_NPROCESSORS_ONLN);
            threads = n > 0 ? (int)n : 1;
        }
        c->pool = pool_new(threads - 1);
        /* keep up to a quarter of the machine's memory for reuse */
        long pages = sysconf(_SC_PHYS_PAGES), page = sysconf(_SC_PAGESIZE);
        int64_t limit = pages > 0 && page > 0 ? (int64_t)pages * page / 4 : (int64_t)1 << 30;
        c->buffers = buffer_cache_new(limit, NULL, NULL);
        if (!c->pool) {
            free(c);
            snprintf(err, err_size, "cannot start %d threads", threads);
            return DPP_ERROR_TARGET;
        }
    }
    *out = c;
    return DPP_OK;
}

/* A context lives while its caller holds it or a program uses it: one
 * destroyed before its programs goes when the last of them is freed. */
static void context_release(dpp_context *c)
{
    if (--c->refs > 0)
        return;
    pool_free(c->pool);
    buffer_cache_free(c->buffers);
    cuda_target_free(c->cuda);
    free(c);
}

void dpp_context_destroy(dpp_context *c)
{
    if (c)
        context_release(c);
}

const char *dpp_last_error(const dpp_context *c) { return c ? c->error : "no context"; }

const char *dpp_context_device(const dpp_context *c) { return c ? c->device : "no context"; }

int dpp_context_gpu(const dpp_context *c) { return c && c->cuda ? cuda_target_ordinal(c->cuda) : -1; }

dpp_status dpp_device_alloc(dpp_context *c, size_t bytes, uint64_t *ptr)
{
    if (!c || !ptr)
        return c ? fail(c, DPP_ERROR_ARGUMENT, "dpp_device_alloc: ptr is NULL") : DPP_ERROR_ARGUMENT;
    *ptr = 0;
    if (!c->cuda)
        return fail(c, DPP_ERROR_UNSUPPORTED, "dpp_device_alloc is available on the CUDA target");
    char err[512];
    dpp_status st = cuda_device_alloc(c->cuda, bytes, ptr, err, sizeof err);
    return st == DPP_OK ? DPP_OK : fail(c, st, "%s", err);
}

dpp_status dpp_device_free(dpp_context *c, uint64_t ptr)
{
    if (!c)
        return DPP_ERROR_ARGUMENT;
    if (!c->cuda)
        return fail(c, DPP_ERROR_UNSUPPORTED, "dpp_device_free is available on the CUDA target");
    if (!ptr)
        return DPP_OK;
    char err[512];
    dpp_status st = cuda_device_free(c->cuda, ptr, err, sizeof err);
    return st == DPP_OK ? DPP_OK : fail(c, st, "%s", err);
}

void dpp_context_trim(dpp_context *c)
{
    if (!c)
        return;
    if (c->cuda)
        cuda_target_trim(c->cuda);
    buffer_cache_trim(c->buffers);
}

void dpp_get_stats(const dpp_context *c, dpp_stats *s)
{
    if (s)
        *s = c ? c->stats : (dpp_stats){0};
}
void dpp_reset_stats(dpp_context *c)
{
    if (c)
        memset(&c->stats, 0, sizeof c->stats);
}

/* ---- compiling ---- */

/* A program over a checked AST; with owned, the program frees the arena
 * and source when it is freed, else they are the caller's (dpp_compile_checked). */
/* Each user operator tested for associativity and its neutral element on
 * sampled values (compiler/check_ops.c), as dpp_options.check_ops asks. */
static dpp_status check_operators(dpp_context *c, dpp_program *p)
{
    if (c->options.check_ops == DPP_CHECK_OPS_OFF)
        return DPP_OK;
    char *text = NULL;
    size_t len = 0;
    FILE *out = open_memstream(&text, &len);
    if (!out)
        return fail(c, DPP_ERROR_MEMORY, "out of memory");
    int failed = check_ops(out, p->ast, p->source, false);
    fclose(out);
    if (failed && c->options.check_ops == DPP_CHECK_OPS_ERROR) {
        set_message(c, text, "an operator failed its checks");
        free(text);
        return DPP_ERROR_PROGRAM;
    }
    if (failed)
        p->warnings = text;
    else
        free(text);
    return DPP_OK;
}

static dpp_status program_new(dpp_context *c, Source *source, Arena *arena, Program *ast, bool owned,
                              dpp_program **out)
{
    dpp_program *p = calloc(1, sizeof *p);
    Entry *entries = calloc((size_t)ast->count + 1, sizeof(Entry));
    if (!p || !entries) {
        free(p);
        free(entries);
        return fail(c, DPP_ERROR_MEMORY, "out of memory");
    }
    p->ctx = c;
    c->refs++; /* released by dpp_program_free */
    p->arena = arena;
    p->source = source;
    p->ast = ast;
    p->owned = owned;
    p->entries = entries;
    dpp_status st = check_operators(c, p);
    if (st != DPP_OK) {
        p->owned = false; /* the caller frees what it gave */
        dpp_program_free(p);
        return st;
    }
    *out = p;
    return DPP_OK;
}

const char *dpp_program_warnings(const dpp_program *p)
{
    return p && p->warnings ? p->warnings : "";
}

dpp_status dpp_compile(dpp_context *c, const char *path, const char *text, size_t length, dpp_program **out)
{
    return dpp_compile_typed(c, path, text, length, NULL, 0, out);
}

static dpp_status compile_typed(dpp_context *c, const char *path, const char *text, size_t length,
                                const dpp_type_binding *types, int ntypes, dpp_program **out);

/* fn(job) on the library's own stack (runtime_on_stack: the compiler's
 * passes and the interpreter recurse as deep as the program nests); the
 * status fn left in *status, or an error when no thread could start. */
typedef struct {
    void (*fn)(void *);
    void *job;
    bool out_of_memory;
} GuardedJob;

/* fn(job) with a recovery point for memory the front end, the compiler or
 * the interpreter could not get (dsl_out_of_memory): what it had built is
 * left to leak rather than the process aborted.  No lock is held where
 * they allocate, and the thread ends after it. */
static void guarded_job(void *arg)
{
    GuardedJob *g = arg;
    jmp_buf here;
    jmp_buf *before = dsl_oom_swap(&here);
    if (setjmp(here) == 0)
        g->fn(g->job);
    else
        g->out_of_memory = true;
    dsl_oom_swap(before);
}

static dpp_status on_stack(dpp_context *c, void (*fn)(void *), void *job, const dpp_status *status)
{
    GuardedJob g = {fn, job, false};
    if (!runtime_on_stack(guarded_job, &g))
        return fail(c, DPP_ERROR_MEMORY, "cannot start a thread with %zu MB of stack to compile or interpret on",
                    RUNTIME_STACK_BYTES >> 20);
    if (g.out_of_memory)
        return fail(c, DPP_ERROR_MEMORY, "out of memory in the compiler or the interpreter");
    return *status;
}

/* A compilation, run by on_stack. */
typedef struct {
    dpp_context *c;
    const char *path, *text;
    size_t length;
    const dpp_type_binding *types;
    int ntypes;
    const Source *source;
    const Program *ast;
    dpp_program **out;
    dpp_status status;
} CompileJob;

static void compile_job(void *arg)
{
    CompileJob *j = arg;
    j->status = compile_typed(j->c, j->path, j->text, j->length, j->types, j->ntypes, j->out);
}

dpp_status dpp_compile_typed(dpp_context *c, const char *path, const char *text, size_t length,
                             const dpp_type_binding *types, int ntypes, dpp_program **out)
{
    if (!out)
        return c ? fail(c, DPP_ERROR_ARGUMENT, "dpp_compile: no place for the program (out is NULL)")
                 : DPP_ERROR_ARGUMENT;
    *out = NULL;
    if (!c)
        return DPP_ERROR_ARGUMENT;
    if (!text && length)
        return fail(c, DPP_ERROR_ARGUMENT, "dpp_compile: no text (NULL) of %zu bytes", length);
    CompileJob job = {c, path, text ? text : "", length, types, ntypes, NULL, NULL, out, DPP_OK};
    return on_stack(c, compile_job, &job, &job.status);
}

static dpp_status compile_typed(dpp_context *c, const char *path, const char *text, size_t length,
                                const dpp_type_binding *types, int ntypes, dpp_program **out)
{
    *out = NULL;
    c->error[0] = 0;
    if (ntypes < 0 || (ntypes > 0 && !types))
        return fail(c, DPP_ERROR_ARGUMENT, "dpp_compile_typed: %d type bindings at %p", ntypes, (const void *)types);
    for (int i = 0; i < ntypes; i++)
        if (!types[i].alias || !types[i].type)
            return fail(c, DPP_ERROR_ARGUMENT, "dpp_compile_typed: type binding %d has no %s", i,
                        types[i].alias ? "type" : "alias");
    double t0 = runtime_now_ms();
    Source *source = source_from_memory(path ? path : "<program>", text, length);
    if (!source)
        return fail(c, DPP_ERROR_MEMORY, "out of memory reading %s", path);
    char *diag_text = NULL;
    size_t diag_len = 0;
    FILE *diag_out = open_memstream(&diag_text, &diag_len);
    if (!diag_out) {
        source_free(source);
        return fail(c, DPP_ERROR_MEMORY, "out of memory");
    }
    Arena *arena = arena_new();
    Diag diag;
    diag_init(&diag, source, diag_out);
    TokenList tokens = lex_source(arena, source, &diag);
    Program *ast = parse_program(arena, source, &tokens, &diag);
    /* compiled float64: the program itself is checked with f64 for f32 */
    ast->promote_f32 = c->options.float64 && c->target != DPP_TARGET_INTERP;
    if (ntypes > 0) { /* kept with the AST, which the program owns */
        TypeBinding *bound = arena_alloc(arena, sizeof *bound * (size_t)ntypes);
        for (int i = 0; i < ntypes; i++) {
            bound[i].alias = arena_strndup(arena, types[i].alias, strlen(types[i].alias));
            bound[i].type = arena_strndup(arena, types[i].type, strlen(types[i].type));
        }
        ast->type_bindings = bound;
        ast->type_binding_count = ntypes;
    }
    bool ok = check_program(arena, ast, &diag) && diag.error_count == 0;
    fclose(diag_out);
    if (!ok) {
        set_message(c, diag_text, "errors in the program");
        free(diag_text);
        arena_free(arena);
        source_free(source);
        return DPP_ERROR_PROGRAM;
    }
    free(diag_text);
    c->stats.front_end_runs++;
    dpp_status st = program_new(c, source, arena, ast, true, out);
    if (st != DPP_OK) {
        arena_free(arena);
        source_free(source);
    }
    c->stats.compile_ms += runtime_now_ms() - t0;
    return st;
}

static void compile_checked_job(void *arg)
{
    CompileJob *j = arg;
    j->status = program_new(j->c, (Source *)j->source, NULL, (Program *)j->ast, false, j->out);
}

dpp_status dpp_compile_checked(dpp_context *c, const struct Source *source, const struct Program *ast,
                               dpp_program **out)
{
    if (!c || !out)
        return c ? fail(c, DPP_ERROR_ARGUMENT, "dpp_compile_checked: out is NULL") : DPP_ERROR_ARGUMENT;
    *out = NULL;
    c->error[0] = 0;
    if (!source || !ast)
        return fail(c, DPP_ERROR_ARGUMENT, "dpp_compile_checked: no program given");
    bool promote = c->options.float64 && c->target != DPP_TARGET_INTERP;
    if (ast->promote_f32 != promote)
        return fail(c, DPP_ERROR_ARGUMENT, "dpp_compile_checked: %s was checked %s f32 made f64, but this context "
                                           "%s it", source->path, ast->promote_f32 ? "with" : "without",
                    promote ? "needs" : "does not want");
    CompileJob job = {.c = c, .source = source, .ast = ast, .out = out};
    return on_stack(c, compile_checked_job, &job, &job.status);
}

typedef struct {
    const char *path;
    FILE *err;
    Source *source;
} LoadJob;

static void load_job(void *arg)
{
    LoadJob *j = arg;
    j->source = source_load(j->path, j->err);
}

dpp_status dpp_compile_file(dpp_context *c, const char *path, dpp_program **out)
{
    *out = NULL;
    char *msg = NULL;
    size_t len = 0;
    FILE *err = open_memstream(&msg, &len);
    if (!err)
        return fail(c, DPP_ERROR_MEMORY, "out of memory");
    LoadJob job = {path, err, NULL};
    GuardedJob g = {load_job, &job, false};
    guarded_job(&g); /* on this thread: reading needs no deep stack */
    Source *s = job.source;
    fclose(err);
    if (g.out_of_memory) {
        free(msg);
        return fail(c, DPP_ERROR_MEMORY, "out of memory reading %s", path);
    }
    if (!s) {
        set_message(c, msg, "cannot read the program");
        free(msg);
        return DPP_ERROR_ARGUMENT;
    }
    free(msg);
    dpp_status st = dpp_compile(c, path, s->text, (size_t)s->length, out);
    source_free(s);
    return st;
}

int dpp_entry_params(const dpp_program *p, const char *entry, const char **names, int max)
{
    const Decl *d = p && entry ? program_find(p->ast, entry) : NULL;
    if (!d || d->kind != DECL_ENTRY)
        return -1;
    for (int i = 0; i < d->param_count && i < max; i++)
        names[i] = d->params[i].name;
    return d->param_count;
}

int dpp_entry_signature(const dpp_program *p, const char *entry, char *buf, size_t size)
{
    const Decl *d = p && entry ? program_find(p->ast, entry) : NULL;
    if (!d || d->kind != DECL_ENTRY)
        return -1;
    char *text = NULL;
    size_t len = 0;
    FILE *f = open_memstream(&text, &len);
    if (!f)
        return -1;
    for (int i = 0; i < d->param_count; i++) {
        fprintf(f, "%s: ", d->params[i].name);
        type_print(f, d->param_types[i]);
        fputc('\n', f);
    }
    fputs("-> ", f);
    type_print(f, d->result_type);
    if (fclose(f) != 0) {
        free(text);
        return -1;
    }
    if (buf && size)
        snprintf(buf, size, "%s", text);
    free(text);
    return (int)len;
}

void dpp_program_free(dpp_program *p)
{
    if (!p)
        return;
    if (cuda_pending(p->ctx->cuda, p->source))
        dpp_sync(p->ctx); /* its queued runs read its source and modules; an error stays in dpp_last_error */
    for (int i = 0; i < p->nentries; i++) {
        jit_free(p->entries[i].cpu.jit);
        cuda_entry_free(p->entries[i].cuda);
        free(p->entries[i].cpu.kernels);
        plan_order_free(&p->entries[i].cpu.order);
        if (p->entries[i].arena)
            arena_free(p->entries[i].arena);
    }
    free(p->entries);
    free(p->warnings);
    if (p->owned) {
        arena_free(p->arena);
        source_free(p->source);
    }
    dpp_context *c = p->ctx;
    free(p);
    context_release(c);
}

/* ---- checking arguments ---- */

typedef struct {
    const Binding *binding;
    int64_t value;
} SizeBind;

static dpp_status check_args(dpp_context *c, const Decl *e, const dpp_value *args, int nargs)
{
    if (nargs != e->param_count)
        return fail(c, DPP_ERROR_ARGUMENT, "entry '%s' takes %d argument%s, but %d %s given", e->name,
                    e->param_count, e->param_count == 1 ? "" : "s", nargs, nargs == 1 ? "was" : "were");
    SizeBind sizes[256];
    int nsizes = 0;
    for (int i = 0; i < nargs; i++) {
        const Type *t = e->param_types[i];
        const char *name = e->params[i].name;
        const dpp_value *a = &args[i];
        if (t->kind == T_ARRAY)
            continue;
        const Type *s = t->kind == T_VEC ? type_scalar(t->base) : t;
        int width = t->kind == T_VEC ? t->width : 1;
        dpp_dtype want;
        if (!dpp_dtype_of_kind(s->kind, &want))
            return fail(c, DPP_ERROR_UNSUPPORTED, "parameter '%s' of entry '%s' is a tuple or record, which cannot "
                                                  "be passed yet", name, e->name);
        if (a->kind != DPP_VALUE_SCALAR || a->dtype != want || a->width != width)
            return fail(c, DPP_ERROR_ARGUMENT, "argument %d ('%s') of entry '%s' must be a %s%s scalar", i + 1, name,
                        e->name, dpp_dtype_name(want), width > 1 ? " vector" : "");
        if (t->kind == T_I32 && nsizes < 256)
            sizes[nsizes++] = (SizeBind){e->params[i].binding, a->i[0]};
    }
    for (int i = 0; i < nargs; i++) {
        const Type *t = e->param_types[i];
        const char *name = e->params[i].name;
        const dpp_value *a = &args[i];
        if (t->kind != T_ARRAY)
            continue;
        const Type *el = t->elem;
        int width = el->kind == T_VEC ? el->width : 1;
        dpp_dtype want;
        if (!dpp_dtype_of_kind(el->kind == T_VEC ? el->base : el->kind, &want))
            return fail(c, DPP_ERROR_UNSUPPORTED, "parameter '%s' of entry '%s' is an array of tuples or records, "
                                                  "which cannot be passed yet", name, e->name);
        if (a->kind != DPP_VALUE_ARRAY)
            return fail(c, DPP_ERROR_ARGUMENT, "argument %d ('%s') of entry '%s' must be an array", i + 1, name,
                        e->name);
        const dpp_npy *x = &a->array;
        int ndim = t->rank + (width > 1);
        if (x->dtype != want)
            return fail(c, DPP_ERROR_ARGUMENT, "argument %d ('%s'): wrong dtype: %s, the parameter needs %s", i + 1,
                        name, dpp_dtype_name(x->dtype), dpp_dtype_name(want));
        if (x->ndim != ndim || (width > 1 && x->shape[ndim - 1] != width))
            return fail(c, DPP_ERROR_ARGUMENT, "argument %d ('%s'): wrong shape: %d dimensions, the parameter needs "
                                               "%d%s", i + 1, name, x->ndim, ndim,
                        width > 1 ? " with the vector components last" : "");
        for (int d = 0; d < t->rank; d++) {
            const Size *s = &t->dims[d];
            int64_t got = x->shape[d];
            if (got > INT32_MAX)
                return fail(c, DPP_ERROR_ARGUMENT, "argument %d ('%s'): extent %lld exceeds the limit of 2^31-1",
                            i + 1, name, (long long)got);
            if (s->kind == SIZE_CONST && s->value != got)
                return fail(c, DPP_ERROR_ARGUMENT, "argument %d ('%s'): dimension %d has %lld elements, the program "
                                                   "expects %lld", i + 1, name, d + 1, (long long)got,
                            (long long)s->value);
            if (s->kind != SIZE_VAR)
                continue;
            bool found = false;
            for (int k = 0; k < nsizes; k++)
                if (sizes[k].binding == s->var) {
                    found = true;
                    if (sizes[k].value != got)
                        return fail(c, DPP_ERROR_ARGUMENT, "argument %d ('%s'): dimension %d has %lld elements, "
                                                           "but %s is %lld", i + 1, name, d + 1, (long long)got,
                                    s->var->name, (long long)sizes[k].value);
                }
            if (!found && nsizes < 256)
                sizes[nsizes++] = (SizeBind){s->var, got};
        }
    }
    return DPP_OK;
}

/* ---- the compiled targets: CPU and CUDA ---- */

static dpp_status prepare_compiled(dpp_program *p, Entry *en)
{
    dpp_context *c = p->ctx;
    double t0 = runtime_now_ms();
    en->arena = arena_new();
    char *diag_text = NULL;
    size_t diag_len = 0;
    FILE *diag_out = open_memstream(&diag_text, &diag_len);
    if (!diag_out)
        return fail(c, DPP_ERROR_MEMORY, "out of memory");
    Diag diag;
    diag_init(&diag, p->source, diag_out);
    const dpp_options *o = &c->options;
    CompileOptions co = {
        .no_fuse = o->no_fuse != 0,
#ifdef DPP_TEST_HOOKS
        .wrong_barrier_fusion = getenv("DPP_WRONG_FUSION_FOR_TESTS") != NULL, /* the tests' negative control */
#endif
        .debug = o->debug != 0,
        .texture = o->texture != 0,
        .count_samples = o->count_samples != 0,
        .pairwise = o->pairwise != 0,
        .no_packets = o->no_packets != 0,
        .cuda = {.items = o->cuda_items, .threads = o->cuda_threads, .backoff_ns = o->cuda_backoff_ns},
    };
    CompiledEntry compiled;
    bool ok = compile_entry(en->arena, p->ast, en->decl, &co, STAGE_EMIT,
                            c->target == DPP_TARGET_CUDA ? DIALECT_CUDA : DIALECT_C, &diag, &compiled);
    fclose(diag_out);
    if (!ok) {
        set_message(c, diag_text, "cannot compile the entry");
        free(diag_text);
        return DPP_ERROR_UNSUPPORTED;
    }
    free(diag_text);
    IrProgram *ir = compiled.ir;
    char *code = compiled.code;
    if (c->target == DPP_TARGET_CUDA) {
        CudaCompileStats cs = {0};
        char err[16384];
        en->cuda = cuda_entry_new(c->cuda, ir, code, c->cache_dir[0] ? c->cache_dir : NULL, p->source, &cs, err,
                                  sizeof err);
        free(code);
        c->stats.nvrtc_ms += cs.nvrtc_ms;
        c->stats.nvrtc_runs += cs.nvrtc_runs;
        c->stats.cache_hits += cs.cache.hits;
        c->stats.cache_misses += cs.cache.misses;
        c->stats.cache_rebuilt += cs.cache.rebuilt;
        c->stats.cache_refused += cs.cache.refused;
        if (!en->cuda)
            return fail(c, DPP_ERROR_TARGET, "%s", err);
        en->cpu.ir = ir;
        c->stats.compile_ms += runtime_now_ms() - t0;
        return DPP_OK;
    }
    char options[128];
    snprintf(options, sizeof options, "c; O3; debug=%d", c->options.debug != 0);
    JitStats js = {0};
    char err[8192];
    const char *cache = c->cache_dir[0] ? c->cache_dir : NULL;
    en->cpu.jit = jit_load(code, options, cache, &js, err, sizeof err);
    free(code);
    c->stats.clang_ms += js.clang_ms;
    c->stats.optimise_ms += js.opt_ms;
    c->stats.clang_runs += js.clang_runs;
    c->stats.optimiser_runs += js.opt_runs;
    c->stats.cache_hits += js.cache.hits;
    c->stats.cache_misses += js.cache.misses;
    c->stats.cache_rebuilt += js.cache.rebuilt;
    c->stats.cache_refused += js.cache.refused;
    if (!en->cpu.jit)
        return fail(c, DPP_ERROR_TARGET, "%s", err);
    en->cpu.ir = ir;
    en->cpu.kernels = calloc((size_t)ir->nkernels + 1, sizeof(CpuKernel));
    for (int k = 0; k < ir->nkernels; k++) {
        char name[ABI_NAME_BYTES];
        CpuKernel *ck = &en->cpu.kernels[k];
        const IrKernel *ik = ir->kernels[k];
        abi_kernel_name(ir, ik, "run", name);
        ck->run = (KernelRun)jit_lookup(en->cpu.jit, name, err, sizeof err);
        abi_kernel_name(ir, ik, "finish", name);
        ck->finish = (KernelFinish)jit_lookup(en->cpu.jit, name, err, sizeof err);
        abi_kernel_name(ir, ik, "scratch", name);
        ck->scratch = (KernelScratch)jit_lookup(en->cpu.jit, name, err, sizeof err);
        if (ik->scan) {
            abi_kernel_name(ir, ik, "up", name);
            ck->up = (KernelRun)jit_lookup(en->cpu.jit, name, err, sizeof err);
            abi_kernel_name(ir, ik, "mid", name);
            ck->mid = (KernelMid)jit_lookup(en->cpu.jit, name, err, sizeof err);
        }
        if (ik->split) {
            abi_kernel_name(ir, ik, "part", name);
            ck->part = (KernelPart)jit_lookup(en->cpu.jit, name, err, sizeof err);
            abi_kernel_name(ir, ik, "join", name);
            ck->join = (KernelJoin)jit_lookup(en->cpu.jit, name, err, sizeof err);
        }
        bool hist_ok = true;
        if (ik->strategy == STRAT_HIST) {
            const char *phases[3] = {"init", ik->hist->kind == N_SCATTER ? "claim" : "merge", "atomic"};
            KernelRun *slots[3] = {&ck->init, ik->hist->kind == N_SCATTER ? &ck->claim : &ck->merge, &ck->atomic};
            bool atomic = ik->hist->kind == N_HIST && abi_atomic_elem(ik->hist->elem);
            for (int ph = 0; ph < 2 + atomic; ph++) {
                abi_kernel_name(ir, ik, phases[ph], name);
                *slots[ph] = (KernelRun)jit_lookup(en->cpu.jit, name, err, sizeof err);
                hist_ok &= *slots[ph] != NULL;
            }
        }
        if (ik->strategy == STRAT_FILTER) {
            abi_kernel_name(ir, ik, "count", name);
            ck->count = (KernelRun)jit_lookup(en->cpu.jit, name, err, sizeof err);
            hist_ok &= ck->count != NULL;
        }
        if (ik->hist && ik->hist->kind == N_SCATTER) { /* optional */
            char none[8];
            abi_kernel_name(ir, ik, "own", name);
            ck->own = (KernelRun)jit_lookup(en->cpu.jit, name, none, sizeof none);
        }
        if (!ck->run || !ck->finish || !ck->scratch || (ir->kernels[k]->scan && (!ck->up || !ck->mid)) ||
            (ir->kernels[k]->split && (!ck->part || !ck->join)) || !hist_ok)
            return fail(c, DPP_ERROR_TARGET, "%s", err);
    }
    c->stats.compile_ms += runtime_now_ms() - t0;
    return DPP_OK;
}

typedef struct {
    dpp_program *p;
    Entry *en;
    dpp_status status;
} PrepareJob;

static void prepare_job(void *arg)
{
    PrepareJob *j = arg;
    j->status = prepare_compiled(j->p, j->en);
}

/* whether two arrays' elements share memory (an empty array has none) */
static bool overlap(const dpp_npy *a, const dpp_npy *b)
{
    if (a->count == 0 || b->count == 0 || !a->data || !b->data)
        return false;
    const char *alo = a->data, *blo = b->data;
    return alo < blo + b->count * (int64_t)dpp_dtype_size(b->dtype) &&
           blo < alo + a->count * (int64_t)dpp_dtype_size(a->dtype);
}

static dpp_status run_compiled(dpp_program *p, Entry *en, const dpp_value *args, int nargs, dpp_value *given,
                          int ngiven, RunMode mode, dpp_value *result)
{
    dpp_context *c = p->ctx;
    if (!en->cpu.jit && !en->cuda) {
        if (en->failed)
            return DPP_ERROR_UNSUPPORTED;
        /* an entry's first run compiles it: lowering and emitting recurse
         * as deep as the program nests, on the library's stack */
        PrepareJob job = {p, en, DPP_OK};
        dpp_status st = on_stack(c, prepare_job, &job, &job.status);
        if (st != DPP_OK) {
            en->failed = true;
            return st;
        }
    }
    IrProgram *ir = en->cpu.ir;
    HostValue *hosts = calloc((size_t)ir->nhosts + 1, sizeof(HostValue));
    void **inputs = calloc((size_t)nargs + 1, sizeof(void *));
    void **outputs = calloc((size_t)ir->noutputs + 1, sizeof(void *));
    bool *preset = calloc((size_t)ir->noutputs + 1, sizeof(bool));
    int64_t *input_bytes = calloc((size_t)nargs + 1, sizeof(int64_t));
    if (!hosts || !inputs || !outputs || !preset || !input_bytes) {
        free(hosts);
        free(inputs);
        free(outputs);
        free(preset);
        free(input_bytes);
        return fail(c, DPP_ERROR_MEMORY, "out of memory for a run's bookkeeping");
    }
    for (int h = 0; h < ir->nhosts; h++) {
        const IrHost *host = &ir->hosts[h];
        if (host->kind == HOST_DIM) {
            hosts[h].i[0] = args[host->param].array.shape[host->dim];
            hosts[h].f[0] = (double)hosts[h].i[0];
        } else if (host->kind == HOST_PARAM) {
            const dpp_value *a = &args[host->param];
            for (int k = 0; k < 4; k++) {
                hosts[h].i[k] = a->i[k];
                hosts[h].f[k] = a->f[k];
            }
            if (a->dtype == DPP_F16)
                hosts[h].i[0] = f16_from_double(a->f[0]);
        }
    }
    for (int i = 0; i < nargs; i++)
        if (args[i].kind == DPP_VALUE_ARRAY)
            inputs[i] = args[i].array.data;
    if (given || mode == RUN_QUEUED || mode == RUN_LAYOUT) {
        const char *fn = mode == RUN_QUEUED   ? "dpp_run_async"
                         : mode == RUN_DEVICE ? "dpp_run_device"
                         : mode == RUN_LAYOUT ? "dpp_result_arrays"
                                              : "dpp_run_into";
        int k = 0;
        dpp_status bad = DPP_OK;
        for (int o = 0; o < ir->noutputs && bad == DPP_OK; o++) {
            const IrNode *n = ir->outputs[o];
            if (n->naxes == 0 && mode != RUN_QUEUED)
                continue; /* a scalar part: to *result */
            dpp_dtype want;
            const Type *el = n->elem->kind == T_VEC ? type_scalar(n->elem->base) : n->elem;
            int64_t count = n->elem->kind == T_VEC ? n->elem->width : 1;
            /* a queued tuple scalar of one field type is given as an array of its fields */
            const Type *field = n->naxes == 0 ? uniform_tuple(n->elem, &count) : NULL;
            if (field)
                el = field;
            if (n->naxes == 0 && !dpp_dtype_of_kind(el->kind, &want)) {
                bad = fail(c, DPP_ERROR_UNSUPPORTED, "dpp_run_async: part %d of the result is a tuple scalar whose "
                                                     "fields differ in type, which has no array to be given as; use "
                                                     "dpp_run_device", o + 1);
                break;
            }
            bool computed = false, bounded = true;
            for (int d = 0; d < n->naxes; d++) {
                const IrExpr *extent = ir->axes[ir_find(ir, n->axes[d])].extent;
                computed |= ir_uses_data_host(ir, extent, NULL);
                bounded &= ir_bounded_before_run(ir, extent);
            }
            if (!bounded) {
                bad = fail(c, DPP_ERROR_UNSUPPORTED, "%s: part %d of the result has a length made from a size the "
                                                     "program computes (a reduce's), with no bound known before the "
                                                     "run to give its array at; dpp_run returns it", fn, o + 1);
                break;
            }
            if (computed && mode != RUN_DEVICE && mode != RUN_QUEUED && mode != RUN_LAYOUT) {
                bad = fail(c, DPP_ERROR_ARGUMENT, "%s: part %d of the result has a length the program computes (a "
                                                  "filter's), known only after the run; use dpp_run", fn, o + 1);
                break;
            }
            /* on the device, such a part is given at its bound's length
             * (the computed sizes are at their bounds until the run) */
            if (computed)
                ir_init_data_hosts(ir, hosts, NULL);
            int64_t extent[IR_MAX_AXES];
            for (int d = 0; d < n->naxes; d++) {
                extent[d] = ir_axis_extent(ir, n->axes[d], hosts);
                count *= extent[d];
            }
            if (mode == RUN_LAYOUT) {
                if (!dpp_dtype_of_kind(el->kind, &want)) {
                    bad = fail(c, DPP_ERROR_UNSUPPORTED, "%s: part %d of the result is an array of tuples, which "
                                                         "has no dtype to be given as", fn, o + 1);
                    break;
                }
                if (k < ngiven) {
                    dpp_npy *a = &given[k].array;
                    given[k] = (dpp_value){.kind = DPP_VALUE_ARRAY};
                    a->dtype = want;
                    a->ndim = n->naxes;
                    for (int d = 0; d < n->naxes; d++)
                        a->shape[d] = extent[d];
                    if (n->elem->kind == T_VEC)
                        a->shape[a->ndim++] = n->elem->width;
                    a->count = count;
                }
                k++;
                continue;
            }
            if (k >= ngiven)
                bad = fail(c, DPP_ERROR_ARGUMENT, "%s: the result has more arrays than the %d given", fn, ngiven);
            else if (!dpp_dtype_of_kind(el->kind, &want) || given[k].kind != DPP_VALUE_ARRAY || given[k].array.dtype != want ||
                     given[k].array.count != count || !given[k].array.data)
                bad = fail(c, DPP_ERROR_ARGUMENT, "%s: output %d must be an array of %lld %s elements", fn, k,
                           (long long)count, dpp_dtype_of_kind(el->kind, &want) ? dpp_dtype_name(want) : "tuple");
            else {
                outputs[o] = given[k].array.data;
                preset[o] = true;
                k++;
            }
        }
        if (bad == DPP_OK && mode == RUN_LAYOUT)
            *result = dpp_int(DPP_I32, k);
        if (bad == DPP_OK && k != ngiven && mode != RUN_LAYOUT)
            bad = fail(c, DPP_ERROR_ARGUMENT, "%s: %d arrays given, the result has %d", fn, ngiven, k);
        /* the kernels take their buffers as restrict: an output may share
         * memory with no argument and no other output (written in place, a
         * gather of the input would read what the run already overwrote) */
        for (int o = 0; bad == DPP_OK && mode != RUN_LAYOUT && o < ngiven; o++) {
            for (int i = 0; bad == DPP_OK && i < nargs; i++)
                if (args[i].kind == DPP_VALUE_ARRAY && overlap(&given[o].array, &args[i].array))
                    bad = fail(c, DPP_ERROR_ARGUMENT, "%s: output %d shares memory with argument %d ('%s'); "
                               "outputs must not overlap the arguments", fn, o, i + 1, en->decl->params[i].name);
            for (int q = 0; bad == DPP_OK && q < o; q++)
                if (overlap(&given[o].array, &given[q].array))
                    bad = fail(c, DPP_ERROR_ARGUMENT, "%s: outputs %d and %d share memory", fn, q, o);
        }
        if (bad != DPP_OK || mode == RUN_LAYOUT) { /* a layout is described: nothing runs */
            free(preset);
            free(input_bytes);
            free(hosts);
            free(inputs);
            free(outputs);
            return bad;
        }
    }
    ExecStats es = {0};
    double t0 = runtime_now_ms();
    char err[1024] = "";
    dpp_status st;
    if (en->cuda) {
        for (int i = 0; i < nargs; i++)
            input_bytes[i] = args[i].kind == DPP_VALUE_ARRAY
                                 ? args[i].array.count * (int64_t)dpp_dtype_size(args[i].array.dtype)
                                 : -1;
        st = cuda_execute(c->cuda, en->cuda, hosts, inputs, input_bytes, nargs, outputs, mode, &es,
                          p->source, err, sizeof err);
        if (es.device_drop_bytes > c->stats.device_drop_bytes)
            c->stats.device_drop_bytes = es.device_drop_bytes;
        c->stats.device_launches += es.device_launches;
        c->stats.device_memsets += es.device_memsets;
    } else {
        st = cpu_execute(&en->cpu, c->pool, c->buffers, hosts, inputs, outputs, &es, p->source, err, sizeof err);
    }
    c->stats.run_ms += runtime_now_ms() - t0;
    c->stats.kernels_launched += es.kernels_launched;
    c->stats.bytes_allocated += es.bytes_allocated;
    if (es.peak_bytes > c->stats.peak_bytes)
        c->stats.peak_bytes = es.peak_bytes;
    c->stats.early_exit_evaluated += es.early_exit_evaluated;
    c->stats.samples_evaluated += es.samples_evaluated;
    c->stats.kernel_ms += es.kernel_ms;
    c->stats.segments_split += es.segments_split;
    c->stats.runs++;
    if (st == DPP_OK && mode != RUN_QUEUED) {
        int next = 0;
        bool oom = false;
        if (!build_result(ir, en->decl->result_type, outputs, &next, hosts, result, preset, &oom)) {
            dpp_value_free(result);
            st = oom ? fail(c, DPP_ERROR_MEMORY, "out of memory for the results")
                     : fail(c, DPP_ERROR_UNSUPPORTED, "internal error: the results do not match the entry's type");
        }
    } else {
        fail(c, st, "%s", err);
    }
    for (int o = 0; o < ir->noutputs; o++)
        if (!preset[o])
            free(outputs[o]);
    free(preset);
    free(input_bytes);
    free(hosts);
    free(inputs);
    free(outputs);
    return st;
}

/* ---- the interpreter target ---- */

static dpp_status run_interp(dpp_program *p, Entry *en, const dpp_value *args, int nargs, dpp_value *result)
{
    dpp_context *c = p->ctx;
    InterpOptions o = {.float64 = c->options.float64 != 0, .debug = c->options.debug != 0,
                       .step_budget = c->options.step_budget};
    Interp *I = interp_new(p->ast, p->source, o);
    Value *values = calloc((size_t)nargs + 1, sizeof(Value));
    dpp_status st = DPP_OK;
    for (int i = 0; i < nargs && st == DPP_OK; i++)
        st = to_interp(c, I, en->decl->param_types[i], &args[i], o.float64, &values[i]);
    double t0 = runtime_now_ms();
    if (st == DPP_OK) {
        Value r = {0};
        if (!interp_run(I, en->decl, values, &r)) {
            st = fail(c, DPP_ERROR_RUN, "%s", interp_error(I));
        } else {
            from_interp(en->decl->result_type, r, o.float64, result);
            value_release(r);
        }
    }
    c->stats.run_ms += runtime_now_ms() - t0;
    c->stats.runs++;
    c->stats.interp_steps += interp_steps(I);
    c->stats.samples_evaluated += interp_samples(I);
    for (int i = 0; i < nargs; i++)
        value_release(values[i]);
    free(values);
    interp_free(I);
    return st;
}

/* ---- a program's operators on host values ---- */

/* v is a value of the scalar, vector or tuple type t */
static bool operand_fits(const Type *t, const dpp_value *v)
{
    if (t->kind == T_TUPLE || t->kind == T_RECORD) {
        if (v->kind != DPP_VALUE_TUPLE || v->count != t->count)
            return false;
        for (int i = 0; i < t->count; i++)
            if (!operand_fits(t->fields[i], &v->items[i]))
                return false;
        return true;
    }
    dpp_dtype want;
    return t->kind != T_ARRAY && dpp_dtype_of_kind(t->kind == T_VEC ? t->base : t->kind, &want) &&
           v->kind == DPP_VALUE_SCALAR && v->dtype == want && v->width == (t->kind == T_VEC ? t->width : 1);
}

/* the operator called op, or NULL after saying why */
static const Decl *find_op(dpp_program *p, const char *op)
{
    const Decl *d = op ? program_find(p->ast, op) : NULL;
    if (!d || d->kind != DECL_OP) {
        fail(p->ctx, DPP_ERROR_ARGUMENT, "the program has no operator '%s'%s", op ? op : "(null)",
             d ? " (it names something else)" : "");
        return NULL;
    }
    return d;
}

/* op(a, b), or with a NULL its neutral element, by the interpreter */
static dpp_status apply_op(dpp_program *p, const char *op, const dpp_value *a, const dpp_value *b, dpp_value *out)
{
    memset(out, 0, sizeof *out);
    dpp_context *c = p->ctx;
    const Decl *d = find_op(p, op);
    if (!d)
        return DPP_ERROR_ARGUMENT;
    dpp_value ab[2];
    if (a) {
        ab[0] = *a, ab[1] = *b;
        for (int i = 0; i < 2; i++)
            if (!operand_fits(d->param_types[i], &ab[i]))
                return fail(c, DPP_ERROR_ARGUMENT, "operand %d of operator '%s' is not a value of its type", i + 1,
                            op);
    }
    InterpOptions o = {.float64 = c->options.float64 != 0, .debug = c->options.debug != 0,
                       .step_budget = c->options.step_budget};
    Interp *I = interp_new(p->ast, p->source, o);
    Value values[2] = {0}, r = {0};
    dpp_status st = DPP_OK;
    for (int i = 0; i < 2 && a && st == DPP_OK; i++)
        st = to_interp(c, I, d->param_types[i], &ab[i], o.float64, &values[i]);
    if (st == DPP_OK) {
        if (!(a ? interp_run(I, d, values, &r) : interp_neutral(I, d, &r)))
            st = fail(c, DPP_ERROR_RUN, "%s", interp_error(I));
        else
            from_interp(d->result_type, r, o.float64, out);
        value_release(r);
    }
    for (int i = 0; i < 2; i++)
        value_release(values[i]);
    interp_free(I);
    return st;
}

dpp_context *dpp_program_context(const dpp_program *p) { return p ? p->ctx : NULL; }

dpp_status dpp_apply_op(dpp_program *p, const char *op, const dpp_value *a, const dpp_value *b, dpp_value *out)
{
    if (!a || !b || !out)
        return fail(p->ctx, DPP_ERROR_ARGUMENT, "dpp_apply_op needs two operands and a result");
    return apply_op(p, op, a, b, out);
}

dpp_status dpp_op_neutral(dpp_program *p, const char *op, dpp_value *out)
{
    if (!out)
        return fail(p->ctx, DPP_ERROR_ARGUMENT, "dpp_op_neutral needs a result");
    return apply_op(p, op, NULL, NULL, out);
}

static dpp_status run(dpp_program *p, const char *entry, const dpp_value *args, int nargs, dpp_value *given,
                      int ngiven, RunMode mode, dpp_value *result);

dpp_status dpp_run(dpp_program *p, const char *entry, const dpp_value *args, int nargs, dpp_value *result)
{
    return run(p, entry, args, nargs, NULL, 0, RUN_HOST, result);
}

dpp_status dpp_run_device(dpp_program *p, const char *entry, const dpp_value *args, int nargs, dpp_value *outputs,
                          int noutputs, dpp_value *result)
{
    if (p->ctx->target != DPP_TARGET_CUDA)
        return fail(p->ctx, DPP_ERROR_UNSUPPORTED, "dpp_run_device is available on the CUDA target");
    return run(p, entry, args, nargs, outputs, noutputs, RUN_DEVICE, result);
}

dpp_status dpp_run_async(dpp_program *p, const char *entry, const dpp_value *args, int nargs, dpp_value *outputs,
                         int noutputs)
{
    if (p->ctx->target != DPP_TARGET_CUDA)
        return fail(p->ctx, DPP_ERROR_UNSUPPORTED, "dpp_run_async is available on the CUDA target");
    dpp_value result;
    return run(p, entry, args, nargs, outputs, noutputs, RUN_QUEUED, &result);
}

int dpp_result_arrays(dpp_program *p, const char *entry, const dpp_value *args, int nargs, dpp_value *arrays, int max)
{
    if (!p)
        return -1;
    if (p->ctx->target == DPP_TARGET_INTERP) {
        fail(p->ctx, DPP_ERROR_UNSUPPORTED, "dpp_result_arrays is available on the compiled targets");
        return -1;
    }
    if (max < 0 || (max > 0 && !arrays)) {
        fail(p->ctx, DPP_ERROR_ARGUMENT, "dpp_result_arrays: room for %d arrays at %p", max, (void *)arrays);
        return -1;
    }
    dpp_value count;
    if (run(p, entry, args, nargs, arrays, max, RUN_LAYOUT, &count) != DPP_OK)
        return -1;
    return (int)count.i[0];
}

dpp_status dpp_sync(dpp_context *c)
{
    c->error[0] = 0;
    if (!c->cuda)
        return DPP_OK;
    int64_t counts[2];
    char err[1024] = "";
    dpp_status st = cuda_sync(c->cuda, counts, err, sizeof err);
    c->stats.early_exit_evaluated += counts[0];
    c->stats.samples_evaluated += counts[1];
    if (st != DPP_OK)
        return fail(c, st, "%s", err);
    return DPP_OK;
}

dpp_status dpp_run_into(dpp_program *p, const char *entry, const dpp_value *args, int nargs, dpp_value *outputs,
                        int noutputs, dpp_value *result)
{
    if (p->ctx->target != DPP_TARGET_CPU)
        return fail(p->ctx, DPP_ERROR_UNSUPPORTED, "dpp_run_into is available on the CPU target (its arrays are host memory)");
    return run(p, entry, args, nargs, outputs, noutputs, RUN_HOST, result);
}

/* The arrays widen_args made (those not the caller's), and the list. */
static void free_wide(const dpp_value *args, dpp_value *wide, int nargs)
{
    if (!wide)
        return;
    for (int i = 0; i < nargs; i++)
        if (args[i].kind == DPP_VALUE_ARRAY && wide[i].array.data != args[i].array.data)
            free(wide[i].array.data);
    free(wide);
}

/* Compiled float64 runs take the f32 arguments the program declares:
 * scalars and host arrays are widened exactly to the f64 the promoted
 * program computes in.  *wide is NULL when nothing needed widening. */
static dpp_status widen_args(dpp_context *c, const dpp_value *args, int nargs, RunMode mode, dpp_value **wide)
{
    *wide = NULL;
    if (!c->options.float64 || c->target == DPP_TARGET_INTERP)
        return DPP_OK;
    bool any = false;
    for (int i = 0; i < nargs; i++)
        any |= (args[i].kind == DPP_VALUE_SCALAR && args[i].dtype == DPP_F32) ||
               (args[i].kind == DPP_VALUE_ARRAY && args[i].array.dtype == DPP_F32);
    if (!any)
        return DPP_OK;
    dpp_value *w = calloc((size_t)nargs, sizeof *w);
    if (!w)
        return fail(c, DPP_ERROR_MEMORY, "out of memory widening the arguments to float64");
    for (int i = 0; i < nargs; i++) {
        w[i] = args[i];
        if (w[i].kind == DPP_VALUE_SCALAR && w[i].dtype == DPP_F32)
            w[i].dtype = DPP_F64;
        if (w[i].kind != DPP_VALUE_ARRAY || w[i].array.dtype != DPP_F32)
            continue;
        if (mode != RUN_HOST) {
            free_wide(args, w, nargs);
            return fail(c, DPP_ERROR_ARGUMENT, "argument %d: a float64 run takes float64 device arrays, and this "
                                               "one is float32", i + 1);
        }
        const float *from = args[i].array.data;
        double *to = malloc((size_t)(args[i].array.count ? args[i].array.count : 1) * sizeof *to);
        if (!to) {
            free_wide(args, w, nargs);
            return fail(c, DPP_ERROR_MEMORY, "out of memory widening argument %d (%lld elements) to float64", i + 1,
                        (long long)args[i].array.count);
        }
        for (int64_t k = 0; k < args[i].array.count; k++)
            to[k] = from[k];
        w[i].array.dtype = DPP_F64;
        w[i].array.data = to;
    }
    *wide = w;
    return DPP_OK;
}

static dpp_status run_checked(dpp_program *p, const Decl *d, const dpp_value *args, int nargs, dpp_value *given,
                              int ngiven, RunMode mode, dpp_value *result);

static dpp_status run_here(dpp_program *p, const char *entry, const dpp_value *args, int nargs, dpp_value *given,
                           int ngiven, RunMode mode, dpp_value *result);

typedef struct {
    dpp_program *p;
    const char *entry;
    const dpp_value *args;
    int nargs;
    dpp_value *given;
    int ngiven;
    RunMode mode;
    dpp_value *result;
    dpp_status status;
} RunJob;

static void run_job(void *arg)
{
    RunJob *j = arg;
    j->status = run_here(j->p, j->entry, j->args, j->nargs, j->given, j->ngiven, j->mode, j->result);
}

static dpp_status run(dpp_program *p, const char *entry, const dpp_value *args, int nargs, dpp_value *given,
                      int ngiven, RunMode mode, dpp_value *result)
{
    if (!p)
        return DPP_ERROR_ARGUMENT;
    dpp_context *c = p->ctx;
    if (!result)
        return fail(c, DPP_ERROR_ARGUMENT, "dpp_run: result is NULL");
    memset(result, 0, sizeof *result);
    if (!entry)
        return fail(c, DPP_ERROR_ARGUMENT, "dpp_run: no entry point named (NULL)");
    if (nargs < 0 || (nargs > 0 && !args))
        return fail(c, DPP_ERROR_ARGUMENT, "dpp_run: %d arguments at %p", nargs, (const void *)args);
    if (ngiven < 0 || (ngiven > 0 && !given))
        return fail(c, DPP_ERROR_ARGUMENT, "dpp_run: %d outputs at %p", ngiven, (const void *)given);
    if (c->target != DPP_TARGET_INTERP)
        return run_here(p, entry, args, nargs, given, ngiven, mode, result);
    /* the interpreter recurses as deep as the program nests */
    RunJob job = {p, entry, args, nargs, given, ngiven, mode, result, DPP_OK};
    return on_stack(c, run_job, &job, &job.status);
}

/* A value as the caller built it is whole: a known kind and dtype, an
 * array's count the product of its non-negative extents, its data present;
 * checked before anything reads it. */
static dpp_status check_value(dpp_context *c, const dpp_value *v, const char *what, int index, int depth)
{
    if (depth > 16)
        return fail(c, DPP_ERROR_ARGUMENT, "%s %d: tuples nested more than 16 deep", what, index);
    switch (v->kind) {
    case DPP_VALUE_SCALAR:
        if ((unsigned)v->dtype >= DPP_DTYPE_COUNT || v->width < 1 || v->width > 4)
            return fail(c, DPP_ERROR_ARGUMENT, "%s %d: a scalar of dtype %d and width %d", what, index, (int)v->dtype,
                        v->width);
        return DPP_OK;
    case DPP_VALUE_ARRAY: {
        const dpp_npy *a = &v->array;
        if ((unsigned)a->dtype >= DPP_DTYPE_COUNT || a->ndim < 0 || a->ndim > DPP_NPY_MAX_DIMS)
            return fail(c, DPP_ERROR_ARGUMENT, "%s %d: an array of dtype %d with %d dimensions", what, index,
                        (int)a->dtype, a->ndim);
        int64_t count = 1;
        for (int d = 0; d < a->ndim; d++) {
            if (a->shape[d] < 0)
                return fail(c, DPP_ERROR_ARGUMENT, "%s %d: extent %d is %lld, below zero", what, index, d,
                            (long long)a->shape[d]);
            if (__builtin_mul_overflow(count, a->shape[d], &count))
                return fail(c, DPP_ERROR_ARGUMENT, "%s %d: its extents' product overflows", what, index);
        }
        if (a->count != count)
            return fail(c, DPP_ERROR_ARGUMENT, "%s %d: count is %lld, but its shape holds %lld elements", what, index,
                        (long long)a->count, (long long)count);
        if (count > 0 && !a->data)
            return fail(c, DPP_ERROR_ARGUMENT, "%s %d: %lld elements and no data (NULL)", what, index,
                        (long long)count);
        return DPP_OK;
    }
    case DPP_VALUE_TUPLE:
        if (v->count < 0 || (v->count > 0 && !v->items))
            return fail(c, DPP_ERROR_ARGUMENT, "%s %d: a tuple of %d items at %p", what, index, v->count,
                        (const void *)v->items);
        for (int i = 0; i < v->count; i++) {
            dpp_status st = check_value(c, &v->items[i], what, index, depth + 1);
            if (st != DPP_OK)
                return st;
        }
        return DPP_OK;
    default:
        return fail(c, DPP_ERROR_ARGUMENT, "%s %d: unknown value kind %d", what, index, (int)v->kind);
    }
}

static dpp_status run_here(dpp_program *p, const char *entry, const dpp_value *args, int nargs, dpp_value *given,
                           int ngiven, RunMode mode, dpp_value *result)
{
    dpp_context *c = p->ctx;
    c->error[0] = 0;
    memset(result, 0, sizeof *result);
    for (int i = 0; i < nargs; i++) {
        dpp_status st = check_value(c, &args[i], "argument", i + 1, 0);
        if (st != DPP_OK)
            return st;
    }
    for (int i = 0; i < ngiven && mode != RUN_LAYOUT; i++) {
        dpp_status st = check_value(c, &given[i], "output", i + 1, 0);
        if (st != DPP_OK)
            return st;
    }
    const Decl *d = program_find(p->ast, entry);
    if (!d || d->kind != DECL_ENTRY) {
        size_t used = (size_t)snprintf(c->error, sizeof c->error, "%s has no entry point '%s'", p->source->path,
                                       entry);
        const char *sep = "; its entry points are: ";
        for (int i = 0; i < p->ast->count && used < sizeof c->error; i++)
            if (p->ast->decls[i]->kind == DECL_ENTRY) {
                used += (size_t)snprintf(c->error + used, sizeof c->error - used, "%s%s", sep,
                                         p->ast->decls[i]->name);
                sep = ", ";
            }
        return DPP_ERROR_ARGUMENT;
    }
    dpp_value *wide;
    dpp_status st = widen_args(c, args, nargs, mode, &wide);
    if (st != DPP_OK)
        return st;
    st = run_checked(p, d, wide ? wide : args, nargs, given, ngiven, mode, result);
    free_wide(args, wide, nargs);
    return st;
}

static dpp_status run_checked(dpp_program *p, const Decl *d, const dpp_value *args, int nargs, dpp_value *given,
                              int ngiven, RunMode mode, dpp_value *result)
{
    dpp_context *c = p->ctx;
    dpp_status st = check_args(c, d, args, nargs);
    if (st != DPP_OK)
        return st;
    Entry *en = NULL;
    for (int i = 0; i < p->nentries; i++)
        if (p->entries[i].decl == d)
            en = &p->entries[i];
    if (!en) {
        en = &p->entries[p->nentries++];
        en->decl = d;
    }
    if (c->target == DPP_TARGET_INTERP)
        return run_interp(p, en, args, nargs, result);
    return run_compiled(p, en, args, nargs, given, ngiven, mode, result);
}

/* For dppc: the IR of an entry as the CPU target compiles it. */
