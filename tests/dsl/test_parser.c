/* test_parser.c: AST shapes, precedence, limits, recovery and the exact
 * format of a diagnostic. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>

#include "helpers.h"

static void test_entry_shape(void **state)
{
    (void)state;
    const char *text = "entry saxpy(a: f32, x: [n]f32) -> [n]f32 = map(|v| a * v, x)";
    Compiled *c = compile_text(text, strlen(text), false);
    assert_true(c->ok);
    assert_int_equal(c->program->count, 1);
    Decl *d = c->program->decls[0];
    assert_int_equal(d->kind, DECL_ENTRY);
    assert_string_equal(d->name, "saxpy");
    assert_int_equal(d->param_count, 2);
    assert_int_equal(d->params[1].type->kind, TE_ARRAY);
    assert_string_equal(d->params[1].type->dim_names[0], "n");
    assert_int_equal(d->body->kind, E_CALL);
    assert_int_equal(d->body->as.call.count, 2);
    assert_int_equal(d->body->as.call.args[0]->kind, E_LAMBDA);
    compiled_free(c);
}

static void test_precedence(void **state)
{
    (void)state;
    Compiled *c = compile("const K: i32 = 1 + 2 * 3 << 1");
    assert_true(c->ok);
    Expr *e = c->program->decls[0]->body; /* (1 + (2 * 3)) << 1 */
    assert_int_equal(e->kind, E_BINARY);
    assert_int_equal(e->as.binary.op, TOK_SHL);
    Expr *sum = e->as.binary.left;
    assert_int_equal(sum->as.binary.op, TOK_PLUS);
    assert_int_equal(sum->as.binary.right->as.binary.op, TOK_STAR);
    compiled_free(c);
}

static void test_nesting_limit(void **state)
{
    (void)state;
    size_t n = 100000;
    char *text = malloc(n * 2 + 64);
    size_t len = (size_t)sprintf(text, "const K: i32 = ");
    for (size_t i = 0; i < n; i++)
        text[len++] = '(';
    text[len++] = '1';
    for (size_t i = 0; i < n; i++)
        text[len++] = ')';
    Compiled *c = compile_text(text, len, true);
    assert_int_equal(c->diag.error_count, 1);
    assert_non_null(strstr(c->messages, "error[D010]: nesting too deep"));
    compiled_free(c);
    free(text);
}

static void test_long_chain_limit(void **state)
{
    (void)state;
    size_t n = 5000;
    char *text = malloc(n * 4 + 64);
    size_t len = (size_t)sprintf(text, "const K: i32 = 1");
    for (size_t i = 0; i < n; i++)
        len += (size_t)sprintf(text + len, " + 1");
    Compiled *c = compile_text(text, len, true);
    assert_int_equal(c->diag.error_count, 1);
    assert_non_null(strstr(c->messages, "error[D010]: expression nested too deep"));
    compiled_free(c);
    free(text);
}

static void test_recovery_reports_each_declaration(void **state)
{
    (void)state;
    Compiled *c = compile("fn a() -> i32 = (\nfn b() -> i32 = 1 +\nentry c() -> i32 = 3");
    assert_int_equal(c->diag.error_count, 2);
    assert_int_equal(c->program->count, 1); /* c survives */
    assert_string_equal(c->program->decls[0]->name, "c");
    compiled_free(c);
}

static void test_diagnostic_format(void **state)
{
    (void)state;
    Compiled *c = compile("entry a() -> f32 = 1 +");
    assert_string_equal(c->messages, "t.dpp:1:23: error[D001]: expected an expression, found end of file\n"
                                     "    1 | entry a() -> f32 = 1 +\n"
                                     "      |                       ^\n");
    compiled_free(c);
}

static void test_caret_range(void **state)
{
    (void)state;
    Compiled *c = compile("entry a(x: f32) -> f32 = x + missing");
    assert_string_equal(c->messages, "t.dpp:1:30: error[D002]: unknown name 'missing'\n"
                                     "    1 | entry a(x: f32) -> f32 = x + missing\n"
                                     "      |                              ^~~~~~~\n");
    compiled_free(c);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_entry_shape),
        cmocka_unit_test(test_precedence),
        cmocka_unit_test(test_nesting_limit),
        cmocka_unit_test(test_long_chain_limit),
        cmocka_unit_test(test_recovery_reports_each_declaration),
        cmocka_unit_test(test_diagnostic_format),
        cmocka_unit_test(test_caret_range),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
