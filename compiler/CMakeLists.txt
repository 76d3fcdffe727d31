# The compiler room; dppc.c is the driver that reads as the pipeline.
add_executable(dppc dppc.c)
find_package(Threads REQUIRED)
target_link_libraries(dppc PRIVATE dpp_dsl dpp_runtime Threads::Threads)
target_compile_definitions(dppc PRIVATE DPP_HAVE_CUDA=${DPP_HAVE_CUDA}
                           DPP_VERSION="${PROJECT_VERSION}")
