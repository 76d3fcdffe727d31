/* example.c: a program outside dpp's tree, built against an installed dpp
 * (find_package(dpp) or pkg-config): a saxpy pipeline compiled from text
 * and run on the CPU and on the interpreter, each result checked. */
#include <dpp.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

static const char program[] = "entry saxpy(a: f32, x: [n]f32, y: [n]f32) -> [n]f32 =\n"
                              "    map(|xi, yi| a * xi + yi, x, y)\n";

static int run(dpp_target target)
{
    char err[1024];
    dpp_context *ctx;
    dpp_options options;
    dpp_options_default(&options);
    if (dpp_context_create(target, &options, &ctx, err, sizeof err) != DPP_OK) {
        fprintf(stderr, "example: %s\n", err);
        return target == DPP_TARGET_CPU ? 77 : 1; /* 77: the CPU target is not in this build */
    }
    dpp_program *prog;
    if (dpp_compile(ctx, "saxpy.dpp", program, strlen(program), &prog) != DPP_OK) {
        fprintf(stderr, "example: %s\n", dpp_last_error(ctx));
        dpp_context_destroy(ctx);
        return 1;
    }
    float x[5] = {1, 2, 3, 4, 5}, y[5] = {10, 20, 30, 40, 50};
    dpp_npy xa = {.dtype = DPP_F32, .ndim = 1, .shape = {5}, .count = 5, .data = x};
    dpp_npy ya = {.dtype = DPP_F32, .ndim = 1, .shape = {5}, .count = 5, .data = y};
    dpp_value args[3] = {dpp_float(DPP_F32, 2.0), dpp_array(&xa), dpp_array(&ya)}, r;
    int status = 0;
    if (dpp_run(prog, "saxpy", args, 3, &r) != DPP_OK) {
        fprintf(stderr, "example: %s\n", dpp_last_error(ctx));
        status = 1;
    } else {
        for (int i = 0; i < 5; i++)
            if (((float *)r.array.data)[i] != 2 * x[i] + y[i])
                status = 1;
        printf("%s: %g %g %g %g %g\n", dpp_target_name(target), ((float *)r.array.data)[0],
               ((float *)r.array.data)[1], ((float *)r.array.data)[2], ((float *)r.array.data)[3],
               ((float *)r.array.data)[4]);
        dpp_value_free(&r);
    }
    dpp_program_free(prog);
    dpp_context_destroy(ctx);
    return status;
}

int main(void)
{
    printf("dpp %s (header %s)\n", dpp_version(), DPP_VERSION_STRING);
    if (strcmp(dpp_version(), DPP_VERSION_STRING) != 0)
        return 1;
    int interp = run(DPP_TARGET_INTERP), cpu = run(DPP_TARGET_CPU);
    return interp ? interp : cpu;
}
