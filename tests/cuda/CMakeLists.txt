# CUDA backend tests (issue 9, docs/cuda.md). Added from the root CMakeLists.txt.
#  * osmi_cuda_plan_tests: host-side logic (packed-weight index math, plan binding run on the
#    host against the CPU backend, launch configurations, graph stage marks, pinned pages).
#    Plain C++, built in every configuration, CUDA or not: it compiles the plan sources itself.
#  * osmi_cuda_selection_tests, osmi_cuda_gpu_tests: only with -DOSMI_CUDA=ON. Without a visible
#    GPU the GPU tests report SKIPPED with the reason and exit 77 (ctest: skipped).
if(NOT TARGET GTest::gtest)
  find_package(GTest REQUIRED)
endif()
include(GoogleTest)

add_executable(osmi_cuda_plan_tests cuda_plan_test.cpp plan_interpreter.cpp)
if(NOT OSMI_CUDA)  # else osmi_runtime has it
  target_sources(osmi_cuda_plan_tests PRIVATE ${PROJECT_SOURCE_DIR}/runtime/src/cuda/cuda_plan.cpp)
endif()
target_include_directories(osmi_cuda_plan_tests PRIVATE ${PROJECT_SOURCE_DIR}/runtime/src
                           ${PROJECT_SOURCE_DIR}/tests/runtime)
target_link_libraries(osmi_cuda_plan_tests PRIVATE osmi_test_graph_builder GTest::gtest GTest::gtest_main)
gtest_discover_tests(osmi_cuda_plan_tests TEST_PREFIX "cuda." DISCOVERY_TIMEOUT 60)

if(OSMI_CUDA)
  add_executable(osmi_cuda_selection_tests cuda_selection_test.cpp)
  target_include_directories(osmi_cuda_selection_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests/runtime)
  target_link_libraries(osmi_cuda_selection_tests PRIVATE osmi_test_graph_builder CUDA::cudart_static
                        GTest::gtest GTest::gtest_main)
  gtest_discover_tests(osmi_cuda_selection_tests TEST_PREFIX "cuda." DISCOVERY_TIMEOUT 60)

  # One ctest entry for the whole binary: its exit code 77 (no GPU) must reach ctest.
  add_executable(osmi_cuda_gpu_tests cuda_parity_test.cpp)
  target_include_directories(osmi_cuda_gpu_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests/runtime)
  target_link_libraries(osmi_cuda_gpu_tests PRIVATE osmi_test_graph_builder osmi_test_alloc_counter
                        CUDA::cudart_static GTest::gtest)
  add_test(NAME cuda.gpu COMMAND osmi_cuda_gpu_tests)
  set_tests_properties(cuda.gpu PROPERTIES SKIP_RETURN_CODE 77 LABELS gpu)
endif()
