# The runtime room: the public C API, host arrays and .npy files, the
# thread pool, the plan executor both targets share, the CPU target (Clang +
# LLVM + ORC JIT) and the CUDA target (NVRTC and the driver API, opened at
# run time), and the kernel cache.
set(DPP_RUNTIME_SOURCES npy.c files.c sha256.c api.c values.c stack.c pool.c plan_exec.c cpu.c sort.c cache.c cuda_lib.c cuda.c)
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

# libdpp.so: the runtime, the compiler and the front end linked in whole,
# exporting the public API (dpp_*, dpp.h) and nothing else (dpp.map), so
# that a program's own symbols and libraries cannot collide with dpp's.
# LLVM stays a shared dependency: Debian's libLLVM-14.so versions its
# symbols (LLVM_14), so a program that links another LLVM gets each
# library's own functions.
file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/dpp_shared.c "/* libdpp.so is the archives linked in whole */\n")
add_library(dpp SHARED ${CMAKE_CURRENT_BINARY_DIR}/dpp_shared.c)
add_dependencies(dpp dpp_runtime dpp_compiler dpp_dsl)
target_link_options(dpp PRIVATE "LINKER:--whole-archive" $<TARGET_FILE:dpp_runtime> $<TARGET_FILE:dpp_compiler>
                    $<TARGET_FILE:dpp_dsl> "LINKER:--no-whole-archive"
                    "LINKER:--version-script=${CMAKE_CURRENT_SOURCE_DIR}/dpp.map" "LINKER:--no-undefined")
set_property(TARGET dpp APPEND PROPERTY LINK_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/dpp.map
             $<TARGET_FILE:dpp_runtime> $<TARGET_FILE:dpp_compiler> $<TARGET_FILE:dpp_dsl>)
target_link_libraries(dpp PRIVATE Threads::Threads m ${CMAKE_DL_LIBS})
if(DPP_HAVE_CPU)
  target_link_libraries(dpp PRIVATE LLVM)
endif()
target_include_directories(dpp PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                           $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
set_target_properties(dpp PROPERTIES VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR}
                      OUTPUT_NAME dpp)
install(TARGETS dpp EXPORT dppTargets LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(FILES include/dpp.h DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})

# libdpp_mpi: a program's operators across MPI ranks (dpp_mpi.h), with -DDPP_MPI=ON
if(DPP_MPI)
  find_package(MPI REQUIRED COMPONENTS C)
  add_library(dpp_mpi STATIC mpi.c)
  target_include_directories(dpp_mpi PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(dpp_mpi PUBLIC dpp_runtime MPI::MPI_C)
endif()
