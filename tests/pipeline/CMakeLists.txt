# The library frame pipeline (runtime/include/osmi/pipeline.h) end to end on the tiny golden.
foreach(t pipeline_test pipeline_no_alloc_test)
  add_executable(${t} ${t}.cpp)
  target_link_libraries(${t} PRIVATE osmi_runtime osmi_converter osmi_safetensors GTest::gtest_main)
  target_compile_definitions(${t} PRIVATE OSMI_TEST_DATA="${OSMI_TEST_DATA}")
  gtest_discover_tests(${t} TEST_PREFIX "pipeline." DISCOVERY_TIMEOUT 30)
endforeach()
target_link_libraries(pipeline_no_alloc_test PRIVATE osmi_test_alloc_counter)
# The library example must keep working as documented.
# (Inside `sh -c` CMake adds no emulator, so a cross build spells it out.)
list(JOIN CMAKE_CROSSCOMPILING_EMULATOR " " osmi_emu)
add_test(NAME pipeline.example_robot_loop
         COMMAND sh -c "${osmi_emu} $<TARGET_FILE:osmi-convert> --weights ${OSMI_TEST_DATA}/e2e_tiny/checkpoint.safetensors -o ${CMAKE_CURRENT_BINARY_DIR}/example.osmi && ${osmi_emu} $<TARGET_FILE:osmi_example_robot_loop> ${CMAKE_CURRENT_BINARY_DIR}/example.osmi")
set_tests_properties(pipeline.example_robot_loop PROPERTIES PASS_REGULAR_EXPRESSION "frame 2: .* ms \\((met|MISSED)\\), first vertex")
