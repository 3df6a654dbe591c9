# The egoflow tool end to end: both sources on the bundled sample, peak memory, exit codes.
add_executable(run_limited run_limited.cpp)
set(_sample ${PROJECT_SOURCE_DIR}/data/sample)
# The ≤ 10 MB target holds for the optimised tool; sanitizers' shadow memory is not the tool's.
if(EGOFLOW_SANITIZE)
  set(_max_kb 4194304)
else()
  set(_max_kb 10240)
endif()
if(CMAKE_CROSSCOMPILING)
  # Under the emulator the resident memory would be qemu's: the same run without the limit.
  add_test(NAME cli_replay_vectors_memory COMMAND egoflow replay ${_sample} -q -o ${CMAKE_CURRENT_BINARY_DIR}/est.csv)
else()
  add_test(NAME cli_replay_vectors_memory
           COMMAND run_limited ${_max_kb} $<TARGET_FILE:egoflow> replay ${_sample} -q -o ${CMAKE_CURRENT_BINARY_DIR}/est.csv)
endif()
# Exit code decides (run_limited fails over the limit); the output is checked by cli_score.
set_tests_properties(cli_replay_vectors_memory PROPERTIES FIXTURES_SETUP cli_estimates)
# egoflow_check_row(NAME ROW r PAIRS n MAX_MEAN m/s MAX_YAW deg/s MAX_POS_PCT % COMMAND ...): the
# command's accuracy table row, checked by number. Bounds: the measured value with a stated margin,
# so that a 2× regression fails.
function(egoflow_check_row name)
  cmake_parse_arguments(X "" "ROW;PAIRS;MAX_MEAN;MAX_YAW;MAX_POS_PCT" "COMMAND" ${ARGN})
  string(REPLACE ";" "|" _cmd "${X_COMMAND}")
  add_test(NAME ${name} COMMAND ${CMAKE_COMMAND} "-DCMD=${_cmd}" -DROW=${X_ROW} -DPAIRS=${X_PAIRS} -DMAX_MEAN=${X_MAX_MEAN}
                                -DMAX_YAW=${X_MAX_YAW} -DMAX_POS_PCT=${X_MAX_POS_PCT} -P ${CMAKE_CURRENT_SOURCE_DIR}/check_row.cmake)
endfunction()
# data/sample (aero_flight), vectors: measured 0.0086 m/s, 0.071 deg/s, 0.78 % (0.0080, 0.067, 0.56 % since
# issue 17) — bounds ≈ 1.3×, the
# position at the issue's 1 % target.
egoflow_check_row(cli_score ROW sample PAIRS 599 MAX_MEAN 0.0112 MAX_YAW 0.095 MAX_POS_PCT 1.0
                  COMMAND ${EGOFLOW_TEST_TOOL} score ${_sample} ${CMAKE_CURRENT_BINARY_DIR}/est.csv)
set_tests_properties(cli_score PROPERTIES FIXTURES_REQUIRED cli_estimates)
add_test(NAME cli_limits COMMAND egoflow limits --fps 30 --height 1)
set_tests_properties(cli_limits PROPERTIES PASS_REGULAR_EXPRESSION "\\| 1\\.00 \\| 0\\.0566 / 3\\.62")
# egoflow_expect_exit(NAME EXIT CODE EXPECT REGEX [WITHIN_S S] COMMAND ...): exactly that exit
# code, that message, in that time.
function(egoflow_expect_exit name)
  cmake_parse_arguments(X "" "EXIT;EXPECT;WITHIN_S" "COMMAND" ${ARGN})
  if(NOT X_WITHIN_S)
    set(X_WITHIN_S 60)
  endif()
  string(REPLACE ";" "|" _cmd "${X_COMMAND}")  # one -D value; the script splits it again
  add_test(NAME ${name} COMMAND ${CMAKE_COMMAND} "-DCMD=${_cmd}" -DEXIT=${X_EXIT} "-DEXPECT=${X_EXPECT}"
                                -DWITHIN_S=${X_WITHIN_S} -P ${CMAKE_CURRENT_SOURCE_DIR}/expect_exit.cmake)
endfunction()
egoflow_expect_exit(cli_missing_dir_exits_2 EXIT 2 EXPECT "/nonexistent/recording"
                    COMMAND ${EGOFLOW_TEST_TOOL} replay /nonexistent/recording)
# A recording cut as a power loss cuts it (vectors.bin 1,880 bytes into a frame, gyro.csv mid-line)
# replays with one warning; the same cut inside the recording is an error.
set(_cut ${CMAKE_CURRENT_BINARY_DIR}/cut)
add_test(NAME cli_cut_recording_make
         COMMAND sh -c "rm -rf \"$1\" && cp -r \"$0\" \"$1\" && truncate -s -1840 \"$1/vectors.bin\" && truncate -s -20 \"$1/gyro.csv\""
                 ${_sample} ${_cut})
set_tests_properties(cli_cut_recording_make PROPERTIES FIXTURES_SETUP cli_cut)
egoflow_expect_exit(cli_cut_recording_replays EXIT 0
                    EXPECT "warning: recording cut: .*/cut: replaying 599 frames, the last whole one at 19\\.933 s.*vectors\\.bin: byte offset 2224560: truncated frame: 1880 bytes left.*gyro\\.csv: byte offset [0-9]+: the last line is cut.*599 frames, 598 pairs, 598 valid"
                    COMMAND ${EGOFLOW_TEST_TOOL} replay ${_cut} -q -o ${CMAKE_CURRENT_BINARY_DIR}/cut_est.csv)
set_tests_properties(cli_cut_recording_replays PROPERTIES FIXTURES_REQUIRED cli_cut)
if(TARGET egoflow_ffmpeg)
  # measured 0.0048 m/s, 0.052 deg/s, 0.19 %
  egoflow_check_row(cli_replay_h264 ROW sample PAIRS 599 MAX_MEAN 0.0063 MAX_YAW 0.070 MAX_POS_PCT 0.38
                    COMMAND ${EGOFLOW_TEST_TOOL} replay ${_sample} --source h264 -q)
  # Any scheme takes a FILE: the same video named, the same row; another file is the one read.
  egoflow_check_row(cli_replay_h264_file ROW sample PAIRS 599 MAX_MEAN 0.0063 MAX_YAW 0.070 MAX_POS_PCT 0.38
                    COMMAND ${EGOFLOW_TEST_TOOL} replay ${_sample} --source h264:${_sample}/video.h264 -q)
  egoflow_expect_exit(cli_replay_h264_file_missing EXIT 2 EXPECT "/nonexistent/other\\.h264"
                      COMMAND ${EGOFLOW_TEST_TOOL} replay ${_sample} --source h264:/nonexistent/other.h264 -q)
endif()
if(TARGET egoflow_ffmpeg AND TARGET egoflow_live)
  # config/egoflow-pi.sh on today's Pi OS: rpicam-vid (the stand-in) into FIFOs, egoflow live on them.
  add_test(NAME cli_pi_script_rpicam COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/pi_script.sh $<TARGET_FILE_DIR:egoflow>
                                             ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/pi_script)
  set_tests_properties(cli_pi_script_rpicam PROPERTIES TIMEOUT 120)
endif()
egoflow_expect_exit(cli_replay_unknown_source EXIT 2
                    EXPECT "motion source 'lidar:x': expected vectors\\[:FILE\\], h264\\[:FILE\\], rpicam:VIDEO:PTS, frames\\[:FILE\\], i420\\[:FILE\\], rpicam-yuv:FRAMES:PTS, recording:DIR or none"
                    COMMAND ${EGOFLOW_TEST_TOOL} replay ${_sample} --source lidar:x -q)
# Pictures (matplotlib scripts).
add_test(NAME cli_replay_plot COMMAND egoflow replay ${_sample} -q --plot ${CMAKE_CURRENT_BINARY_DIR}/replay.png)
set_tests_properties(cli_replay_plot PROPERTIES PASS_REGULAR_EXPRESSION "plot written to")
add_test(NAME cli_limits_plot COMMAND egoflow limits --plot ${CMAKE_CURRENT_BINARY_DIR}/limits.png)
set_tests_properties(cli_limits_plot PROPERTIES PASS_REGULAR_EXPRESSION "plot written to")
foreach(_png replay limits)
  add_test(NAME cli_${_png}_png_is_a_picture
           COMMAND ${CMAKE_COMMAND} -DFILE=${CMAKE_CURRENT_BINARY_DIR}/${_png}.png -P ${CMAKE_CURRENT_SOURCE_DIR}/check_png.cmake)
  set_tests_properties(cli_${_png}_png_is_a_picture PROPERTIES DEPENDS cli_${_png}_plot)
endforeach()
if(TARGET egoflow_sim_plugin)
  set(_sim ${CMAKE_CURRENT_BINARY_DIR}/sim_hover)
  add_test(NAME cli_sim_list COMMAND egoflow sim --list)
  set_tests_properties(cli_sim_list PROPERTIES PASS_REGULAR_EXPRESSION "squares .*circles .*hover .*flight ")
  add_test(NAME cli_sim COMMAND egoflow sim --preset hover --seconds 2 --seed 5 --x264-preset fast --out ${_sim})
  set_tests_properties(cli_sim PROPERTIES FIXTURES_SETUP cli_sim PASS_REGULAR_EXPRESSION "wrote .*: 61 frames \\(0 dropped\\)")
  # measured 0.0062 m/s, 0.191 deg/s, 0.2 mm of a 0.07-m path (0.28 %); since issue 17 0.0098 m/s, 0.191, 1.8 %:
  # the learnt sigma (0.33 px on this 2-s hover, 0.25 fixed before) gives back part of the rounding bias
  # (0.0066 m/s with --fixed-vector-sigma). Bound ~1.3x.
  egoflow_check_row(cli_sim_replay ROW sim_hover PAIRS 60 MAX_MEAN 0.0125 MAX_YAW 0.25 MAX_POS_PCT 2.5
                    COMMAND ${EGOFLOW_TEST_TOOL} replay ${_sim} -q)
  set_tests_properties(cli_sim_replay PROPERTIES FIXTURES_REQUIRED cli_sim)
  add_test(NAME cli_sim_bad_texture COMMAND egoflow sim --texture /nonexistent/ground.png --out ${CMAKE_CURRENT_BINARY_DIR}/sim_bad)
  set_tests_properties(cli_sim_bad_texture PROPERTIES PASS_REGULAR_EXPRESSION "/nonexistent/ground.png: cannot open")
  add_test(NAME cli_sim_unknown_preset COMMAND egoflow sim --preset loops --out ${CMAKE_CURRENT_BINARY_DIR}/sim_bad)
  set_tests_properties(cli_sim_unknown_preset PROPERTIES PASS_REGULAR_EXPRESSION "unknown trajectory preset 'loops'")
endif()
if(TARGET egoflow_show_plugin AND TARGET egoflow_sim_plugin)
  add_test(NAME cli_show_frame COMMAND egoflow show ${_sim} --frame 30 -o ${CMAKE_CURRENT_BINARY_DIR}/show.png)
  set_tests_properties(cli_show_frame PROPERTIES FIXTURES_REQUIRED cli_sim PASS_REGULAR_EXPRESSION "frame 30 drawn to")
  add_test(NAME cli_show_png_is_a_picture
           COMMAND ${CMAKE_COMMAND} -DFILE=${CMAKE_CURRENT_BINARY_DIR}/show.png -P ${CMAKE_CURRENT_SOURCE_DIR}/check_png.cmake)
  set_tests_properties(cli_show_png_is_a_picture PROPERTIES DEPENDS cli_show_frame)
  add_test(NAME cli_show_video COMMAND egoflow show ${_sim} --source h264 --video ${CMAKE_CURRENT_BINARY_DIR}/show.mp4)
  set_tests_properties(cli_show_video PROPERTIES FIXTURES_REQUIRED cli_sim PASS_REGULAR_EXPRESSION "60 frame pairs drawn to")
  add_test(NAME cli_show_frame_zero COMMAND egoflow show ${_sim} --frame 0)
  set_tests_properties(cli_show_frame_zero PROPERTIES FIXTURES_REQUIRED cli_sim PASS_REGULAR_EXPRESSION "frame 0 has no field")
endif()
# egoflow live / record / sensors with file stand-ins for the devices.
if(TARGET egoflow_live)
  set(_live_cfg ${CMAKE_CURRENT_BINARY_DIR}/live.yaml)
  file(WRITE ${_live_cfg} "motion:\n  source: recording:${_sample}\ngyro:\n  source: file:${_sample}/gyro.csv\n"
                          "range:\n  source: file:${_sample}/range.csv\nattitude:\n  source: file:${_sample}/attitude.csv\n"
                          "output:\n  status: off\n")
  set(_live_dir ${CMAKE_CURRENT_BINARY_DIR}/live_rec)
  add_test(NAME cli_live_record COMMAND ${CMAKE_COMMAND} -E rm -rf ${_live_dir})
  add_test(NAME cli_live COMMAND egoflow live -c ${_live_cfg} --csv ${CMAKE_CURRENT_BINARY_DIR}/live.csv --record ${_live_dir})
  set_tests_properties(cli_live_record PROPERTIES FIXTURES_SETUP cli_live_clean)
  set_tests_properties(cli_live PROPERTIES FIXTURES_REQUIRED cli_live_clean FIXTURES_SETUP cli_live
                       PASS_REGULAR_EXPRESSION "600 frames, 599 pairs, 599 valid")
  add_test(NAME cli_live_replay_of_recording COMMAND egoflow replay ${_live_dir} -q -o ${CMAKE_CURRENT_BINARY_DIR}/live_rec_est.csv)
  set_tests_properties(cli_live_replay_of_recording PROPERTIES FIXTURES_REQUIRED cli_live FIXTURES_SETUP cli_live_replayed)
  add_test(NAME cli_live_equals_replay
           COMMAND ${CMAKE_COMMAND} -E compare_files ${CMAKE_CURRENT_BINARY_DIR}/live.csv ${CMAKE_CURRENT_BINARY_DIR}/live_rec_est.csv)
  set_tests_properties(cli_live_equals_replay PROPERTIES FIXTURES_REQUIRED cli_live_replayed)
  add_test(NAME cli_sigterm_closes_recording COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/sigterm.sh ${EGOFLOW_TEST_TOOL} ${_sample}
                                                     ${CMAKE_CURRENT_BINARY_DIR}/sigterm)
  set_tests_properties(cli_sigterm_closes_recording PROPERTIES PASS_REGULAR_EXPRESSION "recording replays: [0-9]+ frames")
  # A directory that holds a recording is not recorded over.
  egoflow_expect_exit(cli_record_refuses_a_recording EXIT 2 EXPECT "holds a recording already \\(600 frames\\): record into a new directory"
                      COMMAND ${EGOFLOW_TEST_TOOL} record ${_sample} -c ${_live_cfg})
  # MAVLink trust (issue 29): udpin on every interface without a key is warned about; a key file
  # others may read is refused, naming it.
  egoflow_expect_exit(cli_live_warns_udpin_everywhere EXIT 0
                      EXPECT "warning: mavlink udpin:0.0.0.0:[0-9]+ listens on every interface without a signing key"
                      COMMAND ${EGOFLOW_TEST_TOOL} live -c ${_live_cfg} --csv none --mavlink udpin:0.0.0.0:14951)
  set(_open_key ${CMAKE_CURRENT_BINARY_DIR}/open.key)
  egoflow_expect_exit(cli_signing_key_open_refused EXIT 2
                      EXPECT "open.key: the MAVLink signing key is open to others than its owner \\(mode 644\\): expected mode 600"
                      COMMAND sh -c "printf abc > ${_open_key} && chmod 644 ${_open_key} && exec \"$0\" replay ${_sample} -q -o /dev/null --mavlink file:/dev/null --mavlink-signing-key ${_open_key}" ${EGOFLOW_TEST_TOOL})
  add_test(NAME cli_sensors_gyro_file COMMAND egoflow sensors --gyro file:${_sample}/gyro.csv --count 3)
  set_tests_properties(cli_sensors_gyro_file PROPERTIES PASS_REGULAR_EXPRESSION "t_s,wx_rps,wy_rps,wz_rps\n-0\\.500000,")
  add_test(NAME cli_sensors_range_file COMMAND egoflow sensors --range file:${_sample}/range.csv -n 2)
  set_tests_properties(cli_sensors_range_file PROPERTIES PASS_REGULAR_EXPRESSION "t_s,range_m,status\n.*,good\n.*,good\n")
  # Bring-up that ends: a fault it cannot get past exits 2 within 3 s with the device's message.
  egoflow_expect_exit(cli_sensors_no_i2c_bus EXIT 2 EXPECT "/dev/i2c-nonexistent: no such I2C bus" WITHIN_S 3
                      COMMAND ${EGOFLOW_TEST_TOOL} sensors --gyro i2c:/dev/i2c-nonexistent:0x6b --count 1)
  egoflow_expect_exit(cli_sensors_bus_not_a_device EXIT 2 EXPECT "gyro: /: cannot open: Is a directory" WITHIN_S 3
                      COMMAND ${EGOFLOW_TEST_TOOL} sensors --gyro i2c:/ --count 1)
  egoflow_expect_exit(cli_sensors_no_serial_port EXIT 2 EXPECT "/dev/ttyNONEXISTENT: cannot open" WITHIN_S 3
                      COMMAND ${EGOFLOW_TEST_TOOL} sensors --range serial:/dev/ttyNONEXISTENT --count 1)
  egoflow_expect_exit(cli_sensors_serial_not_a_tty EXIT 2 EXPECT "not a serial port" WITHIN_S 3
                      COMMAND ${EGOFLOW_TEST_TOOL} sensors --range serial:${CMAKE_CURRENT_SOURCE_DIR}/check_png.cmake --count 1)
  add_test(NAME cli_live_bad_config COMMAND egoflow live -c ${CMAKE_CURRENT_SOURCE_DIR}/check_png.cmake)
  set_tests_properties(cli_live_bad_config PROPERTIES PASS_REGULAR_EXPRESSION "check_png.cmake:3:[0-9]+: expected YAML: .section:. lines")
endif()
if(TARGET egoflow_live AND TARGET egoflow_camera_plugin)
  set(_cam_cfg ${CMAKE_CURRENT_BINARY_DIR}/camera.yaml.live)
  file(WRITE ${_cam_cfg} "camera:\n  calibration: ${_sample}/camera.yaml\nmotion:\n  source: camera:/dev/video-nonexistent\n"
                         "estimator:\n  fixed_height_m: 1\n")
  add_test(NAME cli_live_camera_missing COMMAND egoflow live -c ${_cam_cfg})
  set_tests_properties(cli_live_camera_missing PROPERTIES PASS_REGULAR_EXPRESSION "/dev/video-nonexistent")
endif()

# The version comes from project(VERSION) (cmake/version.hpp.in).
add_test(NAME cli_version COMMAND egoflow --version)
set_tests_properties(cli_version PROPERTIES PASS_REGULAR_EXPRESSION "^${PROJECT_VERSION}")
