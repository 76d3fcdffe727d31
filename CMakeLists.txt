# dpp: a compiler and runtime for data-parallel pipelines.
cmake_minimum_required(VERSION 3.25)
# the version is the public header's (DPP_VERSION_MAJOR ... in dpp.h)
file(STRINGS runtime/include/dpp.h dpp_version_lines REGEX "^#define DPP_VERSION_(MAJOR|MINOR|PATCH) ")
string(REGEX REPLACE ".*MAJOR ([0-9]+).*MINOR ([0-9]+).*PATCH ([0-9]+).*" "\\1.\\2.\\3" dpp_version
       "${dpp_version_lines}")
project(dpp VERSION ${dpp_version} LANGUAGES C)
include(GNUInstallDirs)

set(CMAKE_C_STANDARD 11)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
# the static archives go into libdpp.so as well
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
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
option(DPP_SANITIZE_THREAD "Build with ThreadSanitizer (not with DPP_SANITIZE)" OFF)
if(DPP_SANITIZE_THREAD)
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer)
  add_link_options(-fsanitize=thread)
endif()
if(DPP_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=undefined
                      -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

# The CUDA target is always built: NVRTC and the driver are opened at run
# time.  The toolkit is looked for to know whether NVRTC is here for the
# tests that compile every kernel through it.
find_package(CUDAToolkit QUIET)
if(CUDAToolkit_FOUND)
  message(STATUS "dpp: CUDA Toolkit ${CUDAToolkit_VERSION} found: the NVRTC tests run")
  set(DPP_HAVE_CUDA 1)
elseif(DPP_REQUIRE_CUDA)
  message(FATAL_ERROR "dpp: DPP_REQUIRE_CUDA is on but no CUDA Toolkit was found")
else()
  message(STATUS "dpp: no CUDA Toolkit found: the CUDA target needs NVRTC at run time; its tests are left out")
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
add_subdirectory(tools)
add_subdirectory(renderers)
add_subdirectory(bench)

add_subdirectory(cmake)

if(DPP_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
