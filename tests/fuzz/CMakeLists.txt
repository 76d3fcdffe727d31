# Replays the fuzz corpus and every recorded crash on each test run; the
# examples and every recorded crash are replayed once more compiling what
# the compiler prints (C through clang -fsyntax-only, CUDA through NVRTC
# where it can be loaded).
add_executable(fuzz_replay fuzz_dsl.c replay.c ${PROJECT_SOURCE_DIR}/runtime/cuda_lib.c)
target_compile_definitions(fuzz_replay PRIVATE DPP_FUZZ_COMPILE)
target_include_directories(fuzz_replay PRIVATE ${PROJECT_SOURCE_DIR}/runtime ${PROJECT_SOURCE_DIR}/runtime/include)
target_link_libraries(fuzz_replay PRIVATE dpp_compiler dpp_dsl Threads::Threads ${CMAKE_DL_LIBS})
add_test(NAME fuzz/replay COMMAND fuzz_replay ${CMAKE_CURRENT_SOURCE_DIR}/corpus
         ${CMAKE_CURRENT_SOURCE_DIR}/crashes ${PROJECT_SOURCE_DIR}/dsl/examples)
if(DPP_HAVE_CPU)
  add_test(NAME fuzz/replay_compile COMMAND fuzz_replay ${CMAKE_CURRENT_SOURCE_DIR}/crashes
           ${PROJECT_SOURCE_DIR}/dsl/examples ${PROJECT_SOURCE_DIR}/renderers/render.dpp)
  set_tests_properties(fuzz/replay_compile PROPERTIES
                       ENVIRONMENT "DPP_FUZZ_COMPILE=1;DPP_FUZZ_CLANG=${DPP_CLANG_EXECUTABLE}")
endif()
