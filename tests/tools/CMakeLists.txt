add_executable(tools_io_test npy_test.cpp args_test.cpp ply_test.cpp seg_provider_test.cpp host_floors_test.cpp)
target_compile_definitions(tools_io_test PRIVATE OSMI_SAMPLE_IMAGE="${PROJECT_SOURCE_DIR}/data/sample/image.png")
target_link_libraries(tools_io_test PRIVATE osmi_io osmi_image GTest::gtest_main)
target_include_directories(tools_io_test PRIVATE ${PROJECT_SOURCE_DIR}/tools)
target_sources(tools_io_test PRIVATE ${PROJECT_SOURCE_DIR}/tools/cli/args.cpp ${PROJECT_SOURCE_DIR}/tools/cli/host_floors.cpp)
gtest_discover_tests(tools_io_test)

# CLI contract tests: run the real binaries as a user would.
execute_process(COMMAND ${OSMI_PYTHON} -c "import ot, numpy" RESULT_VARIABLE OSMI_POT_RC OUTPUT_QUIET ERROR_QUIET)
if(OSMI_POT_RC EQUAL 0)
  add_test(NAME cli_ot_matches_pot
           COMMAND ${OSMI_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/test_ot_cli.py $<TARGET_FILE:osmi>)
else()
  message(STATUS "osmi: POT not importable; cli_ot_matches_pot skipped")
endif()
execute_process(COMMAND ${OSMI_PYTHON} -c "import numpy" RESULT_VARIABLE OSMI_NUMPY_RC OUTPUT_QUIET ERROR_QUIET)
if(OSMI_NUMPY_RC EQUAL 0)
  add_test(NAME cli_bad_input_errors
           COMMAND ${OSMI_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/test_cli_errors.py $<TARGET_FILE:osmi>
                   ${PROJECT_SOURCE_DIR})
endif()

# The user's path end to end (convert -> info -> run -> mask) against the PyTorch goldens: the
# committed tiny pair always; the demo pair written at test time when torch is present.
execute_process(COMMAND ${OSMI_PYTHON} -c "import numpy, PIL" RESULT_VARIABLE OSMI_PIL_RC OUTPUT_QUIET ERROR_QUIET)
if(OSMI_PIL_RC EQUAL 0)
  add_test(NAME cli_e2e_tiny
           COMMAND ${OSMI_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/test_cli_e2e.py $<TARGET_FILE:osmi>
                   $<TARGET_FILE:osmi-convert> ${OSMI_TEST_DATA}/e2e_tiny/checkpoint.safetensors
                   ${OSMI_TEST_DATA}/e2e_tiny/golden.safetensors ${PROJECT_SOURCE_DIR})
  if(OSMI_HAVE_TORCH)
    set(demo_dir ${CMAKE_BINARY_DIR}/tests/data/demo)
    add_test(NAME cli_e2e_demo
             COMMAND ${OSMI_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/test_cli_e2e.py $<TARGET_FILE:osmi>
                     $<TARGET_FILE:osmi-convert> ${demo_dir}/checkpoint.safetensors
                     ${demo_dir}/golden.safetensors ${PROJECT_SOURCE_DIR} --demo)
    set_tests_properties(cli_e2e_demo PROPERTIES FIXTURES_REQUIRED osmi_demo_pair)
  endif()
  # Issue 6: the text encoder recorded by osmi-convert and used by osmi run; osmi eval's metrics
  # and its bad-dataset matrix; osmi eval vs models/evaluate.py (PyTorch) on data/synth/test_small.
  add_test(NAME cli_text_encoder
           COMMAND ${OSMI_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/test_text_encoder_cli.py $<TARGET_FILE:osmi>
                   $<TARGET_FILE:osmi-convert> ${OSMI_TEST_DATA}/e2e_tiny/checkpoint.safetensors ${PROJECT_SOURCE_DIR})
  add_test(NAME cli_eval
           COMMAND ${OSMI_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/test_eval_cli.py $<TARGET_FILE:osmi>
                   $<TARGET_FILE:osmi-convert> ${OSMI_TEST_DATA}/e2e_tiny/checkpoint.safetensors ${PROJECT_SOURCE_DIR})
  if(OSMI_HAVE_TORCH)
    add_test(NAME cli_eval_matches_pytorch
             COMMAND ${OSMI_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/test_eval_parity.py $<TARGET_FILE:osmi>
                     $<TARGET_FILE:osmi-convert> ${PROJECT_SOURCE_DIR})
    set_tests_properties(cli_eval_matches_pytorch PROPERTIES TIMEOUT 600)
  endif()
endif()

# osmi bench reports the kernel path (ISA, reference vs optimized), threads, pinning, extra memory.
add_test(NAME cli_bench_reports_kernels
         COMMAND ${OSMI_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/test_bench_cli.py $<TARGET_FILE:osmi>
                 $<TARGET_FILE:osmi-convert> ${OSMI_TEST_DATA}/e2e_tiny/checkpoint.safetensors)
