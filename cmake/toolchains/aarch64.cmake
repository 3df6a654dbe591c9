# arm64 (Raspberry Pi 3/4/5 with 64-bit Pi OS bookworm). See debian-cross.cmake.
set(CMAKE_SYSTEM_PROCESSOR aarch64)
set(EGOFLOW_TRIPLET aarch64-linux-gnu)
set(EGOFLOW_QEMU_NAME qemu-aarch64)
include(${CMAKE_CURRENT_LIST_DIR}/debian-cross.cmake)
