/* half.c: IEEE 754 binary16 conversions for f16 storage.
 *
 * Conversion to half rounds to nearest, ties to even, keeps signed zeros,
 * infinities and NaN, and produces subnormals, so that a volume stored as
 * f16 reads back exactly what a GPU's __float2half_rn would store.
 */
#include "dsl.h"

#include <math.h>
#include <string.h>

uint16_t f16_from_double(double x)
{
    /* Round to float first is wrong (double rounding); work from double. */
    uint64_t bits;
    memcpy(&bits, &x, sizeof bits);
    uint16_t sign = (uint16_t)((bits >> 48) & 0x8000);
    double a = fabs(x);
    if (isnan(x))
        return sign | 0x7e00;
    if (a >= 65520.0) /* rounds to infinity */
        return sign | 0x7c00;
    if (a <= 0x1p-25) /* at most half the smallest subnormal: ties go to even, zero */
        return sign;
    int e;
    double m = frexp(a, &e); /* a = m * 2^e, m in [0.5, 1) */
    int exponent = e - 1;    /* a = (2m) * 2^exponent */
    double scaled;
    uint32_t h;
    if (exponent < -14) {
        /* Subnormal: units of 2^-24. */
        scaled = a * 0x1p24;
        double r = nearbyint(scaled); /* default rounding: ties to even */
        h = (uint32_t)r;
        return (uint16_t)(sign | h); /* h == 1024 becomes the smallest normal */
    }
    scaled = (2 * m - 1) * 1024.0; /* 10-bit mantissa */
    double r = nearbyint(scaled);
    uint32_t mant = (uint32_t)r;
    uint32_t biased = (uint32_t)(exponent + 15);
    if (mant == 1024) {
        mant = 0;
        biased++;
    }
    if (biased >= 31)
        return sign | 0x7c00;
    h = (biased << 10) | mant;
    return (uint16_t)(sign | h);
}

double f16_to_double(uint16_t h)
{
    int sign = h >> 15;
    int exponent = (h >> 10) & 0x1f;
    int mant = h & 0x3ff;
    double v;
    if (exponent == 0)
        v = ldexp(mant, -24);
    else if (exponent == 31)
        v = mant ? NAN : INFINITY;
    else
        v = ldexp(mant + 1024, exponent - 25);
    return sign ? -v : v;
}
