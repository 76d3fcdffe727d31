/* jit.c: C source -> object code -> functions in this process.
 *
 * Clang turns the C text into LLVM bitcode through pipes (no temporary
 * files); LLVM optimises it at O3 for the host CPU and emits an object file
 * in memory; ORC's LLJIT links it into the process.  The object code is
 * cached on disk under a key that hashes the source, the options, the
 * target, Clang's and LLVM's versions and the host CPU's name and
 * features, so that a later process that hits the cache runs neither Clang
 * nor the optimiser.  Cache entries are written atomically (a temporary
 * file renamed into place) and carry a checksum; a damaged one is rebuilt.
 */
#include "runtime.h"

#include <llvm-c/BitReader.h>
#include <llvm-c/Core.h>
#include <llvm-c/Error.h>
#include <llvm-c/LLJIT.h>
#include <llvm-c/Orc.h>
#include <llvm-c/Support.h>
#include <llvm-c/Target.h>
#include <llvm-c/TargetMachine.h>
#include <llvm-c/Transforms/PassBuilder.h>
#include <llvm/Config/llvm-config.h>

#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <pthread.h>
#include <signal.h>
#include <spawn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

extern char **environ;

struct JitModule {
    LLVMOrcLLJITRef jit;
};

static pthread_once_t llvm_once = PTHREAD_ONCE_INIT;
/* LLVM's lazily made globals are not safe to create from two threads at
 * once, so calls into LLVM are serialised; Clang runs (the larger part of
 * a compilation) and kernels run in parallel. */
static pthread_mutex_t llvm_lock = PTHREAD_MUTEX_INITIALIZER;

static const char *const llvm_args[] = {"dpp", "-x86-cmov-converter=false"};

static void llvm_init(void)
{
    LLVMInitializeNativeTarget();
    LLVMInitializeNativeAsmPrinter();
    /* x86 code generation keeps the selects the kernels compute (cmov):
     * LLVM's converter otherwise turns a select in a loop that feeds a
     * load back into a branch, which is what a branch-free binary search
     * (meshes/isosurface.dpp's lower_bound) avoids: every step a
     * mispredicted branch, 1.5x the time of the isosurface's triangle
     * kernel.  (LLVM's options are the process's: an application that
     * links the same libLLVM and sets its own must set them first.) */
    LLVMParseCommandLineOptions(2, llvm_args, NULL);
}

static void set_error(char *err, size_t size, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
static void set_error(char *err, size_t size, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(err, size, fmt, ap);
    va_end(ap);
}

static void llvm_error(LLVMErrorRef e, const char *what, char *err, size_t size)
{
    char *msg = LLVMGetErrorMessage(e);
    set_error(err, size, "%s: %s", what, msg);
    LLVMDisposeErrorMessage(msg);
}

/* ---- running clang through pipes ---- */

/* $DPP_CLANG, else the clang this build found.  A name without a slash is
 * looked up in the absolute folders of $PATH, as a shell would (never the
 * working folder: posix_spawn would run ./clang-14 from it). */
const char *jit_clang_path(void)
{
    const char *env = getenv("DPP_CLANG");
    const char *name = env && *env ? env : DPP_CLANG;
    if (strchr(name, '/'))
        return name;
    static __thread char found[4096];
    const char *path = getenv("PATH");
    for (const char *p = path ? path : "/usr/local/bin:/usr/bin:/bin"; *p;) {
        size_t n = strcspn(p, ":");
        if (n > 0 && p[0] == '/' && n + strlen(name) + 2 < sizeof found) {
            snprintf(found, sizeof found, "%.*s/%s", (int)n, p, name);
            if (access(found, X_OK) == 0)
                return found;
        }
        p += n + (p[n] == ':');
    }
    return name; /* not found: the error names it */
}

/* Writes input to the child's stdin while reading its stdout and stderr,
 * so that neither side can block on a full pipe. */
static int run_piped(char *const argv[], const char *input, size_t input_len, char **out, size_t *out_len,
                     char **errtext, char *err, size_t err_size)
{
    int in_pipe[2] = {-1, -1}, out_pipe[2] = {-1, -1}, err_pipe[2] = {-1, -1};
    /* close-on-exec, so that a compiler another thread starts never holds
     * these; a loaded machine may be out of descriptors or processes for a
     * moment, so pipes and the process are tried again, 1, 2, 4 ... 128 ms
     * apart, before it is an error (one that says the compiler could not
     * start, not that it failed) */
    int tries = 0, rc = 0;
    for (;; tries++) {
        errno = 0;
        if (!pipe2(in_pipe, O_CLOEXEC) && !pipe2(out_pipe, O_CLOEXEC) && !pipe2(err_pipe, O_CLOEXEC))
            break;
        int e = errno;
        int *all[3] = {in_pipe, out_pipe, err_pipe};
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 2; j++)
                if (all[i][j] >= 0) {
                    close(all[i][j]);
                    all[i][j] = -1;
                }
        if ((e != EMFILE && e != ENFILE && e != EAGAIN) || tries == 7) {
            set_error(err, err_size, "cannot start the C compiler %s: no pipes (%s)", argv[0], strerror(e));
            return -1;
        }
        nanosleep(&(struct timespec){0, 1000000L << tries}, NULL);
    }
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_adddup2(&fa, in_pipe[0], 0);
    posix_spawn_file_actions_adddup2(&fa, out_pipe[1], 1);
    posix_spawn_file_actions_adddup2(&fa, err_pipe[1], 2);
    int fds[6] = {in_pipe[0], in_pipe[1], out_pipe[0], out_pipe[1], err_pipe[0], err_pipe[1]};
    for (int i = 0; i < 6; i++)
        posix_spawn_file_actions_addclose(&fa, fds[i]);
    pid_t pid;
    for (tries = 0;; tries++) {
        rc = posix_spawn(&pid, argv[0], &fa, NULL, argv, environ);
        if ((rc != EAGAIN && rc != ENOMEM) || tries == 7)
            break;
        nanosleep(&(struct timespec){0, 1000000L << tries}, NULL);
    }
    posix_spawn_file_actions_destroy(&fa);
    close(in_pipe[0]);
    close(out_pipe[1]);
    close(err_pipe[1]);
    if (rc != 0) {
        close(in_pipe[1]);
        close(out_pipe[0]);
        close(err_pipe[0]);
        set_error(err, err_size, "cannot start the C compiler %s: %s%s (set DPP_CLANG to clang 14)", argv[0],
                  strerror(rc), rc == EAGAIN || rc == ENOMEM ? ", after 8 tries over 255 ms" : "");
        return -1;
    }
    /* A write to a compiler that already exited raises SIGPIPE: block it in
     * this thread for the write and discard it afterwards, without touching
     * the process's signal handlers. */
    sigset_t pipe_set, old_mask;
    sigemptyset(&pipe_set);
    sigaddset(&pipe_set, SIGPIPE);
    pthread_sigmask(SIG_BLOCK, &pipe_set, &old_mask);
    size_t written = 0, cap[2] = {0, 0}, len[2] = {0, 0};
    char *buf[2] = {NULL, NULL};
    int rfd[2] = {out_pipe[0], err_pipe[0]};
    bool open_r[2] = {true, true}, starved = false;
    int wfd = in_pipe[1];
    fcntl(wfd, F_SETFL, O_NONBLOCK);
    while (open_r[0] || open_r[1] || wfd >= 0) {
        struct pollfd p[3];
        int np = 0, map[3];
        for (int i = 0; i < 2; i++)
            if (open_r[i]) {
                p[np] = (struct pollfd){rfd[i], POLLIN, 0};
                map[np++] = i;
            }
        if (wfd >= 0) {
            p[np] = (struct pollfd){wfd, POLLOUT, 0};
            map[np++] = 2;
        }
        if (poll(p, (nfds_t)np, -1) < 0) {
            if (errno == EINTR)
                continue;
            break;
        }
        for (int j = 0; j < np; j++) {
            if (!p[j].revents)
                continue;
            int i = map[j];
            if (i == 2) {
                ssize_t w = write(wfd, input + written, input_len - written);
                if (w > 0)
                    written += (size_t)w;
                if (w < 0 && errno != EAGAIN) {
                    close(wfd);
                    wfd = -1;
                } else if (written == input_len) {
                    close(wfd);
                    wfd = -1;
                }
                continue;
            }
            if (len[i] + 65536 > cap[i]) {
                cap[i] = cap[i] ? 2 * cap[i] : 1 << 20;
                char *g = realloc(buf[i], cap[i]);
                if (!g) { /* out of memory: stop reading; the compiler gets EPIPE */
                    starved = true;
                    close(rfd[i]);
                    open_r[i] = false;
                    continue;
                }
                buf[i] = g;
            }
            ssize_t r = read(rfd[i], buf[i] + len[i], cap[i] - len[i] - 1);
            if (r > 0)
                len[i] += (size_t)r;
            else if (r == 0 || errno != EINTR) {
                close(rfd[i]);
                open_r[i] = false;
            }
        }
    }
    struct timespec zero = {0, 0};
    while (sigtimedwait(&pipe_set, NULL, &zero) > 0)
        ;
    pthread_sigmask(SIG_SETMASK, &old_mask, NULL);
    int status = 0;
    while (waitpid(pid, &status, 0) < 0 && errno == EINTR)
        ;
    if (starved) {
        free(buf[0]);
        free(buf[1]);
        set_error(err, err_size, "out of memory for the output of the C compiler %s", argv[0]);
        return -1;
    }
    if (buf[1])
        buf[1][len[1]] = 0;
    *out = buf[0];
    *out_len = len[0];
    *errtext = buf[1];
    if (!WIFEXITED(status) || WEXITSTATUS(status) != 0)
        return 1;
    return 0;
}

/* ---- compiling ---- */

static LLVMTargetMachineRef host_machine(char *err, size_t err_size)
{
    char *triple = LLVMGetDefaultTargetTriple();
    LLVMTargetRef target;
    char *msg = NULL;
    if (LLVMGetTargetFromTriple(triple, &target, &msg)) {
        set_error(err, err_size, "LLVM has no target for %s: %s", triple, msg);
        LLVMDisposeMessage(msg);
        LLVMDisposeMessage(triple);
        return NULL;
    }
    char *cpu = LLVMGetHostCPUName();
    char *features = LLVMGetHostCPUFeatures();
    LLVMTargetMachineRef tm = LLVMCreateTargetMachine(target, triple, cpu, features, LLVMCodeGenLevelAggressive,
                                                      LLVMRelocPIC, LLVMCodeModelJITDefault);
    LLVMDisposeMessage(triple);
    LLVMDisposeMessage(cpu);
    LLVMDisposeMessage(features);
    if (!tm)
        set_error(err, err_size, "LLVM cannot make a target machine for this CPU");
    return tm;
}

/* The optimiser's remarks and warnings (a loop over a packet's lanes that
 * it did not vectorise: slower, not wrong) are not printed: the library
 * never prints.  Its errors come back through LLVMRunPasses. */
static void quiet_diagnostics(LLVMDiagnosticInfoRef info, void *ctx)
{
    (void)info;
    (void)ctx;
}

/* LLVM's O3, after a first inlining and scalar replacement whose small
 * vectors (a struct of floats copied whole becomes <2 x float> pieces, a
 * phi of them where branches assign it) are split into scalars again: the
 * loop vectoriser gives up on a loop with vector-typed values, and a
 * packet's loop over its lanes (compiler/emit_packet.c) has them.  The
 * first passes are for bodies with packets alone (named NAME_p by
 * compiler/emit_c.c; the other bodies, NAME_b, are optnone while they run):
 * before O3's own, that early inlining costs other loops (a 3-D map's row,
 * bench/cpu/maps3d.dpp's cells: 1.8x the time, its lanes' addresses computed
 * apart instead of one contiguous load) */
static const char early_pipeline[] = "cgscc(inline),function(sroa,scalarizer)";
static const char opt_pipeline[] = "default<O3>";

/* optnone on (or off) every kernel body without packets, NAME_b (they are
 * noinline already, which optnone needs) */
static void mark_plain_bodies(LLVMModuleRef mod, LLVMContextRef ctx, bool on)
{
    const unsigned kind = LLVMGetEnumAttributeKindForName("optnone", 7);
    for (LLVMValueRef f = LLVMGetFirstFunction(mod); f; f = LLVMGetNextFunction(f)) {
        size_t len = 0;
        const char *name = LLVMGetValueName2(f, &len);
        if (LLVMIsDeclaration(f) || len < 2 || strcmp(name + len - 2, "_b") != 0)
            continue;
        if (on)
            LLVMAddAttributeAtIndex(f, LLVMAttributeFunctionIndex, LLVMCreateEnumAttribute(ctx, kind, 0));
        else
            LLVMRemoveEnumAttributeAtIndex(f, LLVMAttributeFunctionIndex, kind);
    }
}

/* A loop over a packet's lanes carries "unroll(disable)", or LLVM would
 * unroll its 8 iterations whole before the vectoriser sees it; vectorised
 * 8 wide, it is a loop of one iteration that keeps the pragma, and the
 * register allocator shuffles every live vector around its back edge each
 * time (a vector exp in a reduce: 26 register moves and 3 spills for 35
 * operations).  Once O3 has run, a loop's hints have done their work: those
 * of every vectorised loop and of every lane loop (the ones that did not
 * vectorise, a struct's fields stored apart, say) are dropped, and the full
 * unrolling after it removes the one-trip loops and unrolls short lane
 * loops (a loop of a count not known stays a loop).  Then the lanes' arrays
 * that live across a packet's steps (a reduce's accumulators) are indexed
 * by constants only, and scalar replacement keeps them in vector registers
 * instead of storing and loading them at every step (the occupancy grid's
 * pass over columns: bench/results/cpu-2026-12-18-grid-tiles.md). */
static const char cleanup_pipeline[] = "function(loop(loop-unroll-full),sroa,instcombine,simplifycfg)";

static bool md_string_is(LLVMValueRef node, const char *want)
{
    if (!node || !LLVMIsAMDNode(node) || LLVMGetMDNodeNumOperands(node) < 1)
        return false;
    LLVMValueRef first;
    LLVMGetMDNodeOperands(node, &first);
    unsigned len = 0;
    const char *s = first && LLVMIsAMDString(first) ? LLVMGetMDString(first, &len) : NULL;
    return s && len == strlen(want) && !memcmp(s, want, len);
}

/* drops the llvm.loop metadata of every vectorised loop and of every loop
 * with unroll(disable), which only packets' lane loops carry; true if any */
static bool drop_packet_hints(LLVMModuleRef mod, LLVMContextRef ctx)
{
    const unsigned kind = LLVMGetMDKindIDInContext(ctx, "llvm.loop", 9);
    bool any = false;
    for (LLVMValueRef f = LLVMGetFirstFunction(mod); f; f = LLVMGetNextFunction(f))
        for (LLVMBasicBlockRef b = LLVMGetFirstBasicBlock(f); b; b = LLVMGetNextBasicBlock(b)) {
            LLVMValueRef term = LLVMGetBasicBlockTerminator(b);
            LLVMValueRef id = term ? LLVMGetMetadata(term, kind) : NULL;
            unsigned n = id ? LLVMGetMDNodeNumOperands(id) : 0;
            if (!n || n > 64)
                continue;
            LLVMValueRef ops[64];
            LLVMGetMDNodeOperands(id, ops);
            bool done = false;
            for (unsigned i = 1; i < n && !done; i++)
                done = md_string_is(ops[i], "llvm.loop.isvectorized") || md_string_is(ops[i], "llvm.loop.unroll.disable");
            if (done) {
                LLVMSetMetadata(term, kind, NULL);
                any = true;
            }
        }
    return any;
}

/* Clang makes unoptimised IR (but without optnone, so that our O3 applies)
 * for the host CPU; floating-point contraction is off because the language
 * rounds every operation. */
static const char *const clang_flags[] = {"-x", "c", "-std=c11", "-O3", "-Xclang", "-disable-llvm-passes",
                                          "-march=native", "-fno-math-errno", "-ffp-contract=off", "-w",
                                          "-emit-llvm", "-c", "-o", "-", "-"};

/* For the accuracy tests' negative controls only (DPP_TEST_HOOKS builds): kernels compiled with
 * -ffast-math, which lets the optimiser reassociate floating-point
 * arithmetic (and so undo compensated summation). */
static const char *unsafe_math_flag(void)
{
#ifdef DPP_TEST_HOOKS /* a build option: a user's environment cannot turn it on */
    return getenv("DPP_UNSAFE_MATH_FOR_TESTS") ? "-ffast-math" : NULL;
#else
    return NULL;
#endif
}

/* C source -> object file bytes. */
static char *compile_object(const char *source, size_t *size, JitStats *stats, char *err, size_t err_size)
{
    const char *clang = jit_clang_path();
    const size_t nflags = sizeof clang_flags / sizeof clang_flags[0];
    char *argv[sizeof clang_flags / sizeof clang_flags[0] + 3];
    size_t argc = 0;
    argv[argc++] = (char *)clang;
    if (unsafe_math_flag())
        argv[argc++] = (char *)unsafe_math_flag();
    for (size_t i = 0; i < nflags; i++)
        argv[argc++] = (char *)clang_flags[i];
    argv[argc] = NULL;
    char *bitcode = NULL, *errtext = NULL;
    size_t bitcode_len = 0;
    double t0 = runtime_now_ms();
    int rc = run_piped(argv, source, strlen(source), &bitcode, &bitcode_len, &errtext, err, err_size);
    stats->clang_ms += runtime_now_ms() - t0;
    stats->clang_runs++;
    if (rc < 0) {
        free(bitcode);
        free(errtext);
        return NULL;
    }
    if (rc > 0 || bitcode_len == 0) {
        set_error(err, err_size, "internal error: %s rejected the generated C:\n%s", clang,
                  errtext ? errtext : "(no message)");
        free(bitcode);
        free(errtext);
        return NULL;
    }
    free(errtext);
    double t1 = runtime_now_ms();
    pthread_mutex_lock(&llvm_lock);
    char *result = NULL;
    LLVMContextRef ctx = LLVMContextCreate();
    LLVMContextSetDiagnosticHandler(ctx, quiet_diagnostics, NULL);
    LLVMMemoryBufferRef mb = LLVMCreateMemoryBufferWithMemoryRangeCopy(bitcode, bitcode_len, "dpp");
    free(bitcode);
    LLVMModuleRef mod = NULL;
    if (LLVMParseBitcodeInContext2(ctx, mb, &mod)) {
        LLVMDisposeMemoryBuffer(mb);
        LLVMContextDispose(ctx);
        pthread_mutex_unlock(&llvm_lock);
        set_error(err, err_size, "internal error: LLVM cannot read Clang's bitcode");
        return NULL;
    }
    LLVMDisposeMemoryBuffer(mb);
    LLVMTargetMachineRef tm = host_machine(err, err_size);
    if (!tm) {
        LLVMDisposeModule(mod);
        LLVMContextDispose(ctx);
        pthread_mutex_unlock(&llvm_lock);
        return NULL;
    }
    char *triple = LLVMGetDefaultTargetTriple();
    LLVMSetTarget(mod, triple);
    LLVMDisposeMessage(triple);
    LLVMTargetDataRef layout = LLVMCreateTargetDataLayout(tm);
    LLVMSetModuleDataLayout(mod, layout);
    LLVMDisposeTargetData(layout);
    LLVMPassBuilderOptionsRef opts = LLVMCreatePassBuilderOptions();
    LLVMPassBuilderOptionsSetLoopVectorization(opts, 1);
    LLVMPassBuilderOptionsSetSLPVectorization(opts, 1);
    LLVMPassBuilderOptionsSetLoopUnrolling(opts, 1);
    LLVMPassBuilderOptionsSetLoopInterleaving(opts, 1);
    mark_plain_bodies(mod, ctx, true);
    LLVMErrorRef e = LLVMRunPasses(mod, early_pipeline, tm, opts);
    mark_plain_bodies(mod, ctx, false);
    if (!e)
        e = LLVMRunPasses(mod, opt_pipeline, tm, opts);
    if (!e && drop_packet_hints(mod, ctx))
        e = LLVMRunPasses(mod, cleanup_pipeline, tm, opts);
    LLVMDisposePassBuilderOptions(opts);
    stats->opt_runs++;
    if (e) {
        llvm_error(e, "internal error: the LLVM optimiser failed", err, err_size);
    } else {
        char *msg = NULL;
        LLVMMemoryBufferRef obj = NULL;
        if (LLVMTargetMachineEmitToMemoryBuffer(tm, mod, LLVMObjectFile, &msg, &obj)) {
            set_error(err, err_size, "internal error: LLVM code generation failed: %s", msg);
            LLVMDisposeMessage(msg);
        } else {
            *size = LLVMGetBufferSize(obj);
            result = malloc(*size);
            if (result)
                memcpy(result, LLVMGetBufferStart(obj), *size);
            else
                set_error(err, err_size, "out of memory for %zu bytes of object code", *size);
            LLVMDisposeMemoryBuffer(obj);
        }
    }
    LLVMDisposeTargetMachine(tm);
    LLVMDisposeModule(mod);
    LLVMContextDispose(ctx);
    pthread_mutex_unlock(&llvm_lock);
    stats->opt_ms += runtime_now_ms() - t1;
    return result;
}

static CacheKey cache_key(const char *source, const char *options)
{
    CacheKey k = cache_key_start();
    k = cache_key_add(k, source);
    k = cache_key_add(k, options);
    for (size_t i = 0; i < sizeof clang_flags / sizeof clang_flags[0]; i++)
        k = cache_key_add(k, clang_flags[i]);
    k = cache_key_add(k, early_pipeline);
    k = cache_key_add(k, opt_pipeline);
    k = cache_key_add(k, cleanup_pipeline);
    for (size_t i = 0; i < sizeof llvm_args / sizeof llvm_args[0]; i++)
        k = cache_key_add(k, llvm_args[i]);
    if (unsafe_math_flag())
        k = cache_key_add(k, unsafe_math_flag());
    char *triple = LLVMGetDefaultTargetTriple();
    char *cpu = LLVMGetHostCPUName();
    char *features = LLVMGetHostCPUFeatures();
    k = cache_key_add(k, triple);
    k = cache_key_add(k, cpu);
    k = cache_key_add(k, features);
    LLVMDisposeMessage(triple);
    LLVMDisposeMessage(cpu);
    LLVMDisposeMessage(features);
    /* the compiler: its path and, without running it, the identity of its
     * file (an upgrade changes its size or time) */
    char v[4400];
    struct stat st;
    const char *clang = jit_clang_path();
    if (stat(clang, &st) == 0)
        snprintf(v, sizeof v, "llvm %s; clang %s %lld %lld", LLVM_VERSION_STRING, clang, (long long)st.st_size,
                 (long long)st.st_mtime);
    else
        snprintf(v, sizeof v, "llvm %s; clang %s missing", LLVM_VERSION_STRING, clang);
    k = cache_key_add(k, v);
    k = cache_key_add(k, "DPPOBJ01");
    return k;
}

static JitModule *jit_link(char *object, size_t size, char *err, size_t err_size);
static bool object_plausible(const char *object, size_t size);

JitModule *jit_load(const char *source, const char *options, const char *cache_dir, JitStats *stats, char *err,
                    size_t err_size)
{
    pthread_once(&llvm_once, llvm_init);
    double t0 = runtime_now_ms();
    pthread_mutex_lock(&llvm_lock);
    CacheKey key = cache_key(source, options);
    pthread_mutex_unlock(&llvm_lock);
    size_t size = 0;
    char *object = cache_fetch(cache_dir, key, "o", &size, &stats->cache);
    bool cached = object != NULL;
    if (cached && !object_plausible(object, size)) {
        /* its digest holds, but it is not this machine's object code */
        free(object);
        object = NULL;
        cached = false;
        cache_forget(cache_dir, key, "o");
        stats->cache.hits--;
        stats->cache.rebuilt++;
    }
    for (int attempt = 0;; attempt++) {
        if (!object) {
            object = compile_object(source, &size, stats, err, err_size);
            if (!object)
                return NULL;
            cache_store(cache_dir, key, "o", object, size);
        }
        pthread_mutex_lock(&llvm_lock);
        JitModule *m = jit_link(object, size, err, err_size); /* frees object */
        pthread_mutex_unlock(&llvm_lock);
        object = NULL;
        if (m) {
            stats->load_ms += runtime_now_ms() - t0;
            return m;
        }
        if (!cached || attempt > 0)
            return NULL;
        /* a cached entry that does not load: removed, compiled again */
        cache_forget(cache_dir, key, "o");
        stats->cache.rebuilt++;
        cached = false;
    }
}

/* Whether bytes look like an ELF relocatable object for this machine, its
 * section table inside them: what LLVM's loader may be given without
 * crashing on a table that points outside the buffer. */
static bool object_plausible(const char *object, size_t size)
{
    const unsigned char *p = (const unsigned char *)object;
    if (size < 64 || memcmp(p, "\x7f" "ELF", 4) != 0 || p[4] != 2 /* 64-bit */ || p[5] != 1 /* little-endian */)
        return false;
    uint16_t type, machine, shentsize, shnum;
    uint64_t shoff;
    memcpy(&type, p + 16, 2);
    memcpy(&machine, p + 18, 2);
    memcpy(&shoff, p + 40, 8);
    memcpy(&shentsize, p + 58, 2);
    memcpy(&shnum, p + 60, 2);
#if defined(__x86_64__)
    const uint16_t host = 62;
#elif defined(__aarch64__)
    const uint16_t host = 183;
#else
    const uint16_t host = machine;
#endif
    return type == 1 /* ET_REL */ && machine == host && shentsize == 64 && shoff <= size &&
           (uint64_t)shnum * 64 <= size - shoff;
}

/* Links object code into a new LLJIT instance; called with llvm_lock held. */
static JitModule *jit_link(char *object, size_t size, char *err, size_t err_size)
{
    LLVMOrcLLJITRef jit;
    LLVMErrorRef e = LLVMOrcCreateLLJIT(&jit, NULL);
    if (e) {
        free(object);
        llvm_error(e, "cannot start LLVM's JIT", err, err_size);
        return NULL;
    }
    LLVMOrcDefinitionGeneratorRef gen;
    e = LLVMOrcCreateDynamicLibrarySearchGeneratorForProcess(&gen, LLVMOrcLLJITGetGlobalPrefix(jit), NULL, NULL);
    if (e) {
        free(object);
        LLVMOrcDisposeLLJIT(jit);
        llvm_error(e, "cannot give the JIT this process's symbols", err, err_size);
        return NULL;
    }
    LLVMOrcJITDylibAddGenerator(LLVMOrcLLJITGetMainJITDylib(jit), gen);
    LLVMMemoryBufferRef mb = LLVMCreateMemoryBufferWithMemoryRangeCopy(object, size, "dpp-kernels");
    free(object);
    e = LLVMOrcLLJITAddObjectFile(jit, LLVMOrcLLJITGetMainJITDylib(jit), mb);
    if (e) {
        LLVMOrcDisposeLLJIT(jit);
        llvm_error(e, "the JIT cannot load the kernels' object code", err, err_size);
        return NULL;
    }
    JitModule *m = calloc(1, sizeof *m);
    if (!m) {
        LLVMOrcDisposeLLJIT(jit);
        set_error(err, err_size, "out of memory loading the kernels");
        return NULL;
    }
    m->jit = jit;
    return m;
}

void *jit_lookup(JitModule *m, const char *name, char *err, size_t err_size)
{
    LLVMOrcJITTargetAddress addr = 0;
    pthread_mutex_lock(&llvm_lock);
    LLVMErrorRef e = LLVMOrcLLJITLookup(m->jit, &addr, name);
    pthread_mutex_unlock(&llvm_lock);
    if (e) {
        llvm_error(e, "a kernel is missing from the JIT", err, err_size);
        return NULL;
    }
    return (void *)(uintptr_t)addr;
}

void jit_free(JitModule *m)
{
    if (!m)
        return;
    pthread_mutex_lock(&llvm_lock);
    LLVMErrorRef e = LLVMOrcDisposeLLJIT(m->jit);
    if (e)
        LLVMConsumeError(e);
    pthread_mutex_unlock(&llvm_lock);
    free(m);
}
