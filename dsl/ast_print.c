/* ast_print.c: `dppc --emit=ast`, the typed AST as indented S-expressions.
 *
 * Each node prints its kind, its payload and, once checked, its type, so
 * golden tests can assert what the checker inferred (literal types,
 * extents) without depending on memory layout.
 */
#include "dsl.h"

static void indent(FILE *out, int level)
{
    for (int i = 0; i < level; i++)
        fputs("  ", out);
}

static void print_type_suffix(FILE *out, const Expr *e)
{
    if (e->type) {
        fputs(" : ", out);
        type_print(out, e->type);
    }
}

static void print_pattern(FILE *out, const Pattern *p)
{
    switch (p->kind) {
    case PAT_NAME: fputs(p->name, out); break;
    case PAT_WILDCARD: fputc('_', out); break;
    case PAT_TUPLE:
        fputc('(', out);
        for (int i = 0; i < p->count; i++) {
            if (i)
                fputs(", ", out);
            print_pattern(out, p->items[i]);
        }
        fputc(')', out);
        break;
    }
}

static void print_expr(FILE *out, const Expr *e, int level);

static void print_children(FILE *out, Expr *const *items, int count, int level)
{
    for (int i = 0; i < count; i++) {
        fputc('\n', out);
        print_expr(out, items[i], level);
    }
}

static void print_expr(FILE *out, const Expr *e, int level)
{
    indent(out, level);
    switch (e->kind) {
    case E_INT:
        fprintf(out, "(int %llu", (unsigned long long)e->as.int_lit.value);
        break;
    case E_FLOAT:
        fprintf(out, "(float %.17g", e->as.float_lit.value);
        break;
    case E_BOOL:
        fprintf(out, "(bool %s", e->as.bool_lit ? "true" : "false");
        break;
    case E_NAME:
        fprintf(out, "(name %s", e->as.name.name);
        break;
    case E_WILDCARD:
        fputs("(_", out);
        break;
    case E_UNARY:
        fprintf(out, "(unary %s", lex_token_name(e->as.unary.op));
        print_type_suffix(out, e);
        fputc('\n', out);
        print_expr(out, e->as.unary.operand, level + 1);
        fputc(')', out);
        return;
    case E_BINARY:
        fprintf(out, "(binary %s", lex_token_name(e->as.binary.op));
        print_type_suffix(out, e);
        fputc('\n', out);
        print_expr(out, e->as.binary.left, level + 1);
        fputc('\n', out);
        print_expr(out, e->as.binary.right, level + 1);
        fputc(')', out);
        return;
    case E_CALL:
        fputs("(call", out);
        print_type_suffix(out, e);
        fputc('\n', out);
        print_expr(out, e->as.call.callee, level + 1);
        print_children(out, e->as.call.args, e->as.call.count, level + 1);
        fputc(')', out);
        return;
    case E_INDEX:
        fputs("(index", out);
        print_type_suffix(out, e);
        fputc('\n', out);
        print_expr(out, e->as.index.base, level + 1);
        fputc('\n', out);
        print_expr(out, e->as.index.index, level + 1);
        fputc(')', out);
        return;
    case E_FIELD:
        if (e->as.field.name)
            fprintf(out, "(field .%s", e->as.field.name);
        else
            fprintf(out, "(field .%d", e->as.field.position);
        print_type_suffix(out, e);
        fputc('\n', out);
        print_expr(out, e->as.field.base, level + 1);
        fputc(')', out);
        return;
    case E_TUPLE:
    case E_ARRAY_LIT:
        fputs(e->kind == E_TUPLE ? "(tuple" : "(array", out);
        print_type_suffix(out, e);
        print_children(out, e->as.list.items, e->as.list.count, level + 1);
        fputc(')', out);
        return;
    case E_IF:
        fputs("(if", out);
        print_type_suffix(out, e);
        fputc('\n', out);
        print_expr(out, e->as.if_.cond, level + 1);
        fputc('\n', out);
        print_expr(out, e->as.if_.then_branch, level + 1);
        fputc('\n', out);
        print_expr(out, e->as.if_.else_branch, level + 1);
        fputc(')', out);
        return;
    case E_LAMBDA:
        fputs("(lambda (", out);
        for (int i = 0; i < e->as.lambda.count; i++)
            fprintf(out, "%s%s", i ? " " : "", e->as.lambda.params[i].name);
        fputc(')', out);
        if (e->type && e->type->kind == T_FUNC) {
            fputs(" : (", out);
            for (int i = 0; i < e->type->count; i++) {
                if (i)
                    fputs(", ", out);
                type_print(out, e->type->fields[i]);
            }
            fputs(") -> ", out);
            type_print(out, e->type->elem);
        }
        fputc('\n', out);
        print_expr(out, e->as.lambda.body, level + 1);
        fputc(')', out);
        return;
    case E_BLOCK:
        fputs("(block", out);
        print_type_suffix(out, e);
        for (int i = 0; i < e->as.block.count; i++) {
            fputc('\n', out);
            indent(out, level + 1);
            fputs("(let ", out);
            print_pattern(out, e->as.block.patterns[i]);
            fputc('\n', out);
            print_expr(out, e->as.block.values[i], level + 2);
            fputc(')', out);
        }
        fputc('\n', out);
        print_expr(out, e->as.block.result, level + 1);
        fputc(')', out);
        return;
    case E_LOOP:
        fputs("(loop ", out);
        print_pattern(out, e->as.loop.state);
        fprintf(out, " for %s", e->as.loop.index_name);
        print_type_suffix(out, e);
        fputc('\n', out);
        print_expr(out, e->as.loop.init, level + 1);
        fputc('\n', out);
        print_expr(out, e->as.loop.count, level + 1);
        fputc('\n', out);
        print_expr(out, e->as.loop.body, level + 1);
        fputc(')', out);
        return;
    }
    print_type_suffix(out, e);
    fputc(')', out);
}

void ast_print(FILE *out, const Source *source, const Program *program)
{
    (void)source;
    static const char *const kinds[] = {"fn", "op", "entry", "type", "const"};
    for (int i = 0; i < program->count; i++) {
        const Decl *d = program->decls[i];
        fprintf(out, "(%s %s", kinds[d->kind], d->name);
        if (d->kind == DECL_TYPE) {
            if (d->type) {
                fputc(' ', out);
                type_print(out, d->type);
            }
            fputs(")\n", out);
            continue;
        }
        if (d->kind != DECL_CONST) {
            fputs(" (", out);
            for (int p = 0; p < d->param_count; p++) {
                fprintf(out, "%s%s", p ? " " : "", d->params[p].name);
                if (d->param_types) {
                    fputs(": ", out);
                    type_print(out, d->param_types[p]);
                }
            }
            fputc(')', out);
            if (d->result_type) {
                fputs(" -> ", out);
                type_print(out, d->result_type);
            }
        }
        if (d->neutral) {
            fputs("\n  (neutral\n", out);
            print_expr(out, d->neutral, 2);
            fputc(')', out);
        }
        if (d->absorbing) {
            fputs("\n  (absorbing\n", out);
            print_expr(out, d->absorbing, 2);
            if (d->tolerance) {
                fputc('\n', out);
                print_expr(out, d->tolerance, 2);
            }
            fputc(')', out);
        }
        fputc('\n', out);
        print_expr(out, d->body, 1);
        fputs(")\n", out);
    }
}
