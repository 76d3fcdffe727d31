# dpprender: volumes (NIfTI through zlib), the renderers of render.dpp, PNG
# through libpng.  Left out, with a message, where zlib or libpng is missing.
find_package(ZLIB QUIET)
find_package(PNG QUIET)
if(ZLIB_FOUND AND PNG_FOUND)
  add_executable(dpprender dpprender.c volume.c)
  target_link_libraries(dpprender PRIVATE dpp_runtime ZLIB::ZLIB PNG::PNG m)
  target_compile_definitions(dpprender PRIVATE DPP_RENDERERS_DIR="${CMAKE_CURRENT_SOURCE_DIR}")
else()
  message(STATUS "dpp: dpprender left out (needs zlib and libpng: zlib1g-dev, libpng-dev)")
endif()
