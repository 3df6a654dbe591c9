find_package(CLI11 CONFIG REQUIRED)
if(TARGET egoflow_recorded)
  add_executable(egoflow egoflow/main.cpp egoflow/cmd_replay.cpp egoflow/cmd_limits.cpp)
  target_link_libraries(egoflow PRIVATE egoflow::recorded CLI11::CLI11 egoflow_warnings)
  target_link_libraries(egoflow PRIVATE ${CMAKE_DL_LIBS})
  if(TARGET egoflow_ffmpeg)
    # --source h264 lives in a module loaded on demand (see h264_plugin.cpp).
    add_library(egoflow_h264_plugin MODULE egoflow/h264_plugin.cpp)
    target_link_libraries(egoflow_h264_plugin PRIVATE egoflow::ffmpeg egoflow_warnings)
    set_target_properties(egoflow_h264_plugin PROPERTIES PREFIX "" OUTPUT_NAME egoflow_h264_plugin
                          LIBRARY_OUTPUT_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
    add_dependencies(egoflow egoflow_h264_plugin)
    target_compile_definitions(egoflow PRIVATE EGOFLOW_H264_PLUGIN_BUILD_PATH="$<TARGET_FILE:egoflow_h264_plugin>")
  endif()
  # Plots use Debian's python3-matplotlib: prefer the system interpreter over any other python3 on PATH.
  find_program(EGOFLOW_PYTHON3 NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
  if(NOT EGOFLOW_PYTHON3)
    set(EGOFLOW_PYTHON3 python3)
  endif()
  target_compile_definitions(egoflow PRIVATE EGOFLOW_PLOT_SCRIPT="${CMAKE_CURRENT_SOURCE_DIR}/egoflow/plot.py"
                                             EGOFLOW_PYTHON3="${EGOFLOW_PYTHON3}")
endif()
