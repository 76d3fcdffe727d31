/* interp.c: the reference interpreter, which defines dpp's semantics.
 *
 * It walks the typed AST one element at a time, in a fixed order: map
 * visits elements in index order, reduce is a left fold from the neutral
 * element, scan is the running left fold.  Compiled backends may
 * reassociate (never commute) a reduction; this order is the one their
 * results are compared with.
 *
 * Numbers: integers wrap (two's complement), integer division by zero
 * gives 0, float-to-integer conversion saturates and maps NaN to 0.  f32
 * results are rounded to float after every operation, unless the options
 * ask for float64 mode, where every f32 operation, built-in and stored
 * array element is kept in double: that mode is the accuracy oracle.
 *
 * Frames: dpp functions cannot recurse, so each declaration owns one
 * frame of slots, reused by every call; lambdas use the slots of the
 * declaration they are written in.  Arrays and tuples are reference
 * counted; a run-time error sets `failed`, and every evaluator releases
 * what it holds and returns VAL_NONE up to interp_run.
 */
#include "dsl.h"

#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>

struct Interp {
    const Program *program;
    const Source *source;
    InterpOptions options;
    Value **frames; /* per declaration */
    Value *frame;   /* the current one */
    Value *constants;
    bool *constant_ready;
    bool failed;
    char error[1024];
    int64_t steps;
    int64_t samples; /* volume samples taken */
    int64_t bytes_live;
};

static const Value NONE = {VAL_NONE, {0}};

static void fail(Interp *I, Range where, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
static void fail(Interp *I, Range where, const char *fmt, ...)
{
    if (I->failed)
        return;
    I->failed = true;
    int32_t line = 0, col = 0;
    if (where.begin >= 0)
        source_position(I->source, where.begin, &line, &col);
    int n = snprintf(I->error, sizeof I->error, "%s:%d:%d: runtime error: ", I->source->path, line, col);
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(I->error + n, sizeof I->error - (size_t)n, fmt, ap);
    va_end(ap);
}

/* ---- values ---- */

void value_retain(Value v)
{
    if (v.kind == VAL_ARRAY)
        v.as.array->refcount++;
    else if (v.kind == VAL_TUPLE)
        v.as.tuple->refcount++;
}

static void array_destroy(Array *a);

void value_release(Value v)
{
    if (v.kind == VAL_ARRAY) {
        if (--v.as.array->refcount == 0)
            array_destroy(v.as.array);
    } else if (v.kind == VAL_TUPLE) {
        TupleValue *t = v.as.tuple;
        if (--t->refcount == 0) {
            for (int i = 0; i < t->count; i++)
                value_release(t->items[i]);
            free(t);
        }
    }
}

static Value scalar_i(int64_t i) { Value v = {VAL_SCALAR, {0}}; v.as.i = i; return v; }
static Value scalar_f(double f) { Value v = {VAL_SCALAR, {0}}; v.as.f = f; return v; }

static TupleValue *tuple_new(int count)
{
    TupleValue *t = calloc(1, sizeof *t + sizeof(Value) * (size_t)count);
    if (!t)
        dsl_out_of_memory();
    t->refcount = 1;
    t->count = count;
    return t;
}

static Value tuple_value(TupleValue *t) { Value v = {VAL_TUPLE, {0}}; v.as.tuple = t; return v; }
static Value array_value(Array *a) { Value v = {VAL_ARRAY, {0}}; v.as.array = a; return v; }

/* ---- numbers ---- */

static int64_t wrap_int(TypeKind k, int64_t x)
{
    switch (k) {
    case T_I32: return (int32_t)(uint32_t)(uint64_t)x;
    case T_U8: return (int64_t)((uint64_t)x & 0xff);
    case T_U16: return (int64_t)((uint64_t)x & 0xffff);
    case T_BOOL: return x != 0;
    default: return x;
    }
}

static double round_float(const Interp *I, TypeKind k, double x)
{
    if (k == T_F32 && !I->options.float64)
        return (double)(float)x;
    if (k == T_F16)
        return f16_to_double(f16_from_double(x));
    return x;
}


/* Saturating float to integer conversion; NaN becomes 0. */
static int64_t float_to_int(TypeKind k, double x)
{
    if (isnan(x))
        return 0;
    double lo, hi;
    switch (k) {
    case T_I32: lo = -2147483648.0; hi = 2147483647.0; break;
    case T_U8: lo = 0; hi = 255; break;
    case T_U16: lo = 0; hi = 65535; break;
    case T_BOOL: return x != 0;
    default: lo = -9223372036854775808.0; hi = 9223372036854774784.0; break;
    }
    if (x <= lo)
        return (int64_t)lo;
    if (x >= hi)
        return k == T_I64 && x >= 9223372036854775807.0 ? INT64_MAX : (int64_t)hi;
    return (int64_t)trunc(x);
}

static double scalar_as_double(TypeKind k, Value v)
{
    return kind_is_float(k) ? v.as.f : (double)v.as.i;
}

static Value convert_scalar(const Interp *I, TypeKind from, TypeKind to, Value v)
{
    if (kind_is_float(to))
        return scalar_f(round_float(I, to, scalar_as_double(from, v)));
    if (kind_is_float(from))
        return scalar_i(float_to_int(to, v.as.f));
    return scalar_i(wrap_int(to, v.as.i));
}

/* ---- arrays ---- */

Storage storage_for(const Type *elem, bool float64, int *components)
{
    *components = 1;
    TypeKind k = elem->kind;
    if (k == T_VEC) {
        *components = elem->width;
        k = elem->base;
    }
    switch (k) {
    case T_BOOL: return STORE_BOOL;
    case T_U8: return STORE_U8;
    case T_U16: return STORE_U16;
    case T_F16: return STORE_F16;
    case T_I32: return STORE_I32;
    case T_I64: return STORE_I64;
    case T_F32: return float64 ? STORE_F64 : STORE_F32;
    case T_F64: return STORE_F64;
    default: *components = 1; return STORE_VALUE;
    }
}

size_t storage_size(Storage s)
{
    static const size_t sizes[] = {1, 1, 2, 2, 4, 8, 4, 8, sizeof(Value)};
    return sizes[s];
}

Array *array_new(Interp *I, Type *elem, int rank, const int64_t *shape)
{
    Array *a = calloc(1, sizeof *a);
    if (!a)
        dsl_out_of_memory();
    a->refcount = 1;
    a->elem = elem;
    a->rank = rank;
    a->count = 1;
    for (int i = 0; i < rank; i++) {
        a->shape[i] = shape[i];
        a->count *= shape[i];
    }
    a->storage = storage_for(elem, I ? I->options.float64 : false, &a->components);
    size_t bytes = (size_t)a->count * (size_t)a->components * storage_size(a->storage);
    if (I && I->options.memory_budget && I->bytes_live + (int64_t)bytes > I->options.memory_budget) {
        free(a);
        return NULL;
    }
    a->data = calloc(bytes ? bytes : 1, 1);
    if (!a->data) {
        free(a);
        return NULL;
    }
    if (I)
        I->bytes_live += (int64_t)bytes;
    return a;
}

/* Memory accounting is approximate for arrays made outside a run. */
static void array_destroy(Array *a)
{
    if (a->owner) {
        value_release(array_value(a->owner));
    } else {
        if (a->storage == STORE_VALUE)
            for (int64_t i = 0; i < a->count; i++)
                value_release(((Value *)a->data)[i]);
        free(a->data);
    }
    free(a);
}

static Array *checked_array_new(Interp *I, Range where, Type *elem, int rank, const int64_t *shape)
{
    for (int i = 0; i < rank; i++)
        if (shape[i] < 0 || shape[i] > INT32_MAX) {
            fail(I, where, "array extent %lld is out of range", (long long)shape[i]);
            return NULL;
        }
    int64_t count = 1;
    for (int i = 0; i < rank; i++) {
        if (shape[i] && count > INT64_MAX / 64 / shape[i]) {
            fail(I, where, "array of %lld x ... elements is too large", (long long)shape[0]);
            return NULL;
        }
        count *= shape[i];
    }
    Array *a = array_new(I, elem, rank, shape);
    if (!a)
        fail(I, where, "out of memory allocating an array of %lld elements (%lld bytes live)",
             (long long)count, (long long)I->bytes_live);
    return a;
}

static Value element_get(const Array *a, int64_t i)
{
    Value v = {VAL_SCALAR, {0}};
    int c = a->components;
    if (c > 1)
        v.kind = VAL_VEC;
    for (int k = 0; k < c; k++) {
        int64_t j = i * c + k;
        double f = 0;
        int64_t n = 0;
        bool is_float = true;
        switch (a->storage) {
        case STORE_BOOL: n = ((uint8_t *)a->data)[j]; is_float = false; break;
        case STORE_U8: n = ((uint8_t *)a->data)[j]; is_float = false; break;
        case STORE_U16: n = ((uint16_t *)a->data)[j]; is_float = false; break;
        case STORE_F16: f = f16_to_double(((uint16_t *)a->data)[j]); break;
        case STORE_I32: n = ((int32_t *)a->data)[j]; is_float = false; break;
        case STORE_I64: n = ((int64_t *)a->data)[j]; is_float = false; break;
        case STORE_F32: f = ((float *)a->data)[j]; break;
        case STORE_F64: f = ((double *)a->data)[j]; break;
        case STORE_VALUE: {
            Value w = ((Value *)a->data)[i];
            value_retain(w);
            return w;
        }
        }
        if (c > 1)
            v.as.v[k] = is_float ? f : (double)n;
        else if (is_float)
            v.as.f = f;
        else
            v.as.i = n;
    }
    return v;
}

/* Stores v (consumed) as element i. */
static void element_set(Array *a, int64_t i, Value v)
{
    int c = a->components;
    for (int k = 0; k < c; k++) {
        int64_t j = i * c + k;
        double f = c > 1 ? v.as.v[k] : v.as.f;
        int64_t n = c > 1 ? (int64_t)v.as.v[k] : v.as.i;
        switch (a->storage) {
        case STORE_BOOL: ((uint8_t *)a->data)[j] = (uint8_t)(n != 0); break;
        case STORE_U8: ((uint8_t *)a->data)[j] = (uint8_t)n; break;
        case STORE_U16: ((uint16_t *)a->data)[j] = (uint16_t)n; break;
        case STORE_F16: ((uint16_t *)a->data)[j] = f16_from_double(f); break;
        case STORE_I32: ((int32_t *)a->data)[j] = (int32_t)n; break;
        case STORE_I64: ((int64_t *)a->data)[j] = n; break;
        case STORE_F32: ((float *)a->data)[j] = (float)f; break;
        case STORE_F64: ((double *)a->data)[j] = f; break;
        case STORE_VALUE: {
            Value *slot = &((Value *)a->data)[i];
            value_release(*slot);
            *slot = v;
            return;
        }
        }
    }
}

static int64_t row_count(const Array *a)
{
    int64_t n = 1;
    for (int i = 1; i < a->rank; i++)
        n *= a->shape[i];
    return n;
}

/* The i-th element of the outer dimension: a scalar or a row view. */
static Value outer_get(Array *a, int64_t i)
{
    if (a->rank == 1)
        return element_get(a, i);
    Array *row = calloc(1, sizeof *row);
    if (!row)
        dsl_out_of_memory();
    int64_t per = row_count(a);
    *row = *a;
    row->refcount = 1;
    row->rank = a->rank - 1;
    for (int d = 0; d < row->rank; d++)
        row->shape[d] = a->shape[d + 1];
    row->shape[row->rank] = 0;
    row->count = per;
    row->data = (char *)a->data + (size_t)(i * per) * (size_t)a->components * storage_size(a->storage);
    Array *owner = a->owner ? a->owner : a;
    owner->refcount++;
    row->owner = owner;
    return array_value(row);
}

/* Copies the elements of src into dst starting at element offset. */
static void copy_elements(Array *dst, int64_t offset, const Array *src)
{
    if (dst->storage == src->storage && dst->components == src->components && src->storage != STORE_VALUE) {
        size_t unit = (size_t)dst->components * storage_size(dst->storage);
        memcpy((char *)dst->data + (size_t)offset * unit, src->data, (size_t)src->count * unit);
        return;
    }
    for (int64_t i = 0; i < src->count; i++)
        element_set(dst, offset + i, element_get(src, i));
}

/* ---- evaluation ---- */

static Value eval(Interp *I, const Expr *e);

Value array_get(const Array *a, int64_t i) { return element_get(a, i); }

Value value_tuple_new(int count) { return tuple_value(tuple_new(count)); }

static void set_slot(Interp *I, const Binding *b, Value v)
{
    Value *slot = &I->frame[b->slot];
    value_release(*slot);
    *slot = v;
}

/* Binds a value (consumed) to a pattern in the current frame. */
static void bind_pattern(Interp *I, const Pattern *p, Value v)
{
    switch (p->kind) {
    case PAT_WILDCARD:
        value_release(v);
        return;
    case PAT_NAME:
        set_slot(I, p->binding, v);
        return;
    case PAT_TUPLE:
        for (int i = 0; i < p->count; i++) {
            Value item = v.as.tuple->items[i];
            value_retain(item);
            bind_pattern(I, p->items[i], item);
        }
        value_release(v);
        return;
    }
}

static Value call_decl(Interp *I, const Decl *d, Value *args, int count, Range where);

/* Applies a function value to args (borrowed). */
static Value apply(Interp *I, const Type *f, Value *args, int count, Range where)
{
    if (f->function)
        return call_decl(I, f->function, args, count, where);
    const Expr *lambda = f->lambda;
    for (int i = 0; i < count; i++) {
        value_retain(args[i]);
        set_slot(I, lambda->as.lambda.params[i].binding, args[i]);
    }
    return eval(I, lambda->as.lambda.body);
}

static bool steps_ok(Interp *I, Range where)
{
    I->steps++;
    if (I->options.step_budget && I->steps > I->options.step_budget) {
        fail(I, where, "step budget of %lld evaluations exhausted", (long long)I->options.step_budget);
        return false;
    }
    return !I->failed;
}

static int64_t size_value(Interp *I, const Size *s)
{
    if (s->kind == SIZE_CONST)
        return s->value;
    if (s->kind == SIZE_VAR)
        return I->frame[s->var->slot].as.i;
    return -1;
}

static Value call_decl(Interp *I, const Decl *d, Value *args, int count, Range where)
{
    if (!steps_ok(I, where))
        return NONE;
    int index = d->index;
    Value *saved = I->frame;
    Value *frame = I->frames[index];
    I->frame = frame;
    for (int i = 0; i < count; i++) {
        value_retain(args[i]);
        set_slot(I, d->params[i].binding, args[i]);
    }
    for (int i = 0; i < d->size_binding_count; i++) {
        const Binding *b = d->size_bindings[i];
        set_slot(I, b, scalar_i(args[b->size_param].as.array->shape[b->size_dim]));
    }
    /* Extents that the signature names must agree at run time too. */
    for (int i = 0; i < count && !I->failed; i++) {
        const Type *t = d->param_types[i];
        if (t->kind != T_ARRAY)
            continue;
        for (int k = 0; k < t->rank; k++) {
            int64_t want = size_value(I, &t->dims[k]);
            int64_t got = args[i].as.array->shape[k];
            if (want >= 0 && want != got) {
                I->frame = saved;
                fail(I, where, "argument %d of '%s' has extent %lld in dimension %d, but %s is %lld", i + 1,
                     d->name, (long long)got, k + 1,
                     t->dims[k].kind == SIZE_VAR ? t->dims[k].var->name : "the declared extent",
                     (long long)want);
                I->frame = frame;
            }
        }
    }
    Value r = I->failed ? NONE : eval(I, d->body);
    if (!I->failed && d->result_type->kind == T_ARRAY) {
        for (int k = 0; k < d->result_type->rank; k++) {
            int64_t want = size_value(I, &d->result_type->dims[k]);
            if (want >= 0 && want != r.as.array->shape[k]) {
                fail(I, d->body->range, "'%s' returns extent %lld in dimension %d, but its result type says %lld",
                     d->name, (long long)r.as.array->shape[k], k + 1, (long long)want);
                break;
            }
        }
    }
    /* Clear the frame so that arrays are freed promptly. */
    for (int i = 0; i < d->slot_count; i++) {
        value_release(frame[i]);
        frame[i] = NONE;
    }
    I->frame = saved;
    if (I->failed) {
        value_release(r);
        return NONE;
    }
    return r;
}

static Value eval_args(Interp *I, Expr *const *exprs, int count, Value *out)
{
    for (int i = 0; i < count; i++) {
        out[i] = eval(I, exprs[i]);
        if (I->failed) {
            for (int j = 0; j < i; j++)
                value_release(out[j]);
            return NONE;
        }
    }
    return scalar_i(0);
}

static void release_all(Value *values, int count)
{
    for (int i = 0; i < count; i++)
        value_release(values[i]);
}

/* Elementwise arithmetic on one scalar kind. */
static Value arith(Interp *I, TokenKind op, TypeKind k, Value a, Value b)
{
    if (kind_is_float(k)) {
        double x = a.as.f, y = b.as.f, r;
        switch (op) {
        case TOK_PLUS: r = x + y; break;
        case TOK_MINUS: r = x - y; break;
        case TOK_STAR: r = x * y; break;
        case TOK_SLASH: r = x / y; break;
        default: r = k == T_F32 && !I->options.float64 ? fmodf((float)x, (float)y) : fmod(x, y); break;
        }
        return scalar_f(round_float(I, k, r));
    }
    uint64_t x = (uint64_t)a.as.i, y = (uint64_t)b.as.i;
    int64_t sx = a.as.i, sy = b.as.i;
    int bits = k == T_I32 ? 32 : k == T_U8 ? 8 : k == T_U16 ? 16 : 64;
    switch (op) {
    case TOK_PLUS: return scalar_i(wrap_int(k, (int64_t)(x + y)));
    case TOK_MINUS: return scalar_i(wrap_int(k, (int64_t)(x - y)));
    case TOK_STAR: return scalar_i(wrap_int(k, (int64_t)(x * y)));
    case TOK_SLASH:
        if (sy == 0)
            return scalar_i(0);
        if (sy == -1)
            return scalar_i(wrap_int(k, (int64_t)(0 - x)));
        return scalar_i(wrap_int(k, sx / sy));
    case TOK_PERCENT:
        if (sy == 0 || sy == -1)
            return scalar_i(0);
        return scalar_i(wrap_int(k, sx % sy));
    case TOK_AMP: return scalar_i(wrap_int(k, (int64_t)(x & y)));
    case TOK_PIPE: return scalar_i(wrap_int(k, (int64_t)(x | y)));
    case TOK_CARET: return scalar_i(wrap_int(k, (int64_t)(x ^ y)));
    case TOK_SHL: return scalar_i(wrap_int(k, (int64_t)(x << (y & (uint64_t)(bits - 1)))));
    case TOK_SHR: {
        unsigned s = (unsigned)(y & (uint64_t)(bits - 1));
        if (k == T_U8 || k == T_U16)
            return scalar_i((int64_t)(x >> s));
        /* Arithmetic shift, written without implementation-defined behaviour. */
        int64_t r = sx >= 0 ? (int64_t)(x >> s) : ~(int64_t)(~x >> s);
        return scalar_i(wrap_int(k, r));
    }
    default:
        return scalar_i(0);
    }
}

static Value component(const Value v, int k)
{
    return v.kind == VAL_VEC ? scalar_f(v.as.v[k]) : v;
}

/* Applies op to a and b of types ta, tb, either of which may be a
 * vector (the other then broadcast). */
static Value binary_values(Interp *I, TokenKind op, const Type *ta, const Type *tb, const Type *result, Value a,
                           Value b)
{
    if (result->kind != T_VEC)
        return arith(I, op, result->kind, a, b);
    Value r = {VAL_VEC, {0}};
    TypeKind base = result->base;
    for (int k = 0; k < result->width; k++) {
        Value x = ta->kind == T_VEC ? component(a, k) : a;
        Value y = tb->kind == T_VEC ? component(b, k) : b;
        if (!kind_is_float(base)) {
            if (ta->kind == T_VEC)
                x = scalar_i((int64_t)x.as.f);
            if (tb->kind == T_VEC)
                y = scalar_i((int64_t)y.as.f);
        }
        Value z = arith(I, op, base, x, y);
        r.as.v[k] = kind_is_float(base) ? z.as.f : (double)z.as.i;
    }
    return r;
}

static Value eval_binary(Interp *I, const Expr *e)
{
    TokenKind op = e->as.binary.op;
    const Expr *l = e->as.binary.left, *r = e->as.binary.right;
    if (op == TOK_ANDAND || op == TOK_OROR) {
        Value a = eval(I, l);
        if (I->failed)
            return NONE;
        if ((op == TOK_ANDAND) != (a.as.i != 0))
            return a;
        return eval(I, r);
    }
    Value a = eval(I, l);
    if (I->failed)
        return NONE;
    Value b = eval(I, r);
    if (I->failed)
        return NONE;
    const Type *ta = l->type;
    switch (op) {
    case TOK_EQ: case TOK_NE: case TOK_LT: case TOK_LE: case TOK_GT: case TOK_GE: {
        bool result;
        if (kind_is_float(ta->kind)) {
            double x = a.as.f, y = b.as.f;
            result = op == TOK_EQ ? x == y : op == TOK_NE ? x != y : op == TOK_LT ? x < y
                     : op == TOK_LE ? x <= y : op == TOK_GT ? x > y : x >= y;
        } else {
            int64_t x = a.as.i, y = b.as.i;
            result = op == TOK_EQ ? x == y : op == TOK_NE ? x != y : op == TOK_LT ? x < y
                     : op == TOK_LE ? x <= y : op == TOK_GT ? x > y : x >= y;
        }
        return scalar_i(result);
    }
    default:
        if (e->type->kind == T_BOOL)
            return scalar_i(op == TOK_AMP ? (a.as.i & b.as.i) : op == TOK_PIPE ? (a.as.i | b.as.i) : (a.as.i ^ b.as.i));
        return binary_values(I, op, ta, r->type, e->type, a, b);
    }
}

static Value eval_unary(Interp *I, const Expr *e)
{
    Value a = eval(I, e->as.unary.operand);
    if (I->failed)
        return NONE;
    const Type *t = e->type;
    switch (e->as.unary.op) {
    case TOK_NOT:
        return scalar_i(!a.as.i);
    case TOK_TILDE:
        return scalar_i(wrap_int(t->kind, ~a.as.i));
    default:
        if (t->kind == T_VEC) {
            for (int k = 0; k < t->width; k++)
                a.as.v[k] = kind_is_float(t->base) ? -a.as.v[k] : (double)wrap_int(t->base, -(int64_t)a.as.v[k]);
            return a;
        }
        if (kind_is_float(t->kind))
            return scalar_f(-a.as.f);
        return scalar_i(wrap_int(t->kind, (int64_t)(0 - (uint64_t)a.as.i)));
    }
}

/* A float built-in in the precision of its type: float functions for f32
 * (as compiled C and CUDA use), double ones in f64 and float64 mode. */
static double math1(const Interp *I, Builtin b, TypeKind k, double x)
{
    bool single = k == T_F32 && !I->options.float64;
    float f = (float)x;
    switch (b) {
    case BUILTIN_EXP: return single ? expf(f) : exp(x);
    case BUILTIN_EXP2: return single ? exp2f(f) : exp2(x);
    case BUILTIN_EXPM1: return single ? expm1f(f) : expm1(x);
    case BUILTIN_LOG: return single ? logf(f) : log(x);
    case BUILTIN_LOG2: return single ? log2f(f) : log2(x);
    case BUILTIN_LOG1P: return single ? log1pf(f) : log1p(x);
    case BUILTIN_SQRT: return single ? sqrtf(f) : sqrt(x);
    case BUILTIN_RSQRT: return single ? 1.0f / sqrtf(f) : 1.0 / sqrt(x);
    case BUILTIN_SIN: return single ? sinf(f) : sin(x);
    case BUILTIN_COS: return single ? cosf(f) : cos(x);
    case BUILTIN_TAN: return single ? tanf(f) : tan(x);
    case BUILTIN_ASIN: return single ? asinf(f) : asin(x);
    case BUILTIN_ACOS: return single ? acosf(f) : acos(x);
    case BUILTIN_ATAN: return single ? atanf(f) : atan(x);
    case BUILTIN_FLOOR: return floor(x);
    case BUILTIN_CEIL: return ceil(x);
    case BUILTIN_ROUND: return round(x);
    case BUILTIN_TRUNC: return trunc(x);
    case BUILTIN_ABS: return fabs(x);
    default: return NAN;
    }
}

static double math2(const Interp *I, Builtin b, TypeKind k, double x, double y)
{
    bool single = k == T_F32 && !I->options.float64;
    switch (b) {
    case BUILTIN_POW: return single ? powf((float)x, (float)y) : pow(x, y);
    case BUILTIN_ATAN2: return single ? atan2f((float)x, (float)y) : atan2(x, y);
    case BUILTIN_MIN: return fmin(x, y);
    case BUILTIN_MAX: return fmax(x, y);
    default: return NAN;
    }
}

static Value scalar_math(Interp *I, Builtin b, TypeKind k, Value *v, int n)
{
    if (!kind_is_float(k)) {
        int64_t x = v[0].as.i;
        switch (b) {
        case BUILTIN_ABS: return scalar_i(wrap_int(k, x < 0 ? (int64_t)(0 - (uint64_t)x) : x));
        case BUILTIN_MIN: return scalar_i(x < v[1].as.i ? x : v[1].as.i);
        case BUILTIN_MAX: return scalar_i(x > v[1].as.i ? x : v[1].as.i);
        case BUILTIN_CLAMP: {
            int64_t r = x < v[1].as.i ? v[1].as.i : x;
            return scalar_i(r > v[2].as.i ? v[2].as.i : r);
        }
        default: return scalar_i(0);
        }
    }
    double x = v[0].as.f, r;
    switch (b) {
    case BUILTIN_ISNAN: return scalar_i(isnan(x));
    case BUILTIN_ISINF: return scalar_i(isinf(x));
    case BUILTIN_ISFINITE: return scalar_i(isfinite(x));
    case BUILTIN_CLAMP: r = fmin(fmax(x, v[1].as.f), v[2].as.f); break;
    case BUILTIN_FMA:
        r = k == T_F32 && !I->options.float64 ? fmaf((float)x, (float)v[1].as.f, (float)v[2].as.f)
                                               : fma(x, v[1].as.f, v[2].as.f);
        break;
    case BUILTIN_MIX: {
        /* a + t (b - a), each step rounded */
        double d = round_float(I, k, v[1].as.f - x);
        r = round_float(I, k, x + round_float(I, k, v[2].as.f * d));
        break;
    }
    default:
        r = n == 2 ? math2(I, b, k, x, v[1].as.f) : math1(I, b, k, x);
    }
    return scalar_f(round_float(I, k, r));
}

static Value eval_math(Interp *I, const Expr *e, Builtin b, Value *v, int n)
{
    const Type *t0 = e->as.call.args[0]->type;
    if (b == BUILTIN_DOT || b == BUILTIN_LENGTH || b == BUILTIN_NORMALIZE) {
        TypeKind k = t0->base;
        const Value *w = b == BUILTIN_DOT ? &v[1] : &v[0];
        double s = 0;
        for (int i = 0; i < t0->width; i++)
            s = round_float(I, k, s + round_float(I, k, v[0].as.v[i] * w->as.v[i]));
        if (b == BUILTIN_DOT)
            return scalar_f(s);
        double len = math1(I, BUILTIN_SQRT, k, s);
        if (b == BUILTIN_LENGTH)
            return scalar_f(round_float(I, k, len));
        Value r = v[0];
        for (int i = 0; i < t0->width; i++)
            r.as.v[i] = round_float(I, k, v[0].as.v[i] / len);
        return r;
    }
    if (b == BUILTIN_CROSS) {
        TypeKind k = t0->base;
        const double *a = v[0].as.v, *c = v[1].as.v;
        Value r = {VAL_VEC, {0}};
        for (int i = 0; i < 3; i++) {
            int j = (i + 1) % 3, l = (i + 2) % 3;
            r.as.v[i] = round_float(I, k, round_float(I, k, a[j] * c[l]) - round_float(I, k, a[l] * c[j]));
        }
        return r;
    }
    if (t0->kind != T_VEC)
        return scalar_math(I, b, t0->kind, v, n);
    Value r = {VAL_VEC, {0}};
    TypeKind k = t0->base;
    for (int i = 0; i < t0->width; i++) {
        Value parts[3];
        for (int a = 0; a < n; a++) {
            const Type *ta = e->as.call.args[a]->type;
            parts[a] = ta->kind == T_VEC ? scalar_f(v[a].as.v[i]) : v[a];
            if (!kind_is_float(k))
                parts[a] = ta->kind == T_VEC ? scalar_i((int64_t)v[a].as.v[i]) : v[a];
        }
        Value z = scalar_math(I, b, k, parts, n);
        r.as.v[i] = kind_is_float(k) ? z.as.f : (double)z.as.i;
    }
    return r;
}

static Value eval_convert(Interp *I, const Expr *e, Value *v, int n)
{
    Type *to = e->as.call.convert_to;
    if (to->kind == T_RECORD) {
        TupleValue *t = tuple_new(n);
        for (int i = 0; i < n; i++)
            t->items[i] = v[i];
        return tuple_value(t);
    }
    if (to->kind == T_VEC) {
        Value r = {VAL_VEC, {0}};
        const Type *from = e->as.call.args[0]->type;
        for (int k = 0; k < to->width; k++) {
            Value s;
            TypeKind fk;
            if (n == 1 && from->kind == T_VEC) {
                fk = from->base;
                s = kind_is_float(fk) ? scalar_f(v[0].as.v[k]) : scalar_i((int64_t)v[0].as.v[k]);
            } else {
                Value src = n == 1 ? v[0] : v[k];
                fk = (n == 1 ? from : e->as.call.args[k]->type)->kind;
                s = src;
            }
            Value c = convert_scalar(I, fk, to->base, s);
            r.as.v[k] = kind_is_float(to->base) ? c.as.f : (double)c.as.i;
        }
        return r;
    }
    return convert_scalar(I, e->as.call.args[0]->type->kind, to->kind, v[0]);
}

/* Trilinear sample with voxel centres at integer coordinates: inside the
 * box [-0.5, n-0.5] on every axis the position is clamped to the outer
 * centres, outside it the value is 0.  k is the result's type (f32 or
 * f64), the precision of the weights and the blends. */
static double sample_volume(Interp *I, const Array *vol, const double *p, TypeKind k)
{
    int64_t n[3] = {vol->shape[2], vol->shape[1], vol->shape[0]}; /* x, y, z */
    int64_t i0[3], i1[3];
    double t[3];
    for (int a = 0; a < 3; a++) {
        double x = p[a];
        if (n[a] == 0 || !(x >= -0.5 && x <= (double)n[a] - 0.5))
            return 0.0;
        double c = fmin(fmax(x, 0.0), (double)(n[a] - 1));
        double f = floor(c);
        i0[a] = (int64_t)f;
        i1[a] = i0[a] + 1 < n[a] ? i0[a] + 1 : n[a] - 1;
        t[a] = round_float(I, k, c - f);
    }
    double corner[2][2][2];
    for (int z = 0; z < 2; z++)
        for (int y = 0; y < 2; y++)
            for (int x = 0; x < 2; x++) {
                int64_t idx = ((z ? i1[2] : i0[2]) * n[1] + (y ? i1[1] : i0[1])) * n[0] + (x ? i1[0] : i0[0]);
                Value v = element_get(vol, idx);
                corner[z][y][x] = round_float(I, k, vol->storage == STORE_U8 || vol->storage == STORE_U16
                                                        ? (double)v.as.i : v.as.f);
            }
#define LERP(a, b, w) round_float(I, k, (a) + round_float(I, k, (w) * round_float(I, k, (b) - (a))))
    double c00 = LERP(corner[0][0][0], corner[0][0][1], t[0]);
    double c01 = LERP(corner[0][1][0], corner[0][1][1], t[0]);
    double c10 = LERP(corner[1][0][0], corner[1][0][1], t[0]);
    double c11 = LERP(corner[1][1][0], corner[1][1][1], t[0]);
    double c0 = LERP(c00, c01, t[1]);
    double c1 = LERP(c10, c11, t[1]);
    return LERP(c0, c1, t[2]);
}

/* Linear interpolation in a 1-D table over [0, 1]; x is clamped, NaN
 * reads entry 0. */
static Value lookup_table(Interp *I, const Array *tab, double x, TypeKind k)
{
    int64_t n = tab->shape[0];
    if (n == 0) { /* an empty table reads 0, as the compiled targets' do */
        Value z;
        memset(&z, 0, sizeof z);
        z.kind = tab->components > 1 ? VAL_VEC : VAL_SCALAR;
        return z;
    }
    Value r = element_get(tab, 0);
    if (n <= 1)
        return r;
    double c = fmin(fmax(x, 0.0), 1.0);
    double pos = round_float(I, k, c * (double)(n - 1));
    double f = floor(pos);
    int64_t i0 = (int64_t)f, i1 = i0 + 1 < n ? i0 + 1 : n - 1;
    double w = round_float(I, k, pos - f);
    Value a = element_get(tab, i0), b = element_get(tab, i1);
    if (tab->components == 1)
        return scalar_f(LERP(a.as.f, b.as.f, w));
    for (int comp = 0; comp < tab->components; comp++)
        r.as.v[comp] = LERP(a.as.v[comp], b.as.v[comp], w);
    return r;
#undef LERP
}

static Value eval_map(Interp *I, const Expr *e)
{
    int n = e->as.call.count - 1;
    Expr *const *exprs = e->as.call.args + 1;
    const Type *f = e->as.call.args[0]->type;
    const Type *rt = e->type;
    Value arrays[8];
    int64_t outer[3] = {0, 0, 0};
    int outer_rank = 1;
    bool space = exprs[0]->type->kind == T_INDEX_SPACE;
    if (space) {
        const Expr *iota = exprs[0];
        outer_rank = iota->as.call.count;
        Value ext[3];
        eval_args(I, iota->as.call.args, outer_rank, ext);
        if (I->failed)
            return NONE;
        for (int d = 0; d < outer_rank; d++)
            outer[d] = ext[d].as.i < 0 ? 0 : ext[d].as.i;
        n = 0;
    } else {
        eval_args(I, exprs, n, arrays);
        if (I->failed)
            return NONE;
        outer[0] = arrays[0].as.array->shape[0];
        for (int i = 1; i < n; i++)
            if (arrays[i].as.array->shape[0] != outer[0]) {
                fail(I, exprs[i]->range, "map over arrays of different lengths: %lld and %lld",
                     (long long)outer[0], (long long)arrays[i].as.array->shape[0]);
                release_all(arrays, n);
                return NONE;
            }
    }
    int64_t total = 1;
    for (int d = 0; d < outer_rank; d++)
        total *= outer[d];
    int inner_rank = rt->rank - outer_rank;
    int64_t shape[3];
    for (int d = 0; d < outer_rank; d++)
        shape[d] = outer[d];
    Array *result = NULL;
    if (inner_rank == 0 || total == 0) {
        /* with no rows to look at, inner extents come from the type */
        for (int d = outer_rank; d < rt->rank; d++) {
            const Size *sz = &rt->dims[d];
            shape[d] = 0;
            if (sz->kind == SIZE_CONST)
                shape[d] = sz->value;
            else if (sz->kind == SIZE_VAR && I->frame[sz->var->slot].kind == VAL_SCALAR)
                shape[d] = I->frame[sz->var->slot].as.i < 0 ? 0 : I->frame[sz->var->slot].as.i;
        }
        result = checked_array_new(I, e->range, rt->elem, rt->rank, shape);
        if (!result) {
            release_all(arrays, n);
            return NONE;
        }
    }
    int64_t inner_count = 0;
    for (int64_t i = 0; i < total; i++) {
        if (!steps_ok(I, e->range))
            break;
        Value args[8];
        int argc;
        if (space) {
            argc = outer_rank;
            int64_t rest = i;
            for (int d = outer_rank - 1; d >= 0; d--) {
                args[d] = scalar_i(rest % outer[d]);
                rest /= outer[d];
            }
        } else {
            argc = n;
            for (int a = 0; a < n; a++)
                args[a] = outer_get(arrays[a].as.array, i);
        }
        Value r = apply(I, f, args, argc, e->range);
        release_all(args, argc);
        if (I->failed)
            break;
        if (inner_rank == 0) {
            element_set(result, i, r);
            continue;
        }
        Array *row = r.as.array;
        if (!result) {
            for (int d = 0; d < inner_rank; d++)
                shape[outer_rank + d] = row->shape[d];
            inner_count = row->count;
            result = checked_array_new(I, e->range, rt->elem, rt->rank, shape);
            if (!result) {
                value_release(r);
                break;
            }
        } else {
            for (int d = 0; d < inner_rank; d++)
                if (row->shape[d] != shape[outer_rank + d]) {
                    fail(I, e->as.call.args[0]->range,
                         "map's function returned rows of different shapes (extent %lld, then %lld)",
                         (long long)shape[outer_rank + d], (long long)row->shape[d]);
                    break;
                }
        }
        if (!I->failed)
            copy_elements(result, i * inner_count, row);
        value_release(r);
        if (I->failed)
            break;
    }
    release_all(arrays, n);
    if (I->failed) {
        if (result)
            value_release(array_value(result));
        return NONE;
    }
    return array_value(result);
}

static Value eval_reduce_scan(Interp *I, const Expr *e, Builtin b)
{
    const Type *f = e->as.call.args[0]->type;
    const Decl *op = f->function;
    Value xs = eval(I, e->as.call.args[1]);
    if (I->failed)
        return NONE;
    Value *saved = I->frame;
    I->frame = I->frames[op->index];
    Value acc = eval(I, op->neutral);
    I->frame = saved;
    if (I->failed) {
        value_release(xs);
        return NONE;
    }
    Array *a = xs.as.array;
    Array *out = NULL;
    if (b != BUILTIN_REDUCE) {
        out = checked_array_new(I, e->range, a->elem, 1, a->shape);
        if (!out) {
            value_release(xs);
            value_release(acc);
            return NONE;
        }
    }
    for (int64_t i = 0; i < a->count && !I->failed; i++) {
        if (b == BUILTIN_EXSCAN) {
            value_retain(acc);
            element_set(out, i, acc);
        }
        Value args[2] = {acc, element_get(a, i)};
        Value next = call_decl(I, op, args, 2, e->range);
        release_all(args, 2);
        acc = next;
        if (I->failed)
            break;
        if (b == BUILTIN_SCAN) {
            value_retain(acc);
            element_set(out, i, acc);
        }
    }
    value_release(xs);
    if (I->failed) {
        value_release(acc);
        if (out)
            value_release(array_value(out));
        return NONE;
    }
    if (b == BUILTIN_REDUCE)
        return acc;
    value_release(acc);
    return array_value(out);
}

/* ---- scatter, histograms, filters and sorts ---- */

/* A copy of the rank-1 array a (for scatter's result). */
static Array *array_copy(Interp *I, Range where, const Array *a)
{
    Array *out = checked_array_new(I, where, a->elem, 1, a->shape);
    if (out)
        copy_elements(out, 0, a);
    return out;
}

/* The keys' order: integers by value; floats by value with -0 before +0
 * and every NaN after every number (NaNs equal to each other). */
static int key_compare(const Array *a, int64_t i, int64_t j)
{
    Value x = element_get(a, i), y = element_get(a, j);
    if (!kind_is_float(a->elem->kind))
        return (x.as.i > y.as.i) - (x.as.i < y.as.i);
    double p = x.as.f, q = y.as.f;
    if (isnan(p) || isnan(q))
        return isnan(p) - isnan(q);
    if (p != q)
        return p < q ? -1 : 1;
    return p == 0 ? (signbit(q) != 0) - (signbit(p) != 0) : 0;
}

/* order[0..n) sorted stably by the keys (a merge sort: the positions of
 * equal keys keep their order). */
static bool stable_order(const Array *keys, int64_t *order, int64_t n)
{
    int64_t *tmp = malloc(sizeof(int64_t) * (size_t)(n ? n : 1));
    if (!tmp)
        return false;
    for (int64_t i = 0; i < n; i++)
        order[i] = i;
    for (int64_t width = 1; width < n; width *= 2) {
        for (int64_t lo = 0; lo < n; lo += 2 * width) {
            int64_t mid = lo + width < n ? lo + width : n, hi = lo + 2 * width < n ? lo + 2 * width : n;
            int64_t a = lo, b = mid, k = lo;
            while (a < mid && b < hi)
                tmp[k++] = key_compare(keys, order[b], order[a]) < 0 ? order[b++] : order[a++];
            while (a < mid)
                tmp[k++] = order[a++];
            while (b < hi)
                tmp[k++] = order[b++];
        }
        memcpy(order, tmp, sizeof(int64_t) * (size_t)n);
    }
    free(tmp);
    return true;
}

/* The elements of src at order[0..n), as a new array. */
static Array *gathered(Interp *I, Range where, const Array *src, const int64_t *order, int64_t n)
{
    Array *out = checked_array_new(I, where, src->elem, 1, &n);
    for (int64_t i = 0; out && i < n; i++)
        element_set(out, i, element_get(src, order[i]));
    return out;
}

/* The tuple (a, b), taking both. */
static Value pair_value(Value a, Value b)
{
    TupleValue *t = tuple_new(2);
    t->items[0] = a;
    t->items[1] = b;
    return tuple_value(t);
}

static Value eval_toolbox(Interp *I, const Expr *e, Builtin b)
{
    Expr *const *args = e->as.call.args;
    if (b == BUILTIN_SCATTER || b == BUILTIN_REDUCE_BY_INDEX) {
        /* dest, then (reduce_by_index) the operator, indices and values */
        bool hist = b == BUILTIN_REDUCE_BY_INDEX;
        Value v[3];
        v[0] = eval(I, args[0]);
        if (I->failed)
            return NONE;
        v[1] = eval(I, args[1 + hist]);
        if (I->failed) {
            value_release(v[0]);
            return NONE;
        }
        v[2] = eval(I, args[2 + hist]);
        if (I->failed) {
            release_all(v, 2);
            return NONE;
        }
        const Array *dest = v[0].as.array, *idx = v[1].as.array, *vals = v[2].as.array;
        const Decl *op = hist ? args[1]->type->function : NULL;
        Array *out = NULL;
        if (idx->count != vals->count)
            fail(I, args[2 + hist]->range, "%s's indices and values differ in length: %lld and %lld",
                 builtin_name(b), (long long)idx->count, (long long)vals->count);
        else
            out = array_copy(I, e->range, dest);
        for (int64_t i = 0; out && i < idx->count && !I->failed; i++) {
            int64_t j = element_get(idx, i).as.i;
            if (j < 0 || j >= dest->count) {
                if (I->options.debug)
                    fail(I, args[1 + hist]->range,
                         "%s: index %lld at position %lld is outside the destination's 0 to %lld",
                         builtin_name(b), (long long)j, (long long)i, (long long)dest->count - 1);
                continue; /* dropped */
            }
            Value x = element_get(vals, i);
            if (hist) {
                Value pair[2] = {element_get(out, j), x};
                x = call_decl(I, op, pair, 2, e->range);
                release_all(pair, 2);
                if (I->failed)
                    break;
            }
            element_set(out, j, x);
        }
        release_all(v, 3);
        if (I->failed) {
            if (out)
                value_release(array_value(out));
            return NONE;
        }
        return array_value(out);
    }
    if (b == BUILTIN_FILTER || b == BUILTIN_PARTITION) {
        Value xs = eval(I, args[1]);
        if (I->failed)
            return NONE;
        const Type *f = args[0]->type;
        const Array *a = xs.as.array;
        int64_t *order = malloc(sizeof(int64_t) * (size_t)(a->count ? a->count : 1));
        if (!order) {
            value_release(xs);
            fail(I, e->range, "out of memory for %s of %lld elements", builtin_name(b), (long long)a->count);
            return NONE;
        }
        /* the kept positions in order, then (partition) the others in order */
        int64_t kept = 0, other = a->count;
        for (int64_t i = 0; i < a->count && !I->failed; i++) {
            Value x = element_get(a, i);
            Value keep = apply(I, f, &x, 1, e->range);
            value_release(x);
            if (I->failed)
                break;
            if (keep.as.i)
                order[kept++] = i;
            else
                order[--other] = i;
        }
        Array *out = NULL;
        if (!I->failed) {
            /* the others were placed from the end: put them back in order */
            for (int64_t lo = kept, hi = a->count - 1; lo < hi; lo++, hi--) {
                int64_t t = order[lo];
                order[lo] = order[hi];
                order[hi] = t;
            }
            out = gathered(I, e->range, a, order, b == BUILTIN_FILTER ? kept : a->count);
        }
        free(order);
        value_release(xs);
        if (!out)
            return NONE;
        return b == BUILTIN_FILTER ? array_value(out) : pair_value(array_value(out), scalar_i(kept));
    }
    /* sort, sort_by_key */
    Value keys = eval(I, args[0]);
    if (I->failed)
        return NONE;
    Value vals = NONE;
    if (b == BUILTIN_SORT_BY_KEY) {
        vals = eval(I, args[1]);
        if (I->failed) {
            value_release(keys);
            return NONE;
        }
    }
    const Array *k = keys.as.array;
    int64_t n = k->count;
    int64_t *order = malloc(sizeof(int64_t) * (size_t)(n ? n : 1));
    if (b == BUILTIN_SORT_BY_KEY && vals.as.array->count != n)
        fail(I, args[1]->range, "sort_by_key's keys and values differ in length: %lld and %lld", (long long)n,
             (long long)vals.as.array->count);
    else if (!order || !stable_order(k, order, n))
        fail(I, e->range, "out of memory for %s of %lld elements", builtin_name(b), (long long)n);
    Array *sk = I->failed ? NULL : gathered(I, e->range, k, order, n);
    Array *sv = sk && b == BUILTIN_SORT_BY_KEY ? gathered(I, e->range, vals.as.array, order, n) : NULL;
    free(order);
    value_release(keys);
    value_release(vals);
    if (I->failed) {
        if (sk)
            value_release(array_value(sk));
        return NONE;
    }
    return b == BUILTIN_SORT ? array_value(sk) : pair_value(array_value(sk), array_value(sv));
}

static Value eval_call(Interp *I, const Expr *e)
{
    Builtin b = e->as.call.builtin;
    int n = e->as.call.count;
    if (b == BUILTIN_MAP)
        return eval_map(I, e);
    if (b == BUILTIN_REDUCE || b == BUILTIN_SCAN || b == BUILTIN_EXSCAN)
        return eval_reduce_scan(I, e, b);
    if (b >= BUILTIN_SCATTER && b <= BUILTIN_SORT_BY_KEY)
        return eval_toolbox(I, e, b);
    Value v[64];
    eval_args(I, e->as.call.args, n, v);
    if (I->failed)
        return NONE;
    Value r = NONE;
    switch (b) {
    case BUILTIN_NONE: {
        const Expr *callee = e->as.call.callee;
        const Type *f = callee->type;
        if (f && f->kind == T_FUNC && f->lambda && !f->function) {
            /* a let-bound lambda */
            r = apply(I, f, v, n, e->range);
        } else {
            r = call_decl(I, callee->as.name.decl, v, n, e->range);
        }
        break;
    }
    case BUILTIN_CONVERT:
        return eval_convert(I, e, v, n); /* takes ownership of v */
    case BUILTIN_IOTA: {
        int64_t len = v[0].as.i < 0 ? 0 : v[0].as.i;
        Array *a = checked_array_new(I, e->range, TYPE_I32, 1, &len);
        if (a) {
            for (int64_t i = 0; i < len; i++)
                ((int32_t *)a->data)[i] = (int32_t)i;
            r = array_value(a);
        }
        break;
    }
    case BUILTIN_REPLICATE: {
        int64_t shape[3] = {v[0].as.i < 0 ? 0 : v[0].as.i};
        if (v[1].kind == VAL_ARRAY) {
            Array *src = v[1].as.array;
            for (int d = 0; d < src->rank; d++)
                shape[d + 1] = src->shape[d];
            Array *a = checked_array_new(I, e->range, e->type->elem, e->type->rank, shape);
            if (a) {
                for (int64_t i = 0; i < shape[0]; i++)
                    copy_elements(a, i * src->count, src);
                r = array_value(a);
            }
        } else {
            Array *a = checked_array_new(I, e->range, e->type->elem, 1, shape);
            if (a) {
                for (int64_t i = 0; i < shape[0]; i++) {
                    value_retain(v[1]);
                    element_set(a, i, v[1]);
                }
                r = array_value(a);
            }
        }
        break;
    }
    case BUILTIN_LEN:
        r = scalar_i(v[0].as.array->shape[0]);
        break;
    case BUILTIN_SAMPLE:
        I->samples++;
        r = scalar_f(sample_volume(I, v[0].as.array, v[1].as.v, e->type->kind));
        break;
    case BUILTIN_LOOKUP:
        r = lookup_table(I, v[0].as.array, v[1].as.f, e->as.call.args[1]->type->kind);
        break;
    default:
        r = eval_math(I, e, b, v, n);
        break;
    }
    release_all(v, n);
    return r;
}

static Value eval_index(Interp *I, const Expr *e)
{
    Value base = eval(I, e->as.index.base);
    if (I->failed)
        return NONE;
    Value idx = eval(I, e->as.index.index);
    if (I->failed) {
        value_release(base);
        return NONE;
    }
    Array *a = base.as.array;
    int64_t n = a->shape[0], i = idx.as.i;
    if (i < 0 || i >= n) {
        if (n == 0) { /* every index is out of range (and the compiled targets do not keep which) */
            fail(I, e->as.index.index->range, "index into an empty array (extent 0)");
            value_release(base);
            return NONE;
        }
        if (I->options.debug) {
            fail(I, e->as.index.index->range, "index %lld is out of range for extent %lld", (long long)i,
                 (long long)n);
            value_release(base);
            return NONE;
        }
        i = i < 0 ? 0 : n - 1; /* release mode clamps */
    }
    Value r = outer_get(a, i);
    value_release(base);
    return r;
}

static Value eval_array_literal(Interp *I, const Expr *e)
{
    int n = e->as.list.count;
    const Type *t = e->type;
    int64_t shape[3] = {n};
    Array *a = NULL;
    int64_t per = 0;
    for (int i = 0; i < n; i++) {
        Value v = eval(I, e->as.list.items[i]);
        if (I->failed)
            break;
        if (!a) {
            if (v.kind == VAL_ARRAY)
                for (int d = 0; d < v.as.array->rank; d++)
                    shape[d + 1] = v.as.array->shape[d];
            a = checked_array_new(I, e->range, t->elem, t->rank, shape);
            if (!a) {
                value_release(v);
                return NONE;
            }
            per = v.kind == VAL_ARRAY ? v.as.array->count : 1;
        }
        if (v.kind == VAL_ARRAY) {
            if (v.as.array->count != per) {
                fail(I, e->as.list.items[i]->range, "rows of an array literal differ in length");
                value_release(v);
                break;
            }
            copy_elements(a, i * per, v.as.array);
            value_release(v);
        } else {
            element_set(a, i, v);
        }
    }
    if (I->failed) {
        if (a)
            value_release(array_value(a));
        return NONE;
    }
    if (!a)
        a = checked_array_new(I, e->range, t->elem, t->rank, shape);
    return a ? array_value(a) : NONE;
}

static Value constant_value(Interp *I, const Decl *d)
{
    int index = d->index;
    if (!I->constant_ready[index]) {
        Value *saved = I->frame;
        I->frame = I->frames[index];
        Value v = eval(I, d->body);
        I->frame = saved;
        if (I->failed)
            return NONE;
        I->constants[index] = v;
        I->constant_ready[index] = true;
    }
    value_retain(I->constants[index]);
    return I->constants[index];
}

static Value eval(Interp *I, const Expr *e)
{
    if (!steps_ok(I, e->range))
        return NONE;
    switch (e->kind) {
    case E_INT:
        if (kind_is_float(e->type->kind))
            return scalar_f(round_float(I, e->type->kind, (double)e->as.int_lit.value));
        return scalar_i(wrap_int(e->type->kind, (int64_t)e->as.int_lit.value));
    case E_FLOAT:
        return scalar_f(round_float(I, e->type->kind, e->as.float_lit.value));
    case E_BOOL:
        return scalar_i(e->as.bool_lit);
    case E_NAME: {
        if (e->as.name.binding) {
            Value v = I->frame[e->as.name.binding->slot];
            value_retain(v);
            return v;
        }
        const Decl *d = e->as.name.decl;
        if (d && d->kind == DECL_CONST)
            return constant_value(I, d);
        Value v = {VAL_FUNC, {0}};
        v.as.function = d;
        return v;
    }
    case E_UNARY:
        return eval_unary(I, e);
    case E_BINARY:
        return eval_binary(I, e);
    case E_CALL:
        return eval_call(I, e);
    case E_INDEX:
        return eval_index(I, e);
    case E_FIELD: {
        Value base = eval(I, e->as.field.base);
        if (I->failed)
            return NONE;
        int k = e->as.field.position;
        if (base.kind == VAL_VEC) {
            const Type *bt = e->as.field.base->type;
            return kind_is_float(bt->base) ? scalar_f(base.as.v[k]) : scalar_i((int64_t)base.as.v[k]);
        }
        Value r = base.as.tuple->items[k];
        value_retain(r);
        value_release(base);
        return r;
    }
    case E_TUPLE: {
        int n = e->as.list.count;
        TupleValue *t = tuple_new(n);
        for (int i = 0; i < n; i++) {
            t->items[i] = eval(I, e->as.list.items[i]);
            if (I->failed) {
                value_release(tuple_value(t));
                return NONE;
            }
        }
        return tuple_value(t);
    }
    case E_ARRAY_LIT:
        return eval_array_literal(I, e);
    case E_IF: {
        Value c = eval(I, e->as.if_.cond);
        if (I->failed)
            return NONE;
        return eval(I, c.as.i ? e->as.if_.then_branch : e->as.if_.else_branch);
    }
    case E_LAMBDA: {
        Value v = {VAL_FUNC, {0}};
        v.as.lambda = e;
        return v;
    }
    case E_BLOCK:
        for (int i = 0; i < e->as.block.count; i++) {
            Value v = eval(I, e->as.block.values[i]);
            if (I->failed)
                return NONE;
            bind_pattern(I, e->as.block.patterns[i], v);
        }
        return eval(I, e->as.block.result);
    case E_LOOP: {
        Value state = eval(I, e->as.loop.init);
        if (I->failed)
            return NONE;
        Value count = eval(I, e->as.loop.count);
        if (I->failed) {
            value_release(state);
            return NONE;
        }
        for (int64_t i = 0; i < count.as.i; i++) {
            bind_pattern(I, e->as.loop.state, state);
            set_slot(I, e->as.loop.index, scalar_i(i));
            state = eval(I, e->as.loop.body);
            if (I->failed)
                return NONE;
            if (state.kind == VAL_ARRAY && e->type->kind == T_ARRAY) {
                for (int d = 0; d < e->type->rank; d++) {
                    int64_t want = size_value(I, &e->type->dims[d]);
                    if (want >= 0 && state.as.array->shape[d] != want) {
                        fail(I, e->as.loop.body->range, "the loop body changed the state's extent from %lld to %lld",
                             (long long)want, (long long)state.as.array->shape[d]);
                        value_release(state);
                        return NONE;
                    }
                }
            }
        }
        return state;
    }
    case E_WILDCARD:
        break;
    }
    fail(I, e->range, "internal error: cannot evaluate this expression");
    return NONE;
}

/* ---- public ---- */

Interp *interp_new(const Program *program, const Source *source, InterpOptions options)
{
    Interp *I = calloc(1, sizeof *I);
    if (!I)
        dsl_out_of_memory();
    I->program = program;
    I->source = source;
    I->options = options;
    int n = program->count;
    I->frames = calloc((size_t)n + 1, sizeof(Value *));
    I->constants = calloc((size_t)n + 1, sizeof(Value));
    I->constant_ready = calloc((size_t)n + 1, sizeof(bool));
    if (!I->frames || !I->constants || !I->constant_ready)
        dsl_out_of_memory();
    for (int i = 0; i < n; i++) {
        I->frames[i] = calloc((size_t)program->decls[i]->slot_count + 1, sizeof(Value));
        if (!I->frames[i])
            dsl_out_of_memory();
    }
    return I;
}

void interp_free(Interp *I)
{
    if (!I)
        return;
    for (int i = 0; i < I->program->count; i++) {
        for (int s = 0; s < I->program->decls[i]->slot_count; s++)
            value_release(I->frames[i][s]);
        free(I->frames[i]);
        if (I->constant_ready[i])
            value_release(I->constants[i]);
    }
    free(I->frames);
    free(I->constants);
    free(I->constant_ready);
    free(I);
}

bool interp_run(Interp *I, const Decl *entry, const Value *args, Value *result)
{
    I->failed = false;
    I->error[0] = 0;
    Value copy[64];
    int n = entry->param_count < 64 ? entry->param_count : 64;
    for (int i = 0; i < n; i++)
        copy[i] = args[i];
    Value r = call_decl(I, entry, copy, n, entry->name_range);
    if (I->failed)
        return false;
    *result = r;
    return true;
}

bool interp_neutral(Interp *I, const Decl *op, Value *result)
{
    I->failed = false;
    I->error[0] = 0;
    Value *saved = I->frame;
    I->frame = I->frames[op->index];
    *result = eval(I, op->neutral);
    I->frame = saved;
    return !I->failed;
}

const char *interp_error(const Interp *I) { return I->error; }
int64_t interp_steps(const Interp *I) { return I->steps; }
int64_t interp_samples(const Interp *I) { return I->samples; }

/* ---- printing ---- */

static void print_scalar(FILE *out, TypeKind k, Value v, bool float64)
{
    switch (k) {
    case T_BOOL: fputs(v.as.i ? "true" : "false", out); break;
    case T_F16: fprintf(out, "%.5g", v.as.f); break;
    case T_F32: fprintf(out, float64 ? "%.17g" : "%.9g", v.as.f); break;
    case T_F64: fprintf(out, "%.17g", v.as.f); break;
    default: fprintf(out, "%lld", (long long)v.as.i); break;
    }
}

static void print_array(FILE *out, const Array *a, int dim, int64_t offset, bool float64)
{
    if (dim >= 3)
        return; /* arrays have rank 1 to 3 */
    fputc('[', out);
    int64_t per = 1;
    for (int d = dim + 1; d < a->rank && d < 3; d++)
        per *= a->shape[d];
    for (int64_t i = 0; i < a->shape[dim]; i++) {
        if (i)
            fputs(", ", out);
        if (dim + 1 < a->rank) {
            print_array(out, a, dim + 1, offset + i * per, float64);
        } else {
            Value v = element_get(a, offset + i);
            value_print(out, a->elem, v, float64);
            value_release(v);
        }
    }
    fputc(']', out);
}

void value_print(FILE *out, const Type *t, Value v, bool float64)
{
    switch (t->kind) {
    case T_VEC:
        fputc('(', out);
        for (int k = 0; k < t->width; k++) {
            if (k)
                fputs(", ", out);
            Value s = kind_is_float(t->base) ? scalar_f(v.as.v[k]) : scalar_i((int64_t)v.as.v[k]);
            print_scalar(out, t->base, s, float64);
        }
        fputc(')', out);
        break;
    case T_TUPLE:
    case T_RECORD:
        if (t->kind == T_RECORD)
            fputs(t->name, out);
        fputc('(', out);
        for (int k = 0; k < t->count; k++) {
            if (k)
                fputs(", ", out);
            value_print(out, t->fields[k], v.as.tuple->items[k], float64);
        }
        fputc(')', out);
        break;
    case T_ARRAY:
        print_array(out, v.as.array, 0, 0, float64);
        break;
    default:
        print_scalar(out, t->kind, v, float64);
    }
}
