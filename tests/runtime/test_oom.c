/* test_oom.c: the library when the compiler's memory runs out.
 *
 * Built with DPP_TEST_HOOKS, which lets a test make the arena's N-th chunk
 * allocation fail.  For every N up to the number a compilation takes,
 * compiling and running a program on the interpreter either succeeds or
 * returns DPP_ERROR_MEMORY with a message, never aborts; afterwards the
 * library compiles and runs as before.  What a failed compilation had
 * allocated is left behind (LeakSanitizer is off for this test). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "dpp.h"

void dsl_test_fail_chunk_after(long n); /* dsl/arena.c, with DPP_TEST_HOOKS */

static const char program[] =
    "op add(a: f32, b: f32) -> f32 neutral 0.0 = a + b\n"
    "entry stats(x: [n]f32) -> (f32, [n]f32) = (reduce(add, x), scan(add, x))\n"
    "entry ramp(n: i32) -> [n]f32 = map(|i| f32(i) * 0.5, iota(n))\n";

/* compiles the sr renderer's example and runs ramp; the status of the
 * first step that fails */
static dpp_status attempt(dpp_context *c, double *sum)
{
    dpp_program *p = NULL;
    dpp_status st = dpp_compile_file(c, DPP_SOURCE_DIR "/dsl/examples/render_sr.dpp", &p);
    if (st != DPP_OK)
        return st;
    dpp_program_free(p);
    st = dpp_compile(c, "oom.dpp", program, strlen(program), &p);
    if (st != DPP_OK)
        return st;
    dpp_value arg = dpp_int(DPP_I32, 5), r;
    st = dpp_run(p, "ramp", &arg, 1, &r);
    if (st == DPP_OK) {
        *sum = 0;
        for (int i = 0; i < 5; i++)
            *sum += ((float *)r.array.data)[i];
        dpp_value_free(&r);
    }
    dpp_program_free(p);
    return st;
}

static void test_every_chunk(void **state)
{
    (void)state;
    char err[512];
    dpp_context *c = NULL;
    /* the CPU target where this build has it: its compilation goes on to
     * the IR, fusion and the C printer */
    if (dpp_context_create(DPP_TARGET_CPU, NULL, &c, err, sizeof err) != DPP_OK)
        assert_int_equal(dpp_context_create(DPP_TARGET_INTERP, NULL, &c, err, sizeof err), DPP_OK);
    int failed = 0, succeeded = 0;
    for (long n = 0; n < 400 && succeeded < 3; n++) {
        dsl_test_fail_chunk_after(n);
        double sum = 0;
        dpp_status st = attempt(c, &sum);
        dsl_test_fail_chunk_after(-1);
        if (st == DPP_OK) {
            assert_true(sum == 5.0);
            succeeded++;
        } else {
            assert_int_equal(st, DPP_ERROR_MEMORY);
            assert_non_null(strstr(dpp_last_error(c), "out of memory"));
            failed++;
        }
    }
    print_message("%d attempts ran out of memory, then %d succeeded\n", failed, succeeded);
    assert_true(failed > 0);   /* some allocation did fail ... */
    assert_true(succeeded > 0); /* ... and once there was enough, it worked */
    double sum = 0;
    assert_int_equal(attempt(c, &sum), DPP_OK);
    assert_true(sum == 5.0);
    dpp_context_destroy(c);
}

int main(void)
{
    const struct CMUnitTest tests[] = {cmocka_unit_test(test_every_chunk)};
    return cmocka_run_group_tests(tests, NULL, NULL);
}
