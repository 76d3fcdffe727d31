# The runtime room: host arrays and NumPy files for now; targets follow.
add_library(dpp_runtime STATIC npy.c)
target_include_directories(dpp_runtime PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
