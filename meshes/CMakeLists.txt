# dppiso: isosurfaces of volumes (isosurface.dpp) to binary PLY; reads
# volumes through the renderers' volume.c (zlib for .nii.gz).  Left out,
# with a message, where zlib is missing.
find_package(ZLIB QUIET)
if(ZLIB_FOUND)
  add_executable(dppiso dppiso.c ${PROJECT_SOURCE_DIR}/renderers/volume.c ${PROJECT_SOURCE_DIR}/renderers/programs.c)
  target_include_directories(dppiso PRIVATE ${PROJECT_SOURCE_DIR}/renderers)
  target_link_libraries(dppiso PRIVATE dpp_runtime ZLIB::ZLIB m)
  # the programs: beside an installed dppiso, else in the source tree
  target_compile_definitions(dppiso PRIVATE DPP_MESHES_DIR="${CMAKE_CURRENT_SOURCE_DIR}"
                             DPP_MESHES_INSTALLED="${CMAKE_INSTALL_DATADIR}/dpp/meshes"
                             DPP_RENDERERS_DIR="${PROJECT_SOURCE_DIR}/renderers"
                             DPP_RENDERERS_INSTALLED="${CMAKE_INSTALL_DATADIR}/dpp/renderers")
  install(TARGETS dppiso RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
  install(FILES isosurface.dpp unstructured.dpp DESTINATION ${CMAKE_INSTALL_DATADIR}/dpp/meshes)
else()
  message(STATUS "dpp: dppiso left out (needs zlib: zlib1g-dev)")
endif()
