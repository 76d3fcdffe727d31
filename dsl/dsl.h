/* dsl.h: the language room's one public header.
 *
 * The flow is source text -> tokens (lex_) -> AST (parse_) -> typed AST
 * (check_) -> values (interp_).  Every stage reports user errors through a
 * Diag and keeps going where it can; none of them exits the process.  All
 * AST and type memory lives in one Arena per compilation and is freed at
 * once; interpreter values are reference counted because loops rebuild
 * arrays every iteration.
 */
#ifndef DPP_DSL_H
#define DPP_DSL_H

#include <setjmp.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

/* ---- arena ------------------------------------------------------------ */

typedef struct Arena Arena;
Arena *arena_new(void);
void arena_free(Arena *arena);
void *arena_alloc(Arena *arena, size_t size); /* zeroed; dsl_out_of_memory when none is left */

/* Out of memory where the front end, the compiler or the interpreter has no
 * error path (an arena's chunk, a source's line table, a value): a jump
 * to the innermost recovery point of this thread (the library's calls set
 * one with dsl_oom_swap and setjmp, and return DPP_ERROR_MEMORY), or, with
 * none (the command-line tools), a message on stderr and abort. */
jmp_buf *dsl_oom_swap(jmp_buf *target); /* sets the recovery point; returns the one before */
_Noreturn void dsl_out_of_memory(void);
char *arena_strndup(Arena *arena, const char *s, size_t n);

/* ---- source and diagnostics ------------------------------------------ */

typedef struct Source {
    char *path;     /* as the user named it */
    char *text;     /* contents, followed by one NUL sentinel */
    int32_t length; /* bytes, without the sentinel */
    int32_t *line_starts;
    int32_t line_count;
} Source;

/* A half-open byte range [begin, end) in one source. */
typedef struct {
    int32_t begin, end;
} Range;

/* Reads a file; on failure returns NULL and writes "dppc: error: ..." to
 * err naming the file and the reason (missing, a directory, too large). */
Source *source_load(const char *path, FILE *err);
Source *source_from_memory(const char *path, const char *data, size_t length);
void source_free(Source *source);
void source_position(const Source *source, int32_t offset, int32_t *line, int32_t *col);

typedef enum {
    D_SYNTAX = 1,       /* D001 */
    D_UNKNOWN_NAME,     /* D002 */
    D_TYPE,             /* D003 */
    D_RANK,             /* D004 */
    D_SIZE,             /* D005 */
    D_ARITY,            /* D006 */
    D_NO_NEUTRAL,       /* D007 */
    D_INDEX_RANGE,      /* D008 */
    D_DUPLICATE,        /* D009 */
    D_NESTING,          /* D010 */
    D_LEXICAL,          /* D011 */
    D_RECURSION,        /* D012 */
    D_INFER,            /* D013 */
    D_OPERATOR,         /* D014 */
    D_CODE_COUNT
} DiagCode;

typedef struct {
    const Source *source;
    FILE *out;
    int error_count;
    int max_errors; /* after this many, further errors are dropped */
    bool gave_up;   /* max_errors reached */
    int internal_count; /* internal compiler errors (diag_internal) among them */
} Diag;

void diag_init(Diag *diag, const Source *source, FILE *out);
void diag_error(Diag *diag, DiagCode code, Range range, const char *fmt, ...)
    __attribute__((format(printf, 4, 5)));
/* A note attaches to the last error; a note at NO_RANGE has no excerpt. */
#define NO_RANGE ((Range){-1, -1})
void diag_note(Diag *diag, Range range, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));
/* Internal compiler error: a bug in dppc, reported with dppc's own file
 * and line rather than the user's. */
void diag_internal(Diag *diag, const char *file, int line, const char *fmt, ...)
    __attribute__((format(printf, 4, 5)));
#define DIAG_ICE(diag, ...) diag_internal((diag), __FILE__, __LINE__, __VA_ARGS__)
const char *diag_code_summary(DiagCode code);

/* ---- tokens ----------------------------------------------------------- */

#define TOKEN_LIST(X)                                                         \
    X(TOK_EOF, "end of file") X(TOK_ERROR, "invalid token")                  \
    X(TOK_IDENT, "identifier") X(TOK_INT, "integer literal")                 \
    X(TOK_FLOAT, "float literal") X(TOK_STRING, "string literal")            \
    X(TOK_FN, "'fn'") X(TOK_OP, "'op'") X(TOK_ENTRY, "'entry'")              \
    X(TOK_TYPE, "'type'") X(TOK_CONST, "'const'") X(TOK_LET, "'let'")        \
    X(TOK_IF, "'if'") X(TOK_THEN, "'then'") X(TOK_ELSE, "'else'")            \
    X(TOK_LOOP, "'loop'") X(TOK_FOR, "'for'") X(TOK_DO, "'do'")              \
    X(TOK_NEUTRAL, "'neutral'") X(TOK_ABSORBING, "'absorbing'")              \
    X(TOK_WITHIN, "'within'") X(TOK_TRUE, "'true'") X(TOK_FALSE, "'false'")  \
    X(TOK_LPAREN, "'('") X(TOK_RPAREN, "')'") X(TOK_LBRACKET, "'['")         \
    X(TOK_RBRACKET, "']'") X(TOK_LBRACE, "'{'") X(TOK_RBRACE, "'}'")         \
    X(TOK_COMMA, "','") X(TOK_COLON, "':'") X(TOK_SEMI, "';'")               \
    X(TOK_DOT, "'.'") X(TOK_ARROW, "'->'") X(TOK_ASSIGN, "'='")              \
    X(TOK_PLUS, "'+'") X(TOK_MINUS, "'-'") X(TOK_STAR, "'*'")                \
    X(TOK_SLASH, "'/'") X(TOK_PERCENT, "'%'") X(TOK_EQ, "'=='")              \
    X(TOK_NE, "'!='") X(TOK_LT, "'<'") X(TOK_LE, "'<='") X(TOK_GT, "'>'")    \
    X(TOK_GE, "'>='") X(TOK_ANDAND, "'&&'") X(TOK_OROR, "'||'")              \
    X(TOK_NOT, "'!'") X(TOK_AMP, "'&'") X(TOK_PIPE, "'|'")                   \
    X(TOK_CARET, "'^'") X(TOK_TILDE, "'~'") X(TOK_SHL, "'<<'")               \
    X(TOK_SHR, "'>>'") X(TOK_UNDERSCORE, "'_'")

typedef enum {
#define X(name, text) name,
    TOKEN_LIST(X)
#undef X
    TOK_COUNT
} TokenKind;

typedef struct {
    TokenKind kind;
    Range range;
} Token;

typedef struct {
    Token *tokens;
    int32_t count;
} TokenList;

/* Lexes the whole source; lexical errors are reported and become
 * TOK_ERROR tokens, which the parser skips without further messages. */
TokenList lex_source(Arena *arena, const Source *source, Diag *diag);
const char *lex_token_name(TokenKind kind);

/* ---- types ------------------------------------------------------------ */

typedef enum {
    T_ERROR, /* after a reported error; compatible with everything */
    T_BOOL, T_I32, T_I64, T_U8, T_U16, T_F16, T_F32, T_F64,
    T_VEC,    /* base scalar x width 2..4 */
    T_TUPLE,  /* structural */
    T_RECORD, /* nominal, named fields */
    T_ARRAY,  /* rank 1..3 of a non-array element */
    T_FUNC,   /* a lambda or function used as a value */
    T_INDEX_SPACE, /* iota(h, w) or iota(d, h, w): only map may consume it */
    T_UNIT
} TypeKind;

typedef struct Binding Binding;

typedef enum { SIZE_CONST, SIZE_VAR, SIZE_ANY } SizeKind;
/* An array extent.  SIZE_VAR names an i32 binding whose value is the
 * extent; SIZE_ANY is known only at run time, where it is checked. */
typedef struct {
    SizeKind kind;
    int64_t value;
    Binding *var;
} Size;

typedef struct Type Type;
typedef struct Decl Decl;
typedef struct Expr Expr;
struct Type {
    TypeKind kind;
    TypeKind base;     /* T_VEC: component type */
    int width;         /* T_VEC: components */
    int count;         /* T_TUPLE, T_RECORD: fields */
    Type **fields;     /* T_TUPLE, T_RECORD */
    const char **field_names; /* T_RECORD */
    const char *name;  /* T_RECORD */
    Type *elem;        /* T_ARRAY: element (never an array) */
    int rank;          /* T_ARRAY, T_INDEX_SPACE */
    Size dims[3];      /* T_ARRAY */
    Expr *lambda;      /* T_FUNC: the lambda, or NULL; its parameter types
                          are fields[0..count) and its result is elem */
    Decl *function;    /* T_FUNC: the function, or NULL */
};

extern Type type_error_value, type_bool_value, type_i32_value, type_i64_value,
    type_u8_value, type_u16_value, type_f16_value, type_f32_value, type_f64_value,
    type_unit_value;
#define TYPE_ERROR (&type_error_value)
#define TYPE_BOOL (&type_bool_value)
#define TYPE_I32 (&type_i32_value)
#define TYPE_F32 (&type_f32_value)
#define TYPE_F64 (&type_f64_value)

Type *type_scalar(TypeKind kind);
Type *type_vec(Arena *arena, TypeKind base, int width);
Type *type_array(Arena *arena, Type *elem, int rank, const Size *dims);
Type *type_tuple(Arena *arena, int count, Type **fields);
bool type_is_int(const Type *type);
bool type_is_float(const Type *type); /* f32, f64 (not the storage f16) */
bool kind_is_float(TypeKind kind);      /* f16, f32, f64: a value held as a double */
bool kind_is_arith_float(TypeKind kind); /* f32, f64: what float arithmetic is done in */
bool type_is_numeric(const Type *type);
bool type_contains_array(const Type *type);
/* Same shape ignoring array extents; T_ERROR matches anything. */
bool type_equal(const Type *a, const Type *b);
/* Writes "[n][4]f32x3" and the like. */
void type_print(FILE *out, const Type *type);
char *type_to_string(Arena *arena, const Type *type);
/* The element type after indexing the outer dimension: a row or a scalar. */
Type *type_row(Arena *arena, const Type *array);

/* ---- AST --------------------------------------------------------------- */

typedef enum {
    E_INT, E_FLOAT, E_BOOL,
    E_NAME,     /* resolved to a Binding, a function or a builtin */
    E_UNARY, E_BINARY,
    E_CALL,     /* callee is E_NAME (function, builtin, type) or a lambda value */
    E_INDEX,    /* base[index] */
    E_FIELD,    /* base.name or base.0 */
    E_TUPLE, E_ARRAY_LIT,
    E_IF, E_LAMBDA, E_BLOCK, E_LOOP,
    E_WILDCARD  /* '_' in an absorbing pattern */
} ExprKind;

typedef enum { PAT_NAME, PAT_TUPLE, PAT_WILDCARD } PatternKind;
typedef struct Pattern Pattern;
struct Pattern {
    PatternKind kind;
    Range range;
    const char *name;
    Binding *binding; /* PAT_NAME, after checking */
    int count;
    Pattern **items;  /* PAT_TUPLE */
};

typedef struct TypeExpr TypeExpr; /* a type as written in the source */
typedef enum { TE_NAME, TE_TUPLE, TE_RECORD, TE_ARRAY } TypeExprKind;
struct TypeExpr {
    TypeExprKind kind;
    Range range;
    const char *name;     /* TE_NAME */
    int count;            /* TE_TUPLE, TE_RECORD */
    TypeExpr **items;
    const char **names;   /* TE_RECORD */
    Range *name_ranges;   /* TE_RECORD */
    TypeExpr *elem;       /* TE_ARRAY */
    int rank;
    const char *dim_names[3]; /* NULL for a constant extent */
    int64_t dim_values[3];
    bool dim_any[3];          /* [_]: an extent known only when the program runs */
    Range dim_ranges[3];
};

typedef struct {
    const char *name;
    Range range;
    TypeExpr *type; /* NULL when a lambda parameter is left to inference */
    Binding *binding;
} Param;

/* Binding: one named value (parameter, let, loop variable, implicit size).
 * slot indexes the interpreter frame of the function that owns it. */
struct Binding {
    const char *name;
    Range range;
    Type *type;
    int slot;
    bool is_size;   /* introduced by an array extent such as [n] */
    int size_param; /* is_size: the parameter and dimension it reads */
    int size_dim;
};

typedef enum {
    BUILTIN_NONE,
    BUILTIN_MAP, BUILTIN_REDUCE, BUILTIN_SCAN, BUILTIN_EXSCAN, BUILTIN_IOTA,
    BUILTIN_REPLICATE, BUILTIN_LEN, BUILTIN_SAMPLE, BUILTIN_LOOKUP,
    BUILTIN_ABS, BUILTIN_MIN, BUILTIN_MAX, BUILTIN_CLAMP, BUILTIN_EXP,
    BUILTIN_EXP2, BUILTIN_EXPM1, BUILTIN_LOG, BUILTIN_LOG2, BUILTIN_LOG1P,
    BUILTIN_SQRT, BUILTIN_RSQRT, BUILTIN_POW, BUILTIN_SIN, BUILTIN_COS,
    BUILTIN_TAN, BUILTIN_ASIN, BUILTIN_ACOS, BUILTIN_ATAN, BUILTIN_ATAN2,
    BUILTIN_FLOOR, BUILTIN_CEIL, BUILTIN_ROUND, BUILTIN_TRUNC, BUILTIN_FMA,
    BUILTIN_ISNAN, BUILTIN_ISINF, BUILTIN_ISFINITE, BUILTIN_DOT, BUILTIN_CROSS,
    BUILTIN_LENGTH, BUILTIN_NORMALIZE, BUILTIN_MIX,
    BUILTIN_SCATTER, BUILTIN_REDUCE_BY_INDEX, BUILTIN_FILTER, BUILTIN_PARTITION,
    BUILTIN_SORT, BUILTIN_SORT_BY_KEY,
    BUILTIN_CONVERT, /* f32(x), i32(x), f32x3(a, b, c), Ray(o, d), ... */
    BUILTIN_COUNT
} Builtin;

struct Expr {
    ExprKind kind;
    Range range;
    Type *type; /* set by the checker */
    int depth;  /* height of this subtree, bounded by the parser */
    union {
        struct { uint64_t value; const char *suffix; } int_lit;
        struct { double value; const char *suffix; } float_lit;
        bool bool_lit;
        struct {
            const char *name;
            Binding *binding;   /* a value */
            Decl *decl;         /* a function, operator, constant or type */
            Builtin builtin;
        } name;
        struct { TokenKind op; Expr *operand; } unary;
        struct { TokenKind op; Expr *left, *right; } binary;
        struct {
            Expr *callee;
            int count;
            Expr **args;
            Builtin builtin; /* resolved by the checker */
            Type *convert_to; /* BUILTIN_CONVERT */
        } call;
        struct { Expr *base, *index; } index;
        struct {
            Expr *base;
            const char *name; /* NULL for a tuple position */
            int position;     /* resolved field or component */
            Range name_range;
        } field;
        struct { int count; Expr **items; } list; /* E_TUPLE, E_ARRAY_LIT */
        struct { Expr *cond, *then_branch, *else_branch; } if_;
        struct {
            int count;
            Param *params;
            Expr *body;
        } lambda;
        struct {
            int count;
            Pattern **patterns; /* let bindings, in order */
            Expr **values;
            Expr *result;
        } block;
        struct {
            Pattern *state;
            Expr *init;
            const char *index_name;
            Range index_range;
            Binding *index;
            Expr *count;
            Expr *body;
        } loop;
    } as;
};

typedef enum { DECL_FN, DECL_OP, DECL_ENTRY, DECL_TYPE, DECL_CONST } DeclKind;

struct Decl {
    DeclKind kind;
    int index;        /* position in Program.decls */
    Range range;      /* the whole declaration */
    const char *name;
    Range name_range;
    int param_count;
    Param *params;
    TypeExpr *result_type_expr; /* may be NULL for const */
    Expr *body;
    Expr *neutral;    /* DECL_OP */
    Expr *absorbing;  /* DECL_OP, optional pattern */
    Expr *tolerance;  /* DECL_OP, optional with absorbing */
    TypeExpr *type_def; /* DECL_TYPE */
    /* after checking */
    Type *type;         /* DECL_TYPE: the type; DECL_CONST: its type */
    Type **param_types;
    Type *result_type;
    Binding **size_bindings; /* implicit sizes introduced by parameters */
    int size_binding_count;
    int slot_count;          /* interpreter frame size */
    bool checked;            /* a constant's type is known */
    Range unordered_use;     /* DECL_OP: a reduce_by_index that uses it (its values combine in any
                                order there, so it must be commutative); NO_RANGE if none */
    bool used_unordered;
};

/* The language's fixed capacities, each reported as a located error past
 * it: the fields of a tuple or record (types, literals and patterns) and
 * the parameters of a function or lambda. */
#define DSL_MAX_FIELDS 64
#define DSL_MAX_PARAMS 64

typedef struct Program {
    int count;
    Decl **decls;
    int broken_count;     /* declarations that failed to parse, by name: */
    const char **broken;  /* uses of them are not reported again */
    /* set before checking: every f32 in the program (types, literals,
     * conversions, samples) is checked as f64, for compiled float64 runs */
    bool promote_f32;
    /* set before checking: type aliases bound to other types for this
     * compilation (dppc --type NAME=TYPE, dpp_compile_typed); each names a
     * `type NAME = ...` of the program and a scalar or vector type, which
     * the alias stands for in place of its declared one (its default) */
    int type_binding_count;
    const struct TypeBinding *type_bindings;
} Program;

typedef struct TypeBinding {
    const char *alias; /* the name of a type alias in the program */
    const char *type;  /* a scalar or vector type name: u8, f16, f32x3, ... */
} TypeBinding;

/* Parses tokens into a Program; syntax errors are reported and the parser
 * resynchronises at the next top-level keyword. */
Program *parse_program(Arena *arena, const Source *source, const TokenList *tokens, Diag *diag);
void ast_print(FILE *out, const Source *source, const Program *program);
/* Resolves names and checks types, ranks and sizes.  Returns true when no
 * error was reported. */
bool check_program(Arena *arena, Program *program, Diag *diag);
Decl *program_find(const Program *program, const char *name);
const char *builtin_name(Builtin builtin);

/* Maximum nesting of brackets and height of any expression tree.  Deeper
 * input is a located D010 error, so that no later recursive walk can run
 * out of stack. */
#define DSL_MAX_NESTING 256
#define DSL_MAX_DEPTH 2000

/* ---- interpreter ------------------------------------------------------- */

typedef enum { VAL_NONE, VAL_SCALAR, VAL_VEC, VAL_TUPLE, VAL_ARRAY, VAL_FUNC } ValueKind;

typedef struct Array Array;
typedef struct TupleValue TupleValue;
typedef struct {
    ValueKind kind;
    union {
        int64_t i;     /* bool, integers (wrapped to their type) */
        double f;      /* f16, f32, f64 (rounded to the type unless in f64 mode) */
        double v[4];   /* vectors */
        TupleValue *tuple;
        Array *array;
        const Expr *lambda;
        const Decl *function;
    } as;
} Value;

struct TupleValue {
    int refcount;
    int count;
    Value items[];
};

/* Storage class of an array's elements. Scalar and vector elements are
 * packed in their native C type; f32 is stored as double in f64 mode. */
typedef enum {
    STORE_BOOL, STORE_U8, STORE_U16, STORE_F16, STORE_I32, STORE_I64,
    STORE_F32, STORE_F64, STORE_VALUE
} Storage;

struct Array {
    int refcount;
    Type *elem;     /* element type (scalar, vector, tuple or record) */
    int rank;
    int64_t shape[3];
    int64_t count;  /* product of shape */
    Storage storage;
    int components; /* 1, or the vector width */
    void *data;
    Array *owner;   /* a row view keeps its parent alive */
};

typedef struct {
    bool float64;      /* evaluate every f32 operation in double */
    bool debug;        /* out-of-range gathers are errors, not clamped */
    int64_t step_budget; /* 0: unlimited */
    int64_t memory_budget; /* bytes of array data at once; 0: unlimited */
} InterpOptions;

typedef struct Interp Interp;
Interp *interp_new(const Program *program, const Source *source, InterpOptions options);
void interp_free(Interp *interp);
/* Runs an entry point.  On a run-time error returns false and leaves a
 * located message in interp_error(). */
bool interp_run(Interp *interp, const Decl *entry, const Value *args, Value *result);
const char *interp_error(const Interp *interp);
/* The neutral element of an operator. */
bool interp_neutral(Interp *interp, const Decl *op, Value *result);
int64_t interp_steps(const Interp *interp);
/* Volume samples taken (every sample is evaluated: no reduction stops early here). */
int64_t interp_samples(const Interp *interp);

Array *array_new(Interp *interp, Type *elem, int rank, const int64_t *shape);
Storage storage_for(const Type *elem, bool float64, int *components);
size_t storage_size(Storage storage);
/* A tuple value of count items, each VAL_NONE until set (owned by it). */
Value value_tuple_new(int count);
/* Element i of an array (row-major over all dimensions), retained. */
Value array_get(const Array *array, int64_t i);
void value_retain(Value value);
void value_release(Value value);
void value_print(FILE *out, const Type *type, Value value, bool float64);

uint16_t f16_from_double(double x);
double f16_to_double(uint16_t h);

#endif
