#!/usr/bin/env bash
# Install what is missing, build, and run every test: once optimised, once under
# AddressSanitizer + UndefinedBehaviorSanitizer (EGOFLOW_SANITIZE_TESTS=0 skips the second).
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/install-deps.sh
jobs=$(nproc)
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release
cmake --build build -j"$jobs"
ctest --test-dir build --output-on-failure --no-tests=error -j"$jobs"
# The parsers' fuzz target (libFuzzer, Debian's clang): a bounded smoke run over the seed corpus.
cmake -S . -B build-fuzz -DCMAKE_CXX_COMPILER=clang++ -DEGOFLOW_BUILD_FUZZERS=ON -DEGOFLOW_BUILD_TESTS=OFF \
      -DEGOFLOW_BUILD_TOOL=OFF -DEGOFLOW_BUILD_EXAMPLES=OFF -DEGOFLOW_BUILD_BENCHMARKS=OFF -DEGOFLOW_INSTALL=OFF \
      -DEGOFLOW_WITH_V4L2=OFF -DEGOFLOW_WITH_GPIO=OFF -DEGOFLOW_WITH_SERIAL=OFF
cmake --build build-fuzz -j"$jobs"
ctest --test-dir build-fuzz --output-on-failure --no-tests=error
if [ "${EGOFLOW_SANITIZE_TESTS:-1}" != 0 ]; then
  # -O1 -g1 (line tables for the sanitizers' stack traces): half the compile time of -O2 -g
  # (test_pipeline.cpp: 73 s against 162 s), the sanitizers see the same code paths.
  cmake -S . -B build-asan -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1 -DNDEBUG" \
        -DEGOFLOW_SANITIZE=ON \
        -DEGOFLOW_BUILD_BENCHMARKS=OFF -DEGOFLOW_INSTALL=OFF -DEGOFLOW_WITH_PYTHON=OFF
  cmake --build build-asan -j"$jobs"
  # Left out here, run by the optimised build above: tests that compile or check the sources with
  # their own flags (a nested add_subdirectory build, the strict-C++17 compiles, clang-format); the
  # sanitizers see nothing of them and they took ~7 of this phase's minutes.
  ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
    ctest --test-dir build-asan --output-on-failure --no-tests=error -j"$jobs" \
          -E '^(packaging_add_subdirectory|core_strict_.*|format_check)$'
fi
