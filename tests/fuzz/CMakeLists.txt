# Replays the fuzz corpus and every recorded crash on each test run.
add_executable(fuzz_replay fuzz_dsl.c replay.c)
target_link_libraries(fuzz_replay PRIVATE dpp_compiler dpp_dsl)
add_test(NAME fuzz/replay COMMAND fuzz_replay ${CMAKE_CURRENT_SOURCE_DIR}/corpus
         ${CMAKE_CURRENT_SOURCE_DIR}/crashes ${PROJECT_SOURCE_DIR}/dsl/examples)
