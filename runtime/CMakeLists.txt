# The runtime room: the public C API, host arrays and .npy files, the
# thread pool, the plan executor both targets share, the CPU target (Clang +
# LLVM + ORC JIT) and the CUDA target (NVRTC and the driver API, opened at
# run time), and the kernel cache.
set(DPP_RUNTIME_SOURCES npy.c files.c sha256.c api.c values.c stack.c pool.c plan_exec.c cpu.c cache.c cuda_lib.c cuda.c)
if(DPP_HAVE_CPU)
  list(APPEND DPP_RUNTIME_SOURCES jit.c)
else()
  list(APPEND DPP_RUNTIME_SOURCES jit_none.c)
endif()
add_library(dpp_runtime STATIC ${DPP_RUNTIME_SOURCES})
target_include_directories(dpp_runtime PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                           PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
find_package(Threads REQUIRED)
target_link_libraries(dpp_runtime PUBLIC dpp_compiler dpp_dsl Threads::Threads m ${CMAKE_DL_LIBS})
if(DPP_HAVE_CPU)
  target_include_directories(dpp_runtime SYSTEM PRIVATE ${LLVM_INCLUDE_DIRS})
  target_link_libraries(dpp_runtime PRIVATE LLVM)
  target_compile_definitions(dpp_runtime PRIVATE DPP_CLANG="${DPP_CLANG_EXECUTABLE}")
endif()
