#!/usr/bin/env bash
# cmake --install into a fresh prefix, then from it: a CMake project
# (find_package(dpp 0.1)) and a Makefile project (pkg-config) build and run
# the example against libdpp.so; the installed dppc runs; the installed
# dpprender reads its programs from PREFIX/share/dpp (shown by breaking
# the installed copy); libdpp.so exports dpp_* and nothing else.
# usage: check_install.sh BUILD_DIR SOURCE_DIR [CFLAGS for the outside programs]
set -euo pipefail
build=$1 src=$2 flags=${3:-}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
prefix=$work/prefix
cmake --install "$build" --prefix "$prefix" >/dev/null
lib=$(dirname "$(find "$prefix" -name 'libdpp.so' | head -1)")
fail() { echo "FAIL: $*"; exit 1; }

# find_package
cmake -S "$src/tests/install/cmake_project" -B "$work/cmake" -DCMAKE_PREFIX_PATH="$prefix" \
    -DCMAKE_C_FLAGS="$flags" -DCMAKE_EXE_LINKER_FLAGS="$flags" >/dev/null \
    || fail "find_package(dpp) did not configure"
cmake --build "$work/cmake" >/dev/null || fail "the CMake project did not build"
"$work/cmake/example" || [ $? = 77 ] || fail "the CMake project's example failed"
echo "ok: find_package(dpp 0.1) project"

# pkg-config
mkdir -p "$work/make"
cp "$src/tests/install/make_project/Makefile" "$work/make/"
cp "$src/tests/install/example.c" "$work/"
PKG_CONFIG_PATH="$lib/pkgconfig" make -s -C "$work/make" EXTRA="$flags" >/dev/null || fail "the pkg-config project did not build"
LD_LIBRARY_PATH="$lib" "$work/make/example" || [ $? = 77 ] || fail "the pkg-config project's example failed"
[ "$(PKG_CONFIG_PATH="$lib/pkgconfig" pkg-config --modversion dpp)" = "$("$prefix/bin/dppc" --version | head -1 | cut -d' ' -f2)" ] \
    || fail "dpp.pc's version is not dppc's"
echo "ok: pkg-config project"

# the shared library's interface: the public API only, with a soname
exported=$(nm -D --defined-only "$lib/libdpp.so" | awk '$2 ~ /[TDBR]/ {print $3}' | grep -v '^dpp_' || true)
[ -z "$exported" ] || fail "libdpp.so exports more than dpp_*: $(echo "$exported" | head -5)"
objdump -p "$lib/libdpp.so" | grep -q 'SONAME *libdpp.so.0' || fail "libdpp.so has no soname libdpp.so.0"
echo "ok: libdpp.so exports dpp_* only, soname libdpp.so.0"

# the installed tools
"$prefix/bin/dppc" --version >/dev/null || fail "the installed dppc does not run"
if [ -x "$prefix/bin/dpprender" ]; then
    "$prefix/bin/dpprender" --procedural 8 --size 8x8 --target interp -o "$work/a.png" >/dev/null \
        || fail "the installed dpprender does not render"
    echo "entry broken(" >>"$prefix/share/dpp/renderers/procedural.dpp"
    out=$("$prefix/bin/dpprender" --procedural 8 --size 8x8 --target interp -o "$work/b.png" 2>&1 || true)
    echo "$out" | grep -q "$prefix/share/dpp/renderers/procedural.dpp" \
        || fail "the installed dpprender does not read PREFIX/share/dpp/renderers: $out"
    echo "ok: the installed dpprender reads its programs from PREFIX/share/dpp/renderers"
fi
echo "install: all checks passed"
