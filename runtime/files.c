/* files.c: opening the files dpp reads and writing the files it writes,
 * safely (dpp.h: dpp_open_regular, dpp_write_atomic).
 *
 * A file to read must be a regular file: a directory, a device such as
 * /dev/zero, a FIFO with no writer or a socket is refused, by name, before
 * anything is read from it (a FIFO is opened without waiting).  A file
 * written replaces the old one only once it is complete: it is written to a
 * temporary in the same folder, flushed to disk and renamed over the
 * target, so that a failed write (a full disk, a folder that cannot be
 * written) leaves what was there before byte for byte.
 */
#include "runtime.h"

#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

FILE *dpp_open_regular(const char *path, int64_t max_bytes, int64_t *size, char *err, size_t err_size)
{
    int fd = open(path, O_RDONLY | O_NONBLOCK | O_CLOEXEC);
    if (fd < 0) {
        snprintf(err, err_size, "%s: cannot open: %s", path, strerror(errno));
        return NULL;
    }
    struct stat st;
    if (fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
        snprintf(err, err_size, "%s: not a regular file (%s)", path,
                 S_ISDIR(st.st_mode) ? "a directory" : S_ISFIFO(st.st_mode) ? "a pipe"
                 : S_ISCHR(st.st_mode) || S_ISBLK(st.st_mode)               ? "a device"
                                                                            : "not a file");
        close(fd);
        return NULL;
    }
    if (max_bytes > 0 && (int64_t)st.st_size > max_bytes) {
        snprintf(err, err_size, "%s: %lld bytes, more than the %lld such a file may have", path,
                 (long long)st.st_size, (long long)max_bytes);
        close(fd);
        return NULL;
    }
    fcntl(fd, F_SETFL, fcntl(fd, F_GETFL) & ~O_NONBLOCK);
    FILE *f = fdopen(fd, "rb");
    if (!f) {
        snprintf(err, err_size, "%s: cannot open: %s", path, strerror(errno));
        close(fd);
        return NULL;
    }
    if (size)
        *size = (int64_t)st.st_size;
    return f;
}

/* A target that exists and is not a regular file (a device such as
 * /dev/null or /dev/stdout, a FIFO) is written in place: renaming over it
 * would replace the device node. */
static int write_in_place(const char *path, int (*write)(FILE *f, void *ctx), void *ctx, char *err, size_t err_size)
{
    FILE *f = fopen(path, "wb");
    if (!f) {
        snprintf(err, err_size, "%s: cannot write it: %s", path, strerror(errno));
        return -1;
    }
    int status = write(f, ctx);
    int saved = errno;
    if (fflush(f) != 0 && status == 0) {
        status = -1;
        saved = errno;
    }
    if (fclose(f) != 0 && status == 0) {
        status = -1;
        saved = errno;
    }
    if (status != 0)
        snprintf(err, err_size, "%s: cannot write it: %s", path, saved ? strerror(saved) : "writing failed");
    return status == 0 ? 0 : -1;
}

int dpp_write_atomic(const char *path, int (*write)(FILE *f, void *ctx), void *ctx, char *err, size_t err_size)
{
    struct stat target;
    if (stat(path, &target) == 0 && !S_ISREG(target.st_mode)) {
        if (S_ISDIR(target.st_mode)) {
            snprintf(err, err_size, "%s: is a directory", path);
            return -1;
        }
        return write_in_place(path, write, ctx, err, err_size);
    }
    /* the temporary: beside the target, so that rename replaces it in one step */
    size_t n = strlen(path);
    char *tmp = malloc(n + 16);
    if (!tmp) {
        snprintf(err, err_size, "%s: out of memory", path);
        return -1;
    }
    const char *slash = strrchr(path, '/');
    size_t dir = slash ? (size_t)(slash - path) + 1 : 0;
    snprintf(tmp, n + 16, "%.*s.%s.XXXXXX", (int)dir, path, path + dir);
    int fd = mkostemp(tmp, O_CLOEXEC);
    if (fd < 0) {
        snprintf(err, err_size, "%s: cannot write there: %s", path, strerror(errno));
        free(tmp);
        return -1;
    }
    /* the mode a new file would get (mkostemp makes 0600) */
    mode_t mask = umask(0);
    umask(mask);
    struct stat old;
    fchmod(fd, stat(path, &old) == 0 && S_ISREG(old.st_mode) ? old.st_mode & 07777 : 0666 & ~mask);
    FILE *f = fdopen(fd, "wb");
    int status = f ? write(f, ctx) : -1;
    int saved = errno;
    if (f && fflush(f) != 0 && status == 0) {
        status = -1;
        saved = errno;
    }
    if (f && status == 0 && fsync(fileno(f)) != 0 && errno != EINVAL) {
        status = -1;
        saved = errno;
    }
    if (f ? fclose(f) != 0 && status == 0 : (close(fd), 1)) {
        status = -1;
        saved = errno;
    }
    if (status == 0 && rename(tmp, path) != 0) {
        status = -1;
        saved = errno;
    }
    if (status != 0) {
        unlink(tmp);
        snprintf(err, err_size, "%s: cannot write it: %s (a file there before is as it was)", path,
                 saved ? strerror(saved) : "writing failed");
    }
    free(tmp);
    return status == 0 ? 0 : -1;
}
