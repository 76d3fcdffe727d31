/* jit_none.c: the CPU target in a build without LLVM.  Every call reports
 * that the target is missing; nothing falls back to the interpreter. */
#include "runtime.h"

#include <stdio.h>
#include <stdlib.h>

const char *jit_clang_path(void) { return "clang"; }


JitModule *jit_load(const char *source, const char *options, const char *cache_dir, JitStats *stats, char *err,
                    size_t err_size)
{
    (void)source, (void)options, (void)cache_dir, (void)stats;
    snprintf(err, err_size, "the CPU target is not part of this build (it was built without LLVM 14)");
    return NULL;
}

void *jit_lookup(JitModule *module, const char *name, char *err, size_t err_size)
{
    (void)module, (void)name;
    snprintf(err, err_size, "the CPU target is not part of this build");
    return NULL;
}

void jit_free(JitModule *module) { (void)module; }
