/* cache.c: the on-disk cache of compiled kernels, shared by the CPU (object
 * code) and CUDA (cubin or PTX) targets.  An entry is a header (magic, the
 * 128-bit key, size, checksum) and the bytes; entries are written to a
 * temporary file and renamed, so a reader never sees half of one, and a
 * damaged entry is reported so that the caller rebuilds it. */
#include "runtime.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

/* ---- hashing (FNV-1a, two seeds, for a 128-bit key) ---- */

uint64_t fnv_hash(uint64_t h, const void *data, size_t n)
{
    const unsigned char *p = data;
    for (size_t i = 0; i < n; i++) {
        h ^= p[i];
        h *= 0x100000001b3ULL;
    }
    return h;
}

CacheKey cache_key_start(void) { return (CacheKey){0xcbf29ce484222325ULL, 0x84222325cbf29ce4ULL}; }

CacheKey cache_key_add(CacheKey k, const char *s)
{
    size_t n = strlen(s) + 1; /* the NUL separates fields */
    k.a = fnv_hash(k.a, s, n);
    k.b = fnv_hash(k.b, s, n);
    return k;
}

/* ---- the cache ---- */

#define CACHE_MAGIC "DPPOBJ01" /* the entry format; every kind of entry shares it */

typedef struct {
    char magic[8];
    uint64_t key_a, key_b;
    uint64_t size;
    uint64_t checksum;
} CacheHeader;

static int mkdirs(const char *path)
{
    char tmp[4096];
    snprintf(tmp, sizeof tmp, "%s", path);
    for (char *p = tmp + 1; *p; p++)
        if (*p == '/') {
            *p = 0;
            if (mkdir(tmp, 0755) && errno != EEXIST)
                return -1;
            *p = '/';
        }
    if (mkdir(tmp, 0755) && errno != EEXIST)
        return -1;
    return 0;
}

void cache_default_dir(char *out, size_t size)
{
    const char *env = getenv("DPP_CACHE_DIR");
    const char *xdg = getenv("XDG_CACHE_HOME");
    const char *home = getenv("HOME");
    if (env && *env)
        snprintf(out, size, "%s", env);
    else if (xdg && *xdg)
        snprintf(out, size, "%s/dpp", xdg);
    else if (home && *home)
        snprintf(out, size, "%s/.cache/dpp", home);
    else
        snprintf(out, size, "/tmp/dpp-cache");
}

static char *cache_read(const char *path, CacheKey key, size_t *size, bool *damaged)
{
    *damaged = false;
    FILE *f = fopen(path, "rb");
    if (!f)
        return NULL;
    CacheHeader h;
    char *data = NULL;
    if (fread(&h, sizeof h, 1, f) != 1 || memcmp(h.magic, CACHE_MAGIC, 8) || h.key_a != key.a || h.key_b != key.b ||
        h.size == 0 || h.size > ((uint64_t)1 << 32)) {
        *damaged = true;
        fclose(f);
        return NULL;
    }
    data = malloc(h.size);
    if (!data || fread(data, 1, h.size, f) != h.size || fnv_hash(0xcbf29ce484222325ULL, data, h.size) != h.checksum ||
        fgetc(f) != EOF) {
        *damaged = true;
        free(data);
        fclose(f);
        return NULL;
    }
    fclose(f);
    *size = h.size;
    return data;
}

static void cache_write(const char *dir, const char *path, CacheKey key, const char *data, size_t size)
{
    if (mkdirs(dir))
        return; /* an unwritable cache is not an error: the next run compiles again */
    char tmp[4300];
    snprintf(tmp, sizeof tmp, "%s.%ld.tmp", path, (long)getpid());
    FILE *f = fopen(tmp, "wb");
    if (!f)
        return;
    CacheHeader h;
    memcpy(h.magic, CACHE_MAGIC, 8);
    h.key_a = key.a;
    h.key_b = key.b;
    h.size = size;
    h.checksum = fnv_hash(0xcbf29ce484222325ULL, data, size);
    bool ok = fwrite(&h, sizeof h, 1, f) == 1 && fwrite(data, 1, size, f) == size;
    ok &= fflush(f) == 0 && fsync(fileno(f)) == 0;
    ok &= fclose(f) == 0;
    if (!ok || rename(tmp, path) != 0)
        unlink(tmp);
}

static void entry_path(char *out, size_t size, const char *dir, CacheKey key, const char *ext)
{
    snprintf(out, size, "%s/%016llx%016llx.%s", dir, (unsigned long long)key.a, (unsigned long long)key.b, ext);
}

char *cache_fetch(const char *dir, CacheKey key, const char *ext, size_t *size, CacheCounts *counts)
{
    char *data = NULL;
    if (dir && *dir) {
        char path[4200];
        entry_path(path, sizeof path, dir, key, ext);
        bool damaged;
        data = cache_read(path, key, size, &damaged);
        if (data) {
            counts->hits++;
            return data;
        }
        if (damaged)
            counts->rebuilt++;
    }
    counts->misses++;
    return NULL;
}

void cache_store(const char *dir, CacheKey key, const char *ext, const char *data, size_t size)
{
    if (!dir || !*dir)
        return;
    char path[4200];
    entry_path(path, sizeof path, dir, key, ext);
    cache_write(dir, path, key, data, size);
}
