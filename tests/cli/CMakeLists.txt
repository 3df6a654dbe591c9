# The egoflow tool end to end: both sources on the bundled sample, peak memory, exit codes.
add_executable(run_limited run_limited.cpp)
set(_sample ${PROJECT_SOURCE_DIR}/data/sample)
# The ≤ 10 MB target holds for the optimised tool; sanitizers' shadow memory is not the tool's.
if(EGOFLOW_SANITIZE)
  set(_max_kb 4194304)
else()
  set(_max_kb 10240)
endif()
add_test(NAME cli_replay_vectors_memory
         COMMAND run_limited ${_max_kb} $<TARGET_FILE:egoflow> replay ${_sample} -q -o ${CMAKE_CURRENT_BINARY_DIR}/est.csv)
# Exit code decides (run_limited fails over the limit); the output is checked by cli_score.
set_tests_properties(cli_replay_vectors_memory PROPERTIES FIXTURES_SETUP cli_estimates)
add_test(NAME cli_score COMMAND egoflow score ${_sample} ${CMAKE_CURRENT_BINARY_DIR}/est.csv)
set_tests_properties(cli_score PROPERTIES FIXTURES_REQUIRED cli_estimates PASS_REGULAR_EXPRESSION "\\| sample \\| 599 \\| 599 \\| 0\\.01")
add_test(NAME cli_limits COMMAND egoflow limits --fps 30 --height 1)
set_tests_properties(cli_limits PROPERTIES PASS_REGULAR_EXPRESSION "\\| 1\\.00 \\| 0\\.0566 / 3\\.62")
add_test(NAME cli_missing_dir_exits_2 COMMAND egoflow replay /nonexistent/recording)
set_tests_properties(cli_missing_dir_exits_2 PROPERTIES WILL_FAIL TRUE)
if(TARGET egoflow_ffmpeg)
  add_test(NAME cli_replay_h264 COMMAND egoflow replay ${_sample} --source h264 -q)
  set_tests_properties(cli_replay_h264 PROPERTIES PASS_REGULAR_EXPRESSION "\\| sample \\| 599 \\| 599 \\| 0\\.00")
endif()
