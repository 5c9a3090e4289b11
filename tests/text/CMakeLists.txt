find_package(nlohmann_json REQUIRED)
add_executable(text_embedder_test text_embedder_test.cpp)
target_link_libraries(text_embedder_test PRIVATE osmi_runtime nlohmann_json::nlohmann_json GTest::gtest_main)
target_compile_definitions(text_embedder_test PRIVATE OSMI_TEXT_GOLDEN="${OSMI_TEST_DATA}/text/embeddings.json")
gtest_discover_tests(text_embedder_test)
# The committed golden must still be what the Python provider computes (ties both sides together).
execute_process(COMMAND ${OSMI_PYTHON} -c "import numpy" RESULT_VARIABLE osmi_np_rc OUTPUT_QUIET ERROR_QUIET)
if(osmi_np_rc EQUAL 0)
  add_test(NAME text_embedder_python_golden_current
           COMMAND ${CMAKE_COMMAND} -E env ${OSMI_PYTHON} ${OSMI_TEST_DATA}/text/make_golden.py
                   ${CMAKE_CURRENT_BINARY_DIR}/embeddings_now.json)
  add_test(NAME text_embedder_python_golden_compare
           COMMAND ${CMAKE_COMMAND} -E compare_files ${OSMI_TEST_DATA}/text/embeddings.json
                   ${CMAKE_CURRENT_BINARY_DIR}/embeddings_now.json)
  set_tests_properties(text_embedder_python_golden_current PROPERTIES FIXTURES_SETUP osmi_text_now)
  set_tests_properties(text_embedder_python_golden_compare PROPERTIES FIXTURES_REQUIRED osmi_text_now)
endif()
