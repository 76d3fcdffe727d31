/* test_interp.c: the interpreter's semantics, float64 mode as the accuracy
 * oracle, f16 rounding, budgets and located run-time errors. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>
#include <math.h>

#include "helpers.h"

/* Runs the entry `main` of text with the given scalar arguments. */
static bool run_main(const char *text, InterpOptions options, const Value *args, Value *result, char *error,
                     size_t error_size)
{
    Compiled *c = compile(text);
    assert_true(c->ok);
    Interp *interp = interp_new(c->program, c->source, options);
    bool ok = interp_run(interp, program_find(c->program, "main"), args, result);
    if (!ok && error)
        snprintf(error, error_size, "%s", interp_error(interp));
    interp_free(interp);
    compiled_free(c);
    return ok;
}

static const char *const tenth_program =
    "op add(a: f32, b: f32) -> f32 neutral 0.0 = a + b\n"
    "entry main(n: i32) -> f32 = reduce(add, replicate(n, 0.1))\n";

/* 10^7 additions of 0.1: float32 accumulation is several percent off; the
 * float64 mode, which keeps every f32 operation in double, is not. */
static void test_float64_mode_is_the_oracle(void **state)
{
    (void)state;
    Value n = {VAL_SCALAR, {.i = 10000000}}, r32, r64;
    assert_true(run_main(tenth_program, (InterpOptions){0}, &n, &r32, NULL, 0));
    assert_true(run_main(tenth_program, (InterpOptions){.float64 = true}, &n, &r64, NULL, 0));
    double exact = 1e6;
    assert_true(fabs(r32.as.f - exact) / exact > 0.03);
    assert_true(fabs(r64.as.f - exact) / exact < 1e-9);
}

static void test_f16_rounding(void **state)
{
    (void)state;
    assert_int_equal(f16_from_double(1.0), 0x3c00);
    assert_int_equal(f16_from_double(-2.0), 0xc000);
    assert_int_equal(f16_from_double(65504.0), 0x7bff);
    assert_int_equal(f16_from_double(65520.0), 0x7c00);          /* rounds to infinity */
    assert_int_equal(f16_from_double(0x1p-24), 0x0001);          /* smallest subnormal */
    assert_int_equal(f16_from_double(0x1p-25), 0x0000);          /* tie, to even: zero */
    assert_int_equal(f16_from_double(1.0 + 0x1p-11), 0x3c00);    /* tie, to even */
    assert_int_equal(f16_from_double(1.0 + 3 * 0x1p-11), 0x3c02); /* tie, to even */
    assert_int_equal(f16_from_double(0.1), 0x2e66);
    assert_true(isnan(f16_to_double(f16_from_double(NAN))));
    for (unsigned h = 0; h < 0x7c00; h++) /* every finite half round-trips */
        assert_int_equal(f16_from_double(f16_to_double((uint16_t)h)), h);
}

static void test_integer_semantics(void **state)
{
    (void)state;
    Value r;
    assert_true(run_main("entry main() -> i32 = (-2147483647 - 1) / -1 + 7 % 0 + (-8 >> 1)", (InterpOptions){0},
                         NULL, &r, NULL, 0));
    /* INT_MIN / -1 wraps to INT_MIN; x % 0 is 0; -8 >> 1 is -4; and
     * INT_MIN + (-4) wraps to 2147483644. */
    assert_int_equal(r.as.i, 2147483644);
}

static void test_debug_gather_error_is_located(void **state)
{
    (void)state;
    Value i = {VAL_SCALAR, {.i = 9}}, r;
    char error[256];
    assert_false(run_main("entry main(i: i32) -> f32 =\n  [1.0, 2.0][i]", (InterpOptions){.debug = true}, &i, &r,
                          error, sizeof error));
    assert_string_equal(error, "t.dpp:2:14: runtime error: index 9 is out of range for extent 2");
}

static void test_step_budget_stops_long_runs(void **state)
{
    (void)state;
    Value r;
    char error[256];
    assert_false(run_main("entry main() -> i32 = loop (s = 0) for i < 2000000000 do s + 1",
                          (InterpOptions){.step_budget = 10000}, NULL, &r, error, sizeof error));
    assert_non_null(strstr(error, "step budget of 10000 evaluations exhausted"));
}

static void test_memory_budget_is_an_error(void **state)
{
    (void)state;
    Value r;
    char error[256];
    assert_false(run_main("op add(a: i32, b: i32) -> i32 neutral 0 = a + b\n"
                          "entry main() -> i32 = reduce(add, iota(2000000000))",
                          (InterpOptions){.memory_budget = 1 << 20}, NULL, &r, error, sizeof error));
    assert_non_null(strstr(error, "out of memory allocating an array of 2000000000 elements"));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_float64_mode_is_the_oracle),
        cmocka_unit_test(test_f16_rounding),
        cmocka_unit_test(test_integer_semantics),
        cmocka_unit_test(test_debug_gather_error_is_located),
        cmocka_unit_test(test_step_budget_stops_long_runs),
        cmocka_unit_test(test_memory_budget_is_an_error),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
