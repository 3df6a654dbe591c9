# Debian packages (`cpack -G DEB` in the build tree, or `cpack --config CPackConfig.cmake`):
#   egoflow_<version>_<arch>.deb         the tool, its modules, plot scripts, the launch script, the
#                                        systemd unit and the example configuration; its library
#                                        dependencies computed by dpkg-shlibdeps
#   libegoflow-dev_<version>_<arch>.deb  headers, the component libraries (static), the CMake
#                                        package and egoflow.pc; depends on the -dev packages the
#                                        built components link
# Both install under /usr. A Pi user: `sudo apt install ./egoflow_*_arm64.deb` (apt resolves the
# dependencies from the Debian / Raspberry Pi OS archive).
set(CPACK_PACKAGE_NAME egoflow)
set(CPACK_PACKAGE_VENDOR "egoflow")
set(CPACK_PACKAGE_CONTACT "egoflow developers <egoflow@invalid>")
set(CPACK_PACKAGE_VERSION ${PROJECT_VERSION})
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "${PROJECT_DESCRIPTION}")
set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_DEB_COMPONENT_INSTALL ON)
set(CPACK_COMPONENTS_ALL tool dev)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_HOMEPAGE "https://example.invalid/egoflow")

set(CPACK_DEBIAN_TOOL_PACKAGE_NAME egoflow)
set(CPACK_DEBIAN_TOOL_PACKAGE_SECTION science)
set(CPACK_DEBIAN_TOOL_PACKAGE_SHLIBDEPS ON)
set(CPACK_DEBIAN_TOOL_PACKAGE_RECOMMENDS "python3-matplotlib")
if(TARGET egoflow_python)
  # The module (lib/python3/dist-packages) is built for the interpreter it was compiled against.
  set(CPACK_DEBIAN_TOOL_PACKAGE_RECOMMENDS "python3-matplotlib, python3-numpy")
endif()
set(CPACK_COMPONENT_TOOL_DESCRIPTION "Camera ego-motion sensor: replay, score, simulate, and the live sensor for PX4/ArduPilot")

set(_dev_depends "libeigen3-dev (>= 3.3)")
if(TARGET egoflow_recorded)
  string(APPEND _dev_depends ", libyaml-cpp-dev")
endif()
if(TARGET egoflow_opencv)
  string(APPEND _dev_depends ", libopencv-dev")
endif()
if(TARGET egoflow_ffmpeg)
  string(APPEND _dev_depends ", libavcodec-dev, libavformat-dev, libavutil-dev")
endif()
if(TARGET egoflow_mavlink)
  string(APPEND _dev_depends ", nettle-dev")
endif()
if(TARGET egoflow_gpio)
  string(APPEND _dev_depends ", libgpiod-dev")
endif()
set(CPACK_DEBIAN_DEV_PACKAGE_NAME libegoflow-dev)
set(CPACK_DEBIAN_DEV_PACKAGE_SECTION libdevel)
set(CPACK_DEBIAN_DEV_PACKAGE_DEPENDS "${_dev_depends}")
set(CPACK_COMPONENT_DEV_DESCRIPTION "egoflow's headers, component libraries and CMake package")
include(CPack)
