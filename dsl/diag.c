/* diag.c: diagnostics in the form users of clang and rustc expect.
 *
 *   file:line:col: error[D003]: message
 *      12 |     let x = a + b
 *         |             ^~~~~
 *   file:line:col: note: ...
 *
 * Long lines are shown as a window around the error, and bytes that are
 * not printable ASCII are shown as '?', so a binary file or a 1 MB line
 * still gives a readable message.  After max_errors the rest are counted
 * but not printed.
 */
#include "dsl.h"

#include <stdarg.h>
#include <string.h>

#define EXCERPT_WIDTH 120

static const char *const code_summaries[D_CODE_COUNT] = {
    [D_SYNTAX] = "syntax error",
    [D_UNKNOWN_NAME] = "unknown name",
    [D_TYPE] = "type mismatch",
    [D_RANK] = "rank mismatch",
    [D_SIZE] = "array size mismatch",
    [D_ARITY] = "wrong number of arguments",
    [D_NO_NEUTRAL] = "reduce or scan without a neutral element",
    [D_INDEX_RANGE] = "constant index out of range",
    [D_DUPLICATE] = "duplicate definition",
    [D_NESTING] = "nesting too deep",
    [D_LEXICAL] = "invalid character or unterminated token",
    [D_RECURSION] = "recursive call",
    [D_INFER] = "type cannot be inferred",
    [D_OPERATOR] = "invalid operator declaration",
};

const char *diag_code_summary(DiagCode code)
{
    return code > 0 && code < D_CODE_COUNT ? code_summaries[code] : "unknown";
}

void diag_init(Diag *diag, const Source *source, FILE *out)
{
    memset(diag, 0, sizeof *diag);
    diag->source = source;
    diag->out = out;
    diag->max_errors = 50;
}

static void print_excerpt(Diag *diag, Range range)
{
    const Source *src = diag->source;
    if (range.begin < 0 || range.begin > src->length)
        return;
    int32_t line, col;
    source_position(src, range.begin, &line, &col);
    int32_t start = src->line_starts[line - 1];
    int32_t stop = start;
    while (stop < src->length && src->text[stop] != '\n')
        stop++;
    /* Window around the column for long lines. */
    int32_t from = start, to = stop;
    bool cut_left = false, cut_right = false;
    if (to - from > EXCERPT_WIDTH) {
        if (range.begin - from > EXCERPT_WIDTH / 2) {
            from = range.begin - EXCERPT_WIDTH / 2;
            cut_left = true;
        }
        if (to - from > EXCERPT_WIDTH) {
            to = from + EXCERPT_WIDTH;
            cut_right = true;
        }
    }
    int32_t end = range.end > range.begin ? range.end : range.begin + 1;
    if (end > to)
        end = to > range.begin ? to : range.begin + 1;
    FILE *out = diag->out;
    fprintf(out, "%5d | %s", line, cut_left ? "..." : "");
    for (int32_t i = from; i < to; i++) {
        unsigned char c = (unsigned char)src->text[i];
        fputc(c == '\t' || (c >= 32 && c < 127) ? c : '?', out);
    }
    fprintf(out, "%s\n      | %s", cut_right ? "..." : "", cut_left ? "   " : "");
    for (int32_t i = from; i < range.begin && i < to; i++)
        fputc(src->text[i] == '\t' ? '\t' : ' ', out);
    fputc('^', out);
    for (int32_t i = range.begin + 1; i < end; i++)
        fputc('~', out);
    fputc('\n', out);
}

static void print_location(Diag *diag, Range range)
{
    if (range.begin < 0) { /* about the file as a whole */
        fprintf(diag->out, "%s: ", diag->source->path);
        return;
    }
    int32_t line, col;
    source_position(diag->source, range.begin, &line, &col);
    fprintf(diag->out, "%s:%d:%d: ", diag->source->path, line, col);
}

void diag_error(Diag *diag, DiagCode code, Range range, const char *fmt, ...)
{
    diag->error_count++;
    if (diag->error_count > diag->max_errors) {
        if (!diag->gave_up)
            fprintf(diag->out, "%s: too many errors; stopping after %d\n",
                    diag->source->path, diag->max_errors);
        diag->gave_up = true;
        return;
    }
    print_location(diag, range);
    fprintf(diag->out, "error[D%03d]: ", (int)code);
    va_list ap;
    va_start(ap, fmt);
    vfprintf(diag->out, fmt, ap);
    va_end(ap);
    fputc('\n', diag->out);
    print_excerpt(diag, range);
}

void diag_note(Diag *diag, Range range, const char *fmt, ...)
{
    if (diag->gave_up)
        return;
    if (range.begin >= 0)
        print_location(diag, range);
    else
        fputs("      = ", diag->out);
    fputs("note: ", diag->out);
    va_list ap;
    va_start(ap, fmt);
    vfprintf(diag->out, fmt, ap);
    va_end(ap);
    fputc('\n', diag->out);
    if (range.begin >= 0)
        print_excerpt(diag, range);
}

void diag_internal(Diag *diag, const char *file, int line, const char *fmt, ...)
{
    diag->error_count++;
    diag->internal_count++;
    fprintf(diag->out, "dppc: internal compiler error at %s:%d: ", file, line);
    va_list ap;
    va_start(ap, fmt);
    vfprintf(diag->out, fmt, ap);
    va_end(ap);
    fprintf(diag->out, "\n      (this is a bug in dppc, not in '%s'; please report it)\n",
            diag->source ? diag->source->path : "the input");
}
