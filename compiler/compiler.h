/* compiler.h: the compiler room's one public header.
 *
 * The flow is typed AST -> IR (ir_lower) -> fusion into kernels (ir_fuse)
 * -> buffer plan -> kernel source text (emit_c).  The IR is a dataflow
 * graph of array operations ("nodes") over iteration axes.  Nesting is
 * flattened: a map over the rows of an image whose body reduces over
 * samples makes a reduce node over the axes (row, column) whose combined
 * axis is the sample axis, so the same graph can be run materialising every
 * node (--no-fuse, an eager array library) or fused into loop nests.
 *
 * Functors are expression trees (IrExpr).  A variable (IrVar) has one
 * global definition, so any expression can be made self-contained by
 * wrapping the definitions of its free variables around it; that is how a
 * value computed outside a nested map reaches the kernel that needs it.
 */
#ifndef DPP_COMPILER_H
#define DPP_COMPILER_H

#include "dsl.h"

#define IR_MAX_AXES 8

typedef struct IrExpr IrExpr;
typedef struct IrNode IrNode;

typedef enum {
    X_CONST,   /* scalar literal of type */
    X_HOST,    /* a host scalar: an entry parameter, an array extent, a loop index */
    X_AXIS,    /* the index along an iteration axis (i32) */
    X_VAR,     /* a variable: its definition, a loop state or an operator parameter */
    X_LET,     /* let var = value in body (made when closing an expression) */
    X_UNARY, X_BINARY, X_IF,
    X_MATH,    /* a math built-in over args */
    X_CONVERT, /* scalar or vector conversion to type */
    X_MAKE,    /* tuple, record or vector from items */
    X_GET,     /* field or component of base */
    X_READ,    /* element of node at idx (a full index) */
    X_SAMPLE,  /* trilinear sample of the rank-3 rest of node at prefix idx, at arg */
    X_LOOKUP,  /* table lookup in the rank-1 rest of node at prefix idx, at arg */
    X_LOOP,    /* sequential loop over scalar state */
    X_OPCALL   /* a user operator applied to a, b */
} IrExprKind;

struct IrExpr {
    IrExprKind kind;
    Type *type;
    Range range;
    union {
        struct { int64_t i; double f; } c;
        int host;
        int axis;
        int var;
        struct { int var; IrExpr *value, *body; } let;
        struct { TokenKind op; IrExpr *a, *b; } op;
        struct { IrExpr *cond, *then_, *else_; } if_;
        struct { Builtin fn; int count; IrExpr *args[3]; } math; /* X_MATH, X_CONVERT */
        struct { int count; IrExpr **items; } make;
        struct { IrExpr *base; int index; } get;
        struct { IrNode *node; int count; IrExpr *idx[IR_MAX_AXES]; IrExpr *arg; } read;
        struct { int state; IrExpr *init; int index; IrExpr *count; IrExpr *body; } loop;
        struct { const Decl *op; IrExpr *a, *b; } opcall;
    } as;
};

typedef struct {
    const char *name;
    Type *type;
    IrExpr *def; /* NULL for loop state, loop index and operator parameters */
} IrVar;

typedef enum {
    N_INPUT,  /* an entry array parameter, or a host loop's state */
    N_MAP,    /* elem over axes */
    N_REDUCE, /* combines elem over (axes, red_axis) into axes */
    N_SCAN,   /* inclusive scan of elem along red_axis = the last axis */
    N_EXSCAN,
    N_DEAD,   /* replaced (loop-map interchange) */
    /* reduce_by_index and scatter: over the index space of their indices and
     * values (red_axis, the kernel's parallel axis), into an array of the
     * destination's shape (axes: one axis of its own).  value is a tuple of
     * three closed items: the index (i32) and the value at red_axis, and the
     * destination's element at axes[0] (the start of the result) */
    N_HIST,   /* combines with op */
    N_SCATTER, /* the value of the highest position wins */
    /* sort and sort_by_key: the kernel computes the elements at their
     * positions (axes, the kernel's parallel axis), then the runtime sorts
     * them by their key (the element, or its first field), stably */
    N_SORT,
    /* filter and partition: over the positions (red_axis, the kernel's
     * parallel axis) into axes[0]; value is (keep, element).  The number
     * kept is host slot count_host (HOST_DATA), set once its kernel ran;
     * a filter's result holds that many, a partition's all, the kept first */
    N_FILTER
} IrNodeKind;

struct IrNode {
    int id;
    IrNodeKind kind;
    Type *elem;       /* element type: scalar, vector, tuple or record */
    int naxes;
    int axes[IR_MAX_AXES];
    int red_axis;     /* reduce and scans */
    IrExpr *value;    /* map: the element; reduce/scan: the input element */
    const Decl *op;   /* reduce and scans */
    int npar;         /* the parallel axes of the nest it was made in; 0 for a map made
                         at the top, whose own axes are its parallel ones */
    int par[IR_MAX_AXES];
    int param;        /* N_INPUT: entry parameter, or -1 for loop state */
    int count_host;   /* N_FILTER: the host slot of the number kept */
    bool partition;   /* N_FILTER: the others follow the kept */
    int loop;         /* host loop it belongs to, -1 at the top */
    Range range;      /* the source it comes from */
    const char *name; /* the let it was bound to, if any */
    /* fusion */
    int kernel;
    bool materialised;
    bool stops_early; /* a reduce whose loop ends at its absorbing element */
    bool inlined;     /* a cheap map recomputed wherever it is read, in no kernel */
};

typedef struct {
    IrExpr *extent; /* i32, computable on the host */
    int parent;     /* union-find: axes unified by a zip are one */
} IrAxis;

/* HOST_DATA: a size the program computes (the number a filter keeps),
 * known once the kernel of node has run; until then it holds its bound (a
 * host expression), by which the buffers it sizes are allocated. */
typedef enum { HOST_PARAM, HOST_DIM, HOST_LOOP, HOST_DATA } HostKind;
typedef struct {
    HostKind kind;
    const char *name;
    Type *type;
    int param, dim; /* HOST_PARAM, HOST_DIM */
    IrNode *node;   /* HOST_DATA */
    IrExpr *bound;  /* HOST_DATA */
} IrHost;

typedef struct {
    int id;
    int parent;       /* enclosing host loop, -1 at the top */
    IrExpr *count;    /* host expression */
    int index_host;   /* the loop index */
    int nstate;
    IrNode **state;   /* N_INPUT nodes read by the body */
    IrNode **init;    /* values before the first iteration */
    IrNode **result;  /* values after each iteration */
    /* after ir_fuse, per state: the next value is written over the current
     * one in a single buffer, since only the kernel that computes it reads
     * the current one, and only at each element's own index, before writing
     * it; otherwise the result buffer holds two values (double buffering) */
    bool *in_place;
    /* per in-place state: its initial value, a map that nothing else reads,
     * is computed straight into the result's buffer (and has none of its own) */
    bool *init_shared;
    Range range;
    const char *host_reason; /* why it was not moved inside a map */
    Range reason_at;
} IrLoop;

typedef struct IrKernel IrKernel;

/* A user operator as a function of two variables. */
typedef struct {
    const Decl *decl;
    int a, b;          /* parameter variables */
    IrExpr *body;      /* closed over its own variables */
    IrExpr *neutral;
    int nabsorb;       /* components of the absorbing pattern that are not '_' */
    int absorb_index[4]; /* component, or -1 for a scalar */
    IrExpr *absorb_value[4];
    double tolerance;
    /* op(a, b) is op(b, a) exactly, seen from its body (operands of + and *,
     * and of integer & | ^, taken in either order): its partial results
     * may then be combined in any order, not only left to right */
    bool commutative;
    /* op(a, b) is a + b, which a GPU updates with its atomic add */
    bool adds;
} IrOp;

typedef struct {
    IrNode *producer, *consumer;
    Range where;        /* the consumer's source */
    const char *reason;
} IrBoundary;

typedef enum { PLAN_KERNEL, PLAN_LOOP } PlanStepKind;
typedef struct PlanStep PlanStep;
struct PlanStep {
    PlanStepKind kind;
    IrKernel *kernel;
    IrLoop *loop;
    int nsteps;
    PlanStep *steps; /* PLAN_LOOP body */
};

/* How a kernel's index range is split over CPU tasks. */
typedef enum {
    STRAT_ELEMENTS,      /* a map: many elements per task */
    STRAT_SEGMENTS,      /* one segment per element: many per task, or one per task when long */
    STRAT_REDUCE,        /* one long segment reduced by the whole pool (partials per task) */
    STRAT_SCAN,          /* one long segment scanned by the whole pool (reduce, then scan) */
    STRAT_HIST,          /* a reduce_by_index or scatter over the whole pool (k->hist) */
    STRAT_SORT,          /* elements computed, then sorted by the runtime (k->hist) */
    STRAT_FILTER         /* a filter or partition: count per chunk, offsets, then write (k->hist) */
} Strategy;

/* A loop of the kernel's nest below the parallel element. */
typedef struct {
    int axis;
    int parent; /* -1: directly in the parallel element */
    int depth;
} KernelLoop;

struct IrKernel {
    int id;
    int loop;
    int npar;
    int par[IR_MAX_AXES];
    int nnodes;
    IrNode **nodes;
    Strategy strategy;
    int inner_axis;     /* STRAT_SEGMENTS: the segment axis, for the grain */
    bool early_exit;    /* a reduce in it stops at its absorbing element */
    IrNode *scan;       /* STRAT_SCAN: the scan over the whole pool */
    IrNode *hist;       /* STRAT_HIST, STRAT_SORT: its reduce_by_index, scatter or sort */
    IrNode *split;      /* STRAT_SEGMENTS: a segmented reduce that the whole pool can share
                           per segment when segments are few and long (k<N>_part, k<N>_join) */
    int nloops;
    KernelLoop *loops;
    int *place;         /* per node (by position in nodes): the loop it is computed in, -1 the element;
                           a reduce's accumulation loop */
};

/* CUDA kernel shape settings (dpp_options.cuda_items, cuda_threads and
 * cuda_backoff_ns), each 0 for its default. */
typedef struct {
    int items;      /* the most items a thread takes in a scan or reduce tile (16); cuda_items_valid */
    int threads;    /* the threads of a block (256); cuda_threads_valid */
    int backoff_ns; /* what a scan's look-back sleeps before each look at a tile whose state
                       is not yet published (0: it spins); cuda_backoff_valid */
} CudaTuning;

/* Everything that decides what one entry compiles to, for fusion and
 * emission alike.  dppc and the runtime fill it from their options and hand
 * it to compile_entry once; no pass changes it afterwards. */
typedef struct {
    bool no_fuse;       /* materialise every operation (an eager array library) */
    /* test hook, deliberately wrong: ignore the barrier of a reduction over
     * the kernel's parallel axes, so that a consumer reads a partial result */
    bool wrong_barrier_fusion;
    bool debug;         /* out-of-range indices are errors (else clamped) */
    /* CUDA: whole rank-3 volumes are sampled by the texture unit's trilinear
     * filter (weights with 8 fraction bits) instead of exactly in software */
    bool texture;
    /* every volume sample taken is counted (the run's samples_evaluated) */
    bool count_samples;
    /* a reduce folded by one thread along its axis (a ray's samples, a row)
     * is a cascade, the pairwise sum in order, unless it stops early */
    bool pairwise;
    /* C: every element of a map on its own, never in packets of SIMD lanes
     * (emit_packet.c), for comparison */
    bool no_packets;
    /* C: a map that calls exp, log, pow or a trigonometric function is not
     * recomputed where it is read but kept in memory, as any costly map: on
     * a CPU each costs about what reading its result back does (on a GPU,
     * far less); set by compile_entry from the dialect */
    bool costly_math;
    /* CUDA: the kernels' shape, for tuning on a GPU */
    CudaTuning cuda;
} CompileOptions;

/* Two extents that a zip makes one axis, which must agree when the entry
 * runs (map(f, x, y) over arrays of different lengths is an error, as the
 * interpreter reports it).  The runtime evaluates them on the host before
 * the kernels of the loop they belong to (-1: the entry) run, or, for
 * lengths the program computes (HOST_DATA), as soon as the kernels that
 * compute them have run (before any kernel that reads the zip). */
typedef struct {
    IrExpr *first, *other; /* the first array's extent, and another's */
    Range range;           /* the other array's argument */
    int loop;
    IrExpr *when;          /* NULL, or a host condition: checked only if it holds
                              (the count > 0 of an interchanged loop it was in) */
} IrExtentCheck;

typedef struct {
    Arena *arena;
    const Program *ast;
    const Source *source; /* the program's text, for the generated code's provenance */
    const Decl *entry;
    IrAxis *axes;
    int naxes, axes_cap;
    IrVar *vars;
    int nvars, vars_cap;
    IrNode **nodes;
    int nnodes, nodes_cap;
    IrLoop **loops;
    int nloops, loops_cap;
    IrHost *hosts;
    int nhosts, hosts_cap;
    IrExtentCheck *checks;
    int nchecks, checks_cap;
    int noutputs;
    IrNode **outputs;
    IrNode **inputs; /* per entry parameter: its node, or NULL for a scalar */
    int *param_host; /* per entry parameter: its host slot, or -1 for an array */
    int nops;
    const Decl **ops;
    IrOp *opinfo; /* parallel to ops, after ir_lower */
    /* what the pipeline was asked for (compile_entry), fixed before lowering */
    CompileOptions options;
    /* after ir_fuse */
    bool fused;
    int nkernels;
    IrKernel **kernels;
    int nsteps;
    PlanStep *steps;
    int nboundaries, boundaries_cap;
    IrBoundary *boundaries;
} IrProgram;

/* Lowers one checked entry point.  Constructs the compiled backends do not
 * support yet are reported as located errors; returns NULL after any. */
IrProgram *ir_lower(Arena *arena, const Program *program, const Decl *entry, const CompileOptions *options,
                    Diag *diag);
/* Groups the nodes into kernels (unless options.no_fuse), chooses each
 * kernel's strategy and orders the plan's steps. */
void ir_fuse(IrProgram *ir);

int ir_find(const IrProgram *ir, int axis);
/* Calls fn on each direct operand of e (a read's indices and argument
 * included), in evaluation order. */
typedef void (*IrVisit)(const IrExpr *e, void *ctx);
void ir_each_child(const IrExpr *e, IrVisit fn, void *ctx);
/* exp, log, pow and the trigonometric functions: costly beside arithmetic */
bool ir_costly_builtin(Builtin fn);
/* Calls fn on every X_READ, X_SAMPLE and X_LOOKUP inside e, outermost first. */
void ir_each_read(const IrExpr *e, IrVisit fn, void *ctx);
/* The operator's index in ir->ops (and ir->opinfo), or -1. */
int ir_op_index(const IrProgram *ir, const Decl *op);
/* A map cheap enough to recompute wherever it is gathered (with
 * ir->options.costly_math, one calling exp, log, pow or a trigonometric
 * function is not). */
bool ir_cheap_map(const IrProgram *ir, const IrNode *node);
/* Whether e is the index of the given axis (or of one unified with it). */
bool ir_is_axis(const IrProgram *ir, const IrExpr *e, int axis);
/* A read at exactly its node's own axes (not a gather). */
bool ir_is_identity_read(const IrProgram *ir, const IrExpr *read);

void ir_print(FILE *out, const IrProgram *ir, const Source *source);
/* Each boundary where fusion did not happen: source line and reason. */
void ir_explain_fusion(FILE *out, const IrProgram *ir, const Source *source);

/* Host evaluation of extents and loop counts. */
typedef struct {
    int64_t i[4]; /* integers and bools; vectors use one entry per component */
    double f[4];  /* floats */
} HostValue;

/* Puts each HOST_DATA slot at its bound (evaluated from the slots before
 * it), as the runtime does before a run and the plan does for its sizes;
 * with known, only the slots not yet known (the runtime, after it has read
 * some back: a bound may be made of them). */
void ir_init_data_hosts(const IrProgram *ir, HostValue *hosts, const bool *known);
/* Whether e's value before a run, with every HOST_DATA slot at its bound
 * (ir_init_data_hosts), bounds its value in the run: each slot it reads has
 * a bound made of inputs and of such slots (a filter's count does; a
 * reduce's value has no bound). */
bool ir_bounded_before_run(const IrProgram *ir, const IrExpr *e);
/* Whether e's value depends on a HOST_DATA slot; *node (if given) gets the
 * node of the last such slot in order. */
bool ir_uses_data_host(const IrProgram *ir, const IrExpr *e, const IrNode **node);

/* Bytes of a node's buffer in a run: 0 where it has none; a double-buffered
 * loop result holds two values. */
int64_t ir_buffer_bytes(const IrProgram *ir, const IrNode *n, const HostValue *hosts);
/* Evaluates a host expression (extents, counts); false if it reads data
 * computed by kernels. */
bool ir_host_eval(const IrProgram *ir, const IrExpr *e, const HostValue *hosts, HostValue *out);
/* Element counts and bytes saturate at IR_TOO_LARGE instead of wrapping:
 * no allocation can be that large, so it fails with a message. */
#define IR_TOO_LARGE INT64_MAX
int64_t ir_saturating_mul(int64_t a, int64_t b);
int64_t ir_saturating_add(int64_t a, int64_t b);
/* bytes as printed: the number, or "more than 2^63" for IR_TOO_LARGE */
const char *ir_bytes_text(int64_t bytes, char out[32]);
int64_t ir_axis_extent(const IrProgram *ir, int axis, const HostValue *hosts);
/* The number of elements of a kernel's parallel index space. */
int64_t ir_kernel_extent(const IrProgram *ir, const IrKernel *k, const HostValue *hosts);

/* Element layout as the generated C lays it out. */
size_t ir_type_size(const Type *type);
size_t ir_type_align(const Type *type);

/* The buffer plan for given host values: every array in device memory,
 * its bytes, and the peak.  Printed by --emit=plan. */
typedef struct {
    int64_t peak_bytes;
    int64_t total_bytes;   /* all buffers together */
    int64_t input_bytes;
    int64_t output_bytes;
    int64_t intermediate_bytes;
} PlanSummary;
int64_t ir_node_bytes(const IrProgram *ir, const IrNode *node, const HostValue *hosts);
PlanSummary ir_plan_summary(const IrProgram *ir, const HostValue *hosts);
void ir_print_plan(FILE *out, const IrProgram *ir, const Source *source, const HostValue *hosts);
/* Per node id: the position (in plan order of kernels) before which its
 * buffer is needed and after which it can be freed; nkernels means "until
 * the end" for inputs and outputs; first > last for no buffer. */
void ir_buffer_lifetimes(const IrProgram *ir, int *first, int *last);
/* Kernels in plan (execution) order. */
int ir_kernel_order(const IrProgram *ir, int *position_of_kernel);

/* Kernel source.  The C dialect is a translation unit whose kernels the
 * runtime finds by name: k<N>_run (and k<N>_finish, k<N>_scratch for
 * kernels with a reduction or scan over the whole pool). */
typedef enum { DIALECT_C, DIALECT_CUDA } Dialect;
/* NULL after an internal error, reported to diag with the compiler's file
 * and line. */
char *emit_kernels(const IrProgram *ir, Dialect dialect, Diag *diag);

/* The compiler's one pipeline (pipeline.c), which dppc and the runtime both
 * call: lower the checked entry, fuse it into kernels and order the plan,
 * then print its kernels in a dialect, stopping after the stage asked for
 * (dppc --emit=ir stops after lowering).  The texture option is kept only
 * for the CUDA dialect.  Returns false after a located error in diag. */
typedef enum { STAGE_LOWER, STAGE_FUSE, STAGE_EMIT } CompileStage;
typedef struct {
    IrProgram *ir;  /* in arena */
    char *code;     /* STAGE_EMIT: the kernels' source, malloc'd (the caller frees it) */
} CompiledEntry;
bool compile_entry(Arena *arena, const Program *program, const Decl *entry, const CompileOptions *options,
                   CompileStage last, Dialect dialect, Diag *diag, CompiledEntry *out);

/* Tests each operator on sampled values (check_ops.c), printing a warning
 * with the operands and location for each that fails, then (if summary)
 * a count; returns the number that failed. */
int check_ops(FILE *out, const Program *program, const Source *source, bool summary);

#include "kernel_abi.h"

#endif
