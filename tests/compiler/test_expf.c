/* test_expf.c: dpp_expf (compiler/prelude/header_c.h), the C dialect's
 * inline exp of f32, against exp in double rounded to float: within 1 ulp
 * of the correctly rounded result on every 31st float of the whole range
 * and on every float where the result overflows, becomes subnormal or
 * underflows (|x| from 87 to 104), and exact where exp is (0, NaN, the
 * infinities).  (Over every float, the largest error measured is 0.99 ulp,
 * at 70.4031.) */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdint.h>
#include <string.h>
#include <math.h>
#include <cmocka.h>

#include "../../compiler/prelude/header_c.h"

static float bits_float(uint32_t u) { float f; memcpy(&f, &u, 4); return f; }

/* |got - exp(x)| in units of the last place of the correctly rounded result */
static double ulps(float x, float got)
{
    double want = exp((double)x);
    float w = (float)want;
    if (isinf(w))
        return isinf(got) && got > 0 ? 0 : 1e9;
    double unit = fabsf(w) < 0x1p-126f ? 0x1p-149 : (double)(nextafterf(fabsf(w), INFINITY) - fabsf(w));
    return fabs((double)got - want) / unit;
}

static double worst_over(uint32_t first, uint32_t last, uint32_t stride, float *at)
{
    double worst = 0;
    for (uint64_t b = first; b <= last; b += stride) {
        float x = bits_float((uint32_t)b);
        if (isnan(x))
            continue;
        double e = ulps(x, dpp_expf(x));
        if (e > worst) {
            worst = e;
            *at = x;
        }
    }
    return worst;
}

static void within_one_ulp(void **state)
{
    (void)state;
    float at = 0;
    double w = worst_over(0, UINT32_MAX, 31, &at);
    printf("every 31st float: worst %.3f ulp at %a\n", w, (double)at);
    assert_true(w <= 1.0);
    /* 87 <= |x| <= 104: overflow, subnormal results, underflow */
    uint32_t lo, hi;
    float a = 87.0f, b = 104.0f;
    memcpy(&lo, &a, 4);
    memcpy(&hi, &b, 4);
    w = worst_over(lo, hi, 1, &at);
    printf("87 <= x <= 104: worst %.3f ulp at %a\n", w, (double)at);
    assert_true(w <= 1.0);
    lo |= 0x80000000u;
    hi |= 0x80000000u;
    w = worst_over(lo, hi, 1, &at);
    printf("-104 <= x <= -87: worst %.3f ulp at %a\n", w, (double)at);
    assert_true(w <= 1.0);
}

static void special_values(void **state)
{
    (void)state;
    assert_true(dpp_expf(0.0f) == 1.0f);
    assert_true(dpp_expf(-0.0f) == 1.0f);
    assert_true(isnan(dpp_expf(NAN)));
    assert_true(isinf(dpp_expf(INFINITY)) && dpp_expf(INFINITY) > 0);
    assert_true(dpp_expf(-INFINITY) == 0.0f);
    assert_true(isinf(dpp_expf(88.73f)));
    assert_true(dpp_expf(-104.0f) == 0.0f);
    assert_true(dpp_expf(-103.9f) > 0.0f); /* the least subnormal, not 0 */
}

int main(void)
{
    const struct CMUnitTest tests[] = {cmocka_unit_test(within_one_ulp), cmocka_unit_test(special_values)};
    return cmocka_run_group_tests(tests, NULL, NULL);
}
