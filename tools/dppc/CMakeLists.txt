# dppc: the driver that reads as the pipeline (main.c), its command line
# (options.c) and its runs (run.c).
add_executable(dppc main.c options.c run.c)
find_package(Threads REQUIRED)
target_link_libraries(dppc PRIVATE dpp_compiler dpp_runtime dpp_dsl Threads::Threads m)
target_compile_definitions(dppc PRIVATE DPP_HAVE_CUDA=${DPP_HAVE_CUDA} DPP_HAVE_CPU=${DPP_HAVE_CPU}
                           DPP_VERSION="${PROJECT_VERSION}")
install(TARGETS dppc RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
