/* test_api.c: the runtime's public C API on the interpreter and the CPU
 * (and the CUDA target's failure without a GPU).
 *
 * Contexts and programs, values in and out, every kind of failure
 * reported with a status and a message, statistics, and two contexts
 * running in two threads at once (built again under ThreadSanitizer by
 * scripts/test). */
#include <math.h>
#include <pthread.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "dpp.h"

static const char program[] =
    "op add(a: f32, b: f32) -> f32 neutral 0.0 = a + b\n"
    "op addi(a: i32, b: i32) -> i32 neutral 0 = a + b\n"
    "entry saxpy(a: f32, x: [n]f32, y: [n]f32) -> [n]f32 = map(|xi, yi| a * xi + yi, x, y)\n"
    "entry stats(x: [n]f32) -> (f32, [n]f32) = (reduce(add, x), scan(add, x))\n"
    "entry count(x: [n]i32) -> i32 = reduce(addi, map(|v| v * v, x))\n"
    "entry pick(x: [n]f32, i: i32) -> f32 = x[i]\n"
    "entry pairs(n: i32) -> [n](f32, i32) = map(|i| (f32(i) * 0.5, i * 2), iota(n))\n"
    "entry two(x: [n]f32) -> ([n]f32, [n][2]i32) = (scan(add, x), map(|v| map(|k| k, iota(2)), x))\n";

static dpp_npy array_f32(int64_t n, float start)
{
    dpp_npy a = {.dtype = DPP_F32, .ndim = 1, .count = n};
    a.shape[0] = n;
    a.data = malloc((size_t)(n ? n : 1) * sizeof(float));
    for (int64_t i = 0; i < n; i++)
        ((float *)a.data)[i] = start + (float)i;
    return a;
}

static dpp_context *context(dpp_target target, int debug)
{
    dpp_options o;
    dpp_options_default(&o);
    o.debug = debug;
    o.threads = 2;
    dpp_context *c = NULL;
    char err[256];
    assert_int_equal(dpp_context_create(target, &o, &c, err, sizeof err), DPP_OK);
    assert_non_null(c);
    return c;
}

static dpp_program *compile(dpp_context *c)
{
    dpp_program *p = NULL;
    assert_int_equal(dpp_compile(c, "api.dpp", program, strlen(program), &p), DPP_OK);
    return p;
}

static void saxpy_on(dpp_target target)
{
    dpp_context *c = context(target, 0);
    dpp_program *p = compile(c);
    dpp_npy x = array_f32(1000, 0.0f), y = array_f32(1000, 1.0f);
    dpp_value args[3] = {dpp_float(DPP_F32, 2.0), dpp_array(&x), dpp_array(&y)};
    dpp_value r;
    assert_int_equal(dpp_run(p, "saxpy", args, 3, &r), DPP_OK);
    assert_int_equal(r.kind, DPP_VALUE_ARRAY);
    assert_int_equal(r.array.count, 1000);
    for (int i = 0; i < 1000; i++)
        assert_true(((float *)r.array.data)[i] == 2.0f * (float)i + (1.0f + (float)i));
    dpp_value_free(&r);
    dpp_stats s;
    dpp_get_stats(c, &s);
    assert_int_equal(s.runs, 1);
    if (target == DPP_TARGET_CPU) {
        assert_int_equal(s.kernels_launched, 1);
        /* x, y and the result */
        assert_int_equal(s.peak_bytes, 3 * 1000 * 4);
    }
    free(x.data);
    free(y.data);
    dpp_program_free(p);
    dpp_context_destroy(c);
}

static void test_saxpy_interp(void **state) { (void)state; saxpy_on(DPP_TARGET_INTERP); }
static void test_saxpy_cpu(void **state) { (void)state; saxpy_on(DPP_TARGET_CPU); }

/* An entry's parameters by name, for binding arguments by name. */
static void test_entry_params(void **state)
{
    (void)state;
    dpp_context *c = context(DPP_TARGET_INTERP, 0);
    dpp_program *p = compile(c);
    const char *names[2] = {NULL, NULL};
    assert_int_equal(dpp_entry_params(p, "saxpy", names, 2), 3); /* the count, past max */
    assert_string_equal(names[0], "a");
    assert_string_equal(names[1], "x");
    assert_int_equal(dpp_entry_params(p, "pick", names, 2), 2);
    assert_string_equal(names[1], "i");
    assert_int_equal(dpp_entry_params(p, "nope", names, 2), -1);
    assert_int_equal(dpp_entry_params(p, "add", names, 2), -1); /* an operator, not an entry */
    assert_int_equal(dpp_entry_params(NULL, "saxpy", names, 2), -1);
    dpp_program_free(p);
    dpp_context_destroy(c);
}

/* A type alias bound at compile time: one program text over u8 and f32
 * volumes, on both targets, and each wrong binding an error naming it. */
static void test_type_bindings(void **state)
{
    (void)state;
    static const char text[] = "type Voxel = f32\n"
                               "type Pair = { a: i32 }\n"
                               "entry scale(v: [n]Voxel, s: f32) -> [n]f32 = map(|x| f32(x) * s, v)\n";
    for (int t = 0; t < 2; t++) {
        dpp_context *c = context(t ? DPP_TARGET_CPU : DPP_TARGET_INTERP, 0);
        dpp_program *p = NULL;
        dpp_type_binding u8 = {"Voxel", "u8"};
        assert_int_equal(dpp_compile_typed(c, "typed.dpp", text, strlen(text), &u8, 1, &p), DPP_OK);
        uint8_t bytes[3] = {1, 2, 250};
        dpp_npy v = {.dtype = DPP_U8, .ndim = 1, .count = 3, .shape = {3}, .data = bytes};
        dpp_value args[2] = {dpp_array(&v), dpp_float(DPP_F32, 0.5)}, r;
        assert_int_equal(dpp_run(p, "scale", args, 2, &r), DPP_OK);
        assert_true(((float *)r.array.data)[2] == 125.0f);
        dpp_value_free(&r);
        dpp_npy f = array_f32(3, 0.0f); /* u8 was bound: f32 data is refused */
        args[0] = dpp_array(&f);
        assert_int_equal(dpp_run(p, "scale", args, 2, &r), DPP_ERROR_ARGUMENT);
        dpp_program_free(p);
        /* unbound, the alias is its declared f32 */
        assert_int_equal(dpp_compile_typed(c, "typed.dpp", text, strlen(text), NULL, 0, &p), DPP_OK);
        assert_int_equal(dpp_run(p, "scale", args, 2, &r), DPP_OK);
        dpp_value_free(&r);
        dpp_program_free(p);
        free(f.data);
        static const struct { dpp_type_binding b; const char *says; } wrong[] = {
            {{"Voxels", "u8"}, "declares no type alias or constant 'Voxels'"},
            {{"Voxel", "u9"}, "'u9' is not a scalar or vector type"},
            {{"Pair", "i32"}, "'Pair' is a record"},
            {{"scale", "i32"}, "declares no type alias or constant 'scale'"},
        };
        for (size_t i = 0; i < sizeof wrong / sizeof wrong[0]; i++) {
            assert_int_equal(dpp_compile_typed(c, "typed.dpp", text, strlen(text), &wrong[i].b, 1, &p),
                             DPP_ERROR_PROGRAM);
            assert_null(p);
            assert_non_null(strstr(dpp_last_error(c), wrong[i].says));
        }
        dpp_type_binding half = {"Voxel", NULL};
        assert_int_equal(dpp_compile_typed(c, "typed.dpp", text, strlen(text), &half, 1, &p), DPP_ERROR_ARGUMENT);
        assert_int_equal(dpp_compile_typed(c, "typed.dpp", text, strlen(text), NULL, 2, &p), DPP_ERROR_ARGUMENT);
        dpp_context_destroy(c);
    }
}

/* A constant bound at compile time (dpprender's SKIP=false): the bound
 * value is the constant's on both targets; a value of the wrong type, or
 * not a value, is an error at the constant. */
static void test_const_bindings(void **state)
{
    (void)state;
    static const char text[] = "const ON: bool = true\n"
                               "const K: i32 = 3\n"
                               "const F: f32 = 0.5\n"
                               "entry f(x: f32) -> f32 = if ON then x * F + f32(K) else -x\n";
    static const struct { dpp_type_binding b[3]; int nb; float want; } cases[] = {
        {{{"K", "3"}}, 0, 2.0f * 0.5f + 3.0f},
        {{{"ON", "false"}}, 1, -2.0f},
        {{{"K", "-7"}, {"F", "2.5e1"}}, 2, 2.0f * 25.0f - 7.0f},
        {{{"F", "-0.25"}, {"ON", "true"}, {"K", "0"}}, 3, -0.5f},
    };
    for (int t = 0; t < 2; t++) {
        dpp_context *c = context(t ? DPP_TARGET_CPU : DPP_TARGET_INTERP, 0);
        for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
            dpp_program *p = NULL;
            assert_int_equal(dpp_compile_typed(c, "consts.dpp", text, strlen(text), cases[i].b, cases[i].nb, &p),
                             DPP_OK);
            dpp_value arg = dpp_float(DPP_F32, 2.0f), r;
            assert_int_equal(dpp_run(p, "f", &arg, 1, &r), DPP_OK);
            assert_true(r.f[0] == (double)cases[i].want);
            dpp_program_free(p);
        }
        static const struct { dpp_type_binding b; const char *says; } wrong[] = {
            {{"K", "1.5"}, "the constant has type f32, expected i32"},
            {{"ON", "1"}, "expected bool"},
            {{"ON", "yes"}, "binding ON=yes: 'yes' is not a value a constant can take"},
            {{"F", "1e999"}, "'1e999' is not a value"},
            {{"K", "99999999999999999999"}, "is not a value"},
            {{"F", "-"}, "is not a value"},
            {{"G", "1"}, "declares no type alias or constant 'G'"},
        };
        for (size_t i = 0; i < sizeof wrong / sizeof wrong[0]; i++) {
            dpp_program *p = NULL;
            assert_int_equal(dpp_compile_typed(c, "consts.dpp", text, strlen(text), &wrong[i].b, 1, &p),
                             DPP_ERROR_PROGRAM);
            assert_null(p);
            if (!strstr(dpp_last_error(c), wrong[i].says))
                fail_msg("%s=%s: %s", wrong[i].b.alias, wrong[i].b.type, dpp_last_error(c));
        }
        dpp_context_destroy(c);
    }
}

/* The library's recursive passes run on its own stack: a 1,990-term sum
 * compiles and runs from a thread of 256 KB on both targets. */
typedef struct {
    dpp_target target;
    double sum;
    dpp_status compiled, ran;
} SmallStack;

static void *small_stack_job(void *arg)
{
    SmallStack *job = arg;
    enum { TERMS = 1990 }; /* the parser allows trees 2,000 high */
    static char text[32 + 4 * TERMS];
    size_t used = (size_t)sprintf(text, "entry g(x: f32) -> f32 = x");
    for (int i = 1; i < TERMS; i++)
        used += (size_t)sprintf(text + used, " + x");
    dpp_context *c = context(job->target, 0);
    dpp_program *p = NULL;
    job->compiled = dpp_compile(c, "deep.dpp", text, used, &p);
    if (job->compiled == DPP_OK) {
        dpp_value arg1 = dpp_float(DPP_F32, 0.5), r;
        job->ran = dpp_run(p, "g", &arg1, 1, &r);
        if (job->ran == DPP_OK)
            job->sum = r.f[0];
        dpp_program_free(p);
    }
    dpp_context_destroy(c);
    return NULL;
}

static void test_small_stack(void **state)
{
    (void)state;
    for (int t = 0; t < 2; t++) {
        SmallStack job = {t ? DPP_TARGET_CPU : DPP_TARGET_INTERP, 0, -1, -1};
        pthread_attr_t attr;
        pthread_t thread;
        assert_int_equal(pthread_attr_init(&attr), 0);
        assert_int_equal(pthread_attr_setstacksize(&attr, 256 << 10), 0);
        assert_int_equal(pthread_create(&thread, &attr, small_stack_job, &job), 0);
        pthread_join(thread, NULL);
        pthread_attr_destroy(&attr);
        assert_int_equal(job.compiled, DPP_OK);
        assert_int_equal(job.ran, DPP_OK);
        assert_true(job.sum == 995.0);
    }
}

/* Operators are tested when a program compiles: a failure is a warning by
 * default (kept with the program), an error or nothing as options say. */
static void test_op_checks(void **state)
{
    (void)state;
    static const char text[] = "op sub(a: f32, b: f32) -> f32 neutral 0.0 = a - b\n"
                               "op add(a: f32, b: f32) -> f32 neutral 0.0 = a + b\n"
                               "entry f(x: [n]f32) -> f32 = reduce(sub, x)\n";
    static const char good[] = "op add(a: f32, b: f32) -> f32 neutral 0.0 = a + b\n"
                               "entry f(x: [n]f32) -> f32 = reduce(add, x)\n";
    for (int mode = DPP_CHECK_OPS_WARN; mode <= DPP_CHECK_OPS_OFF; mode++) {
        dpp_options o;
        dpp_options_default(&o);
        o.check_ops = mode;
        dpp_context *c = NULL;
        char err[256];
        assert_int_equal(dpp_context_create(DPP_TARGET_INTERP, &o, &c, err, sizeof err), DPP_OK);
        dpp_program *p = NULL;
        dpp_status st = dpp_compile(c, "ops.dpp", text, strlen(text), &p);
        if (mode == DPP_CHECK_OPS_ERROR) {
            assert_int_equal(st, DPP_ERROR_PROGRAM);
            assert_null(p);
            assert_non_null(strstr(dpp_last_error(c), "ops.dpp:1:4: warning: operator 'sub' is not associative"));
        } else {
            assert_int_equal(st, DPP_OK);
            const char *w = dpp_program_warnings(p);
            if (mode == DPP_CHECK_OPS_WARN) {
                assert_non_null(strstr(w, "ops.dpp:1:4: warning: operator 'sub' is not associative"));
                assert_null(strstr(w, "'add'"));
            } else {
                assert_string_equal(w, "");
            }
            dpp_program_free(p);
        }
        assert_int_equal(dpp_compile(c, "good.dpp", good, strlen(good), &p), DPP_OK);
        assert_string_equal(dpp_program_warnings(p), "");
        dpp_program_free(p);
        dpp_context_destroy(c);
    }
    assert_string_equal(dpp_program_warnings(NULL), "");
    dpp_options o;
    dpp_options_default(&o);
    o.check_ops = 7;
    dpp_context *c = NULL;
    char err[256];
    assert_int_equal(dpp_context_create(DPP_TARGET_INTERP, &o, &c, err, sizeof err), DPP_ERROR_ARGUMENT);
    assert_non_null(strstr(err, "check_ops"));
    dpp_options_default(&o);
    o.threads = 100000;
    assert_int_equal(dpp_context_create(DPP_TARGET_CPU, &o, &c, err, sizeof err), DPP_ERROR_ARGUMENT);
    assert_non_null(strstr(err, "threads"));
    assert_int_equal(dpp_context_create(DPP_TARGET_CPU, NULL, NULL, err, sizeof err), DPP_ERROR_ARGUMENT);
}

/* Misuse of the API is an error with a message, never a crash or a read
 * past an array; a context destroyed before its programs lives on until
 * the last of them is freed (ASan checks the order). */
static void test_api_misuse(void **state)
{
    (void)state;
    for (int t = 0; t < 2; t++) {
        dpp_context *c = context(t ? DPP_TARGET_CPU : DPP_TARGET_INTERP, 0);
        dpp_program *p = compile(c);
        dpp_npy x = array_f32(8, 1.0f), y = array_f32(8, 2.0f);
        dpp_value args[3] = {dpp_float(DPP_F32, 1.0), dpp_array(&x), dpp_array(&y)}, r;
        args[2].array.count = 1000; /* disagrees with its shape */
        assert_int_equal(dpp_run(p, "saxpy", args, 3, &r), DPP_ERROR_ARGUMENT);
        assert_non_null(strstr(dpp_last_error(c), "argument 3: count is 1000, but its shape holds 8"));
        args[2].array.count = 8;
        args[2].array.data = NULL;
        assert_int_equal(dpp_run(p, "saxpy", args, 3, &r), DPP_ERROR_ARGUMENT);
        assert_non_null(strstr(dpp_last_error(c), "no data"));
        args[2].array.data = y.data;
        args[1].array.shape[0] = -8;
        assert_int_equal(dpp_run(p, "saxpy", args, 3, &r), DPP_ERROR_ARGUMENT);
        assert_non_null(strstr(dpp_last_error(c), "below zero"));
        args[1].array.shape[0] = 8;
        args[0].width = 0;
        assert_int_equal(dpp_run(p, "saxpy", args, 3, &r), DPP_ERROR_ARGUMENT);
        args[0].width = 1;
        if (t) {
            /* an output over an argument's memory, whole or in part, is
             * refused (the kernels take their buffers as restrict); one
             * beside it runs */
            dpp_npy over = x;
            dpp_value out = dpp_array(&over);
            assert_int_equal(dpp_run_into(p, "saxpy", args, 3, &out, 1, &r), DPP_ERROR_ARGUMENT);
            assert_non_null(strstr(dpp_last_error(c), "output 0 shares memory with argument 2 ('x')"));
            dpp_npy big = array_f32(16, 0.0f), tail = big, mid = big;
            tail.data = (float *)big.data + 8; /* elements 8..15 */
            tail.count = tail.shape[0] = 8;
            mid.data = (float *)big.data + 4; /* elements 4..11 */
            mid.count = mid.shape[0] = 8;
            dpp_value apart[3] = {args[0], dpp_array(&x), dpp_array(&y)};
            out = dpp_array(&tail);
            assert_int_equal(dpp_run_into(p, "saxpy", apart, 3, &out, 1, &r), DPP_OK);
            assert_true(((float *)big.data)[8 + 7] == 8.0f + 9.0f);
            apart[2] = dpp_array(&mid);
            assert_int_equal(dpp_run_into(p, "saxpy", apart, 3, &out, 1, &r), DPP_ERROR_ARGUMENT);
            assert_non_null(strstr(dpp_last_error(c), "output 0 shares memory with argument 3 ('y')"));
            free(big.data);
        }
        assert_int_equal(dpp_run(NULL, "saxpy", args, 3, &r), DPP_ERROR_ARGUMENT);
        assert_int_equal(dpp_run(p, NULL, args, 3, &r), DPP_ERROR_ARGUMENT);
        assert_int_equal(dpp_run(p, "saxpy", NULL, 3, &r), DPP_ERROR_ARGUMENT);
        assert_int_equal(dpp_run(p, "saxpy", args, 3, NULL), DPP_ERROR_ARGUMENT);
        dpp_program *none = p;
        assert_int_equal(dpp_compile(NULL, "x.dpp", "", 0, &none), DPP_ERROR_ARGUMENT);
        assert_null(none);
        assert_string_equal(dpp_last_error(NULL), "no context");
        dpp_get_stats(NULL, NULL);
        dpp_context_trim(NULL);
        dpp_program_free(NULL);
        dpp_context_destroy(c); /* before its program */
        assert_int_equal(dpp_run(p, "saxpy", args, 3, &r), DPP_OK); /* which still runs */
        assert_true(((float *)r.array.data)[7] == 8.0f + 9.0f);
        dpp_value_free(&r);
        dpp_program_free(p); /* and frees the context */
        free(x.data);
        free(y.data);
    }
}

static void test_tuple_results(void **state)
{
    (void)state;
    dpp_context *c = context(DPP_TARGET_CPU, 0);
    dpp_program *p = compile(c);
    dpp_npy x = array_f32(10, 1.0f);
    dpp_value arg = dpp_array(&x), r;
    assert_int_equal(dpp_run(p, "stats", &arg, 1, &r), DPP_OK);
    assert_int_equal(r.kind, DPP_VALUE_TUPLE);
    assert_int_equal(r.count, 2);
    assert_true(r.items[0].kind == DPP_VALUE_SCALAR && r.items[0].f[0] == 55.0);
    assert_true(((float *)r.items[1].array.data)[9] == 55.0f);
    dpp_value_free(&r);
    /* an array of tuples comes back as a tuple of arrays */
    dpp_value n = dpp_int(DPP_I32, 4);
    assert_int_equal(dpp_run(p, "pairs", &n, 1, &r), DPP_OK);
    assert_int_equal(r.kind, DPP_VALUE_TUPLE);
    assert_int_equal(r.items[0].array.dtype, DPP_F32);
    assert_int_equal(r.items[1].array.dtype, DPP_I32);
    assert_true(((float *)r.items[0].array.data)[3] == 1.5f);
    assert_int_equal(((int32_t *)r.items[1].array.data)[3], 6);
    dpp_value_free(&r);
    free(x.data);
    dpp_program_free(p);
    dpp_context_destroy(c);
}

/* dpp_result_arrays describes the arrays dpp_run_into and dpp_run_device
 * take, and runs nothing; the device memory calls say which target they need */
static void test_result_arrays(void **state)
{
    (void)state;
    dpp_context *c = context(DPP_TARGET_CPU, 0);
    dpp_program *p = compile(c);
    dpp_npy x = array_f32(10, 1.0f);
    dpp_value arg = dpp_array(&x), a[4];
    memset(a, 0x5a, sizeof a);
    assert_int_equal(dpp_result_arrays(p, "stats", &arg, 1, a, 4), 1); /* the scalar part left out */
    assert_int_equal(a[0].kind, DPP_VALUE_ARRAY);
    assert_int_equal(a[0].array.dtype, DPP_F32);
    assert_int_equal(a[0].array.ndim, 1);
    assert_int_equal(a[0].array.shape[0], 10);
    assert_int_equal(a[0].array.count, 10);
    assert_null(a[0].array.data);
    dpp_value n = dpp_int(DPP_I32, 7);
    memset(a, 0x5a, sizeof a);
    assert_int_equal(dpp_result_arrays(p, "two", &arg, 1, a, 1), 2); /* more than max: only max described */
    assert_int_equal(a[0].array.dtype, DPP_F32);
    assert_int_equal(a[1].kind, 0x5a5a5a5a);
    assert_int_equal(dpp_result_arrays(p, "two", &arg, 1, a, 4), 2);
    assert_int_equal(a[1].array.dtype, DPP_I32);
    assert_int_equal(a[1].array.ndim, 2);
    assert_int_equal(a[1].array.shape[0], 10);
    assert_int_equal(a[1].array.shape[1], 2);
    assert_int_equal(a[1].array.count, 20);
    /* an array of tuples has no dtype */
    assert_int_equal(dpp_result_arrays(p, "pairs", &n, 1, a, 4), -1);
    assert_non_null(strstr(dpp_last_error(c), "array of tuples"));
    assert_int_equal(dpp_result_arrays(p, "count", &arg, 1, NULL, 0), -1); /* x is f32, count takes i32 */
    assert_non_null(strstr(dpp_last_error(c), "argument 1"));
    assert_int_equal(dpp_result_arrays(p, "saxpy", &arg, 1, a, 4), -1);
    assert_int_equal(dpp_result_arrays(p, "nope", &arg, 1, a, 4), -1);
    assert_non_null(strstr(dpp_last_error(c), "no entry point 'nope'"));
    assert_int_equal(dpp_result_arrays(p, "stats", &arg, 1, NULL, 3), -1);
    uint64_t ptr = 1;
    assert_int_equal(dpp_device_alloc(c, 16, &ptr), DPP_ERROR_UNSUPPORTED);
    assert_int_equal(ptr, 0);
    assert_int_equal(dpp_device_free(c, 0), DPP_ERROR_UNSUPPORTED);
    assert_int_equal(dpp_context_gpu(c), -1);
    free(x.data);
    dpp_program_free(p);
    dpp_context_destroy(c);
    dpp_context *ci = context(DPP_TARGET_INTERP, 0);
    dpp_program *pi = compile(ci);
    assert_int_equal(dpp_result_arrays(pi, "pairs", &n, 1, a, 4), -1);
    assert_non_null(strstr(dpp_last_error(ci), "compiled targets"));
    dpp_program_free(pi);
    dpp_context_destroy(ci);
}

/* float64 on the CPU: the program compiled with every f32 made f64; f32
 * arguments are widened, results come back as f64, and a scan of 0.1s
 * stays within double rounding where the f32 one drifts */
static void test_float64_cpu(void **state)
{
    (void)state;
    dpp_options o;
    dpp_options_default(&o);
    o.threads = 2;
    o.float64 = 1;
    dpp_context *c = NULL;
    char err[256];
    assert_int_equal(dpp_context_create(DPP_TARGET_CPU, &o, &c, err, sizeof err), DPP_OK);
    dpp_program *p = compile(c);
    int64_t n = 1 << 20;
    dpp_npy x = array_f32(n, 0.0f);
    for (int64_t i = 0; i < n; i++)
        ((float *)x.data)[i] = 0.1f;
    dpp_value arg = dpp_array(&x), r;
    assert_int_equal(dpp_run(p, "stats", &arg, 1, &r), DPP_OK);
    assert_int_equal(r.items[0].dtype, DPP_F64);
    assert_int_equal(r.items[1].array.dtype, DPP_F64);
    double exact = (double)n * (double)0.1f;
    assert_true(fabs(r.items[0].f[0] - exact) <= 1e-12 * exact);
    assert_true(fabs(((double *)r.items[1].array.data)[n - 1] - exact) <= 1e-12 * exact);
    dpp_value_free(&r);
    /* a scalar f32 argument is widened too */
    dpp_value args[3] = {dpp_float(DPP_F32, 0.5), dpp_array(&x), dpp_array(&x)};
    assert_int_equal(dpp_run(p, "saxpy", args, 3, &r), DPP_OK);
    assert_int_equal(r.array.dtype, DPP_F64);
    assert_true(((double *)r.array.data)[7] == 1.5 * (double)0.1f);
    dpp_value_free(&r);
    dpp_program_free(p);
    dpp_context_destroy(c);
    /* the negative control: in float32 the scan of 0.1s is visibly off */
    c = context(DPP_TARGET_CPU, 0);
    p = compile(c);
    assert_int_equal(dpp_run(p, "stats", &arg, 1, &r), DPP_OK);
    assert_int_equal(r.items[1].array.dtype, DPP_F32);
    assert_true(fabs(((float *)r.items[1].array.data)[n - 1] - exact) > 1e-6 * exact);
    dpp_value_free(&r);
    free(x.data);
    dpp_program_free(p);
    dpp_context_destroy(c);
}

static void test_errors(void **state)
{
    (void)state;
    dpp_context *c = context(DPP_TARGET_CPU, 1);
    dpp_program *p = NULL;
    /* a program with an error: the diagnostic is the message */
    const char *bad = "entry f(x: [n]f32) -> f32 = x + 1\n";
    assert_int_equal(dpp_compile(c, "bad.dpp", bad, strlen(bad), &p), DPP_ERROR_PROGRAM);
    assert_null(p);
    assert_non_null(strstr(dpp_last_error(c), "bad.dpp:1:"));
    assert_int_equal(dpp_compile_file(c, "/nonexistent/x.dpp", &p), DPP_ERROR_ARGUMENT);
    assert_non_null(strstr(dpp_last_error(c), "/nonexistent/x.dpp"));
    p = compile(c);
    dpp_npy x = array_f32(3, 0.0f);
    dpp_value args[2] = {dpp_array(&x), dpp_int(DPP_I32, 7)}, r;
    assert_int_equal(dpp_run(p, "nope", args, 1, &r), DPP_ERROR_ARGUMENT);
    assert_non_null(strstr(dpp_last_error(c), "no entry point 'nope'"));
    assert_int_equal(dpp_run(p, "pick", args, 1, &r), DPP_ERROR_ARGUMENT);
    assert_non_null(strstr(dpp_last_error(c), "takes 2 arguments"));
    dpp_value wrong[2] = {dpp_int(DPP_I32, 1), dpp_int(DPP_I32, 1)};
    assert_int_equal(dpp_run(p, "pick", wrong, 2, &r), DPP_ERROR_ARGUMENT);
    assert_non_null(strstr(dpp_last_error(c), "must be an array"));
    /* debug mode: an index out of range is a located run-time error */
    assert_int_equal(dpp_run(p, "pick", args, 2, &r), DPP_ERROR_RUN);
    assert_non_null(strstr(dpp_last_error(c), "api.dpp:6:"));
    assert_non_null(strstr(dpp_last_error(c), "index 7 is out of range for extent 3"));
    args[1] = dpp_int(DPP_I32, 2);
    assert_int_equal(dpp_run(p, "pick", args, 2, &r), DPP_OK);
    assert_true(r.f[0] == 2.0);
    /* device arrays are for the CUDA target only */
    dpp_value out = dpp_array(&x);
    assert_int_equal(dpp_run_device(p, "pick", args, 2, &out, 1, &r), DPP_ERROR_UNSUPPORTED);
    assert_non_null(strstr(dpp_last_error(c), "CUDA target"));
    assert_int_equal(dpp_run_async(p, "pick", args, 2, &out, 1), DPP_ERROR_UNSUPPORTED);
    assert_non_null(strstr(dpp_last_error(c), "dpp_run_async is available on the CUDA target"));
    assert_int_equal(dpp_sync(c), DPP_OK); /* nothing queued */
    assert_string_equal(dpp_context_device(c), "the CPU");
    dpp_context_trim(c);
    free(x.data);
    dpp_program_free(p);
    dpp_context_destroy(c);
    /* without a GPU the CUDA target is a clear status, not a crash (with
     * one, the context works) */
    char err[1024];
    dpp_context *gpu = NULL;
    /* a tile's most items: 0 or a multiple of 4 from 4 to 32 */
    dpp_options tuned;
    dpp_options_default(&tuned);
    tuned.cuda_items = 6;
    assert_int_equal(dpp_context_create(DPP_TARGET_CUDA, &tuned, &gpu, err, sizeof err), DPP_ERROR_ARGUMENT);
    assert_null(gpu);
    assert_non_null(strstr(err, "dpp_options.cuda_items must be 0 or a multiple of 4 from 4 to 32, not 6"));
    /* a block's threads: 0 or a multiple of 32 from 64 to 512; the look-back's sleep 0 to 10000 ns */
    dpp_options_default(&tuned);
    tuned.cuda_threads = 97;
    assert_int_equal(dpp_context_create(DPP_TARGET_CUDA, &tuned, &gpu, err, sizeof err), DPP_ERROR_ARGUMENT);
    assert_non_null(strstr(err, "dpp_options.cuda_threads must be 0 or a multiple of 32 from 64 to 512, not 97"));
    tuned.cuda_threads = 1024;
    assert_int_equal(dpp_context_create(DPP_TARGET_CUDA, &tuned, &gpu, err, sizeof err), DPP_ERROR_ARGUMENT);
    tuned.cuda_threads = 128;
    tuned.cuda_backoff_ns = -1;
    assert_int_equal(dpp_context_create(DPP_TARGET_CUDA, &tuned, &gpu, err, sizeof err), DPP_ERROR_ARGUMENT);
    assert_non_null(strstr(err, "dpp_options.cuda_backoff_ns must be from 0 to 10000, not -1"));
    assert_null(gpu);
    dpp_status st = dpp_context_create(DPP_TARGET_CUDA, NULL, &gpu, err, sizeof err);
    if (st == DPP_OK) {
        assert_non_null(strstr(dpp_context_device(gpu), "sm_"));
        dpp_context_destroy(gpu);
    } else {
        assert_int_equal(st, DPP_ERROR_TARGET);
        assert_null(gpu);
        assert_non_null(strstr(err, "the CUDA target is unavailable: "));
    }
}

/* Two contexts, each with its own program, in two threads at once. */
typedef struct {
    dpp_target target;
    int64_t result;
    int ok;
} Worker;

static void *work(void *arg)
{
    Worker *w = arg;
    dpp_options o;
    dpp_options_default(&o);
    o.threads = 2;
    dpp_context *c = NULL;
    char err[256];
    if (dpp_context_create(w->target, &o, &c, err, sizeof err) != DPP_OK)
        return NULL;
    dpp_program *p = NULL;
    if (dpp_compile(c, "api.dpp", program, strlen(program), &p) == DPP_OK) {
        dpp_npy x = {.dtype = DPP_I32, .ndim = 1, .count = 20000};
        x.shape[0] = 20000;
        x.data = malloc(20000 * sizeof(int32_t));
        for (int i = 0; i < 20000; i++)
            ((int32_t *)x.data)[i] = i % 100;
        w->ok = 1;
        for (int rep = 0; rep < 20; rep++) {
            dpp_value in = dpp_array(&x), r;
            if (dpp_run(p, "count", &in, 1, &r) != DPP_OK) {
                w->ok = 0;
                break;
            }
            w->result = r.i[0];
            dpp_value_free(&r);
        }
        free(x.data);
    }
    dpp_program_free(p);
    dpp_context_destroy(c);
    return NULL;
}

static void test_two_threads(void **state)
{
    (void)state;
    Worker w[2] = {{DPP_TARGET_CPU, 0, 0}, {DPP_TARGET_CPU, 0, 0}};
    pthread_t t[2];
    for (int i = 0; i < 2; i++)
        assert_int_equal(pthread_create(&t[i], NULL, work, &w[i]), 0);
    for (int i = 0; i < 2; i++)
        pthread_join(t[i], NULL);
    int64_t want = 0;
    for (int i = 0; i < 20000; i++)
        want += (int64_t)(i % 100) * (i % 100);
    for (int i = 0; i < 2; i++) {
        assert_true(w[i].ok);
        assert_int_equal(w[i].result, want);
    }
}

int main(int argc, char **argv)
{
    /* with --threads-only, the test ThreadSanitizer runs */
    const struct CMUnitTest all[] = {
        cmocka_unit_test(test_saxpy_interp), cmocka_unit_test(test_saxpy_cpu),
        cmocka_unit_test(test_entry_params), cmocka_unit_test(test_type_bindings), cmocka_unit_test(test_const_bindings),
        cmocka_unit_test(test_small_stack), cmocka_unit_test(test_op_checks), cmocka_unit_test(test_api_misuse),
        cmocka_unit_test(test_tuple_results), cmocka_unit_test(test_result_arrays), cmocka_unit_test(test_float64_cpu),
        cmocka_unit_test(test_errors), cmocka_unit_test(test_two_threads),
    };
    const struct CMUnitTest threads[] = {cmocka_unit_test(test_two_threads)};
    if (argc > 1 && !strcmp(argv[1], "--threads-only"))
        return cmocka_run_group_tests(threads, NULL, NULL);
    return cmocka_run_group_tests(all, NULL, NULL);
}
