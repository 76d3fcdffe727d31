# The tools room: programs above the compiler and the runtime.
add_subdirectory(dppc)
