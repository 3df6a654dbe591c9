# libFuzzer targets (clang only). Each also runs as a bounded CTest smoke test over its corpus.
if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "EGOFLOW_BUILD_FUZZERS needs clang (cmake -DCMAKE_CXX_COMPILER=clang++)")
endif()
add_executable(fuzz_recording fuzz_recording.cpp ${PROJECT_SOURCE_DIR}/src/backends/recorded/recording.cpp)
target_link_libraries(fuzz_recording PRIVATE egoflow::core)
target_include_directories(fuzz_recording PRIVATE ${PROJECT_SOURCE_DIR}/include)
target_compile_options(fuzz_recording PRIVATE -fsanitize=fuzzer,address,undefined -g -O1)
target_link_options(fuzz_recording PRIVATE -fsanitize=fuzzer,address,undefined)
enable_testing()
add_test(NAME fuzz_recording_smoke
         COMMAND fuzz_recording -runs=20000 -max_len=4096 -seed=1 ${CMAKE_CURRENT_SOURCE_DIR}/corpus)
