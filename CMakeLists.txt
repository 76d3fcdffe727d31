# dpp: a compiler and runtime for data-parallel pipelines.
cmake_minimum_required(VERSION 3.25)
project(dpp VERSION 0.1.0 LANGUAGES C)

set(CMAKE_C_STANDARD 11)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()

option(DPP_WERROR "Treat warnings as errors" OFF)
option(DPP_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(DPP_REQUIRE_CUDA "Fail configuration when the CUDA Toolkit is missing" OFF)
option(DPP_TESTS "Build the tests (needs cmocka)" ON)

add_compile_definitions(_GNU_SOURCE)
add_compile_options(-Wall -Wextra -Wshadow -Wstrict-prototypes -Wno-unused-parameter)
if(DPP_WERROR)
  add_compile_options(-Werror)
endif()
if(DPP_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=undefined
                      -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

# The CUDA target is optional at build time; dppc reports it unavailable
# when the toolkit was not found.
find_package(CUDAToolkit QUIET)
if(CUDAToolkit_FOUND)
  message(STATUS "dpp: CUDA target available (CUDA Toolkit ${CUDAToolkit_VERSION})")
  set(DPP_HAVE_CUDA 1)
elseif(DPP_REQUIRE_CUDA)
  message(FATAL_ERROR "dpp: DPP_REQUIRE_CUDA is on but no CUDA Toolkit was found")
else()
  message(STATUS "dpp: CUDA target unavailable (no CUDA Toolkit found)")
  set(DPP_HAVE_CUDA 0)
endif()

# The CPU target needs LLVM 14 (ORC JIT) and the clang binary.
option(DPP_REQUIRE_CPU "Fail configuration when LLVM 14 or clang is missing" OFF)
find_package(LLVM 14 CONFIG QUIET)
find_program(DPP_CLANG_EXECUTABLE NAMES clang-14 clang HINTS ${LLVM_TOOLS_BINARY_DIR})
if(LLVM_FOUND AND DPP_CLANG_EXECUTABLE AND TARGET LLVM)
  message(STATUS "dpp: CPU target available (LLVM ${LLVM_PACKAGE_VERSION}, ${DPP_CLANG_EXECUTABLE})")
  set(DPP_HAVE_CPU 1)
elseif(DPP_REQUIRE_CPU)
  message(FATAL_ERROR "dpp: DPP_REQUIRE_CPU is on but LLVM 14 (llvm-14-dev) or clang was not found")
else()
  message(STATUS "dpp: CPU target unavailable (no LLVM 14 or clang)")
  set(DPP_HAVE_CPU 0)
endif()

add_subdirectory(dsl)
add_subdirectory(compiler)
add_subdirectory(runtime)

if(DPP_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
