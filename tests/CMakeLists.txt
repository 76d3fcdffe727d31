# Tests: cmocka unit tests per room, golden programs, examples checked
# against independent NumPy computations, malformed input, fuzz replay.
find_package(PkgConfig QUIET)
find_path(CMOCKA_INCLUDE_DIR cmocka.h REQUIRED)
find_library(CMOCKA_LIBRARY cmocka REQUIRED)

# The Python that has NumPy: Debian's, even where another python3 is first on PATH.
find_program(DPP_PYTHON NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(NOT DPP_PYTHON)
  find_program(DPP_PYTHON NAMES python3 REQUIRED)
endif()
execute_process(COMMAND ${DPP_PYTHON} -c "import numpy" RESULT_VARIABLE numpy_missing
                OUTPUT_QUIET ERROR_QUIET)
if(numpy_missing)
  message(FATAL_ERROR "dpp tests need NumPy for ${DPP_PYTHON} (apt-get install python3-numpy)")
endif()

# How many random programs the random tests run (compiler/random_programs.py):
# the counts keep the suite near 20 minutes on two cores under the
# sanitizers; -DDPP_RANDOM_PROGRAMS=N runs more: N for the main test, N / 4
# in float64 and through NVRTC, N / 5 against the wrong fusion rule (1000,
# 300, 150 and 200 before 2026-12-17).
set(DPP_RANDOM_PROGRAMS 500 CACHE STRING "random programs the main random test runs")
math(EXPR dpp_random_quarter "${DPP_RANDOM_PROGRAMS} / 4")
math(EXPR dpp_random_fifth "${DPP_RANDOM_PROGRAMS} / 5")

function(dpp_unit_test name source)
  add_executable(${name} ${source})
  target_include_directories(${name} PRIVATE ${CMOCKA_INCLUDE_DIR})
  target_link_libraries(${name} PRIVATE dpp_dsl dpp_runtime ${CMOCKA_LIBRARY})
  target_compile_definitions(${name} PRIVATE DPP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  add_test(NAME unit/${name} COMMAND ${name})
endfunction()

dpp_unit_test(test_lexer dsl/test_lexer.c)
# the C dialect's inline exp, compiled as the JIT compiles kernels (no contraction)
dpp_unit_test(test_expf compiler/test_expf.c)
target_compile_options(test_expf PRIVATE -O2 -ffp-contract=off -fno-math-errno)
target_link_libraries(test_expf PRIVATE m)
dpp_unit_test(test_divisor compiler/test_divisor.c)
target_compile_options(test_divisor PRIVATE -O2)
dpp_unit_test(test_parser dsl/test_parser.c)
dpp_unit_test(test_checker dsl/test_checker.c)
dpp_unit_test(test_interp dsl/test_interp.c)
set_tests_properties(unit/test_interp PROPERTIES LABELS accuracy)
dpp_unit_test(test_npy runtime/test_npy.c)
dpp_unit_test(test_api runtime/test_api.c)
if(DPP_TEST_HOOKS)
  dpp_unit_test(test_oom runtime/test_oom.c)
endif()

file(GLOB golden_programs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/golden/*/*.dpp)
foreach(program ${golden_programs})
  file(RELATIVE_PATH name ${CMAKE_CURRENT_SOURCE_DIR} ${program})
  add_test(NAME ${name} COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/golden/run_golden $<TARGET_FILE:dppc> ${program})
endforeach()

add_test(NAME examples COMMAND ${DPP_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/examples/check_examples.py
         $<TARGET_FILE:dppc> ${PROJECT_SOURCE_DIR}/dsl/examples)
# cmake --install, then projects outside the tree against the installed dpp
# (a sanitized libdpp.so needs the sanitizers in the program that loads it too)
set(DPP_OUTSIDE_FLAGS "")
if(DPP_SANITIZE)
  set(DPP_OUTSIDE_FLAGS "-fsanitize=address,undefined")
endif()
add_test(NAME install/projects COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/install/check_install.sh ${PROJECT_BINARY_DIR}
         ${PROJECT_SOURCE_DIR} "${DPP_OUTSIDE_FLAGS}")
# the Python binding (python/) over this build's libdpp.so, with pytest; a
# sanitized library is loaded into Python with the sanitizers' runtimes first
set(dpp_preload_env "")
if(DPP_SANITIZE)
  execute_process(COMMAND ${CMAKE_C_COMPILER} -print-file-name=libasan.so OUTPUT_VARIABLE dpp_asan
                  OUTPUT_STRIP_TRAILING_WHITESPACE)
  execute_process(COMMAND ${CMAKE_C_COMPILER} -print-file-name=libubsan.so OUTPUT_VARIABLE dpp_ubsan
                  OUTPUT_STRIP_TRAILING_WHITESPACE)
  # Python's own allocations are not dpp's leaks
  set(dpp_preload_env "LD_PRELOAD=${dpp_asan}:${dpp_ubsan}" "ASAN_OPTIONS=detect_leaks=0")
endif()
execute_process(COMMAND ${DPP_PYTHON} -c "import pytest" RESULT_VARIABLE dpp_no_pytest OUTPUT_QUIET ERROR_QUIET)
if(dpp_no_pytest)
  message(STATUS "dpp: the Python binding's tests are left out (needs pytest: python3-pytest)")
else()
  add_test(NAME python/binding COMMAND ${DPP_PYTHON} -m pytest -q -p no:cacheprovider
           ${PROJECT_SOURCE_DIR}/python/tests)
  set(dpp_python_env "DPP_LIBRARY=$<TARGET_FILE:dpp>;PYTHONPATH=${PROJECT_SOURCE_DIR}/python")
  if(TARGET dpprender)
    list(APPEND dpp_python_env "DPP_DPPRENDER=$<TARGET_FILE:dpprender>")
  endif()
  list(APPEND dpp_python_env ${dpp_preload_env})
endif()
add_test(NAME dsl/toolbox COMMAND ${DPP_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/dsl/toolbox.py $<TARGET_FILE:dppc>)
add_test(NAME dsl/malformed COMMAND ${DPP_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/dsl/malformed.py
         $<TARGET_FILE:dppc>)
add_test(NAME runtime/npy_cli COMMAND ${DPP_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/runtime/npy_cli.py
         $<TARGET_FILE:dppc>)

add_subdirectory(fuzz)
add_test(NAME compiler/cli COMMAND ${DPP_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/compiler/cli.py
         $<TARGET_FILE:dppc> ${PROJECT_SOURCE_DIR}/tools/dppc/options.c ${PROJECT_SOURCE_DIR}/dsl/examples/saxpy.dpp)
# the emitted code of a few programs against its checked-in text, and sr's
# kernel's structure (names, provenance, nothing per ray in the sample loop)
add_test(NAME compiler/golden_emit COMMAND ${DPP_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/golden/emit/run
         $<TARGET_FILE:dppc>)
add_test(NAME compiler/fusion COMMAND ${DPP_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/compiler/fusion.py
         $<TARGET_FILE:dppc>)
add_test(NAME compiler/check_ops COMMAND ${DPP_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/compiler/check_ops.py
         $<TARGET_FILE:dppc> ${CMAKE_CURRENT_SOURCE_DIR}/compiler ${PROJECT_SOURCE_DIR}/dsl/examples)
# the kernel cache on a shared machine: planted, open and linked entries
# refused, a folder others can write unused, a bad entry rebuilt
add_test(NAME runtime/cache_security COMMAND ${DPP_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/runtime/cache_security.py
         $<TARGET_FILE:dppc> ${PROJECT_SOURCE_DIR}/dsl/examples)
add_test(NAME runtime/cache_and_plan COMMAND ${DPP_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/runtime/cache_and_plan.py
         $<TARGET_FILE:dppc> ${PROJECT_SOURCE_DIR}/dsl/examples ${DPP_CLANG_EXECUTABLE})

# The CUDA target without a GPU: kernels through NVRTC, clear errors from a
# missing driver and from a stub driver with no device.
if(DPP_HAVE_CUDA)
  add_library(cuda_stub SHARED runtime/cuda_stub.c)
  set_target_properties(cuda_stub PROPERTIES OUTPUT_NAME cuda_stub)
  add_test(NAME runtime/cuda_nogpu COMMAND ${DPP_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/runtime/cuda_nogpu.py
           $<TARGET_FILE:dppc> $<TARGET_FILE:cuda_stub> ${PROJECT_SOURCE_DIR})
  # the random generator's programs (the GPU check runs more of them): their
  # CUDA kernels compile through NVRTC
  add_test(NAME compiler/random_programs_ptx COMMAND ${DPP_PYTHON}
           ${CMAKE_CURRENT_SOURCE_DIR}/compiler/random_programs.py $<TARGET_FILE:dppc> ${dpp_random_quarter} 2026 --ptx)
  # queued and waiting runs end to end through a driver that does nothing
  # (bench/host): the async path's bookkeeping, without a GPU
  add_test(NAME runtime/null_driver COMMAND host_overhead ${PROJECT_SOURCE_DIR}/bench/gpu/prims.dpp 50)
  # the kernel preludes (compiler/prelude/) compile on their own: C through
  # clang -fsyntax-only, CUDA through NVRTC
  if(DPP_HAVE_CPU)
    dpp_unit_test(test_preludes compiler/test_preludes.c)
    target_compile_definitions(test_preludes PRIVATE DPP_CLANG="${DPP_CLANG_EXECUTABLE}")
  endif()
  # the GPU benchmarks' own CUDA sources (CUB and Thrust against dpp, the
  # hand-written ray marcher) compile with the toolkit's nvcc, so that a GPU
  # call is not spent finding that they do not
  find_program(DPP_NVCC nvcc PATHS /usr/local/cuda/bin)
  if(DPP_NVCC)
    foreach(src prims marcher)
      add_test(NAME bench/${src}_cu_compiles COMMAND ${DPP_NVCC} -O0 -arch=sm_90 -std=c++17
               -I${PROJECT_SOURCE_DIR}/runtime/include -I${PROJECT_SOURCE_DIR}/bench/gpu -c
               ${PROJECT_SOURCE_DIR}/bench/gpu/${src}.cu -o ${CMAKE_CURRENT_BINARY_DIR}/${src}_cu.o)
    endforeach()
  endif()
  # a failing driver call in a run is an error naming it (the null driver
  # failing one entry point at a time)
  add_test(NAME runtime/cuda_failures COMMAND ${DPP_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/runtime/cuda_failures.py
           $<TARGET_FILE:dppc> $<TARGET_FILE:null_cuda> ${PROJECT_SOURCE_DIR})
endif()

# The renderers on the CPU against each other, the interpreter in float64,
# an independent NumPy marcher and a slab's closed form.
add_test(NAME renderers/check_renderers COMMAND ${DPP_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/renderers/check_renderers.py
         $<TARGET_FILE:dppc> ${PROJECT_SOURCE_DIR}/renderers/render.dpp)

# Empty-space skipping and early termination: the occupancy grid against
# NumPy, images unchanged, the samples taken counted on a 90%-empty volume.
add_test(NAME renderers/check_skipping COMMAND ${DPP_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/renderers/check_skipping.py
         $<TARGET_FILE:dppc> ${PROJECT_SOURCE_DIR}/renderers/render.dpp)

if(TARGET dpprender)
  add_test(NAME renderers/dpprender_cli COMMAND ${DPP_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/renderers/dpprender_cli.py
           $<TARGET_FILE:dpprender>)
  add_test(NAME renderers/check_surface COMMAND ${DPP_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/renderers/check_surface.py
           $<TARGET_FILE:dppc> ${PROJECT_SOURCE_DIR}/renderers/render.dpp $<TARGET_FILE:dpprender>)
  # dpprender --mesh and --tetrahedralize: VTK's files, tiles, malformed meshes
  add_test(NAME meshes/mesh_cli COMMAND ${DPP_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/meshes/check_mesh_cli.py
           $<TARGET_FILE:dpprender>)
  add_test(NAME renderers/golden_image COMMAND ${DPP_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/renderers/golden_image.py
           $<TARGET_FILE:dpprender> ${CMAKE_CURRENT_SOURCE_DIR}/renderers/golden/ch2better_96.npy)
  # dpprender-mpi on 1 to 8 CPU ranks against dpprender, and its errors
  if(TARGET dpprender-mpi)
    add_test(NAME renderers/check_mpi COMMAND ${DPP_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/renderers/check_mpi.py
             $<TARGET_FILE:dpprender> $<TARGET_FILE:dpprender-mpi> ${MPIEXEC_EXECUTABLE})
  endif()
  # the hand-written ray marcher, the GPU render benchmark's baseline,
  # renders what dpp renders (on the CPU here)
  add_test(NAME renderers/marcher_baseline COMMAND ${DPP_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/renderers/marcher_baseline.py
           $<TARGET_FILE:dpprender> $<TARGET_FILE:marcher_host>)
endif()

# dppiso's surfaces against VTK's flying edges (python3-vtk9)
if(TARGET dppiso)
  add_test(NAME meshes/isosurface COMMAND ${DPP_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/meshes/check_isosurface.py
           $<TARGET_FILE:dppiso> ${PROJECT_SOURCE_DIR})
endif()

# Random pipelines: interpreter against the CPU, fused and unfused; then
# the same generator against a deliberately wrong fusion rule.
add_test(NAME compiler/random_programs COMMAND ${DPP_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/compiler/random_programs.py
         $<TARGET_FILE:dppc> ${DPP_RANDOM_PROGRAMS} 2026)
# in float64: the interpreter's float64 mode against the CPU with every f32 made f64
add_test(NAME compiler/random_programs_f64 COMMAND ${DPP_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/compiler/random_programs.py
         $<TARGET_FILE:dppc> ${dpp_random_quarter} 2028 --f64)
if(DPP_TEST_HOOKS) # the deliberately wrong fusion is a test hook
  add_test(NAME compiler/random_catches_wrong_fusion COMMAND ${DPP_PYTHON}
           ${CMAKE_CURRENT_SOURCE_DIR}/compiler/random_programs.py $<TARGET_FILE:dppc> ${dpp_random_fifth} 2027
           --expect-mismatch)
endif()

# Zipped arrays of different run-time lengths: every compiled run (CPU fused
# and --no-fuse; CUDA through the do-nothing driver, for the runs that must
# fail first) gives the interpreter's result or its exact error.
if(TARGET null_cuda)
  add_test(NAME compiler/extents COMMAND ${DPP_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/compiler/extents.py
           $<TARGET_FILE:dppc> 40 2026 $<TARGET_FILE:null_cuda>)
else()
  add_test(NAME compiler/extents COMMAND ${DPP_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/compiler/extents.py
           $<TARGET_FILE:dppc> 40 2026)
endif()

# The CPU dialect's packets of SIMD lanes and loop guards: the same bits as
# single elements, the interpreter's results, and the renderers' lane loops
# vectorised (LLVM's remarks, from clang and opt run as the JIT runs them)
find_program(DPP_OPT_EXECUTABLE NAMES opt-14 opt HINTS ${LLVM_TOOLS_BINARY_DIR})
add_test(NAME compiler/packets COMMAND ${DPP_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/compiler/packets.py
         $<TARGET_FILE:dppc> ${PROJECT_SOURCE_DIR} ${DPP_CLANG_EXECUTABLE} ${DPP_OPT_EXECUTABLE})

# Comparisons of a u8 or u16 made a float with an invariant float, which the
# CPU dialect makes in integers against a threshold made once: every
# operator both ways round against NumPy and the interpreter, NaN and
# infinite thresholds and those past the type's range included
add_test(NAME compiler/comparisons COMMAND ${DPP_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/compiler/comparisons.py
         $<TARGET_FILE:dppc>)

# A program at each of the compiler's fixed capacities and one past it
# (tests/limits/make.py wrote them): a located error past a limit, the
# right value at it, on every target.
add_test(NAME limits/programs COMMAND ${DPP_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/limits/run.py $<TARGET_FILE:dppc>)

# Accuracy: hard numerical cases against closed forms and exact counts, each
# with its stated bound and a negative control (ctest -L accuracy).
if(DPP_TEST_HOOKS)
  set(dpp_sums_hooks --hooks) # its negative control compiles with -ffast-math, a test hook
endif()
add_test(NAME accuracy/sums COMMAND ${DPP_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/accuracy/sums.py
         $<TARGET_FILE:dppc> ${CMAKE_CURRENT_SOURCE_DIR}/accuracy/sums.dpp ${dpp_sums_hooks})
add_test(NAME accuracy/renderers COMMAND ${DPP_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/accuracy/renderers.py
         $<TARGET_FILE:dppc> ${PROJECT_SOURCE_DIR}/renderers/render.dpp)
set_tests_properties(accuracy/sums accuracy/renderers PROPERTIES LABELS accuracy)

# The committed speed-against-error results still make their plot.
add_test(NAME bench/accuracy_plot COMMAND ${DPP_PYTHON} ${PROJECT_SOURCE_DIR}/bench/accuracy/plot.py
         ${PROJECT_SOURCE_DIR}/bench/results/accuracy_cpu.jsonl ${CMAKE_CURRENT_BINARY_DIR}/accuracy_cpu.png)

# Every test compiles kernels into a cache of the build tree's own, so that
# tests never read or fill the user's cache.
get_property(dpp_all_tests DIRECTORY PROPERTY TESTS)
set_tests_properties(${dpp_all_tests} PROPERTIES
                     ENVIRONMENT "DPP_CACHE_DIR=${CMAKE_BINARY_DIR}/kernel-cache")
# dpp_mpi's reduce and scan across ranks against the interpreter
if(TARGET dpp_mpi)
  add_executable(test_mpi_ops runtime/mpi_ops.c)
  target_link_libraries(test_mpi_ops PRIVATE dpp_mpi m)
  foreach(n 1 2 3 8)
    add_test(NAME runtime/mpi_ops_${n} COMMAND ${MPIEXEC_EXECUTABLE} --oversubscribe -n ${n} $<TARGET_FILE:test_mpi_ops>)
    set_property(TEST runtime/mpi_ops_${n} APPEND PROPERTY ENVIRONMENT OMPI_ALLOW_RUN_AS_ROOT=1
                 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 "ASAN_OPTIONS=detect_leaks=0")
  endforeach()
endif()
# the unstructured renderer and the tetrahedral split against float64 NumPy,
# through the Python binding
if(DPP_HAVE_CPU)
  add_test(NAME meshes/unstructured COMMAND ${DPP_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/meshes/check_unstructured.py
           $<TARGET_FILE:dpp> ${PROJECT_SOURCE_DIR}/meshes/unstructured.dpp)
  set_property(TEST meshes/unstructured APPEND PROPERTY ENVIRONMENT "DPP_LIBRARY=$<TARGET_FILE:dpp>"
               ${dpp_preload_env})
endif()
if(TEST renderers/check_mpi)
  # under the sanitizers, memory errors are still caught in every rank, but
  # not leaks: Open MPI's components (dlopened, closed at MPI_Finalize)
  # leave allocations whose stacks no suppression can name; dpprender-mpi's
  # own code is dpprender's, whose tests check leaks
  set_property(TEST renderers/check_mpi APPEND PROPERTY ENVIRONMENT "ASAN_OPTIONS=detect_leaks=0")
endif()
if(DPP_TEST_HOOKS)
  # a failed compilation leaves what it had allocated
  set_property(TEST unit/test_oom APPEND PROPERTY ENVIRONMENT "ASAN_OPTIONS=detect_leaks=0")
endif()
if(NOT dpp_no_pytest)
  set_property(TEST python/binding APPEND PROPERTY ENVIRONMENT ${dpp_python_env})
endif()
if(DPP_HAVE_CUDA)
  set_tests_properties(runtime/null_driver PROPERTIES ENVIRONMENT
                       "DPP_CACHE_DIR=${CMAKE_BINARY_DIR}/kernel-cache;DPP_LIBCUDA=$<TARGET_FILE:null_cuda>")
  # the binding's GPU path (arrays in place, results, misuse) through the
  # driver that does nothing
  if(NOT dpp_no_pytest)
    add_test(NAME python/cuda_null_driver COMMAND ${DPP_PYTHON} -m pytest -q -p no:cacheprovider
             ${PROJECT_SOURCE_DIR}/python/tests/test_cuda_null.py)
    set_property(TEST python/cuda_null_driver APPEND PROPERTY ENVIRONMENT ${dpp_python_env}
                 "DPP_NULL_DRIVER_TEST=1" "DPP_LIBCUDA=$<TARGET_FILE:null_cuda>"
                 "DPP_CACHE_DIR=${CMAKE_BINARY_DIR}/kernel-cache")
  endif()
endif()
