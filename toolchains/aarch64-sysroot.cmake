# Cross-compile for 64-bit ARM against a copy of the target's root file system (a sysroot made
# with mmdebstrap, or rsync'ed from the board), instead of Debian's multiarch directories: to
# link the target's own OpenCV (osmi run / eval), or to match an older target glibc (JetPack 5).
# The sysroot path comes from the environment (OSMI_SYSROOT) so try_compile sees it too.
# Recipe and the fix-ups a Debian sysroot needs: docs/cross-compiling.md, "A sysroot".
# Tests run under qemu-aarch64 with the sysroot's own ld.so + libc pair (-L <sysroot>).
if(NOT DEFINED ENV{OSMI_SYSROOT} OR NOT IS_DIRECTORY "$ENV{OSMI_SYSROOT}")
  message(FATAL_ERROR "aarch64-sysroot.cmake: set OSMI_SYSROOT to the target root file system (got '$ENV{OSMI_SYSROOT}')")
endif()
set(OSMI_SYSROOT "$ENV{OSMI_SYSROOT}")
set(CMAKE_SYSTEM_NAME Linux)
set(CMAKE_SYSTEM_PROCESSOR aarch64)
set(CMAKE_C_COMPILER aarch64-linux-gnu-gcc)
set(CMAKE_CXX_COMPILER aarch64-linux-gnu-g++)
set(CMAKE_SYSROOT "${OSMI_SYSROOT}")
set(CMAKE_FIND_ROOT_PATH "${OSMI_SYSROOT}")
set(CMAKE_LIBRARY_ARCHITECTURE aarch64-linux-gnu)
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)   # flatc and friends run on the host
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_PACKAGE ONLY)
set(ENV{PKG_CONFIG_SYSROOT_DIR} "${OSMI_SYSROOT}")
set(ENV{PKG_CONFIG_LIBDIR} "${OSMI_SYSROOT}/usr/lib/aarch64-linux-gnu/pkgconfig:${OSMI_SYSROOT}/usr/share/pkgconfig")
set(OSMI_QEMU_CPU "max" CACHE STRING "qemu -cpu model for tests (e.g. cortex-a53 for a CPU without dotprod/fp16)")
set(CMAKE_CROSSCOMPILING_EMULATOR qemu-aarch64;-cpu;${OSMI_QEMU_CPU};-L;${OSMI_SYSROOT})
