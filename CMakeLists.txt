cmake_minimum_required(VERSION 3.25)
project(osmi VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "" FORCE)
endif()

option(OSMI_BUILD_TOOLS "Build the osmi CLI (osmi run needs OpenCV; info/ot/bench do not)" ON)
option(OSMI_GTEST_FROM_SOURCE "Build GoogleTest from /usr/src/googletest (cross builds)" OFF)
option(OSMI_BUILD_TESTS "Build the test suite" ON)
option(OSMI_BUILD_BENCH "Build the Google Benchmark suite" ON)
option(OSMI_WERROR "Treat warnings as errors" OFF)
option(OSMI_FUZZ "Build the libFuzzer targets in fuzz/ (clang only)" OFF)
option(OSMI_CUDA "Build the CUDA backend (needs the CUDA toolkit; docs/cuda.md)" OFF)

# C++ flags only: with OSMI_CUDA the CUDA sources get nvcc's own spelling (below).
add_compile_options($<$<COMPILE_LANGUAGE:CXX>:-Wall> $<$<COMPILE_LANGUAGE:CXX>:-Wextra>)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  # GCC 12 at -O3 reports false -Wrestrict positives inside libstdc++'s std::string operator+
  # (GCC PR 105329); the warning is unusable with -Werror until that is fixed.
  add_compile_options($<$<COMPILE_LANGUAGE:CXX>:-Wno-restrict>)
endif()
if(OSMI_WERROR)
  add_compile_options($<$<COMPILE_LANGUAGE:CXX>:-Werror>)
endif()

# CUDA backend (issue 9). Off by default: the CPU and cross builds never look for a toolkit.
if(OSMI_CUDA)
  if(NOT DEFINED CMAKE_CUDA_COMPILER AND NOT DEFINED ENV{CUDACXX} AND EXISTS /usr/local/cuda/bin/nvcc)
    set(CMAKE_CUDA_COMPILER /usr/local/cuda/bin/nvcc)
  endif()
  if(NOT DEFINED CMAKE_CUDA_ARCHITECTURES)
    # RTX 30xx (sm_86), RTX 40xx / L4 (sm_89) as SASS; H100 (sm_90) as SASS + PTX for newer GPUs.
    set(CMAKE_CUDA_ARCHITECTURES 86-real 89-real 90)
  endif()
  enable_language(CUDA)
  # C++17 for the .cu files: CMake 3.25 does not know that nvcc 12+ accepts -std=c++20, and
  # the device code needs nothing newer.
  set(CMAKE_CUDA_STANDARD 17)
  set(CMAKE_CUDA_STANDARD_REQUIRED ON)
  find_package(CUDAToolkit REQUIRED)
  # Host-side warnings of the .cu files through the host compiler, device-side from nvcc.
  add_compile_options("$<$<COMPILE_LANGUAGE:CUDA>:-Xcompiler=-Wall,-Wextra>")
  if(OSMI_WERROR)
    add_compile_options("$<$<COMPILE_LANGUAGE:CUDA>:-Werror=all-warnings>"
                        "$<$<COMPILE_LANGUAGE:CUDA>:-Xcompiler=-Werror>")
  endif()
endif()

# Where the Python reference lives; tests run it with Debian's interpreter (python3-torch).
set(OSMI_PYTHON "/usr/bin/python3" CACHE FILEPATH "Python with torch, numpy and POT")

# FlatBuffers is used header-only (builder + verifier), so the same headers serve native and
# cross builds; flatc runs on the build host to generate the schema header.
find_path(OSMI_FLATBUFFERS_INCLUDE flatbuffers/flatbuffers.h REQUIRED)
add_library(osmi_flatbuffers INTERFACE)
# /usr/include is already on every compiler's path; adding it explicitly would put the host's
# glibc headers ahead of a cross compiler's own.
if(NOT OSMI_FLATBUFFERS_INCLUDE STREQUAL "/usr/include")
  target_include_directories(osmi_flatbuffers SYSTEM INTERFACE ${OSMI_FLATBUFFERS_INCLUDE})
endif()

add_subdirectory(kernels)
add_subdirectory(runtime)
# The converter needs no OpenCV, so it builds for every target (a robot can convert on board).
add_subdirectory(models)
add_subdirectory(converter)
add_subdirectory(models/trained)  # converts the shipped demo checkpoints
if(OSMI_BUILD_TOOLS)
  add_subdirectory(tools)
endif()
include(cmake/osmi_install.cmake)  # cmake --install, find_package(osmi)
if(OSMI_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "OSMI_FUZZ needs clang (libFuzzer); use the `fuzz` preset")
  endif()
  add_subdirectory(fuzz)
endif()
if(OSMI_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
  # CUDA backend tests: host-side plan tests always; GPU tests when OSMI_CUDA (they skip, exit
  # code 77, without a visible device).
  add_subdirectory(tests/cuda ${CMAKE_BINARY_DIR}/tests/cuda)
endif()
if(OSMI_BUILD_BENCH)
  add_subdirectory(bench)
endif()
