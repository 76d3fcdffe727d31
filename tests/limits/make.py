"""Writes the programs of tests/limits/: one at each of the compiler's fixed
capacities and one past it (the ones past it must give a located error),
and programs past the capacities that were fixed (they must run).  Each
file starts with its expectations:

  // run: ARG ...          the entry 'e' is run with these arguments
  // expect: TEXT          ...and prints TEXT on every target
  // error: TEXT           or: checking it fails with TEXT at a location
  // targets: cpu          the error is the compiled targets' only (then
                           `check` passes and the interpreter is not run)

usage: make.py [FOLDER]   (default: the folder of this script)
"""
import os
import sys

folder = sys.argv[1] if len(sys.argv) > 1 else os.path.dirname(os.path.abspath(__file__))
programs = {}


def add(name, header, body):
    programs[name] = "".join(f"// {line}\n" for line in header) + body + "\n"


def tuple_of(n):
    return ", ".join(["f32"] * n), ", ".join(f"f32(i) + {k}.0" for k in range(n))


# tuples and records: at most 64 fields (DSL_MAX_FIELDS)
for n in (64, 65):
    ty, items = tuple_of(n)
    if n == 64:
        add("tuple_type_64.dpp", ["run: 2", "expect: 64"],
            f"entry e(m: i32) -> i32 = {{ let t = map(|i| ({items}), iota(m)); i32(t[1].63) }}")
    else:
        add("tuple_type_65.dpp", ["error: tuples have at most 64 fields"],
            f"entry e(m: i32) -> [m]({ty}) = map(|i| ({items}), iota(m))")
    lit = ", ".join(f"{k}.0" for k in range(n))
    add(f"tuple_literal_{n}.dpp", ["run: 1", "expect: 63"] if n == 64 else ["error: tuples have at most 64 fields"],
        f"entry e(m: i32) -> f32 = ({lit}).63")
    fields = ", ".join(f"f{k}: i32" for k in range(n))
    args = ", ".join(str(k) for k in range(n))
    add(f"record_{n}.dpp", ["run: 1", "expect: 63"] if n == 64 else ["error: records have at most 64 fields"],
        f"type R = {{ {fields} }}\nentry e(m: i32) -> i32 = R({args}).f63")
# a tuple wider than the 16 fields the C dialect once cut structs at
ty, items = tuple_of(18)
add("tuple_result_18.dpp", ["run: 2", "expect: [(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17), "
                            "(1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18)]"],
    f"entry e(m: i32) -> [m]({ty}) = map(|i| ({items}), iota(m))")
# functions and lambdas: at most 64 parameters (DSL_MAX_PARAMS)
for n in (64, 65):
    params = ", ".join(f"a{k}: i32" for k in range(n))
    args = ", ".join(f"m + {k}" for k in range(n))
    add(f"params_{n}.dpp", ["run: 1", "expect: 65"] if n == 64 else ["error: a function has at most 64 parameters"],
        f"fn f({params}) -> i32 = a0 + a{n - 1}\nentry e(m: i32) -> i32 = f({args})")
# map: a function and at most 8 arrays
for n in (8, 9):
    names = ", ".join(f"a{k}" for k in range(n))
    add(f"map_arrays_{n}.dpp", ["run: 3", "expect: [0, 8, 16]"] if n == 8 else ["error: map takes 2 to 9 arguments"],
        f"entry e(m: i32) -> [m]i32 = map(|{names}| {' + '.join(f'a{k}' for k in range(n))}, "
        f"{', '.join(['iota(m)'] * n)})")
# brackets nested at most 256 deep (DSL_MAX_NESTING)
for n in (255, 257):
    add(f"nesting_{n}.dpp", ["run: 2", "expect: 3"] if n == 255 else ["error: nesting too deep"],
        f"entry e(m: i32) -> i32 = {'(' * n}m + 1{')' * n}")
# expression trees at most 2,000 high (DSL_MAX_DEPTH): a long sum is a
# tall tree; its generated C nests at most 48 brackets (temporaries)
add("sum_1990.dpp", ["run: 0.5", "expect: 995"], "entry e(x: f32) -> f32 = x" + " + x" * 1989)
add("sum_3000.dpp", ["error: expression nested too deep"], "entry e(x: f32) -> f32 = x" + " + x" * 2999)
add("sum_300.dpp", ["run: 1.0", "expect: 300"], "entry e(x: f32) -> f32 = x" + " + x" * 299)
# else-if chains, as deep as the nesting limit allows
add("if_chain_250.dpp", ["run: 249", "expect: 498"],
    "entry e(x: i32) -> i32 = " + " ".join(f"if x == {i} then {2 * i} else" for i in range(250)) + " -1")
# an array literal indexed at run time: a balanced select, not a chain
add("array_literal_1000.dpp", ["run: 999", "expect: 999.5"],
    "entry e(i: i32) -> f32 = [" + ", ".join(f"{k}.5" for k in range(1000)) + "][i]")
# 30,000 lets in a row (their 1.8 MB of C take clang 20 s: 10,000 here)
add("lets_10000.dpp", ["run: 1.0", "expect: 10001"],
    "entry e(x: f32) -> f32 {\n" + "".join(f"    let v{i} = {'x' if i == 0 else f'v{i - 1}'} + 1.0;\n"
                                           for i in range(10000)) + "    v9999\n}")
# 600 maps fused into one scan kernel (past the emitter's old 512 nodes)
add("kernel_600_nodes.dpp", ["run: 5", "expect: [2, 4, 6, 8, 10]"],
    "op add(a: f32, b: f32) -> f32 neutral 0.0 = a + b\nentry e(m: i32) -> [m]f32 {\n"
    "    let a0 = map(|v| f32(v) * 0.0 + 1.0, iota(m));\n"
    + "".join(f"    let a{i} = map(|v| v * 0.5 + 1.0, a{i - 1});\n" for i in range(1, 600))
    + "    scan(add, a599)\n}")
# inlining: each function calls the one before twice; 12 deep is 4,096
# calls (it compiles), 40 deep is 2^40: on the compiled targets, which
# inline every call, a located error, not 21 GB (the interpreter calls)
for depth, header in ((12, ["run: 1.0", "expect: 4096"]),
                      (40, ["error: too large once its calls are inlined", "targets: cpu"])):
    lines = ["fn g0(x: f32) -> f32 = x"]
    lines += [f"fn g{i}(x: f32) -> f32 = g{i - 1}(x) + g{i - 1}(x * 1.0)" for i in range(1, depth + 1)]
    add(f"inline_doubling_{depth}.dpp", header, "\n".join(lines) + f"\nentry e(x: f32) -> f32 = g{depth}(x)")

for old in os.listdir(folder):
    if old.endswith(".dpp"):
        os.remove(os.path.join(folder, old))
for name, text in programs.items():
    with open(os.path.join(folder, name), "w") as f:
        f.write(text)
print(f"wrote {len(programs)} programs to {folder}")
