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

# Tiny-config pairs for the three §15 ablations, also generated at test time:
#   ${CMAKE_BINARY_DIR}/tests/data/tiny_no_{vci,ova,seg}/{checkpoint,golden}.safetensors + config.json
# Tests that need them declare FIXTURES_REQUIRED osmi_ablation_pairs.
foreach(variant vci ova seg)
  set(sets --set use_${variant}=false)
  if(variant STREQUAL "seg")
    list(APPEND sets --set d_sbae=32)  # d_sbae = C3 x 1 branch
  endif()
  add_test(NAME python.pair_tiny_no_${variant}
           COMMAND ${OSMI_PYTHON} ${PROJECT_SOURCE_DIR}/models/make_test_data.py
                   --config tiny ${sets} --seed 40 -o ${CMAKE_BINARY_DIR}/tests/data/tiny_no_${variant})
  set_tests_properties(python.pair_tiny_no_${variant} PROPERTIES FIXTURES_SETUP osmi_ablation_pairs
                       TIMEOUT 120 ENVIRONMENT "OMP_NUM_THREADS=1;PYTHONDONTWRITEBYTECODE=1")
endforeach()

# The reproducibility test trains with two processes (one per core of the 2-core CI machine):
# ctest -j2 must not start another test beside it, and under a loaded host it may take 3x its
# ~13 s, so it gets both cores and a longer timeout than the other Python tests.
if(TEST python.test_train_repro)
  set_tests_properties(python.test_train_repro PROPERTIES PROCESSORS 2 TIMEOUT 300)
endif()
