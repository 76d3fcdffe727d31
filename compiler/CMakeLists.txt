# The compiler room: the pipeline (lower, fuse, plan, emit) as a library.
# It never uses the runtime; the dppc driver, which uses both, is in tools/.
add_library(dpp_compiler STATIC pipeline.c lower.c fuse.c print.c emit_c.c check_ops.c)
target_include_directories(dpp_compiler PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(dpp_compiler PUBLIC dpp_dsl)
