/* check_ops.c: --check-ops, testing user operators on sampled values.
 *
 * reduce and scan may combine elements in any grouping, so an operator
 * must be associative and its neutral element neutral on both sides.  For
 * each operator this evaluates, in the reference interpreter,
 *   op(op(a, b), c) against op(a, op(b, c)), and op(e, a), op(a, e) against a
 * for a = op(x, y), a value the operator makes (a reduce holds no other),
 * on edge values (0, 1, -1, 0.5, 2, large and small magnitudes, +-Inf, the
 * integer limits) and on pseudo-random ones, and warns with the operator's
 * source line at the first failure.  Floats compare within a relative
 * tolerance of 1e-5 of the operands' magnitude, or of the smaller result's
 * where that is larger (rounding of f32 sums reassociated is far below it;
 * a wrong operator is far above it); NaN
 * equals NaN and infinities of one sign are equal; a NaN made from an
 * infinite input (0 * Inf) is no evidence either way and that sample is
 * skipped.  Integers compare exactly.
 */
#include "compiler.h"

#include <math.h>
#include <stdint.h>
#include <string.h>

#define CHECK_TOLERANCE 1e-5
#define CHECK_SAMPLES 400

static uint64_t next(uint64_t *s)
{
    *s ^= *s << 13;
    *s ^= *s >> 7;
    *s ^= *s << 17;
    return *s;
}

static const double float_edges[] = {0.0, 1.0, -1.0, 0.5, 2.0, -3.25, 1e-3, 1e3, 1e-6, 7.0, INFINITY, -INFINITY};
static const int64_t int_edges[] = {0, 1, -1, 2, -7, 100, 12345, INT32_MAX, INT32_MIN};


static bool supported(const Type *t)
{
    if (t->kind == T_TUPLE || t->kind == T_RECORD) {
        for (int i = 0; i < t->count; i++)
            if (!supported(t->fields[i]))
                return false;
        return true;
    }
    return t->kind == T_VEC || (t->kind >= T_BOOL && t->kind <= T_F64);
}

static double sample_float(uint64_t *s, TypeKind k)
{
    uint64_t r = next(s);
    double v;
    if (r % 3 == 0)
        v = float_edges[(r >> 8) % (sizeof float_edges / sizeof float_edges[0])];
    else
        v = ((double)(r >> 11) / 9007199254740992.0) * 20.0 - 10.0;
    if (k == T_F32)
        v = (double)(float)v;
    if (k == T_F16)
        v = f16_to_double(f16_from_double(v));
    return v;
}

static int64_t sample_int(uint64_t *s, TypeKind k)
{
    uint64_t r = next(s);
    int64_t v = r % 3 == 0 ? int_edges[(r >> 8) % (sizeof int_edges / sizeof int_edges[0])]
                           : (int64_t)((r >> 16) % 2001) - 1000;
    switch (k) {
    case T_BOOL: return v & 1;
    case T_U8: return v & 0xff;
    case T_U16: return v & 0xffff;
    case T_I32: return (int32_t)(uint32_t)(uint64_t)v;
    default: return v;
    }
}

static Value make(const Type *t, uint64_t *s)
{
    Value v;
    memset(&v, 0, sizeof v);
    if (t->kind == T_TUPLE || t->kind == T_RECORD) {
        v = value_tuple_new(t->count);
        for (int i = 0; i < t->count; i++)
            v.as.tuple->items[i] = make(t->fields[i], s);
        return v;
    }
    if (t->kind == T_VEC) {
        v.kind = VAL_VEC;
        for (int i = 0; i < t->width; i++)
            v.as.v[i] = kind_is_float(t->base) ? sample_float(s, t->base) : (double)sample_int(s, t->base);
        return v;
    }
    v.kind = VAL_SCALAR;
    if (kind_is_float(t->kind))
        v.as.f = sample_float(s, t->kind);
    else
        v.as.i = sample_int(s, t->kind);
    return v;
}

static bool close_enough(double x, double y, double scale)
{
    if (isnan(x) || isnan(y))
        return isnan(x) && isnan(y);
    if (isinf(x) || isinf(y))
        return x == y;
    return fabs(x - y) <= CHECK_TOLERANCE * scale;
}

/* The largest finite magnitude in a value, for the tolerance. */
static double magnitude(const Type *t, Value v)
{
    if (t->kind == T_TUPLE || t->kind == T_RECORD) {
        double m = 0;
        for (int i = 0; i < t->count; i++)
            m = fmax(m, magnitude(t->fields[i], v.as.tuple->items[i]));
        return m;
    }
    if (t->kind == T_VEC) {
        double m = 0;
        for (int i = 0; i < t->width; i++)
            if (isfinite(v.as.v[i]))
                m = fmax(m, fabs(v.as.v[i]));
        return m;
    }
    if (kind_is_float(t->kind))
        return isfinite(v.as.f) ? fabs(v.as.f) : 0;
    return 0;
}

static bool has(const Type *t, Value v, int (*pred)(double))
{
    if (t->kind == T_TUPLE || t->kind == T_RECORD) {
        for (int i = 0; i < t->count; i++)
            if (has(t->fields[i], v.as.tuple->items[i], pred))
                return true;
        return false;
    }
    if (t->kind == T_VEC) {
        for (int i = 0; i < t->width; i++)
            if (kind_is_float(t->base) && pred(v.as.v[i]))
                return true;
        return false;
    }
    return kind_is_float(t->kind) && pred(v.as.f);
}

static int is_nan(double x) { return isnan(x); }
static int is_inf(double x) { return isinf(x); }

static bool equal(const Type *t, Value a, Value b, double scale)
{
    if (t->kind == T_TUPLE || t->kind == T_RECORD) {
        for (int i = 0; i < t->count; i++)
            if (!equal(t->fields[i], a.as.tuple->items[i], b.as.tuple->items[i], scale))
                return false;
        return true;
    }
    if (t->kind == T_VEC) {
        for (int i = 0; i < t->width; i++) {
            if (kind_is_float(t->base) ? !close_enough(a.as.v[i], b.as.v[i], scale) : a.as.v[i] != b.as.v[i])
                return false;
        }
        return true;
    }
    if (kind_is_float(t->kind))
        return close_enough(a.as.f, b.as.f, scale);
    return a.as.i == b.as.i;
}

static bool apply(Interp *I, const Decl *op, Value a, Value b, Value *out)
{
    Value args[2] = {a, b};
    return interp_run(I, op, args, out);
}

static void warn(FILE *out, const Source *source, const Decl *op, const char *what)
{
    int32_t line, col;
    source_position(source, op->name_range.begin, &line, &col);
    fprintf(out, "%s:%d:%d: warning: operator '%s' %s\n", source->path, line, col, op->name, what);
}

static void print_values(FILE *out, const Type *t, const char *const *names, const Value *values, int n)
{
    for (int i = 0; i < n; i++) {
        fprintf(out, "%s%s = ", i ? ", " : "    with ", names[i]);
        value_print(out, t, values[i], false);
    }
    fputc('\n', out);
}

/* Returns true when the operator passed. */
static bool check_one(FILE *out, const Program *program, const Source *source, const Decl *op)
{
    const Type *t = op->result_type;
    if (!op->neutral || !supported(t))
        return true;
    Interp *I = interp_new(program, source, (InterpOptions){0});
    uint64_t seed = 0x9e3779b97f4a7c15ULL ^ (uint64_t)op->index;
    Value e;
    bool ok = interp_neutral(I, op, &e);
    if (!ok) {
        warn(out, source, op, "cannot be checked: its neutral element fails to evaluate");
        fprintf(out, "    %s\n", interp_error(I));
        interp_free(I);
        return false;
    }
    bool passed = true;
    for (int s = 0; s < CHECK_SAMPLES && passed; s++) {
        Value v[3] = {make(t, &seed), make(t, &seed), make(t, &seed)};
        Value ab, l, bc, r, ea, ae;
        /* the neutral element is tried on a value the operator makes, a =
         * op(x, y): an operator that keeps its values normalised (a
         * double-word sum's renormalisation) need not leave an arbitrary
         * tuple as it is, only the values a reduce can hold */
        bool run = apply(I, op, v[0], v[1], &ab) && apply(I, op, ab, v[2], &l) && apply(I, op, v[1], v[2], &bc) &&
                   apply(I, op, v[0], bc, &r) && apply(I, op, e, ab, &ea) && apply(I, op, ab, e, &ae);
        if (!run) {
            warn(out, source, op, "fails on sampled values");
            fprintf(out, "    %s\n", interp_error(I));
            passed = false;
            break;
        }
        /* 0 * Inf is NaN whatever the grouping: a NaN that an infinite
         * input made tells nothing about the operator */
        bool inf_in = has(t, v[0], is_inf) || has(t, v[1], is_inf) || has(t, v[2], is_inf);
        bool nan_out = has(t, l, is_nan) || has(t, r, is_nan) || has(t, ea, is_nan) || has(t, ae, is_nan);
        if (inf_in && nan_out) {
            Value all[] = {v[0], v[1], v[2], ab, l, bc, r, ea, ae};
            for (size_t i = 0; i < sizeof all / sizeof all[0]; i++)
                value_release(all[i]);
            continue;
        }
        double scale = fmax(1.0, fmax(fmax(magnitude(t, v[0]), magnitude(t, v[1])), magnitude(t, v[2])));
        scale = fmax(scale, fmax(magnitude(t, ab), magnitude(t, bc)));
        /* and the results': the last operation of each grouping rounds
         * relative to what it makes (a product of two large operands);
         * the smaller of the two, so that one grouping's huge result does
         * not hide the other's being wrong */
        scale = fmax(scale, fmin(magnitude(t, l), magnitude(t, r)));
        /* reduce_by_index combines an index's values in any order on a parallel target */
        Value ba = {0};
        bool commutes = !op->used_unordered || (apply(I, op, v[1], v[0], &ba) && equal(t, ab, ba, scale));
        if (!commutes) {
            int32_t line, col;
            source_position(source, op->unordered_use.begin, &line, &col);
            char what[300];
            snprintf(what, sizeof what, "is not commutative, but the reduce_by_index at %s:%d:%d combines its "
                                        "values in any order on the compiled targets: op(a, b) differs from op(b, a)",
                     source->path, line, col);
            warn(out, source, op, what);
            const char *names[] = {"a", "b", "op(a, b)", "op(b, a)"};
            Value shown[] = {v[0], v[1], ab, ba};
            print_values(out, t, names, shown, 4);
            passed = false;
        } else if (!equal(t, l, r, scale)) {
            char what[200];
            snprintf(what, sizeof what, "is not associative (within a relative tolerance of %g): "
                                        "op(op(a, b), c) differs from op(a, op(b, c))", CHECK_TOLERANCE);
            warn(out, source, op, what);
            const char *names[] = {"a", "b", "c", "op(op(a, b), c)", "op(a, op(b, c))"};
            Value shown[] = {v[0], v[1], v[2], l, r};
            print_values(out, t, names, shown, 5);
            passed = false;
        } else if (!equal(t, ea, ab, fmax(scale, 1.0)) || !equal(t, ae, ab, fmax(scale, 1.0))) {
            warn(out, source, op, "has a neutral element that is not neutral: op(e, a) or op(a, e) differs from a");
            const char *names[] = {"e", "a = op(x, y)", "x", "y", "op(e, a)", "op(a, e)"};
            Value shown[] = {e, ab, v[0], v[1], ea, ae};
            print_values(out, t, names, shown, 6);
            passed = false;
        }
        Value all[] = {v[0], v[1], v[2], ab, l, bc, r, ea, ae, ba};
        for (size_t i = 0; i < sizeof all / sizeof all[0]; i++)
            value_release(all[i]);
    }
    value_release(e);
    interp_free(I);
    return passed;
}

int check_ops(FILE *out, const Program *program, const Source *source, bool summary)
{
    int failed = 0, checked = 0;
    for (int i = 0; i < program->count; i++) {
        const Decl *d = program->decls[i];
        if (d->kind != DECL_OP)
            continue;
        checked++;
        if (!check_one(out, program, source, d))
            failed++;
    }
    if (summary)
        fprintf(out, "%s: %d operator%s checked on %d sampled triples each, %d failed\n", source->path, checked,
                checked == 1 ? "" : "s", CHECK_SAMPLES, failed);
    return failed;
}
