# What `cmake --install` and the Debian packages (cpack.cmake) install, by
# component:
#   server  handclaspd, its systemd unit, the default /etc/handclasp/handclaspd.toml
#   client  the handclasp CLI, the client library (static: handclasp::client
#           with handclasp::proto and handclasp::common), its headers and the
#           CMake package `handclasp`, the recalibration timer and service
#           template with their job script, the .proto files
# The layout is the packages' (prefix /usr): the units and /etc go to fixed
# system paths, the rest below CMAKE_INSTALL_PREFIX.
include(CMakePackageConfigHelpers)

set(HANDCLASP_SYSTEMD_UNIT_DIR "/lib/systemd/system" CACHE PATH
    "Where the systemd units are installed")
set(HANDCLASP_SYSCONF_DIR "/etc/handclasp" CACHE PATH
    "Where the default handclaspd.toml is installed")
set(HANDCLASP_INCLUDE_DIR "${CMAKE_INSTALL_INCLUDEDIR}/handclasp")
set(HANDCLASP_CMAKE_DIR "${CMAKE_INSTALL_LIBDIR}/cmake/handclasp")
set(_packaging "${PROJECT_SOURCE_DIR}/deploy/packaging")
set(_units "${PROJECT_SOURCE_DIR}/deploy/systemd")

# --- server -----------------------------------------------------------------
# (handclaspd itself: server/CMakeLists.txt)
install(FILES "${_units}/handclaspd.service"
        DESTINATION "${HANDCLASP_SYSTEMD_UNIT_DIR}" COMPONENT server)
install(FILES "${_packaging}/handclaspd.toml"
        DESTINATION "${HANDCLASP_SYSCONF_DIR}" COMPONENT server)
install(FILES "${PROJECT_SOURCE_DIR}/README.md"
        DESTINATION "${CMAKE_INSTALL_DATAROOTDIR}/doc/handclasp-server" COMPONENT server)

# --- client -----------------------------------------------------------------
# (the CLI: client/CMakeLists.txt; handclasp::client: client/lib/CMakeLists.txt)
set_target_properties(handclasp_common PROPERTIES EXPORT_NAME common)
set_target_properties(handclasp_proto PROPERTIES EXPORT_NAME proto)
install(TARGETS handclasp_common handclasp_proto
        EXPORT handclaspTargets
        ARCHIVE DESTINATION "${CMAKE_INSTALL_LIBDIR}" COMPONENT client
        INCLUDES DESTINATION "${HANDCLASP_INCLUDE_DIR}")
install(FILES "${PROJECT_SOURCE_DIR}/core/status.h" "${PROJECT_SOURCE_DIR}/core/resource_names.h"
        DESTINATION "${HANDCLASP_INCLUDE_DIR}/core" COMPONENT client)
install(DIRECTORY "${PROJECT_BINARY_DIR}/proto/gen/"
        DESTINATION "${HANDCLASP_INCLUDE_DIR}" COMPONENT client
        FILES_MATCHING PATTERN "*.h")
install(DIRECTORY "${PROJECT_SOURCE_DIR}/proto/"
        DESTINATION "${CMAKE_INSTALL_DATAROOTDIR}/handclasp/proto" COMPONENT client
        FILES_MATCHING PATTERN "*.proto")
install(EXPORT handclaspTargets NAMESPACE handclasp::
        DESTINATION "${HANDCLASP_CMAKE_DIR}" COMPONENT client)
configure_package_config_file("${_packaging}/handclaspConfig.cmake.in"
  "${PROJECT_BINARY_DIR}/handclaspConfig.cmake"
  INSTALL_DESTINATION "${HANDCLASP_CMAKE_DIR}")
# 0.x: a minor version may change the API.
write_basic_package_version_file("${PROJECT_BINARY_DIR}/handclaspConfigVersion.cmake"
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMinorVersion)
install(FILES "${PROJECT_BINARY_DIR}/handclaspConfig.cmake"
              "${PROJECT_BINARY_DIR}/handclaspConfigVersion.cmake"
        DESTINATION "${HANDCLASP_CMAKE_DIR}" COMPONENT client)

install(FILES "${_units}/handclasp-recalibrate@.service" "${_units}/handclasp-recalibrate@.timer"
        DESTINATION "${HANDCLASP_SYSTEMD_UNIT_DIR}" COMPONENT client)
install(PROGRAMS "${_packaging}/recalibrate-job"
        DESTINATION "${CMAKE_INSTALL_LIBEXECDIR}/handclasp" COMPONENT client)
install(FILES "${PROJECT_SOURCE_DIR}/README.md"
        DESTINATION "${CMAKE_INSTALL_DATAROOTDIR}/doc/handclasp-client" COMPONENT client)
