cmake_minimum_required(VERSION 3.16)
project(egoflow VERSION 0.1.0 DESCRIPTION "Camera ego-motion sensor from macroblock motion vectors"
        LANGUAGES CXX)

# A parent project may preset our options (fmt/nlohmann style).
cmake_policy(SET CMP0077 NEW)

if(CMAKE_SOURCE_DIR STREQUAL PROJECT_SOURCE_DIR)
  set(EGOFLOW_TOP_LEVEL ON)
else()
  set(EGOFLOW_TOP_LEVEL OFF)
endif()

option(EGOFLOW_BUILD_TESTS "Build the Catch2 test suite" ${EGOFLOW_TOP_LEVEL})
option(EGOFLOW_BUILD_TOOL "Build the egoflow tool (src/tool) and its modules" ${EGOFLOW_TOP_LEVEL})
option(EGOFLOW_BUILD_EXAMPLES "Test the examples (examples/: built against a test install and run by ctest)" ${EGOFLOW_TOP_LEVEL})
option(EGOFLOW_BUILD_BENCHMARKS "Build the Google Benchmark programs" ${EGOFLOW_TOP_LEVEL})
option(EGOFLOW_INSTALL "Generate the install target" ${EGOFLOW_TOP_LEVEL})
option(EGOFLOW_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(EGOFLOW_BUILD_FUZZERS "Build the libFuzzer targets (clang)" OFF)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES AND EGOFLOW_TOP_LEVEL)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

list(APPEND CMAKE_MODULE_PATH ${PROJECT_SOURCE_DIR}/cmake)
include(GNUInstallDirs)
include(EgoflowHelpers)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)

# ---------------------------------------------------------------- core (header-only, Eigen only)
# The core's headers: include/egoflow/core/ and these top-level files (the umbrella header, the
# version). Everything else under include/egoflow/ is a component's (tests/layout checks that the
# core includes only the core; docs/architecture.md draws it).
set(EGOFLOW_CORE_HEADER_FILES egoflow.hpp version.hpp)
add_library(egoflow_core INTERFACE)
add_library(egoflow::core ALIAS egoflow_core)
set_target_properties(egoflow_core PROPERTIES EXPORT_NAME core)
# egoflow/version.hpp from project(VERSION).
configure_file(cmake/version.hpp.in ${PROJECT_BINARY_DIR}/include/egoflow/version.hpp @ONLY)
target_include_directories(egoflow_core INTERFACE
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
  $<BUILD_INTERFACE:${PROJECT_BINARY_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(egoflow_core INTERFACE Eigen3::Eigen)
target_compile_features(egoflow_core INTERFACE cxx_std_17)
set(EGOFLOW_COMPONENTS core)

# Warnings for our own targets only; never pushed onto consumers.
add_library(egoflow_warnings INTERFACE)
target_compile_options(egoflow_warnings INTERFACE ${EGOFLOW_WARNING_FLAGS})
if(EGOFLOW_SANITIZE)
  target_compile_options(egoflow_warnings INTERFACE ${EGOFLOW_SANITIZER_FLAGS})
  target_link_options(egoflow_warnings INTERFACE -fsanitize=address,undefined)
endif()

if(EGOFLOW_BUILD_FUZZERS)
  # The fuzzers link the components they parse with: build every component with libFuzzer's
  # coverage instrumentation and the sanitizers.
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "EGOFLOW_BUILD_FUZZERS needs clang (cmake -DCMAKE_CXX_COMPILER=clang++)")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -g -O1)
  add_link_options(-fsanitize=address,undefined)
endif()

# ---------------------------------------------------------------- recording format, runtime
# The recording format is not a backend: the runtime reads recordings, and the backends that
# deliver motion implement the runtime's interfaces.
option(EGOFLOW_WITH_RECORDED "The recording format and the runtime (recorded-file sources, run_pipeline, sinks)" ON)
if(EGOFLOW_WITH_RECORDED)
  add_subdirectory(src/recorded)
  add_subdirectory(src/runtime)
endif()

# ---------------------------------------------------------------- backends (one option each)
add_subdirectory(src/backends)
# The simulator builds on two backends (libx264 through ffmpeg, textures through OpenCV).
if(TARGET egoflow_ffmpeg AND TARGET egoflow_opencv)
  set(_egoflow_sim_possible ON)
else()
  set(_egoflow_sim_possible OFF)
endif()
egoflow_auto_option(EGOFLOW_WITH_SIM "The flight simulator (egoflow sim; needs the ffmpeg and opencv components)" _egoflow_sim_possible)
if(EGOFLOW_WITH_SIM)
  if(NOT _egoflow_sim_possible)
    message(FATAL_ERROR "EGOFLOW_WITH_SIM=ON needs EGOFLOW_WITH_FFMPEG and EGOFLOW_WITH_OPENCV")
  endif()
  add_subdirectory(src/sim)
endif()
if(TARGET egoflow_runtime AND TARGET egoflow_pi)
  find_package(Threads REQUIRED)
  add_subdirectory(src/live)
endif()

if(TARGET egoflow_recorded AND (EGOFLOW_BUILD_TOOL OR EGOFLOW_BUILD_TESTS OR EGOFLOW_BUILD_BENCHMARKS))
  add_subdirectory(src/scoring)
endif()
if(EGOFLOW_BUILD_TOOL)
  add_subdirectory(src/tool)
endif()
if(EGOFLOW_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
# The Python module (after the tests: its pytest run is a CTest test).
if(TARGET egoflow_runtime AND TARGET egoflow_scoring)
  add_subdirectory(python)
endif()
if(EGOFLOW_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()
if(EGOFLOW_BUILD_FUZZERS)
  enable_testing()
  add_subdirectory(fuzz)
endif()

# ---------------------------------------------------------------- packaging
# Build-tree export: add_subdirectory users and installed users see the same target names.
export(TARGETS ${EGOFLOW_EXPORT_TARGETS} egoflow_core NAMESPACE egoflow::
       FILE ${PROJECT_BINARY_DIR}/egoflowTargets.cmake)
if(EGOFLOW_INSTALL)
  include(CMakePackageConfigHelpers)
  # The core's headers, and each built component's own: a header of a component that was not
  # built is not installed.
  file(GLOB _core_headers ${PROJECT_SOURCE_DIR}/include/egoflow/*.hpp)
  install(FILES ${_core_headers} ${PROJECT_BINARY_DIR}/include/egoflow/version.hpp DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/egoflow
          COMPONENT dev)
  install(DIRECTORY include/egoflow/core DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/egoflow COMPONENT dev)
  foreach(_target IN LISTS EGOFLOW_EXPORT_TARGETS)
    string(REGEX REPLACE "^egoflow_" "" _component ${_target})
    if(IS_DIRECTORY ${PROJECT_SOURCE_DIR}/include/egoflow/${_component})
      install(DIRECTORY include/egoflow/${_component} DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/egoflow COMPONENT dev)
    endif()
  endforeach()
  install(TARGETS egoflow_core ${EGOFLOW_EXPORT_TARGETS} EXPORT egoflowTargets
          ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT dev
          LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT dev
          RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT dev
          INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
  set(EGOFLOW_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/egoflow)
  install(EXPORT egoflowTargets NAMESPACE egoflow:: DESTINATION ${EGOFLOW_CMAKE_DIR} COMPONENT dev)
  string(REPLACE ";" " " EGOFLOW_COMPONENTS_STR "${EGOFLOW_COMPONENTS}")
  configure_package_config_file(cmake/egoflowConfig.cmake.in
    ${PROJECT_BINARY_DIR}/egoflowConfig.cmake INSTALL_DESTINATION ${EGOFLOW_CMAKE_DIR})
  write_basic_package_version_file(${PROJECT_BINARY_DIR}/egoflowConfigVersion.cmake
    COMPATIBILITY SameMinorVersion)
  install(FILES ${PROJECT_BINARY_DIR}/egoflowConfig.cmake ${PROJECT_BINARY_DIR}/egoflowConfigVersion.cmake
          DESTINATION ${EGOFLOW_CMAKE_DIR} COMPONENT dev)
  # Relocatable: the prefix is found relative to the installed .pc file.
  file(RELATIVE_PATH EGOFLOW_PC_TO_PREFIX "/${CMAKE_INSTALL_LIBDIR}/pkgconfig" "/")
  string(REGEX REPLACE "/$" "" EGOFLOW_PC_TO_PREFIX "${EGOFLOW_PC_TO_PREFIX}")
  configure_file(cmake/egoflow.pc.in ${PROJECT_BINARY_DIR}/egoflow.pc @ONLY)
  install(FILES ${PROJECT_BINARY_DIR}/egoflow.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig COMPONENT dev)
  include(cmake/Packaging.cmake)
endif()

# A named part of the build as one target (scripts/cross.sh: the emulated CI subset), so that make
# builds it in parallel rather than goal after goal.
set(EGOFLOW_BUILD_SUBSET "" CACHE STRING "Targets the aggregate target egoflow_subset builds (;-separated)")
if(EGOFLOW_BUILD_SUBSET)
  add_custom_target(egoflow_subset)
  add_dependencies(egoflow_subset ${EGOFLOW_BUILD_SUBSET})
endif()

message(STATUS "egoflow ${PROJECT_VERSION}: components ${EGOFLOW_COMPONENTS}")
