# Converter and graph-builder tests. Unit tests need only the converter library; the end-to-end
# tests (osmi_convert_e2e_tests) also load and run the written model with the runtime.
find_package(nlohmann_json REQUIRED)
add_executable(osmi_converter_tests
  ${CMAKE_CURRENT_SOURCE_DIR}/config_test.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/counts_test.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/checkpoint_test.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/graph_test.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/arena_planner_test.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/darknet_test.cpp)
target_compile_definitions(osmi_converter_tests PRIVATE OSMI_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(osmi_converter_tests PRIVATE osmi_converter nlohmann_json::nlohmann_json
                      GTest::gtest_main)
gtest_discover_tests(osmi_converter_tests TEST_PREFIX "converter." DISCOVERY_TIMEOUT 60)
