# Converter and graph-builder tests. Unit tests need only the converter library; the end-to-end
# tests (osmi_convert_e2e_tests) also load and run the written model with the runtime.
find_package(nlohmann_json REQUIRED)
add_executable(osmi_converter_tests
  ${CMAKE_CURRENT_SOURCE_DIR}/config_test.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/counts_test.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/checkpoint_test.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/graph_test.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/arena_planner_test.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/darknet_test.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/writer_test.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/packing_test.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/robustness_test.cpp)
target_compile_definitions(osmi_converter_tests PRIVATE OSMI_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(osmi_converter_tests PRIVATE osmi_converter nlohmann_json::nlohmann_json
                      GTest::gtest_main)
gtest_discover_tests(osmi_converter_tests TEST_PREFIX "converter." DISCOVERY_TIMEOUT 60)

# End to end through the runtime and the CLI binary; the live demo parity test runs the PyTorch
# reference when Debian's python3 has torch (OSMI_HAVE_TORCH from tests/CMakeLists.txt).
# The CLI is run through a shell, where CMake adds no cross emulator: spell it out.
list(JOIN CMAKE_CROSSCOMPILING_EMULATOR " " osmi_convert_emu)
string(STRIP "${osmi_convert_emu} $<TARGET_FILE:osmi-convert>" osmi_convert_cmd)
add_executable(osmi_convert_e2e_tests ${CMAKE_CURRENT_SOURCE_DIR}/e2e_test.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/winograd_weights_test.cpp)
target_compile_definitions(osmi_convert_e2e_tests PRIVATE
  OSMI_SOURCE_DIR="${PROJECT_SOURCE_DIR}" OSMI_PYTHON="${OSMI_PYTHON}"
  OSMI_CONVERT_BIN="${osmi_convert_cmd}")
if(OSMI_HAVE_TORCH)
  target_compile_definitions(osmi_convert_e2e_tests PRIVATE OSMI_HAVE_TORCH=1)
endif()
target_link_libraries(osmi_convert_e2e_tests PRIVATE osmi_converter osmi_runtime
                      nlohmann_json::nlohmann_json GTest::gtest_main)
add_dependencies(osmi_convert_e2e_tests osmi-convert)
gtest_discover_tests(osmi_convert_e2e_tests TEST_PREFIX "converter." DISCOVERY_TIMEOUT 60
                     PROPERTIES TIMEOUT 300)
