# dpprender: volumes (NIfTI through zlib), the renderers of render.dpp, PNG
# through libpng.  Left out, with a message, where zlib or libpng is missing.
find_package(ZLIB QUIET)
find_package(PNG QUIET)
if(ZLIB_FOUND AND PNG_FOUND)
  add_executable(dpprender dpprender.c volume.c programs.c ${PROJECT_SOURCE_DIR}/meshes/tetmesh.c)
  target_include_directories(dpprender PRIVATE ${PROJECT_SOURCE_DIR}/meshes)
  target_link_libraries(dpprender PRIVATE dpp_runtime ZLIB::ZLIB PNG::PNG m)
  # the renderers' programs (and the meshes' unstructured.dpp): beside an
  # installed dpprender, else in the source tree
  target_compile_definitions(dpprender PRIVATE DPP_RENDERERS_DIR="${CMAKE_CURRENT_SOURCE_DIR}"
                             DPP_RENDERERS_INSTALLED="${CMAKE_INSTALL_DATADIR}/dpp/renderers"
                             DPP_MESHES_DIR="${PROJECT_SOURCE_DIR}/meshes"
                             DPP_MESHES_INSTALLED="${CMAKE_INSTALL_DATADIR}/dpp/meshes")
  install(TARGETS dpprender RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
  install(FILES render.dpp procedural.dpp DESTINATION ${CMAKE_INSTALL_DATADIR}/dpp/renderers)
  # JSON transfer functions through cJSON (libcjson-dev), where it is found
  find_package(cJSON QUIET)
  if(cJSON_FOUND)
    target_link_libraries(dpprender PRIVATE cjson)
    target_compile_definitions(dpprender PRIVATE DPP_HAVE_CJSON)
  else()
    message(STATUS "dpp: dpprender without JSON transfer functions (needs cJSON: libcjson-dev)")
  endif()
  # dpprender-mpi: the renderers over MPI ranks, each rendering a brick
  # (bricks.c), built with -DDPP_MPI=ON (Open MPI or MPICH, found by FindMPI)
  if(DPP_MPI)
    find_package(MPI REQUIRED COMPONENTS C)
    add_executable(dpprender-mpi dpprender.c volume.c programs.c bricks.c)
    target_link_libraries(dpprender-mpi PRIVATE dpp_runtime ZLIB::ZLIB PNG::PNG MPI::MPI_C m)
    target_compile_definitions(dpprender-mpi PRIVATE DPP_MPI DPP_RENDERERS_DIR="${CMAKE_CURRENT_SOURCE_DIR}"
                               DPP_RENDERERS_INSTALLED="${CMAKE_INSTALL_DATADIR}/dpp/renderers")
    if(cJSON_FOUND)
      target_link_libraries(dpprender-mpi PRIVATE cjson)
      target_compile_definitions(dpprender-mpi PRIVATE DPP_HAVE_CJSON)
    endif()
    install(TARGETS dpprender-mpi RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
  endif()
else()
  message(STATUS "dpp: dpprender left out (needs zlib and libpng: zlib1g-dev, libpng-dev)")
endif()
