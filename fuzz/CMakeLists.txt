# libFuzzer targets (clang only). Each also runs as a bounded CTest smoke test over its corpus.
if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "EGOFLOW_BUILD_FUZZERS needs clang (cmake -DCMAKE_CXX_COMPILER=clang++)")
endif()
add_executable(fuzz_recording fuzz_recording.cpp ${PROJECT_SOURCE_DIR}/src/backends/recorded/recording.cpp
               ${PROJECT_SOURCE_DIR}/src/sim/trajectory.cpp ${PROJECT_SOURCE_DIR}/src/live/config.cpp
               ${PROJECT_SOURCE_DIR}/src/backends/i2c/l3gd20h.cpp)
target_link_libraries(fuzz_recording PRIVATE egoflow::core)
target_include_directories(fuzz_recording PRIVATE ${PROJECT_SOURCE_DIR}/include)
target_compile_options(fuzz_recording PRIVATE -fsanitize=fuzzer,address,undefined -g -O1)
target_link_options(fuzz_recording PRIVATE -fsanitize=fuzzer,address,undefined)
# New inputs go to a scratch corpus in the build tree (the first directory), never the seeds.
file(MAKE_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/corpus_recording ${CMAKE_CURRENT_BINARY_DIR}/corpus_h264)
add_test(NAME fuzz_recording_smoke
         COMMAND fuzz_recording -runs=20000 -max_len=4096 -seed=1 ${CMAKE_CURRENT_BINARY_DIR}/corpus_recording
                 ${CMAKE_CURRENT_SOURCE_DIR}/corpus)

if(TARGET egoflow_ffmpeg)
  add_executable(fuzz_h264 fuzz_h264.cpp ${PROJECT_SOURCE_DIR}/src/backends/ffmpeg/h264_vectors.cpp)
  target_link_libraries(fuzz_h264 PRIVATE egoflow::core PkgConfig::EGOFLOW_FFMPEG)
  target_include_directories(fuzz_h264 PRIVATE ${PROJECT_SOURCE_DIR}/include)
  target_compile_options(fuzz_h264 PRIVATE -fsanitize=fuzzer,address,undefined -g -O1)
  target_link_options(fuzz_h264 PRIVATE -fsanitize=fuzzer,address,undefined)
  add_test(NAME fuzz_h264_smoke
           COMMAND fuzz_h264 -runs=2000 -max_len=65536 -seed=1 -rss_limit_mb=1024 ${CMAKE_CURRENT_BINARY_DIR}/corpus_h264
                   ${CMAKE_CURRENT_SOURCE_DIR}/corpus_h264)
endif()
