/* source.c: loading program text and mapping byte offsets to lines.
 *
 * The text is kept whole in memory with one NUL sentinel after it; the
 * lexer relies on that sentinel.  Loading refuses directories, unreadable
 * and oversized files with a message naming the file.
 */
#include "dsl.h"

#include <errno.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#define SOURCE_MAX_BYTES (64 * 1024 * 1024)

static Source *source_finish(const char *path, char *text, size_t length)
{
    Source *source = calloc(1, sizeof *source);
    if (!source)
        dsl_out_of_memory();
    source->path = strdup(path);
    source->text = text;
    source->length = (int32_t)length;
    int32_t lines = 1;
    for (size_t i = 0; i < length; i++)
        lines += text[i] == '\n';
    source->line_starts = malloc(sizeof(int32_t) * (size_t)lines);
    if (!source->path || !source->line_starts)
        dsl_out_of_memory();
    source->line_starts[0] = 0;
    int32_t line = 1;
    for (size_t i = 0; i < length; i++)
        if (text[i] == '\n')
            source->line_starts[line++] = (int32_t)i + 1;
    source->line_count = lines;
    return source;
}

Source *source_from_memory(const char *path, const char *data, size_t length)
{
    if (length > SOURCE_MAX_BYTES)
        return NULL;
    char *text = malloc(length + 1);
    if (!text)
        dsl_out_of_memory();
    if (length)
        memcpy(text, data, length);
    text[length] = 0;
    return source_finish(path, text, length);
}

Source *source_load(const char *path, FILE *err)
{
    struct stat st;
    if (stat(path, &st) != 0) {
        fprintf(err, "dppc: error: cannot open '%s': %s\n", path, strerror(errno));
        return NULL;
    }
    if (S_ISDIR(st.st_mode)) {
        fprintf(err, "dppc: error: '%s' is a directory, not a dpp source file\n", path);
        return NULL;
    }
    FILE *f = fopen(path, "rb");
    if (!f) {
        fprintf(err, "dppc: error: cannot open '%s': %s\n", path, strerror(errno));
        return NULL;
    }
    size_t capacity = 4096, length = 0;
    char *text = malloc(capacity + 1);
    if (!text)
        dsl_out_of_memory();
    for (;;) {
        if (length == capacity) {
            if (capacity >= SOURCE_MAX_BYTES) {
                fprintf(err, "dppc: error: '%s' is larger than %d MiB\n", path,
                        SOURCE_MAX_BYTES >> 20);
                free(text);
                fclose(f);
                return NULL;
            }
            capacity *= 2;
            char *bigger = realloc(text, capacity + 1);
            if (!bigger)
                dsl_out_of_memory();
            text = bigger;
        }
        size_t got = fread(text + length, 1, capacity - length, f);
        length += got;
        if (got == 0)
            break;
    }
    if (ferror(f)) {
        fprintf(err, "dppc: error: cannot read '%s': %s\n", path, strerror(errno));
        free(text);
        fclose(f);
        return NULL;
    }
    fclose(f);
    text[length] = 0;
    return source_finish(path, text, length);
}

void source_free(Source *source)
{
    if (!source)
        return;
    free(source->path);
    free(source->text);
    free(source->line_starts);
    free(source);
}

void source_position(const Source *source, int32_t offset, int32_t *line, int32_t *col)
{
    int32_t lo = 0, hi = source->line_count - 1;
    while (lo < hi) {
        int32_t mid = (lo + hi + 1) / 2;
        if (source->line_starts[mid] <= offset)
            lo = mid;
        else
            hi = mid - 1;
    }
    *line = lo + 1;
    *col = offset - source->line_starts[lo] + 1;
}
