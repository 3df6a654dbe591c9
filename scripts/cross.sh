#!/usr/bin/env bash
# scripts/cross.sh arm64|armhf [all|subset]
#
# Cross-builds egoflow for the Pi's ARM with Debian's cross compilers and runs its tests under qemu-user.
# The target's libraries come from a sysroot of bookworm packages for that architecture, unpacked by
# mmdebstrap from the machine's own apt sources and cached in ~/.cache/egoflow/ (keyed by architecture,
# package list and sources); the host's packages are left alone (installing the :arm64 -dev packages
# with multiarch would remove the amd64 ones).
#
#   all     (default) every test that can run under user-mode emulation: see EXCLUDED below.
#   subset  what CI runs in its time budget: the core, the estimator pipeline, the runtime, the OpenCV
#           matcher (NEON against the scalar SAD), the FFmpeg decoder, MAVLink, and the tool's accuracy
#           rows on the bundled sample (vectors, h264) — float and double where the tests have both.
#
# Emulated: correctness, not speed. No figure this script prints is a Pi's.
set -euo pipefail
cd "$(dirname "$0")/.."
arch=${1:-}
mode=${2:-all}
case "$arch" in
  arm64) triplet=aarch64-linux-gnu toolchain=aarch64 qemu=qemu-aarch64 ;;
  armhf) triplet=arm-linux-gnueabihf toolchain=armhf qemu=qemu-arm ;;
  *) echo "usage: scripts/cross.sh arm64|armhf [all|subset]" >&2; exit 2 ;;
esac
case "$mode" in all|subset) ;; *) echo "cross.sh: mode must be 'all' or 'subset', not '$mode'" >&2; exit 2 ;; esac

# Host side: the project's own dependencies (catch2, node-mavlink, ... the tests use host programs too),
# the cross compiler, mmdebstrap and qemu-user.
./scripts/install-deps.sh
host_pkgs=("crossbuild-essential-$arch" mmdebstrap qemu-user)
missing=()
for p in "${host_pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "cross.sh: installing ${missing[*]}"
  sudo_cmd=()
  [ "$(id -u)" -eq 0 ] || sudo_cmd=(sudo)
  "${sudo_cmd[@]}" apt-get update -qq
  DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

# Target side: the sysroot. The -dev packages egoflow builds against (the same list as install-deps.sh
# minus the host-only tools), plus the C and C++ runtime.
target_pkgs=(libc6-dev libstdc++-12-dev linux-libc-dev libeigen3-dev catch2 libcli11-dev libyaml-cpp-dev nettle-dev libopencv-dev libgpiod-dev
             libavcodec-dev libavformat-dev libavutil-dev libswscale-dev libx264-dev)
sources=()
for f in /etc/apt/sources.list /etc/apt/sources.list.d/*.list /etc/apt/sources.list.d/*.sources; do
  [ -s "$f" ] && sources+=("$f")
done
[ ${#sources[@]} -gt 0 ] || { echo "cross.sh: no apt sources under /etc/apt" >&2; exit 1; }
key=$( (echo "$arch ${target_pkgs[*]}"; cat "${sources[@]}") | sha256sum | cut -c1-12)
cache="${XDG_CACHE_HOME:-$HOME/.cache}/egoflow"
sysroot="$cache/sysroot-$arch-$key"
if [ ! -d "$sysroot/usr/lib/$triplet" ]; then
  echo "cross.sh: making the $arch sysroot in $sysroot (mmdebstrap, extract only)"
  mkdir -p "$cache"
  rm -rf "$sysroot.tmp"
  # extract: the packages and their dependencies unpacked, no maintainer script run (none could run
  # without binfmt); the toolchain file gives the loader its library path instead of ld.so.cache.
  list=$(IFS=,; echo "${target_pkgs[*]}")
  mmdebstrap --quiet --variant=extract --architectures="$arch" --include="$list" bookworm "$sysroot.tmp" "${sources[@]}"
  # What update-alternatives would have made: the reference BLAS/LAPACK (libopencv_core needs them).
  for lib in "$sysroot.tmp/usr/lib/$triplet"/{blas,lapack}/lib*.so.3; do
    [ -e "$lib" ] && ln -sfn "$(basename "$(dirname "$lib")")/$(basename "$lib")" "$sysroot.tmp/usr/lib/$triplet/$(basename "$lib")"
  done
  # Device nodes unpacked into the sysroot would shadow the host's under qemu -L (a ptmx there opens
  # no pseudo-terminal): the emulated programs use the host's /dev.
  rm -rf "$sysroot.tmp/dev"
  mv "$sysroot.tmp" "$sysroot"
fi

build="build-$arch"
export EGOFLOW_SYSROOT="$sysroot"
# A build tree configured against another sysroot (the package list changed) caches that sysroot's
# paths (found packages, implicit include directories): configure it afresh.
if [ -f "$build/CMakeCache.txt" ] && [ "$(cat "$build/.egoflow-sysroot" 2>/dev/null)" != "$sysroot" ]; then
  echo "cross.sh: $build was configured against another sysroot: reconfiguring"
  rm -rf "$build/CMakeCache.txt" "$build/CMakeFiles"
fi
mkdir -p "$build"
echo "$sysroot" > "$build/.egoflow-sysroot"
cmake -S . -B "$build" -DCMAKE_TOOLCHAIN_FILE="cmake/toolchains/$toolchain.cmake" -DCMAKE_BUILD_TYPE=Release \
      -DEGOFLOW_WITH_PYTHON=OFF -DEGOFLOW_BUILD_BENCHMARKS=OFF -DEGOFLOW_BUILD_EXAMPLES=OFF -DEGOFLOW_INSTALL=OFF \
      -DEGOFLOW_TEST_TIMEOUT_S=3600

# EXCLUDED under emulation, and why:
#  - the packaging and example tests (install trees, nested CMake builds, .debs): EGOFLOW_INSTALL=OFF above;
#    they test the host's packaging, not the target's code;
#  - python_*: no target Python in the sysroot (the module is host-built);
#  - core_strict_*, format_check: host compilers and clang-format on the sources, arch-independent;
#  - test_live_mavlink's "same estimates as from the files": a real-time exchange with a fake autopilot
#    over loopback whose bound (3 mm/s) holds the TIMESYNC offset's error on a native machine; under
#    emulation both ends run 5-20x slower (measured 4.7 mm/s);
#  - cli_sim_replay: the simulator's recording made on ARM is another realization of the 2-s hover
#    (libx264's ARM code chooses other vectors): the x86 tool scores that recording exactly as the ARM
#    one does (0.344 deg/s), outside the bound set from the x86 realization (0.191). The estimator's
#    agreement across architectures is checked on fixed input instead: "equals the committed reference".
#  - test_live's paced latency bound (median < 47 ms with a 15-ms sink: 39 ms measured natively): under
#    emulation the pipeline's own time adds to it (47.4 ms measured in an all run);
#  - test_sim's still camera with the Pi encoder: its recording is simulated on ARM, another realization
#    (as for cli_sim_replay); the estimate holds with the stationary detection (0.00013 m/s, -0.0007 deg/s
#    bias), the test's ablation without it reads 0.0032 m/s and 0.087 deg/s against bounds (0.003, 0.06)
#    set from the x86 realization (measured in an all run; x86 on that realization not checked);
#  (cli_replay_vectors_memory runs without its memory limit: qemu's resident memory is not the tool's.)
exclude='^(core_strict_|format_check|cli_sim_replay$|test_live_mavlink:the autopilot as gyro, attitude and range over MAVLink: the same estimates|test_live:Latency frame to output|test_sim:a still camera with the Pi encoder)'
if [ "$mode" = subset ]; then
  tests=(test_core test_ransac_scalar test_allocation test_pipeline test_pipeline_allocation test_recording test_runtime
         test_block_matcher test_h264_vectors test_mavlink test_signing)
  targets=("${tests[@]}" egoflow egoflow_h264_plugin)
  # One goal (CMake's top-level Makefile builds several goals one after the other).
  cmake "$build" -DEGOFLOW_BUILD_SUBSET="$(IFS=';'; echo "${targets[*]}")" >/dev/null
  cmake --build "$build" -j"$(nproc)" --target egoflow_subset
  include="^($(IFS='|'; echo "${tests[*]}")):|^cli_(replay_vectors|score|replay_h264|missing_dir)"

  ctest --test-dir "$build" --output-on-failure --no-tests=error -j"$(nproc)" -R "$include" -E "$exclude"
else
  cmake --build "$build" -j"$(nproc)"
  ctest --test-dir "$build" --output-on-failure --no-tests=error -j"$(nproc)" -E "$exclude"
fi
echo "cross.sh: $arch ($mode) passed under $("$qemu" --version | head -1)"
