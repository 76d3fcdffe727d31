/* types.c: construction, comparison and printing of dpp types.
 *
 * Scalars are shared singletons; every other type is built in the
 * compilation arena.  Array extents are part of an array type but not of
 * its identity: type_equal compares shapes, and the checker compares
 * extents separately so that it can say which extent disagrees.
 */
#include "dsl.h"

#include <stdlib.h>
#include <string.h>

Type type_error_value = {.kind = T_ERROR}, type_bool_value = {.kind = T_BOOL},
     type_i32_value = {.kind = T_I32}, type_i64_value = {.kind = T_I64},
     type_u8_value = {.kind = T_U8}, type_u16_value = {.kind = T_U16},
     type_f16_value = {.kind = T_F16}, type_f32_value = {.kind = T_F32},
     type_f64_value = {.kind = T_F64}, type_unit_value = {.kind = T_UNIT};

Type *type_scalar(TypeKind kind)
{
    switch (kind) {
    case T_BOOL: return &type_bool_value;
    case T_I32: return &type_i32_value;
    case T_I64: return &type_i64_value;
    case T_U8: return &type_u8_value;
    case T_U16: return &type_u16_value;
    case T_F16: return &type_f16_value;
    case T_F32: return &type_f32_value;
    case T_F64: return &type_f64_value;
    default: return &type_error_value;
    }
}

Type *type_vec(Arena *arena, TypeKind base, int width)
{
    Type *t = arena_alloc(arena, sizeof *t);
    t->kind = T_VEC;
    t->base = base;
    t->width = width;
    return t;
}

Type *type_array(Arena *arena, Type *elem, int rank, const Size *dims)
{
    Type *t = arena_alloc(arena, sizeof *t);
    t->kind = T_ARRAY;
    t->elem = elem;
    t->rank = rank;
    for (int i = 0; i < rank; i++)
        t->dims[i] = dims[i];
    return t;
}

Type *type_tuple(Arena *arena, int count, Type **fields)
{
    Type *t = arena_alloc(arena, sizeof *t);
    t->kind = T_TUPLE;
    t->count = count;
    t->fields = arena_alloc(arena, sizeof(Type *) * (size_t)count);
    memcpy(t->fields, fields, sizeof(Type *) * (size_t)count);
    return t;
}

bool type_is_int(const Type *t)
{
    return t->kind == T_I32 || t->kind == T_I64 || t->kind == T_U8 || t->kind == T_U16;
}

bool kind_is_float(TypeKind k) { return k == T_F16 || k == T_F32 || k == T_F64; }
bool kind_is_arith_float(TypeKind k) { return k == T_F32 || k == T_F64; }
bool type_is_float(const Type *t) { return kind_is_arith_float(t->kind); }
bool type_is_numeric(const Type *t) { return type_is_int(t) || type_is_float(t); }

bool type_contains_array(const Type *t)
{
    if (t->kind == T_ARRAY)
        return true;
    if (t->kind == T_TUPLE || t->kind == T_RECORD)
        for (int i = 0; i < t->count; i++)
            if (type_contains_array(t->fields[i]))
                return true;
    return false;
}

bool type_equal(const Type *a, const Type *b)
{
    if (a == b || a->kind == T_ERROR || b->kind == T_ERROR)
        return true;
    if (a->kind != b->kind)
        return false;
    switch (a->kind) {
    case T_VEC:
        return a->base == b->base && a->width == b->width;
    case T_TUPLE:
        if (a->count != b->count)
            return false;
        for (int i = 0; i < a->count; i++)
            if (!type_equal(a->fields[i], b->fields[i]))
                return false;
        return true;
    case T_RECORD:
        return a->name == b->name;
    case T_ARRAY:
        return a->rank == b->rank && type_equal(a->elem, b->elem);
    case T_FUNC:
        return false;
    case T_INDEX_SPACE:
        return a->rank == b->rank;
    default:
        return true;
    }
}

static const char *scalar_name(TypeKind k)
{
    static const char *const names[] = {
        [T_ERROR] = "<error>", [T_BOOL] = "bool", [T_I32] = "i32", [T_I64] = "i64",
        [T_U8] = "u8", [T_U16] = "u16", [T_F16] = "f16", [T_F32] = "f32", [T_F64] = "f64",
    };
    return k <= T_F64 ? names[k] : "?";
}

void type_print(FILE *out, const Type *t)
{
    switch (t->kind) {
    case T_VEC:
        fprintf(out, "%sx%d", scalar_name(t->base), t->width);
        break;
    case T_TUPLE:
        fputc('(', out);
        for (int i = 0; i < t->count; i++) {
            if (i)
                fputs(", ", out);
            type_print(out, t->fields[i]);
        }
        fputc(')', out);
        break;
    case T_RECORD:
        fputs(t->name, out);
        break;
    case T_ARRAY:
        for (int i = 0; i < t->rank; i++) {
            const Size *s = &t->dims[i];
            if (s->kind == SIZE_CONST)
                fprintf(out, "[%lld]", (long long)s->value);
            else if (s->kind == SIZE_VAR)
                fprintf(out, "[%s]", s->var->name);
            else
                fputs("[]", out);
        }
        type_print(out, t->elem);
        break;
    case T_FUNC:
        fputs("function", out);
        break;
    case T_INDEX_SPACE:
        fprintf(out, "%d-D index space", t->rank);
        break;
    case T_UNIT:
        fputs("()", out);
        break;
    default:
        fputs(scalar_name(t->kind), out);
    }
}

char *type_to_string(Arena *arena, const Type *type)
{
    char *buf = NULL;
    size_t len = 0;
    FILE *f = open_memstream(&buf, &len);
    if (!f)
        return arena_strndup(arena, "?", 1);
    type_print(f, type);
    fclose(f);
    char *s = arena_strndup(arena, buf, len);
    free(buf);
    return s;
}

Type *type_row(Arena *arena, const Type *array)
{
    if (array->kind != T_ARRAY)
        return TYPE_ERROR;
    if (array->rank == 1)
        return array->elem;
    return type_array(arena, array->elem, array->rank - 1, array->dims + 1);
}
