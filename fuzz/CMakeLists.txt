# libFuzzer targets (clang only; the top level instruments every component for them). Each links
# the components whose parsers it drives and also runs as a bounded CTest smoke test over its corpus.
function(egoflow_fuzzer name source)
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE ${ARGN})
  target_compile_options(${name} PRIVATE -fsanitize=fuzzer)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
endfunction()

egoflow_fuzzer(fuzz_recording fuzz_recording.cpp egoflow::recorded egoflow::sim egoflow::live egoflow::i2c)
# New inputs go to a scratch corpus in the build tree (the first directory), never the seeds.
file(MAKE_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/corpus_recording ${CMAKE_CURRENT_BINARY_DIR}/corpus_h264)
add_test(NAME fuzz_recording_smoke
         COMMAND fuzz_recording -runs=20000 -max_len=4096 -seed=1 ${CMAKE_CURRENT_BINARY_DIR}/corpus_recording
                 ${CMAKE_CURRENT_SOURCE_DIR}/corpus)

if(TARGET egoflow_ffmpeg)
  egoflow_fuzzer(fuzz_h264 fuzz_h264.cpp egoflow::ffmpeg)
  add_test(NAME fuzz_h264_smoke
           COMMAND fuzz_h264 -runs=2000 -max_len=65536 -seed=1 -rss_limit_mb=1024 ${CMAKE_CURRENT_BINARY_DIR}/corpus_h264
                   ${CMAKE_CURRENT_SOURCE_DIR}/corpus_h264)
endif()

if(TARGET egoflow_mavlink)
  egoflow_fuzzer(fuzz_mavlink fuzz_mavlink.cpp egoflow::mavlink)
  file(MAKE_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/corpus_mavlink)
  add_test(NAME fuzz_mavlink_smoke
           COMMAND fuzz_mavlink -runs=50000 -max_len=2048 -seed=1 ${CMAKE_CURRENT_BINARY_DIR}/corpus_mavlink
                   ${CMAKE_CURRENT_SOURCE_DIR}/corpus_mavlink)
endif()
