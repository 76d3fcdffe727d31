# The installed package: find_package(dpp 0.1 REQUIRED) gives dpp::dpp,
# and dpp.pc serves pkg-config.
include(CMakePackageConfigHelpers)
install(EXPORT dppTargets NAMESPACE dpp:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/dpp)
configure_package_config_file(dppConfig.cmake.in ${CMAKE_CURRENT_BINARY_DIR}/dppConfig.cmake
                              INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/dpp)
# 0.x releases are not compatible with each other
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/dppConfigVersion.cmake
                                 COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/dppConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/dppConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/dpp)
# dpp.pc names the prefix relative to itself, so that an installed tree can move
file(RELATIVE_PATH DPP_PC_PREFIX "/p/${CMAKE_INSTALL_LIBDIR}/pkgconfig" "/p")
configure_file(dpp.pc.in ${CMAKE_CURRENT_BINARY_DIR}/dpp.pc @ONLY)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/dpp.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)
