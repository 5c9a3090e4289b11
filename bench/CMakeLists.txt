find_package(benchmark QUIET)
if(NOT benchmark_FOUND)
  message(STATUS "osmi: Google Benchmark not found; bench/ skipped")
  return()
endif()

# Peers measured in the same binaries (bench/README.md): OpenBLAS (pthread build, cblas),
# oneDNN (dnnl_sgemm, OpenMP), Eigen (OpenMP threads), OpenCV DNN. Each is optional: a bench that
# needs a missing one is skipped with a message.
find_package(OpenMP QUIET)
# Debian's dnnl-config.cmake insists on OpenCL (GPU runtime); the CPU library needs none of it.
find_path(OSMI_DNNL_INCLUDE oneapi/dnnl/dnnl.h)
find_library(OSMI_DNNL_LIB NAMES dnnl)
find_package(Eigen3 3.3 QUIET NO_MODULE)
find_package(OpenCV QUIET COMPONENTS core dnn)
find_path(OSMI_OPENBLAS_INCLUDE cblas.h PATHS /usr/include/x86_64-linux-gnu/openblas-pthread
          /usr/include/aarch64-linux-gnu/openblas-pthread /usr/include/openblas NO_DEFAULT_PATH)
find_library(OSMI_OPENBLAS_LIB NAMES openblas PATHS /usr/lib/x86_64-linux-gnu/openblas-pthread
             /usr/lib/aarch64-linux-gnu/openblas-pthread)
set(osmi_have_gemm_peers OFF)
if(OpenMP_CXX_FOUND AND OSMI_DNNL_INCLUDE AND OSMI_DNNL_LIB AND Eigen3_FOUND AND OSMI_OPENBLAS_INCLUDE AND OSMI_OPENBLAS_LIB)
  set(osmi_have_gemm_peers ON)
endif()

# Benches that need the x86 FMA-peak probe (bench/peak_fma.h) and the GEMM peers.
set(osmi_peer_benches gemm_bench conv_bench)

if(osmi_have_gemm_peers)
  add_library(osmi_bench_eigen STATIC peers/eigen_peer.cpp)
  # -march=native: Eigen picks its SIMD at compile time. GCC 12's AVX-512 intrinsic headers warn
  # falsely (PR 105593) under that flag, and Eigen is a peer, not our code: no -Werror noise from it.
  target_compile_options(osmi_bench_eigen PRIVATE -march=native -Wno-maybe-uninitialized -Wno-uninitialized)
  target_link_libraries(osmi_bench_eigen PUBLIC Eigen3::Eigen OpenMP::OpenMP_CXX)
endif()

file(GLOB OSMI_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
foreach(src ${OSMI_BENCH_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  if(name IN_LIST osmi_peer_benches)
    if(NOT osmi_have_gemm_peers OR NOT CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64")
      message(STATUS "osmi: ${name} skipped (needs x86-64, OpenMP, oneDNN, Eigen and OpenBLAS)")
      continue()
    endif()
  endif()
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE osmi_runtime benchmark::benchmark)
  if(name IN_LIST osmi_peer_benches)
    target_include_directories(${name} PRIVATE ${OSMI_OPENBLAS_INCLUDE} ${OSMI_DNNL_INCLUDE})
    target_link_libraries(${name} PRIVATE ${OSMI_OPENBLAS_LIB} ${OSMI_DNNL_LIB} osmi_bench_eigen
                          OpenMP::OpenMP_CXX)
    if(OpenCV_FOUND)
      target_link_libraries(${name} PRIVATE ${OpenCV_LIBS})
      target_compile_definitions(${name} PRIVATE OSMI_BENCH_HAVE_OPENCV=1)
    endif()
  endif()
endforeach()

# bench/noise_floor's JSON and its argument errors (registered here: bench/ is configured after
# tests/, and only where Google Benchmark is).
if(OSMI_BUILD_TESTS)
  add_test(NAME bench_noise_floor
           COMMAND ${OSMI_PYTHON} ${PROJECT_SOURCE_DIR}/tests/tools/test_noise_floor.py $<TARGET_FILE:noise_floor>)
endif()
