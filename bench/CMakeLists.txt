# Benchmarks (not tests): built with the project, run by hand or by the
# scripts beside them; results are committed to bench/results/.
find_package(OpenMP COMPONENTS C)
if(DPP_HAVE_CPU AND OpenMP_C_FOUND)
  add_executable(bench_cpu cpu/bench_cpu.c cpu/handwritten.c)
  target_link_libraries(bench_cpu PRIVATE dpp_runtime OpenMP::OpenMP_C m)
  # the hand-written baseline gets the best flags a user would give it
  set_source_files_properties(cpu/handwritten.c PROPERTIES COMPILE_OPTIONS "-O3;-march=native")
endif()
if(OpenMP_C_FOUND)
  # the toolbox's operations by hand (bench/cpu/toolbox.py loads it)
  add_library(toolbox_omp SHARED cpu/toolbox_omp.c)
  target_link_libraries(toolbox_omp PRIVATE OpenMP::OpenMP_C)
  target_compile_options(toolbox_omp PRIVATE -O3 -march=native)
endif()

# The runtime's host work per CUDA call, on a machine without a GPU: a
# driver that does nothing, and the program that times calls through it.
if(DPP_HAVE_CUDA)
  add_library(null_cuda SHARED host/null_driver.c)
  add_executable(host_overhead host/overhead.c)
  target_link_libraries(host_overhead PRIVATE dpp_runtime)
endif()

# The hand-written ray marcher (gpu/marcher.h) on the CPU, checked against
# dpp's renderers by tests/renderers/marcher_baseline.py.
add_executable(marcher_host host/marcher_host.c)
target_include_directories(marcher_host PRIVATE gpu)
target_link_libraries(marcher_host PRIVATE dpp_runtime m)
