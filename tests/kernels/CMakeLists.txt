# Reference kernel unit tests (hand-checkable cases) and PyTorch/POT parity on module goldens.
add_executable(osmi_kernels_test
  conv_pool_test.cpp dense_norm_test.cpp posenc_attention_test.cpp sinkhorn_test.cpp
  rasterize_test.cpp dispatch_test.cpp)
target_link_libraries(osmi_kernels_test PRIVATE osmi_kernels GTest::gtest_main)
gtest_discover_tests(osmi_kernels_test TEST_PREFIX "kernels." DISCOVERY_TIMEOUT 30)

# Per-module parity against PyTorch / POT goldens (spec §13). Committed goldens always run; with
# torch present, a second pair of tests regenerates them under a different seed into the build
# tree and runs the same comparison there, so the check is live against the installed PyTorch.
add_executable(osmi_module_parity_test module_parity_test.cpp)
target_link_libraries(osmi_module_parity_test PRIVATE osmi_kernels osmi_safetensors
                      GTest::gtest_main)
target_compile_definitions(osmi_module_parity_test PRIVATE
                           OSMI_MODULE_GOLDENS_DEFAULT="${OSMI_TEST_DATA}/modules")
gtest_discover_tests(osmi_module_parity_test TEST_PREFIX "kernels.parity." DISCOVERY_TIMEOUT 30)

# The live goldens also need POT (python3-pot, installed by scripts/setup.sh) for Sinkhorn.
if(OSMI_HAVE_TORCH)
  execute_process(COMMAND ${OSMI_PYTHON} -c "import ot"
                  RESULT_VARIABLE osmi_pot_rc OUTPUT_QUIET ERROR_QUIET)
  if(NOT osmi_pot_rc EQUAL 0)
    message(STATUS "osmi: ${OSMI_PYTHON} cannot import ot (POT); live module parity is skipped")
  endif()
endif()
if(OSMI_HAVE_TORCH AND osmi_pot_rc EQUAL 0)
  set(OSMI_PARITY_SEED 1 CACHE STRING "Seed of the live PyTorch module goldens (committed use 0)")
  set(live_dir ${CMAKE_CURRENT_BINARY_DIR}/modules_live)
  add_test(NAME kernels.parity_live.generate
           COMMAND ${OSMI_PYTHON} ${PROJECT_SOURCE_DIR}/tests/python/gen_module_goldens.py
                   --seed ${OSMI_PARITY_SEED} --large --out ${live_dir})
  set_tests_properties(kernels.parity_live.generate PROPERTIES
                       FIXTURES_SETUP osmi_kernels_live_goldens TIMEOUT 120)
  add_test(NAME kernels.parity_live.compare COMMAND osmi_module_parity_test)
  set_tests_properties(kernels.parity_live.compare PROPERTIES
                       FIXTURES_REQUIRED osmi_kernels_live_goldens
                       ENVIRONMENT "OSMI_MODULE_GOLDENS=${live_dir}")
endif()

# Memory contract (no allocation, stays inside output + scratch): its own binary because it
# replaces the global operator new.
add_executable(osmi_kernels_contract_test scratch_contract_test.cpp)
target_link_libraries(osmi_kernels_contract_test PRIVATE osmi_test_alloc_counter osmi_kernels GTest::gtest_main)
gtest_discover_tests(osmi_kernels_contract_test TEST_PREFIX "kernels." DISCOVERY_TIMEOUT 30)

# Optimised kernels (GEMM, convolution, thread pool) against the scalar references, every ISA.
# gemm_s8_f16w_test: the int8 (SDOT / NEON / scalar) and FP16-weight GEMMs, every ISA variant.
# im2col_panels_test: the conv's private im2col variants (kernels/src) against its baseline.
add_executable(osmi_kernels_simd_test thread_pool_test.cpp gemm_packed_test.cpp
  conv2d_packed_test.cpp conv2d_winograd_test.cpp gemm_s8_f16w_test.cpp im2col_panels_test.cpp)
target_link_libraries(osmi_kernels_simd_test PRIVATE osmi_kernels GTest::gtest_main)
target_include_directories(osmi_kernels_simd_test PRIVATE ${PROJECT_SOURCE_DIR}/tests/common
                           ${PROJECT_SOURCE_DIR}/kernels/src)
gtest_discover_tests(osmi_kernels_simd_test TEST_PREFIX "kernels." DISCOVERY_TIMEOUT 30)

# ThreadPool::run allocates nothing (replaces the global operator new, hence its own binary).
add_executable(osmi_thread_pool_alloc_test thread_pool_alloc_test.cpp)
target_link_libraries(osmi_thread_pool_alloc_test PRIVATE osmi_test_alloc_counter osmi_kernels GTest::gtest_main)
gtest_discover_tests(osmi_thread_pool_alloc_test TEST_PREFIX "kernels." DISCOVERY_TIMEOUT 30)

# SIMD kernels (vmath, attention, norms, transformer layers, Sinkhorn) against the scalar
# references, every ISA this CPU runs forced in turn via set_isa.
add_executable(osmi_kernels_attn_test vmath_test.cpp sinkhorn_simd_test.cpp norm_simd_test.cpp
  attention_simd_test.cpp transformer_simd_test.cpp)
target_link_libraries(osmi_kernels_attn_test PRIVATE osmi_kernels GTest::gtest_main)
target_include_directories(osmi_kernels_attn_test PRIVATE ${PROJECT_SOURCE_DIR}/tests/common)
gtest_discover_tests(osmi_kernels_attn_test TEST_PREFIX "kernels." DISCOVERY_TIMEOUT 60)

# The same GEMM/conv checks without gtest, so they also run cross-compiled under qemu (see the
# command in the source's header); natively it is one more ctest.
add_executable(osmi_gemm_conv_cross_check gemm_conv_cross_check.cpp)
target_link_libraries(osmi_gemm_conv_cross_check PRIVATE osmi_kernels)
add_test(NAME kernels.gemm_conv_cross_check COMMAND osmi_gemm_conv_cross_check)

# The attention/norm/layer/Sinkhorn kernels allocate nothing (replaces global operator new).
add_executable(osmi_attention_alloc_test attention_alloc_test.cpp)
target_link_libraries(osmi_attention_alloc_test PRIVATE osmi_test_alloc_counter osmi_kernels GTest::gtest_main)
gtest_discover_tests(osmi_attention_alloc_test TEST_PREFIX "kernels." DISCOVERY_TIMEOUT 30)

# Micro-kernel accumulators stay in registers in the k loop (check_hot_loops.py disassembles the
# kernels library). Only optimised, uninstrumented builds: sanitizers and -O0 spill by design.
if(CMAKE_BUILD_TYPE MATCHES "^(Release|RelWithDebInfo)$" AND NOT CMAKE_CXX_FLAGS MATCHES "-fsanitize"
   AND CMAKE_OBJDUMP)
  set(osmi_hot_loop_args --objdump ${CMAKE_OBJDUMP} --also f16w_tile --also gemv_)
  if(CMAKE_SYSTEM_PROCESSOR MATCHES "aarch64|arm64")
    list(APPEND osmi_hot_loop_args --skip ScalarKernel --max-stores 2)  # 6x16 NEON: 29 of 32 q regs
    list(APPEND osmi_hot_loop_args --packed "column_parts(")  # Winograd input transform vectorised
  elseif(CMAKE_SYSTEM_PROCESSOR MATCHES "^arm")
    # 16 q registers. No --packed: armv7 NEON flushes denormals, so GCC never auto-vectorises
    # IEEE float code there; the Winograd transforms run scalar on armhf by design.
    list(APPEND osmi_hot_loop_args --skip ScalarKernel --max-stores 4)
  else()
    list(APPEND osmi_hot_loop_args --whole-body Avx512Kernel<)  # 32 zmm: no spill anywhere
    list(APPEND osmi_hot_loop_args --packed "column_parts(")  # Winograd input transform vectorised
  endif()
  add_test(NAME kernels.hot_loops_keep_accumulators_in_registers
           COMMAND ${OSMI_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/check_hot_loops.py
                   $<TARGET_FILE:osmi_kernels> ${osmi_hot_loop_args})
endif()
