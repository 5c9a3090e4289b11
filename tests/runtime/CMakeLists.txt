# Runtime core tests: container writer, XXH64, loader verification, session execution and the
# no-allocation guarantee of Session::run.

add_executable(osmi_runtime_format_tests xxh64_test.cpp container_writer_test.cpp)
target_link_libraries(osmi_runtime_format_tests PRIVATE osmi_runtime GTest::gtest GTest::gtest_main)
gtest_discover_tests(osmi_runtime_format_tests TEST_PREFIX "runtime.")

# Live cross-check of XXH64 against Python's xxhash module, when python3 has it.
add_executable(osmi_xxh64_print xxh64_print.cpp)
target_link_libraries(osmi_xxh64_print PRIVATE osmi_runtime)
execute_process(COMMAND ${OSMI_PYTHON} -c "import xxhash"
                RESULT_VARIABLE OSMI_XXHASH_RC OUTPUT_QUIET ERROR_QUIET)
if(OSMI_XXHASH_RC EQUAL 0)
  add_test(NAME runtime.xxh64_vs_python
           COMMAND ${OSMI_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/xxh64_vs_python.py
                   ${CMAKE_CROSSCOMPILING_EMULATOR} $<TARGET_FILE:osmi_xxh64_print>)
else()
  message(STATUS "osmi: python3 has no xxhash module; runtime.xxh64_vs_python skipped")
endif()

# Builds test models in memory (FlatBufferBuilder + container writer).
add_library(osmi_test_graph_builder STATIC graph_builder.cpp)
target_link_libraries(osmi_test_graph_builder PUBLIC osmi_runtime)

add_executable(osmi_runtime_session_tests session_test.cpp)
target_link_libraries(osmi_runtime_session_tests PRIVATE osmi_test_graph_builder GTest::gtest GTest::gtest_main)
gtest_discover_tests(osmi_runtime_session_tests TEST_PREFIX "runtime.")

add_executable(osmi_runtime_loader_tests loader_test.cpp)
target_link_libraries(osmi_runtime_loader_tests PRIVATE osmi_test_graph_builder GTest::gtest GTest::gtest_main)
gtest_discover_tests(osmi_runtime_loader_tests TEST_PREFIX "runtime.")

# Its own binary: it replaces the global allocation functions to count allocations.
add_executable(osmi_runtime_no_alloc_tests no_alloc_test.cpp)
target_link_libraries(osmi_runtime_no_alloc_tests PRIVATE osmi_test_graph_builder GTest::gtest GTest::gtest_main)
gtest_discover_tests(osmi_runtime_no_alloc_tests TEST_PREFIX "runtime.")

# Optimized (packed SIMD, threaded) backend vs reference mode; packing verification; real-time
# session options (budget/deadline, warm-up, mlock, pinning).
# concurrent_branches_test: the two DarkNets side by side vs sequential, and the plans that forbid it.
add_executable(osmi_runtime_optimized_tests optimized_backend_test.cpp concurrent_branches_test.cpp)
target_link_libraries(osmi_runtime_optimized_tests PRIVATE osmi_test_graph_builder GTest::gtest GTest::gtest_main)
gtest_discover_tests(osmi_runtime_optimized_tests TEST_PREFIX "runtime.")
