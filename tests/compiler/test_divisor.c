/* test_divisor.c: dpp_divc_i32 and dpp_modc_i32 (compiler/prelude/common.h),
 * the C dialect's division by a divisor made once per kernel, against
 * dpp_div_i32 and dpp_mod_i32, the language's rules (x / 0 = 0, x % 0 = 0,
 * INT32_MIN / -1 wraps): every divisor of up to 17 bits and the 32-bit
 * edges (0, -1, 1, the powers of two and their neighbours, INT32_MIN,
 * INT32_MAX) against every dividend of up to 12 bits, the dividends'
 * edges and a stride through the whole range; then 20 million random
 * pairs.  Negative control: a magic number one too small is caught. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdint.h>
#include <string.h>
#include <math.h>
#include <cmocka.h>

#include "../../compiler/prelude/header_c.h"
#include "../../compiler/prelude/common.h"

static int nas;
static int32_t as[20000];

static void dividends(void)
{
    nas = 0;
    for (int32_t a = -4096; a <= 4096; a++)
        as[nas++] = a;
    for (int s = 12; s < 31; s++)
        for (int32_t d = -2; d <= 2; d++) {
            as[nas++] = (int32_t)((1u << s) + (uint32_t)d);
            as[nas++] = (int32_t)(0u - (1u << s) + (uint32_t)d);
        }
    const int32_t edge[] = {INT32_MIN, INT32_MIN + 1, INT32_MIN + 2, INT32_MAX, INT32_MAX - 1, INT32_MAX - 2};
    for (size_t i = 0; i < sizeof edge / sizeof edge[0]; i++)
        as[nas++] = edge[i];
    for (int64_t a = INT32_MIN; a <= INT32_MAX && nas < (int)(sizeof as / sizeof as[0]); a += 715827)
        as[nas++] = (int32_t)a;
}

/* the number of (a, b) pairs where d (made from b) disagrees */
static long check(int32_t b_, dpp_divisor_i32 d)
{
    /* b through memory: the test's own arithmetic on b (nb = 0 - b) must
     * not let the C compiler rewrite dpp_div_i32(a, -b) as -(a / b), which
     * assumes no overflow and is wrong for INT32_MIN */
    volatile int32_t opaque = b_;
    const int32_t b = opaque;
    long bad = 0;
    for (int i = 0; i < nas; i++) {
        const int32_t a = as[i];
        if (dpp_divc_i32(a, d) != dpp_div_i32(a, b) || dpp_modc_i32(a, d) != dpp_mod_i32(a, b)) {
            if (bad++ < 3)
                fprintf(stderr, "%d / %d: %d (want %d), %% %d (want %d)\n", a, b, dpp_divc_i32(a, d),
                        dpp_div_i32(a, b), dpp_modc_i32(a, d), dpp_mod_i32(a, b));
        }
    }
    return bad;
}

static void edges(void **state)
{
    (void)state;
    dividends();
    long bad = 0;
    for (int32_t b = -(1 << 17); b <= (1 << 17); b++)
        bad += check(b, dpp_divisor_make_i32(b));
    for (int s = 17; s < 32; s++)
        for (int32_t d = -3; d <= 3; d++) {
            volatile int32_t b = (int32_t)((1u << s) + (uint32_t)d), nb = (int32_t)(0u - (uint32_t)b);
            bad += check(b, dpp_divisor_make_i32(b)) + check(nb, dpp_divisor_make_i32(nb));
        }
    bad += check(INT32_MIN, dpp_divisor_make_i32(INT32_MIN)) + check(INT32_MAX, dpp_divisor_make_i32(INT32_MAX));
    assert_int_equal(bad, 0);
}

static uint64_t state_ = 88172645463325252ull;
static uint32_t next(void)
{
    state_ ^= state_ << 13;
    state_ ^= state_ >> 7;
    state_ ^= state_ << 17;
    return (uint32_t)state_;
}

static void random_pairs(void **state)
{
    (void)state;
    long bad = 0;
    for (int i = 0; i < 20000000; i++) {
        const uint32_t r = next();
        /* divisors of every magnitude, not mostly 32-bit ones */
        const int32_t b = (int32_t)(r >> (next() & 31)), a = (int32_t)next();
        const dpp_divisor_i32 d = dpp_divisor_make_i32(b);
        bad += dpp_divc_i32(a, d) != dpp_div_i32(a, b) || dpp_modc_i32(a, d) != dpp_mod_i32(a, b);
    }
    assert_int_equal(bad, 0);
}

/* the check finds a wrong magic number: one too small fails for some a */
static void negative_control(void **state)
{
    (void)state;
    dividends();
    dpp_divisor_i32 d = dpp_divisor_make_i32(7);
    d.m -= 1;
    assert_true(check(7, d) > 0);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(edges),
        cmocka_unit_test(random_pairs),
        cmocka_unit_test(negative_control),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
