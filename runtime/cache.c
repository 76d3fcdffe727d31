/* cache.c: the on-disk cache of compiled kernels, shared by the CPU (object
 * code) and CUDA (cubin or PTX) targets.
 *
 * A cache runs what it holds, so it must hold only what this user put
 * there.  The folder is the user's own: $DPP_CACHE_DIR, else
 * $XDG_CACHE_HOME/dpp, else ~/.cache/dpp (the home folder from the
 * password database when $HOME is unset; never a shared fixed path), made
 * 0700, and used only when it is a folder owned by this user that no one
 * else can write.  An entry is read only when it is a regular file (opened
 * without following a symbolic link or waiting on a FIFO) owned by this
 * user and writable by no one else.  Its name is the SHA-256 of everything
 * that decides its bytes (the kernel source, options, target and toolchain
 * versions); its header repeats that key and holds the SHA-256 of its
 * bytes, checked on every read.  Entries are written 0600 to a temporary
 * made by mkstemp in the folder, flushed to disk and renamed into place, so
 * a reader never sees half of one and a planted link is never written
 * through.  An entry that is damaged, or that its target then fails to
 * load (cache_forget), is removed and rebuilt.
 */
#include "runtime.h"

#include <errno.h>
#include <fcntl.h>
#include <pwd.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

/* ---- keys ---- */

CacheKey cache_key_start(void)
{
    CacheKey k;
    sha256_init(&k.sha);
    return k;
}

CacheKey cache_key_add(CacheKey k, const char *s)
{
    sha256_add(&k.sha, s, strlen(s) + 1); /* the NUL separates fields */
    return k;
}

static void key_digest(CacheKey k, unsigned char out[32]) { sha256_finish(&k.sha, out); }

/* ---- the folder ---- */

#define CACHE_MAGIC "DPPOBJ02" /* the entry format; every kind of entry shares it */

typedef struct {
    char magic[8];
    unsigned char key[32];
    uint64_t size;
    unsigned char digest[32]; /* SHA-256 of the bytes that follow */
} CacheHeader;

/* Makes the folder and the missing ones above it, 0700. */
static void make_dirs(const char *path)
{
    char tmp[4096];
    snprintf(tmp, sizeof tmp, "%s", path);
    for (char *p = tmp + 1; *p; p++)
        if (*p == '/') {
            *p = 0;
            mkdir(tmp, 0700);
            *p = '/';
        }
    mkdir(tmp, 0700);
}

void cache_default_dir(char *out, size_t size)
{
    const char *env = getenv("DPP_CACHE_DIR");
    const char *xdg = getenv("XDG_CACHE_HOME");
    const char *home = getenv("HOME");
    if (!home || !*home) {
        const struct passwd *pw = getpwuid(geteuid());
        home = pw && pw->pw_dir && *pw->pw_dir ? pw->pw_dir : NULL;
    }
    if (env && *env)
        snprintf(out, size, "%s", env);
    else if (xdg && xdg[0] == '/')
        snprintf(out, size, "%s/dpp", xdg);
    else if (home)
        snprintf(out, size, "%s/.cache/dpp", home);
    else
        snprintf(out, size, "%s", ""); /* no home: no cache, never a shared folder */
}

bool cache_dir_usable(const char *dir, char *why, size_t why_size)
{
    make_dirs(dir);
    struct stat st;
    if (stat(dir, &st) != 0) {
        snprintf(why, why_size, "%s: cannot make the cache folder: %s", dir, strerror(errno));
        return false;
    }
    if (!S_ISDIR(st.st_mode)) {
        snprintf(why, why_size, "%s: not a folder", dir);
        return false;
    }
    if (st.st_uid != geteuid()) {
        snprintf(why, why_size, "%s: owned by user %u, not this user (%u); the kernel cache must be your own",
                 dir, (unsigned)st.st_uid, (unsigned)geteuid());
        return false;
    }
    if (st.st_mode & 022) {
        snprintf(why, why_size, "%s: writable by %s; the kernel cache must be writable by you alone (chmod 700)",
                 dir, st.st_mode & 002 ? "everyone" : "its group");
        return false;
    }
    return true;
}

/* ---- entries ---- */

static void entry_path(char *out, size_t size, const char *dir, const unsigned char key[32], const char *ext)
{
    int n = snprintf(out, size, "%s/", dir);
    for (int i = 0; i < 32 && n > 0 && (size_t)n + 2 < size; i++)
        n += snprintf(out + n, size - (size_t)n, "%02x", key[i]);
    snprintf(out + n, size - (size_t)n, ".%s", ext);
}

typedef enum { ENTRY_NONE, ENTRY_OK, ENTRY_DAMAGED, ENTRY_REFUSED } EntryState;

static EntryState cache_read(const char *path, const unsigned char key[32], char **out, size_t *size)
{
    int fd = open(path, O_RDONLY | O_NOFOLLOW | O_NONBLOCK | O_CLOEXEC);
    if (fd < 0)
        return errno == ENOENT ? ENTRY_NONE : ENTRY_REFUSED; /* ELOOP: a symbolic link */
    struct stat st;
    if (fstat(fd, &st) != 0 || !S_ISREG(st.st_mode) || st.st_uid != geteuid() || (st.st_mode & 022)) {
        close(fd);
        return ENTRY_REFUSED;
    }
    FILE *f = fdopen(fd, "rb");
    if (!f) {
        close(fd);
        return ENTRY_DAMAGED;
    }
    CacheHeader h;
    char *data = NULL;
    EntryState state = ENTRY_DAMAGED;
    if (fread(&h, sizeof h, 1, f) == 1 && !memcmp(h.magic, CACHE_MAGIC, 8) && !memcmp(h.key, key, 32) &&
        h.size > 0 && h.size <= ((uint64_t)1 << 32) && h.size == (uint64_t)st.st_size - sizeof h &&
        (data = malloc(h.size)) && fread(data, 1, h.size, f) == h.size && fgetc(f) == EOF) {
        unsigned char digest[32];
        sha256(data, h.size, digest);
        if (!memcmp(digest, h.digest, 32))
            state = ENTRY_OK;
    }
    fclose(f);
    if (state != ENTRY_OK) {
        free(data);
        return state;
    }
    *out = data;
    *size = h.size;
    return ENTRY_OK;
}

char *cache_fetch(const char *dir, CacheKey key, const char *ext, size_t *size, CacheCounts *counts)
{
    if (dir && *dir) {
        unsigned char k[32];
        key_digest(key, k);
        char path[4200];
        entry_path(path, sizeof path, dir, k, ext);
        char *data = NULL;
        EntryState state = cache_read(path, k, &data, size);
        if (state == ENTRY_OK) {
            counts->hits++;
            return data;
        }
        if (state == ENTRY_DAMAGED) {
            counts->rebuilt++;
            unlink(path);
        }
        if (state == ENTRY_REFUSED)
            counts->refused++; /* not ours, open to others, or not a file: compiled afresh, replaced below */
    }
    counts->misses++;
    return NULL;
}

void cache_store(const char *dir, CacheKey key, const char *ext, const char *data, size_t size)
{
    if (!dir || !*dir)
        return; /* an unwritable cache is not an error: the next run compiles again */
    unsigned char k[32];
    key_digest(key, k);
    char path[4200], tmp[4300];
    entry_path(path, sizeof path, dir, k, ext);
    snprintf(tmp, sizeof tmp, "%s/.entry.XXXXXX", dir);
    int fd = mkostemp(tmp, O_CLOEXEC); /* 0600, a new name: nothing planted is written through */
    if (fd < 0)
        return;
    FILE *f = fdopen(fd, "wb");
    if (!f) {
        close(fd);
        unlink(tmp);
        return;
    }
    CacheHeader h;
    memcpy(h.magic, CACHE_MAGIC, 8);
    memcpy(h.key, k, 32);
    h.size = size;
    sha256(data, size, h.digest);
    bool ok = fwrite(&h, sizeof h, 1, f) == 1 && fwrite(data, 1, size, f) == size;
    ok &= fflush(f) == 0 && fsync(fileno(f)) == 0;
    ok &= fclose(f) == 0;
    if (!ok || rename(tmp, path) != 0)
        unlink(tmp);
}

void cache_forget(const char *dir, CacheKey key, const char *ext)
{
    if (!dir || !*dir)
        return;
    unsigned char k[32];
    key_digest(key, k);
    char path[4200];
    entry_path(path, sizeof path, dir, k, ext);
    unlink(path);
}
