# A project outside dpp's tree that finds an installed dpp.
cmake_minimum_required(VERSION 3.25)
project(uses_dpp LANGUAGES C)
find_package(dpp 0.1 REQUIRED)
add_executable(example ../example.c)
target_link_libraries(example PRIVATE dpp::dpp)
