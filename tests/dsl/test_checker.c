/* test_checker.c: inferred types, extents through calls, operators and
 * error counts. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>

#include "helpers.h"

static void test_literals_take_the_context_type(void **state)
{
    (void)state;
    Compiled *c = compile("entry f(x: f64) -> f64 = 2 * x + 0.5");
    assert_true(c->ok);
    Expr *sum = c->program->decls[0]->body;
    assert_int_equal(sum->type->kind, T_F64);
    assert_int_equal(sum->as.binary.left->as.binary.left->type->kind, T_F64); /* the 2 */
    assert_int_equal(sum->as.binary.right->type->kind, T_F64);               /* the 0.5 */
    compiled_free(c);
}

static void test_extents_flow_through_calls(void **state)
{
    (void)state;
    Compiled *c = compile("fn twice(a: [n]f32) -> [n][2]f32 = map(|v| [v, v], a)\n"
                          "entry g(x: [m]f32) -> [m][2]f32 = twice(x)");
    assert_true(c->ok);
    const Type *t = c->program->decls[1]->body->type;
    assert_int_equal(t->kind, T_ARRAY);
    assert_int_equal(t->rank, 2);
    assert_int_equal(t->dims[0].kind, SIZE_VAR);
    assert_string_equal(t->dims[0].var->name, "m");
    assert_int_equal(t->dims[1].kind, SIZE_CONST);
    assert_int_equal(t->dims[1].value, 2);
    compiled_free(c);
}

static void test_segmented_reduce_type(void **state)
{
    (void)state;
    Compiled *c = compile("op add(a: f32, b: f32) -> f32 neutral 0.0 = a + b\n"
                          "entry rows(m: [h][w]f32) -> [h]f32 = map(|r| reduce(add, r), m)");
    assert_true(c->ok);
    compiled_free(c);
}

static void test_operator_with_tuples_and_absorbing(void **state)
{
    (void)state;
    Compiled *c = compile("op over(a: (f32, f32), b: (f32, f32)) -> (f32, f32) neutral (0.0, 1.0)\n"
                          "    absorbing (_, 0.0) within 1e-4 = (a.0 + a.1 * b.0, a.1 * b.1)");
    assert_true(c->ok);
    const Decl *op = c->program->decls[0];
    assert_non_null(op->absorbing);
    assert_int_equal(op->absorbing->as.list.items[0]->kind, E_WILDCARD);
    compiled_free(c);
}

/* samples and lookups in f64; and a program checked with every f32 promoted */
static void test_float64_samples_and_promotion(void **state)
{
    (void)state;
    Compiled *c = compile("entry s(v: [a][b][c]u8, t: [n]f64x4, p: f64x3) -> f64x4 = lookup(t, sample(v, p))");
    assert_true(c->ok);
    assert_int_equal(c->program->decls[0]->body->as.call.args[1]->type->kind, T_F64);
    compiled_free(c);
    /* the coordinate has the table's precision */
    c = compile("entry s(t: [n]f64, x: f32) -> f64 = lookup(t, x)");
    assert_false(c->ok);
    compiled_free(c);
    const char *text = "type V = f32\n"
                       "entry s(v: [a][b][c]V, t: [n]f32x4, p: f32x3) -> f32x4 = lookup(t, sample(v, p) * 0.1 + f32(1))";
    c = compile_text(text, strlen(text), false);
    c->program->promote_f32 = true;
    assert_true(check_program(c->arena, c->program, &c->diag));
    const Decl *e = c->program->decls[1];
    assert_int_equal(e->param_types[0]->elem->kind, T_F64);
    assert_int_equal(e->param_types[1]->elem->base, T_F64);
    assert_int_equal(e->param_types[2]->base, T_F64);
    assert_int_equal(e->result_type->base, T_F64);
    const Expr *sum = e->body->as.call.args[1];
    assert_int_equal(sum->as.binary.left->as.binary.right->type->kind, T_F64); /* the 0.1 */
    assert_int_equal(sum->as.binary.right->type->kind, T_F64);                /* f32(1) */
    compiled_free(c);
}

static void test_error_count_is_exact(void **state)
{
    (void)state;
    Compiled *c = compile("fn a(x: f32) -> f32 = x + nope\n"
                          "fn b(x: f32) -> f32 = x + 1i32\n"
                          "fn c(x: [n]f32) -> f32 = x[0][1]\n"
                          "entry d(x: f32) -> f32 = a(x) + b(x) * 2.0");
    assert_int_equal(c->diag.error_count, 3);
    compiled_free(c);
}

static void test_recursion_found_through_map(void **state)
{
    (void)state;
    Compiled *c = compile("fn f(x: [n]f32) -> [n]f32 = map(g, x)\nfn g(v: f32) -> f32 = f([v])[0]");
    assert_int_equal(c->diag.error_count, 1);
    assert_non_null(strstr(c->messages, "error[D012]"));
    compiled_free(c);
}

static void test_internal_errors_name_the_compiler(void **state)
{
    (void)state;
    Compiled *c = compile("entry e() -> i32 = 1");
    DIAG_ICE(&c->diag, "unexpected node %d", 7);
    fflush(c->stream);
    assert_non_null(strstr(c->messages, "dppc: internal compiler error at "));
    assert_non_null(strstr(c->messages, "test_checker.c:"));
    assert_non_null(strstr(c->messages, "unexpected node 7"));
    assert_null(strstr(c->messages, "error[D"));
    compiled_free(c);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_literals_take_the_context_type),
        cmocka_unit_test(test_extents_flow_through_calls),
        cmocka_unit_test(test_segmented_reduce_type),
        cmocka_unit_test(test_operator_with_tuples_and_absorbing),
        cmocka_unit_test(test_float64_samples_and_promotion),
        cmocka_unit_test(test_error_count_is_exact),
        cmocka_unit_test(test_recursion_found_through_map),
        cmocka_unit_test(test_internal_errors_name_the_compiler),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
