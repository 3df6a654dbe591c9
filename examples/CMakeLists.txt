find_package(CLI11 CONFIG REQUIRED)
if(TARGET egoflow_recorded)
  add_executable(egoflow egoflow/main.cpp egoflow/cmd_replay.cpp egoflow/cmd_limits.cpp)
  target_link_libraries(egoflow PRIVATE egoflow::recorded CLI11::CLI11 egoflow_warnings)
  # Plots use Debian's python3-matplotlib: prefer the system interpreter over any other python3 on PATH.
  find_program(EGOFLOW_PYTHON3 NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
  if(NOT EGOFLOW_PYTHON3)
    set(EGOFLOW_PYTHON3 python3)
  endif()
  target_compile_definitions(egoflow PRIVATE EGOFLOW_PLOT_SCRIPT="${CMAKE_CURRENT_SOURCE_DIR}/egoflow/plot.py"
                                             EGOFLOW_PYTHON3="${EGOFLOW_PYTHON3}")
endif()
