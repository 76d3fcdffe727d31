/* dppc.h: what the files of the dppc driver share.
 *
 * options.c reads the command line into a Command; main.c runs the
 * pipeline it asks for (front end, then per entry compile and show, or
 * run); run.c binds a run's arguments, runs it through the runtime and
 * prints its results.  The driver is the one place that uses both the
 * compiler (compiler.h) and the runtime (dpp.h).
 *
 * Exit status: 0 on success, 1 for an error in the user's program, files
 * or arguments to the program, 2 for a misuse of dppc itself.
 */
#ifndef DPPC_H
#define DPPC_H

#include "compiler.h"
#include "dpp.h"
#include "dsl.h"

typedef enum { CMD_HELP, CMD_VERSION, CMD_EXPLAIN, CMD_CHECK, CMD_CHECK_OPS, CMD_EMIT, CMD_RUN } CommandKind;

/* What --emit= (or --explain-fusion) shows. */
typedef enum {
    VIEW_TOKENS, VIEW_AST, VIEW_IR, VIEW_FUSED, VIEW_PLAN, VIEW_C, VIEW_CUDA, VIEW_PTX, VIEW_EXPLAIN
} View;

typedef struct {
    const char *name;
    int64_t value;
} SizeOption;

typedef struct {
    CommandKind kind;
    const char *file;
    const char *entry;      /* --entry: the one entry to show or run */
    const char *code;       /* --explain CODE */
    TypeBinding *types;     /* --type ALIAS=TYPE */
    int op_checks;          /* --op-checks: DPP_CHECK_OPS_WARN, _ERROR or _OFF */
    int ntypes;
    /* --emit and --explain-fusion */
    View view;
    const char *arch;       /* --emit=ptx */
    bool float64;           /* the program checked with every f32 made f64 */
    CompileOptions compile; /* fusion and emission options of the views */
    SizeOption *sizes;      /* --size NAME=VALUE, for the plan */
    int nsizes;
    /* run */
    dpp_target target;
    dpp_options options;
    bool stats;
    int repeat;             /* runs after the first, for a median time */
    char **args;            /* the entry's arguments, in order */
    int arg_count;
    char **outputs;         /* -o files, in order */
    int output_count;
} Command;

/* Reads argv into *cmd.  Returns -1 when the command is to be carried out,
 * else the exit status (0 after --help, 2 after a usage error, printed). */
int options_parse(int argc, char **argv, Command *cmd);
void command_free(Command *cmd);
/* Prints the explanation of a diagnostic code; returns the exit status. */
int explain_code(const char *code);
extern const char dppc_usage[];

/* The front end's results for one file. */
typedef struct {
    Arena *arena;
    Source *source;
    TokenList tokens;
    Program *program;
    Diag diag;
} Compilation;

/* Runs the entry cmd->entry of c on cmd->target; returns the exit status. */
int run_entry(const Compilation *c, const Command *cmd);

#endif
