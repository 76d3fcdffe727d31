/* values.c: dpp_value, the API's values, and what the targets make of
 * them: the constructors of dpp.h, results read from memory laid out as
 * the generated C lays it out (build_result), and values to and from the
 * reference interpreter's (to_interp, from_interp).  api.c checks and
 * binds them; nothing here runs a program.
 */
#include "runtime.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* ---- values ---- */

dpp_value dpp_int(dpp_dtype dtype, int64_t v)
{
    dpp_value x = {.kind = DPP_VALUE_SCALAR, .dtype = dtype, .width = 1};
    x.i[0] = v;
    x.f[0] = (double)v;
    return x;
}

/* v rounded to dtype's precision, so that a float32 scalar holds exactly
 * the float the kernels receive, in a float32 run and in a float64 one
 * alike.  The store through volatile is a rounding no optimiser may drop
 * (GCC 12's SLP vectoriser dropped a plain (float) cast of doubles put
 * back into doubles). */
double dpp_round_to(dpp_dtype dtype, double v)
{
    if (dtype == DPP_F32) {
        volatile float f = (float)v;
        return f;
    }
    if (dtype == DPP_F16)
        return f16_to_double(f16_from_double(v));
    return v;
}

dpp_value dpp_float(dpp_dtype dtype, double v)
{
    dpp_value x = {.kind = DPP_VALUE_SCALAR, .dtype = dtype, .width = 1};
    x.f[0] = dpp_round_to(dtype, v);
    /* the integer view, for a float given where an integer is wanted; 0 for
     * what no int64 holds (a cast of those is undefined) */
    x.i[0] = x.f[0] > -9.2e18 && x.f[0] < 9.2e18 ? (int64_t)x.f[0] : 0;
    return x;
}

dpp_value dpp_array(const dpp_npy *a)
{
    dpp_value x = {.kind = DPP_VALUE_ARRAY};
    x.array = *a;
    return x;
}

void dpp_value_free(dpp_value *v)
{
    if (!v)
        return;
    if (v->kind == DPP_VALUE_ARRAY)
        free(v->array.data);
    if (v->kind == DPP_VALUE_TUPLE) {
        for (int i = 0; i < v->count; i++)
            dpp_value_free(&v->items[i]);
        free(v->items);
    }
    memset(v, 0, sizeof *v);
}

int dpp_dtype_of_kind(int type_kind, dpp_dtype *out)
{
    TypeKind k = (TypeKind)type_kind;
    static const struct { TypeKind k; dpp_dtype d; } map[] = {
        {T_BOOL, DPP_BOOL}, {T_U8, DPP_U8}, {T_U16, DPP_U16}, {T_F16, DPP_F16},
        {T_I32, DPP_I32}, {T_I64, DPP_I64}, {T_F32, DPP_F32}, {T_F64, DPP_F64},
    };
    for (size_t i = 0; i < sizeof map / sizeof map[0]; i++)
        if (map[i].k == k) {
            *out = map[i].d;
            return true;
        }
    return false;
}

/* A tuple whose fields are all one scalar type lies in memory as an array
 * of that type: the field type, with *count the fields; NULL otherwise. */
const Type *uniform_tuple(const Type *t, int64_t *count)
{
    dpp_dtype d;
    if (t->kind != T_TUPLE || t->count < 1 || !dpp_dtype_of_kind(t->fields[0]->kind, &d))
        return NULL;
    for (int i = 1; i < t->count; i++)
        if (t->fields[i]->kind != t->fields[0]->kind)
            return NULL;
    *count = t->count;
    return t->fields[0];
}

/* ---- results from memory laid out as the generated C lays it out ---- */

static size_t align_up(size_t x, size_t a) { return (x + a - 1) / a * a; }

static void read_scalar(const Type *t, const char *p, dpp_value *v)
{
    const Type *s = t->kind == T_VEC ? type_scalar(t->base) : t;
    int width = t->kind == T_VEC ? t->width : 1;
    *v = (dpp_value){.kind = DPP_VALUE_SCALAR, .width = width};
    dpp_dtype_of_kind(s->kind, &v->dtype);
    size_t size = ir_type_size(s);
    for (int k = 0; k < width; k++, p += size) {
        switch (s->kind) {
        case T_BOOL: case T_U8: v->i[k] = *(const uint8_t *)p; break;
        case T_U16: v->i[k] = *(const uint16_t *)p; break;
        case T_F16: v->f[k] = f16_to_double(*(const uint16_t *)p); break;
        case T_I32: v->i[k] = *(const int32_t *)p; break;
        case T_I64: v->i[k] = *(const int64_t *)p; break;
        case T_F32: v->f[k] = *(const float *)p; break;
        case T_F64: v->f[k] = *(const double *)p; break;
        default: break;
        }
        if (kind_is_float(s->kind))
            v->i[k] = 0;
        else
            v->f[k] = (double)v->i[k];
    }
}

/* *v as a tuple of count values, zeroed; false (and no items) when memory runs out. */
static bool new_tuple(dpp_value *v, int count)
{
    *v = (dpp_value){.kind = DPP_VALUE_TUPLE, .count = count};
    if (!(v->items = calloc((size_t)count, sizeof(dpp_value))))
        v->count = 0;
    return v->items != NULL;
}

/* A scalar, vector, tuple or record value at p. */
static bool read_struct(const Type *t, const char *p, dpp_value *v)
{
    if (t->kind != T_TUPLE && t->kind != T_RECORD) {
        read_scalar(t, p, v);
        return true;
    }
    if (!new_tuple(v, t->count))
        return false;
    size_t off = 0;
    for (int i = 0; i < t->count; i++) {
        off = align_up(off, ir_type_align(t->fields[i]));
        if (!read_struct(t->fields[i], p + off, &v->items[i]))
            return false;
        off += ir_type_size(t->fields[i]);
    }
    return true;
}

/* A struct-of-arrays view of an array of elements of type t stored with
 * stride bytes per element starting at offset. */
static bool read_array(const Type *t, const char *data, int64_t count, size_t stride, size_t offset, int rank,
                       const int64_t *shape, dpp_value *v)
{
    if (t->kind == T_TUPLE || t->kind == T_RECORD) {
        if (!new_tuple(v, t->count))
            return false;
        size_t off = 0;
        for (int i = 0; i < t->count; i++) {
            off = align_up(off, ir_type_align(t->fields[i]));
            if (!read_array(t->fields[i], data, count, stride, offset + off, rank, shape, &v->items[i]))
                return false;
            off += ir_type_size(t->fields[i]);
        }
        return true;
    }
    *v = (dpp_value){.kind = DPP_VALUE_ARRAY};
    const Type *s = t->kind == T_VEC ? type_scalar(t->base) : t;
    int width = t->kind == T_VEC ? t->width : 1;
    dpp_dtype_of_kind(s->kind, &v->array.dtype);
    v->array.ndim = rank + (width > 1);
    for (int d = 0; d < rank; d++)
        v->array.shape[d] = shape[d];
    if (width > 1)
        v->array.shape[rank] = width;
    v->array.count = count * width;
    size_t es = ir_type_size(t);
    v->array.data = malloc(count * es > 0 ? (size_t)count * es : 1);
    if (!v->array.data)
        return false;
    for (int64_t i = 0; i < count; i++)
        memcpy((char *)v->array.data + (size_t)i * es, data + (size_t)i * stride + offset, es);
    return true;
}

bool build_result(const IrProgram *ir, const Type *t, void **outputs, int *next, const HostValue *hosts,
                  dpp_value *v, bool *preset, bool *oom)
{
    *v = (dpp_value){0};
    if (*next >= ir->noutputs)
        return false;
    const IrNode *n = ir->outputs[*next];
    bool matches = t->kind == T_ARRAY ? n->naxes == t->rank : n->naxes == 0 && type_equal(t, n->elem);
    if (!matches && t->kind == T_TUPLE) {
        if (!new_tuple(v, t->count))
            return !(*oom = true);
        for (int i = 0; i < t->count; i++)
            if (!build_result(ir, t->fields[i], outputs, next, hosts, &v->items[i], preset, oom))
                return false;
        return true;
    }
    (*next)++;
    const char *data = outputs[*next - 1];
    if (t->kind != T_ARRAY)
        return read_struct(t, data, v) || !(*oom = true);
    int64_t shape[8], count = 1;
    for (int d = 0; d < n->naxes; d++) {
        shape[d] = ir_axis_extent(ir, n->axes[d], hosts);
        count *= shape[d];
    }
    if (preset && preset[*next - 1]) {
        /* written into the caller's array: only its shape here */
        *v = (dpp_value){.kind = DPP_VALUE_ARRAY};
        v->array.ndim = n->naxes;
        for (int d = 0; d < n->naxes; d++)
            v->array.shape[d] = shape[d];
        v->array.count = count;
        return true;
    }
    return read_array(t->elem, data, count, ir_type_size(t->elem), 0, n->naxes, shape, v) || !(*oom = true);
}

/* ---- the interpreter target ---- */

dpp_status to_interp(dpp_context *c, Interp *I, const Type *t, const dpp_value *a, bool float64, Value *out)
{
    if (t->kind == T_ARRAY) {
        Array *arr = array_new(I, t->elem, t->rank, a->array.shape);
        if (!arr)
            return runtime_fail(c, DPP_ERROR_MEMORY, "out of memory for an argument");
        size_t es = dpp_dtype_size(a->array.dtype);
        if (float64 && a->array.dtype == DPP_F32) {
            for (int64_t i = 0; i < a->array.count; i++)
                ((double *)arr->data)[i] = ((const float *)a->array.data)[i];
        } else if (a->array.count > 0) { /* an empty array's data may be NULL */
            memcpy(arr->data, a->array.data, (size_t)a->array.count * es);
        }
        out->kind = VAL_ARRAY;
        out->as.array = arr;
        return DPP_OK;
    }
    if (t->kind == T_TUPLE || t->kind == T_RECORD) { /* a value checked against t (dpp_apply_op) */
        *out = value_tuple_new(t->count);
        for (int i = 0; i < t->count; i++) {
            dpp_status st = to_interp(c, I, t->fields[i], &a->items[i], float64, &out->as.tuple->items[i]);
            if (st != DPP_OK)
                return st;
        }
        return DPP_OK;
    }
    if (t->kind == T_VEC) {
        out->kind = VAL_VEC;
        for (int k = 0; k < t->width; k++)
            out->as.v[k] = kind_is_float(t->base) ? a->f[k] : (double)a->i[k];
        return DPP_OK;
    }
    out->kind = VAL_SCALAR;
    if (kind_is_float(t->kind))
        out->as.f = a->f[0];
    else
        out->as.i = a->i[0];
    return DPP_OK;
}

static void from_interp_array(const Type *elem, const Array *a, int field_path_len, const int *field_path,
                              dpp_value *v);

void from_interp(const Type *t, Value x, bool float64, dpp_value *v)
{
    switch (t->kind) {
    case T_ARRAY: {
        int path[1] = {0};
        from_interp_array(t->elem, x.as.array, 0, path, v);
        (void)float64;
        return;
    }
    case T_TUPLE: case T_RECORD:
        *v = (dpp_value){.kind = DPP_VALUE_TUPLE, .count = t->count};
        v->items = calloc((size_t)t->count, sizeof(dpp_value));
        for (int i = 0; i < t->count; i++)
            from_interp(t->fields[i], x.as.tuple->items[i], float64, &v->items[i]);
        return;
    case T_VEC:
        *v = (dpp_value){.kind = DPP_VALUE_SCALAR, .width = t->width};
        dpp_dtype_of_kind(t->base, &v->dtype);
        for (int k = 0; k < t->width; k++) {
            v->f[k] = x.as.v[k];
            v->i[k] = (int64_t)x.as.v[k];
        }
        return;
    default:
        *v = (dpp_value){.kind = DPP_VALUE_SCALAR, .width = 1};
        dpp_dtype_of_kind(t->kind, &v->dtype);
        if (kind_is_float(t->kind))
            v->f[0] = x.as.f;
        else {
            v->i[0] = x.as.i;
            v->f[0] = (double)x.as.i;
        }
    }
}

/* An array of tuples becomes a tuple of arrays, recursively. */
static Value field_at(Value v, int depth, const int *path)
{
    for (int d = 0; d < depth; d++)
        v = v.as.tuple->items[path[d]];
    return v;
}

static void from_interp_array(const Type *elem, const Array *a, int depth, const int *path, dpp_value *v)
{
    if (elem->kind == T_TUPLE || elem->kind == T_RECORD) {
        *v = (dpp_value){.kind = DPP_VALUE_TUPLE, .count = elem->count};
        v->items = calloc((size_t)elem->count, sizeof(dpp_value));
        int sub[16];
        for (int d = 0; d < depth && d < 15; d++)
            sub[d] = path[d];
        for (int i = 0; i < elem->count; i++) {
            sub[depth] = i;
            from_interp_array(elem->fields[i], a, depth + 1, sub, &v->items[i]);
        }
        return;
    }
    *v = (dpp_value){.kind = DPP_VALUE_ARRAY};
    int width = elem->kind == T_VEC ? elem->width : 1;
    if (depth == 0) {
        /* packed storage: copy as is (f32 held as double in float64 mode) */
        Storage st = a->storage;
        static const dpp_dtype map[] = {DPP_BOOL, DPP_U8, DPP_U16, DPP_F16, DPP_I32, DPP_I64, DPP_F32, DPP_F64};
        v->array.dtype = map[st];
        v->array.ndim = a->rank + (width > 1);
        for (int d = 0; d < a->rank; d++)
            v->array.shape[d] = a->shape[d];
        if (width > 1)
            v->array.shape[a->rank] = width;
        v->array.count = a->count * width;
        size_t bytes = (size_t)v->array.count * storage_size(st);
        v->array.data = malloc(bytes ? bytes : 1);
        memcpy(v->array.data, a->data, bytes);
        return;
    }
    /* a field of tuple elements: gather it */
    const Type *s = elem->kind == T_VEC ? type_scalar(elem->base) : elem;
    dpp_dtype_of_kind(s->kind, &v->array.dtype);
    if (s->kind == T_F32 && a->storage == STORE_VALUE)
        v->array.dtype = DPP_F32;
    v->array.ndim = a->rank + (width > 1);
    for (int d = 0; d < a->rank; d++)
        v->array.shape[d] = a->shape[d];
    if (width > 1)
        v->array.shape[a->rank] = width;
    v->array.count = a->count * width;
    size_t es = dpp_dtype_size(v->array.dtype);
    v->array.data = malloc(v->array.count ? (size_t)v->array.count * es : 1);
    for (int64_t i = 0; i < a->count; i++) {
        Value el = array_get(a, i);
        Value f = field_at(el, depth, path);
        for (int k = 0; k < width; k++) {
            double d = f.kind == VAL_VEC ? f.as.v[k] : kind_is_float(s->kind) ? f.as.f : (double)f.as.i;
            int64_t iv = f.kind == VAL_VEC ? (int64_t)f.as.v[k] : f.as.i;
            char *p = (char *)v->array.data + (size_t)(i * width + k) * es;
            switch (v->array.dtype) {
            case DPP_BOOL: case DPP_U8: *(uint8_t *)p = (uint8_t)iv; break;
            case DPP_U16: *(uint16_t *)p = (uint16_t)iv; break;
            case DPP_F16: *(uint16_t *)p = f16_from_double(d); break;
            case DPP_I32: *(int32_t *)p = (int32_t)iv; break;
            case DPP_I64: *(int64_t *)p = iv; break;
            case DPP_F32: *(float *)p = (float)d; break;
            case DPP_F64: *(double *)p = d; break;
            default: break;
            }
        }
        value_release(el);
    }
}
