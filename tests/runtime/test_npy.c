/* test_npy.c: .npy round trips for every dtype, and each malformed file
 * gets an error naming the file and the problem. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "dpp.h"

static char path[256];

static void write_raw(const char *header, const void *data, size_t bytes, int major)
{
    FILE *f = fopen(path, "wb");
    size_t len = strlen(header);
    fwrite("\x93NUMPY", 1, 6, f);
    fputc(major, f);
    fputc(0, f);
    if (major == 1) {
        fputc((int)(len & 0xff), f);
        fputc((int)(len >> 8), f);
    } else {
        unsigned char l[4] = {(unsigned char)len, (unsigned char)(len >> 8), 0, 0};
        fwrite(l, 1, 4, f);
    }
    fwrite(header, 1, len, f);
    if (bytes)
        fwrite(data, 1, bytes, f);
    fclose(f);
}

static void expect_error(const char *fragment)
{
    dpp_npy a;
    char err[512];
    assert_int_equal(dpp_npy_read(path, &a, err, sizeof err), -1);
    assert_non_null(strstr(err, path));
    if (!strstr(err, fragment))
        fail_msg("message '%s' lacks '%s'", err, fragment);
}

static void test_round_trip_every_dtype(void **state)
{
    (void)state;
    for (int d = 0; d < DPP_DTYPE_COUNT; d++) {
        unsigned char bytes[48];
        for (int i = 0; i < 48; i++)
            bytes[i] = (unsigned char)(i * 7 + d);
        if (d == DPP_BOOL)
            for (int i = 0; i < 48; i++)
                bytes[i] &= 1;
        size_t size = dpp_dtype_size((dpp_dtype)d);
        dpp_npy a = {.dtype = (dpp_dtype)d, .ndim = 2, .shape = {2, (int64_t)(24 / size)}, .data = bytes};
        a.count = 2 * a.shape[1];
        char err[512];
        assert_int_equal(dpp_npy_write(path, &a, err, sizeof err), 0);
        dpp_npy b;
        assert_int_equal(dpp_npy_read(path, &b, err, sizeof err), 0);
        assert_int_equal(b.dtype, d);
        assert_int_equal(b.ndim, 2);
        assert_int_equal(b.shape[1], a.shape[1]);
        assert_memory_equal(b.data, bytes, (size_t)a.count * size);
        dpp_npy_free(&b);
    }
}

static void test_version_2(void **state)
{
    (void)state;
    float v[2] = {1.5f, -2.0f};
    write_raw("{'descr': '<f4', 'fortran_order': False, 'shape': (2,), }\n", v, sizeof v, 2);
    dpp_npy a;
    char err[512];
    assert_int_equal(dpp_npy_read(path, &a, err, sizeof err), 0);
    assert_int_equal(a.count, 2);
    assert_true(((float *)a.data)[1] == -2.0f);
    dpp_npy_free(&a);
}

static void test_malformed_files(void **state)
{
    (void)state;
    float v[4] = {0};
    static const struct { const char *header; int major; const char *fragment; } cases[] = {
        {"{'descr': '>f4', 'fortran_order': False, 'shape': (4,), }\n", 1, "big-endian"},
        {"{'descr': '<f4', 'fortran_order': True, 'shape': (2, 2), }\n", 1, "Fortran-order"},
        {"{'descr': '<f4', 'fortran_order': False, 'shape': (8,), }\n", 1, "truncated"},
        {"{'descr': '<c8', 'fortran_order': False, 'shape': (2,), }\n", 1, "dtype '<c8' is not supported"},
        {"{'descr': [('a', '<f4')], 'fortran_order': False, 'shape': (4,), }\n", 1, "structured"},
        {"{'descr': '<f4', 'fortran_order': False, 'shape': (4,), }\n", 9, "version 9.0"},
        {"{'descr': '<f4', 'fortran_order': False, }\n", 1, "no 'shape'"},
        /* NumPy reads a repeated key as its last value: refused, not guessed */
        {"{'descr': '<f4', 'fortran_order': False, 'shape': (4,), 'shape': (2,), }\n", 1,
         "key 'shape' appears twice"},
        {"{'descr': '<f4', 'fortran_order': False, 'shape': (4,), 'extra': 1, }\n", 1, "unexpected key 'extra'"},
        {"{'descr': '<f4', 'fortran_order': Falsey, 'shape': (4,), }\n", 1, "neither True nor False"},
        {"{'descr': '<f4', 'fortran_order': False, 'shape': (4), }\n", 1, "is a number, not a tuple"},
        {"{'descr': '<f4', 'fortran_order': False, 'shape': (4,), } x\n", 1, "text after the dict"},
        {"{'descr': '<f4', 'fortran_order': False 'shape': (4,), }\n", 1, "expected ',' or '}'"},
        {"{'descr': '<f4', 'fortran_order': False, 'shape': (1099511627776, 4), }\n", 1,
         "element count is too large"},
        {"{'descr': '<f4', 'fortran_order': False, 'shape': (1099511627776,), }\n", 1, "truncated"},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        write_raw(cases[i].header, v, sizeof v, cases[i].major);
        expect_error(cases[i].fragment);
    }
    FILE *f = fopen(path, "wb");
    fputs("not numpy at all", f);
    fclose(f);
    expect_error("bad magic");
    f = fopen(path, "wb");
    fwrite("\x93NUMPY\x01\x00\x40\x00{'descr'", 1, 17, f);
    fclose(f);
    expect_error("truncated .npy header");
    /* A 1-D array is the same in either order, so it is accepted. */
    write_raw("{'descr': '<f4', 'fortran_order': True, 'shape': (4,), }\n", v, sizeof v, 1);
    dpp_npy a;
    char err[512];
    assert_int_equal(dpp_npy_read(path, &a, err, sizeof err), 0);
    dpp_npy_free(&a);
}

int main(void)
{
    snprintf(path, sizeof path, "/tmp/dpp_test_npy_%d.npy", (int)getpid());
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_round_trip_every_dtype),
        cmocka_unit_test(test_version_2),
        cmocka_unit_test(test_malformed_files),
    };
    int rc = cmocka_run_group_tests(tests, NULL, NULL);
    remove(path);
    return rc;
}
