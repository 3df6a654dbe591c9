# The egoflow tool and its modules. The build tree mirrors the install tree (bin/, the modules'
# directory, share/egoflow/), so the tool finds its modules and plot scripts the same way in both:
# relative to its own executable.
find_package(CLI11 CONFIG REQUIRED)
if(NOT TARGET egoflow_runtime)
  message(STATUS "egoflow tool: off (needs the recorded component and the runtime)")
  return()
endif()

set(EGOFLOW_MODULE_DIR ${CMAKE_INSTALL_LIBDIR}/egoflow CACHE STRING "Where the tool's modules are installed (relative: to the prefix)")
set(EGOFLOW_SCRIPT_DIR ${CMAKE_INSTALL_DATADIR}/egoflow CACHE STRING "Where the tool's plot scripts are installed")
foreach(_d MODULE SCRIPT)
  if(IS_ABSOLUTE "${EGOFLOW_${_d}_DIR}")
    set(_full_${_d} "${EGOFLOW_${_d}_DIR}")
  else()
    set(_full_${_d} "${CMAKE_INSTALL_PREFIX}/${EGOFLOW_${_d}_DIR}")
  endif()
  file(RELATIVE_PATH _rel_${_d} "${CMAKE_INSTALL_FULL_BINDIR}" "${_full_${_d}}")
endforeach()
set(_build_bin ${PROJECT_BINARY_DIR}/bin)
get_filename_component(_build_modules "${_build_bin}/${_rel_MODULE}" ABSOLUTE)
get_filename_component(_build_scripts "${_build_bin}/${_rel_SCRIPT}" ABSOLUTE)

add_executable(egoflow main.cpp modules.cpp sources.cpp option_flags.cpp cmd_replay.cpp cmd_limits.cpp cmd_sim.cpp cmd_show.cpp plotting.cpp)
target_link_libraries(egoflow PRIVATE egoflow::runtime egoflow_scoring CLI11::CLI11 egoflow_warnings ${CMAKE_DL_LIBS})
set_target_properties(egoflow PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${_build_bin})
if(TARGET egoflow_mavlink)
  target_link_libraries(egoflow PRIVATE egoflow_mavlink)
  target_compile_definitions(egoflow PRIVATE EGOFLOW_TOOL_MAVLINK)
endif()
if(TARGET egoflow_live)
  target_sources(egoflow PRIVATE cmd_live.cpp)
  target_link_libraries(egoflow PRIVATE egoflow_live)
  target_compile_definitions(egoflow PRIVATE EGOFLOW_TOOL_LIVE)
endif()
# Plots use Debian's python3-matplotlib: prefer the system interpreter over any other python3 on PATH.
find_program(EGOFLOW_PYTHON3 NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(NOT EGOFLOW_PYTHON3)
  set(EGOFLOW_PYTHON3 python3)
endif()
target_compile_definitions(egoflow PRIVATE EGOFLOW_MODULE_RELDIR="${_rel_MODULE}" EGOFLOW_SCRIPT_RELDIR="${_rel_SCRIPT}"
                                           EGOFLOW_PYTHON3="${EGOFLOW_PYTHON3}")
foreach(_script plot.py limits_plot.py)
  configure_file(${_script} ${_build_scripts}/${_script} COPYONLY)
endforeach()

# Sources with large dependencies live in modules loaded on demand (see modules.hpp).
set(_lib_h264 egoflow_ffmpeg)
set(_lib_frames egoflow_opencv)
set(_lib_sim egoflow_sim)
if(TARGET egoflow_ffmpeg AND TARGET egoflow_opencv)
  find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs videoio)
  set(_lib_show egoflow_ffmpeg egoflow_opencv opencv_imgproc opencv_imgcodecs opencv_videoio)
endif()
if(TARGET egoflow_ffmpeg AND TARGET egoflow_v4l2)
  set(_lib_camera egoflow_ffmpeg egoflow_v4l2)
endif()
set(_modules "")
foreach(_src h264 frames sim show camera)
  set(_lib ${_lib_${_src}})
  set(_first "")
  if(_lib)
    list(GET _lib 0 _first)
  endif()
  if(_first AND TARGET ${_first})
    add_library(egoflow_${_src}_plugin MODULE ${_src}_plugin.cpp)
    target_link_libraries(egoflow_${_src}_plugin PRIVATE ${_lib} egoflow_warnings)
    set_target_properties(egoflow_${_src}_plugin PROPERTIES PREFIX "" OUTPUT_NAME egoflow_${_src}_plugin
                          LIBRARY_OUTPUT_DIRECTORY ${_build_modules})
    add_dependencies(egoflow egoflow_${_src}_plugin)
    list(APPEND _modules egoflow_${_src}_plugin)
  endif()
endforeach()

if(EGOFLOW_INSTALL)
  install(TARGETS egoflow RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT tool)
  if(_modules)
    install(TARGETS ${_modules} LIBRARY DESTINATION ${EGOFLOW_MODULE_DIR} COMPONENT tool)
  endif()
  install(FILES plot.py limits_plot.py DESTINATION ${EGOFLOW_SCRIPT_DIR} COMPONENT tool)
  # The launch script beside the tool (the unit runs it), the unit with this install's paths, the
  # example configuration.
  install(PROGRAMS ${PROJECT_SOURCE_DIR}/config/egoflow-pi.sh DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT tool)
  # The unit names the launch script by its installed path, known only at install time (cmake
  # --install --prefix, CPack's /usr): written then.
  install(CODE "set(CMAKE_INSTALL_FULL_BINDIR \"\${CMAKE_INSTALL_PREFIX}/${CMAKE_INSTALL_BINDIR}\")
    configure_file(\"${PROJECT_SOURCE_DIR}/config/egoflow.service.in\" \"${PROJECT_BINARY_DIR}/egoflow.service\" @ONLY)"
    COMPONENT tool)
  install(FILES ${PROJECT_BINARY_DIR}/egoflow.service DESTINATION lib/systemd/system COMPONENT tool)
  install(FILES ${PROJECT_SOURCE_DIR}/config/egoflow.yaml ${PROJECT_SOURCE_DIR}/config/egoflow-pi.sh
                ${PROJECT_BINARY_DIR}/egoflow.service
          DESTINATION ${CMAKE_INSTALL_DATADIR}/egoflow/config COMPONENT tool)
endif()
