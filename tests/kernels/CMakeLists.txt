# Reference kernel unit tests (hand-checkable cases) and PyTorch/POT parity on module goldens.
add_executable(osmi_kernels_test
  conv_pool_test.cpp dense_norm_test.cpp posenc_attention_test.cpp sinkhorn_test.cpp
  rasterize_test.cpp)
target_link_libraries(osmi_kernels_test PRIVATE osmi_kernels GTest::gtest_main)
gtest_discover_tests(osmi_kernels_test TEST_PREFIX "kernels." DISCOVERY_TIMEOUT 30)
