if(OSMI_GTEST_FROM_SOURCE OR CMAKE_CROSSCOMPILING)
  # Same GoogleTest 1.12 source for every architecture (Debian's googletest package), so a cross
  # build needs no target gtest package.
  set(INSTALL_GTEST OFF CACHE BOOL "" FORCE)
  set(BUILD_GMOCK OFF CACHE BOOL "" FORCE)
  add_subdirectory(/usr/src/googletest ${CMAKE_BINARY_DIR}/googletest EXCLUDE_FROM_ALL)
  target_compile_options(gtest PRIVATE -w)
  target_compile_options(gtest_main PRIVATE -w)
  # googletest's own CMake already defines the GTest::gtest / GTest::gtest_main aliases.
else()
  find_package(GTest REQUIRED)
endif()
include(GoogleTest)

# Tests that need PyTorch run it live when Debian's python3 can import torch; otherwise they use
# the small goldens committed under tests/data.
execute_process(COMMAND ${OSMI_PYTHON} -c "import torch, numpy"
                RESULT_VARIABLE OSMI_TORCH_RC OUTPUT_QUIET ERROR_QUIET)
if(OSMI_TORCH_RC EQUAL 0 AND NOT CMAKE_CROSSCOMPILING)
  set(OSMI_HAVE_TORCH ON)
else()
  set(OSMI_HAVE_TORCH OFF)
  message(STATUS "osmi: ${OSMI_PYTHON} cannot import torch; live PyTorch parity tests are skipped")
endif()
set(OSMI_TEST_DATA ${CMAKE_CURRENT_SOURCE_DIR}/data)

# Shared by the no-allocation tests: replaces operator new/delete in the binaries that link it.
add_library(osmi_test_alloc_counter OBJECT ${CMAKE_CURRENT_SOURCE_DIR}/common/alloc_counter.cpp)
target_include_directories(osmi_test_alloc_counter PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/common)

set(osmi_test_dirs io kernels runtime converter text pipeline darknet ablation paper robustness install)
if(TARGET osmi_image)
  list(APPEND osmi_test_dirs tools)  # CLI tests drive the osmi binary with images (OpenCV)
endif()
if(NOT CMAKE_CROSSCOMPILING)
  list(APPEND osmi_test_dirs python)  # the PyTorch reference's own tests run on the host only
endif()
foreach(sub ${osmi_test_dirs})
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${sub}/CMakeLists.txt)
    add_subdirectory(${sub})
  endif()
endforeach()
