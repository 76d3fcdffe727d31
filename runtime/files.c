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
#include <time.h>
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

/* Runs the writer on f, then flushes (and with sync, fsyncs) and closes f:
 * 0, or the errno of the first step that failed (EIO when the writer
 * failed without one). */
static int write_through(FILE *f, int (*write)(FILE *f, void *ctx), void *ctx, bool sync)
{
    errno = 0;
    int failed = write(f, ctx) != 0 ? (errno ? errno : EIO) : 0;
    if (!failed && fflush(f) != 0)
        failed = errno;
    if (!failed && sync && fsync(fileno(f)) != 0 && errno != EINVAL) /* EINVAL: a file that cannot sync */
        failed = errno;
    if (fclose(f) != 0 && !failed)
        failed = errno;
    return failed;
}

/* A target that exists and is not a regular file (a device such as
 * /dev/null or /dev/stdout, a FIFO) is written in place: renaming over it
 * would replace the device node. */
static int write_in_place(const char *path, int (*write)(FILE *f, void *ctx), void *ctx, char *err, size_t err_size)
{
    FILE *f = fopen(path, "wb");
    int failed = f ? write_through(f, write, ctx, false) : errno;
    if (failed)
        snprintf(err, err_size, "%s: cannot write it: %s", path, strerror(failed));
    return failed ? -1 : 0;
}

/* A new file beside path, made with O_EXCL (so a link planted at its name
 * is never followed) and mode 0666 less the umask, as any new file; its
 * name in tmp. */
static int create_temporary(const char *path, char *tmp, size_t size)
{
    static _Atomic unsigned counter;
    const char *slash = strrchr(path, '/');
    int dir = slash ? (int)(slash - path) + 1 : 0;
    for (int attempt = 0; attempt < 100; attempt++) {
        struct timespec now;
        clock_gettime(CLOCK_REALTIME, &now);
        snprintf(tmp, size, "%.*s.%s.%ld.%u.%lx", dir, path, path + dir, (long)getpid(), counter++,
                 (unsigned long)now.tv_nsec);
        int fd = open(tmp, O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
        if (fd >= 0 || errno != EEXIST)
            return fd;
    }
    return -1;
}

int dpp_write_atomic(const char *path, int (*write)(FILE *f, void *ctx), void *ctx, char *err, size_t err_size)
{
    struct stat target;
    bool exists = stat(path, &target) == 0;
    if (exists && S_ISDIR(target.st_mode)) {
        snprintf(err, err_size, "%s: is a directory", path);
        return -1;
    }
    if (exists && !S_ISREG(target.st_mode))
        return write_in_place(path, write, ctx, err, err_size);
    /* the temporary: beside the target, so that rename replaces it in one step */
    size_t size = strlen(path) + 64;
    char *tmp = malloc(size);
    if (!tmp) {
        snprintf(err, err_size, "%s: out of memory", path);
        return -1;
    }
    int fd = create_temporary(path, tmp, size);
    if (fd < 0) {
        snprintf(err, err_size, "%s: cannot write there: %s", path, strerror(errno));
        free(tmp);
        return -1;
    }
    if (exists)
        fchmod(fd, target.st_mode & 07777); /* the file it replaces keeps its mode */
    FILE *f = fdopen(fd, "wb");
    int failed = f ? write_through(f, write, ctx, true) : errno;
    if (!f)
        close(fd);
    if (!failed && rename(tmp, path) != 0)
        failed = errno;
    if (failed) {
        unlink(tmp);
        snprintf(err, err_size, "%s: cannot write it: %s (a file there before is as it was)", path,
                 strerror(failed));
    }
    free(tmp);
    return failed ? -1 : 0;
}
