find_package(GTest REQUIRED)
include(GoogleTest)

# Tests that need PyTorch run it live when Debian's python3 can import torch; otherwise they use
# the small goldens committed under tests/data.
execute_process(COMMAND ${OSMI_PYTHON} -c "import torch, numpy"
                RESULT_VARIABLE OSMI_TORCH_RC OUTPUT_QUIET ERROR_QUIET)
if(OSMI_TORCH_RC EQUAL 0)
  set(OSMI_HAVE_TORCH ON)
else()
  set(OSMI_HAVE_TORCH OFF)
  message(STATUS "osmi: ${OSMI_PYTHON} cannot import torch; live PyTorch parity tests are skipped")
endif()
set(OSMI_TEST_DATA ${CMAKE_CURRENT_SOURCE_DIR}/data)

foreach(sub io kernels runtime converter python tools text pipeline)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${sub}/CMakeLists.txt)
    add_subdirectory(${sub})
  endif()
endforeach()
