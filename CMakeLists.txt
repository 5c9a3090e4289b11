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

add_compile_options(-Wall -Wextra)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  # GCC 12 at -O3 reports false -Wrestrict positives inside libstdc++'s std::string operator+
  # (GCC PR 105329); the warning is unusable with -Werror until that is fixed.
  add_compile_options(-Wno-restrict)
endif()
if(OSMI_WERROR)
  add_compile_options(-Werror)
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
if(OSMI_BUILD_TOOLS)
  add_subdirectory(tools)
endif()
if(OSMI_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "OSMI_FUZZ needs clang (libFuzzer); use the `fuzz` preset")
  endif()
  add_subdirectory(fuzz)
endif()
if(OSMI_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(OSMI_BUILD_BENCH)
  add_subdirectory(bench)
endif()
