egoflow_test(test_live SOURCES test_live.cpp LIBS egoflow_live egoflow_scoring)
target_compile_definitions(test_live PRIVATE EGOFLOW_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
if(TARGET egoflow_ffmpeg)
  target_link_libraries(test_live PRIVATE egoflow_ffmpeg)
  target_compile_definitions(test_live PRIVATE EGOFLOW_TEST_HAVE_FFMPEG)
endif()
if(TARGET egoflow_i2c)
  target_link_libraries(test_live PRIVATE egoflow_i2c)
  target_compile_definitions(test_live PRIVATE EGOFLOW_TEST_HAVE_I2C)
endif()
if(TARGET egoflow_mavlink)
  # Real-time runs against a fake autopilot whose values are compared: alone, not beside a
  # CPU-heavy test (a starved sensor thread would only make frames invalid, but fewer to compare).
  add_executable(test_live_mavlink test_live_mavlink.cpp)
  target_include_directories(test_live_mavlink PRIVATE ${PROJECT_SOURCE_DIR}/tests)
  target_link_libraries(test_live_mavlink PRIVATE egoflow_live egoflow_mavlink egoflow_catch_main egoflow_warnings)
  catch_discover_tests(test_live_mavlink TEST_PREFIX "test_live_mavlink: " PROPERTIES TIMEOUT 600 RUN_SERIAL TRUE)
endif()
# Power cuts for real: the tool SIGKILLed at the camera's pace while it records. Alone (a starved
# run records late), and not under an emulator, whose slowness would be the cut's fault.
if(TARGET egoflow AND NOT CMAKE_CROSSCOMPILING)
  add_executable(test_power_cut test_power_cut.cpp)
  target_include_directories(test_power_cut PRIVATE ${PROJECT_SOURCE_DIR}/tests)
  target_link_libraries(test_power_cut PRIVATE egoflow_live egoflow_catch_main egoflow_warnings)
  target_compile_definitions(test_power_cut PRIVATE EGOFLOW_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                                    EGOFLOW_TOOL_PATH="$<TARGET_FILE:egoflow>")
  add_dependencies(test_power_cut egoflow)
  catch_discover_tests(test_power_cut TEST_PREFIX "test_power_cut: " PROPERTIES TIMEOUT 300 RUN_SERIAL TRUE)
endif()
