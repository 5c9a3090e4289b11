# PyTorch reference tests (models/*.py). Registered only when Debian's python3 can import torch.
# Each tests/python/test_*.py file is one ctest test running `python3 -m unittest` on it.
if(NOT OSMI_HAVE_TORCH)
  return()
endif()

file(GLOB osmi_py_tests RELATIVE ${CMAKE_CURRENT_SOURCE_DIR} CONFIGURE_DEPENDS
     ${CMAKE_CURRENT_SOURCE_DIR}/test_*.py)
foreach(file ${osmi_py_tests})
  get_filename_component(mod ${file} NAME_WE)
  add_test(NAME python.${mod}
           COMMAND ${OSMI_PYTHON} -m unittest ${mod}
           WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
  set_tests_properties(python.${mod} PROPERTIES TIMEOUT 120
                       ENVIRONMENT "OMP_NUM_THREADS=1;PYTHONDONTWRITEBYTECODE=1")
endforeach()

# A demo-config checkpoint + golden generated at test time (not committed), for C++ end-to-end tests:
#   ${CMAKE_BINARY_DIR}/tests/data/demo/{checkpoint,golden}.safetensors
# Tests that need it declare FIXTURES_REQUIRED osmi_demo_pair.
add_test(NAME python.demo_pair
         COMMAND ${OSMI_PYTHON} ${PROJECT_SOURCE_DIR}/models/make_test_data.py
                 --config demo --seed 7 -o ${CMAKE_BINARY_DIR}/tests/data/demo)
set_tests_properties(python.demo_pair PROPERTIES FIXTURES_SETUP osmi_demo_pair TIMEOUT 120
                     ENVIRONMENT "OMP_NUM_THREADS=1;PYTHONDONTWRITEBYTECODE=1")
