# Robustness (issue 8): allocation-failure injection at every allocation of load/create, two
# sessions on one model from two threads, and the regression tests for what fuzzing and the
# sanitizers found. The robustness.Concurrency tests also run in the ThreadSanitizer stage.

# Replaces the global operator new (alloc_counter) to fail the i-th allocation: its own binary.
add_executable(osmi_robustness_alloc_failure_test alloc_failure_test.cpp)
target_link_libraries(osmi_robustness_alloc_failure_test PRIVATE osmi_test_alloc_counter osmi_runtime
                      osmi_converter osmi_safetensors GTest::gtest_main)
target_compile_definitions(osmi_robustness_alloc_failure_test PRIVATE OSMI_TEST_DATA="${OSMI_TEST_DATA}")
gtest_discover_tests(osmi_robustness_alloc_failure_test TEST_PREFIX "robustness." DISCOVERY_TIMEOUT 30)

add_executable(osmi_robustness_concurrency_test concurrency_test.cpp)
target_link_libraries(osmi_robustness_concurrency_test PRIVATE osmi_runtime osmi_converter osmi_safetensors
                      GTest::gtest_main)
target_compile_definitions(osmi_robustness_concurrency_test PRIVATE OSMI_TEST_DATA="${OSMI_TEST_DATA}")
gtest_discover_tests(osmi_robustness_concurrency_test TEST_PREFIX "robustness." DISCOVERY_TIMEOUT 30)

# The bad-input matrix through the shipped binaries (exact one-line messages). Host only: the
# messages come from the same code on every target, and the script drives many processes.
if(TARGET osmi_image AND NOT CMAKE_CROSSCOMPILING)
  execute_process(COMMAND ${OSMI_PYTHON} -c "import numpy, PIL, xxhash"
                  RESULT_VARIABLE osmi_bad_inputs_rc OUTPUT_QUIET ERROR_QUIET)
  if(osmi_bad_inputs_rc EQUAL 0)
    add_test(NAME robustness.bad_input_matrix
             COMMAND ${OSMI_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/test_bad_inputs.py $<TARGET_FILE:osmi>
                     $<TARGET_FILE:osmi-convert> ${PROJECT_SOURCE_DIR})
    set_tests_properties(robustness.bad_input_matrix PROPERTIES TIMEOUT 600)
  else()
    message(STATUS "osmi: ${OSMI_PYTHON} lacks numpy, PIL or xxhash; robustness.bad_input_matrix skipped")
  endif()
endif()

# Fuzzer finds (reproducers in fuzz_regressions/), through the same readers the targets call.
if(TARGET osmi_io)
  add_executable(osmi_robustness_fuzz_regressions_test fuzz_regressions_test.cpp)
  target_link_libraries(osmi_robustness_fuzz_regressions_test PRIVATE osmi_io GTest::gtest_main)
  target_include_directories(osmi_robustness_fuzz_regressions_test PRIVATE ${PROJECT_SOURCE_DIR}/tools)
  target_compile_definitions(osmi_robustness_fuzz_regressions_test PRIVATE
                             OSMI_ROBUSTNESS_DIR="${CMAKE_CURRENT_SOURCE_DIR}")
  gtest_discover_tests(osmi_robustness_fuzz_regressions_test TEST_PREFIX "robustness.")
endif()
