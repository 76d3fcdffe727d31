/* emit_packet.c: the C dialect's element loop in packets of SIMD lanes.
 *
 * A map whose element does sequential work (a ray's samples: a loop of the
 * kernel's nest, a scan or a reduce along an inner axis) is printed as one
 * element at a time (emit.c), which LLVM cannot vectorise: it vectorises
 * innermost loops only, and the innermost loop here is the element's own.
 * In packets, DPP_PACKET consecutive elements go side by side: the element's
 * body is cut where its loops open and close, into straight runs and loops
 * at the element level, and each piece becomes a loop over the lanes,
 *
 *     for (e0 = begin; e0 < end; e0 += DPP_PACKET) {
 *         for (pk = 0; pk < DPP_PACKET; pk++) { the ray's set-up }
 *         for (k = 0; k < n; k++)
 *             for (pk = 0; pk < DPP_PACKET; pk++) { sample k of lane pk }
 *         for (pk = 0; pk < DPP_PACKET; pk++) { the ray's result }
 *     }
 *
 * whose innermost loop, over the lanes, LLVM vectorises (the prelude's
 * packet_c.h gives the branch-free gathers, samples and lookups that make
 * it vectorisable).  What one piece computes and a later one reads (the
 * ray's direction, an accumulator) lives in lane arrays, one per scalar
 * leaf of its type (so a lane's loads and stores are contiguous).  A reduce
 * that stops at its absorbing element sets its lane's flag instead of
 * leaving the loop, and the loop ends once every lane's flag is set.
 * Lanes past the range's end repeat its last element (the same value
 * stored to the same place).  Each lane does the operations a single
 * element does, in the same order, so the results are the same bits.
 *
 * The pieces are cut from the printed text of the element's body: at the
 * element level every statement is one line at the body's indent, a
 * declaration being "[const ]TYPE NAME[ = VALUE];".  Anything else at that
 * level (a loop inside an expression, a declaration of another form) makes
 * emit_packet_loop decline, and the phase is printed an element at a time.
 */
#include "emit.h"

#include <ctype.h>

/* A loop over the lanes: vectorised DPP_PACKET (8) wide, and not
 * unrolled first (LLVM unrolls a loop of 8 whole before it would vectorise
 * it, and then tries the loop around it instead) */
static const char lanes_pragma[] = "_Pragma(\"clang loop vectorize(enable) vectorize_width(8) unroll(disable)\")";

/* the element level's indent in the run phase (emit_c.c) */
#define PK_INDENT 8

/* (a kernel with a split segment, k->split, takes packets in its run phase:
 * the split's own phases are printed apart) */
static void find_loop(const IrExpr *e, void *ctx)
{
    bool *found = ctx;
    if (e->kind == X_LOOP)
        *found = true;
    else if (!*found)
        ir_each_child(e, find_loop, ctx);
}

/* a node's element holds a loop over scalar state (X_LOOP), which the
 * packets take where it lies at the element level (emit_expr.c) */
static bool has_scalar_loop(const IrKernel *k)
{
    bool found = false;
    for (int i = 0; i < k->nnodes && !found; i++)
        if (k->nodes[i]->value)
            find_loop(k->nodes[i]->value, &found);
    return found;
}

bool emit_packet_eligible(Emit *E, const IrKernel *k)
{
    /* (counted samples would count those of both sides of an if) */
    if (E->dialect != DIALECT_C || E->debug || E->ir->options.no_packets || E->ir->options.count_samples || (k->strategy != STRAT_ELEMENTS && k->strategy != STRAT_SEGMENTS) ||
        k->npar < 1 || k->hist || k->scan || (k->nloops < 1 && !has_scalar_loop(k)))
        return false;
    for (int l = 0; l < k->nloops; l++)
        if (k->loops[l].parent >= 0)
            return false; /* the lanes' loop would not be innermost */
    /* A nest of maps alone (a 2-D map's rows): nothing carries from one
     * step of the inner loop to the next, and LLVM vectorises that loop
     * itself, over neighbouring elements of a row (contiguous loads),
     * where packets would put rows side by side (a gather a lane) */
    bool carried = has_scalar_loop(k);
    for (int i = 0; i < k->nnodes && !carried; i++)
        carried = k->nodes[i]->kind != N_MAP;
    return carried;
}

/* ---- the element body's text ---- */

typedef struct {
    const char *name;  /* the variable */
    const char *type;  /* its C type */
    bool is_const;
    int piece;         /* the piece that declares it */
} PkVar;

typedef struct {
    size_t begin, end; /* its text in the body */
    int loop;          /* its index in E->packet_loops, or -1 for a straight run */
} PkPiece;

static bool ident_char(char c) { return isalnum((unsigned char)c) || c == '_'; }

/* whether the identifier `name` occurs in text[begin, end) */
static bool mentions(const char *text, size_t begin, size_t end, const char *name)
{
    size_t n = strlen(name);
    for (size_t i = begin; i + n <= end; i++)
        if (text[i] == name[0] && !strncmp(text + i, name, n) && (i == begin || !ident_char(text[i - 1])) &&
            (i + n == end || !ident_char(text[i + n])))
            return true;
    return false;
}

/* The C type name's scalar leaves: their paths (".v[1]", ".f0.v[2]") and
 * scalar types, appended from *count; false for a name it does not know. */
#define PK_MAX_LEAVES 64
static bool leaves(Emit *E, const char *type, const char *prefix, const char **paths, const char **types, int *count)
{
    static const char *const scalars[] = {"float", "double", "int32_t", "int64_t", "uint8_t", "uint16_t",
                                          "uint32_t", "dpp_bool", "dpp_f16"};
    for (size_t i = 0; i < sizeof scalars / sizeof scalars[0]; i++)
        if (!strcmp(type, scalars[i])) {
            if (*count >= PK_MAX_LEAVES)
                return false;
            paths[*count] = prefix;
            types[(*count)++] = scalars[i];
            return true;
        }
    static const struct { const char *s, *c; } bases[] = {
        {"f32", "float"}, {"f64", "double"}, {"i32", "int32_t"}, {"i64", "int64_t"},
        {"u8", "uint8_t"}, {"u16", "uint16_t"}, {"bool", "dpp_bool"}};
    const char *x = strrchr(type, 'x');
    int width = x && x[1] >= '2' && x[1] <= '4' && !x[2] ? x[1] - '0' : 0;
    char base[8] = "";
    if (width && !strncmp(type, "dpp_", 4) && x - type - 4 > 0 && x - type - 4 < (int)sizeof base)
        memcpy(base, type + 4, (size_t)(x - type - 4));
    if (base[0]) {
        for (size_t b = 0; b < sizeof bases / sizeof bases[0]; b++)
            if (!strcmp(base, bases[b].s)) {
                for (int i = 0; i < width; i++)
                    if (!leaves(E, bases[b].c, fmt(E, "%s.v[%d]", prefix, i), paths, types, count))
                        return false;
                return true;
            }
        return false;
    }
    for (int t = 0; t < E->ntypes; t++)
        if (!strcmp(type, E->type_names[t])) {
            const Type *tt = E->type_defs[t];
            for (int f = 0; f < tt->count; f++)
                if (!leaves(E, emit_type_name(E, tt->fields[f]), fmt(E, "%s.f%d", prefix, f), paths, types, count))
                    return false;
            return true;
        }
    return false;
}

/* Parses a line of the element level as a declaration; false if it is not
 * one (a statement).  *bad when it looks like a declaration of another form. */
static bool declaration(Emit *E, const char *s, size_t len, PkVar *v, bool *bad)
{
    size_t i = 0;
    bool is_const = false;
    if (len > 6 && !strncmp(s, "const ", 6)) {
        is_const = true;
        i = 6;
    }
    size_t t0 = i;
    while (i < len && ident_char(s[i]))
        i++;
    if (i == t0 || i >= len || s[i] != ' ')
        return false;
    const char *type = arena_strndup(E->ir->arena, s + t0, i - t0);
    static const char *const keywords[] = {"return", "if", "else", "for", "while", "do", "goto", "break", "continue"};
    for (size_t k = 0; k < sizeof keywords / sizeof keywords[0]; k++)
        if (!strcmp(type, keywords[k]))
            return false;
    size_t n0 = ++i;
    if (n0 < len && s[n0] == '*') {
        *bad = true; /* a pointer: not a value the lanes can carry */
        return false;
    }
    while (i < len && ident_char(s[i]))
        i++;
    if (i == n0)
        return false; /* "x = ...", "x++": a statement */
    const char *paths[PK_MAX_LEAVES], *types[PK_MAX_LEAVES];
    int count = 0;
    if (!leaves(E, type, "", paths, types, &count)) {
        *bad = true; /* an unknown type, or not a declaration at all: decline */
        return false;
    }
    bool ends = (i < len && s[i] == ';' && i + 1 == len) || (i + 3 <= len && !strncmp(s + i, " = ", 3) && s[len - 1] == ';');
    if (!ends) {
        *bad = true; /* several names, an array: not a form the packets take */
        return false;
    }
    *v = (PkVar){.name = arena_strndup(E->ir->arena, s + n0, i - n0), .type = type, .is_const = is_const};
    return true;
}

/* the bytes of a scalar leaf's C type */
static int leaf_bytes(const char *type)
{
    static const struct { const char *name; int bytes; } sizes[] = {
        {"float", 4}, {"double", 8}, {"int32_t", 4}, {"int64_t", 8}, {"uint8_t", 1},
        {"uint16_t", 2}, {"uint32_t", 4}, {"dpp_bool", 1}, {"dpp_f16", 2}};
    for (size_t i = 0; i < sizeof sizes / sizeof sizes[0]; i++)
        if (!strcmp(type, sizes[i].name))
            return sizes[i].bytes;
    return 8;
}

/* ---- printing ---- */

/* A packet whose lanes lie in one row of the kernel's last parallel axis
 * (PkRow): the element's coordinates are the row's, the same in every lane,
 * and the first lane's last coordinate plus the lane, so that LLVM sees a
 * read along the row as one contiguous vector load and a read at the outer
 * coordinates alone as one load for every lane (in lane arrays they would be
 * gathers, of values it cannot know are consecutive or equal). */
typedef struct {
    int naxes;
    const char *vars[IR_MAX_AXES]; /* the axes' variables, the last one's last */
    int tile;                      /* the most lanes a row tile takes */
} PkRow;

/* A row packet is a tile: as many lanes as the row, the range and its lane
 * arrays allow (up to row->tile), its count pk_count, so
 * that each step of its loops reads a stretch of each row it reads, and a
 * loop's step is printed once for all of them (the occupancy grid's pass
 * over columns reads 81 rows a step; eight lanes wide it took 8 bytes of
 * each, and it waited on memory: bench/results/cpu-2026-12-18-grid-tiles.md).
 * Each lane still does its element's operations in their order.  Its
 * loops over the lanes are vectorised 8 wide with no interleaving (a tile
 * of 8 to 15 lanes is not left to the scalar remainder whole), and the
 * lanes past a multiple of 8 go one at a time, still with the row's
 * coordinates: eight lanes across two rows, a gather and the index's
 * arithmetic a lane, took half the grid's time for 3% of its elements. */
static const char tile_pragma[] = "_Pragma(\"clang loop vectorize(enable) vectorize_width(8) interleave_count(1)\")";

/* the lanes' loop bound and pragma, and the lane arrays' size */
static const char *lane_count(const PkRow *row) { return row ? "pk_count" : "DPP_PACKET"; }
static const char *lane_pragma(const PkRow *row) { return row ? tile_pragma : lanes_pragma; }

/* the coordinate a row packet gives v, if v is one of the axes' variables */
static bool pk_row_load(const PkRow *row, Buf *out, const PkVar *v, const char *indent)
{
    if (!row || !v->is_const || strcmp(v->type, "int64_t"))
        return false;
    for (int d = 0; d < row->naxes; d++)
        if (!strcmp(v->name, row->vars[d])) {
            if (d == row->naxes - 1)
                bprintf(out, "%sconst int64_t %s = pk_row_x + pk;\n", indent, v->name);
            else
                bprintf(out, "%sconst int64_t %s = pk_row_%d;\n", indent, v->name, d);
            return true;
        }
    return false;
}

static void pk_load(Emit *E, Buf *out, const PkVar *v, const char *indent, const PkRow *row)
{
    if (pk_row_load(row, out, v, indent))
        return;
    const char *paths[PK_MAX_LEAVES], *types[PK_MAX_LEAVES];
    int count = 0;
    leaves(E, v->type, "", paths, types, &count);
    if (count == 1 && !paths[0][0]) {
        bprintf(out, "%s%s %s = pk_%s_0[pk];\n", indent, v->type, v->name, v->name);
        return;
    }
    bprintf(out, "%s%s %s;\n", indent, v->type, v->name);
    for (int i = 0; i < count; i++)
        bprintf(out, "%s%s%s = pk_%s_%d[pk];\n", indent, v->name, paths[i], v->name, i);
}

/* the lane's value of v into its lane arrays; unchanged where `keep` (a
 * lane whose loop is done) */
static void pk_store(Emit *E, Buf *out, const PkVar *v, const char *indent, const char *keep)
{
    const char *paths[PK_MAX_LEAVES], *types[PK_MAX_LEAVES];
    int count = 0;
    leaves(E, v->type, "", paths, types, &count);
    /* (the old value into a local first: clang prints `c ? a[i] : x` as a
     * branch, which LLVM makes a conditional store, and then moves what
     * computes x, the lane's loads among them, under that branch) */
    for (int i = 0; i < count; i++)
        if (keep)
            bprintf(out, "%s{ const %s pk_old = pk_%s_%d[pk]; pk_%s_%d[pk] = %s ? pk_old : %s%s; }\n", indent, types[i],
                    v->name, i, v->name, i, keep, v->name, paths[i]);
        else
            bprintf(out, "%spk_%s_%d[pk] = %s%s;\n", indent, v->name, i, v->name, paths[i]);
}

/* text, each line indented by `more` spaces */
static void indented(Buf *out, const char *text, size_t begin, size_t end, int more)
{
    size_t i = begin;
    while (i < end) {
        size_t j = i;
        while (j < end && text[j] != '\n')
            j++;
        if (j > i)
            bprintf(out, "%*s%.*s\n", more, "", (int)(j - i), text + i);
        else
            bprintf(out, "\n");
        i = j + 1;
    }
}

/* the same, in a row tile: the element's coordinates, which its body
 * decodes from its index (a division and a remainder an axis, a lane), are
 * the row's instead (pk_row_load), and the decoding's divisions are left
 * unused for LLVM to drop (in a tile of 200 lanes, 400 divisions) */
static void indented_row(Buf *out, const char *text, size_t begin, size_t end, int more, const PkRow *row)
{
    static const char decl[] = "const int64_t ";
    size_t i = begin;
    while (i < end) {
        size_t j = i;
        while (j < end && text[j] != '\n')
            j++;
        size_t sp = 0;
        while (i + sp < j && text[i + sp] == ' ')
            sp++;
        bool done = false;
        if (row && j - i - sp > sizeof decl - 1 && !strncmp(text + i + sp, decl, sizeof decl - 1)) {
            const char *name = text + i + sp + sizeof decl - 1;
            for (int d = 0; d < row->naxes && !done; d++) {
                size_t n = strlen(row->vars[d]);
                if (!strncmp(name, row->vars[d], n) && !strncmp(name + n, " = ", 3)) {
                    PkVar v = {.name = row->vars[d], .type = "int64_t", .is_const = true};
                    char indent[64];
                    snprintf(indent, sizeof indent, "%*s", (int)(more + sp < 60 ? more + sp : 60), "");
                    done = pk_row_load(row, out, &v, indent);
                }
            }
        }
        if (!done)
            indented(out, text, i, j, more);
        i = j + 1;
    }
}

/* ---- skipping an if's then side ----
 *
 * emit_expr.c marks the then side of a costly if at the top of a packet
 * loop's body ("dpp-pk-skip COND RES" before its block, "dpp-pk-skip-end"
 * after).  Such a loop's step first runs the body up to the if in every lane
 * for its condition alone (it stores nothing), and then, if some lane takes
 * the then side, the whole body in every lane as any packet loop does, and
 * otherwise the body without it, the result zeroed (every lane selects its
 * else side, so the result is the same): aor's slots outside its rays'
 * spans are not computed.  The body up to the if is
 * computed twice where some lane takes it: it is the cheap part, and what it
 * computes does not cross between the loops. */
typedef struct {
    size_t mark, then_begin, then_end, rest; /* the marker, the then block, the end marker's next line */
    const char *cond, *res;
} PkSkip;

static size_t line_end(const char *text, size_t i, size_t end)
{
    while (i < end && text[i] != '\n')
        i++;
    return i;
}

static size_t indent_of(const char *text, size_t i, size_t end)
{
    size_t sp = 0;
    while (i + sp < end && text[i + sp] == ' ')
        sp++;
    return sp;
}

static bool find_skip(Emit *E, const char *text, size_t inner, size_t close, PkSkip *sk)
{
    static const char tag[] = "/* dpp-pk-skip ", end_tag[] = "/* dpp-pk-skip-end */";
    const size_t level = PK_INDENT + 4;
    for (size_t i = inner; i < close;) {
        size_t j = line_end(text, i, close);
        if (indent_of(text, i, j) == level && j - i - level > sizeof tag - 1 &&
            !strncmp(text + i + level, tag, sizeof tag - 1)) {
            const char *p = text + i + level + sizeof tag - 1, *stop = text + j;
            const char *gap = memchr(p, ' ', (size_t)(stop - p));
            const char *last = gap ? memchr(gap + 1, ' ', (size_t)(stop - gap - 1)) : NULL;
            if (!gap || !last || gap == p || last == gap + 1)
                return false;
            sk->cond = arena_strndup(E->ir->arena, p, (size_t)(gap - p));
            sk->res = arena_strndup(E->ir->arena, gap + 1, (size_t)(last - gap - 1));
            for (size_t a = j + 1; a < close;) {
                size_t b = line_end(text, a, close);
                if (indent_of(text, a, b) == level && b - a - level == sizeof end_tag - 1 &&
                    !strncmp(text + a + level, end_tag, sizeof end_tag - 1)) {
                    *sk = (PkSkip){i, j + 1, a, b + 1, sk->cond, sk->res};
                    return true;
                }
                a = b + 1;
            }
            return false;
        }
        i = j + 1;
    }
    return false;
}

/* the declarations at the top of the body before the marker; false if a
 * line there is a declaration of a form the lanes cannot take, or the
 * condition and the result are not among them */
static bool skip_declarations(Emit *E, const char *text, size_t inner, const PkSkip *sk)
{
    bool cond = false, res = false;
    for (size_t i = inner; i < sk->mark;) {
        size_t j = line_end(text, i, sk->mark);
        if (indent_of(text, i, j) == PK_INDENT + 4) {
            PkVar v;
            bool bad = false;
            size_t at = i + PK_INDENT + 4;
            if (declaration(E, text + at, j - at, &v, &bad)) {
                cond |= !strcmp(v.name, sk->cond) && !strcmp(v.type, "dpp_bool");
                res |= !strcmp(v.name, sk->res);
            } else if (bad) {
                return false;
            }
        }
        i = j + 1;
    }
    return cond && res;
}

/* a lane's first lines: its flag where its loop may end it early, pk_real
 * (not a repeat of the last element: what counters count), its element,
 * and where it keeps its first error */
/* what a packet keeps of its lanes' errors (an index into an empty array):
 * PK_BITS, the reads' bits of the function's ix_w (dpp_index_pkb), ORed
 * over the lanes; PK_FIRST, past the function's 64 bits, each lane's
 * first such read, its index and extent (dpp_index_pk) */
enum { PK_FIRST = 1, PK_BITS = 2 };

static void lane_prologue(Buf *out, const char *ind, int loop, bool early, int errors)
{
    if (early)
        bprintf(out, "%sconst int32_t pk_was_done = pk_done%d[pk];\n", ind, loop);
    bprintf(out, "%sconst int pk_real = e0 + pk <= pk_last;\n", ind);
    bprintf(out, "%sconst int64_t e = pk_real ? e0 + pk : pk_last;\n%s(void)e;\n", ind, ind);
    if (errors & PK_FIRST)
        bprintf(out, "%sint64_t pk_w = 0, pk_i = 0, pk_n = 0;\n", ind);
    if (errors & PK_BITS)
        bprintf(out, "%sint64_t pk_b = 0;\n", ind);
}

/* the lane's first error into the packet's, with no branch */
static void lane_errors(Buf *out, const char *ind, int errors, const PkRow *row)
{
    /* (a tile's lanes OR theirs into the function's: a reduction LLVM
     * vectorises, not an array loaded and stored at every step) */
    if (errors & PK_BITS)
        bprintf(out, row ? "%six_w |= pk_b;\n" : "%spk_bw[pk] |= pk_b;\n", ind);
    if (errors & PK_FIRST)
        bprintf(out, "%s{\n%s    const int64_t ew = pk_ew[pk], ei = pk_ei[pk], en = pk_en[pk];\n"
                 "%s    const int first = (pk_w != 0) & (ew == 0);\n"
                 "%s    pk_ew[pk] = first ? pk_w : ew;\n%s    pk_ei[pk] = first ? pk_i : ei;\n"
                 "%s    pk_en[pk] = first ? pk_n : en;\n%s}\n", ind, ind, ind, ind, ind, ind, ind);
}

/* a loop piece whose body has a skippable if: the loop's first line, the
 * lanes' conditions (the body up to the if, which has no effect but its
 * condition: nothing is stored), and the packet's choice between the lanes
 * with the whole body and the lanes without the if's then side */
static void print_skipping(Emit *E, Buf *out, const char *text, const PkPiece *pc, int p, int np, size_t inner,
                           size_t close, const PkSkip *sk, const PkVar *vars, int nvars, const bool *live_in,
                           const bool *crosses, int errors, const PkRow *row)
{
    const int loop = pc->loop;
    const bool early = E->packet_loops[loop].early;
    const char *ind = "                ", *ind2 = "                    ";
    bprintf(out, "%.*s", (int)(inner - pc->begin), text + pc->begin);
    if (early)
        bprintf(out, "            int32_t pk_live = 0;\n");
    bprintf(out, "            int32_t pk_take[%d];\n", row ? row->tile : 8);
    bprintf(out, "            %s\n            for (int pk = 0; pk < %s; pk++) {\n", lane_pragma(row), lane_count(row));
    lane_prologue(out, ind, loop, early, errors);
    for (int v = 0; v < nvars; v++)
        if (live_in[v * np + p] && mentions(text, inner, sk->mark, vars[v].name))
            pk_load(E, out, &vars[v], ind, row);
    indented(out, text, inner, sk->mark, 4);
    bprintf(out, "%spk_take[pk] = %s%s;\n", ind, sk->cond, early ? " & !pk_was_done" : "");
    bprintf(out, "            }\n");
    bprintf(out, "            int32_t pk_any = 0;\n            for (int pk = 0; pk < %s; pk++)\n"
                 "                pk_any |= pk_take[pk];\n", lane_count(row));
    for (int side = 0; side < 2; side++) {
        bprintf(out, side == 0 ? "            if (pk_any) {\n" : "            } else {\n");
        bprintf(out, "                %s\n                for (int pk = 0; pk < %s; pk++) {\n", lane_pragma(row), lane_count(row));
        lane_prologue(out, ind2, loop, early, errors);
        for (int v = 0; v < nvars; v++)
            if (live_in[v * np + p])
                pk_load(E, out, &vars[v], ind2, row);
        if (side == 0) {
            indented(out, text, inner, close, 8);
        } else {
            indented(out, text, inner, sk->mark, 8);
            bprintf(out, "%s__builtin_memset(&%s, 0, sizeof %s);\n", ind2, sk->res, sk->res);
            indented(out, text, sk->rest, close, 8);
        }
        for (int v = 0; v < nvars; v++)
            if (crosses[v] && live_in[v * np + p] && !vars[v].is_const)
                pk_store(E, out, &vars[v], ind2, early ? "pk_was_done" : NULL);
        if (errors)
            lane_errors(out, ind2, errors, row);
        bprintf(out, "                }\n");
    }
    bprintf(out, "            }\n");
    if (early)
        bprintf(out, "            if (!pk_live)\n                break;\n");
    bprintf(out, "        }\n");
}

/* the packet's pieces, each a loop over the lanes (in a row packet, the
 * elements' coordinates from row) */
static void print_pieces(Emit *E, Buf *out, const char *text, const PkPiece *pieces, int np, const PkVar *vars,
                         int nvars, const bool *live_in, const bool *crosses, int errors, const PkRow *row)
{
    for (int p = 0; p < np; p++) {
        const PkPiece *pc = &pieces[p];
        const char *ind = pc->loop >= 0 ? "                " : "            ";
        size_t inner = pc->begin, close = pc->end;
        if (pc->loop >= 0) {
            /* the loop's first line, then the lanes inside it */
            while (inner < pc->end && text[inner] != '\n')
                inner++;
            inner++;
            /* its last line is the closing brace */
            close = pc->end - 1;
            while (close > inner && text[close - 1] != '\n')
                close--;
            if (E->packet_loops[pc->loop].early) {
                bprintf(out, "        int32_t pk_done%d[%d];\n", pc->loop, row ? row->tile : 8);
                bprintf(out, "        for (int pk = 0; pk < %s; pk++)\n            pk_done%d[pk] = 0;\n", lane_count(row), pc->loop);
            }
            PkSkip sk;
            if (find_skip(E, text, inner, close, &sk) && skip_declarations(E, text, inner, &sk)) {
                print_skipping(E, out, text, pc, p, np, inner, close, &sk, vars, nvars, live_in, crosses, errors, row);
                continue;
            }
            bprintf(out, "%.*s", (int)(inner - pc->begin), text + pc->begin);
            if (E->packet_loops[pc->loop].early)
                bprintf(out, "            int32_t pk_live = 0;\n");
            bprintf(out, "            %s\n            for (int pk = 0; pk < %s; pk++) {\n", lane_pragma(row), lane_count(row));
        } else {
            if (pc->end == pc->begin)
                continue;
            bprintf(out, "        %s\n        for (int pk = 0; pk < %s; pk++) {\n", lane_pragma(row), lane_count(row));
        }
        lane_prologue(out, ind, pc->loop, pc->loop >= 0 && E->packet_loops[pc->loop].early, errors);
        for (int v = 0; v < nvars; v++)
            if (live_in[v * np + p])
                pk_load(E, out, &vars[v], ind, row);
        indented_row(out, text, inner, close, 4, row);
        /* what later pieces read: declared here, or updated here */
        for (int v = 0; v < nvars; v++)
            if (crosses[v] && (vars[v].piece == p || (live_in[v * np + p] && !vars[v].is_const)))
                pk_store(E, out, &vars[v], ind,
                         pc->loop >= 0 && E->packet_loops[pc->loop].early ? "pk_was_done" : NULL);
        if (errors)
            lane_errors(out, ind, errors, row);
        if (pc->loop >= 0) {
            bprintf(out, "            }\n");
            if (E->packet_loops[pc->loop].early)
                bprintf(out, "            if (!pk_live)\n                break;\n");
            bprintf(out, "        }\n");
        } else {
            bprintf(out, "        }\n");
        }
    }
}

bool emit_packet_loop(Emit *E, Buf *out, const Buf *body)
{
    if (E->packet_bad || E->npacket_loops == 0 || !body->data)
        return false;
    const char *text = body->data;
    size_t len = body->len;
    /* the pieces: straight runs between the element-level loops */
    PkPiece pieces[2 * 64 + 1];
    int np = 0;
    size_t at = 0;
    for (int l = 0; l < E->npacket_loops; l++) {
        if (E->packet_loops[l].buf != body || E->packet_loops[l].begin < at)
            return false;
        pieces[np++] = (PkPiece){at, E->packet_loops[l].begin, -1};
        pieces[np++] = (PkPiece){E->packet_loops[l].begin, E->packet_loops[l].end, l};
        at = E->packet_loops[l].end;
    }
    pieces[np++] = (PkPiece){at, len, -1};
    /* the declarations at the element level, and nothing the lanes cannot take */
    PkVar *vars = NULL;
    int nvars = 0, cap = 0;
    for (int p = 0; p < np; p++) {
        const PkPiece *pc = &pieces[p];
        size_t i = pc->begin;
        if (pc->loop >= 0) {
            /* a loop's own text: its first line opens it, and nothing inside
             * it may be a loop or leave one */
            size_t first = i;
            while (first < pc->end && text[first] != '\n')
                first++;
            if (mentions(text, first, pc->end, "for") || mentions(text, first, pc->end, "while") ||
                mentions(text, first, pc->end, "break") || mentions(text, first, pc->end, "goto") ||
                mentions(text, first, pc->end, "continue"))
                return false;
            continue;
        }
        if (mentions(text, pc->begin, pc->end, "for") || mentions(text, pc->begin, pc->end, "while") ||
            mentions(text, pc->begin, pc->end, "break") || mentions(text, pc->begin, pc->end, "goto") ||
            mentions(text, pc->begin, pc->end, "continue") || mentions(text, pc->begin, pc->end, "return"))
            return false;
        while (i < pc->end) {
            size_t j = i;
            while (j < pc->end && text[j] != '\n')
                j++;
            size_t sp = 0;
            while (i + sp < j && text[i + sp] == ' ')
                sp++;
            if (sp == PK_INDENT) {
                PkVar v;
                bool bad = false;
                if (declaration(E, text + i + sp, j - i - sp, &v, &bad)) {
                    v.piece = p;
                    if (nvars == cap) {
                        cap = cap ? 2 * cap : 32;
                        PkVar *grown = arena_alloc(E->ir->arena, sizeof(PkVar) * (size_t)cap);
                        if (nvars)
                            memcpy(grown, vars, sizeof(PkVar) * (size_t)nvars);
                        vars = grown;
                    }
                    vars[nvars++] = v;
                } else if (bad) {
                    return false;
                }
            } else if (sp < PK_INDENT && j > i) {
                return false; /* not the body's shape */
            }
            i = j + 1;
        }
    }
    /* which pieces each variable is read in, after the one declaring it */
    bool *live_in = arena_alloc(E->ir->arena, sizeof(bool) * (size_t)(nvars ? nvars : 1) * (size_t)np);
    memset(live_in, 0, sizeof(bool) * (size_t)(nvars ? nvars : 1) * (size_t)np);
    bool *crosses = arena_alloc(E->ir->arena, sizeof(bool) * (size_t)(nvars ? nvars : 1));
    memset(crosses, 0, sizeof(bool) * (size_t)(nvars ? nvars : 1));
    for (int v = 0; v < nvars; v++)
        for (int p = vars[v].piece + 1; p < np; p++)
            if (mentions(text, pieces[p].begin, pieces[p].end, vars[v].name))
                live_in[v * np + p] = crosses[v] = true;
    int errors = (strstr(text, "dpp_index_pk(") ? PK_FIRST : 0) | (strstr(text, "dpp_index_pkb(") ? PK_BITS : 0);

    /* Row tiles where a loop reads at the last axis's coordinate (a
     * column's reduce, reading along rows): a tile inside one row takes the
     * row's coordinates (PkRow); a packet across rows or the range's end,
     * the lanes' own.  (Not where only the set-up reads it, as a ray's
     * pixel: the lanes' loops gain nothing, and the code would double.) */
    const IrKernel *k = E->k;
    PkRow row = {0};
    bool rows = k && k->npar >= 1 && k->npar <= IR_MAX_AXES;
    if (rows) {
        row.naxes = k->npar;
        for (int d = 0; d < k->npar; d++)
            row.vars[d] = emit_axis_var(E, k->par[d]);
        rows = false;
        for (int v = 0; v < nvars && !rows; v++)
            if (!strcmp(vars[v].name, row.vars[k->npar - 1]) && vars[v].is_const && !strcmp(vars[v].type, "int64_t"))
                for (int p = 0; p < np && !rows; p++)
                    rows = pieces[p].loop >= 0 && live_in[v * np + p];
    }
    /* the lane arrays: one a scalar leaf of each variable that crosses
     * between pieces; a tile's within 8 KiB (a core's first-level cache
     * holds them while each step walks them) */
    typedef struct { const char *type; int var, leaf; } PkArray;
    PkArray *arrays = arena_alloc(E->ir->arena, sizeof(PkArray) * (size_t)(nvars ? nvars : 1) * PK_MAX_LEAVES);
    int narrays = 0, per_lane = (errors & PK_FIRST ? 24 : 0) + 4 * (E->npacket_loops + 1), size = 8;
    for (int v = 0; v < nvars; v++) {
        if (!crosses[v])
            continue;
        const char *paths[PK_MAX_LEAVES], *types[PK_MAX_LEAVES];
        int count = 0;
        leaves(E, vars[v].type, "", paths, types, &count);
        for (int i = 0; i < count; i++) {
            arrays[narrays++] = (PkArray){types[i], v, i};
            per_lane += leaf_bytes(types[i]);
        }
    }
    row.tile = 8192 / per_lane / 8 * 8;
    row.tile = row.tile > 256 ? 256 : row.tile;
    row.tile = row.tile < 8 ? 8 : row.tile;
    if (rows)
        size = row.tile;

    if (errors & PK_BITS)
        bprintf(out, "    int64_t pk_bw[DPP_PACKET] = {0};\n");
    bprintf(out, "    for (int64_t e0 = begin, pk_step = DPP_PACKET; e0 < end; e0 += pk_step) {\n");
    bprintf(out, "        const int64_t pk_last = end - 1;\n");
    for (int a = 0; a < narrays; a++)
        bprintf(out, "        %s pk_%s_%d[%d];\n", arrays[a].type, vars[arrays[a].var].name, arrays[a].leaf, size);
    if (errors & PK_FIRST)
        bprintf(out, "        int64_t pk_ew[%d] = {0}, pk_ei[%d] = {0}, pk_en[%d] = {0};\n", size, size, size);
    if (rows) {
        bprintf(out, "        int64_t pk_row_rest = e0;\n");
        for (int d = k->npar - 1; d >= 0; d--) {
            const char *n = emit_extent_var(E, k->par[d]);
            char name[32];
            if (d == k->npar - 1)
                snprintf(name, sizeof name, "pk_row_x");
            else
                snprintf(name, sizeof name, "pk_row_%d", d);
            if (d == 0)
                bprintf(out, "        const int64_t %s = pk_row_rest;\n", name);
            else
                bprintf(out, "        const int64_t %s = pk_row_rest %% %s;\n        pk_row_rest /= %s;\n", name, n, n);
        }
        bprintf(out, "        (void)pk_row_rest;\n");
        /* the tile: what is left of the row and of the range, at most
         * row.tile (LLVM's scalar remainder takes its last lanes past a
         * multiple of 8).  Fewer than 16 lanes that do not reach the row's
         * end (a chunk's last, or each of a 1-D map's chunks of 8 long
         * segments) take a packet of 8 instead, whose lanes' state stays in
         * registers (a tile's is in its arrays, a store and a load at each
         * step: a 2500-step segment's sum took 1.2x the time); so do rows
         * shorter than a packet */
        const char *extent = emit_extent_var(E, k->par[k->npar - 1]);
        bprintf(out, "        int64_t pk_count = %s - pk_row_x < end - e0 ? %s - pk_row_x : end - e0;\n", extent, extent);
        bprintf(out, "        pk_count = pk_count < %d ? pk_count : %d;\n", row.tile, row.tile);
        bprintf(out, "        if (%s >= DPP_PACKET && (pk_count >= 16 || pk_count == %s - pk_row_x)) {\n", extent, extent);
        bprintf(out, "            pk_step = pk_count;\n");
        print_pieces(E, out, text, pieces, np, vars, nvars, live_in, crosses, errors, &row);
        bprintf(out, "        } else {\n");
        bprintf(out, "            pk_step = DPP_PACKET;\n");
        print_pieces(E, out, text, pieces, np, vars, nvars, live_in, crosses, errors, NULL);
        bprintf(out, "        }\n");
    } else {
        print_pieces(E, out, text, pieces, np, vars, nvars, live_in, crosses, errors, NULL);
    }
    if (errors & PK_FIRST) {
        bprintf(out, "        for (int pk = 0; pk < pk_step; pk++)\n");
        bprintf(out, "            if (pk_ew[pk] && DPP_CLAIM(&status[0], pk_ew[pk])) {\n");
        bprintf(out, "                status[1] = pk_ei[pk];\n                status[2] = pk_en[pk];\n            }\n");
    }
    bprintf(out, "    }\n");
    if (errors & PK_BITS) /* for the function's dpp_claim_site */
        bprintf(out, "    for (int pk = 0; pk < DPP_PACKET; pk++)\n        ix_w |= pk_bw[pk];\n");
    return true;
}
