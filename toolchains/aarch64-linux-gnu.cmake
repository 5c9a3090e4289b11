# Cross-compile for 64-bit ARM (Jetson, Raspberry Pi 4/5 with a 64-bit OS) from an x86-64 Debian
# host: g++-aarch64-linux-gnu + qemu-user (scripts/setup.sh --cross installs them).
# Tests run under qemu-aarch64 through CMAKE_CROSSCOMPILING_EMULATOR. The explicit
# LD_LIBRARY_PATH keeps qemu on the cross toolchain's own glibc pair: mixing its ld.so with a
# multiarch libc6:arm64 makes pthread_create hang (../shared/guides/toolchains.md §1.5).
set(CMAKE_SYSTEM_NAME Linux)
set(CMAKE_SYSTEM_PROCESSOR aarch64)
set(CMAKE_C_COMPILER aarch64-linux-gnu-gcc)
set(CMAKE_CXX_COMPILER aarch64-linux-gnu-g++)
set(CMAKE_LIBRARY_ARCHITECTURE aarch64-linux-gnu)
# Never pick up host (x86-64) libraries or CMake packages.
list(APPEND CMAKE_IGNORE_PATH /usr/lib/x86_64-linux-gnu /usr/lib/x86_64-linux-gnu/cmake /lib/x86_64-linux-gnu)
set(OSMI_QEMU_CPU "max" CACHE STRING "qemu -cpu model for tests (e.g. cortex-a53 for a CPU without dotprod/fp16)")
set(CMAKE_CROSSCOMPILING_EMULATOR
    qemu-aarch64;-cpu;${OSMI_QEMU_CPU};-L;/usr/aarch64-linux-gnu;-E;LD_LIBRARY_PATH=/usr/aarch64-linux-gnu/lib)
