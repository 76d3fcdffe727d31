/* test_preludes.c: the preludes every generated kernel file begins with
 * (compiler/prelude/) compile on their own, as the files they are: the C
 * dialect's header and the common part through clang -fsyntax-only with
 * warnings as errors, the CUDA dialect's header, the common part and the
 * block primitives through NVRTC for sm_90.  A broken prelude is found here,
 * named, instead of inside every kernel that includes it.  Negative
 * controls: a prelude with a syntax error is refused by both. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include "dpp.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static char *read_prelude(const char *name)
{
    char path[1024];
    snprintf(path, sizeof path, "%s/compiler/prelude/%s", DPP_SOURCE_DIR, name);
    FILE *f = fopen(path, "rb");
    assert_non_null(f);
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    char *text = calloc((size_t)n + 1, 1);
    assert_int_equal(fread(text, 1, (size_t)n, f), (size_t)n);
    fclose(f);
    return text;
}

/* clang -fsyntax-only over text; returns its exit status */
static int clang_syntax(const char *text)
{
    char path[] = "/tmp/dpp_prelude_XXXXXX.c";
    int fd = mkstemps(path, 2);
    assert_true(fd >= 0);
    FILE *f = fdopen(fd, "w");
    fputs(text, f);
    fclose(f);
    char command[2048];
    snprintf(command, sizeof command, "'%s' -fsyntax-only -std=c11 -Wall -Wno-unused-function -Werror -x c '%s' 2>&1", DPP_CLANG, path);
    FILE *p = popen(command, "r");
    char line[512];
    while (fgets(line, sizeof line, p))
        fputs(line, stderr);
    int status = pclose(p);
    remove(path);
    return status;
}

static char *joined(const char *a, const char *b, const char *c, const char *d)
{
    size_t n = strlen(a) + strlen(b) + strlen(c) + strlen(d) + 1;
    char *s = malloc(n);
    snprintf(s, n, "%s%s%s%s", a, b, c, d);
    return s;
}

static void c_preludes_compile(void **state)
{
    (void)state;
    char *header = read_prelude("header_c.h"), *common = read_prelude("common.h");
    assert_int_equal(clang_syntax(header), 0);
    char *both = joined(header, common, "", "");
    assert_int_equal(clang_syntax(both), 0);
    char *packet = read_prelude("packet_c.h");
    char *all = joined(header, common, packet, "");
    assert_int_equal(clang_syntax(all), 0);
    char *broken = joined(header, common, "DPP_FN int broken(void { return 0; }\n", "");
    assert_int_not_equal(clang_syntax(broken), 0); /* the control: the compiler does reject */
    free(header);
    free(common);
    free(packet);
    free(both);
    free(all);
    free(broken);
}

/* What emit_kernels defines between the common part and the primitives. */
static const char cuda_args[] = "typedef struct { dpp_host s[1]; void *b[1]; } dpp_args;\n"
                                "#define DPP_THREADS 256\n#define DPP_BACKOFF_NS 0\n#define DPP_COUNT_SAMPLES 0\n";

static void cuda_preludes_compile(void **state)
{
    (void)state;
    char *header = read_prelude("header_cuda.cuh"), *common = read_prelude("common.h");
    char *prims = read_prelude("prims.cuh");
    char *all = joined(header, common, cuda_args, prims);
    char *ptx = NULL, log[16384] = "";
    size_t size = 0;
    dpp_status st = dpp_cuda_compile(all, "preludes", "sm_90", 0, &ptx, &size, log, sizeof log);
    if (st != DPP_OK)
        fprintf(stderr, "%s\n", log);
    assert_int_equal(st, DPP_OK);
    free(ptx);
    ptx = NULL;
    char *broken = joined(all, "__device__ int broken( { return 0; }\n", "", "");
    assert_int_not_equal(dpp_cuda_compile(broken, "broken", "sm_90", 0, &ptx, &size, log, sizeof log), DPP_OK);
    free(ptx);
    free(header);
    free(common);
    free(prims);
    free(all);
    free(broken);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(c_preludes_compile),
        cmocka_unit_test(cuda_preludes_compile),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
