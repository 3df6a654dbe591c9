# armhf: Debian's armhf (ARMv7, hard float, VFPv3-D16; NEON is not in Debian's armhf baseline, so
# OpenCV's universal intrinsics take their portable C++ path there). Raspberry Pi OS's own 32-bit images
# are Raspbian's ARMv6 build, which this toolchain does not target. See debian-cross.cmake.
set(CMAKE_SYSTEM_PROCESSOR armv7l)
set(EGOFLOW_TRIPLET arm-linux-gnueabihf)
set(EGOFLOW_QEMU_NAME qemu-arm)
include(${CMAKE_CURRENT_LIST_DIR}/debian-cross.cmake)
