# The compiler room: IR, fusion, plans and kernel printers (a library), and
# dppc.c, the driver that reads as the pipeline.
add_library(dpp_compiler STATIC lower.c fuse.c print.c emit_c.c check_ops.c)
target_include_directories(dpp_compiler PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(dpp_compiler PUBLIC dpp_dsl)

add_executable(dppc dppc.c)
find_package(Threads REQUIRED)
target_link_libraries(dppc PRIVATE dpp_compiler dpp_runtime dpp_dsl Threads::Threads m)
target_compile_definitions(dppc PRIVATE DPP_HAVE_CUDA=${DPP_HAVE_CUDA} DPP_HAVE_CPU=${DPP_HAVE_CPU}
                           DPP_VERSION="${PROJECT_VERSION}")
