# The Debian packages, built with `cpack` in the build folder (after the
# build; deploy/package_test.sh does both):
#   handclasp-server_VERSION_ARCH.deb   component server (install.cmake)
#   handclasp-client_VERSION_ARCH.deb   component client
# Runtime dependencies come from dpkg-shlibdeps (Debian's own library
# packages); the maintainer scripts (debian/) add the system user and the
# state folder and handle the unit; /etc/handclasp/handclaspd.toml is a
# conffile.
set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME handclasp)
set(CPACK_PACKAGE_VERSION "${PROJECT_VERSION}")
set(CPACK_PACKAGE_VENDOR "handclasp")
set(CPACK_PACKAGE_CONTACT "handclasp maintainers <root@localhost>")
set(CPACK_PACKAGING_INSTALL_PREFIX "/usr")
set(CPACK_PACKAGE_DIRECTORY "${PROJECT_BINARY_DIR}/packages")
set(CPACK_COMPONENTS_ALL server client)
set(CPACK_DEB_COMPONENT_INSTALL ON)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
# No CPACK_PACKAGE_DESCRIPTION_SUMMARY: the first line of each component's
# description below is its package's synopsis (Debian policy 5.6.13).
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
set(CPACK_DEBIAN_PACKAGE_SECTION science)
set(CPACK_DEBIAN_PACKAGE_PRIORITY optional)
set(CPACK_DEBIAN_PACKAGE_CONTROL_STRICT_PERMISSION TRUE)
set(CPACK_DEBIAN_PACKAGE_HOMEPAGE "file:///usr/share/doc/handclasp-server/README.md")

set(CPACK_DEBIAN_SERVER_PACKAGE_NAME handclasp-server)
set(CPACK_COMPONENT_SERVER_DESCRIPTION
  "handclasp calibration service (handclaspd)\n\
handclaspd keeps the immutable, versioned calibration history of robot cells\n\
and solves base-frame calibrations over gRPC. Runs as the systemd service\n\
handclaspd.service (user handclasp, state in /var/lib/handclasp), configured\n\
in /etc/handclasp/handclaspd.toml.")
# adduser for the postinst; shlibdeps adds the libraries.
set(CPACK_DEBIAN_SERVER_PACKAGE_DEPENDS "adduser")
set(_debian "${PROJECT_SOURCE_DIR}/deploy/packaging/debian")
set(CPACK_DEBIAN_SERVER_PACKAGE_CONTROL_EXTRA
  "${_debian}/postinst;${_debian}/prerm;${_debian}/postrm;${_debian}/conffiles")

set(CPACK_DEBIAN_CLIENT_PACKAGE_NAME handclasp-client)
set(CPACK_COMPONENT_CLIENT_DESCRIPTION
  "handclasp command-line client, C++ client library and recalibration jobs\n\
The handclasp program (offline solves and every call of the service), the C++\n\
client library with its headers and the CMake package `handclasp`\n\
(find_package(handclasp); target handclasp::client), and the systemd timer\n\
and service templates handclasp-recalibrate@CELL.{timer,service}.")
# Building against the library needs the gRPC and Protobuf headers; the CLI
# alone does not.
set(CPACK_DEBIAN_CLIENT_PACKAGE_RECOMMENDS "libgrpc++-dev, libprotobuf-dev")

include(CPack)
