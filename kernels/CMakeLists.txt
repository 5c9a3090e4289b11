# Pure compute: no I/O, no OpenCV, no FlatBuffers.
#
# ISA convention (XNNPACK style, file name = function name): a source whose name ends in
#   __avx512.cpp  is compiled with AVX-512 F/BW/VL/DQ + FMA,
#   __avx2.cpp    with AVX2 + FMA,
#   __neon.cpp    only for ARM targets (NEON is baseline on aarch64; -mfpu=neon on armhf).
#   __neon_dotprod.cpp  aarch64 only, -march=armv8.2-a+dotprod (SDOT), this file alone;
#   __neon_fp16fml.cpp  aarch64 only, -march=armv8.2-a+fp16fml (FMLAL), this file alone.
#   Their functions are reached only while dispatch.h's arm_features_active() reports the
#   extension, so the binary as a whole still runs on an ARMv8.0 CPU (Cortex-A53).
# Everything else is baseline code. Which variant runs is decided at run time (dispatch.h), so
# one binary serves CPUs with and without AVX-512.
file(GLOB OSMI_KERNEL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
set(OSMI_KERNEL_BUILD_SOURCES)
set(osmi_is_x86 OFF)
set(osmi_is_arm OFF)
if(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64|i[3-6]86")
  set(osmi_is_x86 ON)
elseif(CMAKE_SYSTEM_PROCESSOR MATCHES "aarch64|arm")
  set(osmi_is_arm ON)
endif()
# GCC 12's own AVX-512/AVX2 intrinsic headers trip -Wmaybe-uninitialized (the _mm*_undefined_*
# idiom inside avx512fintrin.h; GCC PR 105593, fixed in GCC 13), so SIMD files silence exactly that.
set(osmi_simd_quirks "")
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
  set(osmi_simd_quirks ";-Wno-maybe-uninitialized")
endif()
foreach(src ${OSMI_KERNEL_SOURCES})
  if(src MATCHES "__avx512\\.cpp$")
    if(osmi_is_x86)
      list(APPEND OSMI_KERNEL_BUILD_SOURCES ${src})
      set_source_files_properties(${src} PROPERTIES COMPILE_OPTIONS
        "-mavx512f;-mavx512bw;-mavx512vl;-mavx512dq;-mfma;-mavx2;-mf16c${osmi_simd_quirks}")
    endif()
  elseif(src MATCHES "__avx2\\.cpp$")
    if(osmi_is_x86)
      list(APPEND OSMI_KERNEL_BUILD_SOURCES ${src})
      set_source_files_properties(${src} PROPERTIES COMPILE_OPTIONS "-mavx2;-mfma;-mf16c${osmi_simd_quirks}")
    endif()
  elseif(src MATCHES "__neon_(dotprod|fp16fml)\\.cpp$")
    set(osmi_ext ${CMAKE_MATCH_1})  # saved: the next MATCHES overwrites CMAKE_MATCH_1
    if(osmi_is_arm AND CMAKE_SYSTEM_PROCESSOR MATCHES "aarch64|arm64")
      list(APPEND OSMI_KERNEL_BUILD_SOURCES ${src})
      set_source_files_properties(${src} PROPERTIES COMPILE_OPTIONS "-march=armv8.2-a+${osmi_ext}")
    endif()
  elseif(src MATCHES "__neon\\.cpp$")
    if(osmi_is_arm)
      list(APPEND OSMI_KERNEL_BUILD_SOURCES ${src})
      if(CMAKE_SYSTEM_PROCESSOR MATCHES "^arm")
        set_source_files_properties(${src} PROPERTIES COMPILE_OPTIONS "-mfpu=neon")
      endif()
    endif()
  else()
    list(APPEND OSMI_KERNEL_BUILD_SOURCES ${src})
  endif()
endforeach()
# The Winograd transforms are plain C++ left to the vectoriser. Under the default
# -ftrapping-math GCC will not if-convert LeakyReLU's `v > 0 ? v : v * slope` (the ordered
# compare may raise FE_INVALID), so their fused epilogue stayed a scalar branch per pixel: 80% of
# the output transform, a quarter of a 320x240 Winograd layer on AVX2 (perf). Nothing here reads
# FP exception flags, and the flag changes no value, only what the compiler may speculate.
set_property(SOURCE ${CMAKE_CURRENT_SOURCE_DIR}/src/winograd_f2x3_transforms.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/src/winograd_f2x3_transforms__avx2.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/src/winograd_f2x3_transforms__avx512.cpp
  APPEND PROPERTY COMPILE_OPTIONS -fno-trapping-math)
# The Winograd weight transforms (conv2d_winograd.cpp) must write the same U bits on every
# target: osmi-convert --winograd-weights stores U on the build host, and the loader on the robot
# compares sampled entries bit for bit against its own transform of weight 0. F(4x4, 3x3)'s G
# has sixths, so its U is a sum of products; with contraction allowed (GCC's default, and FMA
# always present on aarch64) the aarch64 build would fuse them and round differently from an
# x86-64 baseline build. No kernel math lives in this file (the micro-kernels and transforms are
# in other translation units), so the flag costs nothing.
set_property(SOURCE ${CMAKE_CURRENT_SOURCE_DIR}/src/conv2d_winograd.cpp
  APPEND PROPERTY COMPILE_OPTIONS -ffp-contract=off)
add_library(osmi_kernels STATIC ${OSMI_KERNEL_BUILD_SOURCES})
target_include_directories(osmi_kernels PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
# Installed: include/ (cmake/osmi_install.cmake); the headers need C++17 (string_view).
target_compile_features(osmi_kernels PUBLIC cxx_std_17)
add_library(osmi::kernels ALIAS osmi_kernels)
target_compile_definitions(osmi_kernels PUBLIC
  $<$<BOOL:${osmi_is_x86}>:OSMI_KERNELS_X86=1> $<$<BOOL:${osmi_is_arm}>:OSMI_KERNELS_ARM=1>)
find_package(Threads REQUIRED)
target_link_libraries(osmi_kernels PUBLIC Threads::Threads)
