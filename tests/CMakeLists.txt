find_package(Catch2 2.13 REQUIRED)
include(Catch)

add_library(egoflow_catch_main STATIC catch_main.cpp)
target_link_libraries(egoflow_catch_main PUBLIC Catch2::Catch2)

# Per-test time limit; the emulated ARM runs (scripts/cross.sh) raise it: qemu is 5-20x slower.
set(EGOFLOW_TEST_TIMEOUT_S 600 CACHE STRING "ctest time limit of each Catch2 test case, s")
# egoflow_test(<name> SOURCES ... [LIBS ...])
function(egoflow_test name)
  cmake_parse_arguments(T "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR}/tests ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(${name} PRIVATE egoflow::core egoflow_catch_main egoflow_warnings ${T_LIBS})
  target_compile_definitions(${name} PRIVATE EGOFLOW_TEST_DATA_DIR="${PROJECT_SOURCE_DIR}/data")
  # -w NoTests: a name that matches no test case fails (a ";" in a name once split it into two that matched nothing).
  catch_discover_tests(${name} TEST_PREFIX "${name}: " EXTRA_ARGS -w NoTests PROPERTIES TIMEOUT ${EGOFLOW_TEST_TIMEOUT_S})
endfunction()

# Tests that run the tool from a script (cmake -P, sh) call EGOFLOW_TEST_TOOL: the tool itself, or in a
# cross build a wrapper that runs it under the emulator (ctest prefixes CMAKE_CROSSCOMPILING_EMULATOR
# onto a test's own COMMAND only).
if(TARGET egoflow)
  if(CMAKE_CROSSCOMPILING AND CMAKE_CROSSCOMPILING_EMULATOR)
    list(JOIN CMAKE_CROSSCOMPILING_EMULATOR "\" \"" _emu)
    set(EGOFLOW_TEST_TOOL ${PROJECT_BINARY_DIR}/egoflow-emulated)
    file(GENERATE OUTPUT ${EGOFLOW_TEST_TOOL} CONTENT "#!/bin/sh\nexec \"${_emu}\" \"$<TARGET_FILE:egoflow>\" \"$@\"\n"
         FILE_PERMISSIONS OWNER_READ OWNER_WRITE OWNER_EXECUTE GROUP_READ GROUP_EXECUTE WORLD_READ WORLD_EXECUTE)
  else()
    set(EGOFLOW_TEST_TOOL $<TARGET_FILE:egoflow>)
  endif()
endif()

egoflow_test(test_core SOURCES test_geometry.cpp test_lie_groups.cpp test_ransac.cpp test_tilted_ground.cpp test_encoder_noise.cpp test_interval_fit.cpp
                      test_filters.cpp test_rectification.cpp)
# The RANSAC tests again on the scalar fallback of the vector-extension loops.
egoflow_test(test_ransac_scalar SOURCES test_ransac.cpp)
target_compile_definitions(test_ransac_scalar PRIVATE EGOFLOW_NO_VECTOR_EXTENSIONS)
egoflow_test(test_allocation SOURCES test_allocation.cpp)

# The tree is formatted (.clang-format; Debian 12's clang-format 14).
find_program(EGOFLOW_CLANG_FORMAT NAMES clang-format-14 clang-format)
if(EGOFLOW_CLANG_FORMAT)
  file(GLOB_RECURSE _formatted CONFIGURE_DEPENDS
       ${PROJECT_SOURCE_DIR}/include/*.hpp ${PROJECT_SOURCE_DIR}/src/*.cpp ${PROJECT_SOURCE_DIR}/src/*.hpp
       ${PROJECT_SOURCE_DIR}/tests/*.cpp ${PROJECT_SOURCE_DIR}/tests/*.hpp ${PROJECT_SOURCE_DIR}/examples/*.cpp
       ${PROJECT_SOURCE_DIR}/benchmarks/*.cpp ${PROJECT_SOURCE_DIR}/fuzz/*.cpp ${PROJECT_SOURCE_DIR}/python/*.cpp)
  add_test(NAME format_check COMMAND ${EGOFLOW_CLANG_FORMAT} --dry-run --Werror ${_formatted})
endif()

# The umbrella header compiles on its own.
add_library(egoflow_umbrella_check OBJECT umbrella_check.cpp)
target_link_libraries(egoflow_umbrella_check PRIVATE egoflow::core egoflow_warnings)
# ... and the whole core is strict C++17 for g++ and clang++, with and without the vector extensions.
find_program(EGOFLOW_CLANGXX NAMES clang++)
find_program(EGOFLOW_GXX NAMES g++)
get_target_property(_eigen_inc Eigen3::Eigen INTERFACE_INCLUDE_DIRECTORIES)
foreach(_cxx GXX CLANGXX)
  if(EGOFLOW_${_cxx})
    foreach(_simd vector scalar)
      set(_def "")
      if(_simd STREQUAL scalar)
        set(_def -DEGOFLOW_NO_VECTOR_EXTENSIONS)
      endif()
      string(TOLOWER ${_cxx} _name)
      add_test(NAME core_strict_${_name}_${_simd}
               COMMAND ${EGOFLOW_${_cxx}} -std=c++17 -Wall -Wextra -Wpedantic -Werror ${_def} -I${PROJECT_SOURCE_DIR}/include
                       -I${PROJECT_BINARY_DIR}/include -isystem ${_eigen_inc} -c -o ${CMAKE_CURRENT_BINARY_DIR}/core_strict_${_name}_${_simd}.o
                       ${CMAKE_CURRENT_SOURCE_DIR}/umbrella_check.cpp)
    endforeach()
  endif()
endforeach()

# The include layout: the core includes only the core; the runtime's interfaces not the estimator.
if(EGOFLOW_GXX)
  add_test(NAME layout_includes
           COMMAND ${CMAKE_COMMAND} -DCXX=${EGOFLOW_GXX} -DSRC=${PROJECT_SOURCE_DIR} -DBIN=${PROJECT_BINARY_DIR}
                   -DEIGEN=${_eigen_inc} "-DCORE=core;${EGOFLOW_CORE_HEADER_FILES}"
                   "-DLEAN=runtime/source.hpp;runtime/sink.hpp;runtime/registry.hpp;runtime/channel.hpp;runtime/estimate_csv.hpp;runtime/latency.hpp;mavlink/sink.hpp;ffmpeg/replay_source.hpp"
                   "-DHEAVY=core/pipeline/ego_motion.hpp;core/robust/;core/filters/;runtime/pipeline.hpp" -P
                   ${CMAKE_CURRENT_SOURCE_DIR}/layout/check_includes.cmake)
endif()

if(TARGET egoflow_recorded)
  add_subdirectory(pipeline)
endif()
if(TARGET egoflow_runtime)
  add_subdirectory(runtime)
endif()
if(TARGET egoflow_mavlink)
  add_subdirectory(mavlink)
endif()
if(TARGET egoflow_ffmpeg)
  add_subdirectory(ffmpeg)
endif()
if(TARGET egoflow_opencv)
  add_subdirectory(opencv)
endif()
if(TARGET egoflow_v4l2)
  add_subdirectory(v4l2)
endif()
if(TARGET egoflow_i2c)
  add_subdirectory(i2c)
endif()
if(TARGET egoflow_serial)
  add_subdirectory(serial)
endif()
if(TARGET egoflow_gpio)
  add_subdirectory(gpio)
endif()
if(TARGET egoflow_live)
  add_subdirectory(live)
endif()
if(TARGET egoflow_sim)
  add_subdirectory(sim)
endif()
if(TARGET egoflow)
  add_subdirectory(cli)
endif()

# Packaging: a consumer against the installed package, one through add_subdirectory.
if(EGOFLOW_INSTALL)
  set(_prefix ${CMAKE_CURRENT_BINARY_DIR}/install_prefix)
  add_test(NAME packaging_install
           COMMAND ${CMAKE_COMMAND} --install ${PROJECT_BINARY_DIR} --prefix ${_prefix})
  set_tests_properties(packaging_install PROPERTIES FIXTURES_SETUP egoflow_installed)
  add_test(NAME packaging_find_package
           COMMAND ${CMAKE_CTEST_COMMAND} --build-and-test ${CMAKE_CURRENT_SOURCE_DIR}/cmake_import
                   ${CMAKE_CURRENT_BINARY_DIR}/cmake_import --build-generator ${CMAKE_GENERATOR}
                   --build-options -DCMAKE_PREFIX_PATH=${_prefix} -DCMAKE_BUILD_TYPE=Release
                   --test-command ${CMAKE_CTEST_COMMAND} --output-on-failure --no-tests=error)
  set_tests_properties(packaging_find_package PROPERTIES FIXTURES_REQUIRED egoflow_installed)
  # The installed tool finds its modules and plot scripts relative to itself.
  if(TARGET egoflow_h264_plugin)
    add_test(NAME packaging_installed_tool
             COMMAND ${_prefix}/${CMAKE_INSTALL_BINDIR}/egoflow replay ${PROJECT_SOURCE_DIR}/data/sample --source h264 -q)
    set_tests_properties(packaging_installed_tool PROPERTIES FIXTURES_REQUIRED egoflow_installed
                         PASS_REGULAR_EXPRESSION "\\| sample \\| 599 \\| 599 \\|")
  endif()
  # ... also from another place (nothing compiled-in), with --plot, sim and show.
  if(TARGET egoflow_h264_plugin AND TARGET egoflow_sim_plugin AND TARGET egoflow_show_plugin)
    add_test(NAME packaging_relocated_tool
             COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/packaging/relocated_tool.sh ${_prefix} ${PROJECT_SOURCE_DIR}/data/sample
                     ${CMAKE_CURRENT_BINARY_DIR}/relocated)
    set_tests_properties(packaging_relocated_tool PROPERTIES FIXTURES_REQUIRED egoflow_installed)
  endif()
  # The Debian packages (CPack), checked without installing them.
  find_program(EGOFLOW_DPKG_DEB dpkg-deb)
  if(EGOFLOW_DPKG_DEB AND TARGET egoflow_h264_plugin)
    add_test(NAME packaging_deb
             COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/packaging/check_deb.sh ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR}/data/sample
                     ${CMAKE_CURRENT_BINARY_DIR}/deb)
  endif()
  # The examples, each built as a user builds it (examples/CMakeLists.txt against the install), then run.
  if(EGOFLOW_BUILD_EXAMPLES)
    set(_ex ${CMAKE_CURRENT_BINARY_DIR}/examples)
    add_test(NAME examples_build
             COMMAND ${CMAKE_CTEST_COMMAND} --build-and-test ${PROJECT_SOURCE_DIR}/examples ${_ex}
                     --build-generator ${CMAKE_GENERATOR} --build-options -DCMAKE_PREFIX_PATH=${_prefix} -DCMAKE_BUILD_TYPE=Release)
    set_tests_properties(examples_build PROPERTIES FIXTURES_REQUIRED egoflow_installed FIXTURES_SETUP egoflow_examples)
    set(_sample ${PROJECT_SOURCE_DIR}/data/sample)
    add_test(NAME example_fit_field COMMAND ${_ex}/fit_field)
    add_test(NAME example_own_sensors COMMAND ${_ex}/own_sensors)
    set(_example_tests example_fit_field example_own_sensors)
    if(TARGET egoflow_recorded)
      add_test(NAME example_replay_vectors COMMAND ${_ex}/replay_vectors ${_sample})
      list(APPEND _example_tests example_replay_vectors)
    endif()
    if(TARGET egoflow_opencv)
      add_test(NAME example_block_match COMMAND ${_ex}/block_match)
      list(APPEND _example_tests example_block_match)
    endif()
    if(TARGET egoflow_pi)
      add_test(NAME example_pi_pipe COMMAND sh -c "\"$0\" 480 480 < \"$1\"" ${_ex}/pi_pipe ${_sample}/vectors.bin)
      list(APPEND _example_tests example_pi_pipe)
    endif()
    set_tests_properties(${_example_tests} PROPERTIES FIXTURES_REQUIRED egoflow_examples)
  endif()
endif()
# The consumer needs the core, recorded and opencv: the other components are left out of the nested
# build (built one file at a time by --build-and-test, they made this the suite's slowest test: 4 min).
add_test(NAME packaging_add_subdirectory
         COMMAND ${CMAKE_CTEST_COMMAND} --build-and-test ${CMAKE_CURRENT_SOURCE_DIR}/cmake_add_subdirectory
                 ${CMAKE_CURRENT_BINARY_DIR}/cmake_add_subdirectory --build-generator ${CMAKE_GENERATOR}
                 --build-options -DEGOFLOW_SOURCE_DIR=${PROJECT_SOURCE_DIR} -DCMAKE_BUILD_TYPE=Release
                 -DEGOFLOW_WITH_SIM=OFF -DEGOFLOW_WITH_FFMPEG=OFF -DEGOFLOW_WITH_MAVLINK=OFF -DEGOFLOW_WITH_GPIO=OFF
                 -DEGOFLOW_WITH_V4L2=OFF -DEGOFLOW_WITH_I2C=OFF -DEGOFLOW_WITH_SERIAL=OFF
                 --test-command ${CMAKE_CTEST_COMMAND} --output-on-failure --no-tests=error)
