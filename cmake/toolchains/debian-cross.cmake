# Shared part of the Debian cross toolchains (aarch64.cmake, armhf.cmake): Debian's cross compilers
# (crossbuild-essential-*) against a sysroot of the target's bookworm packages (scripts/cross.sh makes
# one with mmdebstrap), and qemu-user as the emulator that runs the tests (CMAKE_CROSSCOMPILING_EMULATOR:
# ctest and Catch2's test discovery prefix every target executable with it).
#
# The sysroot comes from -DEGOFLOW_SYSROOT=DIR or the environment's EGOFLOW_SYSROOT. The environment is
# what reaches try_compile's nested projects, so cross.sh sets both.
if(NOT EGOFLOW_SYSROOT)
  set(EGOFLOW_SYSROOT "$ENV{EGOFLOW_SYSROOT}")
endif()
if(NOT EGOFLOW_SYSROOT OR NOT EXISTS "${EGOFLOW_SYSROOT}/usr/lib/${EGOFLOW_TRIPLET}")
  message(FATAL_ERROR "EGOFLOW_SYSROOT ('${EGOFLOW_SYSROOT}') is not a ${EGOFLOW_TRIPLET} sysroot: make one with scripts/cross.sh")
endif()
set(ENV{EGOFLOW_SYSROOT} "${EGOFLOW_SYSROOT}")

set(CMAKE_SYSTEM_NAME Linux)
set(CMAKE_SYSROOT "${EGOFLOW_SYSROOT}")
set(CMAKE_C_COMPILER ${EGOFLOW_TRIPLET}-gcc)
set(CMAKE_CXX_COMPILER ${EGOFLOW_TRIPLET}-g++)
set(CMAKE_LIBRARY_ARCHITECTURE ${EGOFLOW_TRIPLET})

# Headers, libraries and CMake packages from the sysroot only; programs (pkg-config, python3, node,
# clang-format) from the host.
set(CMAKE_FIND_ROOT_PATH "${EGOFLOW_SYSROOT}")
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_PACKAGE ONLY)
set(ENV{PKG_CONFIG_SYSROOT_DIR} "${EGOFLOW_SYSROOT}")
set(ENV{PKG_CONFIG_LIBDIR} "${EGOFLOW_SYSROOT}/usr/lib/${EGOFLOW_TRIPLET}/pkgconfig:${EGOFLOW_SYSROOT}/usr/share/pkgconfig")
set(ENV{PKG_CONFIG_PATH} "")

# The sysroot is unpacked, not installed (no ldconfig ran): the loader finds the multiarch
# directories through the search path given here.
find_program(EGOFLOW_QEMU NAMES ${EGOFLOW_QEMU_NAME} REQUIRED)
set(CMAKE_CROSSCOMPILING_EMULATOR
    "${EGOFLOW_QEMU};-L;${EGOFLOW_SYSROOT};-E;LD_LIBRARY_PATH=${EGOFLOW_SYSROOT}/lib/${EGOFLOW_TRIPLET}:${EGOFLOW_SYSROOT}/usr/lib/${EGOFLOW_TRIPLET}")
