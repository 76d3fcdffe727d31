/* test_lexer.c: token kinds and ranges, and lexical errors. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>

#include "helpers.h"

static void expect_kinds(const Compiled *c, const TokenKind *kinds, int count)
{
    assert_int_equal(c->tokens.count, count);
    for (int i = 0; i < count; i++)
        assert_int_equal(c->tokens.tokens[i].kind, kinds[i]);
}

static void test_declaration_tokens(void **state)
{
    (void)state;
    Compiled *c = compile_text("fn f(x: f32) -> f32 = x * 2.5f64 // done\n", 41, false);
    const TokenKind kinds[] = {TOK_FN, TOK_IDENT, TOK_LPAREN, TOK_IDENT, TOK_COLON, TOK_IDENT, TOK_RPAREN,
                               TOK_ARROW, TOK_IDENT, TOK_ASSIGN, TOK_IDENT, TOK_STAR, TOK_FLOAT, TOK_EOF};
    expect_kinds(c, kinds, 14);
    /* "2.5f64" occupies bytes 26..32 */
    assert_int_equal(c->tokens.tokens[12].range.begin, 26);
    assert_int_equal(c->tokens.tokens[12].range.end, 32);
    assert_int_equal(c->tokens.tokens[13].range.begin, 41);
    compiled_free(c);
}

static void test_operators_and_literals(void **state)
{
    (void)state;
    Compiled *c = compile_text("<= << < >= >> -> 0x1Fu8 7i64 1e-3 x.0.1 || |", 44, false);
    const TokenKind kinds[] = {TOK_LE, TOK_SHL, TOK_LT, TOK_GE, TOK_SHR, TOK_ARROW, TOK_INT, TOK_INT,
                               TOK_FLOAT, TOK_IDENT, TOK_DOT, TOK_FLOAT, TOK_OROR, TOK_PIPE, TOK_EOF};
    expect_kinds(c, kinds, 15);
    compiled_free(c);
}

static void test_nul_byte_is_an_error_and_lexing_goes_on(void **state)
{
    (void)state;
    const char text[] = {'a', ' ', 0, ' ', 'b'};
    Compiled *c = compile_text(text, sizeof text, false);
    const TokenKind kinds[] = {TOK_IDENT, TOK_ERROR, TOK_IDENT, TOK_EOF};
    expect_kinds(c, kinds, 4);
    assert_non_null(strstr(c->messages, "t.dpp:1:3: error[D011]: NUL byte in source text"));
    compiled_free(c);
}

static void test_unterminated_string_and_comment(void **state)
{
    (void)state;
    Compiled *c = compile_text("\"abc\n/* open", 12, false);
    assert_non_null(strstr(c->messages, "t.dpp:1:1: error[D011]: unterminated string literal"));
    assert_non_null(strstr(c->messages, "t.dpp:2:1: error[D011]: unterminated block comment"));
    assert_int_equal(c->diag.error_count, 2);
    compiled_free(c);
}

static void test_bad_bytes_coalesce(void **state)
{
    (void)state;
    Compiled *c = compile_text("x \x80\x81\x82\x83 y", 8, false);
    /* one lexical error for the run of four bytes (the parser adds its own) */
    const char *first = strstr(c->messages, "error[D011]");
    assert_non_null(first);
    assert_null(strstr(first + 1, "error[D011]"));
    assert_non_null(strstr(c->messages, "unexpected byte 0x80"));
    compiled_free(c);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_declaration_tokens),
        cmocka_unit_test(test_operators_and_literals),
        cmocka_unit_test(test_nul_byte_is_an_error_and_lexing_goes_on),
        cmocka_unit_test(test_unterminated_string_and_comment),
        cmocka_unit_test(test_bad_bytes_coalesce),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
