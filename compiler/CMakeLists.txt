# The compiler room: the pipeline (lower, fuse, plan, emit) as a library.
# It never uses the runtime; the dppc driver, which uses both, is in tools/.
set(DPP_PRELUDES
    prelude_header_c=${CMAKE_CURRENT_SOURCE_DIR}/prelude/header_c.h
    prelude_header_cuda=${CMAKE_CURRENT_SOURCE_DIR}/prelude/header_cuda.cuh
    prelude_common=${CMAKE_CURRENT_SOURCE_DIR}/prelude/common.h
    prelude_packet_c=${CMAKE_CURRENT_SOURCE_DIR}/prelude/packet_c.h
    prelude_prims_cuda=${CMAKE_CURRENT_SOURCE_DIR}/prelude/prims.cuh)
set(DPP_PRELUDE_FILES ${DPP_PRELUDES})
list(TRANSFORM DPP_PRELUDE_FILES REPLACE "^[a-z_]+=" "")
add_custom_command(
  OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/preludes.c
  COMMAND ${CMAKE_COMMAND} -DOUT=${CMAKE_CURRENT_BINARY_DIR}/preludes.c "-DFILES=${DPP_PRELUDES}"
          -P ${PROJECT_SOURCE_DIR}/cmake/embed.cmake
  DEPENDS ${DPP_PRELUDE_FILES} ${PROJECT_SOURCE_DIR}/cmake/embed.cmake
  COMMENT "Embedding the kernel preludes"
  VERBATIM)
add_library(dpp_compiler STATIC pipeline.c ir.c lower.c lower_loop.c lower_ops.c fuse.c plan.c print.c emit_expr.c emit.c emit_c.c emit_packet.c emit_bounds.c emit_cuda.c kernel_abi.c
            check_ops.c ${CMAKE_CURRENT_BINARY_DIR}/preludes.c)
target_include_directories(dpp_compiler PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(dpp_compiler PUBLIC dpp_dsl)
